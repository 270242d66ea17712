#include "armop/planner/path_geometry.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "armop/model/error.hpp"

namespace armop::planner {
namespace {

using Eigen::Vector2d;

// Caps that turn a tolerance far too small for the path into an error instead of exhausting memory.
constexpr std::size_t kMaxPolylinePoints = 2'000'000;
// Each subdivision halves a piece's control polygon; 48 halvings shrink any finite piece below
// any tolerance that is not itself below the rounding error of its coordinates.
constexpr int kMaxSubdivisionDepth = 48;

double distance_to_segment(const Vector2d& p, const Vector2d& a, const Vector2d& b) {
  const Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  if (len2 == 0.0) return (p - a).norm();
  const double t = std::clamp((p - a).dot(ab) / len2, 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}

bool all_finite(const Segment& s) {
  return std::visit(
      [](const auto& seg) {
        if constexpr (std::is_same_v<std::decay_t<decltype(seg)>, LineSegment>) {
          return seg.p0.allFinite() && seg.p1.allFinite();
        } else {
          return seg.p0.allFinite() && seg.p1.allFinite() && seg.p2.allFinite() &&
                 seg.p3.allFinite();
        }
      },
      s);
}

class PolylineBuilder {
 public:
  explicit PolylineBuilder(Polyline& out) : out_(out) {}
  void add(const Vector2d& p) {
    if (!out_.empty() && out_.back() == p) return;
    if (out_.size() >= kMaxPolylinePoints) {
      throw Error(ErrorKind::InvalidRequest, "max_chord_error",
                  "flatten: more than " + std::to_string(kMaxPolylinePoints) +
                      " points; max_chord_error is too small for this path");
    }
    out_.push_back(p);
  }

 private:
  Polyline& out_;
};

// Adaptive de Casteljau subdivision. The curve lies in the convex hull of its control points, and
// the distance to the chord is convex, so the larger control-point distance bounds the chord error
// of the piece rigorously.
void flatten_cubic(const CubicSegment& c, double tol, PolylineBuilder& out) {
  struct Piece {
    CubicSegment c;
    int depth;
  };
  std::vector<Piece> stack{{c, 0}};
  while (!stack.empty()) {
    const Piece piece = stack.back();
    stack.pop_back();
    const CubicSegment& q = piece.c;
    const double err =
        std::max(distance_to_segment(q.p1, q.p0, q.p3), distance_to_segment(q.p2, q.p0, q.p3));
    if (err <= tol || piece.depth >= kMaxSubdivisionDepth) {
      out.add(q.p3);
      continue;
    }
    const Vector2d p01 = 0.5 * (q.p0 + q.p1);
    const Vector2d p12 = 0.5 * (q.p1 + q.p2);
    const Vector2d p23 = 0.5 * (q.p2 + q.p3);
    const Vector2d p012 = 0.5 * (p01 + p12);
    const Vector2d p123 = 0.5 * (p12 + p23);
    const Vector2d mid = 0.5 * (p012 + p123);
    // Right half first so that the left half is emitted first.
    stack.push_back({{mid, p123, p23, q.p3}, piece.depth + 1});
    stack.push_back({{q.p0, p01, p012, mid}, piece.depth + 1});
  }
}

void check_polyline(std::span<const Vector2d> polyline, const char* who) {
  if (polyline.empty())
    throw Error(ErrorKind::InvalidRequest, "polyline", std::string(who) + ": empty polyline");
}

// Cumulative arc length at each vertex.
std::vector<double> cumulative_lengths(std::span<const Vector2d> polyline) {
  std::vector<double> s(polyline.size(), 0.0);
  for (std::size_t i = 1; i < polyline.size(); ++i) {
    s[i] = s[i - 1] + (polyline[i] - polyline[i - 1]).norm();
  }
  return s;
}

// Points at increasing arc lengths `targets` (each in [0, total]), walking the polyline once.
Polyline points_at(std::span<const Vector2d> polyline, const std::vector<double>& s,
                   const std::vector<double>& targets) {
  Polyline out;
  out.reserve(targets.size());
  std::size_t i = 0;
  for (double target : targets) {
    while (i + 2 < polyline.size() && s[i + 1] < target) ++i;
    if (polyline.size() == 1) {
      out.push_back(polyline[0]);
      continue;
    }
    const double len = s[i + 1] - s[i];
    const double u = len > 0.0 ? std::clamp((target - s[i]) / len, 0.0, 1.0) : 0.0;
    out.push_back(polyline[i] + u * (polyline[i + 1] - polyline[i]));
  }
  return out;
}

}  // namespace

Vector2d evaluate(const Segment& segment, double t) {
  return std::visit(
      [t](const auto& s) -> Vector2d {
        if constexpr (std::is_same_v<std::decay_t<decltype(s)>, LineSegment>) {
          return s.p0 + t * (s.p1 - s.p0);
        } else {
          const double u = 1.0 - t;
          return u * u * u * s.p0 + 3.0 * u * u * t * s.p1 + 3.0 * u * t * t * s.p2 +
                 t * t * t * s.p3;
        }
      },
      segment);
}

Vector2d start_point(const Segment& segment) {
  return std::visit([](const auto& s) -> Vector2d { return s.p0; }, segment);
}

Vector2d end_point(const Segment& segment) {
  return std::visit(
      [](const auto& s) -> Vector2d {
        if constexpr (std::is_same_v<std::decay_t<decltype(s)>, LineSegment>) {
          return s.p1;
        } else {
          return s.p3;
        }
      },
      segment);
}

Segment transformed(const Segment& segment, const Eigen::Affine2d& transform) {
  return std::visit(
      [&transform](const auto& s) -> Segment {
        if constexpr (std::is_same_v<std::decay_t<decltype(s)>, LineSegment>) {
          return LineSegment{transform * s.p0, transform * s.p1};
        } else {
          return CubicSegment{transform * s.p0, transform * s.p1, transform * s.p2,
                              transform * s.p3};
        }
      },
      segment);
}

Polyline flatten(std::span<const Segment> segments, double max_chord_error) {
  if (!std::isfinite(max_chord_error) || max_chord_error <= 0.0) {
    throw Error(
        ErrorKind::InvalidRequest, "max_chord_error",
        "flatten: max_chord_error must be finite and > 0, got " + std::to_string(max_chord_error));
  }
  Polyline out;
  PolylineBuilder builder(out);
  for (const Segment& segment : segments) {
    if (!all_finite(segment)) {
      throw Error(ErrorKind::InvalidRequest, "segments",
                  "flatten: segment with a non-finite point");
    }
    builder.add(start_point(segment));
    if (const auto* line = std::get_if<LineSegment>(&segment)) {
      builder.add(line->p1);
    } else {
      flatten_cubic(std::get<CubicSegment>(segment), max_chord_error, builder);
    }
  }
  return out;
}

double arc_length(std::span<const Vector2d> polyline) {
  double total = 0.0;
  for (std::size_t i = 1; i < polyline.size(); ++i) total += (polyline[i] - polyline[i - 1]).norm();
  return total;
}

Polyline resample_count(std::span<const Vector2d> polyline, std::size_t count) {
  check_polyline(polyline, "resample_count");
  if (count < 2) {
    throw Error(ErrorKind::InvalidRequest, "count",
                "resample_count: count must be >= 2, got " + std::to_string(count));
  }
  const std::vector<double> s = cumulative_lengths(polyline);
  const double total = s.back();
  std::vector<double> targets(count);
  for (std::size_t k = 0; k < count; ++k) {
    targets[k] = total * static_cast<double>(k) / static_cast<double>(count - 1);
  }
  Polyline out = points_at(polyline, s, targets);
  // Exact ends: interpolation at the last target must not leave rounding error at the end point.
  out.front() = polyline.front();
  out.back() = polyline.back();
  return out;
}

Polyline resample_spacing(std::span<const Vector2d> polyline, double spacing) {
  check_polyline(polyline, "resample_spacing");
  if (!std::isfinite(spacing) || spacing <= 0.0) {
    throw Error(ErrorKind::InvalidRequest, "spacing",
                "resample_spacing: spacing must be finite and > 0, got " + std::to_string(spacing));
  }
  const std::vector<double> s = cumulative_lengths(polyline);
  const double total = s.back();
  const double intervals = std::floor(total / spacing);
  if (!(intervals < static_cast<double>(kMaxPolylinePoints))) {
    throw Error(ErrorKind::InvalidRequest, "spacing",
                "resample_spacing: spacing " + std::to_string(spacing) + " gives more than " +
                    std::to_string(kMaxPolylinePoints) + " points over length " +
                    std::to_string(total));
  }
  std::vector<double> targets;
  targets.reserve(static_cast<std::size_t>(intervals) + 2);
  for (std::size_t k = 0; k <= static_cast<std::size_t>(intervals); ++k) {
    targets.push_back(spacing * static_cast<double>(k));
  }
  if (total - targets.back() > 1e-9 * spacing) targets.push_back(total);
  Polyline out = points_at(polyline, s, targets);
  out.back() = polyline.back();
  out.front() = polyline.front();
  return out;
}

}  // namespace armop::planner
