// The calibration-file loader (vision/camera_model.hpp: read_camera_file, an OpenCV FileStorage
// YAML/XML/JSON camera file -> CameraModel) on arbitrary bytes, written to a file as the loader
// takes a path. Promised: a CameraModel whose every number is usable (positive image size and
// focal lengths, finite principal point and distortion, a rotation when the extrinsics are given)
// or a ConfigError naming the file, never another exception or a crash.
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "armop/model/config_reader.hpp"
#include "armop/vision/camera_model.hpp"
#include "fuzz_target.hpp"

namespace {

const std::string& input_path() {
  static const std::string path = [] {
    char tmpl[] = "/tmp/armop-calibration-fuzz-XXXXXX";
    if (::mkdtemp(tmpl) == nullptr) armop::fuzz::violated("mkdtemp failed");
    static const std::string dir = tmpl;
    std::atexit([] { std::filesystem::remove_all(dir); });
    return dir + "/camera.yaml";
  }();
  return path;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = input_path();
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) armop::fuzz::violated("cannot write the input file");
  if (size > 0 && std::fwrite(data, 1, size, f) != size) armop::fuzz::violated("short write");
  std::fclose(f);
  try {
    const armop::vision::CameraModel m = armop::vision::read_camera_file(path);
    if (std::getenv("ARMOP_FUZZ_TRACE") != nullptr) std::fprintf(stderr, "  read\n");
    const armop::vision::Intrinsics& k = m.intrinsics;
    ARMOP_FUZZ_CHECK(k.width > 0 && k.height > 0);
    ARMOP_FUZZ_CHECK(std::isfinite(k.fx) && std::isfinite(k.fy) && k.fx > 0 && k.fy > 0);
    ARMOP_FUZZ_CHECK(std::isfinite(k.cx) && std::isfinite(k.cy));
    for (double d : k.distortion) ARMOP_FUZZ_CHECK(std::isfinite(d));
    if (m.extrinsics_known) {
      ARMOP_FUZZ_CHECK(m.R.allFinite() && m.t.allFinite());
      ARMOP_FUZZ_CHECK(std::abs(m.R.determinant() - 1.0) < 1e-3);
    }
  } catch (const armop::ConfigError& e) {
    if (std::getenv("ARMOP_FUZZ_TRACE") != nullptr) std::fprintf(stderr, "  %s\n", e.what());
    ARMOP_FUZZ_CHECK(std::string(e.what()).find(path) != std::string::npos);
  }
  return 0;
}
