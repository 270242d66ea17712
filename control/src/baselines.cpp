#include "armop/control/baselines.hpp"

#include <cmath>
#include <sstream>

#include "armop/model/config_reader.hpp"
#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"

namespace armop::control {
namespace {

Vec2 saturate(const Vec2& u, const Vec2& u_max) { return u.cwiseMax(-u_max).cwiseMin(u_max); }

bool finite(const JointState& m) { return m.q.allFinite() && m.qd.allFinite(); }

// The PID law of PidController and HoldController about the sample `s`; h is the time the
// integral advances by [s].
void pid_law(const PidConfig& cfg, const Vec2& u_max, const TrajectorySample& s,
             const JointState& meas, double h, Vec2& integral, ControlTick& out) {
  const Vec2 e = s.q - meas.q;
  const Vec2 ed = s.qd - meas.qd;
  const Vec2 u_raw = s.u_ff + cfg.kp.cwiseProduct(e) + integral + cfg.kd.cwiseProduct(ed);
  out.u = saturate(u_raw, u_max);
  out.constrained = out.u != u_raw;
  // Integrate after computing u: the integral term acts from the next sample on (forward Euler).
  Vec2 di = cfg.ki.cwiseProduct(e) * h;
  if (cfg.anti_windup) {
    for (int i = 0; i < 2; ++i) {
      if (cfg.kp[i] > 0.0) di[i] += (out.u[i] - u_raw[i]) * h / cfg.tracking_time;
    }
  }
  integral += di;
}

// Time since the previous step, or the nominal period at the first one. Late or early
// measurements integrate what actually passed; a period that rounds to the nominal one is taken
// as exactly nominal, so that a simulated run is reproducible to the last digit.
double elapsed_since(bool& started, double& t_prev, double t, double dt) {
  double h = started ? t - t_prev : dt;
  if (std::abs(h - dt) <= 1e-9 * dt) h = dt;
  started = true;
  t_prev = t;
  return std::max(h, 0.0);
}

}  // namespace

FeedForwardController::FeedForwardController(const RobotParams& model, Trajectory traj)
    : u_max_(model.u_max), traj_(std::move(traj)) {
  if (traj_.samples.empty())
    throw Error(ErrorKind::InvalidInput, "samples", "feed-forward: empty trajectory");
}

StepStatus FeedForwardController::step(const JointState& meas, ControlTick& out) {
  // The sample of the time the input acts (a camera frame is meas.age old).
  const auto& s = traj_.samples[sample_index(meas.t + meas.age, traj_.dt, traj_.samples.size())];
  out = ControlTick{};
  out.u = saturate(s.u_ff, u_max_);
  out.constrained = out.u != s.u_ff;
  return finite(meas) ? StepStatus::Ok : StepStatus::Error;
}

void PidConfig::validate() const {
  auto check = [](const char* name, const Vec2& v) {
    if (!v.allFinite() || v.minCoeff() < 0.0) {
      std::ostringstream os;
      os << "pid." << name << ": expected two finite gains >= 0, got [" << v[0] << ", " << v[1]
         << "]";
      throw Error(ErrorKind::InvalidRequest, name, os.str());
    }
  };
  check("kp", kp);
  check("ki", ki);
  check("kd", kd);
  if (!(tracking_time > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "tracking_time",
                "pid.tracking_time: expected > 0 s, got " + std::to_string(tracking_time));
  }
}

PidConfig load_pid_config(const ConfigNode& n) {
  n.expect_only({"kp", "ki", "kd", "anti_windup", "tracking_time"});
  PidConfig c;
  c.kp = n.vec2_or("kp", c.kp);
  c.ki = n.vec2_or("ki", c.ki);
  c.kd = n.vec2_or("kd", c.kd);
  c.anti_windup = n.boolean_or("anti_windup", c.anti_windup);
  c.tracking_time = n.number_or("tracking_time", c.tracking_time);
  n.validate_with([&] { c.validate(); });
  return c;
}

PidController::PidController(const RobotParams& model, Trajectory traj, const PidConfig& cfg)
    : cfg_(cfg), u_max_(model.u_max), traj_(std::move(traj)) {
  cfg_.validate();
  if (traj_.samples.empty())
    throw Error(ErrorKind::InvalidInput, "samples", "pid: empty trajectory");
}

void PidController::reset() {
  integral_.setZero();
  started_ = false;
}

StepStatus PidController::step(const JointState& meas, ControlTick& out) {
  out = ControlTick{};
  if (!finite(meas)) return StepStatus::Error;
  // The reference of the time the input acts; the measurement itself is not predicted forward.
  const auto& s = traj_.samples[sample_index(meas.t + meas.age, traj_.dt, traj_.samples.size())];
  // The integral of the first sample spans one nominal period, as it always has.
  const double h = elapsed_since(started_, t_prev_, meas.t, traj_.dt);
  pid_law(cfg_, u_max_, s, meas, h, integral_, out);
  return StepStatus::Ok;
}

HoldController::HoldController(const RobotParams& model, const PidConfig& cfg, double dt)
    : cfg_(cfg), u_max_(model.u_max), dt_(dt), model_(model) {
  cfg_.validate();
  if (!(dt > 0.0)) throw Error(ErrorKind::InvalidRequest, "dt", "hold: expected a period > 0 s");
  set_target(Vec2::Zero());
}

void HoldController::reset() {
  integral_.setZero();
  started_ = false;
}

void HoldController::set_target(const Vec2& q) {
  hold_ = TrajectorySample{};
  hold_.q = q;
  hold_.u_ff = inverse_dynamics(model_, q, Vec2::Zero(), Vec2::Zero());
  reset();
}

StepStatus HoldController::step(const JointState& meas, ControlTick& out) {
  out = ControlTick{};
  if (!finite(meas)) return StepStatus::Error;
  const double h = elapsed_since(started_, t_prev_, meas.t, dt_);
  pid_law(cfg_, u_max_, hold_, meas, h, integral_, out);
  return StepStatus::Ok;
}

}  // namespace armop::control
