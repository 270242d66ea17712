#include "armop/server/hardware_run.hpp"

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
#include "armop/control/watchdog.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/hardware/emulator.hpp"
#include "armop/server/run_session.hpp"

namespace armop {
namespace {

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

SessionCamera session_camera(BackendParts& b) {
  SessionCamera c;
  if (b.sim) {
    c.plant = b.sim.get();
  } else if (b.hw && b.hw->plant() != nullptr) {
    // The emulated modules: the camera renders their plant, the loop reads and commands them.
    c.plant = b.hw->plant();
    c.encoders = {&b.hw->driver(), b.hw->emulator()->start_time()};
    c.emulator = b.hw->emulator();
    c.bus = b.hw->bus();
  }
  c.unavailable = "camera feedback needs a simulated plant for the synthetic camera to render "
                  "(the simulated or the emulated backend); this one is the " + b.description;
  return c;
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
  o.paced = options.paced;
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
  validate_controller_choice(req, req.controller.value_or(scene.control.controller));
  const control::FeedbackMode mode = feedback_mode(req, true);
  if (mode != control::FeedbackMode::Encoder && (spec.kind == hardware::BackendSpec::Kind::SocketCan ||
                                                  spec.kind == hardware::BackendSpec::Kind::Socketcand)) {
    throw Error(ErrorKind::InvalidRequest, "feedback",
                "feedback '" + req.feedback +
                    "' closes the loop through the synthetic camera, which renders a simulated "
                    "plant: --backend sim or emulated (a real camera on the CAN backends is not "
                    "supported yet)");
  }
  std::vector<hardware::FaultSpec> faults = parse_faults(spec, req.faults);
  const Trajectory start = trajectory_for_run(scene, planned, req);

  BackendOptions options;
  options.dt = start.dt;
  options.start_pose = start.samples.front().q;  // the emulated arm rests where it starts
  options.virtual_time = req.virtual_time;
  options.faults = std::move(faults);
  BackendParts backend = make_backend(scene, spec, options);
  Vec2 q_now = start.samples.front().q;
  if (backend.sim) {
    place_for_feedback(*backend.sim, start, mode);
  } else {
    hardware::PowerCubeDriver& d = backend.hw->driver();
    control::JointState js;
    if (d.read_state(js) != control::RobotStatus::Ok) {
      throw Error(ErrorKind::Io, "backend", std::string("reading the arm failed: ") + d.fault_reason());
    }
    q_now = js.q;
  }
  SessionCamera camera = session_camera(backend);
  camera.camera_thread = !req.virtual_time;  // wall time: the loop never renders
  RunSession session(scene, planned, req, q_now, camera);

  RunResult result;
  result.dt = session.dt();
  result.controller = session.controller_description();
  result.warnings = session.warnings();
  result.approach = session.approach();
  result.backend = backend.description;
  hardware::HardwareBackend* hw = backend.hw.get();
  control::RobotBackend& robot = session.backend_over(*backend.robot);
  const control::GroundTruth* truth = backend.truth;
  control::LoopClock* clock = backend.clock;
  std::unique_ptr<control::LoopClock> camera_clock;
  if (control::CameraFeedback* v = session.camera_backend()) {
    result.backend += std::string(", ") + control::to_string(mode) + " feedback through the " +
                      session.camera_description();
    // On the simulated plant the decorator is the plant the clock advances (the emulated
    // modules' emulator advances it through the decorator on the bus's clock instead).
    if (backend.sim) {
      if (req.virtual_time) {
        camera_clock = std::make_unique<control::SimulatedClock>(*v, session.dt());
      } else {
        camera_clock = std::make_unique<control::WallClock>(*v, session.dt());
      }
      clock = camera_clock.get();
      truth = v;
    }
  }
  const std::size_t total = session.total_samples();

  if (!req.virtual_time) {
    result.notes.push_back("loop: " + prepare_realtime_thread(/*lock_memory=*/true));
  }
  result.log.reserve(total + 8);
  SampleRecorder recorder(4096, /*wait_when_full=*/req.virtual_time,
                          [&](const control::RunLogRow& row) { result.log.push_back(row); });
  control::LoopRunner runner(scene.robot, robot, truth, *clock, recorder.sink());
  runner.set_safe_stop(
      session_policy(scene, req.virtual_time ? LoopKind::VirtualRun : LoopKind::Live));

  std::unique_ptr<control::LoopWatchdog> watchdog;
  if (hw && !req.virtual_time) {
    hardware::PowerCubeDriver* d = &hw->driver();
    watchdog = std::make_unique<control::LoopWatchdog>(scene.hardware.loop_watchdog,
                                                        [d] { d->watchdog_halt(); });
    recorder.set_watchdog(watchdog.get());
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
        const std::size_t k = recorder.count();
        std::snprintf(line, sizeof line, "run %zu/%zu samples (%.1f of %.1f s), e_ee %.2f mm",
                      k, total, static_cast<double>(k) * session.dt(),
                      static_cast<double>(total) * session.dt(), recorder.last_e() * 1e3);
        req.on_status(line);
      }
    });
  }
  auto end_status = [&] {
    {
      std::lock_guard<std::mutex> lock(m);
      done = true;
    }
    cv.notify_all();
    if (status.joinable()) status.join();
  };
  // Released last, just before the first tick: from here the arm hangs on the loop's currents
  // (thread start-up under mlockall takes milliseconds the arm would spend falling).
  if (hw) {
    if (hw->driver().release() != control::RobotStatus::Ok) {
      end_status();
      throw Error(ErrorKind::Conflict, "backend",
                  std::string("the modules did not release: ") + hw->driver().fault_reason());
    }
  }

  const control::LoopStatus st = session.run(runner, req.stop, watchdog.get());
  recorder.finish();
  end_status();

  result.outcome = outcome_of(st);
  result.reason = runner.stop_reason();
  if (watchdog && watchdog->fired()) result.reason = "the loop watchdog halted the modules (the loop stalled)";
  control::RunMetrics metrics(result.log.size() + 1);
  for (const control::RunLogRow& r : result.log) {
    if (r.phase == control::RunPhase::Trajectory) metrics.add(r);
  }
  result.summary = control::finish_summary(metrics, st, result.reason.c_str());
  if (const control::CameraFeedback* v = session.camera_backend()) {
    const control::CameraFeedbackStats& c = v->stats();
    char line[320];
    constexpr double deg = 180.0 / M_PI;
    std::snprintf(line, sizeof line,
                  "camera: %llu frames measured, %llu lost%s%s, %llu held; oldest frame %.1f ms "
                  "when read; camera vs truth max %.3f / %.3f deg",
                  static_cast<unsigned long long>(c.frames),
                  static_cast<unsigned long long>(c.lost), c.lost > 0 ? ": " : "",
                  c.last_lost_reason, static_cast<unsigned long long>(c.held),
                  c.max_frame_age * 1e3, c.max_abs_camera_error[0] * deg,
                  c.max_abs_camera_error[1] * deg);
    result.notes.emplace_back(line);
  }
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
