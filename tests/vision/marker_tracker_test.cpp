// Measuring the arm: pose from pixels (round trip and an independent closed form), detection and
// tracking on images drawn here with cv::circle (exact sub-pixel centres known) and on the
// synthetic camera's renderings (noise, blur, distortion), lost and ambiguous markers.
#include "armop/vision/marker_tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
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
  const auto centres = marker_positions(p, s.markers, q);
  for (int i = 0; i < 3; ++i) {
    if (i == hide_marker) continue;
    // The disc's radius in the image there (perspective and distortion): the mean over its rim.
    double r = 0;
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d rim = centres[i] + 0.02 * Eigen::Vector3d(std::cos(k * 0.785), std::sin(k * 0.785), 0);
      r += (s.model.project(rim) - px[i]).norm() / 8;
    }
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
  for (int i = 0; i < 10; ++i) {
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
  for (int i = 0; i < 5; ++i) {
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


// --- On the synthetic camera's renderings: distortion, noise, exposure variation, motion blur ---

// The arm at q moving at qd, exposed for `exposure` around t.
Frame rendered(SyntheticCamera& cam, const Vec2& q, const Vec2& qd, double t, double exposure) {
  Frame f;
  cam.render(q - 0.5 * exposure * qd, q + 0.5 * exposure * qd, t, f);
  return f;
}

TEST(MarkerTrackerSynthetic, SeededRandomPosesOverTheWorkspaceWithNoiseAndBlurAreAccurate) {
  const RobotParams p;
  const CameraSetup s;
  SyntheticCamera cam(s, p, 42);
  MarkerTracker tracker(s, p);
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> rate(-1.0, 1.0), hint(-1.0, 1.0);
  double worst_a = 0, worst_b = 0, sum_a = 0, sum_b = 0, area_min = 9, area_max = 0;
  const int n = 150;
  for (int i = 0; i < n; ++i) {
    const Vec2 q = random_q(rng, p);
    const Vec2 qd(rate(rng) * p.qd_max[0], rate(rng) * p.qd_max[1]);
    // Full search each frame (reset), with an encoder-like prediction (within 1 deg) that only
    // decides between identities that fit equally.
    tracker.reset();
    const Vec2 predicted = q + Vec2(hint(rng), hint(rng)) * kDeg;
    const VisionMeasurement& m = tracker.measure(rendered(cam, q, qd, 0.01 * i, 0.002), &predicted);
    ASSERT_TRUE(m.ok()) << m.reason << " at " << q.transpose() / kDeg << " deg, qd "
                        << qd.transpose() << " rad/s";
    const double da = std::abs(m.q[0] - q[0]) / kDeg, db = std::abs(m.q[1] - q[1]) / kDeg;
    EXPECT_LE(da, 0.1) << q.transpose() / kDeg;
    EXPECT_LE(db, 0.2) << q.transpose() / kDeg;
    ASSERT_FALSE(m.tracked);
    for (int k = 0; k < 3; ++k) {
      area_min = std::min(area_min, m.visible_area[k]);
      area_max = std::max(area_max, m.visible_area[k]);
    }
    worst_a = std::max(worst_a, da);
    worst_b = std::max(worst_b, db);
    sum_a += da * da;
    sum_b += db * db;
  }
  std::printf("synthetic accuracy over %d poses: |dalpha| max %.4f rms %.4f deg, |dbeta| max %.4f "
              "rms %.4f deg\n",
              n, worst_a, std::sqrt(sum_a / n), worst_b, std::sqrt(sum_b / n));
  std::printf("visible area over projected disc: %.4f .. %.4f\n", area_min, area_max);
}

TEST(MarkerTrackerSynthetic, AnOccludedMarkerIsLostNotAWrongAngle) {
  const RobotParams p;
  const CameraSetup s;
  SyntheticCamera cam(s, p, 7);
  const Vec2 q(25 * kDeg, -70 * kDeg), qd(0.5, -0.5);
  for (int hide = 0; hide < 3; ++hide) {
    MarkerTracker tracker(s, p);
    cam.set_occlusion(std::nullopt);
    ASSERT_TRUE(tracker.measure(rendered(cam, q, qd, 0.0, 0.002), &q).ok());
    Occlusion o;
    o.marker = hide;
    cam.set_occlusion(o);
    const Vec2 q2 = q + qd * 0.006;
    const VisionMeasurement& tracked = tracker.measure(rendered(cam, q2, qd, 0.006, 0.002), &q2);
    EXPECT_EQ(tracked.status, MeasureStatus::MarkerLost) << "marker " << hide + 1;
    tracker.reset();
    const VisionMeasurement& full = tracker.measure(rendered(cam, q2, qd, 0.012, 0.002), nullptr);
    EXPECT_EQ(full.status, MeasureStatus::MarkerLost) << "marker " << hide + 1;
    EXPECT_STRNE(full.reason, "");
  }
}

TEST(MarkerTrackerSynthetic, TrackingAFastMotionEqualsFullSearchFrameByFrame) {
  const RobotParams p;
  const CameraSetup s;
  SyntheticCamera cam(s, p, 9);
  MarkerTracker tracking(s, p), full(s, p);
  const Vec2 qd(1.5, -2.0);  // rad/s, near the joints' limits
  int tracked = 0;
  for (int k = 0; k < 30; ++k) {
    const double t = k / 166.0;
    const Vec2 q = Vec2(-30 * kDeg, 40 * kDeg) + qd * t;
    const Frame f = rendered(cam, q, qd, t, 0.002);
    const VisionMeasurement a = tracking.measure(f, nullptr);  // follows its own last frames
    full.reset();
    const VisionMeasurement& b = full.measure(f, nullptr);
    ASSERT_TRUE(a.ok()) << a.reason << " frame " << k;
    ASSERT_TRUE(b.ok()) << b.reason << " frame " << k;
    tracked += a.tracked;
    for (int i = 0; i < 3; ++i) EXPECT_LT((a.pixels[i] - b.pixels[i]).norm(), 1e-9) << k;
    EXPECT_LT((a.q - b.q).norm(), 1e-12);
  }
  EXPECT_EQ(tracked, 29);  // all but the first frame
}

// A marker partly covered (a cable, a hand) while tracking: either refused or still accurate,
// never a wrong angle. The dark rectangle covers a growing part of marker 3 from its right.
TEST(MarkerTrackerSynthetic, APartlyCoveredMarkerIsRefusedOrStillAccurate) {
  const RobotParams p;
  const CameraSetup s;
  SyntheticCamera cam(s, p, 8);
  const Vec2 q(-35 * kDeg, 60 * kDeg), qd(0.3, 0.2);
  const Vec2 centre = true_pixels(s, p, q)[2];
  MarkerTracker probe(s, p);
  const double r = probe.marker_radius_px();
  int refused = 0;
  for (int k = 1; k <= 9; ++k) {
    const double covered = 0.1 * k;  // part of the diameter covered
    Occlusion o;
    o.rect = Eigen::AlignedBox2d(Vec2(centre.x() + r - 2 * r * covered, centre.y() - 2 * r),
                                 Vec2(centre.x() + 3 * r, centre.y() + 2 * r));
    MarkerTracker tracker(s, p);
    cam.set_occlusion(std::nullopt);
    ASSERT_TRUE(tracker.measure(rendered(cam, q, qd, 0.0, 0.002), &q).ok());  // seen whole
    cam.set_occlusion(o);
    const VisionMeasurement& m = tracker.measure(rendered(cam, q, qd, 0.006, 0.002), &q);
    const double da = std::abs(m.q[0] - q[0]) / kDeg, db = std::abs(m.q[1] - q[1]) / kDeg;
    std::printf("marker 3 covered %.0f %%: %s%s%s, dalpha %.3f dbeta %.3f deg, area %.3f\n",
                100 * covered, to_string(m.status), m.ok() ? "" : ": ", m.reason, da, db,
                m.visible_area[2]);
    if (!m.ok()) {
      ++refused;
      continue;
    }
    EXPECT_LE(da, 0.1) << covered;
    EXPECT_LE(db, 0.2) << covered;
  }
  EXPECT_GE(refused, 9);  // from 10 % of the diameter covered on
}

}  // namespace
}  // namespace armop::vision
