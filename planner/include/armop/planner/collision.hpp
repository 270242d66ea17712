#pragma once
// Obstacles around the arm and the arm's own collision geometry (issue 10).
//
// World frame: x right, y up, z towards the camera; the arm moves in z = 0. The arm is two
// capsules (shoulder-elbow with link_radius[0], elbow-tool with link_radius[1]) and a sphere at
// the tool centre point. Obstacles are triangle meshes (loaded with assimp, node transforms
// applied, triangulated, degenerate faces dropped; FCL BVH of OBBRSS) or primitives (FCL box,
// cylinder with its axis along z, sphere), each placed by scale, position and roll-pitch-yaw.
//
// A mesh is a surface: FCL reports no contact for an arm entirely inside it. A mesh whose edges
// are each shared by exactly two triangles is closed; for those the arm's inside is tested by ray
// parity, and an arm inside counts as a collision (clearance negative).
//
// Clearance is the minimum distance between the arm and any obstacle [m]; a configuration is in
// collision when its clearance is below the margin. Allocation: everything allocates (planning
// and setup code). Thread safety: a CollisionWorld is immutable; its const queries may run on
// several threads at once.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "armop/model/error.hpp"
#include "armop/model/robot_params.hpp"

namespace armop::planner {

/// The arm's geometry for collision checking (scene key robot.collision).
struct ArmCollisionGeometry {
  Vec2 link_radius{0.05, 0.045};  ///< capsule radius of link 1 and link 2 [m], >= 0
  double tool_radius = 0.03;      ///< sphere at the tool centre point [m], >= 0
  double margin = 0.01;           ///< required clearance [m], > 0
  /// Half thickness of the slab the arm sweeps: the largest radius plus the margin [m].
  [[nodiscard]] double slab_half_thickness() const;
  /// Throws Error{InvalidRequest} naming a bad value.
  void validate() const;
};

/// A mesh in the world frame.
struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> triangles;
};

/// A mesh file as loaded: triangles in the file's units, node transforms applied.
struct LoadedMesh {
  TriangleMesh mesh;
  std::size_t dropped_degenerate = 0;  ///< zero-area faces left out
  std::size_t dropped_non_triangles = 0;  ///< points and lines left out
};

/// A mesh that cannot be used: missing, unreadable, corrupt, unsupported or without triangles.
/// InvalidInput on `field`: "mesh" unless the caller names the obstacle.
class MeshError : public Error {
 public:
  explicit MeshError(const std::string& message, std::string field = "mesh")
      : Error(ErrorKind::InvalidInput, std::move(field), message) {}
};

/// Reads any format assimp supports (STL, OBJ, PLY, COLLADA, glTF 2.0, 3DS, ...). Throws MeshError
/// with a sentence naming the file.
[[nodiscard]] LoadedMesh load_mesh_file(const std::string& path);
/// The same from bytes in memory (single-file formats only: an OBJ's .mtl or a glTF's external
/// buffers cannot be found). `extension` (".stl", ".obj", ...) picks the format the way the file
/// name would; messages name `source_name`. Throws MeshError.
[[nodiscard]] LoadedMesh load_mesh_bytes(std::string_view bytes, const std::string& extension,
                                         const std::string& source_name);

enum class ObstacleKind { kMesh, kBox, kCylinder, kSphere };
[[nodiscard]] const char* to_string(ObstacleKind kind);

/// One entry of the scene's `obstacles:` list.
struct ObstacleSpec {
  std::string name;
  ObstacleKind kind = ObstacleKind::kBox;
  std::string mesh_path;                         ///< kMesh: the file (already resolved)
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();  ///< kMesh: file units -> metres, per axis
  Eigen::Vector3d box = Eigen::Vector3d::Zero();    ///< kBox: full side lengths [m]
  double radius = 0.0;  ///< kCylinder, kSphere [m]
  double length = 0.0;  ///< kCylinder: along its z axis [m]
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< [m]
  Eigen::Vector3d rpy_deg = Eigen::Vector3d::Zero();   ///< roll (x), pitch (y), yaw (z) [deg]
  /// World pose: R = Rz(yaw) Ry(pitch) Rx(roll), then the position.
  [[nodiscard]] Eigen::Isometry3d pose() const;
};

/// A loaded obstacle.
struct Obstacle {
  ObstacleSpec spec;
  /// World-frame triangles: the mesh itself, or a tessellation of the primitive (for drawing
  /// cross-sections; the primitive's collision uses the exact FCL shape).
  TriangleMesh surface;
  std::size_t dropped_degenerate = 0;
  bool closed = false;  ///< meshes: every edge shared by exactly two triangles; primitives: true
  Eigen::AlignedBox3d bounds;  ///< world frame [m]
  /// Distance of the bounds from the arm's plane z = 0 (0 when they straddle it) [m].
  [[nodiscard]] double plane_distance() const;
};

/// Builds an obstacle from its spec (a mesh is read from spec.mesh_path). Throws MeshError.
[[nodiscard]] Obstacle make_obstacle(const ObstacleSpec& spec);

/// Which part of the arm.
enum class ArmPart { kLink1, kLink2, kTool };
[[nodiscard]] const char* to_string(ArmPart part);

/// The closest approach of the arm to the obstacles in one configuration.
struct Clearance {
  double distance = 0.0;  ///< [m]; 0 when touching, negative when inside a closed mesh
  std::size_t obstacle = 0;  ///< index of the nearest obstacle
  ArmPart part = ArmPart::kLink1;
  Eigen::Vector3d arm_point = Eigen::Vector3d::Zero();       ///< nearest point on the arm
  Eigen::Vector3d obstacle_point = Eigen::Vector3d::Zero();  ///< nearest point on the obstacle
  bool inside = false;  ///< the arm is inside the closed mesh `obstacle`
  /// `distance` is only a bound from a pair not queried (clearance's `enough` or pruning; its
  /// points NaN): the exact minimum may be larger.
  bool bounded = false;
  /// Per part (link 1, link 2, the tool): a lower bound on its own clearance [m], exact where
  /// the part's nearest pair was queried; its minimum is `distance` (0 or less inside a closed
  /// mesh, +inf for a part not checked: the tool sphere inside link 2's capsule). For
  /// advancement by each part's own speed bound.
  std::array<double, 3> part_distance{std::numeric_limits<double>::infinity(),
                                      std::numeric_limits<double>::infinity(),
                                      std::numeric_limits<double>::infinity()};
};

/// FCL collision and distance between the arm and the obstacles.
class CollisionWorld {
 public:
  /// `robot` gives the link lengths; `obstacles` may be empty (then every clearance is +inf).
  CollisionWorld(const RobotParams& robot, const ArmCollisionGeometry& arm,
                 std::vector<Obstacle> obstacles);
  ~CollisionWorld();
  CollisionWorld(const CollisionWorld&) = delete;
  CollisionWorld& operator=(const CollisionWorld&) = delete;

  [[nodiscard]] const std::vector<Obstacle>& obstacles() const { return obstacles_; }
  [[nodiscard]] const ArmCollisionGeometry& arm() const { return arm_; }
  [[nodiscard]] const RobotParams& robot() const { return robot_; }

  /// Minimum distance from the arm at joint angles q to every obstacle (distance +inf, obstacle
  /// = obstacles().size() without obstacles).
  /// With `tolerance` > 0 [m] the distance is a lower bound within `tolerance` of the exact one
  /// (FCL prunes its mesh traversal by it and GJK stops earlier; the result is reduced by it),
  /// which is faster: what the planner's checks use. Pairs of an arm part and an obstacle whose
  /// cheap lower bound (the part's distance to the obstacle's axis-aligned bounds) is at least
  /// `enough` [m] are not queried: a caller that only needs to know whether the clearance
  /// reaches `enough` then gets a lower bound (>= enough when every pair is that far, `bounded`
  /// and its points NaN when that bound is the minimum). With `tolerance` > 0 an axis-aligned
  /// box's distance comes exactly from its bounds, without FCL and without contact points (NaN).
  [[nodiscard]] Clearance clearance(
      const Vec2& q, double tolerance = 0.0,
      double enough = std::numeric_limits<double>::infinity()) const;
  /// clearance(q).distance < margin.
  [[nodiscard]] bool in_collision(const Vec2& q) const;
  /// An upper bound on how far any point of the arm moves [m] when the joints move along the
  /// straight joint-space segment from q to q + dq: |dq1| (l1 + l2 + r) + |dq2| (l2 + r), r the
  /// largest radius. Clearance is 1-Lipschitz in that displacement.
  [[nodiscard]] double sweep_bound(const Vec2& dq) const;
  /// Per-part bounds for conservative advancement: how far [m] the axis of link 1, the axis of
  /// link 2 and the tool centre move at most, per unit of the motion's parameter. A capsule's
  /// distance to an obstacle is its axis segment's distance minus its radius (and a sphere's its
  /// centre's), so each part's clearance is 1-Lipschitz in its own axis displacement, which is
  /// smaller than the whole arm's (link 1 only turns about the shoulder).
  using PartRates = std::array<double, 3>;
  /// For the straight joint-space motion q + u dq, u in [0, 1]: link 1 |dq1| l1, link 2 and the
  /// tool |dq1| (l1 + l2) + |dq2| l2.
  [[nodiscard]] PartRates part_rates(const Vec2& dq) const;
  /// For any joint-space curve parameterised by its arc length [rad]: the Euclidean norms of the
  /// coefficients above (Cauchy-Schwarz), so a curve of length L moves part p by at most
  /// rates[p] L.
  [[nodiscard]] PartRates part_rates_per_radian() const;
  /// Conservative advancement: a lower bound on how far (in the motion's parameter) the arm can
  /// move from q with every part keeping a clearance of at least `level` [m], given the parts'
  /// displacement rates: min over parts and obstacles of (distance - level) / rate, from lower
  /// bounds on the distances (FCL with `tolerance` as in clearance(); an axis-aligned box
  /// exactly, without FCL). Below `horizon` the value is that minimum; pairs whose cheap lower
  /// bound (the part's distance to the obstacle's axis-aligned bounds) already allows `horizon`
  /// are not queried, so a larger result only says ">= horizon". Negative when a part at q is
  /// closer than `level`, or the arm is inside a closed mesh; +inf without obstacles (or with
  /// all rates 0 and the level kept).
  [[nodiscard]] double free_advance(const Vec2& q, const PartRates& rates, double level,
                                    double tolerance, double horizon) const;
  /// A sentence naming the contact: "link 2 touches obstacle 'shelf' at (x, y, z) mm (clearance
  /// 4.2 mm < margin 10.0 mm)".
  [[nodiscard]] std::string describe(const Clearance& c) const;

 private:
  struct FclScene;
  struct Query;  ///< one configuration's parts, bounds and FCL objects (collision.cpp)
  RobotParams robot_;
  ArmCollisionGeometry arm_;
  std::vector<Obstacle> obstacles_;
  std::unique_ptr<FclScene> impl_;
};

/// Even-odd ray parity: whether `p` lies inside the closed surface `mesh`.
[[nodiscard]] bool point_inside_mesh(const TriangleMesh& mesh, const Eigen::Vector3d& p);

/// Whether every edge of `mesh` is shared by exactly two triangles (vertices compared exactly).
[[nodiscard]] bool is_closed(const TriangleMesh& mesh);

/// The part of `mesh` within the slab |z| <= half_thickness, projected onto the plane z = 0: one
/// convex polygon (3 to 5 points) per triangle that reaches into the slab [m]. Used to draw what
/// the arm can hit.
[[nodiscard]] std::vector<std::vector<Vec2>> slab_cross_section(const TriangleMesh& mesh,
                                                                double half_thickness);

}  // namespace armop::planner
