#include "armop/control/linearization.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <random>

#include "armop/model/dynamics.hpp"
#include "expect_error.hpp"
#include "scenario_trajectory.hpp"

namespace armop::control {
namespace {

// Fine RK4 of the linear ODE x' = A x + B u + f from x0 over dt with u held (zero-order hold).
Vec4 rk4_linear(const Mat4& A, const Mat42& B, const Vec4& f, const Vec4& x0, const Vec2& u,
                double dt, int steps) {
  auto rhs = [&](const Vec4& x) -> Vec4 { return A * x + B * u + f; };
  const double h = dt / steps;
  Vec4 x = x0;
  for (int i = 0; i < steps; ++i) {
    const Vec4 k1 = rhs(x), k2 = rhs(x + 0.5 * h * k1), k3 = rhs(x + 0.5 * h * k2),
               k4 = rhs(x + h * k3);
    x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
  return x;
}

// Fine RK4 of the nonlinear model (eq. 14) with u held.
Vec4 rk4_nonlinear(const RobotParams& p, const Vec4& x0, const Vec2& u, double dt, int steps) {
  const double h = dt / steps;
  Vec4 x = x0;
  for (int i = 0; i < steps; ++i) {
    const Vec4 k1 = state_derivative(p, x, u), k2 = state_derivative(p, x + 0.5 * h * k1, u),
               k3 = state_derivative(p, x + 0.5 * h * k2, u),
               k4 = state_derivative(p, x + h * k3, u);
    x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
  return x;
}

// Independent check 1: the discrete map must equal a fine RK4 of the continuous linear ODE, for
// the arm's own Jacobians at random operating points (including the stiff friction at rest).
TEST(Linearization, ZohMatchesFineRk4OfTheLinearOdeAtRandomOperatingPoints) {
  const RobotParams p;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ang(-2.5, 2.5), vel(-1.0, 1.0), cur(-3.0, 3.0);
  for (int trial = 0; trial < 50; ++trial) {
    Vec4 x;
    x << ang(rng), ang(rng), vel(rng), vel(rng);
    if (trial % 5 == 0) x.tail<2>().setZero();  // stiffest case: friction slope ~200 Nm s/rad
    const Vec2 u(cur(rng), cur(rng));
    Mat4 A;
    Mat42 B;
    state_jacobians(p, x, u, A, B);
    const Vec4 f = state_derivative(p, x, u);
    for (double dt : {0.02, 0.2}) {
      Mat4 A_d;
      Mat42 B_d;
      Vec4 G_f;
      discretize_zoh(A, B, f, dt, A_d, B_d, G_f);
      const Vec4 dx0(0.01, -0.02, 0.05, 0.03);
      const Vec2 du(0.3, -0.2);
      const Vec4 ref = rk4_linear(A, B, f, dx0, du, dt, 20000);
      const Vec4 got = A_d * dx0 + B_d * du + G_f;
      EXPECT_LT((got - ref).norm(), 1e-8 * (1.0 + ref.norm())) << "trial " << trial << " dt " << dt;
    }
  }
}

// Independent check 2: Taylor series exp(A dt) = sum (A dt)^n / n!, G = sum A^n dt^(n+1)/(n+1)!
// for a well-scaled random matrix (the series converges fast for |A dt| < 1).
TEST(Linearization, ZohMatchesTheTaylorSeries) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> e(-3.0, 3.0);
  for (int trial = 0; trial < 20; ++trial) {
    Mat4 A;
    for (int i = 0; i < 16; ++i) A(i) = e(rng);
    Mat42 B;
    for (int i = 0; i < 8; ++i) B(i) = e(rng);
    Vec4 f(e(rng), e(rng), e(rng), e(rng));
    const double dt = 0.02;
    Mat4 exp_series = Mat4::Zero(), G_series = Mat4::Zero(), term = Mat4::Identity();
    double fact = 1.0;
    for (int n = 0; n < 30; ++n) {
      exp_series += term * std::pow(dt, n) / fact;
      G_series += term * std::pow(dt, n + 1) / (fact * (n + 1));
      term = term * A;
      fact *= (n + 1);
    }
    Mat4 A_d;
    Mat42 B_d;
    Vec4 G_f;
    discretize_zoh(A, B, f, dt, A_d, B_d, G_f);
    EXPECT_LT((A_d - exp_series).norm(), 1e-13);
    EXPECT_LT((B_d - G_series * B).norm(), 1e-13);
    EXPECT_LT((G_f - G_series * f).norm(), 1e-13);
  }
}

// Independent check 3: the closed form of a double integrator q'' = u + a, where the augmented
// exponential has a known exact answer.
TEST(Linearization, ZohOfADoubleIntegratorHasTheClosedForm) {
  Mat4 A = Mat4::Zero();
  A.topRightCorner<2, 2>().setIdentity();
  Mat42 B = Mat42::Zero();
  B.bottomRows<2>().setIdentity();
  const Vec4 f(0.4, -0.1, 2.0, 3.0);  // constant velocity and acceleration drift
  const double dt = 0.2;
  Mat4 A_d;
  Mat42 B_d;
  Vec4 G_f;
  discretize_zoh(A, B, f, dt, A_d, B_d, G_f);
  Mat4 A_exp = Mat4::Identity();
  A_exp.topRightCorner<2, 2>() = dt * Mat2::Identity();
  Mat42 B_exp;
  B_exp << 0.5 * dt * dt * Mat2::Identity(), dt * Mat2::Identity();
  Vec4 G_exp;
  G_exp << f.head<2>() * dt + 0.5 * dt * dt * f.tail<2>(), f.tail<2>() * dt;
  EXPECT_LT((A_d - A_exp).norm(), 1e-14);
  EXPECT_LT((B_d - B_exp).norm(), 1e-14);
  EXPECT_LT((G_f - G_exp).norm(), 1e-14);
}

TEST(Linearization, ModelTableHoldsEq18JacobiansAndTheAffineTermAlongTheTrajectory) {
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, 0.02);
  ASSERT_FALSE(traj.samples.empty());
  const LtvModel ltv(p, traj);
  ASSERT_EQ(ltv.size(), traj.samples.size());
  for (std::size_t k : {std::size_t{0}, std::size_t{100}, std::size_t{250}, ltv.size() - 1}) {
    const LtvSample& s = ltv.at(k);
    Mat4 A;
    Mat42 B;
    state_jacobians(p, traj.state(k), traj.samples[k].u_ff, A, B);
    EXPECT_EQ(s.A, A);
    EXPECT_EQ(s.B, B);
    EXPECT_EQ(s.x_des, traj.state(k));
    EXPECT_LT((s.c_d - (s.G_f - (traj.state(k + 1) - traj.state(k)))).norm(), 1e-15);
  }
  // Beyond the end the last sample is held.
  EXPECT_EQ(&ltv.at(ltv.size() + 10), &ltv.at(ltv.size() - 1));
}

// Independent check 4: the one-step discrete deviation model against the nonlinear plant for
// small deviations, and at zero deviation, where the affine term must carry the reference's own
// motion that the frozen form (no affine term) misses.
TEST(Linearization, DiscreteDeviationModelMatchesNonlinearSimulationForSmallDeviations) {
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, 0.02);
  const LtvModel ltv(p, traj);
  for (std::size_t k : {std::size_t{60}, std::size_t{200}, std::size_t{420}}) {
    const LtvSample& s = ltv.at(k);
    const Vec4 x_next_des = traj.state(k + 1);
    const Vec4 nl0 = rk4_nonlinear(p, s.x_des, s.u_ff, ltv.dt(), 400) - x_next_des;
    // Zero deviation: the affine term carries the reference's own motion; the defect left is the
    // change of u_ff within the sample and the curvature of f. The frozen form predicts
    // x(k+1) - x_des(k) = 0 here, wrong by the whole reference step.
    EXPECT_LT((nl0 - s.c_d).norm(), 0.02 * (x_next_des - s.x_des).norm()) << "k " << k;
    // Linear part, small enough for the friction's tanh (1/a3 = 0.025 rad/s) to look linear.
    // A_d = exp(A dt) freezes A at the sample's start (eq. 21) while the reference moves within
    // the sample, so the match is to a few percent, not to second order.
    for (double scale : {1e-4, 5e-5}) {
      const Vec4 dx = scale * Vec4(1.0, -0.7, 2.0, 1.5);
      const Vec2 du = scale * Vec2(10.0, -8.0);
      const Vec4 nl = rk4_nonlinear(p, s.x_des + dx, s.u_ff + du, ltv.dt(), 400) - x_next_des;
      const Vec4 lin = s.A_d * dx + s.B_d * du;
      EXPECT_LT(((nl - nl0) - lin).norm(), 0.05 * lin.norm()) << "k " << k << " scale " << scale;
    }
  }
}

TEST(Linearization, DissipativeOptionOnlyRaisesTheFrictionSlopeToTheViscousFloor) {
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, 0.2);
  const LtvModel exact(p, traj);
  const LtvModel diss(p, traj, LinearizationOptions{.dissipative_friction = true});
  int changed = 0;
  for (std::size_t k = 0; k < exact.size(); ++k) {
    const LtvSample& e = exact.at(k);
    const LtvSample& d = diss.at(k);
    EXPECT_EQ(e.B, d.B);
    EXPECT_TRUE(e.A.topRows<2>() == d.A.topRows<2>());
    EXPECT_EQ(Mat2(e.A.block<2, 2>(2, 0)), Mat2(d.A.block<2, 2>(2, 0)));
    // Recover the slope the model used: -M (A_vv - A_vv') = diag(slope - slope').
    const Mat2 M = mass_matrix(p, e.x_des.head<2>());
    const Mat2 diff = M * (d.A.block<2, 2>(2, 2) - e.A.block<2, 2>(2, 2));
    const Vec2 slope = friction_slope(p, e.x_des.tail<2>());
    for (int i = 0; i < 2; ++i) {
      const double expected = std::max(slope[i], p.friction[i].a1) - slope[i];
      EXPECT_NEAR(-diff(i, i), expected, 1e-9 * (1.0 + std::abs(slope[i])));
      if (expected > 0.0) ++changed;
    }
  }
  EXPECT_GT(changed, 0);  // the quintic passes through the Stribeck dip at start and end
}

TEST(Linearization, RejectsEmptyOrNonFiniteTrajectories) {
  const RobotParams p;
  Trajectory empty;
  EXPECT_ERROR(LtvModel(p, empty), ErrorKind::InvalidInput, "samples");
  Trajectory bad = test::scenario2_trajectory(p, 0.02);
  bad.samples[3].u_ff[0] = std::nan("");
  try {
    LtvModel m(p, bad);
    FAIL() << "expected an exception";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidInput);
    EXPECT_EQ(e.field(), "samples");
    EXPECT_NE(std::string(e.what()).find("sample 3"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace armop::control
