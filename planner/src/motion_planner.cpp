#include "armop/planner/motion_planner.hpp"

#include <ompl/base/MotionValidator.h>
#include <ompl/base/ProjectionEvaluator.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/ScopedState.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/informedtrees/BITstar.h>
#include <ompl/geometric/planners/kpiece/KPIECE1.h>
#include <ompl/geometric/planners/prm/PRM.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "armop/planner/blended_path.hpp"

namespace armop::planner {

namespace ob = ompl::base;
namespace og = ompl::geometric;

const char* to_string(PlannerKind kind) {
  switch (kind) {
    case PlannerKind::kRrtConnect: return "rrtconnect";
    case PlannerKind::kRrtStar: return "rrtstar";
    case PlannerKind::kBitStar: return "bitstar";
    case PlannerKind::kPrm: return "prm";
    case PlannerKind::kKpiece: return "kpiece";
  }
  return "?";
}

PlannerKind planner_from_string(const std::string& name) {
  for (PlannerKind k : {PlannerKind::kRrtConnect, PlannerKind::kRrtStar, PlannerKind::kBitStar,
                        PlannerKind::kPrm, PlannerKind::kKpiece}) {
    if (name == to_string(k)) return k;
  }
  throw Error(ErrorKind::InvalidRequest, "planner",
              "unknown planner '" + name + "' (choose rrtconnect, rrtstar, bitstar, prm or kpiece)");
}

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

Vec2 to_vec(const ob::State* s) {
  const auto* r = s->as<ob::RealVectorStateSpace::StateType>();
  return Vec2(r->values[0], r->values[1]);
}

// The smallest step of the conservative advancement [m of arm displacement]: a state must keep
// this much more than the margin, so that every motion out of it can make progress.
double min_advance(const CollisionWorld& world) { return 0.1 * world.arm().margin; }

// The distance tolerance of the planner's clearance queries (lower bounds, so still exact
// guarantees): a twentieth of the margin.
double check_tolerance(const CollisionWorld& world) { return 0.05 * world.arm().margin; }

// Straight joint-space motions checked by conservative advancement (see the header).
class ClearanceMotionValidator : public ob::MotionValidator {
 public:
  ClearanceMotionValidator(const ob::SpaceInformationPtr& si, const CollisionWorld& world)
      : ob::MotionValidator(si), world_(world) {}

  bool checkMotion(const ob::State* s1, const ob::State* s2) const override {
    double prefix = 0.0;
    if (cover(to_vec(s1), to_vec(s2), prefix)) {
      ++valid_;
      return true;
    }
    ++invalid_;
    return false;
  }

  bool checkMotion(const ob::State* s1, const ob::State* s2,
                   std::pair<ob::State*, double>& last_valid) const override {
    double prefix = 0.0;
    if (cover(to_vec(s1), to_vec(s2), prefix)) {
      ++valid_;
      return true;
    }
    fail(s1, s2, prefix, last_valid);
    return false;
  }

 private:
  // Conservative advancement over the motion a + t (b - a), t in [0, 1]. A check at t, where
  // each part keeps its clearance d_p, vouches for every t' with |t' - t| <= min over parts of
  // (d_p - margin) / rate_p (CollisionWorld::free_advance; each part by its own bound: link 1
  // only turns about the shoulder). The end state is checked first, for validity (a planner asks
  // for motions into unchecked states): clearance >= margin + min_step. Then the stretches not
  // yet vouched for are checked at their midpoints, breadth first (so a motion through an
  // obstacle fails after few checks), until none is left. Every check must vouch for at least the
  // step a clearance of margin + min_step would under the whole arm's bound, so a motion always
  // makes progress; a check that does not fails the motion. `prefix`: how far from a the motion
  // is vouched for when it fails.
  bool cover(const Vec2& a, const Vec2& b, double& prefix) const {
    const double margin = world_.arm().margin, min_step = min_advance(world_);
    const Vec2 dq = b - a;
    const CollisionWorld::PartRates rates = world_.part_rates(dq);
    const double sweep = world_.sweep_bound(dq);
    const double min_t = sweep > 0.0 ? min_step / sweep : 0.0;
    const double tol = check_tolerance(world_);
    prefix = 0.0;
    // At level margin + min_step a non-negative advancement is the validity of b, and what it
    // allows is vouched for at the margin as well.
    const double end = world_.free_advance(b, rates, margin + min_step, tol, 1.0);
    if (!(end >= 0.0)) return false;
    std::vector<std::pair<double, double>> gaps;  // closed stretches [lo, hi], in check order
    if (end < 1.0) gaps.emplace_back(0.0, 1.0 - end);
    for (std::size_t k = 0; k < gaps.size(); ++k) {
      const auto [lo, hi] = gaps[k];
      const double mid = 0.5 * (lo + hi), half = 0.5 * (hi - lo);
      const double step = world_.free_advance(a + mid * dq, rates, margin, tol, std::max(half, min_t));
      if (!(step >= min_t)) {
        // Vouched for from a: up to the first stretch still open (gaps are disjoint; those
        // from index k on are the open ones).
        prefix = 1.0;
        for (std::size_t j = k; j < gaps.size(); ++j) prefix = std::min(prefix, gaps[j].first);
        return false;
      }
      if (step >= half) continue;
      gaps.emplace_back(lo, mid - step);
      gaps.emplace_back(mid + step, hi);
    }
    return true;
  }

  void fail(const ob::State* s1, const ob::State* s2, double t,
            std::pair<ob::State*, double>& last_valid) const {
    ++invalid_;
    last_valid.second = std::clamp(t, 0.0, 1.0);
    if (last_valid.first != nullptr) {
      si_->getStateSpace()->interpolate(s1, s2, last_valid.second, last_valid.first);
    }
  }

  const CollisionWorld& world_;
};

// The joints themselves as KPIECE's projection (OMPL 1.5's identity projection resizes an
// Eigen::Ref and asserts), cells a twentieth of each joint's range.
class JointProjection : public ob::ProjectionEvaluator {
 public:
  JointProjection(const ob::StateSpace* space, const RobotParams& robot)
      : ob::ProjectionEvaluator(space) {
    cellSizes_ = {(robot.q_max[0] - robot.q_min[0]) / 20.0, (robot.q_max[1] - robot.q_min[1]) / 20.0};
  }
  unsigned int getDimension() const override { return 2; }
  void project(const ob::State* state, Eigen::Ref<Eigen::VectorXd> projection) const override {
    const Vec2 q = to_vec(state);
    projection[0] = q[0];
    projection[1] = q[1];
  }
};

std::mutex& ompl_mutex() {
  static std::mutex m;
  return m;
}

ob::PlannerPtr make_planner(PlannerKind kind, const ob::SpaceInformationPtr& si) {
  switch (kind) {
    case PlannerKind::kRrtConnect: return std::make_shared<og::RRTConnect>(si);
    case PlannerKind::kRrtStar: return std::make_shared<og::RRTstar>(si);
    case PlannerKind::kBitStar: return std::make_shared<og::BITstar>(si);
    case PlannerKind::kPrm: return std::make_shared<og::PRM>(si);
    case PlannerKind::kKpiece: return std::make_shared<og::KPIECE1>(si);
  }
  return nullptr;
}

struct Progress {
  const PlanProgress* p;
  double last = -1.0;
  void report(double f, std::string_view stage) {
    if (p == nullptr) return;
    if (p->cancel.stop_requested()) throw Error(ErrorKind::Cancelled, "", "planning was cancelled");
    if (f <= last) return;
    last = f;
    if (p->report) p->report(f, stage);
  }
};

// One OMPL query; the simplified joint path or nothing.
std::optional<std::vector<Vec2>> ompl_path(const CollisionWorld& world, const Vec2& start,
                                           const Vec2& goal, const AutoPlanOptions& opt,
                                           double time_limit, const PlanProgress* progress) {
  const RobotParams& robot = world.robot();
  auto space = std::make_shared<ob::RealVectorStateSpace>(2);
  ob::RealVectorBounds bounds(2);
  for (int j = 0; j < 2; ++j) {
    bounds.setLow(j, robot.q_min[j]);
    bounds.setHigh(j, robot.q_max[j]);
  }
  space->setBounds(bounds);
  auto si = std::make_shared<ob::SpaceInformation>(space);
  const double needed = world.arm().margin + min_advance(world);
  si->setStateValidityChecker([&world, needed, si_raw = si.get()](const ob::State* s) {
    return si_raw->satisfiesBounds(s) &&
           world.clearance(to_vec(s), check_tolerance(world), needed).distance >= needed;
  });
  si->setMotionValidator(std::make_shared<ClearanceMotionValidator>(si, world));
  si->setup();
  auto pdef = std::make_shared<ob::ProblemDefinition>(si);
  ob::ScopedState<> s(space), g(space);
  s[0] = start[0];
  s[1] = start[1];
  g[0] = goal[0];
  g[1] = goal[1];
  pdef->setStartAndGoalStates(s, g, 1e-9);
  pdef->setOptimizationObjective(std::make_shared<ob::PathLengthOptimizationObjective>(si));
  ob::PlannerPtr planner = make_planner(opt.planner, si);
  if (opt.planner == PlannerKind::kKpiece) {
    planner->as<og::KPIECE1>()->setProjectionEvaluator(
        std::make_shared<JointProjection>(space.get(), robot));
  }
  planner->setProblemDefinition(pdef);
  planner->setup();
  const std::stop_token cancel = progress != nullptr ? progress->cancel : std::stop_token();
  const ob::PlannerTerminationCondition ptc = ob::plannerOrTerminationCondition(
      ob::timedPlannerTerminationCondition(time_limit),
      ob::PlannerTerminationCondition([cancel] { return cancel.stop_requested(); }));
  const ob::PlannerStatus status = planner->solve(ptc);
  if (cancel.stop_requested()) throw Error(ErrorKind::Cancelled, "", "planning was cancelled");
  if (status != ob::PlannerStatus::EXACT_SOLUTION || !pdef->hasExactSolution()) return std::nullopt;
  auto* path = pdef->getSolutionPath()->as<og::PathGeometric>();
  og::PathSimplifier simplifier(si);
  // A fixed sequence of passes (no time budget): reproducible for a seed.
  simplifier.reduceVertices(*path);
  simplifier.shortcutPath(*path);
  simplifier.reduceVertices(*path);
  simplifier.collapseCloseVertices(*path);
  std::vector<Vec2> out;
  for (std::size_t i = 0; i < path->getStateCount(); ++i) out.push_back(to_vec(path->getState(i)));
  out.front() = start;
  out.back() = goal;
  return out;
}

Vec2 joint_speed_bound(const PlannedTrajectory& p, const RobotParams& robot) {
  // The report's ratios are the spline's exact maxima.
  return Vec2(std::max(p.report.qd_ratio[0], 1e-9) * robot.qd_max[0],
              std::max(p.report.qd_ratio[1], 1e-9) * robot.qd_max[1]);
}

// The fallback timing: the waypoint spline through the polyline, re-checked; where the spline
// strays, the midpoints of the segments around that time become waypoints, and it is timed
// again.
AutoPlannedTrajectory waypoint_spline_and_recheck(const CollisionWorld& world,
                                                  std::vector<Vec2> path,
                                                  const TimingOptions& timing,
                                                  const AutoPlanOptions& opt) {
  AutoPlannedTrajectory out;
  for (int round = 0;; ++round) {
    out.planned = plan_joint_waypoints(world.robot(), path, timing);
    const TrajectoryClearance c = check_trajectory(
        world, out.planned.spline, joint_speed_bound(out.planned, world.robot()), opt.recheck_step);
    out.report.clearance = c;
    out.report.recheck_rounds = round;
    if (c.clean) break;
    if (round >= opt.max_recheck_rounds) {
      throw PlanningError("the timed trajectory still collides after " + std::to_string(round) +
                              " waypoint insertions: at t = " + std::to_string(c.t_first) +
                              " s " + world.describe(c.first),
                          "trajectory");
    }
    const std::vector<double>& times = out.planned.spline.waypoint_times();
    std::size_t k = 0;
    while (k + 2 < times.size() && times[k + 1] <= c.t_first) ++k;
    // Midpoints of segments k - 1, k, k + 1 (from the back, so indices stay valid).
    for (std::size_t seg = std::min(k + 1, path.size() - 2) + 1; seg-- > (k > 0 ? k - 1 : 0);) {
      if ((path[seg + 1] - path[seg]).norm() > 1e-9) {
        path.insert(path.begin() + static_cast<std::ptrdiff_t>(seg) + 1,
                    0.5 * (path[seg] + path[seg + 1]));
      }
    }
  }
  out.joint_path = std::move(path);
  out.report.waypoints = out.joint_path.size();
  return out;
}

// The clearance the rounded corners keep: the margin plus a twentieth of it, room for the fitted
// spline's own small deviation from the rounded path (which the timed re-check verifies).
double blend_level(const CollisionWorld& world) { return 1.05 * world.arm().margin; }

// K: sweep_bound(dq) <= K |dq| for any joint-space step dq (Cauchy-Schwarz), so a joint-space
// curve of length L moves no arm point by more than K L.
double displacement_per_radian(const CollisionWorld& world) {
  return std::hypot(world.sweep_bound(Vec2(1.0, 0.0)), world.sweep_bound(Vec2(0.0, 1.0)));
}

// Whether the arc of `blend` keeps blend_level everywhere: conservative advancement along it,
// each part by its own bound per radian of joint-space arc length.
bool blend_is_clear(const CollisionWorld& world, const BlendedPath& rounded,
                    const BlendedPath::Blend& blend, double level) {
  const CollisionWorld::PartRates rates = world.part_rates_per_radian();
  const double min_step = min_advance(world) / displacement_per_radian(world);
  for (double s = blend.s0;;) {
    const double step = world.free_advance(rounded.evaluate(s).p, rates, level,
                                           check_tolerance(world),
                                           std::max(blend.s1 - s, min_step));
    if (!(step >= min_step)) return false;
    if (s >= blend.s1) return true;
    s = std::min(blend.s1, s + step);
  }
}

// Corner reach for every vertex of `path`: as far as each arc stays clear (halving from half the
// shorter leg), at least what the vertex's own clearance guarantees: every arc point is within
// the reach of its vertex, so (c_vertex - level) / K keeps the level without a check.
// `arc_level` is the clearance the arcs are checked for (blend_level unless a test asks for
// less); the guaranteed reach always keeps blend_level.
std::vector<double> clear_corner_reach(const CollisionWorld& world, const std::vector<Vec2>& path,
                                       std::vector<double>& guaranteed, double arc_level) {
  const std::size_t n = path.size();
  const double level = blend_level(world);
  const double k = displacement_per_radian(world);
  std::vector<double> reach(n, 0.0);
  guaranteed.assign(n, 0.0);
  for (std::size_t v = 1; v + 1 < n; ++v) {
    const double half_leg =
        0.5 * std::min((path[v] - path[v - 1]).norm(), (path[v + 1] - path[v]).norm());
    // No arc reaches beyond half a leg: clearance beyond what that needs is not asked for.
    const double c = world.clearance(path[v], check_tolerance(world), level + k * half_leg).distance;
    guaranteed[v] = std::min(half_leg, std::max(0.0, (c - level) / k));
    reach[v] = half_leg;
  }
  constexpr int kHalvings = 12;
  for (int round = 0; round < kHalvings; ++round) {
    const BlendedPath rounded(path, 1e3, {}, reach);
    bool changed = false;
    for (const BlendedPath::Blend& b : rounded.blends()) {
      if (reach[b.vertex] <= guaranteed[b.vertex] ||
          blend_is_clear(world, rounded, b, arc_level)) {
        continue;
      }
      reach[b.vertex] = std::max(guaranteed[b.vertex], 0.5 * b.reach);
      changed = true;
    }
    if (!changed) return reach;
  }
  return guaranteed;
}

// The polyline timed near time-optimally (plan_joint_path) with its corners rounded as far as
// the clearance allows, re-checked densely in time; where the timed trajectory comes closer than
// the margin, the corner nearest to that configuration is rounded less (at last kept sharp) or,
// away from any corner, the spline gets knots twice as dense; then timed again. Nothing if that
// does not converge within the rounds (the caller falls back to the waypoint spline).
std::optional<AutoPlannedTrajectory> near_optimal_and_recheck(const CollisionWorld& world,
                                                              const std::vector<Vec2>& path,
                                                              const TimingOptions& timing,
                                                              const AutoPlanOptions& opt) {
  std::vector<double> guaranteed;
  JointPathOptions shape;
  shape.corner_reach =
      clear_corner_reach(world, path, guaranteed, opt.corner_clearance.value_or(blend_level(world)));
  AutoPlannedTrajectory out;
  // Corners are rounded no less than this before they are kept sharp [rad], knots no denser.
  constexpr double kMinReach = 1e-4;
  constexpr double kMinKnotSpacing = 1e-3;
  for (int round = 0; round <= opt.max_recheck_rounds; ++round) {
    try {
      out.planned = plan_joint_path(world.robot(), path, shape, timing);
    } catch (const PlanningError&) {
      return std::nullopt;  // e.g. the fitted spline overshoots a joint limit: the fallback's turn
    }
    const TrajectoryClearance c = check_trajectory(
        world, out.planned.spline, joint_speed_bound(out.planned, world.robot()), opt.recheck_step);
    out.report.clearance = c;
    out.report.recheck_rounds = round;
    if (c.clean) {
      out.joint_path = path;
      out.report.waypoints = path.size();
      return out;
    }
    Vec2 q, qd, qdd;
    out.planned.spline.evaluate(c.t_first, q, qd, qdd);
    std::size_t nearest = 0;
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t v = 1; v + 1 < path.size(); ++v) {
      const double d = (path[v] - q).norm() - shape.corner_reach[v];
      if (shape.corner_reach[v] > 0.0 && d < best) best = d, nearest = v;
    }
    // Near a rounded corner (within its reach, plus the spline's stray): round it less.
    if (nearest != 0 && best <= shape.corner_reach[nearest]) {
      double& r = shape.corner_reach[nearest];
      const double g = guaranteed[nearest];
      r = r > 2.0 * g && r > 2.0 * kMinReach ? 0.5 * r : (r > g ? g : 0.0);
    } else if (shape.knot_spacing > kMinKnotSpacing) {
      shape.knot_spacing *= 0.5;
    } else {
      return std::nullopt;
    }
  }
  return std::nullopt;
}

// Near-optimal timing with its re-check; the waypoint spline if that does not come clean.
AutoPlannedTrajectory time_and_recheck(const CollisionWorld& world, const std::vector<Vec2>& path,
                                       const TimingOptions& timing, const AutoPlanOptions& opt) {
  if (std::optional<AutoPlannedTrajectory> fast = near_optimal_and_recheck(world, path, timing, opt)) {
    return std::move(*fast);
  }
  return waypoint_spline_and_recheck(world, path, timing, opt);
}

// A lower bound on the duration of any trajectory from rest at `a` to rest at `b` within the
// joint velocity and acceleration limits: each joint must cover its own distance, at best
// accelerating and braking at its limit (with a hair of slack for the limits' rounding).
double rest_to_rest_bound(const RobotParams& robot, const Vec2& a, const Vec2& b) {
  constexpr double kSlack = 1.0 + 1e-6;
  double bound = 0.0;
  for (int j = 0; j < 2; ++j) {
    const double d = std::abs(b[j] - a[j]);
    const double v = kSlack * robot.qd_max[j], acc = kSlack * robot.qdd_max[j];
    const double t = d >= v * v / acc ? d / v + v / acc : 2.0 * std::sqrt(d / acc);
    bound = std::max(bound, t);
  }
  return bound;
}

}  // namespace

TrajectoryClearance check_trajectory(const CollisionWorld& world, const JointSpline& spline,
                                     const Vec2& qd_bound, double max_step) {
  const double margin = world.arm().margin;
  const double speed = world.sweep_bound(qd_bound);  // [m/s] bound on any arm point's speed
  // [m/s] each part's own bound (its axis, which its clearance follows)
  const CollisionWorld::PartRates part_speed = world.part_rates(qd_bound);
  const double T = spline.duration();
  // Obstacle-part pairs farther than the closest approach so far, and far enough for a step of
  // kFarHorizon, need no exact distance (`far` false: every pair is queried).
  constexpr double kFarHorizon = 0.05;  // [s]
  const double tolerance = check_tolerance(world);
  const auto pass = [&](bool far) {
    TrajectoryClearance out;
    out.min_distance = std::numeric_limits<double>::infinity();
    Vec2 q, qd, qdd;
    for (double t = 0.0;;) {
      spline.evaluate(t, q, qd, qdd);
      const double enough = far ? std::max(out.min_distance, margin + speed * kFarHorizon)
                                : std::numeric_limits<double>::infinity();
      // Within the tolerance (a lower bound, so the steps stay exact); below the margin the
      // sample is decided without one.
      Clearance c = world.clearance(q, tolerance, enough);
      if (c.distance < margin) c = world.clearance(q, 0.0, enough);
      ++out.checks;
      if (c.distance < out.min_distance) {
        out.min_distance = c.distance;
        out.t_min = t;
        out.at_min = c;
      }
      if (c.distance < margin && out.clean) {
        out.clean = false;
        out.t_first = t;
        out.first = c;
      }
      if (t >= T) break;
      double step = max_step;
      if (c.distance > margin && speed > 0.0) {
        double free = std::numeric_limits<double>::infinity();
        for (std::size_t p = 0; p < part_speed.size(); ++p) {
          if (part_speed[p] > 0.0) free = std::min(free, (c.part_distance[p] - margin) / part_speed[p]);
        }
        step = std::max(step, free);
      }
      if (!std::isfinite(step)) step = T;
      t = std::min(T, t + step);
    }
    return out;
  };
  TrajectoryClearance out = pass(true);
  // The closest approach is exact unless the whole trajectory stayed that far (then it was only
  // bounded): check again exactly, which takes long steps out there.
  if (std::isfinite(out.min_distance) && out.at_min.bounded) {
    const std::size_t checks = out.checks;
    out = pass(false);
    out.checks += checks;
  }
  // The closest sample (within the tolerance) exactly, with its contact points.
  if (std::isfinite(out.min_distance) && out.min_distance >= margin) {
    Vec2 q, qd, qdd;
    spline.evaluate(out.t_min, q, qd, qdd);
    out.at_min = world.clearance(q);
    out.min_distance = out.at_min.distance;
    ++out.checks;
  }
  return out;
}

AutoPlannedTrajectory plan_joint_around_obstacles(const CollisionWorld& world, const Vec2& start,
                                                  const std::vector<Vec2>& goals,
                                                  const TimingOptions& timing,
                                                  const AutoPlanOptions& opt,
                                                  const PlanProgress* progress) {
  const auto t0 = Clock::now();
  Progress prog{progress};
  prog.report(0.0, "checking start and goal");
  if (!(opt.time_limit > 0.0) || !std::isfinite(opt.time_limit)) {
    throw Error(ErrorKind::InvalidRequest, "time", "the planning time must be > 0 s");
  }
  if (!(opt.recheck_step > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "time", "the re-check step must be > 0 s");
  }
  if (opt.corner_clearance && !(*opt.corner_clearance >= 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "corner_clearance", "the corner clearance must be >= 0 m");
  }
  const double needed = world.arm().margin + min_advance(world);
  const RobotParams& robot = world.robot();
  if (!within_joint_limits(robot, start)) {
    throw PlanningError("the start is outside the joint limits", "from");
  }
  const Clearance cs = world.clearance(start);
  if (cs.distance < needed) throw PlanningError("the start is in collision: " + world.describe(cs), "from");
  std::vector<Vec2> free_goals;
  std::string goal_problem;
  for (const Vec2& g : goals) {
    if (!within_joint_limits(robot, g)) {
      goal_problem = "the goal is outside the joint limits";
      continue;
    }
    const Clearance cg = world.clearance(g);
    if (cg.distance < needed) {
      goal_problem = "the goal is in collision: " + world.describe(cg);
      continue;
    }
    free_goals.push_back(g);
  }
  if (free_goals.empty()) throw PlanningError(goal_problem.empty() ? "no goal given" : goal_problem, "to");

  std::optional<AutoPlannedTrajectory> best;
  std::size_t best_goal = 0;
  double planning_time = 0.0;
  std::size_t vertices = 0;
  std::size_t tried = 0;
  for (std::size_t i = 0; i < free_goals.size(); ++i) {
    const double share = 0.9 / static_cast<double>(free_goals.size());
    prog.report(0.05 + share * static_cast<double>(i), "planning (" + std::string(to_string(opt.planner)) + ")");
    std::optional<std::vector<Vec2>> path;
    // The first goal (the start's branch) gets its share of the budget; once a path is known, a
    // later goal gets no more than 3x the time that one took (at least 50 ms): a path that is
    // much harder to find is rarely the shorter one.
    double budget = opt.time_limit / static_cast<double>(free_goals.size());
    if (best) budget = std::min(opt.time_limit - planning_time, std::max(0.05, 3.0 * planning_time));
    if (budget <= 0.0) break;
    // A goal that no trajectory within the joint limits could reach sooner than the best one
    // found is not planned for: it could not be kept.
    if (best && rest_to_rest_bound(robot, start, free_goals[i]) >= best->planned.report.duration) {
      continue;
    }
    ++tried;
    {
      const std::lock_guard lock(ompl_mutex());
      ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
      // Reseeds the generator every RNG created from now on draws its seed from.
      ompl::RNG::setSeed(opt.seed == 0 ? 1 : opt.seed);
      const auto tp = Clock::now();
      path = ompl_path(world, start, free_goals[i], opt, budget, progress);
      planning_time += seconds_since(tp);
    }
    if (!path) continue;
    prog.report(0.05 + share * (static_cast<double>(i) + 0.6), "timing and re-check");
    AutoPlannedTrajectory cand = time_and_recheck(world, *path, timing, opt);
    cand.report.path_vertices = path->size();
    if (!best || cand.planned.report.duration < best->planned.report.duration) {
      best = std::move(cand);
      best_goal = i;
      vertices = path->size();
    }
  }
  if (!best) {
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "no collision-free path found within the planning time of %.2f s (%s)%s",
                  opt.time_limit, to_string(opt.planner),
                  free_goals.size() < goals.size() ? "; the other goal branch is blocked" : "");
    throw PlanningError(buf, "time");
  }
  (void)best_goal;
  best->report.planner = opt.planner;
  best->report.planning_time = planning_time;
  best->report.path_vertices = vertices;
  best->report.goals_tried = tried;
  best->report.total_time = seconds_since(t0);
  prog.report(1.0, "done");
  return std::move(*best);
}

AutoPlannedTrajectory plan_around_obstacles(const CollisionWorld& world, const Vec2& from,
                                            const Vec2& to, Elbow start_elbow,
                                            const TimingOptions& timing,
                                            const AutoPlanOptions& opt,
                                            const PlanProgress* progress) {
  const RobotParams& robot = world.robot();
  constexpr double kBoundaryTolerance = 1e-6;
  const IkResult a = inverse_kinematics(robot, from, start_elbow, kBoundaryTolerance);
  if (!a.ok()) throw PlanningError("start " + a.message, "from");
  std::vector<Vec2> goals;
  std::vector<Elbow> elbows;
  std::string unreachable;
  for (Elbow e : {start_elbow, start_elbow == Elbow::Up ? Elbow::Down : Elbow::Up}) {
    const IkResult b = inverse_kinematics(robot, to, e, kBoundaryTolerance);
    if (!b.ok()) {
      unreachable = b.message;
      continue;
    }
    if (!goals.empty() && (goals.front() - b.q).norm() < 1e-9) continue;  // on the boundary
    goals.push_back(b.q);
    elbows.push_back(e);
  }
  if (goals.empty()) throw PlanningError("goal " + unreachable, "to");
  AutoPlannedTrajectory out = plan_joint_around_obstacles(world, a.q, goals, timing, opt, progress);
  for (std::size_t i = 0; i < goals.size(); ++i) {
    if ((goals[i] - out.joint_path.back()).norm() < 1e-9) out.report.goal_elbow = elbows[i];
  }
  return out;
}

}  // namespace armop::planner
