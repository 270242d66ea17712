// armop sweep: the closed loop over a seeded sample of plants from a mismatch box (robustness as
// a number), one CSV row per plant; --shard runs a deterministic part for a cluster, and
// `armop sweep merge` joins the parts. Exit 0 ok, 1 failure, 2 bad usage.
#include <unistd.h>

#include <cstdio>
#include <memory>
#include <thread>

#include "armop/model/trajectory.hpp"
#include "armop/server/files.hpp"
#include "armop/server/sweep.hpp"
#include "cli_commands.hpp"

namespace armop::cli {
namespace {

struct SweepArgs {
  std::string scene = default_scene_path();
  std::string traj, controller, prediction, box, shard, out;
  double dt = 0.0;
  int horizon = 0;
  std::size_t plants = 200;
  std::uint64_t seed = 1;
  unsigned jobs = std::max(1u, std::thread::hardware_concurrency());
  bool paper = false, corners = false;
};

struct MergeArgs {
  std::vector<std::string> parts;
  std::string out;
};

const FlagNames kSweepFlags = {
    {"scene", "--scene"},           {"trajectory", "--traj"}, {"controller", "--controller"},
    {"prediction", "--prediction"}, {"dt", "--dt"},           {"horizon", "--horizon"},
    {"paper", "--paper"},           {"box", "--box"},         {"shard", "--shard"},
    {"sweep", "sweep CSV"},
};

std::pair<std::size_t, std::size_t> parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  try {
    if (slash != std::string::npos) {
      std::size_t used_i = 0, used_n = 0;
      const unsigned long i = std::stoul(text.substr(0, slash), &used_i);
      const unsigned long n = std::stoul(text.substr(slash + 1), &used_n);
      if (used_i == slash && used_n == text.size() - slash - 1) return {i, n};
    }
  } catch (const std::exception&) {
  }
  throw UsageError("--shard: expected I/N (e.g. 3/10), got '" + text + "'", "--shard");
}

int run_sweep_command(const SweepArgs& a) {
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
  if (a.dt > 0.0) req.dt = a.dt;
  if (a.horizon > 0) req.horizon = a.horizon;
  req.paper_mpc = a.paper;
  return run_reporting_failures("sweep", kSweepFlags, [&] {
    const SweepBox box = a.box.empty() ? SweepBox::standard() : parse_sweep_box(a.box);
    const Scene scene = load_scene(a.scene);
    const Trajectory traj = load_trajectory_csv(a.traj);
    std::vector<SweepPlant> plants = sample_plants(box, a.plants, a.seed, a.corners, scene.plant);
    if (!a.shard.empty()) {
      const auto [i, n] = parse_shard(a.shard);
      plants = shard_of(plants, i, n);
    }
    const bool tty = ::isatty(STDERR_FILENO) != 0;
    const std::vector<SweepRow> rows =
        run_sweep(scene, traj, req, plants, a.jobs, [tty](std::size_t done, std::size_t total) {
          if (tty) std::fprintf(stderr, "\rsweep: %zu / %zu plants", done, total);
        });
    if (tty) std::fprintf(stderr, "\n");
    write_file_atomically(a.out, to_sweep_csv(rows), "out");
    std::printf("%s\nWrote %s.\n", sweep_summary(rows).c_str(), a.out.c_str());
    return 0;
  });
}

int run_merge_command(const MergeArgs& a) {
  return run_reporting_failures("sweep merge", kSweepFlags, [&] {
    std::vector<std::pair<std::string, std::string>> files;
    for (const std::string& p : a.parts) files.emplace_back(p, read_file(p, "parts"));
    const std::vector<SweepRow> rows = merge_sweep_csvs(files);
    write_file_atomically(a.out, to_sweep_csv(rows), "out");
    std::printf("%s\nWrote %s.\n", sweep_summary(rows).c_str(), a.out.c_str());
    return 0;
  });
}

}  // namespace

void register_sweep(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "sweep", "Run the closed loop over a seeded sample of mismatched plants; one CSV row each");
  auto a = std::make_shared<SweepArgs>();
  auto m = std::make_shared<MergeArgs>();
  auto* merge = sub->add_subcommand("merge", "Join the CSVs of sweep shards and summarise them");
  merge->add_option("parts", m->parts, "Sweep CSVs (from --shard runs)")->required();
  merge->add_option("--out", m->out, "Merged sweep CSV")->required();
  sub->require_subcommand(0, 1);
  sub->add_option("--scene", a->scene, "Scene file (YAML)")->capture_default_str();
  sub->add_option("--traj", a->traj, "Trajectory CSV from armop plan");
  sub->add_option("--controller", a->controller, "mpc, ff or pid (default: the scene's)")
      ->check(CLI::IsMember({"mpc", "ff", "pid"}));
  sub->add_option("--prediction", a->prediction, "MPC prediction: frozen or varying");
  sub->add_option("--dt", a->dt, "Controller period [s], a multiple of the trajectory's")
      ->check(CLI::PositiveNumber);
  sub->add_option("--horizon", a->horizon, "MPC horizon N")->check(CLI::Range(1, 200));
  sub->add_flag("--paper", a->paper, "MPC with the paper's settings");
  sub->add_option("--plants", a->plants, "Latin-hypercube plants to sample")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  sub->add_option("--seed", a->seed, "Seed of the sample")->capture_default_str();
  sub->add_option(
      "--box", a->box,
      "Parameter box, e.g. payload=0:1.5,friction_scale=0.6:1.6,"
      "motor_constant_scale=0.85:1.1,offset_deg=-0.2:0.2,io_delay=0:0.005 (the default)");
  sub->add_flag("--corners", a->corners, "Also run the 2^d corners of the box");
  sub->add_option("--jobs", a->jobs, "Threads (default: all cores)")->check(CLI::Range(1, 1024));
  sub->add_option("--shard", a->shard, "Run only part I of N (I/N, 1-based) of the sample");
  sub->add_option("--out", a->out, "Output sweep CSV");
  // merge first: when `sweep merge` is given, both are parsed and the first registered runs.
  commands.add(merge, [m] { return run_merge_command(*m); });
  commands.add(sub, [a] {
    if (a->traj.empty()) throw UsageError("sweep: --traj is required", "--traj");
    if (a->out.empty()) throw UsageError("sweep: --out is required", "--out");
    return run_sweep_command(*a);
  });
}

}  // namespace armop::cli
