// CameraModel against OpenCV's own projection and undistortion (independent implementations), the
// round trip pixel -> plane, the default camera's field of view, marker positions, the file format.
#include "armop/vision/camera_model.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <random>

#include "armop/model/kinematics.hpp"
#include "armop/vision/camera_setup.hpp"
#include "armop/vision/plane_rectification.hpp"

namespace armop::vision {
namespace {

cv::Mat camera_matrix(const CameraModel& m) {
  cv::Mat K;
  cv::eigen2cv(m.intrinsics.K(), K);
  return K;
}

cv::Mat distortion(const CameraModel& m) {
  return cv::Mat(std::vector<double>(m.intrinsics.distortion.begin(), m.intrinsics.distortion.end()),
                 true);
}

std::vector<Eigen::Vector3d> workspace_points(int n, double z, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> x(-0.8, 0.8), y(-0.5, 1.1);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) out.emplace_back(x(rng), y(rng), z);
  return out;
}

TEST(CameraModel, ProjectMatchesOpenCvProjectPoints) {
  const CameraModel m = default_camera_model();
  cv::Mat R, rvec, tvec;
  cv::eigen2cv(m.R, R);
  cv::Rodrigues(R, rvec);
  cv::eigen2cv(m.t, tvec);
  for (double z : {0.0, 0.06}) {
    std::vector<cv::Point3d> world;
    for (const auto& p : workspace_points(500, z, 7)) world.emplace_back(p.x(), p.y(), p.z());
    std::vector<cv::Point2d> px;
    cv::projectPoints(world, rvec, tvec, camera_matrix(m), distortion(m), px);
    for (std::size_t i = 0; i < world.size(); ++i) {
      const Vec2 ours = m.project(Eigen::Vector3d(world[i].x, world[i].y, world[i].z));
      EXPECT_NEAR(ours.x(), px[i].x, 1e-9);
      EXPECT_NEAR(ours.y(), px[i].y, 1e-9);
    }
  }
}

TEST(CameraModel, PixelToPlaneInvertsProject) {
  const CameraModel m = default_camera_model();
  for (double z : {0.0, 0.06, -0.03}) {
    for (const auto& p : workspace_points(2000, z, 11)) {
      const auto back = m.pixel_to_plane(m.project(p), z);
      ASSERT_TRUE(back);
      EXPECT_LT((*back - p.head<2>()).norm(), 1e-9) << p.transpose();
    }
  }
  // A plane behind the camera has no intersection.
  EXPECT_FALSE(m.pixel_to_plane(Vec2(968, 608), 5.0));
}

// Independent path: OpenCV undistorts the projected pixel, the homography maps it to the plane.
TEST(CameraModel, PlaneHomographyOfOpenCvUndistortedPixelsGivesTheWorldPoint) {
  const CameraModel m = default_camera_model();
  for (double z : {0.0, 0.06}) {
    const Eigen::Matrix3d H = m.plane_homography(z);
    const auto world = workspace_points(500, z, 13);
    std::vector<cv::Point2d> distorted, ideal;
    for (const auto& p : world) {
      const Vec2 px = m.project(p);
      distorted.emplace_back(px.x(), px.y());
    }
    const cv::Mat K = camera_matrix(m);
    cv::undistortPoints(distorted, ideal, K, distortion(m), cv::noArray(), K,
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-14));
    for (std::size_t i = 0; i < world.size(); ++i) {
      const Eigen::Vector3d w = H * Eigen::Vector3d(ideal[i].x, ideal[i].y, 1.0);
      EXPECT_GT(w.z(), 0.0);
      EXPECT_LT((w.head<2>() / w.z() - world[i].head<2>()).norm(), 1e-6) << world[i].transpose();
      // And our own undistortion agrees with OpenCV's.
      const Vec2 ours = m.undistort_pixel(Vec2(distorted[i].x, distorted[i].y));
      EXPECT_NEAR(ours.x(), ideal[i].x, 1e-6);
      EXPECT_NEAR(ours.y(), ideal[i].y, 1e-6);
    }
  }
}

TEST(CameraModel, DefaultCameraSeesEveryMarkerOverTheWholeWorkspace) {
  const CameraModel m = default_camera_model();
  EXPECT_EQ(m.intrinsics.width, 1936);
  EXPECT_EQ(m.intrinsics.height, 1216);
  EXPECT_NEAR(m.centre().z(), 2.0, 1e-12);
  const RobotParams p;
  const MarkerLayout layout;
  double min_margin = 1e9;
  for (double a = p.q_min[0]; a <= p.q_max[0]; a += 0.05) {
    for (double b = p.q_min[1]; b <= p.q_max[1]; b += 0.05) {
      for (const auto& c : marker_positions(p, layout, Vec2(a, b))) {
        // The marker's rim, 8 points around it.
        for (int k = 0; k < 8; ++k) {
          const double phi = k * 3.14159265358979 / 4;
          const Eigen::Vector3d rim =
              c + 0.5 * layout.diameter * Eigen::Vector3d(std::cos(phi), std::sin(phi), 0);
          const Vec2 px = m.project(rim);
          min_margin = std::min({min_margin, px.x(), px.y(), m.intrinsics.width - 1 - px.x(),
                                 m.intrinsics.height - 1 - px.y()});
        }
      }
    }
  }
  EXPECT_GT(min_margin, 20.0) << "closest marker rim to the image border [px]";
}

// A bright dot drawn at a distorted pixel lands, after undistort_image, where undistort_pixel
// (our own inverse, checked against OpenCV above) puts it.
TEST(CameraModel, UndistortImageMovesPixelsWhereUndistortPixelSays) {
  const CameraModel m = default_camera_model();
  const int w = m.intrinsics.width, h = m.intrinsics.height;
  for (const Vec2& px : {Vec2(120.0, 100.0), Vec2(1800.0, 1100.0), Vec2(968.0, 608.0)}) {
    RgbaImage img{w, h, std::vector<std::uint8_t>(4 * static_cast<std::size_t>(w) * h, 0)};
    for (int y = -2; y <= 2; ++y) {
      for (int x = -2; x <= 2; ++x) {
        const std::size_t at = static_cast<std::size_t>((static_cast<int>(px.y()) + y) * w +
                                                        static_cast<int>(px.x()) + x);
        std::uint8_t* p = img.rgba.data() + 4 * at;
        p[0] = p[1] = p[2] = p[3] = 255;
      }
    }
    const RgbaImage out = undistort_image(img, m.intrinsics);
    double sx = 0, sy = 0, sw = 0;
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const double v = out.pixel(x, y)[0];
        sx += v * x;
        sy += v * y;
        sw += v;
      }
    }
    ASSERT_GT(sw, 0);
    EXPECT_LT((Vec2(sx / sw, sy / sw) - m.undistort_pixel(px)).norm(), 0.3) << px.transpose();
  }
  RgbaImage small{64, 48, std::vector<std::uint8_t>(64 * 48 * 4, 0)};
  EXPECT_THROW((void)undistort_image(small, m.intrinsics), ImageError);
}

TEST(MarkerPositions, ZeroOffsetsAreTheJointCentresOnTheMarkerPlane) {
  const RobotParams p;
  MarkerLayout layout;
  const Vec2 q(0.3, -0.7);
  const JointPoints j = joint_points(p, q);
  const auto m = marker_positions(p, layout, q);
  EXPECT_LT((m[0].head<2>() - j.shoulder).norm(), 1e-15);
  EXPECT_LT((m[1].head<2>() - j.elbow).norm(), 1e-15);
  EXPECT_LT((m[2].head<2>() - j.tool).norm(), 1e-15);
  for (const auto& c : m) EXPECT_EQ(c.z(), layout.plane_offset);
}

TEST(MarkerPositions, OffsetsAlongAndAcrossTheLinkByHand) {
  const RobotParams p;
  MarkerLayout layout;
  layout.offsets = {Vec2(0.05, 0.0), Vec2(0.0, 0.02), Vec2(-0.03, 0.01)};
  // Link 1 upright (along +y, left = -x); link 2 along +x (alpha + beta = -90 deg, left = +y).
  const Vec2 q(0.0, -M_PI / 2);
  const auto m = marker_positions(p, layout, q);
  EXPECT_LT((m[0].head<2>() - Vec2(0.0, p.l0 + 0.05)).norm(), 1e-12);
  EXPECT_LT((m[1].head<2>() - Vec2(0.0, p.l0 + p.l1 + 0.02)).norm(), 1e-12);
  EXPECT_LT((m[2].head<2>() - Vec2(p.l2 - 0.03, p.l0 + p.l1 + 0.01)).norm(), 1e-12);
}

TEST(CameraFile, WriteThenReadGivesTheSameModel) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "armop_camera_file";
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "camera.yaml").string();
  CameraModel m = default_camera_model();
  CalibrationReport report;
  report.rms = 0.12;
  report.views = {"a.png", "b.png"};
  report.per_view_rms = {0.1, 0.14};
  write_camera_file(path, m, report);
  const CameraModel back = read_camera_file(path);
  EXPECT_EQ(back.intrinsics.width, 1936);
  EXPECT_DOUBLE_EQ(back.intrinsics.fx, m.intrinsics.fx);
  EXPECT_DOUBLE_EQ(back.intrinsics.cy, m.intrinsics.cy);
  for (std::size_t i = 0; i < 5; ++i) {
    EXPECT_DOUBLE_EQ(back.intrinsics.distortion[i], m.intrinsics.distortion[i]);
  }
  EXPECT_TRUE(back.extrinsics_known);
  EXPECT_LT((back.R - m.R).norm(), 1e-15);
  EXPECT_LT((back.t - m.t).norm(), 1e-15);
  // OpenCV reads the same file with its own keys.
  cv::FileStorage fs(path, cv::FileStorage::READ);
  cv::Mat K;
  fs["camera_matrix"] >> K;
  EXPECT_DOUBLE_EQ(K.at<double>(0, 0), m.intrinsics.fx);
  EXPECT_DOUBLE_EQ(static_cast<double>(fs["avg_reprojection_error"]), 0.12);
}

TEST(CameraFile, MissingKeyNamesFileAndKey) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "armop_camera_file";
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "broken.yaml").string();
  std::ofstream(path) << "%YAML:1.0\n---\nimage_width: 1936\nimage_height: 1216\n";
  try {
    (void)read_camera_file(path);
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("camera_matrix"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)read_camera_file((dir / "none.yaml").string()), ConfigError);
}

}  // namespace
}  // namespace armop::vision
