#include "armop/control/estimator.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"

namespace armop::control {

void EstimatorConfig::validate() const {
  auto bad = [](const char* name, double v, const char* expect) {
    std::ostringstream os;
    os << "control.estimator." << name << ": expected " << expect << ", got " << v;
    throw Error(ErrorKind::InvalidRequest, name, os.str());
  };
  auto positive = [&](const char* name, double v) {
    if (!(v > 0.0) || !std::isfinite(v)) bad(name, v, "a finite value > 0");
  };
  positive("position_noise", position_noise);
  positive("velocity_noise", velocity_noise);
  positive("acceleration_noise", acceleration_noise);
  if (disturbance) positive("disturbance_noise", disturbance_noise);
  if (disturbance) positive("initial_disturbance", initial_disturbance);
  if (!(max_substep > 0.0) || max_substep > 0.05)
    bad("max_substep", max_substep, "0 < h <= 0.05 s");
}

StateEstimator::StateEstimator(const RobotParams& model, double dt, const EstimatorConfig& cfg)
    : model_(model), dt_(dt), cfg_(cfg) {
  if (!(dt > 0.0) || !std::isfinite(dt)) {
    throw Error(ErrorKind::InvalidRequest, "dt",
                "StateEstimator: expected dt > 0 s, got " + std::to_string(dt));
  }
  cfg_.validate();
  substeps_ = static_cast<int>(std::ceil(dt / cfg_.max_substep - 1e-9));
  // White acceleration noise integrated exactly over one sample gives, per joint, the covariance
  // sa^2 [dt^3/3 dt^2/2; dt^2/2 dt] of (q, qd).
  const double sa2 = cfg_.acceleration_noise * cfg_.acceleration_noise;
  for (int i = 0; i < 2; ++i) {
    Qd_(i, i) = sa2 * dt * dt * dt / 3.0;
    Qd_(i, i + 2) = Qd_(i + 2, i) = sa2 * dt * dt / 2.0;
    Qd_(i + 2, i + 2) = sa2 * dt;
    Qd_(4 + i, 4 + i) =
        cfg_.disturbance ? cfg_.disturbance_noise * cfg_.disturbance_noise * dt : 0.0;
  }
  Rm_.setZero();
  Rm_.diagonal() << cfg_.position_noise * cfg_.position_noise,
      cfg_.position_noise * cfg_.position_noise, cfg_.velocity_noise * cfg_.velocity_noise,
      cfg_.velocity_noise * cfg_.velocity_noise;
  reset(Vec4::Zero());
}

void StateEstimator::reset(const Vec4& x0) {
  x_ = x0;
  d_.setZero();
  P_.setZero();
  P_.topLeftCorner<4, 4>() = Rm_;
  // A disturbance of the order of the feed-forward currents is plausible before any evidence.
  if (cfg_.disturbance) {
    P_.bottomRightCorner<2, 2>() =
        Mat2::Identity() * (cfg_.initial_disturbance * cfg_.initial_disturbance);
  }
}

void StateEstimator::predict(const Vec2& u, const Mat4& A_d, const Mat42& B_d) {
  const Vec2 u_eff = cfg_.disturbance ? Vec2(u + d_) : u;
  propagate_mean(u_eff, dt_, substeps_);
  propagate_covariance(A_d, B_d, 1.0);
}

void StateEstimator::predict(const Vec2& u, const Mat4& A_d, const Mat42& B_d, double h) {
  if (std::abs(h - dt_) <= 1e-9 * dt_) {
    predict(u, A_d, B_d);
    return;
  }
  if (!(h > 0.0)) return;  // a repeated or out-of-order stamp: nothing has passed
  const Vec2 u_eff = cfg_.disturbance ? Vec2(u + d_) : u;
  propagate_mean(u_eff, h, std::max(1, static_cast<int>(std::ceil(h / cfg_.max_substep - 1e-9))));
  propagate_covariance(A_d, B_d, h / dt_);
}

void StateEstimator::propagate_mean(const Vec2& u_eff, double span, int substeps) {
  rk4(x_, u_eff, span, substeps);
}

void StateEstimator::rk4(Vec4& x, const Vec2& u_eff, double span, int substeps) const {
  const double h = span / substeps;
  for (int i = 0; i < substeps; ++i) {
    const Vec4 k1 = state_derivative(model_, x, u_eff);
    const Vec4 k2 = state_derivative(model_, x + 0.5 * h * k1, u_eff);
    const Vec4 k3 = state_derivative(model_, x + 0.5 * h * k2, u_eff);
    const Vec4 k4 = state_derivative(model_, x + h * k3, u_eff);
    x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
}

void StateEstimator::integrate(Vec4& x, const Vec2& u, double h) const {
  if (!(h > 0.0)) return;
  const Vec2 u_eff = cfg_.disturbance ? Vec2(u + d_) : u;
  rk4(x, u_eff, h, std::max(1, static_cast<int>(std::ceil(h / cfg_.max_substep - 1e-9))));
}

void StateEstimator::propagate_covariance(const Mat4& A_d, const Mat42& B_d, double scale) {
  // Jacobian of [x; d] -> [x+; d+]: [A_d B_d; 0 I] (d acts through the input matrix). Off the
  // nominal period, A_d ~ I + A h and B_d ~ B h are scaled to first order, as is the noise.
  Mat6 Phi = Mat6::Identity();
  if (scale == 1.0) {
    Phi.topLeftCorner<4, 4>() = A_d;
    if (cfg_.disturbance) Phi.topRightCorner<4, 2>() = B_d;
  } else {
    Phi.topLeftCorner<4, 4>() = Mat4::Identity() + (A_d - Mat4::Identity()) * scale;
    if (cfg_.disturbance) Phi.topRightCorner<4, 2>() = B_d * scale;
  }
  const Mat6 P = P_;
  P_.noalias() = Phi * P * Phi.transpose();
  if (scale == 1.0) {
    P_ += Qd_;
  } else {
    P_ += Qd_ * scale;
  }
}

void StateEstimator::update(const JointState& meas) {
  Vec4 y;
  y << meas.q, meas.qd;
  const Vec4 innovation = y - x_;
  // Measurement matrix [I4 0]: S = P_xx + R, K = P[:, x] S^-1.
  const Mat4 S = P_.topLeftCorner<4, 4>() + Rm_;
  const Eigen::LLT<Mat4> llt(S);
  const Eigen::Matrix<double, 6, 4> PHt = P_.leftCols<4>();
  const Eigen::Matrix<double, 6, 4> K = llt.solve(PHt.transpose()).transpose();
  const Vec6 correction = K * innovation;
  x_ += correction.head<4>();
  if (cfg_.disturbance) d_ += correction.tail<2>();
  // Joseph form keeps P symmetric positive semidefinite under rounding.
  Mat6 IKH = Mat6::Identity();
  IKH.leftCols<4>() -= K;
  const Mat6 P = P_;
  P_.noalias() = IKH * P * IKH.transpose();
  P_.noalias() += K * Rm_ * K.transpose();
}

}  // namespace armop::control
