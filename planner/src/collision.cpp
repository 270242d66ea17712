#include "armop/planner/collision.hpp"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/geometry/shape/box.h>
#include <fcl/geometry/shape/capsule.h>
#include <fcl/geometry/shape/cylinder.h>
#include <fcl/geometry/shape/sphere.h>
#include <fcl/math/bv/OBBRSS.h>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/collision_object.h>
#include <fcl/narrowphase/distance.h>
#include <limits>
#include <map>

#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"

namespace armop::planner {

double ArmCollisionGeometry::slab_half_thickness() const {
  return std::max({link_radius[0], link_radius[1], tool_radius}) + margin;
}

void ArmCollisionGeometry::validate() const {
  const auto check = [](double v, const char* what) {
    if (!(v >= 0.0) || !std::isfinite(v) || v > 1.0) {
      throw Error(ErrorKind::InvalidRequest, what,
                  std::string(what) + ": expected 0 <= value <= 1 m, got " + std::to_string(v));
    }
  };
  check(link_radius[0], "link_radius[0]");
  check(link_radius[1], "link_radius[1]");
  check(tool_radius, "tool_radius");
  if (!(margin > 0.0) || !(margin <= 0.5)) {
    throw Error(ErrorKind::InvalidRequest, "margin",
                "margin: expected 0 < value <= 0.5 m, got " + std::to_string(margin));
  }
}

const char* to_string(ObstacleKind kind) {
  switch (kind) {
    case ObstacleKind::kMesh: return "mesh";
    case ObstacleKind::kBox: return "box";
    case ObstacleKind::kCylinder: return "cylinder";
    case ObstacleKind::kSphere: return "sphere";
  }
  return "?";
}

const char* to_string(ArmPart part) {
  switch (part) {
    case ArmPart::kLink1: return "link 1";
    case ArmPart::kLink2: return "link 2";
    case ArmPart::kTool: return "the tool";
  }
  return "?";
}

Eigen::Isometry3d ObstacleSpec::pose() const {
  const Eigen::Vector3d r = rpy_deg * (RobotParams::kPi / 180.0);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(r.z(), Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(r.y(), Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(r.x(), Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = position;
  return T;
}

double Obstacle::plane_distance() const {
  if (bounds.min().z() > 0.0) return bounds.min().z();
  if (bounds.max().z() < 0.0) return -bounds.max().z();
  return 0.0;
}

// --- mesh files -----------------------------------------------------------------------------

namespace {

void collect(const aiScene* scene, const aiNode* node, const aiMatrix4x4& parent,
             std::map<std::array<double, 3>, int>& index, LoadedMesh& out) {
  const aiMatrix4x4 T = parent * node->mTransformation;
  for (unsigned m = 0; m < node->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[node->mMeshes[m]];
    std::vector<int> ids(mesh->mNumVertices);
    for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
      const aiVector3D p = T * mesh->mVertices[v];
      const std::array<double, 3> key{p.x, p.y, p.z};
      const auto [it, fresh] = index.try_emplace(key, static_cast<int>(out.mesh.vertices.size()));
      if (fresh) out.mesh.vertices.emplace_back(p.x, p.y, p.z);
      ids[v] = it->second;
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) {
        ++out.dropped_non_triangles;
        continue;
      }
      out.mesh.triangles.push_back({ids[face.mIndices[0]], ids[face.mIndices[1]],
                                    ids[face.mIndices[2]]});
    }
  }
  for (unsigned c = 0; c < node->mNumChildren; ++c) collect(scene, node->mChildren[c], T, index, out);
}

// Drops zero-area triangles (relative to the mesh's size).
std::size_t drop_degenerate(TriangleMesh& mesh) {
  Eigen::AlignedBox3d box;
  for (const auto& v : mesh.vertices) box.extend(v);
  const double diag = box.isEmpty() ? 0.0 : box.diagonal().norm();
  const double min_area2 = 1e-12 * diag * diag;
  const std::size_t before = mesh.triangles.size();
  std::erase_if(mesh.triangles, [&](const std::array<int, 3>& t) {
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return true;
    const Eigen::Vector3d n = (mesh.vertices[t[1]] - mesh.vertices[t[0]])
                                  .cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    return !(n.norm() > min_area2);
  });
  return before - mesh.triangles.size();
}

}  // namespace

namespace {

// What both loaders do once assimp has a scene: flatten the node tree, drop what is not a usable
// triangle, refuse a file that leaves none. `name` is the file (or buffer) the messages name.
LoadedMesh mesh_of_scene(const aiScene* scene, const Assimp::Importer& importer,
                         const std::string& name) {
  if (scene == nullptr || scene->mRootNode == nullptr ||
      (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE) != 0) {
    const std::string why = importer.GetErrorString();
    throw MeshError(name + ": cannot be read as a mesh" + (why.empty() ? "" : ": " + why));
  }
  LoadedMesh out;
  std::map<std::array<double, 3>, int> index;
  collect(scene, scene->mRootNode, aiMatrix4x4(), index, out);
  out.dropped_degenerate = drop_degenerate(out.mesh);
  if (out.mesh.triangles.empty()) {
    throw MeshError(name + ": the file contains no triangles" +
                    (out.dropped_degenerate > 0
                         ? " (" + std::to_string(out.dropped_degenerate) + " degenerate dropped)"
                         : std::string()));
  }
  return out;
}

void require_supported(const Assimp::Importer& importer, const std::string& ext,
                       const std::string& name) {
  if (ext.empty() || !importer.IsExtensionSupported(ext)) {
    throw MeshError(name + ": unsupported mesh format '" + ext +
                    "' (assimp reads STL, OBJ, PLY, COLLADA .dae, glTF 2.0 .gltf/.glb, 3DS, ...)");
  }
}

}  // namespace

// ValidateDataStructure runs before the other steps and refuses a scene whose faces index
// vertices it does not have: without it assimp 5.2's triangulation asserts (aborts the process)
// on such a file (an OFF face naming vertex 10 of 4, found by the mesh fuzz target).
constexpr unsigned kImportSteps = aiProcess_ValidateDataStructure | aiProcess_Triangulate;

LoadedMesh load_mesh_file(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw MeshError(path + ": no such file");
  if (!std::filesystem::is_regular_file(path, ec)) throw MeshError(path + ": not a regular file");
  Assimp::Importer importer;
  require_supported(importer, std::filesystem::path(path).extension().string(), path);
  return mesh_of_scene(importer.ReadFile(path, kImportSteps), importer, path);
}

LoadedMesh load_mesh_bytes(std::string_view bytes, const std::string& extension,
                           const std::string& source_name) {
  Assimp::Importer importer;
  require_supported(importer, extension, source_name);
  if (bytes.empty()) throw MeshError(source_name + ": the file is empty");
  // assimp's hint is the extension without its dot.
  const std::string hint = extension.substr(extension.front() == '.' ? 1 : 0);
  return mesh_of_scene(importer.ReadFileFromMemory(bytes.data(), bytes.size(),
                                                   kImportSteps, hint.c_str()),
                       importer, source_name);
}

// --- obstacles ------------------------------------------------------------------------------

namespace {

TriangleMesh box_mesh(const Eigen::Vector3d& size) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) {
    m.vertices.emplace_back((i & 1 ? 0.5 : -0.5) * size.x(), (i & 2 ? 0.5 : -0.5) * size.y(),
                            (i & 4 ? 0.5 : -0.5) * size.z());
  }
  // Two triangles per face, outward normals.
  m.triangles = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                 {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  return m;
}

TriangleMesh cylinder_mesh(double r, double length, int n = 48) {
  TriangleMesh m;
  for (int k = 0; k < n; ++k) {
    const double a = 2.0 * RobotParams::kPi * k / n;
    m.vertices.emplace_back(r * std::cos(a), r * std::sin(a), -0.5 * length);
    m.vertices.emplace_back(r * std::cos(a), r * std::sin(a), 0.5 * length);
  }
  const int bottom = static_cast<int>(m.vertices.size());
  m.vertices.emplace_back(0.0, 0.0, -0.5 * length);
  m.vertices.emplace_back(0.0, 0.0, 0.5 * length);
  for (int k = 0; k < n; ++k) {
    const int a0 = 2 * k, a1 = 2 * k + 1, b0 = 2 * ((k + 1) % n), b1 = b0 + 1;
    m.triangles.push_back({a0, b0, a1});
    m.triangles.push_back({a1, b0, b1});
    m.triangles.push_back({bottom, b0, a0});
    m.triangles.push_back({bottom + 1, a1, b1});
  }
  return m;
}

TriangleMesh sphere_mesh(double r, int rings = 16, int sectors = 32) {
  TriangleMesh m;
  m.vertices.emplace_back(0.0, 0.0, -r);
  for (int i = 1; i < rings; ++i) {
    const double phi = -0.5 * RobotParams::kPi + RobotParams::kPi * i / rings;
    for (int k = 0; k < sectors; ++k) {
      const double a = 2.0 * RobotParams::kPi * k / sectors;
      m.vertices.emplace_back(r * std::cos(phi) * std::cos(a), r * std::cos(phi) * std::sin(a),
                              r * std::sin(phi));
    }
  }
  m.vertices.emplace_back(0.0, 0.0, r);
  const int top = static_cast<int>(m.vertices.size()) - 1;
  const auto at = [&](int ring, int k) { return 1 + (ring - 1) * sectors + (k % sectors); };
  for (int k = 0; k < sectors; ++k) {
    m.triangles.push_back({0, at(1, k + 1), at(1, k)});
    m.triangles.push_back({top, at(rings - 1, k), at(rings - 1, k + 1)});
    for (int i = 1; i + 1 < rings; ++i) {
      m.triangles.push_back({at(i, k), at(i, k + 1), at(i + 1, k)});
      m.triangles.push_back({at(i + 1, k), at(i, k + 1), at(i + 1, k + 1)});
    }
  }
  return m;
}

}  // namespace

bool is_closed(const TriangleMesh& mesh) {
  std::map<std::pair<int, int>, int> uses;
  for (const auto& t : mesh.triangles) {
    for (int e = 0; e < 3; ++e) {
      const int a = t[e], b = t[(e + 1) % 3];
      ++uses[{std::min(a, b), std::max(a, b)}];
    }
  }
  return !uses.empty() &&
         std::all_of(uses.begin(), uses.end(), [](const auto& kv) { return kv.second == 2; });
}

Obstacle make_obstacle(const ObstacleSpec& spec) {
  Obstacle o;
  o.spec = spec;
  switch (spec.kind) {
    case ObstacleKind::kMesh: {
      LoadedMesh loaded = load_mesh_file(spec.mesh_path);
      o.surface = std::move(loaded.mesh);
      o.dropped_degenerate = loaded.dropped_degenerate;
      for (auto& v : o.surface.vertices) v = v.cwiseProduct(spec.scale);
      o.closed = is_closed(o.surface);
      break;
    }
    case ObstacleKind::kBox: o.surface = box_mesh(spec.box); break;
    case ObstacleKind::kCylinder: o.surface = cylinder_mesh(spec.radius, spec.length); break;
    case ObstacleKind::kSphere: o.surface = sphere_mesh(spec.radius); break;
  }
  if (spec.kind != ObstacleKind::kMesh) o.closed = true;
  const Eigen::Isometry3d T = spec.pose();
  for (auto& v : o.surface.vertices) {
    v = T * v;
    o.bounds.extend(v);
  }
  if (spec.kind == ObstacleKind::kSphere) {  // exact bounds, not the tessellation's
    o.bounds = Eigen::AlignedBox3d(spec.position - Eigen::Vector3d::Constant(spec.radius),
                                   spec.position + Eigen::Vector3d::Constant(spec.radius));
  }
  return o;
}

// --- geometry helpers -----------------------------------------------------------------------

namespace {

// Moeller-Trumbore; returns whether the ray p + t d (t > 0) crosses the triangle, and sets
// `ambiguous` when it passes within a hair of an edge or a vertex.
bool ray_hits(const Eigen::Vector3d& p, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
              const Eigen::Vector3d& b, const Eigen::Vector3d& c, bool& ambiguous) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d h = d.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-14 * e1.norm() * e2.norm()) return false;  // parallel
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = p - a;
  const double u = inv * s.dot(h);
  const Eigen::Vector3d qv = s.cross(e1);
  const double v = inv * d.dot(qv);
  const double t = inv * e2.dot(qv);
  constexpr double kEps = 1e-9;
  if (u < -kEps || v < -kEps || u + v > 1.0 + kEps || t <= 0.0) return false;
  if (u < kEps || v < kEps || u + v > 1.0 - kEps) ambiguous = true;
  return true;
}

}  // namespace

bool point_inside_mesh(const TriangleMesh& mesh, const Eigen::Vector3d& p) {
  // Directions with no special alignment to the axes; a ray that grazes an edge is retried.
  static const std::array<Eigen::Vector3d, 5> kDirections = {
      Eigen::Vector3d(0.5773, 0.6212, 0.5298), Eigen::Vector3d(-0.7071, 0.3162, 0.6325),
      Eigen::Vector3d(0.2673, -0.8018, 0.5345), Eigen::Vector3d(-0.3015, -0.3015, -0.9045),
      Eigen::Vector3d(0.8729, 0.2182, -0.4364)};
  int votes_inside = 0, votes = 0;
  for (const auto& dir : kDirections) {
    const Eigen::Vector3d d = dir.normalized();
    bool ambiguous = false;
    int crossings = 0;
    for (const auto& t : mesh.triangles) {
      if (ray_hits(p, d, mesh.vertices[t[0]], mesh.vertices[t[1]], mesh.vertices[t[2]],
                   ambiguous)) {
        ++crossings;
      }
    }
    if (ambiguous) continue;
    ++votes;
    if (crossings % 2 == 1) ++votes_inside;
    if (votes == 3) break;
  }
  return votes > 0 && 2 * votes_inside > votes;
}

std::vector<std::vector<Vec2>> slab_cross_section(const TriangleMesh& mesh, double h) {
  std::vector<std::vector<Vec2>> out;
  const auto clip = [](const std::vector<Eigen::Vector3d>& poly, double sign, double h) {
    // Keeps sign * z <= h.
    std::vector<Eigen::Vector3d> res;
    for (std::size_t i = 0; i < poly.size(); ++i) {
      const Eigen::Vector3d& a = poly[i];
      const Eigen::Vector3d& b = poly[(i + 1) % poly.size()];
      const double fa = sign * a.z() - h, fb = sign * b.z() - h;
      if (fa <= 0.0) res.push_back(a);
      if ((fa < 0.0 && fb > 0.0) || (fa > 0.0 && fb < 0.0)) res.push_back(a + (b - a) * (fa / (fa - fb)));
    }
    return res;
  };
  for (const auto& t : mesh.triangles) {
    std::vector<Eigen::Vector3d> poly = {mesh.vertices[t[0]], mesh.vertices[t[1]],
                                         mesh.vertices[t[2]]};
    poly = clip(poly, 1.0, h);
    if (poly.size() >= 3) poly = clip(poly, -1.0, h);
    if (poly.size() < 3) continue;
    std::vector<Vec2> flat;
    for (const auto& v : poly) flat.emplace_back(v.x(), v.y());
    out.push_back(std::move(flat));
  }
  return out;
}

// --- FCL ------------------------------------------------------------------------------------

struct CollisionWorld::FclScene {
  std::vector<std::shared_ptr<fcl::CollisionObjectd>> objects;
  /// Per obstacle: an axis-aligned box, whose distance to a part's axis is exact from its bounds.
  std::vector<bool> exact_box;
  std::shared_ptr<fcl::Capsuled> link1, link2;
  std::shared_ptr<fcl::Sphered> tool;
};

CollisionWorld::CollisionWorld(const RobotParams& robot, const ArmCollisionGeometry& arm,
                               std::vector<Obstacle> obstacles)
    : robot_(robot), arm_(arm), obstacles_(std::move(obstacles)), impl_(std::make_unique<FclScene>()) {
  arm_.validate();
  for (const Obstacle& o : obstacles_) {
    std::shared_ptr<fcl::CollisionGeometryd> geom;
    fcl::Transform3d pose = fcl::Transform3d::Identity();
    switch (o.spec.kind) {
      case ObstacleKind::kMesh: {
        auto bvh = std::make_shared<fcl::BVHModel<fcl::OBBRSSd>>();
        std::vector<fcl::Vector3d> v(o.surface.vertices.begin(), o.surface.vertices.end());
        std::vector<fcl::Triangle> t;
        t.reserve(o.surface.triangles.size());
        for (const auto& tri : o.surface.triangles) t.emplace_back(tri[0], tri[1], tri[2]);
        bvh->beginModel(static_cast<int>(t.size()), static_cast<int>(v.size()));
        bvh->addSubModel(v, t);
        bvh->endModel();
        geom = bvh;
        break;  // vertices are already in the world frame
      }
      case ObstacleKind::kBox:
        geom = std::make_shared<fcl::Boxd>(o.spec.box);
        pose = o.spec.pose();
        break;
      case ObstacleKind::kCylinder:
        geom = std::make_shared<fcl::Cylinderd>(o.spec.radius, o.spec.length);
        pose = o.spec.pose();
        break;
      case ObstacleKind::kSphere:
        geom = std::make_shared<fcl::Sphered>(o.spec.radius);
        pose = o.spec.pose();
        break;
    }
    auto obj = std::make_shared<fcl::CollisionObjectd>(geom, pose);
    obj->computeAABB();
    impl_->objects.push_back(std::move(obj));
    // Unrotated: the bounds are the box's own corners (the same sums as FCL's frame transform).
    impl_->exact_box.push_back(o.spec.kind == ObstacleKind::kBox &&
                               o.spec.pose().linear() == Eigen::Matrix3d::Identity());
  }
  impl_->link1 = std::make_shared<fcl::Capsuled>(arm_.link_radius[0], robot_.l1);
  impl_->link2 = std::make_shared<fcl::Capsuled>(arm_.link_radius[1], robot_.l2);
  impl_->tool = std::make_shared<fcl::Sphered>(arm_.tool_radius);
}

CollisionWorld::~CollisionWorld() = default;

namespace {

// Capsule frame: centred between a and b (in z = 0), its z axis along b - a.
fcl::Transform3d capsule_pose(const Vec2& a, const Vec2& b) {
  const Eigen::Vector3d d3(b.x() - a.x(), b.y() - a.y(), 0.0);
  const Eigen::Vector3d axis = d3.norm() > 0.0 ? d3.normalized() : Eigen::Vector3d::UnitX();
  fcl::Transform3d T = fcl::Transform3d::Identity();
  T.linear().col(0) = Eigen::Vector3d::UnitZ();
  T.linear().col(1) = axis.cross(Eigen::Vector3d::UnitZ());
  T.linear().col(2) = axis;
  T.translation() = Eigen::Vector3d(0.5 * (a.x() + b.x()), 0.5 * (a.y() + b.y()), 0.0);
  return T;
}

// Distance from the segment a-b in the plane z = 0 to an axis-aligned box: the z gap and the
// in-plane distance add in squares (the segment has z = 0 throughout); in the plane, a segment
// that misses the rectangle is nearest to it at one of its ends or at one of the corners.
double segment_box_distance(const Vec2& a, const Vec2& b, const Eigen::AlignedBox3d& box) {
  const double dz = std::max({0.0, box.min().z(), -box.max().z()});
  const Eigen::Vector2d lo = box.min().head<2>(), hi = box.max().head<2>();
  // Liang-Barsky: does the segment enter the rectangle?
  const Vec2 d = b - a;
  double t0 = 0.0, t1 = 1.0;
  bool hits = true;
  for (int k = 0; k < 2 && hits; ++k) {
    if (d[k] == 0.0) {
      hits = a[k] >= lo[k] && a[k] <= hi[k];
      continue;
    }
    double ta = (lo[k] - a[k]) / d[k], tb = (hi[k] - a[k]) / d[k];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    hits = t0 <= t1;
  }
  double d2 = 0.0;
  if (!hits) {
    const Eigen::AlignedBox2d rect(lo, hi);
    d2 = std::min(rect.squaredExteriorDistance(a), rect.squaredExteriorDistance(b));
    const double len2 = d.squaredNorm();
    for (const Vec2& c : {lo, hi, Vec2(lo.x(), hi.y()), Vec2(hi.x(), lo.y())}) {
      const double t = len2 > 0.0 ? std::clamp((c - a).dot(d) / len2, 0.0, 1.0) : 0.0;
      d2 = std::min(d2, (a + t * d - c).squaredNorm());
    }
  }
  return std::sqrt(d2 + dz * dz);
}

}  // namespace

namespace {

// The arm at one configuration: its parts as FCL objects, their axes (a capsule is its axis
// segment grown by its radius; the tool sphere its centre, a segment of zero length) and the
// point that tells inside from outside a closed mesh.
struct ArmAt {
  std::array<fcl::CollisionObjectd, 3> parts;
  std::array<std::pair<Vec2, Vec2>, 3> axes;
  Eigen::Vector3d probe;
  // Parts to query: the tool sphere lies inside link 2's capsule when it is no larger (it is
  // centred on the capsule's end), so it can never be nearer than link 2.
  std::size_t count = 3;
};

fcl::Transform3d at_point(const Vec2& p) {
  fcl::Transform3d T = fcl::Transform3d::Identity();
  T.translation() = Eigen::Vector3d(p.x(), p.y(), 0.0);
  return T;
}

// Obstacles nearest first by `key(i)` (a lower bound), so that pruning skips more.
template <class Key, class Visit>
void nearest_first(std::size_t n, const Key& key, const Visit& visit) {
  std::array<std::pair<double, std::size_t>, 16> small;
  std::vector<std::pair<double, std::size_t>> large;
  std::pair<double, std::size_t>* order = small.data();
  if (n > small.size()) {
    large.resize(n);
    order = large.data();
  }
  for (std::size_t i = 0; i < n; ++i) order[i] = {key(i), i};
  std::sort(order, order + n);
  for (std::size_t rank = 0; rank < n; ++rank) visit(order[rank].second);
}

// FCL's distance between an arm part and an obstacle, reduced by `tolerance` (a lower bound
// within it), 0 in contact (GJK's distance is not defined there; a collision query makes sure
// and gives the contact point). The nearest points go to `result`.
double fcl_distance(const fcl::CollisionObjectd& part, const fcl::CollisionObjectd& obstacle,
                    double tolerance, fcl::DistanceResultd& result) {
  fcl::DistanceRequestd request(true, false, 0.0, tolerance,
                                tolerance > 0.0 ? 0.01 * tolerance : 1e-9, fcl::GST_INDEP);
  fcl::distance(&part, &obstacle, request, result);
  if (result.min_distance > 0.0) return std::max(0.0, result.min_distance - tolerance);
  fcl::CollisionRequestd creq(1, true);
  fcl::CollisionResultd cres;
  fcl::collide(&part, &obstacle, creq, cres);
  if (cres.numContacts() > 0) {
    result.nearest_points[0] = result.nearest_points[1] = cres.getContact(0).pos;
  }
  return 0.0;
}

}  // namespace

struct CollisionWorld::Query {
  const CollisionWorld& world;
  ArmAt arm;
  std::array<double, 3> radii;

  Query(const CollisionWorld& w, const Vec2& q)
      : world(w),
        arm(make_arm(w, q)),
        radii{w.arm_.link_radius[0], w.arm_.link_radius[1], w.arm_.tool_radius} {}

  static ArmAt make_arm(const CollisionWorld& w, const Vec2& q) {
    const JointPoints jp = joint_points(w.robot_, q);
    return ArmAt{{fcl::CollisionObjectd(w.impl_->link1, capsule_pose(jp.shoulder, jp.elbow)),
                  fcl::CollisionObjectd(w.impl_->link2, capsule_pose(jp.elbow, jp.tool)),
                  fcl::CollisionObjectd(w.impl_->tool, at_point(jp.tool))},
                 {std::pair{jp.shoulder, jp.elbow}, std::pair{jp.elbow, jp.tool},
                  std::pair{jp.tool, jp.tool}},
                 Eigen::Vector3d(jp.elbow.x(), jp.elbow.y(), 0.0),
                 w.arm_.tool_radius <= w.arm_.link_radius[1] ? 2u : 3u};
  }
  // A part's distance to an obstacle's axis-aligned bounds: a lower bound on its exact distance,
  // and the exact distance itself (when positive) for an axis-aligned box.
  [[nodiscard]] double lower_bound(std::size_t p, std::size_t i) const {
    // Less a picometre: the bounds' corners are rounded sums, as FCL's own frame transform is.
    constexpr double kRounding = 1e-12;
    return segment_box_distance(arm.axes[p].first, arm.axes[p].second,
                                world.obstacles_[i].bounds) -
           radii[p] - kRounding;
  }
  [[nodiscard]] bool exact_from_bounds(std::size_t i) const { return world.impl_->exact_box[i]; }
  // Whether the arm is wholly inside the closed mesh i, given that no part touches it: the arm
  // is connected, so one of its points tells which side it is on.
  [[nodiscard]] bool inside(std::size_t i) const {
    const Obstacle& o = world.obstacles_[i];
    return o.spec.kind == ObstacleKind::kMesh && o.closed && o.bounds.contains(arm.probe) &&
           point_inside_mesh(o.surface, arm.probe);
  }
};

Clearance CollisionWorld::clearance(const Vec2& q, double tolerance, double enough) const {
  Clearance best;
  best.distance = std::numeric_limits<double>::infinity();
  best.obstacle = obstacles_.size();
  if (obstacles_.empty()) return best;
  const Query query(*this, q);
  const auto keep = [&](double d, std::size_t i, std::size_t p, const Eigen::Vector3d& arm_point,
                        const Eigen::Vector3d& obstacle_point, bool inside, bool bounded) {
    best.part_distance[p] = std::min(best.part_distance[p], d);
    if (!(d < best.distance)) return;
    best.bounded = bounded;
    best.distance = d;
    best.obstacle = i;
    best.part = static_cast<ArmPart>(p);
    best.arm_point = arm_point;
    best.obstacle_point = obstacle_point;
    best.inside = inside;
  };
  const Eigen::Vector3d unknown = Eigen::Vector3d::Constant(std::nan(""));
  const auto obstacle_bound = [&](std::size_t i) {
    double lower = std::numeric_limits<double>::infinity();
    for (std::size_t p = 0; p < query.arm.count; ++p) lower = std::min(lower, query.lower_bound(p, i));
    return lower;
  };
  nearest_first(obstacles_.size(), obstacle_bound, [&](std::size_t i) {
    double obstacle_min = std::numeric_limits<double>::infinity();
    for (std::size_t p = 0; p < query.arm.count; ++p) {
      const double lower = query.lower_bound(p, i);
      // Pairs that cannot beat the best so far, or that are `enough` away, skip FCL; with a
      // tolerance (the planner's checks, which ask for no contact points) so does an
      // axis-aligned box, whose bound is exact.
      if (lower > 0.0 && (lower >= best.distance || lower >= enough ||
                          (tolerance > 0.0 && query.exact_from_bounds(i)))) {
        obstacle_min = std::min(obstacle_min, lower);
        // No contact to name but the pair.
        keep(lower, i, p, unknown, unknown, false, !query.exact_from_bounds(i));
        continue;
      }
      fcl::DistanceResultd result;
      const double d =
          fcl_distance(query.arm.parts[p], *impl_->objects[i], tolerance, result);
      obstacle_min = std::min(obstacle_min, d);
      keep(d, i, p, result.nearest_points[0], result.nearest_points[1], false, false);
    }
    if (obstacle_min > 0.0 && query.inside(i)) {
      for (std::size_t p = 1; p < query.arm.count; ++p) best.part_distance[p] = -obstacle_min;
      keep(-obstacle_min, i, 0, query.arm.probe, query.arm.probe, true, false);
    }
  });
  return best;
}

CollisionWorld::PartRates CollisionWorld::part_rates(const Vec2& dq) const {
  const double a = std::abs(dq[0]), b = std::abs(dq[1]);
  const double outer = a * robot_.reach() + b * robot_.l2;
  return {a * robot_.l1, outer, outer};
}

CollisionWorld::PartRates CollisionWorld::part_rates_per_radian() const {
  const double outer = std::hypot(robot_.reach(), robot_.l2);
  return {robot_.l1, outer, outer};
}

double CollisionWorld::free_advance(const Vec2& q, const PartRates& rates, double level,
                                    double tolerance, double horizon) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  if (obstacles_.empty()) return kInf;
  const Query query(*this, q);
  // The advancement a distance d of part p allows.
  const auto advance = [&](std::size_t p, double d) {
    if (d < level) return -kInf;
    return rates[p] > 0.0 ? (d - level) / rates[p] : kInf;
  };
  double best = kInf;
  const auto obstacle_bound = [&](std::size_t i) {
    double lower = kInf;
    for (std::size_t p = 0; p < query.arm.count; ++p) {
      lower = std::min(lower, advance(p, query.lower_bound(p, i)));
    }
    return lower;
  };
  nearest_first(obstacles_.size(), obstacle_bound, [&](std::size_t i) {
    if (best < 0.0) return;
    double obstacle_min = kInf;
    for (std::size_t p = 0; p < query.arm.count; ++p) {
      const double lower = query.lower_bound(p, i);
      double d = lower;
      // An axis-aligned box's bound is exact; a pair whose bound already allows the best
      // advancement so far, or the horizon, needs no more.
      if (!(lower > 0.0 && (query.exact_from_bounds(i) ||
                            advance(p, lower) >= std::min(best, horizon)))) {
        fcl::DistanceResultd result;
        d = fcl_distance(query.arm.parts[p], *impl_->objects[i], tolerance, result);
      }
      obstacle_min = std::min(obstacle_min, d);
      best = std::min(best, advance(p, d));
    }
    if (obstacle_min > 0.0 && query.inside(i)) best = -kInf;
  });
  return best;
}

bool CollisionWorld::in_collision(const Vec2& q) const {
  return clearance(q).distance < arm_.margin;
}

double CollisionWorld::sweep_bound(const Vec2& dq) const {
  const double r = std::max({arm_.link_radius[0], arm_.link_radius[1], arm_.tool_radius});
  return std::abs(dq[0]) * (robot_.reach() + r) + std::abs(dq[1]) * (robot_.l2 + r);
}

std::string CollisionWorld::describe(const Clearance& c) const {
  if (c.obstacle >= obstacles_.size()) return "no obstacle";
  char buf[512];
  const Eigen::Vector3d& p = c.obstacle_point;
  const std::string& name = obstacles_[c.obstacle].spec.name;
  if (c.inside) {
    std::snprintf(buf, sizeof buf,
                  "the arm is inside obstacle '%s' (elbow at (%.1f, %.1f, %.1f) mm, %.1f mm from "
                  "its surface)",
                  name.c_str(), p.x() * 1e3, p.y() * 1e3, p.z() * 1e3, -c.distance * 1e3);
  } else {
    std::snprintf(buf, sizeof buf,
                  "%s %s obstacle '%s' at (%.1f, %.1f, %.1f) mm (clearance %.1f mm, margin "
                  "%.1f mm)",
                  to_string(c.part), c.distance <= 0.0 ? "touches" : "comes too close to",
                  name.c_str(), p.x() * 1e3, p.y() * 1e3, p.z() * 1e3, c.distance * 1e3,
                  arm_.margin * 1e3);
  }
  return buf;
}

}  // namespace armop::planner
