#pragma once
// `armop sweep` as library calls: robustness over plant mismatch as a pure, deterministic,
// shardable job. Plants are sampled from a box of PlantConfig parameters (Latin hypercube, seeded;
// optionally the box's corners), each is simulated closed loop (simulate(), the same code as
// `armop simulate`), and every plant gives one CSV row. The sample is fixed by (box, count, seed,
// corners) alone, so `--jobs` never changes a row and `--shard I/N` runs a deterministic part that
// a Slurm job array or GNU parallel spreads over machines; merge joins the parts.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "armop/server/scene.hpp"
#include "armop/server/simulation.hpp"

namespace armop {

/// One sampled dimension: a PlantConfig parameter and its interval [lo, hi].
struct SweepRange {
  std::string name;  ///< payload | friction_scale | motor_constant_scale | offset_deg | io_delay
  double lo = 0.0, hi = 0.0;
};

/// The box plants are drawn from. offset_deg samples each joint's offset independently.
struct SweepBox {
  std::vector<SweepRange> ranges;
  /// The box: payload 0..1.5 kg, friction x0.6..1.6, motor constant x0.85..1.1, joint
  /// offsets +-0.2 deg, io delay 0..5 ms.
  static SweepBox standard();
};

/// Parses "payload=0:1.5,friction_scale=0.6:1.6,..." (names as SweepRange::name, lo <= hi).
/// Throws Error{InvalidRequest, "box"} naming the bad part.
SweepBox parse_sweep_box(const std::string& text);

/// One plant of the sample: its index in the whole sample and its parameters.
struct SweepPlant {
  std::size_t index = 0;
  double payload = 0.0, friction_scale = 1.0, motor_constant_scale = 1.0;
  double offset1_deg = 0.0, offset2_deg = 0.0, io_delay = 0.0;
  /// `base` with this plant's parameters (the base's substep and quantisation kept).
  control::PlantConfig apply(const control::PlantConfig& base) const;
};

/// `count` Latin-hypercube plants (each dimension split into `count` strata, one sample per
/// stratum, strata shuffled per dimension; seeded), then the 2^d corners of the box if `corners`
/// (d = dimensions, offsets counting twice). Parameters not in the box keep `base`'s values.
std::vector<SweepPlant> sample_plants(const SweepBox& box, std::size_t count, std::uint64_t seed,
                                      bool corners, const control::PlantConfig& base);

/// The plants of part `shard` (1-based) of `shards`: every shards-th plant starting at shard - 1,
/// so each part gets a similar mix. Throws Error{InvalidRequest, "shard"} unless 1 <= shard <=
/// shards.
std::vector<SweepPlant> shard_of(const std::vector<SweepPlant>& plants, std::size_t shard,
                                 std::size_t shards);

/// What one plant gave.
struct SweepRow {
  SweepPlant plant;
  double max_e_ee = 0.0, rms_e_ee = 0.0, max_abs_u = 0.0;  ///< [m], [m], [A]
  int constrained_steps = 0, fallback_steps = 0;
  bool completed = false;
  bool diverged = false;  ///< max error over kDivergedError, non-finite, or the run stopped
  /// Why the scene's safe_stop: ended the run ("" when it completed; not in the CSV, whose
  /// columns are a contract: a merged row has none).
  std::string stop_reason;
};

/// A run whose tool error exceeds this has lost the arm [m].
inline constexpr double kDivergedError = 0.25;

/// Simulates every plant (on `jobs` threads, >= 1) and returns the rows in plant order.
/// `progress(done, total)` is called from the worker threads (serialised) after each plant.
std::vector<SweepRow> run_sweep(const Scene& scene, const Trajectory& traj,
                                const SimulateRequest& request,
                                const std::vector<SweepPlant>& plants, unsigned jobs,
                                const std::function<void(std::size_t, std::size_t)>& progress = {});

/// The sweep CSV: header + one line per row (in the order given).
std::string sweep_csv_header();
std::string to_sweep_csv(const std::vector<SweepRow>& rows);
/// Parses sweep CSVs (parts of one sweep) and returns their rows sorted by plant index. Throws
/// Error{InvalidInput, "sweep"} on another header, a malformed line or a plant index twice.
std::vector<SweepRow> merge_sweep_csvs(
    const std::vector<std::pair<std::string, std::string>>& files);

/// The distribution (median, p95, max of the max error; RMS median; diverged count) and the worst
/// plant as a `plant:` scene snippet to paste and rerun.
std::string sweep_summary(const std::vector<SweepRow>& rows);

}  // namespace armop
