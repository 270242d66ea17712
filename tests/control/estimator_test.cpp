#include "armop/control/estimator.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "alloc_guard.hpp"
#include "armop/control/linearization.hpp"
#include "armop/control/simulated_robot.hpp"
#include "expect_error.hpp"
#include "scenario_trajectory.hpp"

namespace armop::control {
namespace {

// Runs the estimator against the plant, which receives u_ff + offset while the estimator is told
// u_ff: the offset is a constant input disturbance the filter must identify.
struct FilterRun {
  Vec2 d_final;
  double rms_velocity_error_kf = 0.0;
  double rms_velocity_error_encoder = 0.0;
  double max_position_error_kf = 0.0;
};

FilterRun run_filter(const PlantConfig& plant, const Vec2& offset, const EstimatorConfig& cfg) {
  const RobotParams p;
  const double dt = 0.02;
  const Trajectory traj = test::scenario2_trajectory(p, dt);
  const LtvModel ltv(p, traj);
  SimulatedRobot robot(p, plant);
  robot.reset(traj.state(0));
  StateEstimator est(p, dt, cfg);
  FilterRun r;
  double sum_kf = 0.0, sum_enc = 0.0;
  int n = 0;
  Vec2 u_prev = Vec2::Zero();
  for (std::size_t k = 0; k + 1 < traj.samples.size(); ++k) {
    JointState m;
    EXPECT_EQ(robot.read_state(m), RobotStatus::Ok);
    if (k == 0) {
      Vec4 x0;
      x0 << m.q, m.qd;
      est.reset(x0);
    } else {
      est.predict(u_prev, ltv.at(k - 1).A_d, ltv.at(k - 1).B_d);
      est.update(m);
    }
    const Vec4& x = robot.true_state();
    if (k > 50) {  // after the initial transient (0.5 s with d unknown)
      sum_kf += (est.state().tail<2>() - x.tail<2>()).squaredNorm();
      sum_enc += (m.qd - x.tail<2>()).squaredNorm();
      r.max_position_error_kf =
          std::max(r.max_position_error_kf, (est.state().head<2>() - x.head<2>()).norm());
      ++n;
    }
    // Open loop the arm falls away from the upright goal; a PD on the true state keeps it near
    // the reference. The estimator is told what was commanded, the plant also gets the offset.
    const Vec4 e = traj.state(k) - x;
    const Vec2 fb = 10.0 * e.head<2>() + 0.5 * e.tail<2>();
    const Vec2 u_told = traj.samples[k].u_ff + fb;
    EXPECT_EQ(robot.apply_currents(u_told + offset), RobotStatus::Ok);
    robot.advance(dt);
    u_prev = u_told;
  }
  r.d_final = est.disturbance();
  r.rms_velocity_error_kf = std::sqrt(sum_kf / n);
  r.rms_velocity_error_encoder = std::sqrt(sum_enc / n);
  return r;
}

// Independent check: a known, constant input offset applied to a plant that equals the model
// (no other mismatch) must be recovered by the disturbance states.
TEST(StateEstimator, RecoversAKnownConstantInputDisturbance) {
  PlantConfig plant = PlantConfig::ideal();
  plant.quantize = true;
  const Vec2 offset(0.3, -0.2);
  const FilterRun r = run_filter(plant, offset, EstimatorConfig{});
  EXPECT_NEAR(r.d_final[0], offset[0], 0.03);
  EXPECT_NEAR(r.d_final[1], offset[1], 0.03);
  EXPECT_LT(r.max_position_error_kf, 1e-3);
}

// Against the truth of the simulated plant: the filter's velocity beats the 0.04 rad/s encoder
// steps, with the default mismatch (payload, friction, motor constant) and quantisation.
TEST(StateEstimator, VelocityEstimateIsBetterThanTheQuantisedEncoderUnderMismatch) {
  const FilterRun r = run_filter(PlantConfig{}, Vec2::Zero(), EstimatorConfig{});
  EXPECT_LT(r.rms_velocity_error_kf, 0.7 * r.rms_velocity_error_encoder)
      << "kf " << r.rms_velocity_error_kf << " encoder " << r.rms_velocity_error_encoder;
}

TEST(StateEstimator, WithoutDisturbanceStatesTheEstimateStaysZero) {
  EstimatorConfig cfg;
  cfg.disturbance = false;
  PlantConfig plant = PlantConfig::ideal();
  const FilterRun r = run_filter(plant, Vec2(0.3, 0.0), cfg);
  EXPECT_EQ(r.d_final, Vec2::Zero());
}

TEST(StateEstimator, PredictAndUpdateDoNotAllocate) {
  const RobotParams p;
  StateEstimator est(p, 0.02, EstimatorConfig{});
  Mat4 A_d = Mat4::Identity();
  Mat42 B_d = Mat42::Constant(1e-3);
  JointState m;
  m.q = Vec2(0.1, -0.2);
  armop::test::AllocationCounter counter;
  est.reset(Vec4::Zero());
  for (int i = 0; i < 5000; ++i) {
    est.predict(Vec2(1.0, 0.5), A_d, B_d);
    est.update(m);
  }
  EXPECT_EQ(counter.allocations(), 0u);
  EXPECT_TRUE(est.state().allFinite());
}

TEST(StateEstimator, RejectsImplausibleNoiseSettingsNamingTheKey) {
  const RobotParams p;
  EstimatorConfig cfg;
  cfg.velocity_noise = -1.0;
  try {
    StateEstimator est(p, 0.02, cfg);
    FAIL() << "expected an exception";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest);
    EXPECT_EQ(e.field(), "velocity_noise");
    EXPECT_NE(std::string(e.what()).find("control.estimator.velocity_noise"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("got -1"), std::string::npos) << e.what();
  }
  EXPECT_ERROR(StateEstimator(p, 0.0, EstimatorConfig{}), ErrorKind::InvalidRequest, "dt");
}

}  // namespace
}  // namespace armop::control
