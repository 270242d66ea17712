#pragma once
// The robot as the operator's loop sees it: the backend itself (the simulated plant, or the CAN
// modules: encoder feedback) or, for a run with camera feedback, the run's camera decorator in
// front of it (CameraFeedback: the synthetic camera renders the plant's true state at
// each exposure, the tracker measures it, the controller gets the angles; on the emulated
// backend the decorator reads and commands the modules). One object for the loop's lifetime, so
// that the LoopRunner and the wall clock keep their references; the loop thread switches between
// runs (RunSession::attach() starts the camera's frame clock). Allocation-free.
//
// It also plays the modules' part for the loop watchdog (control/loop, watchdog.hpp): when the loop thread stalls
// longer than the scene's hardware.loop_watchdog, the watchdog's thread calls watchdog_halt() and
// the arm's brakes engage at that moment, as PowerCube modules halt on the watchdog's HALT. The
// plant lives on the loop's thread, so the loop applies it when it next integrates: the last
// current acts until the watchdog fired, the brakes after it; from then on the backend reports
// the fault until it is released.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>

#include "armop/control/camera_feedback.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/simulated_robot.hpp"

namespace armop::control {

class FeedbackSwitch final : public RobotBackend, public GroundTruth {
 public:
  /// The simulated plant. `loop_watchdog` [s]: the scene's hardware.loop_watchdog, for the
  /// fault's text.
  explicit FeedbackSwitch(SimulatedRobot& plant, double loop_watchdog = 0.2)
      : base_(plant), plant_(&plant) {
    std::snprintf(watchdog_reason_, sizeof watchdog_reason_,
                  "the loop watchdog braked the arm: the loop did not tick for longer than "
                  "hardware.loop_watchdog (%.3g s)",
                  loop_watchdog);
  }

  /// CAN modules: their own watchdog halts them (LoopWatchdog -> watchdog_halt()), the
  /// transport's clock paces the loop; the truth, where there is one, is the backend's.
  explicit FeedbackSwitch(RobotBackend& modules) : base_(modules) {}

  /// Any thread (the loop watchdog's): the loop stalled; the brakes engage as of now.
  void watchdog_halt() {
    halt_ns_.store(steady_ns(), std::memory_order_relaxed);
    halted_.store(true, std::memory_order_release);
  }
  bool watchdog_halted() const { return halted_.load(std::memory_order_acquire); }

  /// Loop thread, between runs: the camera decorator for the next run, or nullptr for the
  /// backend's encoders.
  void use(CameraFeedback* camera) { camera_ = camera; }
  bool camera_active() const { return camera_ != nullptr; }

  /// The wall clock's plant (simulated backend): the decorator integrates the plant piecewise
  /// around its exposures.
  void advance(double dt) {
    if (halted_.load(std::memory_order_acquire) && !braked_by_watchdog_) {
      // The part of this step after the watchdog fired passes on the brakes.
      const double after =
          std::clamp(1e-9 * static_cast<double>(steady_ns() - halt_ns_.load()), 0.0, dt);
      integrate(dt - after);
      brake_for_watchdog();
      integrate(after);
      return;
    }
    integrate(dt);
  }

  [[nodiscard]] RobotStatus read_state(JointState& out) override {
    const RobotStatus s = active().read_state(out);
    if (halted_.load(std::memory_order_acquire)) {
      if (!braked_by_watchdog_) brake_for_watchdog();
      return RobotStatus::Fault;
    }
    return s;
  }
  [[nodiscard]] RobotStatus apply_currents(const Vec2& u) override {
    if (halted_.load(std::memory_order_acquire)) return RobotStatus::Fault;
    return active().apply_currents(u);
  }
  void safe_stop() override { active().safe_stop(); }
  [[nodiscard]] RobotStatus release() override {
    halted_.store(false, std::memory_order_release);
    braked_by_watchdog_ = false;
    return active().release();
  }
  const char* fault_reason() const override {
    if (halted_.load(std::memory_order_acquire)) return watchdog_reason_;
    return camera_ != nullptr ? camera_->fault_reason() : base_.fault_reason();
  }
  /// The simulated backend's truth (the CAN backends' truth is the backend's own).
  Vec2 true_angles() const override { return plant_->true_angles(); }

 private:
  RobotBackend& active() {
    return camera_ != nullptr ? static_cast<RobotBackend&>(*camera_) : base_;
  }
  static std::int64_t steady_ns() {
    return std::chrono::duration_cast<std::chrono::nanoseconds>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
  }
  void integrate(double dt) {
    if (camera_ != nullptr) {
      camera_->advance(dt);
    } else {
      plant_->advance(dt);
    }
  }
  void brake_for_watchdog() {
    plant_->safe_stop();
    braked_by_watchdog_ = true;
  }

  RobotBackend& base_;
  SimulatedRobot* plant_ = nullptr;  // the simulated backend's; nullptr on CAN
  CameraFeedback* camera_ = nullptr;
  std::atomic<bool> halted_{false};
  std::atomic<std::int64_t> halt_ns_{0};
  bool braked_by_watchdog_ = false;  // loop thread
  char watchdog_reason_[160] = {};
};

}  // namespace armop::control
