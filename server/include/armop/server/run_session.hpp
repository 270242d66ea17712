#pragma once
// One run, from request to summary, the same for every caller: `armop simulate`, `armop sweep`
// (a session per plant), `armop run` and the operator server. A RunSession is prepared off the
// loop (it allocates): the planned trajectory at the run's period, the approach move when the arm
// is not at the trajectory's start (one rule, one tolerance), the controllers, and for vision or
// fused feedback the camera closing the loop around the simulated plant. What differs between the
// callers is injected: the backend, the clock, where the samples go (a SampleRecorder with the
// caller's consumer, or the server's store writer) and the safe-stop policy's variant
// (session_policy()).
//
// A session is used for one run. Nothing of it survives the run in what the loop keeps: the
// LoopRunner lends its clock to the session's controllers only while the run goes, and the
// runner's measurement is read afresh each tick (control/loop.hpp), so a controller, backend or
// camera can be reused and the next run starts clean.
#include <atomic>
#include <cstddef>
#include <functional>
#include <memory>
#include <stop_token>
#include <string>
#include <thread>
#include <vector>

#include "armop/control/camera_feedback.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/mpc.hpp"
#include "armop/control/spsc_ring.hpp"
#include "armop/server/scene.hpp"
#include "armop/server/simulation.hpp"

namespace armop {
namespace control {
class LoopWatchdog;
}
namespace hardware {
class PowerCubeEmulator;
class VirtualBus;
}

/// Within this of the trajectory's first sample, per joint, the arm is at its start and the run
/// begins with the trajectory; further away an approach move comes first [rad].
inline constexpr double kAtStartTolerance = 2e-3;

/// Whether an arm at `q_now` needs an approach move before `traj`. Throws Conflict (armop::Error)
/// when it does but the arm is outside its joint limits: it cannot approach from there.
bool needs_approach(const RobotParams& model, const Vec2& q_now, const Trajectory& traj);

/// Puts the simulated plant at rest where the run's feedback sees the start of `traj`: the
/// encoders' angles (the true angles then carry the joint offsets), or the camera's, which sees
/// the true angles.
void place_for_feedback(control::SimulatedRobot& robot, const Trajectory& traj,
                        control::FeedbackMode feedback);

/// What the calling thread asks for as the loop's thread, and says when it may not have it:
/// SCHED_FIFO 40 (above every normal thread, below the kernel's own real-time threads), a 1 us
/// timer slack instead of the default 50 us (which otherwise delays every wake-up), and with
/// `lock_memory` mlockall (the server locks its memory once at start instead).
std::string prepare_realtime_thread(bool lock_memory);

/// How the scene's `safe_stop:` applies to a caller's loop.
enum class LoopKind {
  /// armop simulate and sweep: simulated time has no deadline to miss, and the run ends with its
  /// last sample (what follows a completed trajectory is not part of a simulation's log)
  Simulation,
  VirtualRun,  ///< armop run --virtual-time: no deadline to miss; halts at the end as on the arm
  Live,        ///< armop run in wall-clock time: the policy as the scene says
  Server,      ///< armop serve: a completed trajectory is followed by server.idle, not a halt
};
control::SafeStopPolicy session_policy(const Scene& scene, LoopKind kind);

/// The simulated plant a synthetic camera renders, when the backend has one: the simulated
/// backend's, or the emulated modules' (then read and commanded through the modules, and the
/// emulator integrates the plant through the camera while the run goes).
struct SessionCamera {
  control::SimulatedRobot* plant = nullptr;  ///< nullptr: no camera (encoder feedback only)
  control::CameraEncoders encoders;          ///< the modules in front of the plant, if any
  hardware::PowerCubeEmulator* emulator = nullptr;  ///< the emulator driving `plant`, if any
  hardware::VirtualBus* bus = nullptr;              ///< its bus (for its lock)
  /// Render on a camera thread of its own (wall-clock loops), not in the loop's read (simulated
  /// time, deterministic).
  bool camera_thread = false;
  /// Where feedback other than the encoders is refused, the words that say why.
  std::string unavailable = "camera feedback needs the simulated plant";
};

class RunSession {
 public:
  /// Prepares one run of `planned` for an arm at `q_now` (encoder angles). Throws armop::Error:
  /// InvalidRequest for a bad choice (field named), InvalidInput for a trajectory that does not
  /// fit the period or the limits, Conflict for an arm that cannot approach.
  RunSession(const Scene& scene, const Trajectory& planned, const ControllerChoice& choice,
             const Vec2& q_now, const SessionCamera& camera = {});
  ~RunSession();
  RunSession(const RunSession&) = delete;
  RunSession& operator=(const RunSession&) = delete;

  control::RunProgram& program() { return program_; }
  /// The trajectory at the run's period (the program's last segment).
  const Trajectory& trajectory() const { return program_.segments.back().trajectory; }
  double dt() const { return trajectory().dt; }
  bool approach() const { return program_.segments.size() > 1; }
  std::size_t total_samples() const { return program_.total_samples(); }
  control::FeedbackMode feedback() const { return feedback_; }
  const std::string& controller_description() const { return description_; }
  const std::vector<std::string>& warnings() const { return warnings_; }
  /// The trajectory's MPC (QP dump, tests), nullptr for other controllers.
  control::MpcController* mpc() const { return mpc_; }
  /// Camera feedback: the decorator that is the loop's backend and the clock's plant; nullptr
  /// for encoder feedback.
  control::CameraFeedback* camera_backend() const { return vision_.get(); }
  const std::string& camera_description() const { return camera_description_; }
  /// The camera behind camera_backend() (its frame times), nullptr for encoder feedback.
  const control::JointCamera* camera() const { return camera_.get(); }
  /// The backend the loop drives for this run: the camera decorator, or `robot`.
  control::RobotBackend& backend_over(control::RobotBackend& robot) const {
    return vision_ ? static_cast<control::RobotBackend&>(*vision_) : robot;
  }

  /// The loop's thread, before the run's first tick and after its last: the emulator (if the
  /// camera renders its plant) integrates the plant through the camera for the run, the camera's
  /// frame clock starts at the plant's time; detach() hands the plant back to the emulator, so
  /// that nothing points into the session after the run.
  void attach();
  void detach();

  /// Runs the session to its end on `runner` (blocking: the CLI's callers), which must drive
  /// backend_over() of the caller's backend. The policy is the runner's (set_safe_stop). With a
  /// watchdog, it is armed for the run and disarmed after.
  control::LoopStatus run(control::LoopRunner& runner, const std::stop_token& stop = {},
                          control::LoopWatchdog* watchdog = nullptr);

 private:
  control::RunProgram program_;
  control::FeedbackMode feedback_ = control::FeedbackMode::Encoder;
  std::string description_;
  std::vector<std::string> warnings_;
  control::MpcController* mpc_ = nullptr;
  std::unique_ptr<control::JointCamera> camera_;
  std::unique_ptr<control::CameraFeedback> vision_;
  std::string camera_description_;
  hardware::PowerCubeEmulator* emulator_ = nullptr;
  hardware::VirtualBus* bus_ = nullptr;
  bool attached_ = false;
};

/// The sink every loop hands its samples to: a ring the loop pushes into without blocking or
/// allocating (on simulated time it waits for room instead of losing a sample: there is no
/// deadline), kicking the loop watchdog with each sample when it has one.
class RingSink final : public control::SampleSink {
 public:
  RingSink(control::SpscRing<control::RunLogRow>& ring, bool wait_when_full)
      : ring_(ring), wait_(wait_when_full) {}
  bool on_sample(const control::RunLogRow& row) override;
  void set_watchdog(control::LoopWatchdog* w) { watchdog_ = w; }
  bool waits() const { return wait_; }

 private:
  control::SpscRing<control::RunLogRow>& ring_;
  bool wait_;
  control::LoopWatchdog* watchdog_ = nullptr;
};

/// A RingSink and the writer thread that drains it into `consume` (the CLI's log and metrics,
/// a sweep's summary), off the loop's thread. `also` runs on the writer thread with each round
/// (the QP dump's ring) and says whether it wrote anything. The writer ends with finish().
class SampleRecorder {
 public:
  using Consumer = std::function<void(const control::RunLogRow&)>;
  SampleRecorder(std::size_t capacity, bool wait_when_full, Consumer consume,
                 std::function<bool()> also = {});
  ~SampleRecorder();
  SampleRecorder(const SampleRecorder&) = delete;
  SampleRecorder& operator=(const SampleRecorder&) = delete;

  control::SampleSink& sink() { return sink_; }
  void set_watchdog(control::LoopWatchdog* w) { sink_.set_watchdog(w); }
  /// Samples consumed so far, and the last one's tool error (for a status line; any thread).
  std::size_t count() const { return count_.load(std::memory_order_acquire); }
  double last_e() const { return last_e_.load(std::memory_order_relaxed); }
  /// After the loop's last sample: drains everything and joins the writer. Idempotent.
  void finish();

 private:
  void writer_main();
  control::SpscRing<control::RunLogRow> ring_;
  RingSink sink_;
  Consumer consume_;
  std::function<bool()> also_;
  std::atomic<bool> done_{false};
  std::atomic<std::size_t> count_{0};
  std::atomic<double> last_e_{0.0};
  std::thread writer_;
};

}  // namespace armop
