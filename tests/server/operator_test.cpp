// The operator core without HTTP: the robot lives between runs, a run far from the arm begins
// with an approach, a stop brakes the arm and the next run releases it, and the log and metrics
// say what happened.
#include "armop/server/operator.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"
#include "cli_runner.hpp"
#include "polling.hpp"

namespace armop {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

using std::chrono::seconds;
using test::poll_until;

RunSubmission run_of(const std::string& plan_id) {
  RunSubmission r;
  r.plan_id = plan_id;
  return r;
}

json metrics_of(const StoredRun& r) { return json::parse(r.metrics_json); }
json settings_of(const StoredRun& r) { return json::parse(r.settings_json); }

struct OperatorFixture : ::testing::Test {
  fs::path dir = test::scratch_dir(
      "operator_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
  Operator op{OperatorOptions{test::source_path("scenes/powercube-2dof/scene.yaml"),
                              (dir / "data").string(),
                              "simulated",
                              {}}};

  std::string done_plan(const PlanSubmission& request) {
    const std::string id = op.submit_plan(request);
    const PlanRecord p =
        poll_until([&] { return op.plan(id); },
                   [](const PlanRecord& r) {
                     return r.stored.status != "queued" && r.stored.status != "running";
                   },
                   "plan " + id, seconds(30));
    EXPECT_EQ(p.stored.status, "done") << p.stored.result_json;
    return id;
  }
  StoredRun finished_run(const std::string& id, double timeout_s) {
    return poll_until([&] { return op.run(id); },
                      [](const StoredRun& r) { return r.outcome != "running"; }, "run " + id,
                      std::chrono::milliseconds(static_cast<int>(timeout_s * 1e3)));
  }
};

// A short move away from the rest pose: the arm is elsewhere, so the run approaches first.
PlanSubmission short_move() {
  PlanSubmission p;
  p.request.from = Vec2(0.55, 0.45);
  p.request.to = Vec2(0.45, 0.55);
  p.request.duration = 1.0;
  return p;
}

TEST_F(OperatorFixture, ARunAwayFromTheArmApproachesFirstAndTheArmHoldsItsEndPoseAfterwards) {
  EXPECT_EQ(op.status().mode, RobotMode::Holding);
  const std::string plan = done_plan(short_move());
  const std::string id = op.start_run(run_of(plan));
  const StoredRun run = finished_run(id, 30);
  ASSERT_EQ(run.outcome, "completed") << run.stop_reason;
  EXPECT_TRUE(settings_of(run)["approach"].get<bool>());

  const Trajectory traj = parse_trajectory_csv(op.plan_csv(plan), "plan");
  const std::string csv = op.run_csv(id);
  std::istringstream lines(csv);
  std::string line;
  std::getline(lines, line);  // header
  std::size_t approach = 0, trajectory = 0;
  std::uint32_t k = 0;
  while (std::getline(lines, line)) {
    const bool is_approach = line.find(",approach,") != std::string::npos;
    ASSERT_TRUE(is_approach || line.find(",trajectory,") != std::string::npos) << line;
    ASSERT_FALSE(is_approach && trajectory > 0) << "approach after the trajectory began";
    ++(is_approach ? approach : trajectory);
    // Samples are numbered without gaps, approach first; approach times are negative.
    std::vector<std::string> cells;
    std::istringstream row(line);
    for (std::string cell; std::getline(row, cell, ',');) cells.push_back(cell);
    ASSERT_GT(cells.size(), 23u);
    EXPECT_EQ(cells[23], std::to_string(k)) << "column k";
    if (is_approach) {
      EXPECT_LT(std::stod(cells[0]), 0.0);
    }
    ++k;
  }
  EXPECT_GT(approach, 10u);
  EXPECT_EQ(trajectory, traj.samples.size());
  EXPECT_EQ(static_cast<std::size_t>(run.samples), approach + trajectory);
  // The metrics are the trajectory's: one per trajectory sample, millimetre tracking.
  const json metrics = metrics_of(run);
  EXPECT_EQ(metrics["steps"].get<std::size_t>(), trajectory);
  EXPECT_LT(metrics["max_e_ee"].get<double>(), 0.005);

  // The robot lives on: it holds the plan's end pose while nothing runs.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const StatusReport st = op.status();
  EXPECT_EQ(st.mode, RobotMode::Holding);
  EXPECT_FALSE(st.run.has_value());
  EXPECT_LT((st.tool - Vec2(0.45, 0.55)).norm(), 0.005) << status_line(st);
}

TEST_F(OperatorFixture, AStopBrakesTheArmAndTheNextRunReleasesItAndStartsOver) {
  const std::string plan = done_plan(short_move());
  const std::string first = op.start_run(run_of(plan));
  EXPECT_THROW((void)op.start_run(run_of(plan)), Error);  // one run at a time
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_TRUE(op.stop_all());
  const StoredRun stopped = finished_run(first, 10);
  EXPECT_EQ(stopped.outcome, "stopped");
  EXPECT_EQ(stopped.stop_reason, "stopped by request");
  EXPECT_FALSE(op.stop_all());  // idempotent: nothing moves any more
  EXPECT_FALSE(op.stop_run(first));
  poll_until([&] { return op.status().mode; }, [](RobotMode m) { return m == RobotMode::Braked; },
             "the arm braked", seconds(5));

  const std::string second = op.start_run(run_of(plan));
  const StoredRun run = finished_run(second, 30);
  EXPECT_EQ(run.outcome, "completed") << run.stop_reason;
  EXPECT_EQ(op.status().mode, RobotMode::Holding);
  EXPECT_EQ(op.runs().size(), 2u);
}

TEST_F(OperatorFixture, BadRunRequestsChangeNothing) {
  auto kind_of = [&](const RunSubmission& request) {
    try {
      (void)op.start_run(request);
    } catch (const Error& e) {
      return e.kind();
    }
    return ErrorKind::Io;  // not refused: the test fails below
  };
  EXPECT_EQ(kind_of(run_of("plan_000000000000")), ErrorKind::NotFound);
  EXPECT_EQ(kind_of(run_of("../../etc/passwd")), ErrorKind::NotFound);
  const std::string plan = done_plan(short_move());
  RunSubmission r = run_of(plan);
  r.choice.controller = "lqr";
  EXPECT_EQ(kind_of(r), ErrorKind::InvalidRequest);
  r = run_of(plan);
  r.choice.controller = "pid";
  r.choice.horizon = 5;
  EXPECT_EQ(kind_of(r), ErrorKind::InvalidRequest);
  r = run_of(plan);
  r.choice.dt = 0.03;  // not a multiple of the plan's 20 ms
  EXPECT_EQ(kind_of(r), ErrorKind::InvalidRequest);
  r = run_of(plan);
  r.choice.feedback = "sonar";
  EXPECT_EQ(kind_of(r), ErrorKind::InvalidRequest);
  EXPECT_TRUE(op.runs().empty());
  EXPECT_EQ(op.status().mode, RobotMode::Holding);
}

TEST_F(OperatorFixture, ABadPlanSubmissionStoresNothing) {
  PlanSubmission p = short_move();
  p.path_id = "path_000000000000";
  EXPECT_THROW((void)op.submit_plan(p), Error);  // no such path (and both sources)
  p = PlanSubmission{};
  p.candidate = "#1";  // a candidate needs its path
  EXPECT_THROW((void)op.submit_plan(p), Error);
  p = PlanSubmission{};  // no source at all
  EXPECT_THROW((void)op.submit_plan(p), Error);
  EXPECT_TRUE(op.plans().empty());
}

TEST_F(OperatorFixture, ShutdownMidRunStopsTheRobotAndRecordsTheRunStopped) {
  const std::string plan = done_plan(short_move());
  const std::string id = op.start_run(run_of(plan));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  op.shutdown();
  const StoredRun run = op.run(id);
  EXPECT_EQ(run.outcome, "stopped");
  EXPECT_GT(run.samples, 0);
  op.shutdown();  // idempotent
}

}  // namespace
}  // namespace armop
