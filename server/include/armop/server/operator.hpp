#pragma once
// The operator server's application core: one robot (backend + control loop thread that lives
// between runs), uploaded paths, planning jobs, runs with their history, and the live events.
// Front ends (HTTP today) call these members; they never touch the loop's data: commands go
// through a mailbox, status comes from lock-free snapshots, samples leave the loop through a
// preallocated ring drained by a writer thread (storage and live stream).
//
// Answers are JSON documents as the HTTP API (server/API.md) defines them, so that the HTTP layer
// stays a thin translation of routes, roles and errors. Failures throw armop::Error (kind, field,
// message).
//
// Thread safety: every public member may be called from any thread.
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "armop/server/event_hub.hpp"
#include "armop/server/scene.hpp"

namespace armop {

struct OperatorOptions {
  std::string scene_path;  ///< scene YAML
  std::string data_dir = "armop-data";
  /// Backend, as `armop run --backend` takes it: sim (also "simulated") | emulated |
  /// socketcan:IF | socketcand:HOST:PORT[:IF].
  std::string backend = "simulated";
  /// emulated only: faults the in-process emulator injects (hardware::FaultSpec text).
  std::vector<std::string> faults;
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

  nlohmann::json status() const;
  nlohmann::json scene_json() const;
  std::string template_svg() const;

  // Paths: an SVG upload is parsed before anything is stored.
  nlohmann::json add_path(std::string_view svg, const std::string& name);
  nlohmann::json paths() const;
  nlohmann::json path(const std::string& id) const;
  void delete_path(const std::string& id);

  // Plans run as jobs on a planning thread (progress and plan events, cancellable). submit_plan
  // throws Error Unavailable, storing nothing, while max_queued_plans plans wait.
  std::string submit_plan(const nlohmann::json& request);
  nlohmann::json plans() const;
  nlohmann::json plan(const std::string& id) const;
  std::string plan_csv(const std::string& id) const;
  void cancel_plan(const std::string& id);
  void delete_plan(const std::string& id);

  // Runs: one at a time; an approach move first when the arm is not at the plan's start.
  std::string start_run(const nlohmann::json& request);
  /// Stops the run `id` if it is active; false if it is not (already ended). NotFound if unknown.
  bool stop_run(const std::string& id);
  /// Stops whatever moves; true if something was moving. Idempotent.
  bool stop_all();
  nlohmann::json runs() const;
  nlohmann::json run(const std::string& id) const;
  nlohmann::json run_samples(const std::string& id, std::uint32_t from, std::size_t limit) const;
  std::string run_csv(const std::string& id) const;
  std::string run_mcap(const std::string& id) const;
  void delete_run(const std::string& id);

  /// Clears a latched backend fault so runs may start again (Conflict if the backend refuses).
  void clear_fault();

  /// PowerCube backends: RESET (clears the module's error bits) or HOME module `id` (its CAN id),
  /// done by the loop thread between runs; the modules end halted (brakes on). Returns the
  /// module's status document. NotFound for an unknown module (or a backend without modules),
  /// Conflict while a run is active or when the module refuses.
  nlohmann::json reset_module(int id);
  nlohmann::json home_module(int id);

  /// The camera's newest frame as JPEG (annotate: markers, measured skeleton and angles drawn).
  /// NotFound when the server has no camera; nullopt before its first frame.
  std::optional<std::string> camera_snapshot(bool annotate) const;

  /// One line for the terminal: robot state, run and progress, tracking error, loop timing,
  /// faults.
  std::string status_line() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace armop
