#include "armop/model/workspace.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"

namespace armop {

Vec2 shoulder_position(const RobotParams& p) { return Vec2(0.0, p.l0); }

ReachAnnulus reach_annulus(const RobotParams& p) {
  return {shoulder_position(p), std::abs(p.l1 - p.l2), p.reach()};
}

ReachAnnulus nonsingular_annulus(const RobotParams& p, double min_sin_beta) {
  if (!(min_sin_beta >= 0.0 && min_sin_beta < 1.0)) {
    throw Error(ErrorKind::InvalidRequest, "min_sin_beta",
                "min_sin_beta must be in [0, 1), got " + std::to_string(min_sin_beta));
  }
  // Shoulder-to-tool distance at elbow angle b (law of cosines on the two links).
  const auto radius = [&p](double b) {
    return std::sqrt(p.l1 * p.l1 + p.l2 * p.l2 + 2.0 * p.l1 * p.l2 * std::cos(b));
  };
  const double beta = std::asin(min_sin_beta);
  return {shoulder_position(p), radius(RobotParams::kPi - beta), radius(beta)};
}

JointRange branch_beta_range(const RobotParams& p, Elbow elbow) {
  return elbow == Elbow::Up ? JointRange{p.q_min[1], std::min(p.q_max[1], 0.0)}
                            : JointRange{std::max(p.q_min[1], 0.0), p.q_max[1]};
}

std::vector<Vec2> joint_limit_boundary(const RobotParams& p, Elbow elbow, double step) {
  if (!(std::isfinite(step) && step > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "step",
                "boundary step must be > 0 rad, got " + std::to_string(step));
  }
  const JointRange beta = branch_beta_range(p, elbow);
  if (beta.empty()) return {};
  const double a0 = p.q_min[0], a1 = p.q_max[0], b0 = beta.lo, b1 = beta.hi;
  const std::array<Vec2, 4> corners{Vec2(a0, b0), Vec2(a1, b0), Vec2(a1, b1), Vec2(a0, b1)};
  std::vector<Vec2> points;
  for (std::size_t k = 0; k < corners.size(); ++k) {
    const Vec2 from = corners[k], to = corners[(k + 1) % corners.size()];
    const double n = std::max(1.0, std::ceil((to - from).cwiseAbs().maxCoeff() / step));
    // Each edge stops before its end corner: the next edge starts there.
    for (double i = 0; i < n; ++i) points.push_back(end_effector(p, from + (to - from) * (i / n)));
  }
  return points;
}

std::optional<Vec2> rest_pose(const RobotParams& p) {
  const JointRange beta = branch_beta_range(p, p.elbow);
  if (beta.empty()) return std::nullopt;
  const double c = std::cos(RobotParams::kPi / 6.0), s = std::sin(RobotParams::kPi / 6.0);
  const IkResult ik =
      inverse_kinematics(p, shoulder_position(p) + 0.6 * p.reach() * Vec2(c, s), p.elbow);
  if (ik.ok()) return ik.q;
  return Vec2(0.5 * (p.q_min[0] + p.q_max[0]), 0.5 * (beta.lo + beta.hi));
}

Eigen::AlignedBox2d workspace_bounds(const RobotParams& p) {
  const Vec2 shoulder = shoulder_position(p);
  Eigen::AlignedBox2d box(Vec2::Zero());
  box.extend(shoulder - Vec2::Constant(p.reach()));
  box.extend(shoulder + Vec2::Constant(p.reach()));
  return box;
}

}  // namespace armop
