#pragma once
// What a run records: one RunLogRow per controller sample, the summary figures `armop simulate`
// prints, and the run-log CSV (a customer contract; columns are only ever appended).
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "armop/control/controller.hpp"
#include "armop/model/robot_params.hpp"

namespace armop::control {

/// Which part of a run a sample belongs to: a point-to-point approach from where the arm was to
/// the trajectory's start, or the trajectory itself.
enum class RunPhase : std::uint8_t { Approach, Trajectory };
const char* to_string(RunPhase p);

/// One sample of a run (units as in the CSV header).
struct RunLogRow {
  double t = 0.0;  ///< time along the phase's trajectory [s]; approach samples have t < 0
  Vec2 q_des = Vec2::Zero(), qd_des = Vec2::Zero(), q = Vec2::Zero(), qd = Vec2::Zero();
  Vec2 u = Vec2::Zero(), u_ff = Vec2::Zero();
  Vec2 q_true = Vec2::Zero();  ///< the plant's true angles (simulation only; = q on hardware)
  double e_ee = 0.0;           ///< eq. 33 with the measured angles [m]
  double e_ee_true = 0.0;      ///< eq. 33 with the true angles [m] (= e_ee on hardware)
  int iterations = 0;
  double solve_time = 0.0;  ///< controller step time measured by the loop [s]
  StepStatus status = StepStatus::Ok;
  bool constrained = false;
  bool solved_qp = false;                 ///< the controller solved a QP this step
  QpStatus qp_status = QpStatus::Solved;  ///< its answer (CSV: the code, and qp_outcome)
  // Appended with the operator server (after the original columns in the CSV).
  RunPhase phase = RunPhase::Trajectory;
  std::uint32_t k = 0;             ///< sample index within the run, approach first
  double lateness = 0.0;           ///< wake-up later than the sample's deadline [s] (wall clock)
  double t_estimate = 0.0;         ///< controller phase times [s]: state estimation,
  double t_build = 0.0;            ///<   QP build (condensing),
  double t_solve = 0.0;            ///<   QP solve (0 for controllers without these phases)
  double t_io = 0.0;               ///< backend read + apply [s]
  // In memory only (summary and live status; not a CSV column or a stored field).
  bool has_disturbance = false;     ///< the controller estimates an input disturbance
  Vec2 disturbance = Vec2::Zero();  ///< its estimate d [A]
};

struct RunSummary {
  std::size_t steps = 0;
  bool completed = false;                 ///< every sample ran; false if stopped or faulted
  bool faulted = false;                   ///< ended by a robot or controller fault (not a request)
  std::string stop_reason;                ///< empty when completed
  double max_e_ee = 0.0, rms_e_ee = 0.0;  ///< [m], measured angles (eq. 33)
  double max_e_ee_true = 0.0, rms_e_ee_true = 0.0;  ///< [m], true angles
  double max_abs_u = 0.0;                           ///< [A]
  int constrained_steps = 0;
  int fallback_steps = 0;
  double solve_time_median = 0.0, solve_time_p99 = 0.0, solve_time_max = 0.0;  ///< [s]
  int iterations_max = 0;
  double iterations_mean = 0.0;
  /// The controller's estimated input disturbance over the trajectory phase [A per joint]: what
  /// the model gets wrong (a heavier tool, other friction, a weaker motor). Only when estimated.
  bool disturbance_estimated = false;
  Vec2 disturbance_final = Vec2::Zero(), disturbance_mean = Vec2::Zero(),
       disturbance_max_abs = Vec2::Zero();
};

/// Accumulates the summary figures sample by sample (trajectory-phase samples only: the error of
/// an approach move is not the tracking error of the plan). Sized once; add() allocates nothing.
class RunMetrics {
 public:
  explicit RunMetrics(std::size_t capacity);
  void reset();
  void add(const RunLogRow& row);
  /// The summary so far (sorts the step times into scratch storage: call it off the loop's thread,
  /// from one thread at a time). Allocation-free within the capacity.
  [[nodiscard]] RunSummary summary() const;

 private:
  std::size_t n_ = 0;
  double sum_e_ = 0.0, sum_e_true_ = 0.0, sum_it_ = 0.0;
  std::size_t n_d_ = 0;
  Vec2 sum_d_ = Vec2::Zero();
  RunSummary s_;
  std::vector<double> solve_times_;
  mutable std::vector<double> sorted_;
};

/// The QP's answer in words (qp_status' outcome_name()), "none" for a step that solved no QP
/// (feed-forward, PID): the CSV's last column qp_outcome, the MCAP field and the API's.
std::string_view qp_outcome(const RunLogRow& row);

/// The CSV header of a run log; starts with the contract columns
/// t,q1_des,q2_des,qd1_des,qd2_des,q1,q2,qd1,qd2,u1,u2,u1_ff,u2_ff,e_ee
std::string run_log_csv_header();
/// One CSV line (with '\n') of a row.
std::string to_run_log_csv_line(const RunLogRow& r);
std::string to_run_log_csv(std::span<const RunLogRow> rows);

}  // namespace armop::control
