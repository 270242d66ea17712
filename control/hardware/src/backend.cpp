#include "armop/hardware/backend.hpp"

#include <charconv>

#include "armop/hardware/socketcan.hpp"
#include "armop/hardware/socketcand.hpp"
#include "armop/model/error.hpp"

namespace armop::hardware {

BackendSpec BackendSpec::parse(const std::string& text) {
  BackendSpec s;
  s.text = text;
  auto bad = [&text](const std::string& why) -> BackendSpec {
    throw Error(ErrorKind::InvalidRequest, "backend",
                "backend '" + text + "': " + why +
                    " (expected sim, emulated, socketcan:IF or socketcand:HOST:PORT[:IF])");
  };
  if (text == "sim" || text == "simulated") return s;
  if (text == "emulated") {
    s.kind = Kind::Emulated;
    return s;
  }
  if (text.rfind("socketcan:", 0) == 0) {
    s.kind = Kind::SocketCan;
    s.interface = text.substr(10);
    if (s.interface.empty() || s.interface.size() > 15 || s.interface.find(':') != std::string::npos)
      return bad("needs an interface name of 1..15 characters");
    return s;
  }
  if (text.rfind("socketcand:", 0) == 0) {
    s.kind = Kind::Socketcand;
    std::string rest = text.substr(11);
    // HOST may be an IPv6 address in brackets.
    std::string host;
    if (!rest.empty() && rest.front() == '[') {
      const auto close = rest.find(']');
      if (close == std::string::npos) return bad("unclosed [ in the host");
      host = rest.substr(1, close - 1);
      rest = rest.substr(close + 1);
      if (rest.empty() || rest.front() != ':') return bad("needs :PORT after the host");
      rest = rest.substr(1);
    } else {
      const auto colon = rest.find(':');
      if (colon == std::string::npos) return bad("needs HOST:PORT");
      host = rest.substr(0, colon);
      rest = rest.substr(colon + 1);
    }
    if (host.empty()) return bad("empty host");
    const auto colon = rest.find(':');
    const std::string port_s = rest.substr(0, colon);
    int port = 0;
    const auto r = std::from_chars(port_s.data(), port_s.data() + port_s.size(), port);
    if (r.ec != std::errc() || r.ptr != port_s.data() + port_s.size() || port < 1 || port > 65535)
      return bad("port must be 1..65535");
    s.host = host;
    s.port = port;
    if (colon != std::string::npos) {
      s.interface = rest.substr(colon + 1);
      if (s.interface.empty()) return bad("empty interface after the port");
    }
    return s;
  }
  return bad("unknown backend");
}

double TransportClock::wait_for_tick(std::uint64_t k) {
  const double due = t0_ + static_cast<double>(k) * period();
  if (bus_.now() < due) bus_.sleep_until(due);
  return std::max(0.0, bus_.now() - due);
}

HardwareBackend::HardwareBackend(const BackendSpec& spec, const RobotParams& model, double period,
                                 const HardwareBackendOptions& o) {
  o.hardware.validate();
  switch (spec.kind) {
    case BackendSpec::Kind::Sim:
      throw Error(ErrorKind::InvalidRequest, "backend", "the simulated backend is not a CAN backend");
    case BackendSpec::Kind::Emulated: {
      if (o.virtual_time && o.paced) {
        time_ = std::make_unique<PacedTime>();
      } else if (o.virtual_time) {
        time_ = std::make_unique<ManualTime>();
      } else {
        time_ = std::make_unique<WallTime>();
      }
      plant_ = std::make_unique<control::SimulatedRobot>(model, o.plant);
      Vec4 x0;
      x0 << o.start_pose + o.plant.joint_offsets, Vec2::Zero();
      plant_->reset(x0, 0.0);
      bus_ = std::make_unique<VirtualBus>(*time_, o.hardware.bitrate);
      EmulatorOptions eo = o.emulator;
      eo.module_ids = {o.hardware.modules[0], o.hardware.modules[1]};
      emulator_ = std::make_unique<PowerCubeEmulator>(*plant_, model, o.hardware, eo, time_->now());
      bus_->attach(*emulator_);
      transport_ = &bus_->open_port("emulated (virtual bus, " + std::to_string(o.hardware.bitrate) + " bit/s)");
      description_ = std::string("emulated PowerCube modules on the in-process virtual bus at ") +
                     std::to_string(o.hardware.bitrate) + " bit/s" +
                     (o.virtual_time ? (o.paced ? " (simulated time paced by the wall clock)" : " (simulated time)") : "");
      break;
    }
    case BackendSpec::Kind::SocketCan: {
      auto t = std::make_unique<SocketCanTransport>(spec.interface, o.hardware.bitrate);
      description_ = "SocketCAN " + spec.interface + "; " + t->bitrate_note();
      owned_transport_ = std::move(t);
      transport_ = owned_transport_.get();
      break;
    }
    case BackendSpec::Kind::Socketcand: {
      owned_transport_ = std::make_unique<SocketcandClient>(spec.host, spec.port, spec.interface,
                                                            o.hardware.bitrate);
      transport_ = owned_transport_.get();
      description_ = "socketcand " + spec.host + ":" + std::to_string(spec.port) + " bus " + spec.interface;
      break;
    }
  }
  driver_ = std::make_unique<PowerCubeDriver>(*transport_, o.hardware, model);
  clock_ = std::make_unique<TransportClock>(*transport_, period);
}

HardwareBackend::~HardwareBackend() = default;

}  // namespace armop::hardware

namespace armop::hardware {

namespace {
control::SimulatedRobot placed(const RobotParams& model, const control::PlantConfig& plant, const Vec2& q) {
  control::SimulatedRobot r(model, plant);
  Vec4 x0;
  x0 << q + plant.joint_offsets, Vec2::Zero();
  r.reset(x0, 0.0);
  return r;
}
}  // namespace

EmulatorService::EmulatorService(const RobotParams& model, const control::PlantConfig& plant,
                                 const HardwareConfig& hw, EmulatorOptions options,
                                 const Vec2& start_pose, const std::string& bind, int port,
                                 const std::string& interface)
    : plant_(placed(model, plant, start_pose)),
      bus_(time_, hw.bitrate),
      emulator_(plant_, model, hw, std::move(options), time_.now()) {
  bus_.attach(emulator_);
  CanTransport& p = bus_.open_port("socketcand bridge");
  server_ = std::make_unique<SocketcandServer>(p, bind, port, interface);
}

EmulatorService::~EmulatorService() { server_->stop(); }

}  // namespace armop::hardware
