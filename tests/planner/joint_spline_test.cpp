#include "armop/planner/joint_spline.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "armop/model/error.hpp"

namespace armop::planner {
namespace {

using Path = std::vector<Eigen::Vector2d>;

JointLimits product_limits() { return JointLimits{{2.618, 2.618}, {4.0, 4.0}}; }

// Position, velocity and acceleration of one piece at local time tau, straight from the
// coefficients, so that knot continuity is checked without going through evaluate().
struct State {
  Eigen::Vector2d q, qd, qdd;
};
State piece_state(const CubicPiece& piece, double tau) {
  const auto& c = piece.coeffs;
  State s;
  s.q = c.col(0) + c.col(1) * tau + c.col(2) * tau * tau + c.col(3) * tau * tau * tau;
  s.qd = c.col(1) + 2.0 * c.col(2) * tau + 3.0 * c.col(3) * tau * tau;
  s.qdd = 2.0 * c.col(2) + 6.0 * c.col(3) * tau;
  return s;
}

// Independent of limit_usage(): the largest |qd_i| / qd_max_i and |qdd_i| / qdd_max_i found by
// sampling every piece densely through evaluate().
struct Sampled {
  double qd_ratio = 0.0;
  double qdd_ratio = 0.0;
  bool finite = true;
};
Sampled sample_limits(const JointSpline& spline, const JointLimits& limits, int per_piece = 64) {
  Sampled out;
  Eigen::Vector2d q, qd, qdd;
  const auto& knots = spline.knot_times();
  for (std::size_t p = 0; p + 1 < knots.size(); ++p) {
    for (int s = 0; s <= per_piece; ++s) {
      const double t = knots[p] + (knots[p + 1] - knots[p]) * s / per_piece;
      spline.evaluate(t, q, qd, qdd);
      out.finite = out.finite && q.allFinite() && qd.allFinite() && qdd.allFinite();
      out.qd_ratio = std::max(out.qd_ratio, qd.cwiseAbs().cwiseQuotient(limits.qd_max).maxCoeff());
      out.qdd_ratio =
          std::max(out.qdd_ratio, qdd.cwiseAbs().cwiseQuotient(limits.qdd_max).maxCoeff());
    }
  }
  return out;
}

void expect_passes_through(const JointSpline& spline, const Path& waypoints, double tol) {
  ASSERT_EQ(spline.waypoint_times().size(), waypoints.size());
  Eigen::Vector2d q, qd, qdd;
  for (std::size_t j = 0; j < waypoints.size(); ++j) {
    spline.evaluate(spline.waypoint_times()[j], q, qd, qdd);
    EXPECT_LE((q - waypoints[j]).cwiseAbs().maxCoeff(), tol) << "waypoint " << j;
  }
}

void expect_rest_at_ends(const JointSpline& spline, double tol) {
  Eigen::Vector2d q, qd, qdd;
  for (const double t : {0.0, spline.duration()}) {
    spline.evaluate(t, q, qd, qdd);
    EXPECT_LE(qd.cwiseAbs().maxCoeff(), tol) << "t = " << t;
    EXPECT_LE(qdd.cwiseAbs().maxCoeff(), tol) << "t = " << t;
  }
}

// The message of the armop::Error `f` throws (bad waypoints or limits, or the operator's timing
// options).
template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "<nothing thrown>";
}

// The armop::Error that `f` throws.
template <typename F>
Error typed_error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e;
  }
  ADD_FAILURE() << "expected an armop::Error";
  return Error(ErrorKind::InvalidInput, "", "");
}

// ---------------------------------------------------------------------------------------------
// Interpolation for given durations.

TEST(JointSplineInterpolation, PassesThroughWaypointsAndIsC2AtEveryKnot) {
  const Path w{{0.0, 1.0}, {0.7, 0.2}, {0.1, -0.5}, {0.1, 0.4}, {-0.3, 0.4}};
  const JointSpline s = build_joint_spline(w, {0.9, 0.4, 1.3, 0.6});
  ASSERT_EQ(s.knot_times().size(), w.size() + 2);  // L + 1 pieces: two extra free knots
  EXPECT_NEAR(s.duration(), 3.2, 1e-12);
  expect_passes_through(s, w, 1e-12);
  const auto& pieces = s.pieces();
  for (std::size_t p = 0; p + 1 < pieces.size(); ++p) {
    const State left = piece_state(pieces[p], pieces[p].duration);
    const State right = piece_state(pieces[p + 1], 0.0);
    EXPECT_LE((left.q - right.q).cwiseAbs().maxCoeff(), 1e-12) << "knot " << p + 1;
    EXPECT_LE((left.qd - right.qd).cwiseAbs().maxCoeff(), 1e-11) << "knot " << p + 1;
    EXPECT_LE((left.qdd - right.qdd).cwiseAbs().maxCoeff(), 1e-10) << "knot " << p + 1;
  }
  expect_rest_at_ends(s, 1e-12);
}

// Independent check: for two waypoints the three equal pieces have the closed form
// q(T/3) = D/6, peak |qdd| = 9 D / T^2 at T/3 and peak |qd| = 9 D / (4 T) at T/2 (derived by hand
// from the moment equations with M_1 = D / h^2, h = T / 3).
TEST(JointSplineInterpolation, TwoPointsMatchHandDerivedClosedForm) {
  const Path w{{0.0, 0.0}, {1.5, -0.6}};
  const double t_total = 2.4;
  const JointSpline s = build_joint_spline(w, {t_total});
  const Eigen::Vector2d d = w[1] - w[0];
  Eigen::Vector2d q, qd, qdd;
  s.evaluate(t_total / 3.0, q, qd, qdd);
  EXPECT_LE((q - d / 6.0).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((qdd - 9.0 * d / (t_total * t_total)).cwiseAbs().maxCoeff(), 1e-12);
  s.evaluate(t_total / 2.0, q, qd, qdd);
  EXPECT_LE((q - d / 2.0).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((qd - 9.0 * d / (4.0 * t_total)).cwiseAbs().maxCoeff(), 1e-12);
  expect_rest_at_ends(s, 1e-12);
}

TEST(JointSplineInterpolation, EvaluateClampsOutsideTheTimeRange) {
  const Path w{{0.2, 0.1}, {1.0, -1.0}, {0.5, 0.0}};
  const JointSpline s = build_joint_spline(w, {1.0, 1.0});
  Eigen::Vector2d q, qd, qdd;
  s.evaluate(-5.0, q, qd, qdd);
  EXPECT_EQ(q, w.front());
  EXPECT_LE(qd.cwiseAbs().maxCoeff(), 1e-12);
  s.evaluate(s.duration() + 5.0, q, qd, qdd);
  EXPECT_LE((q - w.back()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE(qd.cwiseAbs().maxCoeff(), 1e-12);
}

TEST(JointSplineInterpolation, LimitUsageMatchesDenseSampling) {
  const Path w{{0.0, 0.0}, {1.0, 0.3}, {0.2, 0.9}, {1.4, -0.2}};
  const JointSpline s = build_joint_spline(w, {0.8, 0.5, 1.1});
  const JointLimits lim = product_limits();
  const LimitUsage exact = limit_usage(s, lim);
  const Sampled dense = sample_limits(s, lim, 4000);
  // Sampling can only miss the peak, never exceed it.
  EXPECT_LE(dense.qd_ratio, exact.qd_ratio.maxCoeff() * (1 + 1e-12));
  EXPECT_GE(dense.qd_ratio, exact.qd_ratio.maxCoeff() * (1 - 1e-5));
  EXPECT_NEAR(dense.qdd_ratio, exact.qdd_ratio.maxCoeff(), 1e-12);
}

TEST(JointSplineInterpolation, RejectsBadInputWithExpectedAndActual) {
  EXPECT_NE(error_of([] {
              build_joint_spline({{0, 0}}, {});
            }).find("at least 2 waypoints, got 1"),
            std::string::npos);
  EXPECT_NE(error_of([] {
              build_joint_spline({{0, 0}, {1, 1}}, {1.0, 2.0});
            }).find("expected 1 segment durations"),
            std::string::npos);
  EXPECT_NE(error_of([] {
              build_joint_spline({{0, 0}, {1, 1}}, {0.0});
            }).find("got 0"),
            std::string::npos);
  EXPECT_NE(error_of([] {
              build_joint_spline({{0, 0}, {NAN, 1}}, {1.0});
            }).find("waypoint 1"),
            std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Time-optimal planning.

// Two waypoints leave only the overall scale free, so the optimum is the closed form above solved
// for T: T = max_i max(sqrt(9 D_i / qdd_max_i), 9 D_i / (4 qd_max_i)).
TEST(JointSplineTiming, TwoPointsAreExactlyTheClosedFormMinimum) {
  const JointLimits lim{{2.618, 1.0}, {4.0, 2.0}};
  for (const Eigen::Vector2d& d : {Eigen::Vector2d(0.3, 0.1), Eigen::Vector2d(-3.0, 0.5),
                                   Eigen::Vector2d(0.0, 2.0), Eigen::Vector2d(1.0, 0.0)}) {
    const JointSpline s =
        plan_time_optimal_spline({{0.5, 0.5}, Eigen::Vector2d(0.5, 0.5) + d}, lim);
    double expected = 0.0;
    for (int i = 0; i < 2; ++i) {
      const double di = std::abs(d(i));
      expected = std::max(
          {expected, std::sqrt(9.0 * di / lim.qdd_max(i)), 9.0 * di / (4.0 * lim.qd_max(i))});
    }
    EXPECT_NEAR(s.duration(), expected, 1e-12 * expected) << d.transpose();
  }
}

// Seeded random paths: reversals come from independent random steps, duplicates and a static
// joint are injected explicitly. Checked by dense sampling, independent of limit_usage().
TEST(JointSplineTiming, RandomPathsKeepLimitsRestAndWaypoints) {
  std::mt19937 rng(20240611);
  std::uniform_int_distribution<int> length(2, 12);
  std::uniform_real_distribution<double> step(-1.5, 1.5);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> limit(0.3, 5.0);
  for (int c = 0; c < 1000; ++c) {
    const JointLimits lim{{limit(rng), limit(rng)}, {limit(rng), limit(rng)}};
    const int n = length(rng);
    const int static_joint = unit(rng) < 0.15 ? static_cast<int>(unit(rng) * 2) : -1;
    Path w{{step(rng), step(rng)}};
    while (static_cast<int>(w.size()) < n) {
      Eigen::Vector2d next = w.back();
      if (unit(rng) > 0.15) next += Eigen::Vector2d(step(rng), step(rng)) * unit(rng);
      if (static_joint >= 0) next(static_joint) = w.front()(static_joint);
      w.push_back(next);
    }
    if (std::all_of(w.begin(), w.end(), [&](const auto& p) { return p == w.front(); })) {
      w.back()(static_joint == 0 ? 1 : 0) += 0.1;
    }
    SCOPED_TRACE("case " + std::to_string(c) + ", L = " + std::to_string(w.size()));
    const JointSpline s = plan_time_optimal_spline(w, lim);
    ASSERT_GT(s.duration(), 0.0);
    for (const CubicPiece& piece : s.pieces()) ASSERT_GT(piece.duration, 0.0);
    const Sampled dense = sample_limits(s, lim);
    ASSERT_TRUE(dense.finite);
    EXPECT_LE(dense.qd_ratio, 1.0 + 1e-9);
    EXPECT_LE(dense.qdd_ratio, 1.0 + 1e-9);
    // Time-optimal: some limit is active (exactly, by the analytic check).
    EXPECT_NEAR(limit_usage(s, lim).max_ratio(), 1.0, 1e-9);
    expect_rest_at_ends(s, 1e-9);
    expect_passes_through(s, w, 1e-9);
    if (static_joint >= 0) {
      for (const CubicPiece& piece : s.pieces()) {
        EXPECT_EQ(piece.coeffs.row(static_joint).tail<3>().norm(), 0.0);
      }
    }
  }
}

// An independent brute force: random search plus a random local refinement over the segment
// durations, each candidate scaled to its limits from dense samples (both velocity ~ 1/s and
// acceleration ~ 1/s^2 of a uniform stretch are exact for these splines).
double brute_force_minimum(const Path& w, const JointLimits& lim, std::mt19937& rng) {
  const std::size_t segments = w.size() - 1;
  const auto feasible_total = [&](const std::vector<double>& t) {
    const Sampled d = sample_limits(build_joint_spline(w, t), lim, 48);
    double sum = 0.0;
    for (double x : t) sum += x;
    return sum * std::max(d.qd_ratio, std::sqrt(d.qdd_ratio));
  };
  std::uniform_real_distribution<double> pick(0.05, 1.0);
  std::normal_distribution<double> jitter(0.0, 1.0);
  std::vector<double> best_t(segments, 1.0);
  double best = feasible_total(best_t);
  std::vector<double> t(segments);
  const int draws = segments == 1 ? 1 : 1500;
  for (int k = 0; k < draws; ++k) {
    for (double& x : t) x = pick(rng);
    const double v = feasible_total(t);
    if (v < best) best = v, best_t = t;
  }
  for (double sigma : {0.1, 0.03, 0.01}) {
    for (int k = 0; k < 600; ++k) {
      t = best_t;
      for (double& x : t) x *= std::exp(sigma * jitter(rng));
      const double v = feasible_total(t);
      if (v < best) best = v, best_t = t;
    }
  }
  return best;
}

TEST(JointSplineTiming, WithinThreePercentOfBruteForceOnSmallPaths) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> coord(-2.0, 2.0);
  const JointLimits lim{{2.618, 1.5}, {4.0, 6.0}};
  for (int n : {2, 3, 4}) {
    for (int c = 0; c < 4; ++c) {
      Path w(n);
      for (auto& p : w) p = {coord(rng), coord(rng)};
      const double planned = plan_time_optimal_spline(w, lim).duration();
      const double brute = brute_force_minimum(w, lim, rng);
      EXPECT_LE(planned, 1.03 * brute) << "L = " << n << ", case " << c;
    }
  }
}

TEST(JointSplineTiming, TimeScaleStretchesDurationAndScalesLimitUse) {
  const Path w{{0.0, 0.0}, {1.0, 0.5}, {0.4, 1.2}, {1.1, -0.3}};
  const JointLimits lim = product_limits();
  const JointSpline fast = plan_time_optimal_spline(w, lim);
  const LimitUsage u1 = limit_usage(fast, lim);
  for (double scale : {1.0, 1.7, 4.0}) {
    SplineTimingOptions opt;
    opt.time_scale = scale;
    const JointSpline slow = plan_time_optimal_spline(w, lim, opt);
    EXPECT_NEAR(slow.duration(), scale * fast.duration(), 1e-12 * slow.duration());
    const LimitUsage us = limit_usage(slow, lim);
    EXPECT_LE((us.qd_ratio - u1.qd_ratio / scale).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LE((us.qdd_ratio - u1.qdd_ratio / (scale * scale)).cwiseAbs().maxCoeff(), 1e-9);
    expect_passes_through(slow, w, 1e-12);
  }
}

TEST(JointSplineTiming, ExplicitDurationIsMetOrRejectedWithTheMinimum) {
  const Path w{{0.0, 0.0}, {1.0, 0.5}, {0.4, 1.2}};
  const JointLimits lim = product_limits();
  const double minimum = plan_time_optimal_spline(w, lim).duration();
  SplineTimingOptions opt;
  opt.duration = minimum * 2.5;
  const JointSpline s = plan_time_optimal_spline(w, lim, opt);
  EXPECT_NEAR(s.duration(), *opt.duration, 1e-12 * *opt.duration);
  EXPECT_LE(limit_usage(s, lim).max_ratio(), 1.0 / 2.5 + 1e-9);
  opt.duration = minimum;
  EXPECT_NEAR(plan_time_optimal_spline(w, lim, opt).duration(), minimum, 1e-12 * minimum);
  opt.duration = 0.9 * minimum;
  const std::string msg = error_of([&] { plan_time_optimal_spline(w, lim, opt); });
  EXPECT_NE(msg.find("minimum feasible duration"), std::string::npos) << msg;
  const Error short_duration = typed_error_of([&] { plan_time_optimal_spline(w, lim, opt); });
  EXPECT_EQ(short_duration.kind(), ErrorKind::Infeasible);
  EXPECT_EQ(short_duration.field(), "duration");
  EXPECT_NE(msg.find(std::to_string(minimum).substr(0, 5)), std::string::npos) << msg;
}

TEST(JointSplineTiming, RejectsBadInputWithExpectedAndActual) {
  const JointLimits lim = product_limits();
  const Path ok{{0, 0}, {1, 1}};
  const auto has = [](const std::string& msg, const std::string& part) {
    return msg.find(part) != std::string::npos;
  };
  EXPECT_TRUE(has(error_of([&] {
                    plan_time_optimal_spline({{0, 0}}, lim);
                  }),
                  "at least 2 waypoints, got 1"));
  EXPECT_TRUE(has(error_of([&] {
                    plan_time_optimal_spline({{0, 0}, {0, INFINITY}}, lim);
                  }),
                  "waypoint 1 must be finite"));
  EXPECT_TRUE(has(error_of([&] {
                    plan_time_optimal_spline({{NAN, 0}, {0, 1}}, lim);
                  }),
                  "waypoint 0 must be finite"));
  JointLimits bad = lim;
  bad.qd_max(1) = 0.0;
  EXPECT_TRUE(has(error_of([&] { plan_time_optimal_spline(ok, bad); }), "qd_max must be finite"));
  bad = lim;
  bad.qdd_max(0) = -1.0;
  EXPECT_TRUE(has(error_of([&] { plan_time_optimal_spline(ok, bad); }), "got (-1, 4)"));
  for (double scale : {0.5, 0.0, -1.0, std::nan("")}) {
    SplineTimingOptions opt;
    opt.time_scale = scale;
    EXPECT_TRUE(has(error_of([&] { plan_time_optimal_spline(ok, lim, opt); }), ">= 1")) << scale;
  }
  SplineTimingOptions both;
  both.time_scale = 2.0;
  both.duration = 10.0;
  EXPECT_TRUE(has(error_of([&] { plan_time_optimal_spline(ok, lim, both); }), "exclusive"));
  SplineTimingOptions negative;
  negative.duration = -1.0;
  EXPECT_TRUE(has(error_of([&] { plan_time_optimal_spline(ok, lim, negative); }), "got -1"));
  // The timing options are the operator's: typed, with the field, in words without option paths.
  const std::pair<SplineTimingOptions, const char*> operator_errors[] = {
      {SplineTimingOptions{0.5, std::nullopt}, "time_scale"},
      {both, "duration"},
      {negative, "duration"}};
  for (const auto& [options, field] : operator_errors) {
    const Error e = typed_error_of([&] { plan_time_optimal_spline(ok, lim, options); });
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest) << e.what();
    EXPECT_EQ(e.field(), field) << e.what();
    EXPECT_FALSE(has(e.what(), "options.")) << e.what();
  }
}

TEST(JointSplineTiming, DuplicateWaypointsCostNoTimeAndShareATime) {
  const JointLimits lim = product_limits();
  const Path plain{{0.0, 0.0}, {1.0, 0.5}, {0.2, 0.8}};
  const Path doubled{{0.0, 0.0}, {0.0, 0.0}, {1.0, 0.5}, {1.0, 0.5},
                     {1.0, 0.5}, {0.2, 0.8}, {0.2, 0.8}};
  const JointSpline a = plan_time_optimal_spline(plain, lim);
  const JointSpline b = plan_time_optimal_spline(doubled, lim);
  EXPECT_NEAR(a.duration(), b.duration(), 1e-12 * a.duration());
  const auto& t = b.waypoint_times();
  EXPECT_EQ(t[0], t[1]);
  EXPECT_EQ(t[2], t[3]);
  EXPECT_EQ(t[3], t[4]);
  EXPECT_EQ(t[5], t[6]);
  EXPECT_NEAR(t[6], b.duration(), 1e-12 * b.duration());
  expect_passes_through(b, doubled, 1e-12);
}

TEST(JointSplineTiming, MotionReversalOfOneJointWithTheOtherStatic) {
  const JointLimits lim = product_limits();
  const Path w{{0.0, 0.3}, {1.2, 0.3}, {-0.4, 0.3}, {0.5, 0.3}};
  const JointSpline s = plan_time_optimal_spline(w, lim);
  EXPECT_NEAR(limit_usage(s, lim).max_ratio(), 1.0, 1e-9);
  EXPECT_EQ(limit_usage(s, lim).qd_ratio(1), 0.0);
  expect_passes_through(s, w, 1e-12);
  expect_rest_at_ends(s, 1e-12);
}

TEST(JointSplineTiming, StationaryPathStandsStill) {
  const JointLimits lim = product_limits();
  const Path w{{0.4, -0.2}, {0.4, -0.2}, {0.4, -0.2}};
  const JointSpline s = plan_time_optimal_spline(w, lim);
  EXPECT_EQ(s.duration(), 0.0);
  SplineTimingOptions opt;
  opt.duration = 3.0;
  const JointSpline hold = plan_time_optimal_spline(w, lim, opt);
  EXPECT_EQ(hold.duration(), 3.0);
  Eigen::Vector2d q, qd, qdd;
  hold.evaluate(1.5, q, qd, qdd);
  EXPECT_EQ(q, w.front());
  EXPECT_EQ(qd, Eigen::Vector2d::Zero());
}

TEST(JointSplineTiming, TwoThousandWaypointsComplete) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> step(-0.05, 0.05);
  Path w{{0.0, 0.0}};
  while (w.size() < 2000) w.push_back(w.back() + Eigen::Vector2d(step(rng), step(rng)));
  const JointLimits lim = product_limits();
  const JointSpline s = plan_time_optimal_spline(w, lim);
  EXPECT_LE(limit_usage(s, lim).max_ratio(), 1.0 + 1e-12);
  EXPECT_GE(limit_usage(s, lim).max_ratio(), 1.0 - 1e-9);
  expect_passes_through(s, w, 1e-9);
  expect_rest_at_ends(s, 1e-9);
}

}  // namespace
}  // namespace armop::planner
