#pragma once
// The operator server's robot: its backend and the loop thread that lives between runs (holding
// or braked), the runs handed to it, the writer thread that drains the loop's samples into the
// store and the live stream, and the module commands done between runs. Threads and what they
// own:
//  * the loop thread: the backend, the LoopRunner, the hold controller. It reads commands from
//    atomics (the mailbox), writes samples into a preallocated SPSC ring and its state into a
//    lock-free snapshot; it never takes a lock, allocates or does I/O once started.
//  * the writer thread: drains the ring into the store (batched, so a crash loses at most the
//    last batch) and the live stream, publishes state events at 25 Hz, records run ends.
//  * callers: prepare runs (off the loop: allocation happens there) and hand them over through
//    a single-slot mailbox; read the snapshot.
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stop_token>
#include <string>
#include <thread>
#include <vector>

#include "../http/documents.hpp"
#include "armop/control/baselines.hpp"
#include "armop/control/feedback_switch.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/spsc_ring.hpp"
#include "armop/control/watchdog.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/server/event_hub.hpp"
#include "armop/server/hardware_run.hpp"
#include "armop/server/operator.hpp"
#include "armop/server/run_session.hpp"
#include "armop/server/run_store.hpp"
#include "loop_state.hpp"

namespace armop {

/// A run handed to the loop: everything it executes plus its stop source. Built by a caller.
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
  http::RunSettings settings;
  std::string settings_json;  ///< settings as stored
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

/// A module command for the loop thread (between runs).
enum class ModuleCommandKind { Reset, Home };

class RobotLoop {
 public:
  /// Builds the backend of options.backend (faults: the emulator's and the loop's own
  /// loop-stall), puts the arm in its rest pose (simulated) or reads it (modules), and starts
  /// the loop and writer threads. Throws armop::Error.
  RobotLoop(const Scene& scene, const OperatorOptions& options, RunStore& store, EventHub& hub);
  /// shutdown().
  ~RobotLoop();
  RobotLoop(const RobotLoop&) = delete;
  RobotLoop& operator=(const RobotLoop&) = delete;

  /// Brings a moving robot to a safe stop, joins the threads, records a run handed over but
  /// never started as stopped. Idempotent; afterwards nothing starts.
  void shutdown();

  /// Under the start lock (one start at a time, none during shutdown or a module command):
  /// Conflict while a run is active, a module command is in progress or the robot reports a
  /// fault; otherwise `prepare` builds the run for an arm at the loop's q (it may throw,
  /// changing nothing), the store records it and the loop takes it. Returns the run's id.
  std::string start(const std::function<std::unique_ptr<ActiveRun>(const Vec2& q_now)>& prepare);
  /// Stops run `id` if it is the active one.
  bool stop(const std::string& id);
  /// Stops whatever moves; true if something was moving.
  bool stop_all();
  bool is_active(const std::string& id) const;
  /// An end the store could not record (the disk full): the run as it ended.
  std::optional<StoredRun> unrecorded_end(const std::string& id) const;

  void clear_fault();
  ModuleReport module_command(ModuleCommandKind kind, int id);

  /// The camera a run may close its loop through (session_camera() of the backend).
  SessionCamera session_camera();
  bool camera_feedback_offered() const { return camera_feedback_offered_; }
  /// Whether the backend knows the arm's true angles (a simulated plant).
  bool has_truth() const { return backend_.truth != nullptr; }
  StateSnapshot::Values snapshot() const { return snapshot_.read(); }

  /// The status' robot, backend, run, loop and fault parts. `run_camera` gets the active camera
  /// run's frame times (acquisition, processing) when it has them.
  void fill_status(StatusReport& status,
                   std::optional<std::pair<double, double>>& run_camera) const;

 private:
  struct RunEnd {  // what the loop tells the writer when a run ends
    ActiveRun* run = nullptr;
    control::LoopStatus status = control::LoopStatus::Completed;
    const char* reason = "";
    std::uint32_t samples = 0;
  };
  struct ModuleCommand {  // owned by the caller, who waits for `done`
    ModuleCommandKind kind = ModuleCommandKind::Reset;
    int module = 0;
    std::string error;  // set by the loop thread before done
    std::atomic<bool> done{false};
  };
  // A deliberately stalled loop (fault injection: `armop serve --fault
  // loop-stall=DURATION[,after=TIME]`, any backend): once, when a run has run TIME of its
  // samples, the loop thread sleeps DURATION, as if the host kept it off the CPU.
  struct LoopStall {
    double duration = 0.0;  // [s]; 0: none
    double after = 0.0;     // [s] of the run's samples
    bool done = false;      // loop thread
  };
  static LoopStall parse_loop_stall(const std::vector<std::string>& faults);
  static BackendParts make_backend(const Scene& scene, const OperatorOptions& options,
                                   std::unique_ptr<control::FeedbackSwitch>& feedback_switch);

  // The CAN backends start halted (setup leaves the modules on their brakes), and so does the
  // simulated arm under server.idle: brake.
  bool starts_braked() const { return scene_.server.idle == "brake" || driver_ != nullptr; }
  void loop_main();
  void do_module_command(ModuleCommand& c, bool& braked);  // loop thread, between runs
  // Loop thread: records a tick of the run's stop sequence (the safe_stop ramp or hold).
  void note_stop_tick(ActiveRun& run, control::LoopStatus status, std::uint32_t samples_before);
  void post_end(const RunEnd& end);  // loop thread
  void publish_snapshot(RobotMode mode);
  std::vector<ModuleReport> modules(const StateSnapshot::Values& v) const;
  // The writer thread (robot_loop_writer.cpp).
  void writer_main();
  void flush(ActiveRun* run, std::vector<control::RunLogRow>& rows, control::RunMetrics* metrics);
  void record_end(const RunEnd& end, std::vector<control::RunLogRow>& pending_rows);
  http::StopSequence stop_sequence(const ActiveRun& run) const;

  const Scene& scene_;
  RunStore& store_;
  EventHub& hub_;
  LoopStall loop_stall_;  // injected (loop thread after start)

  // The robot and its loop (loop thread only, after start).
  std::unique_ptr<control::FeedbackSwitch> feedback_switch_;  // encoders or the run's camera
  BackendParts backend_;
  bool camera_feedback_offered_ = false;  // a simulated plant for the synthetic camera to render
  control::RobotBackend& robot_;
  control::LoopClock& clock_;
  hardware::PowerCubeDriver* driver_ = nullptr;  // CAN backends
  control::SpscRing<control::RunLogRow> samples_{8192};
  control::SpscRing<RunEnd> ends_{16};
  RingSink sink_{samples_, /*wait_when_full=*/false};  // wall time: a full ring drops, counted
  control::LoopRunner runner_;
  control::HoldController hold_;
  StateSnapshot snapshot_;
  /// Halts the robot (the modules' HALT, the simulated arm's brakes) when the loop thread does
  /// not tick for the scene's hardware.loop_watchdog while it commands the arm (running or
  /// holding). The loop kicks it every tick and disarms it around its blocking setup calls.
  std::unique_ptr<control::LoopWatchdog> watchdog_;

  // Mailbox (callers -> loop): lock-free.
  std::atomic<ActiveRun*> pending_{nullptr};
  std::atomic<bool> clear_fault_request_{false};
  std::atomic<ModuleCommand*> module_request_{nullptr};
  std::atomic<bool> module_busy_{false};  // a module command is handed over or in progress
  std::atomic<bool> idle_fault_{false};   // the latched fault came between runs (idle_fault_text)
  SharedText idle_fault_text_;
  std::atomic<bool> fault_{false};
  std::atomic<bool> quit_{false};
  std::atomic<bool> loop_exited_{false};

  // Runs: ownership stays here until the writer has recorded the end.
  mutable std::mutex runs_mutex_;  // callers and writer; the loop only before it starts ticking
  std::string loop_scheduling_;    // how the loop thread is scheduled (status)
  std::unique_ptr<ActiveRun> current_;
  std::string last_stop_reason_;
  /// Ends the store could not record (the disk full): the API answers them from here, so that a
  /// stopped run does not show as running while the server lives (guarded by runs_mutex_).
  std::map<std::string, StoredRun> unrecorded_ends_;
  control::RunMetrics metrics_{1 << 16};  // writer thread
  // Live tool error of the active run (writer writes, status readers read).
  std::atomic<double> max_e_live_{0.0}, last_e_live_{0.0};

  // The start lock: one start or module command hand-over at a time, none after shutdown.
  std::mutex start_mutex_;
  bool shut_down_ = false;
  std::thread loop_thread_, writer_thread_;
};

}  // namespace armop
