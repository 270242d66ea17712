#include "armop/server/simulation.hpp"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

#include "armop/control/baselines.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/spsc_ring.hpp"
#include "armop/model/error.hpp"

namespace armop {
namespace {

nlohmann::json to_json_array(const Eigen::Ref<const Eigen::MatrixXd>& m) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      const double v = m(i, j);
      a.push_back(std::isfinite(v) ? v : (v > 0 ? 1e300 : -1e300));
    }
  }
  return a;
}

nlohmann::json vector_json(const Eigen::Ref<const Eigen::VectorXd>& v) {
  return to_json_array(Eigen::Map<const Eigen::MatrixXd>(v.data(), 1, v.size()));
}

// A condensed QP copied out of the controller's workspace, so that the JSON is written on the
// writer thread, not the loop's. Slots are sized once for the controller's QP.
struct QpCopy {
  std::size_t k = 0;
  Eigen::MatrixXd H, F;
  Eigen::VectorXd d, lbA, ubA, lb, ub, w;
  Eigen::Index w_size = 0;
  control::QpStatus status = control::QpStatus::Solved;
};

class QpDumpRing final : public control::QpObserver {
  static QpCopy sized(Eigen::Index n, Eigen::Index m) {
    QpCopy c;
    c.H.resize(n, n);
    c.F.resize(m, n);
    c.d.resize(n);
    c.lb.resize(n);
    c.ub.resize(n);
    c.w.resize(n);
    c.lbA.resize(m);
    c.ubA.resize(m);
    return c;
  }

 public:
  QpDumpRing(Eigen::Index n, Eigen::Index m, std::size_t capacity) : ring_(capacity, sized(n, m)) {}
  // Simulated time has no deadline: when the writer falls behind, the loop waits for it rather
  // than lose a QP of the dump.
  void on_qp(const control::CondensedQp& qp) override {
    QpCopy* slot;
    while ((slot = ring_.producer_slot()) == nullptr) std::this_thread::yield();
    slot->k = qp.k;
    slot->H = qp.H;
    slot->F = qp.F;
    slot->d = qp.d;
    slot->lbA = qp.lbA;
    slot->ubA = qp.ubA;
    slot->lb = qp.lb;
    slot->ub = qp.ub;
    slot->w_size = qp.w.size();
    slot->w.head(qp.w.size()) = qp.w;
    slot->status = qp.status;
    ring_.publish();
  }
  /// Writer thread: writes what is queued; false when nothing was.
  bool drain(std::ostream& out) {
    bool any = false;
    while (QpCopy* q = ring_.consumer_slot()) {
      out << qp_to_json(control::CondensedQp{q->k, q->H, q->d, q->F, q->lbA, q->ubA, q->lb, q->ub,
                                             q->w.head(q->w_size), q->status})
          << '\n';
      ring_.pop();
      any = true;
    }
    return any;
  }

 private:
  control::SpscRing<QpCopy> ring_;
};

// Hands samples to the writer thread; waits when the ring is full (simulated time only).
class WaitingRingSink final : public control::SampleSink {
 public:
  explicit WaitingRingSink(control::SpscRing<control::RunLogRow>& ring) : ring_(ring) {}
  bool on_sample(const control::RunLogRow& row) override {
    while (!ring_.try_push(row)) std::this_thread::yield();
    return true;
  }

 private:
  control::SpscRing<control::RunLogRow>& ring_;
};

}  // namespace

std::string qp_to_json(const control::CondensedQp& qp) {
  nlohmann::json j;
  j["k"] = qp.k;
  j["H"] = to_json_array(qp.H);
  j["d"] = vector_json(qp.d);
  j["F"] = to_json_array(qp.F);
  j["lbA"] = vector_json(qp.lbA);
  j["ubA"] = vector_json(qp.ubA);
  j["lb"] = vector_json(qp.lb);
  j["ub"] = vector_json(qp.ub);
  j["w"] = vector_json(qp.w);
  j["n"] = qp.H.rows();
  j["m"] = qp.F.rows();
  j["status"] = control::to_string(qp.status);
  return j.dump();
}

void validate_controller_choice(const ControllerChoice& req, const std::string& kind) {
  if (req.feedback != "encoder") {
    throw Error(ErrorKind::InvalidRequest, "feedback",
                "feedback '" + req.feedback +
                    "' is not available in this build: only encoder feedback (camera feedback "
                    "arrives with the vision module)");
  }
  if (kind != "mpc" && kind != "ff" && kind != "pid") {
    throw Error(ErrorKind::InvalidRequest, "controller",
                "the controller must be mpc, ff or pid, got '" + kind + "'");
  }
  const char* mpc_only = req.prediction              ? "prediction"
                         : req.horizon               ? "horizon"
                         : req.printed_cost_indexing ? "cost_indexing"
                         : req.paper_mpc             ? "paper"
                         : req.dump_qp_path          ? "dump_qp"
                                                     : nullptr;
  if (kind != "mpc" && mpc_only != nullptr) {
    throw Error(ErrorKind::InvalidRequest, mpc_only,
                "the prediction, horizon, cost indexing, paper settings and QP dump apply to the "
                "mpc controller only");
  }
}

Trajectory trajectory_for_run(const Scene& scene, const Trajectory& planned,
                              const ControllerChoice& req) {
  const double dt = req.dt.value_or(scene.control.dt);
  Trajectory traj;
  try {
    traj = resample_to_period(planned, dt);
  } catch (const Error& e) {
    // Without an explicit period the scene's is used: then it is the trajectory that does not fit
    // (planned at another period), not the request.
    if (req.dt) throw;
    throw Error(ErrorKind::InvalidInput, "trajectory",
                std::string(e.what()) + " (the scene's controller period)");
  }
  check_trajectory_limits(scene.robot, traj);
  return traj;
}

BuiltController make_controller(const Scene& scene, const Trajectory& traj,
                                const ControllerChoice& req) {
  const std::string kind = req.controller.value_or(scene.control.controller);
  validate_controller_choice(req, kind);
  const double dt = traj.dt;
  BuiltController built;
  if (kind == "ff") {
    built.controller = std::make_unique<control::FeedForwardController>(scene.robot, traj);
    built.description = "ff (feed-forward only, eq. 12)";
    return built;
  }
  if (kind == "pid") {
    built.controller =
        std::make_unique<control::PidController>(scene.robot, traj, scene.control.pid);
    built.description = "pid (decentralised PID + feed-forward, anti-windup)";
    return built;
  }
  control::MpcConfig cfg = req.paper_mpc ? control::MpcConfig::paper() : scene.control.mpc;
  cfg.dt = dt;
  if (req.prediction) cfg.prediction = *req.prediction;
  if (req.horizon) cfg.horizon = *req.horizon;
  if (req.printed_cost_indexing) cfg.printed_cost_indexing = *req.printed_cost_indexing;
  cfg.validate();
  if (std::abs(dt - scene.control.dt) > 1e-12 && !req.paper_mpc) {
    char w[200];
    std::snprintf(w, sizeof w,
                  "the scene's MPC settings are tuned for %.0f ms, running at %.0f ms; the LTV "
                  "prediction is sensitive to this (see scene-200ms.yaml)",
                  scene.control.dt * 1e3, dt * 1e3);
    built.warnings.emplace_back(w);
  }
  auto mpc = std::make_unique<control::MpcController>(scene.robot, traj, cfg);
  built.mpc = mpc.get();
  char buf[160];
  std::snprintf(buf, sizeof buf, "mpc (%s prediction, N=%d%s%s)",
                control::to_string(cfg.prediction), cfg.horizon,
                cfg.offset_free ? ", offset-free" : "", req.paper_mpc ? ", paper settings" : "");
  built.description = buf;
  built.controller = std::move(mpc);
  return built;
}

SimulationResult simulate(const Scene& scene, const Trajectory& planned,
                          const SimulateRequest& req) {
  validate_controller_choice(req, req.controller.value_or(scene.control.controller));
  const Trajectory traj = trajectory_for_run(scene, planned, req);
  const double dt = traj.dt;
  BuiltController built = make_controller(scene, traj, req);
  SimulationResult result;
  result.dt = dt;
  result.controller = built.description;
  result.warnings = built.warnings;
  control::MpcController* mpc_ptr = built.mpc;
  std::unique_ptr<control::Controller> controller = std::move(built.controller);

  control::SimulatedRobot robot(scene.robot,
                                req.ideal_plant ? control::PlantConfig::ideal() : scene.plant);
  control::place_at_start(robot, traj);
  control::RunProgram program;
  program.segments.push_back(
      control::RunSegment::owning(control::RunPhase::Trajectory, traj, std::move(controller)));

  // The loop hands rows (and QPs) to a writer thread through rings; the writer keeps the log,
  // the metrics and the QP dump, so nothing on the loop's thread writes or allocates.
  control::SpscRing<control::RunLogRow> rows(1024);
  WaitingRingSink sink(rows);
  std::unique_ptr<QpDumpRing> qp_ring;
  std::ofstream qp_out;
  if (mpc_ptr != nullptr && req.dump_qp_path) {
    qp_out.open(*req.dump_qp_path, std::ios::trunc);
    if (!qp_out)
      throw Error(ErrorKind::Io, "dump_qp", *req.dump_qp_path + ": cannot write the QP dump");
    qp_ring = std::make_unique<QpDumpRing>(mpc_ptr->qp_variables(), mpc_ptr->qp_constraints(), 64);
    mpc_ptr->set_qp_observer(qp_ring.get());
  }
  control::RunMetrics metrics(traj.samples.size());
  result.log.reserve(traj.samples.size());
  std::atomic<bool> loop_done{false};
  std::thread writer([&] {
    control::RunLogRow row;
    for (;;) {
      const bool finished = loop_done.load(std::memory_order_acquire);
      bool any = false;
      while (rows.try_pop(row)) {
        result.log.push_back(row);
        metrics.add(row);
        any = true;
      }
      if (qp_ring) any = qp_ring->drain(qp_out) || any;
      if (finished && !any) break;
      if (!any) std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
  });
  control::SimulatedClock clock(robot, dt);
  control::LoopRunner runner(scene.robot, robot, &robot, clock, sink);
  const control::LoopStatus status = runner.run(program);
  loop_done.store(true, std::memory_order_release);
  writer.join();
  result.summary = control::finish_summary(metrics, status, runner.stop_reason());
  if (qp_ring) {
    qp_out.flush();
    if (!qp_out) {
      throw Error(ErrorKind::Io, "dump_qp", *req.dump_qp_path + ": writing the QP dump failed");
    }
  }
  return result;
}

std::string simulation_summary(const SimulationResult& r) {
  const control::RunSummary& s = r.summary;
  std::string out;
  for (const std::string& w : r.warnings) out += "WARNING: " + w + "\n";
  char buf[1024];
  std::snprintf(
      buf, sizeof buf,
      "%s at %.0f ms: %zu steps%s%s\n"
      "  end-effector error (eq. 33): max %.2f mm, RMS %.2f mm (true angles: max %.2f mm)\n"
      "  max |u| %.3f A, constrained steps %d, fallback steps %d\n"
      "  step time: median %.1f us, p99 %.1f us, max %.1f us; QP iterations mean %.2f, max %d",
      r.controller.c_str(), r.dt * 1e3, s.steps,
      s.completed ? "" : ", STOPPED: ", s.stop_reason.c_str(), s.max_e_ee * 1e3, s.rms_e_ee * 1e3,
      s.max_e_ee_true * 1e3, s.max_abs_u, s.constrained_steps, s.fallback_steps,
      s.solve_time_median * 1e6, s.solve_time_p99 * 1e6, s.solve_time_max * 1e6, s.iterations_mean,
      s.iterations_max);
  out += buf;
  if (s.disturbance_estimated) {
    std::snprintf(buf, sizeof buf,
                  "\n  estimated input disturbance (what the model gets wrong): final %+.3f / "
                  "%+.3f A, mean %+.3f / %+.3f A, max |d| %.3f / %.3f A",
                  s.disturbance_final[0], s.disturbance_final[1], s.disturbance_mean[0],
                  s.disturbance_mean[1], s.disturbance_max_abs[0], s.disturbance_max_abs[1]);
    out += buf;
  }
  return out;
}

}  // namespace armop
