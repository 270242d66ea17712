// Planning time of drawn paths (issue 9): the near time-optimal timing (TOPP-RA, the C2 fit with
// its re-timing, the two-sided tolerance check and the exact-path bound) against the number of
// path points. Counters: the plan's duration, its bound and their ratio, so the figures and the
// quality come from the same run.
//
// Also the SVG import's cost on adversarial input (BM_Svg*): what the planner tests once bounded in
// wall time, which on a loaded machine failed the build without the parser being slower.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "armop/planner/svg.hpp"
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

// --- SVG import (tests/planner/svg_document_test.cpp and svg_path_data_test.cpp check the results)

// A drawing whose Inkscape layer embeds an 8 MB base64 image (line-wrapped as encoders do) beside a
// 5 mm stroke: the image must cost a scan, not a parse.
void BM_SvgLargeEmbeddedImage(benchmark::State& state) {
  std::string image = "<image width='100' height='100' xlink:href='data:image/png;base64,";
  const std::string alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  image.reserve(image.size() + 8'200'000);
  for (std::size_t i = 0; i < 8'000'000; ++i) {
    image += alphabet[(i * 7919) % 64];
    if (i % 76 == 75) image += '\n';
  }
  image += "'/>";
  const std::string doc =
      "<svg xmlns=\"http://www.w3.org/2000/svg\" xmlns:xlink='http://www.w3.org/1999/xlink' "
      "width='100mm' height='100mm' viewBox='0 0 100 100'><g inkscape:groupmode='layer'>" +
      image + "</g><path id='p' d='M 10 10 h 5'/></svg>";
  for (auto _ : state) {
    const auto segments = armop::planner::import_svg_path(doc);
    if (segments.size() != 1) state.SkipWithError("expected the one stroke");
    benchmark::DoNotOptimize(segments.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * doc.size()));
}
BENCHMARK(BM_SvgLargeEmbeddedImage)->Unit(benchmark::kMillisecond);

// What rejecting hostile documents costs: 0 = 100 000 nested <g> (tinyxml2's depth limit ends the
// parse), 1 = 65 MiB of blanks (over the 64 MiB limit, refused before any parsing), 2 = junk in
// every micro-syntax (numbers, lengths, points), an element error each, not an exception.
void BM_SvgMalformedDocuments(benchmark::State& state) {
  std::string doc;
  switch (state.range(0)) {
    case 0:
      doc = "<svg>";
      for (int i = 0; i < 100000; ++i) doc += "<g>";
      state.SetLabel("100k nested groups");
      break;
    case 1:
      doc.assign(65u << 20, ' ');
      state.SetLabel("65 MiB");
      break;
    default:
      doc =
          "<svg xmlns=\"http://www.w3.org/2000/svg\"><path id='a' d='M 0 0 L nan inf'/>"
          "<circle id='b' r='1e999'/><rect id='c' width='x' height='1'/>"
          "<line id='d' x1='1' x2='2' y2='--1'/><polygon id='e' points='1,2,'/></svg>";
      state.SetLabel("micro-syntax junk");
  }
  const bool must_throw = state.range(0) < 2;
  for (auto _ : state) {
    try {
      const auto parsed = armop::planner::parse_svg(doc);
      if (must_throw) state.SkipWithError("parsed a document it must reject");
      benchmark::DoNotOptimize(parsed.paths.data());
    } catch (const armop::planner::SvgError&) {
      if (!must_throw) state.SkipWithError("rejected a document of element errors");
    }
  }
}
BENCHMARK(BM_SvgMalformedDocuments)->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

// Path data of n repeated relative coordinates ("l 1,0 1,0 ..."): the per-coordinate time should
// not grow with n (Complexity fits it; the tests check the million-coordinate result).
void BM_SvgRepeatedCoordinates(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  std::string d = "M 0 0 l";
  d.reserve(8 + 4 * n);
  for (std::size_t i = 0; i < n; ++i) d += " 1,0";
  for (auto _ : state) {
    const auto parsed = armop::planner::parse_path_data(d);
    if (parsed.error || parsed.subpaths.at(0).segments.size() != n) {
      state.SkipWithError("expected n segments and no error");
    }
    benchmark::DoNotOptimize(parsed.subpaths.data());
  }
  state.SetComplexityN(state.range(0));
}
BENCHMARK(BM_SvgRepeatedCoordinates)
    ->RangeMultiplier(10)
    ->Range(10'000, 1'000'000)
    ->Complexity(benchmark::oN)
    ->Unit(benchmark::kMillisecond);

}  // namespace
