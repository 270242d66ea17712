// armop simulate --feedback vision|fused through the binary (issue 12): the loop closed through
// the synthetic camera's pixels on scenario 2 at the paper's 200 ms and at 20 ms, and fusion of
// encoders with the camera against joint offsets. The issue's targets are asserted as accuracy
// bounds on the ground truth the summary prints (the plant's true link angles), not as timings.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>

#include "cli_runner.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using test::run_armop;

const std::string kSceneDir = test::source_path("scenes/powercube-2dof");

std::string plan_scenario2(const fs::path& dir) {
  const std::string traj = (dir / "s2.csv").string();
  const auto r = run_armop("plan --scene " + kSceneDir +
                               "/scene.yaml --from 0.6,0.2 --to 0.0,1.0636 --duration 10 --out " +
                               traj,
                           dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return traj;
}

// A scene extending one of the repository's with the plant's joint offsets [deg].
std::string scene_with_offsets(const fs::path& dir, const std::string& base, double deg) {
  const fs::path p = dir / ("offsets-" + base);
  std::ofstream(p) << "extends: " << kSceneDir << "/" << base << "\nname: offsets\nplant:\n"
                   << "  joint_offsets_deg: [" << deg << ", " << deg << "]\n";
  return p.string();
}

struct Figures {
  double true_max_mm = -1;  // ground truth: the plant's link angles, joint offsets included
  double dalpha_deg = -1, dbeta_deg = -1;  // eq. 35
  unsigned long frames = 0, lost = 0;
};

Figures parse(const std::string& out) {
  Figures f;
  std::smatch m;
  if (std::regex_search(out, m, std::regex(R"(true tool error \(ground truth[^)]*\): max ([0-9.]+) mm)")))
    f.true_max_mm = std::stod(m[1]);
  if (std::regex_search(out, m, std::regex(R"(max \|dalpha\| ([0-9.]+) deg, \|dbeta\| ([0-9.]+) deg)"))) {
    f.dalpha_deg = std::stod(m[1]);
    f.dbeta_deg = std::stod(m[2]);
  }
  if (std::regex_search(out, m, std::regex(R"(([0-9]+) frames measured, ([0-9]+) lost)"))) {
    f.frames = std::stoul(m[1]);
    f.lost = std::stoul(m[2]);
  }
  return f;
}

Figures simulate(const fs::path& dir, const std::string& scene, const std::string& traj,
                 const std::string& feedback) {
  const std::string log = (dir / (feedback + ".csv")).string();
  const auto r = run_armop("simulate --scene " + scene + " --traj " + traj + " --feedback " +
                               feedback + " --out " + log,
                           dir);
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_TRUE(fs::exists(log));
  const Figures f = parse(r.out);
  EXPECT_GE(f.true_max_mm, 0.0) << r.out;
  return f;
}

TEST(CliVisionFeedback, VisionAtTwentyMillisecondsTracksWithinFiveMillimetres) {
  const fs::path dir = test::scratch_dir("vision_20ms");
  const std::string traj = plan_scenario2(dir);
  const Figures f = simulate(dir, kSceneDir + "/scene.yaml", traj, "vision");
  EXPECT_LE(f.true_max_mm, 5.0);
  EXPECT_EQ(f.frames, 501u);  // one frame per sample, none lost
  EXPECT_EQ(f.lost, 0u);
  // Eq. 35 (the paper: 0.6 and 1.6 deg on hardware): camera and encoders agree far better here.
  EXPECT_LE(f.dalpha_deg, 0.6);
  EXPECT_LE(f.dbeta_deg, 1.6);
}

TEST(CliVisionFeedback, VisionAtTwoHundredMillisecondsBeatsThePapersNinetyMillimetres) {
  const fs::path dir = test::scratch_dir("vision_200ms");
  const std::string traj = plan_scenario2(dir);
  const Figures vision = simulate(dir, kSceneDir + "/scene-200ms.yaml", traj, "vision");
  EXPECT_LE(vision.true_max_mm, 30.0);
  EXPECT_EQ(vision.lost, 0u);
  const Figures fused = simulate(dir, kSceneDir + "/scene-200ms.yaml", traj, "fused");
  EXPECT_LE(fused.true_max_mm, 30.0);
}

TEST(CliVisionFeedback, FusedRemovesTheJointOffsetErrorThatEncodersLeaveWithinOneMillimetre) {
  const fs::path dir = test::scratch_dir("fused_offsets");
  const std::string traj = plan_scenario2(dir);
  const std::string scene = scene_with_offsets(dir, "scene.yaml", 0.2);
  const Figures enc = simulate(dir, scene, traj, "encoder");
  const Figures fused = simulate(dir, scene, traj, "fused");
  EXPECT_GE(enc.true_max_mm, 4.0);  // 0.2 deg on both joints: 4.9 mm at the tool
  // The issue's target, judged on the ground truth (the plant's link angles with the offsets):
  // fused 0.83 mm, as encoders without offsets (0.83 mm, checked here too).
  EXPECT_LE(fused.true_max_mm, 1.0);
  const Figures plain = simulate(dir, kSceneDir + "/scene.yaml", traj, "encoder");
  EXPECT_LE(plain.true_max_mm, 1.0);
}

// All three markers covered (a dark rectangle over the whole image) for `seconds` from t = 3 s.
std::string scene_occluded(const fs::path& dir, double seconds) {
  const fs::path p = dir / ("occluded-" + std::to_string(static_cast<int>(seconds * 1000)) + ".yaml");
  std::ofstream(p) << "extends: " << kSceneDir << "/scene.yaml\nname: occluded\ncamera:\n"
                   << "  on_lost: hold\n  max_blind: 0.25\n  synthetic:\n"
                   << "    occlusion: {rect: [0, 0, 1936, 1216], from: 3.0, to: " << 3.0 + seconds
                   << "}\n";
  return p.string();
}

TEST(CliVisionFeedback, HoldBlindLongerThanMaxBlindEndsInASafeStopWithTheReason) {
  const fs::path dir = test::scratch_dir("vision_blind");
  const std::string traj = plan_scenario2(dir);
  const std::string log = (dir / "blind.csv").string();
  const auto r = run_armop("simulate --scene " + scene_occluded(dir, 0.5) + " --traj " + traj +
                               " --feedback vision --out " + log,
                           dir);
  EXPECT_EQ(r.exit_code, 1) << r.out << r.err;
  EXPECT_NE(r.out.find("STOPPED: camera: blind for"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("longer than max_blind 250 ms"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("max_blind 250 ms"), std::string::npos) << r.out;

  // 0.1 s covered: held on the prediction, found again, completed on track.
  const auto ok = run_armop("simulate --scene " + scene_occluded(dir, 0.1) + " --traj " + traj +
                                " --feedback vision --out " + log,
                            dir);
  EXPECT_EQ(ok.exit_code, 0) << ok.out << ok.err;
  const Figures f = parse(ok.out);
  EXPECT_GT(f.lost, 3u);
  EXPECT_LE(f.true_max_mm, 10.0) << ok.out;
}

TEST(CliVisionFeedback, UnknownFeedbackIsUsageNamingTheModes) {
  const fs::path dir = test::scratch_dir("vision_usage");
  const std::string traj = plan_scenario2(dir);
  const std::string log = (dir / "log.csv").string();
  const auto r = run_armop("simulate --scene " + kSceneDir + "/scene.yaml --traj " + traj +
                               " --feedback sonar --out " + log,
                           dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("encoder, vision or fused"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(log));
}

}  // namespace
}  // namespace armop
