// TOPP-RA without an LP: at a fixed x the admissible path accelerations are one interval, so the
// controllable set's upper end is found by a search over x alone (see the header).
#include "armop/planner/path_parameterization.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"

namespace armop::planner {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The admissible u at one grid point and one x, and which constraints bound it.
struct UInterval {
  double lo = -kInf;
  double hi = kInf;
  ActiveLimit lo_by = ActiveLimit::kNone;
  ActiveLimit hi_by = ActiveLimit::kNone;
  [[nodiscard]] bool empty() const { return !(lo <= hi); }
};

ActiveLimit acceleration_of(int j) {
  return j == 0 ? ActiveLimit::kAcceleration1 : ActiveLimit::kAcceleration2;
}
ActiveLimit current_of(int j) { return j == 0 ? ActiveLimit::kCurrent1 : ActiveLimit::kCurrent2; }
ActiveLimit velocity_of(int j) {
  return j == 0 ? ActiveLimit::kVelocity1 : ActiveLimit::kVelocity2;
}

// One grid point's constraints, precomputed: every constraint is lo <= a u + r(x) <= hi with
// r(x) = b x + c (+ friction(x) for the current). Four constraints: acceleration and current of
// each joint.
class GridPoint {
 public:
  GridPoint(const JointPathSamples& path, std::size_t i, const PathLimits& limits,
            double velocity_scale, double acceleration_scale)
      : dq_(path.dq[i]), model_(limits.model) {
    x_cap_ = kInf;
    for (int j = 0; j < 2; ++j) {
      const double v = std::abs(dq_(j));
      const double cap = velocity_scale * limits.qd_max(j) / v;
      if (v > 0.0 && cap * cap < x_cap_) {
        x_cap_ = cap * cap;
        cap_by_ = velocity_of(j);
      }
      a_[j] = dq_(j);
      b_[j] = path.ddq[i](j);
      c_[j] = 0.0;
      bound_[j] = acceleration_scale * limits.qdd_max(j);
    }
    if (model_ != nullptr) {
      const Vec2 d = model_->gear_ratio.cwiseProduct(model_->motor_constant);
      const Mat2 m = mass_matrix(*model_, path.q[i]);
      const Vec2 a = m * dq_;
      const Vec2 b = m * path.ddq[i] + coriolis(*model_, path.q[i], dq_);
      const Vec2 c = -gravity_torque(*model_, path.q[i]);
      for (int j = 0; j < 2; ++j) {
        a_[2 + j] = a(j) / d(j);
        b_[2 + j] = b(j) / d(j);
        c_[2 + j] = c(j) / d(j);
        // Not scaled: gravity does not shrink with the motion, so a tighter current bound could
        // forbid standing still; the acceleration scale already lowers the dynamic part.
        bound_[2 + j] = limits.current_headroom * model_->u_max(j);
        d_[j] = d(j);
      }
    }
  }

  [[nodiscard]] double x_cap() const { return x_cap_; }
  [[nodiscard]] ActiveLimit cap_by() const { return cap_by_; }

  [[nodiscard]] UInterval admissible(double x) const {
    UInterval out;
    const int n = model_ != nullptr ? 4 : 2;
    Vec2 friction = Vec2::Zero();
    if (model_ != nullptr) friction = friction_torque(*model_, dq_ * std::sqrt(x));
    for (int k = 0; k < n; ++k) {
      double r = b_[k] * x + c_[k];
      if (k >= 2) r += friction(k - 2) / d_[k - 2];
      const ActiveLimit by = k < 2 ? acceleration_of(k) : current_of(k - 2);
      const double lo = -bound_[k] - r, hi = bound_[k] - r;  // bounds on a u
      if (std::abs(a_[k]) <= 1e-12) {
        // The path does not move this joint here: the constraint is on x alone.
        if (!(lo <= 0.0 && 0.0 <= hi)) {
          out.lo = kInf;
          out.hi = -kInf;
          out.lo_by = out.hi_by = by;
          return out;
        }
        continue;
      }
      double u_lo = lo / a_[k], u_hi = hi / a_[k];
      if (a_[k] < 0.0) std::swap(u_lo, u_hi);
      if (u_lo > out.lo) out.lo = u_lo, out.lo_by = by;
      if (u_hi < out.hi) out.hi = u_hi, out.hi_by = by;
    }
    return out;
  }

 private:
  Vec2 dq_;
  const RobotParams* model_;
  double x_cap_ = kInf;
  ActiveLimit cap_by_ = ActiveLimit::kNone;
  std::array<double, 4> a_{}, b_{}, c_{}, bound_{};
  std::array<double, 2> d_{1.0, 1.0};
};

void validate(const JointPathSamples& path, const PathLimits& limits) {
  const std::size_t n = path.s.size();
  if (n < 2 || path.q.size() != n || path.dq.size() != n || path.ddq.size() != n) {
    std::ostringstream msg;
    msg << "time_optimal_profile: expected >= 2 grid points with q, dq, ddq for each, got s "
        << n << ", q " << path.q.size() << ", dq " << path.dq.size() << ", ddq "
        << path.ddq.size();
    throw Error(ErrorKind::InvalidRequest, "path", msg.str());
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(path.s[i]) || (i > 0 && !(path.s[i] > path.s[i - 1])) ||
        !path.q[i].allFinite() || !path.dq[i].allFinite() || !path.ddq[i].allFinite()) {
      throw Error(ErrorKind::InvalidRequest, "path",
                  "time_optimal_profile: grid point " + std::to_string(i) +
                      " is not finite or the grid is not strictly increasing");
    }
  }
  const auto ok = [](const Vec2& v) { return v.allFinite() && (v.array() > 0.0).all(); };
  if (!ok(limits.qd_max) || !ok(limits.qdd_max)) {
    throw Error(ErrorKind::InvalidRequest, "limits",
                "time_optimal_profile: qd_max and qdd_max must be finite and > 0");
  }
  if (limits.model != nullptr &&
      (!(limits.current_headroom > 0.0) || limits.current_headroom > 1.0)) {
    throw Error(ErrorKind::InvalidRequest, "current_headroom",
                "time_optimal_profile: current_headroom must be in (0, 1], got " +
                    std::to_string(limits.current_headroom));
  }
}

// Reaching s_N at rest is possible from x at grid point i when some admissible u brings x_i+1
// within [0, next_hi].
bool controllable(const GridPoint& gp, double x, double ds, double next_hi) {
  const UInterval u = gp.admissible(x);
  if (u.empty()) return false;
  return x + 2.0 * ds * u.lo <= next_hi * (1.0 + 1e-12) + 1e-300 && x + 2.0 * ds * u.hi >= 0.0;
}

}  // namespace

const char* to_string(ActiveLimit limit) {
  switch (limit) {
    case ActiveLimit::kVelocity1: return "qd1";
    case ActiveLimit::kVelocity2: return "qd2";
    case ActiveLimit::kAcceleration1: return "qdd1";
    case ActiveLimit::kAcceleration2: return "qdd2";
    case ActiveLimit::kCurrent1: return "u1";
    case ActiveLimit::kCurrent2: return "u2";
    case ActiveLimit::kNone: break;
  }
  return "none";
}

std::string describe(ActiveLimit limit) {
  switch (limit) {
    case ActiveLimit::kVelocity1: return "joint 1 velocity";
    case ActiveLimit::kVelocity2: return "joint 2 velocity";
    case ActiveLimit::kAcceleration1: return "joint 1 acceleration";
    case ActiveLimit::kAcceleration2: return "joint 2 acceleration";
    case ActiveLimit::kCurrent1: return "joint 1 current";
    case ActiveLimit::kCurrent2: return "joint 2 current";
    case ActiveLimit::kNone: break;
  }
  return "none";
}

JointPathSamples joint_path_from_points(std::vector<double> s, std::vector<Vec2> q) {
  const std::size_t n = s.size();
  if (n < 3 || q.size() != n) {
    throw Error(ErrorKind::InvalidRequest, "points",
                "joint_path_from_points: expected >= 3 points with one s each, got " +
                    std::to_string(q.size()) + " points and " + std::to_string(n) + " s");
  }
  JointPathSamples out;
  out.dq.resize(n);
  out.ddq.resize(n);
  // Derivatives of the parabola through three neighbouring points, evaluated at the middle one
  // (interior) or at the end (first and last point).
  const auto parabola = [&](std::size_t m, double at, Vec2& d1, Vec2& d2) {
    const double h0 = s[m] - s[m - 1], h1 = s[m + 1] - s[m];
    if (!(h0 > 0.0) || !(h1 > 0.0)) {
      throw Error(ErrorKind::InvalidRequest, "s",
                  "joint_path_from_points: s must be strictly increasing");
    }
    const Vec2 f0 = (q[m] - q[m - 1]) / h0, f1 = (q[m + 1] - q[m]) / h1;
    d2 = 2.0 * (f1 - f0) / (h0 + h1);
    // Slope at s_m of the parabola, then moved to `at` along the constant second derivative.
    const Vec2 slope_m = (h1 * f0 + h0 * f1) / (h0 + h1);
    d1 = slope_m + d2 * (at - s[m]);
  };
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t m = std::clamp<std::size_t>(i, 1, n - 2);
    parabola(m, s[i], out.dq[i], out.ddq[i]);
  }
  out.s = std::move(s);
  out.q = std::move(q);
  return out;
}

TimeOptimalProfile time_optimal_profile(const JointPathSamples& path, const PathLimits& limits,
                                        const LimitScales* scales) {
  validate(path, limits);
  const std::size_t n = path.s.size();
  const auto scale_of = [&](const std::vector<double>* v, std::size_t i) {
    if (v == nullptr || v->empty()) return 1.0;
    if (v->size() != n) {
      throw Error(ErrorKind::InvalidRequest, "limit_scales",
                  "time_optimal_profile: expected one limit scale per grid point (" +
                      std::to_string(n) + "), got " + std::to_string(v->size()));
    }
    const double f = (*v)[i];
    if (!(f > 0.0) || f > 1.0) {
      throw Error(ErrorKind::InvalidRequest, "limit_scales",
                  "time_optimal_profile: limit scales must be in (0, 1], got " + std::to_string(f));
    }
    return f;
  };
  std::vector<GridPoint> points;
  points.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    points.emplace_back(path, i, limits,
                        scale_of(scales != nullptr ? &scales->velocity : nullptr, i),
                        scale_of(scales != nullptr ? &scales->acceleration : nullptr, i));
  }

  // Backward pass: hi[i] is the largest x from which rest at the end stays reachable; by[i] the
  // limit that decides it (the cap's velocity limit, or the constraint that bounds deceleration).
  std::vector<double> hi(n, 0.0);
  std::vector<ActiveLimit> by(n, ActiveLimit::kNone);
  std::vector<bool> rest(n, false);
  for (std::size_t i : path.rest) {
    if (i >= n)
      throw Error(ErrorKind::InvalidRequest, "rest",
                  "time_optimal_profile: rest index out of range");
    rest[i] = true;
  }
  for (std::size_t i = n; i-- > 0;) {
    const GridPoint& gp = points[i];
    const double cap = i + 1 == n || rest[i] ? 0.0 : gp.x_cap();
    const UInterval at_rest = gp.admissible(0.0);
    // Where the path rests (its ends, its sharp corners) the arm must hold still: u = 0 at x = 0.
    const bool must_hold = i == 0 || i + 1 == n || rest[i];
    if (at_rest.empty() || (must_hold && !(at_rest.lo <= 0.0 && 0.0 <= at_rest.hi))) {
      char buf[240];
      std::snprintf(buf, sizeof buf,
                    "the arm cannot even hold still at path point %zu of %zu within the current "
                    "headroom (%s); lower the payload or raise planning.current_headroom",
                    i, n, describe(at_rest.lo_by).c_str());
      throw Error(ErrorKind::Infeasible, "trajectory", buf);
    }
    if (i + 1 == n) continue;
    const double ds = path.s[i + 1] - path.s[i];
    double x;
    if (std::isfinite(cap) && controllable(gp, cap, ds, hi[i + 1])) {
      x = cap;
      by[i] = gp.cap_by();
    } else {
      // Bisection between a controllable x (0: rest is admissible and u = 0 keeps it) and one
      // that is not. An infinite cap (the path does not move here) starts from a finite bracket.
      double good = 0.0, bad = std::isfinite(cap) ? cap : 1.0;
      while (!std::isfinite(cap) && controllable(gp, bad, ds, hi[i + 1])) {
        good = bad;
        bad *= 4.0;
        if (bad > 1e30) break;
      }
      for (int it = 0; it < 60 && bad - good > 1e-9 * bad; ++it) {
        const double mid = 0.5 * (good + bad);
        (controllable(gp, mid, ds, hi[i + 1]) ? good : bad) = mid;
      }
      x = good;
      const UInterval u = gp.admissible(x);
      by[i] = u.lo_by;
    }
    hi[i] = x;
  }

  // Forward pass: the largest admissible u that keeps x_i+1 controllable.
  TimeOptimalProfile out;
  out.sd2.assign(n, 0.0);
  out.sdd.assign(n - 1, 0.0);
  out.t.assign(n, 0.0);
  out.active.assign(n - 1, ActiveLimit::kNone);
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const double ds = path.s[i + 1] - path.s[i];
    const double x = out.sd2[i];
    const UInterval adm = points[i].admissible(x);
    const double to_hi = (hi[i + 1] - x) / (2.0 * ds);
    double u;
    ActiveLimit active;
    if (adm.hi <= to_hi) {
      u = adm.hi;
      active = adm.hi_by;
    } else {
      u = to_hi;
      // Following the controllable set's edge: the next point's velocity cap, or braking.
      active = by[i + 1] == points[i + 1].cap_by() && hi[i + 1] == points[i + 1].x_cap()
                   ? by[i + 1]
                   : (adm.lo_by != ActiveLimit::kNone ? adm.lo_by : by[i + 1]);
    }
    if (!adm.empty()) u = std::max(u, adm.lo);
    const double next = std::clamp(x + 2.0 * ds * u, 0.0, hi[i + 1]);
    out.sd2[i + 1] = next;
    out.sdd[i] = (next - x) / (2.0 * ds);
    out.active[i] = active;
    const double v = std::sqrt(x) + std::sqrt(next);
    if (!(v > 0.0)) {
      // Rest at two neighbouring grid points: no admissible motion leaves the first one.
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "the path cannot be followed from grid point %zu of %zu within the limits (%s)",
                    i, n, describe(adm.hi_by).c_str());
      throw Error(ErrorKind::Infeasible, "trajectory", buf);
    }
    out.t[i + 1] = out.t[i] + 2.0 * ds / v;
  }
  return out;
}

std::vector<double> active_shares(const TimeOptimalProfile& profile) {
  std::vector<double> share(7, 0.0);
  const double total = profile.duration();
  if (!(total > 0.0)) return share;
  for (std::size_t i = 0; i < profile.active.size(); ++i) {
    share[static_cast<std::size_t>(profile.active[i])] +=
        (profile.t[i + 1] - profile.t[i]) / total;
  }
  return share;
}

}  // namespace armop::planner
