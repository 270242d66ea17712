#include "armop/control/closed_loop.hpp"

#include "armop/model/error.hpp"

namespace armop::control {
namespace {

// Keeps every row in storage sized before the run.
class VectorSink final : public SampleSink {
 public:
  VectorSink(std::vector<RunLogRow>& rows, std::size_t& count, RunMetrics& metrics)
      : rows_(rows), count_(count), metrics_(metrics) {}
  bool on_sample(const RunLogRow& row) override {
    if (count_ >= rows_.size()) return false;
    rows_[count_++] = row;
    metrics_.add(row);
    return true;
  }

 private:
  std::vector<RunLogRow>& rows_;
  std::size_t& count_;
  RunMetrics& metrics_;
};

}  // namespace

void place_at_start(SimulatedRobot& robot, const Trajectory& traj) {
  const TrajectorySample& first = traj.samples.front();
  Vec4 x0;
  x0 << first.q, first.qd;
  // True angle = reading + offset.
  x0.head<2>() += robot.config().joint_offsets;
  robot.reset(x0, first.t);
}

RunSummary finish_summary(const RunMetrics& metrics, LoopStatus status, const char* reason) {
  RunSummary s = metrics.summary();
  s.completed = status == LoopStatus::Completed;
  s.faulted = status == LoopStatus::Faulted;
  if (!s.completed && reason != nullptr) s.stop_reason = reason;
  return s;
}

ClosedLoop::ClosedLoop(const RobotParams& model, Trajectory traj)
    : model_(model), log_(traj.samples.size()), metrics_(traj.samples.size()) {
  if (traj.samples.size() < 2)
    throw Error(ErrorKind::InvalidInput, "samples", "closed loop: trajectory too short");
  if (!(traj.dt > 0.0))
    throw Error(ErrorKind::InvalidInput, "dt", "closed loop: trajectory period must be > 0");
  RunSegment seg;
  seg.trajectory = std::move(traj);
  program_.segments.push_back(std::move(seg));
}

RunSummary ClosedLoop::run(Controller& controller, SimulatedRobot& robot,
                           const LoopOptions& options) {
  place_at_start(robot, traj());
  steps_ = 0;
  metrics_.reset();
  program_.segments.front().controller = &controller;
  VectorSink sink(log_, steps_, metrics_);
  auto run_with = [&](LoopClock& clock) {
    LoopRunner runner(model_, robot, &robot, clock, sink);
    const LoopStatus status = runner.run(program_, options.stop);
    return finish_summary(metrics_, status, runner.stop_reason());
  };
  if (options.pace_to_wall_clock) {
    WallClock clock(robot, traj().dt);
    return run_with(clock);
  }
  SimulatedClock clock(robot, traj().dt);
  return run_with(clock);
}

}  // namespace armop::control
