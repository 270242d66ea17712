// The drawing template as a library call: valid XML with Inkscape layers, invisible to the
// importer, shapes where the robot's geometry puts them, strokes drawn into it planned where they
// were drawn, and the scene's camera section for the snapshot background.
#include "armop/server/drawing_template.hpp"

#include <gtest/gtest.h>
#include <tinyxml2.h>

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "armop/model/config_reader.hpp"
#include "armop/model/error.hpp"
#include "armop/model/kinematics.hpp"
#include "armop/planner/svg.hpp"
#include "armop/server/files.hpp"
#include "armop/server/planning.hpp"
#include "armop/vision/plane_rectification.hpp"
#include "scene_text.hpp"

namespace armop {
namespace {

constexpr double kDeg = RobotParams::kDegToRad;

// Without its camera section: these tests give the scene cameras of their own.
std::string default_scene_text() {
  return test::without_section(read_file(ARMOP_SOURCE_DIR "/scenes/powercube-2dof/scene.yaml"),
                               "camera");
}

Scene default_scene() { return parse_scene(default_scene_text(), "scene.yaml"); }

// The template with `drawn` (SVG elements in user units) put into the "draw here" layer, as
// Inkscape saves it after the operator drew.
std::string with_drawing(const std::string& svg, const std::string& drawn) {
  const std::string layer = "inkscape:label=\"draw here\">\n";
  const std::size_t at = svg.find(layer);
  EXPECT_NE(at, std::string::npos);
  return svg.substr(0, at + layer.size()) + drawn + "\n" + svg.substr(at + layer.size());
}

const tinyxml2::XMLElement* find_by(const tinyxml2::XMLElement* e, const char* attribute,
                                    const std::string& value) {
  for (; e != nullptr; e = e->NextSiblingElement()) {
    if (const char* v = e->Attribute(attribute); v != nullptr && v == value) return e;
    if (auto* inner = find_by(e->FirstChildElement(), attribute, value)) return inner;
  }
  return nullptr;
}

// Vertices of a polyline path ("M x,y x,y ... [Z]") in world metres, default mapping.
std::vector<Vec2> path_vertices(const tinyxml2::XMLElement& path) {
  const planner::PathData data = planner::parse_path_data(path.Attribute("d"));
  EXPECT_FALSE(data.error);
  std::vector<Vec2> out;
  for (const planner::Subpath& sub : data.subpaths) {
    out.push_back(sub.start);
    for (const planner::Segment& s : sub.segments) out.push_back(planner::end_point(s));
  }
  for (Vec2& v : out) v = Vec2(v.x(), -v.y()) * 1e-3;
  return out;
}

double distance_to_polyline(const Vec2& p, const std::vector<Vec2>& poly, bool closed) {
  double best = INFINITY;
  const std::size_t n = poly.size();
  for (std::size_t i = 0; i + (closed ? 0 : 1) < n; ++i) {
    const Vec2 a = poly[i], b = poly[(i + 1) % n];
    const double t =
        std::clamp((p - a).dot(b - a) / std::max((b - a).squaredNorm(), 1e-300), 0.0, 1.0);
    best = std::min(best, (a + t * (b - a) - p).norm());
  }
  return best;
}

// The armop::Error that `f` throws (an empty InvalidInput one, and a test failure, if none).
template <class F>
Error error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e;
  }
  ADD_FAILURE() << "expected an armop::Error";
  return Error(ErrorKind::InvalidInput, "", "");
}

std::string base64_decode(std::string_view text) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    return c == '+' ? 62 : c == '/' ? 63 : -1;
  };
  std::string out;
  unsigned bits = 0;
  int count = 0;
  for (char c : text) {
    const int v = value(c);
    if (v < 0) break;  // '=' padding
    bits = (bits << 6) | unsigned(v);
    count += 6;
    if (count >= 8) {
      count -= 8;
      out += static_cast<char>((bits >> count) & 0xff);
    }
  }
  return out;
}

TEST(DrawingTemplate, IsValidXmlWithLockedLayersUnderAnEmptyDrawingLayer) {
  const Scene scene = default_scene();
  const std::string svg = drawing_template_svg(scene, {});
  tinyxml2::XMLDocument xml;
  ASSERT_EQ(xml.Parse(svg.data(), svg.size()), tinyxml2::XML_SUCCESS) << xml.ErrorStr();
  const tinyxml2::XMLElement* root = xml.RootElement();
  ASSERT_STREQ(root->Name(), "svg");
  EXPECT_STREQ(root->Attribute("xmlns"), "http://www.w3.org/2000/svg");
  EXPECT_STREQ(root->Attribute("xmlns:inkscape"), "http://www.inkscape.org/namespaces/inkscape");
  EXPECT_STREQ(root->Attribute("xmlns:sodipodi"),
               "http://sodipodi.sourceforge.net/DTD/sodipodi-0.dtd");
  EXPECT_EQ(root->Attribute("xmlns:armop"), std::string(planner::kArmopNamespace));
  // Reach 763.6 mm around the shoulder at 300 mm, one 50 mm step of margin, whole steps.
  EXPECT_STREQ(root->Attribute("width"), "1700mm");
  EXPECT_STREQ(root->Attribute("height"), "1700mm");
  EXPECT_STREQ(root->Attribute("viewBox"), "-850 -1150 1700 1700");

  std::vector<std::string> labels;
  std::vector<const tinyxml2::XMLElement*> layers;
  for (auto* g = root->FirstChildElement("g"); g != nullptr; g = g->NextSiblingElement("g")) {
    EXPECT_STREQ(g->Attribute("inkscape:groupmode"), "layer");
    labels.push_back(g->Attribute("inkscape:label"));
    layers.push_back(g);
  }
  EXPECT_EQ(labels,
            (std::vector<std::string>{"Grid (world mm)", "Workspace", "Joint limits (elbow up)",
                                      "Obstacles (cross-sections)", "Arm", "Notes", "draw here"}));
  for (std::size_t i = 0; i + 1 < layers.size(); ++i) {
    EXPECT_STREQ(layers[i]->Attribute("sodipodi:insensitive"), "true") << labels[i];
    EXPECT_STREQ(layers[i]->Attribute("armop:role"), "template") << labels[i];
  }
  const tinyxml2::XMLElement* draw = layers.back();
  EXPECT_EQ(draw->Attribute("sodipodi:insensitive"), nullptr);
  EXPECT_EQ(draw->Attribute("armop:role"), nullptr);
  EXPECT_EQ(draw->FirstChildElement(), nullptr);
  EXPECT_STREQ(root->FirstChildElement("sodipodi:namedview")->Attribute("inkscape:current-layer"),
               draw->Attribute("id"));
  EXPECT_NE(svg.find("scene powercube-2dof"), std::string::npos);
  EXPECT_NE(svg.find("(x mm, -y mm)"), std::string::npos);

  // The importer sees nothing to plan in the template itself.
  EXPECT_TRUE(planner::parse_svg(svg).paths.empty());
}

// Independent check: the base, the shoulder and the joint-limit boundary sit where eq. 11,
// written out here, puts them.
TEST(DrawingTemplate, ShapesSitAtTheirWorldPositions) {
  const Scene scene = default_scene();
  const std::string svg = drawing_template_svg(scene, {});
  tinyxml2::XMLDocument xml;
  ASSERT_EQ(xml.Parse(svg.data(), svg.size()), tinyxml2::XML_SUCCESS);
  const auto* root = xml.RootElement();
  const auto* shoulder = find_by(root, "inkscape:label", "shoulder");
  ASSERT_NE(shoulder, nullptr);
  EXPECT_DOUBLE_EQ(shoulder->DoubleAttribute("cx"), 0.0);
  EXPECT_DOUBLE_EQ(shoulder->DoubleAttribute("cy"), -300.0);
  const auto* workspace = find_by(root, "id", "workspace");
  ASSERT_NE(workspace, nullptr);
  EXPECT_NE(std::string(workspace->Attribute("d")).find("A 763.6 763.6"), std::string::npos);
  EXPECT_NE(std::string(workspace->Attribute("d")).find("A 63.6 63.6"), std::string::npos);

  const double l0 = 0.30, l1 = 0.35, l2 = 0.4136;
  auto fk = [&](double a, double b) {
    return Vec2(-l1 * std::sin(a) - l2 * std::sin(a + b),
                l0 + l1 * std::cos(a) + l2 * std::cos(a + b));
  };
  // The box edges of a branch: alpha in [-170, 170] deg, beta from 0 to -160 deg (elbow up) or
  // +160 deg (down), as fine polylines (chord error below 1e-7 m).
  auto expect_box_edges = [&](const char* id, double beta_end) {
    std::array<std::vector<Vec2>, 4> edges;
    for (double t = 0; t <= 1.0 + 1e-12; t += 1e-4) {
      const double a = (-170 + 340 * t) * kDeg, b = beta_end * t * kDeg;
      edges[0].push_back(fk(a, 0));
      edges[1].push_back(fk(a, beta_end * kDeg));
      edges[2].push_back(fk(-170 * kDeg, b));
      edges[3].push_back(fk(170 * kDeg, b));
    }
    const auto* path = find_by(root, "id", id);
    ASSERT_NE(path, nullptr) << id;
    const std::vector<Vec2> drawn = path_vertices(*path);
    ASSERT_GT(drawn.size(), 1000u) << id;  // dense
    for (const Vec2& v : drawn) {
      double nearest = INFINITY;
      for (const auto& edge : edges)
        nearest = std::min(nearest, distance_to_polyline(v, edge, false));
      ASSERT_LT(nearest, 1e-6) << id << " " << v.transpose();  // written to 1 um
    }
    // And it covers the whole boundary: no edge point is far from the drawn polyline (0.25 deg
    // chords at 763.6 mm reach sag by 0.2 mm at most).
    for (const auto& edge : edges) {
      for (std::size_t i = 0; i < edge.size(); i += 37) {
        ASSERT_LT(distance_to_polyline(edge[i], drawn, true), 2.5e-4)
            << id << " " << edge[i].transpose();
      }
    }
  };
  expect_box_edges("limits", -160);       // the scene's branch: up
  expect_box_edges("limits_other", 160);  // down
}

TEST(DrawingTemplate, AStrokeDrawnIntoItMapsToWorldMetresAndPlans) {
  const Scene scene = default_scene();
  const std::string svg = with_drawing(drawing_template_svg(scene, {}),
                                       "<path id=\"stroke\" style=\"fill:none;stroke:#000\" "
                                       "d=\"M 400,-500 C 450,-550 500,-450 550,-400\"/>");
  const planner::SvgDocument doc = planner::parse_svg(svg);
  ASSERT_EQ(doc.paths.size(), 1u);
  EXPECT_EQ(doc.paths[0].id, "stroke");
  const std::vector<planner::Segment> segs = planner::import_svg_path(svg);
  EXPECT_NEAR((planner::start_point(segs.front()) - Vec2(0.400, 0.500)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((planner::end_point(segs.back()) - Vec2(0.550, 0.400)).norm(), 0.0, 1e-12);

  PlanRequest req;
  req.svg = svg;
  req.svg_name = "template.svg";
  const planner::PlannedTrajectory planned = plan(scene, req);
  ASSERT_GT(planned.trajectory.samples.size(), 2u);
  const RobotParams& p = scene.robot;
  EXPECT_LT((end_effector(p, planned.trajectory.samples.front().q) - Vec2(0.4, 0.5)).norm(), 1e-6);
  EXPECT_LT((end_effector(p, planned.trajectory.samples.back().q) - Vec2(0.55, 0.4)).norm(), 1e-6);
}

// Independent check: with the scene's own drawing mapping (origin and scale), the template's
// shoulder is still at the world shoulder as the importer maps it, and so is a stroke drawn there.
TEST(DrawingTemplate, FollowsTheScenesDrawingMapping) {
  Scene scene = default_scene();
  scene.drawing.origin = Vec2(0.1, -0.2);
  scene.drawing.scale = 0.002;
  const std::string svg = drawing_template_svg(scene, {});
  tinyxml2::XMLDocument xml;
  ASSERT_EQ(xml.Parse(svg.data(), svg.size()), tinyxml2::XML_SUCCESS);
  const auto* shoulder = find_by(xml.RootElement(), "inkscape:label", "shoulder");
  ASSERT_NE(shoulder, nullptr);
  const planner::DrawingMapping mapping{scene.drawing.origin, scene.drawing.scale};
  const planner::SvgDocument doc = planner::parse_svg(svg, mapping);
  EXPECT_TRUE(doc.paths.empty());
  const Vec2 at =
      doc.world_from_user * Vec2(shoulder->DoubleAttribute("cx"), shoulder->DoubleAttribute("cy"));
  EXPECT_NEAR((at - Vec2(0, 0.3)).norm(), 0.0, 1e-9);
  // World (0.4, 0.5) is user ((0.4 - 0.1) / 0.002, -(0.5 + 0.2) / 0.002) = (150, -350).
  const std::string drawn = with_drawing(svg, "<path d=\"M 150,-350 h 50\"/>");
  const auto segs = planner::import_svg_path(drawn, "", mapping);
  EXPECT_NEAR((planner::start_point(segs[0]) - Vec2(0.4, 0.5)).norm(), 0.0, 1e-12);
  EXPECT_NE(svg.find("(the scene's drawing mapping)"), std::string::npos);
}

TEST(DrawingTemplate, ObstaclesAreDrawnInTheirLayerAndChecked) {
  const Scene scene = default_scene();
  TemplateRequest req;
  req.obstacles = {{Vec2(0.3, 0.1), Vec2(0.4, 0.1), Vec2(0.35, 0.2)}};
  const std::string svg = drawing_template_svg(scene, req);
  tinyxml2::XMLDocument xml;
  ASSERT_EQ(xml.Parse(svg.data(), svg.size()), tinyxml2::XML_SUCCESS);
  const auto* layer = find_by(xml.RootElement(), "id", "layer_obstacles");
  ASSERT_NE(layer, nullptr);
  const auto* obstacle = find_by(layer->FirstChildElement(), "id", "obstacle1");
  ASSERT_NE(obstacle, nullptr);
  EXPECT_STREQ(obstacle->Attribute("d"), "M 300,-100 400,-100 350,-200 Z");
  EXPECT_TRUE(planner::parse_svg(svg).paths.empty());

  for (const PlanePolygon& bad :
       {PlanePolygon{Vec2(0, 0), Vec2(1, 0)}, PlanePolygon{Vec2(0, 0), Vec2(1, 0), Vec2(NAN, 1)}}) {
    TemplateRequest r;
    r.obstacles = {bad};
    const Error e = error_of([&] { (void)drawing_template_svg(scene, r); });
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest) << e.what();
    EXPECT_EQ(e.field(), "obstacles");
    EXPECT_NE(std::string(e.what()).find("obstacle 1: expected at least 3 finite vertices"),
              std::string::npos)
        << e.what();
  }
  TemplateRequest no_grid;
  no_grid.grid_step = 0.0;
  const Error grid = error_of([&] { (void)drawing_template_svg(scene, no_grid); });
  EXPECT_EQ(grid.kind(), ErrorKind::InvalidRequest);
  EXPECT_EQ(grid.field(), "grid_step");
}

// Independent check: a homography that maps each camera pixel to the centre of the template's
// own output pixel makes the background a copy of the camera image, transparent beyond it.
TEST(DrawingTemplate, SnapshotIsTheRectifiedImageAtItsWorldRectangle) {
  const std::string yaml = default_scene_text() +
                           "camera:\n"
                           "  plane_homography: [0.001, 0, -0.8495, 0, -0.001, 1.1495, 0, 0, 1]\n";
  const Scene scene = parse_scene(yaml, "scene.yaml");
  vision::RgbaImage camera{40, 30, {}};
  for (int v = 0; v < 30; ++v) {
    for (int u = 0; u < 40; ++u) {
      for (int c : {u * 6, v * 8, (u * v) % 256, 255})
        camera.rgba.push_back(static_cast<std::uint8_t>(c));
    }
  }
  TemplateRequest req;
  req.snapshot = vision::encode_png(camera);
  req.snapshot_name = "cam.png";
  const std::string svg = drawing_template_svg(scene, req);
  tinyxml2::XMLDocument xml;
  ASSERT_EQ(xml.Parse(svg.data(), svg.size()), tinyxml2::XML_SUCCESS);
  const auto* bottom = xml.RootElement()->FirstChildElement("g");
  EXPECT_STREQ(bottom->Attribute("inkscape:label"), "Camera snapshot");
  EXPECT_STREQ(bottom->Attribute("sodipodi:insensitive"), "true");
  EXPECT_STREQ(bottom->Attribute("armop:role"), "template");
  const auto* image = bottom->FirstChildElement("image");
  ASSERT_NE(image, nullptr);
  EXPECT_DOUBLE_EQ(image->DoubleAttribute("x"), -850);
  EXPECT_DOUBLE_EQ(image->DoubleAttribute("y"), -1150);
  EXPECT_DOUBLE_EQ(image->DoubleAttribute("width"), 1700);
  EXPECT_DOUBLE_EQ(image->DoubleAttribute("height"), 1700);
  const std::string href = image->Attribute("xlink:href");
  const std::string prefix = "data:image/png;base64,";
  ASSERT_EQ(href.substr(0, prefix.size()), prefix);
  const vision::RgbaImage plane = vision::decode_image(base64_decode(href.substr(prefix.size())));
  ASSERT_EQ(plane.width, 1700);
  ASSERT_EQ(plane.height, 1700);
  for (int v = 0; v < 30; ++v) {
    for (int u = 0; u < 40; ++u) {
      for (int c = 0; c < 4; ++c)
        ASSERT_EQ(plane.pixel(u, v)[c], camera.pixel(u, v)[c]) << u << "," << v;
    }
  }
  EXPECT_EQ(plane.pixel(100, 100)[3], 0);
  EXPECT_TRUE(planner::parse_svg(svg).paths.empty());

  req.snapshot = "\x89PNG\r\n\x1a\n garbage";
  const Error garbage = error_of([&] { (void)drawing_template_svg(scene, req); });
  EXPECT_EQ(garbage.kind(), ErrorKind::InvalidInput);
  EXPECT_EQ(garbage.field(), "snapshot");
  EXPECT_EQ(std::string(garbage.what()).rfind("cam.png: ", 0), 0u) << garbage.what();
  EXPECT_THROW((void)drawing_template_svg(default_scene(), req), TemplateError);
  const Error no_camera = error_of([&] { (void)drawing_template_svg(default_scene(), req); });
  EXPECT_EQ(no_camera.kind(), ErrorKind::Infeasible);
  EXPECT_EQ(no_camera.field(), "snapshot");
}

TEST(SceneCamera, PlaneHomographyIsReadRowMajorAndChecked) {
  EXPECT_FALSE(default_scene().camera);
  const std::string base = default_scene_text();
  const Scene s = parse_scene(base + "camera:\n  plane_homography: [1, 2, 3, 4, 5, 6, 7, 8, 10]\n",
                              "scene.yaml");
  ASSERT_TRUE(s.camera && s.camera->plane_homography);
  EXPECT_EQ((*s.camera->plane_homography)(0, 1), 2.0);
  EXPECT_EQ((*s.camera->plane_homography)(1, 0), 4.0);
  EXPECT_EQ((*s.camera->plane_homography)(2, 2), 10.0);
  EXPECT_FALSE(parse_scene(base + "camera: {}\n", "scene.yaml").camera->plane_homography);

  const int line = static_cast<int>(std::count(base.begin(), base.end(), '\n')) + 2;
  auto error_of = [&](const std::string& camera) {
    try {
      (void)parse_scene(base + "camera:\n" + camera, "scene.yaml");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string eight = error_of("  plane_homography: [1, 2, 3, 4, 5, 6, 7, 8]\n");
  EXPECT_NE(eight.find("scene.yaml:" + std::to_string(line) + ": camera.plane_homography"),
            std::string::npos)
      << eight;
  EXPECT_NE(eight.find("9 numbers"), std::string::npos) << eight;
  const std::string singular = error_of("  plane_homography: [1, 2, 3, 2, 4, 6, 0, 0, 1]\n");
  EXPECT_NE(singular.find("camera.plane_homography"), std::string::npos) << singular;
  EXPECT_NE(singular.find("singular"), std::string::npos) << singular;
  const std::string typo = error_of("  plane_homografy: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n");
  EXPECT_NE(typo.find("camera.plane_homografy: unknown key"), std::string::npos) << typo;
}

}  // namespace
}  // namespace armop
