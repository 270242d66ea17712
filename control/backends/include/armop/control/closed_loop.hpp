#pragma once
// A simulated run from the trajectory's start, for tests, benchmarks and studies: the plant is set
// to x_des(0) as the encoders see it, and the LoopRunner drives it on a SimulatedClock (or the
// wall clock, when asked) with a sink that keeps every row (sized once for the trajectory).
// Live runs and `armop simulate` use the LoopRunner with a ring and a writer thread instead.
#include <span>
#include <stop_token>
#include <vector>

#include "armop/control/controller.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/run_log.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/model/trajectory.hpp"

namespace armop::control {

struct LoopOptions {
  /// Pace each sample to the wall clock (WallClock) instead of integrating as fast as possible.
  bool pace_to_wall_clock = false;
  /// Requests an early end with a safe stop.
  std::stop_token stop;
};

/// Places the simulated plant at the trajectory's first sample (encoder reading q_des(0)).
void place_at_start(SimulatedRobot& robot, const Trajectory& traj);

class ClosedLoop {
 public:
  /// Keeps a copy of the trajectory; allocates the log for its samples.
  ClosedLoop(const RobotParams& model, Trajectory traj);

  /// Runs `controller` (lent, not owned) on the plant from x_des(0). Allocation-free.
  RunSummary run(Controller& controller, SimulatedRobot& robot, const LoopOptions& options = {});

  /// The rows of the last run (as many as it ran).
  std::span<const RunLogRow> log() const { return {log_.data(), steps_}; }

 private:
  const Trajectory& traj() const { return program_.segments.front().trajectory; }

  RobotParams model_;
  RunProgram program_;  // one segment owning the trajectory; the controller is lent per run
  std::vector<RunLogRow> log_;
  std::size_t steps_ = 0;
  RunMetrics metrics_;
};

/// The summary of a finished program: the metrics, plus how it ended.
RunSummary finish_summary(const RunMetrics& metrics, LoopStatus status, const char* reason);

}  // namespace armop::control
