// Obstacles at the level the operator touches them (issue 10): armop info lists what loaded,
// armop plan --auto plans around the obstacle scene's post (the CSV checked sample by sample
// against the scene's collision world), the direct move and scenario 1's drawing are rejected
// naming the first contact, no path / goal in collision / bad usage give their exit codes and
// messages, and a broken mesh is refused naming the file and the obstacle.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"
#include "armop/server/scene.hpp"
#include "cli_runner.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using test::run_armop;

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string scene_file() { return test::source_path("scenes/powercube-2dof/scene-obstacles.yaml"); }
std::string scene_flag() { return "--scene " + scene_file(); }

TEST(CliObstacles, InfoListsEachObstacle) {
  const fs::path dir = test::scratch_dir("obstacles_info");
  const auto r = run_armop("info " + scene_flag(), dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("obstacles: 3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("shelf: mesh "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("shelf.obj, 60 triangles, closed; bounds x [300.0, 480.0] y [250.0, 430.0]"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("post: box 60.0 x 400.0 x 200.0 mm"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rock.stl, 320 triangles, closed"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the arm sweeps |z| <= 60.0 mm"), std::string::npos) << r.out;
}

TEST(CliObstacles, AutoPlanGoesAroundThePostAndTheCsvIsCollisionFree) {
  const fs::path dir = test::scratch_dir("obstacles_auto");
  const std::string out = (dir / "traj.csv").string();
  const std::string points = " --from 0.6,0.5 --to -0.2,0.7";
  // The direct move hits the post.
  const auto direct = run_armop("plan " + scene_flag() + points + " --out " + out, dir);
  EXPECT_EQ(direct.exit_code, 1);
  EXPECT_NE(direct.err.find("the direct move collides: first contact at t = "), std::string::npos)
      << direct.err;
  EXPECT_NE(direct.err.find("obstacle 'post'"), std::string::npos) << direct.err;
  EXPECT_FALSE(fs::exists(out));

  const auto r = run_armop("plan " + scene_flag() + " --auto" + points + " --seed 3 --out " + out, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("Auto plan (rrtconnect"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Minimum clearance "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Planned "), std::string::npos) << r.out;
  const Trajectory t = parse_trajectory_csv(test::slurp(out), out);
  const Scene scene = load_scene(scene_file());
  ASSERT_TRUE(scene.collision);
  double worst = 1e9;
  for (const auto& s : t.samples) worst = std::min(worst, scene.collision->clearance(s.q).distance);
  EXPECT_GE(worst, scene.arm_collision.margin);
  EXPECT_LT((end_effector(scene.robot, t.samples.front().q) - Vec2(0.6, 0.5)).norm(), 1e-6);
  EXPECT_LT((end_effector(scene.robot, t.samples.back().q) - Vec2(-0.2, 0.7)).norm(), 1e-6);
  EXPECT_LT(t.samples.back().qd.norm(), 1e-9);

  // The same seed, the same CSV.
  const std::string again = (dir / "again.csv").string();
  ASSERT_EQ(run_armop("plan " + scene_flag() + " --auto" + points + " --seed 3 --out " + again, dir)
                .exit_code,
            0);
  EXPECT_EQ(test::slurp(out), test::slurp(again));
}

TEST(CliObstacles, NoPathGoalInCollisionAndBadUsage) {
  const fs::path dir = test::scratch_dir("obstacles_fail");
  const std::string out = " --out " + (dir / "traj.csv").string();
  // Below the shelf to above it: link 1 cannot pass the shelf (README).
  auto r = run_armop("plan " + scene_flag() + " --auto --from 0.6,0.2 --to 0.2,0.55 --elbow down "
                     "--time 0.2" + out, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--time: no collision-free path found within the planning time of 0.20 s"),
            std::string::npos)
      << r.err;
  r = run_armop("plan " + scene_flag() + " --auto --from 0.6,0.5 --to 0.39,0.34" + out, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--to: the goal is in collision"), std::string::npos) << r.err;
  r = run_armop("plan " + scene_flag() + " --auto --from 0.6,0.5 --to 2,0" + out, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("--to: goal "), std::string::npos) << r.err;
  r = run_armop("plan " + scene_flag() + " --auto --from 0.6,0.5 --to -0.2,0.7 --planner astar" + out, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--planner: unknown planner 'astar'"), std::string::npos) << r.err;
  r = run_armop("plan " + scene_flag() + " --from 0.6,0.5 --to -0.2,0.7 --time 1" + out, dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--time: applies to automatic plans (--auto) only"), std::string::npos) << r.err;
}

TEST(CliObstacles, EveryPlannerFromTheCli) {
  const fs::path dir = test::scratch_dir("obstacles_planners");
  // The optimising planners (RRT*, BIT*, PRM with the path-length objective) use their whole
  // budget; KPIECE needs more of one than the trees here.
  for (const auto& [p, time] : {std::pair{"rrtstar", "1"}, std::pair{"bitstar", "1"},
                                std::pair{"prm", "1"}, std::pair{"kpiece", "3"}}) {
    SCOPED_TRACE(p);
    const auto r = run_armop("plan " + scene_flag() + " --auto --from 0.6,0.5 --to -0.2,0.7 --planner " +
                                 p + " --time " + time + " --out " + (dir / "t.csv").string(),
                             dir);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find(std::string("Auto plan (") + p), std::string::npos) << r.out;
  }
}

TEST(CliObstacles, DrawingThroughTheShelfIsRejectedNamingTheContact) {
  const fs::path dir = test::scratch_dir("obstacles_drawn");
  const auto r = run_armop("plan " + scene_flag() + " --svg " +
                               test::source_path("scenes/powercube-2dof/scenario1.svg") +
                               " --path-id scenario1 --out " + (dir / "t.csv").string(),
                           dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("the drawing's executed trajectory collides: first contact at t = "),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("obstacle 'shelf' at ("), std::string::npos) << r.err;
}

TEST(CliObstacles, TemplateDrawsEachObstaclesCrossSection) {
  const fs::path dir = test::scratch_dir("obstacles_template");
  const std::string out = (dir / "t.svg").string();
  const auto r = run_armop("template " + scene_flag() + " --out " + out, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string svg = test::slurp(out);
  for (const char* name : {"shelf", "post", "rock"}) {
    EXPECT_NE(svg.find(std::string("inkscape:label=\"") + name +
                       " (within |z| &lt;= 60 mm of the arm's plane)\""),
              std::string::npos)
        << name;
  }
  // The shelf's board edge at world y = 430 mm appears as SVG y = -430 in the shelf's x range.
  EXPECT_NE(svg.find(",-430"), std::string::npos);
  // Without obstacles the layer stays empty.
  const auto plain = run_armop("template --scene " + test::source_path("scenes/powercube-2dof/scene.yaml") +
                                   " --out " + out, dir);
  ASSERT_EQ(plain.exit_code, 0) << plain.err;
  EXPECT_EQ(test::slurp(out).find("scene_obstacle"), std::string::npos);
}

TEST(CliObstacles, BrokenMeshNamesTheFileAndTheObstacle) {
  const fs::path dir = test::scratch_dir("obstacles_broken");
  write(dir / "bad.stl", "solid nothing\nendsolid nothing\n");
  for (const char* mesh : {"missing.stl", "bad.stl"}) {
    SCOPED_TRACE(mesh);
    write(dir / "scene.yaml",
                          "extends: " + scene_file() +
                              "\nobstacles:\n  - name: crate\n    mesh: " + mesh +
                              "\n    position: [0.5, 0.5, 0]\n");
    const auto r = run_armop("info --scene " + (dir / "scene.yaml").string(), dir);
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_NE(r.err.find("obstacles[0].mesh: obstacle 'crate': " + (dir / mesh).string()),
              std::string::npos)
        << r.err;
  }
}

}  // namespace
}  // namespace armop
