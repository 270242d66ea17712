#pragma once
// Where frames come from: OpenCV VideoCapture (V4L2, GStreamer, video files, image sequences) and
// GenICam cameras through Aravis. Each frame carries the time of the middle of its exposure.
#include <opencv2/core.hpp>
#include <cstdint>
#include <memory>
#include <string>

#include "armop/vision/camera_setup.hpp"

namespace armop::vision {

struct Frame {
  cv::Mat bgr;             ///< 8-bit BGR
  double t = 0;            ///< middle of exposure [s] (the source's clock; see describe())
  double exposure = 0;     ///< exposure time [s]
  std::uint64_t index = 0; ///< frame number from the source's start
};

class CameraSource {
 public:
  virtual ~CameraSource() = default;
  /// false: no frame (end of file, timeout); the reason is in last_error().
  virtual bool grab(Frame& out) = 0;
  virtual std::string describe() const = 0;
  virtual std::string last_error() const { return {}; }
};

/// Opens a camera by spec:
///   v4l2:DEV       V4L2 device index ("0") or path ("/dev/video0")
///   gst:PIPELINE   a GStreamer pipeline ending in appsink
///   file:VIDEO     a video file; file:GLOB an image sequence ("dir/*.png", sorted by name)
///   aravis:NAME    a GenICam camera (USB3 / GigE Vision) by Aravis device id ("" or "any": first),
///                  settings as a query: aravis:NAME?exposure=0.002&gain=3&fps=166&roi=0,0,968,608
///                  &format=BayerRG8&timeout=1 (exposure, timeout [s]; gain [dB]; roi x,y,w,h [px])
/// The synthetic camera is not a source here: it needs the plant's state (SyntheticCamera).
/// Throws armop::Error (NotFound / Io / InvalidRequest) naming the spec.
std::unique_ptr<CameraSource> open_camera(const std::string& spec, const CameraSetup& setup);

/// Aravis settings applied through GenICam features on open (0 / empty: leave the camera's).
struct AravisSettings {
  double exposure = 0;   ///< ExposureTime [s]
  double gain = -1;      ///< Gain [dB] (< 0: leave)
  double frame_rate = 0; ///< AcquisitionFrameRate [1/s]
  int roi_x = 0, roi_y = 0, roi_width = 0, roi_height = 0;  ///< [px] (width 0: full sensor)
  std::string pixel_format;  ///< e.g. "BayerRG8", "Mono8" (empty: leave)
  double timeout = 1.0;      ///< grab timeout [s]
};
/// The cv::cvtColor code turning a GenICam 8-bit Bayer frame ("BayerRG8", "BayerBG8", "BayerGR8",
/// "BayerGB8") into BGR; -1 for any other format.
int opencv_bayer_code(const std::string& genicam_pixel_format);
/// Whether this build has Aravis support.
bool aravis_available();
/// open_camera("aravis:NAME") with explicit settings.
std::unique_ptr<CameraSource> open_aravis_camera(const std::string& name,
                                                 const AravisSettings& settings);

}  // namespace armop::vision
