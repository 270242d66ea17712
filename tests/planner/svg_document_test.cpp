// Whole SVG documents: Inkscape fixtures, hidden content, shapes, the mapping to world metres,
// path selection, and malformed input.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

#include "armop/planner/svg.hpp"

namespace armop::planner {
namespace {

using Eigen::Vector2d;

constexpr double kPx = 0.0254 / 96.0;  // metres per CSS px

std::string fixture(const std::string& name) {
  std::ifstream in(std::filesystem::path(ARMOP_SOURCE_DIR "/tests/planner/data") / name,
                   std::ios::binary);
  EXPECT_TRUE(in) << name;
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string svg(const std::string& root_attributes, const std::string& body) {
  return "<svg xmlns=\"http://www.w3.org/2000/svg\" " + root_attributes + ">" + body + "</svg>";
}

void expect_point(const Vector2d& actual, const Vector2d& expected, double tol = 1e-12) {
  EXPECT_NEAR((actual - expected).norm(), 0.0, tol)
      << "actual (" << actual.transpose() << ") expected (" << expected.transpose() << ")";
}

Eigen::AlignedBox2d bounds(const std::vector<Segment>& segs) {
  Eigen::AlignedBox2d box;
  for (const Vector2d& p : flatten(segs, 1e-9)) box.extend(p);
  return box;
}

// The SvgError that `f` throws; a test failure if it throws none.
template <class F>
SvgError error_of(F f) {
  try {
    f();
  } catch (const SvgError& e) {
    return e;
  }
  ADD_FAILURE() << "expected an SvgError";
  return SvgError("no error");
}

bool contains(const SvgError& e, const std::string& text) {
  return std::string(e.what()).find(text) != std::string::npos;
}

// World point of user point (x, y) in a one-path document: the path is "M x y h 1".
Vector2d mapped(const std::string& root_attributes, double x, double y,
                const DrawingMapping& mapping = {}) {
  const std::string d = "M " + std::to_string(x) + " " + std::to_string(y) + " h 1";
  return start_point(
      import_svg_path(svg(root_attributes, "<path d='" + d + "'/>"), "", mapping)[0]);
}

// Independent check: a real Inkscape mm document; the layer's translate(10,5) and 1 mm per user
// unit put the path's start (20,30) at world (0.030, -0.035). Template text, defs, metadata and the
// hidden layer do not count.
TEST(SvgDocument, InkscapeLayersMmDocument) {
  const SvgDocument doc = parse_svg(fixture("inkscape_layers.svg"));
  ASSERT_EQ(doc.paths.size(), 1u);
  const DrawnPath& p = select_path(doc);
  EXPECT_EQ(p.id, "path1");
  EXPECT_EQ(p.label, "Stroke");
  EXPECT_GT(p.line, 60);
  const std::vector<Segment> segs = single_subpath_segments(p);
  ASSERT_EQ(segs.size(), 5u);  // c, s, l, h, and z's closing line
  expect_point(start_point(segs[0]), {0.030, -0.035});
  expect_point(end_point(segs[0]), {0.070, -0.035});
  expect_point(end_point(segs[1]), {0.110, -0.035});
  expect_point(end_point(segs[2]), {0.110, -0.055});
  expect_point(end_point(segs[3]), {0.030, -0.055});
  expect_point(end_point(segs[4]), {0.030, -0.035});
  // The c bulges up in SVG (y - 7.5 at its middle), which is +y in the world.
  expect_point(evaluate(segs[0], 0.5), {0.050, -0.0275});
  EXPECT_EQ(&select_path(doc, "Stroke"), &p);
  EXPECT_THROW((void)select_path(doc, "path2"), SvgError);  // hidden layer
}

// Independent check: shapes in a layer rotated by 90° about (50,50), which maps (x, y) to
// (100 - y, x) in user units (1 mm each).
TEST(SvgDocument, InkscapeShapesInRotatedLayer) {
  const SvgDocument doc = parse_svg(fixture("inkscape_shapes.svg"));
  std::vector<std::string> ids;
  for (const DrawnPath& p : doc.paths) ids.push_back(p.id);
  EXPECT_EQ(ids, (std::vector<std::string>{"rect1", "circle1", "ellipse1", "line1", "polyline1",
                                           "polygon1", "nested", "reshown"}));
  auto world = [](double x, double y) -> Vector2d { return Vector2d(100 - y, -x) * 1e-3; };

  const auto rect = single_subpath_segments(select_path(doc, "rect1"));
  const auto rb = bounds(rect);
  expect_point(rb.min(), Vector2d(0.070, -0.040), 1e-9);
  expect_point(rb.max(), Vector2d(0.090, -0.010), 1e-9);
  // Rounded corners of radius 5 (ry follows rx): perimeter 2(w + h) - 8r + 2πr.
  EXPECT_NEAR(arc_length(flatten(rect, 1e-9)), (100 - 40 + 10 * std::numbers::pi) * 1e-3, 1e-8);
  for (const Vector2d& q : flatten(rect, 1e-9)) {  // the corner at (10,10) is centred at (15,15)
    const Vector2d local(-q.y() * 1e3, 100 - q.x() * 1e3);
    if (local.x() < 15 && local.y() < 15) {
      EXPECT_NEAR((local - Vector2d(15, 15)).norm(), 5, 5 * 4e-7);
    }
  }
  expect_point(start_point(rect.front()), world(15, 10));

  const auto circle = single_subpath_segments(select_path(doc, "circle1"));
  const Polyline cp = flatten(circle, 1e-9);
  for (const Vector2d& q : cp) EXPECT_NEAR((q - world(70, 30)).norm(), 0.010, 1e-8);
  // The 30° cubic pieces lie up to 4e-7·r outside the circle: the length agrees to that order.
  EXPECT_NEAR(arc_length(cp), 2 * std::numbers::pi * 0.010, 0.063 * 4e-7);

  const auto eb = bounds(single_subpath_segments(select_path(doc, "ellipse1")));
  expect_point(eb.min(), Vector2d(0.020, -0.070), 1e-9);
  expect_point(eb.max(), Vector2d(0.040, -0.030), 1e-9);

  const auto line = single_subpath_segments(select_path(doc, "line1"));
  ASSERT_EQ(line.size(), 1u);
  expect_point(end_point(line[0]), world(0, 10));
  EXPECT_EQ(single_subpath_segments(select_path(doc, "polyline1")).size(), 2u);
  EXPECT_EQ(single_subpath_segments(select_path(doc, "polygon1")).size(), 3u);
  EXPECT_TRUE(select_path(doc, "polygon1").subpaths[0].closed);

  // translate(5 0) scale(2) inside the rotation: (0,0) -> (5,0), (10,0) -> (25,0).
  const auto nested = single_subpath_segments(select_path(doc, "Nested"));
  expect_point(start_point(nested[0]), world(5, 0));
  expect_point(end_point(nested[0]), world(25, 0));
}

// Independent check: the 1-user-unit-is-1-px rule applies when there is no viewBox, whatever the
// unit of width/height (SVG 1.1 7.3).
TEST(SvgDocument, MappingWithoutViewBoxIsPx) {
  for (const char* attrs :
       {"", "width='100mm' height='50mm'", "width='3in' height='2in'", "width='10cm' height='10cm'",
        "width='72pt' height='72pt'", "width='300' height='200'", "width='300px' height='200px'"}) {
    expect_point(mapped(attrs, 96, 48), Vector2d(0.0254, -0.0127), 1e-15);
  }
}

// Independent check: width/height units over a viewBox of the same aspect: scale = size/viewBox.
TEST(SvgDocument, MappingUnitsWithViewBox) {
  expect_point(mapped("width='100mm' height='50mm' viewBox='0 0 200 100'", 40, 20),
               {0.020, -0.010});
  expect_point(mapped("width='10cm' height='10cm' viewBox='0 0 10 10'", 1, 2), {0.010, -0.020});
  expect_point(mapped("width='2in' height='2in' viewBox='0 0 100 100'", 50, 50), {0.0254, -0.0254});
  expect_point(mapped("width='72pt' height='72pt' viewBox='0 0 10 10'", 10, 10), {0.0254, -0.0254});
  expect_point(mapped("width='6pc' height='6pc' viewBox='0 0 10 10'", 10, 0), {0.0254, 0});
  expect_point(mapped("width='96px' height='96px' viewBox='0 0 48 48'", 24, 0), {0.0127, 0});
  expect_point(mapped("width='96' height='96' viewBox='0 0 48 48'", 24, 0), {0.0127, 0});
  // No width/height: the viewBox size in px; percentages are treated as absent.
  expect_point(mapped("viewBox='0 0 96 96'", 96, 0), {0.0254, 0});
  expect_point(mapped("width='100%' height='100%' viewBox='0 0 96 96'", 96, 0), {0.0254, 0});
  // Only one dimension: the other follows the viewBox aspect ratio.
  expect_point(mapped("width='100mm' viewBox='0 0 50 25'", 10, 10), {0.020, -0.020});
  // viewBox min-x/min-y move the page, not the mapping: user (0, 0) stays at the origin.
  expect_point(mapped("width='100mm' height='100mm' viewBox='-50 -50 100 100'", 0, 0), {0, 0});
  expect_point(mapped("width='100mm' height='100mm' viewBox='-50 -50 100 100'", 30, -40),
               {0.030, 0.040});
}

// Independent check: preserveAspectRatio on a 200 mm x 100 mm page with a 100 x 100 viewBox
// (7.8): meet scales by 1 mm per unit, slice by 2 mm, none 2 mm in x and 1 mm in y. Alignment only
// places the page: world = origin + s (x, -y).
TEST(SvgDocument, MappingPreserveAspectRatio) {
  const std::string page = "width='200mm' height='100mm' viewBox='0 0 100 100' ";
  auto at = [&](const std::string& par, double x, double y) {
    return mapped(page + (par.empty() ? "" : "preserveAspectRatio='" + par + "'"), x, y);
  };
  expect_point(at("", 10, 10), {0.010, -0.010});  // xMidYMid meet
  expect_point(at("xMidYMid meet", 10, 10), {0.010, -0.010});
  expect_point(at("xMinYMin", 10, 10), {0.010, -0.010});
  expect_point(at("xMaxYMax meet", 10, 10), {0.010, -0.010});
  expect_point(at("defer xMaxYMid", 10, 10), {0.010, -0.010});
  expect_point(at("xMidYMid slice", 10, 10), {0.020, -0.020});
  expect_point(at("xMinYMin slice", 10, 10), {0.020, -0.020});
  expect_point(at("xMinYMax slice", 10, 10), {0.020, -0.020});
  expect_point(at("none", 10, 10), {0.020, -0.010});
}

// Independent check: the override origin shifts everything; the override scale replaces the
// document's metres per user unit; user (0, 0) stays at the origin.
TEST(SvgDocument, MappingOverrides) {
  const std::string page = "width='100mm' height='100mm' viewBox='0 0 100 100'";
  DrawingMapping m;
  m.origin = {0.3, -0.2};
  expect_point(mapped(page, 10, 20, m), {0.3 + 0.010, -0.2 - 0.020});
  m.scale = 0.002;
  expect_point(mapped(page, 10, 20, m), {0.3 + 0.020, -0.2 - 0.040});
  expect_point(mapped("", 10, 20, m), {0.3 + 0.020, -0.2 - 0.040});  // no width, no viewBox
  DrawingMapping s;
  s.scale = 0.002;
  expect_point(mapped("width='100mm' height='100mm' viewBox='-50 -50 100 100'", 10, 0, s),
               {0.020, 0.0});
  const SvgDocument doc = parse_svg(svg(page, "<path d='M 1 1 h 1'/>"), m);
  expect_point(doc.world_from_user * Vector2d(10, 20), {0.32, -0.24});
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()}) {
    DrawingMapping b;
    b.scale = bad;
    EXPECT_THROW((void)parse_svg(svg(page, ""), b), SvgError) << bad;
  }
  DrawingMapping nan_origin;
  nan_origin.origin.x() = std::numeric_limits<double>::quiet_NaN();
  const SvgError origin = error_of([&] { (void)parse_svg(svg(page, ""), nan_origin); });
  EXPECT_EQ(origin.kind(), ErrorKind::InvalidRequest);
  EXPECT_EQ(origin.field(), "svg_origin");
  DrawingMapping zero;
  zero.scale = 0.0;
  EXPECT_EQ(error_of([&] { (void)parse_svg(svg(page, ""), zero); }).field(), "svg_scale");
}

// Independent check: to_world is the importer's own mapping (world_from_user), written out by the
// README's formula, and to_drawing undoes it.
TEST(SvgDocument, DrawingMappingGoesBothWays) {
  const Vector2d mm = Vector2d::Constant(1e-3);
  DrawingMapping m;
  m.origin = {0.1, -0.2};
  expect_point(m.to_world({150, -350}, mm), {0.1 + 0.150, -0.2 + 0.350});
  m.scale = 0.002;
  expect_point(m.to_world({150, -350}, mm), {0.1 + 0.300, -0.2 + 0.700});
  EXPECT_EQ(m.metres_per_unit(mm), Vector2d::Constant(0.002));
  const std::string page = "width='200mm' height='100mm' viewBox='0 0 100 100'";
  for (const std::optional<double> scale : {std::optional<double>{}, std::optional(0.002)}) {
    DrawingMapping d{{0.3, 0.4}, scale};
    const Vector2d page_scale(0.002, 0.001);  // per axis, preserveAspectRatio="none" style
    const SvgDocument doc =
        parse_svg(svg(page + " preserveAspectRatio='none'", "<path d='M 1 1 h 1'/>"), d);
    for (const Vector2d& user : {Vector2d(0, 0), Vector2d(10, -20), Vector2d(-3.5, 7.25)}) {
      expect_point(d.to_world(user, page_scale), doc.world_from_user * user);
      EXPECT_LT((d.to_drawing(d.to_world(user, page_scale), page_scale) - user).norm(), 1e-12);
    }
  }
}

TEST(SvgDocument, BadRootAttributesThrow) {
  for (const char* attrs :
       {"width='-5mm' height='5mm'", "width='0' height='5'", "width='10em' height='10em'",
        "width='abc'", "viewBox='0 0 0 10'", "viewBox='0 0 10'", "viewBox='0 0 10 -1'",
        "viewBox='0 0 10 10' preserveAspectRatio='xMidYMax foo'",
        "viewBox='0 0 10 10' preserveAspectRatio='xmidymid'",
        "viewBox='0 0 10 10' preserveAspectRatio=''"}) {
    EXPECT_THROW((void)parse_svg(svg(attrs, "<path d='M 0 0 h 1'/>")), SvgError) << attrs;
  }
}

// Independent check: transforms compose outer to inner through nested groups and the element.
TEST(SvgDocument, NestedGroupTransforms) {
  const std::string doc =
      svg("",
          "<g transform='translate(100,0)'><g transform='scale(2) , rotate(90)'>"
          "<g transform='matrix(1 0 0 1 0 5)'><path id='p' transform='skewX(45)' d='M 0 1 h 1'/>"
          "</g></g></g>");
  // skewX(45): (0,1) -> (1,1); translate(0,5): (1,6); rotate(90): (-6,1); scale 2: (-12,2);
  // translate(100,0): (88,2).
  expect_point(start_point(import_svg_path(doc, "p")[0]), Vector2d(88, -2) * kPx, 1e-15);
}

// Independent check: hidden content is not a candidate, whichever way it is hidden.
TEST(SvgDocument, HiddenContentIsIgnored) {
  const std::string doc =
      svg("",
          "<path id='a' display='none' d='M 0 0 h 1'/>"
          "<path id='b' style='fill:red; display : none !important' d='M 0 0 h 1'/>"
          "<g style='visibility:hidden'><path id='c' d='M 0 0 h 1'/></g>"
          "<path id='d' visibility='collapse' d='M 0 0 h 1'/>"
          "<g display='none'><path id='e' style='visibility:visible' d='M 0 0 h 1'/></g>"
          "<svg:path id='f' xmlns:svg='http://www.w3.org/2000/svg' d='M 0 0 h 1'/>"
          "<path id='g' d='M 0 0 h 1' style='display:inline'/>");
  const SvgDocument parsed = parse_svg(doc);
  std::vector<std::string> ids;
  for (const DrawnPath& p : parsed.paths) ids.push_back(p.id);
  EXPECT_EQ(ids, (std::vector<std::string>{"f", "g"}));
}

// Independent check: 9.2 rect radius rules, against closed-form perimeters.
TEST(SvgDocument, RectRadiusRules) {
  auto perimeter = [](const std::string& rect) {
    return arc_length(flatten(import_svg_path(svg("", rect)), 1e-9)) / kPx;
  };
  const double pi = std::numbers::pi;
  const double arc_tol = 100 * 4e-7;  // corner arcs are cubics within 4e-7 of their radius
  EXPECT_NEAR(perimeter("<rect width='40' height='20'/>"), 120, 1e-9);
  EXPECT_NEAR(perimeter("<rect width='40' height='20' ry='4'/>"), 120 - 32 + 8 * pi, arc_tol);
  EXPECT_NEAR(perimeter("<rect width='40' height='20' rx='10' ry='50'/>"), 40 + 20 * pi, arc_tol);
  EXPECT_NEAR(perimeter("<rect width='20' height='20' rx='15'/>"), 20 * pi, arc_tol);  // a circle
  EXPECT_NEAR(perimeter("<rect width='40' height='20' rx='0' ry='5'/>"), 120, 1e-9);
  EXPECT_NEAR(perimeter("<rect width='10mm' height='5mm'/>") * kPx, 0.030, 1e-9);
  // Zero size disables rendering: not a candidate.
  EXPECT_TRUE(parse_svg(svg("", "<rect width='0' height='5'/><circle r='0'/>")).paths.empty());
  // Negative sizes are errors of that element.
  const SvgDocument neg = parse_svg(svg("", "<rect id='r' width='-1' height='5'/>"));
  ASSERT_EQ(neg.paths.size(), 1u);
  ASSERT_TRUE(neg.paths[0].error);
  EXPECT_THROW((void)single_subpath_segments(neg.paths[0]), SvgError);
}

TEST(SvgDocument, SelectionErrorsListCandidates) {
  const std::string two = svg("",
                              "<path id='one' d='M 0 0 h 1'/><rect id='two' width='1' height='1'/>"
                              "<path inkscape:label='three' d='M 0 0 h 1'/>");
  const SvgError ambiguous = error_of([&] { (void)import_svg_path(two); });
  for (const char* text : {"3 paths", "'one'", "<rect> id 'two'", "label 'three'"}) {
    EXPECT_TRUE(contains(ambiguous, text)) << ambiguous.what();
  }
  EXPECT_EQ(import_svg_path(two, "three").size(), 1u);
  EXPECT_EQ(ambiguous.kind(), ErrorKind::InvalidInput);
  EXPECT_EQ(ambiguous.field(), "path_id");
  const SvgError unknown = error_of([&] { (void)import_svg_path(two, "four"); });
  EXPECT_TRUE(contains(unknown, "'four'") && contains(unknown, "'two'")) << unknown.what();
  EXPECT_EQ(unknown.kind(), ErrorKind::NotFound);
  EXPECT_EQ(unknown.field(), "path_id");
  const SvgError malformed = error_of([&] { (void)import_svg_path("<svg"); });
  EXPECT_EQ(malformed.kind(), ErrorKind::InvalidInput);
  EXPECT_EQ(malformed.field(), "svg");
  // In the operator's words, with the line: no parser-internal error names.
  const SvgError unclosed = error_of([&] {
    (void)import_svg_path(
        "<svg xmlns=\"http://www.w3.org/2000/svg\">\n<path d=\"M 0 0 L 1 1\"\n</svg>");
  });
  EXPECT_NE(std::string(unclosed.what()).find("line 2"), std::string::npos) << unclosed.what();
  EXPECT_NE(std::string(unclosed.what()).find("not closed or badly written"), std::string::npos)
      << unclosed.what();
  EXPECT_EQ(std::string(unclosed.what()).find("XML_ERROR"), std::string::npos) << unclosed.what();
  EXPECT_THROW((void)import_svg_path(svg("", "<text>hi</text>")), SvgError);
  // Several subpaths: a clear error naming the path.
  const SvgError strokes = error_of(
      [&] { (void)import_svg_path(svg("", "<path id='two_strokes' d='M 0 0 h 1 M 5 5 h 1'/>")); });
  EXPECT_TRUE(contains(strokes, "2 subpaths")) << strokes.what();
  EXPECT_EQ(strokes.element_id(), "two_strokes");
  EXPECT_EQ(strokes.line(), 1);
  // A bare moveto draws nothing and does not count as a subpath.
  EXPECT_EQ(import_svg_path(svg("", "<path d='M 0 0 h 1 M 5 5'/>")).size(), 1u);
}

// Independent check: the selected path's data error is reported with its element, line and
// offset, and the geometry before it is still visible; other paths' errors do not matter.
TEST(SvgDocument, PathDataErrorsAreVisibleAndRejected) {
  const std::string doc =
      svg("", "\n<path id='ok' d='M 0 0 h 1'/>\n<path id='bad' d='M 0 0 h 1 a 1 1 0 2 0 1 1'/>");
  const SvgDocument parsed = parse_svg(doc);
  const DrawnPath& bad = select_path(parsed, "bad");
  ASSERT_TRUE(bad.error);
  ASSERT_EQ(bad.subpaths.size(), 1u);
  EXPECT_EQ(bad.subpaths[0].segments.size(), 1u);
  const SvgError rejected = error_of([&] { (void)single_subpath_segments(bad); });
  for (const char* text : {"arc flag", "offset 18", "'bad'", "line 3"}) {
    EXPECT_TRUE(contains(rejected, text)) << rejected.what();
  }
  EXPECT_EQ(rejected.line(), 3);
  EXPECT_EQ(import_svg_path(doc, "ok").size(), 1u);
  // A bad group transform poisons its content only.
  const std::string t = svg("",
                            "<g transform='rotate(1 2)'><path id='in' d='M 0 0 h 1'/></g>"
                            "<path id='out' d='M 0 0 h 1'/>");
  EXPECT_THROW((void)import_svg_path(t, "in"), SvgError);
  EXPECT_EQ(import_svg_path(t, "out").size(), 1u);
  // Odd points: drawn up to the last pair, and reported.
  const SvgDocument odd = parse_svg(svg("", "<polyline points='0 0 1 1 2'/>"));
  ASSERT_TRUE(odd.paths.at(0).error);
  EXPECT_EQ(odd.paths[0].subpaths.at(0).segments.size(), 1u);
}

// Independent check: a drawing with a multi-megabyte embedded base64 template parses and the
// template is ignored. Its parse time is armop-bench's BM_SvgLargeEmbeddedImage: a wall-time bound
// here would fail on a loaded machine, not on a slow parser.
TEST(SvgDocument, LargeEmbeddedImageIsIgnored) {
  std::string image = "<image width='100' height='100' xlink:href='data:image/png;base64,";
  const std::string alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  image.reserve(image.size() + 8'000'000);
  for (std::size_t i = 0; i < 8'000'000; ++i) {
    image += alphabet[(i * 7919) % 64];
    if (i % 76 == 75) image += '\n';  // as base64 encoders wrap lines
  }
  image += "'/>";
  const std::string doc =
      svg("xmlns:xlink='http://www.w3.org/1999/xlink' width='100mm' "
          "height='100mm' viewBox='0 0 100 100'",
          "<g inkscape:groupmode='layer'>" + image + "</g><path id='p' d='M 10 10 h 5'/>");
  const auto segs = import_svg_path(doc);
  ASSERT_EQ(segs.size(), 1u);
  expect_point(end_point(segs[0]), {0.015, -0.010});
}

// Independent check: malformed documents give SvgError, never a crash (how fast:
// armop-bench's BM_SvgMalformedDocuments).
TEST(SvgDocument, MalformedDocumentsThrow) {
  for (const std::string& bad :
       {std::string(""), std::string("not xml"), std::string("<svg><path d='M 0 0'/>"),
        std::string("<html/>"), std::string("<svg><g></svg>"), std::string("\0\0\0", 3),
        std::string("<?xml version='1.0'?>")}) {
    EXPECT_THROW((void)parse_svg(bad), SvgError) << bad;
  }
  std::string deep = "<svg>";
  for (int i = 0; i < 100000; ++i) deep += "<g>";
  EXPECT_THROW((void)parse_svg(deep), SvgError);
  EXPECT_THROW((void)parse_svg(std::string(65u << 20, ' ')), SvgError);  // above 64 MiB
  // Junk everywhere a micro-syntax is read: element errors, not crashes.
  const SvgDocument junk = parse_svg(
      svg("",
          "<path id='a' d='M 0 0 L nan inf'/><circle id='b' r='1e999'/><rect id='c' width='x' "
          "height='1'/><line id='d' x1='1' x2='2' y2='--1'/><polygon id='e' points='1,2,'/>"));
  ASSERT_EQ(junk.paths.size(), 5u);
  for (const DrawnPath& p : junk.paths) EXPECT_TRUE(p.error) << p.id;
}

// Independent check: template content (armop:role="template" in kArmopNamespace) is no candidate,
// however deep it sits and whether it is a layer or a single shape; other roles, the layer the
// operator draws in, and the same attribute in another namespace still count.
TEST(SvgDocument, TemplateContentIsIgnored) {
  auto ids_of = [](const std::string& doc) {
    std::vector<std::string> ids;
    for (const DrawnPath& p : parse_svg(doc).paths) ids.push_back(p.id);
    return ids;
  };
  const std::string body =
      "<g inkscape:groupmode='layer' armop:role='template' sodipodi:insensitive='true'>"
      "<path id='t1' d='M 0 0 h 1'/><g><rect id='t2' width='1' height='1'/></g></g>"
      "<circle id='t3' armop:role=' template ' r='1'/>"
      "<g armop:role='notes'><path id='kept' d='M 0 0 h 1'/></g>"
      "<g inkscape:groupmode='layer' inkscape:label='draw here'><path id='drawn' d='M 0 0 h 1'/>"
      "</g>";
  const std::vector<std::string> expected{"kept", "drawn"};
  EXPECT_EQ(ids_of(svg("xmlns:armop='https://armop.dev/ns'", body)), expected);
  // Without a declaration the conventional prefix is assumed.
  EXPECT_EQ(ids_of(svg("", body)), expected);
  // An editor may rename the prefix; the namespace is what counts.
  std::string renamed = body;
  for (std::size_t at; (at = renamed.find("armop:")) != std::string::npos;) {
    renamed.replace(at, 6, "ns7:");
  }
  EXPECT_EQ(ids_of(svg("xmlns:ns7='https://armop.dev/ns'", renamed)), expected);
  // "armop:" bound to some other namespace is someone else's attribute.
  EXPECT_EQ(ids_of(svg("xmlns:armop='https://example.org/other'", body)),
            (std::vector<std::string>{"t1", "t2", "t3", "kept", "drawn"}));
}

// Independent check: an Inkscape-style template whose only path is the operator's, in mm user
// units with a viewBox offset: the template layers do not make the selection ambiguous and the
// stroke keeps world = (x mm, -y mm).
TEST(SvgDocument, DrawingIntoATemplateImportsTheOperatorsPath) {
  auto doc = [](const std::string& drawn) {
    return svg(
        "xmlns:armop='https://armop.dev/ns' width='1700mm' height='1700mm' "
        "viewBox='-850 -1150 1700 1700'",
        "<g id='layer_grid' inkscape:groupmode='layer' inkscape:label='Grid' "
        "sodipodi:insensitive='true' armop:role='template'>"
        "<line x1='-850' y1='0' x2='850' y2='0'/><path d='M 0 0 V -1000'/></g>"
        "<g id='layer_limits' inkscape:groupmode='layer' armop:role='template'>"
        "<path id='limits' d='M 700 -300 L -700 -300 Z' style='fill:green'/></g>"
        "<g id='draw_here' inkscape:groupmode='layer' inkscape:label='draw here'>" +
            drawn + "</g>");
  };
  const std::vector<Segment> segs =
      import_svg_path(doc("<path id='p' d='m 400,-200 h 100 v -50'/>"));
  ASSERT_EQ(segs.size(), 2u);
  expect_point(start_point(segs[0]), {0.400, 0.200});
  expect_point(end_point(segs[0]), {0.500, 0.200});
  expect_point(end_point(segs[1]), {0.500, 0.250});
  // Before the operator draws, a template offers nothing to plan, and says so.
  EXPECT_TRUE(parse_svg(doc("")).paths.empty());
  EXPECT_TRUE(contains(error_of([&] { (void)import_svg_path(doc("")); }), "no visible path"));
}

}  // namespace
}  // namespace armop::planner
