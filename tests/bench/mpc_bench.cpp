// One MPC step (estimator update, QP build, solve) on the paper's scenario 2, N = 5 and N = 50,
// frozen and time-varying prediction. The measurements come from a closed-loop run recorded before
// timing starts, so only the controller's work is measured.
#include <benchmark/benchmark.h>

#include "armop/control/closed_loop.hpp"
#include "armop/control/mpc.hpp"
#include "armop/planner/trajectory_planner.hpp"

namespace {

using namespace armop;

const Trajectory& scenario2() {
  static const Trajectory traj = [] {
    planner::TimingOptions timing;
    timing.duration = 10.0;
    return planner::plan_point_to_point(RobotParams{}, Vec2(0.6, 0.2), Vec2(0.0, 1.0636), Elbow::Up,
                                        timing)
        .trajectory;
  }();
  return traj;
}

void BM_MpcStep(benchmark::State& state) {
  const RobotParams model;
  const Trajectory& traj = scenario2();
  control::MpcConfig cfg;
  cfg.horizon = static_cast<int>(state.range(0));
  cfg.prediction = state.range(1) ? control::Prediction::TimeVarying : control::Prediction::Frozen;
  control::MpcController mpc(model, traj, cfg);
  // Record the measurements of a real closed-loop run of this very controller.
  control::SimulatedRobot robot(model, control::PlantConfig{});
  control::ClosedLoop loop(model, traj);
  (void)loop.run(mpc, robot);
  std::vector<control::JointState> meas;
  for (const auto& row : loop.log()) meas.push_back({row.t, row.q, row.qd});

  mpc.reset();
  std::size_t k = 0;
  control::ControlTick tick;
  for (auto _ : state) {
    benchmark::DoNotOptimize(mpc.step(meas[k], tick));
    benchmark::DoNotOptimize(tick.u.data());
    if (++k == meas.size()) {
      state.PauseTiming();
      mpc.reset();
      k = 0;
      state.ResumeTiming();
    }
  }
  state.counters["qp_vars"] = static_cast<double>(mpc.qp_variables());
  state.counters["qp_rows"] = static_cast<double>(mpc.qp_constraints());
}
BENCHMARK(BM_MpcStep)
    ->ArgNames({"N", "varying"})
    ->Args({5, 0})
    ->Args({5, 1})
    ->Args({50, 0})
    ->Args({50, 1})
    ->Unit(benchmark::kMicrosecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true);

}  // namespace
