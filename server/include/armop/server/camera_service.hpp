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
#include <array>
#include <cstdint>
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

/// The status' camera block as data (server/src/http/documents.cpp writes it).
struct CameraReport {
  std::string source, description;
  int width = 0, height = 0;
  std::uint64_t frames = 0, lost = 0;
  double frame_rate = 0;  ///< [1/s], 0 before two frames
  std::string last_error;
  /// The newest frame's measurement (none before the first frame).
  struct Measurement {
    const char* status = "";  ///< a token: ok | marker_lost | ...
    bool ok = false;
    std::string reason;
    double t = 0;
    std::optional<Vec2> q;  ///< the measured angles, when ok
    bool tracked = false;
    double residual = 0;
    std::array<std::optional<Vec2>, 3> markers;  ///< pixel of each marker found
  };
  std::optional<Measurement> measurement;
  /// Mean per-stage times [s] over the recent frames (none before the first frame).
  struct Times {
    double acquire = 0, convert = 0, threshold = 0, morphology = 0, centroids = 0, pose = 0;
  };
  std::optional<Times> times;
};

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
  CameraReport status() const;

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
  struct Worker;
  std::unique_ptr<Worker> impl_;
};

}  // namespace armop
