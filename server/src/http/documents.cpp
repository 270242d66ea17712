// The API's documents from the services' typed results (see documents.hpp).
#include "documents.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>

#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/workspace.hpp"
#include "armop/server/drawing_template.hpp"
#include "armop/server/planning.hpp"

namespace armop::http {
namespace {

using control::RunLogRow;
using nlohmann::json;

json vec2_json(const Vec2& v) { return json::array({v[0], v[1]}); }
json point3_json(const Eigen::Vector3d& p) { return json::array({p.x(), p.y(), p.z()}); }

json parsed(const std::string& text, json otherwise) {
  json j = json::parse(text.empty() ? "null" : text, nullptr, /*allow_exceptions=*/false);
  return j.is_discarded() || j.is_null() ? otherwise : j;
}

json metrics_json(const control::RunSummary& s) {
  return json{
      {"steps", s.steps},
      {"max_e_ee", s.max_e_ee},
      {"rms_e_ee", s.rms_e_ee},
      {"max_e_ee_true", s.max_e_ee_true},
      {"rms_e_ee_true", s.rms_e_ee_true},
      {"max_abs_u", s.max_abs_u},
      {"constrained_steps", s.constrained_steps},
      {"fallback_steps", s.fallback_steps},
      {"solve_time_median", s.solve_time_median},
      {"solve_time_p99", s.solve_time_p99},
      {"solve_time_max", s.solve_time_max},
      {"iterations_mean", s.iterations_mean},
      {"iterations_max", s.iterations_max},
      {"disturbance", s.disturbance_estimated
                          ? json{{"final", {s.disturbance_final[0], s.disturbance_final[1]}},
                                 {"mean", {s.disturbance_mean[0], s.disturbance_mean[1]}},
                                 {"max_abs", {s.disturbance_max_abs[0], s.disturbance_max_abs[1]}}}
                          : json(nullptr)}};
}

json camera_stats_json(const control::CameraFeedbackStats& c) {
  return json{{"frames", c.frames},
              {"lost", c.lost},
              {"held", c.held},
              {"frames_on_loop_thread", c.loop_thread_frames},
              {"encoder_samples", c.encoder_samples},
              {"last_lost_reason", std::string(c.last_lost_reason)},
              {"max_abs_deviation", vec2_json(c.max_abs_deviation)},
              {"max_abs_camera_error", vec2_json(c.max_abs_camera_error)},
              {"max_frame_age", c.max_frame_age},
              {"offset", vec2_json(c.offset)},
              {"offset_updates", c.offset_updates},
              {"offset_rejected", c.offset_rejected}};
}

// The run-log CSV columns, for the live stream and GET .../samples.
json sample_columns() {
  json cols = json::array();
  const std::string header = control::run_log_csv_header();
  std::size_t start = 0;
  while (start <= header.size()) {
    const std::size_t comma = header.find(',', start);
    cols.push_back(
        header.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return cols;
}

json sample_row(const RunLogRow& r) {
  return json::array({r.t,
                      r.q_des[0],
                      r.q_des[1],
                      r.qd_des[0],
                      r.qd_des[1],
                      r.q[0],
                      r.q[1],
                      r.qd[0],
                      r.qd[1],
                      r.u[0],
                      r.u[1],
                      r.u_ff[0],
                      r.u_ff[1],
                      r.e_ee,
                      r.q_true[0],
                      r.q_true[1],
                      r.e_ee_true,
                      r.iterations,
                      r.solve_time * 1e6,
                      control::to_string(r.status),
                      r.constrained ? 1 : 0,
                      static_cast<int>(r.qp_status),
                      control::to_string(r.phase),
                      r.k,
                      r.lateness * 1e6,
                      r.t_estimate * 1e6,
                      r.t_build * 1e6,
                      r.t_solve * 1e6,
                      r.t_io * 1e6,
                      control::qp_outcome(r)});
}

json plan_result_json(const planner::PlannedTrajectory& planned, const Scene& scene, bool drawn) {
  const planner::TrajectoryReport& r = planned.report;
  json summary{{"text", plan_summary(planned, drawn)},
               {"duration", r.duration},
               {"waypoints", r.waypoints},
               {"samples", r.samples},
               {"dt", planned.trajectory.dt},
               {"path_length", r.path_length},
               {"max_path_deviation", r.max_path_deviation},
               {"qd_ratio", vec2_json(r.qd_ratio)},
               {"qdd_ratio", vec2_json(r.qdd_ratio)},
               {"u_ratio", vec2_json(r.u_ratio)},
               {"min_manipulability", r.min_manipulability},
               {"samples_over_current_limit", r.samples_over_current_limit},
               {"bound", r.bound},
               {"bound_ratio", r.bound_ratio()},
               {"timing", r.method == planner::TimingMethod::kNearOptimal ? "near_optimal"
                                                                          : "waypoint_spline"},
               {"current_headroom", r.current_headroom},
               {"executed_deviation", r.executed_deviation},
               {"drawing_deviation", r.drawing_deviation}};
  json active = json::array();
  for (const planner::LimitStretch& a : r.active_limits) {
    active.push_back({{"t0", a.t0}, {"t1", a.t1}, {"limit", planner::to_string(a.limit)}});
  }
  summary["active_limits"] = std::move(active);
  json tool = json::array();
  json t = json::array(), q1 = json::array(), q2 = json::array(), qd1 = json::array(),
       qd2 = json::array(), u1 = json::array(), u2 = json::array();
  for (const TrajectorySample& s : planned.trajectory.samples) {
    tool.push_back(vec2_json(end_effector(scene.robot, s.q)));
    t.push_back(s.t);
    q1.push_back(s.q[0]);
    q2.push_back(s.q[1]);
    qd1.push_back(s.qd[0]);
    qd2.push_back(s.qd[1]);
    u1.push_back(s.u_ff[0]);
    u2.push_back(s.u_ff[1]);
  }
  return json{{"summary", summary},
              {"tool_path", tool},
              {"trajectory",
               {{"t", t},
                {"q1", q1},
                {"q2", q2},
                {"qd1", qd1},
                {"qd2", qd2},
                {"u1_ff", u1},
                {"u2_ff", u2}}}};
}

}  // namespace

std::string text(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

json scene_document(const Scene& s) {
  const RobotParams& p = s.robot;
  json robot{{"l0", p.l0},
             {"l1", p.l1},
             {"l2", p.l2},
             {"q_min", vec2_json(p.q_min)},
             {"q_max", vec2_json(p.q_max)},
             {"qd_max", vec2_json(p.qd_max)},
             {"qdd_max", vec2_json(p.qdd_max)},
             {"u_max", vec2_json(p.u_max)},
             {"elbow", to_string(p.elbow)}};
  if (const auto rest = rest_pose(p)) robot["rest_pose"] = vec2_json(*rest);
  const ReachAnnulus reach = reach_annulus(p);
  const Eigen::AlignedBox2d box = workspace_bounds(p);
  json reachable = json::object();
  for (Elbow e : {Elbow::Up, Elbow::Down}) {
    const std::vector<Vec2> b = joint_limit_boundary(p, e, 0.01);
    json a = json::array();
    for (const Vec2& v : b) a.push_back(vec2_json(v));
    reachable[to_string(e)] = std::move(a);
  }
  json drawing{{"origin", vec2_json(s.drawing.origin)}};
  drawing["scale"] = s.drawing.scale ? json(*s.drawing.scale) : json(nullptr);
  // The obstacles as the template draws them: cross-sections with the slab the arm sweeps.
  json obstacles = json::array();
  for (const ObstacleSection& o : scene_obstacle_sections(s)) {
    json polys = json::array();
    for (const PlanePolygon& poly : o.polygons) {
      json pts = json::array();
      for (const Vec2& v : poly) pts.push_back(vec2_json(v));
      polys.push_back(std::move(pts));
    }
    obstacles.push_back({{"name", o.name}, {"polygons", std::move(polys)}});
  }
  const planner::ArmCollisionGeometry& arm = s.arm_collision;
  json collision{{"link_radius", vec2_json(arm.link_radius)},
                 {"tool_radius", arm.tool_radius},
                 {"margin", arm.margin},
                 {"slab_half_thickness", arm.slab_half_thickness()}};
  return json{{"name", s.name},
              {"obstacles", std::move(obstacles)},
              {"collision", std::move(collision)},
              {"description", s.description},
              {"path", s.path},
              {"robot", robot},
              {"workspace",
               {{"shoulder", vec2_json(shoulder_position(p))},
                {"reach_min", reach.inner},
                {"reach_max", reach.outer},
                {"bounds", json::array({box.min()[0], box.min()[1], box.max()[0], box.max()[1]})},
                {"reachable", reachable}}},
              {"drawing", drawing},
              {"planning", {{"tolerance", s.planning.tolerance}}},
              {"control",
               {{"dt", s.control.dt},
                {"controller", s.control.controller},
                {"horizon", s.control.mpc.horizon},
                {"prediction", control::to_string(s.control.mpc.prediction)}}}};
}

json module_document(const ModuleReport& m) {
  namespace pc = hardware::pcube;
  char hex[16];
  std::snprintf(hex, sizeof hex, "0x%08x", m.state);
  const bool known = m.known;
  return json{{"id", m.id},
              {"joint", m.joint},
              {"state", known ? json(hex) : json(nullptr)},
              {"state_text", known ? json(pc::describe_state(m.state)) : json(nullptr)},
              {"short_state", m.short_state},
              {"short_state_text", pc::describe_short_state(m.short_state)},
              {"error", known && (m.state & (pc::state::kError | pc::state::kFaultMask)) != 0},
              {"homed", known && (m.state & pc::state::kHomeOk) != 0},
              {"halted", known && (m.state & pc::state::kHalted) != 0}};
}

json camera_document(const CameraReport& r) {
  json doc{{"source", r.source},         {"description", r.description}, {"width", r.width},
           {"height", r.height},         {"frames", r.frames},           {"lost", r.lost},
           {"frame_rate", r.frame_rate}, {"last_error", r.last_error}};
  if (!r.measurement || !r.times) {
    doc["measurement"] = nullptr;
    doc["times"] = nullptr;
    return doc;
  }
  const CameraReport::Measurement& m = *r.measurement;
  json markers = json::array();
  for (const std::optional<Vec2>& px : m.markers) {
    markers.push_back({{"found", px.has_value()}, {"pixel", px ? vec2_json(*px) : json(nullptr)}});
  }
  doc["measurement"] = {{"status", m.status},
                        {"ok", m.ok},
                        {"reason", m.reason},
                        {"t", m.t},
                        {"q", m.q ? vec2_json(*m.q) : json(nullptr)},
                        {"tracked", m.tracked},
                        {"residual", m.residual},
                        {"markers", std::move(markers)}};
  const CameraReport::Times& t = *r.times;
  doc["times"] = {{"acquire", t.acquire},
                  {"convert", t.convert},
                  {"threshold", t.threshold},
                  {"morphology", t.morphology},
                  {"centroids", t.centroids},
                  {"pose", t.pose},
                  {"acquisition", t.acquire + t.convert},
                  {"processing", t.threshold + t.morphology + t.centroids + t.pose}};
  return doc;
}

json status_document(const StatusReport& s) {
  json robot_doc{{"mode", to_string(s.mode)},    {"t", s.t},
                 {"q", vec2_json(s.q)},          {"qd", vec2_json(s.qd)},
                 {"u", vec2_json(s.u)},          {"tool", vec2_json(s.tool)},
                 {"q_true", vec2_json(s.q_true)}};
  json run_doc = nullptr;
  if (s.run) {
    const StatusReport::Run& r = *s.run;
    const double total = static_cast<double>(std::max<std::size_t>(r.samples, 1));
    run_doc = json{{"id", r.id},
                   {"plan_id", r.plan_id},
                   {"phase", r.approach ? "approach" : "trajectory"},
                   {"k", r.k},
                   {"samples", r.samples},
                   {"progress", std::min(1.0, static_cast<double>(r.k) / total)},
                   {"elapsed", static_cast<double>(r.k) * r.dt},
                   {"duration", r.duration},
                   {"feedback", r.feedback},
                   {"e_ee", r.e_ee},
                   {"max_e_ee", r.max_e_ee}};
  }
  const StatusReport::Cycle& c = s.cycle;
  const double total = c.acquisition + c.image_processing + c.controller + c.io;
  auto share = [total](double x) { return total > 0 ? x / total : 0.0; };
  json cycle{{"acquisition", c.acquisition},
             {"image_processing", c.image_processing},
             {"controller", c.controller},
             {"io", c.io},
             {"total", total},
             {"camera_source", c.camera_source},
             {"shares",
              {{"acquisition", share(c.acquisition)},
               {"image_processing", share(c.image_processing)},
               {"controller", share(c.controller)},
               {"io", share(c.io)}}}};
  json loop_doc{{"period", s.period},
                {"scheduling", s.scheduling},
                {"ticks", s.ticks},
                {"missed_deadlines", s.missed_deadlines},
                {"dropped_samples", s.dropped_samples},
                {"lateness", s.lateness},
                {"lateness_max", s.lateness_max},
                {"step_time", s.step_time},
                {"step_time_max", s.step_time_max}};
  loop_doc["io_time"] = s.io_time;
  loop_doc["watchdog"] = s.watchdog ? json(*s.watchdog) : json(nullptr);
  loop_doc["cycle"] = std::move(cycle);
  json modules = json::array();
  for (const ModuleReport& m : s.modules) modules.push_back(module_document(m));
  json backend_doc{{"kind", s.backend_kind},
                   {"description", s.backend_description},
                   {"camera_feedback", s.camera_feedback},
                   {"modules", std::move(modules)}};
  return json{{"server",
               {{"robot", s.robot_name},
                {"scene", s.scene_path},
                {"backend", s.backend_kind == "sim" ? std::string("simulated") : s.backend_kind},
                {"started_ms", s.started_ms}}},
              {"backend", backend_doc},
              {"camera", s.camera ? camera_document(*s.camera) : json(nullptr)},
              {"robot", robot_doc},
              {"run", run_doc},
              {"loop", loop_doc},
              {"faults", s.faults},
              {"last_stop_reason", s.last_stop_reason}};
}

std::string path_info(const std::vector<PathCandidate>& candidates) {
  json a = json::array();
  for (const PathCandidate& p : candidates) {
    json pts = json::array();
    for (const Vec2& v : p.points) pts.push_back(vec2_json(v));
    json c{{"id", p.id},
           {"label", p.label},
           {"element", p.element},
           {"line", p.line},
           {"subpaths", p.subpaths},
           {"length", p.length},
           {"in_reach", p.in_reach},
           {"points", std::move(pts)}};
    if (p.error) c["error"] = *p.error;
    a.push_back(std::move(c));
  }
  // The candidates quote the drawing (ids, labels, parser messages with an excerpt): bytes that
  // are not UTF-8 are replaced, never thrown about (a 500 found by the HTTP fuzz target).
  return text(json{{"candidates", std::move(a)}});
}

json path_document(const StoredPath& p) {
  const json info = parsed(p.info_json, json::object());
  json out{{"id", p.id}, {"name", p.name}, {"created_ms", p.created_ms}};
  out["candidates"] =
      info.is_object() && info.contains("candidates") ? info["candidates"] : json::array();
  return out;
}

json paths_document(const std::vector<StoredPath>& paths) {
  json a = json::array();
  for (const StoredPath& p : paths) {
    const json info = parsed(p.info_json, json::object());
    a.push_back(
        json{{"id", p.id},
             {"name", p.name},
             {"created_ms", p.created_ms},
             {"candidates",
              info.is_object() && info.contains("candidates") ? info["candidates"].size() : 0}});
  }
  return a;
}

std::string plan_result(const planner::PlannedTrajectory& planned, const Scene& scene, bool drawn) {
  return text(plan_result_json(planned, scene, drawn));
}

// The auto plan's own figures beside the direct plan's: its paragraph (auto_plan_summary), the
// planner's report and the minimum clearance along the trajectory with where it is reached.
std::string plan_result(const planner::AutoPlannedTrajectory& planned, const Scene& scene) {
  json result = plan_result_json(planned.planned, scene, false);
  const planner::AutoPlanReport& r = planned.report;
  json& summary = result["summary"];
  summary["text"] = auto_plan_summary(scene, planned);
  json a{{"planner", planner::to_string(r.planner)},
         {"planning_time", r.planning_time},
         {"total_time", r.total_time},
         {"path_vertices", r.path_vertices},
         {"recheck_rounds", r.recheck_rounds},
         {"goal_elbow", r.goal_elbow ? json(to_string(*r.goal_elbow)) : json(nullptr)}};
  json joints = json::array();
  for (const Vec2& q : planned.joint_path) joints.push_back(vec2_json(q));
  a["joint_waypoints"] = std::move(joints);
  summary["auto"] = std::move(a);
  if (scene.collision && std::isfinite(r.clearance.min_distance)) {
    const planner::Clearance& c = r.clearance.at_min;
    summary["clearance"] = {{"min", r.clearance.min_distance},
                            {"margin", scene.arm_collision.margin},
                            {"t", r.clearance.t_min},
                            {"part", planner::to_string(c.part)},
                            {"obstacle", scene.collision->obstacles()[c.obstacle].spec.name},
                            {"arm_point", point3_json(c.arm_point)},
                            {"obstacle_point", point3_json(c.obstacle_point)}};
  } else {
    summary["clearance"] = nullptr;
  }
  return text(result);
}

static json error_json(const ErrorReport& e) {
  return json{{"error", e.message}, {"kind", e.kind}, {"field", e.field}};
}

std::string plan_failure(const ErrorReport& error) {
  return text(json{{"error", error_json(error)}});
}

json plan_document(const PlanRecord& plan) {
  const StoredPlan& p = plan.stored;
  json out{
      {"id", p.id}, {"path_id", p.path_id}, {"status", p.status}, {"created_ms", p.created_ms}};
  out["request"] = json::parse(p.request_json, nullptr, false);
  out["progress"] = plan.progress;
  const json result = parsed(p.result_json, json());
  if (result.is_object()) {
    for (const auto& [k, v] : result.items()) out[k] = v;
  }
  return out;
}

json plans_document(const std::vector<StoredPlan>& plans) {
  json a = json::array();
  for (const StoredPlan& p : plans) {
    a.push_back(json{
        {"id", p.id}, {"path_id", p.path_id}, {"status", p.status}, {"created_ms", p.created_ms}});
  }
  return a;
}

ErrorReport error_report(const std::exception& e, const char* what_failed) {
  if (const auto* err = dynamic_cast<const Error*>(&e)) {
    return {err->what(), to_string(err->kind()), err->field()};
  }
  if (dynamic_cast<const ConfigError*>(&e) != nullptr) return {e.what(), "invalid_input", ""};
  // Not the request's fault: an unexpected exception is internal (500) everywhere.
  spdlog::error("{}: unexpected failure: {}", what_failed, e.what());
  return {std::string("internal error while ") + what_failed, to_string(ErrorKind::Internal), ""};
}

std::string run_settings(const RunSettings& s) {
  json j{{"controller", s.controller},
         {"kind", s.kind},
         {"dt", s.dt},
         {"feedback", s.feedback},
         {"approach", s.approach}};
  if (s.prediction) j["prediction"] = *s.prediction;
  if (s.horizon) j["horizon"] = *s.horizon;
  if (!s.warnings.empty()) j["warnings"] = s.warnings;
  if (s.camera) j["camera"] = *s.camera;
  return text(j);
}

StoredRunSettings read_run_settings(const std::string& settings_json) {
  const json s = parsed(settings_json, json::object());
  StoredRunSettings out;
  if (s.is_object() && s.contains("dt") && s["dt"].is_number()) out.dt = s["dt"].get<double>();
  if (s.is_object() && s.contains("controller") && s["controller"].is_string()) {
    out.controller = s["controller"].get<std::string>();
  }
  return out;
}

std::string run_metrics(const control::RunSummary& summary,
                        const control::CameraFeedbackStats* camera, const StopSequence* stop) {
  json m = metrics_json(summary);
  if (camera != nullptr) m["camera"] = camera_stats_json(*camera);
  if (stop != nullptr) {
    json u = json::array();
    for (const Vec2& v : stop->u) u.push_back(vec2_json(v));
    m["stop_sequence"] = json{{"mode", stop->hold ? "hold" : "ramp"},
                              {"duration", stop->duration},
                              {"after_samples", stop->after_samples},
                              {"ticks", stop->ticks},
                              {"u", std::move(u)},
                              {"halted", stop->halted}};
  }
  return text(m);
}

json run_document(const StoredRun& r) {
  json out{{"id", r.id},
           {"plan_id", r.plan_id},
           {"started_ms", r.started_ms},
           {"ended_ms", r.ended_ms},
           {"outcome", r.outcome},
           {"stop_reason", r.stop_reason},
           {"samples", r.samples}};
  out["settings"] = json::parse(r.settings_json, nullptr, false);
  out["metrics"] = parsed(r.metrics_json, json::object());
  return out;
}

json runs_document(const std::vector<StoredRun>& runs) {
  json a = json::array();
  for (const StoredRun& r : runs) a.push_back(run_document(r));
  return a;
}

json samples_document(const std::string& run_id, std::uint32_t from,
                      std::span<const RunLogRow> rows) {
  json out{{"run_id", run_id}, {"from", from}, {"columns", sample_columns()}};
  json a = json::array();
  for (const RunLogRow& r : rows) a.push_back(sample_row(r));
  out["rows"] = std::move(a);
  return out;
}

std::string samples_event(const std::string& run_id, std::span<const RunLogRow> rows,
                          std::int64_t t0_ns, double dt, std::int64_t published_ns) {
  json ev = samples_document(run_id, rows.empty() ? 0 : rows.front().k, rows);
  // For latency figures: when the run's first sample ran and when this batch left the server.
  ev["t0_ns"] = t0_ns;
  ev["dt"] = dt;
  ev["published_ns"] = published_ns;
  return ev.dump();
}

std::string run_started_event(const std::string& id, const std::string& plan_id,
                              const std::string& settings_json, std::size_t samples, double dt) {
  return json{{"id", id},           {"event", "started"},
              {"plan_id", plan_id}, {"settings", json::parse(settings_json, nullptr, false)},
              {"samples", samples}, {"dt", dt}}
      .dump();
}

std::string run_trajectory_event(const std::string& id) {
  return json{{"id", id}, {"event", "trajectory"}}.dump();
}

std::string run_ended_event(const std::string& id, const std::string& outcome,
                            const std::string& reason, const std::string& metrics_json) {
  return text(json{{"id", id},
                   {"event", "ended"},
                   {"outcome", outcome},
                   {"stop_reason", reason},
                   {"metrics", parsed(metrics_json, json::object())}});
}

std::string state_event(const StateEvent& s) {
  return json{{"t", s.t},
              {"mode", to_string(s.mode)},
              {"q", vec2_json(s.q)},
              {"qd", vec2_json(s.qd)},
              {"u", vec2_json(s.u)},
              {"tool", vec2_json(s.tool)},
              {"elbow", vec2_json(s.elbow)},
              {"k", s.k},
              {"run_id", s.run_id ? json(*s.run_id) : json(nullptr)}}
      .dump();
}

std::string plan_event(const std::string& id, const char* status, double progress,
                       const ErrorReport* error) {
  json ev{{"id", id}, {"status", status}, {"progress", progress}};
  if (error != nullptr) ev["error"] = error_json(*error);
  return text(ev);
}

std::string path_event(const std::string& id, const char* event) {
  return json{{"id", id}, {"event", event}}.dump();
}

}  // namespace armop::http
