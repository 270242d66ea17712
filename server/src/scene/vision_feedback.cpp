#include "armop/server/vision_feedback.hpp"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>

#include "armop/model/error.hpp"
#include "armop/vision/camera_setup.hpp"
#include "armop/vision/marker_tracker.hpp"
#include "armop/vision/synthetic_camera.hpp"
#include "armop/vision/velocity_estimator.hpp"

namespace armop {
namespace {

// The synthetic camera renders the frame, the tracker measures it (windows around the predicted
// markers), the velocity estimator turns the exposure-stamped angles into velocities.
class SyntheticJointCamera final : public control::JointCamera {
 public:
  SyntheticJointCamera(const vision::CameraSetup& setup, const RobotParams& model)
      : camera_(setup, model, setup.synthetic.seed),
        tracker_(setup, model),
        velocity_(vision::make_velocity_estimator(vision::VelocityMethod::Kalman)) {}

  control::CameraShot shoot(const Vec2& q_start, const Vec2& q_end, double t_mid, double,
                            const Vec2* predicted) override {
    const auto t0 = std::chrono::steady_clock::now();
    camera_.render(q_start, q_end, t_mid, frame_);
    const double render = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const vision::VisionMeasurement& m = tracker_.measure(frame_, predicted);
    record_times(render + m.times.convert,
                 m.times.threshold + m.times.morphology + m.times.centroids + m.times.pose);
    control::CameraShot shot;
    if (m.status != vision::MeasureStatus::Ok) {
      shot.reason = m.reason[0] != '\0' ? m.reason : "no measurement";
      return shot;
    }
    // The tracker's angles are modulo a turn (beta in (-pi, pi]); across +-pi (after a fall) the
    // velocity estimator must see the continuous angle, not a 2 pi jump.
    const Vec2 ref = predicted != nullptr ? *predicted : have_prev_ ? q_prev_ : m.q;
    const Vec2 q = control::unwrap_near(m.q, ref);
    q_prev_ = q;
    have_prev_ = true;
    velocity_->update(m.t, q);
    const vision::JointRates rates = velocity_->at(m.t);
    shot.ok = true;
    shot.q = q;
    shot.qd = rates.valid ? rates.qd : Vec2::Zero();
    return shot;
  }

  void reset() override {
    tracker_.reset();
    velocity_->reset();
    have_prev_ = false;
  }

  bool frame_times(double& acquisition, double& processing) const override {
    if (!timed_.load(std::memory_order_acquire)) return false;
    acquisition = acquisition_.load(std::memory_order_relaxed);
    processing = processing_.load(std::memory_order_relaxed);
    return true;
  }

 private:
  // An exponential mean over about the last ten frames (as the preview camera's figures).
  void record_times(double acquisition, double processing) {
    const bool any = timed_.load(std::memory_order_relaxed);
    const double a = any ? acquisition_.load(std::memory_order_relaxed) : acquisition;
    const double p = any ? processing_.load(std::memory_order_relaxed) : processing;
    acquisition_.store(a + 0.1 * (acquisition - a), std::memory_order_relaxed);
    processing_.store(p + 0.1 * (processing - p), std::memory_order_relaxed);
    timed_.store(true, std::memory_order_release);
  }
  std::atomic<double> acquisition_{0.0}, processing_{0.0};
  std::atomic<bool> timed_{false};

  vision::SyntheticCamera camera_;
  vision::MarkerTracker tracker_;
  std::unique_ptr<vision::VelocityEstimator> velocity_;
  vision::Frame frame_;
  Vec2 q_prev_ = Vec2::Zero();  // the last measurement, unwrapped
  bool have_prev_ = false;
};

control::LostFramePolicy lost_policy(vision::LostMarkerPolicy p) {
  switch (p) {
    case vision::LostMarkerPolicy::Hold:
      return control::LostFramePolicy::Hold;
    case vision::LostMarkerPolicy::Encoders:
      return control::LostFramePolicy::Encoders;
    case vision::LostMarkerPolicy::Stop:
      return control::LostFramePolicy::Stop;
  }
  return control::LostFramePolicy::Stop;
}

}  // namespace

VisionFeedback make_vision_feedback(const Scene& scene, control::SimulatedRobot& robot,
                                    control::FeedbackMode mode, double max_period,
                                    bool camera_thread, const control::CameraEncoders& encoders) {
  const vision::CameraSetup setup = camera_setup_of(scene);
  if (setup.source != "synthetic") {
    throw Error(ErrorKind::InvalidRequest, "feedback",
                "vision feedback in simulation renders the synthetic camera; the scene's camera "
                "is '" + setup.source + "'");
  }
  control::CameraFeedbackConfig cfg;
  cfg.mode = mode;
  cfg.timing.frame_period = 1.0 / setup.synthetic.frame_rate;
  cfg.timing.exposure = setup.synthetic.exposure;
  cfg.timing.latency = setup.synthetic.latency;
  cfg.on_lost = lost_policy(setup.on_lost);
  cfg.max_blind = setup.max_blind;
  cfg.max_period = max_period;
  cfg.camera_thread = camera_thread;
  cfg.loop_period = max_period;  // armop serve builds a run's camera for the run's period
  // Below the serve loop's SCHED_FIFO 40, above the HTTP, writer and planner threads.
  if (camera_thread) cfg.camera_thread_priority = 30;
  VisionFeedback v;
  v.camera = std::make_unique<SyntheticJointCamera>(setup, scene.robot);
  v.backend = std::make_unique<control::CameraFeedback>(robot, *v.camera, cfg, encoders);
  char buf[200];
  std::snprintf(buf, sizeof buf, "synthetic camera %dx%d at %.0f fps, latency %.1f ms, on_lost %s",
                setup.model.intrinsics.width, setup.model.intrinsics.height,
                setup.synthetic.frame_rate, setup.synthetic.latency * 1e3,
                control::to_string(cfg.on_lost));
  if (cfg.on_lost == control::LostFramePolicy::Hold) {
    const std::size_t n = std::strlen(buf);
    std::snprintf(buf + n, sizeof buf - n, " (max_blind %.0f ms)", cfg.max_blind * 1e3);
  }
  if (camera_thread) {
    const std::size_t n = std::strlen(buf);
    std::snprintf(buf + n, sizeof buf - n, ", on its own thread");
  }
  v.description = buf;
  return v;
}

}  // namespace armop
