#include "armop/control/camera_feedback.hpp"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>

#include "armop/model/error.hpp"

namespace armop::control {
namespace {

[[noreturn]] void bad(const char* field, const char* what, double v, const char* expect) {
  std::ostringstream os;
  os << what << ": expected " << expect << ", got " << v;
  throw Error(ErrorKind::InvalidRequest, field, os.str());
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
    bad("frame_period", "camera frame period [s]", frame_period, "a finite value > 0");
  if (!(exposure >= 0.0) || !(exposure < frame_period))
    bad("exposure", "camera exposure [s]", exposure, "0 <= exposure < the frame period");
  if (!(latency >= 0.0) || !std::isfinite(latency))
    bad("latency", "camera latency [s]", latency, "a finite value >= 0");
}

void FusionConfig::validate() const {
  if (!(camera_noise > 0.0)) bad("camera_noise", "fusion camera_noise [rad]", camera_noise, "> 0");
  if (!(offset_drift >= 0.0))
    bad("offset_drift", "fusion offset_drift [rad/sqrt(s)]", offset_drift, ">= 0");
  if (!(initial_offset > 0.0))
    bad("initial_offset", "fusion initial_offset [rad]", initial_offset, "> 0");
  if (!(gate > 0.0)) bad("gate", "fusion gate", gate, "> 0");
  if (!(max_correction_rate > 0.0))
    bad("max_correction_rate", "fusion max_correction_rate [rad/s]", max_correction_rate, "> 0");
}

void CameraFeedbackConfig::validate() const {
  timing.validate();
  fusion.validate();
  if (!(max_period > 0.0)) bad("max_period", "camera feedback max_period [s]", max_period, "> 0");
  if (!(max_blind > 0.0) || std::isnan(max_blind))
    bad("max_blind", "camera max_blind [s]", max_blind, "> 0");
  if (camera_thread && !(loop_period > 0.0 && loop_period <= max_period)) {
    bad("loop_period", "camera feedback loop_period [s]", loop_period,
        "0 < loop_period <= max_period");
  }
  if (mode == FeedbackMode::Encoder) {
    throw Error(ErrorKind::InvalidRequest, "mode",
                "camera feedback: mode encoder needs no camera (use the plant)");
  }
}

Vec2 unwrap_near(const Vec2& q, const Vec2& ref) {
  constexpr double kTurn = 2.0 * RobotParams::kPi;
  Vec2 out = q;  // unchanged (to the bit) within half a turn of ref
  for (int i = 0; i < 2; ++i) {
    const double turns = std::round((q[i] - ref[i]) / kTurn);
    if (turns != 0.0) out[i] = q[i] - turns * kTurn;
  }
  return out;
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
// With the camera thread a measurement comes back about a loop period after the loop published
// its exposure, and later when the thread is slow: the loop's truth ring keeps half a second
// more for the camera's own error statistics.
std::size_t truth_capacity(const CameraFeedbackConfig& cfg) {
  const CameraTiming& c = cfg.timing;
  double span = cfg.max_period + c.latency + c.exposure + 2.0 * c.frame_period;
  if (cfg.camera_thread) span += cfg.max_period + 0.5;
  return 2 * (3 * static_cast<std::size_t>(std::ceil(span / c.frame_period)) + 8);
}

// The camera thread's copy of the truth: what one loop period publishes, plus the exposure of
// the newest frame and a margin.
std::size_t camera_truth_capacity(const CameraFeedbackConfig& cfg) {
  if (!cfg.camera_thread) return 2;
  const CameraTiming& c = cfg.timing;
  const double span = cfg.max_period + c.exposure + 2.0 * c.frame_period;
  return 2 * (3 * static_cast<std::size_t>(std::ceil(span / c.frame_period)) + 8);
}

void copy_text(char (&to)[96], const char* from) {
  std::snprintf(to, sizeof to, "%s", from != nullptr ? from : "");
}

}  // namespace

CameraFeedback::CameraFeedback(SimulatedRobot& robot, JointCamera& camera,
                               const CameraFeedbackConfig& cfg, const CameraEncoders& encoders)
    : robot_(robot),
      encoders_backend_(encoders.backend != nullptr ? *encoders.backend : robot),
      encoder_time_offset_(encoders.backend != nullptr ? encoders.time_offset : 0.0),
      camera_(camera),
      cfg_(cfg),
      truth_(truth_capacity(cfg)),
      encoders_(256),
      offset_(cfg.fusion),
      shadow_(SimulatedRobot::with_parameters_of(robot)),
      cam_truth_(camera_truth_capacity(cfg)),
      cam_hints_(cfg.camera_thread ? 64 : 2) {
  cfg_.validate();
  if (cfg_.camera_thread) {
    // Room for several loop periods of exposures (the thread drains them before each frame)
    // and for the measurements of as many frames.
    to_camera_ = std::make_unique<SpscRing<ToCamera>>(4 * camera_truth_capacity(cfg_) + 64);
    from_camera_ = std::make_unique<SpscRing<FromCamera>>(64);
  }
  // With a camera thread this is armop serve building a run's camera on an HTTP thread while
  // the loop advances the plant: the run starts with restart() on the loop's thread.
  if (!cfg_.camera_thread) restart();
  if (cfg_.camera_thread) {
    camera_thread_ = std::jthread([this](std::stop_token stop) { camera_main(stop); });
  }
}

CameraFeedback::~CameraFeedback() {
  if (camera_thread_.joinable()) {
    camera_thread_.request_stop();
    wake_.fetch_add(1, std::memory_order_release);
    wake_.notify_one();
    camera_thread_.join();
  }
}

void CameraFeedback::push_to_camera(const ToCamera& m) {
  if (!to_camera_->try_push(m)) ++stats_.truth_overflow;
  pending_notify_ = true;
}

void CameraFeedback::notify_camera() {
  if (!pending_notify_) return;
  pending_notify_ = false;
  // A futex wake: neither blocks nor allocates.
  wake_.fetch_add(1, std::memory_order_release);
  wake_.notify_one();
}

void CameraFeedback::record_truth() {
  const Vec4& x = robot_.true_state();
  const JointState s{robot_.time(), x.head<2>(), x.tail<2>()};
  truth_.push(s);
  // What publish_ahead() has not handed over already (a late tick integrated past it).
  if (cfg_.camera_thread && s.t > published_until_) publish_truth(s);
}

void CameraFeedback::publish_truth(const JointState& s) {
  push_to_camera(ToCamera{ToCamera::Kind::Truth, s, 0, 0.0});
  published_until_ = s.t;
}

void CameraFeedback::publish_ahead(const Vec2& u) {
  shadow_ = robot_;  // a fixed-size copy (no allocation), the input just applied included
  // Through the modules the input reaches the plant only when its frames have crossed the bus
  // (a few ms from now): the copy takes it now, or it would run a whole period on the last one.
  if (&encoders_backend_ != &robot_) (void)shadow_.apply_currents(u);
  // Up to the next tick's reading: one period after this tick's. Through the modules the plant
  // has meanwhile been integrated over the bus's I/O, so its time now would overshoot the next
  // read, and the frame rendered for it would be one the loop cannot read yet (frames then came
  // a whole period late, 26 ms old).
  const double t_ahead =
      std::max(robot_.time(), (have_read_ ? last_read_t_ : robot_.time()) + cfg_.loop_period);
  const double half = 0.5 * cfg_.timing.exposure;
  for (std::int64_t e = next_event_;; ++e) {
    const double t_event = frame_mid(e / 3) + static_cast<double>(e % 3 - 1) * half;
    if (t_event > t_ahead) break;
    shadow_.advance(t_event - shadow_.time());  // as advance() will integrate the plant
    if (t_event > published_until_) {
      const Vec4& x = shadow_.true_state();
      publish_truth(JointState{t_event, x.head<2>(), x.tail<2>()});
    }
  }
  shadow_.advance(t_ahead - shadow_.time());
  if (t_ahead > published_until_) {
    const Vec4& x = shadow_.true_state();
    publish_truth(JointState{t_ahead, x.head<2>(), x.tail<2>()});
  }
  notify_camera();
}

void CameraFeedback::restart() {
  t0_ = robot_.time();
  have_read_ = false;
  truth_.clear();
  encoders_.clear();
  offset_.reset();
  if (!cfg_.camera_thread) camera_.reset();  // else the camera thread does (its Restart)
  stats_ = CameraFeedbackStats{};
  have_frame_ = have_good_ = false;
  correction_.setZero();
  t_correction_ = t0_;
  have_correction_ = false;
  last_frame_ = 0;
  fault_[0] = '\0';
  lost_reason_[0] = '\0';
  reader_thread_frames_.store(0, std::memory_order_relaxed);
  if (cfg_.camera_thread) {
    // The camera thread forgets the last run's tracking and history; its measurements of that
    // run still in the ring are dropped by their epoch.
    ++epoch_;
    push_to_camera(ToCamera{ToCamera::Kind::Restart, JointState{}, epoch_, t0_});
    published_until_ = -std::numeric_limits<double>::infinity();
  }
  // The arm rested where it is before the run: earlier exposures see this state.
  record_truth();
  next_event_ = 0;
  const double half = 0.5 * cfg_.timing.exposure;
  auto event_time = [&](std::int64_t e) {
    return frame_mid(e / 3) + static_cast<double>(e % 3 - 1) * half;
  };
  while (event_time(next_event_) <= t0_) ++next_event_;
  // Wakes a camera thread already waiting: without it the first frame waited for the first
  // tick's publish, and a loop paced on the camera (the tests' PacedClock) for its give-up.
  if (cfg_.camera_thread) notify_camera();
}

void CameraFeedback::advance(double dt) {
  // Only the loop's thread (the one that reads the state) keeps the truth and feeds the camera
  // thread: the emulated modules' plant also moves when another thread sends on their bus (the
  // loop watchdog's HALT), and the history and the ring to the camera thread are the loop's.
  const std::thread::id reader = reader_thread_.load(std::memory_order_relaxed);
  if (reader != std::thread::id() && reader != std::this_thread::get_id()) {
    robot_.advance(dt);
    return;
  }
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
  if (cfg_.camera_thread) notify_camera();
}

CameraShot CameraFeedback::shoot_counted(const Vec2& q_start, const Vec2& q_end, double t_mid,
                                         const Vec2* predicted) {
  if (std::this_thread::get_id() == reader_thread_.load(std::memory_order_relaxed)) {
    reader_thread_frames_.fetch_add(1, std::memory_order_relaxed);
  }
  return camera_.shoot(q_start, q_end, t_mid, cfg_.timing.exposure, predicted);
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
  const CameraShot shot = shoot_counted(q_start, q_end, t_mid, predict ? &predicted : nullptr);
  return take_shot(t_mid, shot, q_enc);
}

bool CameraFeedback::take_shot(double t_mid, const CameraShot& shot, const Vec2& q_enc) {
  if (!shot.ok) {
    ++stats_.lost;
    copy_text(lost_reason_, shot.reason);
    copy_text(stats_.last_lost_reason, lost_reason_);
    return false;
  }
  if (std::isfinite(shot.t_frame) && shot.t_frame < t_mid - 0.5 * cfg_.timing.frame_period) {
    // The camera handed an image exposed before the frame asked for: frozen (or replaying).
    ++stats_.lost;
    copy_text(stats_.last_lost_reason, "camera frozen (no new frame)");
    return false;
  }
  ++stats_.frames;
  // The camera's angles on the branch of the previous measurement carried forward (continuous
  // for the controller across +-pi), at the first frame of the encoders'.
  const Vec2 reference = have_good_ ? Vec2(last_.q + last_.qd * (t_mid - last_.t)) : q_enc;
  const Vec2 q_cam = unwrap_near(shot.q, reference);
  // Compared where they are compared: eq. 35 against the encoders, the error against the truth,
  // each on the other's branch (a camera angle a turn away from the encoders is the same pose).
  const Vec2 deviation = unwrap_near(q_cam, q_enc) - q_enc;  // eq. 35
  stats_.max_abs_deviation = stats_.max_abs_deviation.cwiseMax(deviation.cwiseAbs());
  const Vec2 q_true = truth_.position_at(t_mid);
  const Vec2 error = unwrap_near(q_cam, q_true) - q_true;
  stats_.max_abs_camera_error = stats_.max_abs_camera_error.cwiseMax(error.cwiseAbs());
  if (cfg_.mode == FeedbackMode::Fused) {
    if (!offset_.update(deviation, t_mid)) ++stats_.offset_rejected;
    stats_.offset = offset_.offset();
    stats_.offset_updates = offset_.updates();
  }
  last_ = JointState{t_mid, q_cam, shot.qd};
  have_good_ = true;
  return true;
}

bool CameraFeedback::take_camera_thread_shots(double t_now, bool& lost) {
  const CameraTiming& c = cfg_.timing;
  const double delay = std::max(c.latency, 0.5 * c.exposure);
  bool got = false;
  while (FromCamera* m = from_camera_->consumer_slot()) {
    if (m->epoch != epoch_) {  // the last run's
      from_camera_->pop();
      continue;
    }
    // Not readable yet: the camera's latency after the middle of its exposure.
    if (m->t_mid + delay > t_now + 1e-9) break;
    CameraShot shot = m->shot;
    shot.reason = m->reason;
    lost = !take_shot(m->t_mid, shot, encoders_.position_at(m->t_mid));
    from_camera_->pop();
    got = true;
  }
  return got;
}

RobotStatus CameraFeedback::read_state(JointState& out) {
  reader_thread_.store(std::this_thread::get_id(), std::memory_order_relaxed);
  JointState enc;
  const RobotStatus s = encoders_backend_.read_state(enc);
  if (s != RobotStatus::Ok) return s;
  enc.t -= encoder_time_offset_;  // on the plant's (the frames') clock
  last_read_t_ = enc.t;
  have_read_ = true;
  encoders_.push(enc);
  bool lost = false;
  bool waiting = false;  // camera thread: no measurement yet since the run began
  if (cfg_.camera_thread) {
    if (cfg_.mode == FeedbackMode::Fused) {
      // Where the tracker should look: the encoders corrected by the offset estimate.
      JointState hint = enc;
      hint.q += offset_.offset();
      // Taken with the truth apply_currents() publishes next (one wake-up per tick).
      push_to_camera(ToCamera{ToCamera::Kind::Hint, hint, 0, 0.0});
    }
    if (take_camera_thread_shots(enc.t, lost)) {
      have_frame_ = true;
    } else if (enc.t - (have_good_ ? last_.t : t0_) > cfg_.max_blind) {
      // The camera thread has measured nothing for longer than the controller may go blind.
      lost = true;
      ++stats_.lost;
      copy_text(lost_reason_, "no new frame from the camera thread");
      copy_text(stats_.last_lost_reason, lost_reason_);
    } else if (!have_good_ && !have_frame_) {
      waiting = true;
    }
  } else {
    // The newest frame readable now: exposed `latency` ago or earlier, its exposure over.
    const CameraTiming& c = cfg_.timing;
    const double delay = std::max(c.latency, 0.5 * c.exposure);
    const std::int64_t n = static_cast<std::int64_t>(
        std::floor((enc.t - delay - t0_) / c.frame_period + 1e-9));
    if (!have_frame_ || n > last_frame_) {
      lost = !measure_frame(n);
      last_frame_ = n;
      have_frame_ = true;
    }
  }
  stats_.loop_thread_frames = reader_thread_frames_.load(std::memory_order_relaxed);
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
  if (waiting) {
    // The camera thread's first measurement of the run is not back yet: the encoders.
    ++stats_.encoder_samples;
    out = enc;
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

RobotStatus CameraFeedback::apply_currents(const Vec2& u) {
  const RobotStatus s = encoders_backend_.apply_currents(u);
  if (s == RobotStatus::Ok && cfg_.camera_thread) publish_ahead(u);
  return s;
}

void CameraFeedback::safe_stop() { encoders_backend_.safe_stop(); }

RobotStatus CameraFeedback::release() { return encoders_backend_.release(); }

// --- The camera thread ----------------------------------------------------------------------

void CameraFeedback::camera_main(std::stop_token stop) {
  if (cfg_.camera_thread_priority > 0) {
    sched_param param{};
    param.sched_priority = cfg_.camera_thread_priority;
    (void)pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);  // refused: normal scheduling
  }
  while (!stop.stop_requested()) {
    const std::uint32_t seen = wake_.load(std::memory_order_acquire);
    ToCamera m;
    while (to_camera_->try_pop(m)) {
      switch (m.kind) {
        case ToCamera::Kind::Restart:
          camera_.reset();
          cam_truth_.clear();
          cam_hints_.clear();
          cam_epoch_ = m.epoch;
          cam_t0_ = m.t0;
          cam_restarted_ = true;
          cam_have_frame_ = cam_have_good_ = false;
          break;
        case ToCamera::Kind::Truth:
          cam_truth_.push(m.s);
          break;
        case ToCamera::Kind::Hint:
          cam_hints_.push(m.s);
          break;
      }
    }
    if (stop.stop_requested()) return;
    if (camera_shoot_newest()) continue;  // more may have come while it rendered
    wake_.wait(seen, std::memory_order_acquire);  // until the loop publishes more (or stop)
  }
}

bool CameraFeedback::camera_shoot_newest() {
  if (!cam_restarted_ || cam_truth_.size() == 0) return false;
  const CameraTiming& c = cfg_.timing;
  const double half = 0.5 * c.exposure;
  const double delay = std::max(c.latency, half);
  // The newest frame readable by the end of the history the loop has published (its exposure
  // is then over too): the one the loop's next read takes.
  const std::int64_t n = static_cast<std::int64_t>(
      std::floor((cam_truth_.newest().t - delay - cam_t0_) / c.frame_period + 1e-9));
  if (cam_have_frame_ && n <= cam_last_frame_) return false;
  cam_last_frame_ = n;
  cam_have_frame_ = true;
  const double t_mid = cam_t0_ + static_cast<double>(n) * c.frame_period;
  const Vec2 q_start = cam_truth_.position_at(t_mid - half);
  const Vec2 q_end = cam_truth_.position_at(t_mid + half);
  // Where the markers should be (as measure_frame): fused, the encoders plus the offset;
  // vision, the last measurement carried forward.
  Vec2 predicted = Vec2::Zero();
  bool predict = false;
  if (cfg_.mode == FeedbackMode::Fused) {
    predict = cam_hints_.size() > 0;
    if (predict) predicted = cam_hints_.position_at(t_mid);
  } else if (cam_have_good_) {
    predict = true;
    predicted = cam_last_.q + cam_last_.qd * (t_mid - cam_last_.t);
  }
  const CameraShot shot = shoot_counted(q_start, q_end, t_mid, predict ? &predicted : nullptr);
  if (shot.ok) {
    cam_last_ = JointState{t_mid, shot.q, shot.qd};
    cam_have_good_ = true;
  }
  if (FromCamera* out = from_camera_->producer_slot()) {
    out->epoch = cam_epoch_;
    out->t_mid = t_mid;
    out->shot = shot;
    copy_text(out->reason, shot.reason);
    out->shot.reason = "";
    from_camera_->publish();
  }
  // A full ring (the loop has not read for 64 frames): the measurement is dropped; the loop
  // then goes blind and its on_lost policy decides.
  return true;
}

const char* CameraFeedback::fault_reason() const {
  return fault_[0] != '\0' ? fault_ : encoders_backend_.fault_reason();
}

}  // namespace armop::control
