#include "armop/control/simulated_robot.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "armop/model/dynamics.hpp"
#include "expect_error.hpp"

namespace armop::control {
namespace {

RobotParams frictionless() {
  RobotParams p;
  for (auto& f : p.friction) f.a1 = f.a2 = f.a4 = 0.0;
  return p;
}

double energy(const RobotParams& p, const Vec4& x) {
  return kinetic_energy(p, x.head<2>(), x.tail<2>()) + potential_energy(p, x.head<2>());
}

// Independent check: total mechanical energy is conserved without friction and input.
TEST(SimulatedRobot, EnergyIsConservedWithoutFrictionAndInputOverFiveSeconds) {
  PlantConfig cfg = PlantConfig::ideal();
  cfg.payload = 0.5;  // exercise the payload terms too
  SimulatedRobot robot(frictionless(), cfg);
  const RobotParams& truth = robot.truth();
  Vec4 x0;
  x0 << 0.9, -1.3, 0.5, 1.0;  // a chaotic double-pendulum swing through the hanging pose
  robot.reset(x0);
  // Normalise by the energy above the lowest configuration (alpha = pi, beta = 0).
  const double e_min = potential_energy(truth, Vec2(RobotParams::kPi, 0.0));
  const double e0 = energy(truth, x0);
  double worst = 0.0;
  for (int k = 0; k < 250; ++k) {
    robot.advance(0.02);
    worst = std::max(worst, std::abs(energy(truth, robot.true_state()) - e0) / (e0 - e_min));
  }
  EXPECT_NEAR(robot.time(), 5.0, 1e-9);
  EXPECT_LT(worst, 1e-6);
  // It did move a lot (not a trivially conserved rest state).
  EXPECT_GT((robot.true_state().head<2>() - x0.head<2>()).norm(), 0.5);
}

TEST(SimulatedRobot, MismatchIsAppliedToTheTruth) {
  const RobotParams model;
  PlantConfig cfg;  // default mismatch
  const RobotParams t = plant_truth(model, cfg);
  EXPECT_DOUBLE_EQ(t.payload, 0.5);
  EXPECT_DOUBLE_EQ(t.friction[0].a2, 1.3 * model.friction[0].a2);
  EXPECT_DOUBLE_EQ(t.friction[1].a3, model.friction[1].a3);  // shape unchanged, only the scale
  EXPECT_DOUBLE_EQ(t.motor_constant[1], 0.95 * 0.07);
}

// Held input: with u = u_ff of a static pose the ideal plant stays put (inverse dynamics check).
TEST(SimulatedRobot, HoldsAStaticPoseUnderItsInverseDynamicsCurrent) {
  const RobotParams p;
  SimulatedRobot robot(p, PlantConfig::ideal());
  const Vec2 q(-0.8, 0.6);
  Vec4 x;
  x << q, 0.0, 0.0;
  robot.reset(x);
  ASSERT_EQ(robot.apply_currents(inverse_dynamics(p, q, Vec2::Zero(), Vec2::Zero())),
            RobotStatus::Ok);
  robot.advance(0.5);
  EXPECT_LT((robot.true_state().head<2>() - q).norm(), 1e-9);
}

TEST(SimulatedRobot, SaturatesCurrentAndRejectsNonFiniteCommands) {
  SimulatedRobot robot(RobotParams{}, PlantConfig::ideal());
  robot.reset(Vec4::Zero());
  ASSERT_EQ(robot.apply_currents(Vec2(10.0, -7.0)), RobotStatus::Ok);
  EXPECT_EQ(robot.applied_current(), Vec2(4.0, -4.0));
  EXPECT_EQ(robot.apply_currents(Vec2(std::nan(""), 0.0)), RobotStatus::Fault);
  EXPECT_EQ(robot.applied_current(), Vec2::Zero());
  EXPECT_TRUE(robot.braked());
}

TEST(SimulatedRobot, EncoderQuantisesPositionAndVelocity) {
  PlantConfig cfg = PlantConfig::ideal();
  cfg.quantize = true;
  cfg.joint_offsets = Vec2(0.01, -0.02);
  SimulatedRobot robot(RobotParams{}, cfg);
  Vec4 x;
  x << 0.123456, -0.5, 0.31, -0.05;
  robot.reset(x, 1.5);
  JointState s;
  ASSERT_EQ(robot.read_state(s), RobotStatus::Ok);
  EXPECT_DOUBLE_EQ(s.t, 1.5);
  const double rp = 2.0 * RobotParams::kPi / 65536.0;
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(std::remainder(s.q[i], rp), 0.0, 1e-12);
    EXPECT_LE(std::abs(s.q[i] - (x[i] - cfg.joint_offsets[i])), rp / 2 + 1e-15);
    EXPECT_NEAR(std::remainder(s.qd[i], 0.04), 0.0, 1e-12);
  }
  EXPECT_DOUBLE_EQ(s.qd[0], 0.32);
  EXPECT_DOUBLE_EQ(s.qd[1], -0.04);
}

TEST(SimulatedRobot, InputDelayShiftsTheZeroOrderHoldExactly) {
  PlantConfig cfg = PlantConfig::ideal();
  cfg.io_delay = 0.015;
  const RobotParams p;
  SimulatedRobot delayed(p, cfg), reference(p, PlantConfig::ideal());
  Vec4 x;
  x << -0.5, 0.4, 0.0, 0.0;
  delayed.reset(x);
  reference.reset(x);
  // Reference: zero current for 15 ms, then 2 A; delayed: 2 A commanded at t = 0.
  ASSERT_EQ(delayed.apply_currents(Vec2(2.0, 2.0)), RobotStatus::Ok);
  delayed.advance(0.01);
  EXPECT_EQ(delayed.applied_current(), Vec2::Zero());
  delayed.advance(0.03);
  reference.advance(0.015);
  ASSERT_EQ(reference.apply_currents(Vec2(2.0, 2.0)), RobotStatus::Ok);
  reference.advance(0.025);
  EXPECT_EQ(delayed.applied_current(), Vec2(2.0, 2.0));
  EXPECT_LT((delayed.true_state() - reference.true_state()).norm(), 1e-12);
}

TEST(SimulatedRobot, SafeStopBrakesTheArmWhereItIs) {
  SimulatedRobot robot(RobotParams{}, PlantConfig{});
  Vec4 x;
  x << -1.0, 0.5, 0.3, -0.2;
  robot.reset(x);
  robot.advance(0.1);
  const Vec2 q_stop = robot.true_state().head<2>();
  robot.safe_stop();
  robot.advance(1.0);
  EXPECT_EQ(robot.true_state().head<2>(), q_stop);
  EXPECT_EQ(robot.true_state().tail<2>(), Vec2::Zero());
  EXPECT_EQ(robot.apply_currents(Vec2(1.0, 1.0)), RobotStatus::Fault);
}

TEST(SimulatedRobot, RejectsImplausiblePlantConfiguration) {
  PlantConfig cfg;
  cfg.max_substep = 0.01;  // the issue bounds substeps at 1 ms
  EXPECT_ERROR(SimulatedRobot(RobotParams{}, cfg), ErrorKind::InvalidRequest, "max_substep");
  cfg = PlantConfig{};
  cfg.payload = -1.0;
  EXPECT_ERROR(SimulatedRobot(RobotParams{}, cfg), ErrorKind::InvalidRequest, "payload");
}

}  // namespace
}  // namespace armop::control
