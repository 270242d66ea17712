#include "armop/server/drawing_template.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/model/workspace.hpp"
#include "armop/planner/svg.hpp"
#include "armop/planner/svg_writer.hpp"
#include "armop/vision/plane_rectification.hpp"

namespace armop {
namespace {

// Sizes of marks and text, in world metres so that they keep their proportion to the arm whatever
// the scene's drawing scale.
constexpr double kFontSize = 0.012;
constexpr double kTitleSize = 0.022;
constexpr double kThinLine = 0.0006;
constexpr double kLine = 0.0015;
constexpr double kBoundaryStep = 0.25 * RobotParams::kDegToRad;  // ≤ 3.3 mm chord at full reach

using planner::base64;
using planner::svg_number;
using planner::SvgWriter;
using planner::xml_escaped;
// The template's width/height in mm equal its viewBox size, so its own user unit is 1 mm.
constexpr double kTemplateUnit = 1e-3;  // [m]
using UserMapping = planner::SvgUserMapping;

std::string outline(const std::string& colour, double width_user) {
  return "stroke:" + colour + ";stroke-width:" + svg_number(width_user);
}

std::string stroke(const std::string& colour, double width_user, const std::string& extra = {}) {
  return "fill:none;" + outline(colour, width_user) + extra;
}

const char* other(Elbow e) { return e == Elbow::Up ? "down" : "up"; }

void snapshot_layer(SvgWriter& w, const Scene& scene, const TemplateRequest& request,
                    const Eigen::AlignedBox2d& rect) {
  check_snapshot_support(scene);
  vision::RgbaImage camera;
  try {
    camera = vision::decode_image(*request.snapshot);
  } catch (const vision::ImageError& e) {
    throw Error(ErrorKind::InvalidInput, "snapshot", request.snapshot_name + ": " + e.what());
  }
  // A calibration's homography is for undistorted pixels.
  if (!scene.camera->setup.calibration_file.empty()) {
    try {
      camera = vision::undistort_image(camera, scene.camera->setup.model.intrinsics);
    } catch (const vision::ImageError& e) {
      throw Error(ErrorKind::InvalidInput, "snapshot", request.snapshot_name + ": " + e.what());
    }
  }
  const vision::RgbaImage plane = vision::rectify_to_plane(camera, *scene.camera->plane_homography,
                                                           rect, request.snapshot_resolution);
  const std::string png = vision::encode_png(plane);
  const UserMapping& m = w.mapping();
  const Vec2 corner = m.user(Vec2(rect.min().x(), rect.max().y()));
  // The image covers whole pixels, which may overhang the rectangle by less than one.
  const double width = plane.width / request.snapshot_resolution;
  const double height = plane.height / request.snapshot_resolution;
  w.open_template_layer("layer_snapshot", "Camera snapshot");
  w.raw("    <image id=\"snapshot\" x=\"" + svg_number(corner.x()) + "\" y=\"" +
        svg_number(corner.y()) + "\" width=\"" + svg_number(m.length(width)) + "\" height=\"" +
        svg_number(m.length(height)) + "\" preserveAspectRatio=\"none\" inkscape:label=\"" +
        xml_escaped(request.snapshot_name) + "\" xlink:href=\"data:image/png;base64," +
        base64(png) + "\"/>\n");
  w.close_layer();
}

void grid_layer(SvgWriter& w, const Eigen::AlignedBox2d& rect, double step) {
  const UserMapping& m = w.mapping();
  w.open_template_layer("layer_grid", "Grid (world mm)");
  const auto first = [&](double v) { return static_cast<long>(std::ceil(v / step - 1e-9)); };
  const auto last = [&](double v) { return static_cast<long>(std::floor(v / step + 1e-9)); };
  const std::string minor = stroke("#d8d8d8", m.length(kThinLine));
  const std::string major = stroke("#b0b0b0", m.length(kThinLine));
  const std::string axis = stroke("#606060", m.length(kLine));
  for (long k = first(rect.min().x()); k <= last(rect.max().x()); ++k) {
    const double x = k * step;
    w.line({x, rect.min().y()}, {x, rect.max().y()}, k == 0 ? axis : k % 2 ? minor : major);
    if (k % 2 == 0 && k != 0) {
      w.text({x, -1.6 * kFontSize}, svg_number(x * 1e3), kFontSize, "middle", "#606060");
    }
  }
  for (long k = first(rect.min().y()); k <= last(rect.max().y()); ++k) {
    const double y = k * step;
    w.line({rect.min().x(), y}, {rect.max().x(), y}, k == 0 ? axis : k % 2 ? minor : major);
    if (k % 2 == 0 && k != 0) {
      w.text({-0.5 * kFontSize, y - 0.35 * kFontSize}, svg_number(y * 1e3), kFontSize, "end",
             "#606060");
    }
  }
  w.text({rect.max().x() - 0.2 * step, 0.6 * kFontSize}, "x [mm]", kFontSize, "end", "#606060");
  w.text({0.5 * kFontSize, rect.max().y() - 0.5 * step}, "y [mm]", kFontSize, "start", "#606060");
  w.close_layer();
}

void workspace_layer(SvgWriter& w, const Scene& scene) {
  const RobotParams& p = scene.robot;
  const UserMapping& m = w.mapping();
  const ReachAnnulus reach = reach_annulus(p);
  const Vec2 shoulder = reach.centre;
  const double outer = reach.outer, inner = reach.inner;
  w.open_template_layer("layer_workspace", "Workspace");
  w.path(w.circle_data(shoulder, outer) + " " + w.circle_data(shoulder, inner),
         "fill:#4a90d9;fill-opacity:0.08;fill-rule:evenodd;" + outline("#4a90d9", m.length(kLine)),
         "workspace", "reach annulus");
  // Drawn paths closer than this to full stretch or fold are rejected by the planner.
  if (scene.planning.min_sin_beta > 0.0) {
    const ReachAnnulus margin = nonsingular_annulus(p, scene.planning.min_sin_beta);
    for (double r : {margin.outer, margin.inner}) {
      w.circle(shoulder, r,
               stroke("#e08a00", m.length(kThinLine),
                      ";stroke-dasharray:" + svg_number(m.length(0.006)) + "," +
                          svg_number(m.length(0.004))),
               "singularity margin");
    }
  }
  char note[160];
  std::snprintf(note, sizeof note, "reach %.1f mm (inner %.1f mm) around the shoulder", outer * 1e3,
                inner * 1e3);
  const double diagonal = std::sqrt(0.5);
  w.text(shoulder + (outer - kFontSize) * Vec2(diagonal, diagonal), note, kFontSize, "end",
         "#2a6db0");
  w.close_layer();
}

void limits_layer(SvgWriter& w, const Scene& scene) {
  const RobotParams& p = scene.robot;
  const UserMapping& m = w.mapping();
  const char* branch = to_string(p.elbow);
  w.open_template_layer("layer_limits", std::string("Joint limits (elbow ") + branch + ")");
  // The other branch first, so that the scene's branch is drawn over it.
  w.polyline(joint_limit_boundary(p, p.elbow == Elbow::Up ? Elbow::Down : Elbow::Up, kBoundaryStep),
             true,
             stroke("#909090", m.length(kThinLine),
                    ";stroke-dasharray:" + svg_number(m.length(0.004)) + "," +
                        svg_number(m.length(0.003))),
             "limits_other", std::string("elbow ") + other(p.elbow) + " (other branch)");
  w.polyline(joint_limit_boundary(p, p.elbow, kBoundaryStep), true,
             "fill:#2e9d4a;fill-opacity:0.12;" + outline("#2e9d4a", m.length(kLine)), "limits",
             std::string("elbow ") + branch + " within joint limits");
  w.close_layer();
}

// The request's polygons, then each scene obstacle's cross-section with the slab the arm sweeps
// (|z| <= largest link radius + margin): the triangles reaching into it, projected (a vertical
// face projects to its outline).
void obstacles_layer(SvgWriter& w, const Scene& scene, const std::vector<PlanePolygon>& obstacles) {
  w.open_template_layer("layer_obstacles", "Obstacles (cross-sections)");
  const std::string style =
      "fill:#d33c3c;fill-opacity:0.35;" + outline("#a01c1c", w.mapping().length(kLine));
  for (std::size_t i = 0; i < obstacles.size(); ++i) {
    w.polyline(obstacles[i], true, style, "obstacle" + std::to_string(i + 1));
  }
  const double h = scene.arm_collision.slab_half_thickness();
  char slab[96];
  std::snprintf(slab, sizeof slab, " (within |z| <= %.0f mm of the arm's plane)", h * 1e3);
  const std::vector<ObstacleSection> sections = scene_obstacle_sections(scene);
  for (std::size_t i = 0; i < sections.size(); ++i) {
    const auto& polys = sections[i].polygons;
    for (std::size_t k = 0; k < polys.size(); ++k) {
      w.polyline(polys[k], true, style,
                 "scene_obstacle" + std::to_string(i + 1) + "_" + std::to_string(k + 1),
                 sections[i].name + slab);
    }
  }
  w.close_layer();
}

void arm_layer(SvgWriter& w, const RobotParams& p) {
  const UserMapping& m = w.mapping();
  w.open_template_layer("layer_arm", "Arm");
  if (const auto q = rest_pose(p)) {
    const JointPoints j = joint_points(p, *q);
    w.polyline({j.base, j.shoulder, j.elbow, j.tool}, false,
               stroke("#7a7a7a", m.length(0.03),
                      ";stroke-opacity:0.22;stroke-linecap:round;stroke-linejoin:round"),
               "ghost_arm", "arm at rest (ghost)");
    for (const Vec2& joint : {j.elbow, j.tool}) {
      w.circle(joint, 0.012,
               "fill:#ffffff;fill-opacity:0.6;" + outline("#7a7a7a", m.length(kLine)));
    }
  }
  const double base_width = 0.12, base_height = 0.03;
  w.rect({-0.5 * base_width, 0.0}, base_width, base_height, "fill:#505050;fill-opacity:0.8");
  w.line({-0.02, 0.0}, {0.02, 0.0}, stroke("#000000", m.length(kLine)));
  w.line({0.0, -0.02}, {0.0, 0.02}, stroke("#000000", m.length(kLine)));
  w.text({0.5 * base_width + 0.005, -base_height}, "base (0, 0)", kFontSize);
  const Vec2 shoulder = shoulder_position(p);
  w.circle(shoulder, 0.015, "fill:#505050;" + outline("#000000", m.length(kLine)), "shoulder");
  w.text(shoulder + Vec2(0.025, -0.3 * kFontSize),
         "shoulder (0, " + svg_number(p.l0 * 1e3) + ") mm", kFontSize);
  w.close_layer();
}

void notes_layer(SvgWriter& w, const Scene& scene, const TemplateRequest& request,
                 const Eigen::AlignedBox2d& rect, bool default_mapping) {
  const UserMapping& m = w.mapping();
  w.open_template_layer("layer_notes", "Notes");
  const double left = rect.min().x() + 0.02;
  double y = rect.max().y() - 0.02 - kTitleSize;
  w.text({left, y}, "armop drawing template: scene " + scene.name, kTitleSize, "start", "#000000");
  std::vector<std::string> lines;
  if (default_mapping) {
    lines.push_back(
        "1 user unit = 1 mm: a stroke at (x, y) is followed at world (x mm, -y mm); "
        "the grid is labelled in world mm, y up.");
  } else {
    lines.push_back("A stroke at user (x, y) is followed at world (" +
                    svg_number(m.drawing.origin.x()) + " + " + svg_number(m.scale) + " x, " +
                    svg_number(m.drawing.origin.y()) + " - " + svg_number(m.scale) +
                    " y) m (the scene's drawing mapping); the grid is labelled in world mm.");
  }
  lines.push_back(
      "Draw one path in the layer \"draw here\", save, then run: armop plan --svg "
      "<this file> --out t.csv");
  lines.push_back(std::string("Green: reachable on the scene's elbow-") +
                  to_string(scene.robot.elbow) +
                  " branch within the joint limits; dashed grey: elbow-" +
                  other(scene.robot.elbow) + "; dashed orange: singularity margin.");
  if (request.snapshot)
    lines.push_back("Background: " + request.snapshot_name + ", rectified to the arm's plane.");
  for (const std::string& line : lines) {
    y -= 1.5 * kFontSize;
    w.text({left, y}, line, kFontSize);
  }
  w.close_layer();
}

void check_grid_step(double grid_step) {
  if (!(std::isfinite(grid_step) && grid_step > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "grid_step",
                "grid step must be > 0 m, got " + std::to_string(grid_step));
  }
}

void check_request(const TemplateRequest& r) {
  check_grid_step(r.grid_step);
  if (r.snapshot && !(std::isfinite(r.snapshot_resolution) && r.snapshot_resolution > 0.0)) {
    throw Error(ErrorKind::InvalidRequest, "snapshot_resolution",
                "snapshot resolution must be > 0 pixels per metre, got " +
                    std::to_string(r.snapshot_resolution));
  }
  for (std::size_t i = 0; i < r.obstacles.size(); ++i) {
    const PlanePolygon& poly = r.obstacles[i];
    const bool finite =
        std::all_of(poly.begin(), poly.end(), [](const Vec2& v) { return v.allFinite(); });
    if (poly.size() < 3 || !finite) {
      throw Error(ErrorKind::InvalidRequest, "obstacles",
                  "obstacle " + std::to_string(i + 1) +
                      ": expected at least 3 finite vertices, got " + std::to_string(poly.size()));
    }
  }
}

}  // namespace

void check_snapshot_support(const Scene& scene) {
  if (!scene.camera || !scene.camera->plane_homography) {
    throw TemplateError(
        "a snapshot needs the camera's plane homography, and the scene " +
        (scene.path.empty() ? scene.name : scene.path) +
        " has none (add camera: plane_homography: [9 numbers], image pixels to world metres)");
  }
}

std::vector<ObstacleSection> scene_obstacle_sections(const Scene& scene) {
  std::vector<ObstacleSection> out;
  if (!scene.collision) return out;
  const double h = scene.arm_collision.slab_half_thickness();
  for (const auto& o : scene.collision->obstacles()) {
    out.push_back(ObstacleSection{o.spec.name, planner::slab_cross_section(o.surface, h)});
  }
  return out;
}

Eigen::AlignedBox2d template_world_rect(const Scene& scene, double grid_step) {
  check_grid_step(grid_step);
  const Eigen::AlignedBox2d box = workspace_bounds(scene.robot);
  const Vec2 lo = ((box.min().array() / grid_step).floor() - 1.0) * grid_step;
  const Vec2 hi = ((box.max().array() / grid_step).ceil() + 1.0) * grid_step;
  return Eigen::AlignedBox2d(lo, hi);
}

std::string drawing_template_svg(const Scene& scene, const TemplateRequest& request) {
  check_request(request);
  const bool default_mapping = scene.drawing.origin.isZero() && !scene.drawing.scale;
  const UserMapping m(planner::DrawingMapping{scene.drawing.origin, scene.drawing.scale},
                      kTemplateUnit);
  const Eigen::AlignedBox2d rect = template_world_rect(scene, request.grid_step);
  const Vec2 top_left = m.user(Vec2(rect.min().x(), rect.max().y()));
  const Vec2 size = rect.sizes() / m.scale;

  SvgWriter w(m);
  w.raw("<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"no\"?>\n");
  w.raw("<!-- armop drawing template for scene " + xml_escaped(scene.name) +
        ", written by `armop template`. The layers marked armop:role=\"template\" are ignored "
        "by `armop plan`; draw into \"draw here\". -->\n");
  // Width and height in mm equal to the viewBox size: one user unit is one mm of paper, which is
  // the importer's default scale and keeps Inkscape's rulers in mm.
  w.raw(
      "<svg xmlns=\"http://www.w3.org/2000/svg\"\n"
      "   xmlns:xlink=\"http://www.w3.org/1999/xlink\"\n"
      "   xmlns:sodipodi=\"http://sodipodi.sourceforge.net/DTD/sodipodi-0.dtd\"\n"
      "   xmlns:inkscape=\"http://www.inkscape.org/namespaces/inkscape\"\n"
      "   xmlns:armop=\"" +
      std::string(planner::kArmopNamespace) + "\"\n" + "   version=\"1.1\" width=\"" +
      svg_number(size.x()) + "mm\" height=\"" + svg_number(size.y()) + "mm\" viewBox=\"" +
      svg_number(top_left.x()) + " " + svg_number(top_left.y()) + " " + svg_number(size.x()) + " " +
      svg_number(size.y()) + "\">\n");
  w.raw("  <title>armop drawing template: " + xml_escaped(scene.name) + "</title>\n");
  w.raw(
      "  <sodipodi:namedview id=\"namedview\" pagecolor=\"#ffffff\" bordercolor=\"#666666\" "
      "inkscape:document-units=\"mm\" inkscape:current-layer=\"draw_here\"/>\n");
  if (request.snapshot) snapshot_layer(w, scene, request, rect);
  grid_layer(w, rect, request.grid_step);
  workspace_layer(w, scene);
  limits_layer(w, scene);
  obstacles_layer(w, scene, request.obstacles);
  arm_layer(w, scene.robot);
  notes_layer(w, scene, request, rect, default_mapping);
  w.raw(
      "  <g id=\"draw_here\" inkscape:groupmode=\"layer\" inkscape:label=\"draw here\">\n"
      "  </g>\n</svg>\n");
  return w.take();
}

}  // namespace armop
