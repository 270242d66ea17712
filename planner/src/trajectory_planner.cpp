#include "armop/planner/trajectory_planner.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "armop/model/dynamics.hpp"

namespace armop::planner {
namespace {

constexpr double kTwoPi = 2.0 * RobotParams::kPi;

JointLimits limits_of(const RobotParams& p) {
  JointLimits l;
  l.qd_max = p.qd_max;
  l.qdd_max = p.qdd_max;
  return l;
}

void validate_timing(const TimingOptions& t) {
  // Infeasible rather than InvalidRequest: front ends have always reported a period the planner
  // cannot sample at as a failed plan, not as bad usage.
  if (!(t.dt > 0.0) || !std::isfinite(t.dt) || t.dt > 1.0) {
    throw PlanningError("controller period must be in (0, 1] s, got " + std::to_string(t.dt), "dt");
  }
}

JointSpline time_spline(const RobotParams& model, const std::vector<Vec2>& waypoints,
                        const TimingOptions& timing) {
  SplineTimingOptions o;
  o.time_scale = timing.time_scale;
  o.duration = timing.duration;
  return plan_time_optimal_spline(waypoints, limits_of(model), o);
}

// Fills the report fields that depend only on the sampled trajectory and the spline.
TrajectoryReport report_for(const RobotParams& model, const JointSpline& spline,
                            const Trajectory& traj, std::size_t waypoints) {
  TrajectoryReport r;
  r.duration = traj.duration();
  r.waypoints = waypoints;
  r.samples = traj.samples.size();
  const LimitUsage usage = limit_usage(spline, limits_of(model));
  r.qd_ratio = usage.qd_ratio;
  r.qdd_ratio = usage.qdd_ratio;
  r.min_manipulability = std::numeric_limits<double>::infinity();
  for (const TrajectorySample& s : traj.samples) {
    r.min_manipulability = std::min(r.min_manipulability, manipulability(model, s.q));
    const Vec2 ratio = s.u_ff.cwiseAbs().cwiseQuotient(model.u_max);
    r.u_ratio = r.u_ratio.cwiseMax(ratio);
    if (ratio.maxCoeff() > 1.0) ++r.samples_over_current_limit;
  }
  return r;
}

// Distance from p to the polyline vertices [first, last] (segments between them).
double distance_to_polyline(const Vec2& p, const Polyline& line, std::size_t first,
                            std::size_t last) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = first; i < last; ++i) {
    const Vec2 a = line[i], d = line[i + 1] - line[i];
    const double len2 = d.squaredNorm();
    const double s = len2 > 0.0 ? std::clamp((p - a).dot(d) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (a + s * d - p).norm());
  }
  if (first == last) best = (line[first] - p).norm();
  return best;
}

// One planning call's view of the caller's PlanProgress. A step maps its own fraction [0, 1] onto
// its share [lo, hi] of the whole call, so the joint-waypoint step reports the same way whether it
// is the whole call or the tail of a point-to-point move. The one place cancellation is checked.
class ProgressRange {
 public:
  explicit ProgressRange(const PlanProgress* progress) : progress_(progress) {}

  // Throws Error{Cancelled} if a stop was requested, else reports `fraction` of this range.
  void report(double fraction, std::string_view stage) const {
    if (progress_ == nullptr) return;
    if (progress_->cancel.stop_requested()) {
      throw Error(ErrorKind::Cancelled, "", "planning was cancelled");
    }
    if (progress_->report) progress_->report(map(fraction), stage);
  }

  // The part [a, b] of this range, 0 <= a < b <= 1, as a range of its own.
  [[nodiscard]] ProgressRange part(double a, double b) const {
    ProgressRange r = *this;
    r.lo_ = map(a);
    r.hi_ = map(b);
    return r;
  }

 private:
  // Measured back from hi_ so that fraction 1 lands on hi_ exactly, through any nesting: the last
  // report of a whole call is then 1, not 1 - ulp.
  [[nodiscard]] double map(double f) const { return hi_ - (1.0 - f) * (hi_ - lo_); }

  const PlanProgress* progress_;
  double lo_ = 0.0;
  double hi_ = 1.0;
};

// The tail every plan shares: sampling with u_ff (eq. 12), the limit check and the report.
void sample_and_check(const RobotParams& model, PlannedTrajectory& out, double dt,
                      std::size_t waypoints, const ProgressRange& progress) {
  progress.report(0.0, "sampling");
  out.trajectory = sample_spline(model, out.spline, dt);
  progress.report(0.6, "checking limits");
  check_trajectory_limits(model, out.trajectory);
  out.report = report_for(model, out.spline, out.trajectory, waypoints);
}

PlannedTrajectory joint_waypoints(const RobotParams& model, const std::vector<Vec2>& waypoints,
                                  const TimingOptions& timing, const ProgressRange& progress) {
  validate_timing(timing);
  progress.report(0.0, "timing");
  PlannedTrajectory out;
  out.spline = time_spline(model, waypoints, timing);
  sample_and_check(model, out, timing.dt, waypoints.size(), progress.part(0.5, 1.0));
  progress.report(1.0, "done");
  return out;
}

}  // namespace

Trajectory sample_spline(const RobotParams& model, const JointSpline& spline, double dt) {
  Trajectory traj;
  traj.dt = dt;
  const double T = spline.duration();
  std::size_t n = static_cast<std::size_t>(std::floor(T / dt + 1e-9));
  if (n * dt < T - 1e-12) ++n;  // one more sample so the trajectory reaches the end, at rest
  traj.samples.reserve(n + 1);
  for (std::size_t k = 0; k <= n; ++k) {
    TrajectorySample s;
    s.t = static_cast<double>(k) * dt;
    spline.evaluate(s.t, s.q, s.qd, s.qdd);
    s.u_ff = inverse_dynamics(model, s.q, s.qd, s.qdd);
    traj.samples.push_back(s);
  }
  if (traj.samples.size() < 2) {  // a zero-length move still needs two samples to be a trajectory
    TrajectorySample s = traj.samples.front();
    s.t = dt;
    traj.samples.push_back(s);
  }
  return traj;
}

PlannedTrajectory plan_joint_waypoints(const RobotParams& model, const std::vector<Vec2>& waypoints,
                                       const TimingOptions& timing, const PlanProgress* progress) {
  return joint_waypoints(model, waypoints, timing, ProgressRange(progress));
}

PlannedTrajectory plan_point_to_point(const RobotParams& model, const Vec2& from, const Vec2& to,
                                      Elbow elbow, const TimingOptions& timing,
                                      const PlanProgress* progress) {
  const ProgressRange whole(progress);
  whole.report(0.0, "inverse kinematics");
  // A boundary point such as full reach is a legitimate goal of a joint-space move.
  constexpr double kBoundaryTolerance = 1e-6;
  const IkResult a = inverse_kinematics(model, from, elbow, kBoundaryTolerance);
  if (!a.ok()) throw PlanningError("start " + a.message, "from");
  const IkResult b = inverse_kinematics(model, to, elbow, kBoundaryTolerance);
  if (!b.ok()) throw PlanningError("goal " + b.message, "to");
  return joint_waypoints(model, {a.q, b.q}, timing, whole.part(0.05, 1.0));
}

namespace {

// IK for every point on one branch, angles continuous (no 2 pi jumps), limits and singularity
// checked. `index_base` maps to the operator's numbering of the resampled points.
std::vector<Vec2> path_ik(const RobotParams& model, const Polyline& points,
                          const DrawnPathOptions& opt) {
  std::vector<Vec2> q(points.size());
  for (std::size_t j = 0; j < points.size(); ++j) {
    const IkResult ik = inverse_kinematics(model, points[j], opt.elbow);
    if (!ik.ok()) {
      throw PlanningError("path point " + std::to_string(j) + " of " +
                              std::to_string(points.size()) + ": " + ik.message,
                          "svg");
    }
    Vec2 qj = ik.q;
    if (j > 0) qj[0] += kTwoPi * std::round((q[j - 1][0] - qj[0]) / kTwoPi);
    if (!within_joint_limits(model, qj)) {
      throw PlanningError("path point " + std::to_string(j) + " " + format_point_mm(points[j]) +
                              ": following the path continuously needs alpha = " +
                              std::to_string(qj[0] / RobotParams::kDegToRad) +
                              " deg, outside the joint limits",
                          "svg");
    }
    if (std::abs(std::sin(qj[1])) < opt.min_sin_beta) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    ": near-singular (|det J| = %.2g m^2, beta = %.1f deg; the arm is almost "
                    "stretched or folded)",
                    manipulability(model, qj), qj[1] / RobotParams::kDegToRad);
      throw PlanningError("path point " + std::to_string(j) + " of " +
                              std::to_string(points.size()) + " " + format_point_mm(points[j]) +
                              buf,
                          "svg");
    }
    q[j] = qj;
  }
  return q;
}

// Max distance of the executed tool path (the spline, sampled densely in time) from the drawing.
// Between waypoints j and j+1 the tool should be near the drawing's arc-length window
// [s_j - h, s_j+1 + h] (h = one spacing); searching only there keeps this linear in the length.
double executed_deviation(const RobotParams& model, const JointSpline& spline,
                          const Polyline& dense, const std::vector<double>& dense_s,
                          double total_length, std::size_t L) {
  const double spacing = total_length / static_cast<double>(L - 1);
  const std::vector<double>& wt = spline.waypoint_times();
  const double T = spline.duration();
  const std::size_t n = std::max<std::size_t>(200, static_cast<std::size_t>(T / 0.001));
  double worst = 0.0;
  Vec2 q, qd, qdd;
  for (std::size_t i = 0; i <= n; ++i) {
    const double t = T * static_cast<double>(i) / static_cast<double>(n);
    spline.evaluate(t, q, qd, qdd);
    const Vec2 r = end_effector(model, q);
    // wt[0] = 0 <= t, so upper_bound is at least 1: j is the waypoint interval holding t.
    const auto after = std::upper_bound(wt.begin(), wt.end(), t) - wt.begin();
    const std::size_t j = std::min<std::size_t>(L - 2, static_cast<std::size_t>(after - 1));
    const double s_lo = static_cast<double>(j) * spacing - spacing;
    const double s_hi = static_cast<double>(j + 1) * spacing + spacing;
    const std::size_t first = static_cast<std::size_t>(std::max<long>(
        0, std::lower_bound(dense_s.begin(), dense_s.end(), s_lo) - dense_s.begin() - 1));
    const std::size_t last = std::min<std::size_t>(
        dense.size() - 1,
        static_cast<std::size_t>(std::upper_bound(dense_s.begin(), dense_s.end(), s_hi) -
                                 dense_s.begin()));
    worst = std::max(worst, distance_to_polyline(r, dense, first, last));
  }
  return worst;
}

}  // namespace

PlannedTrajectory plan_drawn_path(const RobotParams& model, const std::vector<Segment>& drawing,
                                  const DrawnPathOptions& opt, const TimingOptions& timing,
                                  const PlanProgress* progress) {
  validate_timing(timing);
  if (drawing.empty())
    throw PlanningError("the drawn path is empty", "svg", ErrorKind::InvalidInput);
  if (!(opt.tolerance > 0.0) || !std::isfinite(opt.tolerance)) {
    throw PlanningError("path tolerance must be > 0 m, got " + std::to_string(opt.tolerance),
                        "tolerance", ErrorKind::InvalidRequest);
  }
  if (opt.points && *opt.points < 2) {
    throw PlanningError(
        "the number of path points must be at least 2, got " + std::to_string(*opt.points),
        "points", ErrorKind::InvalidRequest);
  }
  const ProgressRange whole(progress);
  whole.report(0.0, "flattening the drawing");
  Polyline dense;
  try {
    dense = flatten(drawing, opt.tolerance / 20.0);
  } catch (const std::invalid_argument&) {
    // The drawing's segments are finite (the importer checks) and the chord error is positive,
    // so what flatten refuses is the number of points this tolerance needs on a drawing this long.
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "a tolerance of %.3g mm is too fine for a drawing this long; raise it",
                  opt.tolerance * 1e3);
    throw PlanningError(buf, "tolerance", ErrorKind::InvalidRequest);
  }
  std::vector<double> dense_s(dense.size(), 0.0);
  for (std::size_t i = 1; i < dense.size(); ++i) {
    dense_s[i] = dense_s[i - 1] + (dense[i] - dense[i - 1]).norm();
  }
  const double length = dense_s.back();
  if (!(length > 0.0)) {
    throw PlanningError("the drawn path has zero length", "svg", ErrorKind::InvalidInput);
  }

  // Start with one point per 50 mm and grow geometrically: deviation of a cubic spline through
  // points on a smooth curve falls like the fourth power of the spacing.
  std::size_t L =
      opt.points ? *opt.points
                 : std::max<std::size_t>(3, static_cast<std::size_t>(std::ceil(length / 0.05)) + 1);
  const ProgressRange rounds = whole.part(0.05, 0.85);
  for (int round = 0;; ++round) {
    // How many rounds the tolerance needs is not known in advance, so each takes half of what the
    // earlier ones left: the reports keep increasing however many there are.
    const double left = std::ldexp(1.0, -round);
    const ProgressRange this_round = rounds.part(1.0 - left, 1.0 - left / 2.0);
    const std::string of_l = "L = " + std::to_string(L) + ": ";
    this_round.report(0.0, of_l + "inverse kinematics");
    const Polyline pts = resample_count(dense, L);
    const std::vector<Vec2> q = path_ik(model, pts, opt);
    this_round.report(0.4, of_l + "timing");
    PlannedTrajectory out;
    out.spline = time_spline(model, q, timing);
    this_round.report(0.7, of_l + "path deviation");
    const double deviation = executed_deviation(model, out.spline, dense, dense_s, length, L);
    if (opt.points || deviation <= opt.tolerance) {
      sample_and_check(model, out, timing.dt, L, whole.part(0.85, 1.0));
      out.report.max_path_deviation = deviation;
      out.report.path_length = length;
      whole.report(1.0, "done");
      return out;
    }
    if (L >= opt.max_points) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "cannot follow the drawing within %.2f mm with up to %zu points (deviation "
                    "%.2f mm); draw a smoother path or raise the tolerance",
                    opt.tolerance * 1e3, L, deviation * 1e3);
      throw PlanningError(buf, "tolerance");
    }
    L = std::min(opt.max_points, static_cast<std::size_t>(std::ceil(static_cast<double>(L) * 1.5)));
  }
}

}  // namespace armop::planner
