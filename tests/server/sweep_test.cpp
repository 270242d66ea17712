// armop sweep: the Latin-hypercube sampler (in the box, one sample per stratum, corners, seeded),
// shards that partition the sample, runs that do not depend on the thread count, merge equal to
// the unsharded CSV, and the CLI end to end.
#include "armop/server/sweep.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "armop/model/error.hpp"
#include "cli_runner.hpp"
#include "test_trajectories.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;

std::vector<double> values(const std::vector<SweepPlant>& plants, double SweepPlant::*field) {
  std::vector<double> v;
  for (const SweepPlant& p : plants) v.push_back(p.*field);
  return v;
}

TEST(SweepSampler, LatinHypercubePutsOneSampleInEveryStratumOfEveryDimension) {
  const SweepBox box = SweepBox::standard();
  const std::size_t n = 50;
  const auto plants = sample_plants(box, n, 7, false, control::PlantConfig{});
  ASSERT_EQ(plants.size(), n);
  const std::vector<std::pair<double SweepPlant::*, SweepRange>> dims = {
      {&SweepPlant::payload, box.ranges[0]},
      {&SweepPlant::friction_scale, box.ranges[1]},
      {&SweepPlant::motor_constant_scale, box.ranges[2]},
      {&SweepPlant::offset1_deg, box.ranges[3]},
      {&SweepPlant::offset2_deg, box.ranges[3]},
      {&SweepPlant::io_delay, box.ranges[4]}};
  for (const auto& [field, range] : dims) {
    std::set<long> strata;
    for (double v : values(plants, field)) {
      ASSERT_GE(v, range.lo);
      ASSERT_LE(v, range.hi);
      strata.insert(static_cast<long>(std::floor((v - range.lo) / (range.hi - range.lo) * n)));
    }
    EXPECT_EQ(strata.size(), n) << range.name;
  }
  for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(plants[i].index, i);
}

TEST(SweepSampler, TheSeedAloneFixesTheSampleAndCornersAreTheBoxsVertices) {
  const SweepBox box = SweepBox::standard();
  control::PlantConfig base;
  const auto a = sample_plants(box, 20, 3, true, base), b = sample_plants(box, 20, 3, true, base);
  const auto c = sample_plants(box, 20, 4, true, base);
  ASSERT_EQ(a.size(), 20u + 64u);  // 6 dimensions: the two joint offsets count apart
  EXPECT_EQ(to_sweep_csv({}), sweep_csv_header() + "\n");
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].payload, b[i].payload);
    EXPECT_EQ(a[i].offset2_deg, b[i].offset2_deg);
  }
  EXPECT_NE(a[0].payload, c[0].payload);
  std::set<std::vector<double>> corners;
  for (std::size_t i = 20; i < a.size(); ++i) {
    const SweepPlant& p = a[i];
    EXPECT_TRUE(p.payload == 0.0 || p.payload == 1.5);
    EXPECT_TRUE(p.io_delay == 0.0 || p.io_delay == 0.005);
    EXPECT_TRUE(std::abs(p.offset1_deg) == 0.2 && std::abs(p.offset2_deg) == 0.2);
    corners.insert({p.payload, p.friction_scale, p.motor_constant_scale, p.offset1_deg,
                    p.offset2_deg, p.io_delay});
  }
  EXPECT_EQ(corners.size(), 64u);
  // Outside the box, the scene's plant stays as it is.
  const auto only_payload = sample_plants(parse_sweep_box("payload=0:1"), 5, 1, false, base);
  for (const SweepPlant& p : only_payload) {
    EXPECT_EQ(p.friction_scale, base.friction_scale);
    EXPECT_EQ(p.motor_constant_scale, base.motor_constant_scale);
  }
}

TEST(SweepSampler, ShardsPartitionTheSampleAndBadBoxesAreRefused) {
  const auto plants = sample_plants(SweepBox::standard(), 23, 1, false, control::PlantConfig{});
  std::vector<int> seen(plants.size(), 0);
  for (std::size_t s = 1; s <= 4; ++s) {
    for (const SweepPlant& p : shard_of(plants, s, 4)) ++seen[p.index];
  }
  for (int count : seen) EXPECT_EQ(count, 1);
  EXPECT_THROW((void)shard_of(plants, 0, 4), Error);
  EXPECT_THROW((void)shard_of(plants, 5, 4), Error);
  for (const char* bad :
       {"payload=1:0", "payload", "mass=0:1", "payload=0:1,payload=0:2", "", "payload=a:b"}) {
    try {
      (void)parse_sweep_box(bad);
      ADD_FAILURE() << "accepted '" << bad << "'";
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest) << bad;
      EXPECT_EQ(e.field(), "box") << bad;
    }
  }
}

TEST(SweepRun, RowsDoNotDependOnTheThreadCountAndMergeJoinsShards) {
  const Scene scene = load_scene(test::source_path("scenes/powercube-2dof/scene.yaml"));
  const Trajectory traj =
      test::quintic_move(scene.robot, Vec2(-2.2, 0.4), Vec2(-1.8, 0.1), 1.0, scene.control.dt);
  SimulateRequest req;
  req.controller = "pid";
  const auto plants = sample_plants(SweepBox::standard(), 6, 11, false, scene.plant);
  const auto one = run_sweep(scene, traj, req, plants, 1);
  std::size_t calls = 0;
  const auto two = run_sweep(scene, traj, req, plants, 2, [&](std::size_t, std::size_t total) {
    ++calls;
    EXPECT_EQ(total, plants.size());
  });
  EXPECT_EQ(calls, plants.size());
  EXPECT_EQ(to_sweep_csv(one), to_sweep_csv(two));
  // Second method: each plant simulated on its own gives the same row.
  Scene s = scene;
  s.plant = plants[3].apply(scene.plant);
  EXPECT_EQ(simulate(s, traj, req).summary.max_e_ee, one[3].max_e_ee);

  const auto merged = merge_sweep_csvs(
      {{"b", to_sweep_csv(run_sweep(scene, traj, req, shard_of(plants, 2, 2), 1))},
       {"a", to_sweep_csv(run_sweep(scene, traj, req, shard_of(plants, 1, 2), 2))}});
  EXPECT_EQ(to_sweep_csv(merged), to_sweep_csv(one));
  const std::string csv = to_sweep_csv(one);
  EXPECT_THROW((void)merge_sweep_csvs({{"a", csv}, {"b", csv}}), Error);  // a plant twice
  EXPECT_THROW((void)merge_sweep_csvs({{"a", "t,q1\n"}}), Error);
  EXPECT_NE(sweep_summary(one).find("6 plants"), std::string::npos);
}

TEST(CliSweep, ShardedRunsMergeIntoTheUnshardedCsvAndBadUsageExitsTwo) {
  const fs::path dir = test::scratch_dir("cli_sweep");
  const std::string scene = "--scene " + test::source_path("scenes/powercube-2dof/scene.yaml");
  const std::string traj = (dir / "t.csv").string();
  ASSERT_EQ(test::run_armop(
                "plan " + scene + " --from 0.6,0.2 --to 0.5,0.4 --duration 2 --out " + traj, dir)
                .exit_code,
            0);
  const std::string common = "sweep " + scene + " --traj " + traj + " --plants 6 --seed 5 ";
  const auto all = test::run_armop(common + "--jobs 2 --out " + (dir / "all.csv").string(), dir);
  ASSERT_EQ(all.exit_code, 0) << all.err;
  EXPECT_NE(all.out.find("6 plants: max error median"), std::string::npos) << all.out;
  EXPECT_NE(all.out.find("plant:\n  payload: "), std::string::npos) << all.out;
  for (int i = 1; i <= 2; ++i) {
    ASSERT_EQ(test::run_armop(common + "--jobs 1 --shard " + std::to_string(i) + "/2 --out " +
                                  (dir / ("part" + std::to_string(i) + ".csv")).string(),
                              dir)
                  .exit_code,
              0);
  }
  const auto merged =
      test::run_armop("sweep merge " + (dir / "part2.csv").string() + " " +
                          (dir / "part1.csv").string() + " --out " + (dir / "merged.csv").string(),
                      dir);
  ASSERT_EQ(merged.exit_code, 0) << merged.err;
  auto slurp = [](const fs::path& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  EXPECT_EQ(slurp(dir / "merged.csv"), slurp(dir / "all.csv"));
  EXPECT_EQ(test::run_armop(common + "--shard 3/2 --out x.csv", dir).exit_code, 2);
  EXPECT_EQ(test::run_armop(common + "--box payload=2:1 --out x.csv", dir).exit_code, 2);
  EXPECT_EQ(test::run_armop("sweep " + scene + " --out x.csv", dir).exit_code, 2);
  EXPECT_FALSE(fs::exists(dir / "x.csv"));
}

// Issue 8's bound through the CLI: over the box's 64 corners and a seeded sample of 16 plants,
// the default scene's MPC stays within 5 mm on scenarios 1 and 2 and is never worse than pid + ff
// on the same plant; at 200 ms (scene-200ms.yaml) scenario 2 loses no plant.
struct SweepRows {
  std::vector<double> max_e_mm;
  int diverged = 0;
};

SweepRows read_sweep(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  SweepRows r;
  while (std::getline(in, line)) {
    r.diverged += line.back() == '1' ? 1 : 0;
    std::vector<std::string> c;
    std::istringstream cells(line);
    for (std::string cell; std::getline(cells, cell, ',');) c.push_back(cell);
    r.max_e_mm.push_back(std::stod(c.at(7)));
  }
  return r;
}

TEST(CliSweep, DefaultControllerKeepsFiveMillimetresAndNeverLosesToPidOverTheBox) {
  const fs::path dir = test::scratch_dir("cli_sweep_bound");
  const std::string s1 = (dir / "s1.csv").string(), s2 = (dir / "s2.csv").string();
  ASSERT_EQ(test::run_armop("plan --svg " + test::source_path("scenes/powercube-2dof/scenario1.svg") +
                                " --path-id scenario1 --duration 10 --out " + s1,
                            dir)
                .exit_code,
            0);
  ASSERT_EQ(test::run_armop("plan --from 0.6,0.2 --to 0.0,1.0636 --duration 10 --out " + s2, dir)
                .exit_code,
            0);
  auto sweep = [&](const std::string& scene, const std::string& traj, const std::string& flags) {
    const fs::path out = dir / "sweep.csv";
    const auto r = test::run_armop("sweep --scene " + test::source_path(scene) + " --traj " + traj +
                                       " --plants 16 --seed 3 --corners " + flags + " --out " +
                                       out.string(),
                                   dir);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    SweepRows rows = read_sweep(out);
    EXPECT_EQ(rows.max_e_mm.size(), 16u + 64u);
    return rows;
  };
  const std::string scene = "scenes/powercube-2dof/scene.yaml";
  for (const std::string& traj : {s1, s2}) {
    const SweepRows mpc = sweep(scene, traj, "");
    const SweepRows pid = sweep(scene, traj, "--controller pid");
    EXPECT_EQ(mpc.diverged, 0) << traj;
    ASSERT_EQ(mpc.max_e_mm.size(), pid.max_e_mm.size());
    for (std::size_t i = 0; i < mpc.max_e_mm.size(); ++i) {
      EXPECT_LE(mpc.max_e_mm[i], 5.0) << traj << " plant " << i;
      EXPECT_LE(mpc.max_e_mm[i], pid.max_e_mm[i]) << traj << " plant " << i;
    }
  }
  const SweepRows slow = sweep("scenes/powercube-2dof/scene-200ms.yaml", s2, "");
  EXPECT_EQ(slow.diverged, 0);
  for (double e : slow.max_e_mm) EXPECT_LT(e, 250.0);
}

}  // namespace
}  // namespace armop
