// The HTTP API (server/API.md) over real HTTP on loopback: each test starts the real
// `armop serve --port 0 --data <fresh dir>`, reads the printed URL and tokens from its stdout and
// talks to it with httplib::Client. Covers every endpoint, status code and auth rule, the
// bad-input kinds, the run lifecycle, restarts and a crash mid-run.
//
// Waiting loops (plans finishing, runs producing samples) have generous bounds that only keep a
// broken server from hanging the suite; no assertion depends on how fast anything is.
#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <regex>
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

const std::string kP2P = R"({"from":[0.6,0.2],"to":[0.0,1.0636],"duration":10})";
const std::string kRunLogHeader =
    "t,q1_des,q2_des,qd1_des,qd2_des,q1,q2,qd1,qd2,u1,u2,u1_ff,u2_ff,e_ee";
const std::string kPlanCsvHeader = "t,q1,q2,qd1,qd2,qdd1,qdd2,u1_ff,u2_ff,x_ee,y_ee";

/// Asserts a JSON error answer of the given status and kind.
void expect_error(const httplib::Result& r, int status, const std::string& kind,
                  const std::string& context) {
  ASSERT_TRUE(r) << context << ": no answer (" << httplib::to_string(r.error()) << ")";
  EXPECT_EQ(r->status, status) << context << ": " << r->body;
  const json j = body_of(r);
  ASSERT_TRUE(j.is_object()) << context << ": not JSON: " << r->body;
  EXPECT_EQ(j.value("kind", ""), kind) << context << ": " << r->body;
  EXPECT_TRUE(j.contains("error") && j["error"].is_string() &&
              !j["error"].get<std::string>().empty())
      << context;
  EXPECT_TRUE(j.contains("field") && j["field"].is_string()) << context;
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/json") << context;
}

class HttpApi : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = scratch_dir(std::string("http_api_") + info->name());
    start();
  }
  void start() {
    server_ = std::make_unique<ServeProcess>(ARMOP_EXE, dir_ / "data");
    op_ = bearer(server_->operator_token());
    viewer_ = bearer(server_->viewer_token());
  }
  httplib::Client client() const { return loopback_client(server_->port()); }
  std::string host() const { return "127.0.0.1:" + std::to_string(server_->port()); }

  std::string upload_scenario1() {
    auto r =
        client().Post("/api/paths", op_, slurp(source_path("scenes/powercube-2dof/scenario1.svg")),
                      "image/svg+xml");
    EXPECT_TRUE(r && r->status == 201) << (r ? r->body : "no answer");
    return r ? body_of(r).value("id", "") : "";
  }
  /// Submits a plan and waits for it to leave queued/running; the final plan document.
  json plan_and_wait(const std::string& request) {
    auto c = client();
    auto r = c.Post("/api/plans", op_, request, "application/json");
    EXPECT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
    if (!r || r->status != 202) return {};
    const std::string id = body_of(r).value("id", "");
    EXPECT_TRUE(std::regex_match(id, std::regex("plan_[0-9a-f]{12}"))) << id;
    json plan;
    for (int i = 0; i < 1200; ++i) {
      auto g = c.Get("/api/plans/" + id, op_);
      if (!g || g->status != 200) break;
      plan = body_of(g);
      const std::string status = plan.value("status", "");
      if (status != "queued" && status != "running") return plan;
      std::this_thread::sleep_for(100ms);
    }
    ADD_FAILURE() << "plan " << id << " did not finish: " << plan.dump();
    return plan;
  }
  std::string start_run(const std::string& plan_id) {
    auto r = client().Post("/api/runs", op_, json{{"plan_id", plan_id}}.dump(), "application/json");
    EXPECT_TRUE(r && r->status == 201) << (r ? r->body : "no answer");
    return r ? body_of(r).value("id", "") : "";
  }
  json run_doc(const std::string& id) {
    auto r = client().Get("/api/runs/" + id, op_);
    return r && r->status == 200 ? body_of(r) : json();
  }
  /// Waits until the stored run has at least `n` samples; the run document.
  json wait_for_samples(const std::string& id, int n) {
    auto c = client();
    return test::wait_run_samples(c, op_, id, n);
  }
  json wait_for_end(const std::string& id) {
    auto c = client();
    return test::wait_run_end(c, op_, id);
  }

  std::filesystem::path dir_;
  std::unique_ptr<ServeProcess> server_;
  httplib::Headers op_, viewer_;
};

/// Every endpoint of API.md with its role.
const std::set<std::tuple<std::string, std::string, std::string>> kEndpoints = {
    {"GET", "/api", "viewer"},
    {"GET", "/api/status", "viewer"},
    {"GET", "/api/camera/snapshot.jpg", "viewer"},
    {"GET", "/api/events", "viewer"},
    {"GET", "/api/scene", "viewer"},
    {"GET", "/api/scene/template.svg", "viewer"},
    {"POST", "/api/paths", "operator"},
    {"GET", "/api/paths", "viewer"},
    {"GET", "/api/paths/{path}", "viewer"},
    {"DELETE", "/api/paths/{path}", "operator"},
    {"POST", "/api/plans", "operator"},
    {"GET", "/api/plans", "viewer"},
    {"GET", "/api/plans/{plan}", "viewer"},
    {"GET", "/api/plans/{plan}/trajectory.csv", "viewer"},
    {"POST", "/api/plans/{plan}/cancel", "operator"},
    {"DELETE", "/api/plans/{plan}", "operator"},
    {"POST", "/api/runs", "operator"},
    {"POST", "/api/stop", "viewer"},
    {"POST", "/api/runs/{run}/stop", "viewer"},
    {"GET", "/api/runs", "viewer"},
    {"GET", "/api/runs/{run}", "viewer"},
    {"GET", "/api/runs/{run}/samples", "viewer"},
    {"GET", "/api/runs/{run}/log.csv", "viewer"},
    {"GET", "/api/runs/{run}/log.mcap", "viewer"},
    {"DELETE", "/api/runs/{run}", "operator"},
    {"POST", "/api/robot/clear-fault", "operator"},
    {"POST", "/api/modules/{module}/reset", "operator"},
    {"POST", "/api/modules/{module}/home", "operator"},
};

/// The pattern with well-formed ids that no object has.
std::string concrete(std::string path) {
  for (const std::string& kind : std::vector<std::string>{"path", "plan", "run"}) {
    const std::string p = "{" + kind + "}";
    if (auto at = path.find(p); at != std::string::npos)
      path.replace(at, p.size(), kind + "_00000000abcd");
  }
  // A module id the simulated backend does not have.
  if (auto at = path.find("{module}"); at != std::string::npos) path.replace(at, 8, "31");
  return path;
}

httplib::Result send(httplib::Client& c, const std::string& method, const std::string& path,
                     const httplib::Headers& headers, const std::string& body = "",
                     const std::string& type = "application/json") {
  if (method == "GET") return c.Get(path, headers);
  if (method == "DELETE") return c.Delete(path, headers);
  if (method == "PUT") return c.Put(path, headers, body, type);
  return c.Post(path, headers, body, type);
}

TEST_F(HttpApi, DiscoveryListsEveryEndpointWithItsRole) {
  auto c = client();
  auto r = c.Get("/api", op_);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200);
  const json j = body_of(r);
  EXPECT_EQ(j["name"], "armop");
  EXPECT_EQ(j["api_version"], 1);
  EXPECT_EQ(j["role"], "operator");
  std::set<std::tuple<std::string, std::string, std::string>> listed;
  for (const auto& e : j["endpoints"]) {
    listed.insert({e["method"].get<std::string>(), e["path"].get<std::string>(),
                   e["role"].get<std::string>()});
  }
  EXPECT_EQ(listed, kEndpoints);
  auto v = c.Get("/api", viewer_);
  ASSERT_TRUE(v);
  EXPECT_EQ(body_of(v)["role"], "viewer");
}

TEST_F(HttpApi, EveryApiRouteRefusesAMissingOrWrongToken) {
  auto c = client();
  for (const auto& [method, pattern, role] : kEndpoints) {
    const std::string path = concrete(pattern);
    expect_error(send(c, method, path, {}), 401, "unauthorized", method + " " + path + " no token");
    expect_error(send(c, method, path, bearer(std::string(64, '0'))), 401, "unauthorized",
                 method + " " + path + " wrong token");
    // The address carries a token for the event stream only.
    if (path != "/api/events") {
      expect_error(send(c, method, path + "?token=" + server_->operator_token(), {}), 401,
                   "unauthorized", method + " " + path + " query token");
    }
  }
  expect_error(c.Get("/api/nothing"), 401, "unauthorized", "unknown route without a token");
}

TEST_F(HttpApi, ViewerMayReadAndStopButIsRefusedOperatorRoutes) {
  auto c = client();
  for (const auto& [method, pattern, role] : kEndpoints) {
    if (role != "operator") continue;
    const std::string path = concrete(pattern);
    expect_error(send(c, method, path, viewer_, "{}"), 403, "forbidden",
                 "viewer " + method + " " + path);
  }
  const std::string before = client().Get("/api/paths", op_)->body;
  auto up = c.Post("/api/paths", viewer_, slurp(source_path("scenes/powercube-2dof/scenario1.svg")),
                   "image/svg+xml");
  expect_error(up, 403, "forbidden", "viewer upload");
  EXPECT_EQ(client().Get("/api/paths", op_)->body, before) << "a refused upload stored something";

  for (const std::string& path : std::vector<std::string>{"/api/status", "/api/scene", "/api/paths",
                                                          "/api/plans", "/api/runs"}) {
    auto r = c.Get(path, viewer_);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 200) << path << ": " << r->body;
  }
  auto stop = c.Post("/api/stop", viewer_, "", "application/json");
  ASSERT_TRUE(stop);
  EXPECT_EQ(stop->status, 200);
  EXPECT_EQ(body_of(stop)["stopping"], false);
}

TEST_F(HttpApi, ForeignHostOrOriginIsRefused) {
  auto c = client();
  const std::string port = std::to_string(server_->port());
  auto with = [&](httplib::Headers h) {
    h.insert(op_.begin(), op_.end());
    return h;
  };
  for (const std::string& h : std::vector<std::string>{"evil.example:" + port, "127.0.0.1:1",
                                                       "127.0.0.1.evil.example:" + port,
                                                       "localhost.evil.example:" + port}) {
    expect_error(c.Get("/api/status", with({{"Host", h}})), 403, "forbidden", "Host " + h);
  }
  expect_error(c.Get("/", {{"Host", "evil.example:" + port}}), 403, "forbidden",
               "UI, foreign Host");
  for (const std::string& o :
       std::vector<std::string>{"http://evil.example", "null", "https://127.0.0.1:" + port,
                                "http://127.0.0.1:" + port + ".evil.example"}) {
    expect_error(c.Post("/api/stop", with({{"Origin", o}}), "", "application/json"), 403,
                 "forbidden", "Origin " + o);
  }
  for (const std::string& h :
       std::vector<std::string>{"localhost:" + port, "127.0.0.1:" + port, "[::1]:" + port}) {
    auto r = c.Get("/api/status", with({{"Host", h}, {"Origin", "http://" + h}}));
    ASSERT_TRUE(r) << h;
    EXPECT_EQ(r->status, 200) << h << ": " << r->body;
  }
}

TEST_F(HttpApi, StrictHeadersOnEveryAnswer) {
  auto c = client();
  const std::vector<std::pair<std::string, httplib::Result>> answers = [&] {
    std::vector<std::pair<std::string, httplib::Result>> a;
    a.emplace_back("status", c.Get("/api/status", op_));
    a.emplace_back("401", c.Get("/api/status"));
    a.emplace_back("404", c.Get("/api/runs/run_00000000abcd", op_));
    a.emplace_back("ui", c.Get("/"));
    a.emplace_back("ui 404", c.Get("/assets/no-such-file.js"));
    return a;
  }();
  for (const auto& [name, r] : answers) {
    ASSERT_TRUE(r) << name;
    EXPECT_EQ(
        r->get_header_value("Content-Security-Policy"),
        "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
        "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'")
        << name;
    EXPECT_EQ(r->get_header_value("X-Content-Type-Options"), "nosniff") << name;
    EXPECT_EQ(r->get_header_value("X-Frame-Options"), "DENY") << name;
    EXPECT_EQ(r->get_header_value("Referrer-Policy"), "no-referrer") << name;
  }
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(answers[i].second->get_header_value("Cache-Control"), "no-store") << answers[i].first;
  }
}

TEST_F(HttpApi, UserInterfaceIsServedWithoutATokenAndWithoutListings) {
  auto c = client();
  auto index = c.Get("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->status, 200);
  EXPECT_NE(index->get_header_value("Content-Type").find("text/html"), std::string::npos);
  EXPECT_NE(index->body.find("<html"), std::string::npos);
  for (const std::string& path : std::vector<std::string>{
           "/assets/", "/assets", "/assets/no-such-file.js", "/../server/API.md"}) {
    auto r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_NE(r->status, 200) << path;
  }
}

TEST_F(HttpApi, StatusSceneAndTemplateAnswerTheirDocuments) {
  auto c = client();
  auto status = c.Get("/api/status", viewer_);
  ASSERT_TRUE(status);
  ASSERT_EQ(status->status, 200);
  const json s = body_of(status);
  for (const char* key : {"server", "robot", "run", "loop", "faults"})
    EXPECT_TRUE(s.contains(key)) << key;
  EXPECT_EQ(s["robot"]["q"].size(), 2u);
  EXPECT_TRUE(s["run"].is_null());

  auto scene = c.Get("/api/scene", viewer_);
  ASSERT_TRUE(scene);
  ASSERT_EQ(scene->status, 200);
  const json sc = body_of(scene);
  EXPECT_GT(sc["robot"]["l1"].get<double>(), 0.0);
  EXPECT_GT(sc["workspace"]["reachable"]["up"].size(), 2u);

  auto svg = c.Get("/api/scene/template.svg", viewer_);
  ASSERT_TRUE(svg);
  ASSERT_EQ(svg->status, 200);
  EXPECT_EQ(svg->get_header_value("Content-Type"), "image/svg+xml");
  EXPECT_NE(svg->body.find("<svg"), std::string::npos);
}

TEST_F(HttpApi, UploadsAsRawSvgOrMultipartListAndDelete) {
  auto c = client();
  const std::string svg = slurp(source_path("scenes/powercube-2dof/scenario1.svg"));
  auto raw = c.Post("/api/paths?name=scenario1.svg", op_, svg, "image/svg+xml");
  ASSERT_TRUE(raw);
  ASSERT_EQ(raw->status, 201) << raw->body;
  const json p = body_of(raw);
  const std::string id = p["id"];
  EXPECT_TRUE(std::regex_match(id, std::regex("path_[0-9a-f]{12}"))) << id;
  EXPECT_EQ(p["name"], "scenario1.svg");
  // The drawing holds the tool path and the obstacle's outline; both are candidates.
  const json* tool = nullptr;
  for (const auto& cand : p["candidates"]) {
    if (cand["id"] == "scenario1") tool = &cand;
  }
  ASSERT_NE(tool, nullptr) << p.dump();
  EXPECT_GT((*tool)["length"].get<double>(), 0.5);
  EXPECT_GT((*tool)["points"].size(), 2u);
  EXPECT_EQ((*tool)["in_reach"], true);

  auto form = c.Post("/api/paths", op_,
                     httplib::MultipartFormDataItems{{"file", svg, "drawn.svg", "image/svg+xml"}});
  ASSERT_TRUE(form);
  ASSERT_EQ(form->status, 201) << form->body;
  const std::string form_id = body_of(form)["id"];
  EXPECT_EQ(body_of(form)["name"], "drawn.svg");

  auto list = c.Get("/api/paths", viewer_);
  ASSERT_TRUE(list);
  std::set<std::string> ids;
  for (const auto& e : body_of(list)) ids.insert(e["id"]);
  EXPECT_EQ(ids, (std::set<std::string>{id, form_id}));

  auto one = c.Get("/api/paths/" + id, viewer_);
  ASSERT_TRUE(one);
  EXPECT_EQ(one->status, 200);
  EXPECT_EQ(body_of(one)["id"], id);

  auto del = c.Delete("/api/paths/" + id, op_);
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 200);
  EXPECT_EQ(body_of(del)["deleted"], true);
  expect_error(c.Get("/api/paths/" + id, op_), 404, "not_found", "deleted path");
  expect_error(c.Delete("/api/paths/" + id, op_), 404, "not_found", "deleted twice");
}

TEST_F(HttpApi, BadUploadsAreRefusedAndNothingIsStored) {
  auto c = client();
  auto malformed = c.Post("/api/paths", op_,
                          "<?xml version=\"1.0\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\">\n"
                          "<path d=\"M 0 0 L 10 10\"\n</svg>\n",
                          "image/svg+xml");
  expect_error(malformed, 400, "invalid_input", "malformed SVG");
  if (malformed) {
    // The parser's message names where the document broke.
    EXPECT_NE(body_of(malformed)["error"].get<std::string>().find("line"), std::string::npos)
        << malformed->body;
  }
  expect_error(
      c.Post("/api/paths", op_, std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16), "image/svg+xml"),
      400, "invalid_input", "not an SVG");
  expect_error(
      c.Post("/api/paths", op_, "<svg xmlns=\"http://www.w3.org/2000/svg\"/>", "image/svg+xml"),
      400, "invalid_input", "an SVG without a path");
  expect_error(c.Post("/api/paths", op_, R"({"svg":"<svg/>"})", "application/json"), 415,
               "invalid_request", "wrong content type");
  expect_error(
      c.Post("/api/paths", op_,
             httplib::MultipartFormDataItems{{"drawing", "<svg/>", "x.svg", "image/svg+xml"}}),
      400, "invalid_request", "form without field 'file'");
  expect_error(c.Post("/api/paths", op_, std::string(20 << 20, ' '), "image/svg+xml"), 413,
               "too_large", "a 20 MB body");
  auto list = c.Get("/api/paths", op_);
  ASSERT_TRUE(list);
  EXPECT_EQ(body_of(list), json::array()) << "a refused upload was stored";
}

TEST_F(HttpApi, IdsTheServerCannotHaveMadeAre404) {
  auto c = client();
  for (const std::string& path : std::vector<std::string>{
           "/api/paths/..%2F..%2Fetc%2Fpasswd", "/api/paths/../../etc/passwd", "/api/runs/run_XYZ",
           "/api/plans/plan_0123456789AB", "/api/runs/path_0123456789ab",
           "/api/runs/run_0123456789abc", "/api/runs/run_0123456789ab%00",
           "/api/plans/plan_0123456789ab/trajectory.csv/x", "/api/runs/run_00000000abcd/log.csv",
           "/api/plans/plan_00000000abcd"}) {
    expect_error(c.Get(path, op_), 404, "not_found", path);
  }
  expect_error(c.Delete("/api/runs/..", op_), 404, "not_found", "DELETE /api/runs/..");
}

TEST_F(HttpApi, RequestsWithWrongJsonAreRefused) {
  auto c = client();
  const std::string path_id = upload_scenario1();
  struct Case {
    std::string path, body, type;
    int status;
    std::string kind;
  };
  const std::vector<Case> cases = {
      {"/api/plans", "not json", "application/json", 400, "invalid_request"},
      {"/api/plans", "[1,2]", "application/json", 400, "invalid_request"},
      {"/api/plans", "", "application/json", 400, "invalid_request"},
      {"/api/plans", R"({"from":"a","to":[0,1]})", "application/json", 400, "invalid_request"},
      {"/api/plans", R"({"from":[0.6],"to":[0.0,1.0]})", "application/json", 400,
       "invalid_request"},
      {"/api/plans", R"({"from":[0.6,0.2],"to":[0.0,1.0636],"duration":"10"})", "application/json",
       400, "invalid_request"},
      {"/api/plans", R"({"path_id":5})", "application/json", 400, "invalid_request"},
      {"/api/plans", R"({"path_id":")" + path_id + R"(","tolerance_mm":"1"})", "application/json",
       400, "invalid_request"},
      {"/api/plans", R"({"path_id":"path_00000000abcd"})", "application/json", 404, "not_found"},
      {"/api/plans", kP2P, "text/plain", 415, "invalid_request"},
      {"/api/runs", R"({"plan_id":12})", "application/json", 400, "invalid_request"},
      {"/api/runs", R"({})", "application/json", 400, "invalid_request"},
      {"/api/runs", R"({"plan_id":"plan_00000000abcd"})", "application/json", 404, "not_found"},
      {"/api/runs", std::string(2 << 20, ' '), "application/json", 413, "too_large"},
  };
  for (const auto& k : cases) {
    expect_error(c.Post(k.path, op_, k.body, k.type), k.status, k.kind,
                 k.path + " " + k.body.substr(0, 80));
  }
  auto plans = c.Get("/api/plans", op_);
  ASSERT_TRUE(plans);
  EXPECT_EQ(body_of(plans), json::array()) << "a refused plan was stored";
  auto runs = c.Get("/api/runs", op_);
  ASSERT_TRUE(runs);
  EXPECT_EQ(body_of(runs), json::array()) << "a refused run was stored";
}

TEST_F(HttpApi, UnknownEndpointIs404AndWrongMethodIs405) {
  auto c = client();
  expect_error(c.Get("/api/nothing", op_), 404, "not_found", "unknown endpoint");
  auto put = c.Put("/api/status", op_, "{}", "application/json");
  expect_error(put, 405, "invalid_request", "PUT /api/status");
  if (put) {
    EXPECT_EQ(put->get_header_value("Allow"), "GET");
  }
  expect_error(c.Delete("/api/runs", op_), 405, "invalid_request", "DELETE /api/runs");
}

TEST_F(HttpApi, PlanRunStopAndDownloads) {
  auto c = client();
  const json plan = plan_and_wait(kP2P);
  ASSERT_EQ(plan.value("status", ""), "done") << plan.dump();
  const std::string plan_id = plan["id"];
  EXPECT_GT(plan["summary"]["duration"].get<double>(), 0.0);
  EXPECT_EQ(plan["trajectory"]["t"].size(), plan["trajectory"]["q1"].size());

  auto csv = c.Get("/api/plans/" + plan_id + "/trajectory.csv", viewer_);
  ASSERT_TRUE(csv);
  ASSERT_EQ(csv->status, 200);
  EXPECT_EQ(csv->body.substr(0, csv->body.find('\n')), kPlanCsvHeader);
  auto plans = c.Get("/api/plans", viewer_);
  ASSERT_TRUE(plans);
  ASSERT_EQ(body_of(plans).size(), 1u);

  const std::string run_id = start_run(plan_id);
  ASSERT_TRUE(std::regex_match(run_id, std::regex("run_[0-9a-f]{12}"))) << run_id;
  expect_error(c.Post("/api/runs", op_, json{{"plan_id", plan_id}}.dump(), "application/json"), 409,
               "conflict", "second run while one runs");
  expect_error(c.Delete("/api/runs/" + run_id, op_), 409, "conflict", "delete a running run");
  wait_for_samples(run_id, 1);
  auto status = c.Get("/api/status", viewer_);
  ASSERT_TRUE(status);
  const json s = body_of(status);
  ASSERT_TRUE(s["run"].is_object()) << s.dump();
  EXPECT_EQ(s["run"]["id"], run_id);

  auto stop = c.Post("/api/runs/" + run_id + "/stop", viewer_, "", "application/json");
  ASSERT_TRUE(stop);
  EXPECT_EQ(stop->status, 200);
  EXPECT_TRUE(body_of(stop)["stopping"].is_boolean());
  const json ended = wait_for_end(run_id);
  EXPECT_EQ(ended.value("outcome", ""), "stopped") << ended.dump();
  // Stop is idempotent: nothing moves any more, and saying so again is not an error.
  for (int i = 0; i < 2; ++i) {
    auto again = c.Post("/api/stop", viewer_, "", "application/json");
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 200);
    auto again_run = c.Post("/api/runs/" + run_id + "/stop", op_, "", "application/json");
    ASSERT_TRUE(again_run);
    EXPECT_EQ(again_run->status, 200);
    EXPECT_EQ(body_of(again_run)["stopping"], false);
  }

  auto log = c.Get("/api/runs/" + run_id + "/log.csv", viewer_);
  ASSERT_TRUE(log);
  ASSERT_EQ(log->status, 200);
  EXPECT_EQ(log->body.substr(0, kRunLogHeader.size()), kRunLogHeader);
  auto mcap = c.Get("/api/runs/" + run_id + "/log.mcap", viewer_);
  ASSERT_TRUE(mcap);
  ASSERT_EQ(mcap->status, 200);
  EXPECT_EQ(mcap->body.substr(0, 8), std::string("\x89MCAP0\r\n", 8));
  auto samples = c.Get("/api/runs/" + run_id + "/samples?from=0&limit=3", viewer_);
  ASSERT_TRUE(samples);
  ASSERT_EQ(samples->status, 200) << samples->body;
  const json sm = body_of(samples);
  EXPECT_EQ(sm["run_id"], run_id);
  EXPECT_EQ(sm["from"], 0);
  EXPECT_LE(sm["rows"].size(), 3u);
  EXPECT_GE(sm["rows"].size(), 1u);
  expect_error(c.Get("/api/runs/" + run_id + "/samples?from=abc", viewer_), 400, "invalid_request",
               "from=abc");
  auto runs = c.Get("/api/runs", viewer_);
  ASSERT_TRUE(runs);
  ASSERT_EQ(body_of(runs).size(), 1u);

  auto del = c.Delete("/api/runs/" + run_id, op_);
  ASSERT_TRUE(del);
  EXPECT_EQ(del->status, 200);
  expect_error(c.Get("/api/runs/" + run_id, op_), 404, "not_found", "deleted run");
  auto del_plan = c.Delete("/api/plans/" + plan_id, op_);
  ASSERT_TRUE(del_plan);
  EXPECT_EQ(del_plan->status, 200);
}

TEST_F(HttpApi, DrawnPathPlansAndPlanCancelAnswers) {
  auto c = client();
  const std::string path_id = upload_scenario1();
  // Two candidates: without a choice the plan fails and says which ones there are.
  const json unchosen = plan_and_wait(json{{"path_id", path_id}}.dump());
  EXPECT_EQ(unchosen.value("status", ""), "failed") << unchosen.dump();
  EXPECT_NE(unchosen["error"]["error"].get<std::string>().find("scenario1"), std::string::npos);
  const json plan = plan_and_wait(json{{"path_id", path_id}, {"candidate", "scenario1"}}.dump());
  EXPECT_EQ(plan.value("status", ""), "done") << plan.dump();
  EXPECT_GT(plan["tool_path"].size(), 2u);
  // Issue 9: the summary carries the time-optimal bound, the ratio and where limits are active.
  const json& summary = plan["summary"];
  EXPECT_EQ(summary.value("timing", ""), "near_optimal") << summary.dump();
  EXPECT_GT(summary.value("bound", 0.0), 0.0);
  EXPECT_NEAR(summary.value("bound_ratio", 0.0),
              summary.value("duration", 0.0) / summary.value("bound", 1.0), 1e-9);
  EXPECT_LE(summary.value("bound_ratio", 9.0), 1.15);
  EXPECT_GE(summary.value("max_path_deviation", 1.0),
            std::max(summary.value("executed_deviation", 1.0), summary.value("drawing_deviation", 1.0)));
  ASSERT_TRUE(summary["active_limits"].is_array());
  ASSERT_FALSE(summary["active_limits"].empty());
  EXPECT_TRUE(summary["active_limits"][0].contains("limit"));
  // Cancelling a finished plan is not an error of the request's form; the answer is JSON either
  // way (200, or 409 for a plan past cancelling).
  auto cancel =
      c.Post("/api/plans/" + plan.value("id", "") + "/cancel", op_, "", "application/json");
  ASSERT_TRUE(cancel);
  EXPECT_TRUE(cancel->status == 200 || cancel->status == 409) << cancel->body;
  EXPECT_TRUE(body_of(cancel).is_object());
}

TEST_F(HttpApi, EventStreamSaysHelloThenCarriesNumberedEvents) {
  std::mutex m;
  std::string received;
  std::atomic<bool> enough{false};
  std::thread reader([&] {
    auto c = client();
    // The address form, as EventSource sends it.
    c.Get("/api/events?token=" + server_->viewer_token(), [&](const char* d, std::size_t n) {
      std::lock_guard lock(m);
      received.append(d, n);
      return !enough.load();
    });
  });
  // Something to report: a path upload publishes an event, a plan publishes its progress.
  for (int i = 0; i < 600; ++i) {
    {
      std::lock_guard lock(m);
      if (received.find("event: hello") != std::string::npos) break;
    }
    std::this_thread::sleep_for(50ms);
  }
  upload_scenario1();
  plan_and_wait(kP2P);
  for (int i = 0; i < 600; ++i) {
    {
      std::lock_guard lock(m);
      if (received.find("event: plan") != std::string::npos) break;
    }
    std::this_thread::sleep_for(50ms);
  }
  enough = true;
  server_->terminate();  // ends the stream from the server's side, too
  reader.join();
  ASSERT_EQ(received.rfind("retry:", 0), 0u) << received.substr(0, 200);
  const auto hello = received.find("event: hello\ndata: ");
  ASSERT_NE(hello, std::string::npos) << received.substr(0, 400);
  const std::string hello_line =
      received.substr(hello + 19, received.find('\n', hello + 19) - hello - 19);
  const json h = json::parse(hello_line, nullptr, false);
  EXPECT_EQ(h.value("role", ""), "viewer");
  EXPECT_TRUE(h["status"].contains("robot"));
  EXPECT_TRUE(std::regex_search(received, std::regex("event: path\nid: \\d+\ndata: \\{")))
      << received.substr(0, 2000);
  EXPECT_TRUE(std::regex_search(received, std::regex("event: plan\nid: \\d+\ndata: \\{")))
      << received.substr(0, 2000);
  // Without a token, the stream is refused like any route.
  start();
  expect_error(client().Get("/api/events"), 401, "unauthorized", "stream without a token");
}

TEST_F(HttpApi, FullStreamCapacityAnswers503AndStopStillAnswers) {
  constexpr int kStreams = 32;  // HttpOptions::max_stream_clients by default
  std::atomic<int> open{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < kStreams; ++i) {
    clients.emplace_back([&] {
      auto c = client();
      bool counted = false;
      c.Get("/api/events", viewer_, [&](const char*, std::size_t) {
        if (!counted) {
          counted = true;
          ++open;
        }
        return true;
      });
    });
  }
  for (int i = 0; i < 1200 && open.load() < kStreams; ++i) std::this_thread::sleep_for(50ms);
  ASSERT_EQ(open.load(), kStreams);
  expect_error(client().Get("/api/events", viewer_), 503, "conflict", "stream 33");
  auto stop = client().Post("/api/stop", viewer_, "", "application/json");
  ASSERT_TRUE(stop);
  EXPECT_EQ(stop->status, 200);
  auto status = client().Get("/api/status", viewer_);
  ASSERT_TRUE(status);
  EXPECT_EQ(status->status, 200);
  EXPECT_EQ(server_->terminate(), 0);
  for (auto& t : clients) t.join();
}

TEST_F(HttpApi, StatusLinesGoToAPipeAsPlainLines) {
  // stdout is a pipe here: no carriage returns or escape codes, whole lines that name the state.
  std::string out;
  for (int i = 0; i < 600 && out.find("\narmop serve: robot ") == std::string::npos; ++i) {
    std::this_thread::sleep_for(100ms);
    out = server_->output();
  }
  EXPECT_NE(out.find("\narmop serve: robot "), std::string::npos) << out;
  EXPECT_EQ(out.find('\r'), std::string::npos);
  EXPECT_EQ(out.find('\033'), std::string::npos);
  EXPECT_EQ(server_->terminate(SIGINT), 0);
}

TEST_F(HttpApi, RestartKeepsTokensAndHistory) {
  const std::string op_token = server_->operator_token(), viewer_token = server_->viewer_token();
  EXPECT_NE(op_token, viewer_token);
  const std::string path_id = upload_scenario1();
  const json plan = plan_and_wait(kP2P);
  ASSERT_EQ(plan.value("status", ""), "done");
  const std::string run_id = start_run(plan["id"]);
  wait_for_samples(run_id, 1);
  auto stop = client().Post("/api/stop", op_, "", "application/json");
  ASSERT_TRUE(stop);
  EXPECT_EQ(stop->status, 200);
  const json ended = wait_for_end(run_id);
  EXPECT_EQ(server_->terminate(), 0) << server_->output();
  EXPECT_NE(server_->output().find("armop serve: stopped"), std::string::npos) << server_->output();

  start();
  EXPECT_EQ(server_->operator_token(), op_token);
  EXPECT_EQ(server_->viewer_token(), viewer_token);
  const json after = run_doc(run_id);
  EXPECT_EQ(after.value("outcome", ""), ended.value("outcome", "?")) << after.dump();
  EXPECT_EQ(after.value("samples", -1), ended.value("samples", -2));
  auto path = client().Get("/api/paths/" + path_id, op_);
  ASSERT_TRUE(path);
  EXPECT_EQ(path->status, 200);
  EXPECT_EQ(std::filesystem::status(dir_ / "data" / "tokens.json").permissions() &
                std::filesystem::perms::all,
            std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
}

TEST_F(HttpApi, SigtermMidRunStopsTheRobotAndRecordsTheRunStopped) {
  const json plan = plan_and_wait(kP2P);
  ASSERT_EQ(plan.value("status", ""), "done");
  const std::string run_id = start_run(plan["id"]);
  wait_for_samples(run_id, 1);
  EXPECT_EQ(server_->terminate(SIGTERM), 0) << server_->output();
  start();
  const json run = run_doc(run_id);
  EXPECT_EQ(run.value("outcome", ""), "stopped") << run.dump();
  EXPECT_GT(run.value("samples", 0), 0);
}

TEST_F(HttpApi, KillNineMidRunLeavesTheRunAbortedWithItsSamples) {
  const json plan = plan_and_wait(kP2P);
  ASSERT_EQ(plan.value("status", ""), "done");
  const std::string run_id = start_run(plan["id"]);
  const int stored = wait_for_samples(run_id, 1).value("samples", 0);
  server_->kill9();
  start();
  const json run = run_doc(run_id);
  EXPECT_EQ(run.value("outcome", ""), "aborted") << run.dump();
  EXPECT_GE(run.value("samples", 0), stored);
  auto samples = client().Get("/api/runs/" + run_id + "/samples?from=0&limit=10", op_);
  ASSERT_TRUE(samples);
  ASSERT_EQ(samples->status, 200);
  EXPECT_GE(body_of(samples)["rows"].size(), 1u);
  auto log = client().Get("/api/runs/" + run_id + "/log.csv", op_);
  ASSERT_TRUE(log);
  EXPECT_EQ(log->status, 200);
  EXPECT_EQ(log->body.substr(0, kRunLogHeader.size()), kRunLogHeader);
  // A new run may start after the crash: the stale one is no longer "running".
  const std::string next = start_run(plan["id"]);
  EXPECT_FALSE(next.empty());
}

}  // namespace
}  // namespace armop::test
