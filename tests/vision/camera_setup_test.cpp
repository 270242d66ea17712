// The scene's camera section: defaults, every key, a calibration file relative to the scene, and
// errors that name file, line and key.
#include "armop/vision/camera_setup.hpp"

#include <gtest/gtest.h>

#include <filesystem>

namespace armop::vision {
namespace {

CameraSetup parse(const std::string& yaml, const std::string& dir = "") {
  return load_camera_setup(ConfigNode::parse(yaml, "scene.yaml").child("camera"), dir);
}

std::string error_of(const std::string& yaml, const std::string& dir = "") {
  try {
    (void)parse(yaml, dir);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(CameraSetup, EmptySectionIsTheSyntheticDefaultCamera) {
  const CameraSetup c = parse("camera: {}\n");
  EXPECT_EQ(c.source, "synthetic");
  EXPECT_EQ(c.on_lost, LostMarkerPolicy::Hold);
  EXPECT_EQ(c.max_blind, 0.25);
  EXPECT_EQ(c.markers.diameter, 0.04);
  EXPECT_FALSE(c.plane_homography);
  EXPECT_EQ(c.model.intrinsics.fx, default_camera_model().intrinsics.fx);
  EXPECT_EQ(c.synthetic.frame_rate, 166);
}

TEST(CameraSetup, EveryKeyIsRead) {
  const CameraSetup c = parse(
      "camera:\n"
      "  source: file:/data/run/*.png\n"
      "  on_lost: encoders\n"
      "  max_blind: 0.1\n"
      "  markers:\n"
      "    diameter: 0.05\n"
      "    plane_offset: 0.07\n"
      "    offsets: {shoulder: [0.01, 0], elbow: [0, -0.02], tool: [-0.03, 0.01]}\n"
      "  synthetic:\n"
      "    noise_std: 3\n"
      "    exposure: 0.001\n"
      "    exposure_jitter: 0.2\n"
      "    latency: 0.008\n"
      "    frame_rate: 100\n"
      "    motion_blur: false\n"
      "    seed: 42\n"
      "    occlusion: {marker: 3, from: 1.5, to: 2.5}\n");
  EXPECT_EQ(c.source, "file:/data/run/*.png");
  EXPECT_EQ(c.on_lost, LostMarkerPolicy::Encoders);
  EXPECT_EQ(c.max_blind, 0.1);
  EXPECT_EQ(c.markers.diameter, 0.05);
  EXPECT_EQ(c.markers.plane_offset, 0.07);
  EXPECT_EQ(c.markers.offsets[2], Vec2(-0.03, 0.01));
  EXPECT_EQ(c.synthetic.noise_std, 3);
  EXPECT_EQ(c.synthetic.latency, 0.008);
  EXPECT_FALSE(c.synthetic.motion_blur);
  EXPECT_EQ(c.synthetic.seed, 42u);
  ASSERT_TRUE(c.synthetic.occlusion);
  EXPECT_EQ(c.synthetic.occlusion->marker, 2);
  EXPECT_TRUE(c.synthetic.occlusion->active_at(2.0));
  EXPECT_FALSE(c.synthetic.occlusion->active_at(3.0));
}

TEST(CameraSetup, CalibrationFileRelativeToTheSceneGivesModelAndHomography) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "armop_camera_setup";
  std::filesystem::create_directories(dir / "cal");
  CameraModel m = default_camera_model();
  m.intrinsics.fx = 1500;
  write_camera_file((dir / "cal" / "camera.yaml").string(), m);
  const CameraSetup c = parse("camera:\n  calibration: cal/camera.yaml\n", dir.string());
  EXPECT_EQ(c.model.intrinsics.fx, 1500);
  ASSERT_TRUE(c.plane_homography);
  EXPECT_LT((*c.plane_homography - m.plane_homography(0)).norm(), 1e-9);
  EXPECT_EQ(c.calibration_file, "cal/camera.yaml");

  // Intrinsics only (no plane pose): refused, the scene needs the plane.
  CameraModel intrinsics_only = m;
  intrinsics_only.extrinsics_known = false;
  write_camera_file((dir / "cal" / "intrinsics.yaml").string(), intrinsics_only);
  const std::string e = error_of("camera:\n  calibration: cal/intrinsics.yaml\n", dir.string());
  EXPECT_NE(e.find("camera.calibration"), std::string::npos) << e;
  EXPECT_NE(e.find("--plane-image"), std::string::npos) << e;
}

TEST(CameraSetup, ErrorsNameTheKey) {
  EXPECT_NE(error_of("camera:\n  calibration: none.yaml\n").find("scene.yaml:2: camera.calibration"),
            std::string::npos)
      << error_of("camera:\n  calibration: none.yaml\n");
  EXPECT_NE(error_of("camera:\n  on_lost: panic\n").find("camera.on_lost"), std::string::npos);
  EXPECT_NE(error_of("camera:\n  max_blind: 0\n").find("camera.max_blind"), std::string::npos);
  EXPECT_NE(error_of("camera:\n  max_blind: 60\n").find("camera.max_blind"), std::string::npos);
  EXPECT_NE(error_of("camera:\n  source: usb0\n").find("camera.source"), std::string::npos);
  EXPECT_NE(error_of("camera:\n  markers: {diamter: 0.04}\n").find("camera.markers.diamter: unknown key"),
            std::string::npos);
  EXPECT_NE(error_of("camera:\n  synthetic: {occlusion: {marker: 4}}\n")
                .find("camera.synthetic.occlusion.marker"),
            std::string::npos);
  EXPECT_NE(error_of("camera:\n  synthetic: {exposure: 0.01, frame_rate: 166}\n")
                .find("camera.synthetic.exposure"),
            std::string::npos);
  EXPECT_NE(error_of("camera:\n  calibration: a.yaml\n  plane_homography: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n")
                .find("either"),
            std::string::npos);
}

}  // namespace
}  // namespace armop::vision
