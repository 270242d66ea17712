#include "armop/planner/trajectory_planner.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <functional>
#include <random>

#include "armop/model/dynamics.hpp"

namespace armop::planner {
namespace {

// Distance from p to the drawing, evaluated independently of the planner's flattening: each
// segment sampled at 2000 parameter values.
double distance_to_drawing(const Vec2& p, const std::vector<Segment>& drawing) {
  double best = std::numeric_limits<double>::infinity();
  for (const Segment& s : drawing) {
    Vec2 prev = evaluate(s, 0.0);
    for (int i = 1; i <= 2000; ++i) {
      const Vec2 cur = evaluate(s, i / 2000.0);
      const Vec2 d = cur - prev;
      const double t = std::clamp((p - prev).dot(d) / std::max(d.squaredNorm(), 1e-30), 0.0, 1.0);
      best = std::min(best, (prev + t * d - p).norm());
      prev = cur;
    }
  }
  return best;
}

// Max deviation of the executed tool path: the spline sampled every millisecond.
double executed_deviation(const RobotParams& p, const PlannedTrajectory& planned,
                          const std::vector<Segment>& drawing) {
  double worst = 0.0;
  Vec2 q, qd, qdd;
  for (double t = 0.0; t <= planned.spline.duration(); t += 0.001) {
    planned.spline.evaluate(t, q, qd, qdd);
    worst = std::max(worst, distance_to_drawing(end_effector(p, q), drawing));
  }
  return worst;
}

std::vector<Segment> s_curve() {
  return {CubicSegment{Vec2(0.30, 0.45), Vec2(0.45, 0.80), Vec2(0.55, 0.10), Vec2(0.65, 0.40)},
          LineSegment{Vec2(0.65, 0.40), Vec2(0.50, 0.60)}};
}

TEST(TrajectoryPlanner, DrawnPathToleranceHoldsByDenseIndependentCheck) {
  const RobotParams p;
  for (double tol : {2e-3, 1e-3, 0.3e-3}) {
    DrawnPathOptions opt;
    opt.tolerance = tol;
    const PlannedTrajectory planned = plan_drawn_path(p, s_curve(), opt, TimingOptions{});
    EXPECT_LE(planned.report.max_path_deviation, tol);
    EXPECT_LE(executed_deviation(p, planned, s_curve()), tol * 1.02) << tol;
    EXPECT_GE(planned.report.waypoints, 3u);
  }
}

TEST(TrajectoryPlanner, TrajectoryStartsAndEndsAtRestOnTheDrawing) {
  const RobotParams p;
  const PlannedTrajectory planned =
      plan_drawn_path(p, s_curve(), DrawnPathOptions{}, TimingOptions{});
  const Trajectory& t = planned.trajectory;
  EXPECT_LT((end_effector(p, t.samples.front().q) - Vec2(0.30, 0.45)).norm(), 1e-9);
  EXPECT_LT((end_effector(p, t.samples.back().q) - Vec2(0.50, 0.60)).norm(), 1e-9);
  EXPECT_LT(t.samples.front().qd.norm() + t.samples.back().qd.norm(), 1e-12);
  EXPECT_NEAR(t.dt, 0.02, 0);
  EXPECT_GE(t.samples.back().t, planned.spline.duration() - 1e-12);
  // Every sample carries eq. 12 of the controller's model.
  for (const TrajectorySample& s : t.samples) {
    EXPECT_LT((s.u_ff - inverse_dynamics(p, s.q, s.qd, s.qdd)).norm(), 1e-12);
  }
}

TEST(TrajectoryPlanner, FixedPointCountIsRespected) {
  const RobotParams p;
  DrawnPathOptions opt;
  opt.points = 7;
  const PlannedTrajectory planned = plan_drawn_path(p, s_curve(), opt, TimingOptions{});
  EXPECT_EQ(planned.report.waypoints, 7u);
  EXPECT_EQ(planned.spline.waypoint_times().size(), 7u);
}

TEST(TrajectoryPlanner, UnreachablePointIsReportedWithIndexAndMillimetres) {
  const RobotParams p;
  const std::vector<Segment> drawing{LineSegment{Vec2(0.3, 0.3), Vec2(0.9, 0.3)}};
  DrawnPathOptions opt;
  opt.points = 7;  // points at x = 0.3, 0.4, ..., 0.9: x = 0.8 (index 5) is beyond the reach
  try {
    plan_drawn_path(p, drawing, opt, TimingOptions{});
    FAIL() << "expected a PlanningError";
  } catch (const PlanningError& e) {
    EXPECT_NE(std::string(e.what()).find("path point 5 of 7"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("(800.0, 300.0) mm"), std::string::npos) << e.what();
  }
}

// Every refusal names the input at fault in the library's words and never a front end's flag.
TEST(TrajectoryPlanner, ErrorsCarryTheirKindAndField) {
  const RobotParams p;
  struct Case {
    const char* what;
    std::function<void()> call;
    ErrorKind kind;
    const char* field;
  };
  const std::vector<Segment> line{LineSegment{Vec2(0.3, 0.3), Vec2(0.5, 0.3)}};
  const std::vector<Segment> too_far{LineSegment{Vec2(0.3, 0.3), Vec2(0.9, 0.3)}};
  TimingOptions slow_period;
  slow_period.dt = 5.0;
  TimingOptions too_short;
  too_short.duration = 0.01;
  DrawnPathOptions one_point;
  one_point.points = 1;
  DrawnPathOptions fine;
  fine.tolerance = 1e-12;  // would flatten into more points than the planner allows
  const std::vector<Segment> long_arc{
      CubicSegment{Vec2(0.3, 0.3), Vec2(0.5, 0.9), Vec2(-0.5, 0.9), Vec2(-0.3, 0.3)}};
  const Case cases[] = {
      {"unreachable start",
       [&] { plan_point_to_point(p, Vec2(2, 0), Vec2(0.5, 0.5), Elbow::Up, {}); },
       ErrorKind::Infeasible, "from"},
      {"unreachable goal",
       [&] { plan_point_to_point(p, Vec2(0.5, 0.5), Vec2(2, 0), Elbow::Up, {}); },
       ErrorKind::Infeasible, "to"},
      {"period",
       [&] { plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.5, 0.5), Elbow::Up, slow_period); },
       ErrorKind::Infeasible, "dt"},
      {"duration",
       [&] { plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0), Elbow::Up, too_short); },
       ErrorKind::Infeasible, "duration"},
      {"drawing beyond reach", [&] { plan_drawn_path(p, too_far, DrawnPathOptions{}, {}); },
       ErrorKind::Infeasible, "svg"},
      {"empty drawing", [&] { plan_drawn_path(p, {}, DrawnPathOptions{}, {}); },
       ErrorKind::InvalidInput, "svg"},
      {"points", [&] { plan_drawn_path(p, line, one_point, {}); }, ErrorKind::InvalidRequest,
       "points"},
      {"tolerance", [&] { plan_drawn_path(p, long_arc, fine, {}); }, ErrorKind::InvalidRequest,
       "tolerance"},
  };
  for (const Case& c : cases) {
    try {
      c.call();
      ADD_FAILURE() << c.what << ": expected an armop::Error";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), c.kind) << c.what << ": " << e.what();
      EXPECT_EQ(e.field(), c.field) << c.what << ": " << e.what();
      EXPECT_EQ(std::string(e.what()).find("--"), std::string::npos) << c.what << ": " << e.what();
    }
  }
}

// The planner's output passes the same limit check as a trajectory read from a file.
TEST(TrajectoryPlanner, OutputPassesTheModelsTrajectoryLimitCheck) {
  const RobotParams p;
  const PlannedTrajectory planned =
      plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up, TimingOptions{});
  EXPECT_NO_THROW(check_trajectory_limits(p, planned.trajectory));
  // Limits tighter than the plan: the check refuses it, naming the first row beyond them.
  RobotParams tight = p;
  tight.qd_max *= 0.5;
  EXPECT_THROW(check_trajectory_limits(tight, planned.trajectory), Error);
}

TEST(TrajectoryPlanner, NearSingularPointIsRejected) {
  const RobotParams p;
  // Ends 0.2 mm inside full reach: reachable, but the arm is stretched (beta ~ 2.7 deg).
  const std::vector<Segment> drawing{LineSegment{Vec2(0.3, 0.3), Vec2(0.7634, 0.3)}};
  try {
    plan_drawn_path(p, drawing, DrawnPathOptions{}, TimingOptions{});
    FAIL() << "expected a PlanningError";
  } catch (const PlanningError& e) {
    EXPECT_NE(std::string(e.what()).find("near-singular"), std::string::npos) << e.what();
  }
}

TEST(TrajectoryPlanner, PointToPointAcceptsTheFullReachGoalOfScenario2) {
  const RobotParams p;
  TimingOptions timing;
  timing.duration = 10.0;
  const PlannedTrajectory planned =
      plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up, timing);
  EXPECT_NEAR(planned.trajectory.duration(), 10.0, 1e-9);
  EXPECT_EQ(planned.trajectory.samples.size(), 501u);
  EXPECT_LT(planned.report.min_manipulability, 1e-3);  // reported, not rejected
  EXPECT_LE(std::max(planned.report.qd_ratio.maxCoeff(), planned.report.qdd_ratio.maxCoeff()), 1.0);
  EXPECT_THROW(plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.07), Elbow::Up, timing),
               PlanningError);
}

// Seeded randomized property test: random smooth drawings inside the workspace; limits are never
// exceeded (dense check), the tolerance holds (dense independent check), rest at both ends.
TEST(TrajectoryPlanner, RandomDrawnPathsKeepLimitsToleranceAndRest) {
  const RobotParams p;
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> radius(0.25, 0.65), angle(-1.2, 1.2), jitter(-0.08, 0.08);
  int planned_count = 0;
  for (int n = 0; n < 1000; ++n) {
    // A cubic between two random workspace points (to the right of the shoulder), control
    // points near the chord so the curve stays reachable.
    auto point = [&] {
      const double r = radius(rng), a = angle(rng);
      return Vec2(r * std::cos(a), p.l0 + r * std::sin(a));
    };
    const Vec2 a = point(), b = point();
    const Vec2 c1 = a + (b - a) / 3.0 + Vec2(jitter(rng), jitter(rng));
    const Vec2 c2 = a + 2.0 * (b - a) / 3.0 + Vec2(jitter(rng), jitter(rng));
    const std::vector<Segment> drawing{CubicSegment{a, c1, c2, b}};
    if ((b - a).norm() < 0.02) continue;
    DrawnPathOptions opt;
    opt.tolerance = 1e-3;
    PlannedTrajectory planned;
    try {
      planned = plan_drawn_path(p, drawing, opt, TimingOptions{});
    } catch (const Error&) {
      continue;  // a random curve may leave the workspace or the joint limits, or pass a
                 // singularity
    }
    ++planned_count;
    const LimitUsage usage = limit_usage(planned.spline, JointLimits{p.qd_max, p.qdd_max});
    ASSERT_LE(usage.max_ratio(), 1.0 + 1e-9);
    Vec2 q, qd, qdd;
    double worst = 0.0;
    for (double t = 0.0; t <= planned.spline.duration(); t += 0.002) {
      planned.spline.evaluate(t, q, qd, qdd);
      ASSERT_LE((qd.cwiseAbs().array() / p.qd_max.array()).maxCoeff(), 1.0 + 1e-9);
      ASSERT_LE((qdd.cwiseAbs().array() / p.qdd_max.array()).maxCoeff(), 1.0 + 1e-9);
      if (n % 10 == 0) worst = std::max(worst, distance_to_drawing(end_effector(p, q), drawing));
    }
    ASSERT_LE(worst, 1.05e-3) << "drawing " << n;
    ASSERT_LE(planned.report.max_path_deviation, 1e-3);
    ASSERT_LT(planned.trajectory.samples.front().qd.norm(), 1e-12);
    ASSERT_LT(planned.trajectory.samples.back().qd.norm(), 1e-12);
  }
  EXPECT_GT(planned_count, 600);
}


// The point-to-point closed form keeps its shape and is slowed down uniformly where the current
// headroom needs it; the report's bound is the TOPP-RA bound of the same joint-space line.
TEST(TrajectoryPlanner, PointToPointIsSlowedDownUniformlyToKeepTheCurrentHeadroom) {
  const RobotParams p;
  TimingOptions loose, tight;
  loose.current_headroom = 1.0;
  tight.current_headroom = 0.6;
  const PlannedTrajectory fast =
      plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up, loose);
  const PlannedTrajectory slow =
      plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up, tight);
  ASSERT_GT(fast.report.u_ratio.maxCoeff(), 0.6);  // the optimum needs more than 60 %
  EXPECT_GT(slow.report.duration, fast.report.duration);
  double worst = 0.0;
  Vec2 q, qd, qdd;
  for (double t = 0.0; t <= slow.spline.duration(); t += 1e-3) {
    slow.spline.evaluate(t, q, qd, qdd);
    worst = std::max(worst, inverse_dynamics(p, q, qd, qdd).cwiseAbs().cwiseQuotient(p.u_max).maxCoeff());
  }
  EXPECT_LE(worst, 0.6 * (1.0 + 1e-3));
  EXPECT_GT(worst, 0.59);  // slowed no more than needed
  // Same shape: the slow spline is the fast one stretched in time.
  const double f = slow.spline.duration() / fast.spline.duration();
  Vec2 q2, qd2, qdd2;
  for (double t : {0.1, 0.5, 1.0, 1.5}) {
    fast.spline.evaluate(t, q, qd, qdd);
    slow.spline.evaluate(t * f, q2, qd2, qdd2);
    EXPECT_LT((q - q2).norm(), 1e-9) << t;
  }
  EXPECT_GT(slow.report.bound, fast.report.bound);  // the bound keeps the same headroom
  EXPECT_LE(fast.report.bound, fast.report.duration);
  TimingOptions bad;
  bad.current_headroom = 1.5;
  EXPECT_THROW(plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up, bad), Error);
}

// Distance from q to a joint-space polyline (point-segment distances, independent of the
// rounding's geometry).
double distance_to_polyline(const Vec2& q, const std::vector<Vec2>& line) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t k = 0; k + 1 < line.size(); ++k) {
    const Vec2 d = line[k + 1] - line[k];
    const double t = std::clamp((q - line[k]).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (line[k] + t * d - q).norm());
  }
  return best;
}

TEST(TrajectoryPlanner, JointPathRoundsCornersWithinTheirReachAndBeatsTheStoppingBound) {
  const RobotParams p;
  const std::vector<Vec2> line = {Vec2(-1.0, -0.5), Vec2(0.0, 0.6), Vec2(0.8, 0.1), Vec2(1.2, 1.0)};
  JointPathOptions sharp;
  const PlannedTrajectory stop = plan_joint_path(p, line, sharp, {});
  JointPathOptions round;
  round.corner_reach = {0.0, 0.15, 0.05, 0.0};
  const PlannedTrajectory fast = plan_joint_path(p, line, round, {});
  for (const PlannedTrajectory* t : {&stop, &fast}) {
    EXPECT_EQ(t->report.method, TimingMethod::kNearOptimal);
    check_trajectory_limits(p, t->trajectory);
    EXPECT_LT(t->report.u_ratio.maxCoeff(), 0.8 * (1.0 + 1e-3));
    Vec2 q, qd, qdd;
    for (double at : {0.0, t->spline.duration()}) {
      t->spline.evaluate(at, q, qd, qdd);
      EXPECT_LT(qd.norm(), 1e-9);
    }
    t->spline.evaluate(t->spline.duration(), q, qd, qdd);
    EXPECT_LT((q - line.back()).norm(), 1e-9);
  }
  // Stopping at every corner: within a few per cent of the polyline's own TOPP-RA bound.
  EXPECT_GE(stop.report.bound_ratio(), 0.999);
  EXPECT_LE(stop.report.bound_ratio(), 1.1);
  // Rounded: faster than stopping, and every point within the largest reach of the polyline
  // (an arc point lies within its reach of the vertex; the spline adds well under a mrad).
  EXPECT_LT(fast.report.duration, stop.report.duration);
  EXPECT_LT(fast.report.bound_ratio(), 1.0);
  EXPECT_EQ(fast.report.bound, stop.report.bound);
  Vec2 q, qd, qdd;
  double worst = 0.0, worst_sharp = 0.0;
  for (double t = 0.0; t <= fast.spline.duration(); t += 1e-3) {
    fast.spline.evaluate(t, q, qd, qdd);
    worst = std::max(worst, distance_to_polyline(q, line));
  }
  for (double t = 0.0; t <= stop.spline.duration(); t += 1e-3) {
    stop.spline.evaluate(t, q, qd, qdd);
    worst_sharp = std::max(worst_sharp, distance_to_polyline(q, line));
  }
  EXPECT_LT(worst, 0.15 * 0.5);  // the arc's deviation is reach tan(phi / 4) < reach / 2
  EXPECT_LT(worst_sharp, 1e-3);
}

}  // namespace
}  // namespace armop::planner
