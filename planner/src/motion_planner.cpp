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
    std::pair<ob::State*, double> last{nullptr, 0.0};
    return checkMotion(s1, s2, last);
  }

  bool checkMotion(const ob::State* s1, const ob::State* s2,
                   std::pair<ob::State*, double>& last_valid) const override {
    const Vec2 a = to_vec(s1), b = to_vec(s2);
    const double sweep = world_.sweep_bound(b - a);
    const double margin = world_.arm().margin;
    const double min_step = min_advance(world_);
    double t = 0.0;
    while (true) {
      const double c = world_.clearance(a + t * (b - a), check_tolerance(world_)).distance;
      if (c - margin < min_step) {
        fail(s1, s2, t, last_valid);
        return false;
      }
      if (sweep <= 0.0) {
        ++valid_;
        return true;
      }
      t += (c - margin) / sweep;
      if (t >= 1.0) {
        // The end state must itself be valid (a planner asks for motions into unchecked states).
        const double ce = world_.clearance(b, check_tolerance(world_)).distance;
        if (ce - margin < min_step) {
          fail(s1, s2, 1.0 - (ce > margin ? (ce - margin) / sweep : 0.0), last_valid);
          return false;
        }
        ++valid_;
        return true;
      }
    }
  }

 private:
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
           world.clearance(to_vec(s), check_tolerance(world)).distance >= needed;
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

// Time the polyline, re-check, insert midpoints where the spline strays, again.
AutoPlannedTrajectory time_and_recheck(const CollisionWorld& world, std::vector<Vec2> path,
                                       const TimingOptions& timing, const AutoPlanOptions& opt) {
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

}  // namespace

TrajectoryClearance check_trajectory(const CollisionWorld& world, const JointSpline& spline,
                                     const Vec2& qd_bound, double max_step) {
  TrajectoryClearance out;
  out.min_distance = std::numeric_limits<double>::infinity();
  const double margin = world.arm().margin;
  const double speed = world.sweep_bound(qd_bound);  // [m/s] bound on any arm point's speed
  const double T = spline.duration();
  Vec2 q, qd, qdd;
  for (double t = 0.0;; ) {
    spline.evaluate(t, q, qd, qdd);
    const Clearance c = world.clearance(q);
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
    if (c.distance > margin && speed > 0.0) step = std::max(step, (c.distance - margin) / speed);
    if (!std::isfinite(step)) step = T;
    t = std::min(T, t + step);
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
  best->report.goals_tried = free_goals.size();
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
