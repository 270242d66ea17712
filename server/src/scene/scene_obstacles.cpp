// Scene keys robot.collision and obstacles: (issue 10), see scene.hpp.
#include <filesystem>
#include <set>

#include "armop/model/config_reader.hpp"
#include "armop/server/scene.hpp"

namespace armop::detail {

planner::ArmCollisionGeometry load_arm_collision(const ConfigNode& n) {
  n.expect_only({"link_radius", "tool_radius", "margin"});
  planner::ArmCollisionGeometry g;
  g.link_radius = n.vec2_or("link_radius", g.link_radius);
  g.tool_radius = n.number_or("tool_radius", g.tool_radius);
  g.margin = n.positive_or("margin", g.margin);
  n.validate_with([&] { g.validate(); });
  return g;
}

namespace {

Eigen::Vector3d vec3_or(const ConfigNode& n, std::string_view key, const Eigen::Vector3d& fallback) {
  if (!n.has(key)) return fallback;
  const std::vector<double> v = n.numbers(key, 3);
  return Eigen::Vector3d(v[0], v[1], v[2]);
}

planner::ObstacleSpec load_obstacle(const ConfigNode& n, const std::filesystem::path& dir) {
  n.expect_only({"name", "mesh", "box", "cylinder", "sphere", "scale", "position", "rpy_deg"});
  planner::ObstacleSpec s;
  s.name = n.string("name");
  if (s.name.empty()) n.fail("name", "expected a non-empty name");
  const auto in_obstacle = [&](std::string_view key, const std::string& problem) {
    n.fail(key, "obstacle '" + s.name + "': " + problem);
  };
  int shapes = 0;
  for (const char* k : {"mesh", "box", "cylinder", "sphere"}) shapes += n.has(k) ? 1 : 0;
  if (shapes != 1) {
    in_obstacle("", "expected exactly one of mesh, box, cylinder or sphere, got " +
                        std::to_string(shapes));
  }
  if (n.has("scale") && !n.has("mesh")) in_obstacle("scale", "applies to meshes only");
  if (n.has("mesh")) {
    s.kind = planner::ObstacleKind::kMesh;
    const std::filesystem::path file = n.string("mesh");
    s.mesh_path = (file.is_absolute() ? file : dir / file).lexically_normal().string();
    if (n.is_list("scale")) {
      const std::vector<double> v = n.numbers("scale", 3);
      s.scale = Eigen::Vector3d(v[0], v[1], v[2]);
      if (!(s.scale.minCoeff() > 0.0)) in_obstacle("scale", "expected numbers > 0");
    } else if (n.has("scale")) {
      s.scale = Eigen::Vector3d::Constant(n.positive("scale"));
    }
  } else if (n.has("box")) {
    s.kind = planner::ObstacleKind::kBox;
    s.box = vec3_or(n, "box", s.box);
    if (!(s.box.minCoeff() > 0.0)) in_obstacle("box", "expected three side lengths > 0 [m]");
  } else if (n.has("cylinder")) {
    s.kind = planner::ObstacleKind::kCylinder;
    const ConfigNode c = n.child("cylinder");
    c.expect_only({"radius", "length"});
    s.radius = c.positive("radius");
    s.length = c.positive("length");
  } else {
    s.kind = planner::ObstacleKind::kSphere;
    s.radius = n.positive("sphere");
  }
  s.position = vec3_or(n, "position", s.position);
  s.rpy_deg = vec3_or(n, "rpy_deg", s.rpy_deg);
  return s;
}

}  // namespace

std::vector<planner::Obstacle> load_obstacles(const ConfigNode& root, const std::string& scene_path) {
  const std::filesystem::path dir =
      scene_path.empty() ? std::filesystem::path() : std::filesystem::path(scene_path).parent_path();
  std::vector<planner::Obstacle> out;
  std::set<std::string> names;
  for (const ConfigNode& n : root.mapping_list("obstacles")) {
    const planner::ObstacleSpec spec = load_obstacle(n, dir);
    if (!names.insert(spec.name).second) n.fail("name", "obstacle '" + spec.name + "' appears twice");
    try {
      out.push_back(planner::make_obstacle(spec));
    } catch (const planner::MeshError& e) {
      n.fail("mesh", "obstacle '" + spec.name + "': " + e.what());
    }
  }
  return out;
}

}  // namespace armop::detail
