// The scene's robot section through the checked config reader: errors name file, line and key.
#include <gtest/gtest.h>

#include <string>

#include "armop/model/config_reader.hpp"
#include "armop/model/robot_params.hpp"

namespace armop {
namespace {

std::string error_of(const std::string& yaml) {
  try {
    load_robot_params(ConfigNode::parse(yaml, "scene.yaml").child("robot"));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(SceneConfig, DefaultsAreThePapersValues) {
  const RobotParams p =
      load_robot_params(ConfigNode::parse("robot: {}\n", "s.yaml").child("robot"));
  EXPECT_DOUBLE_EQ(p.l2, 0.4136);
  EXPECT_DOUBLE_EQ(p.gear_ratio[1], 160.0);
  EXPECT_DOUBLE_EQ(p.friction[1].a3, 40.0);
  EXPECT_NEAR(p.q_max[1], 160.0 * RobotParams::kDegToRad, 1e-15);
}

TEST(SceneConfig, ValuesAreReadWithPerJointFrictionOverrides) {
  const RobotParams p = load_robot_params(
      ConfigNode::parse("robot:\n  l1: 0.4\n  friction:\n    a1: 2.0\n    joint2: {a2: 3.0}\n"
                        "  position_limits_deg: {alpha: [-90, 90]}\n  elbow: down\n",
                        "s.yaml")
          .child("robot"));
  EXPECT_DOUBLE_EQ(p.l1, 0.4);
  EXPECT_DOUBLE_EQ(p.friction[0].a1, 2.0);
  EXPECT_DOUBLE_EQ(p.friction[1].a1, 2.0);
  EXPECT_DOUBLE_EQ(p.friction[0].a2, 2.0);
  EXPECT_DOUBLE_EQ(p.friction[1].a2, 3.0);
  EXPECT_NEAR(p.q_min[0], -RobotParams::kPi / 2, 1e-15);
  EXPECT_EQ(p.elbow, Elbow::Down);
}

TEST(SceneConfig, WrongTypeNamesFileLineAndKey) {
  const std::string e = error_of("name: x\nrobot:\n  l0: 0.3\n  l1: abc\n");
  EXPECT_NE(e.find("scene.yaml:4:"), std::string::npos) << e;
  EXPECT_NE(e.find("robot.l1"), std::string::npos) << e;
  EXPECT_NE(e.find("'abc'"), std::string::npos) << e;
}

TEST(SceneConfig, UnknownKeyIsRejectedWithTheKnownKeys) {
  const std::string e = error_of("robot:\n  l0: 0.3\n  mass1: 4\n");
  EXPECT_NE(e.find("scene.yaml:3:"), std::string::npos) << e;
  EXPECT_NE(e.find("robot.mass1: unknown key"), std::string::npos) << e;
  EXPECT_NE(e.find("m1"), std::string::npos) << e;
}

TEST(SceneConfig, AListOrMappingAsAKeyIsAConfigErrorNamingTheLine) {
  // YAML allows complex keys; the reader used to let yaml-cpp's own exception escape (found by
  // the scene fuzz target).
  const std::string list_key = error_of("robot:\n  l1: 0.4\n  ? [a, b]\n  : 1\n");
  EXPECT_NE(list_key.find("scene.yaml:3: a key must be a plain name"), std::string::npos)
      << list_key;
  const std::string map_key = error_of("robot:\n  {x: 1}: 2\n");
  EXPECT_NE(map_key.find("a key must be a plain name"), std::string::npos) << map_key;
}

TEST(SceneConfig, MissingSectionAndBadValuesAreRejected) {
  EXPECT_NE(error_of("name: x\n").find("robot: missing required key"), std::string::npos);
  EXPECT_NE(error_of("robot:\n  m1: -4\n").find("robot.m1: expected a number > 0"),
            std::string::npos);
  EXPECT_NE(error_of("robot:\n  gear_ratio: [160]\n").find("expected a list of 2 numbers"),
            std::string::npos);
  EXPECT_NE(error_of("robot:\n  l0: .nan\n").find("finite"), std::string::npos);
  EXPECT_NE(error_of("robot:\n  position_limits_deg: {beta: [10, -10]}\n").find("min < max"),
            std::string::npos);
  EXPECT_NE(error_of("robot:\n  elbow: left\n").find("expected one of up, down"),
            std::string::npos);
  EXPECT_NE(error_of("robot: [1, 2]\n").find("expected a mapping"), std::string::npos);
}

TEST(SceneConfig, SyntaxErrorNamesTheLine) {
  try {
    ConfigNode::parse("robot:\n  l0: [0.3\n  l1: 2\n", "bad.yaml");
    FAIL() << "expected a syntax error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("syntax"), std::string::npos) << e.what();
    EXPECT_EQ(e.kind(), ErrorKind::InvalidInput);
  }
  EXPECT_THROW(ConfigNode::load_file("/nonexistent/scene.yaml"), ConfigError);
  // A file that cannot be read is an I/O failure, not a malformed document.
  try {
    (void)ConfigNode::load_file_extending("/nonexistent/scene.yaml");
    FAIL() << "expected a ConfigError";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_TRUE(e.field().empty());
  }
}

}  // namespace
}  // namespace armop
