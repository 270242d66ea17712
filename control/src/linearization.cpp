#include "armop/control/linearization.hpp"

#include <Eigen/LU>
#include <cmath>
#include <string>
#include <unsupported/Eigen/MatrixFunctions>

#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"

namespace armop::control {

void discretize_zoh(const Mat4& A, const Mat42& B, const Vec4& f, double dt, Mat4& A_d, Mat42& B_d,
                    Vec4& G_f) {
  // Van Loan: exp([A B f; 0 0 0] dt) = [exp(A dt)  G B  G f; 0 I 0; 0 0 1], G = int exp(A s) ds.
  using Mat7 = Eigen::Matrix<double, 7, 7>;
  Mat7 M = Mat7::Zero();
  M.block<4, 4>(0, 0) = A * dt;
  M.block<4, 2>(0, 4) = B * dt;
  M.block<4, 1>(0, 6) = f * dt;
  const Mat7 E = M.exp();
  A_d = E.block<4, 4>(0, 0);
  B_d = E.block<4, 2>(0, 4);
  G_f = E.block<4, 1>(0, 6);
}

LtvModel::LtvModel(const RobotParams& model, const Trajectory& traj,
                   const LinearizationOptions& opts)
    : dt_(traj.dt) {
  if (traj.samples.empty())
    throw Error(ErrorKind::InvalidInput, "samples", "LtvModel: the trajectory has no samples");
  if (!(traj.dt > 0.0) || !std::isfinite(traj.dt)) {
    throw Error(ErrorKind::InvalidInput, "dt",
                "LtvModel: expected a sample period dt > 0 s, got " + std::to_string(traj.dt));
  }
  const std::size_t K = traj.samples.size();
  samples_.resize(K);
  for (std::size_t k = 0; k < K; ++k) {
    LtvSample& s = samples_[k];
    s.x_des = traj.state(k);
    s.u_ff = traj.samples[k].u_ff;
    if (!s.x_des.allFinite() || !s.u_ff.allFinite()) {
      throw Error(ErrorKind::InvalidInput, "samples",
                  "LtvModel: trajectory sample " + std::to_string(k) + " is not finite");
    }
    state_jacobians(model, s.x_des, s.u_ff, s.A, s.B);
    if (opts.dissipative_friction) {
      // The friction slope enters qdd as -M^-1 diag(slope); swap in the clamped slope.
      const Vec2 qd = s.x_des.tail<2>();
      const Vec2 slope = friction_slope(model, qd);
      const Vec2 floor(model.friction[0].a1, model.friction[1].a1);
      const Vec2 excess = slope - slope.cwiseMax(floor);  // <= 0
      const Mat2 Minv = mass_matrix(model, s.x_des.head<2>()).inverse();
      s.A.block<2, 2>(2, 2) += Minv * excess.asDiagonal();
    }
    s.f = state_derivative(model, s.x_des, s.u_ff);
    discretize_zoh(s.A, s.B, s.f, dt_, s.A_d, s.B_d, s.G_f);
  }
  for (std::size_t k = 0; k < K; ++k) {
    const Vec4 x_next = k + 1 < K ? samples_[k + 1].x_des : samples_[k].x_des;
    samples_[k].c_d = samples_[k].G_f - (x_next - samples_[k].x_des);
  }
}

}  // namespace armop::control
