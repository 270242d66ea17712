// armop run: one trajectory on any backend (sim | emulated | socketcan:IF | socketcand:HOST:PORT
// [:IF]) through the real-time loop, with a live status line and Ctrl-C safe stop; writes the run
// log as armop simulate does. Exit 0 completed, 1 stopped / faulted / the backend failed (the log
// of a run that started is written all the same), 2 bad usage.
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <memory>
#include <stop_token>
#include <thread>

#include "armop/model/trajectory.hpp"
#include "armop/server/files.hpp"
#include "armop/server/hardware_run.hpp"
#include "cli_commands.hpp"
#include "cli_signals.hpp"

namespace armop::cli {
namespace {

struct RunArgs {
  std::string scene = default_scene_path();
  std::string traj, backend = "sim", controller, feedback = "encoder", out;
  double dt = 0.0;
  int horizon = 0;
  bool virtual_time = false;
  std::vector<std::string> faults;
};

const FlagNames kRunFlags = {{"scene", "--scene"},     {"trajectory", "--traj"},
                             {"backend", "--backend"}, {"controller", "--controller"},
                             {"dt", "--dt"},           {"horizon", "--horizon"},
                             {"fault", "--fault"},     {"virtual_time", "--virtual-time"},
                             {"feedback", "--feedback"}};

int run_run(const RunArgs& a) {
  RunRequest req;
  if (!a.controller.empty()) req.controller = a.controller;
  if (a.dt > 0.0) req.dt = a.dt;
  if (a.horizon > 0) req.horizon = a.horizon;
  req.feedback = a.feedback;
  req.backend = a.backend;
  req.virtual_time = a.virtual_time;
  req.faults = a.faults;
  return run_reporting_failures("run", kRunFlags, [&] {
    const Scene scene = load_scene(a.scene);
    const Trajectory traj = load_trajectory_csv(a.traj);
    const sigset_t signals = block_stop_signals();
    std::stop_source stop;
    std::atomic<bool> finished{false};
    // Ctrl-C / SIGTERM request the safe stop; the loop brings the arm down and halts it.
    std::thread waiter([&] {
      while (!finished.load()) {
        if (wait_for_stop_signal(signals, 0.1) != 0) {
          stop.request_stop();
          std::fprintf(stderr, "\narmop run: stop requested, bringing the arm to a safe stop\n");
        }
      }
    });
    struct Join {
      std::atomic<bool>& f;
      std::thread& t;
      ~Join() {
        f.store(true);
        if (t.joinable()) t.join();
      }
    } join{finished, waiter};
    req.stop = stop.get_token();
    const bool tty = isatty(STDOUT_FILENO) == 1;
    req.on_status = [tty](const std::string& line) {
      if (tty) {
        std::printf("\r\033[K%s", line.c_str());
      } else {
        std::printf("armop run: %s\n", line.c_str());
      }
      std::fflush(stdout);
    };
    const RunResult result = run_on_backend(scene, traj, req);
    write_file_atomically(a.out, control::to_run_log_csv(result.log), "out");
    std::printf("%s%s\nWrote %s.\n", tty ? "\r\033[K" : "", run_summary(result).c_str(),
                a.out.c_str());
    if (result.outcome != "completed") {
      std::fprintf(stderr, "armop run: %s: %s\n", result.outcome.c_str(), result.reason.c_str());
      return 1;
    }
    return 0;
  });
}

}  // namespace

void register_run(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "run", "Run one trajectory on a backend (simulated, emulated or CAN hardware) in real time");
  auto a = std::make_shared<RunArgs>();
  sub->add_option("--scene", a->scene, "Scene file (YAML)")->capture_default_str();
  sub->add_option("--traj", a->traj, "Trajectory CSV from armop plan")->required();
  sub->add_option("--backend", a->backend,
                  "sim | emulated | socketcan:IF | socketcand:HOST:PORT[:IF]")
      ->capture_default_str();
  sub->add_option("--controller", a->controller, "mpc, ff or pid (default: the scene's)")
      ->check(CLI::IsMember({"mpc", "ff", "pid"}));
  sub->add_option("--dt", a->dt, "Controller period [s], a multiple of the trajectory's")
      ->check(CLI::PositiveNumber);
  sub->add_option("--horizon", a->horizon, "MPC horizon N")->check(CLI::Range(1, 200));
  sub->add_option("--feedback", a->feedback,
                  "encoder | vision | fused (the camera modes: the synthetic camera renders the "
                  "simulated plant, --backend sim)")
      ->check(CLI::IsMember({"encoder", "vision", "fused"}))
      ->capture_default_str();
  sub->add_flag("--virtual-time", a->virtual_time,
                "sim and emulated: simulated time, as fast as the CPU allows");
  sub->add_option("--fault", a->faults,
                  "emulated: inject a fault, e.g. following-error,module=2,after=2s (repeatable)");
  sub->add_option("--out", a->out, "Output run log CSV")->required();
  commands.add(sub, [a] { return run_run(*a); });
}

}  // namespace armop::cli
