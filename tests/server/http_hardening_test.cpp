// `armop serve` hardening over real HTTP on loopback (issue 13), as a user of the API sees it:
//  - the plan queue is bounded (--max-queued-plans): a submission over the bound is 503 with
//    Retry-After, kind `unavailable`, and stores nothing; once the queue drains a submission is
//    accepted again;
//  - a stop on the simulated backend runs the scene's safe_stop: policy as on the arm (the
//    currents ramp down over safe_stop.duration, then the brakes), recorded with the run, and the
//    policy's deadline-miss streak stops a simulated run too;
//  - a loop stalled longer than hardware.loop_watchdog (injected: --fault loop-stall) ends the run
//    faulted by the loop watchdog with the arm braked, on the simulated and the emulated backend;
//    the fault clears and the arm runs again.
//
// The first plan of the queue test is kept running deterministically by an auto plan that has no
// path (below the obstacle scene's shelf to above it: the planner spends its whole 600 s budget
// unless cancelled). The stalls are injected into the loop thread itself, so what happens does
// not depend on the machine's load; waiting loops have generous bounds that only keep a broken
// server from hanging the suite, and no assertion depends on how fast anything is.
#include <gtest/gtest.h>
#include <httplib.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <set>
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

// A point-to-point move from the tool's rest position (no approach first), long enough to stop.
json p2p(double duration) {
  return json{{"from", {0.6, 0.2}}, {"to", {0.0, 1.0636}}, {"duration", duration}};
}

class HttpHardening : public ::testing::Test {
 protected:
  void start(const std::vector<std::string>& args) {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    if (dir_.empty()) dir_ = scratch_dir(std::string("http_hardening_") + info->name());
    server_ = std::make_unique<ServeProcess>(ARMOP_EXE, dir_ / "data", args);
    op_ = bearer(server_->operator_token());
  }
  httplib::Client client() const { return loopback_client(server_->port()); }
  json get(const std::string& path) {
    auto r = client().Get(path, op_);
    EXPECT_TRUE(r && r->status == 200) << path << ": " << (r ? r->body : "no answer");
    return r && r->status == 200 ? body_of(r) : json();
  }
  httplib::Result post(const std::string& path, const json& body) {
    return client().Post(path, op_, body.is_null() ? "" : body.dump(), "application/json");
  }
  /// Polls the plan until its status is not one of `while_in`; its document.
  json wait_plan(const std::string& id, const std::vector<std::string>& while_in) {
    auto c = client();
    return test::wait_plan(c, op_, id, while_in);
  }
  std::string done_plan(const json& request) {
    auto r = post("/api/plans", request);
    EXPECT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
    if (!r || r->status != 202) return "";
    const std::string id = body_of(r).value("id", "");
    EXPECT_EQ(wait_plan(id, {"queued", "running"}).value("status", ""), "done");
    return id;
  }
  std::string start_run(const std::string& plan_id) {
    auto r = post("/api/runs", json{{"plan_id", plan_id}});
    EXPECT_TRUE(r && r->status == 201) << (r ? r->body : "no answer");
    return r && r->status == 201 ? body_of(r).value("id", "") : "";
  }
  json wait_run_end(const std::string& id) {
    auto c = client();
    return test::wait_run_end(c, op_, id);
  }
  json wait_mode(const std::string& mode) {
    auto c = client();
    return test::wait_robot_mode(c, op_, mode);
  }
  /// Every stored sample of the run.
  json samples(const std::string& id) { return get("/api/runs/" + id + "/samples?limit=100000"); }
  /// A copy of the default scene with `section` appended (the default scene has no hardware: or
  /// safe_stop: section of its own).
  std::string scene_with(const std::string& section) {
    const std::filesystem::path p = dir_ / "scene.yaml";
    std::ofstream(p) << slurp(source_path("scenes/powercube-2dof/scene.yaml")) << "\n" << section;
    return p.string();
  }

  // A loop that stalls longer than the watchdog: the run ends faulted by the watchdog, the arm
  // stands braked, the status says why; the fault clears and the arm runs again.
  void stalled_loop_ends_in_a_safe_stop(const std::string& reason_part, bool modules) {
    const std::string plan = done_plan(p2p(10.0));
    const std::string id = start_run(plan);
    ASSERT_FALSE(id.empty());
    const json run = wait_run_end(id);
    EXPECT_EQ(run.value("outcome", ""), "faulted") << run.dump();
    const std::string reason = run.value("stop_reason", "");
    EXPECT_NE(reason.find(reason_part), std::string::npos) << reason;
    EXPECT_TRUE(run["metrics"]["stop_sequence"].value("halted", false)) << run.dump();
    // The samples up to the stall (1 s of a 10 s trajectory) are stored; nothing after it.
    EXPECT_GE(run.value("samples", 0), 50);
    EXPECT_LT(run.value("samples", 0), 100);
    const json st = wait_mode("fault");
    ASSERT_FALSE(st["faults"].empty()) << st.dump();
    EXPECT_NE(st["faults"][0].get<std::string>().find(reason_part), std::string::npos)
        << st["faults"].dump();
    EXPECT_FALSE(st["loop"]["watchdog"].is_null());
    // Braked: the arm does not move while the fault stands.
    std::this_thread::sleep_for(300ms);
    EXPECT_EQ(get("/api/status")["robot"]["q_true"], st["robot"]["q_true"]);
    // Cleared by the operator, the arm takes the next run (the stall was injected once). The
    // PowerCube modules are reset, as after any fault (their own watchdog expired too while the
    // loop stalled); the simulated arm's fault is cleared.
    if (modules) {
      for (const char* path : {"/api/modules/1/reset", "/api/modules/2/reset"}) {
        auto reset = post(path, json());
        ASSERT_TRUE(reset && reset->status == 200) << path << ": " << (reset ? reset->body : "");
      }
      EXPECT_TRUE(get("/api/status")["faults"].empty());
    } else {
      auto clear = post("/api/robot/clear-fault", json());
      ASSERT_TRUE(clear && clear->status == 200) << (clear ? clear->body : "no answer");
    }
    const std::string next = start_run(plan);
    ASSERT_FALSE(next.empty());
    for (int i = 0; i < 1200 && get("/api/runs/" + next).value("samples", 0) < 10; ++i) {
      std::this_thread::sleep_for(50ms);
    }
    EXPECT_EQ(get("/api/runs/" + next).value("outcome", ""), "running");
    post("/api/stop", json());
    EXPECT_EQ(wait_run_end(next).value("outcome", ""), "stopped");
  }

  std::filesystem::path dir_;
  std::unique_ptr<ServeProcess> server_;
  httplib::Headers op_;
};

TEST_F(HttpHardening, APlanOverTheQueueBoundIs503WithRetryAfterAndStoresNothing) {
  start({"--scene", source_path("scenes/powercube-2dof/scene-obstacles.yaml"),
         "--max-queued-plans", "1"});
  // The planner's job: an auto plan without a path, planning until cancelled.
  const json endless{{"from", {0.6, 0.2}}, {"to", {0.2, 0.55}}, {"elbow", "down"},
                     {"auto", true}, {"time", 600}};
  auto r = post("/api/plans", endless);
  ASSERT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
  const std::string planning = body_of(r)["id"];
  ASSERT_EQ(wait_plan(planning, {"queued"}).value("status", ""), "running");
  // One plan may wait behind it (around the obstacles: a direct move would hit them).
  const json around{{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"auto", true}};
  r = post("/api/plans", around);
  ASSERT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
  const std::string waiting = body_of(r)["id"];
  EXPECT_EQ(get("/api/plans/" + waiting).value("status", ""), "queued");
  const json before = get("/api/plans");
  ASSERT_EQ(before.size(), 2U) << before.dump();

  // The next is refused, says why and stores nothing; so is every retry while the queue is full.
  for (int i = 0; i < 3; ++i) {
    auto full = post("/api/plans", around);
    ASSERT_TRUE(full) << "no answer";
    EXPECT_EQ(full->status, 503) << full->body;
    const std::string retry = full->get_header_value("Retry-After");
    ASSERT_FALSE(retry.empty()) << "no Retry-After";
    EXPECT_GT(std::stoi(retry), 0) << retry;
    const json e = body_of(full);
    EXPECT_EQ(e.value("kind", ""), "unavailable") << full->body;
    EXPECT_NE(e.value("error", "").find("--max-queued-plans 1"), std::string::npos) << full->body;
    EXPECT_NE(e.value("error", "").find("nothing was stored"), std::string::npos) << full->body;
  }
  EXPECT_EQ(get("/api/plans"), before) << "a refused plan was stored";

  // The queue drains: the endless plan cancelled, the waiting one is planned, a new one is taken.
  auto cancel = post("/api/plans/" + planning + "/cancel", json());
  ASSERT_TRUE(cancel && cancel->status == 200) << (cancel ? cancel->body : "no answer");
  EXPECT_EQ(wait_plan(planning, {"queued", "running"}).value("status", ""), "cancelled");
  EXPECT_NE(wait_plan(waiting, {"queued"}).value("status", ""), "queued");
  const std::string again = done_plan(around);
  EXPECT_FALSE(again.empty());
  EXPECT_EQ(wait_plan(waiting, {"queued", "running"}).value("status", ""), "done");
  EXPECT_EQ(get("/api/plans").size(), 3U);
}

TEST_F(HttpHardening, TheQueueBoundIsCheckedAtStart) {
  dir_ = scratch_dir("http_hardening_bound_flag");
  for (const char* bad : {"0", "1025"}) {
    const CliResult r = run_armop(
        "serve --port 0 --data " + (dir_ / "data").string() + " --max-queued-plans " + bad, dir_);
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.err;
    EXPECT_NE(r.err.find("--max-queued-plans"), std::string::npos) << r.err;
  }
}

TEST_F(HttpHardening, AStopOnTheSimulatedArmRampsTheCurrentsDownAsTheSceneSaysThenBrakes) {
  start({});
  const std::string plan = done_plan(p2p(10.0));
  ASSERT_FALSE(plan.empty());
  const std::string id = start_run(plan);
  ASSERT_FALSE(id.empty());
  for (int i = 0; i < 1200 && get("/api/runs/" + id).value("samples", 0) < 50; ++i) {
    std::this_thread::sleep_for(50ms);
  }
  auto stop = post("/api/stop", json());
  ASSERT_TRUE(stop && stop->status == 200) << (stop ? stop->body : "no answer");
  const json run = wait_run_end(id);
  EXPECT_EQ(run.value("outcome", ""), "stopped") << run.dump();
  EXPECT_EQ(run.value("stop_reason", ""), "stopped by request");

  // The scene's policy (safe_stop: ramp over 0.1 s at dt 0.02 s: 5 ticks), then the halt.
  const json seq = run["metrics"]["stop_sequence"];
  ASSERT_TRUE(seq.is_object()) << run["metrics"].dump();
  EXPECT_EQ(seq["mode"], "ramp");
  EXPECT_DOUBLE_EQ(seq["duration"].get<double>(), 0.1);
  ASSERT_EQ(seq["ticks"], 5) << seq.dump();
  ASSERT_EQ(seq["u"].size(), 5U) << seq.dump();
  EXPECT_TRUE(seq["halted"].get<bool>());
  EXPECT_EQ(seq["after_samples"], run["samples"]) << "the sequence follows the last sample";
  // Independent check: a linear ramp from the current of the last logged sample to zero,
  // u_k = u0 (1 - k / 5) for k = 1..5.
  const json s = samples(id);
  ASSERT_FALSE(s["rows"].empty());
  const json& last = s["rows"].back();
  const double u0[2] = {last[test::column_index(s, "u1")].get<double>(), last[test::column_index(s, "u2")].get<double>()};
  EXPECT_GT(std::abs(u0[0]) + std::abs(u0[1]), 1e-3) << "the arm carried no current to ramp";
  for (int k = 1; k <= 5; ++k) {
    for (int j = 0; j < 2; ++j) {
      EXPECT_NEAR(seq["u"][k - 1][j].get<double>(), u0[j] * (1.0 - k / 5.0), 1e-12)
          << "tick " << k << " joint " << j + 1 << ": " << seq.dump();
    }
  }
  // Then the brakes: the arm stands.
  const json st = wait_mode("braked");
  EXPECT_TRUE(st["run"].is_null());
  std::this_thread::sleep_for(300ms);
  const json later = get("/api/status");
  EXPECT_EQ(later["robot"]["q_true"], st["robot"]["q_true"]) << "the braked arm moved";
}

TEST_F(HttpHardening, ADeadlineMissStreakStopsASimulatedRunWithTheRamp) {
  // A 120 ms stall at dt 20 ms misses six deadlines in a row; the policy stops at five. The loop
  // watchdog is set far beyond the stall so that only the streak can end the run.
  dir_ = scratch_dir("http_hardening_streak");
  start({"--scene", scene_with("hardware:\n  loop_watchdog: 5\n"), "--fault",
         "loop-stall=120ms,after=1s"});
  const std::string id = start_run(done_plan(p2p(10.0)));
  ASSERT_FALSE(id.empty());
  const json run = wait_run_end(id);
  EXPECT_EQ(run.value("outcome", ""), "stopped") << run.dump();
  EXPECT_NE(run.value("stop_reason", "").find("deadline-miss streak"), std::string::npos)
      << run.dump();
  const json seq = run["metrics"]["stop_sequence"];
  EXPECT_EQ(seq.value("ticks", 0), 5) << seq.dump();
  EXPECT_TRUE(seq.value("halted", false)) << seq.dump();
  // Stopped at the stall, not at the trajectory's end (10 s = 500 samples).
  EXPECT_GE(run.value("samples", 0), 50);
  EXPECT_LT(run.value("samples", 0), 100);
  wait_mode("braked");
}

TEST_F(HttpHardening, ALoopStalledLongerThanTheWatchdogBrakesTheSimulatedArm) {
  start({"--fault", "loop-stall=1s,after=1s"});
  stalled_loop_ends_in_a_safe_stop("loop watchdog braked the arm", false);
}

TEST_F(HttpHardening, ALoopStalledLongerThanTheWatchdogHaltsTheEmulatedModules) {
  start({"--backend", "emulated", "--fault", "loop-stall=1s,after=1s"});
  stalled_loop_ends_in_a_safe_stop("loop watchdog halted the modules", true);
}

TEST_F(HttpHardening, ABadLoopStallIsRefusedBeforeAnythingStarts) {
  dir_ = scratch_dir("http_hardening_bad_stall");
  for (const char* bad : {"loop-stall", "loop-stall=0s", "loop-stall=2", "loop-stall=1s,after=x",
                          "loop-stall=1s,every=2s"}) {
    const CliResult r =
        run_armop("serve --port 0 --data " + (dir_ / "data").string() + " --fault " + bad, dir_);
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.err;
    EXPECT_NE(r.err.find("loop-stall=DURATION"), std::string::npos) << bad << ": " << r.err;
  }
}

// The kernel's count of the locked memory [kB] of the armop serve process on `data` (-1: none).
long locked_kb_of_server_on(const std::filesystem::path& data) {
  for (const auto& e : std::filesystem::directory_iterator("/proc")) {
    std::ifstream cmd(e.path() / "cmdline");
    const std::string args((std::istreambuf_iterator<char>(cmd)), std::istreambuf_iterator<char>());
    if (args.find("serve") == std::string::npos || args.find(data.string()) == std::string::npos) {
      continue;
    }
    std::ifstream status(e.path() / "status");
    for (std::string line; std::getline(status, line);) {
      if (line.rfind("VmLck:", 0) == 0) return std::stol(line.substr(6));
    }
  }
  return -1;
}

TEST_F(HttpHardening, TheServersMemoryIsLockedOrItSaysWhyNot) {
  start({});
  get("/api/status");  // up and answering
  const std::string out = server_->output(), err = server_->stderr_text();
  const bool locked = out.find("armop serve: memory locked (mlockall") != std::string::npos;
  const bool why = err.find("armop serve: warning: memory not locked (") != std::string::npos;
  EXPECT_NE(locked, why) << "stdout: " << out << "\nstderr: " << err;
  const long kb = locked_kb_of_server_on(dir_ / "data");
  ASSERT_GE(kb, 0) << "the server's process was not found";
  if (locked) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    // tests/sanitize.sh builds armop with the same sanitizer, whose runtime turns mlockall into
    // a no-op that succeeds (locking its shadow memory would take terabytes).
    EXPECT_EQ(kb, 0);
#else
    EXPECT_GT(kb, 0) << "said locked, but the kernel counts no locked memory";
#endif
  } else {
    EXPECT_EQ(kb, 0);
  }
  // Locked, the server still plans and runs.
  const std::string id = start_run(done_plan(p2p(2.0)));
  ASSERT_FALSE(id.empty());
  EXPECT_NE(wait_run_end(id).value("outcome", ""), "running");
}

}  // namespace
}  // namespace armop::test
