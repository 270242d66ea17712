// Workspace geometry against independent methods: the joint-limit boundary against closed-form
// inverse kinematics, the annuli against the law of cosines in reverse, the rest pose against the
// limits.
#include "armop/model/workspace.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>
#include <stdexcept>
#include <vector>

#include "armop/model/kinematics.hpp"
#include "expect_error.hpp"

namespace armop {
namespace {

constexpr double kDeg = RobotParams::kDegToRad;

double distance_to_polyline(const Vec2& p, const std::vector<Vec2>& poly, bool closed) {
  double best = INFINITY;
  const std::size_t n = poly.size();
  for (std::size_t i = 0; i + (closed ? 0 : 1) < n; ++i) {
    const Vec2 a = poly[i], b = poly[(i + 1) % n];
    const double t =
        std::clamp((p - a).dot(b - a) / std::max((b - a).squaredNorm(), 1e-300), 0.0, 1.0);
    best = std::min(best, (a + t * (b - a) - p).norm());
  }
  return best;
}

// Winding number of a closed polygon around p: non-zero inside.
int winding(const Vec2& p, const std::vector<Vec2>& poly) {
  int w = 0;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Vec2 a = poly[i] - p, b = poly[(i + 1) % poly.size()] - p;
    const double cross = a.x() * b.y() - a.y() * b.x();
    if (a.y() <= 0 && b.y() > 0 && cross > 0) ++w;
    if (a.y() > 0 && b.y() <= 0 && cross < 0) --w;
  }
  return w;
}

// Independent check: inside the boundary polygon exactly where the closed-form IK on that branch
// finds angles within the joint limits; seeded random points, away from the boundary.
TEST(Workspace, JointLimitBoundaryEnclosesWhatIkReachesWithinLimits) {
  RobotParams narrow;
  narrow.q_min = Vec2(-100 * kDeg, -120 * kDeg);
  narrow.q_max = Vec2(135 * kDeg, 150 * kDeg);
  std::mt19937 rng(20240613);
  for (const RobotParams& p : {RobotParams{}, narrow}) {
    for (const Elbow elbow : {Elbow::Up, Elbow::Down}) {
      const std::vector<Vec2> boundary = joint_limit_boundary(p, elbow, 0.1 * kDeg);
      ASSERT_GT(boundary.size(), 100u);
      const double R = p.reach(), r = std::abs(p.l1 - p.l2);
      std::uniform_real_distribution<double> u(-R, R);
      int inside = 0, outside = 0;
      for (int k = 0; k < 4000; ++k) {
        const Vec2 pt = Vec2(0, p.l0) + Vec2(u(rng), u(rng));
        const double rho = (pt - Vec2(0, p.l0)).norm();
        if (rho > R - 1e-3 || rho < r + 1e-3) continue;
        if (distance_to_polyline(pt, boundary, true) < 2e-3) continue;
        const bool reachable = inverse_kinematics(p, pt, elbow).ok();
        EXPECT_EQ(winding(pt, boundary) != 0, reachable)
            << "point " << pt.transpose() << " elbow " << to_string(elbow);
        (reachable ? inside : outside)++;
      }
      EXPECT_GT(inside, 500);
      EXPECT_GT(outside, 100);
    }
  }
  // A branch cut off by the limits has no boundary.
  RobotParams down_only;
  down_only.q_min[1] = 10 * kDeg;
  EXPECT_TRUE(joint_limit_boundary(down_only, Elbow::Up, kDeg).empty());
  EXPECT_FALSE(joint_limit_boundary(down_only, Elbow::Down, kDeg).empty());
  EXPECT_ERROR((void)joint_limit_boundary(down_only, Elbow::Down, 0.0), ErrorKind::InvalidRequest,
               "step");
}

// Independent check: the tool at the annulus radii, put there by forward kinematics with
// |sin beta| = s on either side of the stretch, is exactly at that distance from the shoulder.
TEST(Workspace, AnnuliAreWhereTheElbowAngleSaysAboutTheShoulder) {
  const RobotParams p;
  const ReachAnnulus reach = reach_annulus(p);
  EXPECT_EQ(reach.centre, Vec2(0.0, 0.30));
  EXPECT_DOUBLE_EQ(reach.outer, 0.7636);
  EXPECT_NEAR(reach.inner, 0.0636, 1e-15);
  EXPECT_EQ(shoulder_position(p), reach.centre);
  for (const double s : {0.0, 0.05, 0.5, 0.99}) {
    const ReachAnnulus a = nonsingular_annulus(p, s);
    const double beta = std::asin(s);
    const double stretched = (end_effector(p, Vec2(0.3, -beta)) - reach.centre).norm();
    const double folded =
        (end_effector(p, Vec2(0.3, -(RobotParams::kPi - beta))) - reach.centre).norm();
    EXPECT_NEAR(a.outer, stretched, 1e-12) << s;
    EXPECT_NEAR(a.inner, folded, 1e-12) << s;
    EXPECT_LE(a.outer, reach.outer + 1e-15);
    EXPECT_GE(a.inner, reach.inner - 1e-15);
  }
  EXPECT_ERROR((void)nonsingular_annulus(p, 1.0), ErrorKind::InvalidRequest, "min_sin_beta");
  EXPECT_ERROR((void)nonsingular_annulus(p, -0.1), ErrorKind::InvalidRequest, "min_sin_beta");
}

TEST(Workspace, BranchBetaRangeSplitsTheLimitsAtZero) {
  RobotParams p;
  p.q_min[1] = -120 * kDeg;
  p.q_max[1] = 150 * kDeg;
  EXPECT_EQ(branch_beta_range(p, Elbow::Up).lo, -120 * kDeg);
  EXPECT_EQ(branch_beta_range(p, Elbow::Up).hi, 0.0);
  EXPECT_EQ(branch_beta_range(p, Elbow::Down).lo, 0.0);
  EXPECT_EQ(branch_beta_range(p, Elbow::Down).hi, 150 * kDeg);
  p.q_min[1] = 10 * kDeg;
  EXPECT_TRUE(branch_beta_range(p, Elbow::Up).empty());
  EXPECT_FALSE(branch_beta_range(p, Elbow::Down).empty());
}

TEST(Workspace, RestPoseIsOnTheDefaultBranchWithinTheLimits) {
  RobotParams p;
  for (const Elbow elbow : {Elbow::Up, Elbow::Down}) {
    p.elbow = elbow;
    const std::optional<Vec2> q = rest_pose(p);
    ASSERT_TRUE(q);
    EXPECT_TRUE(within_joint_limits(p, *q));
    EXPECT_TRUE(elbow == Elbow::Up ? (*q)[1] <= 0.0 : (*q)[1] >= 0.0);
    // The tool out to the side, 30 deg above the shoulder, at 0.6 of the reach.
    const Vec2 tool = end_effector(p, *q) - shoulder_position(p);
    EXPECT_NEAR(tool.norm(), 0.6 * p.reach(), 1e-9);
    EXPECT_NEAR(std::atan2(tool.y(), tool.x()), 30 * kDeg, 1e-9);
  }
  // Where that point is out of the limits: the middle of the branch's joint box.
  RobotParams narrow;
  narrow.q_min = Vec2(10 * kDeg, -40 * kDeg);
  narrow.q_max = Vec2(50 * kDeg, -20 * kDeg);
  const std::optional<Vec2> middle = rest_pose(narrow);
  ASSERT_TRUE(middle);
  EXPECT_NEAR((*middle - Vec2(30 * kDeg, -30 * kDeg)).norm(), 0.0, 1e-15);
  RobotParams cut;
  cut.q_min[1] = 10 * kDeg;  // no elbow-up pose within the limits
  EXPECT_FALSE(rest_pose(cut));
}

// Independent check: the bounds hold the base and every tool position, and touch the reach disc.
TEST(Workspace, BoundsHoldTheBaseAndEveryReachablePoint) {
  const RobotParams p;
  const Eigen::AlignedBox2d box = workspace_bounds(p);
  EXPECT_TRUE(box.contains(Vec2::Zero()));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-RobotParams::kPi, RobotParams::kPi);
  for (int k = 0; k < 2000; ++k) {
    EXPECT_TRUE(box.contains(end_effector(p, Vec2(angle(rng), angle(rng)))));
  }
  EXPECT_DOUBLE_EQ(box.max().y(), p.l0 + p.reach());
  EXPECT_DOUBLE_EQ(box.min().x(), -p.reach());
}

}  // namespace
}  // namespace armop
