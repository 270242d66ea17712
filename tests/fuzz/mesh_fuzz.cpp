// The obstacle mesh loader (planner/collision.hpp: assimp from memory, node transforms, degenerate
// faces dropped) on arbitrary bytes. The first byte picks the format the file name would pick;
// the rest is the file. Promised: MeshError or a mesh whose triangles index its vertices and whose
// vertices are finite.
#include <cmath>

#include "armop/planner/collision.hpp"
#include "fuzz_target.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const char* const kFormats[] = {".stl",  ".obj", ".ply", ".off",
                                         ".gltf", ".glb", ".dae", ".3ds"};
  constexpr std::size_t kCount = sizeof kFormats / sizeof kFormats[0];
  if (size < 1) return 0;
  const std::string ext = kFormats[data[0] % kCount];
  try {
    const armop::planner::LoadedMesh m = armop::planner::load_mesh_bytes(
        armop::fuzz::text_of(data + 1, size - 1), ext, "fuzz" + ext);
    const auto n = static_cast<int>(m.mesh.vertices.size());
    for (const auto& t : m.mesh.triangles) {
      for (int i : t) ARMOP_FUZZ_CHECK(i >= 0 && i < n);
    }
    for (const auto& v : m.mesh.vertices) ARMOP_FUZZ_CHECK(v.allFinite());
    (void)armop::planner::is_closed(m.mesh);
  } catch (const armop::planner::MeshError&) {
  }
  return 0;
}
