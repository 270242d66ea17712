// The joint path along a blended tool path (IK with exact derivatives) and the two-sided check of
// the executed tool path against the drawing.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "armop/model/kinematics.hpp"
#include "drawn_path_internal.hpp"

namespace armop::planner::detail {
namespace {

constexpr double kTwoPi = 2.0 * RobotParams::kPi;

// Distance from p to the polyline's segments between vertices first and last, and the closest
// point.
double distance_to_polyline(const Vec2& p, const Polyline& line, std::size_t first,
                            std::size_t last) {
  if (first >= last) return (line[first] - p).norm();
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = first; i < last; ++i) {
    const Vec2 a = line[i], d = line[i + 1] - line[i];
    const double len2 = d.squaredNorm();
    const double f = len2 > 0.0 ? std::clamp((p - a).dot(d) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (a + f * d - p).squaredNorm());
  }
  return std::sqrt(best);
}

// Index range [first, last] of the sorted `s` covering [lo, hi].
std::pair<std::size_t, std::size_t> window(const std::vector<double>& s, double lo, double hi) {
  const auto b = std::lower_bound(s.begin(), s.end(), lo);
  const auto e = std::upper_bound(s.begin(), s.end(), hi);
  std::size_t first = static_cast<std::size_t>(std::max<long>(0, (b - s.begin()) - 1));
  std::size_t last = std::min<std::size_t>(s.size() - 1, static_cast<std::size_t>(e - s.begin()));
  return {first, last};
}

}  // namespace

Deviation two_sided_deviation(const RobotParams& model, const JointSpline& spline,
                              const DensePath& drawing, const std::vector<double>& knot_source_s,
                              double tolerance) {
  const std::vector<double>& wt = spline.waypoint_times();
  const std::size_t knots = wt.size();
  const double T = spline.duration();
  const double step = tolerance / 8.0;
  // Executed samples: time steps small enough that the tool moves at most `step` between
  // them (the joint speeds bound the tool speed by |J| |qd|; 1.05 covers the bound's slack).
  std::vector<double> et;
  std::vector<Vec2> ep;
  {
    Vec2 q, qd, qdd;
    double t = 0.0;
    for (;;) {
      spline.evaluate(t, q, qd, qdd);
      et.push_back(t);
      ep.push_back(end_effector(model, q));
      if (t >= T) break;
      const double speed = (jacobian(model, q) * qd).norm();
      const double dt = std::clamp(step / (1.05 * std::max(speed, 1e-9) + 1e-9), 1e-6, 1e-3);
      t = std::min(T, t + dt);
    }
  }
  // Knot k's window along the drawing: knots k-1 .. k+1 widened by 5 tolerances.
  const double margin = 5.0 * tolerance;
  const auto source_window = [&](std::size_t k0, std::size_t k1) {
    const double lo = knot_source_s[k0 == 0 ? 0 : k0 - 1] - margin;
    const double hi = knot_source_s[std::min(knots - 1, k1 + 1)] + margin;
    return window(drawing.s, lo, hi);
  };
  Deviation out;
  for (std::size_t i = 0; i < et.size(); ++i) {
    const auto after = std::upper_bound(wt.begin(), wt.end(), et[i]) - wt.begin();
    const std::size_t k = std::min<std::size_t>(knots - 2, static_cast<std::size_t>(after - 1));
    const auto [first, last] = source_window(k, k + 1);
    const double d = distance_to_polyline(ep[i], drawing.points, first, last);
    if (d > out.executed) out.executed = d, out.executed_at = ep[i];
  }
  // Drawing points: vertices and points every `step` along each chord, each against the executed
  // samples of the knot intervals around its arc length.
  const auto knot_of = [&](double s) {
    const auto it = std::upper_bound(knot_source_s.begin(), knot_source_s.end(), s);
    return std::min<std::size_t>(knots - 2,
                                 static_cast<std::size_t>(std::max<long>(0, (it - knot_source_s.begin()) - 1)));
  };
  Polyline executed_window;
  for (std::size_t v = 0; v + 1 < drawing.points.size(); ++v) {
    const Vec2 a = drawing.points[v], b = drawing.points[v + 1];
    const double len = drawing.s[v + 1] - drawing.s[v];
    const int pieces = std::max(1, static_cast<int>(std::ceil(len / step)));
    for (int j = 0; j <= pieces; ++j) {
      if (j == pieces && v + 2 < drawing.points.size()) break;  // the next chord's first point
      const double f = static_cast<double>(j) / pieces;
      const Vec2 p = a + f * (b - a);
      const double s = drawing.s[v] + f * len;
      // Knots whose drawing window reaches s: those from s - margin to s + margin.
      const std::size_t k_lo = knot_of(s - margin), k_hi = knot_of(s + margin);
      const double t_lo = wt[k_lo == 0 ? 0 : k_lo - 1];
      const double t_hi = wt[std::min(knots - 1, k_hi + 2)];
      const auto [first, last] = window(et, t_lo, t_hi);
      const double d = distance_to_polyline(p, ep, first, last);
      if (d > out.drawing) out.drawing = d, out.drawing_at = p;
    }
  }
  return out;
}

Vec2 ik_on_branch(const RobotParams& model, const Vec2& point, const Vec2* previous,
                  const DrawnPathOptions& opt, const std::string& where) {
  const IkResult ik = inverse_kinematics(model, point, opt.elbow);
  if (!ik.ok()) throw PlanningError(where + ": " + ik.message, "svg");
  Vec2 q = ik.q;
  if (previous != nullptr) q[0] += kTwoPi * std::round(((*previous)[0] - q[0]) / kTwoPi);
  if (!within_joint_limits(model, q)) {
    throw PlanningError(where + " " + format_point_mm(point) +
                            ": following the path continuously needs alpha = " +
                            std::to_string(q[0] / RobotParams::kDegToRad) +
                            " deg, outside the joint limits",
                        "svg");
  }
  if (std::abs(std::sin(q[1])) < opt.min_sin_beta) {
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  ": near-singular (|det J| = %.2g m^2, beta = %.1f deg; the arm is almost "
                  "stretched or folded)",
                  manipulability(model, q), q[1] / RobotParams::kDegToRad);
    throw PlanningError(where + " " + format_point_mm(point) + buf, "svg");
  }
  return q;
}

JointPathSamples joint_path_along(const RobotParams& model, const BlendedPath& path,
                                  const std::vector<double>& grid,
                                  const DrawnPathOptions& opt) {
  JointPathSamples out;
  const std::size_t n = grid.size();
  out.s = grid;
  out.q.resize(n);
  out.dq.resize(n);
  out.ddq.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const PathPoint pp = path.evaluate(grid[i]);
    const Vec2 q = ik_on_branch(model, pp.p, i > 0 ? &out.q[i - 1] : nullptr, opt,
                                "the drawn path");
    // p' = J q' and p'' = J q'' + (dJ/ds) q', with dJ/ds = directional derivative along q'.
    const Mat2 J = jacobian(model, q);
    const Vec2 dq = J.partialPivLu().solve(pp.tangent);
    constexpr double kEps = 1e-6;
    const Vec2 jdot_dq =
        (jacobian(model, q + kEps * dq) - jacobian(model, q - kEps * dq)) * dq / (2.0 * kEps);
    out.q[i] = q;
    out.dq[i] = dq;
    out.ddq[i] = J.partialPivLu().solve(pp.curvature - jdot_dq);
  }
  out.rest = rest_indices(path, grid);
  return out;
}

std::vector<std::size_t> rest_indices(const BlendedPath& path, const std::vector<double>& grid) {
  std::vector<std::size_t> out;
  for (double s : path.sharp_points()) {
    const auto it = std::lower_bound(grid.begin(), grid.end(), s - 1e-12);
    if (it != grid.end()) out.push_back(static_cast<std::size_t>(it - grid.begin()));
  }
  return out;
}

}  // namespace armop::planner::detail
