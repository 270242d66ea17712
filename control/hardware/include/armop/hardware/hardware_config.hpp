#pragma once
// The scene's `hardware:` section: which PowerCube modules drive which joint, how module frames
// map to the model's q = [alpha, beta], the bus, the driver's timeouts and the module setup.
//
//   q_i = direction_i * module_position_i + offset_i      [rad]
//   module_current_i = direction_i * u_i                  [A]
#include <array>

#include "armop/model/types.hpp"

namespace armop {
class ConfigNode;
}

namespace armop::hardware {

struct HardwareConfig {
  std::array<int, 2> modules{1, 2};  ///< CAN module ids of joint alpha and beta (1..31)
  Vec2 directions{1.0, 1.0};         ///< +1 or -1 per joint
  Vec2 offsets = Vec2::Zero();       ///< q at module position 0 [rad]
  int bitrate = 250000;              ///< [bit/s]; 125k, 250k, 500k or 1M
  double answer_timeout = 0.005;     ///< per expected answer, from the previous one [s]
  double setup_timeout = 0.05;       ///< per exchange during setup [s]
  Vec2 max_current{4.0, 4.0};        ///< set as MAXCUR on the modules [A]
  bool watchdog = true;              ///< enable the modules' watchdog and refresh it
  double watchdog_refresh = 0.04;    ///< refresh period [s]
  double home_timeout = 30.0;        ///< homing must end within [s]
  bool home_on_start = true;         ///< home modules that are not homed at start
  double gear_ratio_tolerance = 0.01;  ///< relative; module GEARRATIO against the model's
  double loop_watchdog = 0.2;  ///< the loop must tick within this, else the modules are halted [s]

  /// Throws Error{InvalidRequest} naming the implausible value.
  void validate() const;
  /// Model angle from a module position, and back; likewise velocities and currents.
  double joint_angle(int joint, double module_position) const {
    return directions[joint] * module_position + offsets[joint];
  }
  double module_position(int joint, double q) const { return directions[joint] * (q - offsets[joint]); }
};

/// Reads the `hardware:` section (keys as the members; offsets as offsets_deg). Missing keys keep
/// the defaults. Throws ConfigError naming file, line and key.
HardwareConfig load_hardware_config(const ConfigNode& n);

}  // namespace armop::hardware
