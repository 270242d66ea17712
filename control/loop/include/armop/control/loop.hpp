#pragma once
// The control loop over any RobotBackend: wait for the tick, read the time-stamped measurement,
// step the controller, apply the currents, record the sample. Time comes from a LoopClock of the
// backend's kind: SimulatedClock advances a simulated plant as fast as the CPU allows (armop
// simulate, sweeps); WallClock sleeps to absolute deadlines and accounts for lateness and missed
// deadlines (live runs). Ground truth, where a backend has it, comes through GroundTruth.
//
// A run is a RunProgram: segments (an approach move, then the trajectory), each owning its
// trajectory and controller, built off the loop's thread (that allocates). The LoopRunner then
// executes it tick by tick; tick() allocates nothing and never blocks except in the clock's wait.
// Samples leave through a SampleSink (a ring drained by a writer thread, for instance).
#include <chrono>
#include <cstdint>
#include <memory>
#include <stop_token>
#include <vector>

#include "armop/control/controller.hpp"
#include "armop/control/robot.hpp"
#include "armop/control/run_log.hpp"
#include "armop/model/trajectory.hpp"

namespace armop::control {

/// A backend that knows the true joint angles (a simulated plant). Hardware has none.
class GroundTruth {
 public:
  virtual ~GroundTruth() = default;
  /// True link angles, in encoder convention (the reading an ideal encoder would give) [rad].
  virtual Vec2 true_angles() const = 0;
};

/// The loop's time base. Ticks are numbered from 0 at start(); tick k is due at k * period.
class LoopClock : public StepClock {
 public:
  explicit LoopClock(double period);
  double period() const { return period_; }
  /// A new period; takes effect at the next start(). Throws unless period > 0.
  void set_period(double period);
  /// Tick 0 is now. Allocation-free.
  virtual void start() = 0;
  /// Returns when tick k is due (at once if it is overdue). Returns the lateness [s] >= 0 of the
  /// wake-up with respect to the tick's due time.
  virtual double wait_for_tick(std::uint64_t k) = 0;

 private:
  double period_;
};

/// Pacing for a simulated plant: waiting for tick k integrates the plant up to k * period, as
/// fast as the CPU allows (no sleeping); lateness is always 0. now() is the CPU's steady clock,
/// so step times are real.
class SimulatedClock final : public LoopClock {
 public:
  /// `advance(dt)` integrates the plant by dt [s].
  template <class Plant>
  SimulatedClock(Plant& plant, double period)
      : LoopClock(period),
        plant_(&plant),
        advance_([](void* p, double dt) { static_cast<Plant*>(p)->advance(dt); }) {}
  void start() override { tick_ = 0; }
  double wait_for_tick(std::uint64_t k) override;
  double now() const override;

 private:
  void* plant_;
  void (*advance_)(void*, double);
  std::uint64_t tick_ = 0;
};

/// Pacing to the wall clock with absolute-time wake-ups (no drift from accumulated sleeps). With a
/// simulated plant attached, each wake-up integrates the plant up to the wall-clock time, so the
/// simulated arm lives in real time and a late wake-up is a late measurement, as on hardware.
class WallClock final : public LoopClock {
 public:
  explicit WallClock(double period);
  template <class Plant>
  WallClock(Plant& plant, double period) : WallClock(period) {
    plant_ = &plant;
    advance_ = [](void* p, double dt) { static_cast<Plant*>(p)->advance(dt); };
  }
  void start() override;
  double wait_for_tick(std::uint64_t k) override;
  double now() const override;  ///< [s] since start()

 private:
  std::chrono::steady_clock::time_point start_;
  void* plant_ = nullptr;
  void (*advance_)(void*, double) = nullptr;
  double advanced_ = 0.0;  // plant time integrated since start() [s]
};

/// A loop starved of CPU (fault injection for tests and `armop`'s fault matrix): from tick `from`
/// on, every wake-up comes `stall` [s] late. The wrapped clock paces as before; then the stall
/// passes for the robot through `plant.advance(stall)` (a simulated plant integrates through it,
/// or a simulated bus time jumps ahead) and the wake-up reports it as lateness, exactly as a
/// thread that got the CPU late would see it. The period is the wrapped clock's.
class StarvedClock final : public LoopClock {
 public:
  template <class Plant>
  StarvedClock(LoopClock& inner, std::uint64_t from, double stall, Plant& plant)
      : LoopClock(inner.period()),
        inner_(inner),
        from_(from),
        stall_(stall),
        plant_(&plant),
        advance_([](void* p, double dt) { static_cast<Plant*>(p)->advance(dt); }) {}
  void start() override { inner_.start(); }
  double wait_for_tick(std::uint64_t k) override {
    double lateness = inner_.wait_for_tick(k);
    if (k >= from_ && stall_ > 0.0) {
      advance_(plant_, stall_);
      lateness += stall_;
    }
    return lateness;
  }
  double now() const override { return inner_.now(); }

 private:
  LoopClock& inner_;
  std::uint64_t from_;
  double stall_;
  void* plant_;
  void (*advance_)(void*, double);
};

/// Where samples go. Called on the loop's thread: implementations must not block or allocate.
class SampleSink {
 public:
  virtual ~SampleSink() = default;
  /// False when the sample could not be taken (a full ring); the loop counts it.
  virtual bool on_sample(const RunLogRow& row) = 0;
};

/// One part of a run: a trajectory and the controller built for it. The segment owns both, except
/// where a caller lends a controller it wants to inspect afterwards (tests, benchmarks).
struct RunSegment {
  RunPhase phase = RunPhase::Trajectory;
  Trajectory trajectory;
  Controller* controller = nullptr;   ///< the segment's controller
  std::unique_ptr<Controller> owned;  ///< holds `controller` when the segment owns it

  static RunSegment owning(RunPhase phase, Trajectory traj, std::unique_ptr<Controller> c);
  static RunSegment lending(RunPhase phase, Trajectory traj, Controller& c);
};

/// Everything a run executes, prepared (allocated) before it starts.
struct RunProgram {
  std::vector<RunSegment> segments;  ///< in order; the approach (if any) first
  std::size_t total_samples() const;
};

/// How the loop ended a run, or that it goes on.
enum class LoopStatus {
  Running,
  Completed,  ///< every sample of every segment ran
  Stopped,    ///< a stop was requested
  Faulted,    ///< the backend or the controller failed; the robot was brought to a safe stop
};
const char* to_string(LoopStatus s);

/// Timing of the loop over its life (not only runs): lateness of the wake-ups and deadlines
/// missed (a sample whose work ended after the next tick was due).
struct LoopTiming {
  std::uint64_t ticks = 0;
  std::uint64_t missed_deadlines = 0;
  std::uint64_t dropped_samples = 0;                 ///< samples the sink refused
  double last_lateness = 0.0, max_lateness = 0.0;    ///< [s]
  double last_step_time = 0.0, max_step_time = 0.0;  ///< controller step [s]
};

/// How a run ends when it must end (stop request, deadline-miss streak, a joint limit ahead) or,
/// with stop_at_end, at the end of its trajectory: the currents ramp down to zero (Ramp) or hold
/// the arm against gravity (Hold, the model's gravity current) for `duration`, then the backend's
/// safe_stop() halts it (brakes). A backend fault always halts at once. The default policy is the
/// loop's original behaviour: an immediate safe stop on a stop request, none at the end.
struct SafeStopPolicy {
  enum class Mode { Ramp, Hold };
  Mode mode = Mode::Ramp;
  double duration = 0.0;          ///< [s] before the halt; 0: halt at once
  int max_missed_deadlines = 0;   ///< this many missed deadlines in a row stop the run; 0: never
  /// [rad]: stop when q + qd (age + dt) comes this close (age: the measurement's); < 0: off
  double joint_limit_margin = -1.0;
  bool stop_at_end = false;       ///< also halt (after the ramp/hold) at the trajectory's end
  /// This many controller steps in a row that fell back (StepStatus::Fallback: the MPC's QP was
  /// infeasible, hit its iteration limit or was rejected, and the rest of the last plan or the
  /// previous input was applied instead) stop the run; the reason names the QP's status. 0: never.
  int max_fallbacks = 0;
};

class LoopRunner {
 public:
  /// `model` is the controller's model (for the tool error of eq. 33). `truth` may be nullptr.
  /// References must outlive the runner.
  LoopRunner(const RobotParams& model, RobotBackend& robot, const GroundTruth* truth,
             LoopClock& clock, SampleSink& sink);
  /// A program still active is let go: its controllers no longer point at this runner's clock.
  ~LoopRunner();
  LoopRunner(const LoopRunner&) = delete;
  LoopRunner& operator=(const LoopRunner&) = delete;

  /// Starts executing `program` at the next tick (not owned; it must live until the run ends).
  /// Resets its controllers and lends them the clock until the run ends (then they have none
  /// again). Allocation-free.
  void begin(RunProgram& program);
  bool active() const { return program_ != nullptr; }
  /// The last measurement (for hold and status).
  const JointState& last_measurement() const { return meas_; }
  const Vec2& last_command() const { return u_; }
  /// Waits for the next tick and runs one sample: the program's if one is active, else `idle`
  /// (a hold controller, or nullptr to command nothing). Returns Running while the program goes
  /// on (and always while idle), else how it ended (once). `stop` requests the end of the program
  /// with a safe stop. Allocation-free.
  LoopStatus tick(Controller* idle, const std::stop_token& stop);
  /// Why the last program ended (a literal), "" when it completed.
  const char* stop_reason() const { return stop_reason_; }
  /// Samples the program has run so far, and where it is.
  std::uint32_t run_samples() const { return run_k_; }
  RunPhase phase() const { return phase_; }
  const LoopTiming& timing() const { return timing_; }
  /// The clock's next tick index (ticks so far).
  std::uint64_t next_tick() const { return tick_; }
  /// The tick (index, as next_tick() counts) in which the last program's stop condition was
  /// detected (a fault, a stop request, a streak, a joint limit ahead), and the tick in which
  /// the backend's safe_stop() ran (the halt; the ramp/hold of the policy lies between). Both
  /// UINT64_MAX while nothing was detected since begin().
  std::uint64_t stop_detected_tick() const { return detected_tick_; }
  std::uint64_t halt_tick() const { return halt_tick_; }

  /// Lets go of the active program without running it further: the caller has brought the robot
  /// to a safe stop itself (a server shutting down mid-run) and may free the program now.
  void abandon() { release_program(); }

  /// The safe-stop policy for the next programs (not during one).
  void set_safe_stop(const SafeStopPolicy& policy) { policy_ = policy; }

  /// Switches the loop to a new period between programs: the clock restarts at the next tick
  /// (tick 0 then), so a run at its own period starts on a fresh time base. Not during a program.
  void retime(double period);

  /// Runs `program` to its end (a simulation, or a blocking live run). Allocation-free.
  LoopStatus run(RunProgram& program, const std::stop_token& stop = {});

 private:
  LoopStatus end_program(LoopStatus status, const char* reason, bool safe_stop);
  // Ends now (duration 0) or starts the ramp/hold of the policy.
  LoopStatus begin_stop(LoopStatus status, const char* reason);
  LoopStatus stop_tick(bool read_ok);
  // The program's end: its controllers give the lent clock back, nothing points into it.
  void release_program();

  RobotParams model_;
  RobotBackend& robot_;
  const GroundTruth* truth_;
  LoopClock& clock_;
  SampleSink& sink_;
  RunProgram* program_ = nullptr;
  std::size_t segment_ = 0;
  std::size_t segment_k_ = 0;  // samples run in the current segment
  std::uint32_t run_k_ = 0;    // sample index within the run
  double segment_t0_ = 0.0;    // backend time of the segment's first sample [s]
  bool segment_started_ = false;
  RunPhase phase_ = RunPhase::Trajectory;
  std::uint64_t tick_ = 0;
  bool started_ = false;
  JointState meas_;
  Vec2 u_ = Vec2::Zero();
  const char* stop_reason_ = "";
  LoopTiming timing_;
  SafeStopPolicy policy_;
  bool stopping_ = false;  // in the policy's ramp/hold
  LoopStatus stop_status_ = LoopStatus::Stopped;
  Vec2 stop_u0_ = Vec2::Zero();
  int stop_ticks_ = 0, stop_k_ = 0;
  int missed_streak_ = 0;
  int fallback_streak_ = 0;
  std::uint64_t detected_tick_ = UINT64_MAX, halt_tick_ = UINT64_MAX;
};

}  // namespace armop::control
