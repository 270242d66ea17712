// Collision geometry: clearance of the arm's capsules against primitives and meshes compared with
// hand-computed (closed-form) distances, a mesh against the same primitive (second method), the
// inside-a-closed-mesh case, the margin boundary, every mesh format with its triangle count, and
// broken meshes refused with the file named; the per-part conservative advancement against the
// closed form and against dense sampling of the motion (brute force).
#include "armop/planner/collision.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "test_meshes.hpp"

namespace armop::planner {
namespace {

constexpr double kPi = RobotParams::kPi;
// The arm horizontal to the right: shoulder (0, 0.3), elbow (0.35, 0.3), tool (0.7636, 0.3).
const Vec2 kHorizontal(-0.5 * kPi, 0.0);

ObstacleSpec box_at(const Eigen::Vector3d& size, const Eigen::Vector3d& pos) {
  ObstacleSpec s;
  s.name = "box";
  s.kind = ObstacleKind::kBox;
  s.box = size;
  s.position = pos;
  return s;
}

// A box written as an ASCII STL file `name`.stl under `dir`, and its obstacle (at the origin).
ObstacleSpec stl_box(const std::filesystem::path& dir, const std::string& name,
                     const test::BoxCorners& corners) {
  test::write_box_stl_ascii(dir / (name + ".stl"), corners);
  ObstacleSpec s;
  s.name = name;
  s.kind = ObstacleKind::kMesh;
  s.mesh_path = (dir / (name + ".stl")).string();
  return s;
}

double clearance_of(const ObstacleSpec& spec, const Vec2& q, ArmCollisionGeometry arm = {}) {
  std::vector<Obstacle> obstacles{make_obstacle(spec)};
  const CollisionWorld world(RobotParams{}, arm, std::move(obstacles));
  return world.clearance(q).distance;
}

TEST(Collision, BoxAboveTheHorizontalArmMatchesClosedForm) {
  // Box x in [0.4, 0.6], y in [0.5, 0.7]: link 2's capsule top is at y = 0.345 -> 0.155 m; link
  // 1's end cap (0.35, 0.3) r 0.05 to the corner (0.4, 0.5): hypot(0.05, 0.2) - 0.05 = 0.1562.
  std::vector<Obstacle> obstacles{make_obstacle(box_at({0.2, 0.2, 0.2}, {0.5, 0.6, 0.0}))};
  const CollisionWorld world(RobotParams{}, {}, std::move(obstacles));
  const Clearance c = world.clearance(kHorizontal);
  EXPECT_NEAR(c.distance, 0.155, 1e-6);
  EXPECT_EQ(c.part, ArmPart::kLink2);
  EXPECT_EQ(c.obstacle, 0u);
  EXPECT_FALSE(world.in_collision(kHorizontal));
}

TEST(Collision, SphereBesideThePlaneMatchesClosedForm) {
  // Centre (0.5, 0.3, 0.2), r 0.1: link 2's axis passes 0.2 below it -> 0.2 - 0.1 - 0.045.
  ObstacleSpec s;
  s.name = "ball";
  s.kind = ObstacleKind::kSphere;
  s.radius = 0.1;
  s.position = {0.5, 0.3, 0.2};
  EXPECT_NEAR(clearance_of(s, kHorizontal), 0.055, 1e-6);
}

TEST(Collision, CylinderAlongZMatchesClosedForm) {
  // Axis through (0.5, 0.42), r 0.05: 0.12 - 0.05 - 0.045.
  ObstacleSpec s;
  s.name = "post";
  s.kind = ObstacleKind::kCylinder;
  s.radius = 0.05;
  s.length = 0.2;
  s.position = {0.5, 0.42, 0.0};
  EXPECT_NEAR(clearance_of(s, kHorizontal), 0.025, 1e-6);
}

TEST(Collision, RotatedBoxCornerMatchesClosedForm) {
  // A 0.1 m cube turned 45 deg about z, centred 0.2 m above the tool: its lowest corner is
  // 0.1 / sqrt(2) below the centre, the tool sphere (r 0.03) the nearest part.
  ObstacleSpec s = box_at({0.1, 0.1, 0.1}, {0.7636, 0.5, 0.0});
  s.rpy_deg = {0.0, 0.0, 45.0};
  const double expected = 0.2 - 0.1 / std::sqrt(2.0) - 0.045;  // link 2 passes under the corner
  EXPECT_NEAR(clearance_of(s, kHorizontal), expected, 1e-6);
}

TEST(Collision, MarginBoundaryDecidesCollision) {
  ArmCollisionGeometry arm;
  arm.margin = 0.02;
  for (const double gap : {0.0199, 0.0201}) {
    // The box's bottom face gap above link 2's capsule.
    std::vector<Obstacle> obstacles{
        make_obstacle(box_at({0.1, 0.1, 0.1}, {0.55, 0.3 + 0.045 + gap + 0.05, 0.0}))};
    const CollisionWorld world(RobotParams{}, arm, std::move(obstacles));
    EXPECT_NEAR(world.clearance(kHorizontal).distance, gap, 1e-6);
    EXPECT_EQ(world.in_collision(kHorizontal), gap < arm.margin) << gap;
  }
}

TEST(Collision, PenetrationIsZeroClearanceAndNamesThePart) {
  std::vector<Obstacle> obstacles{make_obstacle(box_at({0.1, 0.1, 0.1}, {0.55, 0.3, 0.0}))};
  const CollisionWorld world(RobotParams{}, {}, std::move(obstacles));
  const Clearance c = world.clearance(kHorizontal);
  EXPECT_EQ(c.distance, 0.0);
  EXPECT_EQ(c.part, ArmPart::kLink2);
  const std::string msg = world.describe(c);
  EXPECT_NE(msg.find("link 2 touches obstacle 'box'"), std::string::npos) << msg;
}

TEST(Collision, MeshBoxEqualsPrimitiveBoxSecondMethod) {
  ObstacleSpec mesh =
      stl_box(test::mesh_scratch_dir("collision_mesh_box"), "mesh", test::BoxCorners(0.2, 0.1, 0.3));
  const ObstacleSpec prim = box_at({0.2, 0.1, 0.3}, {0.3, 0.55, 0.05});
  mesh.position = prim.position;
  for (const Vec2& q : {kHorizontal, Vec2(-1.0, 0.6), Vec2(-0.3, -1.2), Vec2(0.4, 1.0)}) {
    EXPECT_NEAR(clearance_of(mesh, q), clearance_of(prim, q), 1e-6) << q.transpose();
  }
}

TEST(Collision, ArmInsideAClosedMeshCollides) {
  // A 4 m cube around the whole arm: no surface contact, yet the arm is inside.
  const auto dir = test::mesh_scratch_dir("collision_inside");
  test::write_box_stl_ascii(dir / "room.stl", test::BoxCorners(4.0, 4.0, 4.0));
  test::write_box_stl_ascii(dir / "open.stl", test::BoxCorners(4.0, 4.0, 4.0), /*open=*/true);
  ObstacleSpec s;
  s.name = "room";
  s.kind = ObstacleKind::kMesh;
  s.mesh_path = (dir / "room.stl").string();
  const Obstacle closed = make_obstacle(s);
  EXPECT_TRUE(closed.closed);
  EXPECT_EQ(closed.surface.triangles.size(), 12u);
  const CollisionWorld world(RobotParams{}, {}, {closed});
  const Clearance c = world.clearance(kHorizontal);
  EXPECT_TRUE(c.inside);
  EXPECT_LT(c.distance, 0.0);
  // The nearest wall is x = 2, beyond link 2's end cap: -(distance to the surface).
  EXPECT_NEAR(c.distance, -(2.0 - 0.7636 - 0.045), 1e-6);
  EXPECT_TRUE(world.in_collision(kHorizontal));
  EXPECT_NE(world.describe(c).find("inside obstacle 'room'"), std::string::npos);

  // With a face missing the mesh encloses nothing: only the distance counts.
  s.mesh_path = (dir / "open.stl").string();
  const Obstacle open = make_obstacle(s);
  EXPECT_FALSE(open.closed);
  const CollisionWorld open_world(RobotParams{}, {}, {open});
  EXPECT_GT(open_world.clearance(kHorizontal).distance, 1.0);
}

TEST(Collision, PointInsideMeshByRayParity) {
  planner::TriangleMesh m;
  const test::BoxCorners b(1.0, 2.0, 3.0);
  for (const auto& v : b.v) m.vertices.emplace_back(v[0], v[1], v[2]);
  for (const auto& t : b.triangles()) m.triangles.push_back(t);
  EXPECT_TRUE(point_inside_mesh(m, {0.0, 0.0, 0.0}));
  EXPECT_TRUE(point_inside_mesh(m, {0.49, 0.99, -1.49}));
  EXPECT_FALSE(point_inside_mesh(m, {0.51, 0.0, 0.0}));
  EXPECT_FALSE(point_inside_mesh(m, {0.0, 0.0, 1.6}));
  EXPECT_TRUE(is_closed(m));
}

TEST(Collision, EveryFormatLoadsWithTheExpectedTriangleCount) {
  const auto dir = test::mesh_scratch_dir("collision_formats");
  const test::BoxCorners b(0.2, 0.4, 0.6);
  test::write_box_stl_ascii(dir / "a.stl", b);
  test::write_box_stl_binary(dir / "b.stl", b);
  test::write_box_obj(dir / "c.obj", b);
  test::write_box_ply(dir / "d.ply", b);
  test::write_box_dae(dir / "e.dae", b, 1.0);
  test::write_box_gltf(dir / "f.gltf", b, 1.0);
  for (const char* name : {"a.stl", "b.stl", "c.obj", "d.ply", "e.dae", "f.gltf"}) {
    SCOPED_TRACE(name);
    const LoadedMesh m = load_mesh_file((dir / name).string());
    EXPECT_EQ(m.mesh.triangles.size(), 12u);
    EXPECT_EQ(m.mesh.vertices.size(), 8u);  // welded
    EXPECT_TRUE(is_closed(m.mesh));
    Eigen::AlignedBox3d box;
    for (const auto& v : m.mesh.vertices) box.extend(v);
    EXPECT_NEAR(box.sizes().x(), 0.2, 1e-6);
    EXPECT_NEAR(box.sizes().y(), 0.4, 1e-6);
    EXPECT_NEAR(box.sizes().z(), 0.6, 1e-6);
    // The node translation of the COLLADA and glTF files is applied.
    const bool moved = std::string(name) == "e.dae" || std::string(name) == "f.gltf";
    EXPECT_NEAR(box.center().x(), moved ? 1.0 : 0.0, 1e-6);
  }
  EXPECT_EQ(load_mesh_file((dir / "b.stl").string()).dropped_degenerate, 1u);
}

TEST(Collision, ScaleAndPoseApplyToMeshes) {
  const auto dir = test::mesh_scratch_dir("collision_scale");
  test::write_box_obj(dir / "mm.obj", test::BoxCorners(100.0, 200.0, 300.0));  // millimetres
  ObstacleSpec s;
  s.name = "mm";
  s.kind = ObstacleKind::kMesh;
  s.mesh_path = (dir / "mm.obj").string();
  s.scale = Eigen::Vector3d::Constant(0.001);
  s.position = {0.5, 0.6, 0.7};
  s.rpy_deg = {0.0, 0.0, 90.0};  // x and y sizes swap
  const Obstacle o = make_obstacle(s);
  EXPECT_NEAR(o.bounds.sizes().x(), 0.2, 1e-9);
  EXPECT_NEAR(o.bounds.sizes().y(), 0.1, 1e-9);
  EXPECT_NEAR(o.bounds.center().z(), 0.7, 1e-9);
  EXPECT_NEAR(o.plane_distance(), 0.7 - 0.15, 1e-9);
}

TEST(Collision, BrokenMeshesAreRefusedNamingTheFile) {
  const auto dir = test::mesh_scratch_dir("collision_broken");
  test::write_text(dir / "empty.stl", "");
  test::write_text(dir / "garbage.obj", "this is not a mesh\n\x01\x02\x03");
  test::write_text(dir / "nothing.obj", "# only a comment\nv 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
  test::write_text(dir / "x.foo", "solid x\nendsolid x\n");
  // Four faces declared, three given, one naming vertex 10 of 4: assimp's triangulation used to
  // abort the process on it (found by the mesh fuzz target).
  test::write_text(dir / "bad-index.off", "OFF\n4 4 6\n0 0 0\n1 0 02 1\n3 0 1 3\n3 0 3 2\n"
                                          "3 10 1 3\n3 0 3 2\n3 1 2 3\n");
  for (const char* name :
       {"missing.stl", "empty.stl", "garbage.obj", "nothing.obj", "x.foo", "bad-index.off"}) {
    SCOPED_TRACE(name);
    const std::string path = (dir / name).string();
    try {
      (void)load_mesh_file(path);
      ADD_FAILURE() << "loaded";
    } catch (const MeshError& e) {
      EXPECT_EQ(e.kind(), ErrorKind::InvalidInput);
      EXPECT_EQ(e.field(), "mesh");
      EXPECT_EQ(std::string(e.what()).rfind(path, 0), 0u) << e.what();
    }
  }
}

TEST(Collision, SlabCrossSectionOfABoxIsItsFootprint) {
  TriangleMesh m;
  const test::BoxCorners b(0.2, 0.4, 1.0);
  for (const auto& v : b.v) m.vertices.emplace_back(v[0], v[1], v[2]);
  for (const auto& t : b.triangles()) m.triangles.push_back(t);
  // Only the four side faces reach into |z| <= 0.1; their projections are segments on the box's
  // outline (zero area), the top and bottom faces are outside the slab.
  const auto polys = slab_cross_section(m, 0.1);
  EXPECT_EQ(polys.size(), 8u);
  for (const auto& p : polys) {
    for (const Vec2& v : p) {
      EXPECT_NEAR(std::max(std::abs(v.x()) / 0.1, std::abs(v.y()) / 0.2), 1.0, 1e-9);
    }
  }
  // Shift the box out of the slab: nothing left.
  for (auto& v : m.vertices) v.z() += 0.7;
  EXPECT_TRUE(slab_cross_section(m, 0.1).empty());
}

TEST(Collision, AxisAlignedBoxWithToleranceIsTheClosedFormWithoutFcl) {
  // The same box as above: with a tolerance (the planner's checks) its distance comes from its
  // bounds, exactly the closed form, not a tolerance below it.
  std::vector<Obstacle> obstacles{make_obstacle(box_at({0.2, 0.2, 0.2}, {0.5, 0.6, 0.0}))};
  const CollisionWorld world(RobotParams{}, {}, std::move(obstacles));
  const Clearance c = world.clearance(kHorizontal, 0.0005);
  EXPECT_NEAR(c.distance, 0.155, 1e-9);
  EXPECT_FALSE(c.bounded);
  // Each part's own clearance: link 1's end cap to the corner, link 2; the tool sphere lies
  // inside link 2's capsule and is not checked.
  EXPECT_NEAR(c.part_distance[0], std::hypot(0.05, 0.2) - 0.05, 1e-9);
  EXPECT_NEAR(c.part_distance[1], 0.155, 1e-9);
  EXPECT_EQ(c.part_distance[2], std::numeric_limits<double>::infinity());
  // Turned, it is FCL's again: a lower bound within the tolerance.
  ObstacleSpec turned = box_at({0.2, 0.2, 0.2}, {0.5, 0.6, 0.0});
  turned.rpy_deg = {0.0, 0.0, 10.0};
  const CollisionWorld turned_world(RobotParams{}, {}, {make_obstacle(turned)});
  const double exact = turned_world.clearance(kHorizontal).distance;
  const double bounded = turned_world.clearance(kHorizontal, 0.0005).distance;
  EXPECT_LE(bounded, exact);
  EXPECT_GE(bounded, exact - 0.0005 - 1e-9);
  // Asked only whether it reaches 0.05 m: its bounds' distance, marked as a bound.
  const Clearance far = turned_world.clearance(kHorizontal, 0.0, 0.05);
  EXPECT_TRUE(far.bounded);
  EXPECT_GE(far.distance, 0.05);
  EXPECT_LE(far.distance, exact);
  EXPECT_FALSE(turned_world.clearance(kHorizontal).bounded);
}

TEST(Collision, FreeAdvanceIsTheClosedFormPerPart) {
  // Box above the horizontal arm: link 1 (0.1562 m away) and link 2 (0.155 m) see it; the tool
  // sphere lies inside link 2's capsule. Per unit of the motion link 1 moves |dq1| l1, link 2
  // |dq1| (l1 + l2) + |dq2| l2.
  std::vector<Obstacle> obstacles{make_obstacle(box_at({0.2, 0.2, 0.2}, {0.5, 0.6, 0.0}))};
  const CollisionWorld world(RobotParams{}, {}, std::move(obstacles));
  const double l1 = 0.35, l2 = 0.4136, level = 0.01;
  const double d1 = std::hypot(0.05, 0.2) - 0.05, d2 = 0.155;
  const auto rates_elbow = world.part_rates(Vec2(0.0, 1.0));
  EXPECT_NEAR(rates_elbow[0], 0.0, 1e-15);
  EXPECT_NEAR(rates_elbow[1], l2, 1e-12);
  // Only the elbow turns: link 1 stays put, link 2 decides.
  EXPECT_NEAR(world.free_advance(kHorizontal, rates_elbow, level, 0.0, 1e9), (d2 - level) / l2, 1e-9);
  // The shoulder turns: link 2's bound (0.7636 per radian) is the tighter one.
  const auto rates_shoulder = world.part_rates(Vec2(1.0, 0.0));
  EXPECT_NEAR(world.free_advance(kHorizontal, rates_shoulder, level, 0.0, 1e9),
              std::min((d1 - level) / l1, (d2 - level) / (l1 + l2)), 1e-9);
  // Per radian of any joint-space curve.
  const auto per_radian = world.part_rates_per_radian();
  EXPECT_NEAR(per_radian[0], l1, 1e-12);
  EXPECT_NEAR(per_radian[1], std::hypot(l1 + l2, l2), 1e-12);
  // A horizon below the advancement: at least the horizon, whatever was pruned.
  EXPECT_GE(world.free_advance(kHorizontal, rates_elbow, level, 0.0, 0.01), 0.01);
  // Closer than the level, or no motion.
  EXPECT_LT(world.free_advance(kHorizontal, rates_elbow, 0.2, 0.0, 1e9), 0.0);
  EXPECT_EQ(world.free_advance(kHorizontal, world.part_rates(Vec2::Zero()), level, 0.0, 1e9),
            std::numeric_limits<double>::infinity());
  // Inside a closed mesh: negative whatever the distances.
  const ObstacleSpec room = stl_box(test::mesh_scratch_dir("collision_advance_inside"), "room",
                                    test::BoxCorners(4.0, 4.0, 4.0));
  const CollisionWorld inside(RobotParams{}, {}, {make_obstacle(room)});
  EXPECT_LT(inside.free_advance(kHorizontal, rates_elbow, level, 0.0, 1e9), 0.0);
}

TEST(Collision, FreeAdvanceKeepsTheLevelAlongRandomMotionsBruteForce) {
  // Seeded random configurations and straight joint-space motions among a mesh, a turned box,
  // an axis-aligned box, a sphere and a cylinder: every configuration the advancement vouches
  // for, sampled every 1e-3 of the motion (and its last point), keeps the level by the exact
  // clearance; with a horizon the result is the same below it and at least the horizon above.
  ObstacleSpec mesh = stl_box(test::mesh_scratch_dir("collision_advance_random"), "block",
                              test::BoxCorners(0.12, 0.2, 0.3));
  mesh.position = {0.45, 0.55, 0.0};
  mesh.rpy_deg = {0.0, 20.0, 35.0};
  ObstacleSpec turned = box_at({0.1, 0.3, 0.2}, {-0.45, 0.35, 0.0});
  turned.rpy_deg = {0.0, 0.0, 25.0};
  ObstacleSpec ball;
  ball.name = "ball";
  ball.kind = ObstacleKind::kSphere;
  ball.radius = 0.07;
  ball.position = {0.1, 1.0, 0.03};
  ObstacleSpec post;
  post.name = "post";
  post.kind = ObstacleKind::kCylinder;
  post.radius = 0.04;
  post.length = 0.3;
  post.position = {0.4, -0.2, 0.0};
  std::vector<Obstacle> obstacles;
  for (const ObstacleSpec& s : {mesh, turned, box_at({0.06, 0.4, 0.2}, {-0.2, -0.3, 0.0}), ball, post}) {
    obstacles.push_back(make_obstacle(s));
  }
  const RobotParams robot;
  const CollisionWorld world(robot, {}, std::move(obstacles));
  std::mt19937 rng(20261218);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double level = 0.01;
  int vouched = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Vec2 q(robot.q_min[0] + u(rng) * (robot.q_max[0] - robot.q_min[0]),
                 robot.q_min[1] + u(rng) * (robot.q_max[1] - robot.q_min[1]));
    const Vec2 dq(u(rng) - 0.5, u(rng) - 0.5);
    const auto rates = world.part_rates(dq);
    const double tolerance = trial % 2 == 0 ? 0.0 : 0.0005;
    const double free = world.free_advance(q, rates, level, tolerance, 1e9);
    if (!(free >= 0.0)) {
      EXPECT_LT(world.clearance(q).distance, level + tolerance + 1e-12) << trial;
      continue;
    }
    ++vouched;
    const double reach = std::min(free, 2.0);
    for (double t = 0.0;; t = std::min(reach, t + 1e-3)) {
      ASSERT_GE(world.clearance(q + t * dq).distance, level - 1e-12) << trial << " t " << t;
      if (t >= reach) break;
    }
    for (double horizon : {0.5 * free, 2.0 * free}) {
      const double pruned = world.free_advance(q, rates, level, tolerance, horizon);
      if (free < horizon) EXPECT_NEAR(pruned, free, 1e-12) << trial;
      else EXPECT_GE(pruned, horizon) << trial;
    }
  }
  EXPECT_GE(vouched, 100);
}

}  // namespace
}  // namespace armop::planner
