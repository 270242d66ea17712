// `armop serve --scene scenes/powercube-2dof/scene-obstacles.yaml` over real HTTP on loopback, as a
// user of the API sees the obstacles (issue 10): /api/scene lists each obstacle's cross-section
// with the slab the arm sweeps and the collision settings; an auto plan around the post runs as a
// job with progress, its summary names the minimum clearance and where, and its trajectory CSV
// downloads and is collision-free against the scene's own collision world; the direct move that
// hits the post and a goal in collision end as failed plans with the planner's message; an auto
// plan is cancelled on request; bad auto options are a 400 before anything is queued; a viewer
// cannot plan.
//
// Waiting loops have generous bounds that only keep a broken server from hanging the suite; no
// assertion depends on how fast anything is.
// The model headers (Eigen) before httplib.h, whose system headers' macros break Eigen's.
#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"
#include "armop/server/scene.hpp"

#include <gtest/gtest.h>
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "armop/model/kinematics.hpp"
#include "armop/server/scene.hpp"
#include "armop/model/trajectory.hpp"
#include "cli_runner.hpp"
#include "http_client.hpp"
#include "serve_process.hpp"

namespace armop::test {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

std::string scene_file() { return source_path("scenes/powercube-2dof/scene-obstacles.yaml"); }

class HttpObstacles : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = scratch_dir(std::string("http_obstacles_") + info->name());
    server_ = std::make_unique<ServeProcess>(ARMOP_EXE, dir_ / "data",
                                             std::vector<std::string>{"--scene", scene_file()});
    op_ = bearer(server_->operator_token());
    viewer_ = bearer(server_->viewer_token());
  }
  httplib::Client client() const { return loopback_client(server_->port()); }
  /// Submits `req` (expects 202) and waits until the plan job ends: its final document.
  json plan(const json& req) {
    auto c = client();
    auto r = c.Post("/api/plans", op_, req.dump(), "application/json");
    EXPECT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
    if (!r || r->status != 202) return json();
    const std::string id = body_of(r).value("id", "");
    for (int i = 0; i < 1200; ++i) {
      auto g = c.Get("/api/plans/" + id, op_);
      if (!g || g->status != 200) break;
      const json doc = body_of(g);
      const std::string st = doc.value("status", "");
      if (st != "queued" && st != "running") return doc;
      std::this_thread::sleep_for(100ms);
    }
    ADD_FAILURE() << "plan " << id << " did not finish";
    return json();
  }

  std::filesystem::path dir_;
  std::unique_ptr<ServeProcess> server_;
  httplib::Headers op_, viewer_;
};

TEST_F(HttpObstacles, SceneListsTheObstaclesCrossSectionsAndCollisionSettings) {
  auto r = client().Get("/api/scene", viewer_);
  ASSERT_TRUE(r && r->status == 200);
  const json s = body_of(r);
  const json& c = s["collision"];
  EXPECT_DOUBLE_EQ(c["link_radius"][0].get<double>(), 0.05);
  EXPECT_DOUBLE_EQ(c["link_radius"][1].get<double>(), 0.045);
  EXPECT_DOUBLE_EQ(c["tool_radius"].get<double>(), 0.03);
  EXPECT_DOUBLE_EQ(c["margin"].get<double>(), 0.01);
  EXPECT_NEAR(c["slab_half_thickness"].get<double>(), 0.06, 1e-12);
  ASSERT_EQ(s["obstacles"].size(), 3u) << s["obstacles"].dump();
  const char* names[] = {"shelf", "post", "rock"};
  for (std::size_t i = 0; i < 3; ++i) {
    const json& o = s["obstacles"][i];
    EXPECT_EQ(o["name"], names[i]);
    ASSERT_FALSE(o["polygons"].empty()) << o["name"];
  }
  // The post is a box 60 x 400 mm at (-0.40, 0.20) through the slab: its sections span exactly
  // that rectangle (closed form).
  double x0 = 1e9, x1 = -1e9, y0 = 1e9, y1 = -1e9;
  for (const json& poly : s["obstacles"][1]["polygons"]) {
    EXPECT_GE(poly.size(), 3u);
    for (const json& v : poly) {
      x0 = std::min(x0, v[0].get<double>());
      x1 = std::max(x1, v[0].get<double>());
      y0 = std::min(y0, v[1].get<double>());
      y1 = std::max(y1, v[1].get<double>());
    }
  }
  EXPECT_NEAR(x0, -0.43, 1e-9);
  EXPECT_NEAR(x1, -0.37, 1e-9);
  EXPECT_NEAR(y0, 0.0, 1e-9);
  EXPECT_NEAR(y1, 0.40, 1e-9);
}

TEST_F(HttpObstacles, AutoPlanAroundThePostSucceedsAndItsCsvIsCollisionFree) {
  // The direct move hits the post: a failed plan naming the contact.
  const json direct = plan({{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}});
  ASSERT_EQ(direct.value("status", ""), "failed") << direct.dump();
  const std::string message = direct["error"]["error"].get<std::string>();
  EXPECT_NE(message.find("the direct move collides: first contact at t = "), std::string::npos)
      << message;
  EXPECT_NE(message.find("obstacle 'post'"), std::string::npos) << message;
  EXPECT_EQ(direct["error"]["field"], "trajectory");

  const json done =
      plan({{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"auto", true}, {"seed", 3}, {"time", 2}});
  ASSERT_EQ(done.value("status", ""), "done") << done.dump();
  const json& sum = done["summary"];
  EXPECT_NE(sum["text"].get<std::string>().find("Auto plan (rrtconnect"), std::string::npos);
  EXPECT_NE(sum["text"].get<std::string>().find("Minimum clearance "), std::string::npos);
  EXPECT_EQ(sum["auto"]["planner"], "rrtconnect");
  const double min_clearance = sum["clearance"]["min"].get<double>();
  EXPECT_GE(min_clearance, 0.01);
  EXPECT_TRUE(sum["clearance"]["obstacle"].is_string());
  EXPECT_TRUE(sum["clearance"]["part"].is_string());

  auto csv = client().Get("/api/plans/" + done["id"].get<std::string>() + "/trajectory.csv", viewer_);
  ASSERT_TRUE(csv && csv->status == 200);
  const Trajectory t = parse_trajectory_csv(csv->body, "trajectory.csv");
  const Scene scene = load_scene(scene_file());
  ASSERT_TRUE(scene.collision);
  // Second method: the scene's collision world at every sample, independent of the server.
  double worst = 1e9;
  for (const auto& s : t.samples) worst = std::min(worst, scene.collision->clearance(s.q).distance);
  EXPECT_GE(worst, scene.arm_collision.margin);
  EXPECT_GE(worst, min_clearance - 1e-6);  // samples cannot beat the continuous minimum
  EXPECT_LT((end_effector(scene.robot, t.samples.front().q) - Vec2(0.6, 0.5)).norm(), 1e-6);
  EXPECT_LT((end_effector(scene.robot, t.samples.back().q) - Vec2(-0.2, 0.7)).norm(), 1e-6);

  // The {"auto": {...}} form is the same request: the same seed gives the same CSV.
  const json nested = plan({{"auto", {{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"seed", 3},
                                      {"time", 2}}}});
  ASSERT_EQ(nested.value("status", ""), "done") << nested.dump();
  auto csv2 =
      client().Get("/api/plans/" + nested["id"].get<std::string>() + "/trajectory.csv", viewer_);
  ASSERT_TRUE(csv2 && csv2->status == 200);
  EXPECT_EQ(csv->body, csv2->body);
}

TEST_F(HttpObstacles, GoalInCollisionFailsWithThePlannersMessage) {
  const json failed = plan({{"from", {0.6, 0.5}}, {"to", {0.39, 0.34}}, {"auto", true}});
  ASSERT_EQ(failed.value("status", ""), "failed") << failed.dump();
  EXPECT_EQ(failed["error"]["field"], "to");
  EXPECT_NE(failed["error"]["error"].get<std::string>().find("the goal is in collision"),
            std::string::npos)
      << failed.dump();
  auto csv = client().Get("/api/plans/" + failed["id"].get<std::string>() + "/trajectory.csv", op_);
  ASSERT_TRUE(csv);
  EXPECT_EQ(csv->status, 409);
}

TEST_F(HttpObstacles, AnAutoPlanWithNoPathIsCancelledOnRequest) {
  // Below the shelf to above it: no path exists (README), so the planner uses its whole budget.
  auto c = client();
  const json req{{"from", {0.6, 0.2}}, {"to", {0.2, 0.55}}, {"elbow", "down"}, {"auto", true},
                 {"time", 600}};
  auto r = c.Post("/api/plans", op_, req.dump(), "application/json");
  ASSERT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
  const std::string id = body_of(r)["id"];
  std::string status;
  for (int i = 0; i < 600 && status != "running"; ++i) {
    auto g = c.Get("/api/plans/" + id, op_);
    ASSERT_TRUE(g && g->status == 200);
    status = body_of(g).value("status", "");
    if (status != "running") std::this_thread::sleep_for(50ms);
  }
  ASSERT_EQ(status, "running");
  auto cancel = c.Post("/api/plans/" + id + "/cancel", op_, "", "application/json");
  ASSERT_TRUE(cancel && cancel->status == 200) << (cancel ? cancel->body : "no answer");
  for (int i = 0; i < 1200; ++i) {
    auto g = c.Get("/api/plans/" + id, op_);
    ASSERT_TRUE(g && g->status == 200);
    status = body_of(g).value("status", "");
    if (status != "queued" && status != "running") break;
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_EQ(status, "cancelled");
}

TEST_F(HttpObstacles, BadAutoOptionsAre400AndAViewerCannotPlan) {
  auto c = client();
  const json ok{{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"auto", true}};
  auto r = c.Post("/api/plans", viewer_, ok.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403);
  struct Bad {
    json req;
    const char* field;
    const char* text;
  };
  const Bad bad[] = {
      {{{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"auto", true}, {"planner", "astar"}},
       "planner", "unknown planner 'astar'"},
      {{{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"planner", "prm"}}, "planner",
       "applies to automatic plans"},
      {{{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"auto", true}, {"time", 0}}, "time",
       "planning time must be > 0"},
      {{{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"auto", true}, {"seed", -1}}, "seed",
       "seed must be an integer"},
      {{{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"auto", "yes"}}, "auto",
       "auto must be true or false"},
      {{{"auto", {{"from", {0.6, 0.5}}, {"goal", {-0.2, 0.7}}}}}, "auto.goal", "unknown key"},
  };
  for (const Bad& b : bad) {
    SCOPED_TRACE(b.req.dump());
    auto res = c.Post("/api/plans", op_, b.req.dump(), "application/json");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 400) << res->body;
    const json e = body_of(res);
    EXPECT_EQ(e.value("field", ""), b.field) << res->body;
    EXPECT_NE(e.value("error", "").find(b.text), std::string::npos) << res->body;
  }
  // Nothing was queued.
  auto list = c.Get("/api/plans", op_);
  ASSERT_TRUE(list && list->status == 200);
  EXPECT_TRUE(body_of(list).empty()) << list->body;
}

}  // namespace
}  // namespace armop::test
