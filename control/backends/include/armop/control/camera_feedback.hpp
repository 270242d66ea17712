#pragma once
// Camera feedback in the loop on the simulated plant (issue 12, paper Section 6.2): a RobotBackend
// decorator over SimulatedRobot that hands the controller joint angles measured from camera frames
// (`vision`), or encoder readings corrected by what only the camera sees (`fused`: joint offsets,
// elastic deflection).
//
// Time: the camera runs freely at its own frame rate; frame n is exposed around t_mid(n) = t0 + n
// * frame_period and can be read `latency` after the middle of its exposure (not before its end). The decorator is the plant
// the loop clock advances: advance() integrates the plant piecewise and keeps the TRUE state at
// every exposure start, middle and end in a preallocated ring, so a frame rendered later sees the
// arm as it was while the shutter was open (motion blur from q at exposure start and end). On each
// read the newest readable frame is measured (older ones are dropped, as a pipeline that keeps up
// with the loop would).
//
// Latency: a frame is 5 to 11 ms old when read (latency plus up to one frame period) and is
// handed stamped with its exposure time, its age (read time - exposure) in JointState::age; the
// MPC predicts forward over the age with its model and the inputs it applied since (mpc.hpp).
// A held frame keeps its stamp and grows older, so the controller runs on that prediction, for
// at most max_blind. The MPC's estimator must treat the camera as what it is
// (camera_estimator(): noisier angles than an encoder's, velocities barely trusted, so that its
// model and the commanded currents supply them): with the encoder's noise settings a perfect
// camera with eq. 34 velocities at 5 ms latency loses the test's 20 ms MPC (383 mm), with them it
// tracks scenario 2 within 3 mm.
//
// The camera itself (rendering, marker detection, angles, velocity) is behind JointCamera: vision/
// implements it (server/src/vision_feedback.cpp), tests use a fake. Nothing here allocates or
// blocks after construction.
//
// Where the frame is rendered (CameraFeedbackConfig::camera_thread):
// - false (armop simulate, deterministic on simulated time): read_state() renders and measures
//   the newest readable frame itself, on the loop's thread.
// - true (armop serve, wall-clock time): a camera thread of the decorator's own renders and
//   measures. The loop publishes the plant's TRUE state at every exposure instant (and, fused,
//   its encoder reading plus the offset estimate, for the tracker's prediction) through a
//   wait-free ring and wakes the thread; the thread renders the newest frame that is readable
//   (`latency` after the middle of its exposure) by the end of that history and hands the
//   measurement back through a second ring; read_state() takes the newest finished measurement
//   that is readable now, stamped with its exposure time and its age. The loop never waits for
//   the camera: without a new measurement it goes on with the last one (its age growing, the
//   MPC predicting over it), before the first one with the encoders, and after max_blind
//   without one the scene's on_lost policy applies as to a lost frame.
//   The simulated plant lives on the loop's thread and moves only when the loop integrates it,
//   so its truth for the exposures before the next tick would exist only at that tick and every
//   frame would reach the controller a loop period late (scenario 2 over HTTP: 21-29 ms old,
//   35-85 mm true error from an oscillation after the start, against 2.4 mm with 5-11 ms). The
//   plant's motion up to the next tick is fixed once the input is applied (zero-order hold), so
//   apply_currents() integrates a copy of the plant one loop period ahead (`loop_period`) and
//   publishes that truth: the camera renders the next tick's frame while the loop waits, and the
//   loop takes it when it is readable (5-11 ms old, as on the loop's thread). The copy is the
//   plant's own integration (the same steps, the same values); what it cannot know is a halt
//   within that period (safe stop, watchdog), which the camera then sees at most one period late.
#include <array>
#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <stop_token>
#include <string_view>
#include <thread>
#include <vector>

#include "armop/control/estimator.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/robot.hpp"
#include "armop/control/simulated_robot.hpp"
#include "armop/control/spsc_ring.hpp"

namespace armop::control {

/// Where the controller's joint state comes from (`armop simulate --feedback`).
enum class FeedbackMode { Encoder, Vision, Fused };
const char* to_string(FeedbackMode m);
/// "encoder" | "vision" | "fused"; nullopt for anything else.
std::optional<FeedbackMode> parse_feedback_mode(std::string_view text);

/// A camera measures angles modulo one turn (beta in (-pi, pi]: an image has no turn count); the
/// plant's angles are continuous, and after a fall beta goes past +-pi. `q` moved by whole turns
/// per joint to the branch nearest `ref` (|result - ref| <= pi): how a camera angle is compared
/// with the encoders or handed on after the previous measurement.
Vec2 unwrap_near(const Vec2& q, const Vec2& ref);

/// What vision feedback does with a frame that gives no measurement (marker lost, ambiguous).
/// Fused feedback always goes on with the encoders and keeps its offset estimate.
enum class LostFramePolicy {
  Hold,      ///< hand the controller the last good measurement again (its stamp unchanged, its
             ///< age the time since: the MPC predicts forward over it), for at most max_blind
  Encoders,  ///< hand it the encoder reading of this sample
  Stop,      ///< fault: the loop brings the arm to a safe stop and names the frame's reason
};
const char* to_string(LostFramePolicy p);

/// The camera's clock (scene `camera.synthetic`: frame_rate, exposure, latency).
struct CameraTiming {
  double frame_period = 1.0 / 166.0;  ///< [s]
  double exposure = 0.002;            ///< shutter open [s]
  double latency = 0.005;             ///< middle of exposure to frame readable [s] (>= exposure/2)
  /// Throws Error{InvalidRequest} naming the implausible value.
  void validate() const;
};

/// One camera measurement of the joint angles.
struct CameraShot {
  bool ok = false;
  Vec2 q = Vec2::Zero();   ///< TRUE link angles [rad] (valid when ok)
  Vec2 qd = Vec2::Zero();  ///< joint velocities [rad/s] from the camera's velocity estimator
  const char* reason = "";  ///< why not ok ("marker 3 lost"); a literal or the camera's own text
  /// The middle of the exposure of the image measured, when the camera stamps its frames [s];
  /// NaN: not stamped (taken to be the frame asked for). A stamp older than the frame asked for
  /// is a frozen camera (the same image again): CameraFeedback counts it as lost.
  double t_frame = std::numeric_limits<double>::quiet_NaN();
};

/// The loop's view of a camera measuring the arm. Allocation-free after the first shot.
class JointCamera {
 public:
  virtual ~JointCamera() = default;
  /// The frame exposed from t_mid - exposure/2 (TRUE link angles q_start) to t_mid + exposure/2
  /// (q_end), measured. `predicted`: link angles expected at t_mid (for tracking), or nullptr.
  virtual CameraShot shoot(const Vec2& q_start, const Vec2& q_end, double t_mid, double exposure,
                           const Vec2* predicted) = 0;
  /// Forget tracking and velocity history (a new run).
  virtual void reset() = 0;
  /// What a frame has recently cost [s]: getting it (render or grab, and the colour conversion)
  /// and measuring it (threshold, morphology, centroids, pose), for the cycle's shares (the
  /// paper's Figure 9). False before the first frame or when the camera does not time itself.
  /// Safe to call from another thread while the loop shoots.
  virtual bool frame_times(double& acquisition, double& processing) const {
    (void)acquisition;
    (void)processing;
    return false;
  }
};

/// A time-stamped joint state history in a fixed ring: values between samples by cubic Hermite
/// interpolation on positions and velocities (exact for the plant's own samples), clamped to the
/// oldest/newest sample outside. Allocation-free after construction.
class StateHistory {
 public:
  explicit StateHistory(std::size_t capacity);
  void clear() { count_ = 0; }
  /// Appends a sample; times must not decrease (an equal time replaces the newest sample).
  void push(const JointState& s);
  std::size_t size() const { return count_; }
  /// Position at t [rad]. Requires size() > 0.
  Vec2 position_at(double t) const;
  const JointState& newest() const { return at(count_ - 1); }
  const JointState& oldest() const { return at(0); }

 private:
  const JointState& at(std::size_t i) const { return ring_[(head_ + i) % ring_.size()]; }
  std::vector<JointState> ring_;
  std::size_t head_ = 0, count_ = 0;
};

/// Fusion's estimate of b = q_camera - q_encoder (per joint: a constant offset plus a slow random
/// walk) by a scalar Kalman filter per joint: x = b, z = q_cam(t_exp) - q_enc(t_exp).
struct FusionConfig {
  double camera_noise = 0.0009;     ///< std of one z [rad] (0.05 deg: vision angle noise)
  double offset_drift = 0.0002;     ///< random walk of b [rad / sqrt(s)] (slow deflection)
  double initial_offset = 0.0175;   ///< std of b before the first frame [rad] (1 deg)
  double gate = 6.0;                ///< z further than gate * sqrt(P + R) from b is rejected
  /// The correction handed to the controller follows the estimate at most this fast [rad/s],
  /// except at the first frame (before the run moves: the whole offset at once, a calibration).
  /// A step of a few tenths of a degree in the measurement during a run jolts the controller out
  /// of stiction (0.2 deg as a step at the start: 150 mm at the tool with the test's MPC).
  double max_correction_rate = 0.01;
  /// Throws Error{InvalidRequest} naming the implausible value.
  void validate() const;
};

class OffsetEstimator {
 public:
  explicit OffsetEstimator(const FusionConfig& cfg);
  /// b = 0 with the initial variance.
  void reset();
  /// One camera-minus-encoder difference z [rad] at time t [s]. False when gated out.
  bool update(const Vec2& z, double t);
  const Vec2& offset() const { return b_; }
  const Vec2& variance() const { return P_; }
  int updates() const { return updates_; }

 private:
  FusionConfig cfg_;
  Vec2 b_ = Vec2::Zero(), P_ = Vec2::Zero();
  double t_last_ = 0.0;
  int updates_ = 0;
};

/// The state estimator's noise model for camera feedback: angles with the camera's noise (at
/// least `angle_noise` [rad]) and velocities trusted as little as `velocity_noise` [rad/s], so
/// that the model and the commanded currents, not the camera's differences, give the velocity.
/// Scenario 2, velocity_noise 0.04 (the encoder's) / 0.3 / 0.6 / 1.0 / 1.5 rad/s: 42 / 24 / 25 /
/// 26 / 1482 mm at 200 ms (scene-200ms.yaml), 3.3 / 2.9 / 2.9 mm at 0.3 / 0.6 / 1.0 at 20 ms.
EstimatorConfig camera_estimator(EstimatorConfig encoder, double angle_noise = 3e-4,
                                 double velocity_noise = 0.6);

struct CameraFeedbackConfig {
  FeedbackMode mode = FeedbackMode::Vision;  ///< Vision or Fused (Encoder: no decorator needed)
  CameraTiming timing;
  LostFramePolicy on_lost = LostFramePolicy::Hold;
  /// Hold: the longest the controller may go on without a new measurement, from the exposure of
  /// the last good frame to now [s]. Beyond it read_state() faults ("camera: blind for ... ms,
  /// longer than max_blind ...: <the frame's reason>") and the loop brings the arm to a safe stop.
  double max_blind = 0.25;
  FusionConfig fusion;
  /// The longest loop period the decorator serves [s]: sizes the history rings.
  double max_period = 0.2;
  /// Render and measure on a camera thread of the decorator's own instead of in read_state()
  /// (see the top of this file). False keeps a simulation deterministic.
  bool camera_thread = false;
  /// camera_thread: the loop's period [s] (0 < loop_period <= max_period), how far ahead of each
  /// input the plant's truth is published for the camera.
  double loop_period = 0.0;
  /// camera_thread: SCHED_FIFO priority of the camera thread (below the loop's), so that other
  /// work of the process does not delay the frames; 0 or refused (no privilege): normal
  /// scheduling. One frame per tick at most, so it takes a bounded share of a core.
  int camera_thread_priority = 0;
  void validate() const;
};

/// What the camera saw over a run (reset with restart()).
struct CameraFeedbackStats {
  std::uint64_t frames = 0;       ///< frames measured
  std::uint64_t lost = 0;         ///< frames without a measurement
  std::uint64_t held = 0;         ///< samples that re-used the last measurement (Hold)
  std::uint64_t encoder_samples = 0;  ///< vision samples that fell back to the encoders
  /// Frames the camera rendered and measured on the thread that reads the state (the loop's),
  /// counted where shoot() is called by comparing thread ids: every frame without the camera
  /// thread, 0 with it.
  std::uint64_t loop_thread_frames = 0;
  /// Camera thread: messages (truth, hints) the loop could not hand over (a full ring).
  std::uint64_t truth_overflow = 0;
  /// The last lost frame's reason, copied (the stats outlive the decorator that filled them).
  char last_lost_reason[96] = {};
  /// Eq. 35: max |q_camera - q_encoder(t_exp)| per joint over the measured frames [rad] (the
  /// encoder interpolated at the exposure time from the loop's readings).
  Vec2 max_abs_deviation = Vec2::Zero();
  /// Max |q_camera - q_true(t_exp)| per joint [rad] (ground truth: the camera's own error).
  Vec2 max_abs_camera_error = Vec2::Zero();
  double max_frame_age = 0.0;  ///< read time - exposure time, worst sample [s]
  double max_blind = 0.0;      ///< longest a held measurement was handed on (Hold) [s]
  Vec2 offset = Vec2::Zero();  ///< fused: the final estimate of q_true - q_encoder [rad]
  Vec2 correction = Vec2::Zero();  ///< fused: the correction last applied (rate-limited) [rad]
  int offset_updates = 0;
  int offset_rejected = 0;
};

/// The encoders and the motors a camera decorator sits in front of, when they are not the
/// simulated plant's own: the PowerCube modules of the emulated backend, whose plant the
/// synthetic camera renders. `time_offset` [s]: the encoders' time stamp minus the plant's time
/// at the same instant (the emulator's start on the bus's clock).
struct CameraEncoders {
  RobotBackend* backend = nullptr;
  double time_offset = 0.0;
};

class CameraFeedback final : public RobotBackend, public GroundTruth, public PlantIntegrator {
 public:
  /// References must outlive the decorator. Throws Error{InvalidRequest} for a bad config.
  /// `encoders`: read and command through another backend in front of the same plant (the
  /// emulated modules); the plant itself when empty. Its time stamps are taken to the plant's
  /// time base (time_offset), so that frames, encoders and the controller share one clock.
  /// Without a camera thread the run starts at once (restart()). With one (cfg.camera_thread),
  /// construction reads nothing of the plant's state, which may be advancing on another thread
  /// meanwhile: call restart() on the plant's thread before the first tick (FeedbackSwitch::use).
  CameraFeedback(SimulatedRobot& robot, JointCamera& camera, const CameraFeedbackConfig& cfg,
                 const CameraEncoders& encoders = {});
  /// Stops and joins the camera thread (waits for a frame being rendered).
  ~CameraFeedback() override;
  CameraFeedback(const CameraFeedback&) = delete;
  CameraFeedback& operator=(const CameraFeedback&) = delete;

  /// Starts a run on the plant as it is now (after SimulatedRobot::reset / place_at_start): the
  /// camera's frame clock starts at the plant's time, the arm is taken to have rested there
  /// before, histories, statistics and the offset estimate start afresh. Allocation-free.
  void restart();
  /// Integrates the plant by dt [s] (the loop clock or the emulator calls this), keeping the true
  /// state at every exposure start, middle and end.
  void advance(double dt) override;

  [[nodiscard]] RobotStatus read_state(JointState& out) override;
  [[nodiscard]] RobotStatus apply_currents(const Vec2& u) override;
  void safe_stop() override;
  [[nodiscard]] RobotStatus release() override;
  const char* fault_reason() const override;
  /// The plant's truth, as SimulatedRobot gives it (encoder convention).
  Vec2 true_angles() const override { return robot_.true_angles(); }

  const CameraFeedbackStats& stats() const { return stats_; }
  const CameraFeedbackConfig& config() const { return cfg_; }
  SimulatedRobot& robot() { return robot_; }

 private:
  double frame_mid(std::int64_t n) const {
    return t0_ + static_cast<double>(n) * cfg_.timing.frame_period;
  }
  void record_truth();
  // Measures frame n on this thread; true when it gave angles (then last_ holds them).
  bool measure_frame(std::int64_t n);
  // camera_.shoot(), counting the frames shot on the thread that reads the state.
  CameraShot shoot_counted(const Vec2& q_start, const Vec2& q_end, double t_mid,
                           const Vec2* predicted);
  // What a measured frame exposed at t_mid tells: statistics, the offset, last_. `q_enc`: the
  // encoders interpolated at t_mid. True when it gave angles.
  bool take_shot(double t_mid, const CameraShot& shot, const Vec2& q_enc);
  // Camera thread: takes the newest readable measurements; true when there was one (then
  // `lost` says whether the newest gave no angles).
  bool take_camera_thread_shots(double t_now, bool& lost);
  void notify_camera();
  // camera_thread: the plant's truth up to one loop period ahead, from a copy of the plant.
  void publish_ahead(const Vec2& u);
  void publish_truth(const JointState& s);

  // The camera thread's side (camera_thread): messages from the loop, measurements back.
  struct ToCamera {
    enum class Kind : std::uint8_t { Restart, Truth, Hint } kind = Kind::Truth;
    JointState s;                 // Truth: the true state; Hint: encoders + offset
    std::uint64_t epoch = 0;      // Restart: the new run's
    double t0 = 0.0;              // Restart: the frame clock's origin
  };
  struct FromCamera {
    std::uint64_t epoch = 0;
    double t_mid = 0.0;
    CameraShot shot;
    char reason[96] = {};  // shot.reason copied (the camera's text changes with its next frame)
  };
  void camera_main(std::stop_token stop);
  bool camera_shoot_newest();  // camera thread: true when it rendered a frame
  void push_to_camera(const ToCamera& m);

  SimulatedRobot& robot_;
  RobotBackend& encoders_backend_;  // robot_, or the modules in front of it
  double encoder_time_offset_;
  JointCamera& camera_;
  CameraFeedbackConfig cfg_;
  StateHistory truth_;     // TRUE link angles and velocities at the exposure instants
  StateHistory encoders_;  // the loop's encoder readings
  OffsetEstimator offset_;
  CameraFeedbackStats stats_;
  double t0_ = 0.0;
  std::int64_t next_event_ = 0;  // 3 per frame: start, middle, end
  std::int64_t last_frame_ = 0;  // newest frame measured (or skipped)
  Vec2 correction_ = Vec2::Zero();  // fused: what the encoders get added, following offset_
  double t_correction_ = 0.0;
  bool have_correction_ = false;
  bool have_frame_ = false;
  bool have_good_ = false;
  JointState last_;  // last good camera measurement, stamped at its exposure
  char fault_[96] = {};
  char lost_reason_[96] = {};  // the last lost frame's reason (camera thread: copied here)
  std::atomic<std::thread::id> reader_thread_{};  // the thread that last read the state
  std::atomic<std::uint64_t> reader_thread_frames_{0};

  // camera_thread only. Rings and the wake-up word: loop -> camera, camera -> loop.
  std::uint64_t epoch_ = 0;  // loop side: the run's (results of an older one are dropped)
  std::unique_ptr<SpscRing<ToCamera>> to_camera_;
  std::unique_ptr<SpscRing<FromCamera>> from_camera_;
  std::atomic<std::uint32_t> wake_{0};
  bool pending_notify_ = false;  // loop side: something was pushed since the last wake-up
  SimulatedRobot shadow_;        // loop side: the plant copied and integrated ahead
  double published_until_ = 0.0;  // loop side: the newest truth the camera has [s]
  double last_read_t_ = 0.0;      // loop side: the last reading's time (the plant's clock) [s]
  bool have_read_ = false;
  // The camera thread's own state (only it touches these after construction).
  StateHistory cam_truth_, cam_hints_;
  std::uint64_t cam_epoch_ = 0;
  double cam_t0_ = 0.0;
  bool cam_restarted_ = false, cam_have_frame_ = false, cam_have_good_ = false;
  std::int64_t cam_last_frame_ = 0;
  JointState cam_last_;
  std::jthread camera_thread_;  // last: started when everything above exists
};

}  // namespace armop::control
