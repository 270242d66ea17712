#pragma once
// The JSON documents of the HTTP API (server/API.md), the live stream's event data and the
// documents the store keeps beside a path, plan or run (its candidates, result, settings,
// metrics): written here only, from the services' typed results. Functions that return a string
// give what is stored or published as it is (one line, invalid UTF-8 replaced).
#include <cstdint>
#include <exception>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "armop/control/camera_feedback.hpp"
#include "armop/control/loop.hpp"
#include "armop/planner/motion_planner.hpp"
#include "armop/server/operator.hpp"
#include "armop/server/run_store.hpp"
#include "armop/server/scene.hpp"

namespace armop::http {

/// One uploaded drawable as the upload's answer lists it.
struct PathCandidate {
  std::string id;  ///< its SVG id, or "#n" (1-based, document order)
  std::string label, element;
  int line = 0;
  std::size_t subpaths = 0;
  double length = 0;  ///< [m]
  bool in_reach = false;
  std::vector<Vec2> points;  ///< the flattened path, decimated for the preview [m]
  std::optional<std::string> error;
};

/// How a run was set up, as GET /api/runs/{id} "settings" tells it.
struct RunSettings {
  std::string controller;  ///< its description, e.g. "mpc (time_varying prediction, N=5)"
  std::string kind;        ///< mpc | pid | ff
  double dt = 0;
  std::string feedback = "encoder";
  bool approach = false;
  std::optional<std::string> prediction;
  std::optional<int> horizon;
  std::vector<std::string> warnings;
  std::optional<std::string> camera;
};

/// The stop sequence a run that did not complete ran (the scene's safe_stop:).
struct StopSequence {
  bool hold = false;  ///< hold, else ramp
  double duration = 0;
  std::uint32_t after_samples = 0;
  std::size_t ticks = 0;
  std::vector<Vec2> u;
  bool halted = false;
};

/// The robot's state for the live stream's "state" event.
struct StateEvent {
  double t = 0;
  RobotMode mode = RobotMode::Holding;
  Vec2 q = Vec2::Zero(), qd = Vec2::Zero(), u = Vec2::Zero(), tool = Vec2::Zero(),
       elbow = Vec2::Zero();
  std::uint64_t k = 0;
  std::optional<std::string> run_id;
};

/// Serialised as stored or streamed: one line, bytes that are not UTF-8 replaced.
std::string text(const nlohmann::json& j);

nlohmann::json scene_document(const Scene& scene);
nlohmann::json status_document(const StatusReport& status);
nlohmann::json camera_document(const CameraReport& camera);
nlohmann::json module_document(const ModuleReport& module);

std::string path_info(const std::vector<PathCandidate>& candidates);
nlohmann::json path_document(const StoredPath& path);
nlohmann::json paths_document(const std::vector<StoredPath>& paths);

std::string plan_result(const planner::PlannedTrajectory& planned, const Scene& scene, bool drawn);
std::string plan_result(const planner::AutoPlannedTrajectory& planned, const Scene& scene);
/// What failed, as the API says it: {"error", "kind", "field"}.
struct ErrorReport {
  std::string message, kind, field;
};
/// An exception as the API reports it; an unexpected one is "internal" (its words go to the log,
/// not to the client).
ErrorReport error_report(const std::exception& e, const char* what_failed);
/// A failed plan's stored result: {"error": {...}}.
std::string plan_failure(const ErrorReport& error);
nlohmann::json plan_document(const PlanRecord& plan);
nlohmann::json plans_document(const std::vector<StoredPlan>& plans);

std::string run_settings(const RunSettings& settings);
/// What a stored run's settings say of its period and controller (for its MCAP log).
struct StoredRunSettings {
  std::optional<double> dt;
  std::string controller;
};
StoredRunSettings read_run_settings(const std::string& settings_json);
std::string run_metrics(const control::RunSummary& summary,
                        const control::CameraFeedbackStats* camera, const StopSequence* stop);
nlohmann::json run_document(const StoredRun& run);
nlohmann::json runs_document(const std::vector<StoredRun>& runs);
nlohmann::json samples_document(const std::string& run_id, std::uint32_t from,
                                std::span<const control::RunLogRow> rows);

// The live stream's events (their data, one line each).
std::string samples_event(const std::string& run_id, std::span<const control::RunLogRow> rows,
                          std::int64_t t0_ns, double dt, std::int64_t published_ns);
std::string run_started_event(const std::string& id, const std::string& plan_id,
                              const std::string& settings_json, std::size_t samples, double dt);
std::string run_trajectory_event(const std::string& id);
std::string run_ended_event(const std::string& id, const std::string& outcome,
                            const std::string& reason, const std::string& metrics_json);
std::string state_event(const StateEvent& state);
std::string plan_event(const std::string& id, const char* status, double progress,
                       const ErrorReport* error = nullptr);
std::string path_event(const std::string& id, const char* event);

}  // namespace armop::http
