// The synthetic camera's cost per 1936x1216 frame (target <= 15 ms on one core): the arm still,
// moving at the joint speed limit (motion blur over the 2 ms exposure), and with blur off.
#include <benchmark/benchmark.h>

#include <opencv2/core/utility.hpp>

#include "armop/vision/synthetic_camera.hpp"

namespace {

using armop::Vec2;

void render_loop(benchmark::State& state, const armop::vision::CameraSetup& setup, double speed) {
  const armop::RobotParams p;
  armop::vision::SyntheticCamera cam(setup, p, 1);
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);  // one core, as simulate runs it
  armop::vision::Frame f;
  const double dq = speed * setup.synthetic.exposure;  // [rad] over the exposure
  double t = 0;
  for (auto _ : state) {
    // Walk through the workspace so that the arm's image region changes size.
    const Vec2 q(std::sin(t) * 2.0, std::cos(0.7 * t) * 1.5);
    cam.render(q, q + Vec2(dq, dq), t, f);
    benchmark::DoNotOptimize(f.bgr.data);
    t += 0.05;
  }
  cv::setNumThreads(threads);
}

void BM_SyntheticCameraRender_Still(benchmark::State& state) {
  render_loop(state, armop::vision::CameraSetup{}, 0.0);
}
BENCHMARK(BM_SyntheticCameraRender_Still)->Unit(benchmark::kMillisecond);

void BM_SyntheticCameraRender_MovingAtSpeedLimit(benchmark::State& state) {
  render_loop(state, armop::vision::CameraSetup{}, armop::RobotParams{}.qd_max[0]);
}
BENCHMARK(BM_SyntheticCameraRender_MovingAtSpeedLimit)->Unit(benchmark::kMillisecond);

void BM_SyntheticCameraRender_MovingNoBlur(benchmark::State& state) {
  armop::vision::CameraSetup setup;
  setup.synthetic.motion_blur = false;
  render_loop(state, setup, armop::RobotParams{}.qd_max[0]);
}
BENCHMARK(BM_SyntheticCameraRender_MovingNoBlur)->Unit(benchmark::kMillisecond);

}  // namespace
