#pragma once
// The operator server's camera (`armop serve --camera`): a thread of its own grabs frames (a real
// camera through vision::open_camera, or the synthetic camera rendering the plant's true state at
// the frame time), measures each with the marker tracker, and leaves the newest frame and its
// measurement in a latest-frame slot that HTTP handlers read (GET /api/camera/snapshot.jpg, the
// status' camera block). The control loop never waits for it: the synthetic camera reads the
// arm's state through a lock-free snapshot the loop publishes anyway, and nothing the loop does
// touches the slot's mutex.
//
// Thread safety: every public member may be called from any thread.
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "armop/model/types.hpp"
#include "armop/server/scene.hpp"

namespace armop {

/// The arm as it really is at the moment of the call (the synthetic camera's subject).
struct ArmTruth {
  double t = 0;            ///< plant time [s]
  Vec2 q = Vec2::Zero();   ///< TRUE link angles [rad] (encoder reading + the plant's offsets)
  Vec2 qd = Vec2::Zero();  ///< joint velocities [rad/s] (for the motion blur)
};
/// Must not block: it reads the loop's published state.
using ArmTruthReader = std::function<ArmTruth()>;

struct CameraServiceOptions {
  /// synthetic | v4l2:DEV | aravis:NAME | file:GLOB | gst:PIPELINE
  std::string spec = "synthetic";
  /// The synthetic camera renders at most this many frames per second (a full-size frame costs
  /// ~10 ms of a core; the preview and the status need far fewer than the camera's 166/s).
  double max_synthetic_rate = 10.0;
};

/// The scene's camera.source, or "none" when the scene has no camera section.
std::string scene_camera_source(const Scene& scene);

class CameraService {
 public:
  /// Opens the camera and starts its thread. `truth` is needed by the synthetic camera only.
  /// Throws armop::Error naming the spec (field "camera") when the camera cannot be opened.
  CameraService(const Scene& scene, const CameraServiceOptions& options, ArmTruthReader truth);
  /// stop().
  ~CameraService();
  CameraService(const CameraService&) = delete;
  CameraService& operator=(const CameraService&) = delete;

  /// Ends the camera thread. Idempotent.
  void stop();

  /// The status' camera block: source, image size, frame rate, frames, the last measurement
  /// (angles, marker pixels, status) and the per-stage image processing times.
  nlohmann::json status() const;

  /// The newest frame as JPEG; with `annotate` the detected markers, the measured skeleton and
  /// angles drawn on it (vision::annotate). nullopt before the first frame.
  std::optional<std::string> snapshot_jpeg(bool annotate) const;

  /// Mean time per frame [s] of acquisition (grab or render, plus the colour conversion) and of
  /// image processing (threshold, morphology, centroids, pose), over the recent frames; 0 before
  /// the first frame.
  struct CycleTimes {
    double acquisition = 0, processing = 0;
  };
  CycleTimes cycle_times() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace armop
