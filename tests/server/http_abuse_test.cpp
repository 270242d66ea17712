// Slow and abusive clients (issue 13, "Load") against the real `armop serve` over loopback: under
// each abuse a run is started, POST /api/stop is answered and stops it, the loop does not fall
// behind, and the server closes what the abuse leaves hanging. Before the connection gate, each
// of these locked Stop out: 200 slowloris heads held every pool thread for good, 1 000 idle
// connections for about 40 s.
//
// No assertion measures speed. Stop must be answered within a bound of 3 s that only tells
// "answered" from "locked out" (a lockout lasts until the abuse ends); armop-abuse-bench measures
// the latency itself. Other waits only keep a broken server from hanging the suite.
#include <gtest/gtest.h>
#include <httplib.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "abusive_clients.hpp"
#include "cli_runner.hpp"
#include "http_client.hpp"
#include "serve_process.hpp"

namespace armop::test {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;
using Steady = std::chrono::steady_clock;

const std::string kP2P = R"({"from":[0.6,0.2],"to":[0.0,1.0636],"duration":10})";

class HttpAbuse : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(allow_descriptors(1500)) << "cannot open enough sockets for the abuse";
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    server_ = std::make_unique<ServeProcess>(
        ARMOP_EXE, scratch_dir(std::string("http_abuse_") + info->name()) / "data");
    op_ = bearer(server_->operator_token());
    viewer_ = bearer(server_->viewer_token());
  }
  httplib::Client client() const { return loopback_client(server_->port()); }

  json get(const std::string& path) {
    auto r = client().Get(path, op_);
    return r && r->status == 200 ? body_of(r) : json();
  }
  std::string done_plan() {
    auto r = client().Post("/api/plans", op_, kP2P, "application/json");
    EXPECT_TRUE(r && r->status == 202) << (r ? r->body : "no answer");
    if (!r || r->status != 202) return "";
    const std::string id = body_of(r).value("id", "");
    for (int i = 0; i < 1200; ++i) {
      const std::string st = get("/api/plans/" + id).value("status", "");
      if (st == "done") return id;
      if (st != "queued" && st != "running") break;
      std::this_thread::sleep_for(100ms);
    }
    ADD_FAILURE() << "plan " << id << " did not finish";
    return "";
  }
  /// Starts a run while `abuse` is on, stops it, and checks that Stop was answered, was effective
  /// and that the loop kept its period meanwhile.
  void run_and_stop_under(const AbusiveClients& abuse) {
    const std::string plan = done_plan();
    ASSERT_FALSE(plan.empty());
    const json loop0 = get("/api/status")["loop"];
    ASSERT_TRUE(loop0.is_object());

    auto started =
        client().Post("/api/runs", op_, json{{"plan_id", plan}}.dump(), "application/json");
    ASSERT_TRUE(started && started->status == 201) << (started ? started->body : "no answer");
    const std::string run = body_of(started).value("id", "");
    auto watcher = client();
    const json running = test::wait_run_samples(watcher, op_, run, 1);
    ASSERT_EQ(running.value("outcome", ""), "running") << running.dump();
    std::this_thread::sleep_for(1s);  // the abuse and the run side by side for a while
    ASSERT_GT(abuse.open(), 0) << to_string(abuse.kind()) << ": no abusive connection is open";

    // A fresh connection, as a browser's Stop button would make under this load.
    httplib::Client c("127.0.0.1", server_->port());
    c.set_connection_timeout(3, 0);
    c.set_read_timeout(3, 0);
    c.set_write_timeout(3, 0);
    const auto t0 = Steady::now();
    auto stop = c.Post("/api/stop", viewer_, "", "application/json");
    const double ms = std::chrono::duration<double, std::milli>(Steady::now() - t0).count();
    ASSERT_TRUE(stop) << to_string(abuse.kind())
                      << ": Stop was not answered within 3 s: " << httplib::to_string(stop.error());
    EXPECT_EQ(stop->status, 200) << stop->body;
    EXPECT_EQ(body_of(stop).value("stopping", false), true) << stop->body;
    RecordProperty("stop_ms", std::to_string(ms));

    const json ended = test::wait_run_end(watcher, op_, run);
    EXPECT_EQ(ended.value("outcome", ""), "stopped") << ended.dump();
    const json loop1 = get("/api/status")["loop"];
    ASSERT_TRUE(loop1.is_object());
    // The counters since the server started (a loop that restarted counts from zero again).
    const bool same_loop = loop1.value("ticks", 0ull) >= loop0.value("ticks", 0ull);
    const auto ticks = loop1.value("ticks", 0ull) - (same_loop ? loop0.value("ticks", 0ull) : 0);
    const auto missed = loop1.value("missed_deadlines", 0ull) -
                        (same_loop ? loop0.value("missed_deadlines", 0ull) : 0);
    RecordProperty("loop_ticks", std::to_string(ticks));
    RecordProperty("missed_deadlines", std::to_string(missed));
    EXPECT_GT(ticks, 0u);
    // A loop the HTTP side could stall would miss nearly every period under the abuse; the
    // bound only tells that from a scheduler's hiccup on a loaded machine (0 is the rule).
    EXPECT_LE(missed * 20, ticks) << missed << " of " << ticks << " deadlines missed under "
                                  << to_string(abuse.kind());
  }

  std::unique_ptr<ServeProcess> server_;
  httplib::Headers op_, viewer_;
};

TEST_F(HttpAbuse, SlowlorisHeadsDoNotLockOutStopAndAreClosed) {
  constexpr int kClients = 200;  // far more than the server has threads
  AbusiveClients abuse(server_->port(), Abuse::Slowloris, kClients);
  run_and_stop_under(abuse);
  // A head that never ends is closed by the server (the client re-opens at once).
  for (int i = 0; i < 600 && abuse.closed_by_server() < kClients; ++i) {
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_GE(abuse.closed_by_server(), static_cast<std::size_t>(kClients));
  // Meanwhile ordinary requests are served.
  EXPECT_TRUE(get("/api/status").is_object());
}

TEST_F(HttpAbuse, StreamsThatNeverReadDoNotLockOutStop) {
  constexpr int kClients = 32;  // every stream slot (HttpOptions::max_stream_clients)
  AbusiveClients abuse(server_->port(), Abuse::SilentStreams, kClients, server_->viewer_token());
  for (int i = 0; i < 600 && abuse.open() < kClients; ++i) std::this_thread::sleep_for(50ms);
  run_and_stop_under(abuse);
  EXPECT_TRUE(get("/api/status").is_object());
}

TEST_F(HttpAbuse, AThousandIdleConnectionsDoNotLockOutStop) {
  constexpr int kClients = 1000;
  AbusiveClients abuse(server_->port(), Abuse::IdleConnections, kClients);
  for (int i = 0; i < 600 && abuse.connects() < static_cast<std::size_t>(kClients); ++i) {
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_GE(abuse.connects(), static_cast<std::size_t>(kClients));
  run_and_stop_under(abuse);
  // Idle connections are closed by the server after the head timeout (and re-opened).
  for (int i = 0; i < 600 && abuse.closed_by_server() < static_cast<std::size_t>(kClients); ++i) {
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_GE(abuse.closed_by_server(), static_cast<std::size_t>(kClients));
}

TEST_F(HttpAbuse, AHeadThatNeverEndsIsAnswered408AndATooLargeHead431) {
  const int port = server_->port();
  const std::string host = "Host: 127.0.0.1:" + std::to_string(port) + "\r\n";
  // A head that starts and stops: the server answers 408 and closes.
  const std::string slow =
      exchange_raw(connect_loopback(port), "GET /api/status HTTP/1.1\r\n" + host + "X-Unfinished: 1");
  EXPECT_EQ(slow.rfind("HTTP/1.1 408 ", 0), 0u) << slow;
  EXPECT_NE(slow.find("\"kind\":\"invalid_request\""), std::string::npos) << slow;
  const std::string big = exchange_raw(
      connect_loopback(port),
      "GET /api/status HTTP/1.1\r\n" + host + "X-Big: " + std::string(70000, 'a') + "\r\n\r\n");
  EXPECT_EQ(big.rfind("HTTP/1.1 431 ", 0), 0u) << big.substr(0, 200);
  EXPECT_NE(big.find("\"kind\":\"too_large\""), std::string::npos) << big.substr(0, 400);
  // A request sent in one go, the client's side shut right after: still answered.
  const std::string got = exchange_raw(
      connect_loopback(port),
      "POST /api/stop HTTP/1.1\r\n" + host + "Authorization: Bearer " + server_->viewer_token() +
          "\r\nContent-Length: 0\r\n\r\n",
      /*shut_write=*/true);
  EXPECT_EQ(got.rfind("HTTP/1.1 200 ", 0), 0u) << got;
  EXPECT_NE(got.find("\"stopping\""), std::string::npos) << got;
}

TEST_F(HttpAbuse, KeepAliveAndPipelinedRequestsAreAnsweredInOrder) {
  // Two requests in one write on one connection: both answered, in order, on that connection.
  const int port = server_->port();
  const std::string host = "Host: 127.0.0.1:" + std::to_string(port) + "\r\n";
  const std::string auth = "Authorization: Bearer " + server_->viewer_token() + "\r\n";
  const std::string got = exchange_raw(
      connect_loopback(port), "GET /api/status HTTP/1.1\r\n" + host + auth + "\r\n" +
                                  "POST /api/stop HTTP/1.1\r\n" + host + auth +
                                  "Content-Length: 0\r\nConnection: close\r\n\r\n");
  const auto first = got.find("HTTP/1.1 200 ");
  const auto second = got.find("HTTP/1.1 200 ", first + 1);
  ASSERT_EQ(first, 0u) << got.substr(0, 400);
  ASSERT_NE(second, std::string::npos) << got.substr(0, 400);
  EXPECT_NE(got.find("\"robot\"", first), std::string::npos);
  EXPECT_NE(got.find("\"stopping\"", second), std::string::npos) << got.substr(second);
}

TEST(HttpAbuseCli, MaxStreamsBoundsTheLiveStreamsAndBadValuesAreRefused) {
  const auto dir = scratch_dir("http_abuse_max_streams");
  for (const char* bad : {"0", "1025", "x"}) {
    const CliResult r = run_armop(std::string("serve --port 0 --data ") + (dir / "bad").string() +
                                      " --max-streams " + bad,
                                  dir);
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.err;
    EXPECT_NE(r.err.find("--max-streams"), std::string::npos) << bad << ": " << r.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "bad" / "armop.db")) << bad;
  }
  ServeProcess server(ARMOP_EXE, dir / "data", {"--max-streams", "2"});
  // Two streams that never read hold both slots; the third is refused as the API documents.
  AbusiveClients streams(server.port(), Abuse::SilentStreams, 2, server.viewer_token());
  const auto viewer = bearer(server.viewer_token());
  int status = 0;
  std::string body;
  for (int i = 0; i < 600 && status != 503; ++i) {
    body.clear();
    auto third = loopback_client(server.port())
                .Get(
                    "/api/events", viewer,
                    // A stream that opens (a slot was still free) is closed by this client at once.
                    [](const httplib::Response& res) { return res.status != 200; },
                    [&](const char* d, std::size_t n) {
                      body.append(d, n);
                      return true;
                    });
    if (third) status = third->status;
    if (status != 503) std::this_thread::sleep_for(50ms);
  }
  EXPECT_EQ(status, 503) << body;
  EXPECT_NE(body.find("too many live-stream clients"), std::string::npos) << body;
}

}  // namespace
}  // namespace armop::test
