// armop measure on synthetic camera images written as PNG: angles and marker pixels printed,
// --camera, --annotate, a hidden marker refused with exit 1, bad files.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <regex>

#include "armop/model/robot_params.hpp"
#include "armop/server/scene.hpp"
#include "armop/vision/synthetic_camera.hpp"
#include "cli_runner.hpp"

namespace armop {
namespace {

constexpr double kDeg = RobotParams::kPi / 180.0;

// Renders the default scene's arm at q (moving a little during the exposure) into `path`.
void write_image(const std::string& path, const Vec2& q, std::optional<vision::Occlusion> hide = {}) {
  const Scene scene = load_scene(default_scene_path());
  const vision::CameraSetup setup;  // the default scene has no camera section: the default camera
  vision::SyntheticCamera cam(setup, scene.robot, 5);
  cam.set_occlusion(hide);
  vision::Frame f;
  cam.render(q - Vec2(0.001, 0.001), q + Vec2(0.001, 0.001), 0.0, f);
  ASSERT_TRUE(cv::imwrite(path, f.bgr));
}

double number_after(const std::string& text, const std::string& label) {
  std::smatch m;
  if (!std::regex_search(text, m, std::regex(label + " (-?[0-9.]+) deg"))) return NAN;
  return std::stod(m[1]);
}

TEST(CliMeasure, PrintsTheAnglesAndMarkerPixelsOfASyntheticImage) {
  const auto dir = test::scratch_dir("cli_measure_ok");
  const Vec2 q(20 * kDeg, -35 * kDeg);
  const std::string image = (dir / "arm.png").string(), annotated = (dir / "annotated.png").string();
  write_image(image, q);
  const auto r = test::run_armop("measure --image " + image + " --annotate " + annotated, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NEAR(number_after(r.out, "alpha"), 20.0, 0.1) << r.out;
  EXPECT_NEAR(number_after(r.out, "beta"), -35.0, 0.2) << r.out;
  EXPECT_NE(r.out.find("marker 1 (shoulder) "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("marker 3 (tool) "), std::string::npos) << r.out;
  const cv::Mat drawn = cv::imread(annotated);
  EXPECT_EQ(drawn.cols, 1936);
  EXPECT_EQ(drawn.rows, 1216);
}

TEST(CliMeasure, TakesTheCalibrationFromCamera) {
  const auto dir = test::scratch_dir("cli_measure_camera");
  const std::string image = (dir / "arm.png").string(), yaml = (dir / "camera.yaml").string();
  write_image(image, Vec2(-60 * kDeg, 80 * kDeg));
  vision::write_camera_file(yaml, vision::default_camera_model());
  const auto r = test::run_armop("measure --camera " + yaml + " --image " + image, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NEAR(number_after(r.out, "alpha"), -60.0, 0.1) << r.out;
  EXPECT_NEAR(number_after(r.out, "beta"), 80.0, 0.2) << r.out;
}

TEST(CliMeasure, AHiddenMarkerIsNoMeasurementWithExit1) {
  const auto dir = test::scratch_dir("cli_measure_hidden");
  const std::string image = (dir / "arm.png").string();
  vision::Occlusion hide;
  hide.marker = 2;
  write_image(image, Vec2(10 * kDeg, 45 * kDeg), hide);
  const auto r = test::run_armop("measure --image " + image, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("armop measure: no measurement: marker 3 (tool)"), std::string::npos) << r.err;
  EXPECT_EQ(r.out.find("alpha"), std::string::npos) << r.out;
}

TEST(CliMeasure, RefusesFilesItCannotUse) {
  const auto dir = test::scratch_dir("cli_measure_bad");
  auto r = test::run_armop("measure --image " + (dir / "missing.png").string(), dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("cannot read"), std::string::npos) << r.err;
  const std::string small = (dir / "small.png").string();
  ASSERT_TRUE(cv::imwrite(small, cv::Mat(100, 200, CV_8UC3, cv::Scalar(0, 0, 0))));
  r = test::run_armop("measure --image " + small, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("200x100 pixels"), std::string::npos) << r.err;
  r = test::run_armop("measure", dir);
  EXPECT_EQ(r.exit_code, 2);
}

}  // namespace
}  // namespace armop
