#pragma once
// `armop plan` as a library call: a drawing or two end points plus a scene in, a planned
// trajectory and its report out. The CLI and (later) the HTTP API are thin fronts over this.
#include <cstdint>
#include <optional>
#include <string>

#include "armop/planner/motion_planner.hpp"
#include "armop/planner/trajectory_planner.hpp"
#include "armop/server/scene.hpp"

namespace armop {

struct PlanRequest {
  // Exactly one source: an SVG document (text) or a point-to-point move.
  std::optional<std::string> svg;  ///< SVG file contents
  std::string svg_name;            ///< for messages
  std::string path_id;             ///< id or inkscape:label; empty = the only path
  /// The drawable element by its 1-based position in document order (planner::parse_svg's
  /// `paths`): the way to choose an element that has neither id nor label. Excludes path_id.
  std::optional<std::size_t> path_index;
  std::optional<Vec2> from, to;  ///< tool positions [m]
  std::optional<Elbow> elbow;    ///< default: the scene's
  std::optional<std::size_t> points;
  std::optional<Vec2> svg_origin;   ///< overrides drawing.origin [m]
  std::optional<double> svg_scale;  ///< overrides drawing.scale [m per user unit]
  std::optional<double> tolerance;  ///< overrides planning.tolerance [m]
  std::optional<double> duration;   ///< [s]
  double time_scale = 1.0;
  std::optional<double> dt;  ///< overrides control.dt [s]
  /// Plan around the scene's obstacles (OMPL) from `from` to `to` instead of the direct move.
  bool auto_plan = false;
  std::string planner;                  ///< auto: rrtconnect (default), rrtstar, bitstar, prm, kpiece
  std::optional<double> planning_time;  ///< auto: OMPL time budget [s] (default 1)
  std::optional<std::uint32_t> seed;    ///< auto: random seed (default 1)
  /// Progress reports and cancellation, passed to the planner as they are (see
  /// planner::PlanProgress: the callback runs on the thread that calls plan()). Not owned; null
  /// for none. Never part of the request's meaning: the plan is the same with or without it.
  const planner::PlanProgress* progress = nullptr;
};

/// Throws Error{InvalidRequest} naming the field ("svg", "from", "to", "points", "path_id",
/// "path_index", "svg_origin", "svg_scale", "duration") if the request's options contradict each
/// other or path_index is 0; cheap, so a front end can check before it reads any file.
void validate_plan_request(const PlanRequest& request);

/// Throws armop::Error: InvalidRequest as validate_plan_request does, and whatever importing the
/// drawing (planner::SvgError's kinds; the message then starts with svg_name) or planning it
/// (planner::PlanningError, the timing options' Error) finds, each with its field; InvalidRequest
/// on "path_index" when the drawing has fewer paths than it; Cancelled when request.progress's stop
/// was requested.
planner::PlannedTrajectory plan(const Scene& scene, const PlanRequest& request);

/// `armop plan --auto`: around the scene's obstacles (planner::plan_around_obstacles) with the
/// request's from, to, elbow, planner, planning_time, seed, dt, time_scale and duration. Throws
/// as plan() does, and PlanningError naming "from", "to" or "time" (see motion_planner.hpp).
/// Without obstacles in the scene it plans in free space.
planner::AutoPlannedTrajectory plan_auto(const Scene& scene, const PlanRequest& request);

/// The auto plan's paragraph: plan_summary plus planner, planning time, waypoints, the minimum
/// clearance and where it is reached.
std::string auto_plan_summary(const Scene& scene, const planner::AutoPlannedTrajectory& planned);

/// Throws PlanningError (field "trajectory") naming the first contact when `planned` comes closer
/// to one of the scene's obstacles than the margin (checked densely); nothing without obstacles.
void check_collisions(const Scene& scene, const planner::PlannedTrajectory& planned, bool drawn);

/// One paragraph for the operator: duration, L, deviation, limit ratios, singularity margin.
std::string plan_summary(const planner::PlannedTrajectory& planned, bool drawn);

}  // namespace armop
