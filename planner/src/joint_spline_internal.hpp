#pragma once
// Shared between the joint_spline*.cpp files only; not part of the public API.

#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "armop/planner/joint_spline.hpp"

namespace armop::planner::detail {

/// Throws Error{InvalidRequest} unless there are >= 2 waypoints, all finite. `where` prefixes the
/// message.
void validate_waypoints(const std::vector<Eigen::Vector2d>& waypoints, const char* where);

/// Throws Error{InvalidRequest} unless every limit is finite and > 0. `where` prefixes the message.
void validate_limits(const JointLimits& limits, const char* where);

/// Exact maxima over one piece of |qd_i| [rad/s] and |qdd_i| [rad/s^2], per joint.
void piece_peaks(const CubicPiece& piece, Eigen::Vector2d& qd_peak, Eigen::Vector2d& qdd_peak);

/// Solves the C2 rest-to-rest spline through P >= 2 points (consecutive identical points are
/// allowed and are then passed twice). There are P - 1 segments and P + 1 pieces: the first and the
/// last segment are split in halves by the extra free knots (the only segment, when P = 2, in
/// thirds). The constructor allocates everything; solve() only writes into that storage, so the
/// timing optimisation can re-solve thousands of times without touching the heap.
class SplineSolver {
 public:
  explicit SplineSolver(std::vector<Eigen::Vector2d> points);

  std::size_t segment_count() const { return points_.size() - 1; }
  std::size_t piece_count() const { return pieces_.size(); }
  /// Which segment piece p belongs to.
  std::size_t segment_of_piece(std::size_t p) const;

  /// Recomputes every piece for `segment_durations` [s] (segment_count() entries, all > 0).
  void solve(const std::vector<double>& segment_durations);
  const std::vector<CubicPiece>& pieces() const { return pieces_; }

 private:
  std::vector<Eigen::Vector2d> points_;
  std::vector<double> h_;                 // piece durations, pieces + 1 knots
  std::vector<Eigen::Vector2d> y_;        // knot positions; y_[1] and y_[N-1] are the free knots
  std::vector<double> sub_, diag_, sup_;  // tridiagonal system for the interior accelerations
  std::vector<Eigen::Vector2d> rhs_;      // one column per joint: both joints share the matrix
  std::vector<Eigen::Vector2d> m_;        // knot accelerations, m_[0] = m_[N] = 0
  std::vector<CubicPiece> pieces_;
};

/// Utilisation max over joints and time of max(|qd_i| / qd_max_i, sqrt(|qdd_i| / qdd_max_i)) of
/// every segment of the solver's last solve (exact, from the per-piece extrema) into
/// `per_segment` (segment_count() entries); returns the largest. Degree -1 in the durations: the
/// fastest feasible version of a duration shape T is T * utilisation(T).
double segment_utilisation(const SplineSolver& solver, const JointLimits& limits,
                           std::vector<double>& per_segment);

}  // namespace armop::planner::detail
