#include "armop/server/camera_service.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <thread>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/vision/camera_source.hpp"
#include "armop/vision/marker_tracker.hpp"
#include "armop/vision/synthetic_camera.hpp"

namespace armop {
namespace {

using SteadyClock = std::chrono::steady_clock;

double seconds_since(SteadyClock::time_point t0) {
  return std::chrono::duration<double>(SteadyClock::now() - t0).count();
}

// Where frames come from, behind one call: the camera thread's only view of the camera.
class FrameProducer {
 public:
  virtual ~FrameProducer() = default;
  /// The next frame; false when there is none now (the reason in error()). May wait for it;
  /// returns early once `stop` is set. `acquire`: what getting the frame cost [s] (the render,
  /// or a camera's grab), not the wait for its turn.
  virtual bool next(vision::Frame& out, const std::atomic<bool>& stop, double& acquire) = 0;
  virtual std::string describe() const = 0;
  virtual std::string error() const { return {}; }
};

// The synthetic camera renders the plant's TRUE state as the loop last published it, paced at the
// preview's rate (the camera's own rate when lower). Motion blur from the velocity over the
// exposure.
class SyntheticProducer final : public FrameProducer {
 public:
  SyntheticProducer(const vision::CameraSetup& setup, const RobotParams& model,
                    ArmTruthReader truth, double max_rate)
      : camera_(setup, model, setup.synthetic.seed),
        truth_(std::move(truth)),
        exposure_(setup.synthetic.exposure),
        period_(1.0 / std::max(1e-3, std::min(setup.synthetic.frame_rate, max_rate))),
        rate_(setup.synthetic.frame_rate),
        size_(std::to_string(setup.model.intrinsics.width) + "x" +
              std::to_string(setup.model.intrinsics.height)) {}

  bool next(vision::Frame& out, const std::atomic<bool>& stop, double& acquire) override {
    // Sleep in short slices so that stop() is prompt.
    const auto due = last_ + std::chrono::duration_cast<SteadyClock::duration>(
                                 std::chrono::duration<double>(period_));
    while (SteadyClock::now() < due && !stop.load(std::memory_order_relaxed)) {
      std::this_thread::sleep_for(
          std::min<SteadyClock::duration>(due - SteadyClock::now(), std::chrono::milliseconds(20)));
    }
    if (stop.load(std::memory_order_relaxed)) return false;
    last_ = SteadyClock::now();
    const ArmTruth a = truth_();
    const Vec2 half = 0.5 * exposure_ * a.qd;
    camera_.render(a.q - half, a.q + half, a.t, out);
    acquire = seconds_since(last_);
    out.index = index_++;
    return true;
  }
  std::string describe() const override {
    char buf[128];
    std::snprintf(buf, sizeof buf, "synthetic camera %s (%.0f frames/s, rendered at %.0f/s)",
                  size_.c_str(), rate_, 1.0 / period_);
    return buf;
  }

 private:
  vision::SyntheticCamera camera_;
  ArmTruthReader truth_;
  double exposure_, period_, rate_;
  std::string size_;
  SteadyClock::time_point last_{};
  std::uint64_t index_ = 0;
};

// A real camera (V4L2, GStreamer, file, Aravis): its grab waits for the frame.
class DeviceProducer final : public FrameProducer {
 public:
  explicit DeviceProducer(std::unique_ptr<vision::CameraSource> source)
      : source_(std::move(source)) {}
  bool next(vision::Frame& out, const std::atomic<bool>& stop, double& acquire) override {
    const auto t0 = SteadyClock::now();
    if (source_->grab(out)) {
      acquire = seconds_since(t0);
      return true;
    }
    // No frame (end of a file sequence, a timeout): try again a little later.
    for (int i = 0; i < 10 && !stop.load(std::memory_order_relaxed); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }
  std::string describe() const override { return source_->describe(); }
  std::string error() const override { return source_->last_error(); }

 private:
  std::unique_ptr<vision::CameraSource> source_;
};

// Exponential mean over about the last 1/alpha frames: the status shows what a frame costs now,
// not since the start.
struct RunningMean {
  double value = 0;
  bool any = false;
  void add(double x, double alpha = 0.1) {
    value = any ? value + alpha * (x - value) : x;
    any = true;
  }
};

// Real cameras through vision::open_camera; its errors name the spec, here also the flag.
std::unique_ptr<vision::CameraSource> open_device(const std::string& spec,
                                                  const vision::CameraSetup& setup) {
  try {
    return vision::open_camera(spec, setup);
  } catch (const Error& e) {
    throw Error(e.kind(), "camera", e.what());
  }
}

// A token for the API (vision::to_string says it in words).
const char* status_token(vision::MeasureStatus s) {
  switch (s) {
    case vision::MeasureStatus::Ok:
      return "ok";
    case vision::MeasureStatus::MarkerLost:
      return "marker_lost";
    case vision::MeasureStatus::Ambiguous:
      return "ambiguous";
  }
  return "?";
}

}  // namespace

std::string scene_camera_source(const Scene& scene) {
  return scene.camera ? camera_setup_of(scene).source : "none";
}

struct CameraService::Worker {
  Worker(const Scene& scene, const CameraServiceOptions& options, ArmTruthReader truth)
      : setup(camera_setup_of(scene)),
        model(scene.robot),
        spec(options.spec),
        tracker(setup, model) {
    if (spec == "synthetic") {
      producer = std::make_unique<SyntheticProducer>(setup, model, std::move(truth),
                                                     options.max_synthetic_rate);
    } else {
      producer = std::make_unique<DeviceProducer>(open_device(spec, setup));
    }
    description = producer->describe();
    thread = std::thread([this] { run(); });
  }

  void run();

  // Fixed after construction.
  vision::CameraSetup setup;
  RobotParams model;
  std::string spec;
  std::string description;
  std::unique_ptr<FrameProducer> producer;  // camera thread
  vision::MarkerTracker tracker;            // camera thread
  vision::Frame frame;                      // camera thread

  // The latest-frame slot and the figures (camera thread writes, readers copy out).
  mutable std::mutex mutex;
  cv::Mat latest;
  // The last JPEG of each kind (plain, annotated) and the frame it shows: a snapshot request for
  // a frame already encoded is a copy, not a 7 MB clone and an encode (under load most are).
  // jpeg_mutex is held while encoding, so concurrent requests for a new frame encode it once.
  mutable std::mutex jpeg_mutex;
  mutable std::uint64_t jpeg_frame[2] = {0, 0};
  mutable std::string jpeg_cache[2];
  vision::VisionMeasurement measurement;
  std::string reason;  // measurement.reason, owned (the tracker's text lives until its next frame)
  std::uint64_t frames = 0, lost = 0;
  double frame_t = 0;
  std::string last_error;
  RunningMean acquire, convert, threshold, morphology, centroids, pose, interval;

  std::atomic<bool> quit{false};
  std::thread thread;
};

void CameraService::Worker::run() {
  auto last_frame = SteadyClock::now();
  bool first = true;
  while (!quit.load(std::memory_order_relaxed)) {
    double acquired = 0;
    if (!producer->next(frame, quit, acquired)) {
      const std::string why = producer->error();
      if (!why.empty()) {
        std::lock_guard<std::mutex> lock(mutex);
        last_error = why;
      }
      continue;
    }
    const vision::VisionMeasurement& m = tracker.measure(frame, nullptr);
    const auto now = SteadyClock::now();
    std::lock_guard<std::mutex> lock(mutex);
    frame.bgr.copyTo(latest);  // reuses the slot's buffer once it has the frame's size
    measurement = m;
    reason = m.reason != nullptr ? m.reason : "";
    measurement.reason = "";
    frame_t = frame.t;
    ++frames;
    if (!m.ok()) ++lost;
    last_error.clear();
    acquire.add(acquired);
    convert.add(m.times.convert);
    threshold.add(m.times.threshold);
    morphology.add(m.times.morphology);
    centroids.add(m.times.centroids);
    pose.add(m.times.pose);
    if (!first) interval.add(std::chrono::duration<double>(now - last_frame).count());
    first = false;
    last_frame = now;
  }
}

CameraService::CameraService(const Scene& scene, const CameraServiceOptions& options,
                             ArmTruthReader truth)
    : impl_(std::make_unique<Worker>(scene, options, std::move(truth))) {}

CameraService::~CameraService() { stop(); }

void CameraService::stop() {
  impl_->quit.store(true, std::memory_order_relaxed);
  if (impl_->thread.joinable()) impl_->thread.join();
}

CameraReport CameraService::status() const {
  const Worker& s = *impl_;
  std::lock_guard<std::mutex> lock(s.mutex);
  const vision::VisionMeasurement& m = s.measurement;
  CameraReport r;
  r.source = s.spec;
  r.description = s.description;
  r.width = s.latest.empty() ? s.setup.model.intrinsics.width : s.latest.cols;
  r.height = s.latest.empty() ? s.setup.model.intrinsics.height : s.latest.rows;
  r.frames = s.frames;
  r.lost = s.lost;
  r.frame_rate = s.interval.any && s.interval.value > 0 ? 1.0 / s.interval.value : 0.0;
  r.last_error = s.last_error;
  if (s.frames == 0) return r;
  CameraReport::Measurement& mm = r.measurement.emplace();
  mm.status = status_token(m.status);
  mm.ok = m.ok();
  mm.reason = s.reason;
  mm.t = s.frame_t;
  if (m.ok()) mm.q = m.q;
  mm.tracked = m.tracked;
  mm.residual = m.residual;
  for (std::size_t i = 0; i < 3; ++i) {
    if (m.found[i]) mm.markers[i] = m.pixels[i];
  }
  r.times = CameraReport::Times{s.acquire.value,    s.convert.value,   s.threshold.value,
                                s.morphology.value, s.centroids.value, s.pose.value};
  return r;
}

std::optional<std::string> CameraService::snapshot_jpeg(bool annotate) const {
  const Worker& s = *impl_;
  const int kind = annotate ? 1 : 0;
  std::lock_guard<std::mutex> encoding(s.jpeg_mutex);
  cv::Mat image;
  vision::VisionMeasurement m;
  std::string reason;
  std::uint64_t frame = 0;
  {
    std::lock_guard<std::mutex> lock(s.mutex);
    if (s.latest.empty()) return std::nullopt;
    frame = s.frames;
    if (frame == s.jpeg_frame[kind]) return s.jpeg_cache[kind];
    image = s.latest.clone();  // encoded outside the lock: the camera thread goes on meanwhile
    m = s.measurement;
    reason = s.reason;
  }
  if (annotate) {
    m.reason = reason.c_str();
    vision::annotate(image, m, s.setup, s.model);
  }
  std::vector<unsigned char> jpeg;
  if (!cv::imencode(".jpg", image, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85})) {
    throw Error(ErrorKind::Io, "camera", "encoding the frame as JPEG failed");
  }
  s.jpeg_cache[kind].assign(jpeg.begin(), jpeg.end());
  s.jpeg_frame[kind] = frame;
  return s.jpeg_cache[kind];
}

CameraService::CycleTimes CameraService::cycle_times() const {
  const Worker& s = *impl_;
  std::lock_guard<std::mutex> lock(s.mutex);
  if (s.frames == 0) return {};
  return {s.acquire.value + s.convert.value,
          s.threshold.value + s.morphology.value + s.centroids.value + s.pose.value};
}

}  // namespace armop
