// armop-abuse-bench: how long POST /api/stop takes under slow and abusive clients (issue 13,
// "Load": the target is an answer within 100 ms), measured against the real `armop serve` over
// loopback, never inside a test (tests/server/http_abuse_test.cpp only checks that Stop is
// answered at all). For each abuse (none, slowloris, never-reading streams, idle connections) a
// fresh server plans a 10 s move, then `--repeat` times: start the run, let the abuse and the run
// go on side by side for a second, send Stop on a fresh connection, time the answer, wait for the
// run to end. It also reports the loop's missed deadlines and worst wake-up lateness over those
// runs (from /api/status). `--armop PATH` measures another build (e.g. one before the connection
// gate); a Stop that is not answered within --stop-timeout counts as locked out.
#include <signal.h>

// clang-format off
#include <httplib.h>
// clang-format on

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "abusive_clients.hpp"
#include "serve_process.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;
using Steady = std::chrono::steady_clock;
using armop::test::Abuse;
using armop::test::AbusiveClients;
using armop::test::ServeProcess;

struct BenchError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Options {
  std::string exe = ARMOP_EXE;
  fs::path scene = ARMOP_SOURCE_DIR "/scenes/powercube-2dof/scene.yaml";
  double dt = 0;  // 0: the scene's
  int repeat = 5;
  int slowloris = 200, streams = 32, idle = 1000;
  double stop_timeout = 10;
  fs::path work;
};

httplib::Client client(int port, double timeout_s) {
  httplib::Client c("127.0.0.1", port);
  const auto sec = static_cast<time_t>(timeout_s);
  const auto usec = static_cast<time_t>((timeout_s - static_cast<double>(sec)) * 1e6);
  c.set_connection_timeout(sec, usec);
  c.set_read_timeout(sec, usec);
  c.set_write_timeout(sec, usec);
  c.set_tcp_nodelay(true);
  return c;
}

json get(int port, const httplib::Headers& auth, const std::string& path) {
  auto r = client(port, 60).Get(path, auth);
  if (!r || r->status != 200) throw BenchError("GET " + path + " failed");
  return json::parse(r->body);
}

double pct(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(rank, 1, v.size()) - 1];
}

struct Row {
  std::string what;
  std::vector<double> stop_ms;  // answered Stops
  int locked_out = 0;
  std::uint64_t ticks = 0, missed = 0;
  double lateness_max_ms = 0;
};

Row measure(const Options& o, const fs::path& scene, const char* name, Abuse kind, int n,
            bool abused) {
  Row row;
  row.what = abused ? std::string(name) + " x" + std::to_string(n) : "no abuse";
  const fs::path data = o.work / ("data-" + std::to_string(std::rand()));
  ServeProcess server(o.exe, data, {"--scene", scene.string(), "--camera", "none"},
                      std::chrono::seconds(60));
  const int port = server.port();
  const httplib::Headers op = {{"Authorization", "Bearer " + server.operator_token()}};
  auto plan = client(port, 60).Post("/api/plans", op,
                                    R"({"from":[0.6,0.2],"to":[0.0,1.0636],"duration":10})",
                                    "application/json");
  if (!plan || plan->status != 202) throw BenchError("POST /api/plans failed");
  const std::string plan_id = json::parse(plan->body).value("id", "");
  for (int i = 0; i < 600; ++i) {
    if (get(port, op, "/api/plans/" + plan_id).value("status", "") == "done") break;
    std::this_thread::sleep_for(100ms);
  }
  std::unique_ptr<AbusiveClients> abuse;
  if (abused) {
    abuse = std::make_unique<AbusiveClients>(port, kind, n, server.viewer_token());
    for (int i = 0; i < 200 && abuse->connects() < static_cast<std::size_t>(n); ++i) {
      std::this_thread::sleep_for(50ms);
    }
  }
  const json loop0 = get(port, op, "/api/status")["loop"];
  for (int rep = 0; rep < o.repeat; ++rep) {
    auto run = client(port, 60).Post("/api/runs", op, json{{"plan_id", plan_id}}.dump(),
                                     "application/json");
    if (!run || run->status != 201) {
      throw BenchError(std::string("POST /api/runs failed under ") + row.what + ": " +
                       (run ? run->body : httplib::to_string(run.error())));
    }
    const std::string run_id = json::parse(run->body).value("id", "");
    std::this_thread::sleep_for(1s);
    auto c = client(port, o.stop_timeout);
    const auto t0 = Steady::now();
    auto stop = c.Post("/api/stop", op, "", "application/json");
    const double ms = std::chrono::duration<double, std::milli>(Steady::now() - t0).count();
    if (stop && stop->status == 200) {
      row.stop_ms.push_back(ms);
    } else {
      ++row.locked_out;
      // Stop through the process itself is not possible; wait for the move to end on its own.
    }
    for (int i = 0; i < 1200; ++i) {
      auto r = client(port, 60).Get("/api/runs/" + run_id, op);
      if (r && r->status == 200 && json::parse(r->body).value("outcome", "running") != "running") {
        break;
      }
      std::this_thread::sleep_for(100ms);
    }
  }
  const json loop1 = get(port, op, "/api/status")["loop"];
  row.ticks = loop1.value("ticks", 0ull) - loop0.value("ticks", 0ull);
  row.missed = loop1.value("missed_deadlines", 0ull) - loop0.value("missed_deadlines", 0ull);
  row.lateness_max_ms = loop1.value("lateness_max", 0.0) * 1e3;
  abuse.reset();
  server.terminate();
  return row;
}

int run(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw BenchError(a + " needs a value");
      return argv[++i];
    };
    if (a == "--armop") {
      o.exe = value();
    } else if (a == "--scene") {
      o.scene = value();
    } else if (a == "--dt") {
      o.dt = std::stod(value());
    } else if (a == "--repeat") {
      o.repeat = std::stoi(value());
    } else if (a == "--slowloris") {
      o.slowloris = std::stoi(value());
    } else if (a == "--streams") {
      o.streams = std::stoi(value());
    } else if (a == "--idle") {
      o.idle = std::stoi(value());
    } else if (a == "--stop-timeout") {
      o.stop_timeout = std::stod(value());
    } else if (a == "--work") {
      o.work = value();
    } else {
      std::printf(
          "usage: %s [--armop PATH] [--scene S] [--dt 0.002] [--repeat 5] [--slowloris 200]\n"
          "          [--streams 32] [--idle 1000] [--stop-timeout 10] [--work DIR]\n",
          argv[0]);
      return a == "--help" ? 0 : 2;
    }
  }
  if (!armop::test::allow_descriptors(static_cast<std::size_t>(o.idle) + 512)) {
    throw BenchError("cannot raise the descriptor limit for the idle connections");
  }
  if (o.work.empty()) {
    char tmpl[] = "/tmp/armop-abuse-bench-XXXXXX";
    if (mkdtemp(tmpl) == nullptr) throw BenchError("mkdtemp failed");
    o.work = tmpl;
  }
  fs::path scene = o.scene;
  if (o.dt > 0) {
    scene = o.work / "scene.yaml";
    std::ofstream(scene) << "extends: " << fs::absolute(o.scene).string() << "\ncontrol: {dt: "
                         << o.dt << "}\n";
  }
  std::fprintf(stderr, "armop-abuse-bench: %s, scene %s, %d Stops per abuse\n", o.exe.c_str(),
               scene.c_str(), o.repeat);
  std::vector<Row> rows;
  rows.push_back(measure(o, scene, "", Abuse::IdleConnections, 0, false));
  rows.push_back(measure(o, scene, "slowloris", Abuse::Slowloris, o.slowloris, true));
  rows.push_back(measure(o, scene, "never-reading streams", Abuse::SilentStreams, o.streams, true));
  rows.push_back(measure(o, scene, "idle connections", Abuse::IdleConnections, o.idle, true));
  std::printf("| abuse | Stop answered | Stop p50 / max [ms] | loop ticks | missed deadlines | "
              "lateness max [ms] |\n|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    char stop[64] = "locked out";
    if (!r.stop_ms.empty()) {
      std::snprintf(stop, sizeof stop, "%.1f / %.1f", pct(r.stop_ms, 0.5), pct(r.stop_ms, 1.0));
    }
    std::printf("| %s | %zu of %zu | %s | %llu | %llu | %.2f |\n", r.what.c_str(), r.stop_ms.size(),
                r.stop_ms.size() + static_cast<std::size_t>(r.locked_out), stop,
                static_cast<unsigned long long>(r.ticks), static_cast<unsigned long long>(r.missed),
                r.lateness_max_ms);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  signal(SIGPIPE, SIG_IGN);
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "armop-abuse-bench: %s\n", e.what());
    return 1;
  }
}
