#pragma once
// State and disturbance estimation for the MPC: an extended Kalman filter on the arm model
// augmented with a constant input disturbance per joint,
//
//   x' = f(x, u + d)  (eq. 14),   d' = 0 (+ random walk),    y = [q; qd] + encoder noise,
//
// so that d [A] absorbs what the model gets wrong at low frequency (friction level, payload,
// motor constant) and can be fed into the prediction for offset-free tracking, and so that the
// velocity estimate uses the 2^16-count position encoder and the model instead of relying on the
// 0.04 rad/s velocity steps alone.
//
// The mean is propagated with the nonlinear model (RK4, substeps <= max_substep) because at a
// 200 ms sample the linearization about the reference is too coarse for the mean; the covariance
// uses the precomputed discrete Jacobians A_d, B_d of the current operating point.
//
// Allocation: the constructor copies the model; reset(), predict() and update() are
// allocation-free (fixed-size Eigen types only).
#include <Eigen/Core>

#include "armop/control/robot.hpp"
#include "armop/model/robot_params.hpp"
#include "armop/model/types.hpp"

namespace armop::control {

using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

/// Noise model of the filter (scene keys under `control.estimator:`). Standard deviations.
struct EstimatorConfig {
  double position_noise = 1e-4;     ///< encoder position noise [rad] (quantisation 9.6e-5 rad)
  double velocity_noise = 0.04;     ///< encoder velocity noise [rad/s] (0.04 rad/s steps)
  double acceleration_noise = 0.5;  ///< unmodelled acceleration, white [rad/s^2 / sqrt(Hz)]
  double disturbance_noise = 2.0;   ///< random walk of d [A / sqrt(s)]
  bool disturbance = true;          ///< estimate d; false: d stays 0 (a velocity filter only)
  /// Standard deviation of d before any measurement [A]. Large lets the first samples of a run
  /// attribute an unexpected fall (a heavier tool) to d at once instead of over many periods.
  double initial_disturbance = 1.0;
  double max_substep = 5e-3;        ///< RK4 step bound of the mean propagation [s]

  /// Throws Error{InvalidRequest} naming the first implausible value (expected vs actual).
  void validate() const;
};

class StateEstimator {
 public:
  /// `model` is the controller's model, dt the sample period [s]. Throws Error{InvalidRequest}
  /// for dt <= 0 or an invalid config.
  StateEstimator(const RobotParams& model, double dt, const EstimatorConfig& cfg);

  /// Starts from x0 = [q; qd] (e.g. the first measurement), d = 0, with the initial covariance
  /// of one measurement for x and of a few amperes for d. Allocation-free.
  void reset(const Vec4& x0);
  /// Time update over one sample under the input u [A] held since the last update; A_d, B_d are
  /// the discrete Jacobians of the sample's operating point (eq. 21). Allocation-free.
  void predict(const Vec2& u, const Mat4& A_d, const Mat42& B_d);
  /// Time update over h [s] (the time since the last update, e.g. a late answer). Within 1e-9 dt
  /// of dt this is exactly predict(u, A_d, B_d); otherwise the mean is integrated over h and the
  /// covariance uses the first-order scaling of the one-sample Jacobians and noise to h.
  /// Allocation-free.
  void predict(const Vec2& u, const Mat4& A_d, const Mat42& B_d, double h);
  /// Measurement update with the encoder reading. Allocation-free.
  void update(const JointState& meas);
  /// The mean alone carried forward: x integrated over h [s] >= 0 with the nonlinear model under
  /// the input u [A] plus the estimated disturbance (RK4, substeps <= max_substep), the filter
  /// itself untouched. For predicting past the last measurement. Allocation-free.
  void integrate(Vec4& x, const Vec2& u, double h) const;

  /// Estimated state x = [q; qd] [rad, rad/s].
  const Vec4& state() const { return x_; }
  /// Estimated input disturbance d [A] (0 when the config disables it).
  const Vec2& disturbance() const { return d_; }
  /// Covariance of [x; d].
  const Mat6& covariance() const { return P_; }
  const EstimatorConfig& config() const { return cfg_; }

 private:
  RobotParams model_;
  double dt_;
  EstimatorConfig cfg_;
  Vec4 x_ = Vec4::Zero();
  Vec2 d_ = Vec2::Zero();
  Mat6 P_ = Mat6::Identity();
  Mat6 Qd_ = Mat6::Zero();      // discrete process noise
  Mat4 Rm_ = Mat4::Identity();  // measurement noise
  int substeps_ = 1;

  void propagate_mean(const Vec2& u_eff, double span, int substeps);
  void rk4(Vec4& x, const Vec2& u_eff, double span, int substeps) const;
  void propagate_covariance(const Mat4& A_d, const Mat42& B_d, double scale);
};

}  // namespace armop::control
