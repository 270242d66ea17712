// The MPC against the simulated plant on the paper's scenario 2 (Section 6.2): accuracy bounds,
// not timings. The loop is the one of Algorithm 1: read -> step -> apply -> advance(dt).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <optional>

#include "armop/control/mpc.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/model/kinematics.hpp"
#include "scenario_trajectory.hpp"

namespace armop::control {
namespace {

struct LoopResult {
  double max_error = 0.0;  // end-effector, eq. 33 [m]
  double rms_error = 0.0;  // [m]
  double max_input = 0.0;  // [A]
  std::uint64_t fallbacks = 0;
};

// With cfg == nullptr the plant gets the feed-forward u_ff alone.
LoopResult run(const MpcConfig* cfg, const PlantConfig& plant, double dt) {
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, dt);
  SimulatedRobot robot(p, plant);
  robot.reset(traj.state(0));  // x(0) = x_des(0)
  std::optional<MpcController> mpc;
  if (cfg != nullptr) mpc.emplace(p, traj, *cfg);
  LoopResult r;
  double sum = 0.0;
  for (std::size_t k = 0; k < traj.samples.size(); ++k) {
    JointState m;
    EXPECT_EQ(robot.read_state(m), RobotStatus::Ok);
    Vec2 u = traj.samples[k].u_ff;
    if (mpc) {
      ControlTick tick;
      EXPECT_NE(mpc->step(m, tick), StepStatus::Error);
      u = tick.u;
    }
    EXPECT_EQ(robot.apply_currents(u), RobotStatus::Ok);
    r.max_input = std::max(r.max_input, u.cwiseAbs().maxCoeff());
    robot.advance(dt);
    const double e = (end_effector(p, robot.true_state().head<2>()) -
                      end_effector(p, traj.state(k + 1).head<2>()))
                         .norm();
    r.max_error = std::max(r.max_error, e);
    sum += e * e;
  }
  r.rms_error = std::sqrt(sum / static_cast<double>(traj.samples.size()));
  if (mpc) r.fallbacks = mpc->stats().fallbacks;
  return r;
}

MpcConfig paper_with(Prediction pred) {
  MpcConfig c = MpcConfig::paper();
  c.prediction = pred;
  return c;
}

TEST(MpcClosedLoop, FeedForwardAloneFallsAwayFromTheUprightGoalUnderMismatch) {
  const LoopResult ff = run(nullptr, PlantConfig{}, 0.02);
  EXPECT_GT(ff.max_error, 0.1);
}

// The acceptance bound of armop's default controller: <= 5 mm with the default mismatch at
// 20 ms (measured about 1 mm).
TEST(MpcClosedLoop, DefaultControllerStaysWithinFiveMillimetresUnderDefaultMismatch) {
  const MpcConfig cfg;
  const LoopResult r = run(&cfg, PlantConfig{}, 0.02);
  EXPECT_LE(r.max_error, 5e-3) << "rms " << r.rms_error;
  EXPECT_LT(r.max_input, 3.0);
  EXPECT_EQ(r.fallbacks, 0u);
}

// Without mismatch the frozen prediction still errs by the reference's own motion it omits
// (measured ~20 mm), the time-varying prediction does not (measured < 0.1 mm).
TEST(MpcClosedLoop, FrozenPredictionIsWorseThanTimeVaryingWithoutMismatch) {
  const MpcConfig frozen = paper_with(Prediction::Frozen);
  const MpcConfig varying = paper_with(Prediction::TimeVarying);
  const LoopResult f = run(&frozen, PlantConfig::ideal(), 0.02);
  const LoopResult v = run(&varying, PlantConfig::ideal(), 0.02);
  EXPECT_GT(f.max_error, 10e-3);
  EXPECT_LT(v.max_error, 2e-3);
  EXPECT_GT(f.max_error, 10.0 * v.max_error);
}

// The paper's controller with the default mismatch: bounded but far from the goal (measured
// ~30 mm frozen, ~23 mm time-varying: a steady error that only offset-free estimation removes).
TEST(MpcClosedLoop, PaperSettingsStayBoundedUnderMismatch) {
  const MpcConfig frozen = paper_with(Prediction::Frozen);
  const MpcConfig varying = paper_with(Prediction::TimeVarying);
  const LoopResult f = run(&frozen, PlantConfig{}, 0.02);
  const LoopResult v = run(&varying, PlantConfig{}, 0.02);
  EXPECT_LT(f.max_error, 50e-3);
  EXPECT_LT(v.max_error, 40e-3);
  EXPECT_GT(v.max_error, 10e-3);
  EXPECT_LT(v.max_error, f.max_error);
}

TEST(MpcClosedLoop, OffsetFreeEstimationRemovesMostOfTheMismatchError) {
  MpcConfig with;
  MpcConfig without;
  without.offset_free = false;
  const LoopResult a = run(&with, PlantConfig{}, 0.02);
  const LoopResult b = run(&without, PlantConfig{}, 0.02);
  EXPECT_LT(a.max_error, 0.5 * b.max_error) << a.max_error << " vs " << b.max_error;
}

// The vision rate (200 ms): the paper measured 90 mm on hardware. Softer weights (the default's
// Q/10) with time-varying prediction, offset-free estimation and the dissipative friction tangent
// (measured ~20 mm).
TEST(MpcClosedLoop, TwoHundredMillisecondSamplingStaysBoundedWithSofterWeights) {
  MpcConfig cfg;
  cfg.dt = 0.2;
  cfg.Q = Vec4(1e3, 1e3, 1.0, 1.0).asDiagonal();
  cfg.estimator.acceleration_noise = 2.0;
  const LoopResult r = run(&cfg, PlantConfig{}, 0.2);
  EXPECT_LT(r.max_error, 60e-3) << "rms " << r.rms_error;
  EXPECT_EQ(r.fallbacks, 0u);
}

}  // namespace
}  // namespace armop::control

namespace armop::control {
namespace {

// Closed form of the two readings of cost (22): read literally (states l = k..k+N-1) the state at
// k+N is unweighted, so its last increment is zero and N + 1 literal is exactly N shifted. Whole
// closed-loop runs must coincide to round-off.
TEST(MpcClosedLoop, LiteralCostWithNPlusOneEqualsShiftedCostWithN) {
  MpcConfig shifted = MpcConfig::paper();
  shifted.horizon = 5;
  MpcConfig literal = shifted;
  literal.printed_cost_indexing = true;
  literal.horizon = 6;
  const LoopResult a = run(&shifted, PlantConfig{}, 0.02);
  const LoopResult b = run(&literal, PlantConfig{}, 0.02);
  EXPECT_NEAR(a.max_error, b.max_error, 1e-9);
  EXPECT_NEAR(a.rms_error, b.rms_error, 1e-9);
  EXPECT_NEAR(a.max_input, b.max_input, 1e-9);
}

}  // namespace
}  // namespace armop::control
