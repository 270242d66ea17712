#pragma once
// A desired joint trajectory sampled at the controller period, with its feed-forward currents:
// what the planner produces and the controllers track. The CSV form is a customer contract:
//   t,q1,q2,qd1,qd2,qdd1,qdd2,u1_ff,u2_ff,x_ee,y_ee
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/model/robot_params.hpp"

namespace armop {

struct TrajectorySample {
  double t = 0.0;            ///< [s]
  Vec2 q = Vec2::Zero();     ///< [rad]
  Vec2 qd = Vec2::Zero();    ///< [rad/s]
  Vec2 qdd = Vec2::Zero();   ///< [rad/s^2]
  Vec2 u_ff = Vec2::Zero();  ///< feed-forward motor currents, eq. 12 [A]
};

struct Trajectory {
  double dt = 0.02;  ///< sample period [s]
  std::vector<TrajectorySample> samples;

  double duration() const { return samples.empty() ? 0.0 : samples.back().t; }
  /// Desired state x_des(k) = [q; qd] of sample k (clamped to the last sample).
  Vec4 state(std::size_t k) const;
};

/// A trajectory CSV that is malformed (InvalidInput) or cannot be read (Io); field "trajectory".
class TrajectoryFormatError : public Error {
 public:
  explicit TrajectoryFormatError(const std::string& message,
                                 ErrorKind kind = ErrorKind::InvalidInput)
      : Error(kind, "trajectory", message) {}
};

/// The exact header of the trajectory CSV (no trailing newline).
std::string_view trajectory_csv_header();
/// Writes the CSV; x_ee, y_ee are the forward kinematics of q under `p`.
std::string to_trajectory_csv(const Trajectory& traj, const RobotParams& p);
/// Parses a trajectory CSV (bytes in, result or TrajectoryFormatError naming `source_name` and the
/// line). Columns are found by name; extra columns are ignored; rows must be uniformly spaced.
Trajectory parse_trajectory_csv(std::string_view text, const std::string& source_name);
/// The trajectory at period `dt`, which must be an integer multiple of traj.dt (every n-th sample,
/// plus the final sample if the motion would otherwise be cut short). Throws
/// Error{InvalidRequest, "dt"} otherwise.
Trajectory resample_to_period(const Trajectory& traj, double dt);

/// The one check that a trajectory stays within the robot's joint position limits and joint
/// velocity limits (|qd| <= qd_max), for the planner's own output and for a trajectory read from a
/// file alike. Allows 1e-6 rad beyond a position limit and 1e-6 of a velocity limit, the round-off
/// of a CSV round trip. Throws Error{Infeasible, "trajectory"} naming the first offending sample as
/// its CSV row (sample index + 2: the header is row 1), its time and the joint.
void check_trajectory_limits(const RobotParams& p, const Trajectory& traj);

/// Reads a file and parses it; errors name the path.
Trajectory load_trajectory_csv(const std::string& path);

}  // namespace armop
