// Auto-planning around obstacles (issue 10): plan + simplify + timing + re-check on the obstacle
// scene over 100 seeds; median and p95 wall time (and process CPU time, which a machine shared
// with other builds disturbs less), success share, the timing method's share and the duration
// against the timing bound as counters.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <vector>

#include "armop/planner/motion_planner.hpp"
#include "armop/server/scene.hpp"

namespace {

using namespace armop;

void BM_AutoPlanObstacleScene(benchmark::State& state, planner::PlannerKind kind) {
  // The obstacle scene next to the default scene (whose path is compiled in).
  const Scene scene = load_scene(
      (std::filesystem::path(default_scene_path()).parent_path() / "scene-obstacles.yaml").string());
  planner::TimingOptions timing;
  timing.dt = scene.control.dt;
  timing.current_headroom = scene.planning.current_headroom;
  for (auto _ : state) {
    std::vector<double> ms;
    std::vector<double> cpu_ms;
    std::vector<double> ratio;
    int ok = 0;
    int near_optimal = 0;
    for (std::uint32_t seed = 1; seed <= 100; ++seed) {
      planner::AutoPlanOptions opt;
      opt.planner = kind;
      opt.seed = seed;
      const auto t0 = std::chrono::steady_clock::now();
      const std::clock_t c0 = std::clock();
      try {
        const planner::AutoPlannedTrajectory p = planner::plan_around_obstacles(
            *scene.collision, Vec2(0.6, 0.5), Vec2(-0.2, 0.7), scene.robot.elbow, timing, opt);
        ++ok;
        ratio.push_back(p.planned.report.bound_ratio());
        if (p.planned.report.method == planner::TimingMethod::kNearOptimal) ++near_optimal;
        benchmark::DoNotOptimize(p.planned.report.duration);
      } catch (const planner::PlanningError&) {
      }
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      cpu_ms.push_back(1e3 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
    }
    std::sort(cpu_ms.begin(), cpu_ms.end());
    state.counters["cpu_median_ms"] = cpu_ms[cpu_ms.size() / 2];
    state.counters["cpu_p95_ms"] = cpu_ms[cpu_ms.size() * 95 / 100];
    state.counters["near_optimal_pct"] = near_optimal;
    std::sort(ms.begin(), ms.end());
    std::sort(ratio.begin(), ratio.end());
    state.counters["median_ms"] = ms[ms.size() / 2];
    state.counters["p95_ms"] = ms[ms.size() * 95 / 100];
    state.counters["success_pct"] = ok;
    if (!ratio.empty()) state.counters["median_duration_over_bound"] = ratio[ratio.size() / 2];
  }
}
BENCHMARK_CAPTURE(BM_AutoPlanObstacleScene, rrtconnect, planner::PlannerKind::kRrtConnect)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

}  // namespace
