#include "armop/vision/plane_rectification.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "armop/model/error.hpp"

namespace armop::vision {
namespace {

// A view of the caller's pixels; OpenCV only reads through it.
cv::Mat view(const RgbaImage& image) {
  return cv::Mat(image.height, image.width, CV_8UC4, const_cast<std::uint8_t*>(image.rgba.data()));
}

RgbaImage copy_of(const cv::Mat& rgba) {
  RgbaImage out;
  out.width = rgba.cols;
  out.height = rgba.rows;
  out.rgba.resize(4 * static_cast<std::size_t>(rgba.cols) * rgba.rows);
  cv::Mat dst = view(out);
  rgba.copyTo(dst);
  return out;
}

std::uint32_t crc32(const unsigned char* data, std::size_t size) {
  static const std::array<std::uint32_t, 256> table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t n = 0; n < 256; ++n) {
      std::uint32_t c = n;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xedb88320u ^ (c >> 1) : c >> 1;
      t[n] = c;
    }
    return t;
  }();
  std::uint32_t c = 0xffffffffu;
  for (std::size_t i = 0; i < size; ++i) c = table[(c ^ data[i]) & 0xff] ^ (c >> 8);
  return c ^ 0xffffffffu;
}

std::uint32_t big_endian(const unsigned char* p) {
  return std::uint32_t(p[0]) << 24 | std::uint32_t(p[1]) << 16 | std::uint32_t(p[2]) << 8 | p[3];
}

// The codecs behind imdecode print their complaints about broken files to stderr and some still
// return an image (a truncated JPEG decodes grey below the cut). Checking the container first
// catches truncation and corruption with a message of our own, before any decoder sees it.
void check_container(std::string_view encoded) {
  const auto* b = reinterpret_cast<const unsigned char*>(encoded.data());
  const std::size_t n = encoded.size();
  static constexpr unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (n >= 8 && std::equal(kPng, kPng + 8, b)) {
    std::size_t at = 8;
    bool first = true;
    while (true) {
      if (n - at < 12) throw ImageError("cannot decode the image: truncated PNG (no IEND chunk)");
      const std::uint32_t length = big_endian(b + at);
      if (length > n - at - 12) {
        throw ImageError("cannot decode the image: truncated PNG (a chunk runs past the end)");
      }
      const std::string_view type(encoded.data() + at + 4, 4);
      if (first && type != "IHDR") {
        throw ImageError("cannot decode the image: corrupt PNG (no IHDR chunk first)");
      }
      if (crc32(b + at + 4, 4 + std::size_t(length)) != big_endian(b + at + 8 + length)) {
        throw ImageError("cannot decode the image: corrupt PNG (CRC error in chunk '" +
                         std::string(type) + "')");
      }
      if (type == "IEND") return;
      at += 12 + std::size_t(length);
      first = false;
    }
  }
  if (n >= 3 && b[0] == 0xff && b[1] == 0xd8 && b[2] == 0xff) {
    // Entropy-coded data stuffs every 0xFF, so FF D9 is the end-of-image marker.
    for (std::size_t i = n - 1; i >= 3; --i) {
      if (b[i - 1] == 0xff && b[i] == 0xd9) return;
    }
    throw ImageError("cannot decode the image: truncated JPEG (no end-of-image marker)");
  }
}

void check_size(const RgbaImage& image, const char* what) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgba.size() != 4 * static_cast<std::size_t>(image.width) * image.height) {
    throw Error(ErrorKind::InvalidInput, "image",
                std::string(what) + ": expected 4 * " + std::to_string(image.width) + " * " +
                    std::to_string(image.height) + " bytes of RGBA, got " +
                    std::to_string(image.rgba.size()));
  }
}

}  // namespace

RgbaImage decode_image(std::string_view encoded) {
  if (encoded.empty()) throw ImageError("the image file is empty");
  check_container(encoded);
  cv::Mat raw;
  try {
    const cv::Mat bytes(1, static_cast<int>(encoded.size()), CV_8UC1,
                        const_cast<char*>(encoded.data()));
    // UNCHANGED keeps alpha and the stored pixel grid (no EXIF rotation).
    raw = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw ImageError("cannot decode the image (" + std::string(e.what()) + ")");
  }
  if (raw.empty()) {
    throw ImageError("cannot decode the image: not a format OpenCV reads, or corrupt");
  }
  if (static_cast<std::int64_t>(raw.cols) * raw.rows > kMaxImagePixels) {
    throw ImageError("the image has " + std::to_string(raw.cols) + " x " +
                     std::to_string(raw.rows) + " pixels, more than the limit of " +
                     std::to_string(kMaxImagePixels));
  }
  if (raw.depth() == CV_16U) {
    raw.convertTo(raw, CV_8U, 1.0 / 257.0);
  } else if (raw.depth() != CV_8U) {
    throw ImageError("cannot use the image: pixels are neither 8 nor 16 bit integers");
  }
  cv::Mat rgba;
  switch (raw.channels()) {
    case 1:
      cv::cvtColor(raw, rgba, cv::COLOR_GRAY2RGBA);
      break;
    case 3:
      cv::cvtColor(raw, rgba, cv::COLOR_BGR2RGBA);
      break;
    case 4:
      cv::cvtColor(raw, rgba, cv::COLOR_BGRA2RGBA);
      break;
    default:
      throw ImageError("cannot use the image: " + std::to_string(raw.channels()) + " channels");
  }
  return copy_of(rgba);
}

std::string encode_png(const RgbaImage& image) {
  check_size(image, "encode_png");
  cv::Mat bgra;
  cv::cvtColor(view(image), bgra, cv::COLOR_RGBA2BGRA);
  std::vector<uchar> bytes;
  try {
    if (!cv::imencode(".png", bgra, bytes)) throw ImageError("PNG encoding failed");
  } catch (const cv::Exception& e) {
    throw ImageError("PNG encoding failed (" + std::string(e.what()) + ")");
  }
  return std::string(bytes.begin(), bytes.end());
}

RgbaImage undistort_image(const RgbaImage& camera, const Intrinsics& k) {
  check_size(camera, "undistort_image");
  if (camera.width != k.width || camera.height != k.height) {
    throw ImageError("the image is " + std::to_string(camera.width) + " x " +
                     std::to_string(camera.height) + " pixels, the camera calibration is for " +
                     std::to_string(k.width) + " x " + std::to_string(k.height));
  }
  cv::Mat K = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  cv::Mat d(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) d.at<double>(i) = k.distortion[static_cast<std::size_t>(i)];
  RgbaImage out;
  out.width = camera.width;
  out.height = camera.height;
  out.rgba.assign(camera.rgba.size(), 0);
  cv::Mat dst = view(out);
  cv::undistort(view(camera), dst, K, d, K);
  return out;
}

RgbaImage rectify_to_plane(const RgbaImage& camera, const Eigen::Matrix3d& world_from_pixel,
                           const Eigen::AlignedBox2d& world_rect, double pixels_per_metre) {
  check_size(camera, "rectify_to_plane");
  if (!world_from_pixel.allFinite()) {
    throw Error(ErrorKind::InvalidRequest, "homography",
                "plane homography: expected finite numbers");
  }
  const double norm = world_from_pixel.norm();
  if (!(std::abs(world_from_pixel.determinant()) > 1e-12 * norm * norm * norm)) {
    throw Error(ErrorKind::InvalidRequest, "homography",
                "plane homography: the matrix is singular");
  }
  if (!(std::isfinite(pixels_per_metre) && pixels_per_metre > 0.0)) {
    throw Error(
        ErrorKind::InvalidRequest, "pixels_per_metre",
        "rectification resolution must be > 0 px/m, got " + std::to_string(pixels_per_metre));
  }
  const Eigen::Vector2d size = world_rect.sizes();
  if (world_rect.isEmpty() || !world_rect.min().allFinite() || !world_rect.max().allFinite() ||
      !(size.minCoeff() > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "rectangle",
                "rectification rectangle must be finite and non-empty");
  }
  // Tolerates rectangles that are whole pixels up to rounding in the caller's arithmetic.
  const double cols = std::ceil(size.x() * pixels_per_metre - 1e-6);
  const double rows = std::ceil(size.y() * pixels_per_metre - 1e-6);
  if (cols * rows > static_cast<double>(kMaxImagePixels)) {
    throw Error(ErrorKind::TooLarge, "pixels_per_metre",
                "rectified image of " + std::to_string(cols) + " x " + std::to_string(rows) +
                    " pixels exceeds the limit of " + std::to_string(kMaxImagePixels));
  }

  // The homography is defined up to scale, also up to sign; fix the sign so that the pixels the
  // camera sees map with w > 0 (any image point does; take the centre). Then a world point with
  // w <= 0 under the inverse lies beyond the plane's vanishing line and has no pixel.
  Eigen::Matrix3d H = world_from_pixel;
  const Eigen::Vector3d centre(0.5 * (camera.width - 1), 0.5 * (camera.height - 1), 1.0);
  if ((H * centre).z() < 0.0) H = -H;
  const double ppm = pixels_per_metre;
  Eigen::Matrix3d out_from_world;
  out_from_world << ppm, 0.0, -world_rect.min().x() * ppm - 0.5,  //
      0.0, -ppm, world_rect.max().y() * ppm - 0.5,                //
      0.0, 0.0, 1.0;
  const Eigen::Matrix3d out_from_pixel = out_from_world * H;

  cv::Mat M(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) M.at<double>(r, c) = out_from_pixel(r, c);
  }
  RgbaImage out;
  out.width = static_cast<int>(cols);
  out.height = static_cast<int>(rows);
  out.rgba.assign(4 * static_cast<std::size_t>(out.width) * out.height, 0);
  cv::Mat dst = view(out);
  cv::warpPerspective(view(camera), dst, M, dst.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                      cv::Scalar(0, 0, 0, 0));

  // warpPerspective divides by w whatever its sign, which would mirror the image into the part
  // of the plane the camera cannot see.
  const Eigen::Vector3d w_row = out_from_pixel.inverse().row(2).transpose();
  for (int j = 0; j < out.height; ++j) {
    for (int i = 0; i < out.width; ++i) {
      if (w_row.dot(Eigen::Vector3d(i, j, 1.0)) <= 0.0) {
        std::uint8_t* p = out.rgba.data() + 4 * (static_cast<std::size_t>(j) * out.width + i);
        p[0] = p[1] = p[2] = p[3] = 0;
      }
    }
  }
  return out;
}

}  // namespace armop::vision
