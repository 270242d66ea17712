#include "armop/control/mpc.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <random>
#include <string>

#include "alloc_guard.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/model/config_reader.hpp"
#include "scenario_trajectory.hpp"

namespace armop::control {
namespace {

// Controllers step on the measurement's time: sample k of a 20 ms trajectory is at k * 0.02 s.
JointState stamp(JointState m, std::size_t k, double dt = 0.02) {
  m.t = static_cast<double>(k) * dt;
  return m;
}

struct Fixture {
  RobotParams p;
  Trajectory traj = test::scenario2_trajectory(p, 0.02);
};

// The prediction equations of mpc.hpp written out directly in dx, du (no augmented state, no
// condensing): returns the cost (22) (state terms one sample later, see mpc.hpp) and the stacked
// constrained quantities [dx(j); du(j-1)] and their lower bounds, j = 1..N.
struct Rollout {
  double cost = 0.0;
  Eigen::VectorXd values;
  Eigen::VectorXd lower;
  Eigen::VectorXd upper;
  Eigen::VectorXd residual;  // [L_Q^T (dx(j) - ref_j); L_R^T z_j] stacked: cost = |residual|^2
};

Rollout rollout(const RobotParams& p, const LtvModel& ltv, const MpcConfig& cfg, std::size_t k,
                const Vec6& xi0, const Vec2& d_hat, const Eigen::VectorXd& w) {
  const int N = cfg.horizon;
  const bool tv = cfg.prediction == Prediction::TimeVarying;
  const Mat4 LQ = cfg.Q.llt().matrixL();  // Q is positive definite in these tests
  const Mat2 LR = cfg.R.llt().matrixL();
  const Vec2 ulim = cfg.input_limit.cwiseMin(p.u_max);
  Vec4 x_min, x_max;
  x_min << p.q_min, -p.qd_max;
  x_max << p.q_max, p.qd_max;
  Rollout r;
  r.values.resize(6 * N);
  r.lower.resize(6 * N);
  r.upper.resize(6 * N);
  r.residual.resize(6 * N);
  Vec4 dx = xi0.head<4>();
  Vec2 du = xi0.tail<2>();
  for (int j = 0; j < N; ++j) {
    const LtvSample& s = ltv.at(tv ? k + j : k);
    const Vec2 z = w.segment<2>(2 * j);
    du += z;
    dx = s.A_d * dx + s.B_d * (du + d_hat) + (tv ? s.c_d : Vec4::Zero());
    const Vec4 ref = tv ? Vec4::Zero() : Vec4(ltv.at(k + j + 1).x_des - ltv.at(k).x_des);
    // The printed cost (22) runs to l = k+N-1: the state at k+N carries no weight.
    const bool weighted = !(cfg.printed_cost_indexing && j == N - 1);
    const Vec4 e = weighted ? Vec4(dx - ref) : Vec4::Zero();
    r.cost += e.dot(cfg.Q * e) + z.dot(cfg.R * z);
    r.residual.segment<4>(6 * j) = LQ.transpose() * e;
    r.residual.segment<2>(6 * j + 4) = LR.transpose() * z;
    const LtvSample& sx = ltv.at(tv ? k + j + 1 : k);
    const Vec2 u_ref = ltv.at(tv ? k + j : k).u_ff;
    r.values.segment<4>(6 * j) = dx;
    r.values.segment<2>(6 * j + 4) = du;
    r.lower.segment<4>(6 * j) = x_min - sx.x_des;
    r.upper.segment<4>(6 * j) = x_max - sx.x_des;
    r.lower.segment<2>(6 * j + 4) = -ulim - u_ref;
    r.upper.segment<2>(6 * j + 4) = ulim - u_ref;
  }
  return r;
}

MpcConfig config(Prediction pred, int N) {
  MpcConfig c;
  c.prediction = pred;
  c.horizon = N;
  c.Q = Vec4(300.0, 150.0, 2.0, 0.5).asDiagonal();
  c.R = (Mat2() << 2.0, 0.3, 0.3, 1.0).finished();  // a non-diagonal R exercises the algebra
  return c;
}

// Second method for the condensing: the condensed cost and constraint rows must reproduce an
// explicit rollout of the prediction equations for random increments w.
TEST(Mpc, CondensedQpEqualsExplicitRolloutOfThePredictionForRandomIncrements) {
  Fixture f;
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  for (Prediction pred : {Prediction::Frozen, Prediction::TimeVarying}) {
    for (int N : {1, 5, 12}) {
      for (bool printed : {false, true}) {
        MpcConfig cfg = config(pred, N);
        cfg.printed_cost_indexing = printed;
        MpcController mpc(f.p, f.traj, cfg);
        for (std::size_t k : {std::size_t{0}, std::size_t{137}, f.traj.samples.size() - 3}) {
          Vec6 xi0;
          for (int i = 0; i < 6; ++i) xi0[i] = 0.05 * g(rng);
          const Vec2 d_hat(0.1 * g(rng), 0.1 * g(rng));
          mpc.build_qp(k, xi0, d_hat);
          ASSERT_EQ(mpc.H().rows(), 2 * N);
          ASSERT_EQ(mpc.F().rows(), 6 * N);
          const Eigen::VectorXd zero = Eigen::VectorXd::Zero(2 * N);
          const Rollout r0 = rollout(f.p, mpc.ltv_model(), cfg, k, xi0, d_hat, zero);
          for (int trial = 0; trial < 5; ++trial) {
            Eigen::VectorXd w(2 * N);
            for (int i = 0; i < 2 * N; ++i) w[i] = 0.2 * g(rng);
            const Rollout r = rollout(f.p, mpc.ltv_model(), cfg, k, xi0, d_hat, w);
            const double qp = 0.5 * w.dot(mpc.H() * w) + w.dot(mpc.d());
            EXPECT_NEAR(qp, r.cost - r0.cost, 1e-9 * (1.0 + r.cost)) << "N " << N << " k " << k;
            // F w - lbA = values(w) - lower and ubA - F w = upper - values(w), row by row.
            const Eigen::VectorXd Fw = mpc.F() * w;
            EXPECT_LT(((Fw - mpc.lbA()) - (r.values - r.lower)).cwiseAbs().maxCoeff(), 1e-9);
            EXPECT_LT(((mpc.ubA() - Fw) - (r.upper - r.values)).cwiseAbs().maxCoeff(), 1e-9);
          }
        }
      }
    }
  }
}

// Second method for the unconstrained optimum: dense least squares (QR) of the rollout's
// residual vector, which is affine in w; compared with the move the controller applies.
TEST(Mpc, UnconstrainedMoveEqualsDirectLeastSquaresOfTheSameCost) {
  Fixture f;
  f.p.u_max = Vec2(100.0, 100.0);  // no active input box
  for (Prediction pred : {Prediction::Frozen, Prediction::TimeVarying}) {
    for (bool printed : {false, true}) {
      MpcConfig cfg = config(pred, 8);
      cfg.printed_cost_indexing = printed;
      cfg.input_limit = f.p.u_max;
      cfg.state_constraints = false;
      cfg.state_source = StateSource::Encoder;
      cfg.offset_free = false;
      MpcController mpc(f.p, f.traj, cfg);
      const std::size_t k = 200;
      JointState meas;
      meas.q = f.traj.samples[k].q + Vec2(0.01, -0.02);
      meas.qd = f.traj.samples[k].qd + Vec2(0.03, 0.05);
      // After reset u(-1) = u_ff(0), referred to u_ff(k) (frozen) or u_ff(k-1) (time-varying).
      Vec6 xi0;
      xi0.head<2>() = meas.q - f.traj.samples[k].q;
      xi0.segment<2>(2) = meas.qd - f.traj.samples[k].qd;
      xi0.tail<2>() =
          f.traj.samples[0].u_ff - f.traj.samples[pred == Prediction::Frozen ? k : k - 1].u_ff;
      const int n = 16;
      const Rollout r0 =
          rollout(f.p, mpc.ltv_model(), cfg, k, xi0, Vec2::Zero(), Eigen::VectorXd::Zero(n));
      Eigen::MatrixXd J(r0.residual.size(), n);
      for (int i = 0; i < n; ++i) {
        const Eigen::VectorXd e = Eigen::VectorXd::Unit(n, i);
        J.col(i) =
            rollout(f.p, mpc.ltv_model(), cfg, k, xi0, Vec2::Zero(), e).residual - r0.residual;
      }
      const Eigen::VectorXd w_ls = J.colPivHouseholderQr().solve(-r0.residual);
      ControlTick tick;
      ASSERT_EQ(mpc.step(stamp(meas, k), tick), StepStatus::Ok);
      const Vec2 u_expected = f.traj.samples[k].u_ff + xi0.tail<2>() + w_ls.head<2>();
      EXPECT_LT((tick.u - u_expected).norm(), 1e-8) << to_string(pred);
      EXPECT_FALSE(tick.constrained);
    }
  }
}

TEST(Mpc, InputBoxIsHonouredAndReportedWhenFeedForwardExceedsIt) {
  Fixture f;
  MpcConfig cfg;
  cfg.input_limit = Vec2(1.0, 1.0);  // u_ff(0) = [1.70, 0.40] A
  MpcController mpc(f.p, f.traj, cfg);
  SimulatedRobot robot(f.p, PlantConfig::ideal());
  robot.reset(f.traj.state(0));
  int constrained = 0;
  for (std::size_t k = 0; k < 50; ++k) {
    JointState m;
    ASSERT_EQ(robot.read_state(m), RobotStatus::Ok);
    ControlTick tick;
    ASSERT_EQ(mpc.step(stamp(m, k), tick), StepStatus::Ok) << "k " << k;
    EXPECT_LE(tick.u.cwiseAbs().maxCoeff(), 1.0 + 1e-9);
    if (tick.constrained) ++constrained;
    ASSERT_EQ(robot.apply_currents(tick.u), RobotStatus::Ok);
    robot.advance(0.02);
  }
  EXPECT_EQ(constrained, 50);
  EXPECT_EQ(mpc.stats().constrained, 50u);
}

// Records the QPs for the fallback check.
struct Recorder : QpObserver {
  int calls = 0;
  Eigen::Index n = 0, m = 0;
  Eigen::VectorXd last_w;
  QpStatus last_status = QpStatus::Solved;
  void on_qp(const CondensedQp& qp) override {
    ++calls;
    n = qp.H.rows();
    m = qp.F.rows();
    EXPECT_EQ(qp.d.size(), n);
    EXPECT_EQ(qp.lb.size(), n);
    EXPECT_EQ(qp.lbA.size(), m);
    last_w = qp.w;
    last_status = qp.status;
  }
};

TEST(Mpc, InfeasibleStateBoxFallsBackToThePreviousPlanShiftedAndCountsIt) {
  Fixture f;
  MpcConfig cfg;
  cfg.state_source = StateSource::Encoder;
  cfg.offset_free = false;
  cfg.prediction = Prediction::TimeVarying;
  MpcController mpc(f.p, f.traj, cfg);
  Recorder rec;
  mpc.set_qp_observer(&rec);
  const std::size_t k = 100;
  JointState m;
  m.q = f.traj.samples[k].q;
  m.qd = f.traj.samples[k].qd;
  ControlTick tick;
  ASSERT_EQ(mpc.step(stamp(m, k), tick), StepStatus::Ok);
  ASSERT_EQ(rec.last_status, QpStatus::Solved);
  // The plan's second move in absolute currents (eq. 31 one sample later).
  const Vec2 du_prev = f.traj.samples[0].u_ff - f.traj.samples[k - 1].u_ff;
  const Vec2 planned =
      f.traj.samples[k + 1].u_ff + du_prev + rec.last_w.head<2>() + rec.last_w.segment<2>(2);
  // Far beyond the joint limit: no input brings the state back inside within one sample.
  m.q[0] = f.p.q_max[0] + 0.5;
  ASSERT_EQ(mpc.step(stamp(m, k + 1), tick), StepStatus::Fallback);
  EXPECT_EQ(rec.last_status, QpStatus::Infeasible);
  EXPECT_LT((tick.u - planned).norm(), 1e-12);
  EXPECT_EQ(mpc.stats().fallbacks, 1u);
  EXPECT_EQ(mpc.stats().infeasible, 1u);
  EXPECT_EQ(rec.calls, 2);
  EXPECT_EQ(rec.n, 10);
  EXPECT_EQ(rec.m, 30);
}

TEST(Mpc, NonFiniteMeasurementIsAnError) {
  Fixture f;
  MpcController mpc(f.p, f.traj, MpcConfig{});
  JointState m;
  m.q = Vec2(std::nan(""), 0.0);
  ControlTick tick;
  EXPECT_EQ(mpc.step(stamp(m, 0), tick), StepStatus::Error);
}

TEST(Mpc, HorizonFiftyTracksExactMeasurementsWithFeedForwardSizedMoves) {
  Fixture f;
  MpcConfig cfg;
  cfg.horizon = 50;
  // Measurements taken from the reference, not from a plant driven by u: an estimator would
  // read the difference as a disturbance, so the prediction starts from the measurement here.
  cfg.state_source = StateSource::Encoder;
  cfg.offset_free = false;
  MpcController mpc(f.p, f.traj, cfg);
  EXPECT_EQ(mpc.qp_variables(), 100);
  EXPECT_EQ(mpc.qp_constraints(), 300);
  for (std::size_t k = 0; k < f.traj.samples.size(); ++k) {
    JointState m;
    m.q = f.traj.samples[k].q;
    m.qd = f.traj.samples[k].qd;
    ControlTick tick;
    ASSERT_EQ(mpc.step(stamp(m, k), tick), StepStatus::Ok) << "k " << k;
    // On the reference the time-varying prediction needs only small corrections.
    EXPECT_LT((tick.u - f.traj.samples[k].u_ff).norm(), 0.05) << "k " << k;
  }
}

TEST(Mpc, ResetReproducesTheSameRun) {
  Fixture f;
  MpcController mpc(f.p, f.traj, MpcConfig{});
  auto run = [&]() {
    SimulatedRobot robot(f.p, PlantConfig{});
    robot.reset(f.traj.state(0));
    Vec2 sum = Vec2::Zero();
    for (std::size_t k = 0; k < 100; ++k) {
      JointState m;
      EXPECT_EQ(robot.read_state(m), RobotStatus::Ok);
      ControlTick tick;
      EXPECT_EQ(mpc.step(stamp(m, k), tick), StepStatus::Ok);
      EXPECT_EQ(robot.apply_currents(tick.u), RobotStatus::Ok);
      robot.advance(0.02);
      sum += tick.u;
    }
    return sum;
  };
  const Vec2 a = run();
  mpc.reset();
  EXPECT_EQ(mpc.stats().steps, 0u);
  EXPECT_EQ(run(), a);
}

// STYLE practice 5: thousands of closed-loop ticks, with the estimator, state boxes, active
// input constraints and a fallback, allocate nothing after construction.
TEST(Mpc, StepDoesNotAllocateOverThousandsOfClosedLoopTicks) {
  Fixture f;
  for (int N : {5, 50}) {
    MpcConfig cfg;
    cfg.horizon = N;
    cfg.input_limit = Vec2(1.9, 4.0);  // active during the first second
    MpcController mpc(f.p, f.traj, cfg);
    SimulatedRobot robot(f.p, PlantConfig{});
    robot.reset(f.traj.state(0));
    const int ticks = N == 5 ? 3000 : 600;
    std::uint64_t allocations = 0;
    {
      armop::test::AllocationCounter counter;
      for (int i = 0; i < ticks; ++i) {
        const auto k = static_cast<std::size_t>(i);
        JointState m;
        (void)robot.read_state(m);
        if (i == ticks / 2) m.q[0] = f.p.q_max[0] + 0.5;  // one infeasible QP: the fallback path
        ControlTick tick;
        (void)mpc.step(stamp(m, k), tick);
        (void)robot.apply_currents(tick.u);
        robot.advance(0.02);
      }
      allocations = counter.allocations();
    }
    EXPECT_EQ(allocations, 0u) << "N " << N;
    EXPECT_GT(mpc.stats().constrained, 0u);
    // The estimate needs a few samples to leave the impossible state: at least one fallback.
    EXPECT_GE(mpc.stats().fallbacks, 1u);
  }
}

std::string error_of(const MpcConfig& cfg, const Trajectory& traj) {
  try {
    MpcController mpc(RobotParams{}, traj, cfg);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// The friction the MPC assumes is the model's with its eq. 3 torques scaled: a scale of 1 is the
// model itself (same LTV tables), and the scaled model's linearization equals a linearization of
// with_friction_scaled (second construction of the same model).
TEST(Mpc, ModelFrictionScaleLinearizesTheScaledModel) {
  Fixture f;
  MpcConfig c;
  const MpcController same(f.p, f.traj, c);
  const LtvModel nominal(f.p, f.traj, c.linearization);
  c.model_friction_scale = 0.6;
  const MpcController scaled(f.p, f.traj, c);
  const LtvModel reference(with_friction_scaled(f.p, 0.6), f.traj, c.linearization);
  for (std::size_t k : {0ul, 100ul, 300ul}) {
    EXPECT_EQ(same.ltv_model().at(k).A_d, nominal.at(k).A_d);
    EXPECT_EQ(scaled.ltv_model().at(k).A_d, reference.at(k).A_d);
    EXPECT_EQ(scaled.ltv_model().at(k).c_d, reference.at(k).c_d);
  }
  EXPECT_NE(scaled.ltv_model().at(100).A_d, nominal.at(100).A_d);
}

TEST(MpcConfig, ValidationNamesTheKeyWithExpectedAndActual) {
  Fixture f;
  MpcConfig c;
  c.Q(2, 2) = -1.0;
  EXPECT_NE(error_of(c, f.traj).find("control.Q: expected positive semidefinite"),
            std::string::npos)
      << error_of(c, f.traj);
  c = MpcConfig{};
  c.Q(0, 1) = 5.0;  // not symmetric
  EXPECT_NE(error_of(c, f.traj).find("control.Q: expected a finite symmetric"), std::string::npos);
  c = MpcConfig{};
  c.R = Mat2::Zero();
  EXPECT_NE(error_of(c, f.traj).find("control.R: expected positive definite"), std::string::npos);
  c = MpcConfig{};
  c.horizon = 0;
  EXPECT_NE(error_of(c, f.traj).find("control.horizon: expected 1 <= N <= 200, got 0"),
            std::string::npos)
      << error_of(c, f.traj);
  c.horizon = MpcConfig::kMaxHorizon + 1;
  EXPECT_NE(error_of(c, f.traj).find("control.horizon"), std::string::npos);
  c = MpcConfig{};
  c.dt = 0.2;
  EXPECT_NE(error_of(c, f.traj).find("expected 0.020000 s, got 0.200000 s"), std::string::npos)
      << error_of(c, f.traj);
  c = MpcConfig{};
  c.estimator.disturbance = false;  // offset_free needs it
  EXPECT_NE(error_of(c, f.traj).find("control.offset_free"), std::string::npos);
  EXPECT_EQ(error_of(MpcConfig{}, f.traj), "");
  EXPECT_EQ(error_of(MpcConfig::paper(), f.traj), "");
}

MpcConfig load(const std::string& yaml) {
  return load_mpc_config(ConfigNode::parse(yaml, "scene.yaml").child("control"));
}

std::string load_error(const std::string& yaml) {
  try {
    (void)load(yaml);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(MpcConfig, LoadsTheControlSectionAndRejectsBadValuesAtTheirLine) {
  const MpcConfig c = load(
      "control:\n"
      "  dt: 0.2\n"
      "  horizon: 50\n"
      "  Q: [100, 100, 0.1, 0.1]\n"
      "  R: [1, 2]\n"
      "  prediction: frozen\n"
      "  state_estimate: encoder\n"
      "  offset_free: false\n"
      "  friction_linearization: exact\n"
      "  estimator:\n"
      "    acceleration_noise: 3\n");
  EXPECT_DOUBLE_EQ(c.dt, 0.2);
  EXPECT_EQ(c.horizon, 50);
  EXPECT_EQ(c.Q, Mat4(Vec4(100, 100, 0.1, 0.1).asDiagonal()));
  EXPECT_EQ(c.R, Mat2(Vec2(1, 2).asDiagonal()));
  EXPECT_EQ(c.prediction, Prediction::Frozen);
  EXPECT_EQ(c.state_source, StateSource::Encoder);
  EXPECT_FALSE(c.offset_free);
  EXPECT_FALSE(c.linearization.dissipative_friction);
  EXPECT_DOUBLE_EQ(c.estimator.acceleration_noise, 3.0);
  const MpcConfig d = load("control: {}\n");
  EXPECT_EQ(d.horizon, MpcConfig{}.horizon);
  EXPECT_EQ(d.model_friction_scale, 1.0);
  EXPECT_EQ(load("control:\n  model_friction_scale: 0.6\n").model_friction_scale, 0.6);
  EXPECT_NE(load_error("control:\n  model_friction_scale: -1\n").find("model_friction_scale"),
            std::string::npos);

  const std::string r_bad = load_error("control:\n  horizon: 5\n  R: [1, -1]\n");
  EXPECT_NE(r_bad.find("scene.yaml:3"), std::string::npos) << r_bad;
  EXPECT_NE(r_bad.find("positive definite"), std::string::npos) << r_bad;
  EXPECT_NE(load_error("control:\n  Q: [1, 2, 3]\n").find("Q"), std::string::npos);
  EXPECT_NE(load_error("control:\n  horizont: 5\n").find("horizont"), std::string::npos);
  EXPECT_NE(load_error("control:\n  prediction: magic\n").find("prediction"), std::string::npos);
  const std::string est_bad = load_error("control:\n  estimator:\n    velocity_noise: 0\n");
  EXPECT_NE(est_bad.find("velocity_noise"), std::string::npos) << est_bad;
  EXPECT_NE(est_bad.find("scene.yaml:3"), std::string::npos) << est_bad;
}


// ---------------------------------------------------------------------------------------------
// Terminal cost and disturbance rejection (issue 8).

namespace {

// Holding one pose for `seconds`: every sample is the same rest point, so the LTV model is
// time-invariant and the LQR cost-to-go is the DARE's solution everywhere.
Trajectory rest_trajectory(const RobotParams& p, double seconds) {
  const Vec2 q(0.4, -0.9);
  return test::quintic_move(p, q, q, seconds, 0.02);
}

// The unconstrained minimiser of 1/2 w^T H w + w^T d: the first increment z_0.
Vec2 unconstrained_first_move(const MpcController& mpc) {
  const Eigen::VectorXd w = mpc.H().llt().solve(-mpc.d());
  return w.head<2>();
}

}  // namespace

// The terminal weight at rest must be a fixed point of the Riccati map of the augmented model
// (the DARE, checked by its residual written out here), and the same at every rest sample.
TEST(MpcTerminalCost, RiccatiCostToGoSolvesTheDareClosedForm) {
  const RobotParams p;
  const Trajectory traj = rest_trajectory(p, 4.0);
  MpcConfig c;
  c.terminal_cost = TerminalCost::Riccati;
  const MpcController mpc(p, traj, c);
  ASSERT_TRUE(mpc.has_riccati_terminal());
  const LtvSample& s = mpc.ltv_model().at(0);
  Mat6 A = Mat6::Identity();
  A.topLeftCorner<4, 4>() = s.A_d;
  A.topRightCorner<4, 2>() = s.B_d;
  Eigen::Matrix<double, 6, 2> B;
  B.topRows<4>() = s.B_d;
  B.bottomRows<2>().setIdentity();
  Mat6 Qt = Mat6::Zero();
  Qt.topLeftCorner<4, 4>() = c.Q;
  const Mat6& P = mpc.riccati_cost_to_go(0);
  const Mat2 S = c.R + B.transpose() * P * B;
  const Mat6 residual = Qt + A.transpose() * P * A -
                        A.transpose() * P * B * S.inverse() * B.transpose() * P * A - P;
  EXPECT_LT(residual.cwiseAbs().maxCoeff(), 1e-6 * P.cwiseAbs().maxCoeff());
  EXPECT_LT((mpc.riccati_cost_to_go(100) - P).cwiseAbs().maxCoeff(),
            1e-8 * P.cwiseAbs().maxCoeff());
  // Positive definite: the cost-to-go of any state or input deviation is positive.
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Mat6>(P).eigenvalues().minCoeff(), 0.0);
}

// With the cost-to-go as terminal weight a one-step horizon is the infinite-horizon controller:
// its unconstrained first move equals that of a 150-step horizon with stage weights only
// (a second method: the long horizon converges to the infinite one). The terminal weight is the
// quadratic part of the cost-to-go; with feedforward rejection the disturbance leaves no affine
// term in the prediction (at rest c_d vanishes too), so the two must agree.
TEST(MpcTerminalCost, OneStepWithRiccatiEqualsLongHorizonSecondMethod) {
  const RobotParams p;
  const Trajectory traj = rest_trajectory(p, 8.0);
  MpcConfig c;
  c.state_constraints = false;
  c.disturbance_rejection = DisturbanceRejection::Feedforward;
  c.terminal_cost = TerminalCost::Riccati;
  c.horizon = 1;
  MpcController short_horizon(p, traj, c);
  c.terminal_cost = TerminalCost::Stage;
  c.horizon = 150;
  MpcController long_horizon(p, traj, c);
  Vec6 xi0;
  xi0 << 0.01, -0.02, 0.05, 0.1, 0.2, -0.1;
  const Vec2 d_hat(0.3, -0.2);
  short_horizon.build_qp(10, xi0, d_hat);
  long_horizon.build_qp(10, xi0, d_hat);
  const Vec2 z_short = unconstrained_first_move(short_horizon);
  const Vec2 z_long = unconstrained_first_move(long_horizon);
  EXPECT_LT((z_short - z_long).norm(), 1e-4 * z_long.norm()) << z_short.transpose() << " vs "
                                                             << z_long.transpose();
  // Without the terminal weight a one-step horizon is a different (myopic) controller.
  c.horizon = 1;
  MpcController myopic(p, traj, c);
  myopic.build_qp(10, xi0, d_hat);
  EXPECT_GT((unconstrained_first_move(myopic) - z_long).norm(), 0.1 * z_long.norm());
}

// Feedforward rejection shifts the reference inputs by -d_hat: its QP equals the QP of the
// predicted form without a disturbance (same H and gradient), with the input boxes moved by
// +d_hat (u = u_ff - d_hat + du must stay in the box). A second construction of the same QP.
TEST(MpcDisturbanceRejection, FeedforwardEqualsShiftedReferenceSecondConstruction) {
  Fixture f;
  MpcConfig c;
  c.disturbance_rejection = DisturbanceRejection::Feedforward;
  MpcController ff(f.p, f.traj, c);
  c.disturbance_rejection = DisturbanceRejection::Predicted;
  MpcController predicted(f.p, f.traj, c);
  Vec6 xi0;
  xi0 << 0.002, -0.001, 0.01, 0.02, 0.1, 0.05;
  const Vec2 d_hat(0.8, -0.4);
  ff.build_qp(120, xi0, d_hat);
  predicted.build_qp(120, xi0, Vec2::Zero());
  EXPECT_LT((ff.H() - predicted.H()).cwiseAbs().maxCoeff(), 1e-12 * ff.H().cwiseAbs().maxCoeff());
  EXPECT_LT((ff.d() - predicted.d()).cwiseAbs().maxCoeff(), 1e-9 * ff.d().cwiseAbs().maxCoeff());
  for (int j = 0; j < c.horizon; ++j) {
    const Eigen::Index in = 6 * j + 4;  // the input rows of stage j
    EXPECT_NEAR(ff.lbA()(in) - predicted.lbA()(in), d_hat(0), 1e-12);
    EXPECT_NEAR(ff.ubA()(in + 1) - predicted.ubA()(in + 1), d_hat(1), 1e-12);
    EXPECT_NEAR(ff.lbA()(6 * j), predicted.lbA()(6 * j), 1e-12);  // state rows unchanged
  }
  // The predicted form with the disturbance is a different QP.
  predicted.build_qp(120, xi0, d_hat);
  EXPECT_GT((ff.d() - predicted.d()).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(MpcConfig, TerminalCostAndRejectionKeys) {
  const MpcConfig d = load("control:\n  dt: 0.02\n");
  EXPECT_EQ(d.terminal_cost, TerminalCost::Stage);
  EXPECT_EQ(d.disturbance_rejection, DisturbanceRejection::Predicted);
  const MpcConfig c = load(
      "control:\n  terminal_cost: riccati\n  disturbance_rejection: feedforward\n"
      "  estimator:\n    initial_disturbance: 5\n");
  EXPECT_EQ(c.terminal_cost, TerminalCost::Riccati);
  EXPECT_EQ(c.disturbance_rejection, DisturbanceRejection::Feedforward);
  EXPECT_EQ(c.estimator.initial_disturbance, 5.0);
  EXPECT_NE(load_error("control:\n  terminal_cost: lqr\n").find("terminal_cost"),
            std::string::npos);
  EXPECT_NE(load_error("control:\n  estimator:\n    initial_disturbance: 0\n")
                .find("initial_disturbance"),
            std::string::npos);
}

}  // namespace
}  // namespace armop::control
