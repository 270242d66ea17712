// Security of `armop serve` over real HTTP on loopback (issue 13, "Security (tests)"), against the
// real server on the emulated PowerCube backend (so that the module routes act on modules):
//  - every operator route of the route table refuses an unauthenticated request (401) and a
//    viewer (403), and the refused request changed nothing (the state is read before and after);
//    the route table is read from the server (GET /api) and compared with this file's table, so a
//    new operator route fails the test until it is added here;
//  - every route refuses a foreign Host (DNS rebinding) and a foreign Origin (cross-site);
//  - the tokens are never in the server's output after its startup lines, its error output, the
//    run database (the bytes of armop.db and its journal files) or any download;
//  - an uploaded file is never stored as a file, never executable and never served back as
//    markup: no route answers it with an executable content type, the static files cannot reach
//    the data directory (../ and URL-encoded traversal);
//  - run logs are reached by id only: no route has a parameter other than an id, ids that are not
//    the server's own are 404, query parameters that look like file names are ignored;
//  - the data directory is created 0700 and every file in it 0600 (even with umask 0); an existing
//    one open to group or others is narrowed to 0700 (its files to 0600) with a warning on
//    stderr; a readable tokens file, or a directory or file of another user, is refused with
//    the reason and left as it was.
//
// Waiting loops have generous bounds that only keep a broken server from hanging the suite; no
// assertion depends on how fast anything is.
#include <gtest/gtest.h>
#include <httplib.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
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
namespace fs = std::filesystem;

const std::string kP2P = R"({"from":[0.6,0.2],"to":[0.0,1.0636],"duration":2})";

/// What the objects of the fixture are called; the table's requests use them.
struct Objects {
  std::string path, plan, run;
};

/// One request as the table describes it.
struct Call {
  std::string method, path, body, type;
};

/// An operator route: how to make a request on it that the operator would be granted (the same
/// request refused to everyone else), and what the operator's answer is.
struct OperatorRoute {
  std::string method, pattern;
  std::function<Call(const Objects&)> make;
  std::set<int> operator_status;
};

/// Every operator route of the server, in the order the operator's requests run at the end (each
/// leaves what the next needs). A route the server has and this table lacks fails the test.
const std::vector<OperatorRoute>& operator_routes() {
  static const std::vector<OperatorRoute> table = {
      {"POST", "/api/paths",
       [](const Objects&) {
         return Call{"POST", "/api/paths?name=second.svg",
                     slurp(source_path("scenes/powercube-2dof/scenario1.svg")), "image/svg+xml"};
       },
       {201}},
      {"POST", "/api/plans",
       [](const Objects&) { return Call{"POST", "/api/plans", kP2P, "application/json"}; },
       {202}},
      // The fixture's plan is done: the operator reaches Operator, which refuses (409).
      {"POST", "/api/plans/{plan}/cancel",
       [](const Objects& o) { return Call{"POST", "/api/plans/" + o.plan + "/cancel", "", ""}; },
       {409}},
      {"POST", "/api/runs",
       [](const Objects& o) {
         return Call{"POST", "/api/runs", json{{"plan_id", o.plan}}.dump(), "application/json"};
       },
       {201}},
      {"DELETE", "/api/runs/{run}",
       [](const Objects& o) { return Call{"DELETE", "/api/runs/" + o.run, "", ""}; },
       {200}},
      {"DELETE", "/api/plans/{plan}",
       [](const Objects& o) { return Call{"DELETE", "/api/plans/" + o.plan, "", ""}; },
       {200}},
      {"DELETE", "/api/paths/{path}",
       [](const Objects& o) { return Call{"DELETE", "/api/paths/" + o.path, "", ""}; },
       {200}},
      {"POST", "/api/robot/clear-fault",
       [](const Objects&) { return Call{"POST", "/api/robot/clear-fault", "", ""}; },
       {200}},
      {"POST", "/api/modules/{module}/reset",
       [](const Objects&) { return Call{"POST", "/api/modules/1/reset", "", ""}; },
       {200}},
      {"POST", "/api/modules/{module}/home",
       [](const Objects&) { return Call{"POST", "/api/modules/2/home", "", ""}; },
       {200}},
  };
  return table;
}

httplib::Result send(httplib::Client& c, const Call& call, const httplib::Headers& headers) {
  const std::string type = call.type.empty() ? "application/json" : call.type;
  if (call.method == "GET") return c.Get(call.path, headers);
  if (call.method == "DELETE") return c.Delete(call.path, headers, call.body, type);
  if (call.method == "PUT") return c.Put(call.path, headers, call.body, type);
  return c.Post(call.path, headers, call.body, type);
}

httplib::Headers with(httplib::Headers a, const httplib::Headers& b) {
  a.insert(b.begin(), b.end());
  return a;
}

/// Asserts a JSON error answer of the given status and kind.
void expect_refused(const httplib::Result& r, int status, const std::string& kind,
                    const std::string& context) {
  ASSERT_TRUE(r) << context << ": no answer (" << httplib::to_string(r.error()) << ")";
  EXPECT_EQ(r->status, status) << context << ": " << r->body;
  const json j = body_of(r);
  EXPECT_TRUE(j.is_object() && j.value("kind", "") == kind) << context << ": " << r->body;
}

bool contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

class HttpSecurity : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = scratch_dir(std::string("http_security_") + info->name());
  }
  void start() {
    server_ = std::make_unique<ServeProcess>(ARMOP_EXE, data(),
                                             std::vector<std::string>{"--backend", "emulated"});
    op_ = bearer(server_->operator_token());
    viewer_ = bearer(server_->viewer_token());
  }
  fs::path data() const { return dir_ / "data"; }
  httplib::Client client() const { return loopback_client(server_->port()); }
  std::string port() const { return std::to_string(server_->port()); }

  json get(const std::string& path) {
    auto r = client().Get(path, op_);
    EXPECT_TRUE(r && r->status == 200) << path << ": " << (r ? r->body : "no answer");
    return r && r->status == 200 ? body_of(r) : json();
  }
  /// The server's routes as GET /api lists them: (method, pattern) -> role.
  std::map<std::pair<std::string, std::string>, std::string> route_table() {
    std::map<std::pair<std::string, std::string>, std::string> routes;
    const json api = get("/api");
    for (const json& e : api["endpoints"]) {
      routes[{e["method"].get<std::string>(), e["path"].get<std::string>()}] = e["role"];
    }
    EXPECT_GE(routes.size(), 20U) << "GET /api lists too few routes";
    return routes;
  }
  /// Everything a refused request could have changed: the stored paths, plans and runs, what
  /// the robot and its modules do, and the data directory's files with their sizes.
  json state() {
    json s;
    s["paths"] = get("/api/paths");
    s["plans"] = get("/api/plans");
    s["runs"] = get("/api/runs");
    const json st = get("/api/status");
    s["robot_mode"] = st["robot"]["mode"];
    s["run"] = st["run"];
    s["faults"] = st["faults"];
    json modules = json::array();
    for (const json& m : st["backend"]["modules"]) {
      json keep = json::object();
      for (const auto& [k, v] : m.items()) {
        if (v.is_string() || v.is_boolean() || k == "id") keep[k] = v;  // states, not readings
      }
      modules.push_back(keep);
    }
    s["modules"] = modules;
    json files = json::object();
    for (const auto& e : fs::recursive_directory_iterator(data())) {
      if (e.is_regular_file() && e.path().filename() != "armop.lock") {
        files[e.path().lexically_relative(data()).string()] = e.file_size();
      }
    }
    s["files"] = files;
    return s;
  }
  std::string upload(const std::string& body, const std::string& type, const std::string& query) {
    auto r = client().Post("/api/paths" + query, op_, body, type);
    EXPECT_TRUE(r && r->status == 201) << (r ? r->body : "no answer");
    return r && r->status == 201 ? body_of(r).value("id", "") : "";
  }
  std::string plan(const std::string& request) {
    auto c = client();
    const auto [id, doc] = plan_and_wait(c, op_, request);
    EXPECT_EQ(doc.value("status", ""), "done") << id << ": " << doc.dump();
    return id;
  }
  json wait_for_end(const std::string& run) {
    auto c = client();
    return test::wait_run_end(c, op_, run);
  }
  /// A run of `plan_id` stopped by the operator once it has samples; its id.
  std::string stopped_run(const std::string& plan_id) {
    auto c = client();
    // A stop on the emulated modules may leave them halted with a latched fault: the operator
    // clears it, as a user would, before the next run.
    auto attempt = [&] {
      c.Post("/api/robot/clear-fault", op_, "", "application/json");
      return c.Post("/api/runs", op_, json{{"plan_id", plan_id}}.dump(), "application/json");
    };
    auto r = attempt();
    for (int i = 0; i < 50 && r && r->status == 409; ++i) {
      std::this_thread::sleep_for(100ms);
      r = attempt();
    }
    EXPECT_TRUE(r && r->status == 201) << (r ? r->body : "no answer") << " "
                                       << get("/api/status").dump();
    if (!r || r->status != 201) return "";
    const std::string id = body_of(r).value("id", "");
    test::wait_run_samples(c, op_, id, 10);
    c.Post("/api/stop", op_, "", "application/json");
    wait_for_end(id);
    return id;
  }
  Objects make_objects() {
    Objects o;
    o.path = upload(slurp(source_path("scenes/powercube-2dof/scenario1.svg")), "image/svg+xml", "");
    o.plan = plan(kP2P);
    o.run = stopped_run(o.plan);
    return o;
  }

  fs::path dir_;
  std::unique_ptr<ServeProcess> server_;
  httplib::Headers op_, viewer_;
};

TEST_F(HttpSecurity, EveryOperatorRouteRefusesNoTokenAndViewersAndChangesNothing) {
  start();
  const Objects objects = make_objects();
  ASSERT_FALSE(objects.path.empty() || objects.plan.empty() || objects.run.empty());

  // The table here and the server's route table name the same operator routes.
  std::set<std::pair<std::string, std::string>> served, tabled;
  for (const auto& [route, role] : route_table()) {
    if (role == "operator") served.insert(route);
  }
  for (const OperatorRoute& r : operator_routes()) tabled.insert({r.method, r.pattern});
  for (const auto& r : served) {
    EXPECT_TRUE(tabled.count(r)) << "operator route " << r.first << " " << r.second
                                 << " has no entry in operator_routes(): add one";
  }
  for (const auto& r : tabled) {
    EXPECT_TRUE(served.count(r)) << r.first << " " << r.second << " is not an operator route";
  }

  auto c = client();
  const std::string op_token = server_->operator_token();
  const json before = state();
  for (const OperatorRoute& route : operator_routes()) {
    const Call call = route.make(objects);
    const std::string what = route.method + " " + route.pattern + " (" + call.path + ")";
    const std::string sep = contains(call.path, "?") ? "&" : "?";
    expect_refused(send(c, call, {}), 401, "unauthorized", what + " without a token");
    expect_refused(send(c, call, bearer(std::string(64, 'f'))), 401, "unauthorized",
                   what + " with a wrong token");
    expect_refused(send(c, call, bearer(op_token.substr(0, 63))), 401, "unauthorized",
                   what + " with the operator token cut short");
    expect_refused(send(c, call, bearer(op_token + "0")), 401, "unauthorized",
                   what + " with the operator token and one more character");
    expect_refused(send(c, call, {{"Authorization", "Basic " + op_token}}), 401, "unauthorized",
                   what + " with the token under another scheme");
    Call in_query = call;
    in_query.path += sep + "token=" + op_token;
    expect_refused(send(c, in_query, {}), 401, "unauthorized", what + " with the token in the query");
    expect_refused(send(c, call, viewer_), 403, "forbidden", what + " as viewer");
    expect_refused(send(c, in_query, viewer_), 403, "forbidden",
                   what + " as viewer with the operator token in the query");
    // The operator's own token does not help a request from another site or another name.
    expect_refused(send(c, call, with(op_, {{"Origin", "http://evil.example"}})), 403, "forbidden",
                   what + " from another Origin");
    expect_refused(send(c, call, with(op_, {{"Host", "evil.example:" + port()}})), 403,
                   "forbidden", what + " for another Host");
  }
  EXPECT_EQ(state(), before) << "a refused request changed the server's state";

  // The control: the same requests with the operator token are granted (or reach Operator).
  for (const OperatorRoute& route : operator_routes()) {
    const Call call = route.make(objects);
    auto r = send(c, call, op_);
    ASSERT_TRUE(r) << call.method << " " << call.path;
    EXPECT_TRUE(route.operator_status.count(r->status))
        << "operator " << call.method << " " << call.path << ": " << r->status << " " << r->body;
    if (route.pattern == "/api/runs") {  // the run it started must end before the run is deleted
      c.Post("/api/stop", op_, "", "application/json");
      wait_for_end(body_of(r).value("id", ""));
    }
  }
  EXPECT_NE(state(), before) << "the operator's requests changed nothing: the control is void";
}

TEST_F(HttpSecurity, EveryRouteRefusesAForeignHostOrOrigin) {
  start();
  auto c = client();
  const std::string p = port();
  const std::vector<std::string> hosts = {
      "evil.example:" + p,          "evil.example",
      "127.0.0.1.evil.example:" + p, "localhost.evil.example:" + p,
      "127.0.0.1:" + p + ".evil",   "127.0.0.1:1",
      "127.0.0.1",                  "localhost.:" + p,
      "2130706433:" + p,            "[::ffff:127.0.0.1]:" + p,
      "user@127.0.0.1:" + p,        "127.0.0.1:" + p + ":" + p,
      "",                           "[::1:" + p,
  };
  const std::vector<std::string> origins = {
      "http://evil.example",          "null",
      "https://127.0.0.1:" + p,       "http://127.0.0.1:" + p + ".evil.example",
      "http://127.0.0.1:" + p + "/",  "http://localhost:1",
      "file://",                      "http://evil.example:" + p,
      "http://user@127.0.0.1:" + p,
  };
  for (const auto& [route, role] : route_table()) {
    std::string path = route.second;
    for (const char* kind : {"{path}", "{plan}", "{run}"}) {
      if (auto at = path.find(kind); at != std::string::npos) {
        const std::string k(kind + 1, std::strlen(kind) - 2);
        path.replace(at, std::strlen(kind), k + "_00000000abcd");
      }
    }
    if (auto at = path.find("{module}"); at != std::string::npos) path.replace(at, 8, "1");
    const Call call{route.first, path, "", ""};
    const std::string what = route.first + " " + path;
    for (const std::string& h : hosts) {
      expect_refused(send(c, call, with(op_, {{"Host", h}})), 403, "forbidden",
                     what + " Host '" + h + "'");
    }
    for (const std::string& o : origins) {
      expect_refused(send(c, call, with(op_, {{"Origin", o}})), 403, "forbidden",
                     what + " Origin '" + o + "'");
    }
  }
  // The user interface's files too, and the names this server does answer to pass.
  expect_refused(c.Get("/", {{"Host", "evil.example:" + p}}), 403, "forbidden", "UI foreign Host");
  for (const std::string& h : {"127.0.0.1:" + p, "localhost:" + p, "[::1]:" + p}) {
    auto r = c.Get("/api/status", with(viewer_, {{"Host", h}, {"Origin", "http://" + h}}));
    ASSERT_TRUE(r) << h;
    EXPECT_EQ(r->status, 200) << h << ": " << r->body;
  }
}

TEST_F(HttpSecurity, TokensAreNeverInTheLogsTheRunDatabaseOrADownload) {
  start();
  const std::string op_token = server_->operator_token();
  const std::string viewer_token = server_->viewer_token();
  const Objects o = make_objects();
  auto c = client();
  // Requests that carry the tokens where a careless server would log or store them.
  std::vector<std::string> downloads;
  for (const std::string& path : std::vector<std::string>{
           "/api/runs/" + o.run + "/log.csv", "/api/runs/" + o.run + "/log.mcap",
        "/api/runs/" + o.run + "/samples", "/api/runs/" + o.run, "/api/runs", "/api/plans",
        "/api/plans/" + o.plan, "/api/plans/" + o.plan + "/trajectory.csv", "/api/paths",
        "/api/paths/" + o.path, "/api/status", "/api/scene", "/api/scene/template.svg"}) {
    auto r = c.Get(path, viewer_);
    ASSERT_TRUE(r && r->status == 200) << path;
    downloads.push_back(r->body);
  }
  c.Get("/api/runs/" + op_token, op_);                            // a token as an id: 404
  c.Get("/api/status?token=" + op_token);                         // in the query: 401
  c.Get("/api/status", bearer(op_token + "x"));                   // almost the token: 401
  c.Post("/api/plans", op_, R"({"from":"x","note":")" + op_token + "\"}", "application/json");
  c.Post("/api/runs", op_, json{{"plan_id", o.plan}, {"token", op_token}}.dump(),
         "application/json");                                      // an unknown field: 400
  c.Post("/api/paths", bearer(viewer_token), "<svg/>", "image/svg+xml");  // viewer: 403
  {
    // The live stream takes the token from the address: hello, then the stream is dropped.
    httplib::Client s = loopback_client(server_->port());
    s.set_read_timeout(5, 0);
    std::string got;
    s.Get("/api/events?token=" + viewer_token, [&](const char* d, std::size_t n) {
      got.append(d, n);
      return got.find("event: hello") == std::string::npos;
    });
    EXPECT_TRUE(contains(got, "event: hello")) << got;
  }
  // A second run: its samples, metrics and settings go to the database while tokens fly around.
  const std::string second = stopped_run(o.plan);
  ASSERT_FALSE(second.empty());
  ASSERT_EQ(server_->terminate(SIGTERM), 0);

  // stdout: the tokens are in the startup lines that hand them to the user, nowhere else.
  const std::string out = server_->output();
  std::size_t listened = out.find("armop serve: listening on");
  ASSERT_NE(listened, std::string::npos) << out;
  const std::string startup = out.substr(0, listened), rest = out.substr(listened);
  EXPECT_TRUE(contains(startup, op_token) && contains(startup, viewer_token));
  for (const std::string& t : {op_token, viewer_token}) {
    EXPECT_FALSE(contains(rest, t)) << "a token in stdout after the startup lines";
    EXPECT_FALSE(contains(server_->stderr_text(), t)) << "a token in stderr";
    for (const std::string& d : downloads) EXPECT_FALSE(contains(d, t)) << "a token in " << d;
    // Every file the server wrote, the database and its journals byte for byte, except the
    // tokens file itself.
    std::size_t files = 0;
    for (const auto& e : fs::recursive_directory_iterator(data())) {
      if (!e.is_regular_file() || e.path().filename() == "tokens.json") continue;
      ++files;
      EXPECT_FALSE(contains(slurp(e.path().string()), t)) << "a token in " << e.path();
    }
    EXPECT_GE(files, 1U);
    EXPECT_TRUE(contains(slurp((data() / "armop.db").string()), "SQLite format 3"));
  }
}

TEST_F(HttpSecurity, UploadsAreNeverStoredAsFilesExecutedOrServedAsMarkup) {
  start();
  auto c = client();
  const std::string marker = "armop-xss-marker";
  const std::string svg = slurp(source_path("scenes/powercube-2dof/scenario1.svg"));
  // The drawing with a script, event handlers and a foreign object, as raw SVG and as a form
  // with an HTML file name and type.
  std::string hostile = svg;
  const auto close = hostile.rfind("</svg>");
  ASSERT_NE(close, std::string::npos);
  hostile.insert(close, "<script>alert('" + marker + "')</script><image href=\"x\" onerror=\"" +
                            marker + "\"/><foreignObject><div xmlns=\"http://www.w3.org/1999/"
                            "xhtml\">" + marker + "</div></foreignObject>");
  const std::string raw_id = upload(hostile, "image/svg+xml", "?name=" + marker + ".html");
  auto form = c.Post(
      "/api/paths", op_,
      httplib::MultipartFormDataItems{{"file", hostile, "../../" + marker + ".html", "text/html"}});
  ASSERT_TRUE(form && form->status == 201) << (form ? form->body : "no answer");
  const std::string form_id = body_of(form).value("id", "");
  ASSERT_FALSE(raw_id.empty() || form_id.empty());
  const std::string plan_id = plan(kP2P);

  // No file of the data directory holds the upload's name or is executable: it lives in the
  // database only.
  for (const auto& e : fs::recursive_directory_iterator(data())) {
    EXPECT_FALSE(contains(e.path().string(), marker)) << e.path();
    if (e.is_regular_file()) {
      EXPECT_EQ(e.status().permissions() & (fs::perms::owner_exec | fs::perms::group_exec |
                                            fs::perms::others_exec),
                fs::perms::none)
          << e.path() << " is executable";
    }
  }
  for (const auto& e : fs::recursive_directory_iterator(dir_)) {
    EXPECT_FALSE(contains(e.path().filename().string(), marker)) << e.path();
  }

  // Every GET route, with the uploads' ids: the marker only ever comes back inside JSON (which
  // nosniff keeps from being rendered), never as SVG, HTML or XML.
  std::size_t gets = 0;
  for (const auto& [route, role] : route_table()) {
    if (route.first != "GET" || route.second == "/api/events") continue;
    for (const std::string& id : {raw_id, form_id}) {
      std::string path = route.second;
      if (auto at = path.find("{path}"); at != std::string::npos) path.replace(at, 6, id);
      if (auto at = path.find("{plan}"); at != std::string::npos) path.replace(at, 6, plan_id);
      if (contains(path, "{")) continue;  // runs and modules hold no upload
      auto r = c.Get(path, op_);
      ASSERT_TRUE(r) << path;
      ++gets;
      const std::string type = r->get_header_value("Content-Type");
      EXPECT_EQ(r->get_header_value("X-Content-Type-Options"), "nosniff") << path;
      if (contains(r->body, marker)) {
        EXPECT_EQ(type, "application/json") << path << " serves the upload as " << type;
      }
      EXPECT_FALSE(contains(type, "html") || (contains(type, "xml") && contains(r->body, marker)))
          << path << ": " << type;
    }
  }
  EXPECT_GE(gets, 10U);

  // The user interface's files are the embedded ones: no name reaches the data directory.
  const std::string data_rel = fs::relative(data(), fs::current_path()).string();
  for (const std::string& path : std::vector<std::string>{
           "/" + marker + ".html", "/data/tokens.json", "/tokens.json", "/armop.db",
           "/../data/tokens.json", "/assets/../../data/armop.db", "/%2e%2e/data/tokens.json",
           "/%2e%2e%2f%2e%2e%2fdata%2farmop.db", "/..%2f..%2f" + data_rel + "%2ftokens.json",
           "/assets/..%5c..%5cdata%5ctokens.json", "/" + data().string() + "/tokens.json",
           "//" + data().string() + "/armop.db", "/index.html%00.db", "/api/../tokens.json",
           "/api/paths/" + raw_id + "/../../../tokens.json"}) {
    auto r = c.Get(path, op_);
    ASSERT_TRUE(r) << path;
    EXPECT_NE(r->status, 200) << path << ": " << r->get_header_value("Content-Type");
    EXPECT_FALSE(contains(r->body, server_->operator_token())) << path;
    EXPECT_FALSE(contains(r->body, "SQLite format 3")) << path;
    EXPECT_FALSE(contains(r->body, marker)) << path;
  }
}

TEST_F(HttpSecurity, RunLogsAreReachedByIdOnly) {
  start();
  auto c = client();
  // Every parameter of every route is an id of a kind the server makes (or a CAN module id).
  for (const auto& [route, role] : route_table()) {
    std::string_view p = route.second;
    for (auto at = p.find('{'); at != std::string_view::npos; at = p.find('{', at + 1)) {
      const std::string kind(p.substr(at + 1, p.find('}', at) - at - 1));
      EXPECT_TRUE(kind == "path" || kind == "plan" || kind == "run" || kind == "module")
          << route.second << " has a parameter {" << kind << "}";
    }
  }
  const std::string plan_id = plan(kP2P);
  const std::string run = stopped_run(plan_id);
  ASSERT_FALSE(run.empty());
  auto csv = c.Get("/api/runs/" + run + "/log.csv", viewer_);
  ASSERT_TRUE(csv && csv->status == 200);
  // A query that names a file is ignored: the answer is the run's log, nothing else.
  for (const std::string& q : std::vector<std::string>{"?path=/etc/passwd", "?file=../tokens.json", "?name=../armop.db",
                               "?id=../../tokens.json", "?run=" + run + "/../armop.db"}) {
    auto r = c.Get("/api/runs/" + run + "/log.csv" + q, viewer_);
    ASSERT_TRUE(r) << q;
    EXPECT_EQ(r->status, 200) << q;
    EXPECT_EQ(r->body, csv->body) << q;
  }
  const std::string db = fs::absolute(data() / "armop.db").string();
  for (const std::string& id : std::vector<std::string>{
           "..", "%2e%2e", "..%2farmop.db", "%2e%2e%2farmop.db", "..%2F..%2Fetc%2Fpasswd",
           "%2Fetc%2Fpasswd", httplib::detail::encode_query_param(db), run + "%2F..%2F..%2Ftokens.json",
           run + ".csv", run + "%00", run.substr(0, run.size() - 1), run + "0",
           "RUN_" + run.substr(4), "run_" + std::string(12, 'g'), "plan_" + run.substr(4),
           "run-" + run.substr(4), "run_" + run.substr(4, 11) + "A", "tokens.json"}) {
    for (const char* tail : {"/log.csv", "/log.mcap", "/samples", ""}) {
      const std::string path = "/api/runs/" + id + tail;
      auto r = c.Get(path, viewer_);
      ASSERT_TRUE(r) << path;
      EXPECT_EQ(r->status, 404) << path << ": " << r->body.substr(0, 200);
      EXPECT_FALSE(contains(r->body, "SQLite format 3")) << path;
      EXPECT_FALSE(contains(r->body, server_->operator_token())) << path;
      EXPECT_FALSE(contains(r->body, "root:")) << path;
    }
    expect_refused(c.Delete("/api/runs/" + id, op_), 404, "not_found", "DELETE run " + id);
  }
  // The run is still there: nothing above reached it.
  EXPECT_EQ(get("/api/runs/" + run).value("id", ""), run);
}

TEST_F(HttpSecurity, DataDirectoryIs0700AndEveryFileIn0600EvenWithUmaskZero) {
  const mode_t old = ::umask(0);  // the child inherits it: the server must not rely on a umask
  start();
  ::umask(old);
  const std::string plan_id = plan(kP2P);
  ASSERT_FALSE(stopped_run(plan_id).empty());
  auto mode = [](const fs::path& p) {
    struct stat st {};
    EXPECT_EQ(::lstat(p.c_str(), &st), 0) << p;
    return st.st_mode;
  };
  EXPECT_TRUE(S_ISDIR(mode(data())));
  EXPECT_EQ(mode(data()) & 07777, 0700U) << "the data directory";
  EXPECT_EQ(mode(data() / "tokens.json") & 07777, 0600U) << "tokens.json";
  std::set<std::string> seen;
  for (const auto& e : fs::recursive_directory_iterator(data())) {
    const mode_t m = mode(e.path());
    seen.insert(e.path().filename().string());
    if (S_ISDIR(m)) {
      EXPECT_EQ(m & 07777, 0700U) << e.path();
    } else {
      EXPECT_TRUE(S_ISREG(m)) << e.path() << " is neither a file nor a directory";
      EXPECT_EQ(m & 07777, 0600U) << e.path();
    }
  }
  for (const char* f : {"tokens.json", "armop.db", "armop.db-wal", "armop.db-shm"}) {
    EXPECT_TRUE(seen.count(f)) << f << " missing from " << data();
  }
  // A restart keeps the modes (nothing is re-created with wider ones).
  server_->terminate(SIGTERM);
  start();
  EXPECT_EQ(mode(data()) & 07777, 0700U);
  for (const auto& e : fs::recursive_directory_iterator(data())) {
    EXPECT_EQ(mode(e.path()) & 077, 0U) << e.path() << " after a restart";
  }
}

mode_t mode_of(const fs::path& p) {
  struct stat st {};
  EXPECT_EQ(::lstat(p.c_str(), &st), 0) << p;
  return st.st_mode & 07777;
}

TEST_F(HttpSecurity, AnExistingDataDirectoryOpenToOthersIsNarrowedWithAWarning) {
  start();
  const std::string plan_id = plan(kP2P);
  ASSERT_FALSE(stopped_run(plan_id).empty());
  const std::string token = server_->operator_token();
  server_->terminate(SIGTERM);
  // Opened up meanwhile (an archive unpacked, a chmod -R): the directory and the database files.
  fs::permissions(data(), fs::perms(0777));
  std::vector<fs::path> widened;
  for (const char* f : {"armop.db", "armop.db-wal", "armop.db-shm", "armop.lock"}) {
    if (fs::exists(data() / f)) {
      fs::permissions(data() / f, fs::perms(0666));
      widened.push_back(data() / f);
    }
  }
  ASSERT_FALSE(widened.empty());
  start();
  EXPECT_EQ(mode_of(data()), 0700U);
  for (const auto& e : fs::recursive_directory_iterator(data())) {
    EXPECT_EQ(mode_of(e.path()) & 077, 0U) << e.path();
  }
  const std::string err = server_->stderr_text();
  EXPECT_NE(err.find("warning: the data directory " + data().string() + " was mode 0777"),
            std::string::npos)
      << err;
  for (const fs::path& f : widened) {
    EXPECT_NE(err.find(f.string() + " was mode 0666; it is now 0600"), std::string::npos)
        << f << ": " << err;
  }
  // The same tokens and history: nothing was replaced.
  EXPECT_EQ(server_->operator_token(), token);
  EXPECT_EQ(get("/api/plans").size(), 1U);
  // A server started on the narrowed directory has nothing more to say.
  server_->terminate(SIGTERM);
  start();
  const std::string again = server_->stderr_text().substr(err.size());
  EXPECT_EQ(again.find("was mode"), std::string::npos) << again;
}

TEST_F(HttpSecurity, ATokensFileOthersCanReadIsRefusedAndLeftAsItWas) {
  start();
  server_->terminate(SIGTERM);
  const fs::path tokens = data() / "tokens.json";
  const std::string text = slurp(tokens.string());
  fs::permissions(tokens, fs::perms(0644));
  const CliResult r = run_armop("serve --port 0 --data " + data().string(), dir_);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("chmod 600 " + tokens.string()), std::string::npos) << r.err;
  EXPECT_EQ(r.out.find("operator URL"), std::string::npos) << "it served: " << r.out;
  EXPECT_EQ(mode_of(tokens), 0644U);
  EXPECT_EQ(slurp(tokens.string()), text);
}

TEST_F(HttpSecurity, ADataDirectoryOfAnotherUserIsRefusedAndLeftAsItWas) {
  // Root makes one (owned by nobody); any other user is refused /tmp, which root owns.
  const bool root = ::geteuid() == 0;
  fs::path other = "/tmp";
  if (root) {
    other = dir_ / "foreign";
    fs::create_directories(other);
    fs::permissions(other, fs::perms(0777));
    ASSERT_EQ(::chown(other.c_str(), 65534, 65534), 0) << std::strerror(errno);
  }
  const mode_t before = mode_of(other);
  const CliResult r = run_armop("serve --port 0 --data " + other.string(), dir_);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find(other.string() + " belongs to uid"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("nothing was changed"), std::string::npos) << r.err;
  EXPECT_EQ(mode_of(other), before);
  if (!root) return;
  EXPECT_TRUE(fs::is_empty(other)) << "files were created in another user's directory";

  // Our own directory holding another user's database (planted there): refused the same way.
  start();
  server_->terminate(SIGTERM);
  ASSERT_EQ(::chown((data() / "armop.db").c_str(), 65534, 65534), 0) << std::strerror(errno);
  const CliResult planted = run_armop("serve --port 0 --data " + data().string(), dir_);
  EXPECT_EQ(planted.exit_code, 1) << planted.err;
  EXPECT_NE(planted.err.find((data() / "armop.db").string() + " belongs to uid 65534"),
            std::string::npos)
      << planted.err;
}

}  // namespace
}  // namespace armop::test
