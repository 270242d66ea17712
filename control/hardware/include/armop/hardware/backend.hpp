#pragma once
// The hardware backends as one object each: a CanTransport, the PowerCube driver over it, and the
// loop clock that paces on the transport's time. `emulated` adds the in-process virtual bus with
// PowerCube emulators on the simulated plant (wall time, or simulated time for fast runs).
#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "armop/control/loop.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/hardware/emulator.hpp"
#include "armop/hardware/powercube_driver.hpp"
#include "armop/hardware/socketcand.hpp"
#include "armop/hardware/virtual_bus.hpp"

namespace armop::hardware {

/// `--backend` values: sim | emulated | socketcan:IF | socketcand:HOST:PORT[:IF].
struct BackendSpec {
  enum class Kind { Sim, Emulated, SocketCan, Socketcand };
  Kind kind = Kind::Sim;
  std::string interface = "can0";  ///< socketcan / socketcand bus name
  std::string host;
  int port = 29536;
  std::string text;  ///< as given

  /// Throws armop::Error(InvalidRequest, "backend") naming what is wrong.
  static BackendSpec parse(const std::string& text);
  bool hardware() const { return kind != Kind::Sim; }
};

/// Paces the loop on a transport's clock with absolute deadlines (tick k due at k * period).
class TransportClock final : public control::LoopClock {
 public:
  TransportClock(CanTransport& bus, double period) : LoopClock(period), bus_(bus) {}
  void start() override { t0_ = bus_.now(); }
  double wait_for_tick(std::uint64_t k) override;
  double now() const override { return bus_.now() - t0_; }

 private:
  CanTransport& bus_;
  double t0_ = 0.0;
};

struct HardwareBackendOptions {
  HardwareConfig hardware;
  /// emulated only: the plant, where it starts (true angles = encoder reading + offsets) and the
  /// emulator's options; simulated time instead of the wall clock.
  control::PlantConfig plant;
  Vec2 start_pose = Vec2::Zero();
  EmulatorOptions emulator;
  bool virtual_time = false;
  /// With virtual_time: simulated time paced by the wall clock (PacedTime) instead of as fast as
  /// the loop can go (ManualTime).
  bool paced = false;
};

/// A PowerCube arm on one of the CAN backends, ready for a LoopRunner.
class HardwareBackend {
 public:
  /// Opens the transport (throws armop::Error with what failed). Does not talk to the modules
  /// yet: driver().start() does.
  HardwareBackend(const BackendSpec& spec, const RobotParams& model, double period,
                  const HardwareBackendOptions& options);
  ~HardwareBackend();

  PowerCubeDriver& driver() { return *driver_; }
  control::LoopClock& clock() { return *clock_; }
  CanTransport& transport() { return *transport_; }
  /// The emulated plant's true angles (emulated backend), else nullptr. Read under the bus's
  /// lock: the plant advances whenever a frame is sent, from any thread.
  const control::GroundTruth* truth() const { return plant_ ? &truth_ : nullptr; }
  PowerCubeEmulator* emulator() { return emulator_.get(); }
  /// The emulated plant (emulated backend), else nullptr: what a synthetic camera renders.
  control::SimulatedRobot* plant() { return plant_.get(); }
  VirtualBus* bus() { return bus_.get(); }
  const std::string& description() const { return description_; }

 private:
  std::unique_ptr<BusTime> time_;
  std::unique_ptr<control::SimulatedRobot> plant_;
  std::unique_ptr<VirtualBus> bus_;
  std::unique_ptr<PowerCubeEmulator> emulator_;
  std::unique_ptr<CanTransport> owned_transport_;
  CanTransport* transport_ = nullptr;
  std::unique_ptr<PowerCubeDriver> driver_;
  std::unique_ptr<TransportClock> clock_;
  std::string description_;
  class BusLockedTruth final : public control::GroundTruth {
   public:
    explicit BusLockedTruth(const HardwareBackend& b) : b_(b) {}
    Vec2 true_angles() const override {
      return b_.bus_->locked([&] { return b_.plant_->true_angles(); });
    }

   private:
    const HardwareBackend& b_;
  };
  BusLockedTruth truth_{*this};
};

}  // namespace armop::hardware

namespace armop::hardware {

/// `armop emulate`: PowerCube emulators on the simulated plant, on a virtual bus in wall time,
/// served over socketcand on TCP. Runs on its own threads until destroyed.
class EmulatorService {
 public:
  /// Throws armop::Error (bad options, address in use).
  EmulatorService(const RobotParams& model, const control::PlantConfig& plant,
                  const HardwareConfig& hw, EmulatorOptions options, const Vec2& start_pose,
                  const std::string& bind, int port, const std::string& interface = "can0");
  ~EmulatorService();
  int port() const { return server_->port(); }
  int clients() const { return server_->clients(); }

 private:
  WallTime time_;
  control::SimulatedRobot plant_;
  VirtualBus bus_;
  PowerCubeEmulator emulator_;
  std::unique_ptr<SocketcandServer> server_;
};

}  // namespace armop::hardware
