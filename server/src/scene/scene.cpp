#include "armop/server/scene.hpp"

#include <cmath>
#include <filesystem>

#include "armop/hardware/hardware_config.hpp"
#include "armop/model/config_reader.hpp"

#ifndef ARMOP_DEFAULT_SCENE
#define ARMOP_DEFAULT_SCENE "scenes/powercube-2dof/scene.yaml"
#endif

namespace armop {
namespace detail {
planner::ArmCollisionGeometry load_arm_collision(const ConfigNode& n);  // scene_obstacles.cpp
std::vector<planner::Obstacle> load_obstacles(const ConfigNode& root, const std::string& scene_path);
}  // namespace detail
namespace {

DrawingSettings load_drawing(const ConfigNode& n) {
  n.expect_only({"origin", "scale"});
  DrawingSettings d;
  d.origin = n.vec2_or("origin", d.origin);
  if (n.has("scale")) d.scale = n.positive("scale");
  return d;
}

PlanningSettings load_planning(const ConfigNode& n) {
  n.expect_only({"tolerance", "min_sin_beta", "current_headroom"});
  PlanningSettings p;
  p.tolerance = n.positive_or("tolerance", p.tolerance);
  p.min_sin_beta = n.number_or("min_sin_beta", p.min_sin_beta);
  if (p.min_sin_beta < 0.0 || p.min_sin_beta >= 1.0)
    n.fail("min_sin_beta", "expected 0 <= value < 1");
  p.current_headroom = n.positive_or("current_headroom", p.current_headroom);
  if (p.current_headroom > 1.0) n.fail("current_headroom", "expected 0 < value <= 1");
  return p;
}

CameraSettings load_camera(const ConfigNode& n, const std::string& scene_path) {
  CameraSettings c;
  const std::string dir =
      scene_path.empty() ? "" : std::filesystem::path(scene_path).parent_path().string();
  c.setup = vision::load_camera_setup(n, dir);
  c.plane_homography = c.setup.plane_homography;
  return c;
}

ControlSettings load_control(const ConfigNode& n) {
  ControlSettings c;
  c.mpc = control::load_mpc_config(n);  // also rejects unknown keys of the section
  c.dt = n.positive_or("dt", c.dt);
  if (c.dt > 1.0) n.fail("dt", "expected a period <= 1 s");
  c.controller = n.choice_or("controller", {"mpc", "pid", "ff"}, c.controller);
  if (auto pid = n.optional_child("pid")) c.pid = control::load_pid_config(*pid);
  c.mpc.dt = c.dt;
  return c;
}

ServerSettings load_server(const ConfigNode& n) {
  n.expect_only({"idle"});
  ServerSettings s;
  s.idle = n.choice_or("idle", {"hold", "brake"}, s.idle);
  return s;
}

SafeStopSettings load_safe_stop(const ConfigNode& n) {
  n.expect_only(
      {"mode", "duration", "max_missed_deadlines", "joint_limit_margin_deg", "max_fallbacks"});
  SafeStopSettings s;
  control::SafeStopPolicy& p = s.policy;
  p.mode = n.choice_or("mode", {"ramp", "hold"}, "ramp") == "hold" ? control::SafeStopPolicy::Mode::Hold
                                                                  : control::SafeStopPolicy::Mode::Ramp;
  p.duration = n.number_or("duration", p.duration);
  if (p.duration < 0.0 || p.duration > 5.0) n.fail("duration", "expected 0 <= value <= 5 s");
  p.max_missed_deadlines = n.integer_or("max_missed_deadlines", p.max_missed_deadlines);
  if (p.max_missed_deadlines < 0) n.fail("max_missed_deadlines", "expected >= 0 (0: never)");
  p.max_fallbacks = n.integer_or("max_fallbacks", p.max_fallbacks);
  if (p.max_fallbacks < 0) n.fail("max_fallbacks", "expected >= 0 (0: never)");
  const double margin_deg = n.number_or("joint_limit_margin_deg", p.joint_limit_margin * 180.0 / M_PI);
  if (!(margin_deg < 45.0)) n.fail("joint_limit_margin_deg", "expected < 45 (negative: off)");
  p.joint_limit_margin = margin_deg * M_PI / 180.0;
  return s;
}

Scene from_root(const ConfigNode& root, std::string path) {
  root.expect_only({"name", "description", "robot", "plant", "drawing", "planning", "control",
                    "camera", "server", "hardware", "safe_stop", "obstacles"});
  Scene s;
  s.path = std::move(path);
  s.name = root.string("name");
  s.description = root.string_or("description", "");
  s.robot = load_robot_params(root.child("robot"));
  if (auto plant = root.optional_child("plant")) s.plant = control::load_plant_config(*plant);
  if (auto d = root.optional_child("drawing")) s.drawing = load_drawing(*d);
  if (auto p = root.optional_child("planning")) s.planning = load_planning(*p);
  if (auto c = root.optional_child("control")) s.control = load_control(*c);
  if (auto c = root.optional_child("camera")) s.camera = load_camera(*c, s.path);
  if (auto v = root.optional_child("server")) s.server = load_server(*v);
  if (auto h = root.optional_child("hardware")) s.hardware = hardware::load_hardware_config(*h);
  if (auto v = root.optional_child("safe_stop")) s.safe_stop = load_safe_stop(*v);
  if (auto c = root.child("robot").optional_child("collision")) {
    s.arm_collision = detail::load_arm_collision(*c);
  }
  if (root.has("obstacles")) {
    s.collision = std::make_shared<const planner::CollisionWorld>(
        s.robot, s.arm_collision, detail::load_obstacles(root, s.path));
  }
  return s;
}

}  // namespace

Scene parse_scene(std::string_view yaml, const std::string& source_name) {
  return from_root(ConfigNode::parse(yaml, source_name), "");
}

Scene load_scene(const std::string& path) {
  return from_root(ConfigNode::load_file_extending(path), path);
}

std::string default_scene_path() { return ARMOP_DEFAULT_SCENE; }

}  // namespace armop
