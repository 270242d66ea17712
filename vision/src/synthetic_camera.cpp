#include "armop/vision/synthetic_camera.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

#include "armop/model/kinematics.hpp"

namespace armop::vision {
namespace {

// Appearance of the scene (BGR grey levels at the nominal exposure).
constexpr int kBackgroundFloor = 12;  // the darkest background pixel (vignetted corner)
constexpr double kBackground = 24;    // black fabric in the middle of the image
const cv::Scalar kPedestal(52, 52, 55);
const cv::Scalar kLink1(150, 150, 152), kLink2(168, 168, 170);
const cv::Scalar kHousing(92, 94, 98), kHousingFace(112, 114, 118), kTool(120, 120, 124);
const cv::Scalar kMarker(25, 110, 235);  // orange
const cv::Scalar kOcclusion(34, 34, 36);
constexpr int kShift = 4;  // sub-pixel bits of the drawing calls
constexpr double kSub = 1 << kShift;
constexpr int kNoisePad = 64;  // the noise texture is larger by this; a random offset per frame

// The arm's visible solids [m]: link bars, module housings (PR 90 / PR 70 sized), the gripper.
constexpr double kLink1Width = 0.09, kLink2Width = 0.07, kToolWidth = 0.05, kToolLength = 0.06;
constexpr double kShoulderRadius = 0.065, kElbowRadius = 0.055;
constexpr double kLinkZ = 0.045, kHousingZ = 0.05;  // front faces, in front of the joint plane
constexpr int kCircleVertices = 48;
constexpr double kMaxEdge = 0.03;  // polygon edges are subdivided so that distortion bends them
constexpr int kMaxBlurSteps = 16;

struct Shape {
  std::vector<cv::Point> pts;  // region pixels << kShift
  cv::Scalar colour;
  bool convex = true;
};

}  // namespace

struct SyntheticCamera::Renderer {
  CameraSetup setup;
  RobotParams model;
  int w, h;
  std::mt19937_64 rng;
  std::optional<Occlusion> occlusion;
  cv::Mat background;        // 8UC3 clean background (vignette, pedestal), W x H
  cv::Mat background_minus;  // background - kBackgroundFloor
  cv::Mat noise;             // 8UC3 (H + pad) x (W + pad): kBackgroundFloor + sensor noise
  cv::Mat layer;             // 8UC3 W x H: one blur step drawn over the background (ROI used)
  cv::Mat acc;               // 16UC3 W x H: sum of the blur steps (ROI used)
  cv::Mat board_rays;        // 32FC2 W x H: undistorted normalised coordinates (lazy)
  // Per frame, reused: projected outlines of every blur step, in image pixels.
  // Allocation-free after the first frames: `used` outlines of the pools are valid.
  std::vector<std::vector<Vec2>> outlines;
  std::vector<cv::Scalar> colours;
  std::vector<char> convex;
  std::size_t used = 0;
  std::vector<std::size_t> ends;  // end of each blur step's outlines
  std::uint64_t frames = 0;
  std::vector<cv::Point> pts;
  std::vector<Vec2> world_outline;

  Renderer(const CameraSetup& s, const RobotParams& m, std::uint64_t seed)
      : setup(s), model(m), w(s.model.intrinsics.width), h(s.model.intrinsics.height), rng(seed),
        occlusion(s.synthetic.occlusion) {
    make_background();
    make_noise(seed);
    layer.create(h, w, CV_8UC3);
    acc.create(h, w, CV_16UC3);
    ends.reserve(kMaxBlurSteps);
  }

  void make_background() {
    background.create(h, w, CV_8UC3);
    const double cx = 0.5 * (w - 1), cy = 0.5 * (h - 1), r2max = cx * cx + cy * cy;
    for (int y = 0; y < h; ++y) {
      auto* row = background.ptr<cv::Vec3b>(y);
      for (int x = 0; x < w; ++x) {
        // cos^4-like fall-off to the corners, never below the floor.
        const double r2 = ((x - cx) * (x - cx) + (y - cy) * (y - cy)) / r2max;
        const double v = kBackgroundFloor + (kBackground - kBackgroundFloor) * (1.0 - r2);
        row[x] = cv::Vec3b(cv::saturate_cast<uchar>(v + 1), cv::saturate_cast<uchar>(v),
                           cv::saturate_cast<uchar>(v));
      }
    }
    // The pedestal the arm stands on, behind the joint plane.
    std::vector<Vec2> column = {Vec2(-0.07, -0.6), Vec2(0.07, -0.6), Vec2(0.07, model.l0),
                                Vec2(-0.07, model.l0)};
    std::vector<Vec2> px;
    project_polygon(column, -0.06, px);
    std::vector<cv::Point> p;
    for (const Vec2& v : px) p.emplace_back(cvRound(v.x() * kSub), cvRound(v.y() * kSub));
    cv::fillPoly(background, std::vector<std::vector<cv::Point>>{p}, kPedestal, cv::LINE_AA,
                 kShift);
    cv::subtract(background, cv::Scalar::all(kBackgroundFloor), background_minus);
  }

  void make_noise(std::uint64_t seed) {
    cv::Mat n(h + kNoisePad, w + kNoisePad, CV_32FC3);
    cv::RNG r(seed * 2654435761u + 12345u);
    r.fill(n, cv::RNG::NORMAL, cv::Scalar::all(kBackgroundFloor),
           cv::Scalar::all(setup.synthetic.noise_std));
    n.convertTo(noise, CV_8UC3);
  }

  // World polygon in the plane z -> image pixels, edges subdivided.
  void project_polygon(const std::vector<Vec2>& poly, double z, std::vector<Vec2>& out) const {
    out.clear();
    for (std::size_t i = 0; i < poly.size(); ++i) {
      const Vec2& a = poly[i];
      const Vec2& b = poly[(i + 1) % poly.size()];
      const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / kMaxEdge)));
      for (int k = 0; k < steps; ++k) {
        const Vec2 p = a + (b - a) * (static_cast<double>(k) / steps);
        out.push_back(setup.model.project(Eigen::Vector3d(p.x(), p.y(), z)));
      }
    }
  }

  std::vector<Vec2>& next_outline(const cv::Scalar& colour, bool is_convex) {
    if (used == outlines.size()) {
      outlines.emplace_back();
      colours.emplace_back();
      convex.push_back(0);
    }
    colours[used] = colour;
    convex[used] = is_convex;
    outlines[used].clear();
    return outlines[used++];
  }

  void add_bar(const Vec2& from, const Vec2& to, double width, double extra, double z,
               const cv::Scalar& colour) {
    const Vec2 along = (to - from).normalized(), left(-along.y(), along.x());
    const Vec2 a = from - extra * along, b = to + extra * along, o = 0.5 * width * left;
    world_outline = {a - o, b - o, b + o, a + o};
    project_polygon(world_outline, z, next_outline(colour, false));
  }

  void add_circle(const Vec2& centre, double radius, double z, const cv::Scalar& colour) {
    std::vector<Vec2>& out = next_outline(colour, true);
    for (int k = 0; k < kCircleVertices; ++k) {
      const double phi = 2.0 * M_PI * k / kCircleVertices;
      out.push_back(setup.model.project(Eigen::Vector3d(centre.x() + radius * std::cos(phi),
                                                        centre.y() + radius * std::sin(phi), z)));
    }
  }

  // Every solid of the arm at q, back to front.
  void add_arm(const Vec2& q, double t) {
    const JointPoints j = joint_points(model, q);
    add_bar(j.shoulder, j.elbow, kLink1Width, 0.0, kLinkZ, kLink1);
    add_circle(j.shoulder, kShoulderRadius, kHousingZ, kHousing);
    add_circle(j.shoulder, 0.7 * kShoulderRadius, kHousingZ + 0.001, kHousingFace);
    add_bar(j.elbow, j.tool, kLink2Width, 0.0, kLinkZ, kLink2);
    add_circle(j.elbow, kElbowRadius, kHousingZ, kHousing);
    add_circle(j.elbow, 0.7 * kElbowRadius, kHousingZ + 0.001, kHousingFace);
    const Vec2 along = (j.tool - j.elbow).normalized();
    add_bar(j.tool - 0.5 * kToolLength * along, j.tool + 0.5 * kToolLength * along, kToolWidth, 0.0,
            kLinkZ, kTool);
    const auto markers = marker_positions(model, setup.markers, q);
    const double r = 0.5 * setup.markers.diameter;
    for (std::size_t i = 0; i < 3; ++i) {
      add_circle(markers[i].head<2>(), r, markers[i].z(), kMarker);
      if (occlusion && occlusion->marker == static_cast<int>(i) && occlusion->active_at(t)) {
        add_circle(markers[i].head<2>(), 1.6 * r, markers[i].z() + 0.01, kOcclusion);
      }
    }
  }

  cv::Rect bounds_of_outlines() const {
    double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
    for (std::size_t i = 0; i < used; ++i) {
      for (const Vec2& p : outlines[i]) {
        if (!std::isfinite(p.x()) || !std::isfinite(p.y())) continue;
        x0 = std::min(x0, p.x());
        y0 = std::min(y0, p.y());
        x1 = std::max(x1, p.x());
        y1 = std::max(y1, p.y());
      }
    }
    if (occlusion && !occlusion->rect.isEmpty()) {
      x0 = std::min(x0, occlusion->rect.min().x());
      y0 = std::min(y0, occlusion->rect.min().y());
      x1 = std::max(x1, occlusion->rect.max().x());
      y1 = std::max(y1, occlusion->rect.max().y());
    }
    const cv::Rect r(cv::Point(static_cast<int>(std::floor(std::max(x0, -1e6))) - 3,
                               static_cast<int>(std::floor(std::max(y0, -1e6))) - 3),
                     cv::Point(static_cast<int>(std::ceil(std::min(x1, 1e6))) + 4,
                               static_cast<int>(std::ceil(std::min(y1, 1e6))) + 4));
    return r & cv::Rect(0, 0, w, h);
  }

  // Draws outlines [first, last) into `dst` (a region of the image starting at `origin`).
  void draw(cv::Mat& dst, const cv::Point& origin, std::size_t first, std::size_t last) {
    for (std::size_t i = first; i < last; ++i) {
      pts.clear();
      for (const Vec2& p : outlines[i]) {
        if (!std::isfinite(p.x()) || !std::isfinite(p.y())) continue;
        pts.emplace_back(cvRound((p.x() - origin.x) * kSub), cvRound((p.y() - origin.y) * kSub));
      }
      if (pts.size() < 3) continue;
      if (convex[i]) {
        cv::fillConvexPoly(dst, pts.data(), static_cast<int>(pts.size()), colours[i], cv::LINE_AA,
                           kShift);
      } else {
        const cv::Point* p = pts.data();
        const int n = static_cast<int>(pts.size());
        cv::fillPoly(dst, &p, &n, 1, colours[i], cv::LINE_AA, kShift);
      }
    }
  }

  void draw_occlusion_rect(cv::Mat& dst, const cv::Point& origin, double t) {
    if (!occlusion || occlusion->rect.isEmpty() || !occlusion->active_at(t)) return;
    const Eigen::AlignedBox2d& r = occlusion->rect;
    cv::rectangle(dst, cv::Point(cvRound(r.min().x()) - origin.x, cvRound(r.min().y()) - origin.y),
                  cv::Point(cvRound(r.max().x()) - origin.x, cvRound(r.max().y()) - origin.y),
                  kOcclusion, cv::FILLED);
  }

  // out = noise + (1 - g) background + g * mean(steps) - floor, over `region`.
  void compose(cv::Mat& out, const cv::Rect& region, int steps, double gain, const cv::Point& off) {
    const int g = static_cast<int>(std::lround(gain * 4096.0));
    const int gk = static_cast<int>(std::lround(gain * 4096.0 / steps));
    const int n = region.width * 3;
    for (int y = region.y; y < region.y + region.height; ++y) {
      const uchar* bg = background.ptr<uchar>(y) + region.x * 3;
      const uchar* nz = noise.ptr<uchar>(y + off.y) + (region.x + off.x) * 3;
      uchar* o = out.ptr<uchar>(y) + region.x * 3;
      if (steps == 1) {
        const uchar* s = layer.ptr<uchar>(y) + region.x * 3;
        for (int i = 0; i < n; ++i) {
          const int v = nz[i] - kBackgroundFloor + (((4096 - g) * bg[i] + g * s[i] + 2048) >> 12);
          o[i] = static_cast<uchar>(std::clamp(v, 0, 255));
        }
      } else {
        const auto* s = acc.ptr<std::uint16_t>(y) + region.x * 3;
        for (int i = 0; i < n; ++i) {
          const int v = nz[i] - kBackgroundFloor + (((4096 - g) * bg[i] + gk * s[i] + 2048) >> 12);
          o[i] = static_cast<uchar>(std::clamp(v, 0, 255));
        }
      }
    }
  }

  double frame_gain() {
    std::normal_distribution<double> n(0.0, 1.0);
    return std::clamp(1.0 + setup.synthetic.exposure_jitter * n(rng), 0.5, 1.5);
  }

  cv::Point noise_offset() {
    std::uniform_int_distribution<int> d(0, kNoisePad - 1);
    const int x = d(rng);
    return cv::Point(x, d(rng));
  }

  void background_with_noise(cv::Mat& out, const cv::Point& off) {
    if (out.rows != h || out.cols != w || out.type() != CV_8UC3) out.create(h, w, CV_8UC3);
    cv::add(background_minus, noise(cv::Rect(off.x, off.y, w, h)), out);
  }

  int blur_steps(const Vec2& q_start, const Vec2& q_end) const {
    if (!setup.synthetic.motion_blur) return 1;
    // The largest image motion of a marker over the exposure, in pixels: one step per pixel (the drawing is anti-aliased).
    const auto a = marker_positions(model, setup.markers, q_start);
    const auto b = marker_positions(model, setup.markers, q_end);
    double motion = 0;
    for (std::size_t i = 0; i < 3; ++i) {
      motion = std::max(motion, (setup.model.project(a[i]) - setup.model.project(b[i])).norm());
    }
    if (!std::isfinite(motion)) return 1;
    return std::clamp(static_cast<int>(std::ceil(motion)) + 1, 1, kMaxBlurSteps);
  }

  void render(const Vec2& q_start, const Vec2& q_end, double t_mid, Frame& out) {
    const int steps = blur_steps(q_start, q_end);
    used = 0;
    ends.clear();
    for (int k = 0; k < steps; ++k) {
      const double s = steps == 1 ? 0.5 : (k + 0.5) / steps;
      add_arm(q_start + s * (q_end - q_start), t_mid);
      ends.push_back(used);
    }
    const cv::Point off = noise_offset();
    const double gain = frame_gain();
    background_with_noise(out.bgr, off);
    const cv::Rect region = bounds_of_outlines();
    if (region.area() > 0) {
      cv::Mat lay = layer(region), sum = acc(region);
      std::size_t first = 0;
      for (int k = 0; k < steps; ++k) {
        background(region).copyTo(lay);
        draw(lay, region.tl(), first, ends[static_cast<std::size_t>(k)]);
        draw_occlusion_rect(lay, region.tl(), t_mid);
        first = ends[static_cast<std::size_t>(k)];
        if (steps > 1) {
          if (k == 0) {
            lay.convertTo(sum, CV_16UC3);
          } else {
            cv::add(sum, lay, sum, cv::noArray(), CV_16U);
          }
        }
      }
      compose(out.bgr, region, steps, gain, off);
    }
    out.t = t_mid;
    out.exposure = setup.synthetic.exposure;
    out.index = frames++;
  }

  void ensure_rays() {
    if (!board_rays.empty()) return;
    board_rays.create(h, w, CV_32FC2);
    const Intrinsics& k = setup.model.intrinsics;
    for (int y = 0; y < h; ++y) {
      auto* row = board_rays.ptr<cv::Vec2f>(y);
      for (int x = 0; x < w; ++x) {
        const Vec2 n = k.undistort_normalized(Vec2((x - k.cx) / k.fx, (y - k.cy) / k.fy));
        row[x] = cv::Vec2f(static_cast<float>(n.x()), static_cast<float>(n.y()));
      }
    }
  }

  // Box-filtered value of one family of grid lines at a pixel: +-1 far from a line (the sign of
  // the cell's parity), a linear ramp across it over the pixel's footprint. `b` is the board
  // coordinate [squares], `grad` its gradient per pixel, so the ramp is exact for a line along a
  // pixel axis and symmetric (hence unbiased at corners) otherwise.
  static double line_coverage(double b, const Vec2& grad) {
    const double cell = std::floor(b), frac = b - cell;
    const bool even = (static_cast<long>(cell) & 1) == 0;
    const double d = frac < 0.5 ? frac : frac - 1.0;   // to the nearest line [squares]
    const double side = (frac < 0.5) == even ? 1.0 : -1.0;  // parity on the positive side
    // A unit pixel square spans |grad|_1 squares across the line.
    const double width = std::abs(grad.x()) + std::abs(grad.y());
    if (!(width > 0)) return side;
    return side * std::clamp(2.0 * d / width, -1.0, 1.0);
  }

  // The board's pixels over the background in `out` (noise and gain as the arm's).
  void draw_board(const Eigen::Matrix3d& Hn, int cols, int rows, double square, double gain,
                  const cv::Point& off, cv::Mat& out) {
    constexpr double kWhite = 215, kBlack = 35;
    const double x_min = -2.0, x_max = cols + 1.0, y_min = -2.0, y_max = rows + 1.0;  // [squares]
    const Eigen::Matrix3d H = Eigen::Vector3d(1 / square, 1 / square, 1).asDiagonal() * Hn;
    auto board_at = [&](const cv::Vec2f& n) {
      const Eigen::Vector3d b = H * Eigen::Vector3d(n[0], n[1], 1.0);
      return Vec2(b.x() / b.z(), b.y() / b.z());
    };
    for (int y = 0; y + 1 < h; ++y) {
      const auto* ray = board_rays.ptr<cv::Vec2f>(y);
      const auto* ray_below = board_rays.ptr<cv::Vec2f>(y + 1);
      const uchar* bg = background.ptr<uchar>(y);
      const uchar* nz = noise.ptr<uchar>(y + off.y) + off.x * 3;
      uchar* o = out.ptr<uchar>(y);
      for (int x = 0; x + 1 < w; ++x) {
        const Vec2 b = board_at(ray[x]);
        if (!(b.x() >= x_min && b.x() <= x_max && b.y() >= y_min && b.y() <= y_max)) continue;
        double value = kWhite;
        if (b.x() >= -1.0 && b.x() <= cols && b.y() >= -1.0 && b.y() <= rows) {
          const Vec2 du = board_at(ray[x + 1]) - b, dv = board_at(ray_below[x]) - b;
          const double sx = line_coverage(b.x(), Vec2(du.x(), dv.x()));
          const double sy = line_coverage(b.y(), Vec2(du.y(), dv.y()));
          // Cell (i, j) is black when i + j is even: the product of the two parities.
          value = 0.5 * (kWhite + kBlack) - 0.5 * (kWhite - kBlack) * sx * sy;
        }
        for (int c = 0; c < 3; ++c) {
          const double v = nz[3 * x + c] - kBackgroundFloor + bg[3 * x + c] +
                           gain * (value - bg[3 * x + c]);
          o[3 * x + c] = cv::saturate_cast<uchar>(v);
        }
      }
    }
  }

  void render_checkerboard(const Eigen::Isometry3d& board_in_world, int cols, int rows,
                           double square, Frame& out) {
    ensure_rays();
    // Board plane (z_b = 0) -> camera: X_c = R_cb X_b + t_cb; normalised (x, y, 1) ~ [r1 r2 t] (bx by 1).
    const Eigen::Matrix3d R_cb = setup.model.R * board_in_world.linear();
    const Eigen::Vector3d t_cb = setup.model.R * board_in_world.translation() + setup.model.t;
    Eigen::Matrix3d M;
    M << R_cb.col(0), R_cb.col(1), t_cb;
    const Eigen::Matrix3d Hn = M.inverse();  // normalised image -> board
    // The printed face (-z_b) must face the camera: the camera centre in board z < 0.
    const bool facing = (R_cb.transpose() * -t_cb).z() < 0;
    const cv::Point off = noise_offset();
    const double gain = frame_gain();
    background_with_noise(out.bgr, off);
    if (facing) draw_board(Hn, cols, rows, square, gain, off, out.bgr);
    out.t = 0;
    out.exposure = setup.synthetic.exposure;
    out.index = frames++;
  }
};

SyntheticCamera::SyntheticCamera(const CameraSetup& setup, const RobotParams& model,
                                 std::uint64_t seed)
    : impl_(std::make_unique<Renderer>(setup, model, seed)) {}
SyntheticCamera::~SyntheticCamera() = default;
SyntheticCamera::SyntheticCamera(SyntheticCamera&&) noexcept = default;
SyntheticCamera& SyntheticCamera::operator=(SyntheticCamera&&) noexcept = default;

void SyntheticCamera::render(const Vec2& q_start, const Vec2& q_end, double t_mid, Frame& out) {
  impl_->render(q_start, q_end, t_mid, out);
}

void SyntheticCamera::render_checkerboard(const Eigen::Isometry3d& board_in_world, int cols,
                                          int rows, double square, Frame& out) {
  impl_->render_checkerboard(board_in_world, cols, rows, square, out);
}

void SyntheticCamera::set_occlusion(const std::optional<Occlusion>& occlusion) {
  impl_->occlusion = occlusion;
}

int SyntheticCamera::width() const { return impl_->w; }
int SyntheticCamera::height() const { return impl_->h; }

}  // namespace armop::vision
