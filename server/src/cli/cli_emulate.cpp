// armop emulate: PowerCube modules emulated on the scene's simulated plant, served over the
// socketcand protocol on TCP, so that another process (armop run/serve with --backend
// socketcand:HOST:PORT, or any socketcand client) drives them. Runs until SIGINT/SIGTERM (exit 0).
#include <unistd.h>

#include <charconv>
#include <cstdio>
#include <memory>

#include "armop/hardware/backend.hpp"
#include "armop/model/error.hpp"
#include "armop/model/workspace.hpp"
#include "armop/server/run_session.hpp"
#include "armop/server/scene.hpp"
#include "cli_commands.hpp"
#include "cli_signals.hpp"

namespace armop::cli {
namespace {

struct EmulateArgs {
  std::string scene = default_scene_path();
  std::string bind = "127.0.0.1";
  int port = 29536;
  std::string modules = "";
  int bitrate = 0;
  std::vector<std::string> faults;
  std::string pose;
  double latency_us = 0.0;
};

const FlagNames kEmulateFlags = {{"scene", "--scene"},     {"bind", "--bind"},
                                 {"port", "--port"},       {"modules", "--modules"},
                                 {"bitrate", "--bitrate"}, {"fault", "--fault"},
                                 {"pose", "--pose"}};

std::vector<int> parse_ids(const std::string& text) {
  std::vector<int> ids;
  std::size_t i = 0;
  while (i <= text.size()) {
    const std::size_t j = std::min(text.find(',', i), text.size());
    int v = 0;
    const auto r = std::from_chars(text.data() + i, text.data() + j, v);
    if (r.ec != std::errc() || r.ptr != text.data() + j || v < 1 || v > 31) {
      throw UsageError("--modules: expected ids 1..31 separated by commas, got '" + text + "'",
                       "--modules");
    }
    ids.push_back(v);
    i = j + 1;
  }
  return ids;
}

int run_emulate(const EmulateArgs& a) {
  return run_reporting_failures("emulate", kEmulateFlags, [&] {
    if (a.port < 0 || a.port > 65535) throw UsageError("--port: must be 0..65535", "--port");
    Scene scene = load_scene(a.scene);
    hardware::HardwareConfig hw = scene.hardware;
    if (a.bitrate != 0) hw.bitrate = a.bitrate;
    // The scene's values were checked when it was loaded: what fails here is the --bitrate
    // override, which the flag names give the error.
    hw.validate();
    hardware::EmulatorOptions opt;
    opt.module_ids = a.modules.empty() ? std::vector<int>{hw.modules[0], hw.modules[1]} : parse_ids(a.modules);
    for (const std::string& f : a.faults) opt.faults.push_back(hardware::FaultSpec::parse(f));
    opt.answer_latency = a.latency_us * 1e-6;
    Vec2 pose = rest_pose(scene.robot).value_or(Vec2(0.5 * (scene.robot.q_min + scene.robot.q_max)));
    if (!a.pose.empty()) {
      const auto [q1, q2] = parse_pair(a.pose, "--pose");
      pose = Vec2(q1, q2);
    }
    const sigset_t signals = block_stop_signals();
    // Modules answer within their own time, whatever else the host runs: the serving thread
    // (created below, inheriting this thread's scheduling) is real-time as the client's loop is.
    // Without it a loaded host kept answers past the client's answer_timeout.
    const std::string scheduling = prepare_realtime_thread(/*lock_memory=*/true);
    hardware::EmulatorService service(scene.robot, scene.plant, hw, opt, pose, a.bind, a.port);
    std::string ids;
    for (int id : opt.module_ids) ids += (ids.empty() ? "" : ",") + std::to_string(id);
    std::printf("armop emulate: socketcand on %s port %d, bus can0, modules %s at %d bit/s\n",
                a.bind.c_str(), service.port(), ids.c_str(), hw.bitrate);
    for (const hardware::FaultSpec& f : opt.faults) std::printf("armop emulate: fault %s\n", f.describe().c_str());
    std::printf("armop emulate: serving thread: %s\n", scheduling.c_str());
    std::fflush(stdout);
    while (wait_for_stop_signal(signals, 1.0) == 0) {
    }
    std::printf("armop emulate: stopped (%d clients served)\n", service.clients());
    return 0;
  });
}

}  // namespace

void register_emulate(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "emulate", "Emulate the PowerCube modules on the simulated plant, served over socketcand");
  auto a = std::make_shared<EmulateArgs>();
  sub->add_option("--scene", a->scene, "Scene file (YAML)")->capture_default_str();
  sub->add_option("--bind", a->bind, "Address to listen on")->capture_default_str();
  sub->add_option("--port", a->port, "TCP port (0: any free port, printed)")->capture_default_str();
  sub->add_option("--modules", a->modules, "Module ids, e.g. 1,2 (default: the scene's)");
  sub->add_option("--bitrate", a->bitrate, "Bus bitrate [bit/s] (default: the scene's, 250000)");
  sub->add_option("--fault", a->faults,
                  "Inject a fault: KIND[=VALUE][,module=ID][,after=2s|after=120frames][,count=N] "
                  "(drop, delay=5ms, corrupt, following-error, power-fault, current-limit, "
                  "bus-off, silent); repeatable");
  sub->add_option("--pose", a->pose, "Where the arm rests at start, alpha,beta [rad]");
  sub->add_option("--latency-us", a->latency_us, "Module answer latency [us]")->check(CLI::Range(0.0, 10000.0));
  commands.add(sub, [a] { return run_emulate(*a); });
}

}  // namespace armop::cli
