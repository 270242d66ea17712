#pragma once
// A camera image resampled onto the arm's plane through the plane homography, e.g. as the
// background of a drawing template. OpenCV stays inside armop_vision: images cross this header
// as encoded bytes or as plain RGBA pixels. Every call allocates (setup-time code, not the loop).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/vision/camera_model.hpp"

namespace armop::vision {

/// An image that cannot be decoded or encoded: InvalidInput on "image".
class ImageError : public Error {
 public:
  explicit ImageError(const std::string& message)
      : Error(ErrorKind::InvalidInput, "image", message) {}
};

/// 8-bit RGBA pixels, row-major, row 0 at the top; rgba.size() == 4 * width * height.
struct RgbaImage {
  int width = 0;   ///< [px]
  int height = 0;  ///< [px]
  std::vector<std::uint8_t> rgba;

  [[nodiscard]] const std::uint8_t* pixel(int column, int row) const {
    return rgba.data() + 4 * (static_cast<std::size_t>(row) * width + column);
  }
};

/// Upper bound on width * height of a decoded or rectified image (a 2 m square at 1 px/mm is
/// 4 Mpx; this leaves room for large camera sensors). OpenCV's own decoder limit
/// (OPENCV_IO_MAX_IMAGE_PIXELS) bounds memory while decoding.
inline constexpr std::int64_t kMaxImagePixels = 64'000'000;

/// Decodes any image format OpenCV reads (PNG, JPEG, BMP, TIFF, ...). Grey becomes RGB, alpha is
/// kept (opaque if the file has none), 16-bit channels are scaled to 8 bits. Pixels stay on the
/// grid the file stores: EXIF orientation is not applied, since a homography refers to the
/// sensor's pixels. Throws ImageError if the bytes are not a readable image (PNG and JPEG are
/// checked for truncation and, PNG, chunk CRCs first) or it has more than kMaxImagePixels.
[[nodiscard]] RgbaImage decode_image(std::string_view encoded);

/// PNG bytes of `image`. Throws Error{InvalidInput} if rgba.size() does not match the size,
/// ImageError if encoding fails.
[[nodiscard]] std::string encode_png(const RgbaImage& image);

/// `camera` with the lens distortion of `intrinsics` removed, on the same pixel grid (the ideal
/// pinhole image with the same camera matrix): what a calibration's plane homography expects.
/// Throws ImageError if the image is not the calibration's size.
[[nodiscard]] RgbaImage undistort_image(const RgbaImage& camera, const Intrinsics& intrinsics);

/// Resamples `camera` onto the axis-aligned rectangle `world_rect` [m] of the arm's plane at
/// `pixels_per_metre`. `world_from_pixel` maps image pixel (u, v, 1) to world (x, y, 1) up to
/// scale (OpenCV pixel convention: the centre of the top-left pixel is (0, 0)).
///
/// The output is ceil(size · pixels_per_metre) pixels on each axis; output pixel (i, j) (column,
/// row) has its centre at world (min.x + (i + ½)/ppm, max.y − (j + ½)/ppm), so row 0 is the top
/// of the rectangle (world y up, image rows down). Bilinear interpolation; world points the
/// camera does not see (outside the image, or beyond the plane's vanishing line) are transparent.
/// Throws Error: InvalidRequest for a non-finite or singular homography, an empty rectangle or a
/// non-positive resolution, TooLarge for an output above kMaxImagePixels.
[[nodiscard]] RgbaImage rectify_to_plane(const RgbaImage& camera,
                                         const Eigen::Matrix3d& world_from_pixel,
                                         const Eigen::AlignedBox2d& world_rect,
                                         double pixels_per_metre);

}  // namespace armop::vision
