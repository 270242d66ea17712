// Scene loading: all-or-nothing, errors name file, line and key; `extends` merges a base scene.
#include "armop/server/scene.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "armop/model/config_reader.hpp"
#include "cli_runner.hpp"
#include "expect_error.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;

TEST(Scene, DefaultSceneLoadsWithThePapersModelAndTheDefaultMismatch) {
  const Scene s = load_scene(test::source_path("scenes/powercube-2dof/scene.yaml"));
  EXPECT_EQ(s.name, "powercube-2dof");
  EXPECT_DOUBLE_EQ(s.robot.l2, 0.4136);
  EXPECT_DOUBLE_EQ(s.plant.payload, 0.5);
  EXPECT_DOUBLE_EQ(s.plant.friction_scale, 1.3);
  EXPECT_DOUBLE_EQ(s.plant.motor_constant_scale, 0.95);
  EXPECT_DOUBLE_EQ(s.control.dt, 0.02);
}

TEST(Scene, ServerIdleIsHoldByDefaultAndOnlyHoldOrBrake) {
  EXPECT_EQ(load_scene(test::source_path("scenes/powercube-2dof/scene.yaml")).server.idle, "hold");
  const std::string base = "name: s\nrobot: {}\n";
  EXPECT_EQ(parse_scene(base + "server: {idle: brake}\n", "s.yaml").server.idle, "brake");
  EXPECT_THROW((void)parse_scene(base + "server: {idle: float}\n", "s.yaml"), ConfigError);
  EXPECT_THROW((void)parse_scene(base + "server: {idel: hold}\n", "s.yaml"), ConfigError);
}

TEST(Scene, AnImplausibleValueInTheFileIsTheDocumentsFault) {
  // PlantConfig::validate() says InvalidRequest on "payload"; read from a scene, the file is wrong.
  const auto e = test::thrown_error(
      [] { (void)parse_scene("name: s\nrobot: {}\nplant: {payload: -2}\n", "s.yaml"); });
  ASSERT_TRUE(e);
  EXPECT_EQ(e->kind(), ErrorKind::InvalidInput) << e->what();
  EXPECT_NE(std::string(e->what()).find("plant.payload: expected a mass >= 0 kg"),
            std::string::npos)
      << e->what();
}

TEST(Scene, ExtendsMergesTheBaseKeyByKey) {
  const Scene s = load_scene(test::source_path("scenes/powercube-2dof/scene-tight-current.yaml"));
  EXPECT_EQ(s.name, "powercube-2dof-tight-current");
  EXPECT_DOUBLE_EQ(s.robot.u_max[0], 2.45);
  EXPECT_DOUBLE_EQ(s.robot.u_max[1], 4.0);
  EXPECT_DOUBLE_EQ(s.robot.l1, 0.35);      // inherited
  EXPECT_DOUBLE_EQ(s.plant.payload, 0.5);  // inherited section
  const Scene slow = load_scene(test::source_path("scenes/powercube-2dof/scene-200ms.yaml"));
  EXPECT_DOUBLE_EQ(slow.control.dt, 0.2);
  EXPECT_DOUBLE_EQ(slow.control.mpc.dt, 0.2);
  EXPECT_EQ(slow.control.mpc.horizon, 10);
}

TEST(Scene, ErrorsNameFileLineAndKeyAndLoadNothing) {
  const fs::path dir = test::scratch_dir("scene_errors");
  auto error_of = [&](const std::string& yaml) {
    const fs::path f = dir / "s.yaml";
    std::ofstream(f) << yaml;
    try {
      load_scene(f.string());
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string f = (dir / "s.yaml").string();
  EXPECT_EQ(
      error_of("name: x\nrobot:\n  l1: 0.3\nplant:\n  payload: -2\n").rfind(f + ":5: plant", 0),
      0u);
  EXPECT_NE(error_of("name: x\nrobot: {}\ncontrol:\n  horizon: 0\n").find("control"),
            std::string::npos);
  EXPECT_NE(error_of("name: x\nrobot: {}\ncamera2: {}\n").find("camera2: unknown key"),
            std::string::npos);
  EXPECT_NE(error_of("robot: {}\n").find("name: missing required key"), std::string::npos);
  EXPECT_NE(error_of("name: x\nrobot: {}\ncontrol:\n  controller: lqr\n")
                .find("expected one of mpc, pid, ff"),
            std::string::npos);
  EXPECT_NE(error_of("extends: nonexistent.yaml\nname: x\n").find("nonexistent.yaml: cannot open"),
            std::string::npos);
  EXPECT_NE(error_of("extends: s.yaml\nname: x\n").find("cycle"), std::string::npos);
}

}  // namespace
}  // namespace armop
