#include "armop/hardware/powercube_driver.hpp"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <string>

#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/error.hpp"

namespace armop::hardware {

namespace pc = pcube;

const char* to_string(FaultKind k) {
  switch (k) {
    case FaultKind::None:
      return "none";
    case FaultKind::NoAnswer:
      return "no answer";
    case FaultKind::Malformed:
      return "malformed answer";
    case FaultKind::ModuleError:
      return "module error";
    case FaultKind::BusOff:
      return "bus-off";
    case FaultKind::Transport:
      return "transport";
    case FaultKind::Watchdog:
      return "watchdog";
  }
  return "?";
}

namespace {

const char* request_name(std::uint8_t cmd, std::uint8_t par) {
  if (cmd == pc::cmd::kGetParam) {
    switch (par) {
      case pc::par::kPosStateDio:
        return "GET POS+STATE";
      case pc::par::kVelocity:
        return "GET VELOCITY";
      case pc::par::kState:
        return "GET STATE";
      default:
        return "GET";
    }
  }
  if (cmd == pc::cmd::kSetMove) return "FCUR_ACK";
  if (cmd == pc::cmd::kHalt) return "HALT";
  if (cmd == pc::cmd::kReset) return "RESET";
  if (cmd == pc::cmd::kHome) return "HOME";
  if (cmd == pc::cmd::kSetParam) return "SET";
  return "command";
}

}  // namespace

PowerCubeDriver::PowerCubeDriver(CanTransport& bus, const HardwareConfig& cfg,
                                 const RobotParams& model)
    : bus_(bus), cfg_(cfg), model_(model) {
  cfg_.validate();
  for (int j = 0; j < 2; ++j) modules_[static_cast<std::size_t>(j)].id = cfg_.modules[static_cast<std::size_t>(j)];
}

int PowerCubeDriver::joint_of(int module) const {
  for (int j = 0; j < 2; ++j) {
    if (modules_[static_cast<std::size_t>(j)].id == module) return j;
  }
  return -1;
}

void PowerCubeDriver::set_fault(FaultKind kind, int module, const char* fmt, ...) {
  if (fault_.kind != FaultKind::None) return;  // the first fault is the reason
  fault_.kind = kind;
  fault_.module = module;
  va_list args;
  va_start(args, fmt);
  std::vsnprintf(fault_.text.data(), fault_.text.size(), fmt, args);
  va_end(args);
}

bool PowerCubeDriver::send(const CanFrame& f) {
  const CanStatus s = bus_.send(f);
  if (s == CanStatus::Ok) {
    ++stats_.frames_sent;
    return true;
  }
  if (s == CanStatus::BusOff) {
    set_fault(FaultKind::BusOff, 0, "CAN bus-off (%s): the modules cannot be reached",
              bus_.name().c_str());
  } else {
    set_fault(FaultKind::Transport, 0, "CAN send on %s failed: %s %s", bus_.name().c_str(),
              to_string(s), bus_.last_error().c_str());
  }
  return false;
}

bool PowerCubeDriver::handle_error_frame(const CanFrame& f) {
  ++stats_.error_frames;
  const CanBusError e = decode_error_frame(f);
  if (e.error_passive) ++stats_.error_passive;
  if (e.lost_arbitration) ++stats_.lost_arbitration;
  if (e.bus_off) {
    set_fault(FaultKind::BusOff, 0, "CAN bus-off on %s: the modules cannot be reached",
              bus_.name().c_str());
    return false;
  }
  return true;
}

bool PowerCubeDriver::received(CanStatus s) {
  if (s != CanStatus::Ok) {
    set_fault(s == CanStatus::BusOff ? FaultKind::BusOff : FaultKind::Transport, 0,
              "CAN receive on %s failed: %s %s", bus_.name().c_str(), to_string(s),
              bus_.last_error().c_str());
    return false;
  }
  ++stats_.frames_received;
  return true;
}

bool PowerCubeDriver::drain() {
  CanFrame f;
  for (;;) {
    const CanStatus s = bus_.receive(f, 0.0);
    if (s == CanStatus::Timeout) return true;
    if (!received(s)) return false;
    if (f.is_error()) {
      if (!handle_error_frame(f)) return false;
    } else {
      ++stats_.stray_frames;
    }
  }
}

void PowerCubeDriver::expect(int joint, std::uint8_t cmd, std::uint8_t par, std::uint8_t dlc) {
  Expect& e = expect_[static_cast<std::size_t>(n_expect_++)];
  e.joint = joint;
  e.cmd = cmd;
  e.par = par;
  e.dlc = dlc;
  e.got = false;
}

bool PowerCubeDriver::collect(const char* what, bool tolerate_missing) {
  int missing = n_expect_;
  CanFrame f;
  while (missing > 0) {
    const CanStatus s = bus_.receive(f, cfg_.answer_timeout);
    if (s == CanStatus::Timeout) {
      if (tolerate_missing) return false;
      for (int i = 0; i < n_expect_; ++i) {
        const Expect& e = expect_[static_cast<std::size_t>(i)];
        if (e.got) continue;
        const int id = modules_[static_cast<std::size_t>(e.joint)].id;
        set_fault(FaultKind::NoAnswer, id, "module %d: no answer to %s within %.1f ms (%s)", id,
                  request_name(e.cmd, e.par), cfg_.answer_timeout * 1e3, what);
        break;
      }
      return false;
    }
    if (!received(s)) return false;
    if (f.is_error()) {
      if (!handle_error_frame(f)) return false;
      continue;
    }
    const int id = pc::module_of(f, pc::kAnswerBase);
    const int joint = id == 0 ? -1 : joint_of(id);
    if (joint < 0) {
      ++stats_.stray_frames;
      continue;
    }
    // The answer must match one of this module's outstanding requests exactly; a module with
    // outstanding requests that says something else is malformed, one without is a stray.
    bool outstanding = false, matched = false;
    for (int i = 0; i < n_expect_; ++i) {
      Expect& e = expect_[static_cast<std::size_t>(i)];
      if (e.got || e.joint != joint) continue;
      outstanding = true;
      const bool has_par = e.cmd == pc::cmd::kGetParam || e.cmd == pc::cmd::kSetMove ||
                           e.cmd == pc::cmd::kSetParam;
      if (f.dlc >= 1 && f.data[0] == e.cmd && (!has_par || (f.dlc >= 2 && f.data[1] == e.par))) {
        if (f.dlc < e.dlc) {
          set_fault(FaultKind::Malformed, id,
                    "module %d: malformed answer to %s (%d data bytes, expected %d)", id,
                    request_name(e.cmd, e.par), f.dlc, e.dlc);
          return false;
        }
        e.got = true;
        e.answer = f;
        --missing;
        matched = true;
        break;
      }
    }
    if (!matched) {
      if (!outstanding || tolerate_missing) {
        ++stats_.stray_frames;
        continue;
      }
      set_fault(FaultKind::Malformed, id,
                "module %d: malformed answer (id 0x%03X, %d bytes, %02X %02X ...) during %s", id,
                static_cast<unsigned>(f.ident()), f.dlc, f.data[0], f.data[1], what);
      return false;
    }
  }
  return true;
}

bool PowerCubeDriver::refresh_watchdog_if_due(double now) {
  if (!cfg_.watchdog) return true;
  // The next chance to refresh is the next current command, about one cycle (the time since the
  // last command) from now: refresh now unless that chance still comes within watchdog_refresh.
  // Waiting for `now - last_refresh_ >= watchdog_refresh` instead stretched the interval to the
  // next cycle after it (60 ms of a 20 ms loop for 40 ms), leaving the modules' watchdog only
  // 40 ms of its 100 ms for a late wake-up.
  const double cycle = std::max(0.0, now - last_command_);
  last_command_ = now;
  if (now - last_refresh_ + cycle <= cfg_.watchdog_refresh + 1e-6) return true;
  last_refresh_ = now;
  return send(pc::broadcast(pc::cmd::kWatchdog));
}

control::RobotStatus PowerCubeDriver::read_state(control::JointState& out) {
  if (fault_.kind != FaultKind::None) return control::RobotStatus::Fault;
  if (watchdog_fired_.load(std::memory_order_acquire)) {
    set_fault(FaultKind::Watchdog, 0, "the loop watchdog halted the modules (the loop stalled)");
    enabled_ = false;
    return control::RobotStatus::Fault;
  }
  const double t0 = bus_.now();
  if (!drain()) return control::RobotStatus::Fault;
  n_expect_ = 0;
  for (int j = 0; j < 2; ++j) {
    const int id = modules_[static_cast<std::size_t>(j)].id;
    if (!send(pc::get_request(id, pc::par::kPosStateDio))) return control::RobotStatus::Fault;
    expect(j, pc::cmd::kGetParam, pc::par::kPosStateDio, 8);
    if (!send(pc::get_request(id, pc::par::kVelocity))) return control::RobotStatus::Fault;
    expect(j, pc::cmd::kGetParam, pc::par::kVelocity, 6);
  }
  ++stats_.cycles;
  if (!collect("reading the state")) return control::RobotStatus::Fault;
  out.t = t0;
  out.age = 0.0;  // the modules' encoders, read now
  for (int i = 0; i < n_expect_; ++i) {
    const Expect& e = expect_[static_cast<std::size_t>(i)];
    ModuleStatus& m = modules_[static_cast<std::size_t>(e.joint)];
    const float v = pc::read_f32(e.answer, 2);
    if (!std::isfinite(v)) {
      set_fault(FaultKind::Malformed, m.id, "module %d: non-finite value in %s", m.id,
                request_name(e.cmd, e.par));
      return control::RobotStatus::Fault;
    }
    if (e.par == pc::par::kPosStateDio) {
      m.position = v;
      m.short_state = e.answer.data[6];
    } else {
      m.velocity = v;
    }
  }
  for (int j = 0; j < 2; ++j) {
    const ModuleStatus& m = modules_[static_cast<std::size_t>(j)];
    if (enabled_ && (m.short_state & pc::short_state::kNotOk) != 0) {
      set_fault(FaultKind::ModuleError, m.id,
                "module %d reports not ok (error, halted or not homed)", m.id);
      return control::RobotStatus::Fault;
    }
    out.q[j] = cfg_.joint_angle(j, m.position);
    out.qd[j] = cfg_.directions[j] * m.velocity;
  }
  stats_.last_read_time = bus_.now() - t0;
  return control::RobotStatus::Ok;
}

control::RobotStatus PowerCubeDriver::apply_currents(const Vec2& u) {
  if (fault_.kind != FaultKind::None || !enabled_) return control::RobotStatus::Fault;
  if (!u.allFinite()) {
    set_fault(FaultKind::Malformed, 0, "non-finite current command");
    return control::RobotStatus::Fault;
  }
  const double t0 = bus_.now();
  n_expect_ = 0;
  for (int j = 0; j < 2; ++j) {
    ModuleStatus& m = modules_[static_cast<std::size_t>(j)];
    const double amps = std::clamp(cfg_.directions[j] * u[j], -cfg_.max_current[j], cfg_.max_current[j]);
    if (!send(pc::current_request(m.id, static_cast<float>(amps), true)))
      return control::RobotStatus::Fault;
    m.current = amps;
    expect(j, pc::cmd::kSetMove, pc::motion::kFcurAck, 8);
  }
  if (!refresh_watchdog_if_due(t0)) return control::RobotStatus::Fault;
  if (!collect("commanding currents")) return control::RobotStatus::Fault;
  for (int i = 0; i < n_expect_; ++i) {
    const Expect& e = expect_[static_cast<std::size_t>(i)];
    ModuleStatus& m = modules_[static_cast<std::size_t>(e.joint)];
    m.short_state = e.answer.data[6];
    if ((m.short_state & pc::short_state::kNotOk) != 0) {
      set_fault(FaultKind::ModuleError, m.id,
                "module %d reports not ok after the current command (error or halted)", m.id);
      return control::RobotStatus::Fault;
    }
  }
  stats_.last_apply_time = bus_.now() - t0;
  return control::RobotStatus::Ok;
}

void PowerCubeDriver::safe_stop() {
  enabled_ = false;
  // HALT first, to every module, whatever else failed: the brakes engage.
  n_expect_ = 0;
  for (int j = 0; j < 2; ++j) {
    const int id = modules_[static_cast<std::size_t>(j)].id;
    if (bus_.send(pc::command_request(id, pc::cmd::kHalt)) == CanStatus::Ok) {
      ++stats_.frames_sent;
      expect(j, pc::cmd::kHalt, 0, 1);
    }
  }
  if (n_expect_ == 0) return;  // the bus takes nothing (bus-off): nothing more to do
  (void)collect("the stop sequence", true);
  // Then why: each module's state word, for the record.
  n_expect_ = 0;
  for (int j = 0; j < 2; ++j) {
    const int id = modules_[static_cast<std::size_t>(j)].id;
    if (bus_.send(pc::get_request(id, pc::par::kState)) == CanStatus::Ok) {
      ++stats_.frames_sent;
      expect(j, pc::cmd::kGetParam, pc::par::kState, 6);
    }
  }
  (void)collect("the stop sequence", true);
  for (int i = 0; i < n_expect_; ++i) {
    const Expect& e = expect_[static_cast<std::size_t>(i)];
    if (!e.got) continue;
    ModuleStatus& m = modules_[static_cast<std::size_t>(e.joint)];
    m.state = pc::read_u32(e.answer, 2);
    m.state_known = true;
  }
  // A module error named by its state word is the more precise reason.
  if (fault_.kind == FaultKind::ModuleError) {
    const int j = joint_of(fault_.module);
    if (j >= 0 && modules_[static_cast<std::size_t>(j)].state_known) {
      const std::uint32_t s = modules_[static_cast<std::size_t>(j)].state;
      if (const char* name = pc::fault_name(s)) {
        fault_.state = s;
        std::snprintf(fault_.text.data(), fault_.text.size(), "module %d: %s (state 0x%08X)",
                      fault_.module, name, static_cast<unsigned>(s));
      }
    }
  }
}

void PowerCubeDriver::watchdog_halt() {
  watchdog_fired_.store(true, std::memory_order_release);
  for (int j = 0; j < 2; ++j) {
    (void)bus_.send(pc::command_request(modules_[static_cast<std::size_t>(j)].id, pc::cmd::kHalt));
  }
}

control::RobotStatus PowerCubeDriver::release() {
  try {
    reset_modules();
    read_module_states();
  } catch (const std::exception& e) {
    fault_ = HardwareFault{};
    set_fault(FaultKind::NoAnswer, 0, "release: %s", e.what());
    return control::RobotStatus::Fault;
  }
  for (const ModuleStatus& m : modules_) {
    if ((m.state & (pc::state::kFaultMask | pc::state::kHalted)) != 0 ||
        (m.state & pc::state::kHomeOk) == 0) {
      fault_ = HardwareFault{};
      set_fault(FaultKind::ModuleError, m.id, "module %d did not come back after reset: %s", m.id,
                pc::describe_state(m.state).c_str());
      fault_.state = m.state;
      return control::RobotStatus::Fault;
    }
  }
  fault_ = HardwareFault{};
  watchdog_fired_.store(false, std::memory_order_release);
  last_refresh_ = -1e9;
  last_command_ = -1e9;
  enabled_ = true;
  return control::RobotStatus::Ok;
}

// --- setup ---

CanFrame PowerCubeDriver::exchange(const CanFrame& request, std::uint8_t cmd, std::uint8_t par,
                                   const char* what) {
  const int id = static_cast<int>(request.ident() & 0x1F);
  CanFrame f;
  (void)drain();
  if (bus_.send(request) != CanStatus::Ok) {
    throw Error(ErrorKind::Io, "backend",
                std::string("CAN send on ") + bus_.name() + " failed (" + what + "): " +
                    bus_.last_error());
  }
  ++stats_.frames_sent;
  const double deadline = bus_.now() + cfg_.setup_timeout;
  while (bus_.now() < deadline) {
    const CanStatus s = bus_.receive(f, std::max(0.0, deadline - bus_.now()));
    if (s == CanStatus::Timeout) break;
    if (s != CanStatus::Ok) {
      throw Error(ErrorKind::Io, "backend",
                  std::string("CAN receive on ") + bus_.name() + ": " + to_string(s) + " " +
                      bus_.last_error());
    }
    ++stats_.frames_received;
    if (f.is_error()) {
      const CanBusError e = decode_error_frame(f);
      if (e.bus_off) throw Error(ErrorKind::Io, "backend", "CAN bus-off on " + bus_.name());
      continue;
    }
    if (pc::module_of(f, pc::kAnswerBase) == id && f.dlc >= 1 && f.data[0] == cmd &&
        (cmd == pc::cmd::kReset || cmd == pc::cmd::kHome || cmd == pc::cmd::kHalt ||
         (f.dlc >= 2 && f.data[1] == par))) {
      return f;
    }
    ++stats_.stray_frames;
  }
  char buf[160];
  std::snprintf(buf, sizeof buf, "module %d: no answer to %s within %.0f ms on %s", id, what,
                cfg_.setup_timeout * 1e3, bus_.name().c_str());
  throw Error(ErrorKind::Io, "backend", buf);
}

std::vector<int> PowerCubeDriver::discover(int first, int last) {
  std::vector<int> found;
  for (int id = std::max(first, 1); id <= std::min(last, 31); ++id) {
    try {
      const CanFrame a =
          exchange(pc::get_request(id, pc::par::kVersion), pc::cmd::kGetParam, pc::par::kVersion,
                   "GET VERSION");
      found.push_back(id);
      const int j = joint_of(id);
      if (j >= 0) modules_[static_cast<std::size_t>(j)].version = pc::read_u16(a, 2);
    } catch (const Error& e) {
      if (std::string(e.what()).find("no answer") == std::string::npos) throw;
    }
  }
  return found;
}

void PowerCubeDriver::check_configuration() {
  for (int j = 0; j < 2; ++j) {
    const int id = modules_[static_cast<std::size_t>(j)].id;
    const float gear = pc::read_f32(
        exchange(pc::get_request(id, pc::par::kGearRatio), pc::cmd::kGetParam, pc::par::kGearRatio,
                 "GET GEARRATIO"),
        2);
    const double expected = model_.gear_ratio[j];
    if (!(std::abs(gear - expected) <= cfg_.gear_ratio_tolerance * expected)) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "module %d (joint %d): gear ratio %.3f, the scene's model expects %.3f", id,
                    j + 1, static_cast<double>(gear), expected);
      throw Error(ErrorKind::InvalidInput, "hardware", buf);
    }
    const double lo = pc::read_f32(exchange(pc::get_request(id, pc::par::kMinPos),
                                            pc::cmd::kGetParam, pc::par::kMinPos, "GET MINPOS"),
                                   2);
    const double hi = pc::read_f32(exchange(pc::get_request(id, pc::par::kMaxPos),
                                            pc::cmd::kGetParam, pc::par::kMaxPos, "GET MAXPOS"),
                                   2);
    // The model's joint range in the module's frame must lie within the module's own limits, or
    // the module would stop (BEYOND_SOFT) where the controller expects to move.
    const double a = cfg_.module_position(j, model_.q_min[j]);
    const double b = cfg_.module_position(j, model_.q_max[j]);
    const double need_lo = std::min(a, b) , need_hi = std::max(a, b);
    constexpr double kSlack = 1e-4;  // float32 rounding of the module's limits [rad]
    if (lo > need_lo + kSlack || hi < need_hi - kSlack) {
      char buf[220];
      std::snprintf(buf, sizeof buf,
                    "module %d (joint %d): position limits [%.4f, %.4f] rad do not cover the "
                    "scene's joint range [%.4f, %.4f] rad (module frame)",
                    id, j + 1, lo, hi, need_lo, need_hi);
      throw Error(ErrorKind::InvalidInput, "hardware", buf);
    }
  }
}

void PowerCubeDriver::configure_modules() {
  for (int j = 0; j < 2; ++j) {
    const int id = modules_[static_cast<std::size_t>(j)].id;
    (void)exchange(pc::set_float_request(id, pc::par::kMaxCurrent,
                                         static_cast<float>(cfg_.max_current[j])),
                   pc::cmd::kSetParam, pc::par::kMaxCurrent, "SET MAXCUR");
    std::uint32_t config = pc::read_u32(exchange(pc::get_request(id, pc::par::kConfig),
                                                 pc::cmd::kGetParam, pc::par::kConfig,
                                                 "GET CONFIG"),
                                        2);
    const std::uint32_t want =
        cfg_.watchdog ? (config | pc::config::kWatchdogEnable) : (config & ~pc::config::kWatchdogEnable);
    if (want != config) {
      (void)exchange(pc::set_u32_request(id, pc::par::kConfig, want), pc::cmd::kSetParam,
                     pc::par::kConfig, "SET CONFIG");
      config = want;
    }
  }
}

void PowerCubeDriver::reset_modules(int only) {
  for (const ModuleStatus& m : modules_) {
    if (only != 0 && m.id != only) continue;
    (void)exchange(pc::command_request(m.id, pc::cmd::kReset), pc::cmd::kReset, 0, "RESET");
  }
}

void PowerCubeDriver::halt_modules() {
  enabled_ = false;
  for (const ModuleStatus& m : modules_) {
    (void)exchange(pc::command_request(m.id, pc::cmd::kHalt), pc::cmd::kHalt, 0, "HALT");
  }
}

void PowerCubeDriver::read_module_states() {
  for (ModuleStatus& m : modules_) {
    m.state = pc::read_u32(exchange(pc::get_request(m.id, pc::par::kState), pc::cmd::kGetParam,
                                    pc::par::kState, "GET STATE"),
                           2);
    m.state_known = true;
  }
}

void PowerCubeDriver::home_modules(bool only_unhomed, int only) {
  read_module_states();
  bool any = false;
  for (const ModuleStatus& m : modules_) {
    if (only != 0 && m.id != only) continue;
    if (only_unhomed && (m.state & pc::state::kHomeOk) != 0) continue;
    // A halted or faulted module does not home: reset it first.
    (void)exchange(pc::command_request(m.id, pc::cmd::kReset), pc::cmd::kReset, 0, "RESET");
    (void)exchange(pc::command_request(m.id, pc::cmd::kHome), pc::cmd::kHome, 0, "HOME");
    any = true;
  }
  if (!any) return;
  const double deadline = bus_.now() + cfg_.home_timeout;
  for (;;) {
    read_module_states();
    bool done = true;
    for (const ModuleStatus& m : modules_) {
      if (only != 0 && m.id != only) continue;
      if ((m.state & pc::state::kFaultMask) != 0) {
        throw Error(ErrorKind::Conflict, "hardware",
                    "module " + std::to_string(m.id) + " faulted while homing: " +
                        pc::describe_state(m.state));
      }
      done = done && (m.state & pc::state::kHomeOk) != 0;
    }
    if (done) break;
    if (bus_.now() > deadline) {
      throw Error(ErrorKind::Conflict, "hardware", "homing did not end within the home timeout");
    }
    bus_.sleep_until(bus_.now() + 0.1);  // the reference drivers poll every 100 ms
  }
  halt_modules();  // homing leaves the modules braked until the loop releases them
}

bool PowerCubeDriver::acknowledge_fault() {
  for (const ModuleStatus& m : modules_) {
    if (!m.state_known || (m.state & (pc::state::kError | pc::state::kFaultMask)) != 0) {
      return fault_.kind == FaultKind::None;
    }
  }
  fault_ = HardwareFault{};
  watchdog_fired_.store(false, std::memory_order_release);
  return true;
}

void PowerCubeDriver::start() {
  fault_ = HardwareFault{};
  const std::vector<int> found = discover(std::min(cfg_.modules[0], cfg_.modules[1]),
                                          std::max(cfg_.modules[0], cfg_.modules[1]));
  for (const ModuleStatus& m : modules_) {
    if (std::find(found.begin(), found.end(), m.id) == found.end()) {
      throw Error(ErrorKind::Io, "backend",
                  "module " + std::to_string(m.id) + " does not answer on " + bus_.name() +
                      " (no VERSION answer)");
    }
  }
  check_configuration();
  configure_modules();
  if (cfg_.home_on_start) home_modules(true);
  halt_modules();
}

}  // namespace armop::hardware
