// The HTTP edge without a server: JSON request bodies into the services' typed requests (the
// request's shape is checked here, naming the field), and typed results into the API's
// documents (checked against the run-log CSV they mirror and against the request they came from).
#include <gtest/gtest.h>

#include <sstream>

#include "armop/model/error.hpp"
#include "documents.hpp"
#include "requests.hpp"

namespace armop {
namespace {

using nlohmann::json;

std::string field_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest) << e.what();
    return e.field();
  }
  ADD_FAILURE() << "not refused";
  return "";
}

TEST(ApiRequests, APlanBodyBecomesTheTypedRequestAndKeepsItsDocument) {
  const json body = {{"from", {0.6, 0.2}}, {"to", {0.0, 1.0}},  {"duration", 3},
                     {"elbow", "down"},    {"tolerance_mm", 2}, {"time_scale", 1.5}};
  const PlanSubmission s = http::plan_submission(body);
  ASSERT_TRUE(s.request.from && s.request.to && s.request.duration && s.request.elbow);
  EXPECT_EQ(*s.request.from, Vec2(0.6, 0.2));
  EXPECT_EQ(*s.request.to, Vec2(0.0, 1.0));
  EXPECT_EQ(*s.request.duration, 3.0);
  EXPECT_EQ(*s.request.elbow, Elbow::Down);
  EXPECT_DOUBLE_EQ(*s.request.tolerance, 2e-3);  // millimetres in, metres typed
  EXPECT_EQ(s.request.time_scale, 1.5);
  EXPECT_TRUE(s.path_id.empty());
  // Round trip: the stored document is the body as sent.
  EXPECT_EQ(json::parse(s.document), body);
}

TEST(ApiRequests, AnAutoObjectIsTheSameRequestAsItsKeysBesideAutoTrue) {
  const PlanSubmission nested = http::plan_submission(
      {{"auto", {{"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"planner", "prm"}, {"seed", 7}}}});
  const PlanSubmission flat = http::plan_submission(
      {{"auto", true}, {"from", {0.6, 0.5}}, {"to", {-0.2, 0.7}}, {"planner", "prm"}, {"seed", 7}});
  for (const PlanSubmission* s : {&nested, &flat}) {
    EXPECT_TRUE(s->request.auto_plan);
    EXPECT_EQ(s->request.planner, "prm");
    ASSERT_TRUE(s->request.seed);
    EXPECT_EQ(*s->request.seed, 7u);
    EXPECT_EQ(*s->request.from, Vec2(0.6, 0.5));
  }
}

TEST(ApiRequests, AMalformedPlanBodyIsRefusedNamingTheField) {
  EXPECT_EQ(field_of([] { http::plan_submission({{"speed", 2}}); }), "speed");
  EXPECT_EQ(field_of([] { http::plan_submission({{"from", {0.1}}}); }), "from");
  EXPECT_EQ(field_of([] { http::plan_submission({{"duration", "3"}}); }), "duration");
  EXPECT_EQ(field_of([] { http::plan_submission({{"duration", -1}}); }), "duration");
  EXPECT_EQ(field_of([] { http::plan_submission({{"seed", -1}}); }), "seed");
  EXPECT_EQ(field_of([] { http::plan_submission({{"candidate", "#1"}}); }), "candidate");
  EXPECT_EQ(field_of([] { http::plan_submission({{"auto", {{"goal", 1}}}}); }), "auto.goal");
  EXPECT_EQ(field_of([] { http::plan_submission(json::array()); }), "");
}

TEST(ApiRequests, ARunBodyBecomesTheTypedRequestOrIsRefusedNamingTheField) {
  const RunSubmission r = http::run_submission({{"plan_id", "plan_0123456789ab"},
                                                {"controller", "mpc"},
                                                {"prediction", "frozen"},
                                                {"feedback", "vision"},
                                                {"dt", 0.04},
                                                {"horizon", 8}});
  EXPECT_EQ(r.plan_id, "plan_0123456789ab");
  EXPECT_EQ(r.choice.controller, "mpc");
  EXPECT_EQ(r.choice.prediction, control::Prediction::Frozen);
  EXPECT_EQ(r.choice.feedback, "vision");
  EXPECT_EQ(r.choice.dt, 0.04);
  EXPECT_EQ(r.choice.horizon, 8);
  EXPECT_EQ(http::run_submission({{"plan_id", "p"}}).choice.feedback, "encoder");
  EXPECT_EQ(field_of([] { http::run_submission(json::object()); }), "plan_id");
  EXPECT_EQ(field_of([] { http::run_submission({{"plan_id", 12}}); }), "plan_id");
  EXPECT_EQ(field_of([] { http::run_submission({{"plan_id", "p"}, {"speed", 2}}); }), "speed");
  EXPECT_EQ(field_of([] { http::run_submission({{"plan_id", "p"}, {"horizon", 0}}); }), "horizon");
  // The values of controller and feedback are the run's to check, as for armop run.
  EXPECT_EQ(http::run_submission({{"plan_id", "p"}, {"feedback", "x"}}).choice.feedback, "x");
  EXPECT_EQ(field_of([] {
              http::run_submission({{"plan_id", "p"}, {"feedback", 1}});
            }),
            "feedback");
}

TEST(ApiDocuments, SampleRowsHaveTheRunLogCsvColumnsInItsOrder) {
  control::RunLogRow row;
  row.t = 0.5;
  row.k = 25;
  row.e_ee = 1e-3;
  const std::vector<control::RunLogRow> rows{row, row};
  const json doc = http::samples_document("run_0123456789ab", 25, rows);
  std::vector<std::string> header;
  std::istringstream in(control::run_log_csv_header());
  for (std::string c; std::getline(in, c, ',');) header.push_back(c);
  ASSERT_EQ(doc["columns"].size(), header.size());
  for (std::size_t i = 0; i < header.size(); ++i) EXPECT_EQ(doc["columns"][i], header[i]);
  ASSERT_EQ(doc["rows"].size(), 2u);
  EXPECT_EQ(doc["rows"][0].size(), header.size());
  EXPECT_EQ(doc["rows"][0][0], 0.5);
  EXPECT_EQ(doc["rows"][0][23], 25);  // column k
  EXPECT_EQ(doc["from"], 25);
}

TEST(ApiDocuments, StoredSettingsReadBackWhatWasWritten) {
  http::RunSettings s;
  s.controller = "mpc (time_varying prediction, N=5)";
  s.kind = "mpc";
  s.dt = 0.02;
  s.feedback = "fused";
  s.horizon = 5;
  const std::string text = http::run_settings(s);
  const http::StoredRunSettings back = http::read_run_settings(text);
  ASSERT_TRUE(back.dt);
  EXPECT_EQ(*back.dt, 0.02);
  EXPECT_EQ(back.controller, s.controller);
  const json j = json::parse(text);
  EXPECT_EQ(j["feedback"], "fused");
  EXPECT_EQ(j["horizon"], 5);
  EXPECT_FALSE(j.contains("prediction"));  // only what was chosen
  EXPECT_FALSE(j.contains("warnings"));
  EXPECT_FALSE(http::read_run_settings("not json").dt);
}

TEST(ApiDocuments, TheStatusDocumentSharesTheCycleAndNamesTheRunPhase) {
  StatusReport s;
  s.backend_kind = "sim";
  s.mode = RobotMode::Running;
  s.run = StatusReport::Run{};
  s.run->k = 50;
  s.run->samples = 200;
  s.run->dt = 0.02;
  s.run->approach = true;
  s.cycle = {0.003, 0.001, 0.004, 0.0, "run"};
  const json d = http::status_document(s);
  EXPECT_EQ(d["server"]["backend"], "simulated");
  EXPECT_EQ(d["robot"]["mode"], "running");
  EXPECT_EQ(d["run"]["phase"], "approach");
  EXPECT_DOUBLE_EQ(d["run"]["progress"].get<double>(), 0.25);
  EXPECT_DOUBLE_EQ(d["run"]["elapsed"].get<double>(), 1.0);
  const json& c = d["loop"]["cycle"];
  EXPECT_DOUBLE_EQ(c["total"].get<double>(), 0.008);
  double shares = 0;
  for (const auto& [k, v] : c["shares"].items()) shares += v.get<double>();
  EXPECT_NEAR(shares, 1.0, 1e-12);  // the parts make up the whole
  EXPECT_EQ(c["camera_source"], "run");
  EXPECT_TRUE(d["loop"]["watchdog"].is_null());
}

}  // namespace
}  // namespace armop
