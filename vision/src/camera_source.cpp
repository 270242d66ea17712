// OpenCV VideoCapture sources (V4L2, GStreamer, video files) and image sequences; open_camera's
// dispatch on the spec's prefix. Aravis lives in aravis_source.cpp.
#include "armop/vision/camera_source.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "armop/model/error.hpp"

namespace armop::vision {

namespace detail {
std::unique_ptr<CameraSource> open_aravis_spec(const std::string& rest);  // aravis_source.cpp
}

namespace {

double monotonic_now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Any 8-bit frame as BGR (grey cameras, BGRA from some GStreamer sinks).
void to_bgr(const cv::Mat& in, cv::Mat& out) {
  if (in.type() == CV_8UC3) {
    if (in.data != out.data) in.copyTo(out);
  } else if (in.type() == CV_8UC1) {
    cv::cvtColor(in, out, cv::COLOR_GRAY2BGR);
  } else if (in.type() == CV_8UC4) {
    cv::cvtColor(in, out, cv::COLOR_BGRA2BGR);
  } else {
    cv::Mat eight;
    in.convertTo(eight, CV_8U, in.depth() == CV_16U ? 1.0 / 257.0 : 1.0);
    to_bgr(eight, out);
  }
}

/// A live VideoCapture (V4L2 or GStreamer): frames are stamped with the host's monotonic clock
/// when they arrive, minus half the exposure (the middle of the exposure, the driver's transfer
/// time not counted).
class LiveCapture final : public CameraSource {
 public:
  LiveCapture(cv::VideoCapture cap, std::string what) : cap_(std::move(cap)), what_(std::move(what)) {
    // V4L2 reports exposure_absolute in 100 us units; other backends leave it 0 or negative.
    const double e = cap_.get(cv::CAP_PROP_EXPOSURE);
    if (cap_.getBackendName() == "V4L2" && e > 0) exposure_ = e * 1e-4;
  }
  bool grab(Frame& out) override {
    if (!cap_.read(raw_) || raw_.empty()) {
      error_ = what_ + ": no frame (device closed or timed out)";
      return false;
    }
    const double arrived = monotonic_now();
    to_bgr(raw_, out.bgr);
    out.exposure = exposure_;
    out.t = arrived - 0.5 * exposure_;
    out.index = index_++;
    return true;
  }
  std::string describe() const override {
    return what_ + " (" + cap_.getBackendName() + ", " + std::to_string(int(cap_.get(cv::CAP_PROP_FRAME_WIDTH))) +
           "x" + std::to_string(int(cap_.get(cv::CAP_PROP_FRAME_HEIGHT))) +
           ", times: host monotonic clock at arrival)";
  }
  std::string last_error() const override { return error_; }

 private:
  cv::VideoCapture cap_;
  std::string what_, error_;
  cv::Mat raw_;
  double exposure_ = 0;
  std::uint64_t index_ = 0;
};

/// A recorded video: frame i is stamped with the container's time of that frame (i / fps when
/// the container has none); the exposure is the scene camera's nominal one.
class VideoFile final : public CameraSource {
 public:
  VideoFile(cv::VideoCapture cap, std::string path, double exposure)
      : cap_(std::move(cap)), path_(std::move(path)), exposure_(exposure) {
    fps_ = cap_.get(cv::CAP_PROP_FPS);
  }
  bool grab(Frame& out) override {
    const double pos_ms = cap_.get(cv::CAP_PROP_POS_MSEC);
    if (!cap_.read(raw_) || raw_.empty()) {
      error_ = path_ + ": end of video after " + std::to_string(index_) + " frames";
      return false;
    }
    to_bgr(raw_, out.bgr);
    out.t = fps_ > 0 ? static_cast<double>(index_) / fps_ : pos_ms * 1e-3;
    out.exposure = exposure_;
    out.index = index_++;
    return true;
  }
  std::string describe() const override {
    return "video " + path_ + " (" + cap_.getBackendName() + ", " + std::to_string(fps_) +
           " frames/s, times: frame index / fps)";
  }
  std::string last_error() const override { return error_; }

 private:
  cv::VideoCapture cap_;
  std::string path_, error_;
  cv::Mat raw_;
  double exposure_, fps_ = 0;
  std::uint64_t index_ = 0;
};

/// Image files matching a glob, in name order; frame i at i / frame_rate (the scene camera's).
class ImageSequence final : public CameraSource {
 public:
  ImageSequence(std::vector<cv::String> files, std::string pattern, double frame_rate,
                double exposure)
      : files_(std::move(files)), pattern_(std::move(pattern)), rate_(frame_rate),
        exposure_(exposure) {}
  bool grab(Frame& out) override {
    if (next_ >= files_.size()) {
      error_ = pattern_ + ": end of the image sequence after " + std::to_string(files_.size()) +
               " images";
      return false;
    }
    const std::string& file = files_[next_];
    raw_ = cv::imread(file, cv::IMREAD_UNCHANGED);
    if (raw_.empty()) {
      error_ = file + ": cannot read the image (not an image, or corrupt)";
      ++next_;
      return false;
    }
    to_bgr(raw_, out.bgr);
    out.t = static_cast<double>(next_) / rate_;
    out.exposure = exposure_;
    out.index = next_++;
    return true;
  }
  std::string describe() const override {
    return "image sequence " + pattern_ + " (" + std::to_string(files_.size()) + " images at " +
           std::to_string(rate_) + " frames/s)";
  }
  std::string last_error() const override { return error_; }

 private:
  std::vector<cv::String> files_;
  std::string pattern_, error_;
  cv::Mat raw_;
  double rate_, exposure_;
  std::size_t next_ = 0;
};

bool is_glob(const std::string& s) { return s.find_first_of("*?[") != std::string::npos; }

bool all_digits(const std::string& s) {
  return !s.empty() && s.find_first_not_of("0123456789") == std::string::npos;
}

std::unique_ptr<CameraSource> open_file(const std::string& what, const CameraSetup& setup) {
  if (is_glob(what)) {
    std::vector<cv::String> files;
    try {
      cv::glob(what, files, false);
    } catch (const cv::Exception&) {
      files.clear();
    }
    if (files.empty()) {
      throw Error(ErrorKind::NotFound, "camera", "file:" + what + ": no image matches");
    }
    return std::make_unique<ImageSequence>(std::move(files), what, setup.synthetic.frame_rate,
                                           setup.synthetic.exposure);
  }
  if (!std::filesystem::is_regular_file(what)) {
    throw Error(ErrorKind::NotFound, "camera", "file:" + what + ": no such video file");
  }
  cv::VideoCapture cap;
  try {
    cap.open(what, cv::CAP_ANY);
  } catch (const cv::Exception&) {
  }
  if (!cap.isOpened()) {
    throw Error(ErrorKind::NotFound, "camera",
                "file:" + what + ": cannot open the video (missing, or no decoder for it)");
  }
  return std::make_unique<VideoFile>(std::move(cap), what, setup.synthetic.exposure);
}

}  // namespace

std::unique_ptr<CameraSource> open_camera(const std::string& spec, const CameraSetup& setup) {
  const std::size_t colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  const std::string rest = colon == std::string::npos ? "" : spec.substr(colon + 1);
  if (kind == "synthetic") {
    throw Error(ErrorKind::InvalidRequest, "camera",
                "the synthetic camera renders the simulated arm (vision::SyntheticCamera); it is "
                "not a device to open");
  }
  if (colon == std::string::npos) {
    throw Error(ErrorKind::InvalidRequest, "camera",
                "camera '" + spec + "': expected v4l2:DEV, aravis:NAME, file:VIDEO|GLOB or gst:PIPELINE");
  }
  if (kind == "file") return open_file(rest, setup);
  if (kind == "aravis") return detail::open_aravis_spec(rest);
  cv::VideoCapture cap;
  try {
    if (kind == "v4l2") {
      if (all_digits(rest)) {
        cap.open(std::stoi(rest), cv::CAP_V4L2);
      } else {
        cap.open(rest, cv::CAP_V4L2);
      }
    } else if (kind == "gst") {
      cap.open(rest, cv::CAP_GSTREAMER);
    } else {
      throw Error(ErrorKind::InvalidRequest, "camera",
                  "camera '" + spec + "': unknown kind '" + kind +
                      "' (expected v4l2, aravis, file or gst)");
    }
  } catch (const cv::Exception& e) {
    throw Error(ErrorKind::Io, "camera", spec + ": " + e.err);
  }
  if (!cap.isOpened()) {
    throw Error(ErrorKind::NotFound, "camera",
                spec + ": cannot open (no such device, busy, or this OpenCV has no " +
                    (kind == "gst" ? "GStreamer" : "V4L2") + " support)");
  }
  return std::make_unique<LiveCapture>(std::move(cap), spec);
}

}  // namespace armop::vision
