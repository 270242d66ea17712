// armop serve: the operator server. Builds the Operator (robot, loop, store), loads or creates
// the access tokens, serves the HTTP API and the browser UI, and shows a live status line until
// SIGINT/SIGTERM, which bring a moving robot to a safe stop before the process exits 0.
#include <pthread.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <memory>
#include <string>
#include <vector>

#include "armop/model/error.hpp"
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
  std::string backend = "sim";
  std::vector<std::string> faults;
  std::string camera;  // empty: the scene's camera.source
};

const FlagNames kServeFlags = {{"scene", "--scene"}, {"bind", "--bind"},
                               {"port", "--port"},   {"data_dir", "--data"},
                               {"data", "--data"},   {"max_upload_bytes", "--max-upload-mb"},
                               {"max_stream_clients", "--max-streams"},
                               {"backend", "--backend"}, {"fault", "--fault"},
                               {"camera", "--camera"}};

/// The host part of a URL for the bound address: brackets for IPv6; the wildcard addresses are
/// not an address a browser can open, loopback is.
std::string url_host(const std::string& bind) {
  if (bind == "0.0.0.0" || bind.empty()) return "127.0.0.1";
  if (bind == "::" || bind == "[::]") return "[::1]";
  if (bind.find(':') != std::string::npos && bind.front() != '[') return "[" + bind + "]";
  return bind;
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
    const sigset_t stop_signals = block_stop_signals();

    // Tokens first: they create the data directory with owner-only permissions.
    const AccessTokens tokens = load_or_create_tokens(a.data);
    OperatorOptions op_options;
    op_options.scene_path = a.scene;
    op_options.data_dir = a.data;
    op_options.backend = a.backend;
    op_options.faults = a.faults;
    op_options.camera = a.camera;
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
    std::printf("armop serve: backend %s\n",
                op.status()["backend"]["description"].get<std::string>().c_str());
    const nlohmann::json camera = op.status()["camera"];
    std::printf("armop serve: camera %s\n",
                camera.is_null() ? "none" : camera["description"].get<std::string>().c_str());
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
  sub->add_option("--backend", args->backend,
                  "sim | emulated | socketcan:IF | socketcand:HOST:PORT[:IF] (as armop run)")
      ->capture_default_str();
  sub->add_option("--fault", args->faults,
                  "emulated: inject a fault, e.g. following-error,module=2,after=20s (repeatable)");
  sub->add_option("--camera", args->camera,
                  "synthetic | v4l2:DEV | aravis:NAME | file:GLOB | gst:PIPELINE | none "
                  "(default: the scene's camera.source; the calibration from the scene)");
  commands.add(sub, [args] { return run_serve(*args); });
}

}  // namespace armop::cli
