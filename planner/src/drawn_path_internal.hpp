#pragma once
// Shared by trajectory_planner.cpp and the drawn-path pieces; not part of the public API.
#include <algorithm>
#include <cstddef>
#include <string>
#include <vector>

#include "armop/model/kinematics.hpp"
#include "armop/planner/blended_path.hpp"
#include "armop/planner/joint_spline.hpp"
#include "armop/planner/path_geometry.hpp"
#include "armop/planner/path_parameterization.hpp"
#include "armop/planner/trajectory_planner.hpp"

namespace armop::planner::detail {

/// The drawing flattened for checks: vertices and their arc lengths.
struct DensePath {
  Polyline points;
  std::vector<double> s;  ///< cumulative arc length at each vertex [m]
  [[nodiscard]] double length() const { return s.back(); }
};

/// The two sides of the Hausdorff distance between the executed tool path and the drawing.
struct Deviation {
  double executed = 0.0;  ///< max over the executed path of its distance to the drawing [m]
  double drawing = 0.0;   ///< max over the drawing of its distance to the executed path [m]
  Vec2 executed_at = Vec2::Zero();  ///< executed point where `executed` is reached [m]
  Vec2 drawing_at = Vec2::Zero();   ///< drawing point where `drawing` is reached [m]
  [[nodiscard]] double max() const { return std::max(executed, drawing); }
};

/// Both sides, checked densely: the executed path sampled in time so that the tool moves at most
/// `tolerance` / 8 between samples, the drawing at every vertex and every `tolerance` / 8 along
/// its chords. `knot_source_s` holds, for each of the spline's waypoints, the arc length along
/// the drawing it corresponds to (nondecreasing): a point is only compared with the part of the
/// other path near the same place (a margin of one knot interval and 5 tolerances each side),
/// which keeps the check linear in the length and keeps a drawing that crosses itself honest.
[[nodiscard]] Deviation two_sided_deviation(const RobotParams& model, const JointSpline& spline,
                                            const DensePath& drawing,
                                            const std::vector<double>& knot_source_s,
                                            double tolerance);

/// IK of one tool point [m] on the options' branch, alpha shifted by 2 pi to continue `previous`
/// (null for the first point), joint limits and singularity checked. Throws PlanningError on
/// "svg" whose message starts with `where` ("path point 3 of 20", "the drawn path").
[[nodiscard]] Vec2 ik_on_branch(const RobotParams& model, const Vec2& point, const Vec2* previous,
                                const DrawnPathOptions& options, const std::string& where);

/// IK along the blended path at the grid's arc lengths, on one branch with continuous angles,
/// joint limits and singularity checked (PlanningError on "svg" naming the tool position), and
/// the derivatives q' = J^-1 p', q'' = J^-1 (p'' - (dJ/ds) q') of the exact geometry.
[[nodiscard]] JointPathSamples joint_path_along(const RobotParams& model, const BlendedPath& path,
                                                const std::vector<double>& grid,
                                                const DrawnPathOptions& options);

/// Grid indices of the path's sharp points (where it must rest).
[[nodiscard]] std::vector<std::size_t> rest_indices(const BlendedPath& path,
                                                    const std::vector<double>& grid);

}  // namespace armop::planner::detail
