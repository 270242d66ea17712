// The C2 spline fitted to a time-optimal profile, with local re-timing (see the header).
#include "armop/planner/profile_spline.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"
#include "joint_spline_internal.hpp"

namespace armop::planner {
namespace {

// Largest current ratio on one piece, sampled at n + 1 points.
double piece_current_ratio(const CubicPiece& piece, const PathLimits& limits, double step) {
  const RobotParams& model = *limits.model;
  const Vec2 bound = limits.current_headroom * model.u_max;
  const double h = piece.duration;
  const int n = std::max(2, static_cast<int>(std::ceil(h / step)));
  const auto& c = piece.coeffs;
  double worst = 0.0;
  for (int k = 0; k <= n; ++k) {
    const double tau = h * k / n;
    const Vec2 q = c.col(0) + tau * (c.col(1) + tau * (c.col(2) + tau * c.col(3)));
    const Vec2 qd = c.col(1) + tau * (2.0 * c.col(2) + tau * 3.0 * c.col(3));
    const Vec2 qdd = 2.0 * c.col(2) + 6.0 * tau * c.col(3);
    const Vec2 u = inverse_dynamics(model, q, qd, qdd);
    worst = std::max(worst, u.cwiseAbs().cwiseQuotient(bound).maxCoeff());
  }
  return worst;
}

// Per-segment current ratio of the solver's last solve; returns the largest.
double segment_current(const detail::SplineSolver& solver, const PathLimits& limits, double step,
                       std::vector<double>& per_segment) {
  std::fill(per_segment.begin(), per_segment.end(), 0.0);
  if (limits.model == nullptr) return 0.0;
  const auto& pieces = solver.pieces();
  for (std::size_t p = 0; p < pieces.size(); ++p) {
    double& seg = per_segment[solver.segment_of_piece(p)];
    seg = std::max(seg, piece_current_ratio(pieces[p], limits, step));
  }
  return *std::max_element(per_segment.begin(), per_segment.end());
}

std::vector<std::size_t> pick_knots(const JointPathSamples& path, const TimeOptimalProfile& profile,
                                    const ProfileSplineOptions& o) {
  const std::size_t n = path.s.size();
  std::vector<std::size_t> knots{0};
  for (std::size_t i = 1; i + 1 < n; ++i) {
    const std::size_t last = knots.back();
    const bool rest = profile.sd2[i] == 0.0;
    // Look one grid point ahead: a knot goes where the next point would be too far.
    const bool due = profile.t[i + 1] - profile.t[last] > o.knot_spacing ||
                     path.s[i + 1] - path.s[last] > o.max_knot_distance;
    if (rest || due) knots.push_back(i);
  }
  knots.push_back(n - 1);
  return knots;
}

void validate(const ProfileSplineOptions& o) {
  if (!(o.knot_spacing > 0.0) || !(o.max_knot_distance > 0.0) || !(o.current_check_step > 0.0) ||
      o.max_retiming_rounds < 0 || !(o.retiming_margin >= 1.0)) {
    throw Error(ErrorKind::InvalidRequest, "",
                "fit_profile_spline: spacings must be > 0, rounds >= 0 and the margin >= 1");
  }
}

// Per-segment peaks of the solver's last solve relative to the limits: velocity, acceleration.
void segment_peaks(const detail::SplineSolver& solver, const PathLimits& limits,
                   std::vector<double>& velocity, std::vector<double>& acceleration) {
  std::fill(velocity.begin(), velocity.end(), 0.0);
  std::fill(acceleration.begin(), acceleration.end(), 0.0);
  Vec2 qd_peak, qdd_peak;
  const auto& pieces = solver.pieces();
  for (std::size_t p = 0; p < pieces.size(); ++p) {
    detail::piece_peaks(pieces[p], qd_peak, qdd_peak);
    const std::size_t m = solver.segment_of_piece(p);
    velocity[m] = std::max(velocity[m], qd_peak.cwiseQuotient(limits.qd_max).maxCoeff());
    acceleration[m] = std::max(acceleration[m], qdd_peak.cwiseQuotient(limits.qdd_max).maxCoeff());
  }
}

}  // namespace

double current_ratio(const JointSpline& spline, const PathLimits& limits, double step) {
  if (limits.model == nullptr) return 0.0;
  double worst = 0.0;
  for (const CubicPiece& piece : spline.pieces()) {
    worst = std::max(worst, piece_current_ratio(piece, limits, step));
  }
  return worst;
}

ProfileSpline fit_profile_spline(const JointPathSamples& path, const PathLimits& limits,
                                 const ProfileSplineOptions& o) {
  validate(o);
  ProfileSpline out;
  out.profile = time_optimal_profile(path, limits);
  out.optimal_duration = out.profile.duration();
  out.knots = pick_knots(path, out.profile, o);
  const std::size_t segments = out.knots.size() - 1;
  std::vector<Vec2> points;
  points.reserve(out.knots.size());
  for (std::size_t k : out.knots) points.push_back(path.q[k]);
  std::vector<double> durations(segments);
  const auto take_durations = [&] {
    for (std::size_t m = 0; m < segments; ++m) {
      durations[m] = out.profile.t[out.knots[m + 1]] - out.profile.t[out.knots[m]];
    }
  };
  take_durations();

  detail::SplineSolver solver(points);
  std::vector<double> vel(segments), acc(segments), current(segments);
  LimitScales scales;
  scales.velocity.assign(path.s.size(), 1.0);
  scales.acceleration.assign(path.s.size(), 1.0);
  std::vector<double> need_v(path.s.size()), need_a(path.s.size());
  for (int round = 0;; ++round) {
    solver.solve(durations);
    segment_peaks(solver, limits, vel, acc);
    const double c = segment_current(solver, limits, o.current_check_step, current);
    const double worst = std::max({*std::max_element(vel.begin(), vel.end()),
                                   *std::max_element(acc.begin(), acc.end()), c});
    if (worst <= 1.0 || round >= o.max_retiming_rounds) {
      out.retiming_rounds = round;
      break;
    }
    // Tighten the limits around each offending segment by its overshoot (the current's dynamic
    // part is what the acceleration scale reduces), then time the path again.
    std::fill(need_v.begin(), need_v.end(), 1.0);
    std::fill(need_a.begin(), need_a.end(), 1.0);
    for (std::size_t m = 0; m < segments; ++m) {
      const double fv = vel[m], fa = std::max(acc[m], current[m]);
      if (fv <= 1.0 && fa <= 1.0) continue;
      const std::size_t from = out.knots[m == 0 ? 0 : m - 1];
      const std::size_t to = out.knots[std::min(segments, m + 2)];
      for (std::size_t i = from; i <= to; ++i) {
        need_v[i] = std::max(need_v[i], fv);
        need_a[i] = std::max(need_a[i], fa);
      }
    }
    for (std::size_t i = 0; i < path.s.size(); ++i) {
      if (need_v[i] > 1.0) scales.velocity[i] /= need_v[i] * o.retiming_margin;
      if (need_a[i] > 1.0) scales.acceleration[i] /= need_a[i] * o.retiming_margin;
    }
    out.profile = time_optimal_profile(path, limits, &scales);
    take_durations();
  }

  // Whatever local re-timing left: one uniform stretch for qd and qdd (exact, by homogeneity),
  // then as many as the current needs.
  JointLimits kinematic;
  kinematic.qd_max = limits.qd_max;
  kinematic.qdd_max = limits.qdd_max;
  solver.solve(durations);
  const double u = detail::segment_utilisation(solver, kinematic, vel);
  double stretch = 1.0;
  if (u > 1.0) {
    stretch = u * (1.0 + 1e-9);
    for (double& d : durations) d *= stretch;
    solver.solve(durations);
  }
  for (int attempt = 0;; ++attempt) {
    const double c = segment_current(solver, limits, o.current_check_step, current);
    if (c <= 1.0) break;
    if (attempt >= 40) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "the path needs %.0f %% of the current headroom even when slowed down; the "
                    "arm's own weight needs more current than the headroom allows",
                    c * 100.0);
      throw Error(ErrorKind::Infeasible, "trajectory", buf);
    }
    const double f = std::sqrt(c) * (1.0 + 1e-4);
    stretch *= f;
    for (double& d : durations) d *= f;
    solver.solve(durations);
  }
  out.uniform_stretch = stretch;
  std::vector<double> waypoint_times{0.0};
  for (double d : durations) waypoint_times.push_back(waypoint_times.back() + d);
  out.spline = JointSpline(solver.pieces(), std::move(waypoint_times));
  return out;
}

}  // namespace armop::planner
