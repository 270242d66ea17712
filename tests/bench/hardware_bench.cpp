// The hardware path's figures (issue 11): CAN I/O per control cycle for the two PowerCube modules
//  * over the in-process virtual bus at 250 kbit/s in wall time, against its wire-time floor (the
//    same cycle on the same bus in simulated time, where only the frames' wire time passes), and
//  * over socketcand on loopback (the emulator served on TCP by an EmulatorService);
// and the loop's wake-up jitter (lateness p50 / p99 / max) on the emulated backend at 50 Hz and
// 500 Hz, holding the arm, over ARMOP_JITTER_SECONDS (default 60 s) per rate. 500 Hz runs the bus
// at 1 Mbit/s: a cycle's 12 frames take 4.5 ms at 250 kbit/s, more than the 2 ms period.
//
// Figures only, never asserted. SCHED_FIFO is asked for the jitter runs and used when permitted.
#include <benchmark/benchmark.h>
#include <pthread.h>
#include <sched.h>
#include <sys/prctl.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <string>
#include <vector>

#include "armop/control/baselines.hpp"
#include "armop/control/loop.hpp"
#include "armop/hardware/backend.hpp"
#include "armop/model/robot_params.hpp"

namespace armop {
namespace {

using hardware::BackendSpec;
using hardware::HardwareBackend;
using hardware::HardwareBackendOptions;

const Vec2 kPose(0.0, -1.2);  // [rad], inside the joint range, the arm at rest there

HardwareBackendOptions options(int bitrate, bool virtual_time) {
  HardwareBackendOptions o;
  o.hardware.bitrate = bitrate;
  o.hardware.answer_timeout = 0.05;  // loopback under a loaded machine
  o.start_pose = kPose;
  o.virtual_time = virtual_time;
  return o;
}

// One cycle as the loop does it: read the state, command the hold currents.
struct Cycle {
  Cycle(control::RobotBackend& r, const RobotParams& model, double dt)
      : robot(r), hold(model, control::PidConfig{}, dt) {
    hold.set_target(kPose);
  }
  bool operator()() {
    if (robot.read_state(meas) != control::RobotStatus::Ok) return false;
    control::ControlTick tick;
    if (hold.step(meas, tick) != control::StepStatus::Ok) return false;
    return robot.apply_currents(tick.u) == control::RobotStatus::Ok;
  }
  control::RobotBackend& robot;
  control::HoldController hold;
  control::JointState meas;
};

// The wire-time floor of one cycle [s]: the mean bus time per cycle in simulated time.
double wire_floor(const RobotParams& model, int bitrate, double dt) {
  HardwareBackend hw(BackendSpec::parse("emulated"), model, dt, options(bitrate, true));
  hw.driver().start();
  if (hw.driver().release() != control::RobotStatus::Ok) return 0.0;
  Cycle cycle(hw.driver(), model, dt);
  constexpr int kCycles = 200;
  const double t0 = hw.transport().now();
  for (int i = 0; i < kCycles; ++i) {
    if (!cycle()) return 0.0;
  }
  return (hw.transport().now() - t0) / kCycles;
}

// Wall-clock I/O of one cycle on `hw`, per iteration (manual time).
void run_cycles(benchmark::State& state, HardwareBackend& hw, const RobotParams& model, double dt,
                double floor) {
  hw.driver().start();
  if (hw.driver().release() != control::RobotStatus::Ok) {
    state.SkipWithError(hw.driver().fault_reason());
    return;
  }
  Cycle cycle(hw.driver(), model, dt);
  double sum = 0.0, worst = 0.0;
  std::int64_t n = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    if (!cycle()) {
      state.SkipWithError(hw.driver().fault_reason());
      break;
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    state.SetIterationTime(s);
    sum += s;
    worst = std::max(worst, s);
    ++n;
  }
  hw.driver().safe_stop();
  if (n == 0) return;
  state.counters["io_ms"] = 1e3 * sum / static_cast<double>(n);
  state.counters["io_max_ms"] = 1e3 * worst;
  if (floor > 0.0) {
    state.counters["floor_ms"] = 1e3 * floor;
    state.counters["x_floor"] = sum / static_cast<double>(n) / floor;
  }
}

void BM_CanCycleVirtualBus250k(benchmark::State& state) {
  const RobotParams model;
  const double dt = 0.02;
  const double floor = wire_floor(model, 250000, dt);
  HardwareBackend hw(BackendSpec::parse("emulated"), model, dt, options(250000, false));
  run_cycles(state, hw, model, dt, floor);
}
BENCHMARK(BM_CanCycleVirtualBus250k)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(500);

void BM_CanCycleSocketcandLoopback250k(benchmark::State& state) {
  const RobotParams model;
  const double dt = 0.02;
  const double floor = wire_floor(model, 250000, dt);
  const HardwareBackendOptions o = options(250000, false);
  hardware::EmulatorService service(model, o.plant, o.hardware, o.emulator, kPose, "127.0.0.1", 0);
  HardwareBackend hw(BackendSpec::parse("socketcand:127.0.0.1:" + std::to_string(service.port())),
                     model, dt, o);
  run_cycles(state, hw, model, dt, floor);
}
BENCHMARK(BM_CanCycleSocketcandLoopback250k)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(500);

// The loop on the emulated backend for ARMOP_JITTER_SECONDS, holding the arm: wake-up lateness.
class NullSink final : public control::SampleSink {
 public:
  bool on_sample(const control::RunLogRow&) override { return true; }
};

void BM_LoopJitterEmulated(benchmark::State& state) {
  const double hz = static_cast<double>(state.range(0));
  const int bitrate = hz > 100.0 ? 1000000 : 250000;
  const double seconds = std::getenv("ARMOP_JITTER_SECONDS") != nullptr
                             ? std::max(1.0, std::atof(std::getenv("ARMOP_JITTER_SECONDS")))
                             : 60.0;
  const double dt = 1.0 / hz;
  const RobotParams model;
  ::prctl(PR_SET_TIMERSLACK, 1000UL, 0UL, 0UL, 0UL);
  sched_param param{};
  param.sched_priority = 40;
  const bool fifo = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param) == 0;
  HardwareBackend hw(BackendSpec::parse("emulated"), model, dt, options(bitrate, false));
  hw.driver().start();
  if (hw.driver().release() != control::RobotStatus::Ok) {
    state.SkipWithError(hw.driver().fault_reason());
    return;
  }
  NullSink sink;
  control::LoopRunner runner(model, hw.driver(), hw.truth(), hw.clock(), sink);
  control::HoldController hold(model, control::PidConfig{}, dt);
  hold.set_target(kPose);
  const auto ticks = static_cast<std::size_t>(seconds * hz);
  std::vector<double> late;
  late.reserve(ticks);
  std::uint64_t missed = 0;
  for (auto _ : state) {
    const std::stop_token none;
    for (std::size_t k = 0; k < ticks; ++k) {
      (void)runner.tick(&hold, none);
      late.push_back(runner.timing().last_lateness);
    }
    missed = runner.timing().missed_deadlines;
  }
  hw.driver().safe_stop();
  std::sort(late.begin(), late.end());
  const auto at = [&](double p) {
    return late[std::min(late.size() - 1, static_cast<std::size_t>(p * static_cast<double>(late.size())))];
  };
  state.counters["p50_us"] = 1e6 * at(0.50);
  state.counters["p99_us"] = 1e6 * at(0.99);
  state.counters["max_us"] = 1e6 * late.back();
  state.counters["ticks"] = static_cast<double>(late.size());
  state.counters["missed"] = static_cast<double>(missed);
  state.counters["sched_fifo"] = fifo ? 1.0 : 0.0;
  state.counters["bitrate_k"] = bitrate / 1000.0;
  param.sched_priority = 0;
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &param);
}
BENCHMARK(BM_LoopJitterEmulated)->Arg(50)->Arg(500)->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace
}  // namespace armop
