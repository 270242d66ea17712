// armop run and armop emulate at the level a user touches them: the real executable, the run log
// as armop simulate writes it, scenario 2 through the emulated modules against the in-process
// simulation, an injected fault ending the run with its name, bad usage, and two processes on
// loopback (armop emulate serving socketcand, armop run driving it).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "cli_runner.hpp"

namespace armop::test {
namespace {

struct Log {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  double col(std::size_t r, const std::string& name) const {
    for (std::size_t i = 0; i < header.size(); ++i) {
      if (header[i] == name) return rows[r][i];
    }
    return NAN;
  }
};

Log read_log(const std::string& path) {
  Log log;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  std::stringstream hs(line);
  for (std::string c; std::getline(hs, c, ',');) log.header.push_back(c);
  while (std::getline(in, line)) {
    std::stringstream ls(line);
    std::vector<double> row;
    for (std::string c; std::getline(ls, c, ',');) row.push_back(std::atof(c.c_str()));
    log.rows.push_back(row);
  }
  return log;
}

// Tool position from the true angles, for the scene's link lengths (an independent copy of the
// planar forward kinematics).
std::pair<double, double> tool(double a, double b) {
  return {0.35 * std::sin(a) + 0.4136 * std::sin(a + b), 0.30 + 0.35 * std::cos(a) + 0.4136 * std::cos(a + b)};
}

double max_tool_distance(const Log& x, const Log& y) {
  double m = 0.0;
  for (std::size_t r = 0; r < std::min(x.rows.size(), y.rows.size()); ++r) {
    const auto p = tool(x.col(r, "q1_true"), x.col(r, "q2_true"));
    const auto q = tool(y.col(r, "q1_true"), y.col(r, "q2_true"));
    m = std::max(m, std::hypot(p.first - q.first, p.second - q.second));
  }
  return m;
}

double rms_tool_distance(const Log& x, const Log& y) {
  double sum = 0.0;
  const std::size_t n = std::min(x.rows.size(), y.rows.size());
  for (std::size_t r = 0; r < n; ++r) {
    const auto p = tool(x.col(r, "q1_true"), x.col(r, "q2_true"));
    const auto q = tool(y.col(r, "q1_true"), y.col(r, "q2_true"));
    sum += std::pow(std::hypot(p.first - q.first, p.second - q.second), 2);
  }
  return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
}

double max_col(const Log& l, const std::string& c) {
  double m = 0.0;
  for (std::size_t r = 0; r < l.rows.size(); ++r) m = std::max(m, l.col(r, c));
  return m;
}

double max_e(const Log& l) { return max_col(l, "e_ee"); }

class CliRun : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = scratch_dir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    traj = (dir / "s2.csv").string();
    ASSERT_EQ(run_armop("plan --from 0.6,0.2 --to 0.0,1.0636 --duration 10 --out " + traj, dir).exit_code, 0);
  }
  // armop run with `run_flags` and armop simulate of the same trajectory and feedback: the run's
  // answer and both logs (the run must exit 0, the simulation too).
  struct Beside {
    CliResult run;
    Log run_log, sim_log;
  };
  Beside run_beside_simulate(const std::string& run_flags, const std::string& feedback) {
    const std::string run = (dir / ("run-" + feedback + ".csv")).string();
    const std::string sim = (dir / ("sim-" + feedback + ".csv")).string();
    Beside b;
    b.run = run_armop("run --traj " + traj + " " + run_flags + " --feedback " + feedback + " --out " + run, dir);
    EXPECT_EQ(b.run.exit_code, 0) << b.run.out << b.run.err;
    const CliResult s = run_armop("simulate --traj " + traj + " --feedback " + feedback + " --out " + sim, dir);
    EXPECT_EQ(s.exit_code, 0) << s.err;
    b.run_log = read_log(run);
    b.sim_log = read_log(sim);
    return b;
  }
  std::filesystem::path dir;
  std::string traj;
};

TEST_F(CliRun, Scenario2ThroughTheEmulatedModulesMatchesTheInProcessSimulation) {
  const std::string emu = (dir / "emu.csv").string(), sim = (dir / "sim.csv").string();
  const CliResult e = run_armop("run --traj " + traj + " --backend emulated --virtual-time --out " + emu, dir);
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_NE(e.out.find("completed after 501 samples"), std::string::npos) << e.out;
  const CliResult s = run_armop("simulate --traj " + traj + " --out " + sim, dir);
  ASSERT_EQ(s.exit_code, 0) << s.err;
  const Log le = read_log(emu), ls = read_log(sim);
  EXPECT_EQ(le.header, ls.header);  // the log as armop simulate writes it
  ASSERT_EQ(le.rows.size(), ls.rows.size());
  // At 250 kbit/s the current reaches the plant ~3.5 ms after the measurement (wire time): the
  // tracking error stays within 1 mm of the in-process simulation's.
  EXPECT_LT(std::abs(max_e(le) - max_e(ls)), 1e-3);
  // At 1 Mbit/s the I/O delay is a quarter: the tool path itself agrees within 1 mm with the
  // in-process simulation of a plant with that I/O delay (the mean I/O time the run logged).
  const std::string scene = (dir / "fast.yaml").string();
  std::ofstream(scene) << "extends: " << source_path("scenes/powercube-2dof/scene.yaml")
                       << "\nhardware:\n  bitrate: 1000000\n";
  const std::string fast = (dir / "fast.csv").string();
  ASSERT_EQ(run_armop("run --scene " + scene + " --traj " + traj + " --backend emulated --virtual-time --out " + fast, dir).exit_code, 0);
  const Log lf = read_log(fast);
  double io_sum = 0.0;
  for (std::size_t r = 0; r < lf.rows.size(); ++r) io_sum += lf.col(r, "io_us");
  const double io_delay = io_sum / static_cast<double>(lf.rows.size()) * 1e-6;
  EXPECT_GT(io_delay, 0.0);
  EXPECT_LT(io_delay, 2e-3);
  const std::string delayed = (dir / "delayed.yaml").string();
  {
    std::ofstream(delayed) << "extends: " << source_path("scenes/powercube-2dof/scene.yaml")
                           << "\nplant:\n  io_delay: " << io_delay << "\n";
  }
  const std::string sim_delayed = (dir / "sim-delayed.csv").string();
  ASSERT_EQ(run_armop("simulate --scene " + delayed + " --traj " + traj + " --out " + sim_delayed, dir).exit_code, 0);
  // Tracking error within 1 mm; the tool paths agree to a third of a millimetre (RMS) but for
  // single samples where the Stribeck friction sticks a sample earlier or later in one run.
  const Log ld = read_log(sim_delayed);
  EXPECT_LT(std::abs(max_e(lf) - max_e(ld)), 1e-3);
  EXPECT_LT(rms_tool_distance(lf, ld), 0.5e-3);
  EXPECT_LT(max_tool_distance(lf, ld), 2e-3);
}

// armop simulate and armop run share one run session: on the simulated plant and simulated time
// their logs agree sample for sample (all but the CPU's step and phase times), with the encoders
// and with the camera closing the loop.
TEST_F(CliRun, RunOnTheSimulatedClockGivesTheSamplesOfSimulateForEveryFeedback) {
  for (const std::string feedback : {"encoder", "vision"}) {
    SCOPED_TRACE(feedback);
    const Beside b = run_beside_simulate("--backend sim --virtual-time", feedback);
    ASSERT_EQ(b.run.exit_code, 0);
    const Log &lr = b.run_log, &ls = b.sim_log;
    ASSERT_EQ(lr.header, ls.header);
    ASSERT_EQ(lr.rows.size(), ls.rows.size());
    for (const char* c : {"t", "q1", "q2", "qd1", "qd2", "u1", "u2", "q1_true", "q2_true", "e_ee"}) {
      for (std::size_t i = 0; i < lr.rows.size(); ++i) {
        ASSERT_EQ(lr.col(i, c), ls.col(i, c)) << c << " at row " << i;
      }
    }
  }
}

// The paper's experiment on the modules: the MPC closed through the camera. On the emulated
// modules the synthetic camera renders their plant; the loop reads and commands them over the
// bus. The true tool error stays within 1 mm of the in-process simulation's through the same
// camera (the modules add the bus's ~3.5 ms from measurement to current, as with encoders).
TEST_F(CliRun, CameraFeedbackThroughTheEmulatedModulesTracksAsTheSimulationDoes) {
  for (const std::string feedback : {"vision", "fused"}) {
    SCOPED_TRACE(feedback);
    const Beside b = run_beside_simulate("--backend emulated --virtual-time", feedback);
    const CliResult& e = b.run;
    ASSERT_EQ(e.exit_code, 0);
    EXPECT_NE(e.out.find(feedback + " feedback through the synthetic camera"), std::string::npos) << e.out;
    EXPECT_NE(e.out.find("completed after 501 samples"), std::string::npos) << e.out;
    EXPECT_NE(e.out.find(", 0 lost"), std::string::npos) << e.out;
    const Log &le = b.run_log, &ls = b.sim_log;
    ASSERT_EQ(le.rows.size(), ls.rows.size());
    EXPECT_LT(max_col(le, "e_ee_true"), 5e-3);
    EXPECT_LT(std::abs(max_col(le, "e_ee_true") - max_col(ls, "e_ee_true")), 1e-3);
  }
  // Without a simulated plant there is nothing for the synthetic camera to render: bad usage.
  const CliResult r = run_armop("run --traj " + traj + " --backend socketcand:127.0.0.1:1 --feedback vision --out " +
                                    (dir / "x.csv").string(),
                                dir);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--feedback"), std::string::npos) << r.err;
}

// The same in wall-clock time, where the run's camera renders on a thread of its own from the
// plant's truth published one period ahead: through the modules that period must end at the next
// tick's reading, not a bus I/O later (then every frame came a period late and scenario 2 ended at
// the joint-limit guard, 355 mm off).
TEST_F(CliRun, VisionThroughTheEmulatedModulesInWallClockTimeTracksScenario2) {
  const std::string emu = (dir / "emu-wall.csv").string();
  const CliResult e = run_armop("run --traj " + traj + " --backend emulated --feedback vision --out " + emu, dir);
#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
  // tests/sanitize.sh: the camera thread renders several times slower; the threads' interplay is
  // what is checked there, the tracking in the plain build.
  EXPECT_TRUE(e.exit_code == 0 || e.exit_code == 1) << e.err;
#else
  ASSERT_EQ(e.exit_code, 0) << e.out << e.err;
  EXPECT_NE(e.out.find("on its own thread"), std::string::npos) << e.out;
  EXPECT_LT(max_col(read_log(emu), "e_ee_true"), 5e-3);
#endif
}

TEST_F(CliRun, AnInjectedFaultEndsTheRunWithItsNameAndTheLogUpToIt) {
  const std::string out = (dir / "log.csv").string();
  const CliResult r = run_armop("run --traj " + traj +
                                    " --backend emulated --virtual-time --fault following-error,module=2,after=3s --out " + out,
                                dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("faulted: module 2: following error"), std::string::npos) << r.err;
  const Log l = read_log(out);
  EXPECT_GT(l.rows.size(), 100U);
  EXPECT_LT(l.rows.size(), 200U);
}

TEST_F(CliRun, BadUsageIsExitTwoAndWritesNothing) {
  const std::string out = (dir / "log.csv").string();
  for (const std::string& args : {std::string("--backend warp"), std::string("--backend socketcand:host"),
                                  std::string("--backend emulated --fault explode"),
                                  std::string("--backend socketcand:127.0.0.1:1 --virtual-time")}) {
    const CliResult r = run_armop("run --traj " + traj + " " + args + " --out " + out, dir);
    EXPECT_EQ(r.exit_code, 2) << args << ": " << r.err;
    EXPECT_NE(r.err.find("--"), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(out));
  }
}

TEST_F(CliRun, TwoProcessesOverSocketcandOnLoopback) {
  const std::string scene = (dir / "scene.yaml").string();
  std::ofstream(scene) << "extends: " << source_path("scenes/powercube-2dof/scene.yaml")
                       << "\nhardware:\n  answer_timeout: 0.05\n";
  const std::string short_traj = (dir / "short.csv").string();
  ASSERT_EQ(run_armop("plan --from 0.6,0.2 --to 0.5,0.4 --duration 2 --out " + short_traj, dir).exit_code, 0);
  const std::string emu_out = (dir / "emulate.txt").string();
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string cmd = std::string(ARMOP_EXE) + " emulate --scene " + scene + " --port 0 > " + emu_out;
    ::execl("/bin/sh", "sh", "-c", ("exec " + cmd).c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  int port = 0;
  for (int i = 0; i < 100 && port == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const std::string text = slurp(emu_out);
    const auto at = text.find("port ");
    if (at != std::string::npos) port = std::atoi(text.c_str() + at + 5);
  }
  ASSERT_GT(port, 0) << slurp(emu_out);
  const std::string out = (dir / "log.csv").string();
  const CliResult r = run_armop("run --scene " + scene + " --traj " + short_traj +
                                    " --backend socketcand:127.0.0.1:" + std::to_string(port) + " --out " + out,
                                dir);
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("socketcand 127.0.0.1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("approach first"), std::string::npos) << r.out;  // the arm rested elsewhere
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_NE(slurp(emu_out).find("1 clients served"), std::string::npos);
  EXPECT_GT(read_log(out).rows.size(), 100U);
}

}  // namespace
}  // namespace armop::test
