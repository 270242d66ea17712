#pragma once
// A scene file (scenes/<name>/scene.yaml): the robot model, the simulated plant's mismatch, and the
// sections later modules read. Loading is all-or-nothing: a Scene exists only if every section
// parsed and validated; errors name the file, line and key.
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "armop/control/baselines.hpp"
#include "armop/control/mpc.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/hardware/hardware_config.hpp"
#include "armop/model/robot_params.hpp"
#include "armop/planner/collision.hpp"
#include "armop/vision/camera_setup.hpp"

namespace armop {

/// Where drawings land in the world (scene section `drawing:`): world = origin + scale (x, -y).
struct DrawingSettings {
  Vec2 origin = Vec2::Zero();   ///< [m]
  std::optional<double> scale;  ///< metres per user unit; default from the SVG's own units
};

/// Planning defaults (scene section `planning:`).
struct PlanningSettings {
  double tolerance = 1e-3;     ///< drawn-path deviation bound [m]
  double min_sin_beta = 0.05;  ///< near-singularity rejection for drawn paths
  /// Fraction of the current limit the planned feed-forward may use (the rest is the
  /// controller's), in (0, 1].
  double current_headroom = 0.8;
};

/// Control-loop settings shared by every controller (scene section `control:`).
struct ControlSettings {
  double dt = 0.02;                ///< controller period [s]
  std::string controller = "mpc";  ///< mpc | pid | ff
  control::PidConfig pid;
  control::MpcConfig mpc;  ///< the MPC keys live directly in `control:` (dt is shared)
};

/// A camera looking at the arm's plane (scene section `camera:`, read by
/// vision::load_camera_setup: calibration, markers, synthetic camera, source, on_lost).
struct CameraSettings {
  /// Maps image pixel (u, v, 1) to world metres (x, y, 1) in the arm's plane, up to scale; pixel
  /// coordinates as in OpenCV (the centre of the top-left pixel is (0, 0)). Non-singular. The
  /// scene's `plane_homography`, or the calibration file's (then for undistorted pixels).
  std::optional<Eigen::Matrix3d> plane_homography;
  vision::CameraSetup setup;  ///< the whole section (setup.plane_homography == plane_homography)
};

/// How `armop serve` keeps the robot between runs (scene section `server:`).
struct ServerSettings {
  /// hold: the arm holds its pose with a hold controller (PID about the pose + gravity
  /// feed-forward); brake: it rests on its brakes, currents off.
  std::string idle = "hold";
};

/// How runs on the terminal (`armop run`) end (scene section `safe_stop:`): see
/// control::SafeStopPolicy. Keys: mode (ramp | hold), duration [s], max_missed_deadlines,
/// joint_limit_margin_deg, max_fallbacks; runs always halt at the end of their trajectory.
struct SafeStopSettings {
  control::SafeStopPolicy policy{control::SafeStopPolicy::Mode::Ramp, 0.1, 5, 0.0174533, true, 5};
};

struct Scene {
  std::string path;  ///< file it was loaded from ("" for text)
  std::string name;
  std::string description;
  RobotParams robot;           ///< the controller's model
  control::PlantConfig plant;  ///< how the simulated plant differs from the model
  DrawingSettings drawing;
  PlanningSettings planning;
  ControlSettings control;
  std::optional<CameraSettings> camera;  ///< absent when the scene has no camera
  ServerSettings server;
  hardware::HardwareConfig hardware;  ///< PowerCube modules and bus (section `hardware:`)
  SafeStopSettings safe_stop;
  /// The arm's collision geometry (robot.collision: link_radius, tool_radius, margin).
  planner::ArmCollisionGeometry arm_collision;
  /// The scene's obstacles (section `obstacles:`, meshes relative to the scene file) with the
  /// arm's geometry; null when the scene has none. Loaded whole or not at all.
  std::shared_ptr<const planner::CollisionWorld> collision;
};

/// The scene's camera section as vision reads it, or the default synthetic camera when the scene
/// has none.
inline vision::CameraSetup camera_setup_of(const Scene& scene) {
  return scene.camera ? scene.camera->setup : vision::CameraSetup{};
}

/// Parses scene YAML; `source_name` names it in messages. Throws ConfigError.
Scene parse_scene(std::string_view yaml, const std::string& source_name);
/// Reads and parses a scene file. Throws ConfigError.
Scene load_scene(const std::string& path);

/// The default scene path relative to the repository / install prefix.
std::string default_scene_path();

}  // namespace armop
