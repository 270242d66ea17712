#include "armop/vision/marker_tracker.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "armop/model/kinematics.hpp"
#include "armop/vision/marker_geometry.hpp"

namespace armop::vision {
namespace {

using Clock = std::chrono::steady_clock;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat62 = Eigen::Matrix<double, 6, 2>;

bool all_zero(const MarkerLayout& layout) {
  return std::all_of(layout.offsets.begin(), layout.offsets.end(),
                     [](const Vec2& o) { return o.squaredNorm() == 0.0; });
}

// Fit residual: model marker centres (x, y) minus the observed ones [m].
Vec6 marker_residual(const RobotParams& model, const MarkerLayout& layout, const Vec2& q,
                     const std::array<Vec2, 3>& observed) {
  const std::array<Eigen::Vector3d, 3> m = marker_positions(model, layout, q);
  Vec6 r;
  for (int i = 0; i < 3; ++i) r.segment<2>(2 * i) = m[i].head<2>() - observed[i];
  return r;
}

// Expected marker radius in the image [px]: the mean over the three markers of the arm held
// upright, from a point on the marker's rim.
double expected_radius_px(const CameraSetup& setup, const RobotParams& model) {
  const auto centres = marker_positions(model, setup.markers, Vec2::Zero());
  double sum = 0;
  for (const Eigen::Vector3d& c : centres) {
    const Vec2 a = setup.model.project(c);
    const Vec2 b = setup.model.project(c + Eigen::Vector3d(0.5 * setup.markers.diameter, 0, 0));
    const Vec2 d = setup.model.project(c + Eigen::Vector3d(0, 0.5 * setup.markers.diameter, 0));
    sum += 0.5 * ((b - a).norm() + (d - a).norm());
  }
  return sum / 3.0;
}

double wrap(double a) { return std::remainder(a, 2.0 * RobotParams::kPi); }

// Image area of a marker disc centred at `centre` [px^2]: the projected rim as a polygon.
double projected_disc_area(const CameraSetup& setup, const Eigen::Vector3d& centre) {
  constexpr int kRim = 24;
  const double r = 0.5 * setup.markers.diameter;
  Vec2 first = Vec2::Zero(), prev = Vec2::Zero();
  double twice = 0;
  for (int k = 0; k <= kRim; ++k) {
    const double a = 2.0 * RobotParams::kPi * k / kRim;
    const Vec2 p = k == kRim ? first
                             : setup.model.project(centre + r * Eigen::Vector3d(std::cos(a), std::sin(a), 0));
    if (k == 0) first = p;
    if (k > 0) twice += prev.x() * p.y() - p.x() * prev.y();
    prev = p;
  }
  return 0.5 * std::abs(twice);
}

}  // namespace

const char* to_string(MeasureStatus status) {
  switch (status) {
    case MeasureStatus::Ok: return "ok";
    case MeasureStatus::MarkerLost: return "marker lost";
    case MeasureStatus::Ambiguous: return "ambiguous";
  }
  return "?";
}

MeasureStatus pose_from_pixels(const std::array<Vec2, 3>& pixels, const CameraSetup& setup,
                               const RobotParams& model, const PoseChecks& checks,
                               VisionMeasurement& m) {
  static constexpr const char* kOffPlane[3] = {
      "marker 1 (shoulder): its pixel's ray misses the marker plane",
      "marker 2 (elbow): its pixel's ray misses the marker plane",
      "marker 3 (tool): its pixel's ray misses the marker plane"};
  std::array<Vec2, 3> centres;
  for (int i = 0; i < 3; ++i) {
    const std::optional<Vec2> p = setup.model.pixel_to_plane(pixels[i], setup.markers.plane_offset);
    if (!p) {
      m.status = MeasureStatus::MarkerLost;
      m.reason = kOffPlane[i];
      return m.status;
    }
    centres[i] = *p;
  }
  // Eq. 32 (eq. 11's convention) on the marker centres: exact for markers on the joint centres,
  // the starting point of the fit otherwise.
  Vec2 q = joint_angles_from_markers({centres[0], centres[1], centres[2]});
  if (!all_zero(setup.markers)) {
    for (int step = 0; step < checks.gauss_newton_steps; ++step) {
      const Vec6 r = marker_residual(model, setup.markers, q, centres);
      Mat62 J;
      const double h = 1e-7;
      for (int k = 0; k < 2; ++k) {
        Vec2 dq = Vec2::Zero();
        dq[k] = h;
        J.col(k) = (marker_residual(model, setup.markers, q + dq, centres) -
                    marker_residual(model, setup.markers, q - dq, centres)) /
                   (2 * h);
      }
      const Vec2 delta = (J.transpose() * J).ldlt().solve(-J.transpose() * r);
      q += delta;
      if (delta.norm() < 1e-12) break;
    }
    q = Vec2(wrap(q[0]), wrap(q[1]));
  }
  // Joint centres: each marker centre minus its offset at the fitted pose.
  const std::array<Eigen::Vector3d, 3> at_q = marker_positions(model, setup.markers, q);
  const JointPoints joints = joint_points(model, q);
  const Vec2 joint_of[3] = {joints.shoulder, joints.elbow, joints.tool};
  for (int i = 0; i < 3; ++i) m.plane_points[i] = centres[i] - (at_q[i].head<2>() - joint_of[i]);
  m.residual = std::sqrt(marker_residual(model, setup.markers, q, centres).squaredNorm() / 3.0);
  m.q = q;

  const double link1 = (m.plane_points[1] - m.plane_points[0]).norm();
  const double link2 = (m.plane_points[2] - m.plane_points[1]).norm();
  if ((m.plane_points[0] - Vec2(0.0, model.l0)).norm() > checks.shoulder_tolerance) {
    m.status = MeasureStatus::MarkerLost;
    m.reason = "marker 1 (shoulder) is not at the shoulder";
  } else if (std::abs(link1 - model.l1) > checks.link_tolerance) {
    m.status = MeasureStatus::MarkerLost;
    m.reason = "markers 1 and 2 are not l1 apart";
  } else if (std::abs(link2 - model.l2) > checks.link_tolerance) {
    m.status = MeasureStatus::MarkerLost;
    m.reason = "markers 2 and 3 are not l2 apart";
  } else if (!(m.residual <= checks.residual_tolerance)) {
    m.status = MeasureStatus::MarkerLost;
    m.reason = "the markers do not fit the arm (residual over tolerance)";
  } else {
    m.status = MeasureStatus::Ok;
    m.reason = "";
  }
  return m.status;
}

MarkerTracker::MarkerTracker(const CameraSetup& setup, const RobotParams& model,
                             const TrackerConfig& cfg)
    : MarkerTracker(setup, model, cfg, setup.model.intrinsics.width,
                    setup.model.intrinsics.height) {}

MarkerTracker::MarkerTracker(const CameraSetup& setup, const RobotParams& model,
                             const TrackerConfig& cfg, int width, int height)
    : setup_(setup),
      model_(model),
      cfg_(cfg),
      detector_(cfg.detector, expected_radius_px(setup, model), width, height) {
  candidates_.reserve(MarkerDetector::kMaxCandidates);
  candidate_plane_.reserve(MarkerDetector::kMaxCandidates);
  candidate_on_plane_.reserve(MarkerDetector::kMaxCandidates);
  converted_.create(height, width, CV_8UC3);
}

void MarkerTracker::reset() {
  history_ = 0;
  search_next_ = true;
}

const cv::Mat& MarkerTracker::as_bgr(const cv::Mat& image) {
  if (image.type() == CV_8UC3) return image;
  // Grey or BGRA sources: one conversion into the preallocated buffer.
  if (image.type() == CV_8UC1) {
    cv::cvtColor(image, converted_, cv::COLOR_GRAY2BGR);
  } else if (image.type() == CV_8UC4) {
    cv::cvtColor(image, converted_, cv::COLOR_BGRA2BGR);
  } else {
    image.convertTo(converted_, CV_8UC3);
  }
  return converted_;
}

bool MarkerTracker::predict_pixels(double t, const Vec2* predicted_q,
                                   std::array<Vec2, 3>& out) const {
  if (predicted_q) {
    const auto centres = marker_positions(model_, setup_.markers, *predicted_q);
    for (int i = 0; i < 3; ++i) out[i] = setup_.model.project(centres[i]);
    return std::all_of(out.begin(), out.end(), [](const Vec2& p) { return p.allFinite(); });
  }
  if (history_ == 0) return false;
  out = last_pixels_;
  // Constant pixel velocity from the last two good frames, when they are recent.
  if (history_ >= 2 && last_t_ > prev_t_ && t > last_t_ && t - last_t_ <= 4 * (last_t_ - prev_t_)) {
    const double s = (t - last_t_) / (last_t_ - prev_t_);
    for (int i = 0; i < 3; ++i) out[i] += s * (last_pixels_[i] - prev_pixels_[i]);
  }
  return true;
}

bool MarkerTracker::areas_fit(const std::array<const Blob*, 3>& blobs, VisionMeasurement& m) const {
  static constexpr const char* kCovered[3] = {
      "marker 1 (shoulder) shows the wrong area (partly covered, or orange next to it)",
      "marker 2 (elbow) shows the wrong area (partly covered, or orange next to it)",
      "marker 3 (tool) shows the wrong area (partly covered, or orange next to it)"};
  const auto centres = marker_positions(model_, setup_.markers, m.q);
  for (int i = 0; i < 3; ++i) {
    const double a = blobs[i]->chroma_area / projected_disc_area(setup_, centres[i]);
    m.visible_area[i] = a;
    const PoseChecks& c = cfg_.checks;
    const bool changed = usual_area_[i] > 0 && std::abs(a / usual_area_[i] - 1.0) > c.area_change;
    if (a < c.area_min || a > c.area_max || changed) {
      m.status = MeasureStatus::MarkerLost;
      m.reason = kCovered[i];
      return false;
    }
  }
  return true;
}

bool MarkerTracker::track(const cv::Mat& bgr, const std::array<Vec2, 3>& predicted) {
  const int half = static_cast<int>(std::ceil(detector_.marker_radius_px() + cfg_.window_margin_px));
  for (int i = 0; i < 3; ++i) {
    Blob b;
    const WindowResult r =
        detector_.measure_window(bgr, MarkerDetector::window_around(predicted[i], half), b, m_.times);
    if (r != WindowResult::Found) return false;
    m_.pixels[i] = b.centroid;
    m_.found[i] = true;
    tracked_blobs_[i] = b;
  }
  const Clock::time_point t0 = Clock::now();
  if (pose_from_pixels(m_.pixels, setup_, model_, cfg_.checks, m_) == MeasureStatus::Ok) {
    areas_fit({&tracked_blobs_[0], &tracked_blobs_[1], &tracked_blobs_[2]}, m_);
  }
  m_.times.pose += std::chrono::duration<double>(Clock::now() - t0).count();
  return m_.ok();
}

void MarkerTracker::identify_by_geometry(const std::array<Vec2, 3>* predicted) {
  const std::size_t n = candidates_.size();
  const MarkerLayout& layout = setup_.markers;
  const PoseChecks& c = cfg_.checks;
  // Distances between marker centres, widened by what the offsets can change them by.
  const double off1 = layout.offsets[0].norm(), off2 = layout.offsets[1].norm();
  const double link2_markers = (Vec2(model_.l2, 0) + layout.offsets[2] - layout.offsets[1]).norm();
  const Vec2 shoulder(0.0, model_.l0);
  bool any1 = false, any2 = false;
  const char* covered = nullptr;  // a triple that fits but shows a marker partly covered
  int solutions = 0;
  VisionMeasurement best, second;
  double best_d = 0, second_d = 0;
  VisionMeasurement trial;
  for (std::size_t i = 0; i < n; ++i) {
    if (!candidate_on_plane_[i]) continue;
    if ((candidate_plane_[i] - shoulder).norm() > c.shoulder_tolerance + off1) continue;
    any1 = true;
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i || !candidate_on_plane_[j]) continue;
      const double d12 = (candidate_plane_[j] - candidate_plane_[i]).norm();
      if (std::abs(d12 - model_.l1) > c.link_tolerance + c.shoulder_tolerance + off1 + off2) continue;
      any2 = true;
      for (std::size_t k = 0; k < n; ++k) {
        if (k == i || k == j || !candidate_on_plane_[k]) continue;
        const double d23 = (candidate_plane_[k] - candidate_plane_[j]).norm();
        if (std::abs(d23 - link2_markers) > 2 * c.link_tolerance) continue;
        const std::array<Vec2, 3> px = {candidates_[i].centroid, candidates_[j].centroid,
                                        candidates_[k].centroid};
        if (pose_from_pixels(px, setup_, model_, c, trial) != MeasureStatus::Ok) continue;
        if (!areas_fit({&candidates_[i], &candidates_[j], &candidates_[k]}, trial)) {
          covered = trial.reason;
          continue;
        }
        trial.pixels = px;
        // How far this identity is from the prediction (0 without one).
        double d = 0;
        if (predicted) {
          for (int m = 0; m < 3; ++m) d += (px[m] - (*predicted)[m]).norm();
        }
        ++solutions;
        if (solutions == 1 || d < best_d) {
          second = best;
          second_d = best_d;
          best = trial;
          best_d = d;
        } else if (solutions == 2 || d < second_d) {
          second = trial;
          second_d = d;
        }
      }
    }
  }
  (void)second;
  if (solutions == 0) {
    m_.status = MeasureStatus::MarkerLost;
    m_.reason = covered ? covered
                : !any1 ? "marker 1 (shoulder) lost"
                : !any2 ? "marker 2 (elbow) lost"
                        : "marker 3 (tool) lost";
    return;
  }
  // Two identities fit the arm (the elbow and tool markers swapped fit at |beta| near 126 deg):
  // only a prediction clearly nearer one of them decides.
  if (solutions > 1 && !(predicted && best_d < 0.5 * second_d)) {
    m_.status = MeasureStatus::Ambiguous;
    m_.reason = predicted ? "two arm poses fit the markers and the prediction is between them"
                          : "two arm poses fit the markers; a predicted pose would decide";
    return;
  }
  m_.status = MeasureStatus::Ok;
  m_.reason = "";
  m_.q = best.q;
  m_.pixels = best.pixels;
  m_.found = {true, true, true};
  m_.plane_points = best.plane_points;
  m_.residual = best.residual;
  m_.visible_area = best.visible_area;
}

void MarkerTracker::learn_areas(const VisionMeasurement& m) {
  for (int i = 0; i < 3; ++i) {
    usual_area_[i] = usual_area_[i] > 0 ? usual_area_[i] + 0.1 * (m.visible_area[i] - usual_area_[i])
                                        : m.visible_area[i];
  }
}

void MarkerTracker::full_search(const cv::Mat& bgr, const std::array<Vec2, 3>* predicted) {
  m_.tracked = false;
  m_.found = {false, false, false};
  const int total = detector_.find_candidates(bgr, candidates_, m_.times);
  const Clock::time_point t0 = Clock::now();
  if (total > static_cast<int>(candidates_.size())) {
    m_.status = MeasureStatus::Ambiguous;
    m_.reason = "too many orange blobs in the image to tell the markers";
  } else {
    candidate_plane_.clear();
    candidate_on_plane_.clear();
    for (const Blob& b : candidates_) {
      const std::optional<Vec2> p = setup_.model.pixel_to_plane(b.centroid, setup_.markers.plane_offset);
      candidate_plane_.push_back(p ? *p : Vec2::Zero());
      candidate_on_plane_.push_back(p.has_value());
    }
    identify_by_geometry(predicted);
    if (!m_.ok()) {
      // No identity: the largest blobs stand in as the pixels (for the annotation), none found.
      for (std::size_t i = 0; i < candidates_.size() && i < 3; ++i) {
        m_.pixels[i] = candidates_[i].centroid;
      }
    }
  }
  m_.times.pose += std::chrono::duration<double>(Clock::now() - t0).count();
}

const VisionMeasurement& MarkerTracker::measure(const Frame& frame, const Vec2* predicted_q) {
  m_.times = StageTimes{};
  m_.t = frame.t;
  m_.exposure = frame.exposure;
  m_.found = {false, false, false};
  m_.tracked = false;
  const Clock::time_point t0 = Clock::now();
  const cv::Mat& bgr = as_bgr(frame.bgr);
  m_.times.convert = std::chrono::duration<double>(Clock::now() - t0).count();

  std::array<Vec2, 3> predicted;
  const bool have_prediction = predict_pixels(frame.t, predicted_q, predicted);
  if (have_prediction && !search_next_ && track(bgr, predicted)) {
    m_.tracked = true;
  } else {
    full_search(bgr, have_prediction ? &predicted : nullptr);
  }
  search_next_ = false;
  if (m_.ok()) {
    learn_areas(m_);
    if (history_ > 0 && frame.t > last_t_) {
      prev_pixels_ = last_pixels_;
      prev_t_ = last_t_;
      history_ = 2;
    } else {
      history_ = 1;
    }
    last_pixels_ = m_.pixels;
    last_t_ = frame.t;
  } else {
    history_ = 0;  // the next frame searches the whole image (or follows the model's prediction)
  }
  return m_;
}

void annotate(cv::Mat& bgr, const VisionMeasurement& m, const CameraSetup& setup,
              const RobotParams& model) {
  const cv::Scalar green(60, 220, 60), red(40, 40, 230), white(240, 240, 240);
  const double r = std::max(6.0, expected_radius_px(setup, model));
  auto pt = [](const Vec2& p) { return cv::Point(cvRound(p.x()), cvRound(p.y())); };
  for (int i = 0; i < 3; ++i) {
    if (!m.found[i] && m.ok()) continue;
    if (!m.pixels[i].allFinite() || (!m.found[i] && m.pixels[i].isZero())) continue;
    const cv::Scalar colour = m.ok() ? green : red;
    cv::circle(bgr, pt(m.pixels[i]), cvRound(r * 1.3), colour, 2, cv::LINE_AA);
    cv::putText(bgr, std::to_string(i + 1), pt(m.pixels[i] + Vec2(r * 1.4, -r * 1.4)),
                cv::FONT_HERSHEY_SIMPLEX, 0.8, colour, 2, cv::LINE_AA);
  }
  char text[160];
  if (m.ok()) {
    // The measured skeleton in the joint plane (z = 0).
    const JointPoints j = joint_points(model, m.q);
    const Vec2 chain[4] = {j.base, j.shoulder, j.elbow, j.tool};
    for (int i = 0; i < 3; ++i) {
      const Vec2 a = setup.model.project(Eigen::Vector3d(chain[i].x(), chain[i].y(), 0));
      const Vec2 b = setup.model.project(Eigen::Vector3d(chain[i + 1].x(), chain[i + 1].y(), 0));
      if (a.allFinite() && b.allFinite()) cv::line(bgr, pt(a), pt(b), green, 2, cv::LINE_AA);
    }
    std::snprintf(text, sizeof text, "alpha %.3f deg  beta %.3f deg%s",
                  m.q[0] * 180.0 / RobotParams::kPi, m.q[1] * 180.0 / RobotParams::kPi,
                  m.tracked ? "  (tracked)" : "");
  } else {
    std::snprintf(text, sizeof text, "no measurement: %s", m.reason);
  }
  cv::putText(bgr, text, cv::Point(20, 40), cv::FONT_HERSHEY_SIMPLEX, 1.0, m.ok() ? white : red, 2,
              cv::LINE_AA);
}

}  // namespace armop::vision
