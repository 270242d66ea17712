// armop template at the level the operator touches it: the template file, drawing into it and
// planning it with armop plan, the snapshot background, exit codes.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"
#include "armop/planner/svg.hpp"
#include "armop/vision/plane_rectification.hpp"
#include "cli_runner.hpp"
#include "scene_text.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using test::run_armop;

const std::string kScenePath = test::source_path("scenes/powercube-2dof/scene.yaml");
const std::string kScene = "--scene " + kScenePath;

void write(const fs::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// The default scene with a camera whose homography maps a 1 px = 1 mm image with its top-left
// pixel centre at world (-0.3, 0.9) m.
fs::path scene_with_camera(const fs::path& dir) {
  const fs::path scene = dir / "scene.yaml";
  write(scene, test::without_section(test::slurp(kScenePath), "camera") +
                   "camera:\n  plane_homography: [0.001, 0, -0.3, 0, -0.001, 0.9, 0, 0, 1]\n");
  return scene;
}

// An opaque 64 x 48 camera image, mid grey.
std::string camera_png() {
  return vision::encode_png({64, 48, std::vector<std::uint8_t>(64 * 48 * 4, 128)});
}

TEST(CliTemplate, DrawIntoTheTemplateAndPlanIt) {
  const fs::path dir = test::scratch_dir("template_plan");
  const std::string svg = (dir / "template.svg").string();
  const auto r = run_armop("template " + kScene + " --out " + svg, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("draw here"), std::string::npos) << r.out;
  const std::string text = test::slurp(svg);
  EXPECT_TRUE(planner::parse_svg(text).paths.empty());

  // Before drawing there is nothing to plan, and armop plan says so.
  const std::string csv = (dir / "t.csv").string();
  const auto undrawn = run_armop("plan " + kScene + " --svg " + svg + " --out " + csv, dir);
  EXPECT_EQ(undrawn.exit_code, 1);
  EXPECT_NE(undrawn.err.find("no visible path"), std::string::npos) << undrawn.err;

  // What Inkscape saves after the operator drew one stroke in "draw here", user units in mm.
  const std::string layer = "inkscape:label=\"draw here\">\n";
  const std::size_t at = text.find(layer);
  ASSERT_NE(at, std::string::npos);
  write(svg, text.substr(0, at + layer.size()) +
                 "    <path style=\"fill:none;stroke:#000000;stroke-width:0.26\" "
                 "d=\"m 300,-600 c 50,-30 120,-20 150,40\" id=\"path1\"/>\n" +
                 text.substr(at + layer.size()));
  const auto planned = run_armop("plan " + kScene + " --svg " + svg + " --out " + csv, dir);
  ASSERT_EQ(planned.exit_code, 0) << planned.err;
  const Trajectory t = load_trajectory_csv(csv);
  const RobotParams p;
  EXPECT_LT((end_effector(p, t.samples.front().q) - Vec2(0.300, 0.600)).norm(), 1e-6);
  EXPECT_LT((end_effector(p, t.samples.back().q) - Vec2(0.450, 0.560)).norm(), 1e-6);
}

TEST(CliTemplate, SnapshotBecomesTheBottomLayer) {
  const fs::path dir = test::scratch_dir("template_snapshot");
  const fs::path scene = scene_with_camera(dir);
  write(dir / "cam.png", camera_png());
  const std::string svg = (dir / "template.svg").string();
  const auto r = run_armop("template --scene " + scene.string() + " --snapshot " +
                               (dir / "cam.png").string() + " --out " + svg,
                           dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string text = test::slurp(svg);
  const std::size_t snapshot = text.find("inkscape:label=\"Camera snapshot\"");
  ASSERT_NE(snapshot, std::string::npos);
  EXPECT_LT(snapshot, text.find("inkscape:label=\"Grid"));
  EXPECT_NE(text.find("xlink:href=\"data:image/png;base64,iVBORw0KGgo"), std::string::npos);
  EXPECT_TRUE(planner::parse_svg(text).paths.empty());
}

TEST(CliTemplate, FailuresExitWithOneLineAndWriteNoFile) {
  const fs::path dir = test::scratch_dir("template_fail");
  const std::string out = (dir / "template.svg").string();
  write(dir / "cam.png", camera_png());

  const auto no_camera = run_armop(
      "template " + kScene + " --snapshot " + (dir / "cam.png").string() + " --out " + out, dir);
  EXPECT_EQ(no_camera.exit_code, 1);
  EXPECT_NE(no_camera.err.find("plane homography"), std::string::npos) << no_camera.err;
  EXPECT_NE(no_camera.err.find(kScenePath), std::string::npos) << no_camera.err;
  EXPECT_EQ(std::count(no_camera.err.begin(), no_camera.err.end(), '\n'), 1);
  EXPECT_FALSE(fs::exists(out));

  const std::string scene = "--scene " + scene_with_camera(dir).string();
  write(dir / "corrupt.png", camera_png().substr(0, 40));
  const auto corrupt = run_armop(
      "template " + scene + " --snapshot " + (dir / "corrupt.png").string() + " --out " + out, dir);
  EXPECT_EQ(corrupt.exit_code, 1);
  EXPECT_NE(corrupt.err.find("corrupt.png: cannot decode"), std::string::npos) << corrupt.err;
  EXPECT_EQ(std::count(corrupt.err.begin(), corrupt.err.end(), '\n'), 1) << corrupt.err;
  EXPECT_FALSE(fs::exists(out));

  const auto missing = run_armop(
      "template " + scene + " --snapshot " + (dir / "nothing.png").string() + " --out " + out, dir);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.err.find("nothing.png"), std::string::npos) << missing.err;
  EXPECT_FALSE(fs::exists(out));

  write(dir / "bad.yaml", test::without_section(test::slurp(kScenePath), "camera") + "camera:\n  plane_homography: [1, 0, 0]\n");
  const auto bad_scene =
      run_armop("template --scene " + (dir / "bad.yaml").string() + " --out " + out, dir);
  EXPECT_EQ(bad_scene.exit_code, 1);
  EXPECT_NE(bad_scene.err.find("camera.plane_homography"), std::string::npos) << bad_scene.err;
  EXPECT_FALSE(fs::exists(out));

  const auto unwritable = run_armop("template " + kScene + " --out /nonexistent/t.svg", dir);
  EXPECT_EQ(unwritable.exit_code, 1);
  EXPECT_NE(unwritable.err.find("/nonexistent/t.svg"), std::string::npos) << unwritable.err;
}

TEST(CliTemplate, BadUsageExitsWithTwoAndHelpListsTheFlags) {
  const fs::path dir = test::scratch_dir("template_usage");
  EXPECT_EQ(run_armop("template " + kScene, dir).exit_code, 2);  // no --out
  EXPECT_EQ(run_armop("template " + kScene + " --out a.svg --frobnicate", dir).exit_code, 2);
  EXPECT_FALSE(fs::exists(dir / "a.svg"));
  const auto help = run_armop("template --help", dir);
  EXPECT_EQ(help.exit_code, 0);
  for (const char* flag : {"--scene", "--out", "--snapshot"}) {
    EXPECT_NE(help.out.find(flag), std::string::npos) << flag;
  }
  EXPECT_NE(run_armop("--help", dir).out.find("template"), std::string::npos);
}

}  // namespace
}  // namespace armop
