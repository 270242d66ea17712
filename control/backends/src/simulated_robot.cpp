#include "armop/control/simulated_robot.hpp"

#include <cmath>
#include <sstream>

#include "armop/model/config_reader.hpp"
#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"

namespace armop::control {

const char* to_string(RobotStatus s) {
  switch (s) {
    case RobotStatus::Ok:
      return "ok";
    case RobotStatus::Fault:
      return "fault";
    case RobotStatus::NotReady:
      return "not ready";
  }
  return "unknown";
}

PlantConfig PlantConfig::ideal() {
  PlantConfig c;
  c.payload = 0.0;
  c.friction_scale = 1.0;
  c.motor_constant_scale = 1.0;
  c.quantize = false;
  return c;
}

void PlantConfig::validate() const {
  auto bad = [](const char* name, double v, const char* expect) {
    std::ostringstream os;
    os << "plant." << name << ": expected " << expect << ", got " << v;
    throw Error(ErrorKind::InvalidRequest, name, os.str());
  };
  if (!(payload >= 0.0) || !std::isfinite(payload)) bad("payload", payload, "a mass >= 0 kg");
  if (!(friction_scale >= 0.0) || !std::isfinite(friction_scale))
    bad("friction_scale", friction_scale, "a factor >= 0");
  if (!(motor_constant_scale > 0.0) || !std::isfinite(motor_constant_scale))
    bad("motor_constant_scale", motor_constant_scale, "a factor > 0");
  if (!joint_offsets.allFinite()) bad("joint_offsets", joint_offsets.norm(), "finite angles");
  if (!(io_delay >= 0.0) || io_delay > 1.0) bad("io_delay", io_delay, "0 <= delay <= 1 s");
  if (!(max_substep > 0.0) || max_substep > 1e-3)
    bad("max_substep", max_substep, "0 < h <= 0.001 s");
}

PlantConfig load_plant_config(const ConfigNode& n) {
  n.expect_only({"payload", "friction_scale", "motor_constant_scale", "joint_offsets_deg",
                 "io_delay", "max_substep", "quantize"});
  PlantConfig c;
  c.payload = n.number_or("payload", c.payload);
  c.friction_scale = n.number_or("friction_scale", c.friction_scale);
  c.motor_constant_scale = n.number_or("motor_constant_scale", c.motor_constant_scale);
  c.joint_offsets = n.vec2_or("joint_offsets_deg", Vec2::Zero()) * RobotParams::kDegToRad;
  c.io_delay = n.number_or("io_delay", c.io_delay);
  c.max_substep = n.number_or("max_substep", c.max_substep);
  c.quantize = n.boolean_or("quantize", c.quantize);
  n.validate_with([&] { c.validate(); });
  return c;
}

RobotParams plant_truth(const RobotParams& model, const PlantConfig& cfg) {
  RobotParams t = with_friction_scaled(model, cfg.friction_scale);
  t.payload = model.payload + cfg.payload;
  t.motor_constant *= cfg.motor_constant_scale;
  return t;
}

SimulatedRobot::SimulatedRobot(const RobotParams& model, const PlantConfig& cfg)
    : truth_(plant_truth(model, cfg)), cfg_(cfg) {
  cfg_.validate();
}

void SimulatedRobot::reset(const Vec4& x_true, double t) {
  x_ = x_true;
  t_ = t;
  u_applied_.setZero();
  pending_head_ = 0;
  pending_count_ = 0;
  braked_ = false;
}

Vec4 SimulatedRobot::derivative(const Vec4& x) const {
  return state_derivative(truth_, x, u_applied_);
}

void SimulatedRobot::integrate(double t_end) {
  const double span = t_end - t_;
  if (!(span > 0.0)) return;
  const int n = static_cast<int>(std::ceil(span / cfg_.max_substep - 1e-9));
  const double h = span / n;
  for (int i = 0; i < n; ++i) {
    const Vec4 k1 = derivative(x_);
    const Vec4 k2 = derivative(x_ + 0.5 * h * k1);
    const Vec4 k3 = derivative(x_ + 0.5 * h * k2);
    const Vec4 k4 = derivative(x_ + h * k3);
    x_ += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }
  t_ = t_end;
}

void SimulatedRobot::advance(double dt) {
  const double t_end = t_ + std::max(dt, 0.0);
  if (braked_) {
    t_ = t_end;
    return;
  }
  // Integrate piecewise between the instants at which delayed commands take effect, so the
  // zero-order hold switches exactly where it should, not at the next substep.
  while (pending_count_ > 0 &&
         pending_[static_cast<std::size_t>(pending_head_)].t_effective <= t_end) {
    const Pending& p = pending_[static_cast<std::size_t>(pending_head_)];
    integrate(std::max(p.t_effective, t_));
    u_applied_ = p.u;
    pending_head_ = (pending_head_ + 1) % kMaxPendingCommands;
    --pending_count_;
  }
  integrate(t_end);
}

RobotStatus SimulatedRobot::read_state(JointState& out) {
  out.t = t_;
  Vec2 q = x_.head<2>() - cfg_.joint_offsets;
  Vec2 qd = x_.tail<2>();
  if (cfg_.quantize) {
    const double rp = truth_.encoder_position_resolution;
    const double rv = truth_.encoder_velocity_resolution;
    q = (q / rp).array().round() * rp;
    qd = (qd / rv).array().round() * rv;
  }
  out.q = q;
  out.qd = qd;
  out.age = 0.0;  // encoders describe the arm as it is now
  return RobotStatus::Ok;
}

RobotStatus SimulatedRobot::apply_currents(const Vec2& u_cmd) {
  if (braked_) return RobotStatus::Fault;
  if (!u_cmd.allFinite()) {
    safe_stop();
    return RobotStatus::Fault;
  }
  const Vec2 u = u_cmd.cwiseMax(-truth_.u_max).cwiseMin(truth_.u_max);
  if (cfg_.io_delay <= 0.0) {
    u_applied_ = u;
    return RobotStatus::Ok;
  }
  if (pending_count_ == kMaxPendingCommands) {
    ++dropped_;
    return RobotStatus::Ok;
  }
  const int tail = (pending_head_ + pending_count_) % kMaxPendingCommands;
  pending_[static_cast<std::size_t>(tail)] = {t_ + cfg_.io_delay, u};
  ++pending_count_;
  return RobotStatus::Ok;
}

void SimulatedRobot::safe_stop() {
  pending_count_ = 0;
  u_applied_.setZero();
  x_.tail<2>().setZero();
  braked_ = true;
}

RobotStatus SimulatedRobot::release() {
  braked_ = false;
  return RobotStatus::Ok;
}

}  // namespace armop::control
