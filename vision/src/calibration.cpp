#include "armop/vision/calibration.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "armop/model/error.hpp"

namespace armop::vision {
namespace {

cv::Mat read_grey(const std::string& path, cv::Size& size) {
  cv::Mat grey;
  try {
    grey = cv::imread(path, cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception&) {
    grey.release();
  }
  if (grey.empty()) {
    throw Error(ErrorKind::InvalidInput, "images",
                path + ": cannot read the image (missing, not an image, or corrupt)");
  }
  if (size.width == 0) size = grey.size();
  if (grey.size() != size) {
    throw Error(ErrorKind::InvalidInput, "images",
                path + ": " + std::to_string(grey.cols) + "x" + std::to_string(grey.rows) +
                    " pixels, but the other views have " + std::to_string(size.width) + "x" +
                    std::to_string(size.height) + " (one camera, one size)");
  }
  return grey;
}

std::vector<cv::Point3f> board_points(int cols, int rows, double square) {
  std::vector<cv::Point3f> p;
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < cols; ++i) {
      p.emplace_back(static_cast<float>(i * square), static_cast<float>(j * square), 0.0f);
    }
  }
  return p;
}

double rms_of(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image,
              const cv::Mat& rvec, const cv::Mat& tvec, const cv::Mat& K, const cv::Mat& d) {
  std::vector<cv::Point2f> projected;
  cv::projectPoints(object, rvec, tvec, K, d, projected);
  double sum = 0;
  for (std::size_t i = 0; i < image.size(); ++i) {
    const cv::Point2f e = projected[i] - image[i];
    sum += e.x * e.x + e.y * e.y;
  }
  return std::sqrt(sum / static_cast<double>(image.size()));
}

std::string names(const std::vector<std::string>& files, std::size_t max = 5) {
  std::string s;
  for (std::size_t i = 0; i < files.size() && i < max; ++i) s += (i ? ", " : "") + files[i];
  if (files.size() > max) s += ", ... (" + std::to_string(files.size()) + " in all)";
  return s;
}

}  // namespace

std::optional<std::vector<cv::Point2f>> find_board(const cv::Mat& grey, int cols, int rows) {
  const cv::Size pattern(cols, rows);
  const int flags = cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE |
                    cv::CALIB_CB_FAST_CHECK;
  std::vector<cv::Point2f> corners;
  // findChessboardCorners slows down badly on large noisy frames; the half-size search is as
  // reliable for boards whose squares are >= ~10 px, and cornerSubPix restores full accuracy.
  if (grey.cols > 1000) {
    cv::Mat half;
    cv::resize(grey, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
    if (!cv::findChessboardCorners(half, pattern, corners, flags)) return std::nullopt;
    for (cv::Point2f& c : corners) c = 2.0f * c + cv::Point2f(0.5f, 0.5f);
  } else if (!cv::findChessboardCorners(grey, pattern, corners, flags)) {
    return std::nullopt;
  }
  // The refinement window: about a third of the smallest square seen, within 3..11 px.
  double square_px = 1e9;
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i + 1 < cols; ++i) {
      const cv::Point2f d = corners[static_cast<std::size_t>(j * cols + i + 1)] -
                            corners[static_cast<std::size_t>(j * cols + i)];
      square_px = std::min(square_px, static_cast<double>(std::hypot(d.x, d.y)));
    }
  }
  const int win = std::clamp(static_cast<int>(square_px / 3), 3, 11);
  cv::cornerSubPix(grey, corners, cv::Size(win, win), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 60, 1e-4));
  return corners;
}

CalibrationResult calibrate_camera(const CalibrationOptions& o) {
  if (o.cols < 2 || o.rows < 2) {
    throw Error(ErrorKind::InvalidRequest, "board",
                "expected at least 2x2 inner corners, got " + std::to_string(o.cols) + "x" +
                    std::to_string(o.rows));
  }
  if (o.cols == o.rows) {
    throw Error(ErrorKind::InvalidRequest, "board",
                "a square board is ambiguous under rotation; use one with different counts "
                "(e.g. 9x6)");
  }
  if (!(o.square > 0 && o.square < 1)) {
    throw Error(ErrorKind::InvalidRequest, "square", "expected a square size in (0, 1) m");
  }
  if (o.images.empty()) throw Error(ErrorKind::InvalidRequest, "images", "no images given");

  CalibrationResult r;
  cv::Size size;
  const std::vector<cv::Point3f> object = board_points(o.cols, o.rows, o.square);
  std::vector<std::vector<cv::Point3f>> objects;
  std::vector<std::vector<cv::Point2f>> corners;
  for (const std::string& file : o.images) {
    const cv::Mat grey = read_grey(file, size);
    if (auto c = find_board(grey, o.cols, o.rows)) {
      corners.push_back(std::move(*c));
      objects.push_back(object);
      r.report.views.push_back(file);
    } else {
      r.without_board.push_back(file);
    }
  }
  // Read the plane image before the (slow) calibration, so that a bad file fails at once.
  std::optional<std::vector<cv::Point2f>> plane;
  if (!o.plane_image.empty()) {
    plane = find_board(read_grey(o.plane_image, size), o.cols, o.rows);
    if (!plane) {
      throw Error(ErrorKind::Infeasible, "plane-image",
                  o.plane_image + ": no " + std::to_string(o.cols) + "x" + std::to_string(o.rows) +
                      " board found (the board lying in the arm's plane)");
    }
  }
  if (static_cast<int>(corners.size()) < o.min_views) {
    throw Error(ErrorKind::Infeasible, "images",
                "only " + std::to_string(corners.size()) + " of " + std::to_string(o.images.size()) +
                    " images show a " + std::to_string(o.cols) + "x" + std::to_string(o.rows) +
                    " board, at least " + std::to_string(o.min_views) +
                    " are needed (inner corners counted; tilted views at several distances)" +
                    (r.without_board.empty() ? "" : "; none found in " + names(r.without_board)));
  }

  cv::Mat K, d;
  std::vector<cv::Mat> rvecs, tvecs;
  // k3 fixed at 0: with the mild distortion of machine-vision lenses it only fits noise.
  r.report.rms = cv::calibrateCamera(objects, corners, size, K, d, rvecs, tvecs, cv::CALIB_FIX_K3);
  for (std::size_t i = 0; i < corners.size(); ++i) {
    r.report.per_view_rms.push_back(rms_of(object, corners[i], rvecs[i], tvecs[i], K, d));
  }
  r.report.board_cols = o.cols;
  r.report.board_rows = o.rows;
  r.report.square = o.square;

  Intrinsics& in = r.model.intrinsics;
  in.width = size.width;
  in.height = size.height;
  in.fx = K.at<double>(0, 0);
  in.fy = K.at<double>(1, 1);
  in.cx = K.at<double>(0, 2);
  in.cy = K.at<double>(1, 2);
  for (int i = 0; i < 5; ++i) in.distortion[static_cast<std::size_t>(i)] = d.at<double>(i);

  r.model.extrinsics_known = plane.has_value();
  if (plane) {
    std::vector<cv::Point2f>& c = *plane;
    // The board's rows run down the image (world -y). OpenCV may number the corners from either
    // end; the other end is the same board turned by 180 degrees.
    if (c[static_cast<std::size_t>(o.cols * (o.rows - 1))].y < c[0].y) {
      std::reverse(c.begin(), c.end());
    }
    std::vector<cv::Point3f> world;
    for (int j = 0; j < o.rows; ++j) {
      for (int i = 0; i < o.cols; ++i) {
        world.emplace_back(static_cast<float>(o.plane_origin.x() + i * o.square),
                           static_cast<float>(o.plane_origin.y() - j * o.square), 0.0f);
      }
    }
    cv::Mat rvec, tvec, R;
    cv::solvePnP(world, c, K, d, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE);
    cv::Rodrigues(rvec, R);
    for (int i = 0; i < 3; ++i) {
      r.model.t(i) = tvec.at<double>(i);
      for (int j = 0; j < 3; ++j) r.model.R(i, j) = R.at<double>(i, j);
    }
    if (r.model.centre().z() <= 0) {
      throw Error(ErrorKind::Infeasible, "plane-image",
                  o.plane_image + ": the board seems to face away from the camera (the camera "
                                  "comes out behind the arm's plane)");
    }
    r.report.plane_image = o.plane_image;
    r.report.plane_rms = rms_of(world, c, rvec, tvec, K, d);
  }
  return r;
}

}  // namespace armop::vision
