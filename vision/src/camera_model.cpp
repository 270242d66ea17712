#include "armop/vision/camera_model.hpp"

#include <Eigen/LU>
#include <cmath>
#include <ctime>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <opencv2/core.hpp>

#include "armop/model/config_reader.hpp"

namespace armop::vision {

Eigen::Matrix3d Intrinsics::K() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

Vec2 Intrinsics::distort_normalized(const Vec2& p) const {
  const auto& [k1, k2, p1, p2, k3] = distortion;
  const double x = p.x(), y = p.y(), r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return Vec2(x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
              y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y);
}

Vec2 Intrinsics::undistort_normalized(const Vec2& d) const {
  // Fixed point of p = (d - tangential(p)) / radial(p), as OpenCV's undistortPoints iterates; the
  // contraction is strong for |k1 r^2| << 1, so a fixed count suffices and keeps it branch-free.
  const auto& [k1, k2, p1, p2, k3] = distortion;
  Vec2 p = d;
  for (int i = 0; i < 20; ++i) {
    const double x = p.x(), y = p.y(), r2 = x * x + y * y;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    const double dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
    p = Vec2((d.x() - dx) / radial, (d.y() - dy) / radial);
  }
  return p;
}

Vec2 CameraModel::project(const Eigen::Vector3d& world) const {
  const Eigen::Vector3d c = R * world + t;
  if (!(c.z() > 0)) return Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  const Vec2 d = intrinsics.distort_normalized(Vec2(c.x() / c.z(), c.y() / c.z()));
  return Vec2(intrinsics.fx * d.x() + intrinsics.cx, intrinsics.fy * d.y() + intrinsics.cy);
}

Vec2 CameraModel::undistort_pixel(const Vec2& pixel) const {
  const Intrinsics& k = intrinsics;
  const Vec2 n = k.undistort_normalized(Vec2((pixel.x() - k.cx) / k.fx, (pixel.y() - k.cy) / k.fy));
  return Vec2(k.fx * n.x() + k.cx, k.fy * n.y() + k.cy);
}

std::optional<Vec2> CameraModel::pixel_to_plane(const Vec2& pixel, double z) const {
  const Intrinsics& k = intrinsics;
  const Vec2 n = k.undistort_normalized(Vec2((pixel.x() - k.cx) / k.fx, (pixel.y() - k.cy) / k.fy));
  const Eigen::Vector3d dir = R.transpose() * Eigen::Vector3d(n.x(), n.y(), 1.0);
  const Eigen::Vector3d origin = centre();
  if (std::abs(dir.z()) < 1e-12) return std::nullopt;
  const double s = (z - origin.z()) / dir.z();
  if (!(s > 0)) return std::nullopt;
  const Eigen::Vector3d p = origin + s * dir;
  return Vec2(p.x(), p.y());
}

Eigen::Matrix3d CameraModel::plane_homography(double z) const {
  // A plane point (x, y, z) images at K (r1 x + r2 y + r3 z + t): pixel ~ K [r1 r2 r3 z + t] (x y 1).
  Eigen::Matrix3d M;
  M.col(0) = R.col(0);
  M.col(1) = R.col(1);
  M.col(2) = R.col(2) * z + t;
  Eigen::Matrix3d H = (intrinsics.K() * M).inverse();
  // Defined up to scale: normalise, and make the image centre map with w > 0.
  H /= H.norm();
  if ((H * Eigen::Vector3d(intrinsics.cx, intrinsics.cy, 1)).z() < 0) H = -H;
  return H;
}

CameraModel default_camera_model() {
  CameraModel m;
  Intrinsics& k = m.intrinsics;
  k.width = 1936;
  k.height = 1216;
  k.fx = 1380.0;  // 8.1 mm lens on 5.86 um pixels
  k.fy = 1380.0;
  k.cx = 975.3;   // a real principal point is never exactly central
  k.cy = 601.8;
  k.distortion = {-0.10, 0.02, 2e-4, -1.5e-4, 0.0};
  // Camera centre slightly right of and above the shoulder, 2 m out, looking at the shoulder.
  const Eigen::Vector3d centre(0.08, 0.36, 2.0), target(0.0, 0.30, 0.0);
  const Eigen::Vector3d forward = (target - centre).normalized();
  const Eigen::Vector3d right = Eigen::Vector3d(0, -1, 0).cross(forward).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  m.R.row(0) = right.transpose();
  m.R.row(1) = down.transpose();
  m.R.row(2) = forward.transpose();
  m.t = -m.R * centre;
  return m;
}

namespace {

[[noreturn]] void file_error(const std::string& path, const std::string& key,
                             const std::string& problem) {
  throw ConfigError(path + ": " + (key.empty() ? "" : key + ": ") + problem);
}

/// An !!opencv-matrix node states its size before its data, and OpenCV allocates what the size
/// says before it reads one number: a calibration file's matrices are a few numbers, so a node
/// that claims more is refused before OpenCV allocates (a claimed 10^9 x 10^9 would abort).
void check_matrix_size(const cv::FileNode& node, const std::string& path, const char* key) {
  if (!node.isMap()) return;  // not a matrix: OpenCV's reader refuses it
  constexpr int kMaxSide = 16;
  for (const char* side : {"rows", "cols"}) {
    const cv::FileNode n = node[side];
    if (!n.isInt() || static_cast<int>(n) < 0 || static_cast<int>(n) > kMaxSide) {
      file_error(path, key,
                 std::string(side) + " must be an integer 0.." + std::to_string(kMaxSide));
    }
  }
}

cv::Mat read_matrix(const cv::FileStorage& fs, const std::string& path, const char* key, int rows,
                    int cols, bool required) {
  const cv::FileNode node = fs[key];
  if (node.empty() || node.isNone()) {
    if (required) file_error(path, key, "missing (an OpenCV calibration file names it)");
    return {};
  }
  check_matrix_size(node, path, key);
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception&) {
    file_error(path, key, "expected an OpenCV matrix (!!opencv-matrix)");
  }
  if (m.empty() || static_cast<long>(m.total()) != static_cast<long>(rows) * cols) {
    file_error(path, key, "expected " + std::to_string(rows) + "x" + std::to_string(cols) +
                              " numbers, got " + std::to_string(m.rows) + "x" +
                              std::to_string(m.cols));
  }
  m.convertTo(m, CV_64F);
  m = m.reshape(1, rows);
  for (auto it = m.begin<double>(); it != m.end<double>(); ++it) {
    if (!std::isfinite(*it)) file_error(path, key, "expected finite numbers");
  }
  return m;
}

int read_positive_int(const cv::FileStorage& fs, const std::string& path, const char* key) {
  const cv::FileNode node = fs[key];
  if (node.empty() || !node.isInt()) file_error(path, key, "missing or not an integer");
  const int v = static_cast<int>(node);
  if (v <= 0) file_error(path, key, "expected > 0, got " + std::to_string(v));
  return v;
}

}  // namespace

namespace {

CameraModel read_camera_storage(const cv::FileStorage& fs, const std::string& path);

/// Runs `f`, turning what OpenCV's parsers throw (cv::Exception, and on some malformed files a
/// standard exception such as std::length_error, found by fuzzing) into a ConfigError naming the
/// file; ConfigErrors pass unchanged.
template <class Fn>
void opencv_guarded(const std::string& path, const char* what, Fn&& f) {
  try {
    f();
  } catch (const ConfigError&) {
    throw;
  } catch (const cv::Exception& e) {
    file_error(path, "", std::string(what) + " (" + e.err + ")");
  } catch (const std::exception& e) {
    file_error(path, "", std::string(what) + " (" + e.what() + ")");
  }
}

}  // namespace

CameraModel read_camera_file(const std::string& path) {
  if (!std::filesystem::exists(path)) {
    throw ConfigError(path + ": calibration file not found", ErrorKind::Io);
  }
  // Read here and handed to OpenCV from memory, after two checks OpenCV 4.6's parsers lack: a
  // camera file is a few kilobytes of text; NUL bytes crashed its XML parser (fuzzing).
  constexpr std::uintmax_t kMaxBytes = std::uintmax_t{1} << 20;
  std::error_code ec;
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) throw ConfigError(path + ": cannot read the calibration file", ErrorKind::Io);
  if (size > kMaxBytes) file_error(path, "", "larger than 1 MiB: not a calibration file");
  std::string text;
  {
    std::ifstream in(path, std::ios::binary);
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    if (in.bad()) throw ConfigError(path + ": cannot read the calibration file", ErrorKind::Io);
  }
  if (text.find('\0') != std::string::npos) {
    file_error(path, "", "contains NUL bytes: not a text calibration file");
  }
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) file_error(path, "", "empty file");
  cv::FileStorage fs;
  opencv_guarded(path, "not an OpenCV FileStorage file", [&] {
    if (!fs.open(text, cv::FileStorage::READ | cv::FileStorage::MEMORY)) {
      throw ConfigError(path + ": cannot read the calibration file", ErrorKind::Io);
    }
  });
  // OpenCV asserts (throws cv::Exception) where a node has another shape than the reader asks
  // for, e.g. a top level that is not a map: each becomes a ConfigError naming the file.
  CameraModel m;
  opencv_guarded(path, "not a camera file OpenCV can read",
                 [&] { m = read_camera_storage(fs, path); });
  return m;
}

namespace {

CameraModel read_camera_storage(const cv::FileStorage& fs, const std::string& path) {
  CameraModel m;
  Intrinsics& k = m.intrinsics;
  k.width = read_positive_int(fs, path, "image_width");
  k.height = read_positive_int(fs, path, "image_height");
  const cv::Mat K = read_matrix(fs, path, "camera_matrix", 3, 3, true);
  k.fx = K.at<double>(0, 0);
  k.fy = K.at<double>(1, 1);
  k.cx = K.at<double>(0, 2);
  k.cy = K.at<double>(1, 2);
  if (!(k.fx > 0 && k.fy > 0)) file_error(path, "camera_matrix", "expected fx, fy > 0");
  const cv::FileNode dn = fs["distortion_coefficients"];
  if (dn.empty() || dn.isNone()) file_error(path, "distortion_coefficients", "missing");
  check_matrix_size(dn, path, "distortion_coefficients");
  cv::Mat d;
  try {
    dn >> d;
  } catch (const cv::Exception&) {
    file_error(path, "distortion_coefficients", "expected an OpenCV matrix (!!opencv-matrix)");
  }
  const std::size_t count = d.total();
  if (count != 4 && count != 5 && count != 8 && count != 12 && count != 14) {
    file_error(path, "distortion_coefficients", "expected 4, 5, 8, 12 or 14 numbers");
  }
  d.convertTo(d, CV_64F);
  d = d.reshape(1, 1);
  for (int i = 0; i < d.cols; ++i) {
    if (!std::isfinite(d.at<double>(0, i))) {
      file_error(path, "distortion_coefficients", "expected finite numbers");
    }
  }
  for (int i = 0; i < 5 && i < d.cols; ++i) k.distortion[static_cast<std::size_t>(i)] = d.at<double>(0, i);
  for (int i = 5; i < d.cols; ++i) {
    if (d.at<double>(0, i) != 0.0) {
      file_error(path, "distortion_coefficients",
                 "only k1 k2 p1 p2 k3 are supported; coefficient " + std::to_string(i + 1) +
                     " is not zero");
    }
  }
  const cv::Mat Rm = read_matrix(fs, path, "world_to_camera_rotation", 3, 3, false);
  const cv::Mat tm = read_matrix(fs, path, "world_to_camera_translation", 3, 1, false);
  if (Rm.empty() != tm.empty()) {
    file_error(path, Rm.empty() ? "world_to_camera_rotation" : "world_to_camera_translation",
               "missing (the plane extrinsics need both rotation and translation)");
  }
  m.extrinsics_known = !Rm.empty();
  if (m.extrinsics_known) {
    for (int r = 0; r < 3; ++r) {
      m.t(r) = tm.at<double>(r, 0);
      for (int c = 0; c < 3; ++c) m.R(r, c) = Rm.at<double>(r, c);
    }
    if ((m.R * m.R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
        m.R.determinant() < 0) {
      file_error(path, "world_to_camera_rotation", "expected a rotation matrix");
    }
  }
  return m;
}

}  // namespace

std::string camera_file_yaml(const CameraModel& model, const CalibrationReport& report) {
  cv::FileStorage fs(".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  const std::time_t now = std::time(nullptr);
  char stamp[64];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  fs << "calibration_time" << stamp;
  fs << "image_width" << model.intrinsics.width << "image_height" << model.intrinsics.height;
  if (report.board_cols > 0) {
    fs << "board_width" << report.board_cols << "board_height" << report.board_rows
       << "square_size" << report.square;
  }
  cv::Mat K(3, 3, CV_64F), d(1, 5, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) K.at<double>(r, c) = model.intrinsics.K()(r, c);
  }
  for (int i = 0; i < 5; ++i) d.at<double>(0, i) = model.intrinsics.distortion[static_cast<std::size_t>(i)];
  fs << "camera_matrix" << K << "distortion_coefficients" << d;
  if (!report.views.empty()) {
    fs << "avg_reprojection_error" << report.rms;
    fs << "per_view_reprojection_errors" << cv::Mat(report.per_view_rms, true);
    fs << "views" << "[";
    for (const std::string& v : report.views) fs << v;
    fs << "]";
  }
  if (model.extrinsics_known) {
    // The world is the arm's frame (x right, y up, z towards the camera, the arm in z = 0).
    cv::Mat R(3, 3, CV_64F), t(3, 1, CV_64F), H(3, 3, CV_64F);
    const Eigen::Matrix3d h = model.plane_homography(0);
    for (int r = 0; r < 3; ++r) {
      t.at<double>(r, 0) = model.t(r);
      for (int c = 0; c < 3; ++c) {
        R.at<double>(r, c) = model.R(r, c);
        H.at<double>(r, c) = h(r, c);
      }
    }
    fs << "world_to_camera_rotation" << R << "world_to_camera_translation" << t;
    fs << "plane_homography" << H;  // undistorted pixel -> world (x, y, 1) in z = 0
    if (!report.plane_image.empty()) {
      fs << "plane_image" << report.plane_image << "plane_reprojection_error" << report.plane_rms;
    }
  }
  return fs.releaseAndGetString();
}

void write_camera_file(const std::string& path, const CameraModel& model,
                       const CalibrationReport& report) {
  const std::string text = camera_file_yaml(model, report);
  const std::string part = path + ".part";
  {
    std::ofstream out(part, std::ios::binary | std::ios::trunc);
    out << text;
    if (!out.flush()) {
      std::remove(part.c_str());
      throw Error(ErrorKind::Io, "", "cannot write " + path);
    }
  }
  std::error_code ec;
  std::filesystem::rename(part, path, ec);
  if (ec) {
    std::remove(part.c_str());
    throw Error(ErrorKind::Io, "", "cannot write " + path + " (" + ec.message() + ")");
  }
}

}  // namespace armop::vision
