// armop calibrate: camera intrinsics and distortion from checkerboard views, and the pose of the
// arm's plane from a board lying in it, written as OpenCV FileStorage YAML that a scene's
// `camera: calibration:` names. Exit 0 ok, 1 failure (no file written), 2 bad usage.
#include <cstdio>
#include <memory>
#include <opencv2/core/utility.hpp>

#include "armop/model/error.hpp"
#include "armop/server/files.hpp"
#include "armop/vision/calibration.hpp"
#include "cli_commands.hpp"

namespace armop::cli {
namespace {

struct CalibrateArgs {
  std::string images, board = "9x6", plane_image, plane_origin = "0,0", out;
  double square = 0.025;
  int min_views = 5;
};

const FlagNames kCalibrateFlags = {{"images", "--images"},
                                   {"board", "--board"},
                                   {"square", "--square"},
                                   {"plane-image", "--plane-image"}};

std::pair<int, int> parse_board(const std::string& text) {
  int cols = 0, rows = 0;
  char x = 0, extra = 0;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &cols, &x, &rows, &extra) != 3 || (x != 'x' && x != 'X') ||
      cols < 2 || rows < 2) {
    throw UsageError("--board: expected COLSxROWS inner corners (e.g. 9x6), got '" + text + "'",
                     "--board");
  }
  return {cols, rows};
}

int run_calibrate(const CalibrateArgs& a) {
  return run_reporting_failures("calibrate", kCalibrateFlags, [&a] {
    vision::CalibrationOptions o;
    std::tie(o.cols, o.rows) = parse_board(a.board);
    o.square = a.square;
    o.plane_image = a.plane_image;
    const auto [ox, oy] = parse_pair(a.plane_origin, "--plane-origin");
    o.plane_origin = Vec2(ox, oy);
    o.min_views = a.min_views;
    std::vector<cv::String> files;
    try {
      cv::glob(a.images, files, false);
    } catch (const cv::Exception&) {
      files.clear();
    }
    if (files.empty()) throw Error(ErrorKind::NotFound, "images", "no file matches " + a.images);
    o.images.assign(files.begin(), files.end());

    const vision::CalibrationResult r = vision::calibrate_camera(o);
    for (std::size_t i = 0; i < r.report.views.size(); ++i) {
      std::printf("view %-40s %.3f px\n", r.report.views[i].c_str(), r.report.per_view_rms[i]);
    }
    for (const std::string& f : r.without_board) std::printf("no board: %s\n", f.c_str());
    const vision::Intrinsics& k = r.model.intrinsics;
    std::printf("RMS reprojection error %.3f px over %zu views (%dx%d, %g m squares)\n",
                r.report.rms, r.report.views.size(), o.cols, o.rows, o.square);
    std::printf("fx %.2f fy %.2f cx %.2f cy %.2f px; k1 %.5f k2 %.5f p1 %.6f p2 %.6f k3 %.5f\n",
                k.fx, k.fy, k.cx, k.cy, k.distortion[0], k.distortion[1], k.distortion[2],
                k.distortion[3], k.distortion[4]);
    if (r.model.extrinsics_known) {
      const Eigen::Vector3d c = r.model.centre();
      std::printf("arm's plane from %s: %.3f px; camera centre (%.4f, %.4f, %.4f) m\n",
                  r.report.plane_image.c_str(), r.report.plane_rms, c.x(), c.y(), c.z());
    } else {
      std::printf("no --plane-image: intrinsics only (a scene needs the plane's pose)\n");
    }
    write_file_atomically(a.out, vision::camera_file_yaml(r.model, r.report), "out");
    std::printf("Wrote %s\n", a.out.c_str());
    return 0;
  });
}

}  // namespace

void register_calibrate(CLI::App& app, CommandList& commands) {
  auto* sub = app.add_subcommand(
      "calibrate", "Calibrate a camera from checkerboard images (OpenCV FileStorage YAML out)");
  auto a = std::make_shared<CalibrateArgs>();
  sub->add_option("--images", a->images, "Checkerboard views, a glob in quotes (\"DIR/*.png\")")
      ->required();
  sub->add_option("--board", a->board, "Inner corners COLSxROWS")->capture_default_str();
  sub->add_option("--square", a->square, "Square size [m]")->capture_default_str();
  sub->add_option("--plane-image", a->plane_image,
                  "A view of the board lying in the arm's plane: gives the plane's pose");
  sub->add_option("--plane-origin", a->plane_origin,
                  "World X,Y [m] of the plane board's first inner corner (rows along +x, columns "
                  "down)")
      ->capture_default_str();
  sub->add_option("--min-views", a->min_views, "Fewer views with a board found are refused")
      ->capture_default_str();
  sub->add_option("--out", a->out, "Output calibration (YAML)")->required();
  commands.add(sub, [a] { return run_calibrate(*a); });
}

}  // namespace armop::cli
