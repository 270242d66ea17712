#include "armop/planner/blended_path.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "armop/model/error.hpp"

namespace armop::planner {
namespace {

using Eigen::Vector2d;

constexpr double kPi = 3.14159265358979323846;

double cross(const Vector2d& a, const Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

// Start and end tangent of a segment (the first control point that differs from the end).
Vector2d start_tangent(const Segment& s) {
  if (const auto* l = std::get_if<LineSegment>(&s)) return l->p1 - l->p0;
  const auto& c = std::get<CubicSegment>(s);
  for (const Vector2d& p : {c.p1, c.p2, c.p3}) {
    if (p != c.p0) return p - c.p0;
  }
  return Vector2d::Zero();
}
Vector2d end_tangent(const Segment& s) {
  if (const auto* l = std::get_if<LineSegment>(&s)) return l->p1 - l->p0;
  const auto& c = std::get<CubicSegment>(s);
  for (const Vector2d& p : {c.p2, c.p1, c.p0}) {
    if (p != c.p3) return c.p3 - p;
  }
  return Vector2d::Zero();
}

}  // namespace

BlendedPath::BlendedPath(const Polyline& poly, double max_deviation,
                         const std::vector<std::size_t>& stops,
                         const std::vector<double>& max_reach) {
  if (poly.size() < 2) {
    throw Error(ErrorKind::InvalidRequest, "points",
                "BlendedPath: expected >= 2 points, got " + std::to_string(poly.size()));
  }
  if (!(max_deviation >= 0.0) || !std::isfinite(max_deviation)) {
    throw Error(
        ErrorKind::InvalidRequest, "max_deviation",
        "BlendedPath: max_deviation must be finite and >= 0, got " + std::to_string(max_deviation));
  }
  const std::size_t n = poly.size();
  if (!max_reach.empty() && max_reach.size() != n) {
    throw Error(ErrorKind::InvalidRequest, "max_reach",
                "BlendedPath: max_reach needs one entry per vertex");
  }
  std::vector<double> leg(n - 1), src(n, 0.0);
  std::vector<Vector2d> dir(n - 1);
  for (std::size_t k = 0; k + 1 < n; ++k) {
    leg[k] = (poly[k + 1] - poly[k]).norm();
    if (!(leg[k] > 0.0) || !poly[k].allFinite() || !poly[k + 1].allFinite()) {
      throw Error(ErrorKind::InvalidRequest, "points",
                  "BlendedPath: points " + std::to_string(k) + " and " + std::to_string(k + 1) +
                      " must be finite and distinct");
    }
    dir[k] = (poly[k + 1] - poly[k]) / leg[k];
    src[k + 1] = src[k] + leg[k];
  }
  std::vector<bool> sharp(n, false);
  for (std::size_t k : stops) {
    if (k < n) sharp[k] = true;
  }
  // d[k]: how far from vertex k the blend starts on both legs; 0 keeps the vertex sharp.
  std::vector<double> d(n, 0.0), turn(n, 0.0);
  for (std::size_t k = 1; k + 1 < n; ++k) {
    const double phi = std::atan2(cross(dir[k - 1], dir[k]), dir[k - 1].dot(dir[k]));
    turn[k] = phi;
    const double a = std::abs(phi);
    if (sharp[k] || a < 1e-12) continue;
    if (a > kPi - 1e-3) {  // a reversal: no arc fits, the path stops and turns back
      sharp[k] = true;
      continue;
    }
    const double half = 0.5 * a;
    const double by_deviation = max_deviation * std::tan(half) / (1.0 / std::cos(half) - 1.0);
    const double by_reach = max_reach.empty() ? by_deviation : max_reach[k];
    if (!(by_reach >= 0.0))
      throw Error(ErrorKind::InvalidRequest, "max_reach", "BlendedPath: max_reach must be >= 0");
    d[k] = std::min({by_deviation, by_reach, 0.5 * leg[k - 1], 0.5 * leg[k]});
    if (!(d[k] > 0.0)) sharp[k] = true;  // a corner without an arc: the path stops there
  }

  starts_.assign(1, 0.0);
  const auto push = [&](const Primitive& p, double length) {
    primitives_.push_back(p);
    starts_.push_back(starts_.back() + length);
  };
  // Lines between the blends, arcs at the blended vertices.
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const Vector2d from = poly[k] + d[k] * dir[k];
    const Vector2d to = poly[k + 1] - d[k + 1] * dir[k];
    const double line = (to - from).norm();
    if (line > 0.0) {
      Primitive p;
      p.a = from;
      p.dir = dir[k];
      p.source_start = src[k] + d[k];
      p.source_end = src[k + 1] - d[k + 1];
      push(p, line);
    }
    const std::size_t v = k + 1;
    if (v + 1 == n) break;
    if (sharp[v]) sharp_.push_back(starts_.back());
    if (d[v] > 0.0) {
      const double phi = turn[v];
      const double r = d[v] / std::tan(0.5 * std::abs(phi));
      const Vector2d left(-dir[k].y(), dir[k].x());
      const Vector2d normal = phi > 0.0 ? left : Vector2d(-left);
      Primitive p;
      p.a = to + r * normal;  // centre
      p.dir = -normal;        // from the centre to the arc's start
      p.radius = r;
      p.turn = phi;
      p.source_start = src[v] - d[v];
      p.source_end = src[v] + d[v];
      const double s0 = starts_.back();
      push(p, r * std::abs(phi));
      blends_.push_back({v, s0, starts_.back(), d[v]});
    }
  }
}

PathPoint BlendedPath::evaluate(double s) const {
  s = std::clamp(s, 0.0, length());
  auto it = std::upper_bound(starts_.begin() + 1, starts_.end() - 1, s);
  const std::size_t i = static_cast<std::size_t>(it - starts_.begin()) - 1;
  const Primitive& p = primitives_[i];
  const double u = s - starts_[i];
  PathPoint out;
  if (p.radius == 0.0) {
    out.p = p.a + u * p.dir;
    out.tangent = p.dir;
    out.curvature.setZero();
    return out;
  }
  const double sign = p.turn > 0.0 ? 1.0 : -1.0;
  const double angle = sign * u / p.radius;
  const double c = std::cos(angle), sn = std::sin(angle);
  const Vector2d radial(c * p.dir.x() - sn * p.dir.y(), sn * p.dir.x() + c * p.dir.y());
  out.p = p.a + p.radius * radial;
  out.tangent = sign * Vector2d(-radial.y(), radial.x());
  out.curvature = -radial / p.radius;
  return out;
}

double BlendedPath::source_arc_length(double s) const {
  s = std::clamp(s, 0.0, length());
  auto it = std::upper_bound(starts_.begin() + 1, starts_.end() - 1, s);
  const std::size_t i = static_cast<std::size_t>(it - starts_.begin()) - 1;
  const Primitive& p = primitives_[i];
  const double len = starts_[i + 1] - starts_[i];
  const double f = len > 0.0 ? (s - starts_[i]) / len : 0.0;
  return p.source_start + f * (p.source_end - p.source_start);
}

std::vector<double> BlendedPath::grid(double max_step, double max_turn) const {
  if (!(max_step > 0.0) || !(max_turn > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "",
                "BlendedPath::grid: max_step and max_turn must be > 0");
  }
  std::vector<double> g{0.0};
  for (std::size_t i = 0; i < primitives_.size(); ++i) {
    const double len = starts_[i + 1] - starts_[i];
    // Lines get at least two pieces, so that two sharp vertices (where the path rests) always
    // have a grid point between them; arcs one piece per max_turn, but none shorter than
    // max_step / 20 (a tiny arc needs no more resolution than a short line).
    double pieces = std::max(2.0, std::ceil(len / max_step));
    if (primitives_[i].radius > 0.0) {
      const double by_turn = std::ceil(std::abs(primitives_[i].turn) / max_turn);
      pieces = std::max(std::ceil(len / max_step),
                        std::min(by_turn, std::ceil(len / (max_step / 20.0))));
    }
    const auto m = static_cast<std::size_t>(std::max(1.0, pieces));
    for (std::size_t j = 1; j <= m; ++j) {
      const double s = j == m ? starts_[i + 1]
                              : starts_[i] + len * static_cast<double>(j) / static_cast<double>(m);
      // Primitives far shorter than a step (a blend squeezed between two sharp vertices) would
      // give grid points closer than the grid can resolve: keep the grid strictly increasing.
      if (s > g.back() + 1e-9 * max_step) g.push_back(s);
    }
  }
  g.back() = length();
  // Near a rest (the two ends, the sharp points) the arm covers the first step slowly: from rest
  // under constant acceleration s grows like t^2, so a step of max_step alone would take tens of
  // milliseconds. Points at max_step (k / 8)^2 from each rest make the grid uniform in time there
  // instead, which lets a spline fitted to the timing start and stop crisply.
  std::vector<double> rests{0.0, length()};
  rests.insert(rests.end(), sharp_.begin(), sharp_.end());
  std::vector<double> extra;
  for (double r : rests) {
    for (int k = 1; k < 8; ++k) {
      const double d = max_step * (k / 8.0) * (k / 8.0);
      for (double s : {r - d, r + d}) {
        if (s > 0.0 && s < length()) extra.push_back(s);
      }
    }
  }
  g.insert(g.end(), extra.begin(), extra.end());
  std::sort(g.begin(), g.end());
  std::vector<double> out;
  out.reserve(g.size());
  for (double s : g) {
    if (out.empty() || s > out.back() + 1e-9 * max_step) out.push_back(s);
  }
  out.back() = length();
  return out;
}

std::vector<std::size_t> corner_vertices(const std::vector<Segment>& segments,
                                         const Polyline& polyline, double min_angle) {
  std::vector<std::size_t> out;
  std::size_t search_from = 0;
  for (std::size_t k = 0; k + 1 < segments.size(); ++k) {
    const Vector2d a = end_tangent(segments[k]), b = start_tangent(segments[k + 1]);
    if (a.norm() == 0.0 || b.norm() == 0.0) continue;
    const double angle = std::abs(std::atan2(cross(a, b), a.dot(b)));
    if (angle <= min_angle) continue;
    const Vector2d joint = end_point(segments[k]);
    for (std::size_t v = search_from; v < polyline.size(); ++v) {
      if (polyline[v] == joint) {
        out.push_back(v);
        search_from = v + 1;
        break;
      }
    }
  }
  return out;
}

}  // namespace armop::planner
