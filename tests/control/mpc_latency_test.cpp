// MpcController's forward prediction over a measurement's age (issue 12: a camera frame is
// stamped with its exposure time and handed over later). Checked against independent methods:
//  * age 0: the estimator driven by hand exactly as before forward prediction existed (one time
//    update with the previous input over the time since the previous measurement, then the
//    measurement) gives the very same state the prediction starts from;
//  * age L: the state the prediction starts from equals the test's own integration of the model
//    (the midpoint rule at 20 us, not the estimator's RK4) from the estimate at the measurement
//    over L under the inputs the controller applied in that window, and on an ideal plant with
//    exact delayed measurements it is the plant's true state now;
//  * a held frame (same stamp, larger age) updates nothing and is only carried further forward.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "alloc_guard.hpp"
#include "armop/control/mpc.hpp"
#include "armop/control/closed_loop.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/model/config_reader.hpp"
#include "armop/model/dynamics.hpp"
#include "scenario_trajectory.hpp"

namespace armop::control {
namespace {

constexpr double kDt = 0.02;

// The test's plant and second integrator: the explicit midpoint rule (2nd order, not the
// estimator's RK4) at a fixed 20 us step of eq. 14.
Vec4 integrate(const RobotParams& p, Vec4 x, const Vec2& u, double span) {
  const int n = std::max(1, static_cast<int>(std::round(span / 2e-5)));
  const double h = span / n;
  for (int i = 0; i < n; ++i) x += h * state_derivative(p, x + 0.5 * h * state_derivative(p, x, u), u);
  return x;
}

MpcConfig exact_model_config(LatencyPrediction latency = LatencyPrediction::Model) {
  MpcConfig c;
  c.dt = kDt;
  c.latency_prediction = latency;
  c.model_friction_scale = 1.0;  // the prediction's model is the plant's
  // The friction's tanh is stiff near rest (slope 200 Nm s/rad): with the default 5 ms RK4 step
  // the integrators would differ by their own error, not by what they integrate.
  c.estimator.max_substep = 1e-4;
  return c;
}

TEST(MpcLatency, ZeroAgeIsTheOneStepUpdateOfAHandDrivenEstimator) {
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, kDt);
  const MpcConfig cfg = exact_model_config();
  MpcController mpc(p, traj, cfg);
  StateEstimator ref(p, kDt, cfg.estimator);  // friction scale 1: the MPC's own model
  SimulatedRobot robot(p, PlantConfig{});
  place_at_start(robot, traj);
  Vec2 u_prev = traj.samples.front().u_ff;
  std::size_t k_prev = 0;
  double t_prev = 0.0;
  for (std::size_t k = 0; k < 300; ++k) {
    JointState m;
    ASSERT_EQ(robot.read_state(m), RobotStatus::Ok);
    m.t = static_cast<double>(k) * kDt;
    Vec4 y;
    y << m.q, m.qd;
    if (k == 0) {
      ref.reset(y);
    } else {
      const LtvSample& s = mpc.ltv_model().at(k_prev);
      ref.predict(u_prev, s.A_d, s.B_d, m.t - t_prev);
      ref.update(m);
    }
    ControlTick tick;
    ASSERT_NE(mpc.step(m, tick), StepStatus::Error);
    ASSERT_EQ(mpc.state_used(), ref.state()) << "sample " << k;
    EXPECT_EQ(mpc.prediction_time(), m.t);
    u_prev = tick.u;
    k_prev = k;
    t_prev = m.t;
    ASSERT_EQ(robot.apply_currents(tick.u), RobotStatus::Ok);
    robot.advance(kDt);
  }
}

// The ideal plant integrated by the test; each sample the controller gets the exact state of
// `latency` ago, stamped then, with that age; every third sample (from 100 on) it gets the
// previous measurement again (a held frame) with the age grown by one period.
struct DelayedRun {
  double max_predicted_error = 0.0;  // |state_used - true state now|, worst component
  double max_delay_error = 0.0;      // |measurement - true state now|: what no prediction leaves
  double max_second_method = 0.0;    // |state_used - test's own forward integration|
  double max_position_predicted_error = 0.0, max_position_delay_error = 0.0;  // angles only
  int held = 0;
};

DelayedRun run_delayed(double latency, LatencyPrediction how = LatencyPrediction::Model,
                       bool with_held_frames = true) {
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, kDt);
  MpcController mpc(p, traj, exact_model_config(how));
  const double sub = 1e-3;  // the truth is kept every 1 ms (latency a multiple of it)
  std::vector<Vec4> truth;  // truth[i] at i * sub - 1 s (the arm rests at the start before 0)
  const int before = 1000;
  truth.assign(static_cast<std::size_t>(before) + 1, traj.state(0));
  Vec4 x = traj.state(0);
  auto truth_at = [&](double t) {
    return truth[static_cast<std::size_t>(std::lround(t / sub)) + before];
  };
  struct Applied {
    double t;
    Vec2 u;
  };
  std::vector<Applied> applied{{-1e9, traj.samples.front().u_ff}};  // u(-1) before the start
  DelayedRun r;
  JointState last;
  const int lag = static_cast<int>(std::lround(latency / sub));
  for (std::size_t k = 0; k < 400; ++k) {
    const double t_now = static_cast<double>(k) * kDt;
    JointState m;
    const bool hold = with_held_frames && k >= 100 && k % 3 == 0;
    if (hold) {
      m = last;
      m.age = t_now - m.t;
      ++r.held;
    } else {
      const double t_meas = t_now - lag * sub;
      const Vec4 xm = truth_at(t_meas);
      m.t = t_meas;
      m.q = xm.head<2>();
      m.qd = xm.tail<2>();
      m.age = t_now - t_meas;
    }
    const Vec4 estimate_before = mpc.estimate_at_measurement();
    ControlTick tick;
    EXPECT_NE(mpc.step(m, tick), StepStatus::Error);
    if (hold) {
      EXPECT_EQ(mpc.estimate_at_measurement(), estimate_before) << "held frame updated";
    }
    EXPECT_EQ(mpc.prediction_time(), t_now);
    // Second method: the estimate at the measurement carried forward by the test's integrator
    // under the inputs applied in [m.t, t_now] plus the controller's disturbance estimate.
    Vec4 xf = mpc.estimate_at_measurement();
    double t = m.t;
    if (how == LatencyPrediction::Velocity) xf.head<2>() += xf.tail<2>() * m.age;
    for (std::size_t i = 0; how == LatencyPrediction::Model && i < applied.size(); ++i) {
      const double t_end = i + 1 < applied.size() ? std::min(applied[i + 1].t, t_now) : t_now;
      if (t_end <= t) continue;
      xf = integrate(p, xf, applied[i].u + mpc.disturbance_estimate(), t_end - t);
      t = t_end;
    }
    r.max_second_method =
        std::max(r.max_second_method, (mpc.state_used() - xf).cwiseAbs().maxCoeff());
    Vec4 y;
    y << m.q, m.qd;
    r.max_predicted_error = std::max(r.max_predicted_error,
                                     (mpc.state_used() - truth_at(t_now)).cwiseAbs().maxCoeff());
    r.max_delay_error = std::max(r.max_delay_error, (y - truth_at(t_now)).cwiseAbs().maxCoeff());
    r.max_position_predicted_error =
        std::max(r.max_position_predicted_error,
                 (mpc.state_used() - truth_at(t_now)).head<2>().cwiseAbs().maxCoeff());
    r.max_position_delay_error = std::max(
        r.max_position_delay_error, (y - truth_at(t_now)).head<2>().cwiseAbs().maxCoeff());
    applied.push_back({t_now, tick.u});
    if (!hold) last = m;
    // The plant under this input until the next sample, kept every millisecond.
    for (int i = 0; i < static_cast<int>(std::lround(kDt / sub)); ++i) {
      x = integrate(p, x, tick.u, sub);
      truth.push_back(x);
    }
  }
  return r;
}

TEST(MpcLatency, DelayedMeasurementIsCarriedToNowAsTheModelIntegratedOverTheLatency) {
  const DelayedRun r = run_delayed(0.008);
  EXPECT_GT(r.held, 50);
  // Against the test's own midpoint integration under the same inputs: integrator differences.
  EXPECT_LT(r.max_second_method, 1e-7);
  // Against the plant: a measurement 8 ms (or a held 28 ms) old is off by its motion over the
  // latency; carried forward it is the true state now up to the estimator's filtering.
  EXPECT_GT(r.max_delay_error, 3e-3);
  EXPECT_LT(r.max_predicted_error, 1e-4);
}

TEST(MpcLatency, ZeroLatencyDelayedRunHasNothingToPredict) {
  for (LatencyPrediction how :
       {LatencyPrediction::Model, LatencyPrediction::Velocity, LatencyPrediction::None}) {
    const DelayedRun r = run_delayed(0.0, how);
    EXPECT_LT(r.max_second_method, 1e-7) << to_string(how);
  }
}

// Constant velocity: q + qd L from the estimate (closed form): the angles are right to the
// acceleration's qdd L^2 / 2, the velocity keeps its qdd L; none: the estimate as it is. (Here
// without held frames: on this exact model, the velocity prediction with 28 ms held frames every
// third sample lets the default MpcConfig oscillate, the model's does not.)
TEST(MpcLatency, VelocityPredictionIsTheClosedFormAndNoneIsTheEstimate) {
  const DelayedRun v = run_delayed(0.008, LatencyPrediction::Velocity, false);
  EXPECT_LT(v.max_second_method, 1e-12);
  EXPECT_GT(v.max_position_delay_error, 1e-3);
  EXPECT_LT(v.max_position_predicted_error, 0.02 * v.max_position_delay_error);
  const DelayedRun n = run_delayed(0.008, LatencyPrediction::None, false);
  EXPECT_LT(n.max_second_method, 1e-12);
  EXPECT_GT(n.max_position_predicted_error, 0.5 * n.max_position_delay_error);
}

// An MPC on scenario 2 that has taken its first measurement (at rest at the start).
struct Started {
  RobotParams p;
  Trajectory traj = test::scenario2_trajectory(p, kDt);
  MpcController mpc{p, traj, exact_model_config()};
  JointState m;
  ControlTick tick;
  Started() {
    m.q = traj.samples.front().q;
    EXPECT_NE(mpc.step(m, tick), StepStatus::Error);
  }
};

TEST(MpcLatency, ForwardPredictionAllocatesNothing) {
  Started s;
  test::AllocationCounter counter;
  for (std::size_t k = 1; k < 200; ++k) {
    // Frames 9 ms old; every tenth sample from 100 on the frame of 10 samples ago held again
    // (0.2 s: ten ring pieces to integrate over).
    const bool held = k >= 100 && k % 10 == 0;
    s.m.t = static_cast<double>(held ? k - 10 : k) * kDt - 0.009;
    s.m.age = static_cast<double>(k) * kDt - s.m.t;
    (void)s.mpc.step(s.m, s.tick);
  }
  EXPECT_EQ(counter.allocations(), 0u);
}

TEST(MpcLatency, NegativeOrNonFiniteAgeIsAnError) {
  Started s;
  s.m.t = kDt;
  s.m.age = -0.001;
  EXPECT_EQ(s.mpc.step(s.m, s.tick), StepStatus::Error);
  s.m.age = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(s.mpc.step(s.m, s.tick), StepStatus::Error);
}

TEST(MpcLatency, SceneKeyChoosesTheLatencyPrediction) {
  auto load = [](const std::string& yaml) {
    return load_mpc_config(ConfigNode::parse(yaml, "scene.yaml").child("control"));
  };
  EXPECT_EQ(load("control: {}\n").latency_prediction, LatencyPrediction::Model);
  EXPECT_EQ(load("control:\n  latency_prediction: velocity\n").latency_prediction,
            LatencyPrediction::Velocity);
  EXPECT_EQ(load("control:\n  latency_prediction: model\n").latency_prediction,
            LatencyPrediction::Model);
  EXPECT_EQ(load("control:\n  latency_prediction: none\n").latency_prediction,
            LatencyPrediction::None);
  try {
    (void)load("control:\n  latency_prediction: smith\n");
    ADD_FAILURE() << "no error for an unknown latency prediction";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("control.latency_prediction"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace armop::control
