// The operator core without HTTP: the robot lives between runs, a run far from the arm begins
// with an approach, a stop brakes the arm and the next run releases it, and the log and metrics
// say what happened.
#include "armop/server/operator.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <sstream>
#include <thread>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"
#include "cli_runner.hpp"

namespace armop {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

json wait_for(const std::function<json()>& get, const std::function<bool(const json&)>& done,
              double timeout_s) {
  const auto t0 = std::chrono::steady_clock::now();
  json j = get();
  while (!done(j)) {
    if (std::chrono::steady_clock::now() - t0 > std::chrono::duration<double>(timeout_s)) {
      ADD_FAILURE() << "timed out waiting; last answer " << j.dump();
      return j;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    j = get();
  }
  return j;
}

struct OperatorFixture : ::testing::Test {
  fs::path dir = test::scratch_dir(
      "operator_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
  Operator op{OperatorOptions{test::source_path("scenes/powercube-2dof/scene.yaml"),
                              (dir / "data").string(), "simulated", {}}};

  std::string done_plan(const json& request) {
    const std::string id = op.submit_plan(request);
    const json p = wait_for(
        [&] { return op.plan(id); },
        [](const json& j) { return j["status"] != "queued" && j["status"] != "running"; }, 30);
    EXPECT_EQ(p["status"], "done") << p.dump();
    return id;
  }
  json finished_run(const std::string& id, double timeout_s) {
    return wait_for([&] { return op.run(id); },
                    [](const json& j) { return j["outcome"] != "running"; }, timeout_s);
  }
};

// A short move away from the rest pose: the arm is elsewhere, so the run approaches first.
const json kShortMove = {{"from", {0.55, 0.45}}, {"to", {0.45, 0.55}}, {"duration", 1.0}};

TEST_F(OperatorFixture, ARunAwayFromTheArmApproachesFirstAndTheArmHoldsItsEndPoseAfterwards) {
  EXPECT_EQ(op.status()["robot"]["mode"], "holding");
  const std::string plan = done_plan(kShortMove);
  const std::string id = op.start_run({{"plan_id", plan}});
  const json run = finished_run(id, 30);
  ASSERT_EQ(run["outcome"], "completed") << run.dump();
  EXPECT_TRUE(run["settings"]["approach"].get<bool>());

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
  EXPECT_EQ(run["samples"].get<std::size_t>(), approach + trajectory);
  // The metrics are the trajectory's: one per trajectory sample, millimetre tracking.
  EXPECT_EQ(run["metrics"]["steps"].get<std::size_t>(), trajectory);
  EXPECT_LT(run["metrics"]["max_e_ee"].get<double>(), 0.005);

  // The robot lives on: it holds the plan's end pose while nothing runs.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const json st = op.status();
  EXPECT_EQ(st["robot"]["mode"], "holding");
  EXPECT_TRUE(st["run"].is_null());
  const Vec2 tool(st["robot"]["tool"][0].get<double>(), st["robot"]["tool"][1].get<double>());
  EXPECT_LT((tool - Vec2(0.45, 0.55)).norm(), 0.005) << st.dump();
}

TEST_F(OperatorFixture, AStopBrakesTheArmAndTheNextRunReleasesItAndStartsOver) {
  const std::string plan = done_plan(kShortMove);
  const std::string first = op.start_run({{"plan_id", plan}});
  EXPECT_THROW((void)op.start_run({{"plan_id", plan}}), Error);  // one run at a time
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_TRUE(op.stop_all());
  const json stopped = finished_run(first, 10);
  EXPECT_EQ(stopped["outcome"], "stopped");
  EXPECT_EQ(stopped["stop_reason"], "stopped by request");
  EXPECT_FALSE(op.stop_all());  // idempotent: nothing moves any more
  EXPECT_FALSE(op.stop_run(first));
  wait_for([&] { return op.status(); },
           [](const json& j) { return j["robot"]["mode"] == "braked"; }, 5);

  const std::string second = op.start_run({{"plan_id", plan}});
  const json run = finished_run(second, 30);
  EXPECT_EQ(run["outcome"], "completed") << run.dump();
  EXPECT_EQ(op.status()["robot"]["mode"], "holding");
  EXPECT_EQ(op.runs().size(), 2u);
}

TEST_F(OperatorFixture, BadRunRequestsChangeNothing) {
  auto kind_of = [&](const json& request) {
    try {
      (void)op.start_run(request);
    } catch (const Error& e) {
      return e.kind();
    }
    return ErrorKind::Io;  // not refused: the test fails below
  };
  EXPECT_EQ(kind_of({{"plan_id", "plan_000000000000"}}), ErrorKind::NotFound);
  EXPECT_EQ(kind_of({{"plan_id", "../../etc/passwd"}}), ErrorKind::NotFound);
  EXPECT_EQ(kind_of({{"plan_id", 12}}), ErrorKind::InvalidRequest);
  const std::string plan = done_plan(kShortMove);
  EXPECT_EQ(kind_of({{"plan_id", plan}, {"controller", "lqr"}}), ErrorKind::InvalidRequest);
  EXPECT_EQ(kind_of({{"plan_id", plan}, {"controller", "pid"}, {"horizon", 5}}),
            ErrorKind::InvalidRequest);
  EXPECT_EQ(kind_of({{"plan_id", plan}, {"dt", 0.03}}), ErrorKind::InvalidRequest);
  EXPECT_EQ(kind_of({{"plan_id", plan}, {"speed", 2}}), ErrorKind::InvalidRequest);
  EXPECT_TRUE(op.runs().empty());
  EXPECT_EQ(op.status()["robot"]["mode"], "holding");
}

TEST_F(OperatorFixture, ShutdownMidRunStopsTheRobotAndRecordsTheRunStopped) {
  const std::string plan = done_plan(kShortMove);
  const std::string id = op.start_run({{"plan_id", plan}});
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  op.shutdown();
  const json run = op.run(id);
  EXPECT_EQ(run["outcome"], "stopped");
  EXPECT_GT(run["samples"].get<int>(), 0);
  op.shutdown();  // idempotent
}

}  // namespace
}  // namespace armop
