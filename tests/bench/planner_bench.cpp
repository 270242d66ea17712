// Planning time of drawn paths (issue 9): the near time-optimal timing (TOPP-RA, the C2 fit with
// its re-timing, the two-sided tolerance check and the exact-path bound) against the number of
// path points. Counters: the plan's duration, its bound and their ratio, so the figures and the
// quality come from the same run.
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "armop/planner/trajectory_planner.hpp"

namespace {

using armop::Vec2;
using armop::planner::LineSegment;
using armop::planner::Segment;

// A zig-zag of `points` vertices turning by 41 degrees at each, along a 1 m arc of radius 0.5 m
// around the shoulder (a cornered drawing whose length does not depend on the number of points).
std::vector<Segment> zigzag(std::size_t points) {
  const double arc = 2.0;  // rad, so 1 m at radius 0.5 m
  const double spacing = 0.5 * arc / static_cast<double>(points - 1);
  const double offset = 0.5 * spacing * std::tan(20.5 * 3.14159265358979323846 / 180.0);
  std::vector<Segment> out;
  Vec2 prev;
  for (std::size_t k = 0; k < points; ++k) {
    const double angle = -0.9 + arc * static_cast<double>(k) / static_cast<double>(points - 1);
    const double r = 0.5 + (k % 2 == 0 ? -offset : offset);
    const Vec2 at(r * std::cos(angle), 0.3 + r * std::sin(angle));
    if (k > 0) out.push_back(LineSegment{prev, at});
    prev = at;
  }
  return out;
}

// A 0.2 m square drawn round and round with a point every millimetre (so 4 corners per 800
// points), `points` of them: the path grows with the points (0.1 m at 100, 5 m at 5000).
std::vector<Segment> square_loops(std::size_t points) {
  const Vec2 corner[4] = {Vec2(0.35, 0.2), Vec2(0.55, 0.2), Vec2(0.55, 0.4), Vec2(0.35, 0.4)};
  std::vector<Segment> out;
  Vec2 at = corner[0];
  for (std::size_t k = 1; k < points; ++k) {
    const std::size_t side = (k - 1) / 200 % 4;
    const Vec2 dir = (corner[(side + 1) % 4] - corner[side]) / 0.2;
    const Vec2 next = at + 1e-3 * dir;
    out.push_back(LineSegment{at, next});
    at = next;
  }
  return out;
}

void run(benchmark::State& state, const std::vector<Segment>& drawing) {
  const armop::RobotParams model;
  armop::planner::PlannedTrajectory plan;
  for (auto _ : state) {
    plan = armop::planner::plan_drawn_path(model, drawing, {}, {});
    benchmark::DoNotOptimize(plan.trajectory.samples.data());
  }
  state.counters["duration_s"] = plan.report.duration;
  state.counters["bound_s"] = plan.report.bound;
  state.counters["ratio"] = plan.report.bound_ratio();
  state.counters["length_m"] = plan.report.path_length;
  state.counters["knots"] = static_cast<double>(plan.report.waypoints);
}

// A 1 m cornered drawing with 100, 1000 and 5000 points: the cost of the points themselves.
void BM_PlanCorneredMetre(benchmark::State& state) {
  run(state, zigzag(static_cast<std::size_t>(state.range(0))));
}
BENCHMARK(BM_PlanCorneredMetre)->Arg(100)->Arg(1000)->Arg(5000)->Unit(benchmark::kMillisecond);

// A point every millimetre, 100, 1000 and 5000 of them: cost against the length of the path.
void BM_PlanSquareLoops(benchmark::State& state) {
  run(state, square_loops(static_cast<std::size_t>(state.range(0))));
}
BENCHMARK(BM_PlanSquareLoops)->Arg(100)->Arg(1000)->Arg(5000)->Unit(benchmark::kMillisecond);

// The 1 m drawing of five straight strokes in scenes/ (corners-five-strokes.svg), as drawn.
void BM_PlanFiveStrokes(benchmark::State& state) {
  run(state, {LineSegment{Vec2(0.30, 0.15), Vec2(0.55, 0.15)},
              LineSegment{Vec2(0.55, 0.15), Vec2(0.55, 0.35)},
              LineSegment{Vec2(0.55, 0.35), Vec2(0.38, 0.35)},
              LineSegment{Vec2(0.38, 0.35), Vec2(0.38, 0.55)},
              LineSegment{Vec2(0.38, 0.55), Vec2(0.56, 0.55)}});
}
BENCHMARK(BM_PlanFiveStrokes)->Unit(benchmark::kMillisecond);

}  // namespace
