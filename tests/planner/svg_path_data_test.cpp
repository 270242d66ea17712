// Path-data parser (SVG 1.1 8.3) against hand-computed geometry, and its error processing (F.2).
#include <gtest/gtest.h>

#include <string>

#include "armop/planner/svg.hpp"

namespace armop::planner {
namespace {

using Eigen::Vector2d;

const LineSegment& line_at(const Subpath& sub, std::size_t i) {
  return std::get<LineSegment>(sub.segments.at(i));
}
const CubicSegment& cubic_at(const Subpath& sub, std::size_t i) {
  return std::get<CubicSegment>(sub.segments.at(i));
}

PathData parse_ok(std::string_view d) {
  PathData p = parse_path_data(d);
  EXPECT_FALSE(p.error) << d << ": " << p.error->message;
  return p;
}

void expect_point(const Vector2d& actual, double x, double y, double tol = 1e-12) {
  EXPECT_NEAR(actual.x(), x, tol);
  EXPECT_NEAR(actual.y(), y, tol);
}

// Independent check: each command's hand-computed end point, relative and absolute.
TEST(SvgPathData, MoveLineHorizontalVerticalAbsoluteAndRelative) {
  const PathData p = parse_ok("M 10 20 L 30 40 l 5 -5 H 50 h -10 V 0 v 7");
  ASSERT_EQ(p.subpaths.size(), 1u);
  const Subpath& s = p.subpaths[0];
  expect_point(s.start, 10, 20);
  ASSERT_EQ(s.segments.size(), 6u);
  expect_point(line_at(s, 0).p1, 30, 40);
  expect_point(line_at(s, 1).p1, 35, 35);
  expect_point(line_at(s, 2).p1, 50, 35);
  expect_point(line_at(s, 3).p1, 40, 35);
  expect_point(line_at(s, 4).p1, 40, 0);
  expect_point(line_at(s, 5).p1, 40, 7);
  for (std::size_t i = 1; i < s.segments.size(); ++i) {
    EXPECT_EQ(start_point(s.segments[i]), end_point(s.segments[i - 1]));
  }
  EXPECT_FALSE(s.closed);
}

// Independent check: 8.3.2 says pairs after M are implicit absolute linetos, after m relative ones,
// and a leading m is absolute.
TEST(SvgPathData, ImplicitLinetoAfterMoveto) {
  const PathData a = parse_ok("M 1 1 2 2 3 1");
  ASSERT_EQ(a.subpaths[0].segments.size(), 2u);
  expect_point(line_at(a.subpaths[0], 1).p1, 3, 1);
  const PathData r = parse_ok("m 1 1 2 2 3 1");
  expect_point(r.subpaths[0].start, 1, 1);
  expect_point(line_at(r.subpaths[0], 0).p1, 3, 3);
  expect_point(line_at(r.subpaths[0], 1).p1, 6, 4);
  const PathData again = parse_ok("M 0 0 L 1 0 m 1 1 1 0");
  ASSERT_EQ(again.subpaths.size(), 2u);
  expect_point(again.subpaths[1].start, 2, 1);
  expect_point(line_at(again.subpaths[1], 0).p1, 3, 1);
}

// Independent check: Bézier control points as written, relative to the segment's start point.
TEST(SvgPathData, CubicAbsoluteAndRelative) {
  const PathData p = parse_ok("M 0 0 C 1 2 3 4 5 6 c 1 1 2 2 3 0");
  const CubicSegment& a = cubic_at(p.subpaths[0], 0);
  expect_point(a.p1, 1, 2);
  expect_point(a.p2, 3, 4);
  expect_point(a.p3, 5, 6);
  const CubicSegment& b = cubic_at(p.subpaths[0], 1);
  expect_point(b.p0, 5, 6);
  expect_point(b.p1, 6, 7);
  expect_point(b.p2, 7, 8);
  expect_point(b.p3, 8, 6);
}

// Independent check: 8.3.6, S reflects the previous second control point about the current point
// after C/S and uses the current point after anything else.
TEST(SvgPathData, SmoothCubicReflection) {
  const PathData p = parse_ok("M 0 0 C 0 10 10 10 10 0 S 20 -10 20 0 s 10 10 10 0");
  const Subpath& s = p.subpaths[0];
  expect_point(cubic_at(s, 1).p1, 10, -10);  // reflection of (10,10) about (10,0)
  expect_point(cubic_at(s, 1).p2, 20, -10);
  expect_point(cubic_at(s, 2).p1, 20, 10);  // reflection of (20,-10) about (20,0)
  expect_point(cubic_at(s, 2).p2, 30, 10);
  expect_point(cubic_at(s, 2).p3, 30, 0);
  const PathData after_line = parse_ok("M 0 0 L 5 5 S 10 10 20 5");
  expect_point(cubic_at(after_line.subpaths[0], 1).p1, 5, 5);
  const PathData after_quad = parse_ok("M 0 0 Q 5 5 10 0 S 15 5 20 0");
  expect_point(cubic_at(after_quad.subpaths[0], 1).p1, 10, 0);
}

// Independent check: the elevated cubic must trace the quadratic B(t) = (1-t)²P0 + 2t(1-t)Q + t²P1.
TEST(SvgPathData, QuadraticBecomesExactCubic) {
  const PathData p = parse_ok("M 1 2 Q 7 9 13 2 q 3 -4 6 0");
  const Subpath& s = p.subpaths[0];
  auto quad = [](Vector2d p0, Vector2d q, Vector2d p1, double t) -> Vector2d {
    return (1 - t) * (1 - t) * p0 + 2 * t * (1 - t) * q + t * t * p1;
  };
  for (double t = 0.0; t <= 1.0; t += 0.125) {
    const Vector2d a = evaluate(s.segments[0], t);
    const Vector2d qa = quad({1, 2}, {7, 9}, {13, 2}, t);
    EXPECT_NEAR((a - qa).norm(), 0.0, 1e-12);
    const Vector2d b = evaluate(s.segments[1], t);
    const Vector2d qb = quad({13, 2}, {16, -2}, {19, 2}, t);
    EXPECT_NEAR((b - qb).norm(), 0.0, 1e-12);
  }
}

// Independent check: 8.3.7, T reflects the previous quadratic control point after Q/T, else it is
// the current point (a straight line).
TEST(SvgPathData, SmoothQuadraticReflection) {
  const PathData p = parse_ok("M 0 0 Q 5 10 10 0 T 20 0 t 10 0");
  const Subpath& s = p.subpaths[0];
  // Control of T is (15,-10); of t it is the reflection of that about (20,0): (25,10).
  const Vector2d mid_t = evaluate(s.segments[1], 0.5);
  expect_point(mid_t, 0.25 * 10 + 0.5 * 15 + 0.25 * 20, 0.5 * -10);
  const Vector2d mid_tt = evaluate(s.segments[2], 0.5);
  expect_point(mid_tt, 0.25 * 20 + 0.5 * 25 + 0.25 * 30, 0.5 * 10);
  const PathData after_line = parse_ok("M 0 0 L 10 0 T 20 10");
  const CubicSegment& c = cubic_at(after_line.subpaths[0], 1);
  // Control point = current point: the cubic's control points lie on the chord.
  expect_point(c.p1, 10, 0);
  expect_point(c.p2, 10 + 10 / 3.0, 10 / 3.0);
}

// Independent check: a half circle of radius 5 from (0,0) to (10,0); with sweep-flag 1 it passes
// through the positive-angle side, y = -5 in SVG's y-down frame.
TEST(SvgPathData, ArcAbsoluteAndRelative) {
  const PathData p = parse_ok("M 0 0 A 5 5 0 0 1 10 0 a 5 5 0 0 1 -10 0");
  const Subpath& s = p.subpaths[0];
  ASSERT_GE(s.segments.size(), 2u);
  Vector2d lowest(0, 0), highest(0, 0);
  for (const Segment& seg : s.segments) {
    for (double t = 0; t <= 1.0; t += 0.25) {
      const Vector2d q = evaluate(seg, t);
      EXPECT_NEAR((q - Vector2d(5, 0)).norm(), 5.0, 5e-6);
      if (q.y() < lowest.y()) lowest = q;
      if (q.y() > highest.y()) highest = q;
    }
  }
  EXPECT_NEAR(lowest.y(), -5.0, 1e-9);
  EXPECT_NEAR(highest.y(), 5.0, 1e-9);
  EXPECT_EQ(end_point(s.segments.back()), Vector2d(0, 0));
}

// Independent check: 8.3.3, after Z the current point is the subpath's start, so a relative m or a
// drawing command continues from there.
TEST(SvgPathData, ClosepathThenRelativeMoveAndThenDrawing) {
  const PathData p = parse_ok("M 10 10 L 20 10 L 20 20 Z m 5 5 l 1 0 z L 0 0");
  ASSERT_EQ(p.subpaths.size(), 3u);
  EXPECT_TRUE(p.subpaths[0].closed);
  ASSERT_EQ(p.subpaths[0].segments.size(), 3u);
  expect_point(line_at(p.subpaths[0], 2).p1, 10, 10);
  expect_point(p.subpaths[1].start, 15, 15);
  EXPECT_TRUE(p.subpaths[1].closed);
  // "z L": the new subpath starts at the closed one's start (15,15).
  expect_point(p.subpaths[2].start, 15, 15);
  expect_point(line_at(p.subpaths[2], 0).p1, 0, 0);
  // Closing where the subpath started adds no zero-length segment.
  const PathData square = parse_ok("M 0 0 H 1 V 1 H 0 V 0 Z");
  EXPECT_EQ(square.subpaths[0].segments.size(), 4u);
}

// Independent check: 8.3.9 number grammar; greedy scanning splits "1.5.5" and "-1-2".
TEST(SvgPathData, PackedNumbersAndExponents) {
  const PathData p = parse_ok("M1.5.5L-1-2l1e2,2E-1 .5-.5 L+3,+4e+0");
  const Subpath& s = p.subpaths[0];
  expect_point(s.start, 1.5, 0.5);
  expect_point(line_at(s, 0).p1, -1, -2);
  expect_point(line_at(s, 1).p1, 99, -1.8);
  expect_point(line_at(s, 2).p1, 99.5, -2.3);
  expect_point(line_at(s, 3).p1, 3, 4);
  const PathData ws = parse_ok("\t\r\n M\n0,0\fL 1 ,1 ,2, 2\n");
  EXPECT_EQ(ws.subpaths[0].segments.size(), 2u);
}

// Independent check: flags are single characters, so "00 1 1" is flags 0,0 and point (1,1).
TEST(SvgPathData, PackedArcFlags) {
  const PathData a = parse_ok("M 0 0 a1 1 0 00 1 1");
  const PathData b = parse_ok("M 0 0 a 1 1 0 0 0 1 1");
  ASSERT_EQ(a.subpaths[0].segments.size(), b.subpaths[0].segments.size());
  EXPECT_EQ(end_point(a.subpaths[0].segments.back()), Vector2d(1, 1));
  const PathData c = parse_ok("M 0 0 a1 1 0 111 1");
  EXPECT_EQ(end_point(c.subpaths[0].segments.back()), Vector2d(1, 1));
}

TEST(SvgPathData, EmptyDataIsNoGeometryAndNoError) {
  const PathData p = parse_path_data("  \n ");
  EXPECT_TRUE(p.subpaths.empty());
  EXPECT_FALSE(p.error);
}

struct BadCase {
  const char* d;
  std::size_t subpaths;      // geometry kept before the error
  std::size_t segments;      // in the last kept subpath
  std::size_t error_offset;  // where the error is reported
};

// Independent check: F.2, render up to the command containing the first error and report it at the
// offending byte.
TEST(SvgPathData, ErrorsKeepGeometryBeforeTheFailingCommand) {
  const BadCase cases[] = {
      {"M 0 0 L 1 1 L 2", 1, 1, 15},            // truncated coordinate pair
      {"M 0 0 L 1 1 2", 1, 1, 13},              // truncated implicit repeat
      {"M 0 0 h 1 a 1 1 0 2 0 1 1", 1, 1, 18},  // bad flag
      {"M 0 0 h 1 a 1 1 0 1 -1 1 1", 1, 1, 20},
      {"M 0 0 L nan 1", 1, 0, 8},
      {"M 0 0 L inf 1", 1, 0, 8},
      {"M 0 0 L 1 1 X 3 3", 1, 1, 12},  // unknown command
      {"M 0 0 L , 1", 1, 0, 8},         // missing number
      {"M 0 0 L 1 1,", 1, 1, 12},       // comma promising a number
      {"M 0 0 H 1 Z 3", 1, 2, 12},      // numbers after Z
      {"M 0 0 L 1e999 1", 1, 0, 8},     // out of range
      {"M 0 0 L 1e", 1, 0, 9},          // exponent without digits is not a number
      {"L 1 1", 0, 0, 0},               // must start with moveto
      {"M,0 0", 0, 0, 1},
      {"M 0 0 H 40#90", 1, 1, 10},
  };
  for (const BadCase& c : cases) {
    const PathData p = parse_path_data(c.d);
    ASSERT_TRUE(p.error) << c.d;
    EXPECT_EQ(p.error->offset, c.error_offset) << c.d << ": " << p.error->message;
    EXPECT_NE(p.error->message.find("offset " + std::to_string(c.error_offset)), std::string::npos)
        << p.error->message;
    ASSERT_EQ(p.subpaths.size(), c.subpaths) << c.d;
    if (c.subpaths > 0) {
      EXPECT_EQ(p.subpaths.back().segments.size(), c.segments) << c.d;
    }
  }
}

// Independent check: finite numbers whose relative sum overflows give an error, not infinities.
TEST(SvgPathData, OverflowingRelativeCoordinatesAreAnError) {
  const PathData p = parse_path_data("M 1e308 0 l 1e308 0 l 1 1");
  ASSERT_TRUE(p.error);
  ASSERT_EQ(p.subpaths.size(), 1u);
  EXPECT_TRUE(p.subpaths[0].segments.empty());
  EXPECT_TRUE(p.subpaths[0].start.allFinite());
}

// Independent check: a million repeated coordinates parse (a parser that recursed per coordinate
// would overflow the stack) into a million segments. How the time grows is armop-bench's
// BM_SvgRepeatedCoordinates, over 10^4 to 10^6 coordinates: a wall-time bound here would fail on a
// loaded machine, not on a slow parser.
TEST(SvgPathData, MillionRepeatedCoordinatesParse) {
  std::string d = "M 0 0 l";
  d.reserve(8'000'000);
  for (int i = 0; i < 1'000'000; ++i) d += " 1,0";
  const PathData p = parse_path_data(d);
  EXPECT_FALSE(p.error);
  ASSERT_EQ(p.subpaths.at(0).segments.size(), 1'000'000u);
  expect_point(end_point(p.subpaths[0].segments.back()), 1e6, 0);
  // A million bare numbers after an error-free start, then garbage: error found at the end.
  std::string bad = d + " #";
  const PathData q = parse_path_data(bad);
  ASSERT_TRUE(q.error);
  EXPECT_EQ(q.error->offset, bad.size() - 1);
  EXPECT_LE(q.error->message.size(), 200u);  // the context quoted is bounded
}

}  // namespace
}  // namespace armop::planner
