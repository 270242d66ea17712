// Flattening with a chord-error bound, arc length and arc-length resampling.
#include "armop/planner/path_geometry.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "armop/planner/svg.hpp"
#include "expect_error.hpp"

namespace armop::planner {
namespace {

using Eigen::Vector2d;

double distance_to(const Vector2d& p, const Polyline& poly) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i + 1 < poly.size(); ++i) {
    const Vector2d ab = poly[i + 1] - poly[i];
    const double len2 = ab.squaredNorm();
    const double t = len2 > 0 ? std::clamp((p - poly[i]).dot(ab) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, (p - (poly[i] + t * ab)).norm());
  }
  return poly.size() == 1 ? (p - poly[0]).norm() : best;
}

TEST(PathGeometry, EvaluateEndpointsAndTransform) {
  const Segment c = CubicSegment{{0, 0}, {1, 2}, {3, 2}, {4, 0}};
  EXPECT_EQ(evaluate(c, 0.0), Vector2d(0, 0));
  EXPECT_EQ(evaluate(c, 1.0), Vector2d(4, 0));
  EXPECT_NEAR((evaluate(c, 0.5) - Vector2d(2, 1.5)).norm(), 0.0,
              1e-15);  // (0+3+9+4)/8, (0+6+6+0)/8
  const Eigen::Affine2d t = Eigen::Translation2d(1, 1) * Eigen::Rotation2Dd(std::numbers::pi / 2);
  const Segment moved = transformed(c, t);
  // Affine invariance: transforming the control points transforms every curve point.
  EXPECT_NEAR((evaluate(moved, 0.3) - t * evaluate(c, 0.3)).norm(), 0.0, 1e-14);
  EXPECT_EQ(end_point(transformed(LineSegment{{0, 0}, {2, 0}}, t)), t * Vector2d(2, 0));
}

// Independent check: dense evaluation of random cubics stays within the tolerance of the polyline,
// whose ends are the path's ends. Seeded for determinism.
TEST(PathGeometry, ChordErrorBoundHoldsAgainstDenseEvaluation) {
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> coord(-0.5, 0.5);
  for (double tol : {1e-2, 1e-4, 1e-6}) {
    for (int trial = 0; trial < (tol < 1e-5 ? 5 : 30); ++trial) {
      std::vector<Segment> segs;
      Vector2d p(coord(rng), coord(rng));
      for (int k = 0; k < 3; ++k) {
        const Vector2d c1(coord(rng), coord(rng)), c2(coord(rng), coord(rng)),
            p3(coord(rng), coord(rng));
        segs.push_back(CubicSegment{p, c1, c2, p3});
        segs.push_back(LineSegment{p3, p3 + Vector2d(0.1, 0.0)});
        p = p3 + Vector2d(0.1, 0.0);
      }
      const Polyline poly = flatten(segs, tol);
      EXPECT_EQ(poly.front(), start_point(segs.front()));
      EXPECT_EQ(poly.back(), end_point(segs.back()));
      double worst = 0.0;
      for (const Segment& s : segs) {
        for (int i = 0; i <= 300; ++i) {
          worst = std::max(worst, distance_to(evaluate(s, i / 300.0), poly));
        }
      }
      EXPECT_LE(worst, tol * (1 + 1e-9)) << "tol " << tol << " trial " << trial;
    }
  }
}

// Independent check: a circle of radius r flattened finely has length 2πr (the polyline is shorter
// by about r·θ²/24 per chord, here ~1e-6 relative).
TEST(PathGeometry, CircleCircumferenceRoundTrip) {
  const double r = 0.3;
  std::vector<Segment> segs;
  append_svg_arc({r, 0}, r, r, 0, false, true, {-r, 0}, segs);
  append_svg_arc({-r, 0}, r, r, 0, false, true, {r, 0}, segs);
  const Polyline poly = flatten(segs, 1e-7);
  EXPECT_NEAR(arc_length(poly), 2 * std::numbers::pi * r, 2e-6);
  for (const Vector2d& p : poly) EXPECT_NEAR(p.norm(), r, 1e-7 + r * 4e-7);
}

TEST(PathGeometry, ArcLengthOfSimplePolylines) {
  EXPECT_EQ(arc_length(Polyline{}), 0.0);
  EXPECT_EQ(arc_length(Polyline{{1, 1}}), 0.0);
  EXPECT_DOUBLE_EQ(arc_length(Polyline{{0, 0}, {3, 4}, {3, 0}}), 9.0);
}

// Independent check: resampling an L shape of length 2 at hand-computed arc lengths.
TEST(PathGeometry, ResampleCountOnCorner) {
  const Polyline l{{0, 0}, {1, 0}, {1, 1}};
  const Polyline r = resample_count(l, 5);
  const Polyline expected{{0, 0}, {0.5, 0}, {1, 0}, {1, 0.5}, {1, 1}};
  ASSERT_EQ(r.size(), expected.size());
  for (std::size_t i = 0; i < r.size(); ++i) EXPECT_NEAR((r[i] - expected[i]).norm(), 0, 1e-15);
  const Polyline two = resample_count(l, 2);
  EXPECT_EQ(two.front(), l.front());
  EXPECT_EQ(two.back(), l.back());
}

// Independent check: on a finely flattened circle, equal arc length means equal chords.
TEST(PathGeometry, ResampleCountIsUniformAlongArcLength) {
  std::vector<Segment> segs;
  append_svg_arc({1, 0}, 1, 1, 0, false, true, {-1, 0}, segs);
  const Polyline poly = flatten(segs, 1e-9);
  const Polyline r = resample_count(poly, 37);
  ASSERT_EQ(r.size(), 37u);
  const double chord = 2 * std::sin(std::numbers::pi / 36 / 2);
  for (std::size_t i = 1; i < r.size(); ++i) EXPECT_NEAR((r[i] - r[i - 1]).norm(), chord, 1e-6);
  EXPECT_EQ(r.front(), Vector2d(1, 0));
  EXPECT_EQ(r.back(), Vector2d(-1, 0));
}

TEST(PathGeometry, ResampleSpacing) {
  const Polyline l{{0, 0}, {1, 0}, {1, 1}};
  const Polyline r = resample_spacing(l, 0.3);
  ASSERT_EQ(r.size(), 8u);  // 0, 0.3, ..., 1.8, then the end at 2.0
  for (std::size_t i = 1; i + 1 < r.size(); ++i) {
    const double s0 = r[i - 1].x() + r[i - 1].y();  // arc length on this L shape
    const double s1 = r[i].x() + r[i].y();
    EXPECT_NEAR(s1 - s0, 0.3, 1e-12);
  }
  EXPECT_EQ(r.back(), Vector2d(1, 1));
  // An exact multiple does not add a duplicate end point.
  const Polyline m = resample_spacing(l, 0.5);
  ASSERT_EQ(m.size(), 5u);
  EXPECT_EQ(m.back(), Vector2d(1, 1));
  // Degenerate polylines.
  EXPECT_EQ(resample_spacing(Polyline{{2, 3}}, 0.1).size(), 1u);
  EXPECT_EQ(resample_count(Polyline{{2, 3}, {2, 3}}, 4), Polyline(4, Vector2d(2, 3)));
}

TEST(PathGeometry, BadArgumentsThrow) {
  const std::vector<Segment> segs{LineSegment{{0, 0}, {1, 0}}};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_ERROR((void)flatten(segs, 0.0), ErrorKind::InvalidRequest, "max_chord_error");
  EXPECT_ERROR((void)flatten(segs, nan), ErrorKind::InvalidRequest, "max_chord_error");
  EXPECT_ERROR((void)flatten(std::vector<Segment>{LineSegment{{0, 0}, {nan, 0}}}, 1e-3),
               ErrorKind::InvalidRequest, "segments");
  EXPECT_ERROR((void)resample_count(Polyline{}, 3), ErrorKind::InvalidRequest, "polyline");
  EXPECT_ERROR((void)resample_count(Polyline{{0, 0}, {1, 0}}, 1), ErrorKind::InvalidRequest,
               "count");
  EXPECT_ERROR((void)resample_spacing(Polyline{{0, 0}, {1, 0}}, 0.0), ErrorKind::InvalidRequest,
               "spacing");
  EXPECT_ERROR((void)resample_spacing(Polyline{{0, 0}, {1, 0}}, -1.0), ErrorKind::InvalidRequest,
               "spacing");
  EXPECT_ERROR((void)resample_spacing(Polyline{{0, 0}, {1e9, 0}}, 1e-3), ErrorKind::InvalidRequest,
               "spacing");
  // A tolerance far below the path's size is refused instead of exhausting memory.
  const std::vector<Segment> huge{CubicSegment{{0, 0}, {0, 1e6}, {1e6, 1e6}, {1e6, 0}}};
  EXPECT_ERROR((void)flatten(huge, 1e-9), ErrorKind::InvalidRequest, "max_chord_error");
  EXPECT_TRUE(flatten(std::vector<Segment>{}, 1e-3).empty());
}

}  // namespace
}  // namespace armop::planner
