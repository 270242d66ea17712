// The camera over HTTP (issue 12, server): `armop serve --camera synthetic` serves the newest
// frame as a JPEG of the camera's size, with the markers and the measured skeleton drawn on
// request; the status carries the camera block and the cycle's parts (the paper's Figure 9);
// runs take "feedback". Each test starts the real `armop serve --port 0` on loopback.
//
// Waiting loops only keep a broken server from hanging the suite; no assertion depends on how
// fast anything is.
#include <gtest/gtest.h>
#include <httplib.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <thread>
#include <vector>

#include "cli_runner.hpp"
#include "http_client.hpp"
#include "serve_process.hpp"

namespace armop::test {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

cv::Mat decode(const std::string& bytes) {
  const std::vector<unsigned char> buf(bytes.begin(), bytes.end());
  return cv::imdecode(buf, cv::IMREAD_COLOR);
}

/// Pixels of annotate's green (markers measured, the skeleton), JPEG's ringing allowed for.
int green_pixels(const cv::Mat& bgr) {
  int n = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* row = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const cv::Vec3b p = row[x];
      if (p[1] > 150 && p[1] - p[0] > 80 && p[1] - p[2] > 80) ++n;
    }
  }
  return n;
}

class HttpCamera : public ::testing::Test {
 protected:
  void serve(const std::vector<std::string>& args) {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = scratch_dir(std::string("http_camera_") + info->name());
    server_ = std::make_unique<ServeProcess>(ARMOP_EXE, dir_ / "data", args);
    op_ = bearer(server_->operator_token());
    viewer_ = bearer(server_->viewer_token());
  }
  httplib::Client client() const { return loopback_client(server_->port()); }

  /// GET the snapshot until the camera has delivered a frame (503 before).
  httplib::Result snapshot(const std::string& query, const httplib::Headers& who) {
    auto c = client();
    for (int i = 0; i < 600; ++i) {
      auto r = c.Get("/api/camera/snapshot.jpg" + query, who);
      if (!r || r->status != 503) return r;
      EXPECT_EQ(body_of(r).value("kind", ""), "unavailable") << r->body;
      std::this_thread::sleep_for(100ms);
    }
    ADD_FAILURE() << "the camera delivered no frame";
    return c.Get("/api/camera/snapshot.jpg" + query, who);
  }
  json status() {
    auto r = client().Get("/api/status", op_);
    return r && r->status == 200 ? body_of(r) : json();
  }
  /// Waits for a camera measurement that is ok; the status then.
  json status_with_measurement() {
    json st;
    for (int i = 0; i < 600; ++i) {
      st = status();
      const json& cam = st["camera"];
      // A few frames: the frame rate needs two.
      if (cam.is_object() && cam["measurement"].is_object() && cam["measurement"]["ok"] == true &&
          cam["frames"].get<int>() >= 3)
        return st;
      std::this_thread::sleep_for(100ms);
    }
    ADD_FAILURE() << "no camera measurement: " << st.dump();
    return st;
  }
  json wait_for_end(const std::string& id) {
    auto c = client();
    return test::wait_run_end(c, op_, id);
  }
  std::string done_plan() {
    auto c = client();
    auto r = c.Post("/api/plans", op_, R"({"from":[0.6,0.2],"to":[0.0,1.0636],"duration":4})",
                    "application/json");
    EXPECT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
    if (!r || r->status != 202) return "";
    const std::string id = body_of(r).value("id", "");
    EXPECT_EQ(test::wait_plan(c, op_, id).value("status", ""), "done");
    return id;
  }

  std::filesystem::path dir_;
  std::unique_ptr<ServeProcess> server_;
  httplib::Headers op_, viewer_;
};

TEST_F(HttpCamera, SnapshotIsAJpegOfTheCameraSizeAndTheOverlayDrawsTheMarkers) {
  serve({"--camera", "synthetic"});
  const json st = status_with_measurement();
  const json& cam = st["camera"];
  ASSERT_TRUE(cam.is_object()) << st.dump();
  EXPECT_EQ(cam["source"], "synthetic");
  EXPECT_GT(cam["frames"].get<int>(), 0);
  const int width = cam["width"].get<int>(), height = cam["height"].get<int>();
  EXPECT_EQ(width, 1936);
  EXPECT_EQ(height, 1216);

  auto plain = snapshot("", viewer_);  // viewers may watch the camera
  ASSERT_TRUE(plain);
  ASSERT_EQ(plain->status, 200) << plain->body;
  EXPECT_EQ(plain->get_header_value("Content-Type"), "image/jpeg");
  EXPECT_EQ(plain->get_header_value("Cache-Control"), "no-store");
  const cv::Mat image = decode(plain->body);
  ASSERT_FALSE(image.empty()) << "not a decodable JPEG";
  EXPECT_EQ(image.cols, width);
  EXPECT_EQ(image.rows, height);

  auto annotated = snapshot("?annotate=1", op_);
  ASSERT_TRUE(annotated);
  ASSERT_EQ(annotated->status, 200) << annotated->body;
  const cv::Mat drawn = decode(annotated->body);
  ASSERT_FALSE(drawn.empty());
  EXPECT_EQ(drawn.cols, width);
  EXPECT_EQ(drawn.rows, height);
  // The measured markers and skeleton are drawn in green; the camera's own picture has none.
  EXPECT_LT(green_pixels(image), 50);
  EXPECT_GT(green_pixels(drawn), 500);

  auto zero = snapshot("?annotate=0", op_);
  ASSERT_TRUE(zero);
  EXPECT_EQ(zero->status, 200);
  auto bad = client().Get("/api/camera/snapshot.jpg?annotate=yes", op_);
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_EQ(body_of(bad).value("field", ""), "annotate");
}

TEST_F(HttpCamera, StatusCarriesTheMeasurementTheStageTimesAndTheCycleShares) {
  serve({"--camera", "synthetic"});
  const json st = status_with_measurement();
  const json& m = st["camera"]["measurement"];
  EXPECT_EQ(m["status"], "ok");
  // The arm holds its rest pose; the camera measures the plant's true angles (the default scene
  // has no joint offsets).
  const json& q_true = st["robot"]["q_true"];
  for (std::size_t j = 0; j < 2; ++j) {
    EXPECT_NEAR(m["q"][j].get<double>(), q_true[j].get<double>(), 0.5 * M_PI / 180.0)
        << "joint " << j + 1 << ": " << st.dump();
  }
  ASSERT_EQ(m["markers"].size(), 3u);
  for (const json& marker : m["markers"]) {
    EXPECT_TRUE(marker["found"].get<bool>());
    EXPECT_TRUE(marker["pixel"].is_array());
  }
  const json& t = st["camera"]["times"];
  for (const char* stage : {"acquire", "convert", "threshold", "morphology", "centroids", "pose",
                            "acquisition", "processing"}) {
    ASSERT_TRUE(t.contains(stage)) << stage;
    EXPECT_GE(t[stage].get<double>(), 0.0) << stage;
  }
  EXPECT_GT(t["acquire"].get<double>(), 0.0);  // rendering a frame takes time
  EXPECT_GT(st["camera"]["frame_rate"].get<double>(), 0.0);

  const json& cycle = st["loop"]["cycle"];
  ASSERT_TRUE(cycle.is_object()) << st.dump();
  EXPECT_GT(cycle["acquisition"].get<double>(), 0.0);
  double sum = 0.0;
  for (const char* part : {"acquisition", "image_processing", "controller", "io"}) {
    const double share = cycle["shares"][part].get<double>();
    EXPECT_GE(share, 0.0);
    EXPECT_LE(share, 1.0);
    sum += share;
  }
  EXPECT_NEAR(sum, 1.0, 1e-9);
}

TEST_F(HttpCamera, TokenRulesAndNoCamera) {
  serve({"--camera", "none"});
  auto c = client();
  auto anon = c.Get("/api/camera/snapshot.jpg");
  ASSERT_TRUE(anon);
  EXPECT_EQ(anon->status, 401);
  auto wrong = c.Get("/api/camera/snapshot.jpg", bearer("not-a-token"));
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 401);
  auto none = c.Get("/api/camera/snapshot.jpg", viewer_);
  ASSERT_TRUE(none);
  EXPECT_EQ(none->status, 404);
  EXPECT_EQ(body_of(none).value("kind", ""), "not_found");
  EXPECT_EQ(body_of(none).value("field", ""), "camera");
  EXPECT_EQ(none->get_header_value("Content-Type"), "application/json");
  const json st = status();
  EXPECT_TRUE(st.contains("camera") && st["camera"].is_null()) << st.dump();
  // No camera: the cycle has no acquisition or image processing.
  EXPECT_EQ(st["loop"]["cycle"]["acquisition"].get<double>(), 0.0);
  EXPECT_EQ(st["loop"]["cycle"]["image_processing"].get<double>(), 0.0);
}

TEST_F(HttpCamera, AnUnknownCameraIsRefusedAtStart) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  dir_ = scratch_dir(std::string("http_camera_") + info->name());
  // Refused before anything listens: exit 2 (a bad request), the flag and the spec named.
  const CliResult bad =
      run_armop("serve --port 0 --data " + (dir_ / "data").string() + " --camera webcam", dir_);
  EXPECT_EQ(bad.exit_code, 2) << bad.out << bad.err;
  EXPECT_NE(bad.err.find("--camera"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("webcam"), std::string::npos) << bad.err;
}

TEST_F(HttpCamera, RunFeedbackIsValidated) {
  serve({"--camera", "synthetic"});
  const std::string plan = done_plan();
  auto c = client();
  auto bad = c.Post("/api/runs", op_, json{{"plan_id", plan}, {"feedback", "sonar"}}.dump(),
                    "application/json");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400) << bad->body;
  EXPECT_EQ(body_of(bad).value("field", ""), "feedback");
  auto typed = c.Post("/api/runs", op_, json{{"plan_id", plan}, {"feedback", 3}}.dump(),
                      "application/json");
  ASSERT_TRUE(typed);
  EXPECT_EQ(typed->status, 400) << typed->body;
  EXPECT_EQ(body_of(typed).value("field", ""), "feedback");

  auto enc = c.Post("/api/runs", op_, json{{"plan_id", plan}, {"feedback", "encoder"}}.dump(),
                    "application/json");
  ASSERT_TRUE(enc);
  ASSERT_EQ(enc->status, 201) << enc->body;
  const std::string run = body_of(enc).value("id", "");
  auto doc = c.Get("/api/runs/" + run, op_);
  ASSERT_TRUE(doc);
  EXPECT_EQ(body_of(doc)["settings"].value("feedback", ""), "encoder");
  c.Post("/api/stop", op_, "", "application/json");
  wait_for_end(run);
}

TEST_F(HttpCamera, RunsCloseTheLoopThroughTheCamera) {
  for (const char* feedback : {"vision", "fused"}) {
    SCOPED_TRACE(feedback);
    // A server of its own for each: under the sanitizers a run may end in a safe stop past a
    // joint limit, and the next run on that arm is then (rightly) refused its approach move.
    server_.reset();
    serve({"--camera", "synthetic"});
    const std::string plan = done_plan();
    // At the scene's 20 ms (its MPC is tuned for it); the run's camera thread renders and
    // measures the newest frame each sample, the loop takes the newest finished measurement.
    auto r = client().Post("/api/runs", op_, json{{"plan_id", plan}, {"feedback", feedback}}.dump(),
                           "application/json");
    ASSERT_TRUE(r);
    if (r->status == 400 && r->body.find("not available in this build") != std::string::npos) {
      // A checkout without make_vision_feedback (server/vision_feedback.hpp) refuses with reason.
      GTEST_SKIP() << r->body;
    }
    ASSERT_EQ(r->status, 201) << r->body;
    const std::string id = body_of(r).value("id", "");
    const json live = status();
    if (live["run"].is_object()) {
      EXPECT_EQ(live["run"]["feedback"], feedback) << live.dump();
    }
    // While it runs, the cycle's camera parts (Figure 9) are the run's own camera's, not the
    // preview's: they appear once its first frames are measured.
    bool run_camera = false;
    for (int i = 0; i < 400 && !run_camera; ++i) {
      const json s = status();
      if (!s["run"].is_object()) break;
      const json& cycle = s["loop"]["cycle"];
      if (cycle.value("camera_source", "") == "run") {
        run_camera = true;
        EXPECT_GT(cycle["acquisition"].get<double>(), 0.0) << cycle.dump();
        EXPECT_GT(cycle["image_processing"].get<double>(), 0.0) << cycle.dump();
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(25));
      }
    }
    EXPECT_TRUE(run_camera) << "the cycle never showed the run's camera";
    const json ended = wait_for_end(id);
    EXPECT_EQ(ended["settings"].value("feedback", ""), feedback) << ended.dump();
    EXPECT_TRUE(ended["settings"].contains("camera")) << ended.dump();
#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
    // tests/sanitize.sh: the camera thread renders and measures several times slower, so its
    // frames arrive 100-200 ms old in this wall-clock run and the arm may well be stopped
    // safely; what is checked here is the threads' interplay, the tracking in the plain build.
    const bool tracking_checked = false;
#else
    const bool tracking_checked = true;
#endif
    if (tracking_checked) {
      EXPECT_EQ(ended.value("outcome", ""), "completed") << ended.dump();
    }
    const json& cam = ended["metrics"]["camera"];
    ASSERT_TRUE(cam.is_object()) << ended.dump();
    EXPECT_GT(cam["frames"].get<int>(), 0);
    // Rendered and measured on the run's camera thread: no frame on the loop's thread.
    EXPECT_EQ(cam["frames_on_loop_thread"], 0) << cam.dump();
    // The camera measured the arm: within a degree of the truth on every frame.
    EXPECT_LT(cam["max_abs_camera_error"][0].get<double>(), M_PI / 180.0) << cam.dump();
    EXPECT_LT(cam["max_abs_camera_error"][1].get<double>(), M_PI / 180.0) << cam.dump();
    if (tracking_checked) {
      EXPECT_LT(ended["metrics"]["max_e_ee_true"].get<double>(), 0.1) << ended.dump();
    }
  }
}

// The paper's experiment on the modules: on the emulated backend the synthetic camera renders the
// modules' plant and the loop reads and commands them. An encoder run after the camera run tracks
// as well as one on a fresh server (no camera state leaks into it).
TEST_F(HttpCamera, CameraFeedbackRunsOnTheEmulatedModulesAndTheNextEncoderRunIsUnaffected) {
  serve({"--backend", "emulated", "--camera", "none"});
  EXPECT_EQ(status()["backend"].value("camera_feedback", false), true) << status().dump();
  const std::string plan = done_plan();
#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
  const bool tracking_checked = false;  // frames 100-200 ms old under the sanitizers
#else
  const bool tracking_checked = true;
#endif
  for (const char* feedback : {"vision", "encoder"}) {
    SCOPED_TRACE(feedback);
    auto r = client().Post("/api/runs", op_, json{{"plan_id", plan}, {"feedback", feedback}}.dump(),
                           "application/json");
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 201) << r->body;
    const json ended = wait_for_end(body_of(r).value("id", ""));
    EXPECT_EQ(ended["settings"].value("feedback", ""), feedback) << ended.dump();
    if (std::string(feedback) != "encoder") {
      const json& cam = ended["metrics"]["camera"];
      ASSERT_TRUE(cam.is_object()) << ended.dump();
      EXPECT_GT(cam["frames"].get<int>(), 0);
      EXPECT_EQ(cam["frames_on_loop_thread"], 0) << cam.dump();
    }
    if (!tracking_checked) {
      if (ended.value("outcome", "") != "completed") return;  // the arm may be stopped safely
      continue;
    }
    EXPECT_EQ(ended.value("outcome", ""), "completed") << ended.dump();
    // Tracks through the camera too. Wall-clock frames on this VM are at times a period old
    // (5.7 mm seen in CI); CliRun's wall-clock test holds the 5 mm bound for the late-frame bug.
    EXPECT_LT(ended["metrics"]["max_e_ee_true"].get<double>(), 0.02) << ended.dump();
  }
}

}  // namespace
}  // namespace armop::test
