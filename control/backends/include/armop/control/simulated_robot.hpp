#pragma once
// The default backend: a nonlinear plant integrating eq. 4 with its own "true" parameters, set
// apart from the controller's model by a PlantConfig (payload, friction and motor-constant scales,
// joint offsets), with zero-order-hold inputs, current saturation, fixed-step RK4 (substeps <= 1
// ms), encoder quantisation and an optional input delay. Time advances only when the owner calls
// advance(): as fast as the CPU allows, or paced to the wall clock by the loop.
#include <array>

#include "armop/control/loop.hpp"
#include "armop/control/robot.hpp"
#include "armop/model/robot_params.hpp"

namespace armop {
class ConfigNode;
}

namespace armop::control {

/// How the simulated plant differs from the controller's model (scene section `plant:`).
struct PlantConfig {
  double payload = 0.5;                ///< point mass at the tool [kg]
  double friction_scale = 1.3;         ///< multiplies every friction torque of eq. 3
  double motor_constant_scale = 0.95;  ///< multiplies k_i
  Vec2 joint_offsets = Vec2::Zero();   ///< true link angle = encoder reading + offset [rad]
  double io_delay = 0.0;               ///< commanded current takes effect this much later [s]
  double max_substep = 1e-3;           ///< RK4 step bound [s]
  bool quantize = true;                ///< encoder quantisation of position and velocity

  /// The plant exactly equal to the model: no mismatch (for tests and comparisons).
  static PlantConfig ideal();
  /// Throws Error{InvalidRequest} naming an implausible value.
  void validate() const;
};

/// Reads the `plant:` section; missing keys keep the defaults (the default mismatch).
PlantConfig load_plant_config(const ConfigNode& plant);

/// The plant's true parameters: the model with the mismatch of `cfg` applied.
RobotParams plant_truth(const RobotParams& model, const PlantConfig& cfg);

/// What advances a simulated plant's time: the plant itself, or a decorator that integrates it
/// piecewise (CameraFeedback keeps the true state at every camera exposure). The emulated
/// PowerCube modules advance their plant through one.
class PlantIntegrator {
 public:
  virtual ~PlantIntegrator() = default;
  virtual void advance(double dt) = 0;
};

class SimulatedRobot final : public RobotBackend, public GroundTruth, public PlantIntegrator {
 public:
  static constexpr int kMaxPendingCommands = 256;  ///< commands in flight within io_delay

  /// `model` is the controller's model; the plant's truth is plant_truth(model, cfg). Allocates
  /// nothing after construction.
  SimulatedRobot(const RobotParams& model, const PlantConfig& cfg);
  /// A plant with `other`'s parameters, at rest at the origin at t = 0. It reads only what
  /// construction fixed, so `other` may be advancing on another thread meanwhile.
  static SimulatedRobot with_parameters_of(const SimulatedRobot& other) {
    return SimulatedRobot(other.truth_, other.cfg_, ParametersTag{});
  }

  /// Sets the true state x = [q; qd] (true angles, not encoder readings) and time; clears inputs.
  void reset(const Vec4& x_true, double t = 0.0);
  /// Integrates the plant by dt [s] >= 0.
  void advance(double dt) override;

  [[nodiscard]] RobotStatus read_state(JointState& out) override;
  [[nodiscard]] RobotStatus apply_currents(const Vec2& u) override;
  /// Zero current and the modules' holding brakes engaged: the arm stops where it is and stays
  /// there until reset().
  void safe_stop() override;
  /// Brakes off; the arm moves under gravity and the commanded current again.
  [[nodiscard]] RobotStatus release() override;
  bool braked() const { return braked_; }
  /// True angles in encoder convention (true angle - joint offset), unquantised.
  Vec2 true_angles() const override { return x_.head<2>() - cfg_.joint_offsets; }

  double time() const { return t_; }
  const Vec4& true_state() const { return x_; }
  /// The current actually flowing (after delay and saturation) [A].
  const Vec2& applied_current() const { return u_applied_; }
  const RobotParams& truth() const { return truth_; }
  const PlantConfig& config() const { return cfg_; }
  /// Count of commands dropped because more than kMaxPendingCommands were in flight.
  int dropped_commands() const { return dropped_; }

 private:
  struct ParametersTag {};
  SimulatedRobot(const RobotParams& truth, const PlantConfig& cfg, ParametersTag)
      : truth_(truth), cfg_(cfg) {}
  struct Pending {
    double t_effective;
    Vec2 u;
  };
  void integrate(double t_end);
  Vec4 derivative(const Vec4& x) const;

  RobotParams truth_;
  PlantConfig cfg_;
  Vec4 x_ = Vec4::Zero();
  double t_ = 0.0;
  Vec2 u_applied_ = Vec2::Zero();
  std::array<Pending, kMaxPendingCommands> pending_{};
  int pending_head_ = 0;
  int pending_count_ = 0;
  int dropped_ = 0;
  bool braked_ = false;
};

}  // namespace armop::control
