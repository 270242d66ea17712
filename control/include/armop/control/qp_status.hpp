#pragma once
// The QP solver's answer to a call, apart from the solver itself, so that a controller's step
// (ControlTick), the run log and the store carry it typed.
#include <cstdint>
#include <string_view>

namespace armop::control {

// What a solve call produced. The first three are outcomes of a well-posed problem; the rest mean
// the call itself was rejected (nothing was solved, the accessors are empty, the warm-start
// working set is kept). Use is_error() to tell the two groups apart.
enum class QpStatus : std::uint8_t {
  Solved,                      // KKT conditions hold to the settings' tolerances
  Infeasible,                  // no w satisfies the constraints (includes lb > ub, lbA > ubA)
  IterationLimit,              // max_iterations reached; w is the last iterate (not yet feasible)
  InvalidDimensions,           // sizes do not match each other or exceed the setup capacity
  NonFiniteInput,              // NaN anywhere, or infinity in H, d, F (or a supplied factor)
  HessianNotSymmetric,         // |H - H^T| above symmetry_tolerance * max|H|
  HessianNotPositiveDefinite,  // Cholesky failed (or a supplied factor has a diagonal <= 0)
};

// True when the call was rejected (bad input), false for a problem outcome.
[[nodiscard]] constexpr bool is_error(QpStatus status) noexcept {
  return status != QpStatus::Solved && status != QpStatus::Infeasible &&
         status != QpStatus::IterationLimit;
}

[[nodiscard]] std::string_view to_string(QpStatus status) noexcept;

/// The status as the run log, the MCAP log and the API name it: "solved", "infeasible",
/// "iteration_limit" (outcomes), "invalid_dimensions", "non_finite_input",
/// "hessian_not_symmetric", "hessian_not_positive_definite" (the call was rejected).
[[nodiscard]] std::string_view outcome_name(QpStatus status) noexcept;

}  // namespace armop::control
