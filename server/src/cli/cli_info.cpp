// armop info: what the scene's model says about the arm (a quick check of a scene file).
#include <cmath>
#include <cstdio>
#include <memory>

#include "armop/model/dynamics.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/server/scene.hpp"
#include "cli_commands.hpp"

namespace armop::cli {
namespace {

int print_info(const std::string& scene_path) {
  const Scene s = load_scene(scene_path);
  const RobotParams& p = s.robot;
  const double deg = RobotParams::kDegToRad;
  std::printf("scene %s (%s)\n", s.name.c_str(), s.path.c_str());
  std::printf("links l0=%.4f l1=%.4f l2=%.4f m, reach %.4f m from the shoulder\n", p.l0, p.l1, p.l2,
              p.reach());
  std::printf("masses m1=%.3f m2=%.3f kg, inertias J1=%.3f J2=%.3f kg m^2\n", p.m1, p.m2, p.J1,
              p.J2);
  std::printf(
      "limits alpha [%.0f, %.0f] deg, beta [%.0f, %.0f] deg, |qd| <= %.3f rad/s, "
      "|qdd| <= %.3f rad/s^2, |u| <= %.2f A\n",
      p.q_min[0] / deg, p.q_max[0] / deg, p.q_min[1] / deg, p.q_max[1] / deg, p.qd_max[0],
      p.qdd_max[0], p.u_max[0]);
  const Vec2 tau_max = input_matrix(p) * p.u_max;
  const Vec2 g_horizontal = gravity_torque(p, Vec2(-0.5 * RobotParams::kPi, 0.0));
  std::printf(
      "torque at the current limit %.1f / %.1f Nm; gravity with the arm horizontal "
      "%.1f / %.1f Nm\n",
      tau_max[0], tau_max[1], std::abs(g_horizontal[0]), std::abs(g_horizontal[1]));
  std::printf(
      "plant mismatch: payload %.3f kg, friction x%.2f, motor constant x%.2f, io delay "
      "%.3f s\n",
      s.plant.payload, s.plant.friction_scale, s.plant.motor_constant_scale, s.plant.io_delay);
  return 0;
}

}  // namespace

void register_info(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand("info", "Load a scene and print its robot model and plant");
  auto scene_path = std::make_shared<std::string>(default_scene_path());
  sub->add_option("--scene", *scene_path, "Scene file (YAML)")->capture_default_str();
  commands.add(sub, [scene_path] {
    return run_reporting_failures("info", {}, [&scene_path] { return print_info(*scene_path); });
  });
}

}  // namespace armop::cli
