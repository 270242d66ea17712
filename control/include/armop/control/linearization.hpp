#pragma once
// The linear time-varying model of the arm along a planned trajectory (paper Section 4.1):
// linearization (eqs. 17-19) at each operating point (x_des(k), u_ff(k)) and the exact
// zero-order-hold discretization (eqs. 20-21), plus the affine term that the paper drops.
//
// Around the operating point of sample k the linearized dynamics in the deviation
// dx = x - x_des(k), du = u - u_ff(k) are  dx' = A dx + B du + f_k  with f_k = f(x_des(k), u_ff(k))
// (eq. 14); f_k is the reference's own velocity and is not zero. Integrated exactly over one
// sample under zero-order hold and re-expressed against the next reference sample:
//
//   dx(k+1) = A_d(k) dx(k) + B_d(k) du(k) + c_d(k),            (eqs. 20-21 plus the affine term)
//   A_d = exp(A dt),  B_d = G B,  c_d = G f_k - (x_des(k+1) - x_des(k)),  G = int_0^dt exp(A s) ds.
//
// All three come from one exponential of the augmented 7x7 matrix [A B f; 0 0 0; 0 0 0] (Van
// Loan), so no inverse of A (which is singular at rest without friction) is needed. c_d is the
// one-sample defect of the linearization; it is small when x_des is consistent with u_ff.
//
// Allocation: the constructor allocates (one table entry per trajectory sample); every accessor is
// allocation-free.
#include <cstddef>
#include <vector>

#include "armop/model/robot_params.hpp"
#include "armop/model/trajectory.hpp"
#include "armop/model/types.hpp"

namespace armop::control {

/// The linearized, discretized model at one trajectory sample k.
struct LtvSample {
  Mat4 A = Mat4::Zero();      ///< df/dx at (x_des(k), u_ff(k)), eq. 18 [1/s, mixed]
  Mat42 B = Mat42::Zero();    ///< df/du, eq. 18 [rad/(s^2 A)]
  Vec4 f = Vec4::Zero();      ///< f(x_des(k), u_ff(k)), eq. 14: the operating point's own motion
  Mat4 A_d = Mat4::Zero();    ///< exp(A dt), eq. 21
  Mat42 B_d = Mat42::Zero();  ///< int_0^dt exp(A s) ds B, eq. 21
  Vec4 G_f = Vec4::Zero();    ///< int_0^dt exp(A s) ds f: free motion of the linearized model
  Vec4 c_d = Vec4::Zero();    ///< G_f - (x_des(k+1) - x_des(k)): affine term of the deviation model
  Vec4 x_des = Vec4::Zero();  ///< x_des(k) = [q; qd] [rad, rad/s]
  Vec2 u_ff = Vec2::Zero();   ///< u_ff(k) [A]
};

/// How the friction of eq. 3 enters A. The exact tangent (eq. 18) of the Stribeck dip is negative
/// for 0.5 a5 < |qd| < ~2 a5 (about -17 Nm s/rad with the default constants): a linear model then
/// predicts a divergence at ~30 1/s, which the bounded dip (a4 = 1 Nm deep, a5 = 0.05 rad/s wide)
/// cannot produce beyond a few hundredths of a rad/s. Over one 20 ms sample this hardly matters;
/// over a 200 ms sample and a 1 s horizon it inflates the prediction by ~1e14 and ruins the QP.
struct LinearizationOptions {
  /// Replace each joint's friction slope dT_fr/dqd by max(slope, a1) (never below the viscous
  /// slope) so the linear model stays dissipative. false: A is exactly df/dx (eq. 18).
  bool dissipative_friction = false;
};

/// Exact zero-order-hold discretization of x' = A x + B u + f over dt [s] > 0 by the augmented
/// matrix exponential: A_d = exp(A dt), B_d = G B, G_f = G f with G = int_0^dt exp(A s) ds.
/// Allocation-free is not promised (Eigen's matrix exponential); setup use only.
void discretize_zoh(const Mat4& A, const Mat42& B, const Vec4& f, double dt, Mat4& A_d, Mat42& B_d,
                    Vec4& G_f);

/// The LTV model for every sample of one trajectory, computed once offline (as the paper does).
class LtvModel {
 public:
  /// Linearizes `model` along `traj` at its sample period traj.dt. Throws Error{InvalidInput}
  /// for an empty trajectory, a non-positive dt or a non-finite sample (naming the sample).
  LtvModel(const RobotParams& model, const Trajectory& traj, const LinearizationOptions& opts = {});

  /// Number of trajectory samples K.
  std::size_t size() const { return samples_.size(); }
  /// Sample period dt [s].
  double dt() const { return dt_; }
  /// The model at sample k; k >= K gives the last sample, whose reference is held (the robot is
  /// asked to stay at the final pose, so x_des(K) = x_des(K-1) in its c_d). Allocation-free.
  const LtvSample& at(std::size_t k) const {
    return samples_[k < samples_.size() ? k : samples_.size() - 1];
  }

 private:
  double dt_;
  std::vector<LtvSample> samples_;
};

}  // namespace armop::control
