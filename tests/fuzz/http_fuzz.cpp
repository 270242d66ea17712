// The HTTP front end on arbitrary requests: the bytes a client would send (request line, headers,
// body) go through HttpServer::answer_raw, i.e. httplib's parser, the Host/Origin gate, the token,
// the route table with its path ids, the body kinds (JSON, SVG, multipart uploads, chunked) and
// Operator on the simulated robot. One server and one data directory serve the whole session;
// what an input created (paths, plans, runs) is cleaned up now and then so the state stays small.
//
// Promised, for every input:
//  - the answer is an HTTP/1.1 response with a status line;
//  - never 500 (an escaped exception or an internal error on bad input);
//  - every JSON error answer (4xx/5xx) has a JSON body with "kind" (HEAD answers have no body);
//  - no API answer is 2xx unless the request carries a token, and none creates something (201,
//    202) unless it carries the operator token.
// The seeds (corpus/http) and the dictionary (http.dict) use the fixed tokens below.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "armop/server/http_server.hpp"
#include "armop/server/operator.hpp"
#include "armop/server/tokens.hpp"
#include "fuzz_target.hpp"

namespace {

constexpr const char* kOperatorToken =
    "0000000000000000000000000000000000000000000000000000000000000001";
constexpr const char* kViewerToken =
    "0000000000000000000000000000000000000000000000000000000000000002";

struct Harness {
  std::filesystem::path dir;
  armop::AccessTokens tokens{kOperatorToken, kViewerToken};
  std::unique_ptr<armop::Operator> op;
  std::unique_ptr<armop::HttpServer> server;
  std::size_t inputs = 0;

  Harness() {
    char tmpl[] = "/tmp/armop-http-fuzz-XXXXXX";
    if (::mkdtemp(tmpl) == nullptr) armop::fuzz::violated("mkdtemp failed");
    dir = tmpl;
    armop::OperatorOptions o;
    o.scene_path = std::string(ARMOP_SOURCE_DIR) + "/scenes/powercube-2dof/scene.yaml";
    o.data_dir = (dir / "data").string();
    o.backend = "sim";
    o.camera = "none";
    op = std::make_unique<armop::Operator>(o);
    armop::HttpOptions h;
    h.bind = "127.0.0.1";
    h.port = 8080;
    h.max_upload_bytes = std::size_t{1} << 20;
    server = std::make_unique<armop::HttpServer>(*op, tokens, h);
  }
  ~Harness() {
    server.reset();
    op.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }

  /// After each input: nothing moves, no plan keeps the planner busy; every 100 inputs the
  /// history is emptied.
  void tidy(int status) {
    if (status == 201) op->stop_all();  // a run may have started
    const bool sweep = ++inputs % 100 == 0;
    if (status != 202 && !sweep) return;
    for (const auto& p : op->plans()) {
      const std::string& st = p.status;
      const std::string& id = p.id;
      try {
        if (st == "queued" || st == "running") op->cancel_plan(id);
      } catch (const armop::Error&) {  // finished meanwhile
      }
    }
    if (!sweep) return;
    for (const auto& r : op->runs()) {
      try {
        op->delete_run(r.id);
      } catch (const armop::Error&) {  // still active
      }
    }
    for (const auto& p : op->plans()) {
      try {
        op->delete_plan(p.id);
      } catch (const armop::Error&) {  // still running
      }
    }
    for (const auto& p : op->paths()) {
      try {
        op->delete_path(p.id);
      } catch (const armop::Error&) {
      }
    }
  }
};

Harness& harness() {
  static Harness* h = new Harness();  // never destroyed: libFuzzer exits without unwinding
  return *h;
}

bool contains(std::string_view haystack, std::string_view needle) {
  return haystack.find(needle) != std::string_view::npos;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Harness& h = harness();
  const std::string_view request = armop::fuzz::text_of(data, size);
  const std::string answer = h.server->answer_raw(request);
  if (answer.empty()) {  // httplib answers nothing to a request line it cannot even read
    h.tidy(0);
    return 0;
  }
  ARMOP_FUZZ_CHECK(answer.rfind("HTTP/1.1 ", 0) == 0 && answer.size() >= 12);
  const int status = std::atoi(answer.substr(9, 3).c_str());
  if (std::getenv("ARMOP_HTTP_FUZZ_TRACE") != nullptr) {  // which seed reaches what
    std::fprintf(stderr, "  %.*s -> %d\n", static_cast<int>(request.find('\r')), request.data(),
                 status);
  }
  ARMOP_FUZZ_CHECK(status >= 100 && status <= 599);
  ARMOP_FUZZ_CHECK(status != 500);
  const auto head_end = answer.find("\r\n\r\n");
  ARMOP_FUZZ_CHECK(head_end != std::string::npos);
  const std::string_view head = std::string_view(answer).substr(0, head_end);
  const std::string_view body = std::string_view(answer).substr(head_end + 4);
  // Every /api answer says no-store; the user interface's files do not.
  const bool api = contains(head, "Cache-Control: no-store");
  // A HEAD answer carries the headers of the GET answer without its body.
  // (httplib skips leading white space of the request line: look for HEAD near its start.)
  const bool head_request = request.substr(0, 16).find("HEAD") != std::string_view::npos;
  if (status >= 400 && !head_request && contains(head, "Content-Type: application/json")) {
    const auto j = nlohmann::json::parse(body, nullptr, false);
    ARMOP_FUZZ_CHECK(j.is_object() && j.contains("kind") && j["kind"].is_string());
  }
  if (api && status >= 200 && status < 300) {
    ARMOP_FUZZ_CHECK(contains(request, kOperatorToken) || contains(request, kViewerToken));
    if (status == 201 || status == 202) ARMOP_FUZZ_CHECK(contains(request, kOperatorToken));
  }
  h.tidy(status);
  return 0;
}
