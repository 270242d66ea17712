#include "armop/server/simulation.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <thread>

#include "armop/control/baselines.hpp"
#include "armop/control/loop.hpp"
#include "armop/control/spsc_ring.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/server/run_session.hpp"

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

// Eq. 33 on the plant's true link angles (the log's truth is in encoder convention: add the
// joint offsets back), over the trajectory phase as the summary's other figures.
void link_tool_error(const RobotParams& model, SimulationResult& r) {
  double sum = 0.0;
  std::size_t n = 0;
  r.max_e_ee_link = 0.0;
  for (const control::RunLogRow& row : r.log) {
    if (row.phase != control::RunPhase::Trajectory) continue;
    const double e = (end_effector(model, row.q_true + r.joint_offsets) - end_effector(model, row.q_des)).norm();
    r.max_e_ee_link = std::max(r.max_e_ee_link, e);
    sum += e * e;
    ++n;
  }
  r.rms_e_ee_link = n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
}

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

control::FeedbackMode feedback_mode(const ControllerChoice& req, bool camera) {
  const std::optional<control::FeedbackMode> mode = control::parse_feedback_mode(req.feedback);
  if (!mode) {
    throw Error(ErrorKind::InvalidRequest, "feedback",
                "feedback must be encoder, vision or fused, got '" + req.feedback + "'");
  }
  if (*mode != control::FeedbackMode::Encoder && !camera) {
    throw Error(ErrorKind::InvalidRequest, "feedback",
                "feedback '" + req.feedback +
                    "' needs a camera: it runs on the simulated plant (armop simulate); this run "
                    "uses the encoders");
  }
  return *mode;
}

void validate_controller_choice(const ControllerChoice& req, const std::string& kind) {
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
  // The camera's angles are noisier than an encoder's and its velocities derived: the estimator
  // takes the velocity from the model instead (control/camera_feedback.hpp).
  if (control::parse_feedback_mode(req.feedback) == control::FeedbackMode::Vision) {
    cfg.estimator = control::camera_estimator(cfg.estimator);
  }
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
  control::SimulatedRobot robot(scene.robot,
                                req.ideal_plant ? control::PlantConfig::ideal() : scene.plant);
  // The arm starts at rest where its feedback sees the trajectory's start (the encoders, or the
  // camera, which sees true angles): no approach move.
  const Trajectory start = trajectory_for_run(scene, planned, req);
  const control::FeedbackMode mode = feedback_mode(req, true);
  place_for_feedback(robot, start, mode);
  SessionCamera camera;
  camera.plant = &robot;  // rendered in the loop's read: deterministic on simulated time
  RunSession session(scene, planned, req, start.samples.front().q, camera);
  const Trajectory& traj = session.trajectory();
  SimulationResult result;
  result.dt = session.dt();
  result.controller = session.controller_description();
  result.warnings = session.warnings();
  result.feedback = mode;
  result.joint_offsets = robot.config().joint_offsets;
  result.camera_description = session.camera_description();

  // The writer thread keeps the log, the metrics and the QP dump, so nothing on the loop's
  // thread writes or allocates.
  std::unique_ptr<QpDumpRing> qp_ring;
  std::ofstream qp_out;
  control::MpcController* mpc = session.mpc();
  if (mpc != nullptr && req.dump_qp_path) {
    qp_out.open(*req.dump_qp_path, std::ios::trunc);
    if (!qp_out)
      throw Error(ErrorKind::Io, "dump_qp", *req.dump_qp_path + ": cannot write the QP dump");
    qp_ring = std::make_unique<QpDumpRing>(mpc->qp_variables(), mpc->qp_constraints(), 64);
    mpc->set_qp_observer(qp_ring.get());
  }
  control::RunMetrics metrics(traj.samples.size());
  result.log.reserve(traj.samples.size());
  SampleRecorder recorder(
      1024, /*wait_when_full=*/true,
      [&](const control::RunLogRow& row) {
        result.log.push_back(row);
        metrics.add(row);
      },
      [&] { return qp_ring && qp_ring->drain(qp_out); });
  control::RobotBackend& backend = session.backend_over(robot);
  auto run_loop = [&](auto& plant, const control::GroundTruth& truth) {
    control::SimulatedClock clock(plant, result.dt);
    control::LoopRunner runner(scene.robot, backend, &truth, clock, recorder.sink());
    runner.set_safe_stop(session_policy(scene, LoopKind::Simulation));
    const control::LoopStatus status = session.run(runner);
    recorder.finish();
    result.summary = control::finish_summary(metrics, status, runner.stop_reason());
  };
  if (control::CameraFeedback* vision = session.camera_backend()) {
    run_loop(*vision, *vision);
    result.camera = vision->stats();
  } else {
    run_loop(robot, robot);
  }
  if (mpc != nullptr) mpc->set_qp_observer(nullptr);
  link_tool_error(scene.robot, result);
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
  std::snprintf(buf, sizeof buf,
                "%s at %.0f ms: %zu steps%s%s\n"
                "  end-effector error (eq. 33): max %.2f mm, RMS %.2f mm (true angles: max %.2f "
                "mm)\n",
                r.controller.c_str(), r.dt * 1e3, s.steps, s.completed ? "" : ", STOPPED: ",
                s.stop_reason.c_str(), s.max_e_ee * 1e3, s.rms_e_ee * 1e3, s.max_e_ee_true * 1e3);
  out += buf;
  // The tool where it really is, next to where the feedback saw it: the two differ by the joint
  // offsets the encoders cannot see and by what the camera gets wrong.
  const bool offsets = r.joint_offsets.cwiseAbs().maxCoeff() > 0.0;
  std::snprintf(buf, sizeof buf,
                "  true tool error (ground truth, the plant's link angles%s): max %.2f mm, RMS "
                "%.2f mm\n",
                offsets ? " with its joint offsets" : "", r.max_e_ee_link * 1e3,
                r.rms_e_ee_link * 1e3);
  out += buf;
  std::snprintf(
      buf, sizeof buf,
      "  max |u| %.3f A, constrained steps %d, fallback steps %d\n"
      "  step time: median %.1f us, p99 %.1f us, max %.1f us; QP iterations mean %.2f, max %d",
      s.max_abs_u, s.constrained_steps, s.fallback_steps, s.solve_time_median * 1e6,
      s.solve_time_p99 * 1e6, s.solve_time_max * 1e6, s.iterations_mean, s.iterations_max);
  out += buf;
  if (r.camera) {
    const control::CameraFeedbackStats& c = *r.camera;
    constexpr double deg = 180.0 / M_PI;
    std::snprintf(buf, sizeof buf,
                  "\n  feedback %s (%s): %llu frames measured, %llu lost%s%s, oldest frame read "
                  "%.1f ms after its exposure\n"
                  "  vision vs encoders at the exposure (eq. 35): max |dalpha| %.3f deg, |dbeta| "
                  "%.3f deg; camera vs truth: max %.3f / %.3f deg",
                  control::to_string(r.feedback), r.camera_description.c_str(),
                  static_cast<unsigned long long>(c.frames),
                  static_cast<unsigned long long>(c.lost), c.lost > 0 ? ": " : "",
                  c.last_lost_reason, c.max_frame_age * 1e3, c.max_abs_deviation[0] * deg,
                  c.max_abs_deviation[1] * deg, c.max_abs_camera_error[0] * deg,
                  c.max_abs_camera_error[1] * deg);
    out += buf;
    if (r.feedback == control::FeedbackMode::Fused) {
      std::snprintf(buf, sizeof buf,
                    "\n  fused joint offset estimate %+.3f / %+.3f deg (plant %+.3f / %+.3f deg), "
                    "%d frames used, %d rejected",
                    c.offset[0] * deg, c.offset[1] * deg, r.joint_offsets[0] * deg,
                    r.joint_offsets[1] * deg, c.offset_updates, c.offset_rejected);
      out += buf;
    }
  }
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
