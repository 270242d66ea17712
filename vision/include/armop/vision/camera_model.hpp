#pragma once
// The camera as a measuring instrument: pinhole with OpenCV's lens distortion (k1 k2 p1 p2 k3) and
// the pose of the world (the arm's frame: x right, y up, z towards the camera, the arm moving in
// z = 0). Pixels as OpenCV counts them: the centre of the top-left pixel is (0, 0).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "armop/model/types.hpp"

namespace armop::vision {

struct Intrinsics {
  int width = 1936, height = 1216;        ///< [px]
  double fx = 0, fy = 0, cx = 0, cy = 0;  ///< [px]
  std::array<double, 5> distortion{};     ///< OpenCV order k1 k2 p1 p2 k3

  /// The camera matrix K.
  Eigen::Matrix3d K() const;
  /// Distorted normalised image coordinates (x/z, y/z after the lens) of ideal ones.
  Vec2 distort_normalized(const Vec2& ideal) const;
  /// Inverse of distort_normalized by fixed-point iteration (accurate to ~1e-12 for the mild
  /// distortion of real lenses; strongly distorted corners converge more slowly).
  Vec2 undistort_normalized(const Vec2& distorted) const;
};

struct CameraModel {
  Intrinsics intrinsics;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  ///< world -> camera: X_c = R X_w + t
  Eigen::Vector3d t = Eigen::Vector3d::Zero();      ///< [m]
  /// False for a calibration without a board in the arm's plane: R and t are then unknown.
  bool extrinsics_known = true;

  /// Distorted pixel of a world point [m]; points behind the camera give NaN.
  Vec2 project(const Eigen::Vector3d& world) const;
  /// The ideal (undistorted) pixel of a distorted one: K applied to the undistorted ray.
  Vec2 undistort_pixel(const Vec2& pixel) const;
  /// Undistorts `pixel` and intersects its ray with the world plane z; nullopt when the ray is
  /// parallel to the plane or the plane lies behind the camera. World (x, y) [m].
  std::optional<Vec2> pixel_to_plane(const Vec2& pixel, double z) const;
  /// Undistorted pixel (u, v, 1) -> world (x, y, 1) on the plane z, up to scale.
  Eigen::Matrix3d plane_homography(double z = 0) const;
  /// The camera's centre in world coordinates [m].
  Eigen::Vector3d centre() const { return -R.transpose() * t; }
};

/// The synthetic camera of the default scene: 1936x1216 (the paper's IDS UI-3060CP), an 8 mm lens
/// (5.86 um pixels) about 2 m in front of the arm's plane, slightly off-axis, mild barrel
/// distortion; it sees the whole workspace and every marker at any joint angle within the limits.
CameraModel default_camera_model();

/// What `armop calibrate` measured, written beside the model.
struct CalibrationReport {
  double rms = 0;                      ///< RMS reprojection error over all views [px]
  std::vector<std::string> views;      ///< image files used
  std::vector<double> per_view_rms;    ///< [px], one per view
  int board_cols = 0, board_rows = 0;  ///< inner corners
  double square = 0;                   ///< [m]
  std::string plane_image;             ///< the board lying in the arm's plane ("" if none)
  double plane_rms = 0;                ///< reprojection error of the plane view [px]
};

/// Reads an OpenCV FileStorage YAML calibration (camera_matrix, distortion_coefficients,
/// image_width, image_height, optional world_to_camera_rotation / world_to_camera_translation).
/// Throws armop::ConfigError naming the file and the key.
CameraModel read_camera_file(const std::string& path);
/// `model` (and the report) as OpenCV FileStorage YAML text (what write_camera_file writes).
std::string camera_file_yaml(const CameraModel& model, const CalibrationReport& report = {});
/// Writes `model` (and the report) as OpenCV FileStorage YAML that OpenCV's tools read; the file
/// appears whole or not at all.
/// Throws armop::Error (Io) when the file cannot be written.
void write_camera_file(const std::string& path, const CameraModel& model,
                       const CalibrationReport& report = {});

}  // namespace armop::vision
