#pragma once
// The API's JSON request bodies read into the services' typed requests. Only types and the
// request's own shape are checked here (a wrong type or an unknown key is InvalidRequest naming
// the field); what needs the scene, the store or the robot is the services' to check, the same
// for every front end.
#include <nlohmann/json.hpp>

#include "armop/server/operator.hpp"

namespace armop::http {

/// POST /api/plans: {path_id?, candidate?, elbow?, tolerance_mm?, duration?, time_scale?,
/// svg_origin?, svg_scale?, from?, to?, auto?, planner?, time?, seed?} (server/API.md).
PlanSubmission plan_submission(const nlohmann::json& body);

/// POST /api/runs: {plan_id, controller?, prediction?, feedback?, dt?, horizon?}.
RunSubmission run_submission(const nlohmann::json& body);

}  // namespace armop::http
