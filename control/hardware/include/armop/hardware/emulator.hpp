#pragma once
// PowerCube modules emulated on a VirtualBus, driven by the simulated plant: the modules answer
// exactly as the protocol file says, commanded currents move the simulated arm, positions and
// velocities come back as the plant's encoders quantise them (then as float32). A halted or
// faulted module engages the brakes (the plant's brakes hold both joints). Faults can be injected
// (FaultSpec): drop, delay or corrupt answers, raise module error bits, bus-off, a module that
// stops answering, after a time or a frame count.
//
// The emulator is a BusNode: it runs inside the bus's delivery, on whichever thread drives the
// bus; it allocates nothing after construction (frames are recorded in a fixed ring for tests).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "armop/control/simulated_robot.hpp"
#include "armop/hardware/hardware_config.hpp"
#include "armop/hardware/virtual_bus.hpp"

namespace armop::hardware {

/// One injected fault. Text form (CLI --fault, tests):
///   KIND[=VALUE][,module=ID][,after=SECONDS s|ms][,after=N frames][,count=N]
/// KIND: drop | delay=DURATION | corrupt | following-error | power-fault | current-limit |
///       bus-off | silent. `after` counts from the emulator's start (time) or the frames the
/// emulator received (frames: "after=120frames"); default: at once. `count` answers are dropped,
/// delayed or corrupted (default 1; 0 = every one from then on). module: default every module.
struct FaultSpec {
  enum class Kind { Drop, Delay, Corrupt, FollowingError, PowerFault, CurrentLimit, BusOff, Silent };
  Kind kind = Kind::Drop;
  int module = 0;            ///< 0: every module
  double after_time = 0.0;   ///< [s] since the emulator started
  long after_frames = -1;    ///< frames received; -1: trigger on time
  int count = 1;             ///< answers affected (drop/delay/corrupt); 0 = unlimited
  double delay = 0.0;        ///< [s] for Delay

  /// Throws armop::Error(InvalidRequest, "fault") naming what is wrong with `text`.
  static FaultSpec parse(const std::string& text);
  std::string describe() const;
};

struct EmulatorOptions {
  std::vector<int> module_ids{1, 2};  ///< answer for these ids; the first two are joints 1 and 2
  double answer_latency = 0.0;   ///< module processing time before an answer is ready [s]
  double home_time = 0.3;        ///< homing takes this long [s]
  double watchdog_timeout = 0.1; ///< a module with its watchdog on halts after this [s]
  std::uint16_t version = 0x3520;
  std::vector<FaultSpec> faults;
};

/// A frame the emulator received, for tests (what reached the modules when).
struct ReceivedFrame {
  CanFrame frame;
  long index = 0;  ///< frames received before it
};

class PowerCubeEmulator final : public BusNode {
 public:
  static constexpr int kRecordCapacity = 1 << 16;

  /// `plant` (not owned) is the arm; its brakes follow the modules. `model` gives the gear
  /// ratios and limits the modules report; `hw` maps module frames to joints as the driver does.
  PowerCubeEmulator(control::SimulatedRobot& plant, const RobotParams& model,
                    const HardwareConfig& hw, EmulatorOptions options, double t_start);

  void on_frame(const CanFrame& f, VirtualBus& bus) override;
  void on_time(double t, VirtualBus& bus) override;

  /// Adds a fault (before or while running; not thread-safe against the bus: lock by driving the
  /// bus from the same thread, or add before attaching).
  void add_fault(const FaultSpec& f);

  struct Module {
    int id = 0;
    int joint = -1;  // -1: a module that is not part of the arm
    std::uint32_t state = 0;
    std::uint32_t config = 0;
    float max_current = 4.0F;
    float current = 0.0F;  // commanded [A], module frame
    double home_done = -1.0;
    bool watchdog_armed = false;
    double last_refresh = 0.0;
    bool silent = false;
  };
  const std::vector<Module>& modules() const { return modules_; }
  /// Frames received so far (the last kRecordCapacity).
  std::vector<ReceivedFrame> received() const;
  long frames_received() const { return frames_; }
  /// When (bus time) and at which received frame each fault fired; -1 until it fires.
  double fault_time(std::size_t i) const { return faults_[i].fired_at; }
  long fault_frame(std::size_t i) const { return faults_[i].fired_frame; }
  control::SimulatedRobot& plant() { return plant_; }
  /// What integrates the plant as bus time passes: the plant itself (nullptr), or a decorator
  /// around it (the camera's, which keeps the true state at its exposures). Set it under the
  /// bus's lock, between runs; it must outlive its use.
  void set_integrator(control::PlantIntegrator* integrator) { integrator_ = integrator; }
  /// The bus time at which the plant's time was 0 [s].
  double start_time() const { return t_start_; }

 private:
  struct ActiveFault {
    FaultSpec spec;
    double fired_at = -1.0;
    long fired_frame = -1;
    int remaining = 0;  // answers still affected; <0 unlimited
  };
  void advance_to(double t, VirtualBus& bus);
  void handle(Module& m, const CanFrame& f, double t, VirtualBus& bus);
  void answer(Module& m, CanFrame a, double t, VirtualBus& bus);
  void halt(Module& m);
  void update_brakes();
  void trigger_faults(double t, VirtualBus& bus);
  float position_of(const Module& m);
  float velocity_of(const Module& m);
  Module* module_by_id(int id);

  control::SimulatedRobot& plant_;
  control::PlantIntegrator* integrator_ = nullptr;
  RobotParams model_;
  HardwareConfig hw_;
  EmulatorOptions opt_;
  double t_start_;
  double t_ = 0.0;
  std::vector<Module> modules_;
  std::vector<ActiveFault> faults_;
  std::vector<ReceivedFrame> record_;
  long frames_ = 0;
  bool braked_ = true;
};

}  // namespace armop::hardware
