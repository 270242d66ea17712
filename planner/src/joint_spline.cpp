// The JointSpline value type and its exact limit check.
#include "armop/planner/joint_spline.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <utility>

#include "armop/model/error.hpp"
#include "joint_spline_internal.hpp"

namespace armop::planner {

JointSpline::JointSpline() : pieces_(1), knot_times_{0.0, 0.0}, waypoint_times_{0.0} {}

JointSpline::JointSpline(std::vector<CubicPiece> pieces, std::vector<double> waypoint_times)
    : pieces_(std::move(pieces)), waypoint_times_(std::move(waypoint_times)) {
  if (pieces_.empty()) {
    throw Error(ErrorKind::InvalidRequest, "pieces",
                "JointSpline: expected at least 1 piece, got 0");
  }
  knot_times_.reserve(pieces_.size() + 1);
  knot_times_.push_back(0.0);
  for (std::size_t p = 0; p < pieces_.size(); ++p) {
    const CubicPiece& piece = pieces_[p];
    if (!std::isfinite(piece.duration) || piece.duration < 0.0 || !piece.coeffs.allFinite()) {
      std::ostringstream msg;
      msg << "JointSpline: piece " << p
          << " must have a finite duration >= 0 and finite coefficients, got duration "
          << piece.duration;
      throw Error(ErrorKind::InvalidRequest, "pieces", msg.str());
    }
    knot_times_.push_back(knot_times_.back() + piece.duration);
  }
  for (double t : waypoint_times_) {
    if (!std::isfinite(t)) {
      throw Error(ErrorKind::InvalidRequest, "waypoint_times",
                  "JointSpline: waypoint times must be finite, got " + std::to_string(t));
    }
  }
}

void JointSpline::evaluate(double t, Eigen::Vector2d& q, Eigen::Vector2d& qd,
                           Eigen::Vector2d& qdd) const {
  // NaN compares false everywhere; mapping it to t = 0 keeps the outputs finite for the loop.
  if (!(t > 0.0)) t = 0.0;
  t = std::min(t, duration());
  // Last knot <= t picks the piece; t == duration() stays on the last piece.
  auto it = std::upper_bound(knot_times_.begin() + 1, knot_times_.end() - 1, t);
  const std::size_t p = static_cast<std::size_t>(it - knot_times_.begin()) - 1;
  const auto& c = pieces_[p].coeffs;
  const double tau = t - knot_times_[p];
  q = c.col(0) + tau * (c.col(1) + tau * (c.col(2) + tau * c.col(3)));
  qd = c.col(1) + tau * (2.0 * c.col(2) + tau * 3.0 * c.col(3));
  qdd = 2.0 * c.col(2) + 6.0 * tau * c.col(3);
}

namespace detail {

void validate_waypoints(const std::vector<Eigen::Vector2d>& waypoints, const char* where) {
  if (waypoints.size() < 2) {
    throw Error(ErrorKind::InvalidRequest, "waypoints",
                std::string(where) + ": expected at least 2 waypoints, got " +
                    std::to_string(waypoints.size()));
  }
  for (std::size_t j = 0; j < waypoints.size(); ++j) {
    if (!waypoints[j].allFinite()) {
      std::ostringstream msg;
      msg << where << ": waypoint " << j << " must be finite, got (" << waypoints[j](0) << ", "
          << waypoints[j](1) << ")";
      throw Error(ErrorKind::InvalidRequest, "waypoints", msg.str());
    }
  }
}

void validate_limits(const JointLimits& limits, const char* where) {
  const auto ok = [](const Eigen::Vector2d& v) { return v.allFinite() && (v.array() > 0.0).all(); };
  for (const auto& [name, v] :
       {std::pair{"qd_max", &limits.qd_max}, std::pair{"qdd_max", &limits.qdd_max}}) {
    if (!ok(*v)) {
      std::ostringstream msg;
      msg << where << ": limits." << name << " must be finite and > 0 for every joint, got ("
          << (*v)(0) << ", " << (*v)(1) << ")";
      throw Error(ErrorKind::InvalidRequest, "limits", msg.str());
    }
  }
}

void piece_peaks(const CubicPiece& piece, Eigen::Vector2d& qd_peak, Eigen::Vector2d& qdd_peak) {
  const double h = piece.duration;
  for (int i = 0; i < 2; ++i) {
    const double a1 = piece.coeffs(i, 1);
    const double a2 = piece.coeffs(i, 2);
    const double a3 = piece.coeffs(i, 3);
    // Acceleration is linear on a piece, so its extrema are at the ends.
    qdd_peak(i) = std::max(std::abs(2.0 * a2), std::abs(2.0 * a2 + 6.0 * a3 * h));
    double v = std::max(std::abs(a1), std::abs(a1 + h * (2.0 * a2 + 3.0 * a3 * h)));
    // Interior velocity extremum where the acceleration crosses zero.
    if (a3 != 0.0) {
      const double tau = -a2 / (3.0 * a3);
      if (tau > 0.0 && tau < h) v = std::max(v, std::abs(a1 + tau * (2.0 * a2 + 3.0 * a3 * tau)));
    }
    qd_peak(i) = v;
  }
}

double segment_utilisation(const SplineSolver& solver, const JointLimits& limits,
                           std::vector<double>& per_segment) {
  std::fill(per_segment.begin(), per_segment.end(), 0.0);
  Eigen::Vector2d qd_peak;
  Eigen::Vector2d qdd_peak;
  const auto& pieces = solver.pieces();
  for (std::size_t p = 0; p < pieces.size(); ++p) {
    piece_peaks(pieces[p], qd_peak, qdd_peak);
    const double u = std::max(qd_peak.cwiseQuotient(limits.qd_max).maxCoeff(),
                              std::sqrt(qdd_peak.cwiseQuotient(limits.qdd_max).maxCoeff()));
    double& seg = per_segment[solver.segment_of_piece(p)];
    seg = std::max(seg, u);
  }
  return *std::max_element(per_segment.begin(), per_segment.end());
}

}  // namespace detail

JointSpline stretched_in_time(const JointSpline& spline, double factor) {
  if (!std::isfinite(factor) || !(factor > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "factor",
                "stretched_in_time: factor must be finite and > 0, got " + std::to_string(factor));
  }
  std::vector<CubicPiece> pieces = spline.pieces();
  for (CubicPiece& p : pieces) {
    p.duration *= factor;
    p.coeffs.col(1) /= factor;
    p.coeffs.col(2) /= factor * factor;
    p.coeffs.col(3) /= factor * factor * factor;
  }
  std::vector<double> times = spline.waypoint_times();
  for (double& t : times) t *= factor;
  return JointSpline(std::move(pieces), std::move(times));
}

LimitUsage limit_usage(const JointSpline& spline, const JointLimits& limits) {
  detail::validate_limits(limits, "limit_usage");
  LimitUsage usage;
  Eigen::Vector2d qd_peak;
  Eigen::Vector2d qdd_peak;
  for (const CubicPiece& piece : spline.pieces()) {
    detail::piece_peaks(piece, qd_peak, qdd_peak);
    usage.qd_ratio = usage.qd_ratio.cwiseMax(qd_peak.cwiseQuotient(limits.qd_max));
    usage.qdd_ratio = usage.qdd_ratio.cwiseMax(qdd_peak.cwiseQuotient(limits.qdd_max));
  }
  return usage;
}

}  // namespace armop::planner
