#include "armop/server/scene.hpp"

#include <Eigen/LU>
#include <cmath>

#include "armop/model/config_reader.hpp"

#ifndef ARMOP_DEFAULT_SCENE
#define ARMOP_DEFAULT_SCENE "scenes/powercube-2dof/scene.yaml"
#endif

namespace armop {
namespace {

DrawingSettings load_drawing(const ConfigNode& n) {
  n.expect_only({"origin", "scale"});
  DrawingSettings d;
  d.origin = n.vec2_or("origin", d.origin);
  if (n.has("scale")) d.scale = n.positive("scale");
  return d;
}

PlanningSettings load_planning(const ConfigNode& n) {
  n.expect_only({"tolerance", "min_sin_beta"});
  PlanningSettings p;
  p.tolerance = n.positive_or("tolerance", p.tolerance);
  p.min_sin_beta = n.number_or("min_sin_beta", p.min_sin_beta);
  if (p.min_sin_beta < 0.0 || p.min_sin_beta >= 1.0)
    n.fail("min_sin_beta", "expected 0 <= value < 1");
  return p;
}

CameraSettings load_camera(const ConfigNode& n) {
  n.expect_only({"plane_homography"});
  CameraSettings c;
  if (n.has("plane_homography")) {
    const std::vector<double> h = n.numbers("plane_homography", 9);
    const Eigen::Matrix3d H =
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(h.data());
    // Scale-free test: a homography is only defined up to scale, so compare det with |H|^3.
    const double norm = H.norm();
    if (!(std::abs(H.determinant()) > 1e-12 * norm * norm * norm)) {
      n.fail("plane_homography",
             "expected an invertible 3x3 matrix (row-major), got a singular one");
    }
    c.plane_homography = H;
  }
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

Scene from_root(const ConfigNode& root, std::string path) {
  root.expect_only({"name", "description", "robot", "plant", "drawing", "planning", "control",
                    "camera", "server"});
  Scene s;
  s.path = std::move(path);
  s.name = root.string("name");
  s.description = root.string_or("description", "");
  s.robot = load_robot_params(root.child("robot"));
  if (auto plant = root.optional_child("plant")) s.plant = control::load_plant_config(*plant);
  if (auto d = root.optional_child("drawing")) s.drawing = load_drawing(*d);
  if (auto p = root.optional_child("planning")) s.planning = load_planning(*p);
  if (auto c = root.optional_child("control")) s.control = load_control(*c);
  if (auto c = root.optional_child("camera")) s.camera = load_camera(*c);
  if (auto v = root.optional_child("server")) s.server = load_server(*v);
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
