// Step 2 of the spline: the minimum-time segment durations (paper eq. 13 and its refinement).
//
// Every spline through fixed waypoints is homogeneous in time: multiplying all durations by s
// gives q(t / s), so velocities scale with 1/s and accelerations with 1/s^2. With the utilisation
//   u = max over joints and time of max(|qd_i| / qd_max_i, sqrt(|qdd_i| / qdd_max_i))
// (degree -1 in the durations), the fastest feasible version of any duration *shape* T is T * u(T),
// exactly. The optimisation therefore only has to choose the shape:
//   1. Seed (eq. 13): a per-joint time T_k,i for each segment, T_k = max_i T_k,i.
//   2. Scale to the limits: T *= u(T); feasible, with some piece exactly at a limit.
//   3. Iterative local scaling: each segment k is rescaled by its own utilisation u_k (the max over
//      its pieces), T_k *= u_k, which shortens the segments that do not touch a limit, then step 2
//      restores feasibility. Velocities at knots couple all segments, but the coupling decays by
//      2 - sqrt(3) per knot, so in practice this fixed-point iteration settles (within
//      options.max_iterations) on durations where every segment is limit-active. Each iteration
//      is one O(L) tridiagonal solve; the best feasible iterate is kept.
//   4. Polish (paths up to options.polish_max_segments segments): minimax descent on the
//      scale-invariant totals phi_j = sum(T) * c_j(T) of the individual constraints c_j, in log T.
//      It catches optima in which a segment is deliberately left below its limits because
//      shortening it would push a neighbour over (typical around motion reversals), which the
//      fixed point of step 3 cannot express. Its finite-difference gradients cost O(L^2) per
//      iteration, hence the size limit.
// Every accepted iterate is feasible by construction, so stopping early only costs optimality.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <numeric>
#include <sstream>
#include <utility>

#include "armop/model/error.hpp"
#include "armop/planner/joint_spline.hpp"
#include "joint_spline_internal.hpp"

namespace armop::planner {
namespace {

using detail::SplineSolver;

// Solves for `durations` and returns the overall utilisation; per-segment values into
// `per_segment`.
double utilisation(SplineSolver& solver, const JointLimits& limits,
                   const std::vector<double>& durations, std::vector<double>& per_segment) {
  solver.solve(durations);
  return detail::segment_utilisation(solver, limits, per_segment);
}

double total(const std::vector<double>& durations) {
  return std::accumulate(durations.begin(), durations.end(), 0.0);
}

class TimingOptimiser {
 public:
  TimingOptimiser(std::vector<Eigen::Vector2d> points, const JointLimits& limits)
      : solver_(std::move(points)), limits_(limits), u_(solver_.segment_count()) {}

  // Minimum-time durations, feasible (utilisation <= 1) on return.
  std::vector<double> run(const std::vector<Eigen::Vector2d>& points, int max_iterations,
                          std::size_t polish_max_segments) {
    std::vector<double> t = seed(points);
    scale_to_limits(t);
    local_scaling(t, max_iterations);
    if (t.size() <= polish_max_segments) polish(t, max_iterations);
    return t;
  }

 private:
  // Eq. 13. A joint needs at least d / qd_max to cover a segment of length d; sqrt(d / qdd_max) is
  // the time scale on which it can change its speed there. Only the ratios matter (step 2 fixes
  // the magnitude), and these make short, acceleration-bound segments relatively longer.
  std::vector<double> seed(const std::vector<Eigen::Vector2d>& points) const {
    std::vector<double> t(points.size() - 1, 0.0);
    for (std::size_t k = 0; k < t.size(); ++k) {
      const Eigen::Vector2d d = (points[k + 1] - points[k]).cwiseAbs();
      for (int i = 0; i < 2; ++i) {
        const double t_ki =
            std::max(d(i) / limits_.qd_max(i), std::sqrt(d(i) / limits_.qdd_max(i)));
        t[k] = std::max(t[k], t_ki);
      }
    }
    return t;
  }

  // Returns the total after making `t` feasible with at least one limit active.
  double scale_to_limits(std::vector<double>& t) {
    double u = utilisation(solver_, limits_, t, u_);
    for (int attempt = 0; attempt < 8 && std::abs(u - 1.0) > 0.0; ++attempt) {
      // Round-off can leave u a few ulps above 1 after an exact rescale; nudge until it is not.
      const double f = attempt == 0 ? u : u * (1.0 + 4.0 * attempt * kEps);
      for (double& x : t) x *= f;
      u = utilisation(solver_, limits_, t, u_);
      if (u <= 1.0) break;
    }
    return total(t);
  }

  void local_scaling(std::vector<double>& t, int max_iterations) {
    double best = total(t);
    std::vector<double> best_t = t;
    for (int it = 0; it < max_iterations; ++it) {
      double spread = 0.0;
      for (std::size_t k = 0; k < t.size(); ++k) {
        spread = std::max(spread, 1.0 - u_[k]);
        // The clamp keeps a nearly static segment from collapsing in one step.
        t[k] *= std::clamp(u_[k], 0.5, 2.0);
      }
      if (spread < 1e-9) break;
      const double sum = scale_to_limits(t);
      if (sum < best) {
        best = sum;
        best_t = t;
      }
    }
    t = std::move(best_t);
  }

  // Scale-invariant objective of one constraint: the feasible total this constraint alone allows.
  // Constraints per piece and joint: velocity at both ends and at the acceleration root (clamped
  // into the piece, which keeps it continuous in the durations), sqrt of the acceleration ratio
  // at both ends.
  static constexpr std::size_t kPerPiece = 10;
  void constraint_objectives(const std::vector<double>& t, std::vector<double>& phi) {
    solver_.solve(t);
    const double sum = total(t);
    const auto& pieces = solver_.pieces();
    for (std::size_t p = 0; p < pieces.size(); ++p) {
      const auto& c = pieces[p].coeffs;
      const double h = pieces[p].duration;
      for (int i = 0; i < 2; ++i) {
        const double a1 = c(i, 1), a2 = c(i, 2), a3 = c(i, 3);
        const double tau = a3 != 0.0 ? std::clamp(-a2 / (3.0 * a3), 0.0, h) : 0.0;
        const auto v = [&](double x) { return std::abs(a1 + x * (2.0 * a2 + 3.0 * a3 * x)); };
        const auto a = [&](double x) { return std::sqrt(std::abs(2.0 * a2 + 6.0 * a3 * x)); };
        double* out = &phi[p * kPerPiece + 5 * i];
        out[0] = v(0.0) / limits_.qd_max(i);
        out[1] = v(tau) / limits_.qd_max(i);
        out[2] = v(h) / limits_.qd_max(i);
        out[3] = a(0.0) / std::sqrt(limits_.qdd_max(i));
        out[4] = a(h) / std::sqrt(limits_.qdd_max(i));
        for (int j = 0; j < 5; ++j) out[j] *= sum;
      }
    }
  }

  // Minimax descent on max_j phi_j(log T): the steepest descent direction of a max of smooth
  // functions is minus the minimum-norm element of the convex hull of the gradients of the
  // (nearly) active ones. This moves several durations at once, which is what escapes the kinks
  // where the local-scaling fixed point sits (each segment at a limit, although releasing one of
  // them would let the others shrink more).
  void polish(std::vector<double>& t, int max_iterations) {
    const std::size_t n = t.size();
    const std::size_t m = solver_.piece_count() * kPerPiece;
    std::vector<double> phi(m), phi_trial(m), x(n), x_trial(n), t_trial(n);
    Eigen::MatrixXd grad(n, m);
    for (std::size_t k = 0; k < n; ++k) x[k] = std::log(t[k]);
    const auto to_t = [](const std::vector<double>& xs, std::vector<double>& ts) {
      for (std::size_t k = 0; k < xs.size(); ++k) ts[k] = std::exp(xs[k]);
    };
    constraint_objectives(t, phi);
    double value = *std::max_element(phi.begin(), phi.end());
    constexpr double kFd = 1e-7;
    for (int it = 0; it < max_iterations; ++it) {
      for (std::size_t k = 0; k < n; ++k) {
        x_trial = x;
        x_trial[k] += kFd;
        to_t(x_trial, t_trial);
        constraint_objectives(t_trial, phi_trial);
        for (std::size_t j = 0; j < m; ++j) grad(k, j) = (phi_trial[j] - phi[j]) / kFd;
      }
      bool moved = false;
      for (const double eps : {1e-2, 1e-3, 1e-4}) {
        std::vector<std::size_t> active;
        for (std::size_t j = 0; j < m; ++j) {
          if (phi[j] >= value * (1.0 - eps)) active.push_back(j);
        }
        // Frank-Wolfe for the minimum-norm point of the hull of the active gradients.
        Eigen::VectorXd g = grad.col(active.front());
        for (int fw = 0; fw < 200; ++fw) {
          std::size_t best = active.front();
          double lowest = std::numeric_limits<double>::infinity();
          for (std::size_t j : active) {
            const double d = grad.col(j).dot(g);
            if (d < lowest) lowest = d, best = j;
          }
          const Eigen::VectorXd diff = grad.col(best) - g;
          const double dd = diff.squaredNorm();
          if (dd <= 0.0) break;
          const double gamma = std::clamp(-g.dot(diff) / dd, 0.0, 1.0);
          if (gamma <= 0.0) break;
          g += gamma * diff;
        }
        const double norm = g.norm();
        if (norm < 1e-9 * value) continue;
        for (double step = 0.1; step > 1e-6; step *= 0.3) {
          for (std::size_t k = 0; k < n; ++k) x_trial[k] = x[k] - step * g(k) / norm;
          to_t(x_trial, t_trial);
          constraint_objectives(t_trial, phi_trial);
          const double v = *std::max_element(phi_trial.begin(), phi_trial.end());
          if (v < value * (1.0 - 1e-12)) {
            value = v;
            std::swap(x, x_trial);
            std::swap(phi, phi_trial);
            moved = true;
            break;
          }
        }
        if (moved) break;
      }
      if (!moved) break;
    }
    to_t(x, t);
    scale_to_limits(t);
  }

  static constexpr double kEps = std::numeric_limits<double>::epsilon();
  SplineSolver solver_;
  JointLimits limits_;
  std::vector<double> u_;
};

void validate(const std::vector<Eigen::Vector2d>& waypoints, const JointLimits& limits,
              const SplineTimingOptions& options) {
  constexpr const char* kWhere = "plan_time_optimal_spline";
  detail::validate_waypoints(waypoints, kWhere);
  detail::validate_limits(limits, kWhere);
  // The timing options come from the operator; the waypoints and limits above do not.
  if (!std::isfinite(options.time_scale) || options.time_scale < 1.0) {
    std::ostringstream msg;
    msg << "the time scale must be finite and >= 1 (1 = time-optimal), got " << options.time_scale;
    throw Error(ErrorKind::InvalidRequest, "time_scale", msg.str());
  }
  if (options.duration) {
    if (!std::isfinite(*options.duration) || *options.duration < 0.0) {
      std::ostringstream msg;
      msg << "the duration must be finite and >= 0 s, got " << *options.duration;
      throw Error(ErrorKind::InvalidRequest, "duration", msg.str());
    }
    if (options.time_scale != 1.0) {
      std::ostringstream msg;
      msg << "a duration and a time scale are exclusive; expected time scale 1 with a duration, "
          << "got " << options.time_scale;
      throw Error(ErrorKind::InvalidRequest, "duration", msg.str());
    }
  }
  if (options.max_iterations < 0) {
    throw Error(ErrorKind::InvalidRequest, "max_iterations",
                std::string(kWhere) + ": options.max_iterations must be >= 0, got " +
                    std::to_string(options.max_iterations));
  }
}

}  // namespace

JointSpline plan_time_optimal_spline(const std::vector<Eigen::Vector2d>& waypoints,
                                     const JointLimits& limits,
                                     const SplineTimingOptions& options) {
  validate(waypoints, limits, options);

  // Identical consecutive waypoints cost no time: any positive duration between them could be
  // shortened, so the optimum merges them. segment_of[k] is the merged segment holding segment k.
  std::vector<Eigen::Vector2d> points{waypoints.front()};
  std::vector<std::size_t> segment_of(waypoints.size() - 1);
  std::vector<bool> moves(waypoints.size() - 1);
  for (std::size_t k = 0; k + 1 < waypoints.size(); ++k) {
    moves[k] = waypoints[k + 1] != waypoints[k];
    if (moves[k]) points.push_back(waypoints[k + 1]);
    segment_of[k] = points.size() - 2;
  }

  std::vector<double> durations(waypoints.size() - 1, 0.0);
  if (points.size() == 1) {
    // Standing still; a requested duration becomes a hold on the last segment.
    if (options.duration) durations.back() = *options.duration;
    return build_joint_spline(waypoints, durations);
  }

  TimingOptimiser optimiser(points, limits);
  std::vector<double> optimal =
      optimiser.run(points, options.max_iterations, options.polish_max_segments);
  const double minimum = total(optimal);
  double scale = options.time_scale;
  if (options.duration) {
    if (*options.duration < minimum) {
      std::ostringstream msg;
      msg << std::setprecision(std::numeric_limits<double>::max_digits10)
          << "the duration must be at least the minimum feasible duration " << minimum
          << " s of this move within the joint velocity and acceleration limits, got "
          << *options.duration << " s";
      throw Error(ErrorKind::Infeasible, "duration", msg.str());
    }
    scale = *options.duration / minimum;
  }
  for (std::size_t k = 0; k < durations.size(); ++k) {
    if (moves[k]) durations[k] = optimal[segment_of[k]] * scale;
  }
  return build_joint_spline(waypoints, durations);
}

}  // namespace armop::planner
