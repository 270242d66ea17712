// Which velocity estimator, measured: eq. 34's differences against the constant-acceleration
// Kalman filter on seeded synthetic angle sequences (a smooth motion at the arm's limits plus
// camera-like angle noise), at the camera's rate and at the paper's 200 ms.
#include "armop/vision/velocity_estimator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "armop/model/error.hpp"

namespace armop::vision {
namespace {

// Two joints moving near the planner's limits: |qd| up to ~1.8 rad/s, |qdd| up to ~4 rad/s^2.
Vec2 motion(double t) { return Vec2(0.8 * std::sin(2.2 * t), -0.6 * std::cos(2.5 * t + 0.3)); }
Vec2 motion_rate(double t) {
  return Vec2(0.8 * 2.2 * std::cos(2.2 * t), 0.6 * 2.5 * std::sin(2.5 * t + 0.3));
}

struct Errors {
  double at_frame = 0;    ///< RMS velocity error at the frames' times [rad/s]
  double after_lag = 0;   ///< RMS velocity error predicted 5 ms past the frame [rad/s]
  double angle_lag = 0;   ///< RMS angle error predicted 5 ms past the frame [rad]
};

Errors run(VelocityEstimator& e, double period, double noise, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, noise);
  std::uniform_real_distribution<double> jitter(-0.05 * period, 0.05 * period);
  double sv = 0, sl = 0, sq = 0;
  int count = 0;
  for (int k = 0; k * period < 20.0; ++k) {
    const double t = k * period + jitter(rng);  // exposure times are not exactly periodic
    e.update(t, motion(t) + Vec2(n(rng), n(rng)));
    if (t < 1.0) continue;  // both have settled
    const JointRates now = e.at(t), later = e.at(t + 0.005);
    EXPECT_TRUE(now.valid);
    sv += (now.qd - motion_rate(t)).squaredNorm() / 2;
    sl += (later.qd - motion_rate(t + 0.005)).squaredNorm() / 2;
    sq += (later.q - motion(t + 0.005)).squaredNorm() / 2;
    ++count;
  }
  return {std::sqrt(sv / count), std::sqrt(sl / count), std::sqrt(sq / count)};
}

void compare(double period, double noise) {
  DifferenceVelocity diff;
  KalmanVelocity kalman;
  const Errors d = run(diff, period, noise, 5), k = run(kalman, period, noise, 5);
  std::printf("period %.4f s, angle noise %.1e rad: velocity RMS differences %.4f, kalman %.4f "
              "rad/s; 5 ms ahead: differences %.4f / %.2e rad, kalman %.4f / %.2e rad\n",
              period, noise, d.at_frame, k.at_frame, d.after_lag, d.angle_lag, k.after_lag,
              k.angle_lag);
  EXPECT_LT(k.at_frame, 0.5 * d.at_frame);
  EXPECT_LT(k.after_lag, 0.5 * d.after_lag);
  EXPECT_LT(k.angle_lag, d.angle_lag);
}

TEST(VelocityEstimator, KalmanBeatsDifferencesAtCameraRate) { compare(1.0 / 166.0, 3e-4); }
TEST(VelocityEstimator, KalmanBeatsDifferencesAt200ms) { compare(0.2, 3e-4); }

TEST(VelocityEstimator, DifferencesAreEq34) {
  DifferenceVelocity d;
  d.update(1.0, Vec2(0.1, 0.2));
  EXPECT_FALSE(d.at(1.0).valid);
  d.update(1.2, Vec2(0.15, 0.1));
  const JointRates r = d.at(1.2);
  ASSERT_TRUE(r.valid);
  EXPECT_NEAR(r.qd[0], 0.25, 1e-12);
  EXPECT_NEAR(r.qd[1], -0.5, 1e-12);
  EXPECT_NEAR(d.at(1.3).q[0], 0.15 + 0.025, 1e-12);
  d.update(1.1, Vec2(9, 9));  // not later than the last frame: ignored
  EXPECT_NEAR(d.at(1.2).q[0], 0.15, 1e-15);
}

TEST(VelocityEstimator, KalmanFollowsAConstantAccelerationExactly) {
  KalmanVelocity k;
  for (int i = 0; i <= 200; ++i) {
    const double t = i * 0.01;
    k.update(t, Vec2(0.5 * 2.0 * t * t, -1.0 * t));
  }
  const JointRates r = k.at(2.0);
  EXPECT_NEAR(r.qd[0], 4.0, 1e-3);
  EXPECT_NEAR(r.qd[1], -1.0, 1e-3);
}

TEST(VelocityEstimator, MethodsByName) {
  EXPECT_STREQ(make_velocity_estimator(velocity_method_from_string("kalman"))->name(), "kalman");
  EXPECT_STREQ(make_velocity_estimator(velocity_method_from_string("differences"))->name(),
               "differences");
  EXPECT_THROW(velocity_method_from_string("magic"), Error);
}

}  // namespace
}  // namespace armop::vision
