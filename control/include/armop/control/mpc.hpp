#pragma once
// Linear time-varying MPC of the arm (paper Section 4.2, eqs. 22-31, Algorithm 1).
//
// Decision variables are the input increments w = [z_0; ...; z_{N-1}] (eq. 28). The prediction
// state is augmented with the previous input deviation, xi(j) = [dx(j); du(j-1)] (dim 6), so that
//
//   xi(j+1) = At_j xi(j) + Bt_j z_j + ct_j,   At_j = [A_j B_j; 0 I], Bt_j = [B_j; I],
//   ct_j = [c_j + B_j d_hat; 0],
//
// and the input box (27) becomes a box on the last two entries of xi(j). Two predictions:
//  * Frozen (the paper, exactly as printed, eq. 23): deviations from the fixed operating point
//    (x_des(k), u_ff(k)); A_j = A_d(k), B_j = B_d(k), c_j = 0; the reference in the cost is
//    dx_des(j) = x_des(k+j) - x_des(k) and the boxes (26)-(27) are taken about sample k.
//  * TimeVarying: deviations from the reference sample k+j itself; A_j = A_d(k+j), B_j = B_d(k+j),
//    c_j = c_d(k+j) (see linearization.hpp), the reference is 0 and the boxes move with the
//    reference. This accounts for the operating point's own motion f(x_des, u_ff) != 0 that the
//    frozen form omits; the increments z then penalise changes of the correction du, not of the
//    planned feed-forward.
//
// Cost: sum_{j=1..N} |dx(j) - dx_des(j)|_Q^2 + sum_{j=0..N-1} |z_j|_R^2. The printed sum (22)
// runs over l = k..k+N-1; its l = k state term is a constant and with it the last increment would
// not influence any state, so the state terms are taken one sample later (l = k+1..k+N), the usual
// condensed form. Condensing into 1/2 w^T H w + w^T d (eq. 29) with F w in [lbA, ubA] (eq. 30)
// uses O(N^2) block recursions: the step-response blocks S_{j,b} = At_{j-1} S_{j-1,b}, the
// backward Lyapunov sums P_j = Qt + At_j^T P_{j+1} At_j giving H_{a,b} = 2 Bt_a^T P_{a+1} S_{a+1,b}
// (+2R on the diagonal) and an adjoint recursion for d. The QP is solved by QpSolver (dual active
// set, warm-started with the previous working set shifted by one stage). The applied input is
// eq. 31: u(k) = u_ref(k) + du(k-1) + z_0.
//
// Latency (issue 12): a measurement is of time meas.t but handed over meas.age later (a camera
// frame), and the input computed from it acts from t_now = meas.t + meas.age on. The estimator
// lives at the measurement times: its time update from the previous measurement to meas.t uses the
// inputs that really acted in between (a fixed ring of the inputs applied, each from the t_now of
// its step), then the measurement updates it. The prediction then starts from that estimate
// carried forward to t_now (latency_prediction: with the nonlinear model under the ring's inputs
// and d_hat, or at constant velocity), and the MPC tracks the sample nearest t_now. A repeated measurement (a held camera frame: same stamp,
// larger age) updates nothing; the estimate is only carried further forward. With age 0 (encoders)
// all of this is exactly the former one-step update.
//
// Fallback: when the QP is infeasible, hits its iteration limit or is rejected, the controller
// applies the move its last successful plan scheduled for this sample (the previous solution
// shifted), or, once that plan is used up, the previous input; saturated to the input box, and
// reported as StepStatus::Fallback and counted in stats().fallbacks.
//
// Allocation: the constructor allocates everything (tables for the trajectory, QP workspaces for
// horizon N) and throws Error{InvalidRequest} on a bad configuration. reset() and step() are
// allocation-free, except what an attached QpObserver does in its callback.
#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "armop/control/controller.hpp"
#include "armop/control/estimator.hpp"
#include "armop/control/linearization.hpp"
#include "armop/control/qp_solver.hpp"
#include "armop/model/robot_params.hpp"
#include "armop/model/trajectory.hpp"

namespace armop {
class ConfigNode;
}

namespace armop::control {

enum class Prediction {
  Frozen,       ///< A_d(k), B_d(k) over the whole horizon, no affine term (the paper, eq. 23)
  TimeVarying,  ///< A_d(k+j), B_d(k+j), c_d(k+j) of the reference along the horizon
};

/// Which state the MPC starts its prediction from (eq. 24).
enum class StateSource {
  Encoder,  ///< the raw measurement (the paper)
  Kalman,   ///< the estimator's filtered state (position and velocity)
};

/// What weighs the predicted state at the horizon's end (stage N).
enum class TerminalCost {
  Stage,    ///< the stage weight Q, like every other stage (the paper's form)
  Riccati,  ///< the LQR cost-to-go of the rest of the reference (see MpcController)
};

const char* to_string(Prediction p);
const char* to_string(StateSource s);
const char* to_string(TerminalCost t);

/// How the estimated input disturbance d_hat enters the MPC (with offset_free).
enum class DisturbanceRejection {
  Predicted,    ///< d_hat acts in the prediction; compensating it costs input increments
  Feedforward,  ///< the reference inputs become u_ff - d_hat: compensated at once, unpenalised
};
const char* to_string(DisturbanceRejection r);

/// How the MPC carries a measurement's estimate over its age (JointState::age) to the time its
/// input acts (scene key control.latency_prediction).
enum class LatencyPrediction {
  Model,     ///< the nonlinear model under the inputs applied since, plus d_hat (RK4)
  Velocity,  ///< constant velocity: q + qd * age, qd unchanged
  None,      ///< none: the prediction starts from the estimate at the measurement's time
};
const char* to_string(LatencyPrediction l);

/// MPC settings (scene section `control:`). Defaults are armop's tuned controller; paper() gives
/// the paper's Section 6 settings.
struct MpcConfig {
  static constexpr int kMaxHorizon = 200;  ///< capacity bound on N (QP size 2N x 2N, 6N rows)

  double dt = 0.02;  ///< sample period Delta T [s]; must equal the trajectory's dt
  int horizon = 5;   ///< prediction horizon N [samples], 1..kMaxHorizon
  /// State weight on [q; qd] deviations, symmetric positive semidefinite (eq. 22). 100 x the
  /// paper's: with N = 5 at 20 ms the paper's weights leave ~20 mm (see mpc_closed_loop_test).
  Mat4 Q = Vec4(1e4, 1e4, 10.0, 10.0).asDiagonal();
  /// Weight on input increments, symmetric positive definite (makes H positive definite).
  Mat2 R = Mat2::Identity();
  Prediction prediction = Prediction::TimeVarying;
  /// Input box |u_i| <= input_limit_i [A] (eq. 27); the model's u_max caps it.
  Vec2 input_limit{4.0, 4.0};
  /// State boxes (eq. 26) from the model's joint position limits and +-qd_max.
  bool state_constraints = true;
  StateSource state_source = StateSource::Kalman;
  /// Feed the estimated input disturbance into the prediction (needs estimator.disturbance).
  bool offset_free = true;
  EstimatorConfig estimator;
  /// Friction tangent in A: exact (eq. 18) or clamped to stay dissipative (linearization.hpp).
  LinearizationOptions linearization{.dissipative_friction = true};
  int qp_max_iterations = 200;  ///< active-set changes per solve before Fallback
  /// Friction the prediction and the estimator assume, relative to the model's (eq. 3 torques
  /// scaled). Below 1 the controller does not count on damping a greasier joint lacks; the
  /// disturbance estimate absorbs the difference on a stiffer one. 1 = the model as it is.
  double model_friction_scale = 1.0;
  /// Stage: the state at k+N weighs Q like the others. Riccati: it weighs the cost-to-go of the
  /// unconstrained LQR of the augmented LTV model along the rest of the reference (backward
  /// Riccati recursion from the DARE of the final rest sample), so a short horizon acts like an
  /// infinite one and stays stabilising.
  TerminalCost terminal_cost = TerminalCost::Stage;
  /// Predicted (R slows the compensation of a sudden disturbance, e.g. a heavier tool at the
  /// start) or Feedforward (target shift: u_ref = u_ff - d_hat).
  DisturbanceRejection disturbance_rejection = DisturbanceRejection::Predicted;
  /// Where the state terms of cost (22) sit. false (armop): l = k+1..k+N, every increment moves a
  /// weighted state. true (the paper, exactly as printed): l = k..k+N-1, i.e. the l = k term is a
  /// constant and the state at k+N carries no weight, so the last increment is weighted by R only.
  bool printed_cost_indexing = false;
  /// Over a measurement's age (a camera frame: 5-11 ms; a held frame: its blind time). Model:
  /// exact where the model is; with the robust default's 0.3 x model friction, scenario 2, vision,
  /// true max error none / velocity / model: 20 ms time-varying 3.2 / 1.3 / 1.5 mm, 20 ms frozen
  /// 47 / 45 mm / diverges at the upright end, 200 ms 26.3 / 26.4 / 26.8 mm (README). With age 0
  /// all three are the same.
  LatencyPrediction latency_prediction = LatencyPrediction::Model;

  /// The paper's controller: frozen prediction, Q = diag(100, 100, 0.1, 0.1), R = diag(1, 1),
  /// N = 5, +-4 A, encoder feedback, no disturbance model, exact friction tangent.
  static MpcConfig paper();
  /// Throws Error{InvalidRequest} with "control.<key>: expected ..., got ..." on the first bad
  /// value (non-positive dt, N out of range, Q not PSD, R not PD, non-symmetric, limits <= 0).
  void validate() const;
};

/// Reads the `control:` section; missing keys keep the MpcConfig defaults, unknown keys and bad
/// values are ConfigErrors at the key. Keys: dt, horizon, Q (4 diagonal entries), R (2),
/// prediction (frozen | time_varying), input_limit [A, A], state_constraints, state_estimate
/// (encoder | kalman), offset_free, friction_linearization (exact | dissipative),
/// qp_max_iterations, cost_indexing (shifted | printed), terminal_cost (stage | riccati),
/// disturbance_rejection (predicted | feedforward), latency_prediction (model | velocity | none),
/// model_friction_scale, estimator {position_noise, velocity_noise,
/// acceleration_noise, disturbance_noise, disturbance, max_substep}; `controller` and `pid` belong
/// to the scene's other controllers and are accepted but not read here.
MpcConfig load_mpc_config(const ConfigNode& control);

/// One condensed QP as solved at sample k (eqs. 29-30), for `--dump-qp`. Views into the
/// controller's workspace, valid during the callback only.
struct CondensedQp {
  std::size_t k;
  Eigen::Ref<const Eigen::MatrixXd> H;    ///< 2N x 2N
  Eigen::Ref<const Eigen::VectorXd> d;    ///< 2N
  Eigen::Ref<const Eigen::MatrixXd> F;    ///< m x 2N, m = 6N (state boxes on) or 2N
  Eigen::Ref<const Eigen::VectorXd> lbA;  ///< m
  Eigen::Ref<const Eigen::VectorXd> ubA;  ///< m
  Eigen::Ref<const Eigen::VectorXd> lb;   ///< 2N (all -inf: increments are not bounded)
  Eigen::Ref<const Eigen::VectorXd> ub;   ///< 2N (all +inf)
  Eigen::Ref<const Eigen::VectorXd> w;    ///< the solution (empty when the solver rejected it)
  QpStatus status;
};

/// Receives every condensed QP. Called on the control thread inside step(): an observer that
/// writes files or allocates makes step() allocate; that is the observer's budget, not the MPC's.
class QpObserver {
 public:
  virtual ~QpObserver() = default;
  virtual void on_qp(const CondensedQp& qp) = 0;
};

/// Counters since construction or reset().
struct MpcStats {
  std::uint64_t steps = 0;
  std::uint64_t fallbacks = 0;        ///< steps that returned StepStatus::Fallback
  std::uint64_t infeasible = 0;       ///< QpStatus::Infeasible among them
  std::uint64_t iteration_limit = 0;  ///< QpStatus::IterationLimit among them
  std::uint64_t rejected = 0;         ///< the solver rejected the call (is_error)
  std::uint64_t constrained = 0;      ///< steps with a constraint active in the first stage
};

class MpcController final : public Controller {
 public:
  /// Builds the LTV model along `traj` (offline, eqs. 17-21) and sizes every workspace for
  /// cfg.horizon. Throws Error: InvalidRequest for an invalid cfg or cfg.dt != traj.dt,
  /// InvalidInput for an empty trajectory, Infeasible for weights without a terminal cost.
  MpcController(const RobotParams& model, const Trajectory& traj, const MpcConfig& cfg);

  const char* name() const override { return "mpc"; }
  /// Back to before sample 0: u(-1) = u_ff(0), no previous plan, estimator restarted at the next
  /// measurement, solver cold, stats cleared. Allocation-free.
  void reset() override;
  /// Algorithm 1 at the sample k nearest to meas.t; the estimator predicts over the time since
  /// the previous measurement. Ok, Fallback (see above) or Error (non-finite measurement or
  /// estimate; out.u is then the previous input). Allocation-free (without an observer).
  [[nodiscard]] StepStatus step(const JointState& meas, ControlTick& out) override;

  /// Attaches a non-owning observer (nullptr detaches); it must outlive its attachment.
  void set_qp_observer(QpObserver* observer) { observer_ = observer; }

  const MpcConfig& config() const { return cfg_; }
  const LtvModel& ltv_model() const { return ltv_; }
  const MpcStats& stats() const { return stats_; }
  /// State the last prediction started from (estimate or measurement, carried forward over the
  /// measurement's age) [rad, rad/s], at time prediction_time().
  const Vec4& state_used() const { return x_used_; }
  /// When the last prediction started: meas.t + meas.age of the last step [s].
  double prediction_time() const { return t_now_; }
  /// The estimator's state at the last measurement it took (before the forward prediction).
  const Vec4& estimate_at_measurement() const { return est_.state(); }
  /// Inputs the controller keeps to predict over a measurement's age: the last kInputHistory.
  /// Inputs older than the ring's oldest count as that one (ages beyond ~kInputHistory samples).
  static constexpr std::size_t kInputHistory = 64;
  /// Disturbance estimate [A] (0 without the estimator's disturbance states).
  const Vec2& disturbance_estimate() const { return est_.disturbance(); }
  /// Dimensions of the QP: 2N variables, m general constraints.
  Eigen::Index qp_variables() const { return nw_; }
  Eigen::Index qp_constraints() const { return m_; }

  /// Builds the condensed QP of sample k from the prediction start xi0 = [dx(0); du(-1)] and
  /// disturbance d_hat into the workspace (H, d, F, lbA, ubA) without solving it. Exposed so
  /// tests can check the condensing against an explicit rollout. Allocation-free.
  void build_qp(std::size_t k, const Vec6& xi0, const Vec2& d_hat);
  Eigen::Ref<const Eigen::MatrixXd> H() const { return H_; }
  Eigen::Ref<const Eigen::VectorXd> d() const { return d_; }
  Eigen::Ref<const Eigen::MatrixXd> F() const;
  Eigen::Ref<const Eigen::VectorXd> lbA() const { return lbA_.head(m_); }
  Eigen::Ref<const Eigen::VectorXd> ubA() const { return ubA_.head(m_); }
  /// Terminal weight the QP of a sample uses at stage N when terminal_cost is Riccati: the
  /// cost-to-go matrix of reference sample i (6 x 6 on [dx; du]). Empty table otherwise.
  const Mat6& riccati_cost_to_go(std::size_t i) const;
  bool has_riccati_terminal() const { return !riccati_.empty(); }
  /// Free response xi_free(j), j = 0..N, of the last build_qp (w = 0).
  const Vec6& free_response(int j) const { return xi_free_[static_cast<std::size_t>(j)]; }
  /// The reference u_ref(j) the deviations of stage j refer to [A]: u_ff(k) frozen, u_ff(k+j)
  /// time-varying.
  Vec2 input_reference(std::size_t k, int j) const;

 private:
  using Mat62 = Eigen::Matrix<double, 6, 2>;
  using Mat26 = Eigen::Matrix<double, 2, 6>;

  std::size_t stage_sample(std::size_t k, int j) const;
  Vec2 reference_shift(const Vec2& d_hat) const;
  void build_riccati_table();
  void shift_working_set();
  Vec2 fallback_input(std::size_t k) const;
  // The input that acted at time t: the newest applied at or before t (ring), u(-1) before all.
  Vec2 input_at(double t) const;
  // Calls f(u, h) for each piece of [t0, t1] with one input acting (in time order).
  template <class Fn>
  void for_inputs(double t0, double t1, Fn&& f) const;
  void push_input(double t, const Vec2& u);

  RobotParams model_;
  MpcConfig cfg_;
  LtvModel ltv_;
  StateEstimator est_;
  QpSolver solver_;
  int N_;
  Eigen::Index nw_;  // 2N
  Eigen::Index m_;   // general constraints
  Vec4 x_min_, x_max_;
  Vec2 u_lim_;
  Mat6 Qt_ = Mat6::Zero();       // C^T Q C, C = [I4 0]
  Mat6 Qt_last_ = Mat6::Zero();  // weight of the state at k+N: Qt_, or 0 for the printed cost

  // Stage data and recursions (size N or N+1).
  std::vector<Mat6> At_;
  std::vector<Mat62> Bt_;
  std::vector<Vec6> ct_;
  std::vector<Mat6> P_;
  std::vector<Mat26> K_;
  std::vector<Vec6> lambda_;
  std::vector<Vec6> xi_free_;
  std::vector<Vec4> ref_;  // dx_des(j), j = 1..N (index j-1)
  std::vector<Mat6> riccati_;  // LQR cost-to-go per reference sample (terminal_cost Riccati)

  Eigen::MatrixXd S_;     // 6N x 2N step responses: block (j-1, b) = S_{j,b}
  Eigen::MatrixXd F_in_;  // 2N x 2N input rows only (when state boxes are off)
  Eigen::MatrixXd H_;
  Eigen::VectorXd d_;
  Eigen::VectorXd lb_, ub_, lbA_, ubA_;
  std::vector<QpActivity> bound_guess_, row_guess_;

  // Loop state.
  bool started_ = false;
  std::size_t last_k_ = 0;
  double t_prev_ = 0.0;  // time of the newest measurement the estimator took [s]
  double t_now_ = 0.0;   // when the last step's input acts: meas.t + meas.age [s]
  struct AppliedInput {
    double t;  // acts from t on [s]
    Vec2 u;    // [A]
  };
  std::array<AppliedInput, kInputHistory> inputs_{};
  std::size_t inputs_head_ = 0, inputs_count_ = 0;
  Vec2 u_initial_ = Vec2::Zero();  // u(-1): what acted before the first step
  Vec2 u_prev_ = Vec2::Zero();
  Vec4 x_used_ = Vec4::Zero();
  Eigen::VectorXd plan_;  // absolute inputs u(k_plan + j), j = 0..N-1 [A]
  bool have_plan_ = false;
  std::size_t plan_k_ = 0;
  MpcStats stats_;
  QpObserver* observer_ = nullptr;
};

}  // namespace armop::control
