#include "armop/control/closed_loop.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <limits>

#include "alloc_guard.hpp"
#include "armop/control/baselines.hpp"
#include "test_trajectories.hpp"

namespace armop::control {
namespace {

// A swing in the lower half of the workspace, where the arm hangs stably.
Trajectory swing(const RobotParams& p) {
  return test::quintic_move(p, Vec2(-2.2, 0.4), Vec2(-1.2, -0.6), 3.0, 0.02);
}

// Exact model: only the zero-order hold of u_ff separates plant and trajectory, so the error is
// first order in the period (convergence check: 10x shorter period, about 10x smaller error).
TEST(ClosedLoop, FeedForwardOnAnIdealPlantConvergesWithThePeriod) {
  const RobotParams p;
  double max_error[2];
  int i = 0;
  for (double dt : {0.02, 0.002}) {
    const Trajectory traj = test::quintic_move(p, Vec2(-2.2, 0.4), Vec2(-1.2, -0.6), 3.0, dt);
    SimulatedRobot robot(p, PlantConfig::ideal());
    FeedForwardController ff(p, traj);
    ClosedLoop loop(p, traj);
    const RunSummary s = loop.run(ff, robot);
    EXPECT_TRUE(s.completed);
    EXPECT_EQ(s.steps, traj.samples.size());
    EXPECT_EQ(loop.log()[0].e_ee, 0.0);
    max_error[i++] = s.max_e_ee_true;
  }
  EXPECT_LT(max_error[0], 0.02);
  EXPECT_LT(max_error[1], max_error[0] / 5.0);
}

TEST(ClosedLoop, PidReducesTheErrorThatMismatchLeavesUnderFeedForward) {
  const RobotParams p;
  const Trajectory traj = swing(p);
  SimulatedRobot robot(p, PlantConfig{});  // default mismatch
  FeedForwardController ff(p, traj);
  PidController pid(p, traj, PidConfig{});
  ClosedLoop loop(p, traj);
  const RunSummary s_ff = loop.run(ff, robot);
  const RunSummary s_pid = loop.run(pid, robot);
  EXPECT_TRUE(s_pid.completed);
  EXPECT_GT(s_ff.max_e_ee, 0.02);
  EXPECT_LT(s_pid.max_e_ee, 0.5 * s_ff.max_e_ee);
}

// The PID baseline on the default (mismatched) plant, ready to run. Member order is construction
// order: the controller and the loop refer to `traj`.
struct PidRun {
  explicit PidRun(Trajectory t = swing(RobotParams{})) : traj(std::move(t)) {}
  const RobotParams p;
  const Trajectory traj;
  SimulatedRobot robot{p, PlantConfig{}};
  PidController pid{p, traj, PidConfig{}};
  ClosedLoop loop{p, traj};
};

TEST(ClosedLoop, LogColumnsAreConsistentWithTheTrajectory) {
  PidRun r;
  auto& [p, traj, robot, pid, loop] = r;
  const RunSummary s = loop.run(pid, robot);
  const std::string csv = to_run_log_csv(loop.log());
  EXPECT_EQ(csv.rfind("t,q1_des,q2_des,qd1_des,qd2_des,q1,q2,qd1,qd2,u1,u2,u1_ff,u2_ff,e_ee", 0),
            0u);
  EXPECT_EQ(static_cast<std::size_t>(std::count(csv.begin(), csv.end(), '\n')), s.steps + 1);
  for (std::size_t k = 0; k < s.steps; ++k) {
    EXPECT_EQ(loop.log()[k].q_des, traj.samples[k].q);
    EXPECT_LE(loop.log()[k].u.cwiseAbs().maxCoeff(), p.u_max[0]);
  }
}

TEST(ClosedLoop, StopRequestEndsTheRunWithASafeStop) {
  PidRun r;
  auto& [p, traj, robot, pid, loop] = r;
  std::stop_source stop;
  stop.request_stop();
  LoopOptions opts;
  opts.stop = stop.get_token();
  const RunSummary s = loop.run(pid, robot, opts);
  EXPECT_FALSE(s.completed);
  EXPECT_EQ(s.stop_reason, "stopped by request");
  EXPECT_TRUE(robot.braked());
}

// Pacing is a correctness property (the server's live runs follow the wall clock): a paced run can
// never finish before its samples are due. Only this lower bound is checked, never a speed.
TEST(ClosedLoop, PacedRunFollowsTheWallClock) {
  PidRun r(test::quintic_move(RobotParams{}, Vec2(-2.2, 0.4), Vec2(-2.0, 0.2), 0.3, 0.02));
  auto& [p, traj, robot, pid, loop] = r;
  LoopOptions opts;
  opts.pace_to_wall_clock = true;
  const auto t0 = std::chrono::steady_clock::now();
  const RunSummary s = loop.run(pid, robot, opts);
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(s.completed);
  EXPECT_GE(elapsed, traj.duration() - 1e-3);
  // The plant lives on the wall clock: it has been integrated up to the last sample's wake-up.
  EXPECT_GE(robot.time(), traj.duration() - 1e-9);
}

TEST(ClosedLoop, RunAllocatesNothingAfterSetup) {
  PidRun r;
  auto& [p, traj, robot, pid, loop] = r;
  test::AllocationCounter counter;
  const RunSummary s = loop.run(pid, robot);
  EXPECT_EQ(counter.allocations(), 0u);
  EXPECT_TRUE(s.completed);
}

// Without anti-windup the integrator winds up while the current saturates; with it, the error
// recovers faster once the limit is released (the comparison the paper makes for PID).
TEST(ClosedLoop, AntiWindupRecoversFasterThanAWoundUpIntegrator) {
  RobotParams p;
  const Trajectory traj = test::quintic_move(p, Vec2(-2.4, 0.0), Vec2(-0.9, 0.0), 1.6, 0.02, 2.0);
  // Limit joint 1 between what holding the arm needs and what the acceleration phase needs.
  // Both measured on the plant's true parameters.
  const RobotParams truth = plant_truth(p, PlantConfig{});
  double peak = 0.0, hold_max = 0.0;
  for (const auto& smp : traj.samples) {
    peak = std::max(peak, std::abs(inverse_dynamics(truth, smp.q, smp.qd, smp.qdd)[0]));
    hold_max =
        std::max(hold_max, std::abs(inverse_dynamics(truth, smp.q, Vec2::Zero(), Vec2::Zero())[0]));
  }
  RobotParams tight = p;
  tight.u_max = Vec2(hold_max + 0.4 * (peak - hold_max), 4.0);
  SimulatedRobot robot(tight, PlantConfig{});
  PidConfig with;
  PidConfig without = with;
  without.anti_windup = false;
  PidController a(tight, traj, with), b(tight, traj, without);
  ClosedLoop loop(tight, traj);
  const RunSummary s_with = loop.run(a, robot);
  const RunSummary s_without = loop.run(b, robot);
  EXPECT_GT(s_with.constrained_steps, 0);
  EXPECT_LT(s_with.rms_e_ee, s_without.rms_e_ee);
}

// Hand-computed summary (mean of the two finite estimates, elementwise maximum): the error step's
// NaN estimate, as MpcController reports it when its estimator diverged, stays out of it.
TEST(RunMetrics, DisturbanceSummaryMatchesHandComputedFiguresAndLeavesOutANonFiniteEstimate) {
  RunMetrics m(8);
  RunLogRow r;
  r.has_disturbance = true;
  r.disturbance = Vec2(0.5, -1.0);
  m.add(r);
  r.disturbance = Vec2(-0.25, 0.5);
  m.add(r);
  r.status = StepStatus::Error;
  r.disturbance = Vec2(std::numeric_limits<double>::quiet_NaN(), 3.0);
  m.add(r);
  const RunSummary s = m.summary();
  EXPECT_EQ(s.steps, 3u);
  ASSERT_TRUE(s.disturbance_estimated);
  EXPECT_DOUBLE_EQ(s.disturbance_mean[0], 0.125);
  EXPECT_DOUBLE_EQ(s.disturbance_mean[1], -0.25);
  EXPECT_DOUBLE_EQ(s.disturbance_final[0], -0.25);
  EXPECT_DOUBLE_EQ(s.disturbance_final[1], 0.5);
  EXPECT_DOUBLE_EQ(s.disturbance_max_abs[0], 0.5);
  EXPECT_DOUBLE_EQ(s.disturbance_max_abs[1], 1.0);
}

}  // namespace
}  // namespace armop::control
