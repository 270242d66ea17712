#pragma once
// The operator server's application core: one robot (backend + control loop thread that lives
// between runs), uploaded paths, planning jobs, runs with their history, and the live events.
// Operator is a facade over its services (server/src/services/: the robot loop with its store writer,
// the plan queue, run preparation); front ends call it with typed requests and get typed results.
// JSON is read and written at the edge (server/src/http/: requests.hpp, documents.hpp), the CLI
// builds the same request types from its flags.
//
// Failures throw armop::Error (kind, field, message). Thread safety: every public member may be
// called from any thread.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "armop/control/loop.hpp"
#include "armop/server/camera_service.hpp"
#include "armop/server/event_hub.hpp"
#include "armop/server/planning.hpp"
#include "armop/server/run_store.hpp"
#include "armop/server/scene.hpp"
#include "armop/server/simulation.hpp"

namespace armop {

/// POST /api/plans as a typed request.
struct PlanSubmission {
  /// The planning options; its svg stays empty: the uploaded path's drawing is read from the
  /// store when the plan is submitted.
  PlanRequest request;
  std::string path_id;    ///< an uploaded path (POST /api/paths); empty: a point-to-point move
  std::string candidate;  ///< the path's drawable: its SVG id or label, or "#n"; empty: the only
  /// The request as the client sent it, kept with the plan (GET /api/plans/{id} "request").
  std::string document = "{}";
};

/// POST /api/runs as a typed request.
struct RunSubmission {
  std::string plan_id;
  ControllerChoice choice;  ///< controller, prediction, feedback, dt, horizon
};

/// The robot's mode as the loop publishes it.
enum class RobotMode : int { Holding = 0, Running = 1, Braked = 2, Fault = 3 };
const char* to_string(RobotMode m);

/// A PowerCube module as the loop last read it.
struct ModuleReport {
  int id = 0;     ///< CAN id
  int joint = 0;  ///< 1 or 2
  bool known = false;  ///< whether the state word was read
  std::uint32_t state = 0;
  std::uint8_t short_state = 0;
};

/// GET /api/status as data.
struct StatusReport {
  // The server.
  std::string robot_name, scene_path;
  std::string backend_kind;         ///< "sim" or the CAN backend's spec
  std::string backend_description;
  bool camera_feedback = false;     ///< vision and fused runs are offered
  std::int64_t started_ms = 0;
  // The robot.
  RobotMode mode = RobotMode::Holding;
  double t = 0;
  Vec2 q = Vec2::Zero(), qd = Vec2::Zero(), u = Vec2::Zero(), q_true = Vec2::Zero(),
       tool = Vec2::Zero();
  std::vector<ModuleReport> modules;
  /// The active run.
  struct Run {
    std::string id, plan_id, feedback;
    bool approach = false;
    std::uint64_t k = 0;
    std::size_t samples = 0;
    double dt = 0, duration = 0, e_ee = 0, max_e_ee = 0;
  };
  std::optional<Run> run;
  // The loop.
  double period = 0;
  std::string scheduling;
  std::uint64_t ticks = 0, missed_deadlines = 0, dropped_samples = 0;
  double lateness = 0, lateness_max = 0, step_time = 0, step_time_max = 0, io_time = 0;
  std::optional<double> watchdog;  ///< the loop watchdog's timeout [s], when one watches
  /// The paper's Figure 9: what one sampling instance costs, by part [s].
  struct Cycle {
    double acquisition = 0, image_processing = 0, controller = 0, io = 0;
    const char* camera_source = "none";  ///< run | preview | none
  } cycle;
  std::vector<std::string> faults;
  std::string last_stop_reason;
  std::optional<CameraReport> camera;  ///< none without a camera
};

/// A plan with its live progress.
struct PlanRecord {
  StoredPlan stored;
  double progress = 0;
};

/// One line for the terminal: robot state, run and progress, tracking error, loop timing,
/// faults.
std::string status_line(const StatusReport& status);

struct OperatorOptions {
  std::string scene_path;  ///< scene YAML
  std::string data_dir = "armop-data";
  /// Backend, as `armop run --backend` takes it: sim (also "simulated") | emulated |
  /// socketcan:IF | socketcand:HOST:PORT[:IF].
  std::string backend = "simulated";
  /// emulated only: faults the in-process emulator injects (hardware::FaultSpec text).
  std::vector<std::string> faults;
  /// emulated only (armop serve --virtual-time): the modules and the loop on simulated time paced
  /// by the wall clock (hardware::PacedTime). A stalled host delays the arm's time instead of
  /// tripping the modules' 100 ms watchdog; the loop watchdog is off (nothing moves while the
  /// simulated time stands) and no deadline is ever missed.
  bool virtual_time = false;
  /// The camera, as `armop serve --camera` takes it: synthetic | v4l2:DEV | aravis:NAME |
  /// file:GLOB | gst:PIPELINE | none. Empty: the scene's camera.source when the scene has a
  /// camera section, none otherwise.
  std::string camera;
  /// Plans that may wait for the planner behind the one it is making (armop serve
  /// --max-queued-plans); a submission beyond is refused (ErrorKind::Unavailable) and stores
  /// nothing. At least 1.
  std::size_t max_queued_plans = 16;
};

class Operator {
 public:
  /// Loads the scene, opens the store (runs a crashed process left running become aborted),
  /// starts the robot's loop thread (holding its rest pose) and the writer thread. Throws
  /// ConfigError / armop::Error.
  explicit Operator(const OperatorOptions& options);
  /// shutdown().
  ~Operator();
  Operator(const Operator&) = delete;
  Operator& operator=(const Operator&) = delete;

  /// Brings a moving robot to a safe stop, records an active run as stopped, joins the threads.
  /// Idempotent.
  void shutdown();

  const Scene& scene() const;
  EventHub& events();

  StatusReport status() const;
  std::string template_svg() const;

  // Paths: an SVG upload is parsed before anything is stored; the stored path keeps its
  // candidates (info_json, a document of the edge's).
  StoredPath add_path(std::string_view svg, const std::string& name);
  std::vector<StoredPath> paths() const;
  StoredPath path(const std::string& id) const;
  void delete_path(const std::string& id);

  // Plans run as jobs on a planning thread (progress and plan events, cancellable). submit_plan
  // throws Error Unavailable, storing nothing, while max_queued_plans plans wait.
  std::string submit_plan(const PlanSubmission& request);
  std::vector<StoredPlan> plans() const;
  PlanRecord plan(const std::string& id) const;
  std::string plan_csv(const std::string& id) const;
  void cancel_plan(const std::string& id);
  void delete_plan(const std::string& id);

  // Runs: one at a time; an approach move first when the arm is not at the plan's start.
  std::string start_run(const RunSubmission& request);
  /// Stops the run `id` if it is active; false if it is not (already ended). NotFound if unknown.
  bool stop_run(const std::string& id);
  /// Stops whatever moves; true if something was moving. Idempotent.
  bool stop_all();
  std::vector<StoredRun> runs() const;
  StoredRun run(const std::string& id) const;
  std::vector<control::RunLogRow> run_samples(const std::string& id, std::uint32_t from,
                                              std::size_t limit) const;
  std::string run_csv(const std::string& id) const;
  std::string run_mcap(const std::string& id) const;
  void delete_run(const std::string& id);

  /// Clears a latched backend fault so runs may start again (Conflict if the backend refuses).
  void clear_fault();

  /// PowerCube backends: RESET (clears the module's error bits) or HOME module `id` (its CAN id),
  /// done by the loop thread between runs; the modules end halted (brakes on). Returns the
  /// module's state. NotFound for an unknown module (or a backend without modules), Conflict
  /// while a run is active or when the module refuses.
  ModuleReport reset_module(int id);
  ModuleReport home_module(int id);

  /// The camera's newest frame as JPEG (annotate: markers, measured skeleton and angles drawn).
  /// NotFound when the server has no camera; nullopt before its first frame.
  std::optional<std::string> camera_snapshot(bool annotate) const;

  /// status_line(status()).
  std::string status_line() const;

 private:
  struct Services;
  std::unique_ptr<Services> services_;
};

}  // namespace armop
