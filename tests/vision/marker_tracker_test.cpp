// Measuring the arm: pose from pixels (round trip and an independent closed form), detection and
// tracking on images drawn here with cv::circle (exact sub-pixel centres known) and on the
// synthetic camera's renderings (noise, blur, distortion), lost and ambiguous markers.
#include "armop/vision/marker_tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "alloc_guard.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/vision/synthetic_camera.hpp"

namespace armop::vision {
namespace {

constexpr double kDeg = RobotParams::kPi / 180.0;

std::array<Vec2, 3> true_pixels(const CameraSetup& s, const RobotParams& p, const Vec2& q) {
  const auto c = marker_positions(p, s.markers, q);
  return {s.model.project(c[0]), s.model.project(c[1]), s.model.project(c[2])};
}

// Independent of eq. 32: beta from the law of cosines on the shoulder-tool distance, its sign from
// the turn of the chain, alpha from the elbow's direction (x = -l sin alpha).
Vec2 angles_by_law_of_cosines(const RobotParams& p, const Vec2& shoulder, const Vec2& elbow,
                              const Vec2& tool) {
  const double d2 = (tool - shoulder).squaredNorm();
  const double c = std::clamp((d2 - p.l1 * p.l1 - p.l2 * p.l2) / (2 * p.l1 * p.l2), -1.0, 1.0);
  const Vec2 a = elbow - shoulder, b = tool - elbow;
  const double cross = a.x() * b.y() - a.y() * b.x();  // > 0: link 2 turns counter-clockwise
  // x = -l sin(angle), y = l cos(angle): angles grow counter-clockwise in the x-right y-up plane,
  // so a counter-clockwise turn of link 2 is a positive beta.
  const double beta = cross >= 0 ? std::acos(c) : -std::acos(c);
  const double alpha = std::atan2(-a.x(), a.y());
  return Vec2(alpha, beta);
}

Vec2 random_q(std::mt19937& rng, const RobotParams& p, double margin = 0.0) {
  std::uniform_real_distribution<double> a(p.q_min[0] + margin, p.q_max[0] - margin),
      b(p.q_min[1] + margin, p.q_max[1] - margin);
  return Vec2(a(rng), b(rng));
}

TEST(PoseFromPixels, RoundTripForwardKinematicsToPixelsToAnglesAgainstLawOfCosines) {
  const RobotParams p;
  const CameraSetup s;
  std::mt19937 rng(11);
  for (int i = 0; i < 500; ++i) {
    const Vec2 q = random_q(rng, p);
    VisionMeasurement m;
    ASSERT_EQ(pose_from_pixels(true_pixels(s, p, q), s, p, PoseChecks{}, m), MeasureStatus::Ok)
        << m.reason << " at " << q.transpose() / kDeg;
    EXPECT_LT((m.q - q).norm(), 1e-9) << q.transpose() / kDeg;
    const Vec2 independent = angles_by_law_of_cosines(p, m.plane_points[0], m.plane_points[1],
                                                      m.plane_points[2]);
    EXPECT_LT((independent - q).norm(), 1e-7) << q.transpose() / kDeg;
    EXPECT_LT(m.residual, 1e-9);
  }
}

TEST(PoseFromPixels, MarkerOffsetsAreFittedByGaussNewton) {
  const RobotParams p;
  CameraSetup s;
  s.markers.offsets = {Vec2(0.03, 0.04), Vec2(-0.05, -0.045), Vec2(-0.06, 0.05)};
  std::mt19937 rng(12);
  for (int i = 0; i < 300; ++i) {
    const Vec2 q = random_q(rng, p);
    VisionMeasurement m;
    ASSERT_EQ(pose_from_pixels(true_pixels(s, p, q), s, p, PoseChecks{}, m), MeasureStatus::Ok)
        << m.reason << " at " << q.transpose() / kDeg;
    EXPECT_LT((m.q - q).norm(), 1e-9) << q.transpose() / kDeg;
    const JointPoints j = joint_points(p, q);
    EXPECT_LT((m.plane_points[1] - j.elbow).norm(), 1e-9);
    EXPECT_LT((m.plane_points[2] - j.tool).norm(), 1e-9);
  }
}

TEST(PoseFromPixels, AMarkerOffItsLinkIsRefusedNotMeasured) {
  const RobotParams p;
  const CameraSetup s;
  const Vec2 q(20 * kDeg, 40 * kDeg);
  auto px = true_pixels(s, p, q);
  px[2] += Vec2(12.0, 9.0);  // ~1 cm off along and across link 2
  VisionMeasurement m;
  EXPECT_EQ(pose_from_pixels(px, s, p, PoseChecks{}, m), MeasureStatus::MarkerLost);
  EXPECT_STRNE(m.reason, "");
  px = true_pixels(s, p, q);
  px[0] += Vec2(30.0, 0.0);  // the shoulder marker 2 cm away from the shoulder
  EXPECT_EQ(pose_from_pixels(px, s, p, PoseChecks{}, m), MeasureStatus::MarkerLost);
}

// A frame drawn here: dark background, grey links, orange discs at the exact projected centres
// (cv::circle with 1/16 px precision), sensor noise.
Frame drawn_frame(const CameraSetup& s, const RobotParams& p, const Vec2& q, std::uint64_t seed,
                  int hide_marker = -1) {
  Frame f;
  f.bgr = cv::Mat(s.model.intrinsics.height, s.model.intrinsics.width, CV_8UC3, cv::Scalar(25, 25, 25));
  const JointPoints j = joint_points(p, q);
  auto pix = [&](const Vec2& w, double z) { return s.model.project(Eigen::Vector3d(w.x(), w.y(), z)); };
  auto fixed = [](const Vec2& v) { return cv::Point(cvRound(v.x() * 16), cvRound(v.y() * 16)); };
  cv::line(f.bgr, fixed(pix(j.base, 0)), fixed(pix(j.shoulder, 0)), cv::Scalar(90, 90, 90), 40, cv::LINE_AA, 4);
  cv::line(f.bgr, fixed(pix(j.shoulder, 0)), fixed(pix(j.elbow, 0)), cv::Scalar(140, 140, 140), 50, cv::LINE_AA, 4);
  cv::line(f.bgr, fixed(pix(j.elbow, 0)), fixed(pix(j.tool, 0)), cv::Scalar(120, 120, 120), 40, cv::LINE_AA, 4);
  const auto px = true_pixels(s, p, q);
  const double r = 0.02 * s.model.intrinsics.fx / 1.94;
  for (int i = 0; i < 3; ++i) {
    if (i == hide_marker) continue;
    cv::circle(f.bgr, fixed(px[i]), cvRound(r * 16), cv::Scalar(20, 120, 240), cv::FILLED, cv::LINE_AA, 4);
  }
  cv::Mat noise(f.bgr.size(), CV_16SC3);
  cv::theRNG().state = seed;
  cv::randn(noise, 0, 2.0);
  cv::Mat sum;
  f.bgr.convertTo(sum, CV_16SC3);
  sum += noise;
  sum.convertTo(f.bgr, CV_8UC3);
  f.t = 0.01 * static_cast<double>(seed);
  f.exposure = 0.002;
  return f;
}

TEST(MarkerTracker, DrawnDiscsGiveThePoseWithSubPixelCentroids) {
  const RobotParams p;
  const CameraSetup s;
  MarkerTracker tracker(s, p);
  std::mt19937 rng(21);
  double worst_px = 0;
  for (int i = 0; i < 16; ++i) {
    const Vec2 q = random_q(rng, p, 5 * kDeg);
    tracker.reset();
    const Vec2 hint = q + Vec2(0.5, -0.5) * kDeg;  // an encoder-like prediction decides ambiguity
    const VisionMeasurement& m = tracker.measure(drawn_frame(s, p, q, 100 + i), &hint);
    ASSERT_TRUE(m.ok()) << m.reason << " at " << q.transpose() / kDeg;
    const auto px = true_pixels(s, p, q);
    for (int k = 0; k < 3; ++k) worst_px = std::max(worst_px, (m.pixels[k] - px[k]).norm());
    EXPECT_LT(std::abs(m.q[0] - q[0]), 0.05 * kDeg) << q.transpose() / kDeg;
    EXPECT_LT(std::abs(m.q[1] - q[1]), 0.1 * kDeg) << q.transpose() / kDeg;
  }
  EXPECT_LT(worst_px, 0.15);
}

TEST(MarkerTracker, AHiddenMarkerIsLostNotAWrongAngle) {
  const RobotParams p;
  const CameraSetup s;
  for (int hide = 0; hide < 3; ++hide) {
    MarkerTracker tracker(s, p);
    const Vec2 q(30 * kDeg, -50 * kDeg);
    ASSERT_TRUE(tracker.measure(drawn_frame(s, p, q, 1), nullptr).ok());
    const Vec2 q2 = q + Vec2(0.3, 0.3) * kDeg;
    const VisionMeasurement& m = tracker.measure(drawn_frame(s, p, q2, 2, hide), &q2);
    EXPECT_EQ(m.status, MeasureStatus::MarkerLost) << "hidden marker " << hide + 1;
    EXPECT_STRNE(m.reason, "");
  }
}

TEST(MarkerTracker, TrackingEqualsFullSearchOnTheSameFrame) {
  const RobotParams p;
  const CameraSetup s;
  std::mt19937 rng(31);
  for (int i = 0; i < 10; ++i) {
    Vec2 q = random_q(rng, p, 10 * kDeg);
    // Away from the poses where the swapped elbow and tool markers fit too (see below): the full
    // search runs without a prediction.
    while (std::abs(std::cos(q[1]) + p.l2 / (2 * p.l1)) < 0.1) q = random_q(rng, p, 10 * kDeg);
    const Frame f = drawn_frame(s, p, q, 200 + i);
    MarkerTracker full(s, p), tracking(s, p);
    const Vec2 hint = q + Vec2(0.4, 0.4) * kDeg;
    const VisionMeasurement a = full.measure(f, nullptr);
    ASSERT_TRUE(a.ok()) << a.reason;
    ASSERT_FALSE(a.tracked);
    ASSERT_TRUE(tracking.measure(f, &hint).ok());
    const VisionMeasurement& b = tracking.measure(f, &hint);  // second call: tracks
    ASSERT_TRUE(b.ok()) << b.reason;
    ASSERT_TRUE(b.tracked);
    for (int k = 0; k < 3; ++k) EXPECT_LT((a.pixels[k] - b.pixels[k]).norm(), 1e-9);
    EXPECT_LT((a.q - b.q).norm(), 1e-12);
  }
}

TEST(MarkerTracker, SwappedElbowAndToolFitWithoutPredictionAreAmbiguous) {
  const RobotParams p;
  const CameraSetup s;
  // |tool - shoulder| = l1 at cos beta = -l2 / (2 l1): markers 2 and 3 swapped fit another arm.
  const double beta = std::acos(-p.l2 / (2 * p.l1));
  const Vec2 q(10 * kDeg, beta);
  MarkerTracker tracker(s, p);
  const VisionMeasurement& m = tracker.measure(drawn_frame(s, p, q, 7), nullptr);
  EXPECT_EQ(m.status, MeasureStatus::Ambiguous) << m.reason;
  tracker.reset();
  const Vec2 hint = q + Vec2(1.0, 1.0) * kDeg;
  const VisionMeasurement& n = tracker.measure(drawn_frame(s, p, q, 7), &hint);
  ASSERT_TRUE(n.ok()) << n.reason;
  EXPECT_LT((n.q - q).norm(), 0.1 * kDeg);
}

TEST(MarkerTracker, MeasuringAllocatesNothingAfterTheFirstFrame) {
  const RobotParams p;
  const CameraSetup s;
  MarkerTracker tracker(s, p);
  const Vec2 q(-40 * kDeg, 70 * kDeg);
  const Frame f = drawn_frame(s, p, q, 3);
  Frame g = drawn_frame(s, p, q + Vec2(0.5, 0.5) * kDeg, 4);
  ASSERT_TRUE(tracker.measure(f, nullptr).ok());
  test::AllocationCounter counter;
  tracker.reset();
  const bool full_ok = tracker.measure(f, nullptr).ok();  // full search
  const bool track_ok = tracker.measure(g, nullptr).ok();  // tracking
  EXPECT_EQ(counter.allocations(), 0u);
  EXPECT_TRUE(full_ok);
  EXPECT_TRUE(track_ok);
}

}  // namespace
}  // namespace armop::vision
