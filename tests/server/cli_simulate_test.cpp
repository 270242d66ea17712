// armop simulate at the level the operator touches it: flags, the log contract, the QP dump.
#include <gtest/gtest.h>

#include <sstream>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_runner.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using test::run_armop;

const std::string kScene = "--scene " + test::source_path("scenes/powercube-2dof/scene.yaml");

std::string plan_scenario2(const fs::path& dir) {
  const std::string traj = (dir / "s2.csv").string();
  const auto r = run_armop(
      "plan " + kScene + " --from 0.6,0.2 --to 0.0,1.0636 --duration 10 --out " + traj, dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return traj;
}

double max_e_ee(const std::string& log_csv) {
  std::ifstream in(log_csv);
  std::string line;
  std::getline(in, line);
  double worst = 0.0;
  while (std::getline(in, line)) {
    std::size_t pos = 0;
    for (int c = 0; c < 13; ++c) pos = line.find(',', pos) + 1;
    worst = std::max(worst, std::stod(line.substr(pos, line.find(',', pos) - pos)));
  }
  return worst;
}

TEST(CliSimulate, DefaultMpcTracksScenario2WithinFiveMillimetres) {
  const fs::path dir = test::scratch_dir("sim_default");
  const std::string traj = plan_scenario2(dir), log = (dir / "log.csv").string();
  const auto r = run_armop("simulate " + kScene + " --traj " + traj + " --out " + log, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* what :
       {"end-effector error", "max |u|", "constrained steps", "step time: median"}) {
    EXPECT_NE(r.out.find(what), std::string::npos) << what << "\n" << r.out;
  }
  const std::string csv = test::slurp(log);
  EXPECT_EQ(csv.rfind("t,q1_des,q2_des,qd1_des,qd2_des,q1,q2,qd1,qd2,u1,u2,u1_ff,u2_ff,e_ee", 0),
            0u);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 502);
  // The bound for armop's default controller (the log is checked, not the summary text).
  EXPECT_LE(max_e_ee(log), 0.005);
}

TEST(CliSimulate, PaperFrozenIsWorseThanTheDefaultAndFeedForwardFallsAway) {
  const fs::path dir = test::scratch_dir("sim_compare");
  const std::string traj = plan_scenario2(dir);
  const std::string a = (dir / "a.csv").string(), b = (dir / "b.csv").string(),
                    c = (dir / "c.csv").string();
  ASSERT_EQ(run_armop("simulate " + kScene + " --traj " + traj + " --out " + a, dir).exit_code, 0);
  ASSERT_EQ(
      run_armop(
          "simulate " + kScene + " --traj " + traj + " --paper --prediction frozen --out " + b, dir)
          .exit_code,
      0);
  // Feed-forward alone falls away from the path until the scene's safe_stop: guard ends it, as it
  // would on the arm: exit 1, the reason in the summary, the log up to the stop.
  const auto ff = run_armop("simulate " + kScene + " --traj " + traj + " --controller ff --out " + c, dir);
  EXPECT_EQ(ff.exit_code, 1);
  EXPECT_NE(ff.out.find("STOPPED: a joint limit is about to be crossed"), std::string::npos) << ff.out;
  EXPECT_LT(max_e_ee(a), max_e_ee(b));
  EXPECT_GT(max_e_ee(c), 0.1);
}

// The QP's answer by name, the run log's last column: every MPC step solved its QP on the default
// plant; a controller without a QP says none.
TEST(CliSimulate, TheRunLogNamesEachStepsQpOutcomeInItsLastColumn) {
  const fs::path dir = test::scratch_dir("sim_qp_outcome");
  const std::string traj = plan_scenario2(dir);
  for (const std::string controller : {"mpc", "pid"}) {
    const std::string log = (dir / (controller + ".csv")).string();
    ASSERT_EQ(run_armop("simulate " + kScene + " --traj " + traj + " --controller " + controller +
                            " --out " + log,
                        dir)
                  .exit_code,
              0);
    std::istringstream in(test::slurp(log));
    std::string line;
    std::getline(in, line);
    ASSERT_EQ(line.substr(line.rfind(',') + 1), "qp_outcome");
    int rows = 0;
    while (std::getline(in, line)) {
      EXPECT_EQ(line.substr(line.rfind(',') + 1), controller == "mpc" ? "solved" : "none") << line;
      ++rows;
    }
    EXPECT_EQ(rows, 501);
  }
}

TEST(CliSimulate, DumpQpWritesOneSolvedQpPerStep) {
  const fs::path dir = test::scratch_dir("sim_dump");
  const std::string traj = plan_scenario2(dir), dump = (dir / "qps.jsonl").string();
  const auto r = run_armop("simulate " + kScene + " --traj " + traj + " --horizon 7 --dump-qp " +
                               dump + " --out " + (dir / "log.csv").string(),
                           dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(dump);
  std::string line;
  int lines = 0;
  while (std::getline(in, line)) {
    const auto j = nlohmann::json::parse(line);
    const std::size_t n = j["d"].size(), m = j["lbA"].size();
    ASSERT_EQ(n, 14u);  // 2 inputs x N
    ASSERT_EQ(j["H"].size(), n * n);
    ASSERT_EQ(j["F"].size(), m * n);
    ASSERT_EQ(j["w"].size(), n);
    for (const char* key : {"ubA", "lb", "ub"}) ASSERT_TRUE(j.contains(key)) << key;
    ++lines;
  }
  EXPECT_EQ(lines, 501);
}

TEST(CliSimulate, BadInputGivesAClearErrorAndNoLog) {
  const fs::path dir = test::scratch_dir("sim_bad");
  const std::string traj = plan_scenario2(dir), log = (dir / "log.csv").string();
  std::ofstream(dir / "broken.csv") << "t,q1\n0,1\n";
  const auto broken = run_armop(
      "simulate " + kScene + " --traj " + (dir / "broken.csv").string() + " --out " + log, dir);
  EXPECT_EQ(broken.exit_code, 1);
  EXPECT_NE(broken.err.find("missing column 'q2'"), std::string::npos) << broken.err;
  EXPECT_EQ(
      run_armop("simulate " + kScene + " --traj " + traj + " --controller lqr --out " + log, dir)
          .exit_code,
      2);
  EXPECT_EQ(
      run_armop("simulate " + kScene + " --traj " + traj + " --prediction sideways --out " + log,
                dir)
          .exit_code,
      2);
  EXPECT_EQ(run_armop("simulate " + kScene + " --traj " + traj +
                          " --controller pid --horizon 9 --out " + log,
                      dir)
                .exit_code,
            2);
  EXPECT_EQ(run_armop("simulate " + kScene + " --traj " + traj + " --dt 0.03 --out " + log, dir)
                .exit_code,
            2);
  const auto vision =
      run_armop("simulate " + kScene + " --traj " + traj + " --feedback sonar --out " + log, dir);
  EXPECT_EQ(vision.exit_code, 2);
  EXPECT_NE(vision.err.find("encoder"), std::string::npos);
  EXPECT_FALSE(fs::exists(log));
}

// A trajectory planned at another period is a bad input file, not bad usage: with no --dt the
// scene's period applies and the file does not fit it (exit 1, naming --traj); with --dt it is
// the flag that does not fit (exit 2).
TEST(CliSimulate, TrajectoryAtAnotherPeriodIsABadFileUnlessDtWasGiven) {
  const fs::path dir = test::scratch_dir("sim_period");
  const std::string traj = (dir / "t15.csv").string(), log = (dir / "log.csv").string();
  ASSERT_EQ(run_armop("plan " + kScene +
                          " --from 0.6,0.2 --to 0.0,1.0636 --duration 10 --dt 0.015 "
                          "--out " +
                          traj,
                      dir)
                .exit_code,
            0);
  const auto no_flag = run_armop("simulate " + kScene + " --traj " + traj + " --out " + log, dir);
  EXPECT_EQ(no_flag.exit_code, 1) << no_flag.err;
  EXPECT_NE(no_flag.err.find("--traj: "), std::string::npos) << no_flag.err;
  EXPECT_NE(no_flag.err.find("0.015"), std::string::npos) << no_flag.err;
  const auto with_dt =
      run_armop("simulate " + kScene + " --traj " + traj + " --dt 0.02 --out " + log, dir);
  EXPECT_EQ(with_dt.exit_code, 2) << with_dt.err;
  EXPECT_NE(with_dt.err.find("--dt: "), std::string::npos) << with_dt.err;
  EXPECT_FALSE(fs::exists(log));
}

TEST(CliSimulate, RunningOffTheScenesTunedPeriodWarns) {
  const fs::path dir = test::scratch_dir("sim_warn");
  const std::string traj = plan_scenario2(dir), log = (dir / "log.csv").string();
  const auto r =
      run_armop("simulate " + kScene + " --traj " + traj + " --dt 0.1 --out " + log, dir);
  EXPECT_NE(r.out.find("WARNING: the scene's MPC settings are tuned for 20 ms"), std::string::npos)
      << r.out;
  const auto quiet = run_armop("simulate " + kScene + " --traj " + traj + " --out " + log, dir);
  EXPECT_EQ(quiet.out.find("WARNING"), std::string::npos) << quiet.out;
}

TEST(CliSimulate, TwoHundredMillisecondSceneRunsAtItsOwnPeriod) {
  const fs::path dir = test::scratch_dir("sim_200");
  const std::string traj = plan_scenario2(dir), log = (dir / "log.csv").string();
  const auto r =
      run_armop("simulate --scene " + test::source_path("scenes/powercube-2dof/scene-200ms.yaml") +
                    " --traj " + traj + " --out " + log,
                dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("at 200 ms: 51 steps"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace armop
