// Rectification of a camera image onto the arm's plane, against images synthesised independently:
// every pixel is shaded from the world point it sees (the forward camera model), never by warping.
#include "armop/vision/plane_rectification.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <vector>

#include "expect_error.hpp"

namespace armop::vision {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector2d;
using Eigen::Vector3d;

// A pinhole camera looking obliquely at the world plane z = 0 (x right, y up, metres).
struct Camera {
  Matrix3d K;
  Matrix3d R;  // rows: camera axes in world coordinates
  Vector3d centre;

  // Homogeneous pixel of world plane point p; z > 0 in front of the camera.
  Vector3d project(const Vector2d& p) const {
    return K * (R * (Vector3d(p.x(), p.y(), 0) - centre));
  }
  // The plane homography: pixel (u, v, 1) to world (x, y, 1) up to scale.
  Matrix3d world_from_pixel() const {
    Matrix3d pixel_from_world;
    pixel_from_world.col(0) = K * R.col(0);
    pixel_from_world.col(1) = K * R.col(1);
    pixel_from_world.col(2) = -K * R * centre;
    return pixel_from_world.inverse();
  }
};

// A 640 x 480 camera at `centre` [m] looking at `target` on the plane, image v towards world -y.
Camera camera_looking_at(const Vector3d& centre, const Vector3d& target) {
  Camera c;
  c.K << 600, 0, 319.5, 0, 600, 239.5, 0, 0, 1;
  c.centre = centre;
  const Vector3d forward = (target - c.centre).normalized();
  const Vector3d right = forward.cross(Vector3d(0, 1, 0)).normalized();  // image u
  const Vector3d down = forward.cross(right);                            // image v
  c.R.row(0) = right.transpose();
  c.R.row(1) = down.transpose();
  c.R.row(2) = forward.transpose();
  return c;
}

// 0.9 m out of the plane, below and beside the dots, looking up at them.
Camera oblique_camera() { return camera_looking_at({0.05, 0.05, 0.9}, {0.0, 0.45, 0.0}); }

struct Dot {
  Vector2d centre;  // [m]
  double radius;    // [m]
};

std::vector<Dot> dot_pattern() {
  std::vector<Dot> dots;
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 4; ++j)
      dots.push_back({Vector2d(-0.16 + 0.08 * i, 0.33 + 0.08 * j), 0.012});
  }
  return dots;
}

// White dots on grey, 4 x 4 supersampled so that edges are anti-aliased like a real image.
RgbaImage synthesise(const Camera& cam, const std::vector<Dot>& dots, int width, int height) {
  const Matrix3d H = cam.world_from_pixel();
  RgbaImage img{width, height, std::vector<std::uint8_t>(4 * std::size_t(width) * height)};
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      double white = 0;
      for (int sv = 0; sv < 4; ++sv) {
        for (int su = 0; su < 4; ++su) {
          const Vector3d w = H * Vector3d(u - 0.375 + 0.25 * su, v - 0.375 + 0.25 * sv, 1);
          const Vector2d p = w.hnormalized();
          for (const Dot& d : dots) {
            if ((p - d.centre).norm() < d.radius) white += 1.0 / 16;
          }
        }
      }
      std::uint8_t* px = img.rgba.data() + 4 * (std::size_t(v) * width + u);
      px[0] = px[1] = px[2] = static_cast<std::uint8_t>(std::lround(50 + 200 * white));
      px[3] = 255;
    }
  }
  return img;
}

// Centroid of the brightness above the background in a square window [px].
Vector2d centroid(const RgbaImage& img, const Vector2d& around, int half) {
  double sum = 0;
  Vector2d acc = Vector2d::Zero();
  for (int j = int(around.y()) - half; j <= int(around.y()) + half; ++j) {
    for (int i = int(around.x()) - half; i <= int(around.x()) + half; ++i) {
      const double weight = std::max(0.0, img.pixel(i, j)[0] - 50.0);
      sum += weight;
      acc += weight * Vector2d(i, j);
    }
  }
  return acc / sum;
}

const Eigen::AlignedBox2d kRect(Vector2d(-0.25, 0.25), Vector2d(0.25, 0.65));
constexpr double kPpm = 1000.0;

// Output pixel of world point p (the documented convention: centres at min.x + (i + ½)/ppm, ...).
Vector2d output_pixel(const Vector2d& p) {
  return Vector2d((p.x() - kRect.min().x()) * kPpm - 0.5, (kRect.max().y() - p.y()) * kPpm - 0.5);
}

TEST(PlaneRectification, DotsLandAtTheirWorldPositions) {
  const Camera cam = oblique_camera();
  const std::vector<Dot> dots = dot_pattern();
  const RgbaImage camera = synthesise(cam, dots, 640, 480);
  // The dots appear clearly distorted in the camera image: the test would notice an affine fit.
  const Vector2d near = cam.project(dots.front().centre).hnormalized();
  const Vector2d far = cam.project(dots.back().centre).hnormalized();
  ASSERT_TRUE(near.x() > 0 && near.x() < 640 && far.y() > 0 && far.y() < 480);

  const RgbaImage plane = rectify_to_plane(camera, cam.world_from_pixel(), kRect, kPpm);
  EXPECT_EQ(plane.width, 500);
  EXPECT_EQ(plane.height, 400);
  for (const Dot& d : dots) {
    const Vector2d expected = output_pixel(d.centre);
    const Vector2d found = centroid(plane, expected, 20);
    // 0.25 mm: a quarter of an output pixel, with camera pixels up to ~1.6 mm on the far dots.
    EXPECT_NEAR((found - expected).norm(), 0.0, 0.25)
        << "dot at " << d.centre.transpose() << " m found at pixel " << found.transpose();
    EXPECT_EQ(plane.pixel(int(std::lround(expected.x())), int(std::lround(expected.y())))[3], 255);
  }
  // Scale is unobservable: the homography times any non-zero factor, negative too, is the same.
  const RgbaImage scaled = rectify_to_plane(camera, -3.5 * cam.world_from_pixel(), kRect, kPpm);
  EXPECT_EQ(scaled.rgba, plane.rgba);
}

TEST(PlaneRectification, WhatTheCameraDoesNotSeeIsTransparent) {
  const Camera oblique = oblique_camera();
  const RgbaImage camera = synthesise(oblique, dot_pattern(), 640, 480);
  const Eigen::AlignedBox2d wide(Vector2d(-3.0, -3.0), Vector2d(3.0, 3.0));
  const double ppm = 100.0;  // 1 px per cm
  auto alpha_at = [&](const RgbaImage& plane, const Vector2d& p) {
    const int i = int((p.x() - wide.min().x()) * ppm), j = int((wide.max().y() - p.y()) * ppm);
    return plane.pixel(i, j)[3];
  };
  const RgbaImage plane = rectify_to_plane(camera, oblique.world_from_pixel(), wide, ppm);
  EXPECT_EQ(alpha_at(plane, {0.0, 0.45}), 255);  // looked at
  EXPECT_EQ(alpha_at(plane, {2.5, 0.45}), 0);    // beside the view

  // A camera 0.3 m above the plane looking along it sees the horizon. A plane point behind it has
  // a mirrored projection inside the image (in the sky), which a plain perspective warp would show.
  const Camera grazing = camera_looking_at({0.0, 0.0, 0.3}, {0.0, 5.0, 0.0});
  const RgbaImage sky = synthesise(grazing, {}, 640, 480);
  const RgbaImage along = rectify_to_plane(sky, grazing.world_from_pixel(), wide, ppm);
  const Vector2d ahead(0.0, 2.0), behind(0.0, -2.0);
  ASSERT_GT(grazing.project(ahead).z(), 0.0);
  const Vector3d h = grazing.project(behind);
  ASSERT_LT(h.z(), 0.0);
  const Vector2d mirrored = h.hnormalized();
  ASSERT_TRUE(mirrored.x() > 0 && mirrored.x() < 639 && mirrored.y() > 0 && mirrored.y() < 479)
      << mirrored.transpose();
  EXPECT_EQ(alpha_at(along, ahead), 255);
  EXPECT_EQ(alpha_at(along, behind), 0);
}

TEST(PlaneRectification, PngRoundTripIsLossless) {
  RgbaImage img{3, 2, {}};
  for (int k = 0; k < 24; ++k) img.rgba.push_back(static_cast<std::uint8_t>(k * 11));
  const std::string png = encode_png(img);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  const RgbaImage back = decode_image(png);
  EXPECT_EQ(back.width, 3);
  EXPECT_EQ(back.height, 2);
  EXPECT_EQ(back.rgba, img.rgba);
}

TEST(PlaneRectification, UnreadableImagesAndBadArgumentsThrow) {
  EXPECT_THROW((void)decode_image(""), ImageError);
  EXPECT_THROW((void)decode_image("not an image at all"), ImageError);
  RgbaImage img{4, 4, std::vector<std::uint8_t>(64, 200)};
  const std::string png = encode_png(img);
  EXPECT_THROW((void)decode_image(png.substr(0, png.size() / 2)), ImageError);  // truncated
  std::string corrupt = png;
  for (std::size_t k = 16; k < corrupt.size(); ++k)
    corrupt[k] = static_cast<char>(corrupt[k] ^ 0x5a);
  EXPECT_THROW((void)decode_image(corrupt), ImageError);
  // Truncated JPEG (no end-of-image marker): libjpeg would decode it grey below the cut.
  try {
    (void)decode_image(std::string("\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01", 13));
    ADD_FAILURE() << "expected an ImageError";
  } catch (const ImageError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidInput);
    EXPECT_EQ(e.field(), "image");
    EXPECT_NE(std::string(e.what()).find("truncated JPEG"), std::string::npos) << e.what();
  }

  const Matrix3d H = oblique_camera().world_from_pixel();
  EXPECT_ERROR((void)rectify_to_plane(img, Matrix3d::Zero(), kRect, kPpm),
               ErrorKind::InvalidRequest, "homography");
  Matrix3d rank2 = H;
  rank2.row(2) = rank2.row(0) + rank2.row(1);
  EXPECT_ERROR((void)rectify_to_plane(img, rank2, kRect, kPpm), ErrorKind::InvalidRequest,
               "homography");
  Matrix3d nan = H;
  nan(1, 1) = std::nan("");
  EXPECT_ERROR((void)rectify_to_plane(img, nan, kRect, kPpm), ErrorKind::InvalidRequest,
               "homography");
  EXPECT_ERROR((void)rectify_to_plane(img, H, Eigen::AlignedBox2d(), kPpm),
               ErrorKind::InvalidRequest, "rectangle");
  EXPECT_ERROR((void)rectify_to_plane(img, H, kRect, 0.0), ErrorKind::InvalidRequest,
               "pixels_per_metre");
  EXPECT_ERROR((void)rectify_to_plane(img, H, kRect, 1e9), ErrorKind::TooLarge, "pixels_per_metre");
  RgbaImage short_buffer{4, 4, std::vector<std::uint8_t>(63)};
  EXPECT_ERROR((void)rectify_to_plane(short_buffer, H, kRect, kPpm), ErrorKind::InvalidInput,
               "image");
  EXPECT_ERROR((void)encode_png(short_buffer), ErrorKind::InvalidInput, "image");
}

}  // namespace
}  // namespace armop::vision
