#include "armop/model/kinematics.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <random>

#include "expect_error.hpp"

namespace armop {
namespace {

constexpr double kPi = RobotParams::kPi;

TEST(Kinematics, ForwardKinematicsMatchesEquation11AtHandPoses) {
  const RobotParams p;
  // Upright: tool straight above the base at l0 + l1 + l2 = 1.0636 m (the paper's goal).
  EXPECT_LT((end_effector(p, Vec2(0, 0)) - Vec2(0.0, 1.0636)).norm(), 1e-12);
  // alpha = -90 deg: link 1 horizontal towards +x (x = -l1 sin alpha).
  EXPECT_LT((end_effector(p, Vec2(-kPi / 2, 0)) - Vec2(0.7636, 0.30)).norm(), 1e-12);
  // alpha = 0, beta = +90 deg: link 2 horizontal towards -x.
  EXPECT_LT((end_effector(p, Vec2(0, kPi / 2)) - Vec2(-0.4136, 0.65)).norm(), 1e-12);
  const JointPoints j = joint_points(p, Vec2(0.3, -0.8));
  EXPECT_LT((j.tool - end_effector(p, Vec2(0.3, -0.8))).norm(), 1e-12);
  EXPECT_NEAR((j.elbow - j.shoulder).norm(), p.l1, 1e-12);
  EXPECT_NEAR((j.tool - j.elbow).norm(), p.l2, 1e-12);
  EXPECT_EQ(j.shoulder, Vec2(0.0, 0.30));
}

TEST(Kinematics, JacobianMatchesCentralDifferences) {
  const RobotParams p;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> d(-3.0, 3.0);
  for (int i = 0; i < 500; ++i) {
    const Vec2 q(d(rng), d(rng));
    Mat2 fd;
    const double h = 1e-6;
    for (int j = 0; j < 2; ++j) {
      Vec2 e = Vec2::Zero();
      e[j] = h;
      fd.col(j) = (end_effector(p, q + e) - end_effector(p, q - e)) / (2 * h);
    }
    EXPECT_LT((jacobian(p, q) - fd).norm() / jacobian(p, q).norm(), 1e-6);
    EXPECT_NEAR(manipulability(p, q), std::abs(jacobian(p, q).determinant()), 1e-12);
  }
}

TEST(Kinematics, InverseOfForwardKinematicsRoundTripsForBothElbows) {
  const RobotParams p;
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> a(p.q_min[0], p.q_max[0]), b(0.05, p.q_max[1]);
  int checked = 0;
  for (int i = 0; i < 5000; ++i) {
    for (Elbow elbow : {Elbow::Up, Elbow::Down}) {
      const double beta = elbow == Elbow::Up ? -b(rng) : b(rng);
      const Vec2 q(a(rng), beta);
      const Vec2 r = end_effector(p, q);
      const IkResult ik = inverse_kinematics(p, r, elbow);
      ASSERT_TRUE(ik.ok()) << ik.message;
      EXPECT_LT((end_effector(p, ik.q) - r).norm(), 1e-9);
      EXPECT_LT((ik.q - q).norm(), 1e-7) << q.transpose() << " vs " << ik.q.transpose();
      ++checked;
    }
  }
  EXPECT_EQ(checked, 10000);
}

TEST(Kinematics, ElbowBranchesAreMirrorImagesAboutTheChord) {
  const RobotParams p;
  const Vec2 target(0.6, 0.2);  // the paper's scenario-2 start
  const IkResult up = inverse_kinematics(p, target, Elbow::Up);
  const IkResult down = inverse_kinematics(p, target, Elbow::Down);
  ASSERT_TRUE(up.ok());
  ASSERT_TRUE(down.ok());
  EXPECT_LT(up.q[1], 0.0);
  EXPECT_GT(down.q[1], 0.0);
  EXPECT_NEAR(up.q[1], -down.q[1], 1e-12);
  // Elbow up puts the elbow higher when the tool is to the right of the base.
  EXPECT_GT(joint_points(p, up.q).elbow.y(), joint_points(p, down.q).elbow.y());
}

TEST(Kinematics, BoundaryPointAtFullReachIsAcceptedWithinTolerance) {
  const RobotParams p;
  const IkResult ik = inverse_kinematics(p, Vec2(0.0, 1.0636), Elbow::Up);
  ASSERT_TRUE(ik.ok()) << ik.message;
  EXPECT_NEAR(ik.q[0], 0.0, 1e-6);
  EXPECT_NEAR(ik.q[1], 0.0, 1e-3);
  EXPECT_LT(manipulability(p, ik.q), 1e-3);
}

TEST(Kinematics, UnreachablePointsAreRejectedWithTheirPositionInMm) {
  const RobotParams p;
  const IkResult far = inverse_kinematics(p, Vec2(0.0, 1.2), Elbow::Up);
  EXPECT_EQ(far.status, IkStatus::Unreachable);
  EXPECT_NE(far.message.find("(0.0, 1200.0) mm"), std::string::npos) << far.message;
  EXPECT_NE(far.message.find("unreachable"), std::string::npos);
  // Inside the inner hole of the annulus (|l1 - l2| = 63.6 mm around the shoulder).
  const IkResult near = inverse_kinematics(p, Vec2(0.01, 0.31), Elbow::Up);
  EXPECT_EQ(near.status, IkStatus::Unreachable);
  const IkResult nan = inverse_kinematics(p, Vec2(std::nan(""), 0.3), Elbow::Up);
  EXPECT_EQ(nan.status, IkStatus::Unreachable);
}

TEST(Kinematics, LimitViolatingPointsAreRejectedWithAMessage) {
  RobotParams p;
  p.q_min[1] = -30.0 * RobotParams::kDegToRad;  // narrow elbow range
  p.q_max[1] = 30.0 * RobotParams::kDegToRad;
  // A point close to the shoulder needs a strongly bent elbow.
  const IkResult ik = inverse_kinematics(p, Vec2(0.2, 0.35), Elbow::Up);
  EXPECT_EQ(ik.status, IkStatus::OutsideJointLimits);
  EXPECT_NE(ik.message.find("outside the joint limits"), std::string::npos) << ik.message;
  // Nearly stretched straight down needs |alpha| ~ 177 deg > 170 deg on either branch.
  const IkResult down = inverse_kinematics(RobotParams{}, Vec2(0.0, 0.30 - 0.76), Elbow::Up);
  EXPECT_EQ(down.status, IkStatus::OutsideJointLimits) << down.message;
}

TEST(Kinematics, ElbowNamesRoundTrip) {
  EXPECT_EQ(elbow_from_string("up"), Elbow::Up);
  EXPECT_EQ(elbow_from_string(to_string(Elbow::Down)), Elbow::Down);
  EXPECT_ERROR(elbow_from_string("sideways"), ErrorKind::InvalidRequest, "elbow");
}

}  // namespace
}  // namespace armop
