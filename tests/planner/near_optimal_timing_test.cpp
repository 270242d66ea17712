// Drawn paths timed near time-optimally (issue 9): seeded random drawings with corners and smooth
// parts, each checked against an independent time-optimal bound (numerical integration of the
// limit curves on a fine grid of the exact drawing, written here), an independent two-sided
// tolerance check (brute force over a bucket grid), and dense limit checks with eq. 12.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <map>
#include <random>

#include "armop/model/dynamics.hpp"
#include "armop/planner/trajectory_planner.hpp"
#include "path_limits_reference.hpp"

namespace armop::planner {
namespace {

// ---- an independent time-optimal bound ---------------------------------------------------------

// Points every `step` (about) along the exact drawing. Where two segments meet at a corner (the
// tangent turns by more than 1e-3 rad, so the arm has to stop) the point is there twice, as the
// end of one stretch and the start of the next: `stretch` numbers them.
struct Sampled {
  std::vector<Vec2> p;
  std::vector<int> stretch;
  std::vector<bool> corner;
};
Sampled sample_drawing(const std::vector<Segment>& drawing, double step) {
  Sampled out;
  Vec2 last_dir = Vec2::Zero();
  int stretch = 0;
  for (const Segment& seg : drawing) {
    // Parameter steps small enough for `step` of arc length (control polygon bounds the speed).
    double poly = 0.0;
    if (const auto* l = std::get_if<LineSegment>(&seg)) {
      poly = (l->p1 - l->p0).norm();
    } else {
      const auto& c = std::get<CubicSegment>(seg);
      poly = (c.p1 - c.p0).norm() + (c.p2 - c.p1).norm() + (c.p3 - c.p2).norm();
    }
    const int n = std::max(1, static_cast<int>(std::ceil(poly / step)));
    const Vec2 start_dir = (evaluate(seg, 1e-6) - evaluate(seg, 0.0)).normalized();
    bool corner = false;
    if (!out.p.empty()) {
      corner = std::acos(std::clamp(last_dir.dot(start_dir), -1.0, 1.0)) > 1e-3;
      if (corner) {
        out.corner.back() = true;
        ++stretch;
      }
    }
    for (int k = out.p.empty() || corner ? 0 : 1; k <= n; ++k) {
      out.p.push_back(evaluate(seg, static_cast<double>(k) / n));
      out.stretch.push_back(stretch);
      out.corner.push_back(k == 0 && corner);
    }
    last_dir = (evaluate(seg, 1.0) - evaluate(seg, 1.0 - 1e-6)).normalized();
  }
  return out;
}

using Interval = test::AdmissibleU;

// Admissible path accelerations at one point for x = sdot^2 (velocity, acceleration, current).
Interval admissible(const RobotParams& m, double headroom, const Vec2& q, const Vec2& dq,
                    const Vec2& ddq, double x) {
  return test::admissible_u(m.qd_max, m.qdd_max, &m, headroom, q, dq, ddq, x);
}

// Numerical integration (explicit, in the style of Bobrow / Shin & McKay): the maximum velocity
// curve by bisection, a backward integration of the largest deceleration from rest at the end,
// a forward integration of the largest acceleration from rest at the start, capped by both.
double reference_bound(const RobotParams& m, double headroom, const std::vector<Segment>& drawing,
                       double step) {
  const Sampled d = sample_drawing(drawing, step);
  const std::size_t n = d.p.size();
  std::vector<Vec2> q(n), dq(n), ddq(n);
  std::vector<double> s(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const IkResult ik = inverse_kinematics(m, d.p[i], Elbow::Up);
    EXPECT_TRUE(ik.ok());
    q[i] = ik.q;
    if (i > 0) {
      q[i][0] += 2 * RobotParams::kPi * std::round((q[i - 1][0] - q[i][0]) / (2 * RobotParams::kPi));
      s[i] = s[i - 1] + (d.p[i] - d.p[i - 1]).norm();
    }
  }
  // Three-point differences on the non-uniform grid within each stretch (never across a corner,
  // where the tangent jumps).
  std::vector<std::size_t> first(n), last(n);
  for (std::size_t i = 0; i < n; ++i) {
    first[i] = i > 0 && d.stretch[i - 1] == d.stretch[i] ? first[i - 1] : i;
  }
  for (std::size_t i = n; i-- > 0;) {
    last[i] = i + 1 < n && d.stretch[i + 1] == d.stretch[i] ? last[i + 1] : i;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (last[i] - first[i] < 2) {  // a stretch of two points: a straight chord
      dq[i] = (q[last[i]] - q[first[i]]) / (s[last[i]] - s[first[i]]);
      ddq[i].setZero();
      continue;
    }
    const std::size_t c = std::clamp<std::size_t>(i, first[i] + 1, last[i] - 1);
    const double h0 = s[c] - s[c - 1], h1 = s[c + 1] - s[c];
    const Vec2 f0 = (q[c] - q[c - 1]) / h0, f1 = (q[c + 1] - q[c]) / h1;
    ddq[i] = 2.0 * (f1 - f0) / (h0 + h1);
    dq[i] = (h1 * f0 + h0 * f1) / (h0 + h1) + ddq[i] * (s[i] - s[c]);
  }
  std::vector<double> mvc(n, 0.0);
  for (std::size_t i = 1; i + 1 < n; ++i) {
    if (d.corner[i]) continue;
    double good = 0.0, bad = 100.0;
    for (int it = 0; it < 60; ++it) {
      const double mid = 0.5 * (good + bad);
      (admissible(m, headroom, q[i], dq[i], ddq[i], mid).empty() ? bad : good) = mid;
    }
    mvc[i] = good;
  }
  std::vector<double> xb(n, 0.0), xf(n, 0.0);
  for (std::size_t i = n - 1; i-- > 0;) {
    const Interval b = admissible(m, headroom, q[i + 1], dq[i + 1], ddq[i + 1], xb[i + 1]);
    const double lo = b.empty() ? 0.0 : b.lo;
    xb[i] = std::clamp(xb[i + 1] - 2.0 * (s[i + 1] - s[i]) * lo, 0.0, mvc[i]);
  }
  double t = 0.0;
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const Interval b = admissible(m, headroom, q[i], dq[i], ddq[i], xf[i]);
    const double hi = b.empty() ? 0.0 : b.hi;
    xf[i + 1] = std::clamp(xf[i] + 2.0 * (s[i + 1] - s[i]) * hi, 0.0, xb[i + 1]);
    const double v = std::sqrt(xf[i]) + std::sqrt(xf[i + 1]);
    if (s[i + 1] > s[i]) t += v > 0.0 ? 2.0 * (s[i + 1] - s[i]) / v : 1e9;
  }
  return t;
}

// ---- an independent two-sided tolerance check --------------------------------------------------

// Largest distance from any of `points` to the polyline `line`, by brute force over a bucket grid
// of cell `cell` (only distances below `cell` are resolved; larger ones come out as >= cell).
double max_distance(const std::vector<Vec2>& points, const std::vector<Vec2>& line, double cell) {
  std::map<std::pair<long, long>, std::vector<std::size_t>> buckets;
  const auto key = [&](const Vec2& p) {
    return std::pair<long, long>(static_cast<long>(std::floor(p.x() / cell)),
                                 static_cast<long>(std::floor(p.y() / cell)));
  };
  for (std::size_t i = 0; i + 1 < line.size(); ++i) {
    const auto a = key(line[i]), b = key(line[i + 1]);
    for (long x = std::min(a.first, b.first); x <= std::max(a.first, b.first); ++x) {
      for (long y = std::min(a.second, b.second); y <= std::max(a.second, b.second); ++y) {
        buckets[{x, y}].push_back(i);
      }
    }
  }
  double worst = 0.0;
  for (const Vec2& p : points) {
    double best = cell;
    const auto k = key(p);
    for (long dx = -1; dx <= 1; ++dx) {
      for (long dy = -1; dy <= 1; ++dy) {
        const auto it = buckets.find({k.first + dx, k.second + dy});
        if (it == buckets.end()) continue;
        for (std::size_t i : it->second) {
          const Vec2 a = line[i], d = line[i + 1] - line[i];
          const double f = std::clamp((p - a).dot(d) / std::max(d.squaredNorm(), 1e-300), 0.0, 1.0);
          best = std::min(best, (a + f * d - p).norm());
        }
      }
    }
    worst = std::max(worst, best);
  }
  return worst;
}

// ---- random drawings ---------------------------------------------------------------------------

// Reachable on the elbow-up branch, well inside the joint limits and away from the singularity.
bool inside(const RobotParams& p, const Vec2& x) {
  const Vec2 r = x - Vec2(0.0, p.l0);
  const double radius = r.norm(), angle = std::atan2(r.y(), r.x());
  return radius > 0.3 && radius < 0.68 && angle > -0.9 && angle < 1.1;
}
bool segment_inside(const RobotParams& p, const Segment& s) {
  for (int k = 0; k <= 16; ++k) {
    if (!inside(p, evaluate(s, k / 16.0))) return false;
  }
  return true;
}

// Lines that meet at corners of any angle, smooth cubic arcs, and (one drawing in four) a dense
// polyline of many short strokes, up to `max_points` of them, about `length` metres long.
std::vector<Segment> random_drawing(const RobotParams& p, std::mt19937& rng, double length,
                                    std::size_t max_points, std::size_t& points) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Vec2 at;
  do {
    at = Vec2(0.3 + 0.35 * u(rng), p.l0 - 0.2 + 0.6 * u(rng));
  } while (!inside(p, at));
  double heading = 2.0 * RobotParams::kPi * u(rng), total = 0.0;
  const bool dense = u(rng) < 0.25;
  std::vector<Segment> out;
  for (int attempt = 0; total < length && out.size() < max_points && attempt < 4000; ++attempt) {
    Segment s;
    double len;
    if (dense) {
      len = std::max(length / static_cast<double>(max_points), 0.001);
      heading += 0.3 * (u(rng) - 0.5);
      s = LineSegment{at, at + len * Vec2(std::cos(heading), std::sin(heading))};
    } else if (u(rng) < 0.6) {
      len = 0.02 + 0.25 * u(rng);
      const double turn = (u(rng) < 0.5 ? -1.0 : 1.0) * 2.6 * u(rng);  // up to ~150 degrees
      const double h = heading + (out.empty() ? 0.0 : turn);
      s = LineSegment{at, at + len * Vec2(std::cos(h), std::sin(h))};
    } else {
      len = 0.05 + 0.25 * u(rng);
      const double bend = 2.0 * (u(rng) - 0.5);
      const Vec2 t0(std::cos(heading), std::sin(heading));
      const double h1 = heading + bend;
      const Vec2 t1(std::cos(h1), std::sin(h1));
      const Vec2 end = at + len * (0.5 * (t0 + t1)).normalized();
      s = CubicSegment{at, at + len / 3.0 * t0, end - len / 3.0 * t1, end};
    }
    if (!segment_inside(p, s)) {
      heading += 1.0 + u(rng);  // turn away from the edge and try again
      continue;
    }
    const Vec2 e = end_point(s);
    const Vec2 d = e - (std::holds_alternative<CubicSegment>(s) ? std::get<CubicSegment>(s).p2 : at);
    heading = std::atan2(d.y(), d.x());
    total += len;
    at = e;
    out.push_back(s);
  }
  points = out.size() + 1;
  return out;
}

TEST(NearOptimalTiming, RandomDrawingsKeepLimitsToleranceRestAndStayWithin115OfTheBound) {
  const RobotParams p;
  const double headroom = 0.8;
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int planned = 0, cornered = 0;
  double worst_ratio = 0.0;
  for (int n = 0; n < 24; ++n) {
    const double length = 0.1 + 1.9 * u(rng);
    std::size_t points = 0;
    const std::vector<Segment> drawing = random_drawing(p, rng, length, 2000, points);
    if (drawing.empty()) continue;
    DrawnPathOptions opt;
    opt.tolerance = 1e-3;
    TimingOptions timing;
    timing.current_headroom = headroom;
    PlannedTrajectory plan;
    try {
      plan = plan_drawn_path(p, drawing, opt, timing);
    } catch (const Error& e) {
      // Only the joint-limit continuity (alpha wrapping) may refuse a random drawing here.
      ASSERT_NE(std::string(e.what()).find("joint limits"), std::string::npos) << n << e.what();
      continue;
    }
    ++planned;
    const RobotParams& m = p;
    // Limits, densely: qd and qdd exactly per spline piece, the current every millisecond.
    const LimitUsage use = limit_usage(plan.spline, JointLimits{m.qd_max, m.qdd_max});
    ASSERT_LE(use.max_ratio(), 1.0 + 1e-9) << n;
    Vec2 q, qd, qdd;
    std::vector<Vec2> executed;
    for (double t = 0.0; t <= plan.spline.duration(); t += 1e-3) {
      plan.spline.evaluate(t, q, qd, qdd);
      const Vec2 i = inverse_dynamics(m, q, qd, qdd);
      ASSERT_LE(i.cwiseAbs().cwiseQuotient(headroom * m.u_max).maxCoeff(), 1.0 + 2e-3) << n << " " << t;
    }
    // Rest at both ends.
    plan.spline.evaluate(0.0, q, qd, qdd);
    ASSERT_LT(qd.norm() + qdd.norm(), 1e-9);
    plan.spline.evaluate(plan.spline.duration(), q, qd, qdd);
    ASSERT_LT(qd.norm() + qdd.norm(), 1e-9);
    // Tolerance both ways: the executed path every 0.2 ms against the drawing, the drawing every
    // 0.1 mm against the executed path.
    for (double t = 0.0; t <= plan.spline.duration(); t += 2e-4) {
      plan.spline.evaluate(t, q, qd, qdd);
      executed.push_back(end_effector(m, q));
    }
    const Sampled drawn = sample_drawing(drawing, 1e-4);
    ASSERT_LE(max_distance(executed, drawn.p, 5e-3), 1.02e-3) << n;
    ASSERT_LE(max_distance(drawn.p, executed, 5e-3), 1.02e-3) << n;
    // Near time-optimal against the independent bound, which the planner's own bound matches.
    const double bound = reference_bound(m, headroom, drawing, 5e-4);
    EXPECT_NEAR(plan.report.bound, bound, 0.03 * bound) << n;
    const double ratio = plan.report.duration / bound;
    EXPECT_LE(ratio, 1.15) << n << ": " << plan.report.duration << " s vs " << bound << " s";
    worst_ratio = std::max(worst_ratio, ratio);
    for (const Segment& s : drawing) cornered += std::holds_alternative<LineSegment>(s) ? 1 : 0;
  }
  EXPECT_GE(planned, 16);
  EXPECT_GT(cornered, 40);
  RecordProperty("worst_ratio", std::to_string(worst_ratio));
}

}  // namespace
}  // namespace armop::planner
