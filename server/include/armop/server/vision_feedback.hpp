#pragma once
// Vision and fused feedback on the simulated plant (issue 12): the scene's synthetic camera
// (vision::SyntheticCamera) and marker tracker (vision::MarkerTracker) behind
// control::JointCamera, wrapped around a SimulatedRobot as the loop's backend
// (control::CameraFeedback). armop simulate uses it; armop serve can build it the same way:
//
//   VisionFeedback v = make_vision_feedback(scene, robot, control::FeedbackMode::Vision, dt);
//   v.backend->restart();                        // after placing the plant
//   control::SimulatedClock clock(*v.backend, dt);   // or WallClock(*v.backend, dt)
//   control::LoopRunner runner(scene.robot, *v.backend, v.backend.get(), clock, sink);
#include <memory>
#include <string>

#include "armop/control/camera_feedback.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/server/scene.hpp"

namespace armop {

struct VisionFeedback {
  std::unique_ptr<control::JointCamera> camera;      ///< the synthetic camera and the tracker
  std::unique_ptr<control::CameraFeedback> backend;  ///< the loop's backend and clock plant
  std::string description;  ///< e.g. "synthetic camera 1936x1216 at 166 fps, on_lost hold"
};

/// Builds camera feedback for `mode` (vision or fused) from the scene's `camera:` section (or the
/// default synthetic camera when the scene has none), for loop periods up to `max_period` [s].
/// Allocates (images, rings); nothing allocates once the loop runs. `robot` must outlive it.
/// `camera_thread`: render and measure on a camera thread of the backend's own, never on the
/// loop's (armop serve, wall-clock time; the loop then runs at `max_period`, the truth is
/// published that far ahead); false: in the loop's read, deterministic on simulated time (armop
/// simulate). See control/camera_feedback.hpp.
VisionFeedback make_vision_feedback(const Scene& scene, control::SimulatedRobot& robot,
                                    control::FeedbackMode mode, double max_period,
                                    bool camera_thread = false,
                                    const control::CameraEncoders& encoders = {});

}  // namespace armop
