#pragma once
// Small mesh files written by the tests themselves: an axis-aligned box of a given size centred at
// the origin in several formats, each with 12 triangles once triangulated.
#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace armop::test {

struct BoxCorners {
  std::vector<std::array<double, 3>> v;
  // Quads with outward normals (counter-clockwise seen from outside).
  std::vector<std::array<int, 4>> quads = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  explicit BoxCorners(double sx, double sy, double sz) {
    for (int i = 0; i < 8; ++i) {
      v.push_back({(i & 1 ? 0.5 : -0.5) * sx, (i & 2 ? 0.5 : -0.5) * sy, (i & 4 ? 0.5 : -0.5) * sz});
    }
  }
  std::vector<std::array<int, 3>> triangles(bool skip_first_face = false) const {
    std::vector<std::array<int, 3>> t;
    for (std::size_t f = skip_first_face ? 1 : 0; f < quads.size(); ++f) {
      const auto& q = quads[f];
      t.push_back({q[0], q[1], q[2]});
      t.push_back({q[0], q[2], q[3]});
    }
    return t;
  }
};

/// A fresh directory under the build tree for one test's files.
inline std::filesystem::path mesh_scratch_dir(const std::string& name) {
  const auto dir = std::filesystem::path(ARMOP_BINARY_DIR) / "test-scratch" / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

inline void write_text(const std::filesystem::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
}

/// ASCII STL; `open` leaves one face out (a surface with a hole, 10 triangles).
inline void write_box_stl_ascii(const std::filesystem::path& p, const BoxCorners& b,
                                bool open = false) {
  std::ostringstream s;
  s << "solid box\n";
  for (const auto& t : b.triangles(open)) {
    s << " facet normal 0 0 0\n  outer loop\n";
    for (int i : t) s << "   vertex " << b.v[i][0] << " " << b.v[i][1] << " " << b.v[i][2] << "\n";
    s << "  endloop\n endfacet\n";
  }
  s << "endsolid box\n";
  write_text(p, s.str());
}

/// Binary STL with one extra zero-area facet (dropped on loading).
inline void write_box_stl_binary(const std::filesystem::path& p, const BoxCorners& b) {
  std::string out(80, ' ');
  auto tris = b.triangles();
  tris.push_back({0, 0, 1});  // degenerate
  const std::uint32_t n = static_cast<std::uint32_t>(tris.size());
  out.append(reinterpret_cast<const char*>(&n), 4);
  for (const auto& t : tris) {
    const float normal[3] = {0, 0, 0};
    out.append(reinterpret_cast<const char*>(normal), 12);
    for (int i : t) {
      const float f[3] = {static_cast<float>(b.v[i][0]), static_cast<float>(b.v[i][1]),
                          static_cast<float>(b.v[i][2])};
      out.append(reinterpret_cast<const char*>(f), 12);
    }
    out.append(2, '\0');
  }
  write_text(p, out);
}

/// Wavefront OBJ with quad faces (triangulated on loading).
inline void write_box_obj(const std::filesystem::path& p, const BoxCorners& b) {
  std::ostringstream s;
  for (const auto& v : b.v) s << "v " << v[0] << " " << v[1] << " " << v[2] << "\n";
  for (const auto& q : b.quads) s << "f " << q[0] + 1 << " " << q[1] + 1 << " " << q[2] + 1 << " " << q[3] + 1 << "\n";
  write_text(p, s.str());
}

/// ASCII PLY with quads.
inline void write_box_ply(const std::filesystem::path& p, const BoxCorners& b) {
  std::ostringstream s;
  s << "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
       "property float z\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n";
  for (const auto& v : b.v) s << v[0] << " " << v[1] << " " << v[2] << "\n";
  for (const auto& q : b.quads) s << "4 " << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << "\n";
  write_text(p, s.str());
}

/// COLLADA with the box under a node translated by (tx, 0, 0).
inline void write_box_dae(const std::filesystem::path& p, const BoxCorners& b, double tx) {
  std::ostringstream pos, idx;
  for (const auto& v : b.v) pos << v[0] << " " << v[1] << " " << v[2] << " ";
  for (const auto& t : b.triangles()) idx << t[0] << " " << t[1] << " " << t[2] << " ";
  std::ostringstream s;
  s << R"(<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="meter" meter="1"/><up_axis>Y_UP</up_axis></asset>
  <library_geometries>
    <geometry id="box" name="box"><mesh>
      <source id="box-pos"><float_array id="box-pos-array" count="24">)"
    << pos.str() << R"(</float_array>
        <technique_common><accessor source="#box-pos-array" count="8" stride="3">
          <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
        </accessor></technique_common></source>
      <vertices id="box-vtx"><input semantic="POSITION" source="#box-pos"/></vertices>
      <triangles count="12"><input semantic="VERTEX" source="#box-vtx" offset="0"/><p>)"
    << idx.str() << R"(</p></triangles>
    </mesh></geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="scene"><node id="n" name="n"><translate>)"
    << tx << R"( 0 0</translate><instance_geometry url="#box"/></node></visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
)";
  write_text(p, s.str());
}

inline std::string base64(const std::string& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned n = (static_cast<unsigned char>(in[i]) << 16) |
                       (static_cast<unsigned char>(in[i + 1]) << 8) |
                       static_cast<unsigned char>(in[i + 2]);
    out += {k[(n >> 18) & 63], k[(n >> 12) & 63], k[(n >> 6) & 63], k[n & 63]};
  }
  if (i + 1 == in.size()) {
    const unsigned n = static_cast<unsigned char>(in[i]) << 16;
    out += {k[(n >> 18) & 63], k[(n >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    const unsigned n = (static_cast<unsigned char>(in[i]) << 16) |
                       (static_cast<unsigned char>(in[i + 1]) << 8);
    out += {k[(n >> 18) & 63], k[(n >> 12) & 63], k[(n >> 6) & 63], '='};
  }
  return out;
}

/// glTF 2.0 with an embedded buffer, the mesh under a node with a translation (tx, 0, 0).
inline void write_box_gltf(const std::filesystem::path& p, const BoxCorners& b, double tx) {
  std::string buf;
  for (const auto& v : b.v) {
    for (double c : v) {
      const float f = static_cast<float>(c);
      buf.append(reinterpret_cast<const char*>(&f), 4);
    }
  }
  const std::size_t index_offset = buf.size();  // 96
  for (const auto& t : b.triangles()) {
    for (int i : t) {
      const std::uint16_t u = static_cast<std::uint16_t>(i);
      buf.append(reinterpret_cast<const char*>(&u), 2);
    }
  }
  double lo[3] = {1e9, 1e9, 1e9}, hi[3] = {-1e9, -1e9, -1e9};
  for (const auto& v : b.v) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], v[k]);
      hi[k] = std::max(hi[k], v[k]);
    }
  }
  std::ostringstream s;
  s << R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],)"
    << R"("nodes":[{"mesh":0,"translation":[)" << tx << R"(,0,0]}],)"
    << R"("meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],)"
    << R"("buffers":[{"byteLength":)" << buf.size()
    << R"(,"uri":"data:application/octet-stream;base64,)" << base64(buf) << R"("}],)"
    << R"("bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":)" << index_offset
    << R"(},{"buffer":0,"byteOffset":)" << index_offset << R"(,"byteLength":)"
    << buf.size() - index_offset << R"(}],)"
    << R"("accessors":[{"bufferView":0,"componentType":5126,"count":8,"type":"VEC3","min":[)"
    << lo[0] << "," << lo[1] << "," << lo[2] << R"(],"max":[)" << hi[0] << "," << hi[1] << ","
    << hi[2] << R"(]},{"bufferView":1,"componentType":5123,"count":36,"type":"SCALAR"}]})";
  write_text(p, s.str());
}

}  // namespace armop::test
