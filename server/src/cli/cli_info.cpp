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

// The arm's collision geometry and what loaded of each obstacle.
void print_obstacles(const Scene& s) {
  const planner::ArmCollisionGeometry& a = s.arm_collision;
  std::printf(
      "collision: link radii %.1f / %.1f mm, tool %.1f mm, margin %.1f mm; the arm sweeps "
      "|z| <= %.1f mm\n",
      a.link_radius[0] * 1e3, a.link_radius[1] * 1e3, a.tool_radius * 1e3, a.margin * 1e3,
      a.slab_half_thickness() * 1e3);
  if (!s.collision) {
    std::printf("obstacles: none\n");
    return;
  }
  std::printf("obstacles: %zu\n", s.collision->obstacles().size());
  for (const planner::Obstacle& o : s.collision->obstacles()) {
    const planner::ObstacleSpec& p = o.spec;
    std::printf("  %s: ", p.name.c_str());
    switch (p.kind) {
      case planner::ObstacleKind::kMesh:
        std::printf("mesh %s, %zu triangles%s, %s", p.mesh_path.c_str(), o.surface.triangles.size(),
                    o.dropped_degenerate > 0
                        ? (" (" + std::to_string(o.dropped_degenerate) + " degenerate dropped)").c_str()
                        : "",
                    o.closed ? "closed" : "open surface");
        break;
      case planner::ObstacleKind::kBox:
        std::printf("box %.1f x %.1f x %.1f mm", p.box.x() * 1e3, p.box.y() * 1e3, p.box.z() * 1e3);
        break;
      case planner::ObstacleKind::kCylinder:
        std::printf("cylinder r %.1f mm, length %.1f mm", p.radius * 1e3, p.length * 1e3);
        break;
      case planner::ObstacleKind::kSphere: std::printf("sphere r %.1f mm", p.radius * 1e3); break;
    }
    const Eigen::Vector3d lo = o.bounds.min() * 1e3, hi = o.bounds.max() * 1e3;
    std::printf(
        "; bounds x [%.1f, %.1f] y [%.1f, %.1f] z [%.1f, %.1f] mm; %.1f mm from the arm's "
        "plane%s\n",
        lo.x(), hi.x(), lo.y(), hi.y(), lo.z(), hi.z(), o.plane_distance() * 1e3,
        o.plane_distance() > a.slab_half_thickness() ? " (out of the arm's reach)" : "");
  }
}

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
  print_obstacles(s);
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
