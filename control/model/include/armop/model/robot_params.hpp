#pragma once
// Parameters of the planar 2-link PowerCube arm (paper Section 3.1, eqs. 2-9). SI units throughout.
#include <array>

#include "armop/model/types.hpp"

namespace armop {

class ConfigNode;

/// Friction torque of one joint, eq. 3:
/// T_fr = a1 qd + a2 tanh(a3 qd) + a4 exp(-(qd/a5)^2) tanh(3 a3 qd)   [Nm, qd in rad/s]
struct FrictionParams {
  double a1 = 1.5;   ///< viscous [Nm s/rad]
  double a2 = 2.0;   ///< Coulomb level [Nm]
  double a3 = 40.0;  ///< tanh sharpness [s/rad]
  double a4 = 1.0;   ///< Stribeck stiction surplus [Nm]
  double a5 = 0.05;  ///< Stribeck velocity [rad/s]
};

/// Which of the two inverse-kinematics branches. Defined by the sign of the elbow angle beta so
/// that a continuous path stays on one branch: Down means beta >= 0, Up means beta <= 0 (with the
/// end effector to the right of the base, x > 0, Up puts the elbow above the shoulder-to-tool
/// chord).
enum class Elbow { Up, Down };

/// The arm: geometry, masses, drives, limits. Defaults are the paper's values and data-sheet
/// figures; they are assumptions until identified on hardware.
struct RobotParams {
  double l0 = 0.30;      ///< base height: shoulder above the base [m]
  double l1 = 0.35;      ///< link 1 length [m]
  double l2 = 0.4136;    ///< link 2 length, elbow to tool centre point [m]
  double m1 = 4.0;       ///< link 1 mass, COM at l1/2 [kg]
  double m2 = 3.0;       ///< link 2 mass, COM at l2/2 [kg]
  double J1 = 0.35;      ///< link 1 inertia about its COM incl. reflected rotor [kg m^2]
  double J2 = 0.30;      ///< link 2 inertia about its COM incl. reflected rotor [kg m^2]
  double g = 9.81;       ///< gravitational acceleration [m/s^2]
  double payload = 0.0;  ///< point mass at the tool centre point [kg] (0 in the paper's model)
  Vec2 gear_ratio{160.0, 160.0};    ///< R_i (eq. 2)
  Vec2 motor_constant{0.07, 0.07};  ///< k_i [Nm/A] (eq. 2)
  std::array<FrictionParams, 2> friction{};
  Vec2 q_min{-170.0 * kDegToRad, -160.0 * kDegToRad};  ///< joint position limits [rad]
  Vec2 q_max{170.0 * kDegToRad, 160.0 * kDegToRad};    ///< [rad]
  Vec2 qd_max{2.618, 2.618};                           ///< joint velocity limits (25 rpm) [rad/s]
  Vec2 qdd_max{4.0, 4.0};  ///< joint acceleration limits used by planning [rad/s^2]
  Vec2 u_max{4.0, 4.0};    ///< motor current limits, symmetric: |u_i| <= u_max_i [A]
  double encoder_velocity_resolution = 0.04;                 ///< [rad/s]
  double encoder_position_resolution = 2.0 * kPi / 65536.0;  ///< [rad]
  Elbow elbow = Elbow::Up;                                   ///< default IK branch for drawn paths

  static constexpr double kPi = 3.14159265358979323846;
  static constexpr double kDegToRad = kPi / 180.0;

  /// Total reach from the shoulder [m].
  double reach() const { return l1 + l2; }
  /// Throws Error{InvalidRequest} naming the first implausible value (expected vs actual).
  void validate() const;
};

/// `p` with every friction torque of eq. 3 scaled by `s` >= 0 (the amplitudes a1, a2, a4; the
/// Stribeck shape kept): a plant's greasier or stiffer joints, or a controller that assumes less
/// friction than the nominal model.
[[nodiscard]] RobotParams with_friction_scaled(const RobotParams& p, double s);

/// Reads the `robot:` section of a scene; missing keys keep the defaults above, unknown keys and
/// implausible values are errors (ConfigError with file, line and key).
RobotParams load_robot_params(const ConfigNode& robot);

}  // namespace armop
