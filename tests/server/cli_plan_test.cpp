// armop plan at the level the operator touches it: flags, exit codes, the CSV contract.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stop_token>
#include <tuple>
#include <utility>
#include <vector>

#include "armop/model/dynamics.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/trajectory.hpp"
#include "armop/server/planning.hpp"
#include "cli_runner.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using test::run_armop;

const std::string kScene = "--scene " + test::source_path("scenes/powercube-2dof/scene.yaml");

std::string scenario1_path() { return test::source_path("scenes/powercube-2dof/scenario1.svg"); }

TEST(CliPlan, PointToPointWritesTheContractCsvAndASummary) {
  const fs::path dir = test::scratch_dir("plan_p2p");
  const std::string out = (dir / "traj.csv").string();
  const auto r = run_armop(
      "plan " + kScene + " --from 0.6,0.2 --to 0.0,1.0636 --duration 10 --out " + out, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("Planned 10.00 s, bound "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Min |det J|"), std::string::npos);
  const std::string csv = test::slurp(out);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "t,q1,q2,qd1,qd2,qdd1,qdd2,u1_ff,u2_ff,x_ee,y_ee");
  const Trajectory t = parse_trajectory_csv(csv, out);
  EXPECT_EQ(t.samples.size(), 501u);
  EXPECT_NEAR(t.dt, 0.02, 1e-9);
  const RobotParams p;
  EXPECT_LT((end_effector(p, t.samples.front().q) - Vec2(0.6, 0.2)).norm(), 1e-9);
  EXPECT_LT((end_effector(p, t.samples.back().q) - Vec2(0.0, 1.0636)).norm(), 1e-6);
  EXPECT_LT(t.samples.back().qd.norm(), 1e-12);
}

// Independent evaluation of eq. 12 from the CSV columns, with the paper's printed M, k, h.
TEST(CliPlan, FeedForwardColumnsEqualAnIndependentEvaluationOfEquation12) {
  const fs::path dir = test::scratch_dir("plan_ff");
  const std::string out = (dir / "traj.csv").string();
  ASSERT_EQ(
      run_armop("plan " + kScene + " --from 0.5,0.1 --to -0.2,0.8 --out " + out, dir).exit_code, 0);
  const Trajectory t = load_trajectory_csv(out);
  const RobotParams p;
  const double l1 = p.l1, l2 = p.l2, m1 = p.m1, m2 = p.m2, g = p.g, RK = 160 * 0.07;
  auto fr = [](double v) {
    return 1.5 * v + 2.0 * std::tanh(40 * v) +
           std::exp(-(v / 0.05) * (v / 0.05)) * std::tanh(120 * v);
  };
  for (const TrajectorySample& s : t.samples) {
    const double a = s.q[0], b = s.q[1], ad = s.qd[0], bd = s.qd[1];
    const double M11 = p.J1 + p.J2 + 0.25 * (l1 * l1 * m1 + l2 * l2 * m2) + l1 * l1 * m2 +
                       l1 * l2 * m2 * std::cos(b);
    const double M12 = p.J2 + 0.5 * l2 * m2 * (0.5 * l2 + l1 * std::cos(b));
    const double M22 = p.J2 + 0.25 * l2 * l2 * m2;
    const double k1 =
        -0.5 * bd * bd * l1 * l2 * m2 * std::sin(b) - ad * bd * l1 * l2 * m2 * std::sin(b);
    const double k2 = 0.5 * ad * ad * l1 * l2 * m2 * std::sin(b);
    const double h1 = 0.5 * l1 * m1 * g * std::sin(a) +
                      m2 * g * std::sin(a + b) * (0.5 * l2 + l1 * std::cos(b)) -
                      l1 * m2 * g * std::cos(a + b) * std::sin(b) - fr(ad);
    const double h2 = 0.5 * l2 * m2 * g * std::sin(a + b) - fr(bd);
    const double u1 = (M11 * s.qdd[0] + M12 * s.qdd[1] + k1 - h1) / RK;
    const double u2 = (M12 * s.qdd[0] + M22 * s.qdd[1] + k2 - h2) / RK;
    ASSERT_NEAR(s.u_ff[0], u1, 1e-9) << s.t;
    ASSERT_NEAR(s.u_ff[1], u2, 1e-9) << s.t;
  }
}

TEST(CliPlan, FailuresExitWithOneLineAndWriteNoFile) {
  const fs::path dir = test::scratch_dir("plan_fail");
  const std::string out = (dir / "traj.csv").string();
  const auto unreachable =
      run_armop("plan " + kScene + " --from 0.6,0.2 --to 0,1.5 --out " + out, dir);
  EXPECT_EQ(unreachable.exit_code, 1);
  EXPECT_NE(unreachable.err.find("(0.0, 1500.0) mm is unreachable"), std::string::npos)
      << unreachable.err;
  EXPECT_EQ(std::count(unreachable.err.begin(), unreachable.err.end(), '\n'), 1);
  EXPECT_FALSE(fs::exists(out));

  const auto missing_svg =
      run_armop("plan " + kScene + " --svg /nonexistent.svg --out " + out, dir);
  EXPECT_EQ(missing_svg.exit_code, 1);
  EXPECT_NE(missing_svg.err.find("/nonexistent.svg"), std::string::npos);

  const auto bad_scene =
      run_armop("plan --scene /nonexistent.yaml --from 0.6,0.2 --to 0,1 --out " + out, dir);
  EXPECT_EQ(bad_scene.exit_code, 1);
  EXPECT_NE(bad_scene.err.find("/nonexistent.yaml"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
}

TEST(CliPlan, BadUsageExitsWithTwo) {
  const fs::path dir = test::scratch_dir("plan_usage");
  const std::string out = " --out " + (dir / "t.csv").string();
  EXPECT_EQ(run_armop("plan " + kScene + " --from 0.6,0.2" + out, dir).exit_code, 2);
  EXPECT_EQ(run_armop("plan " + kScene + " --from '0.6;0.2' --to 0,1" + out, dir).exit_code, 2);
  EXPECT_EQ(
      run_armop("plan " + kScene + " --from 0.6,0.2 --to 0,1 --elbow left" + out, dir).exit_code,
      2);
  EXPECT_EQ(
      run_armop("plan " + kScene + " --from 0.6,0.2 --to 0,1 --frobnicate" + out, dir).exit_code,
      2);
  EXPECT_EQ(run_armop("plan " + kScene + " --from 0.6,0.2 --to 0,1", dir).exit_code,
            2);  // no --out
  EXPECT_EQ(
      run_armop("plan " + kScene + " --svg a.svg --from 0.6,0.2 --to 0,1" + out, dir).exit_code, 2);
  EXPECT_EQ(
      run_armop("plan " + kScene + " --from 0.6,0.2 --to 0,1 --points 7" + out, dir).exit_code, 2);
  const auto r = run_armop("plan " + kScene + " --from 0.6,0.2 --to 0,1 --points 7" + out, dir);
  EXPECT_NE(r.err.find("armop plan: --points: applies to drawn paths only"), std::string::npos)
      << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1);
  const auto both = run_armop(
      "plan " + kScene + " --duration 20 --time-scale 2 --from 0.6,0.2 --to 0,1" + out, dir);
  EXPECT_EQ(both.exit_code, 2);
  EXPECT_NE(both.err.find("--duration: "), std::string::npos) << both.err;
  EXPECT_FALSE(fs::exists(dir / "t.csv"));
}

// The library's typed errors reach the operator as the flag they concern and the exit code of
// their kind: a request that contradicts itself is bad usage (2), a plan that cannot be made a
// failure (1), whichever flag it concerns.
TEST(CliPlan, LibraryErrorsNameTheFlagAndKeepTheirExitCode) {
  const fs::path dir = test::scratch_dir("plan_fields");
  const std::string out = " --out " + (dir / "t.csv").string();
  struct Case {
    std::string args;
    int exit_code;
    std::string prefix;
  };
  const Case cases[] = {
      {"--from 0.6,0.2 --to 0,1 --duration 0.1", 1, "armop plan: --duration: "},
      {"--from 0.6,0.2 --to 0,1 --dt 5", 1, "armop plan: --dt: "},
      {"--from 3,0.2 --to 0,1", 1, "armop plan: --from: start "},
      {"--from 0.6,0.2 --to 0,3", 1, "armop plan: --to: goal "},
      {"--from 0.6,0.2 --to 0,1 --path-id p", 2, "armop plan: --path-id: "},
      {"--svg " + scenario1_path() + " --path-id nothing", 1, "armop plan: --path-id: "},
      {"--svg " + scenario1_path() + " --path-id scenario1 --svg-origin 5,5", 1,
       "armop plan: --svg: "},
  };
  for (const Case& c : cases) {
    const auto r = run_armop("plan " + kScene + " " + c.args + out, dir);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.args << "\n" << r.err;
    EXPECT_EQ(r.err.rfind(c.prefix, 0), 0u) << c.args << "\n" << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(dir / "t.csv")) << c.args;
  }
}

// The request's own check, as a library call: kind InvalidRequest, the field in its own words.
TEST(CliPlan, RequestErrorsCarryKindAndField) {
  auto field_of = [](const PlanRequest& req) {
    try {
      validate_plan_request(req);
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest) << e.what();
      EXPECT_EQ(std::string(e.what()).find("--"), std::string::npos) << e.what();
      return e.field();
    }
    return std::string("<none>");
  };
  PlanRequest neither;
  EXPECT_EQ(field_of(neither), "svg");
  PlanRequest half;
  half.from = Vec2(0.6, 0.2);
  EXPECT_EQ(field_of(half), "to");
  PlanRequest p2p = half;
  p2p.to = Vec2(0, 1);
  EXPECT_EQ(field_of(p2p), "<none>");
  p2p.svg_scale = 1e-3;
  EXPECT_EQ(field_of(p2p), "svg_scale");
  PlanRequest drawn;
  drawn.svg = "<svg/>";
  drawn.duration = 10.0;
  drawn.time_scale = 2.0;
  EXPECT_EQ(field_of(drawn), "duration");
}

// Choosing the element by its position: what the operator server does for candidates that have
// neither id nor label ("#2").
TEST(CliPlan, PathIndexSelectsTheElementInDocumentOrderAndRefusesZeroAndTooLarge) {
  const Scene scene = load_scene(test::source_path("scenes/powercube-2dof/scene.yaml"));
  PlanRequest req;
  // User units are world millimetres (y down), as in the scenario drawing.
  req.svg =
      "<svg xmlns='http://www.w3.org/2000/svg' width='1000mm' height='1000mm' "
      "viewBox='0 -1000 1000 1000'><path id='first' d='M 400,-500 h 50'/>"
      "<path d='M 300,-600 h 50'/><line x1='500' y1='-400' x2='550' y2='-450'/></svg>";
  req.svg_name = "three.svg";
  const RobotParams& p = scene.robot;
  const auto ends = [&](const planner::PlannedTrajectory& planned) {
    return std::pair{end_effector(p, planned.trajectory.samples.front().q),
                     end_effector(p, planned.trajectory.samples.back().q)};
  };
  req.path_index = 2;
  auto [start, end] = ends(plan(scene, req));
  EXPECT_LT((start - Vec2(0.30, 0.60)).norm(), 1e-9);
  EXPECT_LT((end - Vec2(0.35, 0.60)).norm(), 1e-9);
  req.path_index = 3;
  std::tie(start, end) = ends(plan(scene, req));
  EXPECT_LT((start - Vec2(0.50, 0.40)).norm(), 1e-9);
  EXPECT_LT((end - Vec2(0.55, 0.45)).norm(), 1e-9);
  // Position 1 is the element path_id "first" names.
  req.path_index = 1;
  const auto by_index = plan(scene, req);
  PlanRequest by_id = req;
  by_id.path_index.reset();
  by_id.path_id = "first";
  EXPECT_EQ(by_index.trajectory.samples.back().q, plan(scene, by_id).trajectory.samples.back().q);

  req.path_index = 4;
  try {
    (void)plan(scene, req);
    ADD_FAILURE() << "path_index 4 of 3 was accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest);
    EXPECT_EQ(e.field(), "path_index");
    EXPECT_EQ(std::string(e.what()).rfind("three.svg: ", 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find("has 3 paths"), std::string::npos) << e.what();
  }
  const auto field_of = [&](const PlanRequest& r) {
    try {
      (void)plan(scene, r);
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest) << e.what();
      return e.field();
    }
    return std::string("<none>");
  };
  req.path_index = 0;
  EXPECT_EQ(field_of(req), "path_index");
  PlanRequest both = by_id;
  both.path_index = 1;
  EXPECT_EQ(field_of(both), "path_index");
  PlanRequest p2p;
  p2p.from = Vec2(0.6, 0.2);
  p2p.to = Vec2(0, 1);
  p2p.path_index = 1;
  EXPECT_EQ(field_of(p2p), "path_index");
}

// plan() hands the request's progress object to the planner: the job's reports end at 1, and its
// cancel token stops the plan.
TEST(CliPlan, PlanPassesProgressAndCancellationThrough) {
  const Scene scene = load_scene(test::source_path("scenes/powercube-2dof/scene.yaml"));
  std::vector<double> fractions;
  planner::PlanProgress progress;
  progress.report = [&](double f, std::string_view) { fractions.push_back(f); };
  PlanRequest req;
  req.from = Vec2(0.6, 0.2);
  req.to = Vec2(0.0, 1.0636);
  req.progress = &progress;
  (void)plan(scene, req);
  ASSERT_FALSE(fractions.empty());
  EXPECT_EQ(fractions.front(), 0.0);
  EXPECT_EQ(fractions.back(), 1.0);

  std::stop_source stop;
  stop.request_stop();
  progress.cancel = stop.get_token();
  req = PlanRequest{};
  req.svg = test::slurp(scenario1_path());
  req.path_id = "scenario1";
  req.progress = &progress;
  try {
    (void)plan(scene, req);
    ADD_FAILURE() << "a cancelled plan was made";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Cancelled) << e.what();
  }
}

const std::string kScenario1 = test::source_path("scenes/powercube-2dof/scenario1.svg");

TEST(CliPlan, DrawnPathFromTheScenarioDrawingLandsWhereItWasDrawn) {
  const fs::path dir = test::scratch_dir("plan_svg");
  const std::string out = (dir / "traj.csv").string();
  const auto r = run_armop(
      "plan " + kScene + " --svg " + kScenario1 + " --path-id scenario1 --out " + out, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("max deviation"), std::string::npos) << r.out;
  const Trajectory t = load_trajectory_csv(out);
  const RobotParams p;
  // The drawing starts at user (650, -250) and ends at (-300, -600): world mm (650, 250), (-300,
  // 600).
  EXPECT_LT((end_effector(p, t.samples.front().q) - Vec2(0.65, 0.25)).norm(), 1e-9);
  EXPECT_LT((end_effector(p, t.samples.back().q) - Vec2(-0.30, 0.60)).norm(), 1e-9);
  // The label selects the same path as the id.
  ASSERT_EQ(
      run_armop("plan " + kScene + " --svg " + kScenario1 + " --path-id 'scenario 1' --out " + out,
                dir)
          .exit_code,
      0);
}

TEST(CliPlan, SvgOriginAndScaleOverrideTheMapping) {
  const fs::path dir = test::scratch_dir("plan_svg_mapping");
  const std::string out = (dir / "traj.csv").string();
  // Same drawing shifted by (20, 30) mm and shrunk to 0.95 mm per user unit.
  const auto r =
      run_armop("plan " + kScene + " --svg " + kScenario1 +
                    " --path-id scenario1 --svg-origin 0.02,0.03 --svg-scale 0.00095 --out " + out,
                dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Trajectory t = load_trajectory_csv(out);
  const RobotParams p;
  EXPECT_LT((end_effector(p, t.samples.front().q) - Vec2(0.02 + 0.6175, 0.03 + 0.2375)).norm(),
            1e-9);
}

TEST(CliPlan, SeveralCandidatePathsWithoutAnIdIsAnErrorListingThem) {
  const fs::path dir = test::scratch_dir("plan_svg_candidates");
  const std::string out = (dir / "traj.csv").string();
  const auto r = run_armop("plan " + kScene + " --svg " + kScenario1 + " --out " + out, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("scenario1"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("obstacle"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CliPlan, MalformedSvgIsAClearErrorAndWritesNothing) {
  const fs::path dir = test::scratch_dir("plan_svg_bad");
  const std::string out = (dir / "traj.csv").string();
  std::ofstream(dir / "bad.svg")
      << "<svg xmlns='http://www.w3.org/2000/svg'><path d='M 0 0 L 10'/>";
  const auto r =
      run_armop("plan " + kScene + " --svg " + (dir / "bad.svg").string() + " --out " + out, dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("bad.svg"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CliPlan, HelpWorksForTheProgramAndTheCommand) {
  const fs::path dir = test::scratch_dir("plan_help");
  const auto top = run_armop("--help", dir);
  EXPECT_EQ(top.exit_code, 0);
  EXPECT_NE(top.out.find("plan"), std::string::npos);
  const auto sub = run_armop("plan --help", dir);
  EXPECT_EQ(sub.exit_code, 0);
  for (const char* flag : {"--svg", "--path-id", "--elbow", "--points", "--svg-origin",
                           "--svg-scale", "--from", "--to", "--duration", "--out"}) {
    EXPECT_NE(sub.out.find(flag), std::string::npos) << flag;
  }
  EXPECT_EQ(run_armop("", dir).exit_code, 2);  // a subcommand is required
}


// Issue 9 at the level the operator touches it: a cornered drawing from scenes/ planned near its
// own time-optimal bound, both as printed and as an independent reading of the CSV.
const std::string kFiveStrokes = test::source_path("scenes/powercube-2dof/corners-five-strokes.svg");

// "Planned 3.82 s, bound 3.66 s, 1.04×" -> {3.82, 3.66, 1.04}.
std::tuple<double, double, double> printed_timing(const std::string& out) {
  double duration = 0.0, bound = 0.0, ratio = 0.0;
  const std::size_t at = out.find("Planned ");
  if (at != std::string::npos) {
    std::sscanf(out.c_str() + at, "Planned %lf s, bound %lf s, %lf", &duration, &bound, &ratio);
  }
  return {duration, bound, ratio};
}

TEST(CliPlan, CorneredDrawingPrintsItsBoundRatioAndActiveLimitsAndKeepsTheHeadroom) {
  const fs::path dir = test::scratch_dir("plan_corners");
  const std::string out = (dir / "traj.csv").string();
  const auto r = run_armop("plan " + kScene + " --svg " + kFiveStrokes + " --out " + out, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto [duration, bound, ratio] = printed_timing(r.out);
  ASSERT_GT(bound, 0.0) << r.out;
  EXPECT_NEAR(ratio, duration / bound, 0.01) << r.out;
  EXPECT_LE(ratio, 1.15) << r.out;
  EXPECT_NE(r.out.find("Limits active: "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("both ways (worst: "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("near-optimal"), std::string::npos) << r.out;
  // The CSV as the controller gets it: within the limits, at rest at both ends, the feed-forward
  // current within 0.8 of the motor's limit.
  const Trajectory t = load_trajectory_csv(out);
  const RobotParams p;
  EXPECT_NEAR(t.duration(), duration, 0.02);
  for (const TrajectorySample& s : t.samples) {
    ASSERT_LE(s.qd.cwiseAbs().cwiseQuotient(p.qd_max).maxCoeff(), 1.0 + 1e-6) << s.t;
    ASSERT_LE(s.qdd.cwiseAbs().cwiseQuotient(p.qdd_max).maxCoeff(), 1.0 + 1e-6) << s.t;
    ASSERT_LE(s.u_ff.cwiseAbs().cwiseQuotient(0.8 * p.u_max).maxCoeff(), 1.0 + 1e-3) << s.t;
  }
  EXPECT_LT(t.samples.front().qd.norm() + t.samples.back().qd.norm(), 1e-9);
  // The old planner needed 10.58 s for this drawing (2.9x its bound).
  EXPECT_LT(duration, 5.0);
}

TEST(CliPlan, TimeScaleAndDurationSlowTheNearOptimalTimingDown) {
  const fs::path dir = test::scratch_dir("plan_corners_slow");
  const std::string out = (dir / "traj.csv").string();
  const auto fast = run_armop("plan " + kScene + " --svg " + kFiveStrokes + " --out " + out, dir);
  ASSERT_EQ(fast.exit_code, 0) << fast.err;
  const double optimal = std::get<0>(printed_timing(fast.out));
  const auto scaled =
      run_armop("plan " + kScene + " --svg " + kFiveStrokes + " --time-scale 2 --out " + out, dir);
  ASSERT_EQ(scaled.exit_code, 0) << scaled.err;
  EXPECT_NEAR(std::get<0>(printed_timing(scaled.out)), 2.0 * optimal, 0.021);  // printed to 0.01 s
  EXPECT_NE(scaled.out.find("No limit is reached"), std::string::npos) << scaled.out;
  // A duration between the optimum and the waypoint spline's minimum is met by slowing the
  // near-optimal timing down; one below the optimum names it.
  const auto between = run_armop(
      "plan " + kScene + " --svg " + kFiveStrokes + " --duration 6 --out " + out, dir);
  ASSERT_EQ(between.exit_code, 0) << between.err;
  EXPECT_NE(between.out.find("Planned 6.00 s"), std::string::npos) << between.out;
  EXPECT_NE(between.out.find("near-optimal"), std::string::npos) << between.out;
  EXPECT_NEAR(load_trajectory_csv(out).duration(), 6.0, 1e-9);
  const auto too_short = run_armop(
      "plan " + kScene + " --svg " + kFiveStrokes + " --duration 1 --out " + out, dir);
  EXPECT_EQ(too_short.exit_code, 1);
  EXPECT_NE(too_short.err.find("at least the minimum feasible duration"), std::string::npos)
      << too_short.err;
}

TEST(CliPlan, SceneCurrentHeadroomLimitsTheFeedForwardAndIsChecked) {
  const fs::path dir = test::scratch_dir("plan_headroom");
  const std::string out = (dir / "traj.csv").string();
  const std::string base = test::source_path("scenes/powercube-2dof/scene.yaml");
  std::ofstream(dir / "tight.yaml") << "extends: " << base
                                    << "\nplanning:\n  current_headroom: 0.6\n";
  const auto r = run_armop("plan --scene " + (dir / "tight.yaml").string() + " --svg " +
                               kFiveStrokes + " --out " + out,
                           dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("(headroom 0.60)"), std::string::npos) << r.out;
  const RobotParams p;
  double worst = 0.0;
  for (const TrajectorySample& s : load_trajectory_csv(out).samples) {
    worst = std::max(worst, s.u_ff.cwiseAbs().cwiseQuotient(p.u_max).maxCoeff());
  }
  EXPECT_LE(worst, 0.6 + 1e-3);
  EXPECT_GT(worst, 0.55);  // the current is what sets the pace now
  std::ofstream(dir / "bad.yaml") << "extends: " << base
                                  << "\nplanning:\n  current_headroom: 1.5\n";
  const auto bad = run_armop("plan --scene " + (dir / "bad.yaml").string() + " --svg " +
                                 kFiveStrokes + " --out " + out + ".bad",
                             dir);
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.err.find("current_headroom"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(out + ".bad"));
}

// The corner tips of a zig-zag are within the tolerance of the executed path (two-sided), which a
// one-sided check let the old planner cut by 2.8 mm.
TEST(CliPlan, ZigZagCornerTipsStayWithinTheTolerance) {
  const fs::path dir = test::scratch_dir("plan_zigzag");
  const std::string out = (dir / "traj.csv").string();
  const auto r = run_armop("plan " + kScene + " --svg " +
                               test::source_path("scenes/powercube-2dof/corners-zigzag.svg") +
                               " --out " + out,
                           dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Trajectory t = load_trajectory_csv(out);
  const RobotParams p;
  // Corner tips of the drawing (world mm: start (200, 400), strokes of (46.83, +-17.51)).
  for (int k = 1; k < 8; ++k) {
    const Vec2 tip(0.2 + k * 0.04683, 0.4 + (k % 2 == 1 ? 0.01751 : 0.0));
    double nearest = 1e9;
    // The CSV is sampled every 20 ms; densify between samples with the rows' own velocities
    // (cubic Hermite), which is exact enough at these speeds for a 1 mm check.
    for (std::size_t i = 0; i + 1 < t.samples.size(); ++i) {
      const TrajectorySample& a = t.samples[i];
      const TrajectorySample& b = t.samples[i + 1];
      const double h = b.t - a.t;
      for (int j = 0; j <= 40; ++j) {
        const double f = j / 40.0;
        const double h00 = 2 * f * f * f - 3 * f * f + 1, h10 = f * f * f - 2 * f * f + f;
        const double h01 = -2 * f * f * f + 3 * f * f, h11 = f * f * f - f * f;
        const Vec2 q = h00 * a.q + h10 * h * a.qd + h01 * b.q + h11 * h * b.qd;
        nearest = std::min(nearest, (end_effector(p, q) - tip).norm());
      }
    }
    EXPECT_LE(nearest, 1.05e-3) << "corner " << k;
  }
}

}  // namespace
}  // namespace armop
