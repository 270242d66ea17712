// Scene keys robot.collision and obstacles: (issue 10): what loads, and every malformed entry
// refused with the file, line, key and obstacle named (nothing half-loaded: no Scene at all).
#include <gtest/gtest.h>

#include <string>

#include "armop/model/config_reader.hpp"
#include "armop/server/scene.hpp"

namespace armop {
namespace {

std::string scene_text(const std::string& robot_extra, const std::string& obstacles) {
  return "name: t\nrobot:\n  l1: 0.35\n" + robot_extra + "obstacles:\n" + obstacles;
}

TEST(SceneObstacles, PrimitivesAndArmGeometryLoad) {
  const Scene s = parse_scene(
      scene_text("  collision:\n    link_radius: [0.06, 0.04]\n    tool_radius: 0.02\n    margin: 0.005\n",
                 "  - name: post\n    box: [0.06, 0.4, 0.2]\n    position: [-0.4, 0.2, 0]\n"
                 "  - name: can\n    cylinder: {radius: 0.05, length: 0.3}\n    rpy_deg: [90, 0, 0]\n"
                 "  - name: ball\n    sphere: 0.1\n    position: [0.5, 0.9, 0.3]\n"),
      "t.yaml");
  ASSERT_TRUE(s.collision);
  ASSERT_EQ(s.collision->obstacles().size(), 3u);
  EXPECT_EQ(s.collision->obstacles()[1].spec.kind, planner::ObstacleKind::kCylinder);
  EXPECT_DOUBLE_EQ(s.arm_collision.link_radius[0], 0.06);
  EXPECT_DOUBLE_EQ(s.arm_collision.margin, 0.005);
  EXPECT_DOUBLE_EQ(s.arm_collision.slab_half_thickness(), 0.065);
  // The cylinder turned 90 deg about x lies along y: 0.3 m tall.
  EXPECT_NEAR(s.collision->obstacles()[1].bounds.sizes().y(), 0.3, 1e-9);
  EXPECT_NEAR(s.collision->obstacles()[2].plane_distance(), 0.2, 1e-12);
}

TEST(SceneObstacles, NoObstaclesNoWorld) {
  const Scene s = parse_scene("name: t\nrobot:\n  l1: 0.35\n", "t.yaml");
  EXPECT_FALSE(s.collision);
}

TEST(SceneObstacles, MalformedEntriesAreRefusedNamingTheObstacle) {
  const std::pair<std::string, std::string> cases[] = {
      {scene_text("", "  - name: a\n    box: [0.1, 0.1, 0.1]\n    sphere: 0.1\n"),
       "t.yaml:5: obstacles[0]: obstacle 'a': expected exactly one of mesh, box, cylinder or sphere, got 2"},
      {scene_text("", "  - name: a\n    sphere: 0.1\n  - name: a\n    sphere: 0.2\n"),
       "obstacles[1].name: obstacle 'a' appears twice"},
      {scene_text("", "  - name: a\n    box: [0.1, 0.1, 0.1]\n    scale: 2\n"),
       "obstacles[0].scale: obstacle 'a': applies to meshes only"},
      {scene_text("", "  - name: a\n    box: [0.1, 0, 0.1]\n"),
       "obstacles[0].box: obstacle 'a': expected three side lengths > 0"},
      {scene_text("", "  - name: a\n    sphere: 0.1\n    colour: red\n"),
       "obstacles[0].colour: unknown key"},
      {scene_text("", "  - 3\n"), "obstacles[0]: expected a mapping"},
      {scene_text("  collision:\n    margin: 0\n", "  - name: a\n    sphere: 0.1\n"),
       "robot.collision.margin: expected a number > 0"},
      {scene_text("  collision:\n    link_radius: [0.05, -1]\n", "  - name: a\n    sphere: 0.1\n"),
       "robot.collision: link_radius[1]: expected 0 <= value <= 1 m"},
      {scene_text("", "  - name: a\n    mesh: /nonexistent/a.stl\n"),
       "obstacles[0].mesh: obstacle 'a': /nonexistent/a.stl: no such file"},
  };
  for (const auto& [yaml, expected] : cases) {
    SCOPED_TRACE(expected);
    try {
      (void)parse_scene(yaml, "t.yaml");
      ADD_FAILURE() << "loaded";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace armop
