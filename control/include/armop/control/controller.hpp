#pragma once
// The common interface of every tracking controller (feed-forward, PID, MPC, hold). A controller is
// built for one trajectory, which it owns (construction may allocate and throw); step() runs once
// per sample on a time-stamped measurement, touches only preallocated memory and reports what it
// did as data. Controllers never read a clock: the loop measures time and may lend a StepClock for
// the phase times of a step.
#include <cstddef>

#include "armop/control/qp_status.hpp"
#include "armop/control/robot.hpp"

namespace armop::control {

enum class StepStatus {
  Ok,
  Fallback,  ///< the optimiser failed (infeasible / iteration limit); a documented safe input was
             ///< used
  Error,     ///< the measurement or state was unusable (NaN); the loop must stop the robot
};

const char* to_string(StepStatus s);

/// What one control step produced and how it got there.
struct ControlTick {
  Vec2 u = Vec2::Zero();     ///< commanded motor currents [A]
  int iterations = 0;        ///< optimiser iterations (0 for controllers without one)
  double solve_time = 0.0;   ///< wall time of the step's computation [s]
  bool constrained = false;  ///< an input or state constraint is active in the applied move
  bool solved_qp = false;    ///< the step solved a QP (the MPC); qp_status is its answer
  QpStatus qp_status = QpStatus::Solved;
  /// Phase durations of the step [s], when the loop lent a StepClock (else 0): state estimation,
  /// QP build (condensing) and QP solve. Controllers without these phases leave them 0.
  double t_estimate = 0.0, t_build = 0.0, t_solve = 0.0;
  /// The controller's estimate of the input disturbance d [A] (what its model gets wrong, as
  /// motor current per joint), when it estimates one (has_disturbance).
  bool has_disturbance = false;
  Vec2 disturbance = Vec2::Zero();
};

/// A monotonic clock the loop lends to controllers for phase timing [s]. Allocation-free.
class StepClock {
 public:
  virtual ~StepClock() = default;
  virtual double now() const = 0;
};

/// The sample index nearest to time t [s] on a trajectory of n samples every dt [s], clamped to
/// [0, n-1]: the sample a controller tracks for a measurement stamped t.
std::size_t sample_index(double t, double dt, std::size_t n);

class Controller {
 public:
  virtual ~Controller() = default;
  virtual const char* name() const = 0;
  /// Back to the state before sample 0 (estimators, integrators, previous input). No allocation.
  virtual void reset() = 0;
  /// Control step on the measurement `meas`, whose time meas.t [s] is on the trajectory's time
  /// axis (0 = its first sample): the controller tracks the sample nearest to meas.t (clamped to
  /// the trajectory) and its estimator predicts over the time since the previous measurement.
  /// Allocation-free; never blocks.
  [[nodiscard]] virtual StepStatus step(const JointState& meas, ControlTick& out) = 0;
  /// Lends a clock for the phase times in ControlTick (nullptr: none). Not owned.
  void set_step_clock(const StepClock* clock) { clock_ = clock; }

 protected:
  double clock_now() const { return clock_ != nullptr ? clock_->now() : 0.0; }

 private:
  const StepClock* clock_ = nullptr;
};

}  // namespace armop::control
