#include "armop/control/loop.hpp"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <time.h>

#include <memory>

#include "alloc_guard.hpp"
#include "armop/control/baselines.hpp"
#include "armop/control/closed_loop.hpp"
#include "armop/control/estimator.hpp"
#include "armop/control/linearization.hpp"
#include "armop/control/simulated_robot.hpp"
#include "test_trajectories.hpp"

namespace armop::control {
namespace {

// Keeps every row it is given (sized once).
class Rows final : public SampleSink {
 public:
  explicit Rows(std::size_t n) { rows.reserve(n); }
  bool on_sample(const RunLogRow& row) override {
    if (rows.size() == rows.capacity()) return false;
    rows.push_back(row);
    return true;
  }
  std::vector<RunLogRow> rows;
};

// A backend that works like the simulated plant until a chosen read, then reports a fault.
class FailingRobot final : public RobotBackend {
 public:
  FailingRobot(SimulatedRobot& plant, int fail_at_read) : plant_(plant), fail_at_(fail_at_read) {}
  RobotStatus read_state(JointState& out) override {
    return ++reads_ >= fail_at_ ? RobotStatus::Fault : plant_.read_state(out);
  }
  RobotStatus apply_currents(const Vec2& u) override { return plant_.apply_currents(u); }
  void safe_stop() override {
    ++safe_stops;
    plant_.safe_stop();
  }
  RobotStatus release() override { return plant_.release(); }
  int safe_stops = 0;

 private:
  SimulatedRobot& plant_;
  int fail_at_;
  int reads_ = 0;
};

// An approach and a trajectory segment, each with its PID, on the simulated plant placed at the
// approach's start; runner() drives it (or another backend in front of the same plant).
struct Fixture {
  RobotParams p;
  Trajectory approach = test::quintic_move(p, Vec2(-2.0, 0.3), Vec2(-2.2, 0.4), 1.0, 0.02);
  Trajectory main = test::quintic_move(p, Vec2(-2.2, 0.4), Vec2(-1.2, -0.6), 2.0, 0.02);
  SimulatedRobot robot{p, PlantConfig{}};
  RunProgram prog = program();
  Rows sink{prog.total_samples()};
  SimulatedClock clock{robot, 0.02};

  Fixture() { place_at_start(robot, approach); }
  LoopRunner runner(RobotBackend* backend = nullptr) {
    return LoopRunner(p, backend != nullptr ? *backend : robot, &robot, clock, sink);
  }

 private:
  RunProgram program() const {
    RunProgram prog;
    prog.segments.push_back(RunSegment::owning(
        RunPhase::Approach, approach, std::make_unique<PidController>(p, approach, PidConfig{})));
    prog.segments.push_back(RunSegment::owning(
        RunPhase::Trajectory, main, std::make_unique<PidController>(p, main, PidConfig{})));
    return prog;
  }
};

TEST(LoopRunner, RunsTheApproachThenTheTrajectoryAndNumbersEverySample) {
  Fixture f;
  LoopRunner runner = f.runner();
  EXPECT_EQ(runner.run(f.prog), LoopStatus::Completed);
  const std::vector<RunLogRow>& rows = f.sink.rows;
  const std::size_t na = f.approach.samples.size(), nm = f.main.samples.size();
  ASSERT_EQ(rows.size(), na + nm);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const RunLogRow& r = rows[i];
    EXPECT_EQ(r.k, i);
    if (i < na) {
      EXPECT_EQ(r.phase, RunPhase::Approach);
      EXPECT_EQ(r.q_des, f.approach.samples[i].q);
      // Approach samples lead up to the trajectory's t = 0, one period apart.
      EXPECT_NEAR(r.t, -static_cast<double>(na - i) * 0.02, 1e-9);
    } else {
      EXPECT_EQ(r.phase, RunPhase::Trajectory);
      EXPECT_EQ(r.q_des, f.main.samples[i - na].q);
      EXPECT_DOUBLE_EQ(r.t, f.main.samples[i - na].t);
    }
  }
  // The approach hands over where the trajectory starts: no jump at the handover, and the PID's
  // usual tracking error (tens of mm on the mismatched plant) throughout.
  double max_e = 0.0;
  for (const RunLogRow& r : rows) max_e = std::max(max_e, r.e_ee);
  EXPECT_LT(max_e, 0.05);
  EXPECT_LT(rows[na].e_ee, 0.01);
  EXPECT_FALSE(f.robot.braked());
}

TEST(LoopRunner, ABackendFaultEndsTheRunWithOneSafeStopAndKeepsTheRowsBeforeIt) {
  Fixture f;
  FailingRobot failing(f.robot, 31);
  LoopRunner runner = f.runner(&failing);
  EXPECT_EQ(runner.run(f.prog), LoopStatus::Faulted);
  EXPECT_STREQ(runner.stop_reason(), "robot fault while reading the state");
  EXPECT_EQ(f.sink.rows.size(), 30u);
  EXPECT_EQ(failing.safe_stops, 1);
  EXPECT_TRUE(f.robot.braked());
  EXPECT_FALSE(runner.active());
}

TEST(LoopRunner, IdleTicksHoldThePoseWithoutRecordingSamples) {
  Fixture f;
  Vec4 x0;
  x0 << Vec2(-1.0, -0.8), Vec2::Zero();
  f.robot.reset(x0);
  LoopRunner runner = f.runner();
  HoldController hold(f.p, PidConfig{}, 0.02);
  hold.set_target(Vec2(-1.0, -0.8));
  for (int i = 0; i < 250; ++i) ASSERT_EQ(runner.tick(&hold, {}), LoopStatus::Running);
  EXPECT_TRUE(f.sink.rows.empty());
  // 5 s against gravity and the plant's mismatch: held within a few mrad (stiction keeps the
  // last of the error), where without the hold the arm falls away.
  EXPECT_LT((f.robot.true_angles() - Vec2(-1.0, -0.8)).norm(), 1e-2);
  EXPECT_EQ(runner.timing().ticks, 250u);
  f.robot.reset(x0);
  for (int i = 0; i < 50; ++i) ASSERT_EQ(runner.tick(nullptr, {}), LoopStatus::Running);
  EXPECT_GT((f.robot.true_angles() - Vec2(-1.0, -0.8)).norm(), 0.1);
}

TEST(LoopRunner, AStopRequestEndsTheProgramWithASafeStopBeforeTheNextSample) {
  Fixture f;
  LoopRunner runner = f.runner();
  std::stop_source stop;
  runner.begin(f.prog);
  for (int i = 0; i < 10; ++i)
    ASSERT_EQ(runner.tick(nullptr, stop.get_token()), LoopStatus::Running);
  stop.request_stop();
  EXPECT_EQ(runner.tick(nullptr, stop.get_token()), LoopStatus::Stopped);
  EXPECT_EQ(f.sink.rows.size(), 10u);
  EXPECT_TRUE(f.robot.braked());
}

// Hands the loop a chosen measurement (position, velocity, age); currents go to the plant.
class StaleRobot final : public RobotBackend {
 public:
  explicit StaleRobot(SimulatedRobot& plant) : plant_(plant) {}
  RobotStatus read_state(JointState& out) override {
    out = meas;
    return RobotStatus::Ok;
  }
  RobotStatus apply_currents(const Vec2& u) override { return plant_.apply_currents(u); }
  void safe_stop() override { plant_.safe_stop(); }
  RobotStatus release() override { return plant_.release(); }
  JointState meas;

 private:
  SimulatedRobot& plant_;
};

// The guard looks where the arm is when the next input has acted for a period: a measurement
// `age` old (a camera frame) is extrapolated over age + dt, not dt. Closed form: 1 deg margin,
// the arm 3 deg inside it moving at 1 rad/s towards the limit: dt = 20 ms moves it 1.15 deg,
// 20 ms + 50 ms of age 4.0 deg (past the margin).
TEST(LoopRunner, TheJointLimitGuardExtrapolatesOverTheMeasurementsAgeClosedForm) {
  constexpr double kDeg = M_PI / 180.0;
  for (const double age : {0.0, 0.05}) {
    SCOPED_TRACE(age);
    Fixture f;
    StaleRobot stale(f.robot);
    stale.meas.q = Vec2(0.0, f.p.q_max[1] - 1.0 * kDeg - 3.0 * kDeg);
    stale.meas.qd = Vec2(0.0, 1.0);
    stale.meas.age = age;
    LoopRunner runner = f.runner(&stale);
    SafeStopPolicy policy;
    policy.joint_limit_margin = 1.0 * kDeg;
    runner.set_safe_stop(policy);
    runner.begin(f.prog);
    const LoopStatus s = runner.tick(nullptr, {});
    if (age == 0.0) {
      EXPECT_EQ(s, LoopStatus::Running) << runner.stop_reason();
    } else {
      EXPECT_EQ(s, LoopStatus::Stopped);
      EXPECT_STREQ(runner.stop_reason(), "a joint limit is about to be crossed");
      EXPECT_TRUE(f.robot.braked());
    }
  }
}

TEST(LoopRunner, RunningAProgramAllocatesNothing) {
  Fixture f;
  LoopRunner runner = f.runner();
  HoldController hold(f.p, PidConfig{}, 0.02);
  test::AllocationCounter counter;
  EXPECT_EQ(runner.run(f.prog), LoopStatus::Completed);
  hold.set_target(runner.last_measurement().q);
  for (int i = 0; i < 100; ++i) (void)runner.tick(&hold, {});
  EXPECT_EQ(counter.allocations(), 0u);
}

// A controller that reports what its lent clock says (0: no clock lent).
class ClockProbe final : public Controller {
 public:
  const char* name() const override { return "clock probe"; }
  void reset() override {}
  StepStatus step(const JointState&, ControlTick& out) override {
    out.u.setZero();
    out.t_estimate = clock_now();
    return StepStatus::Ok;
  }
};

// armop-bench's MPC step segfaulted: the runner lent its clock to the controllers and never took
// it back, so a step after the run called through a clock that no longer existed.
TEST(LoopRunner, AControllerSteppedAfterItsRunEndedHasNoClockOfTheRun) {
  Fixture f;
  ClockProbe probe;
  RunProgram prog;
  prog.segments.push_back(RunSegment::lending(RunPhase::Trajectory, f.main, probe));
  {
    auto clock = std::make_unique<SimulatedClock>(f.robot, 0.02);  // freed after the run
    Rows sink(prog.total_samples());
    LoopRunner runner(f.p, f.robot, &f.robot, *clock, sink);
    ASSERT_EQ(runner.run(prog), LoopStatus::Completed);
    EXPECT_GT(sink.rows.back().t_estimate, 0.0);  // lent during the run
  }
  ControlTick tick;
  ASSERT_EQ(probe.step(JointState{}, tick), StepStatus::Ok);
  EXPECT_EQ(tick.t_estimate, 0.0);
  // A runner that ends with the program still active (a stop between ticks) lets it go too.
  {
    auto clock = std::make_unique<SimulatedClock>(f.robot, 0.02);
    Rows sink(prog.total_samples());
    LoopRunner runner(f.p, f.robot, &f.robot, *clock, sink);
    runner.begin(prog);
    ASSERT_EQ(runner.tick(nullptr, {}), LoopStatus::Running);
  }
  ASSERT_EQ(probe.step(JointState{}, tick), StepStatus::Ok);
  EXPECT_EQ(tick.t_estimate, 0.0);
}

// A backend reading either like a camera (a frame 60 ms old) or like an encoder that fills only
// the time and the angles (as the simulated plant and the PowerCube driver did).
class AgeSwitch final : public RobotBackend {
 public:
  explicit AgeSwitch(SimulatedRobot& plant) : plant_(plant) {}
  bool camera = false;
  RobotStatus read_state(JointState& out) override {
    JointState s;
    const RobotStatus st = plant_.read_state(s);
    out.t = s.t;
    out.q = s.q;
    out.qd = s.qd;
    if (camera) out.age = 0.06;
    return st;
  }
  RobotStatus apply_currents(const Vec2& u) override { return plant_.apply_currents(u); }
  void safe_stop() override { plant_.safe_stop(); }
  RobotStatus release() override { return plant_.release(); }

 private:
  SimulatedRobot& plant_;
};

// The browser found it: after a vision run on armop serve, every encoder run went unstable. The
// runner kept the camera frame's age in its measurement, and encoder readings never wrote it.
TEST(LoopRunner, AReadingWithoutAnAgeCarriesNoneOverFromAnEarlierCameraRun) {
  // The same two runs on one runner each, the first through the camera or not.
  auto second_run = [](Fixture& f, bool camera_first) {
    AgeSwitch backend(f.robot);
    LoopRunner runner = f.runner(&backend);
    backend.camera = camera_first;
    EXPECT_EQ(runner.run(f.prog), LoopStatus::Completed);
    EXPECT_EQ(runner.last_measurement().age, camera_first ? 0.06 : 0.0);
    backend.camera = false;
    place_at_start(f.robot, f.approach);
    f.sink.rows.clear();
    EXPECT_EQ(runner.run(f.prog), LoopStatus::Completed);
    EXPECT_EQ(runner.last_measurement().age, 0.0);
  };
  Fixture fresh, used;
  second_run(fresh, false);
  second_run(used, true);
  ASSERT_EQ(used.sink.rows.size(), fresh.sink.rows.size());
  for (std::size_t i = 0; i < used.sink.rows.size(); ++i) {
    ASSERT_EQ(used.sink.rows[i].u, fresh.sink.rows[i].u) << "sample " << i;
    ASSERT_EQ(used.sink.rows[i].q, fresh.sink.rows[i].q) << "sample " << i;
  }
}

// The wall clock wakes at absolute due times: the ticks' lateness is measured, never negative, and
// the plant attached to it has been integrated up to the last wake-up.
TEST(WallClock, WakesAtAbsoluteDueTimesAndIntegratesThePlantToThem) {
  Fixture f;
  f.robot.reset(Vec4(-1.0, -0.8, 0.0, 0.0), 0.0);
  WallClock clock(f.robot, 0.005);
  clock.start();
  double last = 0.0;
  for (std::uint64_t k = 0; k < 20; ++k) {
    const double late = clock.wait_for_tick(k);
    EXPECT_GE(late, 0.0);
    const double now = clock.now();
    EXPECT_GE(now, static_cast<double>(k) * 0.005);
    last = now;
  }
  EXPECT_GE(f.robot.time(), 19 * 0.005 - 1e-9);
  EXPECT_LE(f.robot.time(), last + 1e-9);
}

// The wake-ups are absolute on CLOCK_MONOTONIC: read on that clock directly (before start(), so
// earlier than the clock's own tick 0), no wake-up comes before its due time.
TEST(WallClock, WakesNoEarlierThanItsDueTimeOnClockMonotonic) {
  WallClock clock(0.002);
  timespec t0{};
  ASSERT_EQ(::clock_gettime(CLOCK_MONOTONIC, &t0), 0);
  clock.start();
  for (std::uint64_t k = 0; k < 25; ++k) {
    (void)clock.wait_for_tick(k);
    timespec t{};
    ASSERT_EQ(::clock_gettime(CLOCK_MONOTONIC, &t), 0);
    const double since = static_cast<double>(t.tv_sec - t0.tv_sec) +
                         1e-9 * static_cast<double>(t.tv_nsec - t0.tv_nsec);
    EXPECT_GE(since, static_cast<double>(k) * 0.002) << "tick " << k;
  }
}

// The loop blocks on nothing but its clock's wait, at most once per tick: the thread's voluntary
// context switches (getrusage RUSAGE_THREAD: sleeps, futex waits, blocking I/O, faults waiting on
// a lock) over a run of live ticks are at most the number of ticks.
TEST(LoopRunner, ALiveRunBlocksAtMostOncePerTickInTheClocksWait) {
  Fixture f;
  WallClock clock(f.robot, 0.002);
  LoopRunner runner(f.p, f.robot, &f.robot, clock, f.sink);
  runner.begin(f.prog);
  const std::stop_token none;
  (void)runner.tick(nullptr, none);  // tick 0 starts the clock (first touches, too)
  rusage before{};
  ASSERT_EQ(::getrusage(RUSAGE_THREAD, &before), 0);
  constexpr int kTicks = 100;
  for (int i = 0; i < kTicks; ++i) ASSERT_EQ(runner.tick(nullptr, none), LoopStatus::Running);
  rusage after{};
  ASSERT_EQ(::getrusage(RUSAGE_THREAD, &after), 0);
  EXPECT_LE(after.ru_nvcsw - before.ru_nvcsw, kTicks);
  EXPECT_EQ(runner.timing().ticks, static_cast<std::uint64_t>(kTicks + 1));
}

TEST(SampleIndex, RoundsToTheNearestSampleAndClamps) {
  EXPECT_EQ(sample_index(-0.5, 0.02, 10), 0u);
  EXPECT_EQ(sample_index(0.0, 0.02, 10), 0u);
  EXPECT_EQ(sample_index(0.0299, 0.02, 10), 1u);
  EXPECT_EQ(sample_index(0.0301, 0.02, 10), 2u);
  EXPECT_EQ(sample_index(5 * 0.02 + 1e-13, 0.02, 10), 5u);
  EXPECT_EQ(sample_index(5 * 0.02 - 1e-13, 0.02, 10), 5u);
  EXPECT_EQ(sample_index(100.0, 0.02, 10), 9u);
}

// Second method: one prediction over two periods integrates the same mean as two predictions of
// one period each (same RK4 substeps), since the mean does not depend on the covariance.
TEST(StateEstimator, PredictionOverTwoPeriodsEqualsTwoOnePeriodPredictionsInTheMean) {
  const RobotParams p;
  const Trajectory traj = test::quintic_move(p, Vec2(-2.0, 0.3), Vec2(-2.2, 0.4), 1.0, 0.02);
  const LtvModel ltv(p, traj);
  EstimatorConfig cfg;
  cfg.max_substep = 5e-3;
  StateEstimator once(p, 0.02, cfg), twice(p, 0.02, cfg);
  const Vec4 x0(-2.0, 0.3, 0.1, -0.2);
  once.reset(x0);
  twice.reset(x0);
  const Vec2 u(0.4, -0.3);
  once.predict(u, ltv.at(0).A_d, ltv.at(0).B_d, 0.04);
  twice.predict(u, ltv.at(0).A_d, ltv.at(0).B_d, 0.02);
  twice.predict(u, ltv.at(0).A_d, ltv.at(0).B_d, 0.02);
  EXPECT_LT((once.state() - twice.state()).norm(), 1e-12);
  // A stamp that repeats (no time passed) leaves the estimate alone.
  const Vec4 before = once.state();
  once.predict(u, ltv.at(0).A_d, ltv.at(0).B_d, 0.0);
  EXPECT_EQ(once.state(), before);
}

}  // namespace
}  // namespace armop::control
