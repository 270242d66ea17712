// GenICam cameras (USB3 Vision, GigE Vision) through Aravis: settings as GenICam features, a
// small ring of stream buffers, Bayer/mono/RGB to BGR.
#include <chrono>
#include <cstdlib>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "armop/model/error.hpp"
#include "armop/vision/camera_source.hpp"

#ifdef ARMOP_HAVE_ARAVIS
#include <arv.h>
#endif

namespace armop::vision {

#ifdef ARMOP_HAVE_ARAVIS
namespace {

constexpr int kStreamBuffers = 8;

std::string take_message(GError*& e) {
  std::string m = e && e->message ? e->message : "unknown Aravis error";
  g_clear_error(&e);
  return m;
}

int bayer_code(ArvPixelFormat f) {
  switch (f) {
    case ARV_PIXEL_FORMAT_BAYER_RG_8:
      return opencv_bayer_code("BayerRG8");
    case ARV_PIXEL_FORMAT_BAYER_BG_8:
      return opencv_bayer_code("BayerBG8");
    case ARV_PIXEL_FORMAT_BAYER_GR_8:
      return opencv_bayer_code("BayerGR8");
    case ARV_PIXEL_FORMAT_BAYER_GB_8:
      return opencv_bayer_code("BayerGB8");
    default:
      return -1;
  }
}

double monotonic_now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

class AravisSource final : public CameraSource {
 public:
  AravisSource(const std::string& name, const AravisSettings& s) : settings_(s) {
    GError* e = nullptr;
    camera_ = arv_camera_new(name.empty() || name == "any" ? nullptr : name.c_str(), &e);
    if (!camera_) {
      throw Error(ErrorKind::NotFound, "camera",
                  "aravis:" + name + ": no such camera (" + take_message(e) + ")");
    }
    name_ = name;
    try {
      start();
    } catch (...) {
      release();
      throw;
    }
  }
  ~AravisSource() override { release(); }
  AravisSource(const AravisSource&) = delete;
  AravisSource& operator=(const AravisSource&) = delete;

  void start() {
    GError* e = nullptr;
    configure();
    if (arv_camera_is_gv_device(camera_)) {
      // The packet socket (a raw socket on the interface, Aravis' fast path) receives nothing on
      // loopback, where the fake and emulated cameras live; sockets of the IP stack do.
      GInetAddress* address =
          g_inet_socket_address_get_address(G_INET_SOCKET_ADDRESS(arv_gv_device_get_device_address(
              ARV_GV_DEVICE(arv_camera_get_device(camera_)))));
      if (g_inet_address_get_is_loopback(address)) {
        arv_camera_gv_set_stream_options(camera_, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
      }
    }
    const guint payload = arv_camera_get_payload(camera_, &e);
    check(e, "the payload size");
    stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &e);
    check(e, "the stream");
    if (!stream_) throw Error(ErrorKind::Io, "camera", "aravis:" + name_ + ": no stream");
    for (int i = 0; i < kStreamBuffers; ++i) {
      arv_stream_push_buffer(stream_, arv_buffer_new(payload, nullptr));
    }
    arv_camera_start_acquisition(camera_, &e);
    check(e, "the acquisition start");
    exposure_ = arv_camera_is_exposure_time_available(camera_, &e)
                    ? arv_camera_get_exposure_time(camera_, &e) * 1e-6
                    : 0.0;
    g_clear_error(&e);
  }

  void release() {
    if (camera_) {
      GError* e = nullptr;
      arv_camera_stop_acquisition(camera_, &e);
      g_clear_error(&e);
    }
    if (stream_) g_object_unref(stream_);
    if (camera_) g_object_unref(camera_);
    stream_ = nullptr;
    camera_ = nullptr;
  }

  bool grab(Frame& out) override {
    const auto timeout_us = static_cast<guint64>(settings_.timeout * 1e6);
    ArvBuffer* b = arv_stream_timeout_pop_buffer(stream_, timeout_us);
    if (!b) {
      error_ = "aravis:" + name_ + ": no frame within " + std::to_string(settings_.timeout) + " s";
      return false;
    }
    const double arrived = monotonic_now();
    const bool ok = arv_buffer_get_status(b) == ARV_BUFFER_STATUS_SUCCESS && convert(b, out.bgr);
    if (!ok && error_.empty()) {
      error_ = "aravis:" + name_ + ": incomplete frame (status " +
               std::to_string(int(arv_buffer_get_status(b))) + ")";
    }
    arv_stream_push_buffer(stream_, b);
    if (!ok) return false;
    error_.clear();
    out.exposure = exposure_;
    out.t = arrived - 0.5 * exposure_;
    out.index = index_++;
    return true;
  }
  std::string describe() const override {
    GError* e = nullptr;
    const char* vendor = arv_camera_get_vendor_name(camera_, &e);
    g_clear_error(&e);
    const char* model = arv_camera_get_model_name(camera_, &e);
    g_clear_error(&e);
    const char* format = arv_camera_get_pixel_format_as_string(camera_, &e);
    g_clear_error(&e);
    int x = 0, y = 0, w = 0, h = 0;
    arv_camera_get_region(camera_, &x, &y, &w, &h, &e);
    g_clear_error(&e);
    std::ostringstream s;
    s << "aravis " << (vendor ? vendor : "?") << " " << (model ? model : "?") << " (" << w << "x"
      << h << "+" << x << "+" << y << ", " << (format ? format : "?") << ", exposure "
      << exposure_ * 1e3 << " ms, times: host monotonic clock at arrival)";
    return s.str();
  }
  std::string last_error() const override { return error_; }

 private:
  // Throws (and frees e) when the last call failed; `what` names the feature or step.
  void check(GError*& e, const char* what) {
    if (e) {
      const std::string m = take_message(e);
      throw Error(ErrorKind::Io, "camera", "aravis:" + name_ + ": " + what + " failed (" + m + ")");
    }
  }

  void configure() {
    GError* e = nullptr;
    if (!settings_.pixel_format.empty()) {
      arv_camera_set_pixel_format_from_string(camera_, settings_.pixel_format.c_str(), &e);
      check(e, "setting PixelFormat");
    }
    if (settings_.roi_width > 0 && settings_.roi_height > 0) {
      arv_camera_set_region(camera_, settings_.roi_x, settings_.roi_y, settings_.roi_width,
                            settings_.roi_height, &e);
      check(e, "setting the region of interest (OffsetX/Y, Width, Height)");
    }
    if (settings_.exposure > 0) {
      arv_camera_set_exposure_time_auto(camera_, ARV_AUTO_OFF, &e);
      g_clear_error(&e);  // not every camera has ExposureAuto
      arv_camera_set_exposure_time(camera_, settings_.exposure * 1e6, &e);
      check(e, "setting ExposureTime");
    }
    if (settings_.gain >= 0) {
      arv_camera_set_gain_auto(camera_, ARV_AUTO_OFF, &e);
      g_clear_error(&e);
      arv_camera_set_gain(camera_, settings_.gain, &e);
      check(e, "setting Gain");
    }
    if (settings_.frame_rate > 0) {
      arv_camera_set_frame_rate(camera_, settings_.frame_rate, &e);
      check(e, "setting AcquisitionFrameRate");
    }
    arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, &e);
    check(e, "setting AcquisitionMode");
  }

  bool convert(ArvBuffer* b, cv::Mat& bgr) {
    std::size_t size = 0;
    const void* data = arv_buffer_get_data(b, &size);
    const int w = arv_buffer_get_image_width(b), h = arv_buffer_get_image_height(b);
    const ArvPixelFormat f = arv_buffer_get_image_pixel_format(b);
    const int bits = ARV_PIXEL_FORMAT_BIT_PER_PIXEL(f);
    if (!data || w <= 0 || h <= 0 || size < static_cast<std::size_t>(w) * h * bits / 8) {
      error_ = "aravis:" + name_ + ": frame smaller than its size says";
      return false;
    }
    void* p = const_cast<void*>(data);
    if (const int code = bayer_code(f); code >= 0) {
      cv::cvtColor(cv::Mat(h, w, CV_8UC1, p), bgr, code);
    } else if (f == ARV_PIXEL_FORMAT_MONO_8) {
      cv::cvtColor(cv::Mat(h, w, CV_8UC1, p), bgr, cv::COLOR_GRAY2BGR);
    } else if (f == ARV_PIXEL_FORMAT_MONO_16) {
      cv::Mat eight;
      cv::Mat(h, w, CV_16UC1, p).convertTo(eight, CV_8U, 1.0 / 257.0);
      cv::cvtColor(eight, bgr, cv::COLOR_GRAY2BGR);
    } else if (f == ARV_PIXEL_FORMAT_RGB_8_PACKED) {
      cv::cvtColor(cv::Mat(h, w, CV_8UC3, p), bgr, cv::COLOR_RGB2BGR);
    } else if (f == ARV_PIXEL_FORMAT_BGR_8_PACKED) {
      cv::Mat(h, w, CV_8UC3, p).copyTo(bgr);
    } else {
      error_ = "aravis:" + name_ + ": pixel format 0x" + std::to_string(unsigned(f)) +
               " is not supported (use Mono8, Mono16, RGB8, BGR8 or an 8-bit Bayer format)";
      return false;
    }
    return true;
  }

  AravisSettings settings_;
  std::string name_, error_;
  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  double exposure_ = 0;
  std::uint64_t index_ = 0;
};

}  // namespace

bool aravis_available() { return true; }

std::unique_ptr<CameraSource> open_aravis_camera(const std::string& name,
                                                 const AravisSettings& settings) {
  return std::make_unique<AravisSource>(name, settings);
}
#else
bool aravis_available() { return false; }

std::unique_ptr<CameraSource> open_aravis_camera(const std::string& name, const AravisSettings&) {
  throw Error(ErrorKind::NotFound, "camera",
              "aravis:" + name + ": this build has no Aravis support (install libaravis-dev)");
}
#endif

int opencv_bayer_code(const std::string& f) {
  // OpenCV names a Bayer pattern by the second row's second and third pixels, GenICam by the
  // first row's first two: GenICam RG (R at the top-left) is OpenCV's BG.
  if (f == "BayerRG8") return cv::COLOR_BayerBG2BGR;
  if (f == "BayerBG8") return cv::COLOR_BayerRG2BGR;
  if (f == "BayerGR8") return cv::COLOR_BayerGB2BGR;
  if (f == "BayerGB8") return cv::COLOR_BayerGR2BGR;
  return -1;
}

namespace detail {

// "NAME[?key=value&...]" with exposure [s], gain [dB], fps, roi=x,y,w,h, format, timeout [s].
std::unique_ptr<CameraSource> open_aravis_spec(const std::string& rest) {
  const std::size_t q = rest.find('?');
  const std::string name = rest.substr(0, q);
  AravisSettings s;
  if (q != std::string::npos) {
    std::istringstream in(rest.substr(q + 1));
    std::string item;
    while (std::getline(in, item, '&')) {
      const std::size_t eq = item.find('=');
      const std::string key = item.substr(0, eq), value = eq == std::string::npos ? "" : item.substr(eq + 1);
      char* end = nullptr;
      const double number = std::strtod(value.c_str(), &end);
      const bool numeric = !value.empty() && end && *end == '\0';
      auto bad = [&] {
        return Error(ErrorKind::InvalidRequest, "camera",
                     "aravis:" + rest + ": bad setting '" + item +
                         "' (expected exposure=S, gain=DB, fps=HZ, roi=X,Y,W,H, format=NAME, "
                         "timeout=S)");
      };
      if (key == "exposure" && numeric && number > 0) {
        s.exposure = number;
      } else if (key == "gain" && numeric && number >= 0) {
        s.gain = number;
      } else if (key == "fps" && numeric && number > 0) {
        s.frame_rate = number;
      } else if (key == "timeout" && numeric && number > 0) {
        s.timeout = number;
      } else if (key == "format" && !value.empty()) {
        s.pixel_format = value;
      } else if (key == "roi") {
        if (std::sscanf(value.c_str(), "%d,%d,%d,%d", &s.roi_x, &s.roi_y, &s.roi_width,
                        &s.roi_height) != 4 ||
            s.roi_width <= 0 || s.roi_height <= 0) {
          throw bad();
        }
      } else {
        throw bad();
      }
    }
  }
  return open_aravis_camera(name, s);
}

}  // namespace detail
}  // namespace armop::vision
