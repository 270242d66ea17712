// armop-serve-bench: the operator server's figures for the note (issue 7), measured against the
// real `armop serve` process over loopback HTTP, never inside a test:
//   1. loop lateness / step time / missed deadlines during a run, alone and under stream load,
//   2. latency from a loop sample to the client's receipt of its `samples` event,
//   3. time from POST /api/runs to the first controller sample and to the first samples event,
//   4. first page load: bytes and sequential fetch time of / and everything it references.
// Each measurement starts a fresh server (fresh --data dir, port 0), so runs do not share the arm's
// pose, the store or the stream hub. It prints Markdown tables. Any endpoint that answers other
// than the API documents is reported with its status and body and the benchmark exits 1: a figure
// measured around a misbehaving server would be a wrong figure.
//
// No armop library header is included: the benchmark sees the server only as a client does
// (tests/support/serve_process.hpp only runs the executable). Were one included, it would go
// before httplib.h: httplib's <resolv.h> `_res` macro breaks Eigen.
#include <signal.h>
#include <unistd.h>

// clang-format off
#include <httplib.h>
// clang-format on

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "serve_process.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;
using Steady = std::chrono::steady_clock;

/// The benchmark's own failure: what went wrong, to stderr, exit 1.
struct BenchError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

std::int64_t wall_ns() {
  // The server stamps t0_ns/published_ns with system_clock; same machine, same clock.
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double since_ms(Steady::time_point t0) {
  return std::chrono::duration<double, std::milli>(Steady::now() - t0).count();
}

/// Nearest-rank percentile (p in 0..1) of a copy; NaN when empty, so an empty column shows.
double pct(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const auto rank = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(rank, 1, v.size()) - 1];
}

std::string fmt(double v, int decimals = 1) {
  if (std::isnan(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// ---------------------------------------------------------------------------------------------
// The server process

using armop::test::ServeProcess;

/// A bound only against a server that never comes up; startup takes well under a second.
constexpr std::chrono::seconds kStartupBound{60};

// ---------------------------------------------------------------------------------------------
// HTTP helpers: every answer is checked against the status the API documents.

struct Api {
  int port;
  std::string token;

  httplib::Client client() const {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(30, 0);
    c.set_keep_alive(true);
    // Browsers and curl send with TCP_NODELAY; without it httplib's client writes a POST's
    // headers and body separately and Nagle holds the body, which is the client's delay, not
    // the server's.
    c.set_tcp_nodelay(true);
    return c;
  }
  httplib::Headers auth() const { return {{"Authorization", "Bearer " + token}}; }
};

std::string describe(const std::string& what, const httplib::Result& r) {
  if (!r) return what + ": no answer (" + httplib::to_string(r.error()) + ")";
  return what + ": status " + std::to_string(r->status) + ", body " + r->body;
}

json expect_json(const std::string& what, const httplib::Result& r, int status) {
  if (!r || r->status != status) {
    throw BenchError(describe(what, r) + " (expected " + std::to_string(status) + ")");
  }
  json j = json::parse(r->body, nullptr, false);
  if (j.is_discarded()) throw BenchError(what + ": answer is not JSON: " + r->body);
  return j;
}

json get_json(httplib::Client& c, const Api& api, const std::string& path) {
  return expect_json("GET " + path, c.Get(path.c_str(), api.auth()), 200);
}

json post_json(httplib::Client& c, const Api& api, const std::string& path, const json& body,
               int status) {
  return expect_json("POST " + path + " " + body.dump(),
                     c.Post(path.c_str(), api.auth(), body.dump(), "application/json"), status);
}

// ---------------------------------------------------------------------------------------------
// Live-stream clients

struct SamplesEvent {
  std::int64_t recv_ns;  // system_clock when the chunk that completed the event arrived
  std::string data;      // parsed after the run, so that parsing does not load the machine
};

/// One GET /api/events client on its own thread, reading continuously like a browser tab. It
/// keeps the `samples` events (with their receive time) and counts the rest.
class StreamClient {
 public:
  StreamClient(const Api& api, std::atomic<bool>& stop) : api_(api), stop_(stop) {
    thread_ = std::thread([this] { main(); });
  }
  StreamClient(const StreamClient&) = delete;
  StreamClient& operator=(const StreamClient&) = delete;
  ~StreamClient() { join(); }
  void join() {
    if (thread_.joinable()) thread_.join();
  }

  /// Waits for the hello event (the stream is subscribed from then on); false on timeout/error.
  bool wait_hello(std::chrono::seconds timeout) {
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, timeout, [&] { return hello_ || finished_; }) && hello_;
  }

  // Read after join().
  std::vector<SamplesEvent> samples;
  std::size_t state_events = 0;
  int status = 0;
  std::string error_body;
  std::string failure;  // transport error, if the stream ended other than by our stop

 private:
  void main() {
    httplib::Client c("127.0.0.1", api_.port);
    c.set_tcp_nodelay(true);
    // state events come at >= 20 Hz and keep-alives every 5 s: a 30 s silence is a dead stream.
    c.set_read_timeout(30, 0);
    std::string buf;
    const std::string path = "/api/events?token=" + api_.token;
    auto res = c.Get(
        path.c_str(), httplib::Headers{},
        [&](const httplib::Response& r) {
          status = r.status;
          return true;  // also read an error's body, to report it
        },
        [&](const char* data, std::size_t n) {
          const std::int64_t now = wall_ns();
          if (status != 200) {
            error_body.append(data, n);
            return true;
          }
          buf.append(data, n);
          std::size_t end;
          while ((end = buf.find("\n\n")) != std::string::npos) {
            on_event(std::string_view(buf).substr(0, end), now);
            buf.erase(0, end + 2);
          }
          return !stop_.load(std::memory_order_relaxed);
        });
    if (!res && res.error() != httplib::Error::Canceled) failure = httplib::to_string(res.error());
    std::lock_guard lock(mutex_);
    finished_ = true;
    cv_.notify_all();
  }

  void on_event(std::string_view block, std::int64_t now) {
    std::string_view name, data;
    std::size_t pos = 0;
    while (pos < block.size()) {
      std::size_t eol = block.find('\n', pos);
      if (eol == std::string_view::npos) eol = block.size();
      const std::string_view line = block.substr(pos, eol - pos);
      if (line.rfind("event: ", 0) == 0) name = line.substr(7);
      if (line.rfind("data: ", 0) == 0) data = line.substr(6);
      pos = eol + 1;
    }
    if (name == "samples") {
      samples.push_back({now, std::string(data)});
    } else if (name == "state") {
      ++state_events;
    } else if (name == "hello") {
      std::lock_guard lock(mutex_);
      hello_ = true;
      cv_.notify_all();
    }
  }

  Api api_;
  std::atomic<bool>& stop_;
  std::thread thread_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool hello_ = false;
  bool finished_ = false;
};

/// GET /api/status as fast as one client can, on one keep-alive connection.
class StatusPoller {
 public:
  StatusPoller(const Api& api, std::atomic<bool>& stop, bool fresh_connections)
      : api_(api), stop_(stop), fresh_(fresh_connections) {
    thread_ = std::thread([this] { main(); });
  }
  StatusPoller(const StatusPoller&) = delete;
  StatusPoller& operator=(const StatusPoller&) = delete;
  ~StatusPoller() { join(); }
  void join() {
    if (thread_.joinable()) thread_.join();
  }

  std::size_t ok = 0;
  std::vector<double> latency_ms;
  std::string first_error;  // the first answer that was not 200, verbatim
  std::size_t errors = 0;
  double seconds = 0.0;

 private:
  void main() {
    httplib::Client c = api_.client();
    // A fresh connection per request costs the server an accept and a pool hand-off each time.
    if (fresh_) c.set_keep_alive(false);
    const auto headers = api_.auth();
    const auto t0 = Steady::now();
    while (!stop_.load(std::memory_order_relaxed)) {
      const auto t = Steady::now();
      auto r = c.Get("/api/status", headers);
      latency_ms.push_back(since_ms(t));
      if (r && r->status == 200) {
        ++ok;
      } else {
        if (errors++ == 0) first_error = describe("GET /api/status", r);
      }
    }
    seconds = since_ms(t0) / 1e3;
  }

  Api api_;
  std::atomic<bool>& stop_;
  bool fresh_;
  std::thread thread_;
};

// ---------------------------------------------------------------------------------------------
// One measured run

struct RunFigures {
  int rate_hz = 0;
  std::string load;  // "alone" or "20 streams + poller"
  int rep = 0;
  std::string outcome;
  std::size_t rows = 0;
  std::vector<double> lateness_us, step_us;
  std::vector<double> io_us;  // read_state + apply_currents per sample (a camera frame's cost shows here)
  long long missed = 0, dropped = 0, ticks = 0;
  // Stream
  std::size_t clients = 0;
  std::size_t events_min = 0, events_max = 0;
  std::size_t rows_recv_min = 0;
  std::vector<double> latency_ms, transport_ms;
  std::vector<double> oldest_ms;  // the same for each event's first row: what batching adds
  std::size_t t0_missing = 0;
  // Start-up of the run
  double post_to_t0_ms = std::nan(""), post_to_event_ms = std::nan(""), post_answer_ms = 0;
  // Poller
  double polls_per_s = std::nan(""), poll_p50_ms = std::nan(""), poll_p99_ms = std::nan("");
  std::size_t poll_errors = 0;
};

struct Options {
  std::string exe;
  fs::path scene;
  std::vector<int> rates{50, 500};
  int clients = 20;
  int repeat = 2;
  int page_loads = 10;
  bool poll_fresh = false;  // status poller: keep-alive (a browser) or a connection per request
  double duration = 10.0;
  std::string feedback = "encoder";  // the runs' "feedback" (vision/fused: the synthetic camera)
  fs::path work;
  bool work_is_ours = false;  // only a directory the benchmark made is removed at the end
  bool keep = false;
};

/// The scene for a rate: the given scene if its dt already is 1/rate, else a temporary scene
/// that extends it and overrides only control.dt (so the robot, plant and controller are the
/// same and only the period differs).
fs::path scene_for_rate(const Options& o, int rate, double scene_dt) {
  const double dt = 1.0 / rate;
  if (std::abs(scene_dt - dt) < 1e-12) return o.scene;
  const fs::path p = o.work / ("scene-" + std::to_string(rate) + "hz.yaml");
  std::ofstream out(p);
  char dt_text[32];
  std::snprintf(dt_text, sizeof dt_text, "%.9g", dt);
  out << "# Written by armop-serve-bench: " << o.scene.string() << " at " << rate << " Hz.\n"
      << "extends: " << fs::absolute(o.scene).string() << "\n"
      << "control: {dt: " << dt_text << "}\n";
  return p;
}

double scene_dt_of(const Options& o, const fs::path& scene) {
  ServeProcess s(o.exe, o.work / "probe-data", {"--scene", scene.string()}, kStartupBound);
  Api api{s.port(), s.operator_token()};
  httplib::Client c = api.client();
  const double dt = get_json(c, api, "/api/scene").at("control").at("dt").get<double>();
  if (const int code = s.terminate(); code != 0) {
    throw BenchError("armop serve exited " + std::to_string(code) +
                     " on SIGTERM; stderr: " + s.stderr_text());
  }
  fs::remove_all(o.work / "probe-data");
  return dt;
}

struct CsvColumns {
  std::vector<std::vector<std::string>> rows;
  std::map<std::string, std::size_t> index;
};

CsvColumns parse_csv(const std::string& text) {
  CsvColumns out;
  std::istringstream in(text);
  std::string line;
  auto split = [](const std::string& l) {
    std::vector<std::string> cells;
    std::size_t pos = 0;
    while (true) {
      const std::size_t comma = l.find(',', pos);
      cells.push_back(l.substr(pos, comma - pos));
      if (comma == std::string::npos) break;
      pos = comma + 1;
    }
    return cells;
  };
  if (!std::getline(in, line)) return out;
  const auto header = split(line);
  for (std::size_t i = 0; i < header.size(); ++i) out.index[header[i]] = i;
  while (std::getline(in, line)) {
    if (!line.empty()) out.rows.push_back(split(line));
  }
  return out;
}

RunFigures measure_run(const Options& o, const fs::path& scene, int rate, bool loaded, int rep) {
  RunFigures f;
  f.rate_hz = rate;
  f.rep = rep;
  f.clients = loaded ? static_cast<std::size_t>(o.clients) : 1;
  f.load = loaded ? std::to_string(o.clients) + " streams + poller" +
                        (o.poll_fresh ? " (fresh conn.)" : "")
                  : "1 stream";
  if (o.feedback != "encoder") f.load += ", feedback " + o.feedback;
  const fs::path data = o.work / ("data-" + std::to_string(rate) + "hz-" +
                                  (loaded ? "loaded" : "alone") + "-" + std::to_string(rep));
  ServeProcess server(o.exe, data, {"--scene", scene.string()}, kStartupBound);
  const Api api{server.port(), server.operator_token()};
  httplib::Client c = api.client();

  // The server must run the loop at the rate we claim to measure.
  const double period = get_json(c, api, "/api/status").at("loop").at("period").get<double>();
  if (std::abs(period - 1.0 / rate) > 1e-9) {
    throw BenchError("GET /api/status: loop.period is " + fmt(period, 6) + " s, expected " +
                     fmt(1.0 / rate, 6) + " s for " + std::to_string(rate) + " Hz");
  }

  // Plan point to point (the README's scenario 2) and wait for the job.
  const json plan_req = {{"from", {0.6, 0.2}}, {"to", {0.0, 1.0636}}, {"duration", o.duration}};
  const std::string plan_id = post_json(c, api, "/api/plans", plan_req, 202).at("id");
  const auto plan_t0 = Steady::now();
  while (true) {
    const json p = get_json(c, api, "/api/plans/" + plan_id);
    const std::string st = p.at("status");
    if (st == "done") break;
    if (st == "failed" || st == "cancelled") {
      throw BenchError("GET /api/plans/" + plan_id + ": status " + st + ": " + p.dump());
    }
    if (since_ms(plan_t0) > 120e3) throw BenchError("plan " + plan_id + " not done in 120 s");
    std::this_thread::sleep_for(50ms);
  }

  // Stream clients (and the poller) are connected before the run starts, like open browser tabs.
  std::atomic<bool> stop_streams{false}, stop_poller{false};
  std::vector<std::unique_ptr<StreamClient>> streams;
  std::unique_ptr<StatusPoller> poller;
  // On any error below, the client threads must be told to stop before they are joined (their
  // destructors join), or a failed measurement would wait forever on an open stream.
  struct StopOnExit {
    std::atomic<bool>& a;
    std::atomic<bool>& b;
    ~StopOnExit() {
      a = true;
      b = true;
    }
  };
  const StopOnExit stop_on_exit{stop_streams, stop_poller};
  for (std::size_t i = 0; i < f.clients; ++i) {
    streams.push_back(std::make_unique<StreamClient>(api, stop_streams));
  }
  for (std::size_t i = 0; i < streams.size(); ++i) {
    if (!streams[i]->wait_hello(10s)) {
      stop_streams = true;
      for (auto& s : streams) s->join();
      throw BenchError("GET /api/events (client " + std::to_string(i) + "): status " +
                       std::to_string(streams[i]->status) + ", body " + streams[i]->error_body +
                       (streams[i]->failure.empty() ? "" : ", error " + streams[i]->failure) +
                       ": no hello event within 10 s");
    }
  }
  if (loaded) poller = std::make_unique<StatusPoller>(api, stop_poller, o.poll_fresh);

  const json before = get_json(c, api, "/api/status").at("loop");
  const std::int64_t post_ns = wall_ns();
  const auto post_t = Steady::now();
  const std::string run_id =
      post_json(c, api, "/api/runs", json{{"plan_id", plan_id}, {"feedback", o.feedback}}, 201)
          .at("id");
  f.post_answer_ms = since_ms(post_t);

  // Poll the run at 5 Hz: a light load next to the measured one, and the documented way.
  json run;
  const auto run_t0 = Steady::now();
  while (true) {
    run = get_json(c, api, "/api/runs/" + run_id);
    if (run.at("outcome") != "running") break;
    if (since_ms(run_t0) > 20 * 1e3 * o.duration + 60e3) {
      throw BenchError("run " + run_id + " still running after " + fmt(since_ms(run_t0) / 1e3) +
                       " s: " + run.dump());
    }
    std::this_thread::sleep_for(200ms);
  }
  const json after = get_json(c, api, "/api/status").at("loop");
  f.outcome = run.at("outcome");
  if (f.outcome != "completed") f.outcome += " (" + run.value("stop_reason", std::string()) + ")";
  f.missed = after.at("missed_deadlines").get<long long>() -
             before.at("missed_deadlines").get<long long>();
  f.dropped =
      after.at("dropped_samples").get<long long>() - before.at("dropped_samples").get<long long>();
  f.ticks = after.at("ticks").get<long long>() - before.at("ticks").get<long long>();

  // The last samples batch is published before the run's end is stored; give it time to arrive.
  std::this_thread::sleep_for(500ms);
  stop_poller = true;
  if (poller) poller->join();
  stop_streams = true;
  for (auto& s : streams) s->join();
  for (std::size_t i = 0; i < streams.size(); ++i) {
    if (!streams[i]->failure.empty()) {
      throw BenchError("GET /api/events (client " + std::to_string(i) +
                       ") ended early: " + streams[i]->failure);
    }
  }

  // The run log as stored, the loop's own timing per sample.
  const std::string log_path = "/api/runs/" + run_id + "/log.csv";
  auto log = c.Get(log_path.c_str(), api.auth());
  if (!log || log->status != 200) throw BenchError(describe("GET " + log_path, log));
  const CsvColumns csv = parse_csv(log->body);
  for (const char* col : {"lateness_us", "solve_time_us", "io_us"}) {
    if (!csv.index.count(col)) throw BenchError("GET " + log_path + ": no column " + col);
  }
  const std::size_t il = csv.index.at("lateness_us"), is = csv.index.at("solve_time_us"),
                    iio = csv.index.at("io_us");
  for (const auto& r : csv.rows) {
    f.lateness_us.push_back(std::stod(r.at(il)));
    f.step_us.push_back(std::stod(r.at(is)));
    f.io_us.push_back(std::stod(r.at(iio)));
  }
  f.rows = csv.rows.size();

  // Stream figures, parsed now that the run is over.
  f.events_min = SIZE_MAX;
  f.rows_recv_min = SIZE_MAX;
  std::optional<std::int64_t> t0_ns, first_event_ns;
  for (std::size_t ci = 0; ci < streams.size(); ++ci) {
    const StreamClient& s = *streams[ci];
    std::size_t events = 0;
    std::set<long long> ks;  // distinct samples received: a dropped batch shows as missing ks
    for (const SamplesEvent& e : s.samples) {
      const json j = json::parse(e.data, nullptr, false);
      if (j.is_discarded() || j.value("run_id", std::string()) != run_id) continue;
      ++events;
      const auto& cols = j.at("columns");
      const auto k_it = std::find(cols.begin(), cols.end(), "k");
      const auto l_it = std::find(cols.begin(), cols.end(), "lateness_us");
      if (k_it == cols.end() || l_it == cols.end()) {
        throw BenchError("samples event without k or lateness_us columns: " + cols.dump());
      }
      const auto ik = static_cast<std::size_t>(k_it - cols.begin());
      const auto ilat = static_cast<std::size_t>(l_it - cols.begin());
      for (const auto& row : j.at("rows")) ks.insert(row.at(ik).get<long long>());
      const std::int64_t t0 = j.value("t0_ns", std::int64_t{0});
      const double dt = j.at("dt").get<double>();
      const std::int64_t published = j.at("published_ns").get<std::int64_t>();
      if (ci == 0 && !first_event_ns) first_event_ns = e.recv_ns;
      if (t0 == 0) {
        ++f.t0_missing;
        continue;
      }
      if (!t0_ns) t0_ns = t0;
      auto age_ms = [&](const json& row) {
        const double sample_ns = static_cast<double>(t0) + row.at(ik).get<double>() * dt * 1e9 +
                                 row.at(ilat).get<double>() * 1e3;
        return (static_cast<double>(e.recv_ns) - sample_ns) / 1e6;
      };
      f.latency_ms.push_back(age_ms(j.at("rows").back()));
      f.oldest_ms.push_back(age_ms(j.at("rows").front()));
      f.transport_ms.push_back(static_cast<double>(e.recv_ns - published) / 1e6);
    }
    f.events_min = std::min(f.events_min, events);
    f.events_max = std::max(f.events_max, events);
    f.rows_recv_min = std::min(f.rows_recv_min, ks.size());
  }
  if (t0_ns) f.post_to_t0_ms = static_cast<double>(*t0_ns - post_ns) / 1e6;
  if (first_event_ns) f.post_to_event_ms = static_cast<double>(*first_event_ns - post_ns) / 1e6;

  if (poller) {
    if (poller->errors > 0) {
      throw BenchError("status poller: " + std::to_string(poller->errors) +
                       " failed requests, first: " + poller->first_error);
    }
    f.polls_per_s = static_cast<double>(poller->ok) / poller->seconds;
    f.poll_p50_ms = pct(poller->latency_ms, 0.50);
    f.poll_p99_ms = pct(poller->latency_ms, 0.99);
  }

  if (const int code = server.terminate(); code != 0) {
    throw BenchError("armop serve exited " + std::to_string(code) +
                     " on SIGTERM; stderr: " + server.stderr_text());
  }
  if (!o.keep) fs::remove_all(data);
  return f;
}

// ---------------------------------------------------------------------------------------------
// First page load

struct Asset {
  std::string path, type, encoding;
  std::size_t identity_bytes = 0, wire_bytes = 0;
};

// A browser's Accept-Encoding (Chromium's); the server decides what to compress.
const char* kBrowserEncoding = "gzip, deflate, br";

httplib::Result fetch(httplib::Client& c, const std::string& path, const char* encoding) {
  // Decompression off: the body is what crossed the wire, so its size is the transfer size.
  c.set_decompress(false);
  return c.Get(path.c_str(), httplib::Headers{{"Accept-Encoding", encoding}});
}

/// Same-origin references of a page: src/href of index.html, and the ES-module imports of every
/// script (app.js imports its modules, which the browser fetches before the page works).
std::vector<std::string> references(const std::string& text, const std::string& base_dir,
                                    bool html) {
  std::vector<std::string> out;
  auto resolve = [&](std::string ref) {
    if (ref.rfind("./", 0) == 0) ref = base_dir + ref.substr(2);
    if (!ref.empty() && ref[0] == '/' && ref.rfind("//", 0) != 0) out.push_back(ref);
  };
  static const std::regex attr(R"re(\b(?:src|href)\s*=\s*"([^"]+)")re");
  static const std::regex import(R"re(\b(?:import|from)\s*['"]([^'"]+)['"])re");
  const std::regex& re = html ? attr : import;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), re); it != std::sregex_iterator();
       ++it) {
    resolve((*it)[1]);
  }
  return out;
}

struct PageLoad {
  std::vector<Asset> assets;  // "/" first
  std::vector<double> identity_ms, browser_ms, fresh_ms;
};

PageLoad measure_page(const Options& o) {
  PageLoad p;
  const fs::path data = o.work / "data-page";
  ServeProcess server(o.exe, data, {"--scene", o.scene.string()}, kStartupBound);
  httplib::Client c("127.0.0.1", server.port());
  c.set_tcp_nodelay(true);

  // Discover the resources: index.html, what it references, what those scripts import.
  std::vector<std::string> queue{"/"};
  std::set<std::string> seen{"/"};
  for (std::size_t i = 0; i < queue.size(); ++i) {
    const std::string& path = queue[i];
    auto id = fetch(c, path, "identity");
    if (!id || id->status != 200) throw BenchError(describe("GET " + path, id));
    auto br = fetch(c, path, kBrowserEncoding);
    if (!br || br->status != 200) throw BenchError(describe("GET " + path, br));
    Asset a;
    a.path = path;
    a.type = id->get_header_value("Content-Type");
    a.encoding = br->get_header_value("Content-Encoding");
    a.identity_bytes = id->body.size();
    a.wire_bytes = br->body.size();
    p.assets.push_back(a);
    const bool html = path == "/";
    const bool js = a.type.find("javascript") != std::string::npos;
    if (!html && !js) continue;
    const std::string dir = path.substr(0, path.rfind('/') + 1);
    for (const std::string& ref : references(id->body, dir, html)) {
      if (seen.insert(ref).second) queue.push_back(ref);
    }
  }

  // Sequential fetch of all of them, one fresh connection per load (kept alive across the
  // resources, as a browser does), repeated; the median is the figure.
  // A third way, a new connection per resource, shows what keeping the connection costs or saves.
  for (int rep = 0; rep < o.page_loads; ++rep) {
    for (int mode = 0; mode < 3; ++mode) {
      const char* enc = mode == 0 ? "identity" : kBrowserEncoding;
      httplib::Client lc("127.0.0.1", server.port());
      lc.set_tcp_nodelay(true);
      lc.set_keep_alive(mode != 2);
      const auto t0 = Steady::now();
      for (const Asset& a : p.assets) {
        auto r = fetch(lc, a.path, enc);
        if (!r || r->status != 200) throw BenchError(describe("GET " + a.path, r));
      }
      (mode == 0 ? p.identity_ms : mode == 1 ? p.browser_ms : p.fresh_ms).push_back(since_ms(t0));
    }
  }
  if (const int code = server.terminate(); code != 0) {
    throw BenchError("armop serve exited " + std::to_string(code) +
                     " on SIGTERM; stderr: " + server.stderr_text());
  }
  if (!o.keep) fs::remove_all(data);
  return p;
}

// ---------------------------------------------------------------------------------------------
// Output

void print_tables(const std::vector<RunFigures>& runs, const PageLoad* page, const Options& o) {
  std::printf(
      "\n### 1. Control loop during a run (from the run's log.csv and GET /api/status)\n\n");
  std::printf(
      "| rate | load | rep | outcome | samples | lateness p50 / p99 / max [us] | "
      "step time p50 / p99 / max [us] | read + apply (io) p50 / p99 / max [us] | "
      "missed deadlines / dropped samples (loop ticks) | "
      "status polls/s (p50 / p99 ms) |\n|---|---|---|---|---|---|---|---|---|---|\n");
  for (const RunFigures& f : runs) {
    std::printf(
        "| %d Hz | %s | %d | %s | %zu | %s / %s / %s | %s / %s / %s | %s / %s / %s | %lld / %lld "
        "(%lld) | %s |\n",
        f.rate_hz, f.load.c_str(), f.rep, f.outcome.c_str(), f.rows,
        fmt(pct(f.lateness_us, .5)).c_str(), fmt(pct(f.lateness_us, .99)).c_str(),
        fmt(pct(f.lateness_us, 1)).c_str(), fmt(pct(f.step_us, .5)).c_str(),
        fmt(pct(f.step_us, .99)).c_str(), fmt(pct(f.step_us, 1)).c_str(),
        fmt(pct(f.io_us, .5)).c_str(), fmt(pct(f.io_us, .99)).c_str(),
        fmt(pct(f.io_us, 1)).c_str(), f.missed, f.dropped,
        f.ticks,
        std::isnan(f.polls_per_s) ? "-"
                                  : (fmt(f.polls_per_s, 0) + " (" + fmt(f.poll_p50_ms, 2) + " / " +
                                     fmt(f.poll_p99_ms, 2) + ")")
                                        .c_str());
  }

  std::printf("\n### 2. Stream latency, loop sample to client event (last row of each event)\n\n");
  std::printf(
      "| rate | load | rep | samples events per client (min-max) | distinct samples received "
      "(min over clients) / run samples | sample to receipt p50 / p99 / max [ms] | "
      "publish to receipt p50 / p99 / max [ms] | first row's sample to receipt p50 / p99 / max "
      "[ms] |\n|---|---|---|---|---|---|---|---|\n");
  for (const RunFigures& f : runs) {
    std::printf(
        "| %d Hz | %s | %d | %zu-%zu | %zu / %zu | %s / %s / %s | %s / %s / %s | %s / %s / %s |\n",
        f.rate_hz, f.load.c_str(), f.rep, f.events_min, f.events_max, f.rows_recv_min, f.rows,
        fmt(pct(f.latency_ms, .5), 2).c_str(), fmt(pct(f.latency_ms, .99), 2).c_str(),
        fmt(pct(f.latency_ms, 1), 2).c_str(), fmt(pct(f.transport_ms, .5), 2).c_str(),
        fmt(pct(f.transport_ms, .99), 2).c_str(), fmt(pct(f.transport_ms, 1), 2).c_str(),
        fmt(pct(f.oldest_ms, .5), 2).c_str(), fmt(pct(f.oldest_ms, .99), 2).c_str(),
        fmt(pct(f.oldest_ms, 1), 2).c_str());
  }

  std::printf("\n### 3. From POST /api/runs (request sent) to the run's start\n\n");
  std::printf(
      "| rate | load | rep | POST answered [ms] | to first controller sample (t0_ns) [ms] | "
      "to first samples event received [ms] |\n|---|---|---|---|---|---|\n");
  for (const RunFigures& f : runs) {
    std::printf("| %d Hz | %s | %d | %s | %s | %s |\n", f.rate_hz, f.load.c_str(), f.rep,
                fmt(f.post_answer_ms, 2).c_str(), fmt(f.post_to_t0_ms, 2).c_str(),
                fmt(f.post_to_event_ms, 2).c_str());
  }
  for (const RunFigures& f : runs) {
    if (f.t0_missing > 0) {
      std::printf("\nnote: %d Hz %s rep %d: %zu samples events had t0_ns 0 (not counted)\n",
                  f.rate_hz, f.load.c_str(), f.rep, f.t0_missing);
    }
  }

  if (page != nullptr) {
    std::printf("\n### 4. First page load (GET / and every resource it pulls in)\n\n");
    std::printf(
        "| resource | content type | bytes (identity) | bytes (Accept-Encoding: %s) | "
        "encoding |\n|---|---|---|---|---|\n",
        kBrowserEncoding);
    std::size_t id_sum = 0, wire_sum = 0;
    for (const Asset& a : page->assets) {
      std::printf("| %s | %s | %zu | %zu | %s |\n", a.path.c_str(), a.type.c_str(),
                  a.identity_bytes, a.wire_bytes, a.encoding.empty() ? "-" : a.encoding.c_str());
      id_sum += a.identity_bytes;
      wire_sum += a.wire_bytes;
    }
    std::printf("| **total (%zu resources)** | | **%zu** | **%zu** | |\n", page->assets.size(),
                id_sum, wire_sum);
    std::printf(
        "\n| fetch all sequentially | median [ms] | min [ms] | max [ms] | loads |\n"
        "|---|---|---|---|---|\n");
    const std::string br = std::string("Accept-Encoding: ") + kBrowserEncoding;
    for (const auto& [name, v] :
         {std::pair{std::string("one keep-alive connection, Accept-Encoding: identity"),
                    &page->identity_ms},
          std::pair{"one keep-alive connection, " + br, &page->browser_ms},
          std::pair{"a new connection per resource, " + br, &page->fresh_ms}}) {
      std::printf("| %s | %s | %s | %s | %zu |\n", name.c_str(), fmt(pct(*v, .5), 2).c_str(),
                  fmt(pct(*v, 0), 2).c_str(), fmt(pct(*v, 1), 2).c_str(), v->size());
    }
  }
  std::printf(
      "\n(%u hardware threads; run duration %.1f s planned + approach; the machine's other "
      "load is not controlled: repeat and compare.)\n",
      std::thread::hardware_concurrency(), o.duration);
}

void usage(const char* argv0) {
  std::printf(
      "usage: %s [ARMOP_EXE] [--armop PATH] [--scene S] [--rates 50,500] [--clients 20]\n"
      "          [--repeat 2] [--page-loads 10] [--duration 10] [--poll-connection "
      "keep-alive|fresh]\n"
      "          [--feedback encoder|vision|fused] [--work DIR] [--keep] [--no-runs] [--no-page]\n"
      "Starts `armop serve --port 0` afresh per measurement and prints Markdown tables.\n"
      "  ARMOP_EXE / --armop  the armop executable (default: the one built with this benchmark)\n"
      "  --scene      scene YAML (default: the repository's powercube-2dof scene); a rate whose\n"
      "               period differs from its control.dt runs a temporary scene extending it\n"
      "  --rates      loop rates in Hz\n"
      "  --clients    live-stream clients in the loaded case (plus one status poller)\n"
      "  --repeat     measurements per rate and load\n"
      "  --page-loads sequential fetches of the page for the timing median\n"
      "  --duration   planned trajectory duration [s]\n"
      "  --feedback   the runs' feedback (vision, fused: through the synthetic camera)\n"
      "  --poll-connection  the status poller's connection: one kept alive (a browser), or a\n"
      "               fresh one per request (more requests/s when answers are delayed)\n"
      "  --work       directory for data dirs and scenes (default: a new one under /tmp)\n"
      "  --keep       keep the data dirs (stores, run logs) and the server's stderr\n",
      argv0);
}

Options parse_args(int argc, char** argv) {
  Options o;
  o.exe = ARMOP_EXE;
  o.scene = ARMOP_SOURCE_DIR "/scenes/powercube-2dof/scene.yaml";
  bool runs = true, page = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw BenchError(a + " needs a value");
      return argv[++i];
    };
    if (a == "--help" || a == "-h") {
      usage(argv[0]);
      std::exit(0);
    } else if (a == "--armop") {
      o.exe = value();
    } else if (a == "--scene") {
      o.scene = value();
    } else if (a == "--rates") {
      o.rates.clear();
      std::stringstream ss(value());
      for (std::string r; std::getline(ss, r, ',');) o.rates.push_back(std::stoi(r));
    } else if (a == "--clients") {
      o.clients = std::stoi(value());
    } else if (a == "--repeat") {
      o.repeat = std::stoi(value());
    } else if (a == "--page-loads") {
      o.page_loads = std::stoi(value());
    } else if (a == "--duration") {
      o.duration = std::stod(value());
    } else if (a == "--feedback") {
      o.feedback = value();
      if (o.feedback != "encoder" && o.feedback != "vision" && o.feedback != "fused") {
        throw BenchError("--feedback encoder|vision|fused");
      }
    } else if (a == "--work") {
      o.work = value();
    } else if (a == "--poll-connection") {
      const std::string v = value();
      if (v != "keep-alive" && v != "fresh") throw BenchError("--poll-connection keep-alive|fresh");
      o.poll_fresh = v == "fresh";
    } else if (a == "--keep") {
      o.keep = true;
    } else if (a == "--no-runs") {
      runs = false;
    } else if (a == "--no-page") {
      page = false;
    } else if (!a.empty() && a[0] != '-') {
      o.exe = a;
    } else {
      throw BenchError("unknown option " + a + " (--help)");
    }
  }
  if (!runs) o.rates.clear();
  if (!page) o.page_loads = 0;
  for (int r : o.rates) {
    if (r <= 0) throw BenchError("--rates: rates are positive Hz");
  }
  if (o.clients < 1 || o.repeat < 1 || o.page_loads < 0) {
    throw BenchError("--clients and --repeat are at least 1, --page-loads at least 0");
  }
  if (access(o.exe.c_str(), X_OK) != 0) throw BenchError("not an executable: " + o.exe);
  if (!fs::exists(o.scene)) throw BenchError("no scene file " + o.scene.string());
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    Options o = parse_args(argc, argv);
    // A stream client whose server went away must cost a failed write, not the benchmark.
    std::signal(SIGPIPE, SIG_IGN);
    if (o.work.empty()) {
      char tmpl[] = "/tmp/armop-serve-bench-XXXXXX";
      if (mkdtemp(tmpl) == nullptr) throw BenchError("mkdtemp failed");
      o.work = tmpl;
      o.work_is_ours = true;
    } else {
      fs::create_directories(o.work);
    }
    std::fprintf(stderr, "armop-serve-bench: %s, scene %s, work dir %s\n", o.exe.c_str(),
                 o.scene.c_str(), o.work.c_str());

    std::vector<RunFigures> runs;
    if (!o.rates.empty()) {
      const double scene_dt = scene_dt_of(o, o.scene);
      for (int rate : o.rates) {
        const fs::path scene = scene_for_rate(o, rate, scene_dt);
        // Alone and loaded alternate, so that a slow spell of the machine hits both.
        for (int rep = 1; rep <= o.repeat; ++rep) {
          for (bool loaded : {false, true}) {
            std::fprintf(stderr, "armop-serve-bench: %d Hz, %s, rep %d ...\n", rate,
                         loaded ? "loaded" : "alone", rep);
            runs.push_back(measure_run(o, scene, rate, loaded, rep));
          }
        }
      }
    }
    std::optional<PageLoad> page;
    if (o.page_loads > 0) page = measure_page(o);
    print_tables(runs, page ? &*page : nullptr, o);
    if (!o.keep && o.work_is_ours) fs::remove_all(o.work);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "armop-serve-bench: %s\n", e.what());
    return 1;
  }
}
