// Step 1 of the spline: the C2 interpolant for given segment durations.
//
// Moment form (Biagiotti & Melchiorri, "Trajectory Planning for Automatic Machines and Robots",
// sec. 4.4): the unknowns are the knot accelerations M_k; on a piece of duration h from (y_k, M_k)
// to (y_k+1, M_k+1) the acceleration is linear, and velocity continuity at an interior knot k is
//   h_k-1 M_k-1 + 2 (h_k-1 + h_k) M_k + h_k M_k+1 = 6 [(y_k+1 - y_k)/h_k - (y_k - y_k-1)/h_k-1].
// Rest with zero acceleration at both ends fixes M_0 = M_N = 0 and v_0 = v_N = 0; the two extra
// conditions are paid for by the free positions of knots 1 and N-1, which v_0 = 0 and v_N = 0 give
// as y_1 = y_0 + h_0^2 M_1 / 6 and y_N-1 = y_N + h_N-1^2 M_N-1 / 6. Substituting them keeps the
// system tridiagonal, and with the free knots at segment midpoints it stays strictly diagonally
// dominant, so the Thomas algorithm needs no pivoting.
#include <cmath>
#include <sstream>
#include <utility>

#include "armop/model/error.hpp"
#include "armop/planner/joint_spline.hpp"
#include "joint_spline_internal.hpp"

namespace armop::planner {
namespace detail {

SplineSolver::SplineSolver(std::vector<Eigen::Vector2d> points) : points_(std::move(points)) {
  if (points_.size() < 2) {
    throw Error(ErrorKind::InvalidRequest, "points",
                "SplineSolver: expected at least 2 points, got " + std::to_string(points_.size()));
  }
  const std::size_t n = points_.size() + 1;  // pieces
  h_.resize(n);
  y_.resize(n + 1);
  sub_.resize(n - 1);
  diag_.resize(n - 1);
  sup_.resize(n - 1);
  rhs_.resize(n - 1);
  m_.resize(n + 1);
  pieces_.resize(n);
  y_.front() = points_.front();
  y_.back() = points_.back();
  for (std::size_t j = 1; j + 1 < points_.size(); ++j) y_[j + 1] = points_[j];
}

std::size_t SplineSolver::segment_of_piece(std::size_t p) const {
  const std::size_t segments = segment_count();
  if (segments == 1) return 0;
  if (p <= 1) return 0;
  if (p >= segments) return segments - 1;
  return p - 1;
}

void SplineSolver::solve(const std::vector<double>& segment_durations) {
  const std::size_t segments = segment_count();
  const std::size_t n = pieces_.size();
  if (segments == 1) {
    h_[0] = h_[1] = h_[2] = segment_durations[0] / 3.0;
  } else {
    h_[0] = h_[1] = 0.5 * segment_durations.front();
    for (std::size_t s = 1; s + 1 < segments; ++s) h_[s + 1] = segment_durations[s];
    h_[n - 2] = h_[n - 1] = 0.5 * segment_durations.back();
  }

  // Row r is the continuity condition at knot k = r + 1; unknowns M_1 .. M_N-1.
  const double e_first = h_[0] * h_[0] / 6.0;
  const double e_last = h_[n - 1] * h_[n - 1] / 6.0;
  for (std::size_t k = 1; k < n; ++k) {
    const std::size_t r = k - 1;
    sub_[r] = h_[k - 1];
    diag_[r] = 2.0 * (h_[k - 1] + h_[k]);
    sup_[r] = h_[k];
    // A free knot y_j = base + e * M_j is a neighbour of row k only for |j - k| <= 1, so its M_j
    // part moves into the band; the base stays on the right-hand side. Writing the right-hand
    // side as differences keeps it exactly zero for a joint that does not move, so such a joint
    // gets exactly constant pieces.
    const auto base = [&](std::size_t j) -> const Eigen::Vector2d& {
      if (j == 1) return y_.front();
      if (j == n - 1) return y_.back();
      return y_[j];
    };
    const double w_prev = 6.0 / h_[k - 1];
    const double w_next = 6.0 / h_[k];
    rhs_[r] = w_next * (base(k + 1) - base(k)) - w_prev * (base(k) - base(k - 1));
    double unused = 0.0;  // M_0 and M_N are zero: their coefficients do not matter
    const auto move_free_knot = [&](std::size_t j, double w, double& coeff) {
      if (j == 1) coeff -= w * e_first;
      if (j == n - 1) coeff -= w * e_last;
    };
    move_free_knot(k - 1, w_prev, k - 1 == 0 ? unused : sub_[r]);
    move_free_knot(k, -(w_prev + w_next), diag_[r]);
    move_free_knot(k + 1, w_next, k + 1 == n ? unused : sup_[r]);
  }

  // Thomas algorithm, forward sweep in place.
  const std::size_t rows = n - 1;
  for (std::size_t r = 1; r < rows; ++r) {
    const double f = sub_[r] / diag_[r - 1];
    diag_[r] -= f * sup_[r - 1];
    rhs_[r] -= f * rhs_[r - 1];
  }
  m_[0].setZero();
  m_[n].setZero();
  m_[rows] = rhs_[rows - 1] / diag_[rows - 1];
  for (std::size_t r = rows - 1; r-- > 0;) m_[r + 1] = (rhs_[r] - sup_[r] * m_[r + 2]) / diag_[r];

  y_[1] = y_.front() + e_first * m_[1];
  y_[n - 1] = y_.back() + e_last * m_[n - 1];

  for (std::size_t p = 0; p < n; ++p) {
    const double h = h_[p];
    CubicPiece& piece = pieces_[p];
    piece.duration = h;
    piece.coeffs.col(0) = y_[p];
    piece.coeffs.col(1) = (y_[p + 1] - y_[p]) / h - h * (2.0 * m_[p] + m_[p + 1]) / 6.0;
    piece.coeffs.col(2) = 0.5 * m_[p];
    piece.coeffs.col(3) = (m_[p + 1] - m_[p]) / (6.0 * h);
  }
}

}  // namespace detail

JointSpline build_joint_spline(const std::vector<Eigen::Vector2d>& waypoints,
                               const std::vector<double>& segment_durations) {
  detail::validate_waypoints(waypoints, "build_joint_spline");
  if (segment_durations.size() != waypoints.size() - 1) {
    std::ostringstream msg;
    msg << "build_joint_spline: expected " << waypoints.size() - 1
        << " segment durations (one per pair of waypoints), got " << segment_durations.size();
    throw Error(ErrorKind::InvalidRequest, "segment_durations", msg.str());
  }
  // Zero-duration segments collapse their two (identical) waypoints into one knot.
  std::vector<Eigen::Vector2d> points{waypoints.front()};
  std::vector<double> durations;
  std::vector<double> waypoint_times{0.0};
  for (std::size_t k = 0; k < segment_durations.size(); ++k) {
    const double t = segment_durations[k];
    const bool same = waypoints[k + 1] == waypoints[k];
    if (!std::isfinite(t) || t < 0.0 || (t == 0.0 && !same)) {
      std::ostringstream msg;
      msg << "build_joint_spline: segment duration " << k << " must be finite and > 0"
          << (same ? " or 0 (its waypoints are identical)" : "") << ", got " << t;
      throw Error(ErrorKind::InvalidRequest, "segment_durations", msg.str());
    }
    waypoint_times.push_back(waypoint_times.back() + t);
    if (t > 0.0) {
      points.push_back(waypoints[k + 1]);
      durations.push_back(t);
    }
  }
  if (points.size() == 1) {
    CubicPiece rest;
    rest.coeffs.col(0) = points.front();
    return JointSpline({rest}, std::move(waypoint_times));
  }
  detail::SplineSolver solver(std::move(points));
  solver.solve(durations);
  return JointSpline(solver.pieces(), std::move(waypoint_times));
}

}  // namespace armop::planner
