#pragma once
// Orange marker blobs in a BGR image, the paper's colour filtering (Section 5.1) made fast:
// HSV threshold, morphological opening, connected components, centroids, plus area and shape
// checks and sub-pixel centroids.
//
// The HSV threshold is evaluated on BGR directly (hue, saturation and value of an orange pixel
// follow from R >= G >= B with integer comparisons), so no full-frame colour conversion is done.
// Coarse to fine: find_candidates() tests every `step`-th pixel of every `step`-th row, labels the
// coarse mask and refines each coarse blob in a full-resolution window; measure_window() is the
// refinement alone, which is what tracking runs around predicted positions.
//
// Allocation: the constructor preallocates for its image size; find_candidates() and
// measure_window() are allocation-free afterwards (own labelling and opening on fixed buffers).
#include <opencv2/core.hpp>
#include <cstdint>
#include <vector>

#include "armop/model/types.hpp"

namespace armop::vision {

/// Time spent per stage of one measurement [s] (summed over the windows of a frame).
struct StageTimes {
  double convert = 0, threshold = 0, morphology = 0, centroids = 0, pose = 0;
  double total() const { return convert + threshold + morphology + centroids + pose; }
};

/// An HSV box for the markers' orange, in HSV's own units (hue in degrees, 0 red, 60 yellow).
/// Only hues in [0, 60] are expressible (R the largest, B the smallest channel), which covers
/// red-orange to yellow.
struct OrangeThreshold {
  double hue_min_deg = 5.0;
  double hue_max_deg = 50.0;
  double saturation_min = 0.45;  ///< (max - min) / max
  int value_min = 60;            ///< max channel, grey levels
};

struct DetectorConfig {
  OrangeThreshold colour;
  /// Accepted blob area as a multiple of the expected marker disc area (after opening). Low
  /// enough for a marker at the image corner, high enough to refuse two touching blobs.
  double min_area_ratio = 0.4;
  double max_area_ratio = 2.2;
  /// Shape from the blob's second moments (robust on a pixel grid, unlike a perimeter): the
  /// ratio of the principal axes (1 for a disc, ~1.9 for half a disc) and the fill, area over
  /// the area of the ellipse with the same moments (1 for a filled ellipse, less for a ring or
  /// an L shape).
  double max_aspect = 1.5;
  double min_fill = 0.8;
  /// Sub-pixel centroid: each pixel near the blob weighs max(0, (R - B) - chroma_floor), the
  /// chroma of a marker pixel falling linearly with the part of the pixel the marker covers, so
  /// the partly covered edge pixels place the centre between pixels. The floor keeps grey
  /// pixels' noise out.
  int chroma_floor = 24;
};

/// One marker blob [px]; OpenCV pixel convention (centre of the top-left pixel = (0, 0)).
struct Blob {
  Vec2 centroid = Vec2::Zero();  ///< chroma-weighted, sub-pixel
  double area = 0;               ///< pixels after opening
  /// The chroma mass over the marker's full chroma [px^2]: the area the marker shows, whatever
  /// the background at its edge and the lighting, and kept by motion blur; a partly covered
  /// marker shows less than its projected disc.
  double chroma_area = 0;
  double aspect = 0;
  double fill = 0;
  cv::Rect box;                  ///< bounding box of the blob's pixels
};

enum class WindowResult {
  Found,    ///< exactly one blob passing the checks
  None,     ///< no blob, or only blobs failing the checks
  Several,  ///< more than one blob passes: the window cannot tell which is the marker
};

class MarkerDetector {
 public:
  /// `marker_radius_px`: expected marker radius in the image [px] (from the camera model);
  /// sets the coarse step (about 6 samples across a marker, at most 4 px) and the window sizes.
  MarkerDetector(const DetectorConfig& cfg, double marker_radius_px, int width, int height);

  /// Full-frame coarse-to-fine search: up to max_candidates blobs passing the checks, largest
  /// first, into `out` (cleared). Returns the number of blobs found before truncation, so a
  /// return value above out.size() says the frame has more orange blobs than were kept.
  int find_candidates(const cv::Mat& bgr, std::vector<Blob>& out, StageTimes& times);

  /// Refinement in one full-resolution window (clipped to the image).
  WindowResult measure_window(const cv::Mat& bgr, const cv::Rect& window, Blob& out,
                              StageTimes& times);

  /// Square window of half size `half` around `centre` [px].
  static cv::Rect window_around(const Vec2& centre, int half);

  int coarse_step() const { return step_; }
  double marker_radius_px() const { return radius_px_; }
  const DetectorConfig& config() const { return cfg_; }

  static constexpr int kMaxCandidates = 16;

 private:
  struct Component {
    int area = 0;
    double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // inclusive bounds
  };
  // Labels the 0/1 mask (w x h, stride w) 8-connected into components_; returns their count.
  int label(const std::uint8_t* mask, int w, int h);
  bool passes_checks(const Component& c, Blob& out) const;
  void subpixel_centroid(const cv::Mat& bgr, const cv::Rect& box, Blob& blob) const;
  void threshold(const cv::Mat& bgr, const cv::Rect& roi, int step, std::uint8_t* mask) const;

  DetectorConfig cfg_;
  double radius_px_;
  int step_;
  int width_, height_;
  // Integer form of the HSV box (see is_orange in the .cpp).
  int hue_min_60_, hue_max_60_, sat_min_256_, value_min_;
  std::vector<std::uint8_t> coarse_mask_, window_mask_, scratch_mask_;
  std::vector<std::int32_t> labels_, parent_, compact_;
  std::vector<Component> components_;
  std::vector<Blob> coarse_blobs_;
};

}  // namespace armop::vision
