#pragma once
// From a time-optimal profile to a trajectory the controller can use: a C2 rest-to-rest cubic
// joint spline (continuous qdd, which the feed-forward of eq. 12 needs) fitted to the profile.
//
// Knots are taken from the profile's grid every `knot_spacing` seconds (and at least every
// `max_knot_distance` of path parameter, and at every point where the profile comes to rest); the
// spline passes through the path's joint positions there at the profile's times. The optimal
// profile switches its acceleration abruptly (and starts at full acceleration from rest), which a
// C2 spline can only round, so the fit overshoots some limit near such switches. Where it does,
// checked exactly for qd and qdd (piece extrema) and densely for the current (eq. 12 every
// `current_check_step`), the limits are tightened locally, on the grid points of the offending
// segment and its neighbours, by the overshoot, and the profile is solved again (TOPP-RA with
// LimitScales): the re-timing stays dynamically consistent, so it does not push the error into
// the neighbours the way stretching single spline segments would. After `max_retiming_rounds`
// rounds a uniform stretch, if any is still needed, guarantees every limit.
//
// Allocation: allocates (offline). Errors: Error{InvalidRequest} on malformed input;
// PlanningError (Infeasible, "trajectory") if no stretch satisfies the current headroom.
#include <cstddef>
#include <vector>

#include "armop/planner/joint_spline.hpp"
#include "armop/planner/path_parameterization.hpp"

namespace armop::planner {

struct ProfileSplineOptions {
  double knot_spacing = 0.01;       ///< time between knots [s], > 0
  double max_knot_distance = 0.02;  ///< path parameter between knots [unit of s], > 0
  double current_check_step = 0.002;  ///< current check sample spacing [s], > 0
  int max_retiming_rounds = 30;       ///< local re-timing rounds before the uniform stretch
  double retiming_margin = 1.01;      ///< extra tightening per round beyond the overshoot, >= 1
};

struct ProfileSpline {
  JointSpline spline;
  std::vector<std::size_t> knots;  ///< grid index of each spline waypoint
  double optimal_duration = 0.0;   ///< [s] the path's own time-optimal profile (no tightening)
  TimeOptimalProfile profile;      ///< the final, locally tightened profile
  int retiming_rounds = 0;         ///< local rounds used
  double uniform_stretch = 1.0;    ///< the final uniform factor (1: none needed)
};

/// The time-optimal profile of `path` under `limits` (model null: no current limit), the spline
/// fitted to it and re-timed as described above.
[[nodiscard]] ProfileSpline fit_profile_spline(const JointPathSamples& path,
                                               const PathLimits& limits,
                                               const ProfileSplineOptions& options = {});

/// Largest |u_ff_j| / (headroom * u_max_j) over the spline, sampled every `step` seconds and at
/// every knot (0 when limits.model is null).
[[nodiscard]] double current_ratio(const JointSpline& spline, const PathLimits& limits,
                                   double step);

}  // namespace armop::planner
