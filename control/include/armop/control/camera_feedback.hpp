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
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <string_view>
#include <vector>

#include "armop/control/estimator.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/robot.hpp"
#include "armop/control/simulated_robot.hpp"

namespace armop::control {

/// Where the controller's joint state comes from (`armop simulate --feedback`).
enum class FeedbackMode { Encoder, Vision, Fused };
const char* to_string(FeedbackMode m);
/// "encoder" | "vision" | "fused"; nullopt for anything else.
std::optional<FeedbackMode> parse_feedback_mode(std::string_view text);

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
  /// Throws std::invalid_argument naming the implausible value.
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
  /// Throws std::invalid_argument naming the implausible value.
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
  void validate() const;
};

/// What the camera saw over a run (reset with restart()).
struct CameraFeedbackStats {
  std::uint64_t frames = 0;       ///< frames measured
  std::uint64_t lost = 0;         ///< frames without a measurement
  std::uint64_t held = 0;         ///< samples that re-used the last measurement (Hold)
  std::uint64_t encoder_samples = 0;  ///< vision samples that fell back to the encoders
  const char* last_lost_reason = "";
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

class CameraFeedback final : public RobotBackend, public GroundTruth {
 public:
  /// References must outlive the decorator. Throws std::invalid_argument for a bad config.
  CameraFeedback(SimulatedRobot& robot, JointCamera& camera, const CameraFeedbackConfig& cfg);

  /// Starts a run on the plant as it is now (after SimulatedRobot::reset / place_at_start): the
  /// camera's frame clock starts at the plant's time, the arm is taken to have rested there
  /// before, histories, statistics and the offset estimate start afresh. Allocation-free.
  void restart();
  /// Integrates the plant by dt [s] (the loop clock calls this), keeping the true state at every
  /// exposure start, middle and end.
  void advance(double dt);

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
  // Measures frame n; true when it gave angles (then last_ holds them).
  bool measure_frame(std::int64_t n);

  SimulatedRobot& robot_;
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
};

}  // namespace armop::control
