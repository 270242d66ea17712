#pragma once
// The comparison controllers of the paper's "common approach": feed-forward alone (eq. 12), and a
// decentralised PID per joint on top of the feed-forward, with saturation and back-calculation
// anti-windup. Both track the same Trajectory as the MPC.
#include "armop/control/controller.hpp"
#include "armop/model/robot_params.hpp"
#include "armop/model/trajectory.hpp"

namespace armop {
class ConfigNode;
}

namespace armop::control {

/// u(k) = u_ff(k), saturated. Owns a copy of the trajectory.
class FeedForwardController final : public Controller {
 public:
  FeedForwardController(const RobotParams& model, Trajectory traj);
  const char* name() const override { return "ff"; }
  void reset() override {}
  [[nodiscard]] StepStatus step(const JointState& meas, ControlTick& out) override;

 private:
  Vec2 u_max_;
  Trajectory traj_;
};

/// Per-joint PID gains in motor-current units, and the anti-windup choice.
struct PidConfig {
  Vec2 kp{25.0, 8.0};   ///< [A/rad]
  Vec2 ki{60.0, 20.0};  ///< [A/(rad s)]
  Vec2 kd{3.0, 0.8};    ///< [A s/rad]
  /// Back-calculation: the integrator is driven back by (u_sat - u) / (kp * tracking_time).
  bool anti_windup = true;
  double tracking_time = 0.05;  ///< [s]

  void validate() const;  ///< throws Error{InvalidRequest} naming the bad value
};

/// Reads the `control.pid:` section (missing keys keep the defaults).
PidConfig load_pid_config(const ConfigNode& pid);

/// u = sat(u_ff + kp e + ki int(e) + kd de/dt), e = q_des - q, de/dt = qd_des - qd (measured).
/// Owns a copy of the trajectory; the integral advances by the time between measurements.
class PidController final : public Controller {
 public:
  PidController(const RobotParams& model, Trajectory traj, const PidConfig& cfg);
  const char* name() const override { return "pid"; }
  void reset() override;
  [[nodiscard]] StepStatus step(const JointState& meas, ControlTick& out) override;

 private:
  PidConfig cfg_;
  Vec2 u_max_;
  Trajectory traj_;
  Vec2 integral_ = Vec2::Zero();  ///< ki * int(e) [A]
  bool started_ = false;
  double t_prev_ = 0.0;
};

/// Holds the arm at a target pose between runs: PID about the target with the model's gravity
/// torque as feed-forward (inverse dynamics at rest), the scene's PID gains. set_target() is
/// allocation-free, so the loop can re-target it when a run ends.
class HoldController final : public Controller {
 public:
  HoldController(const RobotParams& model, const PidConfig& cfg, double dt);
  const char* name() const override { return "hold"; }
  void reset() override;
  /// Holds `q` [rad] from now on (resets the integrator). Allocation-free.
  void set_target(const Vec2& q);
  const Vec2& target() const { return hold_.q; }
  [[nodiscard]] StepStatus step(const JointState& meas, ControlTick& out) override;

 private:
  PidConfig cfg_;
  Vec2 u_max_;
  TrajectorySample hold_;  ///< target pose at rest with its gravity feed-forward
  Vec2 integral_ = Vec2::Zero();
  double dt_;
  double t_prev_ = 0.0;
  bool started_ = false;
  RobotParams model_;
};

}  // namespace armop::control
