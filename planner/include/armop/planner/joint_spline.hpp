#pragma once
// Timing-optimal cubic joint splines (paper Section 3.2 step 6, eq. 13).
//
// A JointSpline interpolates L joint waypoints of the 2-link arm with cubic pieces that are C2
// (continuous q, qd, qdd). It starts and ends at rest with zero velocity AND zero acceleration:
// two extra free knots are inserted (at the midpoints of the first and last segment, or at the
// thirds of the only segment when L = 2) whose positions are solved for, so the feed-forward
// current and the MPC never see an acceleration step at t = 0 or t = T.
//
// Allocation: every function here allocates (planning is an offline/setup step). Only
// JointSpline::evaluate() is allocation-free and O(log pieces), so the control loop may sample a
// finished spline.
// Errors: armop::Error, InvalidRequest with the expected and the actual value in the message;
// the operator's timing options (SplineTimingOptions) name the operator's fields.

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <optional>
#include <vector>

namespace armop::planner {

/// Per-joint kinematic limits; both entries of both vectors must be finite and > 0.
struct JointLimits {
  Eigen::Vector2d qd_max{2.618, 2.618};  ///< maximum |joint velocity| in [rad/s]
  Eigen::Vector2d qdd_max{4.0, 4.0};     ///< maximum |joint acceleration| in [rad/s^2]
};

/// How to time the spline after the minimum-time durations are found.
/// `duration` and a `time_scale` other than 1 are mutually exclusive (both set is an error).
struct SplineTimingOptions {
  /// Slow-down factor >= 1 applied to every segment duration: qd scales with 1/s, qdd with 1/s^2.
  /// Values < 1 are rejected because the time-optimal spline already touches a limit.
  double time_scale = 1.0;
  /// Requested total duration in [s]; must be >= the minimum feasible duration (else an error
  /// that names the minimum). The optimal durations are stretched uniformly to reach it.
  std::optional<double> duration;
  /// Upper bound on iterations of each refinement stage; every iterate is feasible, so a lower
  /// bound only costs optimality. Must be >= 0.
  int max_iterations = 400;
  /// The final multi-segment polish runs only on paths with at most this many segments: its
  /// cost grows with the square of the length (about 0.1 s at 64 segments, where it typically
  /// gains 1-3 %). Longer paths stop after the O(L)-per-iteration local scaling.
  std::size_t polish_max_segments = 64;
};

/// One cubic piece: q_i(tau) = sum_j coeffs(i, j) * tau^j for tau in [0, duration] [s].
struct CubicPiece {
  Eigen::Matrix<double, 2, 4> coeffs = Eigen::Matrix<double, 2, 4>::Zero();  ///< row = joint
  double duration = 0.0;                                                     ///< in [s]
};

/// Largest use of each limit over a whole spline, from the exact per-piece extrema.
struct LimitUsage {
  Eigen::Vector2d qd_ratio = Eigen::Vector2d::Zero();   ///< max_t |qd_i(t)| / qd_max_i, per joint
  Eigen::Vector2d qdd_ratio = Eigen::Vector2d::Zero();  ///< max_t |qdd_i(t)| / qdd_max_i, per joint
  /// The largest of the four ratios; <= 1 means no limit is exceeded anywhere.
  double max_ratio() const { return std::max(qd_ratio.maxCoeff(), qdd_ratio.maxCoeff()); }
};

/// A per-joint C2 piecewise-cubic trajectory on [0, duration()]. Value type.
class JointSpline {
 public:
  /// A spline at rest at the origin with zero duration.
  JointSpline();
  /// Takes ownership of the pieces. `waypoint_times` has one entry per waypoint the spline was
  /// built from (nondecreasing, in [s]). Throws unless there is at least one piece, every
  /// duration is finite and >= 0 and all times are finite.
  JointSpline(std::vector<CubicPiece> pieces, std::vector<double> waypoint_times);

  /// Total duration in [s].
  double duration() const { return knot_times_.back(); }

  /// Joint position [rad], velocity [rad/s] and acceleration [rad/s^2] at time t [s]; t outside
  /// [0, duration()] is clamped (the spline rests at its end points). Allocation-free.
  void evaluate(double t, Eigen::Vector2d& q, Eigen::Vector2d& qd, Eigen::Vector2d& qdd) const;

  /// Piece boundaries in [s], pieces().size() + 1 entries, starting at 0. Includes the two extra
  /// free knots, so it has two entries more than there are distinct waypoints.
  const std::vector<double>& knot_times() const { return knot_times_; }
  /// Time in [s] at which waypoint j is passed, one entry per input waypoint. Identical
  /// consecutive waypoints share one time.
  const std::vector<double>& waypoint_times() const { return waypoint_times_; }
  const std::vector<CubicPiece>& pieces() const { return pieces_; }

 private:
  std::vector<CubicPiece> pieces_;
  std::vector<double> knot_times_;
  std::vector<double> waypoint_times_;
};

/// Builds the rest-to-rest C2 spline through `waypoints` (L >= 2, finite) for the given segment
/// durations [s] (L - 1 entries, segment k joins waypoints k and k + 1). A duration may be 0 only
/// where waypoints k and k + 1 are identical (the two are then passed at the same instant);
/// every other duration must be finite and > 0. No limits are involved.
JointSpline build_joint_spline(const std::vector<Eigen::Vector2d>& waypoints,
                               const std::vector<double>& segment_durations);

/// The minimum-time spline through `waypoints` (L >= 2, finite) that keeps |qd_i| <= qd_max_i
/// and |qdd_i| <= qdd_max_i everywhere, then slowed down as `options` ask. Identical
/// consecutive waypoints cost no time; if all waypoints coincide the spline stands still (with
/// duration 0, or options.duration if given). Throws armop::Error with field "time_scale" or
/// "duration" for options out of range (InvalidRequest) or a duration below the minimum
/// (Infeasible), InvalidRequest on "waypoints" or "limits" for bad waypoints or limits.
JointSpline plan_time_optimal_spline(const std::vector<Eigen::Vector2d>& waypoints,
                                     const JointLimits& limits,
                                     const SplineTimingOptions& options = {});

/// The same motion slowed down by `factor` (finite, > 0): q_new(t) = q(t / factor), so velocities
/// scale with 1 / factor and accelerations with 1 / factor^2.
JointSpline stretched_in_time(const JointSpline& spline, double factor);

/// Exact maxima of |qd_i| / qd_max_i and |qdd_i| / qdd_max_i over the whole spline (velocity
/// extrema at the roots of the piecewise-linear acceleration). Throws on invalid limits.
LimitUsage limit_usage(const JointSpline& spline, const JointLimits& limits);

}  // namespace armop::planner
