// The C2 spline fitted to a time-optimal profile: limits checked densely by an independent
// evaluation (every 0.5 ms, eq. 12 with the model), passes its knots, rests at the ends, and stays
// close to the profile it follows.
#include "armop/planner/profile_spline.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "armop/model/dynamics.hpp"

namespace armop::planner {
namespace {

// A curved joint path: q(s) = (a + 1.2 s, b + 0.6 sin(3 s)), s in [0, 1.5].
JointPathSamples curved_path(std::size_t n) {
  JointPathSamples p;
  for (std::size_t i = 0; i <= n; ++i) {
    const double s = 1.5 * static_cast<double>(i) / static_cast<double>(n);
    p.s.push_back(s);
    p.q.push_back(Vec2(-0.4 + 1.2 * s, 1.0 + 0.6 * std::sin(3.0 * s)));
    p.dq.push_back(Vec2(1.2, 1.8 * std::cos(3.0 * s)));
    p.ddq.push_back(Vec2(0.0, -5.4 * std::sin(3.0 * s)));
  }
  return p;
}

struct DenseUse {
  double qd = 0.0, qdd = 0.0, current = 0.0;
};
DenseUse dense_use(const JointSpline& spline, const PathLimits& l) {
  DenseUse use;
  Vec2 q, qd, qdd;
  for (double t = 0.0; t <= spline.duration() + 1e-12; t += 5e-4) {
    spline.evaluate(t, q, qd, qdd);
    use.qd = std::max(use.qd, qd.cwiseAbs().cwiseQuotient(l.qd_max).maxCoeff());
    use.qdd = std::max(use.qdd, qdd.cwiseAbs().cwiseQuotient(l.qdd_max).maxCoeff());
    if (l.model != nullptr) {
      const Vec2 u = inverse_dynamics(*l.model, q, qd, qdd);
      use.current = std::max(
          use.current, u.cwiseAbs().cwiseQuotient(l.current_headroom * l.model->u_max).maxCoeff());
    }
  }
  return use;
}

TEST(ProfileSpline, KeepsEveryLimitByADenseIndependentCheckAndStaysNearTheProfile) {
  const RobotParams model;
  for (const double headroom : {0.8, 0.6}) {
    PathLimits l;
    l.model = &model;
    l.current_headroom = headroom;
    const JointPathSamples path = curved_path(1500);
    const ProfileSpline fit = fit_profile_spline(path, l);
    const DenseUse use = dense_use(fit.spline, l);
    EXPECT_LE(use.qd, 1.0 + 1e-9) << headroom;
    EXPECT_LE(use.qdd, 1.0 + 1e-9) << headroom;
    EXPECT_LE(use.current, 1.0 + 1e-3) << headroom;  // sampled every 0.5 ms vs 2 ms inside
    // Some limit is reached: the spline is near time-optimal, not slowed down wholesale.
    EXPECT_GT(std::max({use.qd, use.qdd, use.current}), 0.97) << headroom;
    EXPECT_GE(fit.spline.duration(), fit.optimal_duration * (1.0 - 1e-9)) << headroom;
    EXPECT_LE(fit.spline.duration(), fit.optimal_duration * 1.10) << headroom;
    // Passes through the path at its knots, at rest at both ends.
    Vec2 q, qd, qdd;
    const auto& times = fit.spline.waypoint_times();
    ASSERT_EQ(times.size(), fit.knots.size());
    for (std::size_t k = 0; k < fit.knots.size(); ++k) {
      fit.spline.evaluate(times[k], q, qd, qdd);
      ASSERT_LT((q - path.q[fit.knots[k]]).norm(), 1e-9) << k;
    }
    fit.spline.evaluate(0.0, q, qd, qdd);
    EXPECT_LT(qd.norm() + qdd.norm(), 1e-12);
    fit.spline.evaluate(fit.spline.duration(), q, qd, qdd);
    EXPECT_LT(qd.norm() + qdd.norm(), 1e-9);
  }
}

TEST(ProfileSpline, WithoutReTimingTheFitOvershootsAndOnlyTheUniformStretchSavesIt) {
  // The reason the local re-timing exists: the raw fit starts at full acceleration from rest,
  // which a C2 spline with zero end acceleration can only reach by overshooting about twice.
  PathLimits l;
  const JointPathSamples path = curved_path(1500);
  ProfileSplineOptions none;
  none.max_retiming_rounds = 0;
  const ProfileSpline raw = fit_profile_spline(path, l, none);
  const ProfileSpline retimed = fit_profile_spline(path, l);
  EXPECT_GT(raw.uniform_stretch, 1.2);
  EXPECT_LT(retimed.spline.duration(), raw.spline.duration());
  EXPECT_LE(dense_use(raw.spline, l).qdd, 1.0 + 1e-9);  // still safe, only slower
}

}  // namespace
}  // namespace armop::planner
