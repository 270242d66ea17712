#pragma once
// Time-optimal path parameterisation (TOPP) by reachability analysis, after Pham & Pham, "A New
// Approach to Time-Optimal Path Parameterization Based on Reachability Analysis" (TOPP-RA, 2018).
//
// A geometric joint path q(s) on a grid s_0 < s_1 < ... < s_N is timed by the squared path speed
// x_i = sdot(s_i)^2 at every grid point and a constant path acceleration u_i = sddot on every
// interval, so that x_i+1 = x_i + 2 (s_i+1 - s_i) u_i. With qd = q' sdot and qdd = q' u + q'' x,
// every limit at grid point i is a condition on (u_i, x_i):
//   velocity      |q'_j| sqrt(x) <= qd_max_j                      (a cap on x)
//   acceleration  |q'_j u + q''_j x| <= qdd_max_j                 (linear in u and x)
//   current       |D^-1 (M q' u + (M q'' + k(q, q')) x - g(q) + T_fr(q' sqrt x))|_j
//                   <= headroom * u_max_j                          (eq. 12; linear in u)
// For a given x the admissible u form one interval, so the two passes of TOPP-RA need no LP:
//   backward: the largest controllable x_i (from which rest at s_N can still be reached) is found
//             by a monotone search per grid point, from x_N = 0;
//   forward:  from x_0 = 0, the largest admissible u_i that stays inside the controllable set.
// Each pass is one sweep over the grid, so the cost is linear in the number of grid points. The
// result is the time-optimal rest-to-rest timing of the grid problem (constraints enforced at the
// grid points, the standard collocation of TOPP-RA); it converges to the continuous optimum as the
// grid is refined.
//
// Allocation: every function allocates its result (planning is offline). Errors: PlanningError
// (Infeasible, field "trajectory") when some grid point cannot even be held at rest within the
// current headroom; Error{InvalidRequest} for malformed input (sizes, non-monotone grid, limits).
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "armop/model/robot_params.hpp"

namespace armop::planner {

/// A joint path sampled on a grid of its parameter (any monotone parameter; the planner uses the
/// tool's arc length [m]). All four vectors have the same size N + 1 >= 2.
struct JointPathSamples {
  std::vector<double> s;    ///< grid, strictly increasing [unit of s]
  std::vector<Vec2> q;      ///< q(s_i) [rad]
  std::vector<Vec2> dq;     ///< dq/ds at s_i [rad per unit of s]
  std::vector<Vec2> ddq;    ///< d2q/ds2 at s_i [rad per unit of s^2]
  /// Grid indices where the path must be passed at rest (a sharp corner: q' jumps there, so
  /// any speed would need an infinite acceleration). The two ends are always at rest.
  std::vector<std::size_t> rest;
};

/// Derivatives by finite differences of the joint points (second-order central differences on
/// the non-uniform grid, one-sided at the ends). `s` strictly increasing, same size as `q`, >= 3.
[[nodiscard]] JointPathSamples joint_path_from_points(std::vector<double> s, std::vector<Vec2> q);

/// The limits the timing keeps.
struct PathLimits {
  Vec2 qd_max{2.618, 2.618};  ///< |qd_j| bound [rad/s], finite and > 0
  Vec2 qdd_max{4.0, 4.0};     ///< |qdd_j| bound [rad/s^2], finite and > 0
  /// When set, also |u_ff_j| <= current_headroom * model->u_max_j with u_ff from eq. 12 of this
  /// model (friction included). Not owned; must outlive the call.
  const RobotParams* model = nullptr;
  double current_headroom = 0.8;  ///< fraction of the current limit, in (0, 1]
};

/// The limit that sets the pace on an interval of the grid.
enum class ActiveLimit : std::uint8_t {
  kNone,  ///< nothing binds (only at isolated points, e.g. where two phases meet)
  kVelocity1,
  kVelocity2,
  kAcceleration1,
  kAcceleration2,
  kCurrent1,
  kCurrent2,
};
/// "qd1", "qd2", "qdd1", "qdd2", "u1", "u2" or "none".
[[nodiscard]] const char* to_string(ActiveLimit limit);
/// The same limit in words for an operator: "joint 1 velocity", "joint 2 current", ...
[[nodiscard]] std::string describe(ActiveLimit limit);

/// The time-optimal timing of a JointPathSamples grid.
struct TimeOptimalProfile {
  std::vector<double> sd2;             ///< x_i = sdot^2 at each grid point, x_0 = x_N = 0
  std::vector<double> sdd;             ///< u_i on interval i (N entries)
  std::vector<double> t;               ///< time at each grid point [s], t_0 = 0
  std::vector<ActiveLimit> active;     ///< the binding limit on interval i (N entries)
  [[nodiscard]] double duration() const { return t.back(); }
};

/// Optional per-grid-point tightening of the limits, each entry in (0, 1]: `velocity` multiplies
/// qd_max, `acceleration` multiplies qdd_max (not the current bound: gravity does not scale with
/// the motion). Empty vectors mean 1.
struct LimitScales {
  std::vector<double> velocity;
  std::vector<double> acceleration;
};

/// TOPP-RA as described at the top of this header, rest to rest. Time on an interval is
/// 2 ds / (sdot_i + sdot_i+1), exact for constant u. `scales` (may be null) tightens the limits
/// locally; each non-empty vector must have one entry per grid point.
[[nodiscard]] TimeOptimalProfile time_optimal_profile(const JointPathSamples& path,
                                                      const PathLimits& limits,
                                                      const LimitScales* scales = nullptr);

/// Share of the duration each limit is active, in ActiveLimit order (kNone first), summing to 1.
[[nodiscard]] std::vector<double> active_shares(const TimeOptimalProfile& profile);

}  // namespace armop::planner
