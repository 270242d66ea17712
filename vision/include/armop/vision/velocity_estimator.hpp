#pragma once
// Joint velocities from camera angles, behind one small interface so that the loop can choose:
//   - Differences: the paper's eq. 34, qd(k) = (q(k) - q(k-1)) / (t(k) - t(k-1)), with the
//     frames' own exposure times instead of a nominal period;
//   - Kalman: a constant-acceleration Kalman filter per joint (white jerk), which averages the
//     angle noise at camera rate and does not lag half a period behind at 200 ms.
// Measured on synthetic sequences (tests/vision/velocity_estimator_test.cpp): the Kalman filter's
// velocity error is several times smaller than eq. 34's at 166 Hz (noise) and at 5 Hz (lag), so
// it is the default.
//
// Times are exposure times (the middle of the exposure, Frame::t); at(t) predicts forward to any
// later time, e.g. over the camera's latency to the controller's sample. Allocation-free.
#include <Eigen/Core>
#include <array>
#include <memory>
#include <string>

#include "armop/model/types.hpp"

namespace armop::vision {

/// Joint angles and velocities at time t [rad, rad/s, s].
struct JointRates {
  double t = 0;
  Vec2 q = Vec2::Zero();
  Vec2 qd = Vec2::Zero();
  bool valid = false;  ///< false until enough measurements for a velocity (two)
};

class VelocityEstimator {
 public:
  virtual ~VelocityEstimator() = default;
  /// One measurement of the angles q at exposure time t [s]; t increases from call to call
  /// (a frame not later than the last one is ignored).
  virtual void update(double t, const Vec2& q) = 0;
  /// The estimate extrapolated to time t (>= the last measurement's; earlier times give the
  /// estimate at the last measurement).
  virtual JointRates at(double t) const = 0;
  virtual void reset() = 0;
  virtual const char* name() const = 0;
};

/// Eq. 34: backward differences of the last two measurements; at(t) extrapolates linearly.
class DifferenceVelocity final : public VelocityEstimator {
 public:
  void update(double t, const Vec2& q) override;
  JointRates at(double t) const override;
  void reset() override { count_ = 0; }
  const char* name() const override { return "differences"; }

 private:
  int count_ = 0;
  double t_ = 0;
  Vec2 q_ = Vec2::Zero(), qd_ = Vec2::Zero();
};

struct KalmanVelocityConfig {
  double angle_noise = 3e-4;      ///< standard deviation of a camera angle [rad] (about 0.02 deg)
  double jerk_density = 400.0;    ///< white jerk spectral density [(rad/s^3)^2 / Hz]
  double initial_velocity = 2.6;  ///< standard deviation before the first velocity [rad/s]
  double initial_acceleration = 8.0;  ///< [rad/s^2]
};

/// Constant-acceleration Kalman filter per joint, state [q, qd, qdd], measurement q.
class KalmanVelocity final : public VelocityEstimator {
 public:
  explicit KalmanVelocity(const KalmanVelocityConfig& cfg = {});
  void update(double t, const Vec2& q) override;
  JointRates at(double t) const override;
  void reset() override { count_ = 0; }
  const char* name() const override { return "kalman"; }

 private:
  KalmanVelocityConfig cfg_;
  int count_ = 0;
  double t_ = 0;
  std::array<Eigen::Vector3d, 2> x_{};
  std::array<Eigen::Matrix3d, 2> P_{};
};

enum class VelocityMethod { Differences, Kalman };

/// "differences" | "kalman"; throws armop::Error (InvalidRequest, field "velocity") otherwise.
VelocityMethod velocity_method_from_string(const std::string& name);
std::unique_ptr<VelocityEstimator> make_velocity_estimator(VelocityMethod method,
                                                           const KalmanVelocityConfig& cfg = {});

}  // namespace armop::vision
