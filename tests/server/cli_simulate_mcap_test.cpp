// armop simulate --mcap at the CLI level: the option writes an MCAP next to the CSV, a failing run
// writes neither, and a missing value is a usage error. The file's content is checked record by
// record in mcap_writer_test.cpp and by @mcap/core against the CSV in ctest mcap_read_back.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "cli_runner.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using test::run_armop;

const std::string kScene = "--scene " + test::source_path("scenes/powercube-2dof/scene.yaml");
const std::string kMagic("\x89MCAP0\r\n", 8);

TEST(CliSimulateMcap, WritesAnMcapNextToTheCsv) {
  const fs::path dir = test::scratch_dir("sim_mcap");
  const std::string traj = (dir / "t.csv").string(), log = (dir / "log.csv").string(),
                    mcap = (dir / "log.mcap").string();
  ASSERT_EQ(
      run_armop("plan " + kScene + " --from 0.6,0.2 --to 0.0,1.0636 --duration 2 --out " + traj,
                dir)
          .exit_code,
      0);
  const auto r = run_armop(
      "simulate " + kScene + " --traj " + traj + " --out " + log + " --mcap " + mcap, dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("Wrote " + mcap + "."), std::string::npos) << r.out;
  ASSERT_TRUE(fs::exists(log));
  const std::string file = test::slurp(mcap);
  ASSERT_GT(file.size(), 2 * kMagic.size());
  EXPECT_EQ(file.substr(0, 8), kMagic);
  EXPECT_EQ(file.substr(file.size() - 8), kMagic);
  // The run's metadata names the trajectory and scene it came from.
  EXPECT_NE(file.find("armop.run"), std::string::npos);
  EXPECT_NE(file.find(traj), std::string::npos);
  EXPECT_NE(file.find("scene.yaml"), std::string::npos);
}

TEST(CliSimulateMcap, FailingRunWritesNoMcapAndAMissingValueIsUsage) {
  const fs::path dir = test::scratch_dir("sim_mcap_bad");
  const std::string log = (dir / "log.csv").string(), mcap = (dir / "log.mcap").string();
  std::ofstream(dir / "broken.csv") << "t,q1\n0,1\n";
  const auto broken = run_armop("simulate " + kScene + " --traj " + (dir / "broken.csv").string() +
                                    " --out " + log + " --mcap " + mcap,
                                dir);
  EXPECT_EQ(broken.exit_code, 1);
  EXPECT_FALSE(fs::exists(mcap));
  EXPECT_FALSE(fs::exists(log));
  EXPECT_EQ(run_armop("simulate " + kScene + " --traj " + (dir / "broken.csv").string() +
                          " --out " + log + " --mcap",
                      dir)
                .exit_code,
            2);
}

}  // namespace
}  // namespace armop
