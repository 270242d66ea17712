// The operator server's facade over its services: the robot loop (robot_loop.hpp), the plan
// queue (plan_service.hpp), the camera (camera_service.hpp), runs prepared here from a done
// plan's trajectory, and uploaded paths.
#include "armop/server/operator.hpp"

#include <chrono>
#include <cstdio>

#include "../http/documents.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/planner/path_geometry.hpp"
#include "armop/planner/svg.hpp"
#include "armop/server/camera_service.hpp"
#include "armop/server/drawing_template.hpp"
#include "armop/server/mcap_writer.hpp"
#include "plan_service.hpp"
#include "robot_loop.hpp"

namespace armop {
namespace {

// At most `n` points of a polyline, evenly picked, first and last kept: previews need the shape,
// not every flattening point.
std::vector<Vec2> decimated(const std::vector<Vec2>& pts, std::size_t n) {
  if (pts.size() <= n || n < 2) return pts;
  std::vector<Vec2> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) out.push_back(pts[i * (pts.size() - 1) / (n - 1)]);
  return out;
}

// Options checked before anything (store, backend, threads) is set up.
const OperatorOptions& validated(const OperatorOptions& o) {
  if (o.max_queued_plans < 1) {
    throw Error(ErrorKind::InvalidRequest, "max_queued_plans",
                "must be at least 1 (a queue of none could never take a plan)");
  }
  return o;
}

}  // namespace

struct Operator::Services {
  explicit Services(const OperatorOptions& opts)
      : options(validated(opts)),
        scene(load_scene(opts.scene_path)),
        store(opts.data_dir),
        loop(scene, options, store, hub),
        plans(scene, store, hub, options.max_queued_plans) {
    open_camera();
  }

  OperatorOptions options;
  Scene scene;
  RunStore store;
  // The HTTP side bounds the streams (armop serve --max-streams, at most 1024); the hub's own
  // bound is that ceiling.
  EventHub hub{1024, 2048};
  std::int64_t started_ms = wall_ms();
  RobotLoop loop;
  PlanService plans;
  // The camera (its own thread; last, so that it stops before the loop whose snapshot it reads).
  std::unique_ptr<CameraService> camera;
  std::mutex shutdown_mutex;
  bool shut_down = false;

  void open_camera();
  std::unique_ptr<ActiveRun> prepare_run(const RunSubmission& request, const Vec2& q_now);
};

void Operator::Services::open_camera() {
  std::string spec = options.camera;
  if (spec.empty()) spec = scene_camera_source(scene);
  if (spec == "none") return;
  CameraServiceOptions o;
  o.spec = spec;
  // The synthetic camera sees the arm as it really is: the plant's truth (encoder convention)
  // plus the joint offsets the encoders cannot see, read from the loop's lock-free snapshot.
  const Vec2 offsets = loop.has_truth() ? scene.plant.joint_offsets : Vec2::Zero();
  camera = std::make_unique<CameraService>(scene, o, [this, offsets] {
    const StateSnapshot::Values v = loop.snapshot();
    ArmTruth a;
    a.t = v[StateSnapshot::T];
    a.q = Vec2(v[StateSnapshot::QT1], v[StateSnapshot::QT2]) + offsets;
    a.qd = Vec2(v[StateSnapshot::QD1], v[StateSnapshot::QD2]);
    return a;
  });
}

std::unique_ptr<ActiveRun> Operator::Services::prepare_run(const RunSubmission& request,
                                                           const Vec2& q_now) {
  const ControllerChoice& choice = request.choice;
  // The choice is checked as for `armop run` and `armop simulate` (the session checks it again),
  // before the plan is looked up: a bad request is refused whatever the plan.
  const std::string kind = choice.controller.value_or(scene.control.controller);
  validate_controller_choice(choice, kind);
  (void)feedback_mode(choice, /*camera=*/true);
  const std::shared_ptr<const Trajectory> planned = plans.trajectory(request.plan_id);
  auto run = std::make_unique<ActiveRun>();
  run->plan_id = request.plan_id;
  // The loop closes through pixels where there is a simulated plant (sim, emulated): the synthetic
  // camera renders its true state at each exposure, published to the run's camera thread.
  SessionCamera cam = loop.session_camera();
  // Wall time: the loop never renders. Simulated time (--virtual-time): rendered in the loop's
  // read, as armop run --virtual-time does, so the frames keep to the arm's paced time.
  cam.camera_thread = !options.virtual_time;
  run->session = std::make_unique<RunSession>(scene, *planned, choice, q_now, cam);
  const RunSession& session = *run->session;
  http::RunSettings& s = run->settings;
  s.controller = session.controller_description();
  s.kind = kind;
  s.dt = session.dt();
  s.feedback = choice.feedback;
  s.approach = session.approach();
  if (choice.prediction) s.prediction = control::to_string(*choice.prediction);
  s.horizon = choice.horizon;
  s.warnings = session.warnings();
  if (session.camera_backend()) s.camera = session.camera_description();
  return run;
}

Operator::Operator(const OperatorOptions& options)
    : services_(std::make_unique<Services>(options)) {}

Operator::~Operator() { shutdown(); }

void Operator::shutdown() {
  Services& s = *services_;
  std::lock_guard<std::mutex> lock(s.shutdown_mutex);
  if (s.shut_down) return;
  s.shut_down = true;
  if (s.camera) s.camera->stop();
  s.plans.shutdown();
  s.loop.shutdown();
  s.hub.close();
}

const Scene& Operator::scene() const { return services_->scene; }
EventHub& Operator::events() { return services_->hub; }

StatusReport Operator::status() const {
  const Services& s = *services_;
  StatusReport r;
  r.robot_name = s.scene.name;
  r.scene_path = s.scene.path;
  r.started_ms = s.started_ms;
  std::optional<std::pair<double, double>> run_camera;
  s.loop.fill_status(r, run_camera);
  // The paper's Figure 9: during a camera run the run's own camera (rendered and measured on its
  // camera thread) is the cycle's; otherwise the preview camera's figures.
  CameraService::CycleTimes c = s.camera ? s.camera->cycle_times() : CameraService::CycleTimes{};
  if (run_camera) c = {run_camera->first, run_camera->second};
  r.cycle.acquisition = c.acquisition;
  r.cycle.image_processing = c.processing;
  r.cycle.camera_source = run_camera ? "run" : s.camera ? "preview" : "none";
  if (s.camera) r.camera = s.camera->status();
  return r;
}

std::string Operator::template_svg() const {
  return drawing_template_svg(services_->scene, TemplateRequest{});
}

StoredPath Operator::add_path(std::string_view svg, const std::string& name) {
  Services& s = *services_;
  const Scene& sc = s.scene;
  planner::DrawingMapping mapping;
  mapping.origin = sc.drawing.origin;
  mapping.scale = sc.drawing.scale;
  const planner::SvgDocument doc = planner::parse_svg(svg, mapping);
  std::vector<http::PathCandidate> candidates;
  int index = 0;
  for (const planner::DrawnPath& p : doc.paths) {
    ++index;
    std::vector<Vec2> pts;
    double length = 0.0;
    for (const planner::Subpath& sp : p.subpaths) {
      const planner::Polyline poly = planner::flatten(sp.segments, 1e-4);
      length += planner::arc_length(poly);
      pts.insert(pts.end(), poly.begin(), poly.end());
    }
    bool in_reach = !pts.empty();
    for (const auto& pt : pts) {
      if (!inverse_kinematics(sc.robot, pt, sc.robot.elbow, 1e-6).ok()) {
        in_reach = false;
        break;
      }
    }
    http::PathCandidate c;
    c.id = p.id.empty() ? "#" + std::to_string(index) : p.id;
    c.label = p.label.empty() ? (p.id.empty() ? p.element : p.id) : p.label;
    c.element = p.element;
    c.line = p.line;
    c.subpaths = p.subpaths.size();
    c.length = length;
    c.in_reach = in_reach;
    c.points = decimated(pts, 2000);
    c.error = p.error;
    candidates.push_back(std::move(c));
  }
  if (candidates.empty()) {
    throw Error(ErrorKind::InvalidInput, "svg",
                "the drawing holds no visible path (draw one path, e.g. in the template's layer "
                "\"draw here\")");
  }
  const std::string stored_name = name.empty() ? "drawing.svg" : name;
  const std::string id =
      s.store.insert_path(stored_name, std::string(svg), http::path_info(candidates));
  s.hub.publish("path", http::path_event(id, "created"));
  return path(id);
}

std::vector<StoredPath> Operator::paths() const { return services_->store.paths(); }

StoredPath Operator::path(const std::string& id) const {
  auto p = RunStore::plausible_id(id) ? services_->store.path(id) : std::nullopt;
  if (!p) throw Error(ErrorKind::NotFound, "id", "no path " + id);
  p->svg.clear();  // never served back
  return std::move(*p);
}

void Operator::delete_path(const std::string& id) {
  if (!RunStore::plausible_id(id) || !services_->store.delete_path(id)) {
    throw Error(ErrorKind::NotFound, "id", "no path " + id);
  }
  services_->hub.publish("path", http::path_event(id, "deleted"));
}

std::string Operator::submit_plan(const PlanSubmission& request) {
  return services_->plans.submit(request);
}
std::vector<StoredPlan> Operator::plans() const { return services_->plans.plans(); }
PlanRecord Operator::plan(const std::string& id) const { return services_->plans.plan(id); }
std::string Operator::plan_csv(const std::string& id) const { return services_->plans.csv(id); }
void Operator::cancel_plan(const std::string& id) { services_->plans.cancel(id); }
void Operator::delete_plan(const std::string& id) { services_->plans.remove(id); }

std::string Operator::start_run(const RunSubmission& request) {
  Services& s = *services_;
  return s.loop.start([&](const Vec2& q_now) { return s.prepare_run(request, q_now); });
}

bool Operator::stop_run(const std::string& id) {
  Services& s = *services_;
  if (!RunStore::plausible_id(id) || !s.store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  return s.loop.stop(id);
}

bool Operator::stop_all() { return services_->loop.stop_all(); }

std::vector<StoredRun> Operator::runs() const { return services_->store.runs(); }

StoredRun Operator::run(const std::string& id) const {
  auto r = RunStore::plausible_id(id) ? services_->store.run(id) : std::nullopt;
  if (!r) throw Error(ErrorKind::NotFound, "id", "no run " + id);
  if (r->outcome == "running") {
    // An end the store could not record: its outcome from memory, the samples it has stored.
    if (auto u = services_->loop.unrecorded_end(id)) {
      const std::int64_t samples = r->samples;
      *r = std::move(*u);
      r->samples = samples;
    }
  }
  return std::move(*r);
}

std::vector<control::RunLogRow> Operator::run_samples(const std::string& id, std::uint32_t from,
                                                      std::size_t limit) const {
  if (!RunStore::plausible_id(id) || !services_->store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  return services_->store.samples(id, from, limit);
}

std::string Operator::run_csv(const std::string& id) const {
  if (!RunStore::plausible_id(id) || !services_->store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  return control::to_run_log_csv(services_->store.samples(id));
}

std::string Operator::run_mcap(const std::string& id) const {
  const Services& s = *services_;
  const auto r = RunStore::plausible_id(id) ? s.store.run(id) : std::nullopt;
  if (!r) throw Error(ErrorKind::NotFound, "id", "no run " + id);
  const http::StoredRunSettings settings = http::read_run_settings(r->settings_json);
  McapRunInfo info;
  info.run_id = id;
  info.start_time_ns = static_cast<std::uint64_t>(r->started_ms) * 1000000ull;
  info.dt = settings.dt.value_or(s.scene.control.dt);
  info.metadata = {{"plan_id", r->plan_id},
                   {"controller", settings.controller},
                   {"trajectory", "plan " + r->plan_id},
                   {"outcome", r->outcome},
                   {"stop_reason", r->stop_reason},
                   {"scene", s.scene.name},
                   {"settings", r->settings_json},
                   {"metrics", r->metrics_json}};
  return run_log_mcap(s.store.samples(id), info);
}

void Operator::delete_run(const std::string& id) {
  Services& s = *services_;
  if (!RunStore::plausible_id(id) || !s.store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  if (s.loop.is_active(id)) {
    throw Error(ErrorKind::Conflict, "id", "run " + id + " is active; stop it first");
  }
  s.store.delete_run(id);
}

void Operator::clear_fault() { services_->loop.clear_fault(); }

ModuleReport Operator::reset_module(int id) {
  return services_->loop.module_command(ModuleCommandKind::Reset, id);
}
ModuleReport Operator::home_module(int id) {
  return services_->loop.module_command(ModuleCommandKind::Home, id);
}

std::optional<std::string> Operator::camera_snapshot(bool annotate) const {
  if (!services_->camera) {
    throw Error(ErrorKind::NotFound, "camera",
                "this server has no camera (start armop serve with --camera synthetic | "
                "v4l2:DEV | aravis:NAME | file:GLOB, or give the scene a camera section)");
  }
  return services_->camera->snapshot_jpeg(annotate);
}

std::string Operator::status_line() const { return ::armop::status_line(status()); }

std::string status_line(const StatusReport& st) {
  char buf[512];
  int n = std::snprintf(buf, sizeof buf, "robot %-7s q=[%+.3f %+.3f] rad u=[%+.2f %+.2f] A",
                        to_string(st.mode), st.q[0], st.q[1], st.u[0], st.u[1]);
  if (st.run) {
    const StatusReport::Run& run = *st.run;
    const double progress =
        std::min(1.0, static_cast<double>(run.k) /
                          static_cast<double>(std::max<std::size_t>(run.samples, 1)));
    n += std::snprintf(buf + n, sizeof buf - n, " | run %s %s %3.0f%% max e %.2f mm",
                       run.id.c_str(), run.approach ? "approach" : "trajectory", progress * 100.0,
                       run.max_e_ee * 1e3);
  } else {
    n += std::snprintf(buf + n, sizeof buf - n, " | no run");
  }
  n += std::snprintf(buf + n, sizeof buf - n, " | loop %.0f Hz late %.2f ms (max %.2f) missed %llu",
                     1.0 / st.period, st.lateness * 1e3, st.lateness_max * 1e3,
                     static_cast<unsigned long long>(st.missed_deadlines));
  if (!st.faults.empty()) {
    std::snprintf(buf + n, sizeof buf - n, " | FAULT: %s", st.faults[0].c_str());
  }
  return buf;
}

}  // namespace armop
