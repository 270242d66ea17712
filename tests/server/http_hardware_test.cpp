// `armop serve --backend emulated` over real HTTP on loopback: the operator server driving
// PowerCube modules emulated on the in-process virtual bus (current commands over the CAN
// protocol), as a user of the API sees it. The status names the backend and each module's state in
// words; a run completes with the CAN I/O in every sample; an injected fault ends the run faulted
// with its reason and leaves the arm halted on its brakes; operators reset and home modules,
// viewers may not; a bad --backend or --fault is refused before anything starts.
//
// Waiting loops have generous bounds that only keep a broken server from hanging the suite; no
// assertion depends on how fast anything is. The servers run with --virtual-time: the modules and
// the loop on simulated time paced by the wall clock, so a host that stalls the loop (a starved
// 2-core VM) delays the arm's time instead of tripping the modules' 100 ms watchdog before the
// injected fault has its turn. Every test runs, deterministically, on any host.
#include <gtest/gtest.h>
#include <httplib.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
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

class HttpHardware : public ::testing::Test {
 protected:
  void start(const std::vector<std::string>& args) {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = scratch_dir(std::string("http_hardware_") + info->name());
    server_ = std::make_unique<ServeProcess>(ARMOP_EXE, dir_ / "data", args);
    op_ = bearer(server_->operator_token());
    viewer_ = bearer(server_->viewer_token());
  }
  httplib::Client client() const { return loopback_client(server_->port()); }
  json status() {
    auto r = client().Get("/api/status", viewer_);
    EXPECT_TRUE(r && r->status == 200);
    return r && r->status == 200 ? body_of(r) : json();
  }
  static const json& module(const json& st, int id) {
    for (const json& m : st["backend"]["modules"]) {
      if (m["id"] == id) return m;
    }
    static const json none;
    ADD_FAILURE() << "no module " << id << " in " << st["backend"].dump();
    return none;
  }
  /// A point-to-point plan from the tool's rest position; its id once planned.
  std::string plan(double duration) {
    auto c = client();
    const json req{{"from", {0.6, 0.2}}, {"to", {0.0, 1.0636}}, {"duration", duration}};
    auto r = c.Post("/api/plans", op_, req.dump(), "application/json");
    EXPECT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
    if (!r || r->status != 202) return "";
    const std::string id = body_of(r).value("id", "");
    for (int i = 0; i < 1200; ++i) {
      auto g = c.Get("/api/plans/" + id, op_);
      if (!g || g->status != 200) break;
      const std::string st = body_of(g).value("status", "");
      if (st == "done") return id;
      if (st != "queued" && st != "running") break;
      std::this_thread::sleep_for(100ms);
    }
    ADD_FAILURE() << "plan " << id << " did not finish";
    return "";
  }
  std::string start_run(const std::string& plan_id) {
    auto r = client().Post("/api/runs", op_, json{{"plan_id", plan_id}}.dump(), "application/json");
    EXPECT_TRUE(r && r->status == 201) << (r ? r->body : "no answer");
    return r ? body_of(r).value("id", "") : "";
  }
  json wait_for_end(const std::string& id) {
    auto c = client();
    return test::wait_run_end(c, op_, id);
  }
  json samples(const std::string& id) {
    auto r = client().Get("/api/runs/" + id + "/samples?limit=100000", op_);
    EXPECT_TRUE(r && r->status == 200);
    return r && r->status == 200 ? body_of(r) : json();
  }
  httplib::Result post(const std::string& path, const httplib::Headers& who) {
    return client().Post(path, who, "", "application/json");
  }

  std::filesystem::path dir_;
  std::unique_ptr<ServeProcess> server_;
  httplib::Headers op_, viewer_;
};

TEST_F(HttpHardware, StatusNamesTheEmulatedBackendAndEachModulesStateInWords) {
  start({"--backend", "emulated", "--virtual-time"});
  const json st = status();
  EXPECT_EQ(st["server"]["backend"], "emulated");
  EXPECT_EQ(st["backend"]["kind"], "emulated");
  EXPECT_NE(st["backend"]["description"].get<std::string>().find("250000 bit/s"), std::string::npos)
      << st["backend"].dump();
  ASSERT_EQ(st["backend"]["modules"].size(), 2U) << st["backend"].dump();
  for (int id : {1, 2}) {
    const json& m = module(st, id);
    EXPECT_EQ(m["joint"], id);
    // Setup homed the modules and left them halted on their brakes.
    EXPECT_NE(m["state_text"].get<std::string>().find("halted"), std::string::npos) << m.dump();
    EXPECT_TRUE(m["homed"].get<bool>()) << m.dump();
    EXPECT_TRUE(m["halted"].get<bool>()) << m.dump();
    EXPECT_FALSE(m["error"].get<bool>()) << m.dump();
  }
  EXPECT_EQ(st["robot"]["mode"], "braked");
  // The idle loop reads the modules every cycle: the I/O share is there (how long it takes is
  // the benchmark's business, not a test's).
  EXPECT_GT(st["loop"]["io_time"].get<double>(), 0.0);
}

TEST_F(HttpHardware, ARunCompletesOnTheEmulatedModulesWithTheCanIoInEverySample) {
  start({"--backend", "emulated", "--virtual-time"});
  const std::string plan_id = plan(3.0);
  ASSERT_FALSE(plan_id.empty());
  const std::string run_id = start_run(plan_id);
  const json run = wait_for_end(run_id);
  EXPECT_EQ(run["outcome"], "completed") << run.dump();
  // Tracking through the emulated modules (approach first from the rest pose): the run's own
  // figure, bounded loosely (the in-process simulation of this move stays well under it).
  EXPECT_LT(run["metrics"]["max_e_ee"].get<double>(), 5e-3) << run["metrics"].dump();
  const json s = samples(run_id);
  ASSERT_GT(s["rows"].size(), 100U);
  const std::size_t io = test::column_index(s, "io_us");
  for (const json& row : s["rows"]) {
    ASSERT_GT(row[io].get<double>(), 0.0) << row.dump();
  }
  // Idle again afterwards: the scene holds the arm (server.idle), modules without error bits.
  const json st = status();
  EXPECT_EQ(st["robot"]["mode"], "holding") << st.dump();
  EXPECT_TRUE(st["faults"].empty()) << st.dump();
  for (int id : {1, 2}) EXPECT_FALSE(module(st, id)["halted"].get<bool>()) << st["backend"].dump();
}

TEST_F(HttpHardware, AnInjectedFaultEndsTheRunFaultedHaltedAndResetAndHomeClearIt) {
  // The fault fires 12 s after the emulator started; the run (approach + 20 s) is under way then.
  start(
      {"--backend", "emulated", "--virtual-time", "--fault", "following-error,module=2,after=12s"});
  const std::string plan_id = plan(20.0);
  ASSERT_FALSE(plan_id.empty());
  const std::string run_id = start_run(plan_id);
  const json run = wait_for_end(run_id);
  // The test's premise: the run started before the fault's time (else the next release would
  // clear the fault before the run and this test would say nothing about a fault during a run).
  const double started_after =
      (run.value("started_ms", 0.0) - status()["server"]["started_ms"].get<double>()) * 1e-3;
  ASSERT_LT(started_after, 10.0) << "planning took too long on this machine; raise after=12s";
  ASSERT_EQ(run["outcome"], "faulted") << run.dump();
  const std::string reason = run["stop_reason"];
  EXPECT_NE(reason.find("module 2"), std::string::npos) << reason;
  EXPECT_NE(reason.find("following error"), std::string::npos) << reason;

  // Safely stopped: the modules halted on their brakes, the arm does not move.
  json st = status();
  EXPECT_EQ(st["robot"]["mode"], "fault") << st.dump();
  ASSERT_FALSE(st["faults"].empty());
  EXPECT_NE(st["faults"][0].get<std::string>().find("following error"), std::string::npos);
  EXPECT_TRUE(module(st, 1)["halted"].get<bool>()) << st["backend"].dump();
  EXPECT_TRUE(module(st, 2)["halted"].get<bool>()) << st["backend"].dump();
  EXPECT_TRUE(module(st, 2)["error"].get<bool>()) << st["backend"].dump();
  EXPECT_NE(module(st, 2)["state_text"].get<std::string>().find("following error"),
            std::string::npos)
      << st["backend"].dump();
  const json q0 = st["robot"]["q_true"];
  std::this_thread::sleep_for(500ms);
  const json q1 = status()["robot"]["q_true"];
  for (int j = 0; j < 2; ++j) {
    EXPECT_NEAR(q1[j].get<double>(), q0[j].get<double>(), 1e-6) << "the braked arm moved";
  }
  // A new run is refused while the fault is latched.
  auto refused =
      client().Post("/api/runs", op_, json{{"plan_id", plan_id}}.dump(), "application/json");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 409) << refused->body;

  // Viewers may not reset or home; nothing changes.
  for (const char* path : {"/api/modules/2/reset", "/api/modules/1/home"}) {
    auto r = post(path, viewer_);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 403) << path << ": " << r->body;
  }
  EXPECT_TRUE(module(status(), 2)["error"].get<bool>());
  // An unknown module is a 404.
  auto unknown = post("/api/modules/9/reset", op_);
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404) << unknown->body;

  // The operator resets module 2: its error bits go, the arm stays halted. The fault clears once
  // no module reports an error: module 1's watchdog may have expired too while the arm stood
  // halted (the loop refreshes it only while it commands currents), so it is reset as well.
  auto reset = post("/api/modules/2/reset", op_);
  ASSERT_TRUE(reset);
  ASSERT_EQ(reset->status, 200) << reset->body;
  const json m2 = body_of(reset);
  EXPECT_EQ(m2["id"], 2);
  EXPECT_FALSE(m2["error"].get<bool>()) << m2.dump();
  EXPECT_TRUE(m2["halted"].get<bool>()) << m2.dump();
  auto reset1 = post("/api/modules/1/reset", op_);
  ASSERT_TRUE(reset1);
  ASSERT_EQ(reset1->status, 200) << reset1->body;
  EXPECT_FALSE(body_of(reset1)["error"].get<bool>()) << reset1->body;
  st = status();
  EXPECT_EQ(st["robot"]["mode"], "braked") << st.dump();
  EXPECT_TRUE(st["faults"].empty()) << st.dump();

  // Homing module 1 ends homed and halted.
  auto home = post("/api/modules/1/home", op_);
  ASSERT_TRUE(home);
  ASSERT_EQ(home->status, 200) << home->body;
  EXPECT_TRUE(body_of(home)["homed"].get<bool>()) << home->body;
  EXPECT_TRUE(body_of(home)["halted"].get<bool>()) << home->body;

  // And the arm runs again.
  const std::string short_plan = plan(2.0);
  const json again = wait_for_end(start_run(short_plan));
  EXPECT_EQ(again["outcome"], "completed") << again.dump();
}

TEST_F(HttpHardware, AFaultWhileHoldingBetweenRunsHaltsTheArmAndSaysWhy) {
  // A short run first: afterwards the scene holds the arm on the modules' currents.
  start({"--backend", "emulated", "--virtual-time", "--fault", "power-fault,module=1,after=10s"});
  const std::string plan_id = plan(2.0);
  const json run = wait_for_end(start_run(plan_id));
  ASSERT_EQ(run["outcome"], "completed") << run.dump();
  json st;
  for (int i = 0; i < 600; ++i) {
    st = status();
    if (st["robot"]["mode"] == "fault") break;
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_EQ(st["robot"]["mode"], "fault") << st.dump();
  ASSERT_FALSE(st["faults"].empty());
  const std::string why = st["faults"][0];
  EXPECT_NE(why.find("between runs"), std::string::npos) << why;
  EXPECT_NE(why.find("module 1"), std::string::npos) << why;
  EXPECT_TRUE(module(st, 1)["halted"].get<bool>()) << st["backend"].dump();
  EXPECT_TRUE(module(st, 2)["halted"].get<bool>()) << st["backend"].dump();
  for (int id : {1, 2}) {
    auto r = post("/api/modules/" + std::to_string(id) + "/reset", op_);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
  }
  st = status();
  EXPECT_EQ(st["robot"]["mode"], "braked") << st.dump();
  EXPECT_TRUE(st["faults"].empty()) << st.dump();
}

TEST_F(HttpHardware, ModuleCommandsAre409WhileARunIsActive) {
  start({"--backend", "emulated", "--virtual-time"});
  const std::string plan_id = plan(10.0);
  const std::string run_id = start_run(plan_id);
  auto r = post("/api/modules/1/home", op_);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409) << r->body;
  EXPECT_EQ(body_of(r)["kind"], "conflict") << r->body;
  post("/api/runs/" + run_id + "/stop", op_);
  EXPECT_EQ(wait_for_end(run_id)["outcome"], "stopped");
}

TEST_F(HttpHardware, TheSimulatedBackendHasNoModules) {
  start({});
  const json st = status();
  EXPECT_EQ(st["server"]["backend"], "simulated");
  EXPECT_EQ(st["backend"]["kind"], "sim");
  EXPECT_TRUE(st["backend"]["modules"].empty());
  EXPECT_EQ(st["loop"]["io_time"].get<double>(), 0.0);
  auto r = post("/api/modules/1/reset", op_);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404) << r->body;
  EXPECT_NE(body_of(r)["error"].get<std::string>().find("no modules"), std::string::npos);
}

TEST(ServeBackendFlags, BadBackendOrFaultIsBadUsageAndStartsNothing) {
  const auto dir = scratch_dir("serve_backend_flags");
  struct Case {
    std::string args, needle;
  };
  for (const Case& c : std::vector<Case>{
           {"--backend can0", "--backend"},
           {"--backend socketcand:nohost", "--backend"},
           {"--fault following-error,module=2", "--fault"},  // faults need the emulator
           {"--backend emulated --fault melting", "--fault"},
           {"--virtual-time", "--virtual-time"},  // simulated time: the emulated backend only
       }) {
    const auto data = dir / "data";
    std::filesystem::remove_all(data);
    const CliResult r = run_armop("serve --port 0 --data " + data.string() + " " + c.args, dir);
    EXPECT_EQ(r.exit_code, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.needle), std::string::npos) << c.args << ": " << r.err;
    EXPECT_EQ(r.out.find("listening"), std::string::npos) << c.args << ": " << r.out;
  }
}

}  // namespace
}  // namespace armop::test
