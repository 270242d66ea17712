#pragma once
// The controller's view of a robot: apply motor currents, read a time-stamped joint state.
// The simulated plant is one implementation; CAN/PowerCube backends are others. The loop that
// drives a backend owns timing; a backend never sleeps inside these calls.
#include "armop/model/types.hpp"

namespace armop::control {

/// A joint measurement, stamped with the time it describes (not the time it was read) [s].
struct JointState {
  double t = 0.0;
  Vec2 q = Vec2::Zero();   ///< [rad]
  Vec2 qd = Vec2::Zero();  ///< [rad/s]
  /// How old the measurement is when handed over [s] (>= 0): the input computed from it acts from
  /// t + age on. 0 for encoders; a camera frame's latency (read time - exposure time), and a held
  /// frame's whole blind time. Controllers predict forward over it (MpcController).
  double age = 0.0;
};

enum class RobotStatus {
  Ok,
  Fault,     ///< the backend reports a fault (module error, lost bus); stop the run
  NotReady,  ///< no measurement yet
};

const char* to_string(RobotStatus s);

class RobotBackend {
 public:
  virtual ~RobotBackend() = default;
  /// Latest measurement: on Ok every field of `out` is written (age too: 0 for encoders), so
  /// that nothing of an earlier reading, a camera frame's age say, survives into this one.
  /// Allocation-free.
  [[nodiscard]] virtual RobotStatus read_state(JointState& out) = 0;
  /// Commands motor currents [A]; held (zero-order hold) until the next call. Allocation-free.
  [[nodiscard]] virtual RobotStatus apply_currents(const Vec2& u) = 0;
  /// Brings the robot to a safe stop (zero current, brakes where the hardware has them).
  virtual void safe_stop() = 0;
  /// Releases a safe stop so that commands are accepted again (brakes off). Fault if the backend
  /// cannot (a latched hardware fault). Not called on the loop's thread while a run goes.
  [[nodiscard]] virtual RobotStatus release() = 0;
  /// Why the backend faults, in words ("module 2: following error"), "" when it does not or
  /// cannot say. Valid until the next call on the backend.
  virtual const char* fault_reason() const { return ""; }
};

}  // namespace armop::control
