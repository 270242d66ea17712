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

/// POST /api/plans `request`, then polls the plan until it leaves queued/running (the bound of
/// two minutes only keeps a broken server from hanging a test). Returns the plan's id ("" when
/// the submission was refused) and the last document seen: the plan, or the refusal's answer.
inline std::pair<std::string, nlohmann::json> plan_and_wait(httplib::Client& c,
                                                            const httplib::Headers& headers,
                                                            const std::string& request) {
  auto r = c.Post("/api/plans", headers, request, "application/json");
  if (!r || r->status != 202) return {"", r ? body_of(r) : nlohmann::json()};
  const std::string id = body_of(r).value("id", "");
  nlohmann::json plan;
  for (int i = 0; i < 1200; ++i) {
    auto g = c.Get("/api/plans/" + id, headers);
    if (!g || g->status != 200) break;
    plan = body_of(g);
    const std::string status = plan.value("status", "");
    if (status != "queued" && status != "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return {id, plan};
}

/// Polls GET /api/runs/{id} until the run's outcome is no longer "running" (each answer is
/// expected to be 200; the bound of two minutes only keeps a broken server from hanging a test).
/// Returns the last run document seen.
inline nlohmann::json wait_run_end(httplib::Client& c, const httplib::Headers& headers,
                                   const std::string& id) {
  nlohmann::json run;
  for (int i = 0; i < 1200; ++i) {
    auto r = c.Get("/api/runs/" + id, headers);
    EXPECT_TRUE(r && r->status == 200) << "/api/runs/" << id << ": " << (r ? r->body : "no answer");
    run = r && r->status == 200 ? body_of(r) : nlohmann::json();
    if (run.value("outcome", "running") != "running") return run;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ADD_FAILURE() << "run " << id << " did not end: " << run.dump();
  return run;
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
