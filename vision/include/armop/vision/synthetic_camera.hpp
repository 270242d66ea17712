#pragma once
// The default and the test camera: renders the simulated arm as a real camera sees it. Pinhole with
// the setup's intrinsics and lens distortion, extrinsics from the setup; links and module housings
// in greys on a dark background, three orange circular markers on the marker plane; sensor noise,
// exposure variation, motion blur over the exposure time, optional occlusion. The capture latency
// is the caller's: it renders the state at exposure time and hands the frame over `latency` later.
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <optional>

#include "armop/model/robot_params.hpp"
#include "armop/vision/camera_setup.hpp"
#include "armop/vision/camera_source.hpp"

namespace armop::vision {

class SyntheticCamera {  // renders what a real camera would see; preallocates its buffers
 public:
  SyntheticCamera(const CameraSetup& setup, const RobotParams& model, std::uint64_t seed);
  ~SyntheticCamera();
  SyntheticCamera(SyntheticCamera&&) noexcept;
  SyntheticCamera& operator=(SyntheticCamera&&) noexcept;

  /// Renders the arm moving from q_start (exposure start) to q_end (exposure end), TRUE angles; the
  /// frame's t = t_mid (middle of exposure). Target <= 15 ms per 1936x1216 frame on one core.
  /// Reuses out.bgr when it already has the image size (no allocation then).
  void render(const Vec2& q_start, const Vec2& q_end, double t_mid, Frame& out);
  /// A checkerboard with cols x rows INNER corners of `square` [m], for calibration views. The
  /// board frame: origin at the first inner corner, x along a row (cols), y along a column (rows),
  /// z into the board (away from its printed face); the face is visible when it faces the camera.
  void render_checkerboard(const Eigen::Isometry3d& board_in_world, int cols, int rows,
                           double square, Frame& out);
  /// Replaces the setup's occlusion (nullopt: none).
  void set_occlusion(const std::optional<Occlusion>& occlusion);

  /// Image size [px].
  int width() const;
  int height() const;

 private:
  struct Renderer;
  std::unique_ptr<Renderer> impl_;
};

}  // namespace armop::vision
