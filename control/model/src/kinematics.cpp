#include "armop/model/kinematics.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "armop/model/error.hpp"

namespace armop {
namespace {

constexpr double kTwoPi = 2.0 * RobotParams::kPi;

}  // namespace

Vec2 end_effector(const RobotParams& p, const Vec2& q) {
  const double a = q[0], ab = q[0] + q[1];
  return Vec2(-p.l1 * std::sin(a) - p.l2 * std::sin(ab),
              p.l0 + p.l1 * std::cos(a) + p.l2 * std::cos(ab));
}

JointPoints joint_points(const RobotParams& p, const Vec2& q) {
  JointPoints j;
  j.base = Vec2::Zero();
  j.shoulder = Vec2(0.0, p.l0);
  j.elbow = j.shoulder + p.l1 * Vec2(-std::sin(q[0]), std::cos(q[0]));
  j.tool = j.elbow + p.l2 * Vec2(-std::sin(q[0] + q[1]), std::cos(q[0] + q[1]));
  return j;
}

Mat2 jacobian(const RobotParams& p, const Vec2& q) {
  const double a = q[0], ab = q[0] + q[1];
  const double c1 = std::cos(a), s1 = std::sin(a), c12 = std::cos(ab), s12 = std::sin(ab);
  Mat2 J;
  J << -p.l1 * c1 - p.l2 * c12, -p.l2 * c12,  //
      -p.l1 * s1 - p.l2 * s12, -p.l2 * s12;
  return J;
}

double manipulability(const RobotParams& p, const Vec2& q) {
  return p.l1 * p.l2 * std::abs(std::sin(q[1]));
}

bool within_joint_limits(const RobotParams& p, const Vec2& q) {
  return (q.array() >= p.q_min.array()).all() && (q.array() <= p.q_max.array()).all();
}

IkResult inverse_kinematics(const RobotParams& p, const Vec2& target, Elbow elbow,
                            double boundary_tolerance) {
  IkResult res;
  if (!target.allFinite()) {
    res.status = IkStatus::Unreachable;
    res.message = "target point is not a finite number";
    return res;
  }
  const Vec2 d = target - Vec2(0.0, p.l0);
  const double r = d.norm();
  const double r_max = p.l1 + p.l2, r_min = std::abs(p.l1 - p.l2);
  if (r > r_max + boundary_tolerance || r < r_min - boundary_tolerance) {
    res.status = IkStatus::Unreachable;
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  " is unreachable: %.1f mm from the shoulder, reach is %.1f..%.1f mm", r * 1e3,
                  r_min * 1e3, r_max * 1e3);
    res.message = "point " + format_point_mm(target) + buf;
    return res;
  }
  const double rc = std::clamp(r, r_min, r_max);
  double c2 = (rc * rc - p.l1 * p.l1 - p.l2 * p.l2) / (2.0 * p.l1 * p.l2);
  c2 = std::clamp(c2, -1.0, 1.0);
  double beta = std::acos(c2);
  if (elbow == Elbow::Up) beta = -beta;
  // Angle of the shoulder-to-tool chord from the vertical, in the paper's sign convention.
  const double chord = (r > 0.0) ? std::atan2(-d.x(), d.y()) : 0.0;
  double alpha = chord - std::atan2(p.l2 * std::sin(beta), p.l1 + p.l2 * std::cos(beta));
  // Bring alpha into (-pi, pi], then try a 2 pi shift if that is what the limits need.
  alpha = std::remainder(alpha, kTwoPi);
  Vec2 q(alpha, beta);
  if (!within_joint_limits(p, q)) {
    for (double shift : {kTwoPi, -kTwoPi}) {
      const Vec2 qs(alpha + shift, beta);
      if (within_joint_limits(p, qs)) {
        q = qs;
        break;
      }
    }
  }
  if (!within_joint_limits(p, q)) {
    res.status = IkStatus::OutsideJointLimits;
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  " needs alpha = %.1f deg, beta = %.1f deg (elbow %s), outside the joint limits "
                  "[%.0f, %.0f] x [%.0f, %.0f] deg",
                  q[0] / RobotParams::kDegToRad, q[1] / RobotParams::kDegToRad, to_string(elbow),
                  p.q_min[0] / RobotParams::kDegToRad, p.q_max[0] / RobotParams::kDegToRad,
                  p.q_min[1] / RobotParams::kDegToRad, p.q_max[1] / RobotParams::kDegToRad);
    res.message = "point " + format_point_mm(target) + buf;
    res.q = q;
    return res;
  }
  res.q = q;
  return res;
}

std::string format_point_mm(const Vec2& r) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.1f, %.1f) mm", r.x() * 1e3, r.y() * 1e3);
  return buf;
}

const char* to_string(Elbow e) { return e == Elbow::Up ? "up" : "down"; }

Elbow elbow_from_string(const std::string& s) {
  if (s == "up") return Elbow::Up;
  if (s == "down") return Elbow::Down;
  throw Error(ErrorKind::InvalidRequest, "elbow", "elbow must be 'up' or 'down', got '" + s + "'");
}

}  // namespace armop
