#pragma once
// `armop simulate` as a library call: scene + trajectory + controller choice in, run summary and
// log out. The closed loop runs against the simulated plant with the scene's mismatch.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "armop/control/camera_feedback.hpp"
#include "armop/control/closed_loop.hpp"
#include "armop/control/mpc.hpp"
#include "armop/server/scene.hpp"

namespace armop {

/// Which controller runs and how (CLI flags of `armop simulate`, fields of POST /api/runs).
struct ControllerChoice {
  std::optional<std::string> controller;  ///< mpc | ff | pid; default: the scene's
  std::optional<control::Prediction> prediction;
  /// encoder | vision | fused (the camera modes on the simulated plant only: `armop simulate`)
  std::string feedback = "encoder";
  std::optional<double> dt;          ///< controller period; a multiple of the trajectory's
  std::optional<int> horizon;
  std::optional<bool> printed_cost_indexing;  ///< cost (22) read literally (see MpcConfig)
  /// Writes every condensed QP as JSON lines here (MPC only; `armop simulate`).
  std::optional<std::string> dump_qp_path;
  bool paper_mpc = false;  ///< the paper's MPC settings instead of the scene's
};

struct SimulateRequest : ControllerChoice {
  bool ideal_plant = false;  ///< no plant mismatch (for comparisons)
};

/// A controller built for one trajectory, with what the operator should know about it.
struct BuiltController {
  std::unique_ptr<control::Controller> controller;
  control::MpcController* mpc = nullptr;  ///< the same object when it is an MPC
  std::string description;                ///< e.g. "mpc (time_varying prediction, N=5)"
  std::vector<std::string> warnings;
};

/// The planned trajectory at the choice's period, checked against the scene's joint limits.
Trajectory trajectory_for_run(const Scene& scene, const Trajectory& planned,
                              const ControllerChoice& choice);
/// The choice's feedback mode; throws InvalidRequest for an unknown one, and for a camera mode
/// (vision, fused) unless the run has a camera (`camera`: armop simulate's synthetic one).
control::FeedbackMode feedback_mode(const ControllerChoice& choice, bool camera);
/// Throws InvalidRequest (field named) for an unknown controller `kind` or MPC-only settings
/// asked of another controller.
void validate_controller_choice(const ControllerChoice& choice, const std::string& kind);
/// Builds the chosen controller for `traj` (already at its period). Does not check the feedback
/// mode: that is the runner's (feedback_mode()).
BuiltController make_controller(const Scene& scene, const Trajectory& traj,
                                const ControllerChoice& choice);

struct SimulationResult {
  std::string controller;  ///< what ran, e.g. "mpc (time_varying, N=5)"
  control::RunSummary summary;
  std::vector<control::RunLogRow> log;
  double dt = 0.0;
  std::vector<std::string> warnings;  ///< settings the operator should know are off their tuning
  control::FeedbackMode feedback = control::FeedbackMode::Encoder;
  /// Vision and fused feedback: what the camera saw (frames, losses, eq. 35 deviations).
  std::optional<control::CameraFeedbackStats> camera;
  std::string camera_description;  ///< e.g. "synthetic 1936x1216 at 166 fps, on_lost hold"
  /// The plant's joint offsets [rad] (true link angle - encoder reading), for the ground truth.
  Vec2 joint_offsets = Vec2::Zero();
  /// Eq. 33 with the plant's TRUE link angles (joint offsets included) over the trajectory [m]:
  /// the tool where it really is, whatever the feedback saw.
  double max_e_ee_link = 0.0, rms_e_ee_link = 0.0;
};

/// Throws armop::Error: InvalidRequest for an unusable request (exit 2 at the CLI), another kind
/// for failures of the work (exit 1).
SimulationResult simulate(const Scene& scene, const Trajectory& traj, const SimulateRequest& req);

/// The operator's summary: max/RMS tool error, max |u|, constrained steps, solver times.
std::string simulation_summary(const SimulationResult& result);

/// One condensed QP as a JSON object (keys H, d, F, lbA, ubA, lb, ub, w; row-major arrays;
/// infinite bounds as +-1e300 since JSON has no infinity), without a trailing newline.
std::string qp_to_json(const control::CondensedQp& qp);

}  // namespace armop
