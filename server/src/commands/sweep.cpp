#include "armop/server/sweep.hpp"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>

#include "armop/model/error.hpp"

namespace armop {
namespace {

constexpr const char* kNames[] = {"payload", "friction_scale", "motor_constant_scale", "offset_deg",
                                  "io_delay"};

bool known(const std::string& name) {
  return std::find(std::begin(kNames), std::end(kNames), name) != std::end(kNames);
}

[[noreturn]] void bad_box(const std::string& message) {
  throw Error(ErrorKind::InvalidRequest, "box", message);
}

bool parse_double(std::string_view s, double& out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(out);
}

// The sampled coordinates of a plant, in a fixed order: each range, offset_deg twice.
struct Dimension {
  const SweepRange* range;
  int joint;  // offset_deg: 0 or 1; others 0
};

std::vector<Dimension> dimensions(const SweepBox& box) {
  std::vector<Dimension> d;
  for (const SweepRange& r : box.ranges) {
    d.push_back({&r, 0});
    if (r.name == "offset_deg") d.push_back({&r, 1});
  }
  return d;
}

void set(SweepPlant& p, const Dimension& d, double v) {
  const std::string& n = d.range->name;
  if (n == "payload") p.payload = v;
  if (n == "friction_scale") p.friction_scale = v;
  if (n == "motor_constant_scale") p.motor_constant_scale = v;
  if (n == "io_delay") p.io_delay = v;
  if (n == "offset_deg") (d.joint == 0 ? p.offset1_deg : p.offset2_deg) = v;
}

SweepPlant from_base(const control::PlantConfig& base) {
  SweepPlant p;
  p.payload = base.payload;
  p.friction_scale = base.friction_scale;
  p.motor_constant_scale = base.motor_constant_scale;
  p.offset1_deg = base.joint_offsets[0] / RobotParams::kDegToRad;
  p.offset2_deg = base.joint_offsets[1] / RobotParams::kDegToRad;
  p.io_delay = base.io_delay;
  return p;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - 1;
  return v[std::min(i, v.size() - 1)];
}

}  // namespace

SweepBox SweepBox::standard() {
  return SweepBox{{{"payload", 0.0, 1.5},
                   {"friction_scale", 0.6, 1.6},
                   {"motor_constant_scale", 0.85, 1.1},
                   {"offset_deg", -0.2, 0.2},
                   {"io_delay", 0.0, 0.005}}};
}

SweepBox parse_sweep_box(const std::string& text) {
  SweepBox box;
  std::istringstream in(text);
  for (std::string part; std::getline(in, part, ',');) {
    const auto eq = part.find('=');
    const auto colon = part.find(':', eq == std::string::npos ? 0 : eq);
    if (eq == std::string::npos || colon == std::string::npos) {
      bad_box("expected name=lo:hi, got '" + part + "'");
    }
    SweepRange r;
    r.name = part.substr(0, eq);
    if (!known(r.name)) {
      bad_box("unknown parameter '" + r.name +
              "' (known: payload, friction_scale, motor_constant_scale, offset_deg, io_delay)");
    }
    if (!parse_double(std::string_view(part).substr(eq + 1, colon - eq - 1), r.lo) ||
        !parse_double(std::string_view(part).substr(colon + 1), r.hi) || r.lo > r.hi) {
      bad_box("'" + part + "': expected two numbers lo:hi with lo <= hi");
    }
    for (const SweepRange& other : box.ranges) {
      if (other.name == r.name) bad_box("'" + r.name + "' appears twice");
    }
    box.ranges.push_back(r);
  }
  if (box.ranges.empty()) bad_box("the box is empty");
  return box;
}

control::PlantConfig SweepPlant::apply(const control::PlantConfig& base) const {
  control::PlantConfig c = base;
  c.payload = payload;
  c.friction_scale = friction_scale;
  c.motor_constant_scale = motor_constant_scale;
  c.joint_offsets = Vec2(offset1_deg, offset2_deg) * RobotParams::kDegToRad;
  c.io_delay = io_delay;
  c.validate();
  return c;
}

std::vector<SweepPlant> sample_plants(const SweepBox& box, std::size_t count, std::uint64_t seed,
                                      bool corners, const control::PlantConfig& base) {
  const std::vector<Dimension> dims = dimensions(box);
  std::vector<SweepPlant> plants(count, from_base(base));
  // mt19937_64 with its own uniform mapping: std::uniform_real_distribution and std::shuffle are
  // implementation-defined, and the sample must be the same wherever the sweep runs.
  std::mt19937_64 rng(seed);
  auto uniform01 = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  for (const Dimension& d : dims) {
    std::vector<std::size_t> strata(count);
    for (std::size_t i = 0; i < count; ++i) strata[i] = i;
    for (std::size_t i = count; i > 1; --i) {  // Fisher-Yates with the portable draw
      std::swap(strata[i - 1],
                strata[static_cast<std::size_t>(uniform01() * static_cast<double>(i))]);
    }
    for (std::size_t i = 0; i < count; ++i) {
      const double u = (static_cast<double>(strata[i]) + uniform01()) / static_cast<double>(count);
      set(plants[i], d, d.range->lo + u * (d.range->hi - d.range->lo));
    }
  }
  if (corners) {
    const std::size_t n = std::size_t{1} << dims.size();
    for (std::size_t mask = 0; mask < n; ++mask) {
      SweepPlant p = from_base(base);
      for (std::size_t b = 0; b < dims.size(); ++b) {
        set(p, dims[b], (mask >> b) & 1 ? dims[b].range->hi : dims[b].range->lo);
      }
      plants.push_back(p);
    }
  }
  for (std::size_t i = 0; i < plants.size(); ++i) plants[i].index = i;
  return plants;
}

std::vector<SweepPlant> shard_of(const std::vector<SweepPlant>& plants, std::size_t shard,
                                 std::size_t shards) {
  if (shards == 0 || shard == 0 || shard > shards) {
    throw Error(ErrorKind::InvalidRequest, "shard",
                "expected I/N with 1 <= I <= N, got " + std::to_string(shard) + "/" +
                    std::to_string(shards));
  }
  std::vector<SweepPlant> part;
  for (std::size_t i = shard - 1; i < plants.size(); i += shards) part.push_back(plants[i]);
  return part;
}

std::vector<SweepRow> run_sweep(const Scene& scene, const Trajectory& traj,
                                const SimulateRequest& request,
                                const std::vector<SweepPlant>& plants, unsigned jobs,
                                const std::function<void(std::size_t, std::size_t)>& progress) {
  std::vector<SweepRow> rows(plants.size());
  std::atomic<std::size_t> next{0}, done{0};
  std::mutex progress_mutex;
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto worker = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < plants.size();) {
      try {
        Scene s = scene;
        s.plant = plants[i].apply(scene.plant);
        SimulateRequest req = request;
        req.ideal_plant = false;
        const SimulationResult r = simulate(s, traj, req);
        SweepRow& row = rows[i];
        row.plant = plants[i];
        row.max_e_ee = r.summary.max_e_ee;
        row.rms_e_ee = r.summary.rms_e_ee;
        row.max_abs_u = r.summary.max_abs_u;
        row.constrained_steps = r.summary.constrained_steps;
        row.fallback_steps = r.summary.fallback_steps;
        row.completed = r.summary.completed;
        row.stop_reason = r.summary.stop_reason;
        row.diverged =
            !row.completed || !std::isfinite(row.max_e_ee) || row.max_e_ee > kDivergedError;
      } catch (...) {
        std::lock_guard<std::mutex> lock(failure_mutex);
        if (!failure) failure = std::current_exception();
        next.store(plants.size());
      }
      const std::size_t d = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        progress(d, plants.size());
      }
    }
  };
  std::vector<std::thread> threads;
  for (unsigned j = 1; j < std::max(1u, jobs); ++j) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
  if (failure) std::rethrow_exception(failure);
  return rows;
}

std::string sweep_csv_header() {
  return "index,payload,friction_scale,motor_constant_scale,offset1_deg,offset2_deg,io_delay,"
         "max_e_ee_mm,rms_e_ee_mm,max_abs_u,constrained_steps,fallback_steps,completed,diverged";
}

std::string to_sweep_csv(const std::vector<SweepRow>& rows) {
  std::string out = sweep_csv_header() + "\n";
  char buf[512];
  for (const SweepRow& r : rows) {
    const SweepPlant& p = r.plant;
    std::snprintf(buf, sizeof buf,
                  "%zu,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.6f,%.6f,%.6f,%d,%d,%d,%d\n", p.index,
                  p.payload, p.friction_scale, p.motor_constant_scale, p.offset1_deg, p.offset2_deg,
                  p.io_delay, r.max_e_ee * 1e3, r.rms_e_ee * 1e3, r.max_abs_u, r.constrained_steps,
                  r.fallback_steps, r.completed ? 1 : 0, r.diverged ? 1 : 0);
    out += buf;
  }
  return out;
}

std::vector<SweepRow> merge_sweep_csvs(
    const std::vector<std::pair<std::string, std::string>>& files) {
  std::vector<SweepRow> rows;
  for (const auto& [name, text] : files) {
    std::istringstream in(text);
    std::string line;
    std::getline(in, line);
    if (line != sweep_csv_header()) {
      throw Error(ErrorKind::InvalidInput, "sweep", name + ": not a sweep CSV (header differs)");
    }
    for (int n = 2; std::getline(in, line); ++n) {
      if (line.empty()) continue;
      std::vector<std::string> c;
      std::istringstream cells(line);
      for (std::string cell; std::getline(cells, cell, ',');) c.push_back(cell);
      SweepRow r;
      double v[11];
      bool ok = c.size() == 14;
      for (int i = 0; ok && i < 11; ++i) ok = parse_double(c[static_cast<std::size_t>(i)], v[i]);
      ok = ok && (c[12] == "0" || c[12] == "1") && (c[13] == "0" || c[13] == "1") && v[0] >= 0;
      if (!ok) {
        throw Error(ErrorKind::InvalidInput, "sweep",
                    name + ":" + std::to_string(n) + ": malformed sweep row");
      }
      r.plant.index = static_cast<std::size_t>(v[0]);
      r.plant.payload = v[1];
      r.plant.friction_scale = v[2];
      r.plant.motor_constant_scale = v[3];
      r.plant.offset1_deg = v[4];
      r.plant.offset2_deg = v[5];
      r.plant.io_delay = v[6];
      r.max_e_ee = v[7] * 1e-3;
      r.rms_e_ee = v[8] * 1e-3;
      r.max_abs_u = v[9];
      r.constrained_steps = static_cast<int>(v[10]);
      r.fallback_steps = std::stoi(c[11]);
      r.completed = c[12] == "1";
      r.diverged = c[13] == "1";
      rows.push_back(r);
    }
  }
  std::sort(rows.begin(), rows.end(),
            [](const SweepRow& a, const SweepRow& b) { return a.plant.index < b.plant.index; });
  for (std::size_t i = 1; i < rows.size(); ++i) {
    if (rows[i].plant.index == rows[i - 1].plant.index) {
      throw Error(ErrorKind::InvalidInput, "sweep",
                  "plant " + std::to_string(rows[i].plant.index) + " appears in two parts");
    }
  }
  return rows;
}

std::string sweep_summary(const std::vector<SweepRow>& rows) {
  if (rows.empty()) return "no plants";
  std::vector<double> max_e, rms_e;
  std::size_t diverged = 0;
  const SweepRow* worst = &rows.front();
  for (const SweepRow& r : rows) {
    max_e.push_back(r.max_e_ee);
    rms_e.push_back(r.rms_e_ee);
    diverged += r.diverged ? 1 : 0;
    if (r.max_e_ee > worst->max_e_ee || (r.diverged && !worst->diverged)) worst = &r;
  }
  // Runs the scene's safe_stop: ended, by reason (merged rows know only that they stopped).
  std::map<std::string, std::size_t> stops;
  for (const SweepRow& r : rows) {
    if (!r.completed) ++stops[r.stop_reason.empty() ? "stopped" : r.stop_reason];
  }
  std::string stopped;
  for (const auto& [why, n] : stops) {
    stopped += (stopped.empty() ? "" : "; ") + why + ": " + std::to_string(n);
  }
  char buf[1024];
  const SweepPlant& p = worst->plant;
  std::snprintf(
      buf, sizeof buf,
      "%zu plants: max error median %.2f mm, p95 %.2f mm, max %.2f mm; RMS median %.2f mm; "
      "diverged %zu\n"
      "worst: plant %zu, max error %.2f mm%s. To rerun it, extend the scene with:\n"
      "plant:\n"
      "  payload: %.9g\n"
      "  friction_scale: %.9g\n"
      "  motor_constant_scale: %.9g\n"
      "  joint_offsets_deg: [%.9g, %.9g]\n"
      "  io_delay: %.9g",
      rows.size(), quantile(max_e, 0.5) * 1e3, quantile(max_e, 0.95) * 1e3,
      quantile(max_e, 1.0) * 1e3, quantile(rms_e, 0.5) * 1e3, diverged, p.index,
      worst->max_e_ee * 1e3, worst->diverged ? " (diverged)" : "", p.payload, p.friction_scale,
      p.motor_constant_scale, p.offset1_deg, p.offset2_deg, p.io_delay);
  std::string out = buf;
  if (!stopped.empty()) {
    // After the distribution, before the worst plant's snippet (which is pasted as it stands).
    out.insert(out.find('\n'), "\nended by the scene's safe_stop: " + stopped);
  }
  return out;
}

}  // namespace armop
