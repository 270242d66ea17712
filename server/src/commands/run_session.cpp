#include "armop/server/run_session.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "armop/hardware/backend.hpp"
#include "armop/hardware/emulator.hpp"
#include "armop/hardware/virtual_bus.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/control/closed_loop.hpp"
#include "armop/control/watchdog.hpp"
#include "armop/planner/trajectory_planner.hpp"
#include "armop/server/vision_feedback.hpp"

namespace armop {

bool needs_approach(const RobotParams& model, const Vec2& q_now, const Trajectory& traj) {
  const Vec2 q_start = traj.samples.front().q;
  if ((q_now - q_start).cwiseAbs().maxCoeff() <= kAtStartTolerance) return false;
  if (!within_joint_limits(model, q_now)) {
    throw Error(ErrorKind::Conflict, "",
                "the arm is outside its joint limits; it cannot approach the start of the "
                "trajectory");
  }
  return true;
}

void place_for_feedback(control::SimulatedRobot& robot, const Trajectory& traj,
                        control::FeedbackMode feedback) {
  if (feedback == control::FeedbackMode::Encoder) {
    control::place_at_start(robot, traj);
  } else {
    robot.reset(traj.state(0), traj.samples.front().t);
  }
}

std::string prepare_realtime_thread(bool lock_memory) {
  ::prctl(PR_SET_TIMERSLACK, 1000UL, 0UL, 0UL, 0UL);
  sched_param param{};
  param.sched_priority = 40;
  const int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  std::string note =
      err == 0 ? "SCHED_FIFO priority 40"
               : std::string("normal scheduling (SCHED_FIFO refused: ") + std::strerror(err) + ")";
  if (lock_memory) {
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      note += ", memory locked";
    } else {
      note += std::string(", memory not locked (mlockall: ") + std::strerror(errno) + ")";
    }
  }
  return note;
}

control::SafeStopPolicy session_policy(const Scene& scene, LoopKind kind) {
  control::SafeStopPolicy p = scene.safe_stop.policy;
  switch (kind) {
    case LoopKind::Simulation:
      p.stop_at_end = false;
      [[fallthrough]];
    case LoopKind::VirtualRun:
      // The simulated plant waits for the loop: a step that takes long is no missed deadline,
      // and a slow host must not change a simulation's result.
      p.max_missed_deadlines = 0;
      break;
    case LoopKind::Live:
      break;
    case LoopKind::Server:
      p.stop_at_end = false;  // server.idle (hold or brake) follows a completed trajectory
      break;
  }
  return p;
}

RunSession::RunSession(const Scene& scene, const Trajectory& planned,
                       const ControllerChoice& choice, const Vec2& q_now,
                       const SessionCamera& camera) {
  validate_controller_choice(choice, choice.controller.value_or(scene.control.controller));
  feedback_ = feedback_mode(choice, /*camera=*/true);
  if (feedback_ != control::FeedbackMode::Encoder && camera.plant == nullptr) {
    throw Error(ErrorKind::InvalidRequest, "feedback", camera.unavailable);
  }
  Trajectory traj = trajectory_for_run(scene, planned, choice);
  BuiltController main = make_controller(scene, traj, choice);
  description_ = std::move(main.description);
  warnings_ = std::move(main.warnings);
  mpc_ = main.mpc;
  if (needs_approach(scene.robot, q_now, traj)) {
    // The approach is planned at the run's period and controlled as the trajectory is.
    planner::TimingOptions timing;
    timing.dt = traj.dt;
    planner::PlannedTrajectory approach =
        planner::plan_joint_waypoints(scene.robot, {q_now, traj.samples.front().q}, timing);
    BuiltController c = make_controller(scene, approach.trajectory, choice);
    program_.segments.push_back(control::RunSegment::owning(
        control::RunPhase::Approach, std::move(approach.trajectory), std::move(c.controller)));
  }
  const double dt = traj.dt;
  program_.segments.push_back(control::RunSegment::owning(
      control::RunPhase::Trajectory, std::move(traj), std::move(main.controller)));
  if (feedback_ != control::FeedbackMode::Encoder) {
    // Built here, off the loop: the camera's images and rings are allocated now.
    VisionFeedback v = make_vision_feedback(scene, *camera.plant, feedback_, dt,
                                            camera.camera_thread, camera.encoders);
    emulator_ = camera.emulator;
    bus_ = camera.bus;
    camera_ = std::move(v.camera);
    vision_ = std::move(v.backend);
    camera_description_ = std::move(v.description);
  }
}

// The decorator (and its camera thread) goes before the camera it shoots with.
RunSession::~RunSession() {
  detach();
  vision_.reset();
}

void RunSession::attach() {
  if (!vision_) return;
  if (emulator_ != nullptr) {
    bus_->locked([&] { emulator_->set_integrator(vision_.get()); });
  }
  attached_ = true;
  // The camera's frame clock starts at the plant's time now, on the plant's thread (this one).
  vision_->restart();
}

void RunSession::detach() {
  if (!attached_) return;
  if (emulator_ != nullptr) {
    bus_->locked([&] { emulator_->set_integrator(nullptr); });
  }
  attached_ = false;
}

control::LoopStatus RunSession::run(control::LoopRunner& runner, const std::stop_token& stop,
                                    control::LoopWatchdog* watchdog) {
  attach();
  if (watchdog != nullptr) watchdog->arm();
  const control::LoopStatus status = runner.run(program_, stop);
  if (watchdog != nullptr) watchdog->disarm();
  detach();
  return status;
}

bool RingSink::on_sample(const control::RunLogRow& row) {
  if (watchdog_ != nullptr) watchdog_->kick();
  if (ring_.try_push(row)) return true;
  if (!wait_) return false;
  while (!ring_.try_push(row)) std::this_thread::yield();
  return true;
}

SampleRecorder::SampleRecorder(std::size_t capacity, bool wait_when_full, Consumer consume,
                               std::function<bool()> also)
    : ring_(capacity),
      sink_(ring_, wait_when_full),
      consume_(std::move(consume)),
      also_(std::move(also)),
      writer_([this] { writer_main(); }) {}

SampleRecorder::~SampleRecorder() { finish(); }

void SampleRecorder::finish() {
  done_.store(true, std::memory_order_release);
  if (writer_.joinable()) writer_.join();
}

void SampleRecorder::writer_main() {
  control::RunLogRow row;
  for (;;) {
    const bool finished = done_.load(std::memory_order_acquire);
    bool any = false;
    while (ring_.try_pop(row)) {
      consume_(row);
      last_e_.store(row.e_ee, std::memory_order_relaxed);
      count_.fetch_add(1, std::memory_order_release);
      any = true;
    }
    if (also_) any = also_() || any;
    if (finished && !any) break;
    // Simulated time waits for room in the ring: drain it promptly. A live loop never waits (its
    // ring holds seconds of samples), so the writer wakes ten times less, leaving the CPU to the
    // loop and to the processes beside it (an emulator over socketcand).
    if (!any) std::this_thread::sleep_for(std::chrono::microseconds(sink_.waits() ? 200 : 2000));
  }
}

}  // namespace armop
