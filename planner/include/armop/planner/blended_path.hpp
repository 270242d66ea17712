#pragma once
// A tangent-continuous tool path from a polyline: every vertex is replaced by the circular arc
// tangent to both of its legs that passes at most `max_deviation` from the vertex (and uses at
// most half of either leg, so neighbouring arcs never overlap).
//
// For a vertex that turns the path by phi, the arc of radius r touches the legs at
// d = r tan(phi / 2) from the vertex and passes r (1 / cos(phi / 2) - 1) from it; the arc and the
// two legs are within that distance of each other both ways, so the blended path stays within
// `max_deviation` of the polyline (two-sided). On a finely flattened smooth curve the half-leg bound
// wins and the arcs reproduce the curve's own curvature; at a drawn corner the deviation bound wins
// and the corner is rounded as little as the tolerance allows. A vertex marked as a stop (or one
// that reverses the path) is kept as a sharp point: the arm has to come to rest there.
//
// Units are the polyline's (the planner uses world metres). Allocation: the constructor and
// grid() allocate; evaluation does not.
#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "armop/planner/path_geometry.hpp"

namespace armop::planner {

/// Position, unit tangent and curvature vector (d2 p / ds2) at one arc length.
struct PathPoint {
  Eigen::Vector2d p = Eigen::Vector2d::Zero();
  Eigen::Vector2d tangent = Eigen::Vector2d::UnitX();
  Eigen::Vector2d curvature = Eigen::Vector2d::Zero();
};

class BlendedPath {
 public:
  /// `polyline`: >= 2 points, no consecutive duplicates (as flatten() gives). `max_deviation` >= 0
  /// (0 keeps every vertex sharp). `stops`: indices of vertices to keep sharp whatever the
  /// deviation allows. `max_reach` (empty, or one entry per vertex, >= 0): how far from vertex k
  /// its arc may start on either leg; every point of that arc lies in the triangle of the vertex
  /// and the two tangent points, so within max_reach[k] of the vertex (0 keeps it sharp). A motion
  /// planner sizes it by the clearance there. Throws Error{InvalidRequest} on bad input.
  BlendedPath(const Polyline& polyline, double max_deviation,
              const std::vector<std::size_t>& stops = {},
              const std::vector<double>& max_reach = {});

  /// One rounded vertex: its index in the polyline and where its arc lies on the blended path.
  struct Blend {
    std::size_t vertex = 0;
    double s0 = 0.0;  ///< arc start (arc length along the blended path)
    double s1 = 0.0;  ///< arc end
    double reach = 0.0;  ///< distance of the tangent points from the vertex
  };
  /// The arcs, in path order.
  [[nodiscard]] const std::vector<Blend>& blends() const { return blends_; }

  /// Total arc length of the blended path.
  [[nodiscard]] double length() const { return starts_.back(); }
  /// Point at arc length s, clamped to [0, length()]. At a sharp vertex the tangent is the
  /// outgoing one.
  [[nodiscard]] PathPoint evaluate(double s) const;
  /// Arc length along the original polyline of the point at s (piecewise linear in s): lets a
  /// check compare the blended path with the polyline locally.
  [[nodiscard]] double source_arc_length(double s) const;
  /// Arc lengths of the sharp vertices (where the path must stop), increasing.
  [[nodiscard]] const std::vector<double>& sharp_points() const { return sharp_; }

  /// A grid over [0, length()]: steps of at most `max_step`, every line in at least two pieces
  /// (so sharp points never neighbour each other), every arc in pieces of at most `max_turn`
  /// radians unless that makes them shorter than max_step / 20, and every primitive boundary and
  /// sharp point on the grid.
  [[nodiscard]] std::vector<double> grid(double max_step, double max_turn) const;

 private:
  struct Primitive {
    Eigen::Vector2d a = Eigen::Vector2d::Zero();  ///< line start, or arc centre
    Eigen::Vector2d dir = Eigen::Vector2d::UnitX();  ///< line direction, or arc start radius dir
    double radius = 0.0;  ///< 0 for a line
    double turn = 0.0;    ///< signed total turn of an arc [rad] (counter-clockwise > 0)
    double source_start = 0.0;
    double source_end = 0.0;
  };
  std::vector<Primitive> primitives_;
  std::vector<double> starts_;  ///< arc length at each primitive's start, plus the total
  std::vector<double> sharp_;
  std::vector<Blend> blends_;
};

/// Polyline vertices of `flatten(segments, ...)` output where the drawing has a corner: the
/// joints of consecutive segments whose tangents differ by more than `min_angle` [rad]. Vertices
/// are matched by position, so `polyline` must be the flattening of exactly these segments.
[[nodiscard]] std::vector<std::size_t> corner_vertices(const std::vector<Segment>& segments,
                                                       const Polyline& polyline,
                                                       double min_angle = 1e-3);

}  // namespace armop::planner
