#pragma once
// Kinematics of the planar arm, eq. 11: angles measured from the vertical, q = [alpha, beta],
// r_ee = [-l1 sin a - l2 sin(a+b), l0 + l1 cos a + l2 cos(a+b)]. Allocation-free.
#include <string>

#include "armop/model/robot_params.hpp"

namespace armop {

/// Base, shoulder (joint 1), elbow (joint 2) and tool centre point in the arm's plane [m].
struct JointPoints {
  Vec2 base;
  Vec2 shoulder;
  Vec2 elbow;
  Vec2 tool;
};

/// End-effector position r_ee(q) (eq. 11), dim 2 [m].
Vec2 end_effector(const RobotParams& p, const Vec2& q);
JointPoints joint_points(const RobotParams& p, const Vec2& q);
/// J(q) = d r_ee / d q, 2x2 [m/rad].
Mat2 jacobian(const RobotParams& p, const Vec2& q);
/// Singularity measure |det J| = l1 l2 |sin beta| [m^2]; 0 at full stretch or fold.
double manipulability(const RobotParams& p, const Vec2& q);

enum class IkStatus { Ok, Unreachable, OutsideJointLimits };

struct IkResult {
  IkStatus status = IkStatus::Ok;
  Vec2 q = Vec2::Zero();  ///< valid when status == Ok [rad]
  std::string message;    ///< empty when Ok; otherwise a sentence naming the point in mm
  bool ok() const { return status == IkStatus::Ok; }
};

/// Closed-form inverse kinematics for the tool at `target` [m] on branch `elbow`. Points further
/// than `boundary_tolerance` [m] outside the annulus of reach are Unreachable; within it they are
/// projected onto the boundary (the paper's goal lies exactly at full reach). alpha is chosen
/// within the joint limits where a 2 pi shift allows.
IkResult inverse_kinematics(const RobotParams& p, const Vec2& target, Elbow elbow,
                            double boundary_tolerance = 1e-6);

/// True when q lies within the position limits.
bool within_joint_limits(const RobotParams& p, const Vec2& q);

/// "(x, y) mm" with one decimal: how messages name a point in the arm's plane.
std::string format_point_mm(const Vec2& r);

const char* to_string(Elbow e);
/// Parses "up"/"down"; throws Error{InvalidRequest} otherwise.
Elbow elbow_from_string(const std::string& s);

}  // namespace armop
