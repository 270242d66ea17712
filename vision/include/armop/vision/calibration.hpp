#pragma once
// Camera calibration from checkerboard views (OpenCV: findChessboardCorners, cornerSubPix,
// calibrateCamera), and the pose of the arm's plane from a board lying in it (solvePnP): what
// `armop calibrate` runs. Setup-time code (allocates, takes seconds).
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "armop/model/types.hpp"
#include "armop/vision/camera_model.hpp"

namespace armop::vision {

struct CalibrationOptions {
  std::vector<std::string> images;  ///< calibration views (image files)
  int cols = 9, rows = 6;           ///< inner corners of the board
  double square = 0.025;            ///< [m]
  /// A view of the board lying in the arm's plane (z = 0), its first inner corner at
  /// plane_origin, its rows along world +x and its columns down (world -y) as the camera sees
  /// it. Empty: intrinsics only.
  std::string plane_image;
  Vec2 plane_origin = Vec2::Zero();  ///< [m]
  int min_views = 5;                 ///< fewer views with a board found: refused
};

struct CalibrationResult {
  CameraModel model;
  CalibrationReport report;
  std::vector<std::string> without_board;  ///< images in which no board was found
};

/// Corners of a cols x rows board in a grey image, sub-pixel; nullopt if none is found. Large
/// images are searched at half size, then refined at full size.
std::optional<std::vector<cv::Point2f>> find_board(const cv::Mat& grey, int cols, int rows);

/// Throws armop::Error: InvalidInput for an unreadable image (naming it), Infeasible when fewer
/// than min_views images show the board or the plane image shows none, InvalidRequest for bad
/// options.
CalibrationResult calibrate_camera(const CalibrationOptions& options);

}  // namespace armop::vision
