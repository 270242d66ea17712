// MpcConfig: defaults, the paper's settings, validation and the `control:` scene section.
#include <Eigen/Eigenvalues>
#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "armop/control/mpc.hpp"
#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"

namespace armop::control {
namespace {

struct Problem {
  std::string key;      // relative to `control.`
  std::string message;  // "expected ..., got ..."
};

template <typename M>
std::string matrix_text(const M& m) {
  std::ostringstream os;
  os << "[";
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    os << (i ? "; " : "");
    for (Eigen::Index j = 0; j < m.cols(); ++j) os << (j ? " " : "") << m(i, j);
  }
  os << "]";
  return os.str();
}

// Symmetric within rounding, and the smallest eigenvalue; nullopt when not symmetric.
template <int n>
std::optional<double> min_eigenvalue(const Eigen::Matrix<double, n, n>& m) {
  if (!m.allFinite()) return std::nullopt;
  const double scale = std::max(m.cwiseAbs().maxCoeff(), 1e-300);
  if ((m - m.transpose()).cwiseAbs().maxCoeff() > 1e-12 * scale) return std::nullopt;
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, n, n>>(m, Eigen::EigenvaluesOnly)
      .eigenvalues()
      .minCoeff();
}

std::optional<Problem> first_problem(const MpcConfig& c) {
  std::ostringstream os;
  auto problem = [&](const char* key, auto&& expected, auto&& got) {
    os << "expected " << expected << ", got " << got;
    return Problem{key, os.str()};
  };
  if (!(c.dt > 0.0) || !std::isfinite(c.dt) || c.dt > 10.0) {
    return problem("dt", "a sample period 0 < dt <= 10 s", c.dt);
  }
  if (c.horizon < 1 || c.horizon > MpcConfig::kMaxHorizon) {
    return problem("horizon", "1 <= N <= " + std::to_string(MpcConfig::kMaxHorizon), c.horizon);
  }
  const std::optional<double> q_min = min_eigenvalue<4>(c.Q);
  if (!q_min) return problem("Q", "a finite symmetric 4x4 matrix", matrix_text(c.Q));
  if (*q_min < 0.0) {
    return problem("Q", "positive semidefinite (smallest eigenvalue >= 0)",
                   "smallest eigenvalue " + std::to_string(*q_min) + " of " + matrix_text(c.Q));
  }
  const std::optional<double> r_min = min_eigenvalue<2>(c.R);
  if (!r_min) return problem("R", "a finite symmetric 2x2 matrix", matrix_text(c.R));
  if (!(*r_min > 0.0)) {
    return problem("R", "positive definite (smallest eigenvalue > 0; it keeps H invertible)",
                   "smallest eigenvalue " + std::to_string(*r_min) + " of " + matrix_text(c.R));
  }
  if (!(c.input_limit.minCoeff() > 0.0) || !c.input_limit.allFinite()) {
    return problem("input_limit", "finite current limits > 0 A",
                   matrix_text(c.input_limit.transpose()));
  }
  if (!(c.model_friction_scale >= 0.0) || !std::isfinite(c.model_friction_scale)) {
    return problem("model_friction_scale", "a factor >= 0", c.model_friction_scale);
  }
  if (c.qp_max_iterations < 1) {
    return problem("qp_max_iterations", "at least 1", c.qp_max_iterations);
  }
  if (c.offset_free && !c.estimator.disturbance) {
    return problem("offset_free", "estimator.disturbance: true (the disturbance must be estimated)",
                   "estimator.disturbance: false");
  }
  try {
    c.estimator.validate();
  } catch (const Error& e) {
    // The estimator's message already names its key ("control.estimator.<field>: ...").
    const std::string what = e.what();
    const std::size_t colon = what.find(": ");
    return Problem{"estimator." + e.field(),
                   colon == std::string::npos ? what : what.substr(colon + 2)};
  }
  return std::nullopt;
}

}  // namespace

const char* to_string(Prediction p) {
  switch (p) {
    case Prediction::Frozen:
      return "frozen";
    case Prediction::TimeVarying:
      return "time_varying";
  }
  return "unknown";
}

const char* to_string(StateSource s) {
  switch (s) {
    case StateSource::Encoder:
      return "encoder";
    case StateSource::Kalman:
      return "kalman";
  }
  return "unknown";
}

const char* to_string(TerminalCost t) {
  switch (t) {
    case TerminalCost::Stage:
      return "stage";
    case TerminalCost::Riccati:
      return "riccati";
  }
  return "unknown";
}

const char* to_string(LatencyPrediction l) {
  switch (l) {
    case LatencyPrediction::Model:
      return "model";
    case LatencyPrediction::Velocity:
      return "velocity";
    case LatencyPrediction::None:
      return "none";
  }
  return "unknown";
}

const char* to_string(DisturbanceRejection r) {
  switch (r) {
    case DisturbanceRejection::Predicted:
      return "predicted";
    case DisturbanceRejection::Feedforward:
      return "feedforward";
  }
  return "unknown";
}

MpcConfig MpcConfig::paper() {
  MpcConfig c;
  c.dt = 0.02;
  c.horizon = 5;
  c.Q = Vec4(100.0, 100.0, 0.1, 0.1).asDiagonal();
  c.R = Mat2::Identity();
  c.prediction = Prediction::Frozen;
  c.input_limit = Vec2(4.0, 4.0);
  c.state_constraints = true;
  c.state_source = StateSource::Encoder;
  c.offset_free = false;
  c.estimator.disturbance = false;
  c.linearization.dissipative_friction = false;
  // The cost (22) read as the usual condensed form (state terms k+1..k+N). Read literally
  // (printed_cost_indexing) the paper's N = 5 is an N = 4 controller, which loses this plant.
  c.printed_cost_indexing = false;
  c.terminal_cost = TerminalCost::Stage;
  return c;
}

void MpcConfig::validate() const {
  if (const std::optional<Problem> p = first_problem(*this)) {
    throw Error(ErrorKind::InvalidRequest, p->key, "control." + p->key + ": " + p->message);
  }
}

MpcConfig load_mpc_config(const ConfigNode& n) {
  n.expect_only({"controller", "pid", "dt", "horizon", "Q", "R", "prediction", "input_limit",
                 "state_constraints", "state_estimate", "offset_free", "friction_linearization",
                 "qp_max_iterations", "estimator", "cost_indexing", "model_friction_scale", "terminal_cost",
                 "disturbance_rejection", "latency_prediction"});
  MpcConfig c;
  c.dt = n.positive_or("dt", c.dt);
  c.horizon = n.integer_or("horizon", c.horizon);
  if (n.has("Q")) {
    const std::vector<double> q = n.numbers("Q", 4);
    c.Q = Vec4(q[0], q[1], q[2], q[3]).asDiagonal();
  }
  if (n.has("R")) {
    const std::vector<double> r = n.numbers("R", 2);
    c.R = Vec2(r[0], r[1]).asDiagonal();
  }
  c.prediction =
      n.choice_or("prediction", {"frozen", "time_varying"}, to_string(c.prediction)) == "frozen"
          ? Prediction::Frozen
          : Prediction::TimeVarying;
  c.input_limit = n.vec2_or("input_limit", c.input_limit);
  c.state_constraints = n.boolean_or("state_constraints", c.state_constraints);
  c.state_source =
      n.choice_or("state_estimate", {"encoder", "kalman"}, to_string(c.state_source)) == "encoder"
          ? StateSource::Encoder
          : StateSource::Kalman;
  c.offset_free = n.boolean_or("offset_free", c.offset_free);
  c.linearization.dissipative_friction =
      n.choice_or("friction_linearization", {"exact", "dissipative"},
                  c.linearization.dissipative_friction ? "dissipative" : "exact") == "dissipative";
  c.qp_max_iterations = n.integer_or("qp_max_iterations", c.qp_max_iterations);
  c.model_friction_scale = n.number_or("model_friction_scale", c.model_friction_scale);
  c.printed_cost_indexing =
      n.choice_or("cost_indexing", {"shifted", "printed"},
                  c.printed_cost_indexing ? "printed" : "shifted") == "printed";
  c.terminal_cost = n.choice_or("terminal_cost", {"stage", "riccati"},
                                to_string(c.terminal_cost)) == "riccati"
                        ? TerminalCost::Riccati
                        : TerminalCost::Stage;
  c.disturbance_rejection =
      n.choice_or("disturbance_rejection", {"predicted", "feedforward"},
                  to_string(c.disturbance_rejection)) == "feedforward"
          ? DisturbanceRejection::Feedforward
          : DisturbanceRejection::Predicted;
  const std::string latency = n.choice_or("latency_prediction", {"model", "velocity", "none"},
                                          to_string(c.latency_prediction));
  c.latency_prediction = latency == "model"      ? LatencyPrediction::Model
                         : latency == "velocity" ? LatencyPrediction::Velocity
                                                 : LatencyPrediction::None;
  if (const std::optional<ConfigNode> e = n.optional_child("estimator")) {
    e->expect_only({"position_noise", "velocity_noise", "acceleration_noise", "disturbance_noise",
                    "disturbance", "max_substep", "initial_disturbance"});
    EstimatorConfig& ec = c.estimator;
    ec.position_noise = e->number_or("position_noise", ec.position_noise);
    ec.velocity_noise = e->number_or("velocity_noise", ec.velocity_noise);
    ec.acceleration_noise = e->number_or("acceleration_noise", ec.acceleration_noise);
    ec.disturbance_noise = e->number_or("disturbance_noise", ec.disturbance_noise);
    ec.disturbance = e->boolean_or("disturbance", ec.disturbance);
    ec.max_substep = e->number_or("max_substep", ec.max_substep);
    ec.initial_disturbance = e->number_or("initial_disturbance", ec.initial_disturbance);
  }
  if (const std::optional<Problem> p = first_problem(c)) {
    const std::string estimator_prefix = "estimator.";
    if (p->key.rfind(estimator_prefix, 0) == 0) {
      n.child("estimator").fail(p->key.substr(estimator_prefix.size()), p->message);
    }
    n.fail(n.has(p->key) ? p->key : "", p->key + ": " + p->message);
  }
  return c;
}

}  // namespace armop::control
