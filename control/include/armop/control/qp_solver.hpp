#pragma once

// Dense strictly convex QP solver for the condensed MPC problem (paper Section 4.2, eqs. 29-30):
//
//     min_w  1/2 w^T H w + w^T d
//     s.t.   lb  <= w   <= ub       (n simple bounds)
//            lbA <= F w <= ubA      (m general constraints)
//
// H is n x n symmetric positive definite, F is m x n. An entry of lb/lbA equal to -infinity or of
// ub/ubA equal to +infinity means "no bound"; lb_i == ub_i (lbA_j == ubA_j) is an equality.
// The QP is dimensionless to the solver: w, d, the bounds and the multipliers carry the units the
// caller gives them (for the MPC, w is the stacked input increments Delta z of eq. 28).
//
// Method: Goldfarb-Idnani dual active set (Goldfarb & Idnani 1983). Every iterate is the exact
// minimiser over its working set with non-negative multipliers, so the solver only ever adds
// violated constraints (or drops one whose multiplier would turn negative). The factorisations
// (J = L^-T Q, R) are updated when the working set changes (a Householder reflection to add a
// constraint, Givens rotations to remove one), never recomputed; H is factorised
// once per solve. Between solves the final working set is kept and the next solve starts from it
// (warm start), which is what makes consecutive MPC QPs cheap.
//
// Allocation: only the constructor allocates (and may throw). solve(), solve_factored(),
// set_working_set(), reset_warm_start() and all accessors touch preallocated memory only.
// Inputs: pass column-major contiguous storage (Eigen::MatrixXd / VectorXd or blocks of them);
// any other expression makes Eigen::Ref build a temporary copy, which allocates.
// Not thread-safe: one solver per control loop.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "armop/control/qp_status.hpp"

namespace armop::control {

// Which side of a bound or general constraint is in the working set.
enum class QpActivity : std::int8_t {
  Inactive,
  Lower,     // w_i = lb_i (or F_j w = lbA_j); multiplier >= 0
  Upper,     // w_i = ub_i (or F_j w = ubA_j); multiplier <= 0
  Equality,  // lb == ub; multiplier of either sign
};

struct QpSettings {
  // Upper bound on working-set changes (additions plus removals) per solve.
  int max_iterations = 1000;
  // A constraint counts as violated when (b - n^T w) / |n| > primal_tolerance * (1 + |b| / |n|),
  // with n the constraint row and b its bound: scaled, relative to the bound's magnitude.
  double primal_tolerance = 1e-10;
  // A constraint is linearly dependent on the working set when the part of J^T n outside the
  // working set is below this fraction of |J^T n| (the H^-1 norm of n, as J J^T = H^-1).
  double dependence_tolerance = 1e-10;
  // H is rejected when max |H_ij - H_ji| > symmetry_tolerance * max |H_ij|.
  double symmetry_tolerance = 1e-9;
  // Start each solve from the previous solve's final working set (or from set_working_set()).
  bool warm_start = true;
};

class QpSolver {
 public:
  // Allocates every workspace for problems up to max_variables (n) and max_constraints (m).
  // Throws Error{InvalidRequest} for max_variables < 1, max_constraints < 0 or invalid settings.
  QpSolver(Eigen::Index max_variables, Eigen::Index max_constraints, QpSettings settings = {});

  // Solves the QP. n = H.rows() <= max_variables, m = F.rows() <= max_constraints; F may be
  // 0 x anything when m = 0. Sizes: H n x n, d n, F m x n, lb/ub n, lbA/ubA m.
  // H is factorised (O(n^3/3)); only its lower triangle enters the factorisation. No allocation.
  [[nodiscard]] QpStatus solve(const Eigen::Ref<const Eigen::MatrixXd>& H,
                               const Eigen::Ref<const Eigen::VectorXd>& d,
                               const Eigen::Ref<const Eigen::MatrixXd>& F,
                               const Eigen::Ref<const Eigen::VectorXd>& lb,
                               const Eigen::Ref<const Eigen::VectorXd>& ub,
                               const Eigen::Ref<const Eigen::VectorXd>& lbA,
                               const Eigen::Ref<const Eigen::VectorXd>& ubA);

  // As solve(), with the caller's Cholesky factor L (n x n, lower triangular, H = L L^T; the
  // strict upper triangle is ignored) instead of H: saves the factorisation when the caller
  // reuses H between steps or builds L directly. No allocation.
  [[nodiscard]] QpStatus solve_factored(const Eigen::Ref<const Eigen::MatrixXd>& L,
                                        const Eigen::Ref<const Eigen::VectorXd>& d,
                                        const Eigen::Ref<const Eigen::MatrixXd>& F,
                                        const Eigen::Ref<const Eigen::VectorXd>& lb,
                                        const Eigen::Ref<const Eigen::VectorXd>& ub,
                                        const Eigen::Ref<const Eigen::VectorXd>& lbA,
                                        const Eigen::Ref<const Eigen::VectorXd>& ubA);

  // Replaces the warm-start guess for the next solve (e.g. the previous MPC working set shifted
  // by one stage). Sizes n and m of the next problem; entries that do not fit the next problem
  // (an infinite bound, a dependent row) are skipped there. Returns false (and changes nothing)
  // on sizes above capacity. No allocation.
  bool set_working_set(std::span<const QpActivity> bounds, std::span<const QpActivity> constraints);
  // The next solve starts cold (from the unconstrained minimiser and the equalities only).
  void reset_warm_start() noexcept;

  // Results of the last solve call; empty after a rejected call.
  // Primal solution w (dim n).
  [[nodiscard]] Eigen::VectorBlock<const Eigen::VectorXd> solution() const;
  // Multipliers y (dim n) and yA (dim m) with H w + d = y + F^T yA: positive on an active lower
  // side, negative on an active upper side, zero when inactive.
  [[nodiscard]] Eigen::VectorBlock<const Eigen::VectorXd> bound_multipliers() const;
  [[nodiscard]] Eigen::VectorBlock<const Eigen::VectorXd> constraint_multipliers() const;
  // Final working set: dim n for the bounds, dim m for the general constraints.
  [[nodiscard]] std::span<const QpActivity> bound_activity() const;
  [[nodiscard]] std::span<const QpActivity> constraint_activity() const;
  // 1/2 w^T H w + w^T d at solution().
  [[nodiscard]] double objective() const noexcept { return objective_; }
  // Working-set changes made by the iteration (not counting the warm-start assembly).
  [[nodiscard]] int iterations() const noexcept { return iterations_; }
  // Constraints taken over from the warm-start guess into the initial working set.
  [[nodiscard]] int warm_start_size() const noexcept { return warm_start_size_; }

  [[nodiscard]] Eigen::Index max_variables() const noexcept { return max_n_; }
  [[nodiscard]] Eigen::Index max_constraints() const noexcept { return max_m_; }
  [[nodiscard]] const QpSettings& settings() const noexcept { return settings_; }

 private:
  // A constraint in Goldfarb-Idnani form n^T w >= b: index < n is a bound, otherwise the general
  // row index - n; side +1 is the lower side, -1 the upper side (n and b negated).
  struct Active {
    int index;
    int side;
    bool equality;
  };

  QpStatus check_inputs(const Eigen::Ref<const Eigen::MatrixXd>& M, bool is_factor,
                        const Eigen::Ref<const Eigen::VectorXd>& d,
                        const Eigen::Ref<const Eigen::MatrixXd>& F,
                        const Eigen::Ref<const Eigen::VectorXd>& lb,
                        const Eigen::Ref<const Eigen::VectorXd>& ub,
                        const Eigen::Ref<const Eigen::VectorXd>& lbA,
                        const Eigen::Ref<const Eigen::VectorXd>& ubA);
  bool factorize_hessian(const Eigen::Ref<const Eigen::MatrixXd>& H);
  bool invert_factor();
  QpStatus run(const Eigen::Ref<const Eigen::VectorXd>& d,
               const Eigen::Ref<const Eigen::MatrixXd>& F,
               const Eigen::Ref<const Eigen::VectorXd>& lb,
               const Eigen::Ref<const Eigen::VectorXd>& ub,
               const Eigen::Ref<const Eigen::VectorXd>& lbA,
               const Eigen::Ref<const Eigen::VectorXd>& ubA);
  QpStatus iterate(const Eigen::Ref<const Eigen::VectorXd>& d, bool use_guess);
  QpStatus add_violated(const Active& p);
  Eigen::Index most_violated(int& side);
  bool drop_negative_multipliers(const Eigen::Ref<const Eigen::VectorXd>& d);
  void minimise_on_working_set(const Eigen::Ref<const Eigen::VectorXd>& d);
  void solve_upper(Eigen::Index q, Eigen::VectorXd& x) const;
  void add_to_working(const Active& a, double multiplier);
  void drop_from_working(Eigen::Index k);
  void set_activity(const Active& a, QpActivity activity);
  void compute_dvec(const Active& a);
  [[nodiscard]] bool dvec_is_dependent() const;
  [[nodiscard]] double bound_of(const Active& a) const;
  [[nodiscard]] double normal_dot(const Active& a, const Eigen::VectorXd& v) const;
  void reject() noexcept;

  Eigen::Index max_n_;
  Eigen::Index max_m_;
  QpSettings settings_;

  // Problem being solved (valid during a call only).
  const Eigen::Ref<const Eigen::MatrixXd>* F_ = nullptr;
  const Eigen::Ref<const Eigen::VectorXd>* lb_ = nullptr;
  const Eigen::Ref<const Eigen::VectorXd>* ub_ = nullptr;
  const Eigen::Ref<const Eigen::VectorXd>* lbA_ = nullptr;
  const Eigen::Ref<const Eigen::VectorXd>* ubA_ = nullptr;
  Eigen::Index n_ = 0;
  Eigen::Index m_ = 0;

  // Factorisations: L L^T = H, J = L^-T Q (n x n), R (q x q upper triangular) with
  // J^T N = [R; 0] for the working-set normals N.
  Eigen::MatrixXd L_;
  Eigen::MatrixXd J_;
  Eigen::MatrixXd R_;
  std::vector<Active> working_;  // capacity max_n_; size q
  Eigen::VectorXd u_;            // working-set multipliers (dim q), >= 0 for inequalities

  Eigen::VectorXd w_;
  Eigen::VectorXd y_;
  Eigen::VectorXd yA_;
  Eigen::VectorXd Fw_;        // F w (dim m)
  Eigen::VectorXd row_norm_;  // |F_j| (dim m)
  Eigen::VectorXd normal_;    // scratch: a constraint row (dim n)
  Eigen::VectorXd dvec_;      // scratch: J^T n (dim n)
  Eigen::VectorXd z_;         // primal step direction (dim n)
  Eigen::VectorXd r_;         // dual step direction (dim n)
  Eigen::VectorXd tmp_;       // scratch (dim n)
  Eigen::VectorXd house_;     // Householder vector of the last addition (dim n)
  std::vector<QpActivity> bound_activity_;
  std::vector<QpActivity> constraint_activity_;
  std::vector<QpActivity> guess_bounds_;
  std::vector<QpActivity> guess_constraints_;
  Eigen::Index guess_n_ = 0;
  Eigen::Index guess_m_ = 0;
  bool have_guess_ = false;

  Eigen::Index result_n_ = 0;
  Eigen::Index result_m_ = 0;
  double objective_ = 0.0;
  int iterations_ = 0;
  int warm_start_size_ = 0;
};

}  // namespace armop::control
