#include "armop/server/hardware_run.hpp"

#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <thread>

#include "armop/control/loop.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/planner/trajectory_planner.hpp"

namespace armop {
namespace {

// Keeps every row in storage sized before the run; the status thread reads the count.
class RunSink final : public control::SampleSink {
 public:
  explicit RunSink(std::size_t capacity) : rows_(capacity) {}
  bool on_sample(const control::RunLogRow& row) override {
    if (watchdog_ != nullptr) watchdog_->kick();
    const std::size_t n = count_.load(std::memory_order_relaxed);
    if (n >= rows_.size()) return false;
    rows_[n] = row;
    last_e_.store(row.e_ee, std::memory_order_relaxed);
    count_.store(n + 1, std::memory_order_release);
    return true;
  }
  std::size_t count() const { return count_.load(std::memory_order_acquire); }
  double last_e() const { return last_e_.load(std::memory_order_relaxed); }
  std::vector<control::RunLogRow> take() {
    rows_.resize(count());
    return std::move(rows_);
  }
  void set_watchdog(hardware::LoopWatchdog* w) { watchdog_ = w; }

 private:
  std::vector<control::RunLogRow> rows_;
  std::atomic<std::size_t> count_{0};
  std::atomic<double> last_e_{0.0};
  hardware::LoopWatchdog* watchdog_ = nullptr;
};

// What a real-time loop asks for, and says when it may not have it.
std::string prepare_realtime() {
  std::string note;
  ::prctl(PR_SET_TIMERSLACK, 1000UL, 0UL, 0UL, 0UL);
  sched_param param{};
  param.sched_priority = 40;
  if (sched_setscheduler(0, SCHED_FIFO, &param) == 0) {
    note = "SCHED_FIFO priority 40";
  } else {
    note = std::string("normal scheduling (SCHED_FIFO refused: ") + std::strerror(errno) + ")";
  }
  if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
    note += ", memory locked";
  } else {
    note += std::string(", memory not locked (mlockall: ") + std::strerror(errno) + ")";
  }
  return note;
}

const char* outcome_of(control::LoopStatus s) {
  switch (s) {
    case control::LoopStatus::Completed:
      return "completed";
    case control::LoopStatus::Faulted:
      return "faulted";
    default:
      return "stopped";
  }
}

}  // namespace

std::vector<hardware::FaultSpec> parse_faults(const hardware::BackendSpec& spec,
                                              const std::vector<std::string>& faults) {
  if (!faults.empty() && spec.kind != hardware::BackendSpec::Kind::Emulated) {
    throw Error(ErrorKind::InvalidRequest, "fault",
                "faults are injected into the in-process emulator (--backend emulated); for "
                "socketcand give them to armop emulate");
  }
  std::vector<hardware::FaultSpec> parsed;
  for (const std::string& f : faults) parsed.push_back(hardware::FaultSpec::parse(f));
  return parsed;
}

BackendParts make_backend(const Scene& scene, const hardware::BackendSpec& spec,
                          const BackendOptions& options) {
  BackendParts b;
  b.spec = spec;
  if (!spec.hardware()) {
    b.sim = std::make_unique<control::SimulatedRobot>(scene.robot, scene.plant);
    if (options.virtual_time) {
      b.sim_clock = std::make_unique<control::SimulatedClock>(*b.sim, options.dt);
    } else {
      b.sim_clock = std::make_unique<control::WallClock>(*b.sim, options.dt);
    }
    b.robot = b.sim.get();
    b.truth = b.sim.get();
    b.clock = b.sim_clock.get();
    b.description = "simulated plant (in-process)";
    return b;
  }
  hardware::HardwareBackendOptions o;
  o.hardware = scene.hardware;
  o.plant = scene.plant;
  o.start_pose = options.start_pose;
  o.emulator.faults = options.faults;
  o.virtual_time = options.virtual_time;
  b.hw = std::make_unique<hardware::HardwareBackend>(spec, scene.robot, options.dt, o);
  b.hw->driver().start();  // discovery, configuration check, setup, homing; the modules end halted
  b.robot = &b.hw->driver();
  b.truth = b.hw->truth();
  b.clock = &b.hw->clock();
  b.description = b.hw->description();
  return b;
}

RunResult run_on_backend(const Scene& scene, const Trajectory& planned, const RunRequest& req) {
  const hardware::BackendSpec spec = hardware::BackendSpec::parse(req.backend);
  if (req.virtual_time && (spec.kind == hardware::BackendSpec::Kind::SocketCan ||
                           spec.kind == hardware::BackendSpec::Kind::Socketcand)) {
    throw Error(ErrorKind::InvalidRequest, "virtual_time",
                "simulated time needs an in-process plant (sim or emulated), not " + req.backend);
  }
  feedback_mode(req, false);  // camera feedback: armop simulate only, for now
  std::vector<hardware::FaultSpec> faults = parse_faults(spec, req.faults);
  const Trajectory traj = trajectory_for_run(scene, planned, req);
  BuiltController main = make_controller(scene, traj, req);

  RunResult result;
  result.dt = traj.dt;
  result.controller = main.description;
  result.warnings = main.warnings;
  const Vec2 q_start = traj.samples.front().q;

  BackendOptions options;
  options.dt = traj.dt;
  options.start_pose = q_start;  // the emulated arm rests where the trajectory starts
  options.virtual_time = req.virtual_time;
  options.faults = std::move(faults);
  BackendParts backend = make_backend(scene, spec, options);
  Vec2 q_now = q_start;
  if (backend.sim) {
    control::place_at_start(*backend.sim, traj);
  } else {
    hardware::PowerCubeDriver& d = backend.hw->driver();
    control::JointState js;
    if (d.read_state(js) != control::RobotStatus::Ok) {
      throw Error(ErrorKind::Io, "backend", std::string("reading the arm failed: ") + d.fault_reason());
    }
    q_now = js.q;
  }
  result.backend = backend.description;
  control::RobotBackend* robot = backend.robot;
  const control::GroundTruth* truth = backend.truth;
  control::LoopClock* clock = backend.clock;
  hardware::HardwareBackend* hw = backend.hw.get();

  control::RunProgram program;
  constexpr double kAtStart = 2e-3;  // [rad], as the operator server decides
  if ((q_now - q_start).cwiseAbs().maxCoeff() > kAtStart) {
    if (!within_joint_limits(scene.robot, q_now)) {
      throw Error(ErrorKind::Conflict, "", "the arm is outside its joint limits; it cannot approach the start");
    }
    planner::TimingOptions timing;
    timing.dt = traj.dt;
    planner::PlannedTrajectory approach = planner::plan_joint_waypoints(scene.robot, {q_now, q_start}, timing);
    BuiltController c = make_controller(scene, approach.trajectory, req);
    program.segments.push_back(control::RunSegment::owning(
        control::RunPhase::Approach, std::move(approach.trajectory), std::move(c.controller)));
    result.approach = true;
  }
  program.segments.push_back(
      control::RunSegment::owning(control::RunPhase::Trajectory, traj, std::move(main.controller)));
  const std::size_t total = program.total_samples();

  if (!req.virtual_time) result.notes.push_back("loop: " + prepare_realtime());
  RunSink sink(total + 8);
  control::LoopRunner runner(scene.robot, *robot, truth, *clock, sink);
  runner.set_safe_stop(scene.safe_stop.policy);

  std::unique_ptr<hardware::LoopWatchdog> watchdog;
  if (hw && !req.virtual_time) {
    hardware::PowerCubeDriver* d = &hw->driver();
    watchdog = std::make_unique<hardware::LoopWatchdog>(scene.hardware.loop_watchdog,
                                                        [d] { d->watchdog_halt(); });
    sink.set_watchdog(watchdog.get());
  }
  // The status line, off the loop's thread.
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  std::thread status;
  if (req.on_status) {
    status = std::thread([&] {
      std::unique_lock<std::mutex> lock(m);
      while (!cv.wait_for(lock, std::chrono::milliseconds(500), [&] { return done; })) {
        char line[200];
        const std::size_t k = sink.count();
        std::snprintf(line, sizeof line, "run %zu/%zu samples (%.1f of %.1f s), e_ee %.2f mm",
                      k, total, static_cast<double>(k) * traj.dt,
                      static_cast<double>(total) * traj.dt, sink.last_e() * 1e3);
        req.on_status(line);
      }
    });
  }
  // Released last, just before the first tick: from here the arm hangs on the loop's currents
  // (thread start-up under mlockall takes milliseconds the arm would spend falling).
  if (hw) {
    if (hw->driver().release() != control::RobotStatus::Ok) {
      {
        std::lock_guard<std::mutex> lock(m);
        done = true;
      }
      cv.notify_all();
      if (status.joinable()) status.join();
      throw Error(ErrorKind::Conflict, "backend",
                  std::string("the modules did not release: ") + hw->driver().fault_reason());
    }
  }

  if (watchdog) watchdog->arm();
  const control::LoopStatus st = runner.run(program, req.stop);
  if (watchdog) watchdog->disarm();
  {
    std::lock_guard<std::mutex> lock(m);
    done = true;
  }
  cv.notify_all();
  if (status.joinable()) status.join();

  result.outcome = outcome_of(st);
  result.reason = runner.stop_reason();
  if (watchdog && watchdog->fired()) result.reason = "the loop watchdog halted the modules (the loop stalled)";
  result.log = sink.take();
  control::RunMetrics metrics(result.log.size() + 1);
  for (const control::RunLogRow& r : result.log) {
    if (r.phase == control::RunPhase::Trajectory) metrics.add(r);
  }
  result.summary = control::finish_summary(metrics, st, result.reason.c_str());
  if (hw) {
    result.io = hw->driver().stats();
    for (const hardware::ModuleStatus& mod : hw->driver().modules()) {
      if (mod.state_known) {
        result.notes.push_back("module " + std::to_string(mod.id) + ": " +
                               hardware::pcube::describe_state(mod.state));
      }
    }
  }
  return result;
}

std::string run_summary(const RunResult& r) {
  const control::RunSummary& s = r.summary;
  std::string out;
  for (const std::string& w : r.warnings) out += "WARNING: " + w + "\n";
  char buf[1024];
  double io_sum = 0.0;
  for (const control::RunLogRow& row : r.log) io_sum += row.t_io;
  const double io_mean = r.log.empty() ? 0.0 : io_sum / static_cast<double>(r.log.size());
  std::snprintf(buf, sizeof buf,
                "%s on %s at %.0f ms: %s after %zu samples%s%s%s\n"
                "  end-effector error (eq. 33): max %.2f mm, RMS %.2f mm\n"
                "  max |u| %.3f A; I/O per cycle mean %.2f ms (%.0f%% of the period)",
                r.controller.c_str(), r.backend.c_str(), r.dt * 1e3, r.outcome.c_str(),
                r.log.size(), r.approach ? " (approach first)" : "", r.reason.empty() ? "" : ": ",
                r.reason.c_str(), s.max_e_ee * 1e3, s.rms_e_ee * 1e3, s.max_abs_u, io_mean * 1e3,
                100.0 * io_mean / r.dt);
  out += buf;
  for (const std::string& n : r.notes) out += "\n  " + n;
  return out;
}

}  // namespace armop
