#pragma once
// Measuring the arm from one camera frame (paper Section 5): marker blobs (marker_detector.hpp),
// their identity, the joint centres in the arm's plane and the joint angles in eq. 11's
// convention, checked so that a lost or confused marker gives a typed "no measurement" instead of
// a wrong angle.
//
//   pixels --undistort, ray to the marker plane z = plane_offset--> marker centres (x, y)
//          --minus the marker-to-joint offsets (MarkerLayout)--> joint centres --eq. 32--> q
//
// With non-zero offsets the offsets depend on q, so q is fitted by Gauss-Newton on all three
// markers (starting from eq. 32 on the marker centres). Checks: the joint centres' distances
// against l1 and l2, the shoulder against its fixed place, the fit's residual.
//
// Tracking: a frame after a good one (or with a predicted pose from the model) searches only
// windows around the predicted marker pixels; a marker not found there makes the same frame fall
// back to the full-frame search, whose markers get their identity by the arm's geometry (the
// shoulder marker barely moves, the others sit l1 and l2 further) and, when two poses fit, by the
// prediction.
#include <array>
#include <opencv2/core.hpp>
#include <vector>

#include "armop/model/robot_params.hpp"
#include "armop/model/types.hpp"
#include "armop/vision/camera_setup.hpp"
#include "armop/vision/camera_source.hpp"
#include "armop/vision/marker_detector.hpp"

namespace armop::vision {

enum class MeasureStatus { Ok, MarkerLost, Ambiguous };
const char* to_string(MeasureStatus status);

struct VisionMeasurement {
  MeasureStatus status = MeasureStatus::MarkerLost;
  double t = 0;                        ///< exposure time of the frame (middle of exposure) [s]
  double exposure = 0;                 ///< exposure duration of the frame [s]
  Vec2 q = Vec2::Zero();               ///< TRUE joint angles [rad] (valid only when Ok)
  std::array<Vec2, 3> pixels{};        ///< marker centroids [px] (those found)
  std::array<bool, 3> found{};         ///< which markers were found
  std::array<Vec2, 3> plane_points{};  ///< joint centres in the world plane [m]
  double residual = 0;                 ///< RMS of the marker fit [m]
  /// Each marker's visible area over its projected disc's (Blob::chroma_area; 1: whole).
  std::array<double, 3> visible_area{};
  bool tracked = false;                ///< windows around predictions (false: full-frame search)
  StageTimes times;
  const char* reason = "";             ///< words when not Ok ("marker 3 (tool) lost", ...)
  bool ok() const { return status == MeasureStatus::Ok; }
};

/// Tolerances of the pose checks. A measurement outside any of them is refused.
struct PoseChecks {
  double link_tolerance = 0.006;      ///< |distance between joint centres - l1 or l2| [m]
  double shoulder_tolerance = 0.015;  ///< joint centre 1 from the model's shoulder (0, l0) [m]
  double residual_tolerance = 0.006;  ///< RMS of the fit over the three markers [m]
  int gauss_newton_steps = 6;         ///< upper bound (non-zero offsets only)
  /// Each marker's visible area over its projected disc's: a marker partly covered moves its
  /// centroid (10 % of its diameter covered: ~0.2 deg of beta) before any distance shows it.
  /// Absolute range (printing, lens blur and thresholding make a whole marker read 0.9 .. 1.15):
  double area_min = 0.85, area_max = 1.25;
  /// and, once the tracker has seen a marker whole, the change against its own running mean
  /// (the synthetic camera's whole markers vary by +-1.5 %; 10 % of the diameter covered: -9 %).
  double area_change = 0.05;
};

struct TrackerConfig {
  DetectorConfig detector;
  PoseChecks checks;
  /// Tracking window half size beyond the marker radius [px]: what the prediction may miss by.
  double window_margin_px = 14.0;
};

/// Joint angles from the three marker pixels (markers 1, 2, 3), with the checks. Sets status,
/// reason, q, plane_points and residual of `m`; leaves the rest. Allocation-free.
MeasureStatus pose_from_pixels(const std::array<Vec2, 3>& pixels, const CameraSetup& setup,
                               const RobotParams& model, const PoseChecks& checks,
                               VisionMeasurement& m);

class MarkerTracker {
 public:
  /// Preallocates for the camera model's image size.
  MarkerTracker(const CameraSetup& setup, const RobotParams& model, const TrackerConfig& cfg = {});
  MarkerTracker(const CameraSetup& setup, const RobotParams& model, const TrackerConfig& cfg,
                int width, int height);

  /// predicted_q: TRUE angles expected at frame.t (from the model), or nullptr. Allocation-free
  /// after the first frame of a given size. Never returns a wrong angle: lost/ambiguous markers
  /// -> status != Ok. The result lives until the next call.
  const VisionMeasurement& measure(const Frame& frame, const Vec2* predicted_q);
  /// The next frame does a full search (the prediction, if any, then only decides between
  /// identities that fit the geometry equally) and the tracker forgets its last frames.
  void reset();

  const MarkerDetector& detector() const { return detector_; }
  /// Expected marker radius in the image [px].
  double marker_radius_px() const { return detector_.marker_radius_px(); }

 private:
  bool predict_pixels(double t, const Vec2* predicted_q, std::array<Vec2, 3>& out) const;
  bool track(const cv::Mat& bgr, const std::array<Vec2, 3>& predicted);
  bool areas_fit(const std::array<const Blob*, 3>& blobs, VisionMeasurement& m) const;
  void learn_areas(const VisionMeasurement& m);
  void full_search(const cv::Mat& bgr, const std::array<Vec2, 3>* predicted);
  void identify_by_geometry(const std::array<Vec2, 3>* predicted);
  const cv::Mat& as_bgr(const cv::Mat& image);

  CameraSetup setup_;
  RobotParams model_;
  TrackerConfig cfg_;
  MarkerDetector detector_;
  VisionMeasurement m_;
  std::vector<Blob> candidates_;
  std::array<Blob, 3> tracked_blobs_;
  std::vector<Vec2> candidate_plane_;
  std::vector<bool> candidate_on_plane_;
  cv::Mat converted_;
  // The last two good measurements' pixels, for tracking without a model prediction.
  int history_ = 0;
  bool search_next_ = true;  // the first frame and the one after reset() search the whole image
  double last_t_ = 0, prev_t_ = 0;
  std::array<Vec2, 3> last_pixels_{}, prev_pixels_{};
  // Each marker's visible area as seen whole (running mean over good frames; 0: not yet). Kept
  // by reset(): the markers do not change size.
  std::array<double, 3> usual_area_{};
};

/// Draws the found markers (green: measured, red: the measurement refused), the measured skeleton
/// (base, shoulder, elbow, tool in the joint plane) and the angles or the reason.
void annotate(cv::Mat& bgr, const VisionMeasurement& m, const CameraSetup& setup,
              const RobotParams& model);

}  // namespace armop::vision
