#include "armop/vision/marker_detector.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace armop::vision {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point& start) {
  const Clock::time_point now = Clock::now();
  const double s = std::chrono::duration<double>(now - start).count();
  start = now;
  return s;
}

constexpr double kPi = 3.14159265358979323846;

// Separable 3x3 minimum (erode) or maximum (dilate) of a 0/1 mask, outside the mask counting
// as 0: erosion then shrinks blobs touching the window border, which the window margins allow.
template <bool kMax>
void filter3x3(const std::uint8_t* in, std::uint8_t* tmp, std::uint8_t* out, int w, int h) {
  auto op = [](std::uint8_t a, std::uint8_t b) -> std::uint8_t {
    return kMax ? std::max(a, b) : std::min(a, b);
  };
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* r = in + static_cast<std::ptrdiff_t>(y) * w;
    std::uint8_t* t = tmp + static_cast<std::ptrdiff_t>(y) * w;
    for (int x = 0; x < w; ++x) {
      const std::uint8_t left = x > 0 ? r[x - 1] : 0, right = x + 1 < w ? r[x + 1] : 0;
      t[x] = op(op(left, r[x]), right);
    }
  }
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* up = y > 0 ? tmp + static_cast<std::ptrdiff_t>(y - 1) * w : nullptr;
    const std::uint8_t* mid = tmp + static_cast<std::ptrdiff_t>(y) * w;
    const std::uint8_t* down = y + 1 < h ? tmp + static_cast<std::ptrdiff_t>(y + 1) * w : nullptr;
    std::uint8_t* o = out + static_cast<std::ptrdiff_t>(y) * w;
    for (int x = 0; x < w; ++x) {
      o[x] = op(op(up ? up[x] : 0, mid[x]), down ? down[x] : 0);
    }
  }
}

int find_root(std::vector<std::int32_t>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];  // path halving
    i = parent[i];
  }
  return i;
}

}  // namespace

MarkerDetector::MarkerDetector(const DetectorConfig& cfg, double marker_radius_px, int width,
                               int height)
    : cfg_(cfg),
      radius_px_(std::max(1.0, marker_radius_px)),
      step_(std::clamp(static_cast<int>(std::floor(2.0 * radius_px_ / 6.0)), 1, 4)),
      width_(width),
      height_(height) {
  // Hue in [0, 60] deg with R max and B min is 60 (G - B) / (R - B); saturation (R - B) / R.
  // Scaled to integers: 16ths of a degree, 256ths of saturation.
  hue_min_60_ = static_cast<int>(std::lround(cfg.colour.hue_min_deg * 16.0));
  hue_max_60_ = static_cast<int>(std::lround(cfg.colour.hue_max_deg * 16.0));
  sat_min_256_ = static_cast<int>(std::lround(cfg.colour.saturation_min * 256.0));
  value_min_ = cfg.colour.value_min;

  const int cw = (width + step_ - 1) / step_, ch = (height + step_ - 1) / step_;
  // The largest window: a coarse blob of a marker (or of a few touching ones) plus margins; a
  // bigger orange area is refused before it gets a window (see find_candidates).
  const int max_window = static_cast<int>(std::ceil(8.0 * radius_px_)) + 8 * step_ + 16;
  const std::size_t window_px = static_cast<std::size_t>(max_window) * max_window;
  const std::size_t coarse_px = static_cast<std::size_t>(cw) * ch;
  coarse_mask_.resize(coarse_px);
  window_mask_.resize(window_px);
  scratch_mask_.resize(window_px);
  const std::size_t label_px = std::max(coarse_px, window_px);
  labels_.resize(label_px);
  parent_.resize(label_px / 2 + 2);
  compact_.resize(parent_.size());
  components_.reserve(label_px / 2 + 2);
  coarse_blobs_.reserve(kMaxCandidates);
}

cv::Rect MarkerDetector::window_around(const Vec2& centre, int half) {
  const int cx = static_cast<int>(std::lround(centre.x())), cy = static_cast<int>(std::lround(centre.y()));
  return {cx - half, cy - half, 2 * half + 1, 2 * half + 1};
}

void MarkerDetector::threshold(const cv::Mat& bgr, const cv::Rect& roi, int step,
                               std::uint8_t* mask) const {
  const int offset = step / 2;  // samples sit in the middle of their step x step cell
  const int cols = (roi.width - offset + step - 1) / step;
  const int rows = (roi.height - offset + step - 1) / step;
  const int hmin = hue_min_60_, hmax = hue_max_60_, smin = sat_min_256_, vmin = value_min_;
  for (int j = 0; j < rows; ++j) {
    const std::uint8_t* p = bgr.ptr<std::uint8_t>(roi.y + offset + j * step) + 3 * (roi.x + offset);
    std::uint8_t* m = mask + static_cast<std::ptrdiff_t>(j) * cols;
    for (int i = 0; i < cols; ++i, p += 3 * step) {
      const int b = p[0], g = p[1], r = p[2];
      const int c = r - b, gb = g - b;
      // HSV box with R >= G >= B: V = R, S = c / R, H = 60 gb / c, all without division.
      m[i] = static_cast<std::uint8_t>((r >= vmin) & (g <= r) & (gb >= 0) & (c * 256 >= smin * r) &
                                       (gb * 960 >= hmin * c) & (gb * 960 <= hmax * c));
    }
  }
}

int MarkerDetector::label(const std::uint8_t* mask, int w, int h) {
  int next = 1;
  parent_[0] = 0;
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* m = mask + static_cast<std::ptrdiff_t>(y) * w;
    std::int32_t* l = labels_.data() + static_cast<std::ptrdiff_t>(y) * w;
    const std::int32_t* up = y > 0 ? l - w : nullptr;
    for (int x = 0; x < w; ++x) {
      if (!m[x]) {
        l[x] = 0;
        continue;
      }
      // 8-connected: west, north-west, north, north-east were labelled already.
      std::int32_t nb[4] = {x > 0 ? l[x - 1] : 0, up && x > 0 ? up[x - 1] : 0, up ? up[x] : 0,
                            up && x + 1 < w ? up[x + 1] : 0};
      std::int32_t best = 0;
      for (std::int32_t n : nb) {
        if (n && (!best || n < best)) best = n;
      }
      if (!best) {
        if (next >= static_cast<int>(parent_.size())) {
          l[x] = 0;  // cannot happen for 8-connected labels within the sized buffers
          continue;
        }
        parent_[next] = next;
        l[x] = next++;
        continue;
      }
      l[x] = best;
      const int rb = find_root(parent_, best);
      for (std::int32_t n : nb) {
        if (n && n != best) {
          const int rn = find_root(parent_, n);
          if (rn != rb) parent_[std::max(rn, rb)] = std::min(rn, rb);
        }
      }
    }
  }
  // Compact the roots to 0..count-1; a root is the smallest label of its set, so it has its
  // index before any label that points to it.
  int count = 0;
  for (int i = 1; i < next; ++i) {
    if (parent_[i] == i) compact_[i] = count++;
  }
  for (int i = 1; i < next; ++i) compact_[i] = compact_[find_root(parent_, i)];
  components_.assign(static_cast<std::size_t>(count), Component{});
  for (int y = 0; y < h; ++y) {
    const std::int32_t* l = labels_.data() + static_cast<std::ptrdiff_t>(y) * w;
    for (int x = 0; x < w; ++x) {
      if (!l[x]) continue;
      Component& c = components_[static_cast<std::size_t>(compact_[l[x]])];
      if (c.area == 0) {
        c.x0 = c.x1 = x;
        c.y0 = c.y1 = y;
      }
      ++c.area;
      c.sx += x;
      c.sy += y;
      c.sxx += double(x) * x;
      c.syy += double(y) * y;
      c.sxy += double(x) * y;
      c.x0 = std::min(c.x0, x);
      c.x1 = std::max(c.x1, x);
      c.y0 = std::min(c.y0, y);
      c.y1 = std::max(c.y1, y);
    }
  }
  return count;
}

bool MarkerDetector::passes_checks(const Component& c, Blob& out) const {
  const double a = c.area;
  const double expected = kPi * radius_px_ * radius_px_;
  out.area = a;
  if (a < cfg_.min_area_ratio * expected || a > cfg_.max_area_ratio * expected) return false;
  const double mx = c.sx / a, my = c.sy / a;
  // Second moments of the pixels as unit squares (+1/12 each axis).
  const double vxx = c.sxx / a - mx * mx + 1.0 / 12.0;
  const double vyy = c.syy / a - my * my + 1.0 / 12.0;
  const double vxy = c.sxy / a - mx * my;
  const double tr = vxx + vyy, det = vxx * vyy - vxy * vxy;
  const double disc = std::sqrt(std::max(0.0, 0.25 * tr * tr - det));
  const double l_max = 0.5 * tr + disc, l_min = 0.5 * tr - disc;
  if (!(l_min > 0.0)) return false;
  out.aspect = std::sqrt(l_max / l_min);
  out.fill = a / (4.0 * kPi * std::sqrt(det));
  out.centroid = Vec2(mx, my);
  return out.aspect <= cfg_.max_aspect && out.fill >= cfg_.min_fill;
}

void MarkerDetector::subpixel_centroid(const cv::Mat& bgr, const cv::Rect& box, Blob& blob) const {
  const cv::Rect r = (box + cv::Size(4, 4) - cv::Point(2, 2)) & cv::Rect(0, 0, bgr.cols, bgr.rows);
  const int floor = cfg_.chroma_floor;
  // The marker's own full chroma: the mean over its inner half (fully covered pixels, even with
  // the motion blur of a fast arm), so the mass below reads as an area whatever the lighting.
  const double inner2 = 0.25 * radius_px_ * radius_px_;
  double sw = 0, sx = 0, sy = 0, inner_sum = 0;
  int inner_n = 0;
  for (int y = r.y; y < r.y + r.height; ++y) {
    const std::uint8_t* p = bgr.ptr<std::uint8_t>(y) + 3 * r.x;
    const double dy2 = (y - blob.centroid.y()) * (y - blob.centroid.y());
    int row_w = 0, row_xw = 0;
    for (int x = 0; x < r.width; ++x, p += 3) {
      const int w = std::max(0, int(p[2]) - int(p[0]) - floor);
      row_w += w;
      row_xw += w * x;
      const double dx = r.x + x - blob.centroid.x();
      if (dx * dx + dy2 <= inner2) {
        inner_sum += w;
        ++inner_n;
      }
    }
    sw += row_w;
    sx += row_xw;
    sy += double(row_w) * y;
  }
  if (sw > 0) blob.centroid = Vec2(r.x + sx / sw, sy / sw);
  const double full = inner_n > 0 ? inner_sum / inner_n : 0.0;
  blob.chroma_area = full > 0 ? sw / full : 0.0;
}

WindowResult MarkerDetector::measure_window(const cv::Mat& bgr, const cv::Rect& window, Blob& out,
                                            StageTimes& times) {
  Clock::time_point t = Clock::now();
  cv::Rect roi = window & cv::Rect(0, 0, bgr.cols, bgr.rows);
  // A window larger than the buffers keeps its centre.
  const int side = static_cast<int>(std::sqrt(static_cast<double>(window_mask_.size())));
  if (roi.width > side || roi.height > side) {
    const cv::Point c(roi.x + roi.width / 2, roi.y + roi.height / 2);
    roi = cv::Rect(c.x - std::min(roi.width, side) / 2, c.y - std::min(roi.height, side) / 2,
                   std::min(roi.width, side), std::min(roi.height, side)) &
          cv::Rect(0, 0, bgr.cols, bgr.rows);
  }
  if (roi.width < 3 || roi.height < 3) return WindowResult::None;
  const int w = roi.width, h = roi.height;
  threshold(bgr, roi, 1, window_mask_.data());
  times.threshold += seconds_since(t);

  // Opening: erosion then dilation, removing specks and thin lines of orange-ish noise.
  filter3x3<false>(window_mask_.data(), scratch_mask_.data(), window_mask_.data(), w, h);
  filter3x3<true>(window_mask_.data(), scratch_mask_.data(), window_mask_.data(), w, h);
  times.morphology += seconds_since(t);

  const int n = label(window_mask_.data(), w, h);
  int found = 0;
  double best_area = 0;
  for (int i = 0; i < n; ++i) {
    Blob b;
    if (!passes_checks(components_[static_cast<std::size_t>(i)], b)) continue;
    ++found;
    if (b.area > best_area) {
      const Component& c = components_[static_cast<std::size_t>(i)];
      best_area = b.area;
      out = b;
      out.box = cv::Rect(roi.x + c.x0, roi.y + c.y0, c.x1 - c.x0 + 1, c.y1 - c.y0 + 1);
      out.centroid += Vec2(roi.x, roi.y);
    }
  }
  if (found > 0) subpixel_centroid(bgr, out.box, out);
  times.centroids += seconds_since(t);
  if (found == 0) return WindowResult::None;
  return found == 1 ? WindowResult::Found : WindowResult::Several;
}

int MarkerDetector::find_candidates(const cv::Mat& bgr, std::vector<Blob>& out, StageTimes& times) {
  out.clear();
  Clock::time_point t = Clock::now();
  const int s = step_, offset = s / 2;
  const int cw = (bgr.cols - offset + s - 1) / s, ch = (bgr.rows - offset + s - 1) / s;
  threshold(bgr, cv::Rect(0, 0, bgr.cols, bgr.rows), s, coarse_mask_.data());
  times.threshold += seconds_since(t);

  const int n = label(coarse_mask_.data(), cw, ch);
  times.centroids += seconds_since(t);

  // A coarse blob smaller than a fifth of a marker is a speck (the coarse grid's opening); one
  // larger than a few markers cannot be a marker, nor can it be refined in a bounded window.
  const double coarse_marker = kPi * radius_px_ * radius_px_ / (double(s) * s);
  const int margin = static_cast<int>(std::ceil(0.5 * radius_px_)) + s + 3;
  const int side = static_cast<int>(std::sqrt(static_cast<double>(window_mask_.size())));
  int total = 0;
  // Copy the coarse boxes out first: refinement relabels into components_.
  coarse_blobs_.clear();
  int skipped = 0;
  for (int i = 0; i < n; ++i) {
    const Component& c = components_[static_cast<std::size_t>(i)];
    if (c.area < std::max(2.0, 0.2 * coarse_marker)) continue;
    const cv::Rect box(c.x0 * s + offset - s - margin, c.y0 * s + offset - s - margin,
                       (c.x1 - c.x0 + 2) * s + 2 * margin, (c.y1 - c.y0 + 2) * s + 2 * margin);
    if (box.width > side || box.height > side) {
      ++skipped;  // an orange area several markers large: not a marker
      continue;
    }
    if (coarse_blobs_.size() == coarse_blobs_.capacity()) {
      ++skipped;
      continue;
    }
    Blob b;
    b.box = box;
    coarse_blobs_.push_back(b);
  }
  (void)skipped;
  for (const Blob& coarse : coarse_blobs_) {
    Blob fine;
    if (measure_window(bgr, coarse.box, fine, times) == WindowResult::None) continue;
    // Neighbouring coarse blobs (a marker split by a thin occluder) refine to the same blob.
    const bool duplicate = std::any_of(out.begin(), out.end(), [&](const Blob& o) {
      return (o.centroid - fine.centroid).norm() < radius_px_;
    });
    if (duplicate) continue;
    ++total;
    if (out.size() < static_cast<std::size_t>(kMaxCandidates)) out.push_back(fine);
  }
  std::sort(out.begin(), out.end(), [](const Blob& a, const Blob& b) { return a.area > b.area; });
  return total;
}

}  // namespace armop::vision
