#pragma once
// Planar path geometry: line and cubic Bézier segments, flattening to a polyline with a chord-error
// bound, polyline arc length and arc-length resampling.
//
// Units are whatever the caller's points are in; the planner uses world metres. Every function here
// allocates its result and may throw Error{InvalidRequest} on bad arguments (setup-time code, not
// for the control loop).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <span>
#include <variant>
#include <vector>

namespace armop::planner {

/// Straight segment from p0 to p1.
struct LineSegment {
  Eigen::Vector2d p0;
  Eigen::Vector2d p1;
};

/// Cubic Bézier segment: p0 and p3 are the end points, p1 and p2 the control points.
struct CubicSegment {
  Eigen::Vector2d p0;
  Eigen::Vector2d p1;
  Eigen::Vector2d p2;
  Eigen::Vector2d p3;
};

using Segment = std::variant<LineSegment, CubicSegment>;

/// Point of `segment` at curve parameter t in [0, 1] (not arc length).
[[nodiscard]] Eigen::Vector2d evaluate(const Segment& segment, double t);
[[nodiscard]] Eigen::Vector2d start_point(const Segment& segment);
[[nodiscard]] Eigen::Vector2d end_point(const Segment& segment);

/// The segment mapped by an affine transform. Exact: lines and Béziers are affinely invariant.
[[nodiscard]] Segment transformed(const Segment& segment, const Eigen::Affine2d& transform);

using Polyline = std::vector<Eigen::Vector2d>;

/// Polyline through the segments, in order. The first point is the start of the first segment and
/// the last one the end of the last segment; every vertex lies on the path, and every point of the
/// path lies within `max_chord_error` of the polyline (the chord of the piece it belongs to).
/// Consecutive duplicate points are dropped. A segment that does not start where the previous one
/// ended is joined to it by a straight chord (callers pass one subpath, so this does not happen).
/// Throws Error{InvalidRequest} if max_chord_error is not finite and > 0, a point is not finite, or
/// the polyline would exceed 2·10⁶ points (a tolerance far too small for the path).
[[nodiscard]] Polyline flatten(std::span<const Segment> segments, double max_chord_error);

/// Sum of the chord lengths of the polyline (0 for fewer than two points).
[[nodiscard]] double arc_length(std::span<const Eigen::Vector2d> polyline);

/// `count` points equally spaced along the arc length of the polyline, the first and last being the
/// polyline's ends. A polyline of zero length gives `count` copies of its point.
/// Throws Error{InvalidRequest} if the polyline is empty or count < 2.
[[nodiscard]] Polyline resample_count(std::span<const Eigen::Vector2d> polyline, std::size_t count);

/// Points at arc lengths 0, spacing, 2·spacing, ... along the polyline, and then its end point
/// unless the last of those already lies within 1e-9·spacing of it. Only the final interval may be
/// shorter than `spacing`. Throws Error{InvalidRequest} if the polyline is empty, spacing is not
/// finite and > 0, or the result would exceed 2·10⁶ points.
[[nodiscard]] Polyline resample_spacing(std::span<const Eigen::Vector2d> polyline, double spacing);

}  // namespace armop::planner
