#pragma once
// Persistent storage of the operator server: uploaded paths, plans, runs and run samples in one
// SQLite database (WAL) under the data directory. Ids are generated here ("<kind>_<12 hex>"),
// never taken from a client. Samples are appended in batches while a run goes (by the writer
// thread, never the loop's), so a crash loses at most the unflushed batch; at open, runs left
// "running" by a crashed process become "aborted" with the samples they have.
//
// Thread safety: every member may be called from any thread (one connection, serialised by a
// mutex; SQLite in WAL mode lets the reads of other processes run alongside).
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "armop/control/run_log.hpp"

namespace armop {

struct StoredPath {
  std::string id, name;
  std::int64_t created_ms = 0;  ///< Unix epoch [ms]
  std::string svg;              ///< the uploaded document, as uploaded (never served back)
  std::string info_json;        ///< candidates and mapped geometry, as the API answers them
};

struct StoredPlan {
  std::string id, path_id;  ///< path_id empty for point-to-point plans
  std::int64_t created_ms = 0;
  std::string status;  ///< queued | running | done | failed | cancelled
  std::string request_json;
  std::string result_json;     ///< summary, tool path, joint trajectory (done), or the error
  std::string trajectory_csv;  ///< the `armop plan` CSV (done only)
};

struct StoredRun {
  std::string id, plan_id;
  std::string settings_json;                  ///< controller, prediction, dt, horizon, ... as run
  std::int64_t started_ms = 0, ended_ms = 0;  ///< ended 0 while running
  std::string outcome;                        ///< running | completed | stopped | faulted | aborted
  std::string stop_reason;
  std::string metrics_json;  ///< the figures `armop simulate` prints
  std::int64_t samples = 0;  ///< rows stored
};

class RunStore {
 public:
  /// Opens (creates) `<data_dir>/armop.db`, creating data_dir (0700) if needed; WAL, schema,
  /// then marks runs left "running" as "aborted". Throws Error{Io} naming the file.
  /// The store holds an exclusive lock on `<data_dir>/armop.lock` while it lives; a store opened
  /// while another one (in any process) holds it reads and writes normally but leaves running
  /// runs alone, since their writer is alive.
  explicit RunStore(const std::string& data_dir);
  ~RunStore();
  RunStore(const RunStore&) = delete;
  RunStore& operator=(const RunStore&) = delete;

  /// Ids that a previous process left running and that open() marked aborted.
  const std::vector<std::string>& aborted_at_open() const;

  std::string insert_path(const std::string& name, const std::string& svg,
                          const std::string& info_json);
  std::optional<StoredPath> path(const std::string& id) const;
  std::vector<StoredPath> paths() const;  ///< newest first, svg left empty
  bool delete_path(const std::string& id);

  std::string insert_plan(const std::string& path_id, const std::string& request_json);
  void update_plan(const std::string& id, const std::string& status, const std::string& result_json,
                   const std::string& trajectory_csv);
  std::optional<StoredPlan> plan(const std::string& id) const;
  std::vector<StoredPlan> plans() const;  ///< newest first, result and csv left empty
  bool delete_plan(const std::string& id);

  std::string insert_run(const std::string& plan_id, const std::string& settings_json,
                         std::int64_t started_ms);
  /// Appends rows (one transaction per call). Rows are numbered by RunLogRow::k.
  void append_samples(const std::string& run_id, std::span<const control::RunLogRow> rows);
  void finish_run(const std::string& id, const std::string& outcome, const std::string& stop_reason,
                  const std::string& metrics_json, std::int64_t ended_ms);
  std::optional<StoredRun> run(const std::string& id) const;
  std::vector<StoredRun> runs() const;  ///< newest first
  /// Rows with k >= from, at most `limit`, in order of k.
  std::vector<control::RunLogRow> samples(const std::string& run_id, std::uint32_t from = 0,
                                          std::size_t limit = SIZE_MAX) const;
  bool delete_run(const std::string& id);  ///< with its samples

  /// True if `id` has the shape of an id this store generates (no path characters).
  static bool plausible_id(const std::string& id);

 private:
  struct Database;
  std::unique_ptr<Database> impl_;
};

}  // namespace armop
