#pragma once
// From a path or two end points to a sampled, feed-forwarded joint trajectory (paper Section 3.2
// steps 3-7, eqs. 10-13): inverse kinematics on one elbow branch, near time-optimal timing (TOPP-RA
// and a C2 spline fitted to it, or the waypoint spline), sampling at the controller period, u_ff by inverse dynamics with the controller's model, and a
// report of singularity and limit margins. Offline code: everything here allocates and throws
// armop::Error (PlanningError, or the Error of the timing options) with a sentence an operator can
// act on and the input at fault: "from", "to", "svg" (the drawing), "points", "tolerance", "dt",
// "duration", "time_scale", "current_headroom", "trajectory" (the result leaves the joint limits,
// or even rest needs more current than the headroom). Each entry point
// takes an optional PlanProgress: progress reports and cancellation for a front end that runs the
// planner as a job.
#include <functional>
#include <optional>
#include <stdexcept>
#include <stop_token>
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"
#include "armop/planner/joint_spline.hpp"
#include "armop/planner/path_geometry.hpp"
#include "armop/planner/path_parameterization.hpp"

namespace armop::planner {

/// A plan that cannot be made: by default Infeasible (unreachable, near-singular, over the limits).
class PlanningError : public Error {
 public:
  explicit PlanningError(const std::string& message, std::string field = {},
                         ErrorKind kind = ErrorKind::Infeasible)
      : Error(kind, std::move(field), message) {}
};

struct TimingOptions {
  double dt = 0.02;                ///< controller period the trajectory is sampled at [s]
  double time_scale = 1.0;         ///< >= 1 slows the time-optimal timing down
  std::optional<double> duration;  ///< explicit total duration [s] (>= the minimum)
  /// The feed-forward current (eq. 12) is kept within this fraction of the motor's limit, so that
  /// the controller keeps the rest for feedback (scene key planning.current_headroom). In (0, 1].
  double current_headroom = 0.8;
};

struct DrawnPathOptions {
  Elbow elbow = Elbow::Up;
  /// Max distance between the executed tool path and the drawing, both ways (Hausdorff) [m].
  double tolerance = 1e-3;
  /// Fixes L: the waypoint spline through L resampled points instead of the near-optimal timing.
  std::optional<std::size_t> points;
  /// Points where |det J| = l1 l2 |sin beta| falls below this fraction of l1 l2 are rejected as
  /// near-singular (drawn paths only).
  double min_sin_beta = 0.05;
  std::size_t max_points = 4000;  ///< adaptive L gives up beyond this
};

/// Which timing made a plan.
enum class TimingMethod {
  /// Time-optimal parameterisation (TOPP-RA) of the path with its corners rounded within the
  /// tolerance, then a C2 spline fitted to that profile with local re-timing. Drawn paths.
  kNearOptimal,
  /// One C2 spline through L waypoints whose segment durations are optimised as a whole (eq. 13
  /// refined): point-to-point moves (where it is exact), joint waypoints, drawn paths with a
  /// fixed L, and drawn paths with a duration it can meet (the plans issues 1-8 were tuned on).
  kWaypointSpline,
};
[[nodiscard]] const char* to_string(TimingMethod method);

/// A stretch of the trajectory during which one limit is (nearly) reached.
struct LimitStretch {
  double t0 = 0.0;  ///< [s]
  double t1 = 0.0;  ///< [s]
  ActiveLimit limit = ActiveLimit::kNone;
};

/// Margins along the sampled trajectory.
struct TrajectoryReport {
  double duration = 0.0;      ///< [s]
  std::size_t waypoints = 0;  ///< L
  std::size_t samples = 0;
  double min_manipulability = 0.0;  ///< min |det J| [m^2]
  Vec2 qd_ratio = Vec2::Zero();     ///< max |qd_i| / qd_max_i (exact, from the spline)
  Vec2 qdd_ratio = Vec2::Zero();    ///< max |qdd_i| / qdd_max_i
  Vec2 u_ratio = Vec2::Zero();      ///< max |u_ff_i| / u_max_i over the samples
  std::size_t samples_over_current_limit = 0;
  /// Drawn paths: the two-sided (Hausdorff) distance between the executed tool path and the
  /// drawing, checked densely: max of the two below [m].
  double max_path_deviation = 0.0;
  double executed_deviation = 0.0;  ///< max distance of an executed point from the drawing [m]
  double drawing_deviation = 0.0;   ///< max distance of a drawn point from the executed path [m]
  Vec2 worst_deviation_at = Vec2::Zero();  ///< where the larger of the two is reached [m]
  double path_length = 0.0;         ///< drawn paths [m]
  /// Time-optimal duration of the same geometric path (TOPP-RA, rest to rest, the same velocity,
  /// acceleration and current-headroom limits; a drawn path exactly as drawn, stopping at its
  /// corners) [s].
  double bound = 0.0;
  double current_headroom = 0.8;  ///< the fraction of u_max the timing kept u_ff within
  TimingMethod method = TimingMethod::kWaypointSpline;
  /// Where a limit is reached (>= 97 % of it) along the sampled trajectory, in time order;
  /// stretches shorter than two samples are merged into their neighbours.
  std::vector<LimitStretch> active_limits;
  /// ratio of duration to bound (1 = time-optimal; a drawn path may go below 1 by rounding its
  /// corners within the tolerance).
  [[nodiscard]] double bound_ratio() const { return bound > 0.0 ? duration / bound : 0.0; }
};

/// The report's active limits in one sentence for the operator: the share of the time each limit
/// is reached and the first stretches ("Limits active: qdd1 41 %, qd2 30 % of the time; 0.00-0.32 s
/// qdd1, 0.32-1.10 s qd2, ..."), or that none is (a plan slower than time-optimal).
[[nodiscard]] std::string describe_active_limits(const TrajectoryReport& report);

struct PlannedTrajectory {
  Trajectory trajectory;
  JointSpline spline;
  TrajectoryReport report;
};

/// Progress reports and cancellation for one planning call (a job of the operator server).
///
/// Threading: `report` is called synchronously on the thread that runs the planner, from inside
/// the plan_* call: it should be cheap and hand the value on to other threads itself (a mutex, an
/// atomic, an event hub); an exception it throws propagates out of the plan_* call. Cancelling is
/// done from any thread through the std::stop_source that `cancel` came from.
///
/// Reports: fractions in [0, 1], each larger than the one before, the first 0 and, when the plan
/// succeeds, the last exactly 1 (the result is complete; nothing is reported after it). Between
/// them come the stages: inverse kinematics, timing, each round of the adaptive choice of L for a
/// drawn path (a round's share halves each time, since how many rounds the tolerance needs is not
/// known in advance), sampling and the limit check. `stage` is a short phrase for the operator
/// ("timing", "L = 23: inverse kinematics"), valid only during the call.
///
/// Cancellation: checked at every report, before `report` is called; a stop requested on `cancel`
/// makes the call throw Error(ErrorKind::Cancelled, "", "planning was cancelled"). A stop
/// requested inside the final report (fraction 1) comes too late: the plan is returned.
struct PlanProgress {
  std::function<void(double fraction, std::string_view stage)> report;  ///< may be empty
  std::stop_token cancel;  ///< default-constructed: never stops
};

/// Samples `spline` every dt and computes u_ff (eq. 12) with `model`.
Trajectory sample_spline(const RobotParams& model, const JointSpline& spline, double dt);

/// Times joint waypoints from any source (IK of a drawing, a planner) and samples them.
/// `progress` (may be null) as PlanProgress says; the same holds for the two calls below, and
/// the result does not depend on it.
PlannedTrajectory plan_joint_waypoints(const RobotParams& model, const std::vector<Vec2>& waypoints,
                                       const TimingOptions& timing,
                                       const PlanProgress* progress = nullptr);

/// Point-to-point move in joint space between the IK solutions of two tool positions [m] (the
/// paper's second scenario). End points on the workspace boundary are accepted within a numerical
/// tolerance; no near-singularity rejection (the report still gives min |det J|).
PlannedTrajectory plan_point_to_point(const RobotParams& model, const Vec2& from, const Vec2& to,
                                      Elbow elbow, const TimingOptions& timing,
                                      const PlanProgress* progress = nullptr);

/// How plan_joint_path rounds and fits a joint-space polyline.
struct JointPathOptions {
  /// One entry per waypoint (or empty: every corner sharp, the arm stops there) [rad of
  /// joint-space distance]: how far from the waypoint its rounding arc may start on either leg
  /// (BlendedPath's max_reach: every point of the arc is within that distance of the waypoint,
  /// so a caller that knows the clearance there can size it to keep a margin).
  std::vector<double> corner_reach;
  double knot_spacing = 0.01;  ///< [s] between the fitted spline's knots, > 0
};

/// A joint-space polyline (a motion planner's path) timed near time-optimally
/// (TimingMethod::kNearOptimal): its corners rounded by circular arcs in joint space within
/// `path.corner_reach`, TOPP-RA along the rounded path under the velocity, acceleration and
/// current-headroom limits, a C2 spline fitted to that profile (knots every `path.knot_spacing`,
/// at most 0.02 rad apart, local re-timing), then sampled. The spline passes through the rounded
/// path at its knots and rests at both ends. `timing.time_scale` or `timing.duration` stretch
/// that timing uniformly. The report's bound is the polyline's own time-optimal duration,
/// stopping at every waypoint (as plan_joint_waypoints reports it), so rounding can go below 1.
PlannedTrajectory plan_joint_path(const RobotParams& model, const std::vector<Vec2>& waypoints,
                                  const JointPathOptions& path, const TimingOptions& timing,
                                  const PlanProgress* progress = nullptr);

/// A drawn path (world metres) timed near time-optimally (TimingMethod::kNearOptimal): corners
/// rounded within 0.4 x `path.tolerance`, IK on one branch with continuous angles, TOPP-RA under
/// the velocity, acceleration and current-headroom limits, a C2 spline fitted to that profile,
/// knots refined until the executed tool path and the drawing are within the tolerance of each
/// other both ways; then sampled. `timing.time_scale` stretches that timing; `timing.duration`
/// keeps the waypoint spline (L resampled points, L grown until the tolerance holds) where it can
/// meet the duration, else stretches the near-optimal timing; `path.points` asks for the waypoint
/// spline through that many points. The report carries the exact drawing's time-optimal bound.
PlannedTrajectory plan_drawn_path(const RobotParams& model, const std::vector<Segment>& drawing,
                                  const DrawnPathOptions& path, const TimingOptions& timing,
                                  const PlanProgress* progress = nullptr);

}  // namespace armop::planner
