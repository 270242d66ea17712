// The operator server's core. Threads and what they own:
//  * the loop thread: the robot backend, the LoopRunner, the hold controller. It reads commands
//    from atomics (the mailbox) and writes samples into a preallocated SPSC ring and its state
//    into a lock-free snapshot; it never takes a lock, allocates or does I/O once started.
//  * the writer thread: drains the ring into the store (batched, so a crash loses at most the
//    last batch) and the live stream, publishes state events at 25 Hz, records run ends.
//  * the planner thread: one planning job at a time from a queue.
//  * callers (HTTP handlers): prepare runs (trajectory, controllers; allocation happens here) and
//    hand them to the loop through a single-slot mailbox; read the snapshot; query the store.
#include "armop/server/operator.hpp"


#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <stop_token>
#include <thread>

#include <spdlog/spdlog.h>

#include "armop/control/baselines.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/control/spsc_ring.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/workspace.hpp"
#include "armop/planner/path_geometry.hpp"
#include "armop/planner/svg.hpp"
#include "armop/server/camera_service.hpp"
#include "armop/server/drawing_template.hpp"
#include "armop/server/hardware_run.hpp"
#include "armop/server/mcap_writer.hpp"
#include "armop/server/planning.hpp"
#include "armop/server/run_session.hpp"
#include "armop/server/run_store.hpp"
#include "armop/server/simulation.hpp"
#include "feedback_switch.hpp"

namespace armop {
namespace {

using control::RunLogRow;
using nlohmann::json;

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

json vec2_json(const Vec2& v) { return json::array({v[0], v[1]}); }

json polyline_json(const std::vector<Eigen::Vector2d>& pts) {
  json a = json::array();
  for (const auto& p : pts) a.push_back(json::array({p[0], p[1]}));
  return a;
}

// At most `n` points of a polyline, evenly picked, first and last kept: previews need the shape,
// not every flattening point.
std::vector<Eigen::Vector2d> decimated(const std::vector<Eigen::Vector2d>& pts, std::size_t n) {
  if (pts.size() <= n || n < 2) return pts;
  std::vector<Eigen::Vector2d> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) out.push_back(pts[i * (pts.size() - 1) / (n - 1)]);
  return out;
}

[[noreturn]] void bad_field(const std::string& field, const std::string& message) {
  throw Error(ErrorKind::InvalidRequest, field, message);
}

// Typed reads of an optional request field: a wrong type is a 400 naming the field.
std::optional<double> number_field(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  if (!j[key].is_number()) bad_field(key, std::string(key) + " must be a number");
  const double v = j[key].get<double>();
  if (!std::isfinite(v)) bad_field(key, std::string(key) + " must be finite");
  return v;
}
std::optional<std::string> string_field(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  if (!j[key].is_string()) bad_field(key, std::string(key) + " must be a string");
  return j[key].get<std::string>();
}
std::optional<Vec2> point_field(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  const json& a = j[key];
  if (!a.is_array() || a.size() != 2 || !a[0].is_number() || !a[1].is_number()) {
    bad_field(key, std::string(key) + " must be [x, y] in metres");
  }
  const Vec2 v(a[0].get<double>(), a[1].get<double>());
  if (!v.allFinite()) bad_field(key, std::string(key) + " must be finite");
  return v;
}
void only_keys(const json& j, std::initializer_list<const char*> known) {
  if (!j.is_object()) bad_field("", "the request body must be a JSON object");
  for (const auto& item : j.items()) {
    const std::string& k = item.key();  // a named variable: clang 14 cannot capture a binding
    if (std::find_if(known.begin(), known.end(), [&](const char* s) { return k == s; }) ==
        known.end()) {
      std::string list;
      for (const char* s : known) list += std::string(list.empty() ? "" : ", ") + s;
      bad_field(k, "unknown field '" + k + "' (known: " + list + ")");
    }
  }
}

json metrics_json(const control::RunSummary& s) {
  return json{{"steps", s.steps},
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
              {"disturbance",
               s.disturbance_estimated
                   ? json{{"final", {s.disturbance_final[0], s.disturbance_final[1]}},
                          {"mean", {s.disturbance_mean[0], s.disturbance_mean[1]}},
                          {"max_abs", {s.disturbance_max_abs[0], s.disturbance_max_abs[1]}}}
                   : json(nullptr)}};
}

// The run-log CSV columns as JSON rows, for the live stream and GET .../samples.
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

json samples_json(const std::string& run_id, std::uint32_t from,
                  const std::vector<RunLogRow>& rows) {
  json out{{"run_id", run_id}, {"from", from}, {"columns", sample_columns()}};
  json a = json::array();
  for (const RunLogRow& r : rows) a.push_back(sample_row(r));
  out["rows"] = std::move(a);
  return out;
}

// Robot modes as the loop publishes them.
enum class Mode : int { Holding = 0, Running = 1, Braked = 2, Fault = 3 };
const char* to_string(Mode m) {
  switch (m) {
    case Mode::Holding:
      return "holding";
    case Mode::Running:
      return "running";
    case Mode::Braked:
      return "braked";
    case Mode::Fault:
      return "fault";
  }
  return "?";
}

// The loop's state for readers on other threads: a seqlock over atomics (no torn reads, no
// locks, no data race in the memory model's sense).
class StateSnapshot {
 public:
  enum Field {
    T,
    Q1,
    Q2,
    QD1,
    QD2,
    U1,
    U2,
    QT1,
    QT2,
    MODE,
    RUN_K,
    PHASE,
    TICKS,
    MISSED,
    DROPPED,
    LATENESS,
    MAX_LATENESS,
    STEP,
    MAX_STEP,
    PERIOD,
    IO,        // the last cycle's CAN I/O [s] (read + apply; 0 on the simulated backend)
    M1_STATE,  // PowerCube modules: the last state word read, the last short state, and
    M1_SHORT,  // whether the state word is known (0/1)
    M1_KNOWN,
    M2_STATE,
    M2_SHORT,
    M2_KNOWN,
    kCount
  };
  struct Values {
    std::array<double, kCount> v{};
    double operator[](Field f) const { return v[f]; }
  };
  void write(const Values& values) {
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    for (int i = 0; i < kCount; ++i) v_[i].store(values.v[i], std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);
  }
  Values read() const {
    Values out;
    for (;;) {
      const std::uint64_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 & 1) {
        std::this_thread::yield();
        continue;
      }
      for (int i = 0; i < kCount; ++i) out.v[i] = v_[i].load(std::memory_order_relaxed);
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) return out;
    }
  }

 private:
  std::atomic<std::uint64_t> seq_{0};
  std::array<std::atomic<double>, kCount> v_{};
};

// A run handed to the loop: everything it executes plus its stop source. Built by a caller.
struct ActiveRun {
  std::string id, plan_id;
  /// What the loop executes (program, controllers, camera feedback), prepared off the loop.
  std::unique_ptr<RunSession> session;
  double dt() const { return session->dt(); }
  std::size_t total_samples() const { return session->total_samples(); }
  double duration() const { return static_cast<double>(total_samples()) * dt(); }  // [s]
  std::stop_source stop;
  std::int64_t started_ms = 0;
  /// Wall clock [ns since the epoch] when the loop ran the first sample; sample k ran at about
  /// loop_start_ns + k dt + its lateness. Set by the loop thread (reading a clock neither blocks
  /// nor allocates), read by the writer.
  std::atomic<std::int64_t> loop_start_ns{0};
  json settings;
  /// Why its samples could not be stored (the writer's; "" while they are): the writer then asks
  /// the loop for a safe stop, since a run whose log cannot be kept must not go on.
  std::string storage_error;
  /// The stop sequence the loop ran when the run did not complete (the scene's safe_stop: ramp
  /// or hold, then the halt): the current of each of its ticks (sized before the run for the
  /// policy's ticks; the loop thread writes, the writer reads after the end), how many ticks it
  /// had, the samples run before it and whether the backend's halt (brakes) ran.
  std::vector<Vec2> stop_currents;
  std::size_t stop_ticks = 0;
  std::uint32_t stop_after = 0;
  bool halted = false;
};

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// What the loop tells the writer when a run ends.
struct RunEnd {
  ActiveRun* run = nullptr;
  control::LoopStatus status = control::LoopStatus::Completed;
  const char* reason = "";
  std::uint32_t samples = 0;
};

// A short text from the loop thread to readers, lock- and allocation-free (a seqlock over atomic
// chars): why the backend faulted while the arm stood between runs.
class SharedText {
 public:
  void write(const char* text) {
    const std::uint32_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    std::size_t i = 0;
    for (; i + 1 < c_.size() && text[i] != '\0'; ++i) c_[i].store(text[i], std::memory_order_relaxed);
    c_[i].store('\0', std::memory_order_relaxed);
    seq_.store(s + 2, std::memory_order_release);
  }
  std::string read() const {
    for (;;) {
      const std::uint32_t s0 = seq_.load(std::memory_order_acquire);
      if (s0 & 1U) {
        std::this_thread::yield();
        continue;
      }
      std::string out;
      for (const auto& ch : c_) {
        const char v = ch.load(std::memory_order_relaxed);
        if (v == '\0') break;
        out.push_back(v);
      }
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) return out;
    }
  }

 private:
  std::atomic<std::uint32_t> seq_{0};
  std::array<std::atomic<char>, 200> c_{};
};

// A module command from a caller to the loop thread (between runs); the caller owns it and
// waits for `done`.
struct ModuleCommand {
  enum class Kind { Reset, Home } kind = Kind::Reset;
  int module = 0;
  std::string error;  // set by the loop thread before done
  std::atomic<bool> done{false};
};

struct PlanJob {
  std::string id;
  json request;
  std::stop_source cancel;
};

// A deliberately stalled loop (fault injection: `armop serve --fault
// loop-stall=DURATION[,after=TIME]`, any backend): once, when a run has run TIME of its samples,
// the loop thread sleeps DURATION, as if the host kept it off the CPU. The loop watchdog and the
// deadline-miss streak are what should catch it.
struct LoopStallFault {
  double duration = 0.0;  // [s]; 0: none
  double after = 0.0;     // [s] of the run's samples
  bool done = false;      // loop thread
};

bool is_loop_stall(const std::string& f) { return f.rfind("loop-stall", 0) == 0; }

// "2s", "500ms", "0.5s" -> seconds; false for anything else.
bool parse_seconds(const std::string& text, double& out) {
  std::size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    return false;
  }
  const std::string unit = text.substr(used);
  if (unit == "s") {
    out = v;
  } else if (unit == "ms") {
    out = v * 1e-3;
  } else {
    return false;
  }
  return std::isfinite(out) && out >= 0.0;
}

LoopStallFault parse_loop_stall(const std::vector<std::string>& faults) {
  LoopStallFault stall;
  for (const std::string& f : faults) {
    if (!is_loop_stall(f)) continue;
    auto bad = [&f](const std::string& why) {
      throw Error(ErrorKind::InvalidRequest, "fault",
                  "'" + f + "': " + why + " (loop-stall=DURATION[,after=TIME], e.g. "
                  "loop-stall=1s,after=2s)");
    };
    if (stall.duration > 0.0) bad("only one loop-stall may be given");
    std::vector<std::string> parts;
    std::size_t start = 0;
    for (std::size_t comma; (comma = f.find(',', start)) != std::string::npos; start = comma + 1) {
      parts.push_back(f.substr(start, comma - start));
    }
    parts.push_back(f.substr(start));
    if (parts[0].rfind("loop-stall=", 0) != 0 ||
        !parse_seconds(parts[0].substr(11), stall.duration) || stall.duration <= 0.0 ||
        stall.duration > 60.0) {
      bad("the stall needs a duration from 1 ms to 60 s");
    }
    for (std::size_t i = 1; i < parts.size(); ++i) {
      if (parts[i].rfind("after=", 0) != 0 || !parse_seconds(parts[i].substr(6), stall.after)) {
        bad("expected after=TIME, got '" + parts[i] + "'");
      }
    }
  }
  return stall;
}

}  // namespace

struct Operator::Impl {
  explicit Impl(const OperatorOptions& options);
  ~Impl();

  // Setup.
  OperatorOptions options;
  LoopStallFault loop_stall;  // injected (loop thread after start)
  Scene scene;
  RunStore store;
  // The HTTP side bounds the streams (armop serve --max-streams, at most 1024); the hub's own
  // bound is that ceiling.
  EventHub hub{1024, 2048};
  std::int64_t started_ms = now_ms();
  json scene_doc;

  // The robot and its loop (loop thread only, after start).
  std::unique_ptr<FeedbackSwitch> feedback_switch;  // encoders or the run's camera
  bool camera_feedback_offered = false;  // a simulated plant for the synthetic camera to render
  BackendParts backend;
  control::RobotBackend& robot;
  control::LoopClock& clock;
  hardware::PowerCubeDriver* driver = nullptr;  // CAN backends
  control::SpscRing<RunLogRow> samples{8192};
  control::SpscRing<RunEnd> ends{16};
  RingSink sink{samples, /*wait_when_full=*/false};  // wall time: a full ring drops, counted
  control::LoopRunner runner;
  control::HoldController hold;
  StateSnapshot snapshot;
  /// Halts the robot (the modules' HALT, the simulated arm's brakes) when the loop thread does
  /// not tick for the scene's hardware.loop_watchdog while it commands the arm (running or
  /// holding). The loop kicks it every tick and disarms it around its blocking setup calls.
  std::unique_ptr<hardware::LoopWatchdog> watchdog;

  // Mailbox (callers -> loop): lock-free.
  std::atomic<ActiveRun*> pending{nullptr};
  std::atomic<bool> clear_fault_request{false};
  std::atomic<ModuleCommand*> module_request{nullptr};
  std::atomic<bool> module_busy{false};  // a module command is handed over or in progress
  std::atomic<bool> idle_fault{false};   // the latched fault came between runs (idle_fault_text)
  SharedText idle_fault_text;
  std::atomic<bool> fault{false};
  std::atomic<bool> quit{false};
  std::atomic<bool> loop_exited{false};

  // Runs: ownership stays here until the writer has recorded the end.
  mutable std::mutex runs_mutex;  // callers and writer; the loop only before it starts ticking
  std::string loop_scheduling;    // how the loop thread is scheduled (status)
  std::unique_ptr<ActiveRun> current;
  std::string last_stop_reason;
  std::map<std::string, double> run_max_e;  // live max e_ee per run id (writer)
  /// Ends the store could not record (the disk full): the API answers them from here, so that a
  /// stopped run does not show as running while the server lives (guarded by runs_mutex).
  std::map<std::string, StoredRun> unrecorded_ends;

  // Plans.
  std::mutex plans_mutex;
  std::condition_variable plans_cv;
  std::deque<PlanJob> plan_queue;
  std::map<std::string, double> plan_progress;
  PlanJob* running_plan = nullptr;  // the job on the planner thread (guarded by plans_mutex)

  std::thread loop_thread, writer_thread, planner_thread;
  std::atomic<bool> stopping{false};
  bool shut_down = false;
  std::mutex shutdown_mutex;

  void loop_main();
  void do_module_command(ModuleCommand& c, bool& braked);  // loop thread, between runs
  // Loop thread: records a tick of the run's stop sequence (the safe_stop ramp or hold).
  void note_stop_tick(ActiveRun& run, control::LoopStatus status, std::uint32_t samples_before);
  json stop_sequence_json(const ActiveRun& run) const;  // writer, after the run's end
  json module_command(ModuleCommand::Kind kind, int id);
  json modules_doc(const StateSnapshot::Values& v) const;
  void post_end(const RunEnd& end);  // loop thread
  void writer_main();
  void planner_main();
  void publish_snapshot(Mode mode);
  // The CAN backends start halted (setup leaves the modules on their brakes), and so does the
  // simulated arm under server.idle: brake.
  bool starts_braked() const { return scene.server.idle == "brake" || driver != nullptr; }
  void record_end(const RunEnd& end, std::vector<RunLogRow>& pending_rows);
  void flush(ActiveRun* run, std::vector<RunLogRow>& rows, control::RunMetrics* metrics);
  void run_plan(const PlanJob& job);
  json status_doc() const;
  Mode mode() const {
    return static_cast<Mode>(static_cast<int>(snapshot.read()[StateSnapshot::MODE]));
  }
  std::unique_ptr<ActiveRun> prepare_run(const json& request);
  control::RunMetrics metrics{1 << 16};  // writer thread
  // Live tool error of the active run (writer writes, status readers read).
  std::atomic<double> max_e_live{0.0}, last_e_live{0.0};

  // The camera (its own thread; last, so that it stops before what its truth reader reads).
  std::unique_ptr<CameraService> camera;
  void open_camera();
  // `run_camera`: the camera run's own frame times (acquisition, processing), when it has them.
  json cycle_doc(const StateSnapshot::Values& v,
                 const std::optional<std::pair<double, double>>& run_camera) const;
};

namespace {

json make_scene_doc(const Scene& s) {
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

Vec2 start_pose(const Scene& s) {
  const auto rest = rest_pose(s.robot);
  return rest ? *rest : Vec2(0.5 * (s.robot.q_min + s.robot.q_max));
}

BackendParts make_operator_backend(const Scene& scene, const OperatorOptions& opts,
                                   std::unique_ptr<FeedbackSwitch>& feedback_switch) {
  const hardware::BackendSpec spec =
      hardware::BackendSpec::parse(opts.backend == "simulated" ? "sim" : opts.backend);
  BackendOptions o;
  std::vector<std::string> bus_faults;  // the emulator's; a loop stall is the operator's own
  for (const std::string& f : opts.faults) {
    if (!is_loop_stall(f)) bus_faults.push_back(f);
  }
  o.faults = parse_faults(spec, bus_faults);
  o.dt = scene.control.dt;
  o.start_pose = start_pose(scene);  // the emulated arm rests in its rest pose
  BackendParts b = make_backend(scene, spec, o);
  if (b.sim) {
    // The loop drives the plant through the switch, so that a run may close the loop through
    // the camera; the wall clock advances whichever is active.
    feedback_switch = std::make_unique<FeedbackSwitch>(*b.sim, scene.hardware.loop_watchdog);
    b.sim_clock = std::make_unique<control::WallClock>(*feedback_switch, o.dt);
    b.robot = feedback_switch.get();
    b.truth = feedback_switch.get();
    b.clock = b.sim_clock.get();
  } else {
    // The modules through the switch too: a run may close the loop through the camera rendering
    // the emulated plant (session_camera()).
    feedback_switch = std::make_unique<FeedbackSwitch>(b.hw->driver());
    b.robot = feedback_switch.get();
  }
  return b;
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

}  // namespace

Operator::Impl::Impl(const OperatorOptions& opts)
    : options(opts),
      loop_stall(parse_loop_stall(opts.faults)),
      scene(load_scene(opts.scene_path)),
      store(opts.data_dir),
      backend(make_operator_backend(scene, opts, feedback_switch)),
      robot(*backend.robot),
      clock(*backend.clock),
      runner(scene.robot, robot, backend.truth, clock, sink),
      hold(scene.robot, scene.control.pid, scene.control.dt) {
  scene_doc = make_scene_doc(scene);
  camera_feedback_offered = session_camera(backend).plant != nullptr;
  // Every backend stops as the scene's safe_stop: says (streaks, a joint limit ahead, the ramp or
  // hold before the halt), so that a stop looks in simulation as it does on the arm. What follows
  // a completed trajectory is the server's idle policy (server.idle: hold or brake), not a halt.
  runner.set_safe_stop(session_policy(scene, LoopKind::Server));
  const Vec2 q0 = start_pose(scene);
  if (backend.sim) {
    // The simulated arm starts at rest in its rest pose, held there.
    Vec4 x0;
    x0 << q0 + scene.plant.joint_offsets, Vec2::Zero();
    backend.sim->reset(x0, 0.0);
    hold.set_target(q0);
    if (scene.server.idle == "brake") robot.safe_stop();
  } else {
    // The modules start halted, on their brakes, until a run releases them.
    driver = &backend.hw->driver();
    driver->read_module_states();  // as setup left them (halted), for the status
    control::JointState js;
    if (robot.read_state(js) != control::RobotStatus::Ok) {
      throw Error(ErrorKind::Io, "backend",
                  std::string("reading the arm failed: ") + robot.fault_reason());
    }
    hold.set_target(js.q);
  }
  for (const std::string& id : store.aborted_at_open()) {
    last_stop_reason = "run " + id + " was aborted: the server ended while it ran";
  }
  const double dog_timeout = scene.hardware.loop_watchdog;
  if (FeedbackSwitch* fs = backend.sim ? feedback_switch.get() : nullptr) {
    watchdog = std::make_unique<hardware::LoopWatchdog>(dog_timeout, [fs] { fs->watchdog_halt(); });
  } else if (hardware::PowerCubeDriver* d = driver) {
    watchdog = std::make_unique<hardware::LoopWatchdog>(dog_timeout, [d] { d->watchdog_halt(); });
  }
  // What the loop starts in, so that a status read before its first tick tells the truth.
  publish_snapshot(starts_braked() ? Mode::Braked : Mode::Holding);
  open_camera();
  loop_thread = std::thread([this] { loop_main(); });
  writer_thread = std::thread([this] { writer_main(); });
  planner_thread = std::thread([this] { planner_main(); });
}

Operator::Impl::~Impl() = default;

void Operator::Impl::open_camera() {
  std::string spec = options.camera;
  if (spec.empty()) spec = scene_camera_source(scene);
  if (spec == "none") return;
  CameraServiceOptions o;
  o.spec = spec;
  // The synthetic camera sees the arm as it really is: the plant's truth (encoder convention)
  // plus the joint offsets the encoders cannot see, read from the loop's lock-free snapshot.
  const Vec2 offsets = backend.truth != nullptr ? scene.plant.joint_offsets : Vec2::Zero();
  camera = std::make_unique<CameraService>(scene, o, [this, offsets] {
    const StateSnapshot::Values v = snapshot.read();
    ArmTruth a;
    a.t = v[StateSnapshot::T];
    a.q = Vec2(v[StateSnapshot::QT1], v[StateSnapshot::QT2]) + offsets;
    a.qd = Vec2(v[StateSnapshot::QD1], v[StateSnapshot::QD2]);
    return a;
  });
}

// The paper's Figure 9: what one sampling instance costs, by part. With the camera on its own
// thread the parts overlap in time rather than add up; the shares say where the work goes.
json Operator::Impl::cycle_doc(const StateSnapshot::Values& v,
                               const std::optional<std::pair<double, double>>& run_camera) const {
  // During a camera run, the run's own camera (rendered and measured on its camera thread) is
  // the cycle's; otherwise the preview camera's figures.
  CameraService::CycleTimes c = camera ? camera->cycle_times() : CameraService::CycleTimes{};
  if (run_camera) c = {run_camera->first, run_camera->second};
  const char* source = run_camera ? "run" : camera ? "preview" : "none";
  const double controller = v[StateSnapshot::STEP], io = v[StateSnapshot::IO];
  const double total = c.acquisition + c.processing + controller + io;
  auto share = [total](double x) { return total > 0 ? x / total : 0.0; };
  return json{{"acquisition", c.acquisition},
              {"image_processing", c.processing},
              {"controller", controller},
              {"io", io},
              {"total", total},
              {"camera_source", source},
              {"shares",
               {{"acquisition", share(c.acquisition)},
                {"image_processing", share(c.processing)},
                {"controller", share(controller)},
                {"io", share(io)}}}};
}

void Operator::Impl::publish_snapshot(Mode m) {
  StateSnapshot::Values v;
  const control::JointState& s = runner.last_measurement();
  const control::LoopTiming& t = runner.timing();
  const Vec2 qt = backend.truth != nullptr ? backend.truth->true_angles() : s.q;
  const Vec2& u = runner.last_command();
  double io = 0.0;
  std::array<double, 6> mods{};
  if (driver != nullptr) {
    io = driver->stats().last_read_time + driver->stats().last_apply_time;
    for (std::size_t i = 0; i < 2; ++i) {
      const hardware::ModuleStatus& ms = driver->modules()[i];
      mods[3 * i] = static_cast<double>(ms.state);
      mods[3 * i + 1] = static_cast<double>(ms.short_state);
      mods[3 * i + 2] = ms.state_known ? 1.0 : 0.0;
    }
  }
  v.v = {s.t,
         s.q[0],
         s.q[1],
         s.qd[0],
         s.qd[1],
         u[0],
         u[1],
         qt[0],
         qt[1],
         static_cast<double>(static_cast<int>(m)),
         static_cast<double>(runner.run_samples()),
         runner.phase() == control::RunPhase::Approach ? 0.0 : 1.0,
         static_cast<double>(t.ticks),
         static_cast<double>(t.missed_deadlines),
         static_cast<double>(t.dropped_samples),
         t.last_lateness,
         t.max_lateness,
         t.last_step_time,
         t.max_step_time,
         clock.period(),
         io,
         mods[0],
         mods[1],
         mods[2],
         mods[3],
         mods[4],
         mods[5]};
  snapshot.write(v);
}

void Operator::Impl::post_end(const RunEnd& end) {
  // Never full in practice (one end per run; the writer drains them every 5 ms), but a run's end
  // must not be lost: then the loop yields until there is room.
  while (!ends.try_push(end)) std::this_thread::yield();
}

void Operator::Impl::loop_main() {
  {
    // Memory is locked once for the process (armop serve), not per thread.
    const std::string sched = prepare_realtime_thread(/*lock_memory=*/false);
    std::lock_guard<std::mutex> lock(runs_mutex);
    loop_scheduling = sched;
  }
  ActiveRun* run = nullptr;
  std::stop_token token;
  bool braked = starts_braked();
  while (!quit.load(std::memory_order_acquire)) {
    if (run == nullptr) {
      if (ActiveRun* next = pending.exchange(nullptr, std::memory_order_acq_rel)) {
        if (braked) {
          if (watchdog) watchdog->disarm();  // a CAN release is setup: it blocks for a while
          braked = robot.release() != control::RobotStatus::Ok;
          if (!braked && watchdog) watchdog->rearm();
        }
        if (braked) {
          fault.store(true, std::memory_order_release);
          post_end(
              {next, control::LoopStatus::Faulted, "the robot refused to release its brakes", 0});
        } else {
          run = next;
          token = run->stop.get_token();
          // Camera feedback (vision, fused): the loop switches to the session's camera decorator
          // at the start and back to the encoders before it reports the end; afterwards the
          // writer reads its statistics.
          feedback_switch->use(run->session->camera_backend());
          run->session->attach();
          if (run->dt() != clock.period()) runner.retime(run->dt());
          runner.begin(run->session->program());
        }
      }
      if (ModuleCommand* c = module_request.exchange(nullptr, std::memory_order_acq_rel)) {
        if (watchdog) watchdog->disarm();
        do_module_command(*c, braked);
      }
      if (clear_fault_request.exchange(false, std::memory_order_acq_rel)) {
        if (watchdog) watchdog->disarm();
        if (robot.release() == control::RobotStatus::Ok) {
          if (watchdog) watchdog->rearm();
          fault.store(false, std::memory_order_release);
          idle_fault.store(false, std::memory_order_release);
          braked = false;
          hold.set_target(runner.last_measurement().q);
        }
      }
    }
    const bool holding = !braked && !fault.load(std::memory_order_relaxed);
    const std::uint32_t samples_before = runner.run_samples();
    const control::LoopStatus status = runner.tick(holding ? &hold : nullptr, token);
    if (run != nullptr) note_stop_tick(*run, status, samples_before);
    if (watchdog) {
      // Watched while the loop commands the arm; braked, a stall changes nothing.
      if (run != nullptr || holding) {
        watchdog->arm();  // and kick
      } else {
        watchdog->disarm();
      }
    }
    if (run != nullptr && loop_stall.duration > 0.0 && !loop_stall.done &&
        static_cast<double>(runner.run_samples()) * run->dt() >= loop_stall.after) {
      loop_stall.done = true;
      // The injected fault (--fault loop-stall): the loop thread is off the CPU for a while.
      std::this_thread::sleep_for(std::chrono::duration<double>(loop_stall.duration));
    }
    if (run == nullptr && holding && robot.fault_reason()[0] != '\0') {
      // A fault while holding between runs: halt, latch it, say why.
      robot.safe_stop();  // its stop sequence reads the state words that name the fault
      idle_fault_text.write(robot.fault_reason());
      braked = true;
      idle_fault.store(true, std::memory_order_release);
      fault.store(true, std::memory_order_release);
    }
    if (run != nullptr && runner.run_samples() == 1 &&
        run->loop_start_ns.load(std::memory_order_relaxed) == 0) {
      run->loop_start_ns.store(wall_ns(), std::memory_order_release);  // just after sample 0
    }
    if (run != nullptr && status != control::LoopStatus::Running) {
      const bool ok = status == control::LoopStatus::Completed;
      const bool camera_run = feedback_switch && feedback_switch->camera_active();
      feedback_switch->use(nullptr);  // the encoders again, between runs
      run->session->detach();
      if (clock.period() != scene.control.dt) runner.retime(scene.control.dt);
      if (ok && driver != nullptr && !driver->enabled()) {
        braked = true;  // the modules ended halted
      } else if (ok && scene.server.idle == "brake") {
        robot.safe_stop();
        braked = true;
      } else if (ok) {
        // After camera feedback the last measurement was the camera's (true angles): hold where
        // the encoders see the arm, or the hold would move it by the joint offsets.
        control::JointState js;
        if (camera_run && robot.read_state(js) == control::RobotStatus::Ok) {
          hold.set_target(js.q);
        } else {
          hold.set_target(runner.last_measurement().q);
        }
      } else {
        braked = true;  // the runner brought the robot to a safe stop
        if (status == control::LoopStatus::Faulted) {
          idle_fault.store(false, std::memory_order_release);
          fault.store(true, std::memory_order_release);
        }
      }
      run->halted = runner.halt_tick() != UINT64_MAX;
      if (run->stop_ticks == 0) run->stop_after = runner.run_samples();
      post_end({run, status, runner.stop_reason(), runner.run_samples()});
      run = nullptr;
      token = {};
    }
    Mode m = Mode::Holding;
    if (fault.load(std::memory_order_relaxed)) {
      m = Mode::Fault;
    } else if (run != nullptr) {
      m = Mode::Running;
    } else if (braked) {
      m = Mode::Braked;
    }
    publish_snapshot(m);
  }
  // Shutdown: a moving robot is brought to a safe stop before the loop ends.
  if (run != nullptr) {
    robot.safe_stop();
    runner.abandon();  // the writer frees the run once it has recorded its end
    run->halted = true;
    if (run->stop_ticks == 0) run->stop_after = runner.run_samples();
    feedback_switch->use(nullptr);
    run->session->detach();
    post_end(
        {run, control::LoopStatus::Stopped, "stopped: the server shut down", runner.run_samples()});
  }
  if (watchdog) watchdog->disarm();
  loop_exited.store(true, std::memory_order_release);
}

void Operator::Impl::note_stop_tick(ActiveRun& run, control::LoopStatus status,
                                    std::uint32_t samples_before) {
  // A tick of the stop sequence runs no controller sample; it follows the stop's detection. A
  // fault during the sequence halts without applying that tick's current.
  if (runner.stop_detected_tick() == UINT64_MAX || runner.run_samples() != samples_before ||
      status == control::LoopStatus::Faulted) {
    return;
  }
  if (run.stop_ticks == 0) run.stop_after = samples_before;
  if (run.stop_ticks < run.stop_currents.size()) {
    run.stop_currents[run.stop_ticks] = runner.last_command();
  }
  ++run.stop_ticks;
}

void Operator::Impl::do_module_command(ModuleCommand& c, bool& braked) {
  // Setup calls block and allocate: they run between runs only, never while a run goes.
  try {
    if (driver == nullptr) throw Error(ErrorKind::NotFound, "id", "this backend has no modules");
    driver->safe_stop();  // every module halted (brakes on) before one is touched
    braked = true;
    if (c.kind == ModuleCommand::Kind::Reset) {
      driver->reset_modules(c.module);
      driver->halt_modules();  // a reset releases the brakes: keep the arm on them
    } else {
      driver->home_modules(false, c.module);  // ends halted
    }
    driver->read_module_states();
    if (driver->acknowledge_fault()) {
      fault.store(false, std::memory_order_release);
      idle_fault.store(false, std::memory_order_release);
    }
  } catch (const std::exception& e) {
    c.error = e.what();
  }
  runner.retime(clock.period());  // the blocking calls took many periods: a fresh time base
  c.done.store(true, std::memory_order_release);
}

void Operator::Impl::flush(ActiveRun* run, std::vector<RunLogRow>& rows, control::RunMetrics* m) {
  if (rows.empty() || run == nullptr) return;
  try {
    store.append_samples(run->id, rows);
  } catch (const std::exception& e) {
    // The log cannot be kept (the disk full, an I/O error): the run stops safely (the loop's
    // stop sequence, as for an operator's stop) and its end says why; the stream goes on.
    if (run->storage_error.empty()) {
      run->storage_error = e.what();
      run->stop.request_stop();
    }
    std::lock_guard<std::mutex> lock(runs_mutex);
    last_stop_reason = std::string("storing samples failed: ") + e.what();
  }
  if (m != nullptr) {
    double max_e = max_e_live.load(std::memory_order_relaxed);
    for (const RunLogRow& r : rows) {
      m->add(r);
      if (r.phase == control::RunPhase::Trajectory) max_e = std::max(max_e, r.e_ee);
    }
    max_e_live.store(max_e, std::memory_order_relaxed);
    last_e_live.store(rows.back().e_ee, std::memory_order_relaxed);
  }
  json ev = samples_json(run->id, rows.front().k, rows);
  // For latency figures: when the run's first sample ran and when this batch left the server.
  ev["t0_ns"] = run->loop_start_ns.load(std::memory_order_acquire);
  ev["dt"] = run->dt();
  ev["published_ns"] = wall_ns();
  hub.publish("samples", ev.dump());
  rows.clear();
}

void Operator::Impl::record_end(const RunEnd& end, std::vector<RunLogRow>& rows) {
  flush(end.run, rows, &metrics);
  const control::RunSummary summary = control::finish_summary(metrics, end.status, end.reason);
  std::string outcome = control::to_string(end.status);
  std::string reason = end.reason != nullptr ? end.reason : "";
  if (!end.run->storage_error.empty()) {
    reason = "storing samples failed (" + end.run->storage_error + "): the run was " +
             outcome + " safely" + (reason.empty() ? "" : " (" + reason + ")");
  }
  json metrics = metrics_json(summary);
  if (const control::CameraFeedback* v = end.run->session->camera_backend()) {
    metrics["camera"] = camera_stats_json(v->stats());
  }
  if (end.status != control::LoopStatus::Completed) {
    metrics["stop_sequence"] = stop_sequence_json(*end.run);
  }
  const std::int64_t ended = now_ms();
  try {
    store.finish_run(end.run->id, outcome, reason, metrics.dump(), ended);
  } catch (const std::exception& e) {
    reason += std::string(reason.empty() ? "" : "; ") + "recording the end failed: " + e.what();
    StoredRun r;
    r.id = end.run->id;
    r.plan_id = end.run->plan_id;
    r.settings_json = end.run->settings.dump();
    r.started_ms = end.run->started_ms;
    r.ended_ms = ended;
    r.outcome = outcome;
    r.stop_reason = reason;
    r.metrics_json = metrics.dump();
    std::lock_guard<std::mutex> lock(runs_mutex);
    unrecorded_ends[r.id] = std::move(r);
  }
  hub.publish("run", json{{"id", end.run->id},
                          {"event", "ended"},
                          {"outcome", outcome},
                          {"stop_reason", reason},
                          {"metrics", metrics}}
                         .dump());
  std::lock_guard<std::mutex> lock(runs_mutex);
  if (!reason.empty()) last_stop_reason = reason;
  if (current.get() == end.run) current.reset();
}

json Operator::Impl::stop_sequence_json(const ActiveRun& run) const {
  const control::SafeStopPolicy& p = scene.safe_stop.policy;
  json u = json::array();
  for (std::size_t i = 0; i < std::min(run.stop_ticks, run.stop_currents.size()); ++i) {
    u.push_back(vec2_json(run.stop_currents[i]));
  }
  return json{{"mode", p.mode == control::SafeStopPolicy::Mode::Hold ? "hold" : "ramp"},
              {"duration", p.duration},
              {"after_samples", run.stop_after},
              {"ticks", run.stop_ticks},
              {"u", std::move(u)},
              {"halted", run.halted}};
}

void Operator::Impl::writer_main() {
  using Clock = std::chrono::steady_clock;
  std::vector<RunLogRow> batch;
  batch.reserve(1024);
  ActiveRun* batch_run = nullptr;
  auto last_flush = Clock::now();
  auto last_state = Clock::now();
  bool announced_trajectory = false;
  for (;;) {
    const bool loop_done = loop_exited.load(std::memory_order_acquire);
    RunLogRow row;
    while (samples.try_pop(row)) {
      if (row.k == 0) {
        // A new run's first sample: the run that the loop published (or the last one, if it
        // already ended within this drain).
        std::lock_guard<std::mutex> lock(runs_mutex);
        batch_run = current.get();
        metrics.reset();
        max_e_live.store(0.0);
        last_e_live.store(0.0);
        announced_trajectory = false;
      }
      if (!announced_trajectory && row.phase == control::RunPhase::Trajectory && batch_run) {
        announced_trajectory = true;
        hub.publish("run", json{{"id", batch_run->id}, {"event", "trajectory"}}.dump());
      }
      batch.push_back(row);
      if (batch.size() >= 500) {
        flush(batch_run, batch, &metrics);
        last_flush = Clock::now();
      }
    }
    RunEnd end;
    while (ends.try_pop(end)) {
      // Rows of this run still in the ring were pushed before its end: drain them first.
      while (samples.try_pop(row)) batch.push_back(row);
      if (end.samples == 0) {
        std::lock_guard<std::mutex> lock(runs_mutex);
        batch_run = end.run;
        metrics.reset();
      }
      record_end(end, batch);
      batch_run = nullptr;
    }
    const auto now = Clock::now();
    if (now - last_flush >= std::chrono::milliseconds(100)) {
      flush(batch_run, batch, &metrics);
      last_flush = now;
    }
    if (now - last_state >= std::chrono::milliseconds(40)) {
      last_state = now;
      const StateSnapshot::Values v = snapshot.read();
      const Vec2 q(v[StateSnapshot::Q1], v[StateSnapshot::Q2]);
      json st{{"t", v[StateSnapshot::T]},
              {"mode", to_string(static_cast<Mode>(static_cast<int>(v[StateSnapshot::MODE])))},
              {"q", vec2_json(q)},
              {"qd", json::array({v[StateSnapshot::QD1], v[StateSnapshot::QD2]})},
              {"u", json::array({v[StateSnapshot::U1], v[StateSnapshot::U2]})},
              {"tool", vec2_json(end_effector(scene.robot, q))},
              {"elbow", vec2_json(joint_points(scene.robot, q).elbow)},
              {"k", static_cast<std::uint64_t>(v[StateSnapshot::RUN_K])}};
      {
        // Under the lock: the writer itself frees an ended run, and only under this lock.
        std::lock_guard<std::mutex> lock(runs_mutex);
        st["run_id"] = current ? json(current->id) : json(nullptr);
      }
      hub.publish("state", st.dump());
    }
    if (loop_done && samples.empty() && ends.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  flush(batch_run, batch, &metrics);
}

// --- plans -------------------------------------------------------------------------------------

void Operator::Impl::planner_main() {
  for (;;) {
    PlanJob job;
    {
      std::unique_lock<std::mutex> lock(plans_mutex);
      plans_cv.wait(lock, [&] { return stopping.load() || !plan_queue.empty(); });
      if (stopping.load()) return;
      job = std::move(plan_queue.front());
      plan_queue.pop_front();
      running_plan = &job;
    }
    run_plan(job);
  }
}

namespace {

PlanRequest plan_request_from(const json& request, const RunStore& store, std::string& path_id,
                              std::string& candidate) {
  // {"auto": {"from", "to", "planner"?, "time"?, "seed"?}} is the same as those keys beside
  // "auto": true.
  json j = request;
  if (request.is_object() && request.contains("auto") && request["auto"].is_object()) {
    j["auto"] = true;
    for (const auto& [key, value] : request["auto"].items()) {
      if (key != "from" && key != "to" && key != "planner" && key != "time" && key != "seed") {
        bad_field("auto." + key, "unknown key in auto (from, to, planner, time, seed)");
      }
      if (request.contains(key)) bad_field(key, key + " is given both in auto and beside it");
      j[key] = value;
    }
  }
  only_keys(j, {"path_id", "candidate", "elbow", "tolerance_mm", "duration", "time_scale",
                "svg_origin", "svg_scale", "from", "to", "auto", "planner", "time", "seed"});
  PlanRequest req;
  if (j.contains("auto")) {
    if (!j["auto"].is_boolean()) bad_field("auto", "auto must be true or false");
    req.auto_plan = j["auto"].get<bool>();
  }
  if (auto p = string_field(j, "planner")) {
    if (p->empty()) bad_field("planner", "planner must not be empty");
    req.planner = *p;
  }
  req.planning_time = number_field(j, "time");
  if (j.contains("seed")) {
    const json& sd = j["seed"];
    if (!sd.is_number_integer() || sd.get<std::int64_t>() < 0 ||
        sd.get<std::int64_t>() > std::int64_t{0xFFFFFFFF}) {
      bad_field("seed", "seed must be an integer from 0 to 4294967295");
    }
    req.seed = static_cast<std::uint32_t>(sd.get<std::int64_t>());
  }
  if (auto e = string_field(j, "elbow")) {
    if (*e != "up" && *e != "down") bad_field("elbow", "elbow must be \"up\" or \"down\"");
    req.elbow = elbow_from_string(*e);
  }
  if (auto t = number_field(j, "tolerance_mm")) {
    if (!(*t > 0)) bad_field("tolerance_mm", "tolerance_mm must be > 0");
    req.tolerance = *t * 1e-3;
  }
  if (auto d = number_field(j, "duration")) {
    if (!(*d > 0)) bad_field("duration", "duration must be > 0 s");
    req.duration = *d;
  }
  if (auto ts = number_field(j, "time_scale")) {
    if (!(*ts >= 1.0)) bad_field("time_scale", "time_scale must be >= 1");
    req.time_scale = *ts;
  }
  req.svg_origin = point_field(j, "svg_origin");
  if (auto s = number_field(j, "svg_scale")) {
    if (!(*s > 0)) bad_field("svg_scale", "svg_scale must be > 0");
    req.svg_scale = *s;
  }
  req.from = point_field(j, "from");
  req.to = point_field(j, "to");
  if (auto p = string_field(j, "path_id")) {
    if (!RunStore::plausible_id(*p)) throw Error(ErrorKind::NotFound, "path_id", "no path " + *p);
    const auto stored = store.path(*p);
    if (!stored) throw Error(ErrorKind::NotFound, "path_id", "no path " + *p);
    path_id = *p;
    req.svg = stored->svg;
    req.svg_name = stored->name;
    if (auto c = string_field(j, "candidate")) {
      candidate = *c;
      // Candidates without an SVG id are named "#<n>" (1-based, document order).
      if (c->size() > 1 && (*c)[0] == '#' &&
          c->find_first_not_of("0123456789", 1) == std::string::npos && c->size() < 8) {
        req.path_index = std::stoul(c->substr(1));
      } else {
        req.path_id = *c;
      }
    }
  } else if (j.contains("candidate")) {
    bad_field("candidate", "candidate needs path_id");
  }
  validate_plan_request(req);
  return req;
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

json point3_json(const Eigen::Vector3d& p) { return json::array({p.x(), p.y(), p.z()}); }

// The auto plan's own figures beside plan_result_json's: its paragraph (auto_plan_summary), the
// planner's report and the minimum clearance along the trajectory with where it is reached.
void add_auto_report(json& result, const Scene& scene,
                     const planner::AutoPlannedTrajectory& planned) {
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
}

json error_json(const std::exception& e) {
  if (const auto* err = dynamic_cast<const Error*>(&e)) {
    return json{{"error", err->what()}, {"kind", to_string(err->kind())}, {"field", err->field()}};
  }
  if (dynamic_cast<const ConfigError*>(&e) != nullptr) {
    return json{{"error", e.what()}, {"kind", "invalid_input"}, {"field", ""}};
  }
  // Not the request's fault: an unexpected exception is internal (500) everywhere; its words go to
  // the log, not to the client.
  spdlog::error("plan: unexpected failure: {}", e.what());
  return json{{"error", "internal error while planning"}, {"kind", to_string(ErrorKind::Internal)},
              {"field", ""}};
}

}  // namespace

void Operator::Impl::run_plan(const PlanJob& job) {
  auto progress = [&](const char* status, double p, const json* error) {
    {
      std::lock_guard<std::mutex> lock(plans_mutex);
      plan_progress[job.id] = p;
    }
    json ev{{"id", job.id}, {"status", status}, {"progress", p}};
    if (error != nullptr) ev["error"] = *error;
    hub.publish("plan", ev.dump());
  };
  store.update_plan(job.id, "running", "", "");
  progress("running", 0.0, nullptr);
  try {
    std::string path_id, candidate;
    PlanRequest req = plan_request_from(job.request, store, path_id, candidate);
    planner::PlanProgress hook;
    hook.cancel = job.cancel.get_token();
    // Progress events at most every 2 %: the adaptive loop may report often.
    double last_reported = 0.0;
    hook.report = [&](double fraction, std::string_view) {
      if (fraction - last_reported >= 0.02 && fraction < 1.0) {
        last_reported = fraction;
        progress("running", fraction, nullptr);
      }
    };
    req.progress = &hook;
    json result;
    std::string csv;
    if (req.auto_plan) {
      const planner::AutoPlannedTrajectory planned = plan_auto(scene, req);
      result = plan_result_json(planned.planned, scene, false);
      add_auto_report(result, scene, planned);
      csv = to_trajectory_csv(planned.planned.trajectory, scene.robot);
    } else {
      const planner::PlannedTrajectory planned = ::armop::plan(scene, req);
      result = plan_result_json(planned, scene, req.svg.has_value());
      csv = to_trajectory_csv(planned.trajectory, scene.robot);
    }
    store.update_plan(job.id, "done", result.dump(), csv);
    progress("done", 1.0, nullptr);
  } catch (const std::exception& e) {
    const json err = error_json(e);
    const auto* typed = dynamic_cast<const Error*>(&e);
    const char* status =
        typed != nullptr && typed->kind() == ErrorKind::Cancelled ? "cancelled" : "failed";
    store.update_plan(job.id, status, json{{"error", err}}.dump(), "");
    progress(status, 1.0, &err);
  }
  std::lock_guard<std::mutex> lock(plans_mutex);
  running_plan = nullptr;
}

// --- runs ----------------------------------------------------------------------------------------

std::unique_ptr<ActiveRun> Operator::Impl::prepare_run(const json& j) {
  only_keys(j, {"plan_id", "controller", "prediction", "feedback", "dt", "horizon"});
  const auto plan_id = string_field(j, "plan_id");
  if (!plan_id) bad_field("plan_id", "plan_id is required");
  if (!RunStore::plausible_id(*plan_id)) {
    throw Error(ErrorKind::NotFound, "plan_id", "no plan " + *plan_id);
  }
  const auto plan = store.plan(*plan_id);
  if (!plan) throw Error(ErrorKind::NotFound, "plan_id", "no plan " + *plan_id);
  if (plan->status != "done") {
    throw Error(ErrorKind::Conflict, "plan_id",
                "plan " + *plan_id + " is " + plan->status + ", not done: it cannot be run");
  }
  ControllerChoice choice;
  choice.controller = string_field(j, "controller");
  if (choice.controller && *choice.controller != "mpc" && *choice.controller != "pid" &&
      *choice.controller != "ff") {
    bad_field("controller", "controller must be mpc, pid or ff");
  }
  if (auto p = string_field(j, "prediction")) {
    if (*p == "frozen") {
      choice.prediction = control::Prediction::Frozen;
    } else if (*p == "varying" || *p == "time_varying") {
      choice.prediction = control::Prediction::TimeVarying;
    } else {
      bad_field("prediction", "prediction must be frozen or varying");
    }
  }
  std::string feedback = "encoder";
  if (auto f = string_field(j, "feedback")) {
    if (*f != "encoder" && *f != "vision" && *f != "fused") {
      bad_field("feedback", "feedback must be encoder, vision or fused, got '" + *f + "'");
    }
    feedback = *f;
  }
  choice.feedback = feedback;  // the controller's estimator takes the camera's noise
  if (auto dt = number_field(j, "dt")) {
    if (!(*dt > 0)) bad_field("dt", "dt must be > 0 s");
    choice.dt = *dt;
  }
  if (j.contains("horizon") && !j["horizon"].is_null()) {
    if (!j["horizon"].is_number_integer() || j["horizon"].get<int>() < 1 ||
        j["horizon"].get<int>() > control::MpcConfig::kMaxHorizon) {
      bad_field("horizon", "horizon must be an integer 1..200");
    }
    choice.horizon = j["horizon"].get<int>();
  }
  const std::string kind = choice.controller.value_or(scene.control.controller);
  if (kind != "mpc" && (choice.prediction || choice.horizon)) {
    bad_field(choice.prediction ? "prediction" : "horizon",
              "prediction and horizon apply to the mpc controller only");
  }

  auto run = std::make_unique<ActiveRun>();
  run->plan_id = *plan_id;
  Trajectory planned;
  try {
    planned = parse_trajectory_csv(plan->trajectory_csv, "plan " + *plan_id);
  } catch (const std::exception& e) {
    throw Error(ErrorKind::Io, "plan_id",
                std::string("the stored plan is unreadable: ") + e.what());
  }
  // Where the arm is now decides whether an approach move comes first. The arm holds still
  // between runs, so the state read here is where the run will start.
  const StateSnapshot::Values v = snapshot.read();
  const Vec2 q_now(v[StateSnapshot::Q1], v[StateSnapshot::Q2]);
  // The loop closes through pixels where there is a simulated plant (sim, emulated): the synthetic
  // camera renders its true state at each exposure, published to the run's camera thread.
  SessionCamera camera = session_camera(backend);
  camera.camera_thread = true;  // the loop never renders
  run->session = std::make_unique<RunSession>(scene, planned, choice, q_now, camera);
  const RunSession& session = *run->session;
  run->settings = json{{"controller", session.controller_description()},
                       {"kind", kind},
                       {"dt", session.dt()},
                       {"feedback", feedback},
                       {"approach", session.approach()}};
  if (choice.prediction) run->settings["prediction"] = control::to_string(*choice.prediction);
  if (choice.horizon) run->settings["horizon"] = *choice.horizon;
  if (!session.warnings().empty()) run->settings["warnings"] = session.warnings();
  if (session.camera_backend()) run->settings["camera"] = session.camera_description();
  // Room for the stop sequence's currents (the loop allocates nothing): the policy's ticks.
  const double stop_duration = scene.safe_stop.policy.duration;
  const auto stop_ticks = static_cast<std::size_t>(std::ceil(stop_duration / run->dt() - 1e-9));
  run->stop_currents.assign(std::max<std::size_t>(stop_ticks, 1) + 1, Vec2::Zero());
  return run;
}

json Operator::Impl::status_doc() const {
  const StateSnapshot::Values v = snapshot.read();
  const Vec2 q(v[StateSnapshot::Q1], v[StateSnapshot::Q2]);
  const Mode m = static_cast<Mode>(static_cast<int>(v[StateSnapshot::MODE]));
  json robot_doc{{"mode", to_string(m)},
                 {"t", v[StateSnapshot::T]},
                 {"q", vec2_json(q)},
                 {"qd", json::array({v[StateSnapshot::QD1], v[StateSnapshot::QD2]})},
                 {"u", json::array({v[StateSnapshot::U1], v[StateSnapshot::U2]})},
                 {"tool", vec2_json(end_effector(scene.robot, q))},
                 {"q_true", json::array({v[StateSnapshot::QT1], v[StateSnapshot::QT2]})}};
  json run_doc = nullptr;
  std::string reason;
  std::optional<std::pair<double, double>> run_camera;
  {
    std::lock_guard<std::mutex> lock(runs_mutex);
    reason = last_stop_reason;
    double acquisition = 0.0, processing = 0.0;
    const control::JointCamera* cam = current ? current->session->camera() : nullptr;
    if (cam != nullptr && cam->frame_times(acquisition, processing)) {
      run_camera.emplace(acquisition, processing);
    }
    if (current) {
      const double k = v[StateSnapshot::RUN_K];
      const double total = static_cast<double>(std::max<std::size_t>(current->total_samples(), 1));
      run_doc = json{{"id", current->id},
                     {"plan_id", current->plan_id},
                     {"phase", v[StateSnapshot::PHASE] == 0.0 ? "approach" : "trajectory"},
                     {"k", static_cast<std::uint64_t>(k)},
                     {"samples", current->total_samples()},
                     {"progress", std::min(1.0, k / total)},
                     {"elapsed", k * current->dt()},
                     {"duration", current->duration()},
                     {"feedback", current->settings.value("feedback", "encoder")},
                     {"e_ee", last_e_live.load(std::memory_order_relaxed)},
                     {"max_e_ee", max_e_live.load(std::memory_order_relaxed)}};
    }
  }
  const double ticks = v[StateSnapshot::TICKS];
  std::string scheduling;
  {
    std::lock_guard<std::mutex> lock(runs_mutex);
    scheduling = loop_scheduling;
  }
  json loop_doc{{"period", v[StateSnapshot::PERIOD]},
                {"scheduling", scheduling},
                {"ticks", static_cast<std::uint64_t>(ticks)},
                {"missed_deadlines", static_cast<std::uint64_t>(v[StateSnapshot::MISSED])},
                {"dropped_samples", static_cast<std::uint64_t>(v[StateSnapshot::DROPPED])},
                {"lateness", v[StateSnapshot::LATENESS]},
                {"lateness_max", v[StateSnapshot::MAX_LATENESS]},
                {"step_time", v[StateSnapshot::STEP]},
                {"step_time_max", v[StateSnapshot::MAX_STEP]}};
  loop_doc["io_time"] = v[StateSnapshot::IO];
  loop_doc["watchdog"] = watchdog ? json(scene.hardware.loop_watchdog) : json(nullptr);
  loop_doc["cycle"] = cycle_doc(v, run_camera);
  json faults = json::array();
  if (m == Mode::Fault) {
    if (idle_fault.load(std::memory_order_acquire)) {
      const std::string why = idle_fault_text.read();
      faults.push_back("between runs: " + (why.empty() ? std::string("the robot reports a fault") : why));
    } else {
      faults.push_back(reason.empty() ? "the robot reports a fault" : reason);
    }
  }
  json backend_doc{{"kind", backend.spec.hardware() ? backend.spec.text : "sim"},
                   {"description", backend.description},
                   {"camera_feedback", camera_feedback_offered},
                   {"modules", modules_doc(v)}};
  return json{{"server",
               {{"robot", scene.name},
                {"scene", scene.path},
                {"backend", backend.spec.hardware() ? backend.spec.text : "simulated"},
                {"started_ms", started_ms}}},
              {"backend", backend_doc},
              {"camera", camera ? camera->status() : json(nullptr)},
              {"robot", robot_doc},
              {"run", run_doc},
              {"loop", loop_doc},
              {"faults", faults},
              {"last_stop_reason", reason}};
}

json Operator::Impl::modules_doc(const StateSnapshot::Values& v) const {
  namespace pc = hardware::pcube;
  json out = json::array();
  if (driver == nullptr) return out;
  const StateSnapshot::Field fields[2][3] = {
      {StateSnapshot::M1_STATE, StateSnapshot::M1_SHORT, StateSnapshot::M1_KNOWN},
      {StateSnapshot::M2_STATE, StateSnapshot::M2_SHORT, StateSnapshot::M2_KNOWN}};
  for (std::size_t j = 0; j < 2; ++j) {
    const auto state = static_cast<std::uint32_t>(v[fields[j][0]]);
    const auto short_state = static_cast<std::uint8_t>(v[fields[j][1]]);
    const bool known = v[fields[j][2]] != 0.0;
    char hex[16];
    std::snprintf(hex, sizeof hex, "0x%08x", state);
    out.push_back(json{{"id", scene.hardware.modules[j]},
                       {"joint", j + 1},
                       {"state", known ? json(hex) : json(nullptr)},
                       {"state_text", known ? json(pc::describe_state(state)) : json(nullptr)},
                       {"short_state", short_state},
                       {"short_state_text", pc::describe_short_state(short_state)},
                       {"error", known && (state & (pc::state::kError | pc::state::kFaultMask)) != 0},
                       {"homed", known && (state & pc::state::kHomeOk) != 0},
                       {"halted", known && (state & pc::state::kHalted) != 0}});
  }
  return out;
}

json Operator::Impl::module_command(ModuleCommand::Kind kind, int id) {
  if (driver == nullptr) {
    throw Error(ErrorKind::NotFound, "id",
                "the " + backend.description + " has no modules (start armop serve with a CAN "
                "backend: --backend emulated | socketcan:IF | socketcand:HOST:PORT)");
  }
  if (id != scene.hardware.modules[0] && id != scene.hardware.modules[1]) {
    throw Error(ErrorKind::NotFound, "id",
                "no module " + std::to_string(id) + " (modules " +
                    std::to_string(scene.hardware.modules[0]) + " and " +
                    std::to_string(scene.hardware.modules[1]) + ")");
  }
  ModuleCommand cmd;
  cmd.kind = kind;
  cmd.module = id;
  {
    // Under the start lock: no run starts while the command is handed over; start_run refuses
    // while module_busy.
    std::lock_guard<std::mutex> start_lock(shutdown_mutex);
    if (shut_down) throw Error(ErrorKind::Conflict, "", "the server is shutting down");
    std::lock_guard<std::mutex> lock(runs_mutex);
    if (current) {
      throw Error(ErrorKind::Conflict, "",
                  "run " + current->id + " is active; modules are reset or homed between runs");
    }
    if (module_busy.exchange(true)) {
      throw Error(ErrorKind::Conflict, "", "another module command is in progress");
    }
    module_request.store(&cmd, std::memory_order_release);
  }
  {
    struct Idle {
      std::atomic<bool>& busy;
      ~Idle() { busy.store(false); }
    } idle{module_busy};
    while (!cmd.done.load(std::memory_order_acquire)) {
      if (loop_exited.load(std::memory_order_acquire)) {
        ModuleCommand* mine = &cmd;
        if (module_request.compare_exchange_strong(mine, nullptr)) {
          throw Error(ErrorKind::Conflict, "", "the server is shutting down");
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
  if (!cmd.error.empty()) {
    throw Error(ErrorKind::Conflict, "id",
                std::string(kind == ModuleCommand::Kind::Reset ? "reset" : "homing") +
                    " of module " + std::to_string(id) + " failed: " + cmd.error);
  }
  // The loop publishes its snapshot after the command: wait for one that has it.
  const std::uint64_t ticks = static_cast<std::uint64_t>(snapshot.read()[StateSnapshot::TICKS]);
  for (int i = 0; i < 200 && static_cast<std::uint64_t>(snapshot.read()[StateSnapshot::TICKS]) <= ticks + 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  const json mods = modules_doc(snapshot.read());
  for (const json& mdoc : mods) {
    if (mdoc["id"].get<int>() == id) return mdoc;
  }
  return json::object();
}

// --- Operator ----------------------------------------------------------------------------------

namespace {
// Options checked before anything (store, backend, threads) is set up.
const OperatorOptions& validated(const OperatorOptions& o) {
  if (o.max_queued_plans < 1) {
    throw Error(ErrorKind::InvalidRequest, "max_queued_plans",
                "must be at least 1 (a queue of none could never take a plan)");
  }
  return o;
}
}  // namespace

Operator::Operator(const OperatorOptions& options)
    : impl_(std::make_unique<Impl>(validated(options))) {}

Operator::~Operator() { shutdown(); }

void Operator::shutdown() {
  Impl& s = *impl_;
  std::lock_guard<std::mutex> lock(s.shutdown_mutex);
  if (s.shut_down) return;
  s.shut_down = true;
  if (s.camera) s.camera->stop();
  {
    std::lock_guard<std::mutex> plans_lock(s.plans_mutex);
    s.stopping.store(true);
    if (s.running_plan != nullptr) s.running_plan->cancel.request_stop();
  }
  s.plans_cv.notify_all();
  s.quit.store(true, std::memory_order_release);
  if (s.loop_thread.joinable()) s.loop_thread.join();
  if (s.writer_thread.joinable()) s.writer_thread.join();
  if (s.planner_thread.joinable()) s.planner_thread.join();
  // A run handed over but never started (the loop ended first) is recorded as stopped.
  if (ActiveRun* p = s.pending.exchange(nullptr)) {
    s.store.finish_run(p->id, "stopped", "stopped: the server shut down before it started", "{}",
                       now_ms());
  }
  s.hub.close();
}

const Scene& Operator::scene() const { return impl_->scene; }
EventHub& Operator::events() { return impl_->hub; }
nlohmann::json Operator::status() const { return impl_->status_doc(); }
nlohmann::json Operator::scene_json() const { return impl_->scene_doc; }
std::string Operator::template_svg() const {
  return drawing_template_svg(impl_->scene, TemplateRequest{});
}

nlohmann::json Operator::add_path(std::string_view svg, const std::string& name) {
  const Scene& sc = impl_->scene;
  planner::DrawingMapping mapping;
  mapping.origin = sc.drawing.origin;
  mapping.scale = sc.drawing.scale;
  const planner::SvgDocument doc = planner::parse_svg(svg, mapping);
  json candidates = json::array();
  int index = 0;
  for (const planner::DrawnPath& p : doc.paths) {
    ++index;
    std::vector<Eigen::Vector2d> pts;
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
    std::string cid = p.id;
    if (cid.empty()) cid.append(1, '#').append(std::to_string(index));
    json c{{"id", cid},
           {"label", p.label.empty() ? (p.id.empty() ? p.element : p.id) : p.label},
           {"element", p.element},
           {"line", p.line},
           {"subpaths", p.subpaths.size()},
           {"length", length},
           {"in_reach", in_reach},
           {"points", polyline_json(decimated(pts, 2000))}};
    if (p.error) c["error"] = *p.error;
    candidates.push_back(std::move(c));
  }
  if (candidates.empty()) {
    throw Error(ErrorKind::InvalidInput, "svg",
                "the drawing holds no visible path (draw one path, e.g. in the template's layer "
                "\"draw here\")");
  }
  const std::string stored_name = name.empty() ? "drawing.svg" : name;
  json info{{"candidates", candidates}};
  // The candidates quote the drawing (ids, labels, parser messages with an excerpt): bytes that
  // are not UTF-8 are replaced, never thrown about (a 500 found by the HTTP fuzz target).
  const std::string id = impl_->store.insert_path(
      stored_name, std::string(svg), info.dump(-1, ' ', false, json::error_handler_t::replace));
  impl_->hub.publish("path", json{{"id", id}, {"event", "created"}}.dump());
  return path(id);
}

nlohmann::json Operator::paths() const {
  json a = json::array();
  for (const StoredPath& p : impl_->store.paths()) {
    const json info = json::parse(p.info_json, nullptr, false);
    a.push_back(json{{"id", p.id},
                     {"name", p.name},
                     {"created_ms", p.created_ms},
                     {"candidates", info.is_object() ? info["candidates"].size() : 0}});
  }
  return a;
}

nlohmann::json Operator::path(const std::string& id) const {
  const auto p = RunStore::plausible_id(id) ? impl_->store.path(id) : std::nullopt;
  if (!p) throw Error(ErrorKind::NotFound, "id", "no path " + id);
  json info = json::parse(p->info_json, nullptr, false);
  json out{{"id", p->id}, {"name", p->name}, {"created_ms", p->created_ms}};
  out["candidates"] = info.is_object() ? info["candidates"] : json::array();
  return out;
}

void Operator::delete_path(const std::string& id) {
  if (!RunStore::plausible_id(id) || !impl_->store.delete_path(id)) {
    throw Error(ErrorKind::NotFound, "id", "no path " + id);
  }
  impl_->hub.publish("path", json{{"id", id}, {"event", "deleted"}}.dump());
}

std::string Operator::submit_plan(const nlohmann::json& request) {
  Impl& s = *impl_;
  std::string path_id, candidate;
  (void)plan_request_from(request, s.store, path_id, candidate);  // 400/404 before queueing
  std::string id;
  {
    // The bound is checked and the plan stored and queued under one lock: two submissions cannot
    // both take the last place, and a refused one leaves no plan row behind.
    std::lock_guard<std::mutex> lock(s.plans_mutex);
    const std::size_t bound = s.options.max_queued_plans;
    if (s.plan_queue.size() >= bound) {
      throw Error(ErrorKind::Unavailable, "",
                  "the plan queue is full: " + std::to_string(s.plan_queue.size()) +
                      " plans wait for the planner (armop serve --max-queued-plans " +
                      std::to_string(bound) +
                      "); nothing was stored. Try again when one has finished, or cancel one");
    }
    id = s.store.insert_plan(path_id, request.dump());
    s.plan_queue.push_back(PlanJob{id, request, {}});
    s.plan_progress[id] = 0.0;
  }
  s.plans_cv.notify_one();
  s.hub.publish("plan", json{{"id", id}, {"status", "queued"}, {"progress", 0.0}}.dump());
  return id;
}

nlohmann::json Operator::plans() const {
  json a = json::array();
  for (const StoredPlan& p : impl_->store.plans()) {
    a.push_back(json{
        {"id", p.id}, {"path_id", p.path_id}, {"status", p.status}, {"created_ms", p.created_ms}});
  }
  return a;
}

nlohmann::json Operator::plan(const std::string& id) const {
  const auto p = RunStore::plausible_id(id) ? impl_->store.plan(id) : std::nullopt;
  if (!p) throw Error(ErrorKind::NotFound, "id", "no plan " + id);
  json out{
      {"id", p->id}, {"path_id", p->path_id}, {"status", p->status}, {"created_ms", p->created_ms}};
  out["request"] = json::parse(p->request_json, nullptr, false);
  {
    std::lock_guard<std::mutex> lock(impl_->plans_mutex);
    const auto it = impl_->plan_progress.find(id);
    out["progress"] = p->status == "done" || p->status == "failed"
                          ? 1.0
                          : (it != impl_->plan_progress.end() ? it->second : 0.0);
  }
  if (!p->result_json.empty()) {
    json result = json::parse(p->result_json, nullptr, false);
    if (result.is_object()) {
      for (auto& [k, v] : result.items()) out[k] = v;
    }
  }
  return out;
}

std::string Operator::plan_csv(const std::string& id) const {
  const auto p = RunStore::plausible_id(id) ? impl_->store.plan(id) : std::nullopt;
  if (!p) throw Error(ErrorKind::NotFound, "id", "no plan " + id);
  if (p->status != "done") {
    throw Error(ErrorKind::Conflict, "id", "plan " + id + " is " + p->status + ", not done");
  }
  return p->trajectory_csv;
}

void Operator::cancel_plan(const std::string& id) {
  Impl& s = *impl_;
  const auto p = RunStore::plausible_id(id) ? s.store.plan(id) : std::nullopt;
  if (!p) throw Error(ErrorKind::NotFound, "id", "no plan " + id);
  std::lock_guard<std::mutex> lock(s.plans_mutex);
  if (s.running_plan != nullptr && s.running_plan->id == id) {
    s.running_plan->cancel.request_stop();  // the planner stops at its next progress report
    return;
  }
  const auto it = std::find_if(s.plan_queue.begin(), s.plan_queue.end(),
                               [&](const PlanJob& j) { return j.id == id; });
  if (it == s.plan_queue.end()) {
    throw Error(
        ErrorKind::Conflict, "id",
        "plan " + id + " is " + p->status + ": only a queued or running plan can be cancelled");
  }
  s.plan_queue.erase(it);
  s.store.update_plan(id, "cancelled", "", "");
  s.hub.publish("plan", json{{"id", id}, {"status", "cancelled"}, {"progress", 1.0}}.dump());
}

void Operator::delete_plan(const std::string& id) {
  const auto p = RunStore::plausible_id(id) ? impl_->store.plan(id) : std::nullopt;
  if (!p) throw Error(ErrorKind::NotFound, "id", "no plan " + id);
  if (p->status == "queued" || p->status == "running") {
    throw Error(ErrorKind::Conflict, "id", "plan " + id + " is " + p->status);
  }
  impl_->store.delete_plan(id);
}

std::string Operator::start_run(const nlohmann::json& request) {
  Impl& s = *impl_;
  std::lock_guard<std::mutex> start_lock(s.shutdown_mutex);  // one start at a time, not during
  if (s.shut_down) throw Error(ErrorKind::Conflict, "", "the server is shutting down");
  {
    std::lock_guard<std::mutex> lock(s.runs_mutex);
    if (s.current) {
      throw Error(ErrorKind::Conflict, "", "run " + s.current->id + " is active; stop it first");
    }
    if (s.module_busy.load()) {
      throw Error(ErrorKind::Conflict, "", "a module is being reset or homed; try again after it");
    }
  }
  if (s.fault.load()) {
    throw Error(ErrorKind::Conflict, "",
                "the robot reports a fault; clear it (POST /api/robot/clear-fault) first");
  }
  std::unique_ptr<ActiveRun> run = s.prepare_run(request);
  run->started_ms = now_ms();
  run->id = s.store.insert_run(run->plan_id, run->settings.dump(), run->started_ms);
  const std::string id = run->id;
  ActiveRun* handed = run.get();
  {
    std::lock_guard<std::mutex> lock(s.runs_mutex);
    s.current = std::move(run);
  }
  s.pending.store(handed, std::memory_order_release);
  s.hub.publish("run", json{{"id", id},
                            {"event", "started"},
                            {"plan_id", handed->plan_id},
                            {"settings", handed->settings},
                            {"samples", handed->total_samples()},
                            {"dt", handed->dt()}}
                           .dump());
  return id;
}

bool Operator::stop_run(const std::string& id) {
  Impl& s = *impl_;
  if (!RunStore::plausible_id(id) || !s.store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  std::lock_guard<std::mutex> lock(s.runs_mutex);
  if (!s.current || s.current->id != id) return false;
  s.current->stop.request_stop();
  return true;
}

bool Operator::stop_all() {
  Impl& s = *impl_;
  std::lock_guard<std::mutex> lock(s.runs_mutex);
  if (!s.current) return false;
  s.current->stop.request_stop();
  return true;
}

namespace {
json run_json(const StoredRun& r) {
  json out{{"id", r.id},
           {"plan_id", r.plan_id},
           {"started_ms", r.started_ms},
           {"ended_ms", r.ended_ms},
           {"outcome", r.outcome},
           {"stop_reason", r.stop_reason},
           {"samples", r.samples}};
  out["settings"] = json::parse(r.settings_json, nullptr, false);
  const json m = json::parse(r.metrics_json.empty() ? "{}" : r.metrics_json, nullptr, false);
  out["metrics"] = m.is_discarded() ? json::object() : m;
  return out;
}
}  // namespace

nlohmann::json Operator::runs() const {
  json a = json::array();
  for (const StoredRun& r : impl_->store.runs()) a.push_back(run_json(r));
  return a;
}

nlohmann::json Operator::run(const std::string& id) const {
  auto r = RunStore::plausible_id(id) ? impl_->store.run(id) : std::nullopt;
  if (!r) throw Error(ErrorKind::NotFound, "id", "no run " + id);
  {
    // An end the store could not record: its outcome from memory, the samples it has stored.
    std::lock_guard<std::mutex> lock(impl_->runs_mutex);
    const auto u = impl_->unrecorded_ends.find(id);
    if (u != impl_->unrecorded_ends.end() && r->outcome == "running") {
      const std::int64_t samples = r->samples;
      *r = u->second;
      r->samples = samples;
    }
  }
  return run_json(*r);
}

nlohmann::json Operator::run_samples(const std::string& id, std::uint32_t from,
                                     std::size_t limit) const {
  if (!RunStore::plausible_id(id) || !impl_->store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  return samples_json(id, from, impl_->store.samples(id, from, limit));
}

std::string Operator::run_csv(const std::string& id) const {
  if (!RunStore::plausible_id(id) || !impl_->store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  return control::to_run_log_csv(impl_->store.samples(id));
}

std::string Operator::run_mcap(const std::string& id) const {
  const auto r = RunStore::plausible_id(id) ? impl_->store.run(id) : std::nullopt;
  if (!r) throw Error(ErrorKind::NotFound, "id", "no run " + id);
  McapRunInfo info;
  info.run_id = id;
  info.start_time_ns = static_cast<std::uint64_t>(r->started_ms) * 1000000ull;
  const json settings = json::parse(r->settings_json, nullptr, false);
  info.dt = settings.is_object() && settings.contains("dt") ? settings["dt"].get<double>()
                                                            : impl_->scene.control.dt;
  info.metadata = {{"plan_id", r->plan_id},
                   {"controller", settings.is_object() && settings.contains("controller")
                                      ? settings["controller"].get<std::string>()
                                      : std::string()},
                   {"trajectory", "plan " + r->plan_id},
                   {"outcome", r->outcome},
                   {"stop_reason", r->stop_reason},
                   {"scene", impl_->scene.name},
                   {"settings", r->settings_json},
                   {"metrics", r->metrics_json}};
  return run_log_mcap(impl_->store.samples(id), info);
}

void Operator::delete_run(const std::string& id) {
  Impl& s = *impl_;
  if (!RunStore::plausible_id(id) || !s.store.run(id)) {
    throw Error(ErrorKind::NotFound, "id", "no run " + id);
  }
  {
    std::lock_guard<std::mutex> lock(s.runs_mutex);
    if (s.current && s.current->id == id) {
      throw Error(ErrorKind::Conflict, "id", "run " + id + " is active; stop it first");
    }
  }
  s.store.delete_run(id);
}

void Operator::clear_fault() {
  Impl& s = *impl_;
  if (!s.fault.load()) return;
  s.clear_fault_request.store(true, std::memory_order_release);
  for (int i = 0; i < 100 && s.clear_fault_request.load(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (s.fault.load()) throw Error(ErrorKind::Conflict, "", "the robot did not clear its fault");
}

json Operator::reset_module(int id) { return impl_->module_command(ModuleCommand::Kind::Reset, id); }
json Operator::home_module(int id) { return impl_->module_command(ModuleCommand::Kind::Home, id); }

std::optional<std::string> Operator::camera_snapshot(bool annotate) const {
  if (!impl_->camera) {
    throw Error(ErrorKind::NotFound, "camera",
                "this server has no camera (start armop serve with --camera synthetic | "
                "v4l2:DEV | aravis:NAME | file:GLOB, or give the scene a camera section)");
  }
  return impl_->camera->snapshot_jpeg(annotate);
}

std::string Operator::status_line() const {
  const json st = impl_->status_doc();
  char buf[512];
  const json& r = st["robot"];
  const json& l = st["loop"];
  int n = std::snprintf(buf, sizeof buf, "robot %-7s q=[%+.3f %+.3f] rad u=[%+.2f %+.2f] A",
                        r["mode"].get<std::string>().c_str(), r["q"][0].get<double>(),
                        r["q"][1].get<double>(), r["u"][0].get<double>(), r["u"][1].get<double>());
  if (!st["run"].is_null()) {
    const json& run = st["run"];
    n +=
        std::snprintf(buf + n, sizeof buf - n, " | run %s %s %3.0f%% max e %.2f mm",
                      run["id"].get<std::string>().c_str(), run["phase"].get<std::string>().c_str(),
                      run["progress"].get<double>() * 100.0, run["max_e_ee"].get<double>() * 1e3);
  } else {
    n += std::snprintf(buf + n, sizeof buf - n, " | no run");
  }
  n += std::snprintf(buf + n, sizeof buf - n, " | loop %.0f Hz late %.2f ms (max %.2f) missed %llu",
                     1.0 / l["period"].get<double>(), l["lateness"].get<double>() * 1e3,
                     l["lateness_max"].get<double>() * 1e3,
                     static_cast<unsigned long long>(l["missed_deadlines"].get<std::uint64_t>()));
  if (!st["faults"].empty()) {
    std::snprintf(buf + n, sizeof buf - n, " | FAULT: %s",
                  st["faults"][0].get<std::string>().c_str());
  }
  return buf;
}

}  // namespace armop
