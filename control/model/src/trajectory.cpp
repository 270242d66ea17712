#include "armop/model/trajectory.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "armop/model/kinematics.hpp"

namespace armop {
namespace {

constexpr std::string_view kHeader = "t,q1,q2,qd1,qd2,qdd1,qdd2,u1_ff,u2_ff,x_ee,y_ee";

std::vector<std::string_view> split(std::string_view line, char sep) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t pos = line.find(sep, start);
    out.push_back(line.substr(start, pos == std::string_view::npos ? pos : pos - start));
    if (pos == std::string_view::npos) break;
    start = pos + 1;
  }
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == ' ' || s.back() == '\t'))
    s.remove_suffix(1);
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  return s;
}

}  // namespace

Vec4 Trajectory::state(std::size_t k) const {
  const TrajectorySample& s = samples[std::min(k, samples.size() - 1)];
  Vec4 x;
  x << s.q, s.qd;
  return x;
}

std::string_view trajectory_csv_header() { return kHeader; }

std::string to_trajectory_csv(const Trajectory& traj, const RobotParams& p) {
  std::string out(kHeader);
  out += '\n';
  char buf[512];
  for (const TrajectorySample& s : traj.samples) {
    const Vec2 r = end_effector(p, s.q);
    std::snprintf(buf, sizeof buf,
                  "%.6f,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", s.t, s.q[0],
                  s.q[1], s.qd[0], s.qd[1], s.qdd[0], s.qdd[1], s.u_ff[0], s.u_ff[1], r.x(), r.y());
    out += buf;
  }
  return out;
}

Trajectory parse_trajectory_csv(std::string_view text, const std::string& source_name) {
  auto fail = [&source_name](std::size_t line, const std::string& what) -> void {
    throw TrajectoryFormatError(source_name + ":" + std::to_string(line) + ": " + what);
  };
  std::size_t pos = 0, line_no = 0;
  auto next_line = [&](std::string_view& line) {
    if (pos >= text.size()) return false;
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    line = trim(text.substr(pos, end - pos));
    pos = end + 1;
    ++line_no;
    return true;
  };
  std::string_view line;
  if (!next_line(line)) fail(1, "empty file, expected the header " + std::string(kHeader));
  const auto header = split(line, ',');
  const char* needed[] = {"t", "q1", "q2", "qd1", "qd2", "qdd1", "qdd2", "u1_ff", "u2_ff"};
  int col[9];
  for (int i = 0; i < 9; ++i) {
    col[i] = -1;
    for (std::size_t c = 0; c < header.size(); ++c) {
      if (trim(header[c]) == needed[i]) col[i] = static_cast<int>(c);
    }
    if (col[i] < 0) {
      fail(1, std::string("missing column '") + needed[i] + "' (expected header " +
                  std::string(kHeader) + ")");
    }
  }
  Trajectory traj;
  double v[9];
  while (next_line(line)) {
    if (line.empty()) continue;
    const auto cells = split(line, ',');
    if (cells.size() != header.size()) {
      fail(line_no, "expected " + std::to_string(header.size()) + " values, got " +
                        std::to_string(cells.size()));
    }
    for (int i = 0; i < 9; ++i) {
      const std::string_view cell = trim(cells[static_cast<std::size_t>(col[i])]);
      const auto r = std::from_chars(cell.data(), cell.data() + cell.size(), v[i]);
      if (r.ec != std::errc() || r.ptr != cell.data() + cell.size() || !std::isfinite(v[i])) {
        fail(line_no, std::string("column ") + needed[i] + ": not a finite number: '" +
                          std::string(cell) + "'");
      }
    }
    TrajectorySample s;
    s.t = v[0];
    s.q = Vec2(v[1], v[2]);
    s.qd = Vec2(v[3], v[4]);
    s.qdd = Vec2(v[5], v[6]);
    s.u_ff = Vec2(v[7], v[8]);
    traj.samples.push_back(s);
  }
  if (traj.samples.size() < 2) fail(line_no, "a trajectory needs at least two rows");
  traj.dt = traj.samples[1].t - traj.samples[0].t;
  if (!(traj.dt > 0.0)) fail(3, "time must increase");
  for (std::size_t k = 1; k < traj.samples.size(); ++k) {
    const double step = traj.samples[k].t - traj.samples[k - 1].t;
    if (std::abs(step - traj.dt) > 1e-6 + 1e-6 * traj.dt) {
      fail(k + 2, "rows must be uniformly spaced in t (period " + std::to_string(traj.dt) +
                      " s, found a step of " + std::to_string(step) + " s)");
    }
  }
  return traj;
}

Trajectory resample_to_period(const Trajectory& traj, double dt) {
  const double ratio = dt / traj.dt;
  const long n = std::lround(ratio);
  if (n < 1 || std::abs(ratio - static_cast<double>(n)) > 1e-6 * ratio) {
    throw Error(ErrorKind::InvalidRequest, "dt",
                "controller period " + std::to_string(dt) +
                    " s is not a whole multiple of the trajectory period " +
                    std::to_string(traj.dt) + " s; plan the trajectory at a period of " +
                    std::to_string(dt) + " s");
  }
  if (n == 1) return traj;
  Trajectory out;
  out.dt = traj.dt * static_cast<double>(n);
  const std::size_t step = static_cast<std::size_t>(n);
  for (std::size_t k = 0; k < traj.samples.size(); k += step)
    out.samples.push_back(traj.samples[k]);
  if ((traj.samples.size() - 1) % step != 0) {
    // The last sample of the plan is the rest pose: keep it, one full period after the previous.
    TrajectorySample last = traj.samples.back();
    last.t = out.samples.back().t + out.dt;
    out.samples.push_back(last);
  }
  return out;
}

void check_trajectory_limits(const RobotParams& p, const Trajectory& traj) {
  constexpr double kSlack = 1e-6;  // CSV round-off
  constexpr const char* kJoint[] = {"1 (alpha)", "2 (beta)"};
  for (std::size_t k = 0; k < traj.samples.size(); ++k) {
    const TrajectorySample& s = traj.samples[k];
    char buf[300];
    for (int i = 0; i < 2; ++i) {
      if (s.q[i] < p.q_min[i] - kSlack || s.q[i] > p.q_max[i] + kSlack) {
        std::snprintf(buf, sizeof buf,
                      "trajectory row %zu (t = %.3f s) leaves the joint position limits of the "
                      "scene's robot: joint %s at %.2f deg, limits [%.2f, %.2f] deg",
                      k + 2, s.t, kJoint[i], s.q[i] / RobotParams::kDegToRad,
                      p.q_min[i] / RobotParams::kDegToRad, p.q_max[i] / RobotParams::kDegToRad);
        throw Error(ErrorKind::Infeasible, "trajectory", buf);
      }
    }
    // A row beyond both kinds of limit is reported by its position: where the arm goes is what
    // the operator has to change first.
    for (int i = 0; i < 2; ++i) {
      if (std::abs(s.qd[i]) > p.qd_max[i] * (1 + kSlack)) {
        std::snprintf(buf, sizeof buf,
                      "trajectory row %zu (t = %.3f s) exceeds the joint velocity limits of the "
                      "scene's robot: joint %s at %.4f rad/s, limit %.4f rad/s",
                      k + 2, s.t, kJoint[i], s.qd[i], p.qd_max[i]);
        throw Error(ErrorKind::Infeasible, "trajectory", buf);
      }
    }
  }
}

Trajectory load_trajectory_csv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw TrajectoryFormatError(path + ": cannot open trajectory file", ErrorKind::Io);
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_trajectory_csv(ss.str(), path);
}

}  // namespace armop
