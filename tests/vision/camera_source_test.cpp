// Camera sources: image sequences and a video written here, the spec's errors, the GenICam
// Bayer layout by hand, and a GenICam camera (Aravis' fake GigE Vision camera on loopback).
#include "armop/vision/camera_source.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <thread>

#include "armop/model/error.hpp"

namespace armop::vision {
namespace {

namespace fs = std::filesystem;

fs::path scratch(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("armop_camera_source_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

cv::Mat solid(int w, int h, const cv::Scalar& bgr, int mark) {
  cv::Mat m(h, w, CV_8UC3, bgr);
  cv::rectangle(m, cv::Rect(10 + 20 * mark, 10, 16, 16), cv::Scalar(255, 255, 255), cv::FILLED);
  return m;
}

ErrorKind kind_of(const std::string& spec) {
  try {
    (void)open_camera(spec, CameraSetup{});
  } catch (const Error& e) {
    return e.kind();
  }
  ADD_FAILURE() << spec << " opened";
  return ErrorKind::Io;
}

TEST(CameraSource, ImageSequenceInNameOrderStampedAtTheFrameRate) {
  const fs::path dir = scratch("sequence");
  const cv::Scalar colours[3] = {{200, 0, 0}, {0, 200, 0}, {0, 0, 200}};
  for (int i = 0; i < 3; ++i) {
    cv::imwrite((dir / ("frame_" + std::to_string(i) + ".png")).string(), solid(160, 120, colours[i], i));
  }
  CameraSetup setup;
  setup.synthetic.frame_rate = 50;
  auto cam = open_camera("file:" + (dir / "*.png").string(), setup);
  EXPECT_NE(cam->describe().find("3 images"), std::string::npos) << cam->describe();
  Frame f;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(cam->grab(f)) << cam->last_error();
    EXPECT_EQ(f.index, static_cast<std::uint64_t>(i));
    EXPECT_DOUBLE_EQ(f.t, i / 50.0);
    EXPECT_EQ(cv::norm(f.bgr, solid(160, 120, colours[i], i), cv::NORM_INF), 0.0);
  }
  EXPECT_FALSE(cam->grab(f));
  EXPECT_NE(cam->last_error().find("end of the image sequence"), std::string::npos);
}

TEST(CameraSource, UnreadableImageInASequenceIsNamed) {
  const fs::path dir = scratch("broken");
  std::ofstream(dir / "a.png") << "not a png";
  auto cam = open_camera("file:" + (dir / "*.png").string(), CameraSetup{});
  Frame f;
  EXPECT_FALSE(cam->grab(f));
  EXPECT_NE(cam->last_error().find("a.png"), std::string::npos) << cam->last_error();
}

TEST(CameraSource, MjpgVideoFileFramesAndTimes) {
  const fs::path dir = scratch("video");
  const std::string path = (dir / "clip.avi").string();
  {
    cv::VideoWriter w(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, cv::Size(320, 240));
    ASSERT_TRUE(w.isOpened()) << "no MJPG writer in this OpenCV";
    for (int i = 0; i < 10; ++i) w.write(solid(320, 240, cv::Scalar(40, 80, 160), i % 10));
  }
  auto cam = open_camera("file:" + path, CameraSetup{});
  Frame f;
  int n = 0;
  while (cam->grab(f)) {
    EXPECT_EQ(f.bgr.cols, 320);
    EXPECT_EQ(f.bgr.type(), CV_8UC3);
    EXPECT_NEAR(f.t, n / 25.0, 1e-9);
    // JPEG is lossy: the mean colour of the flat part survives.
    const cv::Scalar m = cv::mean(f.bgr(cv::Rect(0, 100, 320, 140)));
    EXPECT_NEAR(m[2], 160, 4);
    EXPECT_NEAR(m[0], 40, 4);
    ++n;
  }
  EXPECT_EQ(n, 10);
  EXPECT_NE(cam->last_error().find("end of video"), std::string::npos);
}

TEST(CameraSource, SpecErrorsAreTyped) {
  EXPECT_EQ(kind_of("file:/nonexistent/clip.avi"), ErrorKind::NotFound);
  EXPECT_EQ(kind_of("file:/nonexistent/*.png"), ErrorKind::NotFound);
  EXPECT_EQ(kind_of("webcam:0"), ErrorKind::InvalidRequest);
  EXPECT_EQ(kind_of("nothing"), ErrorKind::InvalidRequest);
  EXPECT_EQ(kind_of("synthetic"), ErrorKind::InvalidRequest);
  EXPECT_EQ(kind_of("v4l2:/dev/armop-no-such-video"), ErrorKind::NotFound);
  EXPECT_EQ(kind_of("aravis:x?shutter=1"), ErrorKind::InvalidRequest);
}

// Independent of OpenCV's naming: a mosaic laid out by hand as GenICam defines BayerRG8 (row 0:
// R G R G, row 1: G B G B) of a flat colour comes back as that colour.
TEST(CameraSource, GenicamBayerLayoutsDecodeToTheirColour) {
  const cv::Vec3b bgr(30, 120, 220);
  struct Layout {
    const char* name;
    int r_row, r_col;  // where R sits in the 2x2 cell; B diagonally opposite
  };
  for (const Layout& l : {Layout{"BayerRG8", 0, 0}, Layout{"BayerBG8", 1, 1}, Layout{"BayerGR8", 0, 1},
                          Layout{"BayerGB8", 1, 0}}) {
    cv::Mat raw(64, 64, CV_8UC1);
    for (int y = 0; y < 64; ++y) {
      for (int x = 0; x < 64; ++x) {
        const bool r = (y % 2) == l.r_row && (x % 2) == l.r_col;
        const bool b = (y % 2) != l.r_row && (x % 2) != l.r_col;
        raw.at<uchar>(y, x) = r ? bgr[2] : b ? bgr[0] : bgr[1];
      }
    }
    const int code = opencv_bayer_code(l.name);
    ASSERT_GE(code, 0) << l.name;
    cv::Mat out;
    cv::cvtColor(raw, out, code);
    const cv::Vec3b mid = out.at<cv::Vec3b>(32, 32);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(mid[c], bgr[c], 2) << l.name << " channel " << c;
  }
  EXPECT_EQ(opencv_bayer_code("Mono8"), -1);
}

// Aravis' fake GigE Vision camera on loopback, with a serial of our own so that a camera of
// another test or process is not picked.
class FakeGigECamera {
 public:
  explicit FakeGigECamera(const std::string& serial) {
    pid_ = fork();
    if (pid_ == 0) {
      std::freopen("/dev/null", "w", stdout);
      std::freopen("/dev/null", "w", stderr);
      execlp("arv-fake-gv-camera-0.8", "arv-fake-gv-camera-0.8", "-i", "127.0.0.1", "-s",
             serial.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
  }
  ~FakeGigECamera() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
    }
  }
  bool running() {
    int status = 0;
    return pid_ > 0 && waitpid(pid_, &status, WNOHANG) == 0;
  }

 private:
  pid_t pid_ = -1;
};

TEST(CameraSource, AravisFakeGigECameraBayerFramesWithSettings) {
  if (!aravis_available()) GTEST_SKIP() << "this build has no Aravis (libaravis-dev missing)";
  const std::string serial = "ARMOP" + std::to_string(getpid());
  FakeGigECamera fake(serial);
  std::unique_ptr<CameraSource> cam;
  const std::string spec = "aravis:Aravis-Fake-" + serial +
                           "?format=BayerRG8&exposure=0.002&gain=2&fps=50&roi=0,0,256,128";
  std::string why;
  for (int attempt = 0; attempt < 20 && !cam; ++attempt) {
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
    if (!fake.running()) break;
    try {
      cam = open_camera(spec, CameraSetup{});
    } catch (const Error& e) {
      why = e.what();
    }
  }
  if (!cam) {
    GTEST_SKIP() << "arv-fake-gv-camera-0.8 (package aravis-tools) did not start or was not found "
                    "on 127.0.0.1: " << (fake.running() ? why : "the process exited");
  }
  EXPECT_NE(cam->describe().find("256x128"), std::string::npos) << cam->describe();
  EXPECT_NE(cam->describe().find("BayerRG8"), std::string::npos) << cam->describe();
  Frame f;
  double last_t = -1;
  int got = 0;
  for (int i = 0; i < 5; ++i) {
    if (!cam->grab(f)) continue;
    ++got;
    EXPECT_EQ(f.bgr.cols, 256);
    EXPECT_EQ(f.bgr.rows, 128);
    EXPECT_EQ(f.bgr.type(), CV_8UC3);
    EXPECT_NEAR(f.exposure, 0.002, 1e-4);
    EXPECT_GT(f.t, last_t);
    last_t = f.t;
  }
  EXPECT_GE(got, 3) << cam->last_error();
}

TEST(CameraSource, AravisUnknownCameraIsNotFound) {
  if (!aravis_available()) GTEST_SKIP() << "this build has no Aravis (libaravis-dev missing)";
  EXPECT_EQ(kind_of("aravis:Armop-No-Such-Camera"), ErrorKind::NotFound);
}

}  // namespace
}  // namespace armop::vision
