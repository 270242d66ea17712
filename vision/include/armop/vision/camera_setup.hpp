#pragma once
// The scene's `camera:` section: which camera, its calibration, the markers on the arm, the
// synthetic camera's imperfections and what the loop does when a marker is lost.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>

#include "armop/model/config_reader.hpp"
#include "armop/model/robot_params.hpp"
#include "armop/model/types.hpp"
#include "armop/vision/camera_model.hpp"

namespace armop::vision {

struct MarkerLayout {
  double diameter = 0.04;      ///< [m] (paper Section 5.1: 4 cm orange circles)
  double plane_offset = 0.06;  ///< marker plane z [m] (towards the camera from the joint plane)
  /// Marker centre - joint centre, in the frame of the link carrying it (marker 1 on link 1 at the
  /// shoulder, 2 on link 2 at the elbow, 3 on link 2 at the tool); (along link, across link) [m].
  /// "Across" is the link's left when looking along it from the camera.
  std::array<Vec2, 3> offsets{Vec2::Zero(), Vec2::Zero(), Vec2::Zero()};
};

/// Something between the camera and the arm, for tests of lost markers.
struct Occlusion {
  int marker = -1;  ///< 0..2: that marker is covered by a dark patch; -1: none
  /// Image rectangle [px] painted dark (min corner, max corner); empty: none.
  Eigen::AlignedBox2d rect;
  double from = -std::numeric_limits<double>::infinity();  ///< active from this frame time [s]
  double to = std::numeric_limits<double>::infinity();     ///< until this frame time [s]
  bool active_at(double t) const { return t >= from && t <= to; }
};

struct SyntheticCameraConfig {
  double noise_std = 2.0;        ///< sensor noise [grey levels]
  double exposure = 0.002;       ///< exposure time [s]
  double exposure_jitter = 0.1;  ///< relative std of the brightness (auto exposure, flicker)
  double latency = 0.005;        ///< middle of exposure to frame available [s] (the caller's)
  double frame_rate = 166;       ///< [1/s]
  bool motion_blur = true;       ///< integrate over the exposure (q_start -> q_end)
  std::optional<Occlusion> occlusion;
  std::uint64_t seed = 1;
};

enum class LostMarkerPolicy { Hold, Encoders, Stop };
const char* to_string(LostMarkerPolicy policy);

struct CameraSetup {
  /// From `calibration: file.yaml` (relative to the scene) or default_camera_model().
  CameraModel model = default_camera_model();
  MarkerLayout markers;
  SyntheticCameraConfig synthetic;
  std::string source = "synthetic";  ///< synthetic | v4l2:DEV | aravis:NAME | file:GLOB | gst:PIPELINE
  LostMarkerPolicy on_lost = LostMarkerPolicy::Hold;
  /// `max_blind` [s]: under on_lost hold, the longest the loop may run on a held (predicted)
  /// measurement, from the last good frame's exposure; beyond it the run ends in a safe stop.
  double max_blind = 0.25;
  /// Undistorted image pixel (u, v, 1) -> world (x, y, 1) in z = 0: the scene's own
  /// `plane_homography`, or the calibration's when the scene names a calibration file. Empty when
  /// neither (what `armop template --snapshot` needs).
  std::optional<Eigen::Matrix3d> plane_homography;
  /// The calibration file as given (absolute or relative to the scene), "" if none.
  std::string calibration_file;
};

/// Reads the scene's `camera:` section; `scene_dir` resolves a relative calibration path ("" is
/// the working directory). Throws armop::ConfigError naming file, line and key path.
CameraSetup load_camera_setup(const ConfigNode& camera_section, const std::string& scene_dir);

/// World positions [m] of the three marker centres (z = plane_offset) for TRUE joint angles q.
std::array<Eigen::Vector3d, 3> marker_positions(const RobotParams& model, const MarkerLayout& markers,
                                                const Vec2& q_true);

}  // namespace armop::vision
