#pragma once
// The HTTP tests' client for one `armop serve` child on loopback (ServeProcess): timeouts that
// only keep a broken server from hanging the suite.
#include <gtest/gtest.h>
#include <httplib.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "polling.hpp"

namespace armop::test {

inline httplib::Client loopback_client(int port) {
  httplib::Client c("127.0.0.1", port);
  c.set_connection_timeout(30, 0);
  c.set_read_timeout(120, 0);
  c.set_write_timeout(120, 0);
  return c;
}

inline httplib::Headers bearer(const std::string& token) {
  return {{"Authorization", "Bearer " + token}};
}

/// The answer's body as JSON; a discarded value (is_discarded()) when it is not JSON.
inline nlohmann::json body_of(const httplib::Result& r) {
  return nlohmann::json::parse(r->body, nullptr, false);
}

/// GET `path` as JSON; for an answer other than 200 {"http_error": status, "body": ...} (0: no
/// answer), an object, so that a caller's value() reads its defaults and its assertions fail.
inline nlohmann::json get_json(httplib::Client& c, const httplib::Headers& headers,
                               const std::string& path) {
  auto r = c.Get(path, headers);
  if (r && r->status == 200) return body_of(r);
  return nlohmann::json{{"http_error", r ? r->status : 0}, {"body", r ? r->body : ""}};
}

/// Polls GET /api/plans/{id} until the plan's status is none of `while_in` (by default: until it
/// leaves queued/running). Returns the last plan document seen.
inline nlohmann::json wait_plan(httplib::Client& c, const httplib::Headers& headers,
                                const std::string& id,
                                const std::vector<std::string>& while_in = {"queued", "running"}) {
  return poll_until([&] { return get_json(c, headers, "/api/plans/" + id); },
                    [&](const nlohmann::json& p) {
                      if (p.contains("http_error"))
                        return true;  // refused or gone: nothing to wait for
                      const std::string status = p.value("status", "");
                      for (const std::string& s : while_in) {
                        if (status == s) return false;
                      }
                      return true;
                    },
                    "plan " + id + " to leave its state");
}

/// POST /api/plans `request`, then waits for the plan (wait_plan). Returns the plan's id ("" when
/// the submission was refused) and the last document seen: the plan, or the refusal's answer.
inline std::pair<std::string, nlohmann::json> plan_and_wait(httplib::Client& c,
                                                            const httplib::Headers& headers,
                                                            const std::string& request) {
  auto r = c.Post("/api/plans", headers, request, "application/json");
  if (!r || r->status != 202) return {"", r ? body_of(r) : nlohmann::json()};
  const std::string id = body_of(r).value("id", "");
  return {id, wait_plan(c, headers, id)};
}

/// Polls GET /api/runs/{id} until the run's outcome is no longer "running" (each answer is
/// expected to be 200). Returns the last run document seen.
inline nlohmann::json wait_run_end(httplib::Client& c, const httplib::Headers& headers,
                                   const std::string& id) {
  return poll_until(
      [&] {
        auto r = c.Get("/api/runs/" + id, headers);
        EXPECT_TRUE(r && r->status == 200)
            << "/api/runs/" << id << ": " << (r ? r->body : "no answer");
        return r && r->status == 200 ? body_of(r) : nlohmann::json();
      },
      [](const nlohmann::json& run) { return run.value("outcome", "running") != "running"; },
      "run " + id + " to end");
}

/// Polls GET /api/runs/{id} until the run has stored at least `n` samples or has ended. Returns
/// the last run document seen.
inline nlohmann::json wait_run_samples(httplib::Client& c, const httplib::Headers& headers,
                                       const std::string& id, int n) {
  return poll_until([&] { return get_json(c, headers, "/api/runs/" + id); },
                    [&](const nlohmann::json& run) {
                      return run.contains("http_error") || run.value("samples", 0) >= n ||
                             run.value("outcome", "running") != "running";
                    },
                    "run " + id + " to store " + std::to_string(n) + " samples");
}

/// Polls GET /api/status until the robot's mode is `mode`. Returns the last status seen.
inline nlohmann::json wait_robot_mode(httplib::Client& c, const httplib::Headers& headers,
                                      const std::string& mode) {
  return poll_until([&] { return get_json(c, headers, "/api/status"); },
                    [&](const nlohmann::json& st) {
                      return st.contains("robot") && st["robot"].value("mode", "") == mode;
                    },
                    "the robot to be " + mode, std::chrono::seconds(20),
                    std::chrono::milliseconds(50));
}

/// The index of column `name` in a GET /api/runs/{id}/samples document.
inline std::size_t column_index(const nlohmann::json& samples, const std::string& name) {
  for (std::size_t i = 0; i < samples["columns"].size(); ++i) {
    if (samples["columns"][i] == name) return i;
  }
  ADD_FAILURE() << "no column " << name;
  return 0;
}

}  // namespace armop::test
