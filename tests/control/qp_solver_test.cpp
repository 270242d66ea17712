#include "armop/control/qp_solver.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "alloc_guard.hpp"
#include "expect_error.hpp"

namespace armop::control {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Qp {
  Eigen::MatrixXd H;
  Eigen::VectorXd d;
  Eigen::MatrixXd F;
  Eigen::VectorXd lb;
  Eigen::VectorXd ub;
  Eigen::VectorXd lbA;
  Eigen::VectorXd ubA;

  [[nodiscard]] Eigen::Index n() const { return H.rows(); }
  [[nodiscard]] Eigen::Index m() const { return F.rows(); }
  [[nodiscard]] double cost(const Eigen::VectorXd& w) const {
    return 0.5 * w.dot(H * w) + d.dot(w);
  }
};

QpStatus solve(QpSolver& solver, const Qp& qp) {
  return solver.solve(qp.H, qp.d, qp.F, qp.lb, qp.ub, qp.lbA, qp.ubA);
}

// Linearised 2-link arm as the MPC sees it (paper eq. 23): state [q; qd] (4), input (2),
// discretised mass-spring-damper with random positive definite stiffness, damping and inverse
// inertia, so A is stable-ish and B couples both joints.
struct ArmModel {
  Eigen::Matrix4d A;
  Eigen::Matrix<double, 4, 2> B;
  Eigen::Vector4d q_weight;
  Eigen::Vector2d r_weight;
  Eigen::Vector4d x_limit;  // symmetric state box |x_i| <= x_limit_i (inf: none)
  Eigen::Vector2d u_limit;  // symmetric input box
  double dz_limit;          // |z| <= dz_limit on the increments (inf: none)
};

Eigen::Matrix2d random_pd2(std::mt19937& rng, double scale) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Matrix2d M;
  M << g(rng), g(rng), g(rng), g(rng);
  return scale * (M * M.transpose() + 0.2 * Eigen::Matrix2d::Identity());
}

ArmModel random_arm(std::mt19937& rng) {
  std::uniform_real_distribution<double> unif(0.0, 1.0);
  const double dts[] = {0.02, 0.05, 0.2};
  const double dt = dts[rng() % 3];
  const Eigen::Matrix2d K = random_pd2(rng, 2.0);
  const Eigen::Matrix2d D = random_pd2(rng, 1.0);
  const Eigen::Matrix2d Minv = random_pd2(rng, 3.0);
  ArmModel arm;
  arm.A.setIdentity();
  arm.A.topRightCorner<2, 2>() = dt * Eigen::Matrix2d::Identity();
  arm.A.bottomLeftCorner<2, 2>() = -dt * K;
  arm.A.bottomRightCorner<2, 2>() -= dt * D;
  arm.B.setZero();
  arm.B.bottomRows<2>() = dt * Minv;
  arm.q_weight << 100.0 * unif(rng) + 1.0, 100.0 * unif(rng) + 1.0, 0.1 + unif(rng),
      0.1 + unif(rng);
  arm.r_weight << 0.01 + unif(rng), 0.01 + unif(rng);
  arm.u_limit << 0.5 + 3.5 * unif(rng), 0.5 + 3.5 * unif(rng);
  arm.x_limit.setConstant(kInf);
  arm.dz_limit = unif(rng) < 0.5 ? 0.2 + 2.0 * unif(rng) : kInf;
  return arm;
}

// Condensed prediction (paper eqs. 23, 28): with w = [z_0; ...; z_{N-1}] and
// Delta u(l) = du_prev + sum_{i<=l} z_i, the stacked states are X = c + G w, G = Gamma S.
struct Condensed {
  Eigen::MatrixXd S;  // cumulative-sum blocks (nu N x nu N), lower triangular
  Eigen::MatrixXd G;  // state response to w (nx N x nu N)
  Eigen::VectorXd c;  // states at w = 0 (nx N)
};

Condensed condense(const ArmModel& arm, int N, const Eigen::Vector4d& x0,
                   const Eigen::Vector2d& du_prev) {
  const int nu = 2;
  const int nx = 4;
  const int n = nu * N;
  Condensed out;
  out.S = Eigen::MatrixXd::Zero(n, n);
  for (int l = 0; l < N; ++l) {
    for (int i = 0; i <= l; ++i) out.S.block(nu * l, nu * i, nu, nu).setIdentity();
  }
  std::vector<Eigen::Matrix4d> Apow(static_cast<std::size_t>(N) + 1);
  Apow[0].setIdentity();
  for (std::size_t l = 1; l < Apow.size(); ++l) Apow[l] = arm.A * Apow[l - 1];
  Eigen::MatrixXd Gamma = Eigen::MatrixXd::Zero(nx * N, n);
  out.c.resize(nx * N);
  for (int l = 0; l < N; ++l) {
    Eigen::Vector4d forced = Eigen::Vector4d::Zero();
    for (int i = 0; i <= l; ++i) {
      const Eigen::Matrix<double, 4, 2> AB = Apow[static_cast<std::size_t>(l - i)] * arm.B;
      Gamma.block(nx * l, nu * i, nx, nu) = AB;
      forced += AB * du_prev;
    }
    out.c.segment<4>(nx * l) = Apow[static_cast<std::size_t>(l) + 1] * x0 + forced;
  }
  out.G = Gamma * out.S;
  return out;
}

// Condensed MPC QP (paper eqs. 22, 26-27, 29-30): tracking cost on X, increment cost on w,
// F = [S; G] (input rows on cumulative sums, then state rows), rate bounds on w itself.
Qp build_mpc_qp(const ArmModel& arm, int N, const Eigen::Vector4d& x0,
                const Eigen::Vector2d& du_prev, const Eigen::Vector4d& x_target) {
  const int n = 2 * N;
  const Condensed cd = condense(arm, N, x0, du_prev);
  const Eigen::VectorXd Qbar = arm.q_weight.replicate(N, 1);
  const Eigen::VectorXd du_stack = du_prev.replicate(N, 1);
  const Eigen::VectorXd xl = arm.x_limit.replicate(N, 1);
  Qp qp;
  qp.H = 2.0 * (cd.G.transpose() * Qbar.asDiagonal() * cd.G);
  qp.H.diagonal() += 2.0 * arm.r_weight.replicate(N, 1);
  qp.H = (0.5 * (qp.H + qp.H.transpose())).eval();
  qp.d = 2.0 * cd.G.transpose() * (Qbar.asDiagonal() * (cd.c - x_target.replicate(N, 1)));
  qp.F.resize(6 * N, n);
  qp.F << cd.S, cd.G;
  qp.lbA.resize(6 * N);
  qp.ubA.resize(6 * N);
  qp.lbA << (-arm.u_limit).replicate(N, 1) - du_stack, -xl - cd.c;
  qp.ubA << arm.u_limit.replicate(N, 1) - du_stack, xl - cd.c;
  qp.lb = Eigen::VectorXd::Constant(n, -arm.dz_limit);
  qp.ub = Eigen::VectorXd::Constant(n, arm.dz_limit);
  return qp;
}

// A random MPC QP that is feasible by construction (w = 0 is feasible: the previous input lies
// in its box and the state box contains the free response with a margin), with a far target so
// that input, rate and state constraints become active.
Qp random_mpc_qp(std::mt19937& rng, int N) {
  std::uniform_real_distribution<double> unif(-1.0, 1.0);
  ArmModel arm = random_arm(rng);
  Eigen::Vector4d x0;
  x0 << unif(rng), unif(rng), unif(rng), unif(rng);
  const Eigen::Vector2d du_prev =
      0.9 * arm.u_limit.cwiseProduct(Eigen::Vector2d(unif(rng), unif(rng)));
  const Eigen::VectorXd response = condense(arm, N, x0, du_prev).c;
  for (int i = 0; i < 4; ++i) {
    double peak = 0.0;
    for (int l = 0; l < N; ++l) peak = std::max(peak, std::abs(response(4 * l + i)));
    const double margin = 0.05 + 0.5 * std::abs(unif(rng));
    arm.x_limit(i) = std::abs(unif(rng)) < 0.8 ? peak + margin : kInf;
  }
  Eigen::Vector4d target;
  for (int i = 0; i < 4; ++i) {
    const double scale = std::isfinite(arm.x_limit(i)) ? 1.5 * arm.x_limit(i) : 2.0;
    target(i) = scale * unif(rng);
  }
  return build_mpc_qp(arm, N, x0, du_prev, target);
}

struct KktError {
  double stationarity = 0.0;
  double primal = 0.0;
  double dual = 0.0;
  double complementarity = 0.0;
};

// Independent check of the first-order optimality conditions from the solver's outputs, in the
// documented convention H w + d = y + F^T yA (y >= 0 on a lower side, <= 0 on an upper side).
// Each residual is scaled by the magnitude of the terms it compares.
KktError kkt_error(const Qp& qp, const QpSolver& solver) {
  const Eigen::VectorXd w = solver.solution();
  const Eigen::VectorXd y = solver.bound_multipliers();
  const Eigen::VectorXd yA = solver.constraint_multipliers();
  KktError e;
  const Eigen::VectorXd Hw = qp.H * w;
  const Eigen::VectorXd grad = Hw + qp.d - y - qp.F.transpose() * yA;
  const double scale = 1.0 + Hw.lpNorm<Eigen::Infinity>() + qp.d.lpNorm<Eigen::Infinity>();
  e.stationarity = grad.lpNorm<Eigen::Infinity>() / scale;
  const auto side_check = [&](double value, double lo, double hi, double mult, double norm) {
    const double bscale = norm + std::max(std::isfinite(lo) ? std::abs(lo) : 0.0,
                                          std::isfinite(hi) ? std::abs(hi) : 0.0);
    e.primal = std::max(e.primal, (lo - value) / bscale);
    e.primal = std::max(e.primal, (value - hi) / bscale);
    // A positive multiplier needs a finite lower side, a negative one a finite upper side.
    if (mult > 0.0 && !std::isfinite(lo)) e.dual = std::max(e.dual, mult);
    if (mult < 0.0 && !std::isfinite(hi)) e.dual = std::max(e.dual, -mult);
    if (mult > 0.0 && std::isfinite(lo)) {
      e.complementarity =
          std::max(e.complementarity, mult * std::abs(value - lo) / (scale * bscale));
    }
    if (mult < 0.0 && std::isfinite(hi)) {
      e.complementarity =
          std::max(e.complementarity, -mult * std::abs(hi - value) / (scale * bscale));
    }
  };
  for (Eigen::Index i = 0; i < qp.n(); ++i) side_check(w(i), qp.lb(i), qp.ub(i), y(i), 1.0);
  const Eigen::VectorXd Fw = qp.F * w;
  for (Eigen::Index j = 0; j < qp.m(); ++j) {
    side_check(Fw(j), qp.lbA(j), qp.ubA(j), yA(j), qp.F.row(j).norm());
  }
  return e;
}

void expect_kkt(const Qp& qp, const QpSolver& solver, double tol, const char* what) {
  const KktError e = kkt_error(qp, solver);
  EXPECT_LE(e.stationarity, tol) << what;
  EXPECT_LE(e.primal, tol) << what;
  EXPECT_LE(e.dual, tol) << what;
  EXPECT_LE(e.complementarity, tol) << what;
}

// ---------------------------------------------------------------------------------------------
// Brute force: enumerate every assignment of each bound / constraint to inactive, lower or upper
// (equalities always active), solve the equality-constrained KKT system with a full-pivot LU,
// and keep the primal-feasible, dual-feasible candidate of least cost.
struct BruteForce {
  bool feasible = false;
  Eigen::VectorXd w;
  double cost = kInf;
};

BruteForce brute_force(const Qp& qp) {
  const Eigen::Index n = qp.n();
  const Eigen::Index m = qp.m();
  const Eigen::Index count = n + m;
  // Rows of all constraints in one matrix for convenience: [I; F].
  Eigen::MatrixXd rows(count, n);
  rows << Eigen::MatrixXd::Identity(n, n), qp.F;
  Eigen::VectorXd lo(count), hi(count);
  lo << qp.lb, qp.lbA;
  hi << qp.ub, qp.ubA;
  BruteForce best;
  std::vector<int> choice(static_cast<std::size_t>(count), 0);  // 0 off, 1 lower, 2 upper
  long total = 1;
  for (Eigen::Index k = 0; k < count; ++k) total *= 3;
  for (long code = 0; code < total; ++code) {
    long c = code;
    bool valid = true;
    int q = 0;
    for (Eigen::Index k = 0; k < count; ++k) {
      const int option = static_cast<int>(c % 3);
      c /= 3;
      choice[static_cast<std::size_t>(k)] = option;
      const bool equality = lo(k) == hi(k);
      // An equality may stay out of the set when it is implied by others (then it is checked
      // as a constraint like any inactive one).
      if (option == 1 && !std::isfinite(lo(k))) valid = false;
      if (option == 2 && (!std::isfinite(hi(k)) || equality)) valid = false;
      if (option != 0) ++q;
    }
    if (!valid) continue;
    Eigen::MatrixXd N(n, q);
    Eigen::VectorXd b(q);
    std::vector<bool> is_eq(static_cast<std::size_t>(q));
    int col = 0;
    for (Eigen::Index k = 0; k < count; ++k) {
      const int option = choice[static_cast<std::size_t>(k)];
      if (option == 0) continue;
      const double sign = option == 1 ? 1.0 : -1.0;
      N.col(col) = sign * rows.row(k).transpose();
      b(col) = sign * (option == 1 ? lo(k) : hi(k));
      is_eq[static_cast<std::size_t>(col)] = lo(k) == hi(k);
      ++col;
    }
    if (q > 0) {
      Eigen::FullPivLU<Eigen::MatrixXd> lu(N);
      lu.setThreshold(1e-10);
      if (lu.rank() < q) continue;
    }
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + q, n + q);
    K.topLeftCorner(n, n) = qp.H;
    K.topRightCorner(n, q) = -N;
    K.bottomLeftCorner(q, n) = N.transpose();
    Eigen::VectorXd rhs(n + q);
    rhs << -qp.d, b;
    const Eigen::VectorXd sol = K.fullPivLu().solve(rhs);
    const Eigen::VectorXd w = sol.head(n);
    const Eigen::VectorXd u = sol.tail(q);
    bool ok = true;
    for (int k = 0; k < q; ++k) {
      if (!is_eq[static_cast<std::size_t>(k)] && u(k) < -1e-9 * (1.0 + u.cwiseAbs().maxCoeff()))
        ok = false;
    }
    const Eigen::VectorXd v = rows * w;
    for (Eigen::Index k = 0; k < count && ok; ++k) {
      const double tol = 1e-9 * (1.0 + std::max(std::isfinite(lo(k)) ? std::abs(lo(k)) : 0.0,
                                                std::isfinite(hi(k)) ? std::abs(hi(k)) : 0.0));
      if (v(k) < lo(k) - tol || v(k) > hi(k) + tol) ok = false;
    }
    if (!ok) continue;
    const double cost = qp.cost(w);
    if (!best.feasible || cost < best.cost) {
      best.feasible = true;
      best.cost = cost;
      best.w = w;
    }
  }
  return best;
}

// Small random QP with every kind of bound: infinite sides, equalities, duplicated and
// linearly dependent rows; not necessarily feasible.
Qp random_small_qp(std::mt19937& rng) {
  std::uniform_real_distribution<double> unif(-1.0, 1.0);
  std::uniform_real_distribution<double> p(0.0, 1.0);
  const int n = 1 + static_cast<int>(rng() % 4);
  const int m = static_cast<int>(rng() % 4);
  Qp qp;
  Eigen::MatrixXd M = Eigen::MatrixXd::NullaryExpr(n, n, [&] { return unif(rng); });
  qp.H = M * M.transpose() + 0.1 * Eigen::MatrixXd::Identity(n, n);
  qp.d = Eigen::VectorXd::NullaryExpr(n, [&] { return 3.0 * unif(rng); });
  qp.F = Eigen::MatrixXd::NullaryExpr(m, n, [&] { return unif(rng); });
  if (m >= 2 && p(rng) < 0.3) qp.F.row(1) = qp.F.row(0);         // duplicate
  if (m >= 3 && p(rng) < 0.3) qp.F.row(2) = -2.0 * qp.F.row(0);  // dependent, opposite
  const auto sides = [&](Eigen::VectorXd& lo, Eigen::VectorXd& hi, int size) {
    lo.resize(size);
    hi.resize(size);
    for (int k = 0; k < size; ++k) {
      const double a = unif(rng);
      const double width = 1.5 * p(rng);
      lo(k) = p(rng) < 0.2 ? -kInf : a - width;
      hi(k) = p(rng) < 0.2 ? kInf : a + width;
      if (p(rng) < 0.1) hi(k) = lo(k) = a;
    }
  };
  sides(qp.lb, qp.ub, n);
  sides(qp.lbA, qp.ubA, m);
  return qp;
}

// ---------------------------------------------------------------------------------------------

TEST(QpSolverTest, SolvesHandComputedBoxProblem) {
  // min (w0 - 2)^2 + (w1 + 1)^2 over w in [-1, 1]^2 with w0 + w1 <= 0.5: the box clips w0 at 1,
  // w1 = -1 lies on its lower bound with a zero multiplier, the sum (0) is inactive.
  Qp qp;
  qp.H = 2.0 * Eigen::Matrix2d::Identity();
  qp.d = Eigen::Vector2d(-4.0, 2.0);
  qp.F = Eigen::RowVector2d(1.0, 1.0);
  qp.lb = Eigen::Vector2d::Constant(-1.0);
  qp.ub = Eigen::Vector2d::Constant(1.0);
  qp.lbA = Eigen::VectorXd::Constant(1, -kInf);
  qp.ubA = Eigen::VectorXd::Constant(1, 0.5);
  QpSolver solver(2, 1);
  ASSERT_EQ(solve(solver, qp), QpStatus::Solved);
  EXPECT_NEAR(solver.solution()(0), 1.0, 1e-12);
  EXPECT_NEAR(solver.solution()(1), -1.0, 1e-12);
  // y0 = grad_0 = 2*1 - 4 = -2 (upper side), y1 = 2*(-1) + 2 = 0 at the lower side.
  EXPECT_NEAR(solver.bound_multipliers()(0), -2.0, 1e-12);
  EXPECT_NEAR(solver.bound_multipliers()(1), 0.0, 1e-12);
  EXPECT_NEAR(solver.constraint_multipliers()(0), 0.0, 1e-12);
  EXPECT_EQ(solver.bound_activity()[0], QpActivity::Upper);
  EXPECT_NEAR(solver.objective(), qp.cost(solver.solution()), 1e-12);
}

TEST(QpSolverTest, KktConditionsHoldOnRandomMpcQps) {
  std::mt19937 rng(20240601);
  const int horizons[] = {5, 8, 10, 15, 20, 30, 50};
  QpSolver solver(100, 300);
  int active_total = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const int N = trial < 2800 ? horizons[trial % 5] : horizons[5 + trial % 2];
    const Qp qp = random_mpc_qp(rng, N);
    solver.reset_warm_start();
    ASSERT_EQ(solve(solver, qp), QpStatus::Solved) << "trial " << trial;
    const KktError e = kkt_error(qp, solver);
    ASSERT_LE(e.stationarity, 1e-9) << "trial " << trial;
    ASSERT_LE(e.primal, 1e-9) << "trial " << trial;
    ASSERT_LE(e.dual, 1e-9) << "trial " << trial;
    ASSERT_LE(e.complementarity, 1e-9) << "trial " << trial;
    EXPECT_NEAR(solver.objective(), qp.cost(solver.solution()),
                1e-9 * (1.0 + std::abs(solver.objective())));
    for (QpActivity a : solver.constraint_activity()) active_total += a != QpActivity::Inactive;
    for (QpActivity a : solver.bound_activity()) active_total += a != QpActivity::Inactive;
  }
  // The generator must exercise the active-set logic, not only unconstrained minima.
  EXPECT_GT(active_total, 3000);
}

TEST(QpSolverTest, MatchesBruteForceActiveSetEnumeration) {
  std::mt19937 rng(7);
  QpSolver solver(4, 3);
  int feasible = 0;
  int infeasible = 0;
  for (int trial = 0; trial < 1500; ++trial) {
    const Qp qp = random_small_qp(rng);
    const BruteForce reference = brute_force(qp);
    solver.reset_warm_start();
    const QpStatus status = solve(solver, qp);
    if (!reference.feasible) {
      EXPECT_EQ(status, QpStatus::Infeasible) << "trial " << trial;
      ++infeasible;
      continue;
    }
    ++feasible;
    ASSERT_EQ(status, QpStatus::Solved) << "trial " << trial;
    const Eigen::VectorXd w = solver.solution();
    EXPECT_LE((w - reference.w).lpNorm<Eigen::Infinity>(), 1e-7 * (1.0 + reference.w.norm()))
        << "trial " << trial;
    EXPECT_NEAR(solver.objective(), reference.cost, 1e-8 * (1.0 + std::abs(reference.cost)))
        << "trial " << trial;
    expect_kkt(qp, solver, 1e-9, "brute-force problem");
  }
  EXPECT_GT(feasible, 300);
  EXPECT_GT(infeasible, 50);
}

// A sequence of MPC QPs along a slowly moving operating point, as a controller sees them from one
// sampling instant to the next. The plant follows a smooth input inside its box (an open-loop
// run, so that every QP is feasible: a closed loop with hard state boxes and no terminal set can
// legitimately turn infeasible); the position box is the tightest one that keeps w = 0 feasible
// and the target lies beyond it, so input, rate and state constraints keep switching.
std::vector<Qp> mpc_sequence(std::uint32_t seed, int N, int steps) {
  std::mt19937 rng(seed);
  ArmModel arm = random_arm(rng);
  arm.u_limit << 2.0, 2.0;
  arm.dz_limit = 0.3;
  std::vector<Eigen::Vector4d> xs;
  std::vector<Eigen::Vector2d> dus;
  Eigen::Vector4d x = Eigen::Vector4d::Zero();
  Eigen::Vector2d peak = Eigen::Vector2d::Zero();
  for (int k = 0; k < steps; ++k) {
    const Eigen::Vector2d du(1.8 * std::sin(0.03 * k), 1.8 * std::cos(0.05 * k));
    xs.push_back(x);
    dus.push_back(du);
    const Eigen::VectorXd c = condense(arm, N, x, du).c;
    for (int l = 0; l < N; ++l) peak = peak.cwiseMax(c.segment<2>(4 * l).cwiseAbs());
    x = arm.A * x + arm.B * du;
  }
  arm.x_limit << peak(0) + 0.01, peak(1) + 0.01, kInf, kInf;
  std::vector<Qp> qps;
  for (int k = 0; k < steps; ++k) {
    const double phase = 0.05 * k;
    const Eigen::Vector4d target(2.0 * peak(0) * std::sin(phase),
                                 2.0 * peak(1) * std::cos(0.7 * phase), 0.0, 0.0);
    qps.push_back(build_mpc_qp(arm, N, xs[static_cast<std::size_t>(k)],
                               dus[static_cast<std::size_t>(k)], target));
  }
  return qps;
}

TEST(QpSolverTest, WarmStartMatchesColdStartWithFewerIterations) {
  for (const int N : {5, 20, 50}) {
    const std::vector<Qp> qps = mpc_sequence(99 + static_cast<std::uint32_t>(N), N, 200);
    ASSERT_EQ(qps.size(), 200u);
    QpSolver warm(2 * N, 6 * N);
    QpSettings cold_settings;
    cold_settings.warm_start = false;
    QpSolver cold(2 * N, 6 * N, cold_settings);
    long warm_iterations = 0;
    long cold_iterations = 0;
    int warm_reused = 0;
    for (const Qp& qp : qps) {
      ASSERT_EQ(solve(warm, qp), QpStatus::Solved);
      ASSERT_EQ(solve(cold, qp), QpStatus::Solved);
      const Eigen::VectorXd wc = cold.solution();
      EXPECT_LE((warm.solution() - wc).lpNorm<Eigen::Infinity>(), 1e-9 * (1.0 + wc.norm()));
      EXPECT_EQ(cold.warm_start_size(), 0);
      warm_iterations += warm.iterations();
      cold_iterations += cold.iterations();
      warm_reused += warm.warm_start_size();
      expect_kkt(qp, warm, 1e-9, "warm");
    }
    EXPECT_GT(cold_iterations, 400) << "N=" << N << ": sequence must keep constraints active";
    EXPECT_GT(warm_reused, 200);
    EXPECT_LT(2 * warm_iterations, cold_iterations) << "N=" << N;
  }
}

TEST(QpSolverTest, OptimalWorkingSetGuessNeedsNoIterations) {
  std::mt19937 rng(31);
  const Qp qp = random_mpc_qp(rng, 10);
  QpSolver reference(20, 60);
  ASSERT_EQ(solve(reference, qp), QpStatus::Solved);
  ASSERT_GT(reference.iterations(), 0);
  QpSolver guessed(20, 60);
  ASSERT_TRUE(guessed.set_working_set(reference.bound_activity(), reference.constraint_activity()));
  ASSERT_EQ(solve(guessed, qp), QpStatus::Solved);
  EXPECT_EQ(guessed.iterations(), 0);
  EXPECT_LE((guessed.solution() - reference.solution()).lpNorm<Eigen::Infinity>(), 1e-10);
  // A wrong guess (everything at the upper side) is repaired, not trusted.
  std::vector<QpActivity> all_upper(60, QpActivity::Upper);
  std::vector<QpActivity> bounds_upper(20, QpActivity::Upper);
  ASSERT_TRUE(guessed.set_working_set(bounds_upper, all_upper));
  ASSERT_EQ(solve(guessed, qp), QpStatus::Solved);
  EXPECT_LE((guessed.solution() - reference.solution()).lpNorm<Eigen::Infinity>(), 1e-9);
  expect_kkt(qp, guessed, 1e-9, "wrong guess");
  EXPECT_FALSE(guessed.set_working_set(std::vector<QpActivity>(21), {}));
}

TEST(QpSolverTest, FactoredSolveMatchesSolve) {
  std::mt19937 rng(5);
  QpSolver plain(40, 120);
  QpSolver factored(40, 120);
  for (int trial = 0; trial < 100; ++trial) {
    const Qp qp = random_mpc_qp(rng, 5 + trial % 16);
    const Eigen::MatrixXd L = qp.H.llt().matrixL();
    ASSERT_EQ(solve(plain, qp), QpStatus::Solved);
    ASSERT_EQ(factored.solve_factored(L, qp.d, qp.F, qp.lb, qp.ub, qp.lbA, qp.ubA),
              QpStatus::Solved);
    EXPECT_LE((factored.solution() - plain.solution()).lpNorm<Eigen::Infinity>(),
              1e-9 * (1.0 + plain.solution().norm()));
    EXPECT_NEAR(factored.objective(), plain.objective(),
                1e-9 * (1.0 + std::abs(plain.objective())));
  }
}

Qp two_variable_qp() {
  Qp qp;
  qp.H = Eigen::Matrix2d::Identity();
  qp.d = Eigen::Vector2d(-1.0, -1.0);
  qp.F = Eigen::MatrixXd(0, 2);
  qp.lb = Eigen::Vector2d::Constant(-kInf);
  qp.ub = Eigen::Vector2d::Constant(kInf);
  qp.lbA = Eigen::VectorXd(0);
  qp.ubA = Eigen::VectorXd(0);
  return qp;
}

TEST(QpSolverTest, ReportsInfeasibleForContradictoryConstraints) {
  QpSolver solver(2, 4);
  {
    Qp qp = two_variable_qp();  // lb > ub
    qp.lb(0) = 1.0;
    qp.ub(0) = 0.0;
    EXPECT_EQ(solve(solver, qp), QpStatus::Infeasible);
  }
  {
    Qp qp = two_variable_qp();  // lbA > ubA
    qp.F = Eigen::RowVector2d(1.0, 1.0);
    qp.lbA = Eigen::VectorXd::Constant(1, 2.0);
    qp.ubA = Eigen::VectorXd::Constant(1, 1.0);
    EXPECT_EQ(solve(solver, qp), QpStatus::Infeasible);
  }
  {
    Qp qp = two_variable_qp();  // w0 + w1 >= 2 and w0 + w1 <= 1 as separate rows
    qp.F.resize(2, 2);
    qp.F << 1.0, 1.0, 1.0, 1.0;
    qp.lbA = Eigen::Vector2d(2.0, -kInf);
    qp.ubA = Eigen::Vector2d(kInf, 1.0);
    EXPECT_EQ(solve(solver, qp), QpStatus::Infeasible);
  }
  {
    Qp qp = two_variable_qp();  // box [-1, 1]^2 against w0 + w1 >= 3
    qp.lb.setConstant(-1.0);
    qp.ub.setConstant(1.0);
    qp.F = Eigen::RowVector2d(1.0, 1.0);
    qp.lbA = Eigen::VectorXd::Constant(1, 3.0);
    qp.ubA = Eigen::VectorXd::Constant(1, kInf);
    EXPECT_EQ(solve(solver, qp), QpStatus::Infeasible);
  }
  {
    Qp qp = two_variable_qp();  // inconsistent dependent equalities
    qp.F.resize(2, 2);
    qp.F << 1.0, 1.0, 2.0, 2.0;
    qp.lbA = qp.ubA = Eigen::Vector2d(1.0, 3.0);
    EXPECT_EQ(solve(solver, qp), QpStatus::Infeasible);
  }
  {
    Qp qp = two_variable_qp();  // equality against a bound
    qp.ub(0) = 0.0;
    qp.ub(1) = 0.0;
    qp.F = Eigen::RowVector2d(1.0, 1.0);
    qp.lbA = qp.ubA = Eigen::VectorXd::Constant(1, 0.5);
    EXPECT_EQ(solve(solver, qp), QpStatus::Infeasible);
  }
  {
    Qp qp = two_variable_qp();  // a zero row that cannot be satisfied
    qp.F = Eigen::RowVector2d(0.0, 0.0);
    qp.lbA = Eigen::VectorXd::Constant(1, 1.0);
    qp.ubA = Eigen::VectorXd::Constant(1, kInf);
    EXPECT_EQ(solve(solver, qp), QpStatus::Infeasible);
  }
  EXPECT_FALSE(is_error(QpStatus::Infeasible));
}

TEST(QpSolverTest, SolvesDegenerateProblemsAgainstBruteForce) {
  QpSolver solver(3, 6);
  std::vector<Qp> cases;
  Qp base;
  base.H = Eigen::Matrix3d::Identity() * 2.0;
  base.H(0, 1) = base.H(1, 0) = 0.5;
  base.d = Eigen::Vector3d(-3.0, -3.0, 1.0);
  base.lb = Eigen::Vector3d::Constant(-kInf);
  base.ub = Eigen::Vector3d::Constant(kInf);
  {
    Qp qp = base;  // duplicate rows, both binding
    qp.F.resize(3, 3);
    qp.F << 1, 1, 0, 1, 1, 0, 1, 1, 0;
    qp.lbA = Eigen::Vector3d::Constant(-kInf);
    qp.ubA = Eigen::Vector3d::Constant(1.0);
    cases.push_back(qp);
  }
  {
    Qp qp = base;  // linearly dependent rows (scaled, and a sum of two others)
    qp.F.resize(4, 3);
    qp.F << 1, 0, 0, 0, 1, 0, 1, 1, 0, 2, 2, 0;
    qp.lbA = Eigen::Vector4d::Constant(-kInf);
    qp.ubA = Eigen::Vector4d(0.4, 0.4, 0.8, 1.6);
    cases.push_back(qp);
  }
  {
    Qp qp = base;  // equalities, one of them redundant but consistent
    qp.F.resize(3, 3);
    qp.F << 1, 1, 1, 1, -1, 0, 2, 2, 2;
    qp.lbA = qp.ubA = Eigen::Vector3d(1.0, 0.25, 2.0);
    cases.push_back(qp);
  }
  {
    Qp qp = base;  // redundant bounds (a bound implied by a tighter constraint) and lb == ub
    qp.lb = Eigen::Vector3d(-kInf, -10.0, 0.3);
    qp.ub = Eigen::Vector3d(0.5, 10.0, 0.3);
    qp.F.resize(2, 3);
    qp.F << 1, 0, 0, 0, 1, 0;
    qp.lbA = Eigen::Vector2d(-kInf, -5.0);
    qp.ubA = Eigen::Vector2d(0.2, 0.1);
    cases.push_back(qp);
  }
  {
    Qp qp = base;  // a bound duplicated as a general row, and an equality fixing both
    qp.ub = Eigen::Vector3d(1.0, kInf, kInf);
    qp.F.resize(2, 3);
    qp.F << 1, 0, 0, 1, 0, 0;
    qp.lbA = Eigen::Vector2d(-kInf, 1.0);
    qp.ubA = Eigen::Vector2d(1.0, 1.0);
    cases.push_back(qp);
  }
  {
    Qp qp = base;  // degenerate vertex: three constraints through one point in 2-D
    qp.F.resize(3, 3);
    qp.F << 1, 0, 0, 0, 1, 0, 1, 1, 0;
    qp.lbA = Eigen::Vector3d::Constant(-kInf);
    qp.ubA = Eigen::Vector3d(0.5, 0.5, 1.0);
    cases.push_back(qp);
  }
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const Qp& qp = cases[k];
    const BruteForce reference = brute_force(qp);
    ASSERT_TRUE(reference.feasible) << "case " << k;
    for (const bool warm : {false, true}) {
      if (!warm) solver.reset_warm_start();
      ASSERT_EQ(solve(solver, qp), QpStatus::Solved) << "case " << k;
      EXPECT_LE((solver.solution() - reference.w).lpNorm<Eigen::Infinity>(), 1e-9) << "case " << k;
      expect_kkt(qp, solver, 1e-9, "degenerate");
    }
  }
}

TEST(QpSolverTest, ReportsIterationLimit) {
  std::mt19937 rng(11);
  Qp qp;
  for (;;) {
    qp = random_mpc_qp(rng, 10);
    QpSolver probe(20, 60);
    ASSERT_EQ(solve(probe, qp), QpStatus::Solved);
    if (probe.iterations() >= 3) break;
  }
  QpSettings settings;
  settings.max_iterations = 2;
  QpSolver limited(20, 60, settings);
  EXPECT_EQ(solve(limited, qp), QpStatus::IterationLimit);
  EXPECT_LE(limited.iterations(), 2);
  EXPECT_FALSE(is_error(QpStatus::IterationLimit));
  settings.max_iterations = 0;
  QpSolver none(20, 60, settings);
  EXPECT_EQ(solve(none, qp), QpStatus::IterationLimit);
  // An unconstrained minimum needs no iteration, so a zero cap still solves it.
  EXPECT_EQ(solve(none, two_variable_qp()), QpStatus::Solved);
}

TEST(QpSolverTest, RejectsBadInputsAsErrors) {
  QpSolver solver(2, 1);
  const Qp good = two_variable_qp();
  const auto expect_error = [&](const Qp& qp, QpStatus expected, const char* what) {
    const QpStatus status = solve(solver, qp);
    EXPECT_EQ(status, expected) << what << ": " << to_string(status);
    EXPECT_TRUE(is_error(status)) << what;
    EXPECT_EQ(solver.solution().size(), 0) << what;
    EXPECT_EQ(solver.bound_activity().size(), 0u) << what;
  };
  {
    Qp qp = good;
    qp.H(0, 0) = kNaN;
    expect_error(qp, QpStatus::NonFiniteInput, "NaN in H");
  }
  {
    Qp qp = good;
    qp.H(1, 0) = qp.H(0, 1) = kInf;
    expect_error(qp, QpStatus::NonFiniteInput, "inf in H");
  }
  {
    Qp qp = good;
    qp.d(1) = kNaN;
    expect_error(qp, QpStatus::NonFiniteInput, "NaN in d");
  }
  {
    Qp qp = good;
    qp.lb(0) = kNaN;
    expect_error(qp, QpStatus::NonFiniteInput, "NaN in lb");
  }
  {
    Qp qp = good;
    qp.F = Eigen::RowVector2d(kNaN, 1.0);
    qp.lbA = qp.ubA = Eigen::VectorXd::Constant(1, 0.0);
    expect_error(qp, QpStatus::NonFiniteInput, "NaN in F");
  }
  {
    Qp qp = good;
    qp.F = Eigen::RowVector2d(1.0, 1.0);
    qp.lbA = Eigen::VectorXd::Constant(1, 0.0);
    qp.ubA = Eigen::VectorXd::Constant(1, kNaN);
    expect_error(qp, QpStatus::NonFiniteInput, "NaN in ubA");
  }
  {
    Qp qp = good;
    qp.d = Eigen::Vector3d::Zero();
    expect_error(qp, QpStatus::InvalidDimensions, "d too long");
  }
  {
    Qp qp = good;
    qp.ub = Eigen::VectorXd::Zero(1);
    expect_error(qp, QpStatus::InvalidDimensions, "ub too short");
  }
  {
    Qp qp = good;
    qp.F = Eigen::RowVector3d(1.0, 1.0, 1.0);
    qp.lbA = qp.ubA = Eigen::VectorXd::Constant(1, 0.0);
    expect_error(qp, QpStatus::InvalidDimensions, "F has wrong column count");
  }
  {
    Qp qp = good;
    qp.F = Eigen::RowVector2d(1.0, 1.0);
    expect_error(qp, QpStatus::InvalidDimensions, "lbA/ubA missing");
  }
  {
    Qp qp = good;
    qp.F = Eigen::MatrixXd::Ones(2, 2);
    qp.lbA = qp.ubA = Eigen::Vector2d::Zero();
    expect_error(qp, QpStatus::InvalidDimensions, "m above capacity");
  }
  {
    Qp qp;
    qp.H = Eigen::Matrix3d::Identity();
    qp.d = qp.lb = qp.ub = Eigen::Vector3d::Zero();
    qp.F = Eigen::MatrixXd(0, 3);
    qp.lbA = qp.ubA = Eigen::VectorXd(0);
    expect_error(qp, QpStatus::InvalidDimensions, "n above capacity");
  }
  {
    Qp qp = good;
    qp.H = Eigen::MatrixXd::Identity(2, 3);
    expect_error(qp, QpStatus::InvalidDimensions, "H not square");
  }
  {
    Qp qp = good;
    qp.H(0, 1) = 0.5;
    expect_error(qp, QpStatus::HessianNotSymmetric, "asymmetric H");
  }
  {
    Qp qp = good;
    qp.H(1, 1) = -1.0;
    expect_error(qp, QpStatus::HessianNotPositiveDefinite, "indefinite H");
  }
  {
    Qp qp = good;
    qp.H << 1.0, 1.0, 1.0, 1.0;
    expect_error(qp, QpStatus::HessianNotPositiveDefinite, "singular H");
  }
  {
    const Eigen::Matrix2d L = Eigen::Vector2d(1.0, 0.0).asDiagonal();
    EXPECT_EQ(solver.solve_factored(L, good.d, good.F, good.lb, good.ub, good.lbA, good.ubA),
              QpStatus::HessianNotPositiveDefinite);
  }
  // A rejected call leaves the solver usable.
  ASSERT_EQ(solve(solver, good), QpStatus::Solved);
  EXPECT_NEAR(solver.solution()(0), 1.0, 1e-14);

  EXPECT_ERROR(QpSolver(0, 1), ErrorKind::InvalidRequest, "max_variables");
  EXPECT_ERROR(QpSolver(1, -1), ErrorKind::InvalidRequest, "max_constraints");
  QpSettings bad;
  bad.primal_tolerance = 0.0;
  EXPECT_ERROR(QpSolver(1, 1, bad), ErrorKind::InvalidRequest, "");
}

TEST(QpSolverTest, StatusNamesAreDistinct) {
  const QpStatus all[] = {QpStatus::Solved,
                          QpStatus::Infeasible,
                          QpStatus::IterationLimit,
                          QpStatus::InvalidDimensions,
                          QpStatus::NonFiniteInput,
                          QpStatus::HessianNotSymmetric,
                          QpStatus::HessianNotPositiveDefinite};
  for (const QpStatus a : all) {
    for (const QpStatus b : all) {
      if (a != b) {
        EXPECT_NE(to_string(a), to_string(b));
      }
    }
  }
  EXPECT_EQ(to_string(QpStatus::Solved), "Solved");
  EXPECT_TRUE(is_error(QpStatus::InvalidDimensions));
}

TEST(AllocationCounterTest, SeesOperatorNewAndEigenAllocations) {
  test::AllocationCounter counter;
  auto* volatile p = new int(3);
  delete p;
  EXPECT_EQ(counter.allocations(), 1u);
  EXPECT_EQ(counter.deallocations(), 1u);
  counter.reset();
  {
    Eigen::VectorXd v = Eigen::VectorXd::Random(1000);
    EXPECT_GT(v.size(), 0);
  }
  EXPECT_EQ(counter.allocations(), 1u);
  EXPECT_GE(counter.bytes(), 8000u);
  {
    test::AllocationCounter inner;
    std::vector<double> buffer(10);
    EXPECT_EQ(inner.allocations(), 1u);
  }
  EXPECT_EQ(counter.allocations(), 2u);
}

TEST(QpSolverTest, SolveDoesNotAllocateAfterSetup) {
  std::mt19937 rng(3);
  std::vector<Qp> qps;
  for (int k = 0; k < 40; ++k) qps.push_back(random_mpc_qp(rng, k % 2 == 0 ? 5 : 50));
  const std::vector<Qp> sequence = mpc_sequence(17, 20, 100);
  std::vector<Eigen::MatrixXd> factors;
  for (const Qp& qp : qps) factors.push_back(qp.H.llt().matrixL());
  Qp bad = two_variable_qp();
  bad.d(0) = kNaN;
  const Eigen::VectorXd wrong_size = Eigen::VectorXd::Zero(7);

  QpSolver solver(100, 300);
  test::AllocationCounter counter;
  int solved = 0;
  for (int round = 0; round < 25; ++round) {
    for (std::size_t k = 0; k < qps.size(); ++k) {
      const Qp& qp = qps[k];
      solved += solve(solver, qp) == QpStatus::Solved;
      solved += solver.solve_factored(factors[k], qp.d, qp.F, qp.lb, qp.ub, qp.lbA, qp.ubA) ==
                QpStatus::Solved;
    }
    for (const Qp& qp : sequence) solved += solve(solver, qp) == QpStatus::Solved;
    solver.reset_warm_start();
    solved += solve(solver, bad) == QpStatus::Solved;
    solved += solver.solve(bad.H, wrong_size, bad.F, bad.lb, bad.ub, bad.lbA, bad.ubA) ==
              QpStatus::Solved;
    solved += solver.set_working_set(solver.bound_activity(), solver.constraint_activity());
  }
  const std::uint64_t allocations = counter.allocations();
  EXPECT_EQ(allocations, 0u);
  EXPECT_EQ(solved, 25 * (2 * 40 + 100 + 1));
}

}  // namespace
}  // namespace armop::control
