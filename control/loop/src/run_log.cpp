#include "armop/control/run_log.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace armop::control {

const char* to_string(RunPhase p) {
  return p == RunPhase::Approach ? "approach" : "trajectory";
}

RunMetrics::RunMetrics(std::size_t capacity) {
  solve_times_.reserve(capacity);
  sorted_.reserve(capacity);
}

void RunMetrics::reset() {
  n_ = 0;
  sum_e_ = sum_e_true_ = sum_it_ = 0.0;
  s_ = RunSummary{};
  solve_times_.clear();
}

void RunMetrics::add(const RunLogRow& r) {
  if (r.phase != RunPhase::Trajectory) return;
  ++n_;
  s_.max_e_ee = std::max(s_.max_e_ee, r.e_ee);
  s_.max_e_ee_true = std::max(s_.max_e_ee_true, r.e_ee_true);
  sum_e_ += r.e_ee * r.e_ee;
  sum_e_true_ += r.e_ee_true * r.e_ee_true;
  s_.max_abs_u = std::max(s_.max_abs_u, r.u.cwiseAbs().maxCoeff());
  s_.constrained_steps += r.constrained ? 1 : 0;
  s_.fallback_steps += r.status == StepStatus::Fallback ? 1 : 0;
  s_.iterations_max = std::max(s_.iterations_max, r.iterations);
  sum_it_ += r.iterations;
  // The step that found a non-finite estimate is a controller error that ends the run: its
  // estimate is not a figure (and would make the mean and the maximum NaN).
  if (r.has_disturbance && r.disturbance.allFinite()) {
    s_.disturbance_estimated = true;
    s_.disturbance_final = r.disturbance;
    s_.disturbance_max_abs = s_.disturbance_max_abs.cwiseMax(r.disturbance.cwiseAbs());
    sum_d_ += r.disturbance;
    ++n_d_;
  }
  // Within capacity this never allocates; beyond it (a longer run than sized for) it grows.
  solve_times_.push_back(r.solve_time);
}

RunSummary RunMetrics::summary() const {
  RunSummary s = s_;
  s.steps = n_;
  if (n_ > 0) {
    s.rms_e_ee = std::sqrt(sum_e_ / n_);
    s.rms_e_ee_true = std::sqrt(sum_e_true_ / n_);
    s.iterations_mean = sum_it_ / n_;
    if (n_d_ > 0) s.disturbance_mean = sum_d_ / static_cast<double>(n_d_);
    std::vector<double>& t = sorted_;  // within capacity: no allocation
    t.assign(solve_times_.begin(), solve_times_.end());
    std::sort(t.begin(), t.end());
    s.solve_time_median = t[n_ / 2];
    s.solve_time_p99 = t[std::min(n_ - 1, (n_ * 99) / 100)];
    s.solve_time_max = t[n_ - 1];
  }
  return s;
}

std::string_view qp_outcome(const RunLogRow& r) {
  return r.solved_qp ? outcome_name(r.qp_status) : std::string_view("none");
}

std::string run_log_csv_header() {
  return "t,q1_des,q2_des,qd1_des,qd2_des,q1,q2,qd1,qd2,u1,u2,u1_ff,u2_ff,e_ee,"
         "q1_true,q2_true,e_ee_true,iterations,solve_time_us,status,constrained,qp_status,"
         "phase,k,lateness_us,estimate_us,build_us,solve_us,io_us,qp_outcome";
}

std::string to_run_log_csv_line(const RunLogRow& r) {
  char buf[1024];
  const int n = std::snprintf(
      buf, sizeof buf,
      "%.6f,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,"
      "%.9g,%d,%.3f,%s,%d,%d,%s,%u,%.3f,%.3f,%.3f,%.3f,%.3f,%.*s\n",
      r.t, r.q_des[0], r.q_des[1], r.qd_des[0], r.qd_des[1], r.q[0], r.q[1], r.qd[0], r.qd[1],
      r.u[0], r.u[1], r.u_ff[0], r.u_ff[1], r.e_ee, r.q_true[0], r.q_true[1], r.e_ee_true,
      r.iterations, r.solve_time * 1e6, to_string(r.status), r.constrained ? 1 : 0,
      static_cast<int>(r.qp_status), to_string(r.phase), static_cast<unsigned>(r.k),
      r.lateness * 1e6, r.t_estimate * 1e6, r.t_build * 1e6, r.t_solve * 1e6, r.t_io * 1e6,
      static_cast<int>(qp_outcome(r).size()), qp_outcome(r).data());
  return std::string(buf, static_cast<std::size_t>(std::max(n, 0)));
}

std::string to_run_log_csv(std::span<const RunLogRow> rows) {
  std::string out = run_log_csv_header();
  out += '\n';
  for (const RunLogRow& r : rows) out += to_run_log_csv_line(r);
  return out;
}

}  // namespace armop::control
