#pragma once
// Planning around obstacles (issue 10): OMPL in joint space, timed by the planner's timing engine,
// densely re-checked.
//
// 1. OMPL problem: a RealVectorStateSpace over the joint limits; a state is valid when its
//    clearance (CollisionWorld) is at least margin + margin / 10; a motion (straight in joint
//    space) is checked by conservative advancement per part (CollisionWorld::free_advance: a
//    check where each part keeps clearance d_p vouches for the stretch within (d_p - margin) /
//    rate_p of it, link 1 moving |dq1| l1 per unit, link 2 and the tool |dq1| (l1 + l2) +
//    |dq2| l2): the end state first (its validity), then the stretches not yet vouched for at
//    their midpoints, breadth first, so no point of the arm comes closer than the margin
//    anywhere between checks, however thin an obstacle is. Exact solutions only.
// 2. The path is shortcut and its redundant vertices removed (PathSimplifier, a fixed sequence of
//    passes so that a seed gives the same result).
// 3. Timing: plan_joint_path (corners rounded by arcs as far as they keep 1.05 x the margin,
//    TOPP-RA, a C2 spline fitted to it); the waypoint spline through the vertices as the fallback.
// 4. Re-check of the timed trajectory with the same advancement in time (each part's speed
//    bound from the spline's peak joint speeds), every `recheck_step` where closer than that: a
//    spline leaves its path's corridor, so where the trajectory comes closer than the margin,
//    the corner nearest to it is rounded less (or the spline's knots made denser) and the path
//    timed again, until it is clean (the fallback: the midpoints of the polyline's segments
//    around that time added as waypoints).
// 5. Cartesian goals: both elbow branches; a branch no trajectory within the joint limits could
//    reach sooner than the best one found (each joint rest to rest at its limits) is skipped.
//
// Seeding: OMPL's random numbers come from one process-wide seed; calls are serialised by a mutex
// and each reseeds, so the same inputs and seed give the same plan (except with optimising
// planners, which use their whole time budget and so depend on the machine's speed).
//
// Errors: PlanningError with field "from" (start out of reach or in collision), "to" (goal out
// of reach or in collision) or "time" (no path within the time limit); Error(Cancelled) when the
// progress's stop is requested; Error(InvalidRequest, "planner") for an unknown planner name.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "armop/planner/collision.hpp"
#include "armop/planner/trajectory_planner.hpp"

namespace armop::planner {

enum class PlannerKind { kRrtConnect, kRrtStar, kBitStar, kPrm, kKpiece };
[[nodiscard]] const char* to_string(PlannerKind kind);  ///< "rrtconnect", "rrtstar", ...
/// Parses "rrtconnect", "rrtstar", "bitstar", "prm", "kpiece"; throws Error(InvalidRequest,
/// "planner") naming the choices otherwise.
[[nodiscard]] PlannerKind planner_from_string(const std::string& name);

struct AutoPlanOptions {
  PlannerKind planner = PlannerKind::kRrtConnect;
  double time_limit = 1.0;  ///< [s] of OMPL planning (shared by the goals tried), > 0
  std::uint32_t seed = 1;
  double recheck_step = 0.001;  ///< [s] the longest step of the trajectory re-check, > 0
  int max_recheck_rounds = 40;  ///< waypoint insertions before giving up
  /// The clearance [m] the rounded corners are sized for (checked along each arc); unset: 1.05 x
  /// the margin. Less than the margin lets the arcs cut into it, so that the re-check has to
  /// repair the timed trajectory (rounding the corners less): for testing that repair. The reach
  /// a corner keeps whatever happens is still sized for 1.05 x the margin.
  std::optional<double> corner_clearance;
};

/// The closest approach along a timed trajectory.
struct TrajectoryClearance {
  bool clean = true;        ///< clearance >= margin everywhere
  double min_distance = 0;  ///< [m] smallest clearance of the checked samples
  double t_min = 0.0;       ///< [s] where
  Clearance at_min;         ///< the contact there
  double t_first = 0.0;     ///< [s] first time below the margin (when !clean)
  Clearance first;          ///< its contact
  std::size_t checks = 0;   ///< clearance queries made
};

/// Checks `spline` against `world`: conservative advancement in time (exact in continuous time
/// given the joint speed bound `qd_bound`, each part by its own speed bound), steps of `max_step`
/// where the clearance cannot vouch for more.
[[nodiscard]] TrajectoryClearance check_trajectory(const CollisionWorld& world,
                                                   const JointSpline& spline, const Vec2& qd_bound,
                                                   double max_step = 0.001);

struct AutoPlanReport {
  PlannerKind planner = PlannerKind::kRrtConnect;
  double planning_time = 0.0;  ///< [s] wall time of OMPL planning and simplification
  double total_time = 0.0;     ///< [s] wall time including timing and re-check
  std::size_t path_vertices = 0;  ///< of the simplified OMPL path
  std::size_t waypoints = 0;      ///< timed (after re-check insertions)
  int recheck_rounds = 0;
  TrajectoryClearance clearance;  ///< of the final trajectory
  std::optional<Elbow> goal_elbow;  ///< Cartesian goals: the branch kept
  /// Goals planned for: a goal no trajectory within the joint limits could reach sooner than
  /// the best so far (rest to rest, each joint at its limits) is skipped.
  std::size_t goals_tried = 0;
};

struct AutoPlannedTrajectory {
  PlannedTrajectory planned;
  AutoPlanReport report;
  std::vector<Vec2> joint_path;  ///< the timed waypoints [rad]
};

/// From joint angles `start` to the nearest (shortest timed result) of `goals`, around the
/// obstacles of `world`. The timing uses world.robot().
[[nodiscard]] AutoPlannedTrajectory plan_joint_around_obstacles(
    const CollisionWorld& world, const Vec2& start, const std::vector<Vec2>& goals,
    const TimingOptions& timing, const AutoPlanOptions& options,
    const PlanProgress* progress = nullptr);

/// From tool position `from` (IK on `start_elbow`) to tool position `to` (both elbow branches
/// tried, the shorter timed result kept).
[[nodiscard]] AutoPlannedTrajectory plan_around_obstacles(const CollisionWorld& world,
                                                          const Vec2& from, const Vec2& to,
                                                          Elbow start_elbow,
                                                          const TimingOptions& timing,
                                                          const AutoPlanOptions& options,
                                                          const PlanProgress* progress = nullptr);

}  // namespace armop::planner
