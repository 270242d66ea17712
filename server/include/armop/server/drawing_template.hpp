#pragma once
// `armop template` as a library call: an Inkscape drawing template of a scene's workspace. The
// operator draws one path into its "draw here" layer and hands the file to `armop plan --svg`.
//
// Coordinates: the template uses the scene's drawing mapping (world = origin + s·(x, −y), s =
// drawing.scale or 1 mm per user unit), so every stroke is followed where it was drawn. With the
// default mapping the user units are world millimetres: SVG (x, y) is world (x mm, −y mm). The
// page's width/height are the viewBox size in mm.
//
// Layers, bottom to top: camera snapshot (if any), grid, workspace, joint limits, obstacles, arm,
// notes, and "draw here". All but "draw here" are locked and marked
// armop:role="template" (planner::kArmopNamespace), so the importer ignores them.
#include <Eigen/Geometry>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/model/types.hpp"
#include "armop/model/workspace.hpp"  // the geometry drawn here (joint_limit_boundary, ...)
#include "armop/server/scene.hpp"

namespace armop {

/// A request that cannot be carried out with this scene (a snapshot without a homography):
/// Infeasible, field "snapshot".
class TemplateError : public Error {
 public:
  explicit TemplateError(const std::string& message)
      : Error(ErrorKind::Infeasible, "snapshot", message) {}
};

/// A closed polygon in the arm's plane [m], vertices in order (the closing edge is implied).
using PlanePolygon = std::vector<Vec2>;

struct TemplateRequest {
  /// Camera image file contents (PNG, JPEG, ...), rectified to the arm's plane through the scene's
  /// camera.plane_homography and placed as the bottom layer.
  std::optional<std::string> snapshot;
  std::string snapshot_name;  ///< for messages
  /// Extra obstacle cross-sections with the arm's plane [m], each at least 3 finite vertices. The
  /// scene's own obstacles are always drawn: their cross-sections with the slab the arm sweeps
  /// (planner::slab_cross_section, |z| <= ArmCollisionGeometry::slab_half_thickness()).
  std::vector<PlanePolygon> obstacles;
  double grid_step = 0.05;           ///< grid spacing [m]; labels every second line
  double snapshot_resolution = 1e3;  ///< rectified snapshot pixels per world metre
};

/// One scene obstacle's cross-section with the slab the arm sweeps (|z| <=
/// ArmCollisionGeometry::slab_half_thickness()): planner::slab_cross_section of its surface, one
/// convex polygon per triangle reaching into the slab [m]. Empty when it stays out of the slab.
struct ObstacleSection {
  std::string name;
  std::vector<PlanePolygon> polygons;
};

/// The scene's obstacles' cross-sections in scene order (none without obstacles): what the
/// template's obstacles layer and /api/scene draw.
[[nodiscard]] std::vector<ObstacleSection> scene_obstacle_sections(const Scene& scene);

/// World rectangle the template covers [m]: workspace_bounds (the base and the disc of reach
/// around the shoulder) plus one grid step, rounded outwards to whole grid steps. Throws
/// Error{InvalidRequest, "grid_step"} unless grid_step is finite and > 0.
[[nodiscard]] Eigen::AlignedBox2d template_world_rect(const Scene& scene, double grid_step);

/// Throws TemplateError unless the scene can rectify a snapshot (camera.plane_homography), so a
/// front end can say so before it reads the image.
void check_snapshot_support(const Scene& scene);

/// The template as SVG text (UTF-8). Throws armop::Error: TemplateError (snapshot without
/// camera.plane_homography in the scene), InvalidInput on "snapshot" (an image that cannot be
/// decoded; the message starts with snapshot_name), InvalidRequest on "obstacles", "grid_step" or
/// "snapshot_resolution".
[[nodiscard]] std::string drawing_template_svg(const Scene& scene, const TemplateRequest& request);

}  // namespace armop
