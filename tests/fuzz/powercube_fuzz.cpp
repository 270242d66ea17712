// The PowerCube driver's frame decoding (hardware/powercube_driver.hpp over powercube_protocol.hpp)
// against answers a faulty bus or module could deliver. The emulated modules answer on the virtual
// bus in simulated time, as in the driver's tests; between the bus and the driver sits a transport
// that, byte by byte of the input, passes each received frame, drops it, corrupts its id, length
// or a data byte, duplicates it, injects an error frame or a stray frame, or fails the transport.
// The driver then starts (discovery, configuration check, homing), is released, runs cycles,
// stops, and reads the module states as the operator's reset would.
// Promised: armop::Error from setup, a latched fault from the cycle, never a crash or another
// exception; a cycle that reports Ok delivers a finite state.
#include <cmath>
#include <optional>

#include "armop/control/simulated_robot.hpp"
#include "armop/hardware/emulator.hpp"
#include "armop/hardware/powercube_driver.hpp"
#include "armop/hardware/virtual_bus.hpp"
#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"
#include "fuzz_target.hpp"

namespace {

using namespace armop;
using namespace armop::hardware;

const RobotParams& scene_model() {
  static const RobotParams p = load_robot_params(
      ConfigNode::load_file(std::string(ARMOP_SOURCE_DIR) + "/scenes/powercube-2dof/scene.yaml")
          .child("robot"));
  return p;
}

/// The input, one byte at a time; zeros (pass the frame unchanged) once it is used up.
class Script {
 public:
  Script(const std::uint8_t* d, std::size_t n) : d_(d), n_(n) {}
  std::uint8_t next() { return at_ < n_ ? d_[at_++] : 0; }

 private:
  const std::uint8_t* d_;
  std::size_t n_, at_ = 0;
};

class MeddlingTransport final : public CanTransport {
 public:
  MeddlingTransport(CanTransport& inner, Script& script) : inner_(inner), script_(script) {}
  CanStatus send(const CanFrame& f) override { return inner_.send(f); }
  CanStatus receive(CanFrame& out, double timeout) override {
    if (held_) {
      out = *held_;
      held_.reset();
      return CanStatus::Ok;
    }
    const CanStatus s = inner_.receive(out, timeout);
    if (s != CanStatus::Ok) return s;
    const std::uint8_t op = script_.next();
    switch (op % 16) {
      case 1:  // lost: the driver sees whatever comes next, or a timeout
        return inner_.receive(out, 0.0);
      case 2:
        out.dlc = static_cast<std::uint8_t>(script_.next() % 9);
        break;
      case 3:
        out.data[script_.next() % 8] = script_.next();
        break;
      case 4:
        out.id = (out.id & ~0xFFu) | script_.next();
        break;
      case 5:  // the frame twice
        held_ = out;
        break;
      case 6: {  // an error frame first, the frame after it
        held_ = out;
        CanFrame e;
        e.id = kCanErrFlag | script_.next();
        e.dlc = 8;
        for (auto& b : e.data) b = script_.next();
        e.t = out.t;
        out = e;
        break;
      }
      case 7: {  // a stray data frame first
        held_ = out;
        CanFrame x;
        x.id = static_cast<std::uint32_t>(script_.next()) | (script_.next() & 0x7u) << 8;
        x.dlc = static_cast<std::uint8_t>(script_.next() % 9);
        for (auto& b : x.data) b = script_.next();
        x.t = out.t;
        out = x;
        break;
      }
      case 8:
        return op & 0x10 ? CanStatus::BusOff : op & 0x20 ? CanStatus::Closed : CanStatus::IoError;
      case 9:  // an arbitrary 4 data bytes (a float or a state word)
        for (int i = 2; i < 6; ++i) out.data[static_cast<std::size_t>(i)] = script_.next();
        break;
      default:
        break;
    }
    return CanStatus::Ok;
  }
  double now() const override { return inner_.now(); }
  void sleep_until(double t) override { inner_.sleep_until(t); }
  int bitrate() const override { return inner_.bitrate(); }
  const std::string& name() const override { return inner_.name(); }
  const std::string& last_error() const override { return inner_.last_error(); }

 private:
  CanTransport& inner_;
  Script& script_;
  std::optional<CanFrame> held_;
};

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  (void)scene_model();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const RobotParams& model = scene_model();
  Script script(data, size);
  HardwareConfig hw;
  ManualTime time;
  control::SimulatedRobot plant(model, control::PlantConfig::ideal());
  Vec4 x0;
  x0 << 0.3, -0.6, 0.0, 0.0;
  plant.reset(x0, 0.0);
  VirtualBus bus(time, hw.bitrate);
  PowerCubeEmulator emulator(plant, model, hw, EmulatorOptions{}, 0.0);
  bus.attach(emulator);
  MeddlingTransport port(bus.open_port("fuzz"), script);
  PowerCubeDriver driver(port, hw, model);
  try {
    driver.start();
  } catch (const Error&) {
    return 0;
  }
  control::JointState state;
  // release() lets the modules move (the loop's start); cycles only run on a released arm.
  const bool released = driver.release() == control::RobotStatus::Ok;
  for (int cycle = 0; released && cycle < 20; ++cycle) {
    if (driver.read_state(state) != control::RobotStatus::Ok) break;
    ARMOP_FUZZ_CHECK(state.q.allFinite() && state.qd.allFinite());
    if (driver.apply_currents(Vec2(0.1, -0.1)) != control::RobotStatus::Ok) break;
    time.sleep_until(time.now() + 0.02);
  }
  driver.safe_stop();
  try {
    driver.read_module_states();
    (void)driver.acknowledge_fault();
  } catch (const Error&) {
  }
  return 0;
}
