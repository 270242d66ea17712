// The one run session every caller shares: the approach rule, the safe-stop variants, and that
// no run's state leaks into the next on the operator server's composition (the feedback switch,
// one clock, one runner for the loop's life), here on simulated time so that runs compare bit
// for bit.
#include "armop/server/run_session.hpp"

#include <gtest/gtest.h>

#include <optional>
#include <stop_token>

#include "armop/control/feedback_switch.hpp"
#include "armop/model/error.hpp"
#include "armop/planner/trajectory_planner.hpp"

namespace armop {
namespace {

Scene default_scene() { return load_scene(ARMOP_SOURCE_DIR "/scenes/powercube-2dof/scene.yaml"); }

Trajectory joint_move(const Scene& s, const Vec2& from, const Vec2& to) {
  planner::TimingOptions timing;
  timing.dt = s.control.dt;
  return planner::plan_joint_waypoints(s.robot, {from, to}, timing).trajectory;
}

TEST(RunSession, AnApproachComesFirstExactlyWhenAJointIsFurtherThanTheToleranceFromTheStart) {
  const Scene s = default_scene();
  const Trajectory t = joint_move(s, Vec2(0.4, -0.8), Vec2(0.1, -0.5));
  const Vec2 q0 = t.samples.front().q;
  EXPECT_FALSE(needs_approach(s.robot, q0, t));
  EXPECT_FALSE(needs_approach(s.robot, q0 + Vec2(0.0, 0.99 * kAtStartTolerance), t));
  EXPECT_TRUE(needs_approach(s.robot, q0 + Vec2(1.01 * kAtStartTolerance, 0.0), t));
  EXPECT_FALSE(RunSession(s, t, ControllerChoice{}, q0).approach());
  const RunSession away(s, t, ControllerChoice{}, q0 + Vec2(0.2, 0.1));
  ASSERT_TRUE(away.approach());
  // The approach ends where the trajectory starts and begins where the arm is.
  const control::RunProgram& p = const_cast<RunSession&>(away).program();
  EXPECT_LT((p.segments.front().trajectory.samples.front().q - (q0 + Vec2(0.2, 0.1))).norm(), 1e-9);
  EXPECT_LT((p.segments.front().trajectory.samples.back().q - q0).norm(), 1e-9);
  // Outside the joint limits there is no way to approach: a conflict, not a motion.
  const Vec2 outside(0.0, s.robot.q_max[1] + 0.05);
  try {
    RunSession(s, t, ControllerChoice{}, outside);
    FAIL() << "an arm outside its limits was given an approach";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Conflict);
  }
}

TEST(RunSession, CameraFeedbackWithoutASimulatedPlantIsRefusedNamingTheField) {
  const Scene s = default_scene();
  const Trajectory t = joint_move(s, Vec2(0.4, -0.8), Vec2(0.1, -0.5));
  ControllerChoice c;
  c.feedback = "vision";
  SessionCamera none;
  none.unavailable = "no camera here";
  try {
    RunSession(s, t, c, t.samples.front().q, none);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.field(), "feedback");
    EXPECT_NE(std::string(e.what()).find("no camera here"), std::string::npos);
  }
}

TEST(RunSession, SimulatedTimeHasNoDeadlinesAndTheServerHandsTheEndToItsIdlePolicy) {
  const Scene s = default_scene();
  const control::SafeStopPolicy live = session_policy(s, LoopKind::Live);
  EXPECT_EQ(live.max_missed_deadlines, s.safe_stop.policy.max_missed_deadlines);
  EXPECT_TRUE(live.stop_at_end);
  const control::SafeStopPolicy sim = session_policy(s, LoopKind::Simulation);
  EXPECT_EQ(sim.max_missed_deadlines, 0);
  EXPECT_EQ(sim.joint_limit_margin, s.safe_stop.policy.joint_limit_margin);
  EXPECT_EQ(sim.max_fallbacks, s.safe_stop.policy.max_fallbacks);
  EXPECT_EQ(sim.duration, s.safe_stop.policy.duration);
  EXPECT_FALSE(sim.stop_at_end);
  const control::SafeStopPolicy virtual_run = session_policy(s, LoopKind::VirtualRun);
  EXPECT_EQ(virtual_run.max_missed_deadlines, 0);
  EXPECT_TRUE(virtual_run.stop_at_end);
  EXPECT_FALSE(session_policy(s, LoopKind::Server).stop_at_end);
}

// The operator server's loop, on simulated time: the plant behind the feedback switch, one
// clock, one runner and one sink for every run.
class ServerLoop {
 public:
  explicit ServerLoop(const Scene& s)
      : scene_(s),
        plant_(s.robot, s.plant),
        feedback_(plant_),
        clock_(feedback_, s.control.dt),
        runner_(s.robot, feedback_, &feedback_, clock_, sink_) {
    runner_.set_safe_stop(session_policy(s, LoopKind::Server));
  }

  // The plant at rest with its encoders reading `q` (as POST /api/robot/reset would leave it).
  void place(const Vec2& q) {
    Vec4 x;
    x << q + scene_.plant.joint_offsets, Vec2::Zero();
    plant_.reset(x, 0.0);
  }

  struct Options {
    std::string feedback = "encoder";
    std::optional<std::uint32_t> stop_at;   // a stop request at this sample index
    std::optional<std::uint32_t> fault_at;  // the watchdog halts the arm at this sample index
  };
  // One run as the server does it: the arm's encoders say where it is, the session is prepared,
  // the switch takes its camera, the runner runs it, a few idle ticks follow.
  std::vector<control::RunLogRow> run(const Trajectory& planned, const Options& o) {
    // A stopped or faulted run left the arm on its brakes: the next run releases them first.
    EXPECT_EQ(feedback_.release(), control::RobotStatus::Ok);
    control::JointState now;
    EXPECT_EQ(feedback_.read_state(now), control::RobotStatus::Ok);
    ControllerChoice c;
    c.feedback = o.feedback;
    SessionCamera cam;
    cam.plant = &plant_;
    RunSession session(scene_, planned, c, now.q, cam);
    sink_.begin(session.total_samples(), o, feedback_);
    feedback_.use(session.camera_backend());
    session.attach();
    runner_.run(session.program(), sink_.stop.get_token());
    feedback_.use(nullptr);
    session.detach();
    idle(3);
    return std::move(sink_.rows);
  }
  // Ticks between runs (commanding nothing: the tests place the arm again before they compare).
  void idle(int ticks) {
    for (int i = 0; i < ticks; ++i) (void)runner_.tick(nullptr, {});
  }

 private:
  struct Sink final : control::SampleSink {
    void begin(std::size_t n, const Options& o, control::FeedbackSwitch& fs) {
      rows.clear();
      rows.reserve(n);
      stop = std::stop_source();
      options = o;
      feedback = &fs;
    }
    bool on_sample(const control::RunLogRow& row) override {
      rows.push_back(row);
      if (options.stop_at && row.k == *options.stop_at) stop.request_stop();
      if (options.fault_at && row.k == *options.fault_at) feedback->watchdog_halt();
      return true;
    }
    std::vector<control::RunLogRow> rows;
    std::stop_source stop;
    Options options;
    control::FeedbackSwitch* feedback = nullptr;
  };
  const Scene& scene_;
  control::SimulatedRobot plant_;
  control::FeedbackSwitch feedback_;
  control::SimulatedClock clock_;
  Sink sink_;
  control::LoopRunner runner_;
};

// What a run did, without its wall-clock timings (step and phase times are the CPU's).
void expect_same_samples(const std::vector<control::RunLogRow>& a,
                         const std::vector<control::RunLogRow>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    SCOPED_TRACE("sample " + std::to_string(i));
    EXPECT_EQ(a[i].k, b[i].k);
    EXPECT_EQ(a[i].phase, b[i].phase);
    EXPECT_EQ(a[i].t, b[i].t);
    EXPECT_EQ(a[i].q, b[i].q);
    EXPECT_EQ(a[i].qd, b[i].qd);
    EXPECT_EQ(a[i].q_des, b[i].q_des);
    EXPECT_EQ(a[i].u, b[i].u);
    EXPECT_EQ(a[i].q_true, b[i].q_true);
    EXPECT_EQ(a[i].e_ee, b[i].e_ee);
    EXPECT_EQ(a[i].iterations, b[i].iterations);
    EXPECT_EQ(a[i].status, b[i].status);
    EXPECT_EQ(a[i].qp_status, b[i].qp_status);
    if (a[i].q != b[i].q || a[i].u != b[i].u) return;  // the first difference says enough
  }
}

// Property: whatever ran before (encoder, vision and fused runs; runs stopped mid-run and in
// their approach; a faulted run), an encoder run from the same pose gives the samples of a fresh
// server bit for bit. Found in the browser: after one vision run every later encoder run went
// unstable in its approach (a camera frame's age stayed in the loop's measurement).
TEST(RunSession, AnEncoderRunAfterAnySequenceOfRunsMatchesAFreshServerBitForBit) {
  const Scene s = default_scene();
  const Vec2 rest(0.3, -0.9), start(0.6, -1.2);
  const Trajectory planned = joint_move(s, start, Vec2(0.1, -0.6));

  // A fresh server's loop has ticked before its first run, as any server's has before a run.
  ServerLoop fresh(s);
  fresh.place(rest);
  fresh.idle(3);
  fresh.place(rest);
  const std::vector<control::RunLogRow> expected = fresh.run(planned, {});
  ASSERT_GT(expected.size(), planned.samples.size());  // an approach came first
  ASSERT_EQ(expected.front().phase, control::RunPhase::Approach);

  using Options = ServerLoop::Options;
  auto run = [](const char* feedback, std::optional<std::uint32_t> stop_at = std::nullopt,
                std::optional<std::uint32_t> fault_at = std::nullopt) {
    return Options{feedback, stop_at, fault_at};
  };
  const std::vector<std::vector<Options>> sequences = {
      {run("vision")},
      {run("fused")},
      {run("encoder", 40), run("vision", 10)},  // stopped mid-run, stopped in the approach
      {run("vision", std::nullopt, 30), run("fused")},  // a faulted camera run
      {run("encoder"), run("fused", 60), run("vision"), run("encoder", std::nullopt, 20),
       run("vision", 5)},
  };
  for (std::size_t i = 0; i < sequences.size(); ++i) {
    SCOPED_TRACE("sequence " + std::to_string(i));
    ServerLoop used(s);
    used.place(rest);
    for (const Options& o : sequences[i]) {
      const std::vector<control::RunLogRow> rows = used.run(planned, o);
      EXPECT_FALSE(rows.empty());
    }
    used.place(rest);
    expect_same_samples(used.run(planned, {}), expected);
  }
}

}  // namespace
}  // namespace armop
