#include "armop/vision/velocity_estimator.hpp"

#include <string>

#include "armop/model/error.hpp"

namespace armop::vision {

void DifferenceVelocity::update(double t, const Vec2& q) {
  if (count_ > 0 && !(t > t_)) return;
  if (count_ > 0) qd_ = (q - q_) / (t - t_);
  t_ = t;
  q_ = q;
  if (count_ < 2) ++count_;
}

JointRates DifferenceVelocity::at(double t) const {
  JointRates r;
  if (count_ == 0) return r;
  r.t = t > t_ ? t : t_;
  r.valid = count_ >= 2;
  r.qd = r.valid ? qd_ : Vec2::Zero();
  r.q = q_ + r.qd * (r.t - t_);
  return r;
}

KalmanVelocity::KalmanVelocity(const KalmanVelocityConfig& cfg) : cfg_(cfg) {}

namespace {

Eigen::Matrix3d transition(double h) {
  Eigen::Matrix3d F;
  F << 1, h, 0.5 * h * h, 0, 1, h, 0, 0, 1;
  return F;
}

}  // namespace

void KalmanVelocity::update(double t, const Vec2& q) {
  if (count_ == 0) {
    for (int j = 0; j < 2; ++j) {
      x_[j] = Eigen::Vector3d(q[j], 0, 0);
      P_[j] = Eigen::Vector3d(cfg_.angle_noise * cfg_.angle_noise,
                              cfg_.initial_velocity * cfg_.initial_velocity,
                              cfg_.initial_acceleration * cfg_.initial_acceleration)
                  .asDiagonal();
    }
    t_ = t;
    count_ = 1;
    return;
  }
  if (!(t > t_)) return;
  const double h = t - t_;
  const Eigen::Matrix3d F = transition(h);
  // Discretised white jerk of density s (Bar-Shalom's continuous Wiener process acceleration).
  const double s = cfg_.jerk_density, h2 = h * h, h3 = h2 * h, h4 = h3 * h, h5 = h4 * h;
  Eigen::Matrix3d Q;
  Q << h5 / 20, h4 / 8, h3 / 6, h4 / 8, h3 / 3, h2 / 2, h3 / 6, h2 / 2, h;
  Q *= s;
  const double r = cfg_.angle_noise * cfg_.angle_noise;
  for (int j = 0; j < 2; ++j) {
    Eigen::Vector3d x = F * x_[j];
    Eigen::Matrix3d P = F * P_[j] * F.transpose() + Q;
    const double innovation = q[j] - x[0];
    const double S = P(0, 0) + r;
    const Eigen::Vector3d K = P.col(0) / S;
    x += K * innovation;
    // Joseph-free form is fine here: K is the optimal gain and P stays symmetric by construction.
    P -= K * P.row(0);
    P = 0.5 * (P + P.transpose()).eval();
    x_[j] = x;
    P_[j] = P;
  }
  t_ = t;
  if (count_ < 2) ++count_;
}

JointRates KalmanVelocity::at(double t) const {
  JointRates r;
  if (count_ == 0) return r;
  r.t = t > t_ ? t : t_;
  const Eigen::Matrix3d F = transition(r.t - t_);
  for (int j = 0; j < 2; ++j) {
    const Eigen::Vector3d x = F * x_[j];
    r.q[j] = x[0];
    r.qd[j] = x[1];
  }
  r.valid = count_ >= 2;
  return r;
}

VelocityMethod velocity_method_from_string(const std::string& name) {
  if (name == "differences") return VelocityMethod::Differences;
  if (name == "kalman") return VelocityMethod::Kalman;
  throw Error(ErrorKind::InvalidRequest, "velocity",
              "expected 'differences' or 'kalman', got '" + name + "'");
}

std::unique_ptr<VelocityEstimator> make_velocity_estimator(VelocityMethod method,
                                                           const KalmanVelocityConfig& cfg) {
  if (method == VelocityMethod::Differences) return std::make_unique<DifferenceVelocity>();
  return std::make_unique<KalmanVelocity>(cfg);
}

}  // namespace armop::vision
