#include "armop/control/loop.hpp"

#include <time.h>

#include <algorithm>
#include <cerrno>
#include <cmath>

#include "armop/control/qp_solver.hpp"
#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"

namespace armop::control {

const char* to_string(LoopStatus s) {
  switch (s) {
    case LoopStatus::Running:
      return "running";
    case LoopStatus::Completed:
      return "completed";
    case LoopStatus::Stopped:
      return "stopped";
    case LoopStatus::Faulted:
      return "faulted";
  }
  return "?";
}

RunSegment RunSegment::owning(RunPhase phase, Trajectory traj, std::unique_ptr<Controller> c) {
  RunSegment s;
  s.phase = phase;
  s.trajectory = std::move(traj);
  s.controller = c.get();
  s.owned = std::move(c);
  return s;
}

RunSegment RunSegment::lending(RunPhase phase, Trajectory traj, Controller& c) {
  RunSegment s;
  s.phase = phase;
  s.trajectory = std::move(traj);
  s.controller = &c;
  return s;
}

std::size_t RunProgram::total_samples() const {
  std::size_t n = 0;
  for (const RunSegment& s : segments) n += s.trajectory.samples.size();
  return n;
}

LoopClock::LoopClock(double period) : period_(period) {
  if (!(period > 0.0))
    throw Error(ErrorKind::InvalidRequest, "period", "loop clock: expected a period > 0 s");
}

void LoopClock::set_period(double period) {
  if (!(period > 0.0))
    throw Error(ErrorKind::InvalidRequest, "period", "loop clock: expected a period > 0 s");
  period_ = period;
}

double SimulatedClock::wait_for_tick(std::uint64_t k) {
  // Advance tick by tick with the same period, so the plant integrates exactly the steps a
  // hand-written simulation loop would.
  for (; tick_ < k; ++tick_) advance_(plant_, period());
  return 0.0;
}

double SimulatedClock::now() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

WallClock::WallClock(double period) : LoopClock(period), start_(std::chrono::steady_clock::now()) {}

void WallClock::start() {
  start_ = std::chrono::steady_clock::now();
  advanced_ = 0.0;
}

double WallClock::wait_for_tick(std::uint64_t k) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point due =
      start_ + std::chrono::duration_cast<Clock::duration>(
                   std::chrono::duration<double>(static_cast<double>(k) * period()));
  // An absolute wake-up on CLOCK_MONOTONIC (steady_clock's clock in libstdc++), as cyclictest
  // sleeps: std::this_thread::sleep_until(steady) computes `due - now` and sleeps that long on
  // CLOCK_REALTIME, so any delay between the two (an interrupt, a VM pause) adds to the wake-up's
  // lateness. One syscall, no allocation; a signal's EINTR sleeps again to the same due time.
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(due.time_since_epoch());
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns.count() / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(ns.count() % 1'000'000'000);
  while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
  const Clock::time_point woke = Clock::now();
  if (plant_ != nullptr) {
    const double t = std::chrono::duration<double>(woke - start_).count();
    advance_(plant_, t - advanced_);
    advanced_ = t;
  }
  return std::max(0.0, std::chrono::duration<double>(woke - due).count());
}

double WallClock::now() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

LoopRunner::LoopRunner(const RobotParams& model, RobotBackend& robot, const GroundTruth* truth,
                       LoopClock& clock, SampleSink& sink)
    : model_(model), robot_(robot), truth_(truth), clock_(clock), sink_(sink) {}

void LoopRunner::begin(RunProgram& program) {
  for (RunSegment& s : program.segments) {
    s.controller->reset();
    s.controller->set_step_clock(&clock_);
  }
  program_ = program.segments.empty() ? nullptr : &program;
  segment_ = 0;
  segment_k_ = 0;
  run_k_ = 0;
  segment_started_ = false;
  stop_reason_ = "";
  stopping_ = false;
  missed_streak_ = 0;
  fallback_streak_ = 0;
  detected_tick_ = halt_tick_ = UINT64_MAX;
  phase_ = program_ != nullptr ? program.segments.front().phase : RunPhase::Trajectory;
}

namespace {
// Why a streak of controller fallbacks ended a run, from the last step's solver status.
const char* fallback_reason(QpStatus qp_status) {
  switch (qp_status) {
    case QpStatus::Infeasible:
      return "controller fallback streak: the QP was infeasible";
    case QpStatus::IterationLimit:
      return "controller fallback streak: the QP hit its iteration limit";
    case QpStatus::InvalidDimensions:
      return "controller fallback streak: the QP was rejected (invalid_dimensions)";
    case QpStatus::NonFiniteInput:
      return "controller fallback streak: the QP was rejected (non_finite_input)";
    case QpStatus::HessianNotSymmetric:
      return "controller fallback streak: the QP was rejected (hessian_not_symmetric)";
    case QpStatus::HessianNotPositiveDefinite:
      return "controller fallback streak: the QP was rejected (hessian_not_positive_definite)";
    case QpStatus::Solved:
      break;
  }
  return "controller fallback streak: the QP was rejected";
}
}  // namespace

LoopStatus LoopRunner::end_program(LoopStatus status, const char* reason, bool safe_stop) {
  const std::uint64_t now_tick = tick_ > 0 ? tick_ - 1 : 0;
  if (status != LoopStatus::Completed && detected_tick_ == UINT64_MAX) detected_tick_ = now_tick;
  if (safe_stop) {
    robot_.safe_stop();
    halt_tick_ = now_tick;
  }
  stop_reason_ = reason;
  // A backend that can name its fault (after its stop sequence read why) says it better.
  if (status == LoopStatus::Faulted && robot_.fault_reason()[0] != '\0') {
    stop_reason_ = robot_.fault_reason();
  }
  release_program();
  return status;
}

void LoopRunner::release_program() {
  // The controllers outlive the run (a caller may step or reuse them): none keeps the clock.
  if (program_ != nullptr) {
    for (RunSegment& s : program_->segments) s.controller->set_step_clock(nullptr);
  }
  program_ = nullptr;
  stopping_ = false;
}

LoopRunner::~LoopRunner() { release_program(); }

LoopStatus LoopRunner::begin_stop(LoopStatus status, const char* reason) {
  if (status != LoopStatus::Completed) detected_tick_ = tick_ > 0 ? tick_ - 1 : 0;
  if (!(policy_.duration > 0.0)) {
    return end_program(status, reason, status != LoopStatus::Completed || policy_.stop_at_end);
  }
  stopping_ = true;
  stop_status_ = status;
  stop_reason_ = reason;
  stop_u0_ = u_;
  stop_ticks_ = std::max(1, static_cast<int>(std::ceil(policy_.duration / clock_.period() - 1e-9)));
  stop_k_ = 0;
  return LoopStatus::Running;
}

LoopStatus LoopRunner::stop_tick(bool read_ok) {
  if (!read_ok) return end_program(LoopStatus::Faulted, "robot fault while reading the state", true);
  ++stop_k_;
  Vec2 u = Vec2::Zero();
  if (policy_.mode == SafeStopPolicy::Mode::Hold) {
    u = inverse_dynamics(model_, meas_.q, Vec2::Zero(), Vec2::Zero());
  } else {
    u = stop_u0_ * std::max(0.0, 1.0 - static_cast<double>(stop_k_) / stop_ticks_);
  }
  if (robot_.apply_currents(u) != RobotStatus::Ok) {
    return end_program(LoopStatus::Faulted, "robot fault while applying currents", true);
  }
  u_ = u;
  if (stop_k_ >= stop_ticks_) return end_program(stop_status_, stop_reason_, true);
  return LoopStatus::Running;
}

LoopStatus LoopRunner::tick(Controller* idle, const std::stop_token& stop) {
  if (!started_) {
    clock_.start();
    started_ = true;
  }
  if (program_ != nullptr && !stopping_ && stop.stop_requested()) {
    const LoopStatus s = begin_stop(LoopStatus::Stopped, "stopped by request");
    if (s != LoopStatus::Running) return s;
  }
  const double lateness = clock_.wait_for_tick(tick_);
  const double t_woke = clock_.now();
  ++tick_;
  ++timing_.ticks;
  timing_.last_lateness = lateness;
  timing_.max_lateness = std::max(timing_.max_lateness, lateness);

  // Read into a fresh state: a backend that fills a field only sometimes (a camera's age) must
  // not hand the next run an earlier run's value, and a failed read keeps the last good one.
  JointState fresh;
  const bool read_ok = robot_.read_state(fresh) == RobotStatus::Ok;
  if (read_ok) meas_ = fresh;
  const double t_read = clock_.now();
  if (program_ == nullptr) {
    if (read_ok && idle != nullptr) {
      ControlTick tick;
      if (idle->step(meas_, tick) == StepStatus::Ok &&
          robot_.apply_currents(tick.u) == RobotStatus::Ok) {
        u_ = tick.u;
      }
    }
    return LoopStatus::Running;
  }
  if (stopping_) return stop_tick(read_ok);
  if (!read_ok)
    return end_program(LoopStatus::Faulted, "robot fault while reading the state", true);
  if (policy_.joint_limit_margin >= 0.0) {
    // Where the arm is when the input computed now has acted for a period: a camera frame
    // describes the arm meas_.age ago already (encoders: 0), and it moved on meanwhile.
    const Vec2 ahead = meas_.q + meas_.qd * (meas_.age + clock_.period());
    const Vec2 lo = model_.q_min.array() + policy_.joint_limit_margin;
    const Vec2 hi = model_.q_max.array() - policy_.joint_limit_margin;
    if ((ahead.array() < lo.array()).any() || (ahead.array() > hi.array()).any()) {
      return begin_stop(LoopStatus::Stopped, "a joint limit is about to be crossed");
    }
  }

  RunSegment& seg = program_->segments[segment_];
  if (!segment_started_) {
    // The segment starts when its first input acts: now (a camera frame is meas_.age old).
    segment_t0_ = meas_.t + meas_.age;
    segment_started_ = true;
    phase_ = seg.phase;
  }
  const std::vector<TrajectorySample>& samples = seg.trajectory.samples;
  JointState meas = meas_;
  meas.t -= segment_t0_;  // on the segment's trajectory time axis
  ControlTick tick;
  const StepStatus status = seg.controller->step(meas, tick);
  const double t_stepped = clock_.now();
  const TrajectorySample& s =
      samples[sample_index(meas.t + meas.age, seg.trajectory.dt, samples.size())];

  RunLogRow row;
  row.t = s.t;
  if (seg.phase == RunPhase::Approach) {
    // Approach samples lead up to the trajectory's t = 0 (the next segment's first sample).
    row.t = s.t - seg.trajectory.duration() - seg.trajectory.dt;
  }
  row.q_des = s.q;
  row.qd_des = s.qd;
  row.q = meas_.q;
  row.qd = meas_.qd;
  row.u = tick.u;
  row.u_ff = s.u_ff;
  row.q_true = truth_ != nullptr ? truth_->true_angles() : meas_.q;
  const Vec2 r_des = end_effector(model_, s.q);
  row.e_ee = (end_effector(model_, meas_.q) - r_des).norm();
  row.e_ee_true = truth_ != nullptr ? (end_effector(model_, row.q_true) - r_des).norm() : row.e_ee;
  row.iterations = tick.iterations;
  row.solve_time = t_stepped - t_read;
  row.status = status;
  row.constrained = tick.constrained;
  row.solved_qp = tick.solved_qp;
  row.qp_status = tick.qp_status;
  row.phase = seg.phase;
  row.k = run_k_;
  row.lateness = lateness;
  row.t_estimate = tick.t_estimate;
  row.t_build = tick.t_build;
  row.t_solve = tick.t_solve;
  row.has_disturbance = tick.has_disturbance;
  row.disturbance = tick.disturbance;
  timing_.last_step_time = row.solve_time;
  timing_.max_step_time = std::max(timing_.max_step_time, row.solve_time);

  LoopStatus result = LoopStatus::Running;
  const char* reason = nullptr;
  bool fault = false;
  fallback_streak_ = status == StepStatus::Fallback ? fallback_streak_ + 1 : 0;
  if (status == StepStatus::Error) {
    reason = "controller error (non-finite state or input)";
    fault = true;
  } else if (robot_.apply_currents(tick.u) != RobotStatus::Ok) {
    reason = "robot fault while applying currents";
    fault = true;
  } else {
    u_ = tick.u;
  }
  const double t_done = clock_.now();
  row.t_io = (t_read - t_woke) + (t_done - t_stepped);
  // Missed: the sample's work ended after the next tick was due.
  if (lateness + (t_done - t_woke) > clock_.period()) {
    ++timing_.missed_deadlines;
    ++missed_streak_;
  } else {
    missed_streak_ = 0;
  }
  if (!sink_.on_sample(row)) ++timing_.dropped_samples;
  ++run_k_;
  if (fault) return end_program(LoopStatus::Faulted, reason, true);
  if (policy_.max_missed_deadlines > 0 && missed_streak_ >= policy_.max_missed_deadlines) {
    return begin_stop(LoopStatus::Stopped, "deadline-miss streak: the loop fell behind its period");
  }
  if (policy_.max_fallbacks > 0 && fallback_streak_ >= policy_.max_fallbacks) {
    return begin_stop(LoopStatus::Stopped, fallback_reason(tick.qp_status));
  }

  ++segment_k_;
  if (segment_k_ >= samples.size()) {
    ++segment_;
    segment_k_ = 0;
    segment_started_ = false;
    if (segment_ >= program_->segments.size()) {
      result = policy_.stop_at_end ? begin_stop(LoopStatus::Completed, "")
                                   : end_program(LoopStatus::Completed, "", false);
    } else {
      phase_ = program_->segments[segment_].phase;
    }
  }
  return result;
}

void LoopRunner::retime(double period) {
  clock_.set_period(period);
  started_ = false;
  tick_ = 0;
}

LoopStatus LoopRunner::run(RunProgram& program, const std::stop_token& stop) {
  begin(program);
  LoopStatus status = LoopStatus::Running;
  while (status == LoopStatus::Running && program_ != nullptr) status = tick(nullptr, stop);
  return status;
}

}  // namespace armop::control
