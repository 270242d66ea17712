// The robot's loop thread, its mailbox and the module commands (see robot_loop.hpp).
#include "robot_loop.hpp"

#include <chrono>
#include <cmath>
#include <cstring>

#include "armop/control/simulated_robot.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/workspace.hpp"

namespace armop {
namespace {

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

Vec2 start_pose(const Scene& s) {
  const auto rest = rest_pose(s.robot);
  return rest ? *rest : Vec2(0.5 * (s.robot.q_min + s.robot.q_max));
}

}  // namespace

const char* to_string(RobotMode m) {
  switch (m) {
    case RobotMode::Holding:
      return "holding";
    case RobotMode::Running:
      return "running";
    case RobotMode::Braked:
      return "braked";
    case RobotMode::Fault:
      return "fault";
  }
  return "?";
}

RobotLoop::LoopStall RobotLoop::parse_loop_stall(const std::vector<std::string>& faults) {
  LoopStall stall;
  for (const std::string& f : faults) {
    if (!is_loop_stall(f)) continue;
    auto bad = [&f](const std::string& why) {
      throw Error(ErrorKind::InvalidRequest, "fault",
                  "'" + f + "': " + why +
                      " (loop-stall=DURATION[,after=TIME], e.g. "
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

BackendParts RobotLoop::make_backend(const Scene& scene, const OperatorOptions& opts,
                                     std::unique_ptr<control::FeedbackSwitch>& feedback_switch) {
  const hardware::BackendSpec spec =
      hardware::BackendSpec::parse(opts.backend == "simulated" ? "sim" : opts.backend);
  BackendOptions o;
  std::vector<std::string> bus_faults;  // the emulator's; a loop stall is the loop's own
  for (const std::string& f : opts.faults) {
    if (!is_loop_stall(f)) bus_faults.push_back(f);
  }
  o.faults = parse_faults(spec, bus_faults);
  if (opts.virtual_time && spec.kind != hardware::BackendSpec::Kind::Emulated) {
    throw Error(ErrorKind::InvalidRequest, "virtual_time",
                "simulated time needs the emulated backend (--backend emulated); the simulated "
                "arm's server loop and real modules run in wall-clock time");
  }
  o.virtual_time = opts.virtual_time;
  o.paced = true;  // the server's loop lives on: its time must not run away
  o.dt = scene.control.dt;
  o.start_pose = start_pose(scene);  // the emulated arm rests in its rest pose
  BackendParts b = ::armop::make_backend(scene, spec, o);
  if (b.sim) {
    // The loop drives the plant through the switch, so that a run may close the loop through
    // the camera; the wall clock advances whichever is active.
    feedback_switch =
        std::make_unique<control::FeedbackSwitch>(*b.sim, scene.hardware.loop_watchdog);
    b.sim_clock = std::make_unique<control::WallClock>(*feedback_switch, o.dt);
    b.robot = feedback_switch.get();
    b.truth = feedback_switch.get();
    b.clock = b.sim_clock.get();
  } else {
    // The modules through the switch too: a run may close the loop through the camera rendering
    // the emulated plant (session_camera()).
    feedback_switch = std::make_unique<control::FeedbackSwitch>(b.hw->driver());
    b.robot = feedback_switch.get();
  }
  return b;
}

RobotLoop::RobotLoop(const Scene& scene, const OperatorOptions& options, RunStore& store,
                     EventHub& hub)
    : scene_(scene),
      store_(store),
      hub_(hub),
      loop_stall_(parse_loop_stall(options.faults)),
      backend_(make_backend(scene, options, feedback_switch_)),
      robot_(*backend_.robot),
      clock_(*backend_.clock),
      runner_(scene.robot, robot_, backend_.truth, clock_, sink_),
      hold_(scene.robot, scene.control.pid, scene.control.dt) {
  camera_feedback_offered_ = ::armop::session_camera(backend_).plant != nullptr;
  // Every backend stops as the scene's safe_stop: says (streaks, a joint limit ahead, the ramp or
  // hold before the halt), so that a stop looks in simulation as it does on the arm. What follows
  // a completed trajectory is the server's idle policy (server.idle: hold or brake), not a halt.
  runner_.set_safe_stop(session_policy(scene, LoopKind::Server));
  const Vec2 q0 = start_pose(scene);
  if (backend_.sim) {
    // The simulated arm starts at rest in its rest pose, held there.
    Vec4 x0;
    x0 << q0 + scene.plant.joint_offsets, Vec2::Zero();
    backend_.sim->reset(x0, 0.0);
    hold_.set_target(q0);
    if (scene.server.idle == "brake") robot_.safe_stop();
  } else {
    // The modules start halted, on their brakes, until a run releases them.
    driver_ = &backend_.hw->driver();
    driver_->read_module_states();  // as setup left them (halted), for the status
    control::JointState js;
    if (robot_.read_state(js) != control::RobotStatus::Ok) {
      throw Error(ErrorKind::Io, "backend",
                  std::string("reading the arm failed: ") + robot_.fault_reason());
    }
    hold_.set_target(js.q);
  }
  for (const std::string& id : store.aborted_at_open()) {
    last_stop_reason_ = "run " + id + " was aborted: the server ended while it ran";
  }
  const double dog_timeout = scene.hardware.loop_watchdog;
  if (options.virtual_time) {
    // Simulated time stands while the loop stalls: no watchdog (nothing moves meanwhile).
  } else if (control::FeedbackSwitch* fs = backend_.sim ? feedback_switch_.get() : nullptr) {
    watchdog_ = std::make_unique<control::LoopWatchdog>(dog_timeout, [fs] { fs->watchdog_halt(); });
  } else if (hardware::PowerCubeDriver* d = driver_) {
    watchdog_ = std::make_unique<control::LoopWatchdog>(dog_timeout, [d] { d->watchdog_halt(); });
  }
  // What the loop starts in, so that a status read before its first tick tells the truth.
  publish_snapshot(starts_braked() ? RobotMode::Braked : RobotMode::Holding);
  loop_thread_ = std::thread([this] { loop_main(); });
  writer_thread_ = std::thread([this] { writer_main(); });
}

RobotLoop::~RobotLoop() { shutdown(); }

void RobotLoop::shutdown() {
  std::lock_guard<std::mutex> lock(start_mutex_);
  if (shut_down_) return;
  shut_down_ = true;
  quit_.store(true, std::memory_order_release);
  if (loop_thread_.joinable()) loop_thread_.join();
  if (writer_thread_.joinable()) writer_thread_.join();
  // A run handed over but never started (the loop ended first) is recorded as stopped.
  if (ActiveRun* p = pending_.exchange(nullptr)) {
    store_.finish_run(p->id, "stopped", "stopped: the server shut down before it started", "{}",
                      wall_ms());
  }
}

SessionCamera RobotLoop::session_camera() { return ::armop::session_camera(backend_); }

void RobotLoop::publish_snapshot(RobotMode m) {
  StateSnapshot::Values v;
  const control::JointState& s = runner_.last_measurement();
  const control::LoopTiming& t = runner_.timing();
  const Vec2 qt = backend_.truth != nullptr ? backend_.truth->true_angles() : s.q;
  const Vec2& u = runner_.last_command();
  double io = 0.0;
  std::array<double, 6> mods{};
  if (driver_ != nullptr) {
    io = driver_->stats().last_read_time + driver_->stats().last_apply_time;
    for (std::size_t i = 0; i < 2; ++i) {
      const hardware::ModuleStatus& ms = driver_->modules()[i];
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
         static_cast<double>(runner_.run_samples()),
         runner_.phase() == control::RunPhase::Approach ? 0.0 : 1.0,
         static_cast<double>(t.ticks),
         static_cast<double>(t.missed_deadlines),
         static_cast<double>(t.dropped_samples),
         t.last_lateness,
         t.max_lateness,
         t.last_step_time,
         t.max_step_time,
         clock_.period(),
         io,
         mods[0],
         mods[1],
         mods[2],
         mods[3],
         mods[4],
         mods[5]};
  snapshot_.write(v);
}

void RobotLoop::post_end(const RunEnd& end) {
  // Never full in practice (one end per run; the writer drains them every 5 ms), but a run's end
  // must not be lost: then the loop yields until there is room.
  while (!ends_.try_push(end)) std::this_thread::yield();
}

void RobotLoop::loop_main() {
  {
    // Memory is locked once for the process (armop serve), not per thread.
    const std::string sched = prepare_realtime_thread(/*lock_memory=*/false);
    std::lock_guard<std::mutex> lock(runs_mutex_);
    loop_scheduling_ = sched;
  }
  ActiveRun* run = nullptr;
  std::stop_token token;
  bool braked = starts_braked();
  while (!quit_.load(std::memory_order_acquire)) {
    if (run == nullptr) {
      if (ActiveRun* next = pending_.exchange(nullptr, std::memory_order_acq_rel)) {
        if (braked) {
          if (watchdog_) watchdog_->disarm();  // a CAN release is setup: it blocks for a while
          braked = robot_.release() != control::RobotStatus::Ok;
          if (!braked && watchdog_) watchdog_->rearm();
        }
        if (braked) {
          fault_.store(true, std::memory_order_release);
          post_end(
              {next, control::LoopStatus::Faulted, "the robot refused to release its brakes", 0});
        } else {
          run = next;
          token = run->stop.get_token();
          // Camera feedback (vision, fused): the loop switches to the session's camera decorator
          // at the start and back to the encoders before it reports the end; afterwards the
          // writer reads its statistics.
          feedback_switch_->use(run->session->camera_backend());
          run->session->attach();
          if (run->dt() != clock_.period()) runner_.retime(run->dt());
          runner_.begin(run->session->program());
        }
      }
      if (ModuleCommand* c = module_request_.exchange(nullptr, std::memory_order_acq_rel)) {
        if (watchdog_) watchdog_->disarm();
        do_module_command(*c, braked);
      }
      if (clear_fault_request_.exchange(false, std::memory_order_acq_rel)) {
        if (watchdog_) watchdog_->disarm();
        if (robot_.release() == control::RobotStatus::Ok) {
          if (watchdog_) watchdog_->rearm();
          fault_.store(false, std::memory_order_release);
          idle_fault_.store(false, std::memory_order_release);
          braked = false;
          hold_.set_target(runner_.last_measurement().q);
        }
      }
    }
    const bool holding = !braked && !fault_.load(std::memory_order_relaxed);
    const std::uint32_t samples_before = runner_.run_samples();
    const control::LoopStatus status = runner_.tick(holding ? &hold_ : nullptr, token);
    if (run != nullptr) note_stop_tick(*run, status, samples_before);
    if (watchdog_) {
      // Watched while the loop commands the arm; braked, a stall changes nothing.
      if (run != nullptr || holding) {
        watchdog_->arm();  // and kick
      } else {
        watchdog_->disarm();
      }
    }
    if (run != nullptr && loop_stall_.duration > 0.0 && !loop_stall_.done &&
        static_cast<double>(runner_.run_samples()) * run->dt() >= loop_stall_.after) {
      loop_stall_.done = true;
      // The injected fault (--fault loop-stall): the loop thread is off the CPU for a while.
      std::this_thread::sleep_for(std::chrono::duration<double>(loop_stall_.duration));
    }
    if (run == nullptr && holding && robot_.fault_reason()[0] != '\0') {
      // A fault while holding between runs: halt, latch it, say why.
      robot_.safe_stop();  // its stop sequence reads the state words that name the fault
      idle_fault_text_.write(robot_.fault_reason());
      braked = true;
      idle_fault_.store(true, std::memory_order_release);
      fault_.store(true, std::memory_order_release);
    }
    if (run != nullptr && runner_.run_samples() == 1 &&
        run->loop_start_ns.load(std::memory_order_relaxed) == 0) {
      run->loop_start_ns.store(wall_ns(), std::memory_order_release);  // just after sample 0
    }
    if (run != nullptr && status != control::LoopStatus::Running) {
      const bool ok = status == control::LoopStatus::Completed;
      const bool camera_run = feedback_switch_ && feedback_switch_->camera_active();
      feedback_switch_->use(nullptr);  // the encoders again, between runs
      run->session->detach();
      if (clock_.period() != scene_.control.dt) runner_.retime(scene_.control.dt);
      if (ok && driver_ != nullptr && !driver_->enabled()) {
        braked = true;  // the modules ended halted
      } else if (ok && scene_.server.idle == "brake") {
        robot_.safe_stop();
        braked = true;
      } else if (ok) {
        // After camera feedback the last measurement was the camera's (true angles): hold where
        // the encoders see the arm, or the hold would move it by the joint offsets.
        control::JointState js;
        if (camera_run && robot_.read_state(js) == control::RobotStatus::Ok) {
          hold_.set_target(js.q);
        } else {
          hold_.set_target(runner_.last_measurement().q);
        }
      } else {
        braked = true;  // the runner brought the robot to a safe stop
        if (status == control::LoopStatus::Faulted) {
          idle_fault_.store(false, std::memory_order_release);
          fault_.store(true, std::memory_order_release);
        }
      }
      run->halted = runner_.halt_tick() != UINT64_MAX;
      if (run->stop_ticks == 0) run->stop_after = runner_.run_samples();
      post_end({run, status, runner_.stop_reason(), runner_.run_samples()});
      run = nullptr;
      token = {};
    }
    RobotMode m = RobotMode::Holding;
    if (fault_.load(std::memory_order_relaxed)) {
      m = RobotMode::Fault;
    } else if (run != nullptr) {
      m = RobotMode::Running;
    } else if (braked) {
      m = RobotMode::Braked;
    }
    publish_snapshot(m);
  }
  // Shutdown: a moving robot is brought to a safe stop before the loop ends.
  if (run != nullptr) {
    robot_.safe_stop();
    runner_.abandon();  // the writer frees the run once it has recorded its end
    run->halted = true;
    if (run->stop_ticks == 0) run->stop_after = runner_.run_samples();
    feedback_switch_->use(nullptr);
    run->session->detach();
    post_end({run, control::LoopStatus::Stopped, "stopped: the server shut down",
              runner_.run_samples()});
  }
  if (watchdog_) watchdog_->disarm();
  loop_exited_.store(true, std::memory_order_release);
}

void RobotLoop::note_stop_tick(ActiveRun& run, control::LoopStatus status,
                               std::uint32_t samples_before) {
  // A tick of the stop sequence runs no controller sample; it follows the stop's detection. A
  // fault during the sequence halts without applying that tick's current.
  if (runner_.stop_detected_tick() == UINT64_MAX || runner_.run_samples() != samples_before ||
      status == control::LoopStatus::Faulted) {
    return;
  }
  if (run.stop_ticks == 0) run.stop_after = samples_before;
  if (run.stop_ticks < run.stop_currents.size()) {
    run.stop_currents[run.stop_ticks] = runner_.last_command();
  }
  ++run.stop_ticks;
}

void RobotLoop::do_module_command(ModuleCommand& c, bool& braked) {
  // Setup calls block and allocate: they run between runs only, never while a run goes.
  try {
    if (driver_ == nullptr) throw Error(ErrorKind::NotFound, "id", "this backend has no modules");
    driver_->safe_stop();  // every module halted (brakes on) before one is touched
    braked = true;
    if (c.kind == ModuleCommandKind::Reset) {
      driver_->reset_modules(c.module);
      driver_->halt_modules();  // a reset releases the brakes: keep the arm on them
    } else {
      driver_->home_modules(false, c.module);  // ends halted
    }
    driver_->read_module_states();
    if (driver_->acknowledge_fault()) {
      fault_.store(false, std::memory_order_release);
      idle_fault_.store(false, std::memory_order_release);
    }
  } catch (const std::exception& e) {
    c.error = e.what();
  }
  runner_.retime(clock_.period());  // the blocking calls took many periods: a fresh time base
  c.done.store(true, std::memory_order_release);
}

std::string RobotLoop::start(
    const std::function<std::unique_ptr<ActiveRun>(const Vec2& q_now)>& prepare) {
  std::lock_guard<std::mutex> start_lock(start_mutex_);  // one start at a time, not during
  if (shut_down_) throw Error(ErrorKind::Conflict, "", "the server is shutting down");
  {
    std::lock_guard<std::mutex> lock(runs_mutex_);
    if (current_) {
      throw Error(ErrorKind::Conflict, "", "run " + current_->id + " is active; stop it first");
    }
    if (module_busy_.load()) {
      throw Error(ErrorKind::Conflict, "", "a module is being reset or homed; try again after it");
    }
  }
  if (fault_.load()) {
    throw Error(ErrorKind::Conflict, "",
                "the robot reports a fault; clear it (POST /api/robot/clear-fault) first");
  }
  // Where the arm is now decides whether an approach move comes first. The arm holds still
  // between runs, so the state read here is where the run will start.
  const StateSnapshot::Values v = snapshot_.read();
  std::unique_ptr<ActiveRun> run = prepare(Vec2(v[StateSnapshot::Q1], v[StateSnapshot::Q2]));
  // Room for the stop sequence's currents (the loop allocates nothing): the policy's ticks.
  const double stop_duration = scene_.safe_stop.policy.duration;
  const auto stop_ticks = static_cast<std::size_t>(std::ceil(stop_duration / run->dt() - 1e-9));
  run->stop_currents.assign(std::max<std::size_t>(stop_ticks, 1) + 1, Vec2::Zero());
  run->settings_json = http::run_settings(run->settings);
  run->started_ms = wall_ms();
  run->id = store_.insert_run(run->plan_id, run->settings_json, run->started_ms);
  const std::string id = run->id;
  ActiveRun* handed = run.get();
  {
    std::lock_guard<std::mutex> lock(runs_mutex_);
    current_ = std::move(run);
  }
  pending_.store(handed, std::memory_order_release);
  hub_.publish("run", http::run_started_event(id, handed->plan_id, handed->settings_json,
                                              handed->total_samples(), handed->dt()));
  return id;
}

bool RobotLoop::stop(const std::string& id) {
  std::lock_guard<std::mutex> lock(runs_mutex_);
  if (!current_ || current_->id != id) return false;
  current_->stop.request_stop();
  return true;
}

bool RobotLoop::stop_all() {
  std::lock_guard<std::mutex> lock(runs_mutex_);
  if (!current_) return false;
  current_->stop.request_stop();
  return true;
}

bool RobotLoop::is_active(const std::string& id) const {
  std::lock_guard<std::mutex> lock(runs_mutex_);
  return current_ && current_->id == id;
}

std::optional<StoredRun> RobotLoop::unrecorded_end(const std::string& id) const {
  std::lock_guard<std::mutex> lock(runs_mutex_);
  const auto u = unrecorded_ends_.find(id);
  if (u == unrecorded_ends_.end()) return std::nullopt;
  return u->second;
}

void RobotLoop::clear_fault() {
  if (!fault_.load()) return;
  clear_fault_request_.store(true, std::memory_order_release);
  for (int i = 0; i < 100 && clear_fault_request_.load(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  if (fault_.load()) throw Error(ErrorKind::Conflict, "", "the robot did not clear its fault");
}

std::vector<ModuleReport> RobotLoop::modules(const StateSnapshot::Values& v) const {
  std::vector<ModuleReport> out;
  if (driver_ == nullptr) return out;
  const StateSnapshot::Field fields[2][3] = {
      {StateSnapshot::M1_STATE, StateSnapshot::M1_SHORT, StateSnapshot::M1_KNOWN},
      {StateSnapshot::M2_STATE, StateSnapshot::M2_SHORT, StateSnapshot::M2_KNOWN}};
  for (std::size_t j = 0; j < 2; ++j) {
    ModuleReport m;
    m.id = scene_.hardware.modules[j];
    m.joint = static_cast<int>(j + 1);
    m.state = static_cast<std::uint32_t>(v[fields[j][0]]);
    m.short_state = static_cast<std::uint8_t>(v[fields[j][1]]);
    m.known = v[fields[j][2]] != 0.0;
    out.push_back(m);
  }
  return out;
}

ModuleReport RobotLoop::module_command(ModuleCommandKind kind, int id) {
  if (driver_ == nullptr) {
    throw Error(ErrorKind::NotFound, "id",
                "the " + backend_.description +
                    " has no modules (start armop serve with a CAN "
                    "backend: --backend emulated | socketcan:IF | socketcand:HOST:PORT)");
  }
  if (id != scene_.hardware.modules[0] && id != scene_.hardware.modules[1]) {
    throw Error(ErrorKind::NotFound, "id",
                "no module " + std::to_string(id) + " (modules " +
                    std::to_string(scene_.hardware.modules[0]) + " and " +
                    std::to_string(scene_.hardware.modules[1]) + ")");
  }
  ModuleCommand cmd;
  cmd.kind = kind;
  cmd.module = id;
  {
    // Under the start lock: no run starts while the command is handed over; start() refuses
    // while module_busy_.
    std::lock_guard<std::mutex> start_lock(start_mutex_);
    if (shut_down_) throw Error(ErrorKind::Conflict, "", "the server is shutting down");
    std::lock_guard<std::mutex> lock(runs_mutex_);
    if (current_) {
      throw Error(ErrorKind::Conflict, "",
                  "run " + current_->id + " is active; modules are reset or homed between runs");
    }
    if (module_busy_.exchange(true)) {
      throw Error(ErrorKind::Conflict, "", "another module command is in progress");
    }
    module_request_.store(&cmd, std::memory_order_release);
  }
  {
    struct Idle {
      std::atomic<bool>& busy;
      ~Idle() { busy.store(false); }
    } idle{module_busy_};
    while (!cmd.done.load(std::memory_order_acquire)) {
      if (loop_exited_.load(std::memory_order_acquire)) {
        ModuleCommand* mine = &cmd;
        if (module_request_.compare_exchange_strong(mine, nullptr)) {
          throw Error(ErrorKind::Conflict, "", "the server is shutting down");
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
  if (!cmd.error.empty()) {
    throw Error(ErrorKind::Conflict, "id",
                std::string(kind == ModuleCommandKind::Reset ? "reset" : "homing") + " of module " +
                    std::to_string(id) + " failed: " + cmd.error);
  }
  // The loop publishes its snapshot after the command: wait for one that has it.
  const auto ticks = static_cast<std::uint64_t>(snapshot_.read()[StateSnapshot::TICKS]);
  for (int i = 0;
       i < 200 && static_cast<std::uint64_t>(snapshot_.read()[StateSnapshot::TICKS]) <= ticks + 1;
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  for (const ModuleReport& m : modules(snapshot_.read())) {
    if (m.id == id) return m;
  }
  return ModuleReport{};
}

void RobotLoop::fill_status(StatusReport& s,
                            std::optional<std::pair<double, double>>& run_camera) const {
  const StateSnapshot::Values v = snapshot_.read();
  s.mode = v.mode();
  s.t = v[StateSnapshot::T];
  s.q = Vec2(v[StateSnapshot::Q1], v[StateSnapshot::Q2]);
  s.qd = Vec2(v[StateSnapshot::QD1], v[StateSnapshot::QD2]);
  s.u = Vec2(v[StateSnapshot::U1], v[StateSnapshot::U2]);
  s.q_true = Vec2(v[StateSnapshot::QT1], v[StateSnapshot::QT2]);
  s.tool = end_effector(scene_.robot, s.q);
  s.backend_kind = backend_.spec.hardware() ? backend_.spec.text : "sim";
  s.backend_description = backend_.description;
  s.camera_feedback = camera_feedback_offered_;
  s.modules = modules(v);
  {
    std::lock_guard<std::mutex> lock(runs_mutex_);
    s.last_stop_reason = last_stop_reason_;
    s.scheduling = loop_scheduling_;
    double acquisition = 0.0, processing = 0.0;
    const control::JointCamera* cam = current_ ? current_->session->camera() : nullptr;
    if (cam != nullptr && cam->frame_times(acquisition, processing)) {
      run_camera.emplace(acquisition, processing);
    }
    if (current_) {
      StatusReport::Run r;
      r.id = current_->id;
      r.plan_id = current_->plan_id;
      r.approach = v[StateSnapshot::PHASE] == 0.0;
      r.k = static_cast<std::uint64_t>(v[StateSnapshot::RUN_K]);
      r.samples = current_->total_samples();
      r.dt = current_->dt();
      r.duration = current_->duration();
      r.feedback = current_->settings.feedback;
      r.e_ee = last_e_live_.load(std::memory_order_relaxed);
      r.max_e_ee = max_e_live_.load(std::memory_order_relaxed);
      s.run = std::move(r);
    }
  }
  s.period = v[StateSnapshot::PERIOD];
  s.ticks = static_cast<std::uint64_t>(v[StateSnapshot::TICKS]);
  s.missed_deadlines = static_cast<std::uint64_t>(v[StateSnapshot::MISSED]);
  s.dropped_samples = static_cast<std::uint64_t>(v[StateSnapshot::DROPPED]);
  s.lateness = v[StateSnapshot::LATENESS];
  s.lateness_max = v[StateSnapshot::MAX_LATENESS];
  s.step_time = v[StateSnapshot::STEP];
  s.step_time_max = v[StateSnapshot::MAX_STEP];
  s.io_time = v[StateSnapshot::IO];
  if (watchdog_) s.watchdog = scene_.hardware.loop_watchdog;
  s.cycle.controller = s.step_time;
  s.cycle.io = s.io_time;
  if (s.mode == RobotMode::Fault) {
    if (idle_fault_.load(std::memory_order_acquire)) {
      const std::string why = idle_fault_text_.read();
      s.faults.push_back("between runs: " +
                         (why.empty() ? std::string("the robot reports a fault") : why));
    } else {
      s.faults.push_back(s.last_stop_reason.empty() ? "the robot reports a fault"
                                                    : s.last_stop_reason);
    }
  }
}

}  // namespace armop
