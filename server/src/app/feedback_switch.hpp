#pragma once
// The simulated backend as the operator's loop sees it: the plant itself (encoder feedback) or,
// for a run with camera feedback, the camera decorator around the same plant
// (control::CameraFeedback: the synthetic camera renders the plant's true state at each exposure,
// the tracker measures it, the controller gets the angles). One object for the loop's lifetime,
// so that the LoopRunner and the wall clock keep their references; the loop thread switches
// between runs. Allocation-free.
#include "armop/control/camera_feedback.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/simulated_robot.hpp"

namespace armop {

class FeedbackSwitch final : public control::RobotBackend, public control::GroundTruth {
 public:
  explicit FeedbackSwitch(control::SimulatedRobot& plant) : plant_(plant) {}

  /// Loop thread, between runs: the camera decorator for the next run (its frame clock starts
  /// at the plant's time now), or nullptr for the plant's encoders.
  void use(control::CameraFeedback* camera) {
    camera_ = camera;
    if (camera_ != nullptr) camera_->restart();
  }
  bool camera_active() const { return camera_ != nullptr; }

  /// The wall clock's plant: the decorator integrates the plant piecewise around its exposures.
  void advance(double dt) {
    if (camera_ != nullptr) {
      camera_->advance(dt);
    } else {
      plant_.advance(dt);
    }
  }

  [[nodiscard]] control::RobotStatus read_state(control::JointState& out) override {
    return active().read_state(out);
  }
  [[nodiscard]] control::RobotStatus apply_currents(const Vec2& u) override {
    return active().apply_currents(u);
  }
  void safe_stop() override { active().safe_stop(); }
  [[nodiscard]] control::RobotStatus release() override { return active().release(); }
  const char* fault_reason() const override {
    return camera_ != nullptr ? camera_->fault_reason() : plant_.fault_reason();
  }
  Vec2 true_angles() const override { return plant_.true_angles(); }

 private:
  control::RobotBackend& active() {
    return camera_ != nullptr ? static_cast<control::RobotBackend&>(*camera_) : plant_;
  }
  control::SimulatedRobot& plant_;
  control::CameraFeedback* camera_ = nullptr;
};

}  // namespace armop
