#include "armop/control/qp_solver.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "armop/model/error.hpp"

// Goldfarb-Idnani dual active-set method. Notation (Goldfarb & Idnani 1983):
//   every constraint is written n^T w >= b (upper sides negated),
//   H = L L^T, J = L^-T Q with L^-1 N = Q [R; 0] for the working-set normals N (n x q),
//   J1 = J(:, 0:q), J2 = J(:, q:n). Then J J^T = H^-1, J^T N = [R; 0], and for a new normal n+
//   with dv = J^T n+: the primal step direction is z = J2 dv2 and the dual one r = R^-1 dv1.
// The minimiser over a working set (used for warm starts and the final refinement) is
//   w = J1 R^-T b_A - J2 J2^T d,   u = R^-1 (R^-T b_A + J1^T d),
// which follows from H w + d = N u and N^T w = b_A.

namespace armop::control {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Rotation [c s; -s c] mapping (a, b) to (h, 0) with h >= 0.
struct Givens {
  double c;
  double s;
  double h;
};

Givens make_givens(double a, double b) {
  // The entries are O(|J|) and O(|R|): no overflow guard (hypot) needed, and hypot is slow.
  const double h = std::sqrt(a * a + b * b);
  if (h == 0.0) return {1.0, 0.0, 0.0};
  return {a / h, b / h, h};
}

// Applies the rotation to the column pair (x, y): x <- c x + s y, y <- -s x + c y.
void rotate(double* x, double* y, Eigen::Index len, const Givens& g) {
  for (Eigen::Index i = 0; i < len; ++i) {
    const double xi = x[i];
    const double yi = y[i];
    x[i] = g.c * xi + g.s * yi;
    y[i] = g.c * yi - g.s * xi;
  }
}

}  // namespace

std::string_view to_string(QpStatus status) noexcept {
  switch (status) {
    case QpStatus::Solved:
      return "Solved";
    case QpStatus::Infeasible:
      return "Infeasible";
    case QpStatus::IterationLimit:
      return "IterationLimit";
    case QpStatus::InvalidDimensions:
      return "InvalidDimensions";
    case QpStatus::NonFiniteInput:
      return "NonFiniteInput";
    case QpStatus::HessianNotSymmetric:
      return "HessianNotSymmetric";
    case QpStatus::HessianNotPositiveDefinite:
      return "HessianNotPositiveDefinite";
  }
  return "Unknown";
}

std::string_view outcome_name(QpStatus status) noexcept {
  switch (status) {
    case QpStatus::Solved:
      return "solved";
    case QpStatus::Infeasible:
      return "infeasible";
    case QpStatus::IterationLimit:
      return "iteration_limit";
    case QpStatus::InvalidDimensions:
      return "invalid_dimensions";
    case QpStatus::NonFiniteInput:
      return "non_finite_input";
    case QpStatus::HessianNotSymmetric:
      return "hessian_not_symmetric";
    case QpStatus::HessianNotPositiveDefinite:
      return "hessian_not_positive_definite";
  }
  return "unknown";
}

QpSolver::QpSolver(Eigen::Index max_variables, Eigen::Index max_constraints, QpSettings settings)
    : max_n_(max_variables), max_m_(max_constraints), settings_(settings) {
  if (max_variables < 1) {
    throw Error(ErrorKind::InvalidRequest, "max_variables",
                "QpSolver: max_variables must be >= 1, got " + std::to_string(max_variables));
  }
  if (max_constraints < 0) {
    throw Error(ErrorKind::InvalidRequest, "max_constraints",
                "QpSolver: max_constraints must be >= 0, got " + std::to_string(max_constraints));
  }
  if (settings.max_iterations < 0) {
    throw Error(
        ErrorKind::InvalidRequest, "max_iterations",
        "QpSolver: max_iterations must be >= 0, got " + std::to_string(settings.max_iterations));
  }
  if (!(settings.primal_tolerance > 0.0) || !(settings.dependence_tolerance > 0.0) ||
      !(settings.symmetry_tolerance >= 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "",
                "QpSolver: tolerances must be positive (symmetry_tolerance >= 0), got primal " +
                    std::to_string(settings.primal_tolerance) + ", dependence " +
                    std::to_string(settings.dependence_tolerance) + ", symmetry " +
                    std::to_string(settings.symmetry_tolerance));
  }
  const Eigen::Index n = max_n_;
  const Eigen::Index m = max_m_;
  L_.setZero(n, n);
  J_.setZero(n, n);
  R_.setZero(n, n);
  working_.reserve(static_cast<std::size_t>(n));
  u_.setZero(n);
  w_.setZero(n);
  y_.setZero(n);
  yA_.setZero(m);
  Fw_.setZero(m);
  row_norm_.setZero(m);
  normal_.setZero(n);
  dvec_.setZero(n);
  z_.setZero(n);
  r_.setZero(n);
  tmp_.setZero(n);
  house_.setZero(n);
  bound_activity_.assign(static_cast<std::size_t>(n), QpActivity::Inactive);
  constraint_activity_.assign(static_cast<std::size_t>(m), QpActivity::Inactive);
  guess_bounds_.assign(static_cast<std::size_t>(n), QpActivity::Inactive);
  guess_constraints_.assign(static_cast<std::size_t>(m), QpActivity::Inactive);
}

QpStatus QpSolver::solve(const Eigen::Ref<const Eigen::MatrixXd>& H,
                         const Eigen::Ref<const Eigen::VectorXd>& d,
                         const Eigen::Ref<const Eigen::MatrixXd>& F,
                         const Eigen::Ref<const Eigen::VectorXd>& lb,
                         const Eigen::Ref<const Eigen::VectorXd>& ub,
                         const Eigen::Ref<const Eigen::VectorXd>& lbA,
                         const Eigen::Ref<const Eigen::VectorXd>& ubA) {
  if (const QpStatus s = check_inputs(H, false, d, F, lb, ub, lbA, ubA); is_error(s)) {
    reject();
    return s;
  }
  if (!factorize_hessian(H)) {
    reject();
    return QpStatus::HessianNotPositiveDefinite;
  }
  return run(d, F, lb, ub, lbA, ubA);
}

QpStatus QpSolver::solve_factored(const Eigen::Ref<const Eigen::MatrixXd>& L,
                                  const Eigen::Ref<const Eigen::VectorXd>& d,
                                  const Eigen::Ref<const Eigen::MatrixXd>& F,
                                  const Eigen::Ref<const Eigen::VectorXd>& lb,
                                  const Eigen::Ref<const Eigen::VectorXd>& ub,
                                  const Eigen::Ref<const Eigen::VectorXd>& lbA,
                                  const Eigen::Ref<const Eigen::VectorXd>& ubA) {
  if (const QpStatus s = check_inputs(L, true, d, F, lb, ub, lbA, ubA); is_error(s)) {
    reject();
    return s;
  }
  L_.topLeftCorner(n_, n_).triangularView<Eigen::Lower>() = L.triangularView<Eigen::Lower>();
  if (!invert_factor()) {
    reject();
    return QpStatus::HessianNotPositiveDefinite;
  }
  return run(d, F, lb, ub, lbA, ubA);
}

bool QpSolver::set_working_set(std::span<const QpActivity> bounds,
                               std::span<const QpActivity> constraints) {
  if (bounds.size() > static_cast<std::size_t>(max_n_) ||
      constraints.size() > static_cast<std::size_t>(max_m_)) {
    return false;
  }
  std::copy(bounds.begin(), bounds.end(), guess_bounds_.begin());
  std::copy(constraints.begin(), constraints.end(), guess_constraints_.begin());
  guess_n_ = static_cast<Eigen::Index>(bounds.size());
  guess_m_ = static_cast<Eigen::Index>(constraints.size());
  have_guess_ = true;
  return true;
}

void QpSolver::reset_warm_start() noexcept { have_guess_ = false; }

Eigen::VectorBlock<const Eigen::VectorXd> QpSolver::solution() const { return w_.head(result_n_); }
Eigen::VectorBlock<const Eigen::VectorXd> QpSolver::bound_multipliers() const {
  return y_.head(result_n_);
}
Eigen::VectorBlock<const Eigen::VectorXd> QpSolver::constraint_multipliers() const {
  return yA_.head(result_m_);
}
std::span<const QpActivity> QpSolver::bound_activity() const {
  return {bound_activity_.data(), static_cast<std::size_t>(result_n_)};
}
std::span<const QpActivity> QpSolver::constraint_activity() const {
  return {constraint_activity_.data(), static_cast<std::size_t>(result_m_)};
}

void QpSolver::reject() noexcept {
  result_n_ = 0;
  result_m_ = 0;
  objective_ = 0.0;
  iterations_ = 0;
  warm_start_size_ = 0;
}

QpStatus QpSolver::check_inputs(const Eigen::Ref<const Eigen::MatrixXd>& M, bool is_factor,
                                const Eigen::Ref<const Eigen::VectorXd>& d,
                                const Eigen::Ref<const Eigen::MatrixXd>& F,
                                const Eigen::Ref<const Eigen::VectorXd>& lb,
                                const Eigen::Ref<const Eigen::VectorXd>& ub,
                                const Eigen::Ref<const Eigen::VectorXd>& lbA,
                                const Eigen::Ref<const Eigen::VectorXd>& ubA) {
  const Eigen::Index n = M.rows();
  const Eigen::Index m = F.rows();
  if (n < 1 || n > max_n_ || M.cols() != n || d.size() != n || lb.size() != n || ub.size() != n ||
      m > max_m_ || (m > 0 && F.cols() != n) || lbA.size() != m || ubA.size() != m) {
    return QpStatus::InvalidDimensions;
  }
  n_ = n;
  m_ = m;
  if (is_factor) {
    for (Eigen::Index j = 0; j < n; ++j) {
      if (!M.col(j).tail(n - j).allFinite()) return QpStatus::NonFiniteInput;
    }
  } else if (!M.allFinite()) {
    return QpStatus::NonFiniteInput;
  }
  if (!d.allFinite() || !F.allFinite() || lb.hasNaN() || ub.hasNaN() || lbA.hasNaN() ||
      ubA.hasNaN()) {
    return QpStatus::NonFiniteInput;
  }
  if (!is_factor) {
    double max_abs = 0.0;
    double max_asym = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      for (Eigen::Index i = j; i < n; ++i) {
        max_abs = std::max(max_abs, std::abs(M(i, j)));
        max_asym = std::max(max_asym, std::abs(M(i, j) - M(j, i)));
      }
    }
    if (max_asym > settings_.symmetry_tolerance * max_abs) return QpStatus::HessianNotSymmetric;
  }
  return QpStatus::Solved;
}

bool QpSolver::factorize_hessian(const Eigen::Ref<const Eigen::MatrixXd>& H) {
  const Eigen::Index n = n_;
  Eigen::Ref<Eigen::MatrixXd> L = L_.topLeftCorner(n, n);
  L.triangularView<Eigen::Lower>() = H.triangularView<Eigen::Lower>();
  // In-place LLT on a Ref works on our preallocated storage (no copy, no allocation).
  const Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(L);
  if (llt.info() != Eigen::Success) return false;
  // A pivot at rounding level means H is only semidefinite: the dual method would divide by it.
  const double max_diag = H.diagonal().maxCoeff();
  if (!(L.diagonal().minCoeff() > std::sqrt(1e-14 * max_diag))) return false;
  return invert_factor();
}

bool QpSolver::invert_factor() {
  // J = L^-T = (L^-1)^T. X = L^-1 is formed column by column by forward substitution in axpy
  // form (contiguous columns of L and X, n^3/6 flops) in R's storage, which is free while the
  // working set is empty, and transposed into J. Measured 1.5x faster than Eigen's blocked
  // triangular solve with the identity (3x the flops) at n = 100.
  const Eigen::Index n = n_;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!(L_(i, i) > 0.0)) return false;
  }
  auto X = R_.topLeftCorner(n, n);
  for (Eigen::Index j = 0; j < n; ++j) {
    auto x = X.col(j);
    x.setZero();
    x(j) = 1.0;
    for (Eigen::Index k = j; k < n; ++k) {
      x(k) /= L_(k, k);
      const Eigen::Index len = n - k - 1;
      if (len > 0) x.tail(len) -= x(k) * L_.col(k).segment(k + 1, len);
    }
  }
  J_.topLeftCorner(n, n) = X.transpose();
  X.setZero();
  return true;
}

double QpSolver::bound_of(const Active& a) const {
  const auto i = static_cast<Eigen::Index>(a.index);
  if (i < n_) return a.side > 0 ? (*lb_)(i) : -(*ub_)(i);
  return a.side > 0 ? (*lbA_)(i - n_) : -(*ubA_)(i - n_);
}

double QpSolver::normal_dot(const Active& a, const Eigen::VectorXd& v) const {
  const auto i = static_cast<Eigen::Index>(a.index);
  const double dot = i < n_ ? v(i) : F_->row(i - n_).dot(v.head(n_));
  return a.side * dot;
}

void QpSolver::compute_dvec(const Active& a) {
  const Eigen::Index n = n_;
  const auto i = static_cast<Eigen::Index>(a.index);
  const double side = a.side;
  if (i < n) {
    // J^T e_i is row i of J: O(n) instead of a product.
    for (Eigen::Index k = 0; k < n; ++k) dvec_(k) = side * J_(i, k);
    return;
  }
  // Copy the (strided) row once so the product runs on contiguous memory.
  normal_.head(n) = side * F_->row(i - n).transpose();
  dvec_.head(n).noalias() = J_.topLeftCorner(n, n).transpose() * normal_.head(n);
}

bool QpSolver::dvec_is_dependent() const {
  const Eigen::Index q = static_cast<Eigen::Index>(working_.size());
  if (q == n_) return true;
  const double outside = dvec_.segment(q, n_ - q).norm();
  const double total = dvec_.head(n_).norm();
  return !(outside > settings_.dependence_tolerance * total);
}

void QpSolver::add_to_working(const Active& a, double multiplier) {
  // One Householder reflection P of the trailing part of dvec = J^T n maps it onto its first
  // entry; J2 <- J2 P keeps J^T N = [R; 0]. As a matrix-vector product plus a rank-one update
  // this costs 4 n (n - q) well-vectorised flops, against 6 n (n - q) scalar ones for a chain of
  // Givens rotations.
  const Eigen::Index n = n_;
  const Eigen::Index q = static_cast<Eigen::Index>(working_.size());
  const Eigen::Index k = n - q;
  if (k > 1) {
    auto v = house_.head(k);
    v = dvec_.segment(q, k);
    const double tail_sq = v.tail(k - 1).squaredNorm();
    if (tail_sq > 0.0) {
      const double norm = std::sqrt(v(0) * v(0) + tail_sq);
      const double alpha = v(0) > 0.0 ? -norm : norm;
      v(0) -= alpha;
      const double beta = 1.0 / (norm * std::abs(v(0)));  // 2 / (v^T v)
      auto J2 = J_.block(0, q, n, k);
      tmp_.head(n).noalias() = J2 * v;
      tmp_.head(n) *= beta;
      J2.noalias() -= tmp_.head(n) * v.transpose();
      dvec_(q) = alpha;
      dvec_.segment(q + 1, k - 1).setZero();
    }
  }
  if (dvec_(q) < 0.0) {
    // Keeps diag(R) positive so |R(q,q)| needs no sign bookkeeping.
    dvec_(q) = -dvec_(q);
    J_.col(q).head(n) *= -1.0;
  }
  R_.col(q).head(q + 1) = dvec_.head(q + 1);
  u_(q) = multiplier;
  working_.push_back(a);
  set_activity(
      a, a.equality ? QpActivity::Equality : (a.side > 0 ? QpActivity::Lower : QpActivity::Upper));
}

void QpSolver::drop_from_working(Eigen::Index k) {
  // Removing column k leaves R upper Hessenberg from column k on; row rotations restore the
  // triangle and the same rotations applied to the columns of J keep J^T N = [R; 0].
  const Eigen::Index n = n_;
  const Eigen::Index q = static_cast<Eigen::Index>(working_.size());
  set_activity(working_[static_cast<std::size_t>(k)], QpActivity::Inactive);
  for (Eigen::Index col = k; col + 1 < q; ++col) {
    R_.col(col).head(col + 2) = R_.col(col + 1).head(col + 2);
    u_(col) = u_(col + 1);
  }
  working_.erase(working_.begin() + k);
  for (Eigen::Index j = k; j + 1 < q; ++j) {
    const Givens g = make_givens(R_(j, j), R_(j + 1, j));
    R_(j, j) = g.h;
    R_(j + 1, j) = 0.0;
    for (Eigen::Index col = j + 1; col + 1 < q; ++col) {
      const double x = R_(j, col);
      const double y = R_(j + 1, col);
      R_(j, col) = g.c * x + g.s * y;
      R_(j + 1, col) = g.c * y - g.s * x;
    }
    rotate(J_.col(j).data(), J_.col(j + 1).data(), n, g);
  }
}

void QpSolver::set_activity(const Active& a, QpActivity activity) {
  const auto i = static_cast<std::size_t>(a.index);
  const auto n = static_cast<std::size_t>(n_);
  if (i < n) {
    bound_activity_[i] = activity;
  } else {
    constraint_activity_[i - n] = activity;
  }
}

void QpSolver::solve_upper(Eigen::Index q, Eigen::VectorXd& x) const {
  // x(0:q) <- R^-1 x(0:q), column-oriented so R is read contiguously.
  for (Eigen::Index k = q - 1; k >= 0; --k) {
    x(k) /= R_(k, k);
    if (k > 0) x.head(k) -= x(k) * R_.col(k).head(k);
  }
}

void QpSolver::minimise_on_working_set(const Eigen::Ref<const Eigen::VectorXd>& d) {
  const Eigen::Index n = n_;
  const Eigen::Index q = static_cast<Eigen::Index>(working_.size());
  // r = R^-T b_A by forward substitution (R^T is lower triangular; column k of R is row k of R^T).
  for (Eigen::Index k = 0; k < q; ++k) {
    const double b = bound_of(working_[static_cast<std::size_t>(k)]);
    r_(k) = (b - R_.col(k).head(k).dot(r_.head(k))) / R_(k, k);
  }
  tmp_.head(n).noalias() = J_.topLeftCorner(n, n).transpose() * d;
  z_.head(q) = r_.head(q);
  z_.segment(q, n - q) = -tmp_.segment(q, n - q);
  w_.head(n).noalias() = J_.topLeftCorner(n, n) * z_.head(n);
  u_.head(q) = r_.head(q) + tmp_.head(q);
  solve_upper(q, u_);
}

bool QpSolver::drop_negative_multipliers(const Eigen::Ref<const Eigen::VectorXd>& d) {
  for (;;) {
    Eigen::Index worst = -1;
    double most_negative = 0.0;
    for (std::size_t k = 0; k < working_.size(); ++k) {
      const auto kk = static_cast<Eigen::Index>(k);
      if (!working_[k].equality && u_(kk) < most_negative) {
        most_negative = u_(kk);
        worst = kk;
      }
    }
    if (worst < 0) return true;
    if (iterations_ >= settings_.max_iterations) return false;
    drop_from_working(worst);
    ++iterations_;
    minimise_on_working_set(d);
  }
}

Eigen::Index QpSolver::most_violated(int& side) {
  // Scaled violation (distance to the constraint's hyperplane) picks the next constraint; the
  // threshold is relative to the bound so large-magnitude bounds do not chase rounding.
  const Eigen::Index n = n_;
  const Eigen::Index m = m_;
  const double tol = settings_.primal_tolerance;
  Eigen::Index best = -1;
  double best_score = 0.0;
  const auto consider = [&](Eigen::Index index, int s, double violation, double norm, double b) {
    if (violation > tol * (norm + std::abs(b))) {
      const double score = violation / norm;
      if (score > best_score) {
        best_score = score;
        best = index;
        side = s;
      }
    }
  };
  for (Eigen::Index i = 0; i < n; ++i) {
    if (bound_activity_[static_cast<std::size_t>(i)] != QpActivity::Inactive) continue;
    const double lo = (*lb_)(i);
    const double hi = (*ub_)(i);
    if (lo > -kInf) consider(i, +1, lo - w_(i), 1.0, lo);
    if (hi < kInf) consider(i, -1, w_(i) - hi, 1.0, hi);
  }
  if (m == 0) return best;
  Fw_.head(m).noalias() = *F_ * w_.head(n);
  for (Eigen::Index j = 0; j < m; ++j) {
    if (constraint_activity_[static_cast<std::size_t>(j)] != QpActivity::Inactive) continue;
    const double lo = (*lbA_)(j);
    const double hi = (*ubA_)(j);
    const double norm = row_norm_(j) > 0.0 ? row_norm_(j) : 1.0;
    if (lo > -kInf) consider(n + j, +1, lo - Fw_(j), norm, lo);
    if (hi < kInf) consider(n + j, -1, Fw_(j) - hi, norm, hi);
  }
  return best;
}

QpStatus QpSolver::add_violated(const Active& p) {
  // One Goldfarb-Idnani major iteration: move primal and dual along (z, [-r; 1]) until p is
  // satisfied (full step, p joins) or a working multiplier hits zero (partial step, it leaves).
  const Eigen::Index n = n_;
  double u_plus = 0.0;
  for (;;) {
    const Eigen::Index q = static_cast<Eigen::Index>(working_.size());
    compute_dvec(p);
    const bool dependent = dvec_is_dependent();
    if (!dependent) {
      z_.head(n).noalias() = J_.block(0, q, n, n - q) * dvec_.segment(q, n - q);
    }
    r_.head(q) = dvec_.head(q);
    solve_upper(q, r_);

    double t1 = kInf;
    Eigen::Index leaving = -1;
    for (Eigen::Index k = 0; k < q; ++k) {
      if (working_[static_cast<std::size_t>(k)].equality || !(r_(k) > 0.0)) continue;
      const double t = u_(k) / r_(k);
      if (t < t1) {
        t1 = t;
        leaving = k;
      }
    }

    if (dependent) {
      // n+ lies in the span of the working normals: only the dual can move. With no
      // multiplier to exchange the dual is unbounded, i.e. the primal is infeasible.
      if (leaving < 0) return QpStatus::Infeasible;
      u_.head(q) -= t1 * r_.head(q);
      u_plus += t1;
      drop_from_working(leaving);
      if (++iterations_ >= settings_.max_iterations) return QpStatus::IterationLimit;
      continue;
    }

    const double slack = normal_dot(p, w_) - bound_of(p);
    const double curvature = dvec_.segment(q, n - q).squaredNorm();  // z^T n+
    const double t2 = std::max(0.0, -slack / curvature);
    const double t = std::min(t1, t2);
    w_.head(n) += t * z_.head(n);
    u_.head(q) -= t * r_.head(q);
    u_plus += t;
    if (t2 <= t1) {
      // dvec is still J^T n+ for the current J: the factorisation update can reuse it.
      add_to_working(p, u_plus);
      ++iterations_;
      return QpStatus::Solved;
    }
    drop_from_working(leaving);
    if (++iterations_ >= settings_.max_iterations) return QpStatus::IterationLimit;
  }
}

QpStatus QpSolver::run(const Eigen::Ref<const Eigen::VectorXd>& d,
                       const Eigen::Ref<const Eigen::MatrixXd>& F,
                       const Eigen::Ref<const Eigen::VectorXd>& lb,
                       const Eigen::Ref<const Eigen::VectorXd>& ub,
                       const Eigen::Ref<const Eigen::VectorXd>& lbA,
                       const Eigen::Ref<const Eigen::VectorXd>& ubA) {
  const Eigen::Index n = n_;
  const Eigen::Index m = m_;
  F_ = &F;
  lb_ = &lb;
  ub_ = &ub;
  lbA_ = &lbA;
  ubA_ = &ubA;
  iterations_ = 0;
  warm_start_size_ = 0;
  result_n_ = n;
  result_m_ = m;
  working_.clear();
  std::fill_n(bound_activity_.begin(), n, QpActivity::Inactive);
  std::fill_n(constraint_activity_.begin(), m, QpActivity::Inactive);
  const bool use_guess = settings_.warm_start && have_guess_ && guess_n_ == n && guess_m_ == m;

  const QpStatus status = iterate(d, use_guess);

  y_.head(n).setZero();
  yA_.head(m).setZero();
  for (std::size_t k = 0; k < working_.size(); ++k) {
    const Active& a = working_[k];
    const double value = a.side * u_(static_cast<Eigen::Index>(k));
    if (a.index < n) {
      y_(a.index) = value;
    } else {
      yA_(a.index - n) = value;
    }
  }
  // Objective through the factor (1/2 |L^T w|^2 + d^T w): H itself is not kept.
  for (Eigen::Index i = 0; i < n; ++i) {
    tmp_(i) = L_.col(i).segment(i, n - i).dot(w_.segment(i, n - i));
  }
  objective_ = 0.5 * tmp_.head(n).squaredNorm() + d.dot(w_.head(n));

  if (status != QpStatus::Infeasible) {
    std::copy_n(bound_activity_.begin(), n, guess_bounds_.begin());
    std::copy_n(constraint_activity_.begin(), m, guess_constraints_.begin());
    guess_n_ = n;
    guess_m_ = m;
    have_guess_ = true;
  }
  F_ = nullptr;
  lb_ = ub_ = lbA_ = ubA_ = nullptr;
  return status;
}

QpStatus QpSolver::iterate(const Eigen::Ref<const Eigen::VectorXd>& d, bool use_guess) {
  const Eigen::Index n = n_;
  const Eigen::Index m = m_;
  const Eigen::Ref<const Eigen::VectorXd>& lb = *lb_;
  const Eigen::Ref<const Eigen::VectorXd>& ub = *ub_;
  const Eigen::Ref<const Eigen::VectorXd>& lbA = *lbA_;
  const Eigen::Ref<const Eigen::VectorXd>& ubA = *ubA_;

  for (Eigen::Index i = 0; i < n; ++i) {
    if (lb(i) > ub(i) || lb(i) == kInf || ub(i) == -kInf) {
      w_.head(n).setZero();
      return QpStatus::Infeasible;
    }
  }
  for (Eigen::Index j = 0; j < m; ++j) {
    if (lbA(j) > ubA(j) || lbA(j) == kInf || ubA(j) == -kInf) {
      w_.head(n).setZero();
      return QpStatus::Infeasible;
    }
  }
  if (m > 0) row_norm_.head(m) = F_->rowwise().norm();

  // Initial working set: equalities first (never dropped), then the warm-start guess. Only the
  // factorisation is updated here; the minimiser over the set is computed once afterwards.
  // An equality dependent on earlier ones stays out of the set and is checked for consistency.
  int redundant_equalities = 0;
  const auto try_add = [&](Active a) {
    compute_dvec(a);
    if (dvec_is_dependent()) return false;
    add_to_working(a, 0.0);
    return true;
  };
  for (Eigen::Index i = 0; i < n; ++i) {
    if (lb(i) == ub(i) && !try_add({static_cast<int>(i), +1, true})) {
      bound_activity_[static_cast<std::size_t>(i)] = QpActivity::Equality;
      ++redundant_equalities;
    }
  }
  for (Eigen::Index j = 0; j < m; ++j) {
    if (lbA(j) == ubA(j) && !try_add({static_cast<int>(n + j), +1, true})) {
      constraint_activity_[static_cast<std::size_t>(j)] = QpActivity::Equality;
      ++redundant_equalities;
    }
  }
  if (use_guess) {
    for (Eigen::Index i = 0; i < n; ++i) {
      const QpActivity g = guess_bounds_[static_cast<std::size_t>(i)];
      if (lb(i) == ub(i) || (g != QpActivity::Lower && g != QpActivity::Upper)) continue;
      const bool lower = g == QpActivity::Lower;
      if ((lower ? lb(i) : ub(i)) == (lower ? -kInf : kInf)) continue;
      if (try_add({static_cast<int>(i), lower ? +1 : -1, false})) ++warm_start_size_;
    }
    for (Eigen::Index j = 0; j < m; ++j) {
      const QpActivity g = guess_constraints_[static_cast<std::size_t>(j)];
      if (lbA(j) == ubA(j) || (g != QpActivity::Lower && g != QpActivity::Upper)) continue;
      const bool lower = g == QpActivity::Lower;
      if ((lower ? lbA(j) : ubA(j)) == (lower ? -kInf : kInf)) continue;
      if (try_add({static_cast<int>(n + j), lower ? +1 : -1, false})) ++warm_start_size_;
    }
  }
  minimise_on_working_set(d);

  if (redundant_equalities > 0) {
    const double tol = settings_.primal_tolerance;
    for (Eigen::Index i = 0; i < n; ++i) {
      if (lb(i) == ub(i) && bound_activity_[static_cast<std::size_t>(i)] == QpActivity::Equality) {
        // Only the redundant ones are still marked without being in the working set; checking
        // the others too is harmless because they hold to rounding.
        if (std::abs(w_(i) - lb(i)) > 1e3 * tol * (1.0 + std::abs(lb(i)))) {
          return QpStatus::Infeasible;
        }
      }
    }
    for (Eigen::Index j = 0; j < m; ++j) {
      if (lbA(j) == ubA(j)) {
        const double residual = F_->row(j).dot(w_.head(n)) - lbA(j);
        if (std::abs(residual) > 1e3 * tol * (row_norm_(j) + std::abs(lbA(j)))) {
          return QpStatus::Infeasible;
        }
      }
    }
  }

  if (!drop_negative_multipliers(d)) return QpStatus::IterationLimit;

  // The incremental updates of w and u drift by rounding over many iterations; once no
  // constraint is violated the iterate is recomputed from the final working set, and the loop
  // continues should that expose a violation.
  bool refined = true;
  for (;;) {
    int side = 0;
    const Eigen::Index p = most_violated(side);
    if (p < 0) {
      if (refined) return QpStatus::Solved;
      minimise_on_working_set(d);
      if (!drop_negative_multipliers(d)) return QpStatus::IterationLimit;
      refined = true;
      continue;
    }
    if (iterations_ >= settings_.max_iterations) return QpStatus::IterationLimit;
    refined = false;
    const QpStatus step = add_violated({static_cast<int>(p), side, false});
    if (step != QpStatus::Solved) return step;
  }
}

}  // namespace armop::control
