// TOPP-RA (time_optimal_profile) against closed forms, a brute-force search over small grids, and
// its own constraints checked point by point with the model's inverse dynamics.
#include "armop/planner/path_parameterization.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"
#include "expect_error.hpp"
#include "path_limits_reference.hpp"

namespace armop::planner {
namespace {

// A straight joint-space path q(s) = a + s (b - a), s in [0, 1], on n + 1 grid points.
JointPathSamples joint_line(const Vec2& a, const Vec2& b, std::size_t n) {
  JointPathSamples p;
  for (std::size_t i = 0; i <= n; ++i) {
    const double s = static_cast<double>(i) / static_cast<double>(n);
    p.s.push_back(s);
    p.q.push_back(a + s * (b - a));
    p.dq.push_back(b - a);
    p.ddq.push_back(Vec2::Zero());
  }
  return p;
}

// Rest-to-rest minimum time of a double integrator over distance d with |v| <= v, |a| <= a:
// bang-bang (triangle) when the peak speed stays below v, else bang-coast-bang.
double bang_coast_bang(double d, double v, double a) {
  if (d * a <= v * v) return 2.0 * std::sqrt(d / a);
  return d / v + v / a;
}

TEST(PathParameterization, SingleJointBangCoastBangMatchesTheClosedForm) {
  PathLimits limits;
  limits.qd_max = Vec2(2.0, 2.0);
  limits.qdd_max = Vec2(4.0, 4.0);
  for (const double d : {0.3, 1.0, 3.0}) {  // triangle, triangle at the edge, coast
    const TimeOptimalProfile profile =
        time_optimal_profile(joint_line(Vec2(0.2, -0.4), Vec2(0.2 + d, -0.4), 2000), limits);
    EXPECT_NEAR(profile.duration(), bang_coast_bang(d, 2.0, 4.0), 1e-3 * profile.duration()) << d;
    EXPECT_EQ(profile.sd2.front(), 0.0);
    EXPECT_EQ(profile.sd2.back(), 0.0);
  }
}

TEST(PathParameterization, StraightLineInJointSpaceMatchesTheClosedFormOfItsSlowerJoint) {
  PathLimits limits;
  limits.qd_max = Vec2(2.618, 1.2);
  limits.qdd_max = Vec2(4.0, 6.0);
  const Vec2 a(-0.5, 0.3), b(1.7, -0.9);
  const Vec2 d = (b - a).cwiseAbs();
  // In s the limits are the tightest of the joints': sdot <= qd_max_j / |dq_j|, sddot likewise.
  const double v = std::min(limits.qd_max(0) / d(0), limits.qd_max(1) / d(1));
  const double acc = std::min(limits.qdd_max(0) / d(0), limits.qdd_max(1) / d(1));
  const TimeOptimalProfile profile = time_optimal_profile(joint_line(a, b, 4000), limits);
  EXPECT_NEAR(profile.duration(), bang_coast_bang(1.0, v, acc), 1e-3 * profile.duration());
  // Which limit sets the pace: joint 2's velocity on the coast (1.2 / 1.2 < 2.618 / 2.2), for the
  // coast's share of the time, (1 - v^2 / a) / v out of the whole.
  const std::vector<double> share = active_shares(profile);
  EXPECT_NEAR(share[static_cast<std::size_t>(ActiveLimit::kVelocity2)],
              (1.0 - v * v / acc) / v / bang_coast_bang(1.0, v, acc), 2e-3);
  double sum = 0.0;
  for (double x : share) sum += x;
  EXPECT_NEAR(sum, 1.0, 1e-12);
}

// Admissible path accelerations at grid point i and x, evaluated independently of the planner.
using test::AdmissibleU;
AdmissibleU admissible(const JointPathSamples& p, std::size_t i, double x, const PathLimits& l) {
  return test::admissible_u(l.qd_max, l.qdd_max, l.model, l.current_headroom, p.q[i], p.dq[i],
                            p.ddq[i], x);
}

// A random curved path on a small grid: q, q', q'' from a random cubic in s.
JointPathSamples random_small_path(std::mt19937& rng, std::size_t points) {
  std::uniform_real_distribution<double> c(-1.0, 1.0), q0(-1.0, 1.0);
  const Vec2 a0(q0(rng), 0.8 + 0.5 * q0(rng)), a1(c(rng), c(rng)), a2(c(rng), c(rng)),
      a3(c(rng), c(rng));
  JointPathSamples p;
  for (std::size_t i = 0; i < points; ++i) {
    const double s = 0.2 * static_cast<double>(i) / static_cast<double>(points - 1);
    p.s.push_back(s);
    p.q.push_back(a0 + s * (a1 + s * (a2 + s * a3)));
    p.dq.push_back(a1 + s * (2.0 * a2 + 3.0 * s * a3));
    p.ddq.push_back(2.0 * a2 + 6.0 * s * a3);
  }
  return p;
}

// Brute force: the fastest sequence of x on a lattice (every transition admissible at its
// start), by dynamic programming over all lattice values at every grid point.
double brute_force_duration(const JointPathSamples& p, const PathLimits& l, int levels,
                            double x_top) {
  const std::size_t n = p.s.size();
  std::vector<double> best(levels + 1, 1e300), next(levels + 1);
  const auto x_of = [&](int k) { return x_top * k / levels; };
  best[0] = 0.0;  // rest at the start
  for (std::size_t i = 0; i + 1 < n; ++i) {
    std::fill(next.begin(), next.end(), 1e300);
    const double ds = p.s[i + 1] - p.s[i];
    for (int a = 0; a <= levels; ++a) {
      if (best[a] >= 1e300) continue;
      const AdmissibleU b = admissible(p, i, x_of(a), l);
      if (!(b.lo <= b.hi)) continue;
      for (int c = (i + 2 == n ? 0 : 0); c <= (i + 2 == n ? 0 : levels); ++c) {
        const double u = (x_of(c) - x_of(a)) / (2.0 * ds);
        if (u < b.lo - 1e-12 || u > b.hi + 1e-12) continue;
        const double v = std::sqrt(x_of(a)) + std::sqrt(x_of(c));
        if (!(v > 0.0)) continue;
        next[c] = std::min(next[c], best[a] + 2.0 * ds / v);
      }
    }
    std::swap(best, next);
  }
  return best[0];  // rest at the end
}

TEST(PathParameterization, NoLatticeTimingOfSmallGridsIsFasterByBruteForce) {
  std::mt19937 rng(7);
  const RobotParams model;
  int compared = 0;
  for (int n = 0; n < 40; ++n) {
    const JointPathSamples p = random_small_path(rng, 5);
    PathLimits l;
    if (n % 2 == 1) {
      l.model = &model;
      l.current_headroom = 0.8;
    }
    TimeOptimalProfile profile;
    try {
      profile = time_optimal_profile(p, l);
    } catch (const Error&) {
      continue;  // a random path may not be holdable within the current headroom
    }
    // TOPP-RA's own timing keeps every constraint at every grid point.
    for (std::size_t i = 0; i + 1 < p.s.size(); ++i) {
      const AdmissibleU b = admissible(p, i, profile.sd2[i], l);
      ASSERT_GE(profile.sdd[i], b.lo - 1e-9 * (1 + std::abs(b.lo))) << n << " " << i;
      ASSERT_LE(profile.sdd[i], b.hi + 1e-9 * (1 + std::abs(b.hi))) << n << " " << i;
    }
    double x_top = 0.0;
    for (double x : profile.sd2) x_top = std::max(x_top, x);
    const double brute = brute_force_duration(p, l, 600, 1.05 * x_top);
    ASSERT_LT(brute, 1e299) << n;
    EXPECT_GE(brute, profile.duration() * (1.0 - 1e-9)) << n;  // nothing beats it
    EXPECT_LE(brute, profile.duration() * 1.03) << n;           // and the lattice approaches it
    ++compared;
  }
  EXPECT_GT(compared, 25);
}

TEST(PathParameterization, TheCurrentHeadroomBindsAndIsKeptAtEveryGridPoint) {
  const RobotParams model;
  PathLimits l;
  l.qdd_max = Vec2(40.0, 40.0);  // loose, so that the current decides
  l.model = &model;
  l.current_headroom = 0.5;
  const JointPathSamples p = joint_line(Vec2(-0.6, 0.9), Vec2(0.8, 1.2), 3000);
  const TimeOptimalProfile profile = time_optimal_profile(p, l);
  const std::vector<double> share = active_shares(profile);
  EXPECT_GT(share[static_cast<std::size_t>(ActiveLimit::kCurrent1)], 0.2);
  double worst = 0.0;
  for (std::size_t i = 0; i + 1 < p.s.size(); ++i) {
    const Vec2 qd = p.dq[i] * std::sqrt(profile.sd2[i]);
    const Vec2 qdd = p.dq[i] * profile.sdd[i] + p.ddq[i] * profile.sd2[i];
    const Vec2 u = inverse_dynamics(model, p.q[i], qd, qdd);
    worst = std::max(worst, u.cwiseAbs().cwiseQuotient(0.5 * model.u_max).maxCoeff());
  }
  EXPECT_LE(worst, 1.0 + 1e-9);
  EXPECT_GT(worst, 0.999);  // it is the active limit, not a margin
}

TEST(PathParameterization, RestPointsAndLocalScalesAreHonoured) {
  PathLimits l;
  JointPathSamples p = joint_line(Vec2(0.0, 0.0), Vec2(2.0, 0.0), 2000);
  const double free_run = time_optimal_profile(p, l).duration();
  p.rest = {1000};
  const TimeOptimalProfile stop = time_optimal_profile(p, l);
  EXPECT_EQ(stop.sd2[1000], 0.0);
  // Two rest-to-rest moves of half the distance.
  EXPECT_NEAR(stop.duration(), 2.0 * bang_coast_bang(1.0, 2.618, 4.0), 2e-3);
  EXPECT_GT(stop.duration(), free_run);
  p.rest.clear();
  LimitScales scales;
  scales.acceleration.assign(p.s.size(), 0.25);
  scales.velocity.assign(p.s.size(), 0.5);
  EXPECT_NEAR(time_optimal_profile(p, l, &scales).duration(), bang_coast_bang(2.0, 1.309, 1.0),
              2e-3);
}

TEST(PathParameterization, BadInputIsRefused) {
  PathLimits l;
  JointPathSamples p = joint_line(Vec2(0, 0), Vec2(1, 0), 10);
  p.s[3] = p.s[2];
  EXPECT_ERROR((void)time_optimal_profile(p, l), ErrorKind::InvalidRequest, "path");
  p = joint_line(Vec2(0, 0), Vec2(1, 0), 10);
  l.qdd_max(1) = 0.0;
  EXPECT_ERROR((void)time_optimal_profile(p, l), ErrorKind::InvalidRequest, "limits");
  // The arm cannot hold itself horizontal on 1 % of its current: refused with the reason.
  const RobotParams model;
  PathLimits weak;
  weak.model = &model;
  weak.current_headroom = 0.01;
  try {
    (void)time_optimal_profile(joint_line(Vec2(1.5, 0.1), Vec2(1.6, 0.1), 10), weak);
    FAIL() << "expected an Infeasible error";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Infeasible);
    EXPECT_NE(std::string(e.what()).find("hold still"), std::string::npos) << e.what();
  }
}

// Finite-difference derivatives of joint points recover an exact parabola on a non-uniform grid.
TEST(PathParameterization, JointPathFromPointsIsExactForQuadratics) {
  std::vector<double> s{0.0, 0.1, 0.25, 0.3, 0.6, 0.65, 1.0};
  std::vector<Vec2> q;
  for (double x : s) q.push_back(Vec2(1.0 + 2.0 * x - 3.0 * x * x, 0.5 * x * x));
  const JointPathSamples p = joint_path_from_points(s, q);
  for (std::size_t i = 0; i < s.size(); ++i) {
    EXPECT_NEAR(p.dq[i](0), 2.0 - 6.0 * s[i], 1e-12) << i;
    EXPECT_NEAR(p.dq[i](1), s[i], 1e-12) << i;
    EXPECT_NEAR(p.ddq[i](0), -6.0, 1e-10) << i;
    EXPECT_NEAR(p.ddq[i](1), 1.0, 1e-10) << i;
  }
}

}  // namespace
}  // namespace armop::planner
