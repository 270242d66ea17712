// Camera feedback in the loop (issue 12) with a fake camera that measures the true angles
// exactly: the frame clock and stamps, the exposure history, the lost-frame policies, and the
// fusion filter's numerics against closed forms.
#include "armop/control/camera_feedback.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <random>
#include <thread>
#include <vector>

#include "armop/control/mpc.hpp"
#include "armop/model/kinematics.hpp"
#include "expect_error.hpp"
#include "scenario_trajectory.hpp"

namespace armop::control {
namespace {

constexpr double kDeg = M_PI / 180.0;

// Sees the middle of the blur (the mean of the link angles at exposure start and end) plus seeded
// Gaussian noise; velocity by eq. 34 differences; loses every frame after the first `lose_from`
// shots (up to shot `lose_to`, when given). Records the thread of every shot; `stall_after`:
// shots after that many block until `release` (a camera thread that hangs).
class FakeCamera final : public JointCamera {
 public:
  explicit FakeCamera(double noise = 0.0, int lose_from = -1, int lose_to = -1)
      : noise_(noise), lose_from_(lose_from), lose_to_(lose_to) {}
  /// Hands each angle a whole number of turns away (+1, -1, +2, ... turns by frame, beta only):
  /// the same pose, as a camera that measures modulo a turn would after the arm fell past +-pi.
  bool alias_turns = false;
  CameraShot shoot(const Vec2& q_start, const Vec2& q_end, double t_mid, double exposure,
                   const Vec2* predicted) override {
    if (stall_after >= 0 && shots >= stall_after) {
      while (!release.load()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    threads.push_back(std::this_thread::get_id());
    ++shots;
    done.store(shots);
    exposures.push_back(exposure);
    stamps.push_back(t_mid);
    if (predicted != nullptr) ++predicted_shots;
    CameraShot s;
    if (lose_from_ >= 0 && shots > lose_from_ && (lose_to_ < 0 || shots <= lose_to_)) {
      s.reason = "marker 3 lost";
      return s;
    }
    s.ok = true;
    s.q = 0.5 * (q_start + q_end) + Vec2(gauss_(rng_), gauss_(rng_)) * noise_;
    s.qd = have_ ? Vec2((s.q - q_prev_) / (t_mid - t_prev_)) : Vec2::Zero();
    q_prev_ = s.q;
    t_prev_ = t_mid;
    have_ = true;
    if (alias_turns) {
      const int k = (shots % 2 == 0 ? 1 : -1) * (1 + shots % 3);
      s.q[1] += k * 2.0 * M_PI;
    }
    return s;
  }
  void reset() override { have_ = false; }

  int shots = 0, predicted_shots = 0;
  std::vector<double> exposures, stamps;
  std::vector<std::thread::id> threads;
  std::atomic<int> done{0};  // shots finished (read by the pacing clock)
  int stall_after = -1;
  std::atomic<bool> release{false};

 private:
  double noise_;
  int lose_from_, lose_to_;
  std::mt19937_64 rng_{7};
  std::normal_distribution<double> gauss_{0.0, 1.0};
  bool have_ = false;
  Vec2 q_prev_ = Vec2::Zero();
  double t_prev_ = 0.0;
};

// Keeps the worst TRUE tool error (link angles, joint offsets included) and the stamps.
class TruthSink final : public SampleSink {
 public:
  TruthSink(const RobotParams& p, const SimulatedRobot& robot) : p_(p), robot_(robot) {}
  bool on_sample(const RunLogRow& row) override {
    const Vec2 q_link = robot_.true_state().head<2>();
    max_true_error = std::max(max_true_error,
                              (end_effector(p_, q_link) - end_effector(p_, row.q_des)).norm());
    ++rows;
    return true;
  }
  double max_true_error = 0.0;
  int rows = 0;

 private:
  const RobotParams& p_;
  const SimulatedRobot& robot_;
};

struct RunOutcome {
  LoopStatus status;
  std::string reason;
  double max_true_error;
  CameraFeedbackStats stats;
};

// The arm starts where its feedback sees the trajectory's start: the true angles at q_des(0).
RunOutcome run_scenario2(const PlantConfig& plant, CameraFeedbackConfig cfg, FakeCamera& cam,
                         double dt = 0.02) {
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, dt);
  SimulatedRobot robot(p, plant);
  robot.reset(traj.state(0), traj.samples.front().t);
  CameraFeedback feedback(robot, cam, cfg);
  MpcConfig mc;
  mc.dt = dt;
  if (cfg.mode == FeedbackMode::Vision) mc.estimator = camera_estimator(mc.estimator);
  MpcController mpc(p, traj, mc);
  RunProgram program;
  program.segments.push_back(RunSegment::lending(RunPhase::Trajectory, traj, mpc));
  TruthSink sink(p, robot);
  SimulatedClock clock(feedback, dt);
  LoopRunner runner(p, feedback, &feedback, clock, sink);
  const LoopStatus status = runner.run(program);
  return {status, runner.stop_reason(), sink.max_true_error, feedback.stats()};
}

PlantConfig with_offsets(double deg) {
  PlantConfig c;
  c.joint_offsets = Vec2(deg, deg) * kDeg;
  return c;
}

TEST(StateHistory, HermiteInterpolationIsExactForCubicMotion) {
  // q(t) = a t^3 + b t^2 + c t + d per joint, sampled irregularly with its exact velocity.
  auto q = [](double t) { return Vec2(0.3 * t * t * t - 0.2 * t * t + 0.1 * t + 0.5, -t * t * t + 2 * t); };
  auto qd = [](double t) { return Vec2(0.9 * t * t - 0.4 * t + 0.1, -3 * t * t + 2); };
  StateHistory h(8);
  for (double t : {0.0, 0.013, 0.02, 0.051, 0.07}) h.push(JointState{t, q(t), qd(t)});
  for (double t : {0.004, 0.017, 0.033, 0.06}) {
    EXPECT_NEAR((h.position_at(t) - q(t)).norm(), 0.0, 1e-12) << t;
  }
  // Outside: clamped to the ends.
  EXPECT_EQ(h.position_at(-1.0), q(0.0));
  EXPECT_EQ(h.position_at(1.0), q(0.07));
}

TEST(StateHistory, RingKeepsTheNewestSamples) {
  StateHistory h(3);
  for (int i = 0; i < 5; ++i) h.push(JointState{0.1 * i, Vec2::Constant(i), Vec2::Zero()});
  EXPECT_EQ(h.size(), 3u);
  EXPECT_DOUBLE_EQ(h.oldest().t, 0.2);
  EXPECT_DOUBLE_EQ(h.newest().t, 0.4);
}

// Without drift the filter is the Bayesian mean of a constant from Gaussian measurements:
// b_n = (sum z_i / R) / (1/P0 + n/R), P_n = 1 / (1/P0 + n/R).
TEST(OffsetEstimator, WithoutDriftItIsTheClosedFormBayesianMean) {
  FusionConfig cfg;
  cfg.offset_drift = 0.0;
  cfg.gate = 1e9;
  OffsetEstimator f(cfg);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, cfg.camera_noise);
  const Vec2 b_true(0.2 * kDeg, -0.2 * kDeg);
  const double R = cfg.camera_noise * cfg.camera_noise;
  const double P0 = cfg.initial_offset * cfg.initial_offset;
  Vec2 sum = Vec2::Zero();
  const int n = 100;
  for (int i = 1; i <= n; ++i) {
    const Vec2 z = b_true + Vec2(noise(rng), noise(rng));
    sum += z;
    ASSERT_TRUE(f.update(z, 0.02 * i));
    const double Pn = 1.0 / (1.0 / P0 + i / R);
    EXPECT_NEAR((f.offset() - Pn * sum / R).norm(), 0.0, 1e-12);
    EXPECT_NEAR(f.variance()[0], Pn, 1e-15);
  }
  // The constant offset is recovered within 4 sigma of the mean of n frames (0.018 deg).
  EXPECT_LT((f.offset() - b_true).cwiseAbs().maxCoeff(), 4.0 * cfg.camera_noise / std::sqrt(n));
}

// With a random walk the gain settles where the scalar Riccati equation has its fixed point:
// prior variance M = (q + sqrt(q^2 + 4 q R)) / 2, K = M / (M + R), q = drift^2 * h.
TEST(OffsetEstimator, GainSettlesAtTheRiccatiFixedPoint) {
  FusionConfig cfg;
  cfg.offset_drift = 0.01;
  OffsetEstimator f(cfg);
  const double h = 0.02;
  for (int i = 1; i <= 5000; ++i) f.update(Vec2::Zero(), h * i);
  const double q = cfg.offset_drift * cfg.offset_drift * h;
  const double R = cfg.camera_noise * cfg.camera_noise;
  const double M = (q + std::sqrt(q * q + 4 * q * R)) / 2;
  const double P_post = M * R / (M + R);
  EXPECT_NEAR(f.variance()[1] / P_post, 1.0, 1e-9);
}

TEST(OffsetEstimator, AnOutlierIsGatedOut) {
  FusionConfig cfg;
  OffsetEstimator f(cfg);
  for (int i = 1; i <= 50; ++i) ASSERT_TRUE(f.update(Vec2::Constant(0.003), 0.02 * i));
  const Vec2 before = f.offset();
  EXPECT_FALSE(f.update(Vec2(0.003, 0.1), 1.02));
  EXPECT_EQ(f.offset(), before);
}

// Independent check: the result is the same angle (equal cosine and sine), a whole number of
// turns from q, within half a turn of ref; and q itself, to the bit, when it already is.
TEST(UnwrapNear, MovesByWholeTurnsToTheBranchNearestTheReference) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> angle(-20.0, 20.0);
  for (int i = 0; i < 2000; ++i) {
    const Vec2 q(angle(rng), angle(rng)), ref(angle(rng), angle(rng));
    const Vec2 u = unwrap_near(q, ref);
    for (int j = 0; j < 2; ++j) {
      EXPECT_NEAR(std::cos(u[j]), std::cos(q[j]), 1e-12);
      EXPECT_NEAR(std::sin(u[j]), std::sin(q[j]), 1e-12);
      const double turns = (u[j] - q[j]) / (2.0 * M_PI);
      EXPECT_NEAR(turns, std::round(turns), 1e-12);
      EXPECT_LE(std::abs(u[j] - ref[j]), M_PI + 1e-12);
    }
  }
  // Beta just past +pi after a fall, the camera reading -pi + 0.1: back to pi + 0.1.
  const Vec2 fell = unwrap_near(Vec2(0.3, -M_PI + 0.1), Vec2(0.3, M_PI + 0.05));
  EXPECT_NEAR(fell[1], M_PI + 0.1, 1e-12);
  const Vec2 q(0.123456789, -1.987654321);
  const Vec2 same = unwrap_near(q, q + Vec2(3.0, -3.0));
  EXPECT_EQ(same[0], q[0]);
  EXPECT_EQ(same[1], q[1]);
}

// A camera angle a turn (or two) away is the same pose: eq. 35 against the encoders, the camera's
// error against the truth and the run itself are what they are without the aliasing (before the
// fix eq. 35 read 2 pi and more, and the controller saw beta jump by turns).
TEST(CameraFeedback, AnglesAWholeTurnAwayAreUnwrappedWhereCompared) {
  for (const FeedbackMode mode : {FeedbackMode::Vision, FeedbackMode::Fused}) {
    SCOPED_TRACE(to_string(mode));
    CameraFeedbackConfig cfg;
    cfg.mode = mode;
    FakeCamera plain, aliased;
    aliased.alias_turns = true;
    const RunOutcome a = run_scenario2(with_offsets(0.2), cfg, plain);
    const RunOutcome b = run_scenario2(with_offsets(0.2), cfg, aliased);
    ASSERT_EQ(a.status, LoopStatus::Completed) << a.reason;
    ASSERT_EQ(b.status, LoopStatus::Completed) << b.reason;
    EXPECT_EQ(b.stats.frames, a.stats.frames);
    EXPECT_LT(b.stats.max_abs_deviation.maxCoeff(), 0.5 * kDeg);  // was >= 2 pi
    // Subtracting the turns again rounds (1e-16 rad), which the fused loop's stiction amplifies
    // to a few microradians over the run; a missed turn would be 6.28 rad.
    for (int j = 0; j < 2; ++j) {
      EXPECT_NEAR(b.stats.max_abs_deviation[j], a.stats.max_abs_deviation[j], 1e-4);
      EXPECT_NEAR(b.stats.max_abs_camera_error[j], a.stats.max_abs_camera_error[j], 1e-6);
      EXPECT_NEAR(b.stats.offset[j], a.stats.offset[j], 1e-4);
    }
    EXPECT_NEAR(b.max_true_error, a.max_true_error, 1e-4);
  }
}

TEST(CameraFeedback, FramesAreStampedAtTheirExposureAndSeeItsBlur) {
  FakeCamera cam;
  CameraFeedbackConfig cfg;
  const RunOutcome r = run_scenario2(PlantConfig{}, cfg, cam);
  ASSERT_EQ(r.status, LoopStatus::Completed) << r.reason;
  // One frame per 20 ms sample (the newest readable), on the camera's 1/166 s grid.
  EXPECT_EQ(cam.shots, 501);
  for (std::size_t i = 1; i < cam.stamps.size(); ++i) {
    const double frames = (cam.stamps[i] - cam.stamps[0]) / cfg.timing.frame_period;
    EXPECT_NEAR(frames, std::round(frames), 1e-6);
  }
  EXPECT_EQ(cam.exposures.front(), cfg.timing.exposure);
  // Without the camera thread every frame is rendered on the loop's thread (here the test's).
  EXPECT_EQ(r.stats.loop_thread_frames, 501u);
  for (const std::thread::id& id : cam.threads) EXPECT_EQ(id, std::this_thread::get_id());
  // Read between latency (after the middle of the exposure) and one frame period later.
  const double min_age = cfg.timing.latency;
  EXPECT_GE(r.stats.max_frame_age, min_age - 1e-9);
  EXPECT_LE(r.stats.max_frame_age, min_age + cfg.timing.frame_period + 1e-9);
  // Tracking: every frame after the first has a predicted pose.
  EXPECT_EQ(cam.predicted_shots, cam.shots - 1);
  // The blur's middle is within 0.02 deg of the angle at mid-exposure (2 ms at <= 2.6 rad/s
  // moves by a fraction of that, curvature only), and eq. 35 sees the encoder quantisation.
  EXPECT_LT(r.stats.max_abs_camera_error.maxCoeff(), 0.02 * kDeg);
  EXPECT_LT(r.stats.max_abs_deviation.maxCoeff(), 0.03 * kDeg);
  EXPECT_LT(r.max_true_error, 0.005);
}

TEST(CameraFeedback, FusedRecoversJointOffsetsThatEncodersCannotSee) {
  const PlantConfig plant = with_offsets(0.2);
  CameraFeedbackConfig cfg;
  cfg.mode = FeedbackMode::Fused;
  FakeCamera cam(0.0009);  // 0.05 deg camera noise
  const RunOutcome fused = run_scenario2(plant, cfg, cam);
  ASSERT_EQ(fused.status, LoopStatus::Completed) << fused.reason;
  EXPECT_NEAR(fused.stats.offset[0], 0.2 * kDeg, 0.02 * kDeg);
  EXPECT_NEAR(fused.stats.offset[1], 0.2 * kDeg, 0.02 * kDeg);
  EXPECT_GT(fused.stats.offset_updates, 450);
  // The tool where it really is: the encoders alone would leave the offsets' 3.4 mm.
  EXPECT_LT(fused.max_true_error, 0.001);
}

TEST(CameraFeedback, StopPolicyFaultsNamingTheLostMarker) {
  CameraFeedbackConfig cfg;
  cfg.on_lost = LostFramePolicy::Stop;
  FakeCamera cam(0.0, 100);
  const RunOutcome r = run_scenario2(PlantConfig{}, cfg, cam);
  EXPECT_EQ(r.status, LoopStatus::Faulted);
  EXPECT_NE(r.reason.find("marker 3 lost"), std::string::npos) << r.reason;
  EXPECT_EQ(r.stats.lost, 1u);
}

TEST(CameraFeedback, EncoderPolicyCompletesOnTheEncodersAndHoldRepeatsTheLastFrame) {
  CameraFeedbackConfig cfg;
  cfg.on_lost = LostFramePolicy::Encoders;
  FakeCamera cam(0.0, 250);
  const RunOutcome enc = run_scenario2(PlantConfig{}, cfg, cam);
  ASSERT_EQ(enc.status, LoopStatus::Completed) << enc.reason;
  EXPECT_EQ(enc.stats.lost, 251u);
  EXPECT_EQ(enc.stats.encoder_samples, 251u);
  EXPECT_STREQ(enc.stats.last_lost_reason, "marker 3 lost");
  EXPECT_LT(enc.max_true_error, 0.005);

  cfg.on_lost = LostFramePolicy::Hold;
  FakeCamera cam2(0.0, 495);  // the last few samples blind: the controller holds its last frame
  const RunOutcome hold = run_scenario2(PlantConfig{}, cfg, cam2);
  EXPECT_EQ(hold.stats.held, hold.stats.lost);
  EXPECT_GT(hold.stats.held, 0u);
}

// Hold runs on the MPC's forward prediction of the last frame, for at most max_blind: 20 lost
// samples (0.4 s blind) end the run in a safe stop naming the bound and the frame's reason; 8
// (0.16 s) are held and the run completes on track.
TEST(CameraFeedback, HoldLongerThanMaxBlindEndsInASafeStopNamingIt) {
  CameraFeedbackConfig cfg;
  cfg.on_lost = LostFramePolicy::Hold;
  cfg.max_blind = 0.25;
  FakeCamera blind(0.0, 100, 120);
  const RunOutcome r = run_scenario2(PlantConfig{}, cfg, blind);
  EXPECT_EQ(r.status, LoopStatus::Faulted);
  EXPECT_NE(r.reason.find("longer than max_blind 250 ms"), std::string::npos) << r.reason;
  EXPECT_NE(r.reason.find("marker 3 lost"), std::string::npos) << r.reason;
  // Held while within the bound (samples 101..112: up to 0.24 s + the frame's age), then stopped.
  EXPECT_GE(r.stats.held, 11u);
  EXPECT_LE(r.stats.held, 13u);
  EXPECT_LE(r.stats.max_blind, 0.25);

  FakeCamera brief(0.0, 100, 108);
  const RunOutcome ok = run_scenario2(PlantConfig{}, cfg, brief);
  ASSERT_EQ(ok.status, LoopStatus::Completed) << ok.reason;
  EXPECT_EQ(ok.stats.held, 8u);
  EXPECT_GT(ok.stats.max_blind, 0.16);
  EXPECT_LT(ok.stats.max_blind, 0.25);
  EXPECT_LT(ok.max_true_error, 0.005);
}

// The loop of armop serve on simulated time, paced so that the camera thread gets to each tick's
// frame: after integrating the plant it waits (bounded, only against a hung thread) until the
// camera has finished one more shot, up to `paced_shots` shots; then it runs freely.
class PacedClock final : public LoopClock {
 public:
  PacedClock(CameraFeedback& plant, FakeCamera& cam, double period, int paced_shots)
      : LoopClock(period), plant_(plant), cam_(cam), paced_shots_(paced_shots) {}
  void start() override {}
  double wait_for_tick(std::uint64_t k) override {
    if (k > 0) plant_.advance(period());
    const int target = std::min(static_cast<int>(k) + 1, paced_shots_);
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (cam_.done.load() < target && std::chrono::steady_clock::now() < give_up) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    return 0.0;
  }
  double now() const override {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
  }

 private:
  CameraFeedback& plant_;
  FakeCamera& cam_;
  int paced_shots_;
};

RunOutcome run_scenario2_camera_thread(CameraFeedbackConfig cfg, FakeCamera& cam, int paced_shots,
                                       double dt = 0.02) {
  cfg.camera_thread = true;
  cfg.loop_period = dt;
  const RobotParams p;
  const Trajectory traj = test::scenario2_trajectory(p, dt);
  SimulatedRobot robot(p, PlantConfig{});
  robot.reset(traj.state(0), traj.samples.front().t);
  RunOutcome out;
  {
    CameraFeedback feedback(robot, cam, cfg);
    feedback.restart();  // with a camera thread the run starts here, on the plant's thread
    MpcConfig mc;
    mc.dt = dt;
    mc.estimator = camera_estimator(mc.estimator);
    MpcController mpc(p, traj, mc);
    RunProgram program;
    program.segments.push_back(RunSegment::lending(RunPhase::Trajectory, traj, mpc));
    TruthSink sink(p, robot);
    PacedClock clock(feedback, cam, dt, paced_shots);
    LoopRunner runner(p, feedback, &feedback, clock, sink);
    const LoopStatus status = runner.run(program);
    out = {status, runner.stop_reason(), sink.max_true_error, feedback.stats()};
    cam.release.store(true);  // a stalled camera thread may end now (the destructor joins it)
  }
  return out;
}

// armop serve's loop (issue 12): with the camera thread no frame is rendered on the loop's
// thread; the measurements come back stamped with their exposure on the camera's frame grid,
// readable only after the camera's latency, and the MPC tracks through them.
TEST(CameraFeedback, CameraThreadRendersOffTheLoopThreadAndTheLoopTracksThroughIt) {
  FakeCamera cam;
  CameraFeedbackConfig cfg;
  const RunOutcome r = run_scenario2_camera_thread(cfg, cam, 1 << 30);
  ASSERT_EQ(r.status, LoopStatus::Completed) << r.reason;
  ASSERT_GT(cam.shots, 0);
  for (const std::thread::id& id : cam.threads) EXPECT_NE(id, std::this_thread::get_id());
  EXPECT_EQ(r.stats.loop_thread_frames, 0u);
  EXPECT_GE(r.stats.frames, 400u);  // a frame per tick but where a result came a tick late
  EXPECT_EQ(r.stats.lost, 0u);
  for (std::size_t i = 1; i < cam.stamps.size(); ++i) {
    const double frames = (cam.stamps[i] - cam.stamps[0]) / cfg.timing.frame_period;
    EXPECT_NEAR(frames, std::round(frames), 1e-6);
    EXPECT_GT(cam.stamps[i], cam.stamps[i - 1]);  // the newest frame each time, never again
  }
  // The truth published ahead for the camera (a copy of the plant integrated one period ahead)
  // is the plant's: every frame within 0.02 deg of the true angles at its exposure, as the loop
  // itself recorded them (1.3e-6 rad measured).
  EXPECT_LT(r.stats.max_abs_camera_error.maxCoeff(), 0.02 * kDeg);
  EXPECT_EQ(cam.predicted_shots, cam.shots - 1);
  // As old as on the loop's thread (latency to latency + one frame period: 10.8 ms measured),
  // one tick more where a measurement came back just after the loop read.
  EXPECT_GE(r.stats.max_frame_age, cfg.timing.latency - 1e-9);
  EXPECT_LE(r.stats.max_frame_age, cfg.timing.latency + cfg.timing.frame_period + 0.02 + 1e-9);
  EXPECT_LT(r.max_true_error, 0.005);  // 1.16 mm measured
}

// restart() pushes the run's start to the camera thread and wakes it: a thread already asleep
// (here: given time to get there) shoots the frame before the run's start without waiting for
// the loop's first tick. Before the fix it slept until then, and CameraThreadRenders... above,
// whose clock waits for a frame per tick, lost its 20 s give-up on every tick (a CI time-out).
TEST(CameraFeedback, ARestartWakesACameraThreadThatIsAlreadyWaiting) {
  const RobotParams p;
  SimulatedRobot robot(p, PlantConfig{});
  FakeCamera cam;
  CameraFeedbackConfig cfg;
  cfg.camera_thread = true;
  cfg.loop_period = 0.02;
  CameraFeedback feedback(robot, cam, cfg);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the thread waits by now
  EXPECT_EQ(cam.done.load(), 0);  // nothing to shoot before the run starts
  feedback.restart();
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (cam.done.load() < 1 && std::chrono::steady_clock::now() < give_up) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_GE(cam.done.load(), 1) << "the camera thread slept through the run's start";
}

// A camera thread that hangs does not hang the loop: it goes on (held frames, growing age) and
// after max_blind without a measurement the on_lost policy ends the run in a safe stop. If
// read_state() waited for the camera, this test would not end.
TEST(CameraFeedback, AHungCameraThreadDoesNotStopTheLoopAndEndsInASafeStopAfterMaxBlind) {
  FakeCamera cam;
  cam.stall_after = 50;
  CameraFeedbackConfig cfg;
  cfg.on_lost = LostFramePolicy::Hold;
  const RunOutcome r = run_scenario2_camera_thread(cfg, cam, 50);
  EXPECT_EQ(r.status, LoopStatus::Faulted);
  EXPECT_NE(r.reason.find("longer than max_blind 250 ms"), std::string::npos) << r.reason;
  EXPECT_NE(r.reason.find("no new frame from the camera thread"), std::string::npos) << r.reason;
  EXPECT_EQ(r.stats.loop_thread_frames, 0u);
  EXPECT_LE(r.stats.frames, 51u);
}

TEST(CameraFeedback, RefusesEncoderModeAndImplausibleTiming) {
  SimulatedRobot robot(RobotParams{}, PlantConfig{});
  FakeCamera cam;
  CameraFeedbackConfig cfg;
  cfg.mode = FeedbackMode::Encoder;
  EXPECT_ERROR(CameraFeedback(robot, cam, cfg), ErrorKind::InvalidRequest, "mode");
  cfg.mode = FeedbackMode::Vision;
  cfg.timing.exposure = 0.01;  // longer than the frame period
  EXPECT_ERROR(CameraFeedback(robot, cam, cfg), ErrorKind::InvalidRequest, "exposure");
  cfg.timing = CameraTiming{};
  cfg.max_blind = 0.0;
  EXPECT_ERROR(CameraFeedback(robot, cam, cfg), ErrorKind::InvalidRequest, "max_blind");
  EXPECT_EQ(parse_feedback_mode("fused"), FeedbackMode::Fused);
  EXPECT_FALSE(parse_feedback_mode("sonar").has_value());
}

}  // namespace
}  // namespace armop::control
