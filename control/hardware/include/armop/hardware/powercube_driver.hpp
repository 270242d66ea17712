#pragma once
// The PowerCube arm as a RobotBackend over any CanTransport.
//
// Setup (allocates, blocks, throws armop::Error): discovery (VERSION get over ids 1..31),
// configuration check (gear ratio against the model, position limits covering the model's),
// module setup (MAXCUR, the watchdog), reset, home, halt. These are for the operator's side of
// the loop, never while a run goes.
//
// One control cycle (allocation-free): read_state() sends a POS+STATE get and a VELOCITY get to
// every module at once and then collects the answers; apply_currents() sends FCUR_ACK to every
// module and collects the extended acks (position and short state). Every expected answer must
// arrive within answer_timeout of the previous one; a missing or malformed answer, a module whose
// state says not ok while enabled, a bus-off or a transport error is a typed fault: the call
// returns Fault, nothing more is sent but the stop sequence, and fault() says what happened.
// The stop sequence (safe_stop) is HALT to every module (the brakes engage), then a STATE get
// from each to record why; release() resets the modules and checks that they came back clean.
//
// Thread safety: one thread (the loop's) drives the driver; watchdog_halt() may be called from
// another (the loop watchdog), provided the transport's send() is thread-safe (all of armop's are).
#include <array>
#include <atomic>
#include <cstdint>
#include <vector>

#include "armop/control/robot.hpp"
#include "armop/hardware/can.hpp"
#include "armop/hardware/hardware_config.hpp"
#include "armop/model/robot_params.hpp"

namespace armop::hardware {

enum class FaultKind {
  None,
  NoAnswer,     ///< an expected answer did not arrive in time (lost feedback)
  Malformed,    ///< an answer with the wrong length or content
  ModuleError,  ///< a module reports an error bit (following error, power fault, ...) or not ok
  BusOff,       ///< the CAN controller went bus-off
  Transport,    ///< the transport failed (socket closed, OS error)
  Watchdog,     ///< the loop watchdog halted the modules
};
const char* to_string(FaultKind k);

struct HardwareFault {
  FaultKind kind = FaultKind::None;
  int module = 0;             ///< CAN id concerned, 0 for the bus
  std::uint32_t state = 0;    ///< its state word when read
  std::array<char, 200> text{};  ///< the reason in words
  const char* what() const { return text.data(); }
};

/// What the driver knows about one module.
struct ModuleStatus {
  int id = 0;
  std::uint16_t version = 0;
  std::uint32_t state = 0;       ///< last state word read (setup, stop sequence)
  bool state_known = false;
  std::uint8_t short_state = 0;  ///< from the last cycle's answers
  double position = 0.0;         ///< module frame [rad]
  double velocity = 0.0;         ///< [rad/s]
  double current = 0.0;          ///< last commanded [A]
};

/// Traffic and timing of the cycles.
struct IoStats {
  std::uint64_t cycles = 0;  ///< read_state calls that went out
  std::uint64_t frames_sent = 0, frames_received = 0;
  std::uint64_t stray_frames = 0;  ///< answers nobody waited for (ignored)
  std::uint64_t error_frames = 0, error_passive = 0, lost_arbitration = 0;
  double last_read_time = 0.0, last_apply_time = 0.0;  ///< I/O of the last cycle's halves [s]
};

class PowerCubeDriver final : public control::RobotBackend {
 public:
  /// Neither reference is owned; both must outlive the driver. Allocates nothing later.
  PowerCubeDriver(CanTransport& bus, const HardwareConfig& cfg, const RobotParams& model);

  // --- setup (blocking; throws armop::Error: Io for a silent bus, Conflict for a module in the
  // wrong state, InvalidInput for a configuration that contradicts the scene) ---
  /// Module ids in [first, last] that answer a VERSION get.
  std::vector<int> discover(int first = 1, int last = 31);
  /// Discovery of the configured modules, the configuration check, MAXCUR and the watchdog,
  /// homing where needed. Leaves the modules halted (brakes on). Calls the ones below.
  void start();
  void check_configuration();
  void configure_modules();
  /// RESET to every module, or to module `only` (its CAN id) when given.
  void reset_modules(int only = 0);
  /// Homes every module (or the ones not homed, or module `only`) and polls HOME_OK every 100 ms.
  void home_modules(bool only_unhomed = false, int only = 0);
  void halt_modules();
  /// Reads every module's state word (for the operator; not during a run).
  void read_module_states();

  // --- RobotBackend (allocation-free) ---
  [[nodiscard]] control::RobotStatus read_state(control::JointState& out) override;
  [[nodiscard]] control::RobotStatus apply_currents(const Vec2& u) override;
  void safe_stop() override;
  [[nodiscard]] control::RobotStatus release() override;
  const char* fault_reason() const override { return fault_.kind == FaultKind::None ? "" : fault_.what(); }

  /// After the operator reset the modules: forgets the latched fault when every module's state
  /// word (read_module_states) is free of error bits. True when the driver is fault-free.
  bool acknowledge_fault();

  /// From another thread: HALT to every module now (the loop stopped ticking).
  void watchdog_halt();

  const HardwareFault& fault() const { return fault_; }
  const std::array<ModuleStatus, 2>& modules() const { return modules_; }
  const IoStats& stats() const { return stats_; }
  bool enabled() const { return enabled_; }
  CanTransport& transport() { return bus_; }

 private:
  struct Expect {
    int joint = 0;
    std::uint8_t cmd = 0, par = 0, dlc = 0;
    bool got = false;
    CanFrame answer;
  };
  bool send(const CanFrame& f);
  void expect(int joint, std::uint8_t cmd, std::uint8_t par, std::uint8_t dlc);
  /// Collects every expected answer; false (fault_ set) when one is missing or malformed.
  bool collect(const char* what, bool tolerate_missing = false);
  /// Takes what is queued without waiting (error frames, strays). False on bus-off.
  bool drain();
  /// A receive status other than Timeout: counts the frame, or records a bus-off / transport fault.
  bool received(CanStatus s);
  bool handle_error_frame(const CanFrame& f);
  void set_fault(FaultKind kind, int module, const char* fmt, ...);
  bool refresh_watchdog_if_due(double now);
  // Setup: one request, one matching answer, or throw.
  CanFrame exchange(const CanFrame& request, std::uint8_t cmd, std::uint8_t par,
                    const char* what);
  int joint_of(int module) const;

  CanTransport& bus_;
  HardwareConfig cfg_;
  RobotParams model_;
  std::array<ModuleStatus, 2> modules_{};
  std::array<Expect, 8> expect_{};
  int n_expect_ = 0;
  HardwareFault fault_;
  IoStats stats_;
  bool enabled_ = false;  // released: the modules take currents
  bool watchdog_started_ = false;
  double last_refresh_ = -1e9;
  double last_command_ = -1e9;  // bus time of the last current command (refresh_watchdog_if_due)
  std::atomic<bool> watchdog_fired_{false};
};

}  // namespace armop::hardware
