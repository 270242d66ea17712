// Measuring the arm from camera frames (issue 12): per stage and end to end, median per frame on
// one core, full-frame search and tracking, at 968x608 and 1936x1216 (the paper: 102 ms per
// frame, 57 ms of it colour filtering at 968x608; targets: full frame at 1936x1216 <= 4 ms,
// tracking <= 0.5 ms). Frames come from the synthetic camera (noise, blur, distortion).
//   armop-bench --benchmark_filter=Vision
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "armop/vision/marker_tracker.hpp"
#include "armop/vision/synthetic_camera.hpp"

namespace {

using armop::Vec2;
using namespace armop::vision;

// The default camera, or the same lens at half resolution (2x2 binning).
CameraSetup setup_for_width(int width) {
  CameraSetup s;
  if (width != s.model.intrinsics.width) {
    Intrinsics& k = s.model.intrinsics;
    const double f = double(width) / k.width;
    k.width = width;
    k.height = static_cast<int>(std::lround(k.height * f));
    k.fx *= f;
    k.fy *= f;
    k.cx = (k.cx + 0.5) * f - 0.5;
    k.cy = (k.cy + 0.5) * f - 0.5;
  }
  return s;
}

struct Stages {
  std::vector<double> total, convert, threshold, morphology, centroids, pose;
  void add(const StageTimes& t, double wall) {
    total.push_back(wall);
    convert.push_back(t.convert);
    threshold.push_back(t.threshold);
    morphology.push_back(t.morphology);
    centroids.push_back(t.centroids);
    pose.push_back(t.pose);
  }
  static double median_ms(std::vector<double>& v) {
    if (v.empty()) return 0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return 1e3 * v[v.size() / 2];
  }
  void report(benchmark::State& state) {
    state.counters["median_ms"] = median_ms(total);
    state.counters["convert_ms"] = median_ms(convert);
    state.counters["threshold_ms"] = median_ms(threshold);
    state.counters["morphology_ms"] = median_ms(morphology);
    state.counters["centroids_ms"] = median_ms(centroids);
    state.counters["pose_ms"] = median_ms(pose);
  }
};

void run_measure(benchmark::State& state, bool tracking) {
  cv::setNumThreads(1);
  const armop::RobotParams p;
  const CameraSetup s = setup_for_width(static_cast<int>(state.range(0)));
  SyntheticCamera cam(s, p, 3);
  const Vec2 q(0.4, -0.9), qd(1.0, -1.5);
  Frame f;
  cam.render(q - 0.001 * qd, q + 0.001 * qd, 0.0, f);
  MarkerTracker tracker(s, p);
  if (!tracker.measure(f, nullptr).ok()) {
    state.SkipWithError("no measurement on the benchmark frame");
    return;
  }
  Stages stages;
  bool ok = true;
  for (auto _ : state) {
    if (!tracking) tracker.reset();
    const auto t0 = std::chrono::steady_clock::now();
    const VisionMeasurement& m = tracker.measure(f, tracking ? &q : nullptr);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ok = ok && m.ok() && m.tracked == tracking;
    stages.add(m.times, wall);
    benchmark::DoNotOptimize(m.q.data());
  }
  if (!ok) state.SkipWithError("a frame was not measured as benchmarked");
  stages.report(state);
}

void BM_VisionFullSearch(benchmark::State& state) { run_measure(state, false); }
void BM_VisionTracking(benchmark::State& state) { run_measure(state, true); }
BENCHMARK(BM_VisionFullSearch)->Arg(968)->Arg(1936)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_VisionTracking)->Arg(968)->Arg(1936)->Unit(benchmark::kMillisecond);

// Acquisition side: an industrial camera delivers Bayer (BayerRG8); demosaicing to BGR is the
// "convert" a real source adds before measuring.
void BM_VisionConvertBayer(benchmark::State& state) {
  cv::setNumThreads(1);
  const int w = static_cast<int>(state.range(0)), h = w == 1936 ? 1216 : 608;
  cv::Mat bayer(h, w, CV_8UC1), bgr(h, w, CV_8UC3);
  cv::randu(bayer, 0, 255);
  std::vector<double> times;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    cv::cvtColor(bayer, bgr, cv::COLOR_BayerRG2BGR);
    times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    benchmark::DoNotOptimize(bgr.data);
  }
  state.counters["median_ms"] = Stages::median_ms(times);
}
BENCHMARK(BM_VisionConvertBayer)->Arg(968)->Arg(1936)->Unit(benchmark::kMillisecond);

// The paper's way for comparison: full-resolution HSV conversion, inRange and a 3x3 opening.
void BM_VisionPaperFilter(benchmark::State& state) {
  cv::setNumThreads(1);
  const armop::RobotParams p;
  const CameraSetup s = setup_for_width(static_cast<int>(state.range(0)));
  SyntheticCamera cam(s, p, 3);
  Frame f;
  cam.render(Vec2(0.4, -0.9), Vec2(0.4, -0.9), 0.0, f);
  cv::Mat hsv, mask, opened;
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3));
  std::vector<double> times;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    cv::cvtColor(f.bgr, hsv, cv::COLOR_BGR2HSV);
    cv::inRange(hsv, cv::Scalar(3, 115, 60), cv::Scalar(25, 255, 255), mask);
    cv::morphologyEx(mask, opened, cv::MORPH_OPEN, kernel);
    times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    benchmark::DoNotOptimize(opened.data);
  }
  state.counters["median_ms"] = Stages::median_ms(times);
}
BENCHMARK(BM_VisionPaperFilter)->Arg(968)->Arg(1936)->Unit(benchmark::kMillisecond);

}  // namespace
