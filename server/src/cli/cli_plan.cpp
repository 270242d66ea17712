// armop plan: a drawn path (SVG) or a point-to-point move into a trajectory CSV (the contract
// t,q1,q2,qd1,qd2,qdd1,qdd2,u1_ff,u2_ff,x_ee,y_ee). Exit 0 ok, 1 planning failure, 2 bad usage.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>

#include "armop/model/config_reader.hpp"
#include "armop/server/files.hpp"
#include "armop/server/planning.hpp"
#include "cli_commands.hpp"

namespace armop::cli {
namespace {

struct PlanArgs {
  std::string scene = default_scene_path();
  std::string svg, path_id, elbow, points, svg_origin, svg_scale, from, to, out, tolerance, dt;
  std::string planner, planning_time, seed;
  double duration = 0.0, time_scale = 1.0;
  bool have_duration = false, auto_plan = false;
};

// The library's field names (PlanRequest, planner) as this command's flags.
const FlagNames kPlanFlags = {
    {"svg", "--svg"},
    {"path_id", "--path-id"},
    {"elbow", "--elbow"},
    {"points", "--points"},
    {"svg_origin", "--svg-origin"},
    {"svg_scale", "--svg-scale"},
    {"tolerance", "--tolerance"},
    {"from", "--from"},
    {"to", "--to"},
    {"duration", "--duration"},
    {"time_scale", "--time-scale"},
    {"dt", "--dt"},
    {"auto", "--auto"},
    {"planner", "--planner"},
    {"time", "--time"},
    {"seed", "--seed"},
};

Vec2 pair_of(const std::string& text, const char* option) {
  const auto [a, b] = parse_pair(text, option);
  return Vec2(a, b);
}

double positive_of(const std::string& text, const char* option) {
  try {
    std::size_t used = 0;
    const double v = std::stod(text, &used);
    if (used == text.size() && v > 0.0 && std::isfinite(v)) return v;
  } catch (const std::exception&) {
  }
  throw UsageError(std::string(option) + ": expected a number > 0, got '" + text + "'", option);
}

int run_plan(const PlanArgs& a) {
  PlanRequest req;
  if (a.out.empty()) throw UsageError("--out is required", "--out");
  if (!a.elbow.empty()) {
    if (a.elbow != "up" && a.elbow != "down")
      throw UsageError("--elbow must be up or down", "--elbow");
    req.elbow = elbow_from_string(a.elbow);
  }
  if (!a.points.empty()) {
    const double p = positive_of(a.points, "--points");
    if (p != std::floor(p) || p < 2)
      throw UsageError("--points: expected an integer >= 2", "--points");
    req.points = static_cast<std::size_t>(p);
  }
  if (!a.svg_origin.empty()) req.svg_origin = pair_of(a.svg_origin, "--svg-origin");
  if (!a.svg_scale.empty()) req.svg_scale = positive_of(a.svg_scale, "--svg-scale");
  if (!a.from.empty()) req.from = pair_of(a.from, "--from");
  if (!a.to.empty()) req.to = pair_of(a.to, "--to");
  if (!a.tolerance.empty()) req.tolerance = positive_of(a.tolerance, "--tolerance") * 1e-3;
  if (!a.dt.empty()) req.dt = positive_of(a.dt, "--dt");
  if (a.have_duration) req.duration = a.duration;
  req.time_scale = a.time_scale;
  req.path_id = a.path_id;
  req.auto_plan = a.auto_plan;
  req.planner = a.planner;
  if (!a.planning_time.empty()) req.planning_time = positive_of(a.planning_time, "--time");
  if (!a.seed.empty()) {
    const double v = positive_of(a.seed, "--seed");
    if (v != std::floor(v) || v > 4294967295.0)
      throw UsageError("--seed: expected an integer >= 1", "--seed");
    req.seed = static_cast<std::uint32_t>(v);
  }
  if (!a.svg.empty()) req.svg.emplace();  // contents are read once the usage is known to be good
  return run_reporting_failures("plan", kPlanFlags, [&] {
    validate_plan_request(req);  // bad usage is reported before any file is read
    const Scene scene = load_scene(a.scene);
    if (!a.svg.empty()) {
      req.svg = read_file(a.svg, "svg");
      req.svg_name = a.svg;
    }
    if (req.auto_plan) {
      const planner::AutoPlannedTrajectory planned = plan_auto(scene, req);
      write_file_atomically(a.out, to_trajectory_csv(planned.planned.trajectory, scene.robot),
                            "out");
      std::printf("%s\nWrote %s.\n", auto_plan_summary(scene, planned).c_str(), a.out.c_str());
      return 0;
    }
    const planner::PlannedTrajectory planned = plan(scene, req);
    write_file_atomically(a.out, to_trajectory_csv(planned.trajectory, scene.robot), "out");
    std::printf("%s\nWrote %s.\n", plan_summary(planned, req.svg.has_value()).c_str(),
                a.out.c_str());
    return 0;
  });
}

}  // namespace

void register_plan(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "plan", "Plan a trajectory from an SVG drawing or a point-to-point move and write its CSV");
  auto a = std::make_shared<PlanArgs>();
  sub->add_option("--scene", a->scene, "Scene file (YAML)")->capture_default_str();
  sub->add_option("--svg", a->svg, "Drawing (SVG, e.g. from Inkscape) whose path the tool follows");
  sub->add_option("--path-id", a->path_id, "id or inkscape:label of the path to follow");
  sub->add_option("--elbow", a->elbow, "Inverse-kinematics branch: up or down (default: scene)");
  sub->add_option("--points", a->points, "Fix the number L of path points (default: adaptive)");
  sub->add_option("--svg-origin", a->svg_origin, "World position X,Y [m] of the drawing's origin");
  sub->add_option("--svg-scale", a->svg_scale, "Metres per SVG user unit");
  sub->add_option("--tolerance", a->tolerance, "Max deviation from the drawing [mm] (default 1)");
  sub->add_option("--from", a->from, "Start tool position X,Y [m] (point-to-point)");
  sub->add_option("--to", a->to, "Goal tool position X,Y [m] (point-to-point)");
  sub->add_option("--duration", a->duration, "Total duration [s] (>= the time-optimal one)")
      ->check(CLI::PositiveNumber)
      ->each([a](const std::string&) { a->have_duration = true; });
  sub->add_option("--time-scale", a->time_scale,
                  "Slow the time-optimal timing down by this factor (>= 1)")
      ->check(CLI::Range(1.0, 1000.0));
  sub->add_option("--dt", a->dt, "Controller period [s] the CSV is sampled at (default: scene)");
  sub->add_flag("--auto", a->auto_plan,
                "Plan from --from to --to around the scene's obstacles (OMPL in joint space)");
  sub->add_option("--planner", a->planner,
                  "Auto plans: rrtconnect (default), rrtstar, bitstar, prm or kpiece");
  sub->add_option("--time", a->planning_time, "Auto plans: planning time budget [s] (default 1)");
  sub->add_option("--seed", a->seed, "Auto plans: random seed, an integer >= 1 (default 1)");
  sub->add_option("--out", a->out, "Output trajectory CSV")->required();
  commands.add(sub, [a] { return run_plan(*a); });
}

}  // namespace armop::cli
