#include "armop/control/camera_feedback.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

namespace armop::control {
namespace {

[[noreturn]] void bad(const char* what, double v, const char* expect) {
  std::ostringstream os;
  os << what << ": expected " << expect << ", got " << v;
  throw std::invalid_argument(os.str());
}

}  // namespace

const char* to_string(FeedbackMode m) {
  switch (m) {
    case FeedbackMode::Encoder:
      return "encoder";
    case FeedbackMode::Vision:
      return "vision";
    case FeedbackMode::Fused:
      return "fused";
  }
  return "?";
}

std::optional<FeedbackMode> parse_feedback_mode(std::string_view text) {
  if (text == "encoder") return FeedbackMode::Encoder;
  if (text == "vision") return FeedbackMode::Vision;
  if (text == "fused") return FeedbackMode::Fused;
  return std::nullopt;
}

const char* to_string(LostFramePolicy p) {
  switch (p) {
    case LostFramePolicy::Hold:
      return "hold";
    case LostFramePolicy::Encoders:
      return "encoders";
    case LostFramePolicy::Stop:
      return "stop";
  }
  return "?";
}

void CameraTiming::validate() const {
  if (!(frame_period > 0.0) || !std::isfinite(frame_period))
    bad("camera frame period [s]", frame_period, "a finite value > 0");
  if (!(exposure >= 0.0) || !(exposure < frame_period))
    bad("camera exposure [s]", exposure, "0 <= exposure < the frame period");
  if (!(latency >= 0.0) || !std::isfinite(latency))
    bad("camera latency [s]", latency, "a finite value >= 0");
}

void FusionConfig::validate() const {
  if (!(camera_noise > 0.0)) bad("fusion camera_noise [rad]", camera_noise, "> 0");
  if (!(offset_drift >= 0.0)) bad("fusion offset_drift [rad/sqrt(s)]", offset_drift, ">= 0");
  if (!(initial_offset > 0.0)) bad("fusion initial_offset [rad]", initial_offset, "> 0");
  if (!(gate > 0.0)) bad("fusion gate", gate, "> 0");
  if (!(max_correction_rate > 0.0))
    bad("fusion max_correction_rate [rad/s]", max_correction_rate, "> 0");
}

void CameraFeedbackConfig::validate() const {
  timing.validate();
  fusion.validate();
  if (!(max_period > 0.0)) bad("camera feedback max_period [s]", max_period, "> 0");
  if (!(max_blind > 0.0) || std::isnan(max_blind)) bad("camera max_blind [s]", max_blind, "> 0");
  if (mode == FeedbackMode::Encoder) {
    throw std::invalid_argument("camera feedback: mode encoder needs no camera (use the plant)");
  }
}

EstimatorConfig camera_estimator(EstimatorConfig e, double angle_noise, double velocity_noise) {
  e.position_noise = std::max(e.position_noise, angle_noise);
  e.velocity_noise = std::max(e.velocity_noise, velocity_noise);
  return e;
}

// --- StateHistory ---------------------------------------------------------------------------

StateHistory::StateHistory(std::size_t capacity) : ring_(std::max<std::size_t>(capacity, 2)) {}

void StateHistory::push(const JointState& s) {
  if (count_ > 0 && s.t <= newest().t) {
    ring_[(head_ + count_ - 1) % ring_.size()] = s;
    return;
  }
  if (count_ == ring_.size()) {
    head_ = (head_ + 1) % ring_.size();
    --count_;
  }
  ring_[(head_ + count_) % ring_.size()] = s;
  ++count_;
}

Vec2 StateHistory::position_at(double t) const {
  if (t <= oldest().t) return oldest().q;
  if (t >= newest().t) return newest().q;
  // Queries are near the newest end (recent frames): search backwards.
  std::size_t i = count_ - 1;
  while (i > 0 && at(i - 1).t > t) --i;
  const JointState& a = at(i - 1);
  const JointState& b = at(i);
  const double h = b.t - a.t;
  const double s = (t - a.t) / h;
  const double s2 = s * s, s3 = s2 * s;
  // Cubic Hermite on positions and velocities.
  return (2 * s3 - 3 * s2 + 1) * a.q + (s3 - 2 * s2 + s) * h * a.qd + (-2 * s3 + 3 * s2) * b.q +
         (s3 - s2) * h * b.qd;
}

// --- OffsetEstimator ------------------------------------------------------------------------

OffsetEstimator::OffsetEstimator(const FusionConfig& cfg) : cfg_(cfg) {
  cfg_.validate();
  reset();
}

void OffsetEstimator::reset() {
  b_.setZero();
  P_.setConstant(cfg_.initial_offset * cfg_.initial_offset);
  updates_ = 0;
  t_last_ = 0.0;
}

bool OffsetEstimator::update(const Vec2& z, double t) {
  if (updates_ > 0 && t > t_last_) P_.array() += cfg_.offset_drift * cfg_.offset_drift * (t - t_last_);
  t_last_ = t;
  const double R = cfg_.camera_noise * cfg_.camera_noise;
  const Vec2 S = P_.array() + R;
  const Vec2 innovation = z - b_;
  if ((innovation.array().abs() > cfg_.gate * S.array().sqrt()).any()) return false;
  const Vec2 K = P_.array() / S.array();
  b_.array() += K.array() * innovation.array();
  P_.array() *= 1.0 - K.array();
  ++updates_;
  return true;
}

// --- CameraFeedback -------------------------------------------------------------------------

namespace {

// Frames whose exposure the truth ring must still hold: the newest readable one is at most
// latency + exposure/2 + one frame period old when read, and reads come every loop period.
std::size_t truth_capacity(const CameraFeedbackConfig& cfg) {
  const CameraTiming& c = cfg.timing;
  const double span = cfg.max_period + c.latency + c.exposure + 2.0 * c.frame_period;
  return 2 * (3 * static_cast<std::size_t>(std::ceil(span / c.frame_period)) + 8);
}

}  // namespace

CameraFeedback::CameraFeedback(SimulatedRobot& robot, JointCamera& camera,
                               const CameraFeedbackConfig& cfg)
    : robot_(robot),
      camera_(camera),
      cfg_(cfg),
      truth_(truth_capacity(cfg)),
      encoders_(256),
      offset_(cfg.fusion) {
  cfg_.validate();
  restart();
}

void CameraFeedback::record_truth() {
  const Vec4& x = robot_.true_state();
  truth_.push(JointState{robot_.time(), x.head<2>(), x.tail<2>()});
}

void CameraFeedback::restart() {
  t0_ = robot_.time();
  truth_.clear();
  encoders_.clear();
  offset_.reset();
  camera_.reset();
  stats_ = CameraFeedbackStats{};
  have_frame_ = have_good_ = false;
  correction_.setZero();
  t_correction_ = t0_;
  have_correction_ = false;
  last_frame_ = 0;
  fault_[0] = '\0';
  // The arm rested where it is before the run: earlier exposures see this state.
  record_truth();
  next_event_ = 0;
  const double half = 0.5 * cfg_.timing.exposure;
  auto event_time = [&](std::int64_t e) {
    return frame_mid(e / 3) + static_cast<double>(e % 3 - 1) * half;
  };
  while (event_time(next_event_) <= t0_) ++next_event_;
}

void CameraFeedback::advance(double dt) {
  const double t_end = robot_.time() + std::max(dt, 0.0);
  const double half = 0.5 * cfg_.timing.exposure;
  for (;;) {
    const std::int64_t n = next_event_ / 3;
    const double t_event = frame_mid(n) + static_cast<double>(next_event_ % 3 - 1) * half;
    if (t_event > t_end) break;
    robot_.advance(t_event - robot_.time());
    record_truth();
    ++next_event_;
  }
  robot_.advance(t_end - robot_.time());
}

bool CameraFeedback::measure_frame(std::int64_t n) {
  const double t_mid = frame_mid(n);
  const double half = 0.5 * cfg_.timing.exposure;
  const Vec2 q_start = truth_.position_at(t_mid - half);
  const Vec2 q_end = truth_.position_at(t_mid + half);
  const Vec2 q_enc = encoders_.position_at(t_mid);
  // Where the markers should be: the encoders corrected by the offset (fused), else the last
  // measurement carried forward at its velocity.
  Vec2 predicted = q_enc + offset_.offset();
  const bool predict = cfg_.mode == FeedbackMode::Fused || have_good_;
  if (cfg_.mode != FeedbackMode::Fused && have_good_) {
    predicted = last_.q + last_.qd * (t_mid - last_.t);
  }
  const CameraShot shot = camera_.shoot(q_start, q_end, t_mid, cfg_.timing.exposure,
                                        predict ? &predicted : nullptr);
  if (!shot.ok) {
    ++stats_.lost;
    stats_.last_lost_reason = shot.reason;
    return false;
  }
  if (std::isfinite(shot.t_frame) && shot.t_frame < t_mid - 0.5 * cfg_.timing.frame_period) {
    // The camera handed an image exposed before the frame asked for: frozen (or replaying).
    ++stats_.lost;
    stats_.last_lost_reason = "camera frozen (no new frame)";
    return false;
  }
  ++stats_.frames;
  const Vec2 deviation = shot.q - q_enc;  // eq. 35
  stats_.max_abs_deviation = stats_.max_abs_deviation.cwiseMax(deviation.cwiseAbs());
  const Vec2 error = shot.q - truth_.position_at(t_mid);
  stats_.max_abs_camera_error = stats_.max_abs_camera_error.cwiseMax(error.cwiseAbs());
  if (cfg_.mode == FeedbackMode::Fused) {
    if (!offset_.update(deviation, t_mid)) ++stats_.offset_rejected;
    stats_.offset = offset_.offset();
    stats_.offset_updates = offset_.updates();
  }
  last_ = JointState{t_mid, shot.q, shot.qd};
  have_good_ = true;
  return true;
}

RobotStatus CameraFeedback::read_state(JointState& out) {
  JointState enc;
  const RobotStatus s = robot_.read_state(enc);
  if (s != RobotStatus::Ok) return s;
  encoders_.push(enc);
  // The newest frame readable now: exposed `latency` ago or earlier, its exposure over.
  const CameraTiming& c = cfg_.timing;
  const double delay = std::max(c.latency, 0.5 * c.exposure);
  const std::int64_t n = static_cast<std::int64_t>(
      std::floor((enc.t - delay - t0_) / c.frame_period + 1e-9));
  bool lost = false;
  if (!have_frame_ || n > last_frame_) {
    lost = !measure_frame(n);
    last_frame_ = n;
    have_frame_ = true;
  }
  if (cfg_.mode == FeedbackMode::Fused) {
    if (offset_.updates() > 0 && !have_correction_) {
      // The first frame, before anything moved: the whole offset at once (a calibration).
      correction_ = offset_.offset();
      have_correction_ = true;
    }
    const double step = cfg_.fusion.max_correction_rate * std::max(0.0, enc.t - t_correction_);
    correction_ += (offset_.offset() - correction_).cwiseMax(-step).cwiseMin(step);
    t_correction_ = enc.t;
    stats_.correction = correction_;
    out = enc;
    out.q += correction_;
    if (have_good_) stats_.max_frame_age = std::max(stats_.max_frame_age, enc.t - last_.t);
    return RobotStatus::Ok;
  }
  if (!lost && have_good_) {
    out = last_;
    out.age = enc.t - last_.t;
    stats_.max_frame_age = std::max(stats_.max_frame_age, out.age);
    return RobotStatus::Ok;
  }
  // No measurement: the scene's policy.
  if (cfg_.on_lost == LostFramePolicy::Stop) {
    std::snprintf(fault_, sizeof fault_, "camera: %s (on_lost: stop)",
                  stats_.last_lost_reason[0] != '\0' ? stats_.last_lost_reason : "no measurement");
    return RobotStatus::Fault;
  }
  if (cfg_.on_lost == LostFramePolicy::Hold && have_good_) {
    const double blind = enc.t - last_.t;
    if (blind > cfg_.max_blind) {
      std::snprintf(fault_, sizeof fault_,
                    "camera: blind for %.0f ms, longer than max_blind %.0f ms (%s)", blind * 1e3,
                    cfg_.max_blind * 1e3,
                    stats_.last_lost_reason[0] != '\0' ? stats_.last_lost_reason : "no measurement");
      return RobotStatus::Fault;
    }
    ++stats_.held;
    stats_.max_blind = std::max(stats_.max_blind, blind);
    out = last_;
    out.age = blind;
    return RobotStatus::Ok;
  }
  // Encoders (or Hold before any measurement: there is nothing to hold yet).
  ++stats_.encoder_samples;
  out = enc;
  return RobotStatus::Ok;
}

RobotStatus CameraFeedback::apply_currents(const Vec2& u) { return robot_.apply_currents(u); }

void CameraFeedback::safe_stop() { robot_.safe_stop(); }

RobotStatus CameraFeedback::release() { return robot_.release(); }

const char* CameraFeedback::fault_reason() const {
  return fault_[0] != '\0' ? fault_ : robot_.fault_reason();
}

}  // namespace armop::control
