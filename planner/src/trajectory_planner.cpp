#include "armop/planner/trajectory_planner.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <limits>
#include <sstream>
#include <string>

#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"
#include "armop/planner/blended_path.hpp"
#include "armop/planner/profile_spline.hpp"
#include "drawn_path_internal.hpp"

namespace armop::planner {
namespace {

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
  if (!(t.current_headroom > 0.0) || t.current_headroom > 1.0) {
    throw PlanningError("the current headroom must be in (0, 1] (a fraction of the motor's "
                        "current limit), got " + std::to_string(t.current_headroom),
                        "current_headroom", ErrorKind::InvalidRequest);
  }
}

// The operator's duration and time scale, checked before any work with the same checks and
// errors as the waypoint spline's (which it applies to a move that stands still).
void validate_time_options(const TimingOptions& timing) {
  SplineTimingOptions check;
  check.time_scale = timing.time_scale;
  check.duration = timing.duration;
  (void)plan_time_optimal_spline({Vec2::Zero(), Vec2::Zero()}, JointLimits{}, check);
}

PathLimits path_limits(const RobotParams& model, const TimingOptions& timing) {
  PathLimits l;
  l.qd_max = model.qd_max;
  l.qdd_max = model.qdd_max;
  l.model = &model;
  l.current_headroom = timing.current_headroom;
  return l;
}

// Stretches of the sampled trajectory where one limit is nearly reached (>= 97 %).
std::vector<LimitStretch> active_stretches(const RobotParams& model, const Trajectory& traj,
                                           double headroom) {
  constexpr double kActive = 0.97;
  std::vector<ActiveLimit> label(traj.samples.size(), ActiveLimit::kNone);
  for (std::size_t k = 0; k < traj.samples.size(); ++k) {
    const TrajectorySample& s = traj.samples[k];
    double best = kActive;
    for (int j = 0; j < 2; ++j) {
      const double ratios[3] = {std::abs(s.qd[j]) / model.qd_max[j],
                                std::abs(s.qdd[j]) / model.qdd_max[j],
                                std::abs(s.u_ff[j]) / (headroom * model.u_max[j])};
      const ActiveLimit kinds[3] = {j == 0 ? ActiveLimit::kVelocity1 : ActiveLimit::kVelocity2,
                                    j == 0 ? ActiveLimit::kAcceleration1
                                           : ActiveLimit::kAcceleration2,
                                    j == 0 ? ActiveLimit::kCurrent1 : ActiveLimit::kCurrent2};
      for (int c = 0; c < 3; ++c) {
        if (ratios[c] >= best) best = ratios[c], label[k] = kinds[c];
      }
    }
  }
  // A single sample between two equal neighbours takes their label (a blip, not a stretch).
  for (std::size_t k = 1; k + 1 < label.size(); ++k) {
    if (label[k - 1] == label[k + 1] && label[k] != label[k - 1]) label[k] = label[k - 1];
  }
  std::vector<LimitStretch> out;
  for (std::size_t k = 0; k < label.size(); ++k) {
    if (label[k] == ActiveLimit::kNone) continue;
    const double t = traj.samples[k].t;
    const double t_next = k + 1 < label.size() ? traj.samples[k + 1].t : t;
    if (!out.empty() && out.back().limit == label[k] && k > 0 && label[k - 1] == label[k]) {
      out.back().t1 = t_next;
    } else {
      out.push_back({t, t_next, label[k]});
    }
  }
  return out;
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
                            const Trajectory& traj, std::size_t waypoints, double headroom) {
  TrajectoryReport r;
  r.current_headroom = headroom;
  r.active_limits = active_stretches(model, traj, headroom);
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
void sample_and_check(const RobotParams& model, PlannedTrajectory& out, const TimingOptions& timing,
                      std::size_t waypoints, const ProgressRange& progress) {
  progress.report(0.0, "sampling");
  out.trajectory = sample_spline(model, out.spline, timing.dt);
  progress.report(0.6, "checking limits");
  check_trajectory_limits(model, out.trajectory);
  const TimingMethod method = out.report.method;
  const double bound = out.report.bound;
  out.report = report_for(model, out.spline, out.trajectory, waypoints, timing.current_headroom);
  out.report.method = method;
  out.report.bound = bound;
}

// The joint polyline through the waypoints as a path in joint space (s = joint-space distance),
// at rest at every interior waypoint (a corner in joint space).
JointPathSamples joint_polyline(const std::vector<Vec2>& waypoints, std::size_t per_leg) {
  JointPathSamples path;
  double s0 = 0.0;
  for (std::size_t k = 0; k + 1 < waypoints.size(); ++k) {
    const Vec2 d = waypoints[k + 1] - waypoints[k];
    const double len = d.norm();
    if (!(len > 0.0)) continue;
    if (!path.s.empty()) path.rest.push_back(path.s.size() - 1);
    for (std::size_t j = path.s.empty() ? 0 : 1; j <= per_leg; ++j) {
      const double f = static_cast<double>(j) / static_cast<double>(per_leg);
      path.s.push_back(s0 + f * len);
      path.q.push_back(waypoints[k] + f * d);
      path.dq.push_back(d / len);
      path.ddq.push_back(Vec2::Zero());
    }
    s0 += len;
  }
  return path;
}

// Slows `spline` down uniformly until its feed-forward current is within the headroom; returns
// the factor (1 if it already is).
double current_stretch(const JointSpline& spline, const PathLimits& limits) {
  double factor = 1.0;
  for (int attempt = 0; attempt < 40; ++attempt) {
    const double c = current_ratio(factor == 1.0 ? spline : stretched_in_time(spline, factor),
                                   limits, 0.002);
    if (c <= 1.0) return factor;
    factor *= std::sqrt(c) * (1.0 + 1e-4);
  }
  throw PlanningError("the move needs more feed-forward current than the headroom allows even "
                      "when slowed down (the arm's own weight); raise planning.current_headroom",
                      "trajectory");
}

void throw_below_minimum(double minimum, double requested) {
  std::ostringstream msg;
  msg << std::setprecision(std::numeric_limits<double>::max_digits10)
      << "the duration must be at least the minimum feasible duration " << minimum
      << " s of this move within the joint velocity, acceleration and current limits, got "
      << requested << " s";
  throw Error(ErrorKind::Infeasible, "duration", msg.str());
}

// The bound of a joint-space polyline: its TOPP-RA, resting at every waypoint.
double joint_polyline_bound(const std::vector<Vec2>& waypoints, const PathLimits& limits) {
  const JointPathSamples line = joint_polyline(waypoints, 400);
  return line.s.size() >= 2 ? time_optimal_profile(line, limits).duration() : 0.0;
}

// The waypoint spline (exact for two waypoints: its shape is fixed and only the scale is
// chosen), slowed down uniformly where the current headroom needs it.
PlannedTrajectory joint_waypoints(const RobotParams& model, const std::vector<Vec2>& waypoints,
                                  const TimingOptions& timing, const ProgressRange& progress) {
  validate_timing(timing);
  validate_time_options(timing);
  progress.report(0.0, "timing");
  const PathLimits limits = path_limits(model, timing);
  TimingOptions fastest = timing;
  fastest.duration.reset();
  fastest.time_scale = 1.0;
  const JointSpline optimal = time_spline(model, waypoints, fastest);
  progress.report(0.3, "current headroom");
  const double stretch = current_stretch(optimal, limits);
  const double minimum = optimal.duration() * stretch;
  PlannedTrajectory out;
  if (stretch == 1.0) {
    out.spline = timing.duration || timing.time_scale != 1.0
                     ? time_spline(model, waypoints, timing)
                     : optimal;
  } else {
    if (timing.duration && *timing.duration < minimum) throw_below_minimum(minimum, *timing.duration);
    const double factor =
        timing.duration ? *timing.duration / optimal.duration() : stretch * timing.time_scale;
    out.spline = stretched_in_time(optimal, factor);
  }
  progress.report(0.4, "time-optimal bound");
  out.report.bound = joint_polyline_bound(waypoints, limits);
  out.report.method = TimingMethod::kWaypointSpline;
  sample_and_check(model, out, timing, waypoints.size(), progress.part(0.5, 1.0));
  progress.report(1.0, "done");
  return out;
}

}  // namespace

Trajectory sample_spline(const RobotParams& model, const JointSpline& spline, double dt) {
  Trajectory traj;
  traj.dt = dt;
  const double T = spline.duration();
  // A trajectory is held in memory sample by sample: a duration (or time_scale) of 1e100 s must
  // be refused, not cast to a sample count (undefined beyond size_t; found by the HTTP fuzz
  // target). 10^7 samples are 5.5 h at 2 ms.
  constexpr double kMaxSamples = 1e7;
  if (!(T / dt < kMaxSamples)) {
    std::ostringstream msg;
    msg << "the trajectory would last " << T << " s, more than " << kMaxSamples
        << " samples at dt = " << dt << " s";
    throw PlanningError(msg.str(), "duration", ErrorKind::InvalidInput);
  }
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

// IK for every resampled point on one branch, angles continuous (no 2 pi jumps), limits and
// singularity checked; errors name the point by its index among the L.
std::vector<Vec2> path_ik(const RobotParams& model, const Polyline& points,
                          const DrawnPathOptions& opt) {
  std::vector<Vec2> q(points.size());
  for (std::size_t j = 0; j < points.size(); ++j) {
    const std::string where =
        "path point " + std::to_string(j) + " of " + std::to_string(points.size());
    q[j] = detail::ik_on_branch(model, points[j], j > 0 ? &q[j - 1] : nullptr, opt, where);
  }
  return q;
}

struct DrawnTiming {
  JointSpline spline;
  std::size_t waypoints = 0;
  detail::Deviation deviation;
};

// The waypoint spline through L points resampled from the drawing (the planner of issues 1-8),
// L growing until the executed path is within the tolerance both ways (unless opt.points fixes
// L). Progress: one "L = n: ..." round each.
DrawnTiming waypoint_spline_timing(const RobotParams& model, const detail::DensePath& dense,
                                   const DrawnPathOptions& opt, const TimingOptions& timing,
                                   const ProgressRange& rounds) {
  // Start with one point per 50 mm and grow geometrically: deviation of a cubic spline through
  // points on a smooth curve falls like the fourth power of the spacing.
  std::size_t L = opt.points ? *opt.points
                             : std::max<std::size_t>(
                                   3, static_cast<std::size_t>(std::ceil(dense.length() / 0.05)) + 1);
  for (int round = 0;; ++round) {
    // How many rounds the tolerance needs is not known in advance, so each takes half of what the
    // earlier ones left: the reports keep increasing however many there are.
    const double left = std::ldexp(1.0, -round);
    const ProgressRange this_round = rounds.part(1.0 - left, 1.0 - left / 2.0);
    const std::string of_l = "L = " + std::to_string(L) + ": ";
    this_round.report(0.0, of_l + "inverse kinematics");
    const Polyline pts = resample_count(dense.points, L);
    const std::vector<Vec2> q = path_ik(model, pts, opt);
    this_round.report(0.4, of_l + "timing");
    DrawnTiming out;
    out.spline = time_spline(model, q, timing);
    out.waypoints = L;
    this_round.report(0.7, of_l + "path deviation");
    std::vector<double> source(L);
    for (std::size_t j = 0; j < L; ++j) {
      source[j] = dense.length() * static_cast<double>(j) / static_cast<double>(L - 1);
    }
    out.deviation = detail::two_sided_deviation(model, out.spline, dense, source, opt.tolerance);
    if (opt.points || out.deviation.max() <= opt.tolerance) return out;
    if (L >= opt.max_points) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "cannot follow the drawing within %.2f mm with up to %zu points (deviation "
                    "%.2f mm); draw a smoother path or raise the tolerance",
                    opt.tolerance * 1e3, L, out.deviation.max() * 1e3);
      throw PlanningError(buf, "tolerance");
    }
    L = std::min(opt.max_points, static_cast<std::size_t>(std::ceil(static_cast<double>(L) * 1.5)));
  }
}

// Corners are rounded by at most this share of the tolerance; the rest is the spline's.
constexpr double kRoundingShare = 0.4;
// Grid of the time-optimal parameterisation: steps along the path [m] and turn within an arc.
constexpr double kGridStep = 1e-3;
constexpr double kGridTurn = 3.0 * RobotParams::kDegToRad;

// TOPP-RA along the drawing with its corners rounded within the tolerance, then the C2 spline
// fitted to that profile; the knots get denser until the executed path is within the tolerance.
DrawnTiming near_optimal_timing(const RobotParams& model, const detail::DensePath& dense,
                                const DrawnPathOptions& opt, const PathLimits& limits,
                                const ProgressRange& progress) {
  progress.report(0.0, "rounding corners");
  const BlendedPath rounded(dense.points, kRoundingShare * opt.tolerance);
  const std::vector<double> grid = rounded.grid(kGridStep, kGridTurn);
  progress.report(0.05, "inverse kinematics");
  const JointPathSamples path = detail::joint_path_along(model, rounded, grid, opt);
  ProfileSplineOptions fit;
  constexpr int kRounds = 6;
  for (int round = 0;; ++round) {
    const double left = std::ldexp(1.0, -round);
    const ProgressRange this_round = progress.part(0.4 + 0.6 * (1.0 - left),
                                                   0.4 + 0.6 * (1.0 - left / 2.0));
    char stage[80];
    std::snprintf(stage, sizeof stage, "knots every %.0f ms: ", fit.knot_spacing * 1e3);
    this_round.report(0.0, std::string(stage) + "time-optimal profile and spline");
    const ProfileSpline fitted = fit_profile_spline(path, limits, fit);
    this_round.report(0.5, std::string(stage) + "path deviation");
    std::vector<double> source;
    source.reserve(fitted.knots.size());
    for (std::size_t k : fitted.knots) source.push_back(rounded.source_arc_length(grid[k]));
    DrawnTiming out;
    out.deviation = detail::two_sided_deviation(model, fitted.spline, dense, source, opt.tolerance);
    out.spline = fitted.spline;
    out.waypoints = fitted.knots.size();
    if (out.deviation.max() <= opt.tolerance) return out;
    if (round + 1 == kRounds) {
      char buf[240];
      std::snprintf(buf, sizeof buf,
                    "cannot follow the drawing within %.2f mm (deviation %.2f mm with knots "
                    "every %.1f ms); draw a smoother path or raise the tolerance",
                    opt.tolerance * 1e3, out.deviation.max() * 1e3, fit.knot_spacing * 1e3);
      throw PlanningError(buf, "tolerance");
    }
    fit.knot_spacing *= 0.5;
    fit.max_knot_distance *= 0.5;
  }
}

// The time-optimal duration of the drawing exactly as drawn: TOPP-RA along the flattened
// drawing, which rests at every corner (a tangent jump) and follows curves with the curvature of
// their flattening.
double drawn_bound(const RobotParams& model, const std::vector<Segment>& drawing,
                   const detail::DensePath& dense, const DrawnPathOptions& opt,
                   const PathLimits& limits) {
  const BlendedPath exact(dense.points, opt.tolerance / 20.0,
                          corner_vertices(drawing, dense.points));
  const std::vector<double> grid = exact.grid(0.5 * kGridStep, kGridTurn);
  return time_optimal_profile(detail::joint_path_along(model, exact, grid, opt), limits)
      .duration();
}

}  // namespace

std::string describe_active_limits(const TrajectoryReport& r) {
  if (r.active_limits.empty() || !(r.duration > 0.0)) {
    return "No limit is reached (slower than time-optimal)";
  }
  std::vector<double> share(7, 0.0);
  for (const LimitStretch& s : r.active_limits) {
    share[static_cast<std::size_t>(s.limit)] += (s.t1 - s.t0) / r.duration;
  }
  std::vector<std::size_t> order;
  for (std::size_t k = 1; k < share.size(); ++k) {
    if (share[k] > 0.0) order.push_back(k);
  }
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return share[a] > share[b];
  });
  std::string out = "Limits active:";
  char buf[96];
  for (std::size_t i = 0; i < order.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%s %s %.0f %%", i == 0 ? "" : ",",
                  to_string(static_cast<ActiveLimit>(order[i])), share[order[i]] * 100.0);
    out += buf;
  }
  out += " of the time;";
  constexpr std::size_t kShown = 8;
  for (std::size_t i = 0; i < std::min(kShown, r.active_limits.size()); ++i) {
    const LimitStretch& s = r.active_limits[i];
    std::snprintf(buf, sizeof buf, "%s %.2f-%.2f s %s", i == 0 ? "" : ",", s.t0, s.t1,
                  to_string(s.limit));
    out += buf;
  }
  if (r.active_limits.size() > kShown) {
    out += ", ... (" + std::to_string(r.active_limits.size() - kShown) + " more)";
  }
  return out;
}

namespace {
// The joint-space grid of plan_joint_path [rad] and the fitted spline's knot distance [rad].
constexpr double kJointGridStep = 1e-2;
constexpr double kJointKnotDistance = 0.02;
// Caps the rounding by reach alone (BlendedPath also takes a deviation bound).
constexpr double kUnboundedDeviation = 1e3;
}  // namespace

PlannedTrajectory plan_joint_path(const RobotParams& model, const std::vector<Vec2>& waypoints,
                                  const JointPathOptions& opt, const TimingOptions& timing,
                                  const PlanProgress* progress) {
  validate_timing(timing);
  validate_time_options(timing);
  if (!opt.corner_reach.empty() && opt.corner_reach.size() != waypoints.size()) {
    throw Error(ErrorKind::InvalidRequest, "corner_reach",
                "plan_joint_path: corner_reach needs one entry per waypoint");
  }
  if (!(opt.knot_spacing > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "knot_spacing",
                "plan_joint_path: knot_spacing must be > 0");
  }
  const ProgressRange whole(progress);
  whole.report(0.0, "rounding corners");
  Polyline poly;
  std::vector<double> reach;
  for (std::size_t i = 0; i < waypoints.size(); ++i) {
    if (!poly.empty() && (waypoints[i] - poly.back()).norm() <= 1e-12) continue;
    poly.push_back(waypoints[i]);
    reach.push_back(opt.corner_reach.empty() ? 0.0 : opt.corner_reach[i]);
  }
  // A move that stands still has no path to parameterise: the waypoint spline holds it.
  if (poly.size() < 2) return joint_waypoints(model, waypoints, timing, whole);
  const BlendedPath rounded(poly, kUnboundedDeviation, {}, reach);
  const std::vector<double> grid = rounded.grid(kJointGridStep, kGridTurn);
  JointPathSamples samples;
  for (double s : grid) {
    const PathPoint pt = rounded.evaluate(s);
    samples.s.push_back(s);
    samples.q.push_back(pt.p);
    samples.dq.push_back(pt.tangent);
    samples.ddq.push_back(pt.curvature);
  }
  samples.rest = detail::rest_indices(rounded, grid);
  const PathLimits limits = path_limits(model, timing);
  whole.report(0.1, "time-optimal profile and spline");
  ProfileSplineOptions fit;
  fit.knot_spacing = opt.knot_spacing;
  fit.max_knot_distance = kJointKnotDistance;
  const ProfileSpline fitted = fit_profile_spline(samples, limits, fit);
  const double minimum = fitted.spline.duration();
  PlannedTrajectory out;
  if (timing.duration) {
    if (*timing.duration < minimum) throw_below_minimum(minimum, *timing.duration);
    out.spline = stretched_in_time(fitted.spline, *timing.duration / minimum);
  } else {
    out.spline = timing.time_scale != 1.0 ? stretched_in_time(fitted.spline, timing.time_scale)
                                          : fitted.spline;
  }
  whole.report(0.7, "time-optimal bound");
  out.report.bound = joint_polyline_bound(poly, limits);
  out.report.method = TimingMethod::kNearOptimal;
  sample_and_check(model, out, timing, fitted.knots.size(), whole.part(0.8, 1.0));
  whole.report(1.0, "done");
  return out;
}

const char* to_string(TimingMethod method) {
  return method == TimingMethod::kNearOptimal ? "near-optimal (TOPP-RA + C2 spline)"
                                              : "waypoint spline";
}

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
  validate_time_options(timing);
  const ProgressRange whole(progress);
  whole.report(0.0, "flattening the drawing");
  detail::DensePath dense;
  try {
    dense.points = flatten(drawing, opt.tolerance / 20.0);
  } catch (const Error&) {
    // The drawing's segments are finite (the importer checks) and the chord error is positive,
    // so what flatten refuses is the number of points this tolerance needs on a drawing this long.
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  "a tolerance of %.3g mm is too fine for a drawing this long; raise it",
                  opt.tolerance * 1e3);
    throw PlanningError(buf, "tolerance", ErrorKind::InvalidRequest);
  }
  dense.s.assign(dense.points.size(), 0.0);
  for (std::size_t i = 1; i < dense.points.size(); ++i) {
    dense.s[i] = dense.s[i - 1] + (dense.points[i] - dense.points[i - 1]).norm();
  }
  if (dense.points.size() < 2 || !(dense.length() > 0.0)) {
    throw PlanningError("the drawn path has zero length", "svg", ErrorKind::InvalidInput);
  }
  const PathLimits limits = path_limits(model, timing);

  DrawnTiming chosen;
  TimingMethod method = TimingMethod::kNearOptimal;
  if (opt.points) {
    // A fixed L is a request for the waypoint spline through those points.
    chosen = waypoint_spline_timing(model, dense, opt, timing, whole.part(0.05, 0.8));
    method = TimingMethod::kWaypointSpline;
  } else {
    const bool duration = timing.duration.has_value();
    DrawnTiming fast =
        near_optimal_timing(model, dense, opt, limits, whole.part(0.05, duration ? 0.4 : 0.8));
    const double minimum = fast.spline.duration();
    if (duration && *timing.duration < minimum) throw_below_minimum(minimum, *timing.duration);
    chosen = std::move(fast);
    if (duration) {
      // A requested duration keeps the waypoint spline when that spline can meet it within the
      // current headroom: the plans the controller results were tuned on stay what they were.
      // Otherwise (a duration between the near-optimal minimum and the waypoint spline's), the
      // near-optimal timing is slowed down uniformly.
      std::optional<DrawnTiming> classic;
      try {
        classic = waypoint_spline_timing(model, dense, opt, timing, whole.part(0.4, 0.8));
        if (current_ratio(classic->spline, limits, 0.002) > 1.0) classic.reset();
      } catch (const Error& e) {
        if (e.kind() == ErrorKind::Cancelled) throw;
        classic.reset();  // below its minimum, or it cannot meet the tolerance
      }
      if (classic) {
        chosen = std::move(*classic);
        method = TimingMethod::kWaypointSpline;
      } else {
        chosen.spline = stretched_in_time(chosen.spline, *timing.duration / minimum);
      }
    } else if (timing.time_scale != 1.0) {
      chosen.spline = stretched_in_time(chosen.spline, timing.time_scale);
    }
  }
  PlannedTrajectory out;
  out.spline = std::move(chosen.spline);
  whole.report(0.8, "time-optimal bound");
  out.report.bound = drawn_bound(model, drawing, dense, opt, limits);
  out.report.method = method;
  sample_and_check(model, out, timing, chosen.waypoints, whole.part(0.85, 1.0));
  const detail::Deviation& d = chosen.deviation;
  out.report.max_path_deviation = d.max();
  out.report.executed_deviation = d.executed;
  out.report.drawing_deviation = d.drawing;
  out.report.worst_deviation_at = d.executed >= d.drawing ? d.executed_at : d.drawing_at;
  out.report.path_length = dense.length();
  whole.report(1.0, "done");
  return out;
}

}  // namespace armop::planner
