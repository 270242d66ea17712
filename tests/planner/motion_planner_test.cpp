// OMPL planning around obstacles: a randomized property test (seeded layouts; every returned
// trajectory checked independently of the planner's own re-check at 1 ms with the margin, its
// limits and rests at both ends), reproducibility of a seed, the messages for a start or goal in
// collision and for no path, the re-check against a brute-force sampling, and the re-check's
// repair of a timed trajectory that collides in round 0 (checked independently at 1 ms).
#include "armop/planner/motion_planner.hpp"

#include <gtest/gtest.h>

#include <random>

#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"

namespace armop::planner {
namespace {

ObstacleSpec sphere(const std::string& name, const Eigen::Vector3d& c, double r) {
  ObstacleSpec s;
  s.name = name;
  s.kind = ObstacleKind::kSphere;
  s.radius = r;
  s.position = c;
  return s;
}

ObstacleSpec box(const std::string& name, const Eigen::Vector3d& c, const Eigen::Vector3d& size) {
  ObstacleSpec s;
  s.name = name;
  s.kind = ObstacleKind::kBox;
  s.box = size;
  s.position = c;
  return s;
}

CollisionWorld world_of(const std::vector<ObstacleSpec>& specs) {
  std::vector<Obstacle> obstacles;
  for (const auto& s : specs) obstacles.push_back(make_obstacle(s));
  return CollisionWorld(RobotParams{}, ArmCollisionGeometry{}, std::move(obstacles));
}

// Independent check at 1 ms: clearance >= margin, limits, rest at both ends.
void expect_clean_and_within_limits(const CollisionWorld& world, const AutoPlannedTrajectory& p) {
  const JointSpline& s = p.planned.spline;
  const RobotParams& robot = world.robot();
  const double T = s.duration();
  Vec2 q, qd, qdd;
  double worst = 1e9;
  for (double t = 0.0; t <= T + 1e-12; t += 0.001) {
    s.evaluate(t, q, qd, qdd);
    worst = std::min(worst, world.clearance(q).distance);
    ASSERT_TRUE(within_joint_limits(robot, q)) << t;
    for (int j = 0; j < 2; ++j) {
      ASSERT_LE(std::abs(qd[j]), robot.qd_max[j] * (1 + 1e-6)) << t;
      ASSERT_LE(std::abs(qdd[j]), robot.qdd_max[j] * (1 + 1e-6)) << t;
    }
  }
  EXPECT_GE(worst, world.arm().margin);
  EXPECT_GE(worst, p.report.clearance.min_distance - 1e-3);  // the report's minimum is attained
  for (double t : {0.0, T}) {
    s.evaluate(t, q, qd, qdd);
    EXPECT_LT(qd.norm(), 1e-9) << t;
    EXPECT_LT(qdd.norm(), 1e-6) << t;
  }
  EXPECT_LT(p.planned.report.u_ratio.maxCoeff(), 1.0);
}

TEST(MotionPlanner, RandomLayoutsGiveCleanTimedTrajectories) {
  std::mt19937 rng(20261217);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const RobotParams robot;
  int solved = 0, attempts = 0;
  for (int layout = 0; layout < 12; ++layout) {
    SCOPED_TRACE(layout);
    // Two to three obstacles in the workspace disc, out of the shoulder's immediate reach.
    std::vector<ObstacleSpec> specs;
    const int n = 2 + layout % 2;
    for (int k = 0; k < n; ++k) {
      const double a = u(rng) * 2.0 * RobotParams::kPi, d = 0.45 + 0.3 * u(rng);
      const Eigen::Vector3d c(d * std::cos(a), 0.3 + d * std::sin(a), 0.0);
      if (k % 2 == 0) specs.push_back(sphere("s" + std::to_string(k), c, 0.04 + 0.05 * u(rng)));
      else specs.push_back(box("b" + std::to_string(k), c, Eigen::Vector3d(0.05 + 0.1 * u(rng), 0.05 + 0.1 * u(rng), 0.2)));
    }
    const CollisionWorld world = world_of(specs);
    // Random collision-free start and goal in joint space.
    const auto random_free = [&] {
      for (;;) {
        const Vec2 q(robot.q_min[0] + u(rng) * (robot.q_max[0] - robot.q_min[0]),
                     robot.q_min[1] + u(rng) * (robot.q_max[1] - robot.q_min[1]));
        if (world.clearance(q).distance > 2.0 * world.arm().margin) return q;
      }
    };
    const Vec2 start = random_free(), goal = random_free();
    AutoPlanOptions opt;
    opt.seed = 1 + layout;
    opt.time_limit = 2.0;
    ++attempts;
    try {
      const AutoPlannedTrajectory p = plan_joint_around_obstacles(world, start, {goal}, {}, opt);
      ++solved;
      EXPECT_TRUE(p.report.clearance.clean);
      EXPECT_LT((p.joint_path.front() - start).norm(), 1e-12);
      EXPECT_LT((p.joint_path.back() - goal).norm(), 1e-12);
      Vec2 q, qd, qdd;
      p.planned.spline.evaluate(p.planned.spline.duration(), q, qd, qdd);
      EXPECT_LT((q - goal).norm(), 1e-9);
      expect_clean_and_within_limits(world, p);
      // Timed near time-optimally (not the waypoint-spline fallback), against the polyline's
      // own bound (which stops at every corner; rounding the corners goes below it).
      EXPECT_EQ(p.planned.report.method, TimingMethod::kNearOptimal);
      EXPECT_GT(p.planned.report.bound, 0.0);
      EXPECT_LE(p.planned.report.bound_ratio(), 1.12);
    } catch (const PlanningError& e) {
      // A layout may separate start and goal (link 1 cannot pass an obstacle within its length);
      // then the answer must be that no path was found in time.
      EXPECT_EQ(e.field(), "time") << e.what();
    }
  }
  EXPECT_GE(solved, attempts * 2 / 3);
}

TEST(MotionPlanner, RandomEnclosedGoalsRunOutOfTime) {
  // Seeded random goal configurations, each boxed in by four balls: one on each side of the
  // middle of link 1 and of link 2, 15 mm beyond the links' capsules. The goal itself is valid,
  // but any motion of either link brings it within the margin of a ball, so no path leaves it.
  std::mt19937 rng(17122026);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const RobotParams robot;
  const ArmCollisionGeometry arm;
  int enclosed = 0;
  for (int layout = 0; layout < 4; ++layout) {
    SCOPED_TRACE(layout);
    const Vec2 goal(-2.0 + 4.0 * u(rng), (u(rng) < 0.5 ? -1.0 : 1.0) * (0.8 + 1.0 * u(rng)));
    const JointPoints jp = joint_points(robot, goal);
    std::vector<ObstacleSpec> specs;
    const double rb = 0.03, gap = 0.015;
    const auto beside = [&](const Vec2& a, const Vec2& b, double link_radius, const std::string& name) {
      const Vec2 mid = 0.5 * (a + b), n = Vec2(-(b - a).y(), (b - a).x()).normalized();
      for (double side : {-1.0, 1.0}) {
        const Vec2 c = mid + side * (link_radius + rb + gap) * n;
        specs.push_back(sphere(name + (side < 0 ? "-" : "+"), Eigen::Vector3d(c.x(), c.y(), 0.0), rb));
      }
    };
    beside(jp.shoulder, jp.elbow, arm.link_radius[0], "link1");
    beside(jp.elbow, jp.tool, arm.link_radius[1], "link2");
    const CollisionWorld world = world_of(specs);
    if (world.clearance(goal).distance < 0.012) continue;  // a ball touches the other link
    ++enclosed;
    Vec2 start;
    do {
      start = Vec2(robot.q_min[0] + u(rng) * (robot.q_max[0] - robot.q_min[0]),
                   robot.q_min[1] + u(rng) * (robot.q_max[1] - robot.q_min[1]));
    } while (world.clearance(start).distance < 0.02 || (start - goal).norm() < 0.5);
    AutoPlanOptions opt;
    opt.seed = 1 + layout;
    opt.time_limit = 0.2;
    try {
      (void)plan_joint_around_obstacles(world, start, {goal}, {}, opt);
      ADD_FAILURE() << "a path out of the enclosed goal";
    } catch (const PlanningError& e) {
      EXPECT_EQ(e.field(), "time");
      EXPECT_NE(std::string(e.what()).find("no collision-free path found within the planning "
                                           "time of 0.20 s (rrtconnect)"),
                std::string::npos)
          << e.what();
    }
  }
  EXPECT_GE(enclosed, 3);
}

TEST(MotionPlanner, SameSeedSamePlan) {
  const CollisionWorld world = world_of({box("wall", {0.45, 0.75, 0.0}, {0.1, 0.3, 0.2})});
  const Vec2 from(0.35, 0.95), to(-0.3, 0.9);
  AutoPlanOptions opt;
  opt.seed = 7;
  const AutoPlannedTrajectory a = plan_around_obstacles(world, from, to, Elbow::Up, {}, opt);
  const AutoPlannedTrajectory b = plan_around_obstacles(world, from, to, Elbow::Up, {}, opt);
  ASSERT_EQ(a.joint_path.size(), b.joint_path.size());
  for (std::size_t i = 0; i < a.joint_path.size(); ++i) {
    EXPECT_EQ(a.joint_path[i], b.joint_path[i]) << i;
  }
  EXPECT_EQ(a.planned.report.duration, b.planned.report.duration);
}

TEST(MotionPlanner, FreeSpaceIsTheDirectMove) {
  const CollisionWorld world = world_of({sphere("far", {0.0, 0.3, 2.0}, 0.1)});
  AutoPlanOptions opt;
  const Vec2 a(-0.5, 0.3), b(0.4, -0.6);
  const AutoPlannedTrajectory p = plan_joint_around_obstacles(world, a, {b}, {}, opt);
  EXPECT_EQ(p.joint_path.size(), 2u);
  EXPECT_EQ(p.report.recheck_rounds, 0);
  // The direct joint-space move, timed near time-optimally: faster than the waypoint spline's
  // move, within a few per cent of the same TOPP-RA bound.
  const PlannedTrajectory direct = plan_joint_waypoints(world.robot(), {a, b}, {});
  EXPECT_EQ(p.planned.report.method, TimingMethod::kNearOptimal);
  EXPECT_LT(p.planned.report.duration, direct.report.duration);
  EXPECT_NEAR(p.planned.report.bound, direct.report.bound, 1e-12);
  EXPECT_GE(p.planned.report.bound_ratio(), 1.0);
  EXPECT_LE(p.planned.report.bound_ratio(), 1.1);
}

TEST(MotionPlanner, StartOrGoalInCollisionIsNamed) {
  // A box around the tool of the horizontal arm.
  const CollisionWorld world = world_of({box("crate", {0.7636, 0.3, 0.0}, {0.2, 0.2, 0.2})});
  const Vec2 blocked(-0.5 * RobotParams::kPi, 0.0), free(0.3, 0.2);
  try {
    (void)plan_joint_around_obstacles(world, blocked, {free}, {}, {});
    ADD_FAILURE();
  } catch (const PlanningError& e) {
    EXPECT_EQ(e.field(), "from");
    EXPECT_NE(std::string(e.what()).find("start is in collision"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("'crate'"), std::string::npos) << e.what();
  }
  try {
    (void)plan_joint_around_obstacles(world, free, {blocked}, {}, {});
    ADD_FAILURE();
  } catch (const PlanningError& e) {
    EXPECT_EQ(e.field(), "to");
    EXPECT_NE(std::string(e.what()).find("goal is in collision"), std::string::npos) << e.what();
  }
  try {
    (void)plan_around_obstacles(world, Vec2(0.3, 0.3), Vec2(2.0, 0.3), Elbow::Up, {}, {});
    ADD_FAILURE();
  } catch (const PlanningError& e) {
    EXPECT_EQ(e.field(), "to");
    EXPECT_NE(std::string(e.what()).find("goal"), std::string::npos) << e.what();
  }
}

TEST(MotionPlanner, SeparatedGoalRunsOutOfTime) {
  // A block at the shoulder's height within link 1's length: link 1 can never point at it, and
  // the joint limits (alpha within +-170 deg) keep it from going round the other way, so the arm
  // pointing up cannot reach the arm pointing down to the right.
  const CollisionWorld world = world_of({box("block", {0.4, 0.3, 0.0}, {0.1, 0.1, 0.2})});
  const Vec2 up(0.0, 0.0), down_right(-2.6, 0.0);
  ASSERT_GT(world.clearance(up).distance, 0.02);
  ASSERT_GT(world.clearance(down_right).distance, 0.02);
  AutoPlanOptions opt;
  opt.time_limit = 0.2;
  try {
    (void)plan_joint_around_obstacles(world, up, {down_right}, {}, opt);
    ADD_FAILURE();
  } catch (const PlanningError& e) {
    EXPECT_EQ(e.field(), "time");
    EXPECT_NE(std::string(e.what()).find("no collision-free path found within the planning time"),
              std::string::npos)
        << e.what();
  }
  // Down to the left is on the same side of the block: found.
  const AutoPlannedTrajectory p = plan_joint_around_obstacles(world, up, {Vec2(2.6, 0.0)}, {}, opt);
  expect_clean_and_within_limits(world, p);
}

TEST(MotionPlanner, RecheckAgreesWithBruteForceSampling) {
  const CollisionWorld world = world_of({sphere("ball", {0.3, 0.75, 0.0}, 0.08)});
  // A direct move that sweeps link 2 through the ball.
  const PlannedTrajectory p = plan_joint_waypoints(world.robot(), {Vec2(-0.9, -0.6), Vec2(0.9, -0.2)}, {});
  const TrajectoryClearance c = check_trajectory(world, p.spline, world.robot().qd_max);
  double first = -1.0;
  Vec2 q, qd, qdd;
  for (double t = 0.0; t <= p.spline.duration(); t += 1e-4) {
    p.spline.evaluate(t, q, qd, qdd);
    if (world.clearance(q).distance < world.arm().margin) {
      first = t;
      break;
    }
  }
  ASSERT_GE(first, 0.0) << "the move should collide";
  EXPECT_FALSE(c.clean);
  EXPECT_NEAR(c.t_first, first, 1.1e-3);
  EXPECT_LT(c.checks, static_cast<std::size_t>(p.spline.duration() / 1e-3) + 2);
}

TEST(MotionPlanner, RecheckRepairsATrajectoryThatCollidesInRoundZero) {
  // Corners sized for a clearance of 0 (instead of 1.05 x the margin): the arcs cut into the
  // margin, so the first timed trajectory collides and the re-check has to repair it (the
  // corner nearest to the contact rounded less, or denser knots) until it is clean.
  // A block below the shoulder to the right; the arm swings round it from one side to the other
  // (a layout the random search of the property test above turned up).
  const CollisionWorld world = world_of({box("block", {0.584, 0.052, 0.0}, {0.108, 0.183, 0.2})});
  const Vec2 start(1.9545, 0.4244), goal(-2.2263, -2.2602);
  AutoPlanOptions opt;
  opt.seed = 3;
  // With the corners sized for 1.05 x the margin (the default) round 0 is clean.
  const AutoPlannedTrajectory plain = plan_joint_around_obstacles(world, start, {goal}, {}, opt);
  EXPECT_EQ(plain.report.recheck_rounds, 0);
  opt.corner_clearance = 0.0;
  const AutoPlannedTrajectory p = plan_joint_around_obstacles(world, start, {goal}, {}, opt);
  ASSERT_GE(p.report.recheck_rounds, 1) << "round 0 came out clean: nothing was repaired";
  EXPECT_EQ(p.planned.report.method, TimingMethod::kNearOptimal);  // repaired, not the fallback
  EXPECT_TRUE(p.report.clearance.clean);
  // Independently, at 1 ms with the margin: clean, within the limits, at rest at both ends.
  expect_clean_and_within_limits(world, p);
  // The same polyline with every corner rounded as far as its legs allow does collide (checked
  // at 1 ms, independently of the planner's re-check): the layout needs the repair.
  std::vector<double> reach(p.joint_path.size(), 0.0);
  for (std::size_t v = 1; v + 1 < p.joint_path.size(); ++v) {
    reach[v] = 0.5 * std::min((p.joint_path[v] - p.joint_path[v - 1]).norm(),
                              (p.joint_path[v + 1] - p.joint_path[v]).norm());
  }
  ASSERT_GE(p.joint_path.size(), 3u);
  JointPathOptions shape;
  shape.corner_reach = reach;
  const PlannedTrajectory rounded = plan_joint_path(world.robot(), p.joint_path, shape, {});
  double worst = 1e9;
  Vec2 q, qd, qdd;
  for (double t = 0.0; t <= rounded.spline.duration(); t += 0.001) {
    rounded.spline.evaluate(t, q, qd, qdd);
    worst = std::min(worst, world.clearance(q).distance);
  }
  EXPECT_LT(worst, world.arm().margin);
  // Faster than stopping at every corner (the repair rounds the corners less, not away).
  EXPECT_LT(p.planned.report.bound_ratio(), 1.0);
}

TEST(MotionPlanner, UnknownPlannerIsInvalidRequest) {
  EXPECT_EQ(planner_from_string("bitstar"), PlannerKind::kBitStar);
  try {
    (void)planner_from_string("astar");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest);
    EXPECT_EQ(e.field(), "planner");
  }
}

TEST(MotionPlanner, EveryPlannerFindsAPathAroundAWall) {
  const CollisionWorld world = world_of({box("wall", {0.45, 0.75, 0.0}, {0.1, 0.3, 0.2})});
  for (PlannerKind k : {PlannerKind::kRrtConnect, PlannerKind::kRrtStar, PlannerKind::kBitStar,
                        PlannerKind::kPrm, PlannerKind::kKpiece}) {
    SCOPED_TRACE(to_string(k));
    AutoPlanOptions opt;
    opt.planner = k;
    opt.time_limit = 0.3;
    const AutoPlannedTrajectory p =
        plan_around_obstacles(world, Vec2(0.35, 0.95), Vec2(-0.3, 0.9), Elbow::Up, {}, opt);
    expect_clean_and_within_limits(world, p);
  }
}

}  // namespace
}  // namespace armop::planner
