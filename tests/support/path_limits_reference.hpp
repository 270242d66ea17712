#pragma once
// Test-only: the admissible path accelerations of a time parameterisation at one point, written
// independently of the planner: with qd = q' sdot and qdd = q' u + q'' x (x = sdot^2), velocity,
// acceleration and (if a model is given) the eq. 12 current, the latter through the model's
// inverse dynamics (linear in u: two evaluations give its coefficients).
#include <algorithm>
#include <cmath>
#include <utility>

#include "armop/model/dynamics.hpp"

namespace armop::test {

struct AdmissibleU {
  double lo = -1e300;
  double hi = 1e300;
  [[nodiscard]] bool empty() const { return !(lo <= hi); }
};

inline AdmissibleU admissible_u(const Vec2& qd_max, const Vec2& qdd_max, const RobotParams* model,
                                double headroom, const Vec2& q, const Vec2& dq, const Vec2& ddq,
                                double x) {
  AdmissibleU b;
  const auto clip = [&](double a, double r, double bound) {  // |a u + r| <= bound
    if (std::abs(a) < 1e-12) {
      if (std::abs(r) > bound) b.lo = 1e300, b.hi = -1e300;
      return;
    }
    double lo = (-bound - r) / a, hi = (bound - r) / a;
    if (a < 0.0) std::swap(lo, hi);
    b.lo = std::max(b.lo, lo);
    b.hi = std::min(b.hi, hi);
  };
  const Vec2 qd = dq * std::sqrt(x);
  for (int j = 0; j < 2; ++j) {
    if (std::abs(qd(j)) > qd_max(j) * (1.0 + 1e-9)) b.lo = 1e300, b.hi = -1e300;
    clip(dq(j), ddq(j) * x, qdd_max(j));
  }
  if (model != nullptr) {
    const Vec2 u0 = inverse_dynamics(*model, q, qd, ddq * x);
    const Vec2 u1 = inverse_dynamics(*model, q, qd, ddq * x + dq);
    for (int j = 0; j < 2; ++j) clip(u1(j) - u0(j), u0(j), headroom * model->u_max(j));
  }
  return b;
}

}  // namespace armop::test
