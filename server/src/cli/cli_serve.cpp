// armop serve: the operator server. Builds the Operator (robot, loop, store), loads or creates
// the access tokens, serves the HTTP API and the browser UI, and shows a live status line until
// SIGINT/SIGTERM, which bring a moving robot to a safe stop before the process exits 0.
#include <pthread.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <memory>
#include <string>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/server/files.hpp"
#include "armop/server/http_server.hpp"
#include "armop/server/operator.hpp"
#include "armop/server/tokens.hpp"
#include "cli_commands.hpp"
#include "cli_signals.hpp"

namespace armop::cli {
namespace {

struct ServeArgs {
  std::string scene = default_scene_path();
  std::string bind = "127.0.0.1";
  int port = 8080;
  std::string data = "./armop-data";
  int max_upload_mb = 16;
  int max_streams = 32;
  int max_queued_plans = 16;
  std::string backend = "sim";
  std::vector<std::string> faults;
  bool virtual_time = false;
  std::string camera;  // empty: the scene's camera.source
};

const FlagNames kServeFlags = {{"scene", "--scene"}, {"bind", "--bind"},
                               {"port", "--port"},   {"data_dir", "--data"},
                               {"data", "--data"},   {"max_upload_bytes", "--max-upload-mb"},
                               {"max_stream_clients", "--max-streams"},
                               {"backend", "--backend"}, {"fault", "--fault"},
                               {"camera", "--camera"}, {"virtual_time", "--virtual-time"},
                               {"max_queued_plans", "--max-queued-plans"}};

/// The host part of a URL for the bound address: brackets for IPv6; the wildcard addresses are
/// not an address a browser can open, loopback is.
std::string url_host(const std::string& bind) {
  if (bind == "0.0.0.0" || bind.empty()) return "127.0.0.1";
  if (bind == "::" || bind == "[::]") return "[::1]";
  if (bind.find(':') != std::string::npos && bind.front() != '[') return "[" + bind + "]";
  return bind;
}

// The control loop must not wait for page faults (a fault can queue behind other threads' memory
// map lock for milliseconds, and an evicted code page is a disk read): the process's memory is
// locked, now and as it grows, as armop run does, but each page once it is first touched
// (MCL_ONFAULT): locking every mapping up front pre-faulted ~0.9 GB per server (mostly the 57
// threads' 8 MiB stacks) for memory nobody uses, while the loop's own pages are touched in its
// first ticks and preallocated run data is written by the thread that builds it. Only where the
// lock cannot run out: with CAP_IPC_LOCK (root) or an RLIMIT_MEMLOCK of at least 4 GiB; under a
// smaller limit MCL_FUTURE would make every allocation beyond it fail. Returns "" when locked,
// else why not (the server then runs unlocked and warns).
std::string lock_memory() {
  rlimit lim{};
  const bool limit_known = ::getrlimit(RLIMIT_MEMLOCK, &lim) == 0;
  const bool ample = limit_known && (lim.rlim_cur == RLIM_INFINITY ||
                                     lim.rlim_cur >= (static_cast<rlim_t>(4) << 30));
  if (::geteuid() != 0 && !ample) {
    return "RLIMIT_MEMLOCK is " +
           (limit_known ? std::to_string(lim.rlim_cur >> 10) + " KiB" : std::string("unknown")) +
           ", too small to lock the server (raise it: ulimit -l unlimited, LimitMEMLOCK=infinity "
           "in a systemd unit, or grant CAP_IPC_LOCK)";
  }
  if (::mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) != 0) {
    return std::string("mlockall: ") + std::strerror(errno);
  }
  return "";
}

int run_serve(const ServeArgs& a) {
  return run_reporting_failures("serve", kServeFlags, [&a] {
    if (a.port < 0 || a.port > 65535) {
      throw Error(ErrorKind::InvalidRequest, "port",
                  "must be 0..65535 (0: any free port), got " + std::to_string(a.port));
    }
    if (a.max_upload_mb < 1 || a.max_upload_mb > 1024) {
      throw Error(ErrorKind::InvalidRequest, "max_upload_bytes",
                  "must be 1..1024 (MiB), got " + std::to_string(a.max_upload_mb));
    }
    if (a.max_streams < 1 || a.max_streams > 1024) {
      throw Error(ErrorKind::InvalidRequest, "max_stream_clients",
                  "must be 1..1024, got " + std::to_string(a.max_streams));
    }
    if (a.max_queued_plans < 1 || a.max_queued_plans > 1024) {
      throw Error(ErrorKind::InvalidRequest, "max_queued_plans",
                  "must be 1..1024, got " + std::to_string(a.max_queued_plans));
    }
    const sigset_t stop_signals = block_stop_signals();
    const std::string unlocked = lock_memory();
    if (!unlocked.empty()) {
      std::fprintf(stderr,
                   "armop serve: warning: memory not locked (%s); page faults may delay the "
                   "control loop\n",
                   unlocked.c_str());
    }

    // The data directory first: created 0700, or an existing one checked to be this user's and
    // narrowed to 0700 (its files to 0600) with a warning; then the tokens in it.
    for (const std::string& w : secure_data_dir(a.data)) {
      std::fprintf(stderr, "armop serve: warning: %s\n", w.c_str());
    }
    const AccessTokens tokens = load_or_create_tokens(a.data);
    OperatorOptions op_options;
    op_options.scene_path = a.scene;
    op_options.data_dir = a.data;
    op_options.backend = a.backend;
    op_options.faults = a.faults;
    op_options.virtual_time = a.virtual_time;
    op_options.camera = a.camera;
    op_options.max_queued_plans = static_cast<std::size_t>(a.max_queued_plans);
    Operator op(op_options);

    HttpOptions http_options;
    http_options.bind = a.bind;
    http_options.port = a.port;
    http_options.max_upload_bytes = static_cast<std::size_t>(a.max_upload_mb) << 20;
    http_options.max_stream_clients = static_cast<std::size_t>(a.max_streams);
    HttpServer http(op, tokens, http_options);
    const int port = http.start();

    const std::string base = "http://" + url_host(a.bind) + ":" + std::to_string(port) + "/";
    std::printf("armop serve: operator URL %s?token=%s\n", base.c_str(),
                tokens.operator_token.c_str());
    std::printf("armop serve: viewer URL %s?token=%s\n", base.c_str(), tokens.viewer_token.c_str());
    std::printf("armop serve: viewer token %s (watch and stop only)\n",
                tokens.viewer_token.c_str());
    std::printf("armop serve: listening on %s port %d; Ctrl-C stops the robot and the server\n",
                a.bind.c_str(), port);
    if (unlocked.empty()) std::printf("armop serve: memory locked (mlockall, as pages are touched)\n");
    const StatusReport status = op.status();
    std::printf("armop serve: backend %s\n", status.backend_description.c_str());
    std::printf("armop serve: camera %s\n",
                status.camera ? status.camera->description.c_str() : "none");
    std::fflush(stdout);
    if (!is_loopback_address(a.bind)) {
      std::fprintf(stderr,
                   "armop serve: warning: %s is reachable from other machines; the traffic, "
                   "tokens included, is unencrypted HTTP. Bind to 127.0.0.1 and tunnel (ssh -L) "
                   "unless this network is trusted.\n",
                   a.bind.c_str());
    }

    // On a terminal the line redraws in place; into a pipe or file a plain line every few
    // seconds keeps logs readable and tells a reader that the server is alive.
    const bool tty = isatty(STDOUT_FILENO) == 1;
    const double period = tty ? 0.5 : 5.0;
    int sig = 0;
    while ((sig = wait_for_stop_signal(stop_signals, period)) == 0) {
      const std::string line = op.status_line();
      if (tty) {
        std::printf("\r\033[K%s", line.c_str());
      } else {
        std::printf("armop serve: %s\n", line.c_str());
      }
      std::fflush(stdout);
    }

    std::printf("%sarmop serve: %s, stopping the robot and the server\n", tty ? "\r\033[K" : "",
                sig == SIGINT ? "interrupted" : "terminated");
    std::fflush(stdout);
    // Requests first, so that nothing new starts while the robot is brought to a stop.
    http.stop();
    op.shutdown();
    std::printf("armop serve: stopped\n");
    std::fflush(stdout);
    return 0;
  });
}

}  // namespace

void register_serve(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "serve", "Run the operator server: HTTP API, live stream and browser UI for the robot");
  auto args = std::make_shared<ServeArgs>();
  sub->add_option("--scene", args->scene, "Scene file (YAML)")->capture_default_str();
  sub->add_option("--bind", args->bind, "Address to listen on (loopback by default)")
      ->capture_default_str();
  sub->add_option("--port", args->port, "TCP port (0: any free port, printed)")
      ->capture_default_str();
  sub->add_option("--data", args->data,
                  "Directory for the tokens, the run history and uploaded drawings")
      ->capture_default_str();
  sub->add_option("--max-upload-mb", args->max_upload_mb, "Largest accepted upload [MiB]")
      ->capture_default_str();
  sub->add_option("--max-streams", args->max_streams,
                  "Live-stream (GET /api/events) clients at once; each has its own thread")
      ->capture_default_str();
  sub->add_option("--max-queued-plans", args->max_queued_plans,
                  "Plans that may wait for the planner; more are refused (503) until one is done")
      ->capture_default_str();
  sub->add_option("--backend", args->backend,
                  "sim | emulated | socketcan:IF | socketcand:HOST:PORT[:IF] (as armop run)")
      ->capture_default_str();
  sub->add_option("--fault", args->faults,
                  "emulated: inject a fault, e.g. following-error,module=2,after=20s (repeatable)");
  sub->add_flag("--virtual-time", args->virtual_time,
                "emulated: simulated time paced by the wall clock (a stalled host delays the arm's "
                "time instead of tripping the modules' watchdog; no loop watchdog)");
  sub->add_option("--camera", args->camera,
                  "synthetic | v4l2:DEV | aravis:NAME | file:GLOB | gst:PIPELINE | none "
                  "(default: the scene's camera.source; the calibration from the scene)");
  commands.add(sub, [args] { return run_serve(*args); });
}

}  // namespace armop::cli
