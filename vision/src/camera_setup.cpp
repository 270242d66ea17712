#include "armop/vision/camera_setup.hpp"

#include <Eigen/LU>
#include <cmath>
#include <filesystem>

#include "armop/model/kinematics.hpp"

namespace armop::vision {
namespace {

MarkerLayout load_markers(const ConfigNode& n) {
  n.expect_only({"diameter", "plane_offset", "offsets"});
  MarkerLayout m;
  m.diameter = n.positive_or("diameter", m.diameter);
  if (m.diameter > 0.5) n.fail("diameter", "expected a marker diameter <= 0.5 m");
  m.plane_offset = n.number_or("plane_offset", m.plane_offset);
  if (!(std::abs(m.plane_offset) < 1.0)) n.fail("plane_offset", "expected |offset| < 1 m");
  if (auto o = n.optional_child("offsets")) {
    o->expect_only({"shoulder", "elbow", "tool"});
    const char* names[3] = {"shoulder", "elbow", "tool"};
    for (std::size_t i = 0; i < 3; ++i) {
      m.offsets[i] = o->vec2_or(names[i], m.offsets[i]);
      if (!(m.offsets[i].norm() < 0.5)) o->fail(names[i], "expected an offset below 0.5 m");
    }
  }
  return m;
}

Occlusion load_occlusion(const ConfigNode& n) {
  n.expect_only({"marker", "rect", "from", "to"});
  Occlusion o;
  if (n.has("marker")) {
    const int marker = n.integer("marker");
    if (marker < 1 || marker > 3) n.fail("marker", "expected 1, 2 or 3 (shoulder, elbow, tool)");
    o.marker = marker - 1;
  }
  if (n.has("rect")) {
    const std::vector<double> r = n.numbers("rect", 4);
    if (!(r[2] > 0 && r[3] > 0)) n.fail("rect", "expected [x, y, width, height] with a size > 0 [px]");
    o.rect = Eigen::AlignedBox2d(Vec2(r[0], r[1]), Vec2(r[0] + r[2], r[1] + r[3]));
  }
  if (o.marker < 0 && o.rect.isEmpty()) n.fail("", "expected `marker` or `rect`");
  o.from = n.number_or("from", o.from);
  o.to = n.number_or("to", o.to);
  if (!(o.to >= o.from)) n.fail("to", "expected to >= from");
  return o;
}

SyntheticCameraConfig load_synthetic(const ConfigNode& n) {
  n.expect_only({"noise_std", "exposure", "exposure_jitter", "latency", "frame_rate",
                 "motion_blur", "occlusion", "seed"});
  SyntheticCameraConfig s;
  s.noise_std = n.number_or("noise_std", s.noise_std);
  if (!(s.noise_std >= 0 && s.noise_std <= 50)) n.fail("noise_std", "expected 0..50 grey levels");
  s.exposure = n.number_or("exposure", s.exposure);
  if (!(s.exposure >= 0 && s.exposure <= 0.1)) n.fail("exposure", "expected 0..0.1 s");
  s.exposure_jitter = n.number_or("exposure_jitter", s.exposure_jitter);
  if (!(s.exposure_jitter >= 0 && s.exposure_jitter <= 0.5)) {
    n.fail("exposure_jitter", "expected 0..0.5 (relative std of the brightness)");
  }
  s.latency = n.number_or("latency", s.latency);
  if (!(s.latency >= 0 && s.latency <= 1)) n.fail("latency", "expected 0..1 s");
  s.frame_rate = n.positive_or("frame_rate", s.frame_rate);
  if (s.frame_rate > 10000) n.fail("frame_rate", "expected <= 10000 frames/s");
  if (s.exposure > 1.0 / s.frame_rate) {
    n.fail("exposure", "expected an exposure no longer than the frame period 1/frame_rate");
  }
  s.motion_blur = n.boolean_or("motion_blur", s.motion_blur);
  if (auto o = n.optional_child("occlusion")) s.occlusion = load_occlusion(*o);
  const int seed = n.integer_or("seed", static_cast<int>(s.seed));
  if (seed < 0) n.fail("seed", "expected >= 0");
  s.seed = static_cast<std::uint64_t>(seed);
  return s;
}

bool known_source(const std::string& s) {
  for (const char* prefix : {"v4l2:", "aravis:", "file:", "gst:"}) {
    if (s.rfind(prefix, 0) == 0) return true;
  }
  return s == "synthetic";
}

}  // namespace

const char* to_string(LostMarkerPolicy policy) {
  switch (policy) {
    case LostMarkerPolicy::Hold:
      return "hold";
    case LostMarkerPolicy::Encoders:
      return "encoders";
    case LostMarkerPolicy::Stop:
      return "stop";
  }
  return "?";
}

CameraSetup load_camera_setup(const ConfigNode& n, const std::string& scene_dir) {
  n.expect_only({"calibration", "markers", "synthetic", "source", "on_lost", "max_blind",
                 "plane_homography"});
  CameraSetup c;
  if (n.has("plane_homography")) {
    if (n.has("calibration")) {
      n.fail("plane_homography",
             "give either a calibration file or a plane homography (the calibration has one)");
    }
    const std::vector<double> h = n.numbers("plane_homography", 9);
    const Eigen::Matrix3d H =
        Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(h.data());
    // Scale-free test: a homography is only defined up to scale, so compare det with |H|^3.
    const double norm = H.norm();
    if (!(std::abs(H.determinant()) > 1e-12 * norm * norm * norm)) {
      n.fail("plane_homography",
             "expected an invertible 3x3 matrix (row-major), got a singular one");
    }
    c.plane_homography = H;
  }
  if (n.has("calibration")) {
    c.calibration_file = n.string("calibration");
    std::filesystem::path file(c.calibration_file);
    if (file.is_relative() && !scene_dir.empty()) file = std::filesystem::path(scene_dir) / file;
    try {
      c.model = read_camera_file(file.string());
    } catch (const ConfigError& e) {
      n.fail("calibration", e.what());
    }
    if (!c.model.extrinsics_known) {
      n.fail("calibration", file.string() +
                                " has no pose of the arm's plane (calibrate with --plane-image)");
    }
    c.plane_homography = c.model.plane_homography(0);
  }
  if (auto m = n.optional_child("markers")) c.markers = load_markers(*m);
  if (auto s = n.optional_child("synthetic")) c.synthetic = load_synthetic(*s);
  c.source = n.string_or("source", c.source);
  if (!known_source(c.source)) {
    n.fail("source", "expected synthetic, v4l2:DEV, aravis:NAME, file:GLOB or gst:PIPELINE, got '" +
                         c.source + "'");
  }
  const std::string lost = n.choice_or("on_lost", {"hold", "encoders", "stop"}, "hold");
  c.on_lost = lost == "encoders" ? LostMarkerPolicy::Encoders
              : lost == "stop"   ? LostMarkerPolicy::Stop
                                 : LostMarkerPolicy::Hold;
  c.max_blind = n.positive_or("max_blind", c.max_blind);
  if (!(c.max_blind <= 10.0)) n.fail("max_blind", "expected 0 < max_blind <= 10 s");
  return c;
}

std::array<Eigen::Vector3d, 3> marker_positions(const RobotParams& model, const MarkerLayout& m,
                                                const Vec2& q) {
  const JointPoints j = joint_points(model, q);
  // Unit vectors along each link and to its left (as seen from the camera, z towards it).
  const Vec2 along1(-std::sin(q[0]), std::cos(q[0]));
  const Vec2 along2(-std::sin(q[0] + q[1]), std::cos(q[0] + q[1]));
  const Vec2 left1(-along1.y(), along1.x()), left2(-along2.y(), along2.x());
  const Vec2 centres[3] = {
      j.shoulder + m.offsets[0].x() * along1 + m.offsets[0].y() * left1,
      j.elbow + m.offsets[1].x() * along2 + m.offsets[1].y() * left2,
      j.tool + m.offsets[2].x() * along2 + m.offsets[2].y() * left2,
  };
  std::array<Eigen::Vector3d, 3> out;
  for (std::size_t i = 0; i < 3; ++i) {
    out[i] = Eigen::Vector3d(centres[i].x(), centres[i].y(), m.plane_offset);
  }
  return out;
}

}  // namespace armop::vision
