// JSON request bodies into typed requests (see requests.hpp).
#include "requests.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>

#include "armop/control/mpc.hpp"
#include "armop/model/error.hpp"
#include "documents.hpp"

namespace armop::http {
namespace {

using nlohmann::json;

[[noreturn]] void bad_field(const std::string& field, const std::string& message) {
  throw Error(ErrorKind::InvalidRequest, field, message);
}

// Typed reads of an optional request field: a wrong type is a 400 naming the field.
std::optional<double> number_field(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  if (!j[key].is_number()) bad_field(key, std::string(key) + " must be a number");
  const double v = j[key].get<double>();
  if (!std::isfinite(v)) bad_field(key, std::string(key) + " must be finite");
  return v;
}
std::optional<std::string> string_field(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  if (!j[key].is_string()) bad_field(key, std::string(key) + " must be a string");
  return j[key].get<std::string>();
}
std::optional<Vec2> point_field(const json& j, const char* key) {
  if (!j.contains(key) || j[key].is_null()) return std::nullopt;
  const json& a = j[key];
  if (!a.is_array() || a.size() != 2 || !a[0].is_number() || !a[1].is_number()) {
    bad_field(key, std::string(key) + " must be [x, y] in metres");
  }
  const Vec2 v(a[0].get<double>(), a[1].get<double>());
  if (!v.allFinite()) bad_field(key, std::string(key) + " must be finite");
  return v;
}
void only_keys(const json& j, std::initializer_list<const char*> known) {
  if (!j.is_object()) bad_field("", "the request body must be a JSON object");
  for (const auto& item : j.items()) {
    const std::string& k = item.key();  // a named variable: clang 14 cannot capture a binding
    if (std::find_if(known.begin(), known.end(), [&](const char* s) { return k == s; }) ==
        known.end()) {
      std::string list;
      for (const char* s : known) list += std::string(list.empty() ? "" : ", ") + s;
      bad_field(k, "unknown field '" + k + "' (known: " + list + ")");
    }
  }
}

}  // namespace

PlanSubmission plan_submission(const json& request) {
  // {"auto": {"from", "to", "planner"?, "time"?, "seed"?}} is the same as those keys beside
  // "auto": true.
  json j = request;
  if (request.is_object() && request.contains("auto") && request["auto"].is_object()) {
    j["auto"] = true;
    for (const auto& [key, value] : request["auto"].items()) {
      if (key != "from" && key != "to" && key != "planner" && key != "time" && key != "seed") {
        bad_field("auto." + key, "unknown key in auto (from, to, planner, time, seed)");
      }
      if (request.contains(key)) bad_field(key, key + " is given both in auto and beside it");
      j[key] = value;
    }
  }
  only_keys(j, {"path_id", "candidate", "elbow", "tolerance_mm", "duration", "time_scale",
                "svg_origin", "svg_scale", "from", "to", "auto", "planner", "time", "seed"});
  PlanSubmission out;
  out.document = text(request);
  PlanRequest& req = out.request;
  if (j.contains("auto")) {
    if (!j["auto"].is_boolean()) bad_field("auto", "auto must be true or false");
    req.auto_plan = j["auto"].get<bool>();
  }
  if (auto p = string_field(j, "planner")) {
    if (p->empty()) bad_field("planner", "planner must not be empty");
    req.planner = *p;
  }
  req.planning_time = number_field(j, "time");
  if (j.contains("seed")) {
    const json& sd = j["seed"];
    if (!sd.is_number_integer() || sd.get<std::int64_t>() < 0 ||
        sd.get<std::int64_t>() > std::int64_t{0xFFFFFFFF}) {
      bad_field("seed", "seed must be an integer from 0 to 4294967295");
    }
    req.seed = static_cast<std::uint32_t>(sd.get<std::int64_t>());
  }
  if (auto e = string_field(j, "elbow")) {
    if (*e != "up" && *e != "down") bad_field("elbow", "elbow must be \"up\" or \"down\"");
    req.elbow = elbow_from_string(*e);
  }
  if (auto t = number_field(j, "tolerance_mm")) {
    if (!(*t > 0)) bad_field("tolerance_mm", "tolerance_mm must be > 0");
    req.tolerance = *t * 1e-3;
  }
  if (auto d = number_field(j, "duration")) {
    if (!(*d > 0)) bad_field("duration", "duration must be > 0 s");
    req.duration = *d;
  }
  if (auto ts = number_field(j, "time_scale")) {
    if (!(*ts >= 1.0)) bad_field("time_scale", "time_scale must be >= 1");
    req.time_scale = *ts;
  }
  req.svg_origin = point_field(j, "svg_origin");
  if (auto s = number_field(j, "svg_scale")) {
    if (!(*s > 0)) bad_field("svg_scale", "svg_scale must be > 0");
    req.svg_scale = *s;
  }
  req.from = point_field(j, "from");
  req.to = point_field(j, "to");
  if (auto p = string_field(j, "path_id")) out.path_id = *p;
  if (auto c = string_field(j, "candidate")) {
    if (out.path_id.empty()) bad_field("candidate", "candidate needs path_id");
    out.candidate = *c;
  }
  return out;
}

RunSubmission run_submission(const json& j) {
  only_keys(j, {"plan_id", "controller", "prediction", "feedback", "dt", "horizon"});
  RunSubmission out;
  const auto plan_id = string_field(j, "plan_id");
  if (!plan_id) bad_field("plan_id", "plan_id is required");
  out.plan_id = *plan_id;
  ControllerChoice& choice = out.choice;
  // The values of controller and feedback are the run's to check (validate_controller_choice,
  // feedback_mode), with the words `armop run` and `armop simulate` use.
  choice.controller = string_field(j, "controller");
  if (auto p = string_field(j, "prediction")) {
    if (*p == "frozen") {
      choice.prediction = control::Prediction::Frozen;
    } else if (*p == "varying" || *p == "time_varying") {
      choice.prediction = control::Prediction::TimeVarying;
    } else {
      bad_field("prediction", "prediction must be frozen or varying");
    }
  }
  if (auto f = string_field(j, "feedback")) choice.feedback = *f;
  if (auto dt = number_field(j, "dt")) {
    if (!(*dt > 0)) bad_field("dt", "dt must be > 0 s");
    choice.dt = *dt;
  }
  if (j.contains("horizon") && !j["horizon"].is_null()) {
    if (!j["horizon"].is_number_integer() || j["horizon"].get<int>() < 1 ||
        j["horizon"].get<int>() > control::MpcConfig::kMaxHorizon) {
      bad_field("horizon", "horizon must be an integer 1..200");
    }
    choice.horizon = j["horizon"].get<int>();
  }
  return out;
}

}  // namespace armop::http
