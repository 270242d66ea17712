#include "armop/hardware/emulator.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

#include "armop/hardware/powercube_protocol.hpp"
#include "armop/model/error.hpp"

namespace armop::hardware {

namespace pc = pcube;

namespace {

[[noreturn]] void bad_fault(const std::string& text, const std::string& why) {
  throw Error(ErrorKind::InvalidRequest, "fault", "fault '" + text + "': " + why);
}

bool parse_number(std::string_view s, double& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(out);
}

// "5ms", "0.2s", "2" (seconds) -> seconds.
bool parse_duration(std::string_view s, double& out) {
  double scale = 1.0;
  if (s.size() > 2 && s.substr(s.size() - 2) == "ms") {
    scale = 1e-3;
    s.remove_suffix(2);
  } else if (s.size() > 1 && s.back() == 's') {
    s.remove_suffix(1);
  }
  if (!parse_number(s, out) || out < 0.0) return false;
  out *= scale;
  return true;
}

}  // namespace

FaultSpec FaultSpec::parse(const std::string& text) {
  FaultSpec f;
  std::vector<std::string_view> parts;
  std::string_view rest = text;
  while (!rest.empty()) {
    const auto comma = rest.find(',');
    parts.push_back(rest.substr(0, comma));
    if (comma == std::string_view::npos) break;
    rest.remove_prefix(comma + 1);
  }
  if (parts.empty() || parts[0].empty()) bad_fault(text, "expected KIND[,module=ID][,after=...][,count=N]");
  std::string_view kind = parts[0], value;
  if (const auto eq = kind.find('='); eq != std::string_view::npos) {
    value = kind.substr(eq + 1);
    kind = kind.substr(0, eq);
  }
  if (kind == "drop") {
    f.kind = Kind::Drop;
  } else if (kind == "delay") {
    f.kind = Kind::Delay;
    if (!parse_duration(value, f.delay) || f.delay <= 0.0)
      bad_fault(text, "delay needs a duration, e.g. delay=5ms");
  } else if (kind == "corrupt") {
    f.kind = Kind::Corrupt;
  } else if (kind == "following-error") {
    f.kind = Kind::FollowingError;
  } else if (kind == "power-fault") {
    f.kind = Kind::PowerFault;
  } else if (kind == "current-limit") {
    f.kind = Kind::CurrentLimit;
  } else if (kind == "bus-off") {
    f.kind = Kind::BusOff;
  } else if (kind == "silent") {
    f.kind = Kind::Silent;
  } else {
    bad_fault(text,
              "unknown kind '" + std::string(kind) +
                  "' (drop, delay=DURATION, corrupt, following-error, power-fault, "
                  "current-limit, bus-off, silent)");
  }
  if (f.kind != Kind::Delay && !value.empty()) bad_fault(text, "only delay takes a value");
  for (std::size_t i = 1; i < parts.size(); ++i) {
    const std::string_view p = parts[i];
    const auto eq = p.find('=');
    if (eq == std::string_view::npos) bad_fault(text, "expected key=value, got '" + std::string(p) + "'");
    const std::string_view key = p.substr(0, eq), v = p.substr(eq + 1);
    double x = 0.0;
    if (key == "module") {
      if (!parse_number(v, x) || x < 1 || x > 31 || x != std::floor(x))
        bad_fault(text, "module must be an id 1..31");
      f.module = static_cast<int>(x);
    } else if (key == "after") {
      if (v.size() > 6 && v.substr(v.size() - 6) == "frames") {
        if (!parse_number(v.substr(0, v.size() - 6), x) || x < 0 || x != std::floor(x))
          bad_fault(text, "after=Nframes needs a whole number");
        f.after_frames = static_cast<long>(x);
      } else if (!parse_duration(v, f.after_time)) {
        bad_fault(text, "after must be a time (2s, 500ms) or a frame count (120frames)");
      }
    } else if (key == "count") {
      if (!parse_number(v, x) || x < 0 || x != std::floor(x) || x > 1e9)
        bad_fault(text, "count must be a whole number >= 0");
      f.count = static_cast<int>(x);
    } else {
      bad_fault(text, "unknown key '" + std::string(key) + "' (module, after, count)");
    }
  }
  return f;
}

std::string FaultSpec::describe() const {
  static const char* names[] = {"drop",          "delay",         "corrupt", "following-error",
                                "power-fault",   "current-limit", "bus-off", "silent"};
  std::string s = names[static_cast<int>(kind)];
  char buf[96];
  if (kind == Kind::Delay) {
    std::snprintf(buf, sizeof buf, "=%gms", delay * 1e3);
    s += buf;
  }
  s += module == 0 ? " on every module" : " on module " + std::to_string(module);
  if (after_frames >= 0) {
    s += " after " + std::to_string(after_frames) + " frames";
  } else {
    std::snprintf(buf, sizeof buf, " after %g s", after_time);
    s += buf;
  }
  return s;
}

PowerCubeEmulator::PowerCubeEmulator(control::SimulatedRobot& plant, const RobotParams& model,
                                     const HardwareConfig& hw, EmulatorOptions options,
                                     double t_start)
    : plant_(plant), model_(model), hw_(hw), opt_(std::move(options)), t_start_(t_start),
      t_(t_start) {
  if (opt_.module_ids.empty()) throw Error(ErrorKind::InvalidRequest, "modules", "no modules to emulate");
  for (std::size_t i = 0; i < opt_.module_ids.size(); ++i) {
    const int id = opt_.module_ids[i];
    if (id < 1 || id > 31) {
      throw Error(ErrorKind::InvalidRequest, "modules", "module ids must be 1..31, got " + std::to_string(id));
    }
    for (std::size_t k = 0; k < i; ++k) {
      if (opt_.module_ids[k] == id)
        throw Error(ErrorKind::InvalidRequest, "modules", "module " + std::to_string(id) + " listed twice");
    }
    Module m;
    m.id = id;
    for (int j = 0; j < 2; ++j) {
      if (hw_.modules[static_cast<std::size_t>(j)] == id) m.joint = j;
    }
    m.state = pc::state::kHalted | pc::state::kBrakeActive;  // power-on: braked, not homed
    m.config = pc::config::kBrakePresent | pc::config::kBrakeAtPowerOn;
    m.max_current = m.joint >= 0 ? static_cast<float>(model_.u_max[m.joint]) : 4.0F;
    modules_.push_back(m);
  }
  for (const FaultSpec& f : opt_.faults) add_fault(f);
  faults_.reserve(64);
  record_.resize(kRecordCapacity);
  plant_.safe_stop();
  braked_ = true;
}

void PowerCubeEmulator::add_fault(const FaultSpec& f) {
  ActiveFault a;
  a.spec = f;
  a.remaining = f.count == 0 ? -1 : f.count;
  faults_.push_back(a);
}

std::vector<ReceivedFrame> PowerCubeEmulator::received() const {
  std::vector<ReceivedFrame> out;
  const long n = std::min<long>(frames_, kRecordCapacity);
  for (long i = frames_ - n; i < frames_; ++i) out.push_back(record_[static_cast<std::size_t>(i % kRecordCapacity)]);
  return out;
}

PowerCubeEmulator::Module* PowerCubeEmulator::module_by_id(int id) {
  for (Module& m : modules_) {
    if (m.id == id) return &m;
  }
  return nullptr;
}

float PowerCubeEmulator::position_of(const Module& m) {
  if (m.joint < 0) return 0.0F;
  control::JointState js;
  (void)plant_.read_state(js);
  return static_cast<float>(hw_.module_position(m.joint, js.q[m.joint]));
}

float PowerCubeEmulator::velocity_of(const Module& m) {
  if (m.joint < 0) return 0.0F;
  control::JointState js;
  (void)plant_.read_state(js);
  return static_cast<float>(hw_.directions[m.joint] * js.qd[m.joint]);
}

void PowerCubeEmulator::update_brakes() {
  bool brake = false;
  for (const Module& m : modules_) {
    // A module that is halted, faulted or not homed holds its brake (homing is not emulated as
    // a motion: the arm stays where it is).
    if (m.joint >= 0 && ((m.state & (pc::state::kHalted | pc::state::kError)) != 0 ||
                         (m.state & pc::state::kHomeOk) == 0)) {
      brake = true;
    }
  }
  for (Module& m : modules_) {
    if (brake) {
      m.state |= pc::state::kBrakeActive;
    } else {
      m.state &= ~pc::state::kBrakeActive;
    }
  }
  if (brake && !braked_) plant_.safe_stop();
  if (!brake && braked_) (void)plant_.release();
  braked_ = brake;
  if (!braked_) {
    Vec2 u = Vec2::Zero();
    for (const Module& m : modules_) {
      if (m.joint >= 0) u[m.joint] = hw_.directions[m.joint] * static_cast<double>(m.current);
    }
    (void)plant_.apply_currents(u);
  }
}

void PowerCubeEmulator::halt(Module& m) {
  m.state |= pc::state::kHalted;
  m.state &= ~pc::state::kMotion;
  m.current = 0.0F;
}

void PowerCubeEmulator::advance_to(double t, VirtualBus& bus) {
  while (t > t_) {
    // The next timer (homing done, watchdog expiry) within (t_, t], handled at its own time.
    double next = t;
    for (const Module& m : modules_) {
      if (m.home_done > t_ && m.home_done < next) next = m.home_done;
      if (m.watchdog_armed && (m.state & pc::state::kError) == 0) {
        const double expiry = m.last_refresh + opt_.watchdog_timeout;
        if (expiry > t_ && expiry < next) next = expiry;
      }
    }
    if (integrator_ != nullptr) {
      integrator_->advance(next - t_);
    } else {
      plant_.advance(next - t_);
    }
    t_ = next;
    bool changed = false;
    for (Module& m : modules_) {
      if (m.home_done > 0.0 && m.home_done <= t_) {
        m.home_done = -1.0;
        m.state |= pc::state::kHomeOk | pc::state::kRampEnd;
        m.state &= ~pc::state::kMotion;
        changed = true;
      }
      if (m.watchdog_armed && (m.state & pc::state::kError) == 0 &&
          t_ >= m.last_refresh + opt_.watchdog_timeout) {
        m.state |= pc::state::kError | pc::state::kCommError;
        halt(m);
        changed = true;
      }
    }
    if (changed) update_brakes();
  }
  trigger_faults(t_, bus);
}

void PowerCubeEmulator::trigger_faults(double t, VirtualBus& bus) {
  for (ActiveFault& a : faults_) {
    if (a.fired_at >= 0.0) continue;
    const bool due = a.spec.after_frames >= 0 ? frames_ >= a.spec.after_frames
                                              : t - t_start_ >= a.spec.after_time;
    if (!due) continue;
    a.fired_at = t;
    a.fired_frame = frames_;
    std::uint32_t bit = 0;
    switch (a.spec.kind) {
      case FaultSpec::Kind::FollowingError:
        bit = pc::state::kTowError;
        break;
      case FaultSpec::Kind::PowerFault:
        bit = pc::state::kPowerFault;
        break;
      case FaultSpec::Kind::CurrentLimit:
        bit = pc::state::kCurLimit;
        break;
      case FaultSpec::Kind::BusOff:
        bus.go_bus_off();
        break;
      case FaultSpec::Kind::Silent:
        for (Module& m : modules_) {
          if (a.spec.module == 0 || a.spec.module == m.id) m.silent = true;
        }
        break;
      default:
        break;
    }
    if (bit != 0) {
      for (Module& m : modules_) {
        if (a.spec.module != 0 && a.spec.module != m.id) continue;
        m.state |= pc::state::kError | bit;
        m.current = 0.0F;
      }
      update_brakes();
    }
  }
}

void PowerCubeEmulator::on_time(double t, VirtualBus& bus) { advance_to(t, bus); }

void PowerCubeEmulator::answer(Module& m, CanFrame a, double t, VirtualBus& bus) {
  if (m.silent) return;
  double ready = t + opt_.answer_latency;
  for (ActiveFault& f : faults_) {
    if (f.fired_at < 0.0 || f.remaining == 0) continue;
    if (f.spec.module != 0 && f.spec.module != m.id) continue;
    if (f.spec.kind == FaultSpec::Kind::Drop) {
      if (f.remaining > 0) --f.remaining;
      return;
    }
    if (f.spec.kind == FaultSpec::Kind::Delay) {
      if (f.remaining > 0) --f.remaining;
      ready += f.spec.delay;
    } else if (f.spec.kind == FaultSpec::Kind::Corrupt) {
      if (f.remaining > 0) --f.remaining;
      a.data[0] = 0xEE;  // no command byte of the protocol
    }
  }
  bus.transmit_from(*this, a, ready);
}

void PowerCubeEmulator::on_frame(const CanFrame& f, VirtualBus& bus) {
  if (f.is_error()) return;
  const std::uint32_t id = f.ident();
  const bool to_modules = id == pc::kBroadcastId || pc::module_of(f, pc::kGetBase) != 0 ||
                          pc::module_of(f, pc::kPutBase) != 0;
  if (!to_modules) return;  // answers of other nodes, state messages
  advance_to(f.t, bus);
  record_[static_cast<std::size_t>(frames_ % kRecordCapacity)] = ReceivedFrame{f, frames_};
  ++frames_;
  trigger_faults(f.t, bus);
  if (id == pc::kBroadcastId) {
    if (f.dlc >= 1 && f.data[0] == pc::cmd::kWatchdog) {
      for (Module& m : modules_) {
        if ((m.config & pc::config::kWatchdogEnable) != 0 && (m.state & pc::state::kError) == 0) {
          m.watchdog_armed = true;
          m.last_refresh = f.t;
        }
      }
    }
    return;
  }
  const int mid = std::max(pc::module_of(f, pc::kGetBase), pc::module_of(f, pc::kPutBase));
  if (Module* m = module_by_id(mid)) handle(*m, f, f.t, bus);
}

void PowerCubeEmulator::handle(Module& m, const CanFrame& f, double t, VirtualBus& bus) {
  if (f.dlc < 1) return;
  const bool get = pc::module_of(f, pc::kGetBase) != 0;
  const std::uint8_t c = f.data[0];
  if (get) {
    if (c != pc::cmd::kGetParam || f.dlc < 2) return;
    const std::uint8_t p = f.data[1];
    const int j = m.joint;
    switch (p) {
      case pc::par::kVersion:
        return answer(m, pc::answer_u16(m.id, p, opt_.version), t, bus);
      case pc::par::kSerialNo:
        return answer(m, pc::answer_u32(m.id, p, 0x1000U + static_cast<std::uint32_t>(m.id)), t, bus);
      case pc::par::kState:
        return answer(m, pc::answer_u32(m.id, p, m.state), t, bus);
      case pc::par::kConfig:
        return answer(m, pc::answer_u32(m.id, p, m.config), t, bus);
      case pc::par::kPosition:
        return answer(m, pc::answer_f32(m.id, p, position_of(m)), t, bus);
      case pc::par::kVelocity:
        return answer(m, pc::answer_f32(m.id, p, velocity_of(m)), t, bus);
      case pc::par::kCurrent:
        return answer(m, pc::answer_f32(m.id, p, braked_ ? 0.0F : m.current), t, bus);
      case pc::par::kMaxCurrent:
        return answer(m, pc::answer_f32(m.id, p, m.max_current), t, bus);
      case pc::par::kDefMaxCurrent:
        return answer(m, pc::answer_f32(m.id, p, j >= 0 ? static_cast<float>(model_.u_max[j]) : 4.0F), t, bus);
      case pc::par::kGearRatio:
        return answer(m, pc::answer_f32(m.id, p, j >= 0 ? static_cast<float>(model_.gear_ratio[j]) : 1.0F), t, bus);
      case pc::par::kHomeOffset:
      case pc::par::kFollowingError:
        return answer(m, pc::answer_f32(m.id, p, 0.0F), t, bus);
      case pc::par::kMinPos:
      case pc::par::kMaxPos: {
        if (j < 0) return answer(m, pc::answer_f32(m.id, p, p == pc::par::kMinPos ? -3.14F : 3.14F), t, bus);
        const double a = hw_.module_position(j, model_.q_min[j]), b = hw_.module_position(j, model_.q_max[j]);
        // The module's soft limits a little outside the model's range.
        const double v = p == pc::par::kMinPos ? std::min(a, b) - 0.01 : std::max(a, b) + 0.01;
        return answer(m, pc::answer_f32(m.id, p, static_cast<float>(v)), t, bus);
      }
      case pc::par::kPosStateDio:
        return answer(m, pc::answer_pos_state(m.id, position_of(m), pc::short_state_of(m.state), 0), t, bus);
      default:
        return;  // unknown parameter: no answer (the driver times out)
    }
  }
  switch (c) {
    case pc::cmd::kReset:
      m.state &= ~(pc::state::kError | pc::state::kHalted | pc::state::kFaultMask);
      m.current = 0.0F;
      m.watchdog_armed = false;
      update_brakes();
      return answer(m, pc::command_ack(m.id, c), t, bus);
    case pc::cmd::kHome:
      if ((m.state & (pc::state::kError | pc::state::kHalted)) == 0) {
        m.state &= ~pc::state::kHomeOk;
        m.state |= pc::state::kMotion;
        m.home_done = t + opt_.home_time;
      }
      return answer(m, pc::command_ack(m.id, c), t, bus);
    case pc::cmd::kHalt:
      halt(m);
      update_brakes();
      return answer(m, pc::command_ack(m.id, c), t, bus);
    case pc::cmd::kSetParam: {
      if (f.dlc < 6) return;
      const std::uint8_t p = f.data[1];
      if (p == pc::par::kMaxCurrent) {
        const float v = pc::read_f32(f, 2);
        if (std::isfinite(v) && v > 0.0F) m.max_current = v;
      } else if (p == pc::par::kConfig) {
        m.config = pc::read_u32(f, 2);
      }
      return answer(m, pc::set_ack(m.id, p), t, bus);
    }
    case pc::cmd::kSetMove: {
      if (f.dlc < 6) return;
      const std::uint8_t mo = f.data[1];
      if (mo == pc::motion::kFcur || mo == pc::motion::kFcurAck) {
        const bool ok = (m.state & (pc::state::kError | pc::state::kHalted)) == 0 &&
                        (m.state & pc::state::kHomeOk) != 0;
        if (ok) {
          const float amps = pc::read_f32(f, 2);
          if (std::isfinite(amps)) {
            m.current = std::clamp(amps, -m.max_current, m.max_current);
            update_brakes();
          }
        }
        if (mo == pc::motion::kFcur) {
          CanFrame a = pc::set_ack(m.id, mo);
          a.data[0] = pc::cmd::kSetMove;
          return answer(m, a, t, bus);
        }
        return answer(m, pc::motion_ack(m.id, mo, position_of(m), pc::short_state_of(m.state), 0), t, bus);
      }
      return;  // other motions are not emulated: no answer
    }
    default:
      return;
  }
}

}  // namespace armop::hardware
