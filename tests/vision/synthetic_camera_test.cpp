// The synthetic camera's image against the camera model: orange blobs where CameraModel::project
// puts the markers (found by a plain OpenCV HSV threshold, not by the project's detector), motion
// blur, occlusion, determinism, and checkerboards OpenCV's own corner finder locates.
#include "armop/vision/synthetic_camera.hpp"

#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "armop/model/kinematics.hpp"

namespace armop::vision {
namespace {

struct Blob {
  Vec2 centre;
  double area;
  cv::Rect box;
};

// Orange in OpenCV's HSV (hue 0..180): hue 5..25, saturated, bright.
std::vector<Blob> orange_blobs(const cv::Mat& bgr) {
  cv::Mat hsv, mask, labels, stats, centroids;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  cv::inRange(hsv, cv::Scalar(5, 120, 100), cv::Scalar(25, 255, 255), mask);
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids);
  std::vector<Blob> out;
  for (int i = 1; i < n; ++i) {
    if (stats.at<int>(i, cv::CC_STAT_AREA) < 30) continue;
    out.push_back({Vec2(centroids.at<double>(i, 0), centroids.at<double>(i, 1)),
                   static_cast<double>(stats.at<int>(i, cv::CC_STAT_AREA)),
                   cv::Rect(stats.at<int>(i, 0), stats.at<int>(i, 1), stats.at<int>(i, 2),
                            stats.at<int>(i, 3))});
  }
  return out;
}

const Blob* nearest(const std::vector<Blob>& blobs, const Vec2& p) {
  const Blob* best = nullptr;
  for (const Blob& b : blobs) {
    if (!best || (b.centre - p).norm() < (best->centre - p).norm()) best = &b;
  }
  return best;
}

TEST(SyntheticCamera, MarkersAppearWhereTheCameraModelProjectsThem) {
  const CameraSetup setup;
  const RobotParams p;
  SyntheticCamera cam(setup, p, 3);
  Frame f;
  for (const Vec2& q : {Vec2(0.3, 0.9), Vec2(-1.2, -0.4), Vec2(2.5, 2.0), Vec2(-2.9, 2.7)}) {
    cam.render(q, q, 1.0, f);
    ASSERT_EQ(f.bgr.cols, 1936);
    ASSERT_EQ(f.bgr.rows, 1216);
    ASSERT_EQ(f.bgr.type(), CV_8UC3);
    EXPECT_EQ(f.t, 1.0);
    const auto blobs = orange_blobs(f.bgr);
    ASSERT_EQ(blobs.size(), 3u) << q.transpose();
    const auto markers = marker_positions(p, setup.markers, q);
    for (const auto& m : markers) {
      const Vec2 px = setup.model.project(m);
      const Blob* b = nearest(blobs, px);
      // A 4 cm disc at ~1.94 m: ~28 px across; the projected centre is its centroid to << 1 px.
      EXPECT_LT((b->centre - px).norm(), 0.3) << q.transpose();
      EXPECT_NEAR(b->area, M_PI * 14.2 * 14.2, 120.0);
    }
  }
}

TEST(SyntheticCamera, DarkBackgroundGreyLinksNoisyAndDeterministic) {
  const CameraSetup setup;
  const RobotParams p;
  SyntheticCamera a(setup, p, 5), b(setup, p, 5);
  Frame fa, fb, fa2;
  const Vec2 q(0.4, 0.6);
  a.render(q, q, 0.0, fa);
  b.render(q, q, 0.0, fb);
  EXPECT_EQ(cv::norm(fa.bgr, fb.bgr, cv::NORM_INF), 0.0) << "same seed, same frame";
  a.render(q, q, 0.0, fa2);
  EXPECT_GT(cv::norm(fa.bgr, fa2.bgr, cv::NORM_L1), 1e5) << "the noise changes between frames";
  EXPECT_EQ(fa2.index, fa.index + 1);
  // Background corner: dark.
  const cv::Scalar corner = cv::mean(fa.bgr(cv::Rect(0, 0, 100, 100)));
  EXPECT_LT(corner[1], 30.0);
  // The noise: std of a flat background patch about noise_std.
  cv::Mat patch;
  fa.bgr(cv::Rect(1700, 1000, 100, 100)).convertTo(patch, CV_32F);
  cv::Scalar mean, std;
  cv::meanStdDev(patch.reshape(1), mean, std);
  EXPECT_NEAR(std[0], setup.synthetic.noise_std, 0.6);
  // Middle of link 1: grey (equal channels, brighter than the background).
  const auto j = joint_points(p, q);
  const Vec2 mid = setup.model.project(Eigen::Vector3d(0.5 * (j.shoulder.x() + j.elbow.x()),
                                                       0.5 * (j.shoulder.y() + j.elbow.y()), 0.045));
  const cv::Scalar link = cv::mean(fa.bgr(cv::Rect(cvRound(mid.x()) - 3, cvRound(mid.y()) - 3, 7, 7)));
  EXPECT_GT(link[1], 100.0);
  EXPECT_NEAR(link[0], link[2], 8.0);
}

TEST(SyntheticCamera, MotionBlurSmearsTheToolMarkerAlongItsPath) {
  const CameraSetup setup;
  const RobotParams p;
  SyntheticCamera cam(setup, p, 7);
  Frame still, moving;
  const Vec2 q0(0.0, 0.5), q1(0.05, 0.5);  // the tool marker travels ~0.035 m ~ 25 px
  const Vec2 qm = 0.5 * (q0 + q1);
  cam.render(qm, qm, 0.0, still);
  cam.render(q0, q1, 0.0, moving);
  const auto tool = [&](const Vec2& q) { return setup.model.project(marker_positions(p, setup.markers, q)[2]); };
  const auto sharp_blobs = orange_blobs(still.bgr);
  const auto blurred = orange_blobs(moving.bgr);
  const Blob* s = nearest(sharp_blobs, tool(qm));
  const Blob* m = nearest(blurred, tool(qm));
  ASSERT_TRUE(s && m);
  const double travel = (tool(q1) - tool(q0)).norm();
  EXPECT_GT(travel, 15.0);
  // Thresholding keeps the part covered for a good share of the exposure: longer than the still
  // disc by a good part of the travel, and narrower than no blur would give in area per length.
  EXPECT_GT(std::max(m->box.width, m->box.height), std::max(s->box.width, s->box.height) + 0.25 * travel);
  // The smear is centred on the middle of the exposure (joint-space interpolation: ~0.5 px).
  EXPECT_LT((m->centre - tool(qm)).norm(), 1.0);
  // Without blur, the frame shows the middle pose sharply.
  CameraSetup sharp = setup;
  sharp.synthetic.motion_blur = false;
  SyntheticCamera cam2(sharp, p, 7);
  cam2.render(q0, q1, 0.0, moving);
  const auto unblurred = orange_blobs(moving.bgr);
  const Blob* n = nearest(unblurred, tool(qm));
  EXPECT_LT((n->centre - s->centre).norm(), 0.05);
}

TEST(SyntheticCamera, OcclusionHidesAMarkerInItsTimeWindow) {
  CameraSetup setup;
  Occlusion o;
  o.marker = 1;
  o.from = 1.0;
  o.to = 2.0;
  setup.synthetic.occlusion = o;
  const RobotParams p;
  SyntheticCamera cam(setup, p, 9);
  Frame f;
  const Vec2 q(0.7, -0.9);
  cam.render(q, q, 0.5, f);
  EXPECT_EQ(orange_blobs(f.bgr).size(), 3u);
  cam.render(q, q, 1.5, f);
  const auto blobs = orange_blobs(f.bgr);
  ASSERT_EQ(blobs.size(), 2u);
  const Vec2 elbow = setup.model.project(marker_positions(p, setup.markers, q)[1]);
  EXPECT_GT((nearest(blobs, elbow)->centre - elbow).norm(), 50.0);
  // A rectangle over the tool marker.
  const Vec2 tool = setup.model.project(marker_positions(p, setup.markers, q)[2]);
  Occlusion r;
  r.rect = Eigen::AlignedBox2d(tool - Vec2(30, 30), tool + Vec2(30, 30));
  cam.set_occlusion(r);
  cam.render(q, q, 1.5, f);
  EXPECT_EQ(orange_blobs(f.bgr).size(), 2u);
}

TEST(SyntheticCamera, CheckerboardCornersWhereTheModelProjectsThem) {
  const CameraSetup setup;
  const RobotParams p;
  SyntheticCamera cam(setup, p, 11);
  const int cols = 9, rows = 6;
  const double square = 0.04;
  // Board in the arm's plane seen face-on: board x = world x, board y = world -y, z into it.
  Eigen::Isometry3d board = Eigen::Isometry3d::Identity();
  board.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  board.translation() = Eigen::Vector3d(-0.2, 0.55, 0.0);
  board = board * Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY());
  Frame f;
  cam.render_checkerboard(board, cols, rows, square, f);
  cv::Mat grey;
  cv::cvtColor(f.bgr, grey, cv::COLOR_BGR2GRAY);
  // OpenCV's corner finder is slow on full-resolution noisy frames: find at half size, refine at
  // full size (what armop calibrate does).
  cv::Mat half;
  cv::resize(grey, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  std::vector<cv::Point2f> corners;
  ASSERT_TRUE(cv::findChessboardCorners(half, cv::Size(cols, rows), corners));
  for (cv::Point2f& c : corners) c = 2.0f * c + cv::Point2f(0.5f, 0.5f);
  cv::cornerSubPix(grey, corners, cv::Size(7, 7), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 50, 1e-4));
  double worst = 0;
  Vec2 bias = Vec2::Zero();
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < cols; ++i) {
      const Vec2 px = setup.model.project(board * Eigen::Vector3d(i * square, j * square, 0));
      // OpenCV may start from either end of the board.
      const cv::Point2f a = corners[static_cast<std::size_t>(j * cols + i)];
      const cv::Point2f b = corners[corners.size() - 1 - static_cast<std::size_t>(j * cols + i)];
      const Vec2 ea = Vec2(a.x, a.y) - px, eb = Vec2(b.x, b.y) - px;
      worst = std::max(worst, std::min(ea.norm(), eb.norm()));
      bias += ea.norm() < eb.norm() ? ea : eb;
    }
  }
  EXPECT_LT(worst, 0.12) << "px; mean error " << (bias / (cols * rows)).transpose();
  // Seen from behind, the board shows nothing.
  Eigen::Isometry3d back = board * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX());
  cam.render_checkerboard(back, cols, rows, square, f);
  cv::cvtColor(f.bgr, grey, cv::COLOR_BGR2GRAY);
  cv::resize(grey, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  EXPECT_FALSE(cv::findChessboardCorners(half, cv::Size(cols, rows), corners,
                                         cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_FAST_CHECK));
}

}  // namespace
}  // namespace armop::vision
