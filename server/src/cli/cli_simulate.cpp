// armop simulate: the closed loop against the simulated plant (with the scene's mismatch); writes
// the run log CSV and prints error, input and solver-time figures. Exit 0 ok, 1 failure, 2 usage.
#include <chrono>
#include <cstdio>
#include <memory>

#include "armop/model/trajectory.hpp"
#include "armop/server/files.hpp"
#include "armop/server/mcap_writer.hpp"
#include "armop/server/simulation.hpp"
#include "cli_commands.hpp"

namespace armop::cli {
namespace {

struct SimulateArgs {
  std::string scene = default_scene_path();
  std::string traj, controller, prediction, cost_indexing, feedback = "encoder", dump_qp, out;
  double dt = 0.0;
  int horizon = 0;
  bool paper = false, ideal = false;
  std::string mcap;  ///< optional MCAP copy of the run log
};

// The run as MCAP metadata: what ran on what, timed from now (a simulation has no wall clock).
McapRunInfo mcap_run_info(const SimulateArgs& a, const SimulationResult& result) {
  McapRunInfo info;
  info.start_time_ns =
      static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                     std::chrono::system_clock::now().time_since_epoch())
                                     .count());
  info.run_id = "simulate-" + std::to_string(info.start_time_ns);
  info.dt = result.dt;
  info.metadata = {{"controller", result.controller}, {"scene", a.scene}, {"trajectory", a.traj}};
  return info;
}

const FlagNames kSimulateFlags = {
    {"scene", "--scene"},
    {"trajectory", "--traj"},
    {"controller", "--controller"},
    {"prediction", "--prediction"},
    {"cost_indexing", "--cost-indexing"},
    {"feedback", "--feedback"},
    {"dt", "--dt"},
    {"horizon", "--horizon"},
    {"dump_qp", "--dump-qp"},
    {"paper", "--paper"},
    {"mcap", "--mcap"},
};

int run_simulate(const SimulateArgs& a) {
  SimulateRequest req;
  if (!a.controller.empty()) req.controller = a.controller;
  if (!a.prediction.empty()) {
    if (a.prediction == "frozen") {
      req.prediction = control::Prediction::Frozen;
    } else if (a.prediction == "varying" || a.prediction == "time_varying") {
      req.prediction = control::Prediction::TimeVarying;
    } else {
      throw UsageError("--prediction must be frozen or varying, got '" + a.prediction + "'",
                       "--prediction");
    }
  }
  if (!a.cost_indexing.empty()) req.printed_cost_indexing = a.cost_indexing == "printed";
  req.feedback = a.feedback;
  if (a.dt > 0.0) req.dt = a.dt;
  if (a.horizon > 0) req.horizon = a.horizon;
  if (!a.dump_qp.empty()) req.dump_qp_path = a.dump_qp;
  req.paper_mpc = a.paper;
  req.ideal_plant = a.ideal;
  return run_reporting_failures("simulate", kSimulateFlags, [&] {
    const Scene scene = load_scene(a.scene);
    const Trajectory traj = load_trajectory_csv(a.traj);
    const SimulationResult result = simulate(scene, traj, req);
    write_file_atomically(a.out, control::to_run_log_csv(result.log), "out");
    if (!a.mcap.empty()) {
      write_file_atomically(a.mcap, run_log_mcap(result.log, mcap_run_info(a, result)), "mcap");
    }
    std::printf("%s\nWrote %s.\n", simulation_summary(result).c_str(), a.out.c_str());
    if (!a.mcap.empty()) std::printf("Wrote %s.\n", a.mcap.c_str());
    if (!result.summary.completed) {
      // The scene's safe_stop: ended it, as it would end the run on the arm.
      std::fprintf(stderr, "armop simulate: %s: %s\n", result.summary.faulted ? "faulted" : "stopped",
                   result.summary.stop_reason.c_str());
      return 1;
    }
    return 0;
  });
}

}  // namespace

void register_simulate(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "simulate", "Run the closed loop on the simulated plant and write the run log CSV");
  auto a = std::make_shared<SimulateArgs>();
  sub->add_option("--scene", a->scene, "Scene file (YAML)")->capture_default_str();
  sub->add_option("--traj", a->traj, "Trajectory CSV from armop plan")->required();
  sub->add_option("--controller", a->controller, "mpc, ff or pid (default: the scene's)")
      ->check(CLI::IsMember({"mpc", "ff", "pid"}));
  sub->add_option("--prediction", a->prediction, "MPC prediction: frozen (the paper) or varying");
  sub->add_option("--cost-indexing", a->cost_indexing,
                  "MPC cost (22): shifted (states k+1..k+N, default) or printed (k..k+N-1)")
      ->check(CLI::IsMember({"shifted", "printed"}));
  sub->add_option("--feedback", a->feedback,
                  "encoder, vision (the synthetic camera's measured angles) or fused (encoders "
                  "corrected by the camera)")
      ->capture_default_str();
  sub->add_option("--dt", a->dt, "Controller period [s], a multiple of the trajectory's")
      ->check(CLI::PositiveNumber);
  sub->add_option("--horizon", a->horizon, "MPC horizon N")->check(CLI::Range(1, 200));
  sub->add_option("--dump-qp", a->dump_qp, "Write every condensed QP as JSON lines to this file");
  sub->add_flag("--paper", a->paper, "MPC with the paper's settings (Q, R, N, no estimator)");
  sub->add_flag("--ideal-plant", a->ideal, "Plant without mismatch (no payload, exact friction)");
  sub->add_option("--out", a->out, "Output run log CSV")->required();
  sub->add_option("--mcap", a->mcap, "Also write the run log as MCAP (JSON channels) to this file");
  commands.add(sub, [a] { return run_simulate(*a); });
}

}  // namespace armop::cli
