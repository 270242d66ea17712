// The scene loader (server/scene.hpp: YAML -> every section, validated) on arbitrary bytes.
// Promised: a Scene or ConfigError, never another exception or a crash. The input is named as a
// file in the repository's scene directory so that an `obstacles:` mesh such as meshes/rock.stl
// resolves as it does for the real scene (and a typo in it is a ConfigError like any other).
#include "armop/model/config_reader.hpp"
#include "armop/server/scene.hpp"
#include "fuzz_target.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string name =
      std::string(ARMOP_SOURCE_DIR) + "/scenes/powercube-2dof/fuzz.yaml";
  try {
    const armop::Scene scene = armop::parse_scene(armop::fuzz::text_of(data, size), name);
    (void)scene;
  } catch (const armop::ConfigError&) {
  }
  return 0;
}
