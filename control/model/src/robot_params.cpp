#include "armop/model/robot_params.hpp"

#include <cmath>
#include <sstream>

#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"

namespace armop {
namespace {

void require_positive(const char* name, double v) {
  if (!(v > 0.0) || !std::isfinite(v)) {
    std::ostringstream os;
    os << "robot parameter " << name << ": expected a finite value > 0, got " << v;
    throw Error(ErrorKind::InvalidRequest, name, os.str());
  }
}

void require_non_negative(const char* name, double v) {
  if (!(v >= 0.0) || !std::isfinite(v)) {
    std::ostringstream os;
    os << "robot parameter " << name << ": expected a finite value >= 0, got " << v;
    throw Error(ErrorKind::InvalidRequest, name, os.str());
  }
}

FrictionParams load_friction(const ConfigNode& n, const FrictionParams& base) {
  FrictionParams f = base;
  f.a1 = n.number_or("a1", f.a1);
  f.a2 = n.number_or("a2", f.a2);
  f.a3 = n.number_or("a3", f.a3);
  f.a4 = n.number_or("a4", f.a4);
  f.a5 = n.positive_or("a5", f.a5);
  for (const char* k : {"a1", "a2", "a3", "a4"}) {
    if (n.has(k) && n.number(k) < 0.0) n.fail(k, "friction constants of eq. 3 are >= 0");
  }
  return f;
}

}  // namespace

void RobotParams::validate() const {
  require_positive("l0", l0);
  require_positive("l1", l1);
  require_positive("l2", l2);
  require_positive("m1", m1);
  require_positive("m2", m2);
  require_positive("J1", J1);
  require_positive("J2", J2);
  require_non_negative("g", g);
  require_non_negative("payload", payload);
  for (int i = 0; i < 2; ++i) {
    require_positive("gear_ratio", gear_ratio[i]);
    require_positive("motor_constant", motor_constant[i]);
    require_positive("velocity_limit", qd_max[i]);
    require_positive("acceleration_limit", qdd_max[i]);
    require_positive("current_limit", u_max[i]);
    if (!(q_min[i] < q_max[i])) {
      std::ostringstream os;
      os << "robot parameter position_limits: joint " << i + 1 << " needs min < max, got ["
         << q_min[i] << ", " << q_max[i] << "] rad";
      throw Error(ErrorKind::InvalidRequest, "position_limits", os.str());
    }
    const FrictionParams& f = friction[static_cast<std::size_t>(i)];
    require_non_negative("friction.a1", f.a1);
    require_non_negative("friction.a2", f.a2);
    require_non_negative("friction.a3", f.a3);
    require_non_negative("friction.a4", f.a4);
    require_positive("friction.a5", f.a5);
  }
  require_positive("encoder.velocity_resolution", encoder_velocity_resolution);
  require_positive("encoder.position_resolution", encoder_position_resolution);
}

RobotParams with_friction_scaled(const RobotParams& p, double s) {
  RobotParams t = p;
  for (FrictionParams& f : t.friction) {
    f.a1 *= s;
    f.a2 *= s;
    f.a4 *= s;
  }
  return t;
}

RobotParams load_robot_params(const ConfigNode& n) {
  n.expect_only({"l0", "l1", "l2", "m1", "m2", "J1", "J2", "g", "payload", "gear_ratio",
                 "motor_constant", "friction", "position_limits_deg", "velocity_limit",
                 "acceleration_limit", "current_limit", "encoder", "elbow",
                 "collision"});  // collision: the planner's (armop::planner::ArmCollisionGeometry)
  RobotParams p;
  p.l0 = n.positive_or("l0", p.l0);
  p.l1 = n.positive_or("l1", p.l1);
  p.l2 = n.positive_or("l2", p.l2);
  p.m1 = n.positive_or("m1", p.m1);
  p.m2 = n.positive_or("m2", p.m2);
  p.J1 = n.positive_or("J1", p.J1);
  p.J2 = n.positive_or("J2", p.J2);
  p.g = n.number_or("g", p.g);
  p.payload = n.number_or("payload", p.payload);
  if (p.payload < 0.0) n.fail("payload", "expected a mass >= 0");
  auto positive_pair = [&n](const char* key, Vec2 fallback) {
    const Vec2 v = n.vec2_or(key, fallback);
    if (!(v.minCoeff() > 0.0)) n.fail(key, "expected two numbers > 0");
    return v;
  };
  p.gear_ratio = positive_pair("gear_ratio", p.gear_ratio);
  p.motor_constant = positive_pair("motor_constant", p.motor_constant);
  p.qd_max = positive_pair("velocity_limit", p.qd_max);
  p.qdd_max = positive_pair("acceleration_limit", p.qdd_max);
  p.u_max = positive_pair("current_limit", p.u_max);
  if (auto f = n.optional_child("friction")) {
    f->expect_only({"a1", "a2", "a3", "a4", "a5", "joint1", "joint2"});
    const FrictionParams both = load_friction(*f, FrictionParams{});
    p.friction = {both, both};
    if (auto j1 = f->optional_child("joint1")) {
      j1->expect_only({"a1", "a2", "a3", "a4", "a5"});
      p.friction[0] = load_friction(*j1, both);
    }
    if (auto j2 = f->optional_child("joint2")) {
      j2->expect_only({"a1", "a2", "a3", "a4", "a5"});
      p.friction[1] = load_friction(*j2, both);
    }
  }
  if (auto lim = n.optional_child("position_limits_deg")) {
    lim->expect_only({"alpha", "beta"});
    const char* keys[2] = {"alpha", "beta"};
    for (int i = 0; i < 2; ++i) {
      const Vec2 deg = lim->vec2_or(keys[i], Vec2(p.q_min[i], p.q_max[i]) / RobotParams::kDegToRad);
      if (!(deg[0] < deg[1])) lim->fail(keys[i], "expected [min, max] with min < max");
      p.q_min[i] = deg[0] * RobotParams::kDegToRad;
      p.q_max[i] = deg[1] * RobotParams::kDegToRad;
    }
  }
  if (auto enc = n.optional_child("encoder")) {
    enc->expect_only({"velocity_resolution", "position_resolution"});
    p.encoder_velocity_resolution =
        enc->positive_or("velocity_resolution", p.encoder_velocity_resolution);
    p.encoder_position_resolution =
        enc->positive_or("position_resolution", p.encoder_position_resolution);
  }
  if (n.has("elbow")) {
    p.elbow = elbow_from_string(n.choice_or("elbow", {"up", "down"}, "up"));
  }
  n.validate_with([&] { p.validate(); });
  return p;
}

}  // namespace armop
