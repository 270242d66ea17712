// armop measure: the arm's joint angles from one camera image (paper Section 5): the markers'
// pixels, alpha and beta. Exit 0 measured, 1 no measurement (markers lost or ambiguous) or a file
// problem, 2 bad usage.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>

#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"
#include "armop/server/scene.hpp"
#include "armop/vision/camera_model.hpp"
#include "armop/vision/marker_tracker.hpp"
#include "cli_commands.hpp"

namespace armop::cli {
namespace {

struct MeasureArgs {
  std::string scene = default_scene_path();
  std::string camera, image, annotate, predicted;
};

const FlagNames kMeasureFlags = {{"camera", "--camera"}, {"image", "--image"},
                                 {"annotate", "--annotate"}};

constexpr double kRadToDeg = 180.0 / RobotParams::kPi;

// The scene's camera setup; --camera replaces its calibration.
vision::CameraSetup camera_setup(const Scene& scene, const MeasureArgs& a) {
  vision::CameraSetup setup = camera_setup_of(scene);
  if (!a.camera.empty()) setup.model = vision::read_camera_file(a.camera);
  return setup;
}

vision::Frame read_frame(const std::string& path, const vision::CameraModel& model) {
  vision::Frame frame;
  frame.bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (frame.bgr.empty()) {
    throw Error(ErrorKind::Io, "image", "cannot read '" + path + "' as an image");
  }
  const vision::Intrinsics& k = model.intrinsics;
  if (frame.bgr.cols != k.width || frame.bgr.rows != k.height) {
    throw Error(ErrorKind::InvalidInput, "image",
                "'" + path + "' is " + std::to_string(frame.bgr.cols) + "x" +
                    std::to_string(frame.bgr.rows) + " pixels, the camera's calibration is for " +
                    std::to_string(k.width) + "x" + std::to_string(k.height));
  }
  return frame;
}

int run_measure(const MeasureArgs& a) {
  return run_reporting_failures("measure", kMeasureFlags, [&a] {
    const Scene scene = load_scene(a.scene);
    const vision::CameraSetup setup = camera_setup(scene, a);
    const vision::Frame frame = read_frame(a.image, setup.model);
    Vec2 predicted;
    if (!a.predicted.empty()) {
      const auto [alpha, beta] = parse_pair(a.predicted, "--predicted");
      predicted = Vec2(alpha, beta) / kRadToDeg;
    }
    vision::MarkerTracker tracker(setup, scene.robot);
    const vision::VisionMeasurement& m =
        tracker.measure(frame, a.predicted.empty() ? nullptr : &predicted);
    if (!a.annotate.empty()) {
      cv::Mat out = frame.bgr.clone();
      vision::annotate(out, m, setup, scene.robot);
      if (!cv::imwrite(a.annotate, out)) {
        throw Error(ErrorKind::Io, "annotate", "cannot write '" + a.annotate + "'");
      }
    }
    if (!m.ok()) {
      std::fprintf(stderr, "armop measure: no measurement: %s (%s)\n", m.reason,
                   vision::to_string(m.status));
      return 1;
    }
    static constexpr const char* kNames[3] = {"shoulder", "elbow", "tool"};
    std::printf("alpha %.3f deg\nbeta %.3f deg\n", m.q[0] * kRadToDeg, m.q[1] * kRadToDeg);
    for (int i = 0; i < 3; ++i) {
      std::printf("marker %d (%s) %.2f %.2f px\n", i + 1, kNames[i], m.pixels[i].x(),
                  m.pixels[i].y());
    }
    return 0;
  });
}

}  // namespace

void register_measure(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "measure", "Measure the arm's joint angles (alpha, beta) from a camera image of its markers");
  auto a = std::make_shared<MeasureArgs>();
  sub->add_option("--scene", a->scene, "Scene file (YAML): the arm and its camera section")
      ->capture_default_str();
  sub->add_option("--camera", a->camera,
                  "Camera calibration (OpenCV YAML from armop calibrate); default: the scene's");
  sub->add_option("--image", a->image, "Camera image (PNG, JPEG, ...)")->required();
  sub->add_option("--annotate", a->annotate,
                  "Also write the image with the markers and the measured arm drawn (PNG)");
  sub->add_option("--predicted", a->predicted,
                  "Expected ALPHA,BETA [deg] (e.g. the encoders): decides between poses that fit "
                  "the markers equally");
  commands.add(sub, [a] { return run_measure(*a); });
}

}  // namespace armop::cli
