#include "armop/server/planning.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "armop/model/error.hpp"
#include "armop/planner/svg.hpp"

namespace armop {

void validate_plan_request(const PlanRequest& req) {
  const auto bad = [](const char* field, const std::string& message) {
    throw Error(ErrorKind::InvalidRequest, field, message);
  };
  const bool drawn = req.svg.has_value();
  const bool p2p = req.from.has_value() || req.to.has_value();
  if (drawn && p2p) bad("svg", "give either a drawing or a start and a goal, not both");
  if (!drawn && !p2p) bad("svg", "give either a drawing or a start and a goal");
  if (p2p) {
    if (!req.from) bad("from", "a point-to-point move needs a start as well as a goal");
    if (!req.to) bad("to", "a point-to-point move needs a goal as well as a start");
    constexpr const char* kDrawnOnly = "applies to drawn paths only, not to a point-to-point move";
    if (req.points) bad("points", kDrawnOnly);
    if (!req.path_id.empty()) bad("path_id", kDrawnOnly);
    if (req.path_index) bad("path_index", kDrawnOnly);
    if (req.svg_origin) bad("svg_origin", kDrawnOnly);
    if (req.svg_scale) bad("svg_scale", kDrawnOnly);
  }
  if (req.path_index && !req.path_id.empty()) {
    bad("path_index", "choose the path by its id or label or by its position, not both");
  }
  if (req.path_index && *req.path_index == 0) {
    bad("path_index", "path positions count from 1, got 0");
  }
  if (req.auto_plan) {
    if (drawn) bad("svg", "an automatic plan goes from a start to a goal, not along a drawing");
  } else {
    constexpr const char* kAutoOnly = "applies to automatic plans (--auto) only";
    if (!req.planner.empty()) bad("planner", kAutoOnly);
    if (req.planning_time) bad("time", kAutoOnly);
    if (req.seed) bad("seed", kAutoOnly);
  }
  if (!req.planner.empty()) (void)planner::planner_from_string(req.planner);
  if (req.planning_time && !(*req.planning_time > 0.0 && *req.planning_time <= 600.0)) {
    bad("time", "the planning time must be > 0 and <= 600 s");
  }
  if (req.duration && req.time_scale != 1.0) {
    bad("duration", "a duration and a time scale exclude each other; give one");
  }
}

namespace {

planner::TimingOptions timing_of(const Scene& scene, const PlanRequest& req) {
  planner::TimingOptions timing;
  timing.dt = req.dt.value_or(scene.control.dt);
  timing.time_scale = req.time_scale;
  timing.duration = req.duration;
  timing.current_headroom = scene.planning.current_headroom;
  return timing;
}

}  // namespace

void check_collisions(const Scene& scene, const planner::PlannedTrajectory& planned, bool drawn) {
  if (!scene.collision) return;
  const Vec2 qd_bound(std::max(planned.report.qd_ratio[0], 1e-9) * scene.robot.qd_max[0],
                      std::max(planned.report.qd_ratio[1], 1e-9) * scene.robot.qd_max[1]);
  const planner::TrajectoryClearance c =
      planner::check_trajectory(*scene.collision, planned.spline, qd_bound);
  if (c.clean) return;
  char t[64];
  std::snprintf(t, sizeof t, "%.3f", c.t_first);
  throw planner::PlanningError(
      std::string(drawn ? "the drawing's executed trajectory" : "the direct move") +
          " collides: first contact at t = " + t + " s, " + scene.collision->describe(c.first) +
          (drawn ? "; draw around the obstacle" : "; plan around it with --auto"),
      "trajectory");
}

planner::AutoPlannedTrajectory plan_auto(const Scene& scene, const PlanRequest& req) {
  validate_plan_request(req);
  if (!req.auto_plan) throw Error(ErrorKind::InvalidRequest, "auto", "not an automatic plan");
  planner::AutoPlanOptions opt;
  if (!req.planner.empty()) opt.planner = planner::planner_from_string(req.planner);
  opt.time_limit = req.planning_time.value_or(opt.time_limit);
  opt.seed = req.seed.value_or(opt.seed);
  const Elbow elbow = req.elbow.value_or(scene.robot.elbow);
  const planner::CollisionWorld empty(scene.robot, scene.arm_collision, {});
  const planner::CollisionWorld& world = scene.collision ? *scene.collision : empty;
  return planner::plan_around_obstacles(world, *req.from, *req.to, elbow, timing_of(scene, req),
                                        opt, req.progress);
}

std::string auto_plan_summary(const Scene& scene, const planner::AutoPlannedTrajectory& planned) {
  const planner::AutoPlanReport& r = planned.report;
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "Auto plan (%s, seed-reproducible): planning %.1f ms, %.1f ms in all; %zu path "
                "vertices, %zu timed waypoints after %d re-check round%s; goal elbow %s.",
                planner::to_string(r.planner), r.planning_time * 1e3, r.total_time * 1e3,
                r.path_vertices, r.waypoints, r.recheck_rounds, r.recheck_rounds == 1 ? "" : "s",
                r.goal_elbow ? to_string(*r.goal_elbow) : "-");
  std::string out = buf;
  if (scene.collision && std::isfinite(r.clearance.min_distance)) {
    const planner::Clearance& c = r.clearance.at_min;
    std::snprintf(buf, sizeof buf,
                  " Minimum clearance %.1f mm (margin %.1f mm) at t = %.3f s: %s near '%s' at "
                  "(%.1f, %.1f, %.1f) mm.",
                  r.clearance.min_distance * 1e3, scene.arm_collision.margin * 1e3, r.clearance.t_min,
                  planner::to_string(c.part), scene.collision->obstacles()[c.obstacle].spec.name.c_str(),
                  c.obstacle_point.x() * 1e3, c.obstacle_point.y() * 1e3,
                  c.obstacle_point.z() * 1e3);
    out += buf;
  } else {
    out += " No obstacles in the scene.";
  }
  return plan_summary(planned.planned, false) + "\n" + out;
}

planner::PlannedTrajectory plan(const Scene& scene, const PlanRequest& req) {
  validate_plan_request(req);
  if (req.auto_plan) return plan_auto(scene, req).planned;
  const bool p2p = !req.svg.has_value();
  const planner::TimingOptions timing = timing_of(scene, req);
  const Elbow elbow = req.elbow.value_or(scene.robot.elbow);
  if (p2p) {
    planner::PlannedTrajectory planned =
        planner::plan_point_to_point(scene.robot, *req.from, *req.to, elbow, timing, req.progress);
    check_collisions(scene, planned, false);
    return planned;
  }

  planner::DrawingMapping mapping;
  mapping.origin = req.svg_origin.value_or(scene.drawing.origin);
  mapping.scale = req.svg_scale ? req.svg_scale : scene.drawing.scale;
  std::vector<planner::Segment> segments;
  const auto named = [&](const std::string& message) {
    return req.svg_name.empty() ? message : req.svg_name + ": " + message;
  };
  try {
    if (req.path_index) {
      const planner::SvgDocument doc = planner::parse_svg(*req.svg, mapping);
      const std::size_t n = doc.paths.size();
      if (*req.path_index > n) {
        throw Error(ErrorKind::InvalidRequest, "path_index",
                    named("the drawing has " + std::to_string(n) + (n == 1 ? " path" : " paths") +
                          "; there is no path number " + std::to_string(*req.path_index)));
      }
      segments = planner::single_subpath_segments(doc.paths[*req.path_index - 1]);
    } else {
      segments = planner::import_svg_path(*req.svg, req.path_id, mapping);
    }
  } catch (const planner::SvgError& e) {
    if (req.svg_name.empty()) throw;
    throw Error(e.kind(), e.field(), named(e.what()));
  }
  planner::DrawnPathOptions path;
  path.elbow = elbow;
  path.tolerance = req.tolerance.value_or(scene.planning.tolerance);
  path.min_sin_beta = scene.planning.min_sin_beta;
  path.points = req.points;
  planner::PlannedTrajectory planned =
      planner::plan_drawn_path(scene.robot, segments, path, timing, req.progress);
  check_collisions(scene, planned, true);
  return planned;
}

std::string plan_summary(const planner::PlannedTrajectory& planned, bool drawn) {
  const planner::TrajectoryReport& r = planned.report;
  char buf[1024];
  std::string out;
  const auto add = [&](const char* fmt, auto... args) {
    std::snprintf(buf, sizeof buf, fmt, args...);
    out += buf;
  };
  add("Planned %.2f s", r.duration);
  if (r.bound > 0.0) add(", bound %.2f s, %.2f\u00d7", r.bound, r.bound_ratio());
  add(" (%zu samples every %.0f ms, %s timing) through %s = %zu %s", r.samples,
      planned.trajectory.dt * 1e3, planner::to_string(r.method),
      r.method == planner::TimingMethod::kNearOptimal ? "K" : "L", r.waypoints,
      r.method == planner::TimingMethod::kNearOptimal ? "spline knots"
      : drawn                                          ? "path points"
                                                       : "joint waypoints");
  if (drawn) {
    const bool drawn_side = r.drawing_deviation > r.executed_deviation;
    add(" along %.1f mm of drawing, max deviation %.3f mm both ways (worst: %s at %s; the "
        "other way %.3f mm)",
        r.path_length * 1e3, r.max_path_deviation * 1e3,
        drawn_side ? "a drawn point from the executed path" : "an executed point from the drawing",
        format_point_mm(r.worst_deviation_at).c_str(),
        (drawn_side ? r.executed_deviation : r.drawing_deviation) * 1e3);
  }
  add(". Limits used: |qd|/qd_max %.2f, %.2f; |qdd|/qdd_max %.2f, %.2f; |u_ff|/u_max %.2f, %.2f "
      "(headroom %.2f)",
      r.qd_ratio[0], r.qd_ratio[1], r.qdd_ratio[0], r.qdd_ratio[1], r.u_ratio[0], r.u_ratio[1],
      r.current_headroom);
  if (r.samples_over_current_limit > 0) {
    add(" (WARNING: %zu samples need more than the current limit)", r.samples_over_current_limit);
  }
  out += ". " + planner::describe_active_limits(r) + ".";
  add(" Min |det J| %.4f m^2.", r.min_manipulability);
  return out;
}

}  // namespace armop
