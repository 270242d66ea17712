// armop calibrate on checkerboard views rendered by the synthetic camera (its true intrinsics,
// distortion and pose known): recovers them; refuses too few views and unreadable images with
// exit 1 and no file.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "armop/vision/camera_model.hpp"
#include "armop/vision/synthetic_camera.hpp"
#include "cli_runner.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using test::run_armop;

constexpr int kCols = 9, kRows = 6;
constexpr double kSquare = 0.06;

// A board facing the camera (board x = world x, board y = world -y), centred at `centre`, tilted
// about its own x and y axes [deg].
Eigen::Isometry3d board_pose(const Eigen::Vector3d& centre, double tilt_x, double tilt_y) {
  Eigen::Matrix3d R = Eigen::Vector3d(1, -1, -1).asDiagonal();
  R = R * Eigen::AngleAxisd(tilt_x * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix() *
      Eigen::AngleAxisd(tilt_y * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = centre - R * Eigen::Vector3d(0.5 * (kCols - 1) * kSquare, 0.5 * (kRows - 1) * kSquare, 0);
  return T;
}

// Writes the views (and the plane view) as PNGs; checks that every corner is in the image.
void render_views(const fs::path& dir, int count, const vision::CameraSetup& setup,
                  vision::SyntheticCamera& cam) {
  struct View {
    double x, y, z, tx, ty;
  };
  const View views[] = {
      {0, 0.3, 0.3, 0, 0},        {-0.55, 0.7, 0.5, 20, -25}, {0.55, 0.7, 0.5, 20, 25},
      {-0.55, -0.1, 0.5, -20, -25}, {0.55, -0.1, 0.5, -20, 25}, {0, 0.3, 0.8, 35, 0},
      {0, 0.3, 0.8, -35, 0},      {0.2, 0.4, 0.6, 0, 35},     {-0.2, 0.2, 0.6, 0, -35},
      {-0.6, 0.3, 0.2, 10, 30},   {0.6, 0.3, 0.2, -10, -30},  {0, 0.8, 0.4, 25, 10},
  };
  vision::Frame f;
  for (int i = 0; i < count; ++i) {
    const View& v = views[i];
    const Eigen::Isometry3d T = board_pose(Eigen::Vector3d(v.x, v.y, v.z), v.tx, v.ty);
    for (int j = 0; j < kRows; ++j) {
      for (int k = 0; k < kCols; ++k) {
        const Vec2 px = setup.model.project(T * Eigen::Vector3d(k * kSquare, j * kSquare, 0));
        ASSERT_TRUE(px.x() > 10 && px.y() > 10 && px.x() < 1926 && px.y() < 1206)
            << "view " << i << " corner " << k << "," << j << " at " << px.transpose();
      }
    }
    cam.render_checkerboard(T, kCols, kRows, kSquare, f);
    char name[32];
    std::snprintf(name, sizeof name, "view_%02d.png", i);
    ASSERT_TRUE(cv::imwrite((dir / name).string(), f.bgr));
  }
}

// The board lying in the arm's plane, first inner corner at world (-0.3, 0.8).
void render_plane_view(const fs::path& file, vision::SyntheticCamera& cam) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  T.translation() = Eigen::Vector3d(-0.3, 0.8, 0.0);
  vision::Frame f;
  cam.render_checkerboard(T, kCols, kRows, kSquare, f);
  ASSERT_TRUE(cv::imwrite(file.string(), f.bgr));
}

std::string calibrate_args(const fs::path& dir, const std::string& extra) {
  return "calibrate --images '" + (dir / "view_*.png").string() + "' --board 9x6 --square 0.06 " +
         extra + " --out " + (dir / "camera.yaml").string();
}

TEST(CliCalibrate, SyntheticViewsGiveTheTrueFocalLengthAndPlanePose) {
  const fs::path dir = test::scratch_dir("calibrate_ok");
  const vision::CameraSetup setup;  // the default camera: the truth
  vision::SyntheticCamera cam(setup, RobotParams{}, 21);
  render_views(dir, 12, setup, cam);
  render_plane_view(dir / "plane.png", cam);
  const auto r = run_armop(calibrate_args(dir, "--plane-image " + (dir / "plane.png").string() +
                                                   " --plane-origin -0.3,0.8"),
                           dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("RMS reprojection error"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("view_11.png"), std::string::npos) << r.out;

  const vision::CameraModel got = vision::read_camera_file((dir / "camera.yaml").string());
  const vision::CameraModel& truth = setup.model;
  EXPECT_NEAR(got.intrinsics.fx / truth.intrinsics.fx, 1.0, 0.005);
  EXPECT_NEAR(got.intrinsics.fy / truth.intrinsics.fy, 1.0, 0.005);
  EXPECT_NEAR(got.intrinsics.cx, truth.intrinsics.cx, 3.0);
  EXPECT_NEAR(got.intrinsics.cy, truth.intrinsics.cy, 3.0);
  EXPECT_NEAR(got.intrinsics.distortion[0], truth.intrinsics.distortion[0], 0.02);
  ASSERT_TRUE(got.extrinsics_known);
  const double angle = Eigen::AngleAxisd(got.R * truth.R.transpose()).angle() * 180 / M_PI;
  EXPECT_LT(angle, 0.3) << "deg";
  EXPECT_LT((got.centre() - truth.centre()).norm(), 0.02) << got.centre().transpose();
  // What matters for measuring: points of the arm's plane map back to where they are.
  for (const Eigen::Vector3d& w : {Eigen::Vector3d(0, 0.3, 0), Eigen::Vector3d(0.6, 0.8, 0),
                                  Eigen::Vector3d(-0.7, -0.3, 0)}) {
    const auto back = got.pixel_to_plane(truth.project(w), 0.0);
    ASSERT_TRUE(back);
    EXPECT_LT((*back - w.head<2>()).norm(), 0.002) << w.transpose();
  }
  // OpenCV reads the file with its own reader.
  cv::FileStorage fs((dir / "camera.yaml").string(), cv::FileStorage::READ);
  cv::Mat K;
  fs["camera_matrix"] >> K;
  EXPECT_NEAR(K.at<double>(0, 0), got.intrinsics.fx, 1e-9);
  EXPECT_LT(static_cast<double>(fs["avg_reprojection_error"]), 0.3);
}

TEST(CliCalibrate, TooFewViewsAreRefusedAndNoFileWritten) {
  const fs::path dir = test::scratch_dir("calibrate_few");
  const vision::CameraSetup setup;
  vision::SyntheticCamera cam(setup, RobotParams{}, 22);
  render_views(dir, 3, setup, cam);
  const auto r = run_armop(calibrate_args(dir, ""), dir);
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.err.find("only 3 of 3 images"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("--images"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "camera.yaml"));
  // A blank image among them is named as having no board.
  cv::imwrite((dir / "view_99.png").string(), cv::Mat(1216, 1936, CV_8UC3, cv::Scalar(20, 20, 20)));
  const auto blank = run_armop(calibrate_args(dir, ""), dir);
  EXPECT_EQ(blank.exit_code, 1);
  EXPECT_NE(blank.err.find("view_99.png"), std::string::npos) << blank.err;
  EXPECT_FALSE(fs::exists(dir / "camera.yaml"));
}

TEST(CliCalibrate, UnreadableImagesAndBadFlags) {
  const fs::path dir = test::scratch_dir("calibrate_bad");
  std::ofstream(dir / "view_00.png") << "not an image";
  const auto r = run_armop(calibrate_args(dir, ""), dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("view_00.png"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("cannot read the image"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "camera.yaml"));

  const auto none = run_armop("calibrate --images '" + (dir / "nothing_*.png").string() +
                                  "' --out " + (dir / "camera.yaml").string(),
                              dir);
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_NE(none.err.find("no file matches"), std::string::npos) << none.err;

  const auto board = run_armop("calibrate --images '" + (dir / "view_*.png").string() +
                                   "' --board 9by6 --out " + (dir / "camera.yaml").string(),
                               dir);
  EXPECT_EQ(board.exit_code, 2) << board.err;
  EXPECT_NE(board.err.find("--board"), std::string::npos) << board.err;
  EXPECT_FALSE(fs::exists(dir / "camera.yaml"));
}

}  // namespace
}  // namespace armop
