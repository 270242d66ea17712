#include "armop/control/mpc.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "armop/model/error.hpp"

namespace armop::control {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Validated before any member is built from it.
const MpcConfig& checked(const MpcConfig& cfg, const Trajectory& traj) {
  cfg.validate();
  if (traj.samples.empty())
    throw Error(ErrorKind::InvalidInput, "samples", "MpcController: empty trajectory");
  if (!(std::abs(traj.dt - cfg.dt) <= 1e-9 * std::max(1.0, cfg.dt))) {
    throw Error(ErrorKind::InvalidRequest, "dt",
                "MpcController: control.dt must equal the trajectory's sample "
                "period: expected " +
                    std::to_string(traj.dt) + " s, got " + std::to_string(cfg.dt) + " s");
  }
  return cfg;
}

QpSettings qp_settings(const MpcConfig& cfg) {
  QpSettings s;
  s.max_iterations = cfg.qp_max_iterations;
  return s;
}

}  // namespace

MpcController::MpcController(const RobotParams& model, const Trajectory& traj, const MpcConfig& cfg)
    : model_(model),
      cfg_(checked(cfg, traj)),
      ltv_(with_friction_scaled(model, cfg.model_friction_scale), traj, cfg.linearization),
      est_(with_friction_scaled(model, cfg.model_friction_scale), cfg.dt, cfg.estimator),
      solver_(2 * cfg.horizon, 6 * cfg.horizon, qp_settings(cfg)),
      N_(cfg.horizon),
      nw_(2 * cfg.horizon),
      m_((cfg.state_constraints ? 6 : 2) * cfg.horizon) {
  const auto N = static_cast<std::size_t>(N_);
  x_min_ << model.q_min, -model.qd_max;
  x_max_ << model.q_max, model.qd_max;
  u_lim_ = cfg.input_limit.cwiseMin(model.u_max);
  Qt_.topLeftCorner<4, 4>() = cfg.Q;
  if (!cfg.printed_cost_indexing) Qt_last_ = Qt_;

  At_.assign(N, Mat6::Identity());
  Bt_.assign(N, Mat62::Zero());
  ct_.assign(N, Vec6::Zero());
  P_.assign(N + 1, Mat6::Zero());
  K_.assign(N, Mat26::Zero());
  lambda_.assign(N + 1, Vec6::Zero());
  xi_free_.assign(N + 1, Vec6::Zero());
  ref_.assign(N, Vec4::Zero());

  // S is block lower triangular; the input rows of every block below the diagonal are the
  // identity (du(j-1) = du(-1) + z_0 + ... + z_{j-1}) and never change, nor do the zero blocks.
  S_.setZero(6 * N_, nw_);
  F_in_.setZero(nw_, nw_);
  for (int j = 1; j <= N_; ++j) {
    for (int b = 0; b < j; ++b) {
      S_.block<2, 2>(6 * (j - 1) + 4, 2 * b).setIdentity();
      F_in_.block<2, 2>(2 * (j - 1), 2 * b).setIdentity();
    }
  }
  H_.setZero(nw_, nw_);
  d_.setZero(nw_);
  lb_.setConstant(nw_, -kInf);
  ub_.setConstant(nw_, kInf);
  lbA_.setZero(6 * N_);
  ubA_.setZero(6 * N_);
  bound_guess_.assign(static_cast<std::size_t>(nw_), QpActivity::Inactive);
  row_guess_.assign(static_cast<std::size_t>(m_), QpActivity::Inactive);
  plan_.setZero(nw_);
  if (cfg.terminal_cost == TerminalCost::Riccati) build_riccati_table();
  reset();
}

namespace {

using Mat62 = Eigen::Matrix<double, 6, 2>;

// Augmented stage matrices of reference sample s (as in build_qp).
void augmented(const LtvSample& s, Mat6& At, Mat62& Bt) {
  At.setIdentity();
  At.topLeftCorner<4, 4>() = s.A_d;
  At.topRightCorner<4, 2>() = s.B_d;
  Bt.topRows<4>() = s.B_d;
  Bt.bottomRows<2>().setIdentity();
}

// One backward Riccati step P = Qt + A^T Pn A - A^T Pn B (R + B^T Pn B)^-1 B^T Pn A, in the
// cost's units (stage cost |x|_Qt^2 + |z|_R^2).
Mat6 riccati_step(const Mat6& A, const Mat62& B, const Mat6& Qt, const Mat2& R, const Mat6& Pn) {
  const Mat62 PnB = Pn * B;
  const Mat2 S = R + B.transpose() * PnB;
  const Eigen::Matrix<double, 2, 6> G = PnB.transpose() * A;  // B^T Pn A
  Mat6 P = Qt + A.transpose() * Pn * A - G.transpose() * S.llt().solve(G);
  return 0.5 * (P + P.transpose());
}

}  // namespace

void MpcController::build_riccati_table() {
  // The reference ends at rest: its last sample's DARE solution is the cost-to-go after the
  // end, found by iterating the Riccati map to a fixed point; then backward along the reference.
  const std::size_t K = ltv_.size();
  riccati_.assign(K, Mat6::Zero());
  Mat6 A;
  Mat62 B;
  augmented(ltv_.at(K - 1), A, B);
  Mat6 P = Qt_;
  for (int it = 0; it < 100000; ++it) {
    const Mat6 next = riccati_step(A, B, Qt_, cfg_.R, P);
    const double change = (next - P).cwiseAbs().maxCoeff();
    P = next;
    if (change <= 1e-12 * std::max(1.0, P.cwiseAbs().maxCoeff())) break;
  }
  if (!P.allFinite()) {
    throw Error(
        ErrorKind::Infeasible, "terminal_cost",
        "control.terminal_cost: riccati: the Riccati equation of the final sample has no finite "
        "solution with these weights");
  }
  riccati_[K - 1] = P;
  for (std::size_t i = K - 1; i-- > 0;) {
    augmented(ltv_.at(i), A, B);
    riccati_[i] = riccati_step(A, B, Qt_, cfg_.R, riccati_[i + 1]);
  }
}

const Mat6& MpcController::riccati_cost_to_go(std::size_t i) const {
  return riccati_[i < riccati_.size() ? i : riccati_.size() - 1];
}

void MpcController::reset() {
  started_ = false;
  last_k_ = 0;
  u_prev_ = ltv_.at(0).u_ff;  // u(-1) = u_ff(0) (Section 6)
  x_used_ = ltv_.at(0).x_des;
  have_plan_ = false;
  plan_k_ = 0;
  stats_ = MpcStats{};
  solver_.reset_warm_start();
  inputs_head_ = inputs_count_ = 0;
  u_initial_ = u_prev_;
  t_prev_ = t_now_ = 0.0;
}

void MpcController::push_input(double t, const Vec2& u) {
  if (inputs_count_ == inputs_.size()) {
    inputs_head_ = (inputs_head_ + 1) % inputs_.size();
    --inputs_count_;
  }
  inputs_[(inputs_head_ + inputs_count_) % inputs_.size()] = AppliedInput{t, u};
  ++inputs_count_;
}

Vec2 MpcController::input_at(double t) const {
  for (std::size_t i = inputs_count_; i-- > 0;) {
    const AppliedInput& a = inputs_[(inputs_head_ + i) % inputs_.size()];
    if (a.t <= t) return a.u;
  }
  // Before the ring's oldest entry: u(-1) when the ring still holds the run's first input,
  // else the oldest input kept.
  if (inputs_count_ < inputs_.size() || inputs_count_ == 0) return u_initial_;
  return inputs_[inputs_head_].u;
}

template <class Fn>
void MpcController::for_inputs(double t0, double t1, Fn&& f) const {
  double t = t0;
  while (t < t1) {
    // The next switch after t: the oldest ring entry later than t.
    double next = t1;
    for (std::size_t i = 0; i < inputs_count_; ++i) {
      const AppliedInput& a = inputs_[(inputs_head_ + i) % inputs_.size()];
      if (a.t > t) {
        next = std::min(next, a.t);
        break;
      }
    }
    f(input_at(t), next - t);
    t = next;
  }
}

std::size_t MpcController::stage_sample(std::size_t k, int j) const {
  return cfg_.prediction == Prediction::TimeVarying ? k + static_cast<std::size_t>(j) : k;
}

Vec2 MpcController::input_reference(std::size_t k, int j) const {
  return ltv_.at(stage_sample(k, j)).u_ff;
}

Eigen::Ref<const Eigen::MatrixXd> MpcController::F() const {
  if (cfg_.state_constraints) return S_;
  return F_in_;
}

Vec2 MpcController::reference_shift(const Vec2& d_hat) const {
  return cfg_.disturbance_rejection == DisturbanceRejection::Feedforward ? Vec2(-d_hat)
                                                                          : Vec2::Zero();
}

void MpcController::build_qp(std::size_t k, const Vec6& xi0, const Vec2& d_hat) {
  // Feedforward: the reference inputs are u_ff - d_hat, so the disturbance is cancelled in the
  // prediction and its compensation costs no increments; Predicted: it acts in the prediction.
  const Vec2 shift = reference_shift(d_hat);
  const Vec2 d_pred = d_hat + shift;
  const bool varying = cfg_.prediction == Prediction::TimeVarying;
  const LtvSample& s0 = ltv_.at(k);

  // Stage matrices of the augmented prediction (eq. 23, or its time-varying form).
  for (int j = 0; j < N_; ++j) {
    const auto ju = static_cast<std::size_t>(j);
    const LtvSample& s = ltv_.at(stage_sample(k, j));
    At_[ju].topLeftCorner<4, 4>() = s.A_d;
    At_[ju].topRightCorner<4, 2>() = s.B_d;
    Bt_[ju].topRows<4>() = s.B_d;
    Bt_[ju].bottomRows<2>().setIdentity();
    ct_[ju].head<4>().noalias() = s.B_d * d_pred;
    if (varying) ct_[ju].head<4>() += s.c_d;
    // Cost reference dx_des(j+1): the frozen form measures deviations from x_des(k).
    if (varying) {
      ref_[ju].setZero();
    } else {
      ref_[ju] = ltv_.at(k + ju + 1).x_des - s0.x_des;
    }
  }

  // Free response (w = 0).
  xi_free_[0] = xi0;
  for (int j = 0; j < N_; ++j) {
    const auto ju = static_cast<std::size_t>(j);
    xi_free_[ju + 1].noalias() = At_[ju] * xi_free_[ju];
    xi_free_[ju + 1] += ct_[ju];
  }

  // Step responses S_{j,b} (state rows only; the input rows are the constant identity):
  // X_{b+1,b} = B_b, X_{j+1,b} = A_j X_{j,b} + B_j.
  for (int b = 0; b < N_; ++b) {
    S_.block<4, 2>(6 * b, 2 * b) = Bt_[static_cast<std::size_t>(b)].topRows<4>();
    for (int j = b + 1; j < N_; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      S_.block<4, 2>(6 * j, 2 * b).noalias() =
          At_[ju].topLeftCorner<4, 4>() * S_.block<4, 2>(6 * (j - 1), 2 * b);
      S_.block<4, 2>(6 * j, 2 * b) += At_[ju].topRightCorner<4, 2>();
    }
  }

  // Backward Lyapunov sums P_j = Qt + At_j^T P_{j+1} At_j and the adjoint of the free response:
  // H_{a,b} = 2 Bt_a^T P_{a+1} S_{a+1,b}, d_a = 2 Bt_a^T lambda_{a+1}.
  const auto Nu = static_cast<std::size_t>(N_);
  auto gradient = [&](std::size_t j, const Mat6& Q) {  // Q (xi_free(j) - [dx_des(j); 0])
    Vec6 e = xi_free_[j];
    e.head<4>() -= ref_[j - 1];
    return Vec6(Q * e);
  };
  const Mat6& P_end = riccati_.empty() ? Qt_last_ : riccati_cost_to_go(stage_sample(k, N_));
  P_[Nu] = P_end;
  lambda_[Nu] = gradient(Nu, P_end);
  for (std::size_t j = Nu - 1; j >= 1; --j) {
    Mat6 AtP;
    AtP.noalias() = At_[j].transpose() * P_[j + 1];
    P_[j].noalias() = AtP * At_[j];
    P_[j] += Qt_;
    lambda_[j].noalias() = At_[j].transpose() * lambda_[j + 1];
    lambda_[j] += gradient(j, Qt_);
  }
  for (int a = 0; a < N_; ++a) {
    const auto au = static_cast<std::size_t>(a);
    K_[au].noalias() = 2.0 * Bt_[au].transpose() * P_[au + 1];
    d_.segment<2>(2 * a).noalias() = 2.0 * Bt_[au].transpose() * lambda_[au + 1];
    for (int b = 0; b <= a; ++b) {
      H_.block<2, 2>(2 * a, 2 * b).noalias() = K_[au] * S_.block<6, 2>(6 * a, 2 * b);
    }
    H_.block<2, 2>(2 * a, 2 * a) += 2.0 * cfg_.R;
  }
  for (int a = 0; a < N_; ++a) {
    for (int b = 0; b < a; ++b)
      H_.block<2, 2>(2 * b, 2 * a) = H_.block<2, 2>(2 * a, 2 * b).transpose();
  }
  // The Cholesky inside the solver must see an exactly symmetric diagonal block.
  for (int a = 0; a < N_; ++a) {
    const double off = 0.5 * (H_(2 * a + 1, 2 * a) + H_(2 * a, 2 * a + 1));
    H_(2 * a + 1, 2 * a) = H_(2 * a, 2 * a + 1) = off;
  }

  // Boxes (26)-(27) on xi(j) = xi_free(j) + S_j w, about sample k (frozen) or k+j (varying).
  for (int j = 1; j <= N_; ++j) {
    const auto ju = static_cast<std::size_t>(j);
    const LtvSample& sx = ltv_.at(stage_sample(k, j));
    const Vec2 u_ref = ltv_.at(stage_sample(k, j - 1)).u_ff + shift;
    const Vec6& xf = xi_free_[ju];
    if (cfg_.state_constraints) {
      lbA_.segment<4>(6 * (j - 1)) = x_min_ - sx.x_des - xf.head<4>();
      ubA_.segment<4>(6 * (j - 1)) = x_max_ - sx.x_des - xf.head<4>();
      lbA_.segment<2>(6 * (j - 1) + 4) = -u_lim_ - u_ref - xf.tail<2>();
      ubA_.segment<2>(6 * (j - 1) + 4) = u_lim_ - u_ref - xf.tail<2>();
    } else {
      lbA_.segment<2>(2 * (j - 1)) = -u_lim_ - u_ref - xf.tail<2>();
      ubA_.segment<2>(2 * (j - 1)) = u_lim_ - u_ref - xf.tail<2>();
    }
  }
}

void MpcController::shift_working_set() {
  // The constraint of stage j+1 at the last sample is the constraint of stage j now.
  const std::span<const QpActivity> prev = solver_.constraint_activity();
  if (prev.size() != static_cast<std::size_t>(m_)) return;
  const std::size_t rows = static_cast<std::size_t>(m_ / N_);
  for (std::size_t i = 0; i < prev.size(); ++i) {
    row_guess_[i] = i + rows < prev.size() ? prev[i + rows] : prev[i];
  }
  (void)solver_.set_working_set(bound_guess_, row_guess_);
}

Vec2 MpcController::fallback_input(std::size_t k) const {
  if (have_plan_ && k > plan_k_ && k - plan_k_ < static_cast<std::size_t>(N_)) {
    return plan_.segment<2>(2 * static_cast<Eigen::Index>(k - plan_k_));
  }
  return u_prev_;
}

StepStatus MpcController::step(const JointState& meas, ControlTick& out) {
  const double t_start = clock_now();
  ++stats_.steps;
  out = ControlTick{};
  out.u = u_prev_;
  if (!meas.q.allFinite() || !meas.qd.allFinite() || !std::isfinite(meas.t)) {
    return StepStatus::Error;
  }
  if (!std::isfinite(meas.age) || meas.age < 0.0) return StepStatus::Error;
  // The input computed now acts from t_now on: the sample to track and the prediction's start.
  const double t_now = meas.t + meas.age;
  const std::size_t k = sample_index(t_now, cfg_.dt, ltv_.size());

  Vec4 y;
  y << meas.q, meas.qd;
  const bool estimating = cfg_.state_source == StateSource::Kalman || cfg_.offset_free;
  const bool fresh = !started_ || meas.t > t_prev_;  // else a repeated (held) or older frame
  if (estimating && fresh) {
    if (!started_) {
      est_.reset(y);
    } else {
      // The time update over [t_prev, meas.t] with the inputs that acted there (one piece, the
      // previous input, when measurements are not delayed), then the measurement.
      const LtvSample& prev = ltv_.at(last_k_);
      for_inputs(t_prev_, meas.t, [&](const Vec2& u, double h) {
        if (h > 0.0) est_.predict(u, prev.A_d, prev.B_d, h);
      });
      est_.update(meas);
    }
  }
  if (fresh) t_prev_ = meas.t;
  // The state at t_now: the estimate (or the raw measurement) at its time carried forward.
  x_used_ = cfg_.state_source == StateSource::Kalman ? est_.state() : y;
  const double t_from = cfg_.state_source == StateSource::Kalman ? t_prev_ : meas.t;
  if (t_now > t_from) {
    switch (cfg_.latency_prediction) {
      case LatencyPrediction::Model:
        for_inputs(t_from, t_now, [&](const Vec2& u, double h) { est_.integrate(x_used_, u, h); });
        break;
      case LatencyPrediction::Velocity:
        x_used_.head<2>() += x_used_.tail<2>() * (t_now - t_from);
        break;
      case LatencyPrediction::None:
        break;
    }
  }
  if (estimating && cfg_.estimator.disturbance) {
    out.has_disturbance = true;
    out.disturbance = est_.disturbance();
  }
  const Vec2 d_hat = cfg_.offset_free ? est_.disturbance() : Vec2::Zero();
  if (!x_used_.allFinite() || !d_hat.allFinite()) return StepStatus::Error;

  // Prediction start (eqs. 24-25): the frozen form refers the previous input to u_ff(k), the
  // time-varying one to the reference input of the sample it was applied at.
  const LtvSample& s0 = ltv_.at(k);
  Vec6 xi0;
  xi0.head<4>() = x_used_ - s0.x_des;
  const bool varying = cfg_.prediction == Prediction::TimeVarying;
  const Vec2 shift = reference_shift(d_hat);
  const Vec2 u_prev_ref = (varying && k > 0 ? ltv_.at(k - 1).u_ff : s0.u_ff) + shift;
  xi0.tail<2>() = u_prev_ - u_prev_ref;

  const double t_estimated = clock_now();
  build_qp(k, xi0, d_hat);
  if (started_) shift_working_set();
  const double t_built = clock_now();
  const QpStatus status = solver_.solve(H_, d_, F(), lb_, ub_, lbA(), ubA());
  const double t_solved = clock_now();
  out.t_estimate = t_estimated - t_start;
  out.t_build = t_built - t_estimated;
  out.t_solve = t_solved - t_built;
  out.iterations = solver_.iterations();
  out.solved_qp = true;
  out.qp_status = status;
  if (observer_ != nullptr) {
    observer_->on_qp(
        CondensedQp{k, H_, d_, F(), lbA(), ubA(), lb_, ub_, solver_.solution(), status});
  }

  StepStatus result = StepStatus::Ok;
  Vec2 u;
  if (status == QpStatus::Solved) {
    const Eigen::VectorBlock<const Eigen::VectorXd> w = solver_.solution();
    // Eq. 31, and the rest of the plan in absolute currents for a later fallback.
    Vec2 du = xi0.tail<2>();
    for (int j = 0; j < N_; ++j) {
      du += w.segment<2>(2 * j);
      plan_.segment<2>(2 * j) = input_reference(k, j) + shift + du;
    }
    u = plan_.head<2>();
    have_plan_ = true;
    plan_k_ = k;
    const std::span<const QpActivity> act = solver_.constraint_activity();
    const std::size_t rows = static_cast<std::size_t>(m_ / N_);
    for (std::size_t i = 0; i < rows && i < act.size(); ++i) {
      if (act[i] != QpActivity::Inactive) out.constrained = true;
    }
    if (out.constrained) ++stats_.constrained;
  } else {
    u = fallback_input(k);
    result = StepStatus::Fallback;
    ++stats_.fallbacks;
    if (status == QpStatus::Infeasible) ++stats_.infeasible;
    if (status == QpStatus::IterationLimit) ++stats_.iteration_limit;
    if (is_error(status)) ++stats_.rejected;
    solver_.reset_warm_start();
  }
  u = u.cwiseMax(-u_lim_).cwiseMin(u_lim_);
  out.u = u;
  u_prev_ = u;
  last_k_ = k;
  t_now_ = t_now;
  push_input(t_now, u);
  started_ = true;
  return result;
}

}  // namespace armop::control
