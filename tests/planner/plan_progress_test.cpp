// PlanProgress: what a planning job shows the operator (fractions, stages) and how it is cancelled.
#include <gtest/gtest.h>

#include <cstring>
#include <stop_token>
#include <string>
#include <utility>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/planner/trajectory_planner.hpp"

namespace armop::planner {
namespace {

std::vector<Segment> s_curve() {
  return {CubicSegment{Vec2(0.30, 0.45), Vec2(0.45, 0.80), Vec2(0.55, 0.10), Vec2(0.65, 0.40)},
          LineSegment{Vec2(0.65, 0.40), Vec2(0.50, 0.60)}};
}

// A tolerance tight enough that the adaptive choice of L needs several rounds on the S curve.
DrawnPathOptions tight() {
  DrawnPathOptions opt;
  opt.tolerance = 0.3e-3;
  return opt;
}

struct Recorder {
  std::vector<std::pair<double, std::string>> reports;
  PlanProgress progress;
  Recorder() {
    progress.report = [this](double f, std::string_view stage) {
      reports.emplace_back(f, std::string(stage));
    };
  }
};

void expect_zero_to_one_increasing(const std::vector<std::pair<double, std::string>>& reports) {
  ASSERT_GE(reports.size(), 3u);
  EXPECT_EQ(reports.front().first, 0.0) << reports.front().second;
  EXPECT_EQ(reports.back().first, 1.0) << reports.back().second;
  for (std::size_t i = 1; i < reports.size(); ++i) {
    EXPECT_GT(reports[i].first, reports[i - 1].first)
        << i << ": " << reports[i - 1].second << " -> " << reports[i].second;
    EXPECT_LE(reports[i].first, 1.0) << reports[i].second;
  }
}

bool has_stage(const std::vector<std::pair<double, std::string>>& reports, const std::string& s) {
  for (const auto& r : reports) {
    if (r.second.find(s) != std::string::npos) return true;
  }
  return false;
}

// Bit for bit: the progress object must not change any arithmetic of the plan.
void expect_identical(const PlannedTrajectory& a, const PlannedTrajectory& b) {
  ASSERT_EQ(a.trajectory.samples.size(), b.trajectory.samples.size());
  EXPECT_EQ(a.trajectory.dt, b.trajectory.dt);
  for (std::size_t k = 0; k < a.trajectory.samples.size(); ++k) {
    const TrajectorySample& x = a.trajectory.samples[k];
    const TrajectorySample& y = b.trajectory.samples[k];
    EXPECT_EQ(x.t, y.t) << k;
    EXPECT_EQ(std::memcmp(x.q.data(), y.q.data(), sizeof(double) * 2), 0) << k;
    EXPECT_EQ(std::memcmp(x.qd.data(), y.qd.data(), sizeof(double) * 2), 0) << k;
    EXPECT_EQ(std::memcmp(x.qdd.data(), y.qdd.data(), sizeof(double) * 2), 0) << k;
    EXPECT_EQ(std::memcmp(x.u_ff.data(), y.u_ff.data(), sizeof(double) * 2), 0) << k;
  }
  EXPECT_EQ(a.report.waypoints, b.report.waypoints);
  EXPECT_EQ(a.report.max_path_deviation, b.report.max_path_deviation);
  EXPECT_EQ(a.report.duration, b.report.duration);
}

ErrorKind kind_of_failure(const std::function<void()>& plan) {
  try {
    plan();
  } catch (const Error& e) {
    EXPECT_EQ(e.field(), "") << e.what();
    EXPECT_STREQ(e.what(), "planning was cancelled");
    return e.kind();
  }
  ADD_FAILURE() << "the plan was not cancelled";
  return ErrorKind::InvalidRequest;
}

TEST(PlanProgress, DrawnPathReportsEachStageIncreasingFromZeroToExactlyOne) {
  const RobotParams p;
  Recorder rec;
  (void)plan_drawn_path(p, s_curve(), tight(), TimingOptions{}, &rec.progress);
  expect_zero_to_one_increasing(rec.reports);
  EXPECT_TRUE(has_stage(rec.reports, "rounding corners"));
  EXPECT_TRUE(has_stage(rec.reports, "inverse kinematics"));
  EXPECT_TRUE(has_stage(rec.reports, "knots every 10 ms: time-optimal profile and spline"));
  EXPECT_TRUE(has_stage(rec.reports, "time-optimal bound"));
  EXPECT_TRUE(has_stage(rec.reports, "sampling"));
}

// With a duration the waypoint spline is tried too: one "L = n: inverse kinematics" per round of
// its adaptive choice of L, the last being the L of the result.
TEST(PlanProgress, DrawnPathWithADurationReportsEachRoundOfL) {
  const RobotParams p;
  Recorder rec;
  TimingOptions slow;
  slow.duration = 12.0;
  const PlannedTrajectory planned =
      plan_drawn_path(p, s_curve(), tight(), slow, &rec.progress);
  expect_zero_to_one_increasing(rec.reports);
  ASSERT_EQ(planned.report.method, TimingMethod::kWaypointSpline);
  std::vector<std::string> rounds;
  for (const auto& r : rec.reports) {
    if (r.second.find(": inverse kinematics") != std::string::npos) rounds.push_back(r.second);
  }
  ASSERT_GE(rounds.size(), 2u) << "the tolerance should need more than one round";
  EXPECT_EQ(rounds.back(),
            "L = " + std::to_string(planned.report.waypoints) + ": inverse kinematics");
}

TEST(PlanProgress, PointToPointAndJointWaypointsReportFromZeroToExactlyOne) {
  const RobotParams p;
  Recorder p2p;
  (void)plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up, TimingOptions{},
                            &p2p.progress);
  expect_zero_to_one_increasing(p2p.reports);
  EXPECT_EQ(p2p.reports.front().second, "inverse kinematics");
  EXPECT_TRUE(has_stage(p2p.reports, "timing"));
  EXPECT_TRUE(has_stage(p2p.reports, "sampling"));

  Recorder joints;
  (void)plan_joint_waypoints(p, {Vec2(0.1, 0.5), Vec2(0.4, 1.0), Vec2(0.2, 0.8)}, TimingOptions{},
                             &joints.progress);
  expect_zero_to_one_increasing(joints.reports);
  EXPECT_EQ(joints.reports.front().second, "timing");
}

TEST(PlanProgress, TheResultDoesNotDependOnTheProgressObject) {
  const RobotParams p;
  Recorder drawn;
  expect_identical(plan_drawn_path(p, s_curve(), tight(), TimingOptions{}, &drawn.progress),
                   plan_drawn_path(p, s_curve(), tight(), TimingOptions{}));
  Recorder p2p;
  TimingOptions slow;
  slow.duration = 7.3;
  expect_identical(
      plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(-0.3, 0.6), Elbow::Down, slow, &p2p.progress),
      plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(-0.3, 0.6), Elbow::Down, slow));
  // An empty callback with a token that never stops is the same as none.
  const PlanProgress silent;
  expect_identical(plan_drawn_path(p, s_curve(), DrawnPathOptions{}, TimingOptions{}, &silent),
                   plan_drawn_path(p, s_curve(), DrawnPathOptions{}, TimingOptions{}));
}

TEST(PlanProgress, AStopRequestedBeforePlanningCancelsEveryEntryPointWithoutAReport) {
  const RobotParams p;
  std::stop_source stop;
  stop.request_stop();
  Recorder rec;
  rec.progress.cancel = stop.get_token();
  EXPECT_EQ(kind_of_failure([&] {
              (void)plan_drawn_path(p, s_curve(), DrawnPathOptions{}, TimingOptions{},
                                    &rec.progress);
            }),
            ErrorKind::Cancelled);
  EXPECT_EQ(kind_of_failure([&] {
              (void)plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up,
                                        TimingOptions{}, &rec.progress);
            }),
            ErrorKind::Cancelled);
  EXPECT_EQ(kind_of_failure([&] {
              (void)plan_joint_waypoints(p, {Vec2(0.1, 0.5), Vec2(0.4, 1.0)}, TimingOptions{},
                                         &rec.progress);
            }),
            ErrorKind::Cancelled);
  EXPECT_TRUE(rec.reports.empty());
  // Cancellation does not need a callback.
  PlanProgress token_only;
  token_only.cancel = stop.get_token();
  EXPECT_EQ(kind_of_failure([&] {
              (void)plan_drawn_path(p, s_curve(), DrawnPathOptions{}, TimingOptions{}, &token_only);
            }),
            ErrorKind::Cancelled);
}

// The operator's cancel button pressed while the plan runs: the stop is requested from inside the
// second report, so the planner must notice it at the very next one.
TEST(PlanProgress, AStopRequestedDuringPlanningCancelsAtTheNextReport) {
  const RobotParams p;
  const auto cancelling = [](std::stop_source& stop, int& calls) {
    PlanProgress progress;
    progress.cancel = stop.get_token();
    progress.report = [&stop, &calls](double, std::string_view) {
      if (++calls == 2) stop.request_stop();
    };
    return progress;
  };
  {
    std::stop_source stop;
    int calls = 0;
    const PlanProgress progress = cancelling(stop, calls);
    EXPECT_EQ(kind_of_failure([&] {
                (void)plan_drawn_path(p, s_curve(), tight(), TimingOptions{}, &progress);
              }),
              ErrorKind::Cancelled);
    EXPECT_EQ(calls, 2);
  }
  {
    std::stop_source stop;
    int calls = 0;
    const PlanProgress progress = cancelling(stop, calls);
    EXPECT_EQ(kind_of_failure([&] {
                (void)plan_point_to_point(p, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up,
                                          TimingOptions{}, &progress);
              }),
              ErrorKind::Cancelled);
    EXPECT_EQ(calls, 2);
  }
}

// The documented edge: once the final report (fraction 1) is made the plan is complete, and a
// stop requested inside it no longer throws the work away.
TEST(PlanProgress, AStopRequestedAtTheFinalReportStillReturnsThePlan) {
  const RobotParams p;
  std::stop_source stop;
  PlanProgress progress;
  progress.cancel = stop.get_token();
  progress.report = [&stop](double f, std::string_view) {
    if (f == 1.0) stop.request_stop();
  };
  const PlannedTrajectory planned =
      plan_drawn_path(p, s_curve(), DrawnPathOptions{}, TimingOptions{}, &progress);
  EXPECT_TRUE(stop.stop_requested());
  expect_identical(planned, plan_drawn_path(p, s_curve(), DrawnPathOptions{}, TimingOptions{}));
}

}  // namespace
}  // namespace armop::planner
