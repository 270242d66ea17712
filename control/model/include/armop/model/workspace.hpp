#pragma once
// Workspace geometry of the planar arm (eq. 11): where the tool can be, as the planner, the drawing
// template and the operator's UI all need to know it. Pure functions of the robot's parameters;
// joint_limit_boundary allocates, everything else is allocation-free.
#include <Eigen/Geometry>
#include <optional>
#include <vector>

#include "armop/model/robot_params.hpp"

namespace armop {

/// The shoulder (joint 1) in the arm's plane [m]: the centre of every reach circle.
[[nodiscard]] Vec2 shoulder_position(const RobotParams& p);

/// An annulus about the shoulder [m]: the tool's distance from the shoulder lies in [inner, outer].
struct ReachAnnulus {
  Vec2 centre = Vec2::Zero();  ///< the shoulder [m]
  double inner = 0.0;          ///< [m]
  double outer = 0.0;          ///< [m]
};

/// Where the tool can be at all, ignoring joint limits: |l1 - l2| to l1 + l2 from the shoulder.
[[nodiscard]] ReachAnnulus reach_annulus(const RobotParams& p);

/// Where |sin beta| >= min_sin_beta, i.e. |det J| >= min_sin_beta l1 l2: drawn points outside it
/// are rejected as near-singular (outer: almost stretched, inner: almost folded). min_sin_beta in
/// [0, 1); 0 gives the circles of full stretch and full fold.
[[nodiscard]] ReachAnnulus nonsingular_annulus(const RobotParams& p, double min_sin_beta);

/// A closed interval of one joint angle [rad]; empty when lo > hi.
struct JointRange {
  double lo = 0.0;
  double hi = 0.0;
  [[nodiscard]] bool empty() const { return lo > hi; }
};

/// The beta range of one elbow branch within the joint limits (Up: beta <= 0, Down: beta >= 0);
/// empty if the limits cut the branch off.
[[nodiscard]] JointRange branch_beta_range(const RobotParams& p, Elbow elbow);

/// The forward-kinematics image of the boundary of the joint box [q_min, q_max] restricted to
/// `elbow`'s beta range, as one closed polyline [m] (the closing edge implied) with points at most
/// `step` [rad] apart along each edge. Inside it the tool reaches every point on that branch within
/// the joint limits. Empty if the branch has no beta within the limits. Throws
/// Error{InvalidRequest} unless step is finite and > 0. Allocates.
[[nodiscard]] std::vector<Vec2> joint_limit_boundary(const RobotParams& p, Elbow elbow,
                                                     double step);

/// A pose to show the arm in when nothing says where it is: on the robot's default elbow branch,
/// within the joint limits, with the tool out to the side (0.6 of the reach, 30 deg above the
/// shoulder's horizontal), or the middle of the branch's joint box where that point is out of
/// limits. Not a command. Not q = 0 either: that is the arm stretched straight up, a singularity;
/// and hanging straight down (alpha = 180 deg) lies outside the usual alpha limits. nullopt when
/// the limits leave the branch no beta. [rad]
[[nodiscard]] std::optional<Vec2> rest_pose(const RobotParams& p);

/// The smallest axis-aligned box holding the base (the world origin) and the disc of full reach
/// about the shoulder [m]: what a picture of the whole workspace must show.
[[nodiscard]] Eigen::AlignedBox2d workspace_bounds(const RobotParams& p);

}  // namespace armop
