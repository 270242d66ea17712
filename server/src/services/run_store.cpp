#include "armop/server/run_store.hpp"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <bit>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <mutex>
#include <string_view>

#include "armop/model/error.hpp"
#include "armop/server/files.hpp"

namespace armop {

namespace {

// Bump on every schema change and add a step to migrate(); a database from a newer armop is
// refused rather than guessed at.
constexpr int kSchemaVersion = 1;

// Samples are stored as one BLOB per append_samples() call (a batch), not one SQL row per sample:
// at 500 samples/s a row per sample would mean a B-tree insert and ~25 bound values per sample,
// while the API reads samples in ranges anyway. A batch row carries first_k/last_k/count so a range
// query touches only the batches it needs. Every record has this fixed little-endian layout
// (independent of the host's struct layout), so the bytes of each double round-trip exactly:
//   offset  0: 23 x f64  t, q_des[2], qd_des[2], q[2], qd[2], u[2], u_ff[2], q_true[2], e_ee,
//                        e_ee_true, solve_time, lateness, t_estimate, t_build, t_solve, t_io
//   offset 184: i32 iterations, i32 qp_status, u32 k
//   offset 196: u8 status, u8 constrained, u8 phase, u8 no_qp (1: the step solved no QP; the
//               padding byte of earlier versions, 0, so their rows read as QP steps)
// Changing it means a new schema version.
constexpr std::size_t kRecordBytes = 200;

void put_u32(unsigned char* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<unsigned char>(v >> (8 * i));
}
void put_u64(unsigned char* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<unsigned char>(v >> (8 * i));
}
std::uint32_t get_u32(const unsigned char* p) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(p[i]) << (8 * i);
  return v;
}
std::uint64_t get_u64(const unsigned char* p) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(p[i]) << (8 * i);
  return v;
}

void encode_row(const control::RunLogRow& r, unsigned char* out) {
  const std::array<double, 23> d = {r.t,       r.q_des[0],  r.q_des[1],   r.qd_des[0], r.qd_des[1],
                                    r.q[0],    r.q[1],      r.qd[0],      r.qd[1],     r.u[0],
                                    r.u[1],    r.u_ff[0],   r.u_ff[1],    r.q_true[0], r.q_true[1],
                                    r.e_ee,    r.e_ee_true, r.solve_time, r.lateness,  r.t_estimate,
                                    r.t_build, r.t_solve,   r.t_io};
  for (std::size_t i = 0; i < d.size(); ++i)
    put_u64(out + 8 * i, std::bit_cast<std::uint64_t>(d[i]));
  put_u32(out + 184, static_cast<std::uint32_t>(r.iterations));
  put_u32(out + 188, static_cast<std::uint32_t>(r.qp_status));
  put_u32(out + 192, r.k);
  out[196] = static_cast<unsigned char>(r.status);
  out[197] = r.constrained ? 1 : 0;
  out[198] = static_cast<unsigned char>(r.phase);
  out[199] = r.solved_qp ? 0 : 1;
}

// Returns false for bytes no encode_row() could have written (a damaged database).
bool decode_row(const unsigned char* in, control::RunLogRow& r) {
  std::array<double, 23> d{};
  for (std::size_t i = 0; i < d.size(); ++i) d[i] = std::bit_cast<double>(get_u64(in + 8 * i));
  r.t = d[0];
  r.q_des = {d[1], d[2]};
  r.qd_des = {d[3], d[4]};
  r.q = {d[5], d[6]};
  r.qd = {d[7], d[8]};
  r.u = {d[9], d[10]};
  r.u_ff = {d[11], d[12]};
  r.q_true = {d[13], d[14]};
  r.e_ee = d[15];
  r.e_ee_true = d[16];
  r.solve_time = d[17];
  r.lateness = d[18];
  r.t_estimate = d[19];
  r.t_build = d[20];
  r.t_solve = d[21];
  r.t_io = d[22];
  r.iterations = static_cast<int>(get_u32(in + 184));
  const std::uint32_t qp = get_u32(in + 188);
  r.qp_status = static_cast<control::QpStatus>(qp);
  r.solved_qp = in[199] == 0;
  r.k = get_u32(in + 192);
  if (in[196] > static_cast<unsigned char>(control::StepStatus::Error) || in[197] > 1 ||
      in[198] > static_cast<unsigned char>(control::RunPhase::Trajectory) || in[199] > 1 ||
      qp > static_cast<std::uint32_t>(control::QpStatus::HessianNotPositiveDefinite)) {
    return false;
  }
  r.status = static_cast<control::StepStatus>(in[196]);
  r.constrained = in[197] != 0;
  r.phase = static_cast<control::RunPhase>(in[198]);
  return true;
}

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Ids are unguessable as well as unique: 48 bits from the kernel's CSPRNG.
std::string new_id(std::string_view kind) { return std::string(kind) + '_' + random_hex(6); }

class Stmt {
 public:
  Stmt() = default;
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  ~Stmt() { sqlite3_finalize(s_); }
  sqlite3_stmt** out() { return &s_; }
  sqlite3_stmt* get() const { return s_; }

 private:
  sqlite3_stmt* s_ = nullptr;
};

}  // namespace

struct RunStore::Database {
  std::string db_path;
  sqlite3* db = nullptr;
  int lock_fd = -1;
  std::vector<std::string> aborted;
  mutable std::mutex mu;

  // Prepared once at open and reset after each use (append_samples runs hundreds of times a
  // minute; parsing its SQL each time would be most of its cost).
  Stmt begin_write, begin_read, commit, rollback;
  Stmt ins_path, get_path, list_paths, del_path;
  Stmt ins_plan, upd_plan, get_plan, list_plans, del_plan;
  Stmt ins_run, fin_run, get_run, list_runs, del_run;
  Stmt last_k, ins_samples, count_samples, start_batch, get_samples;

  ~Database() {
    // The Stmt members are finalized after this body runs; sqlite3_close_v2 defers the close
    // until the last of them is gone.
    if (db != nullptr) sqlite3_close_v2(db);
    if (lock_fd >= 0) ::close(lock_fd);
  }

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(ErrorKind::Io, "", db_path + ": " + what + ": " + sqlite3_errmsg(db));
  }

  void exec(const char* sql) {
    char* msg = nullptr;
    if (sqlite3_exec(db, sql, nullptr, nullptr, &msg) != SQLITE_OK) {
      const std::string m = msg != nullptr ? msg : sqlite3_errmsg(db);
      sqlite3_free(msg);
      throw Error(ErrorKind::Io, "", db_path + ": " + m);
    }
  }

  void prepare(Stmt& s, const char* sql) {
    if (sqlite3_prepare_v3(db, sql, -1, SQLITE_PREPARE_PERSISTENT, s.out(), nullptr) != SQLITE_OK) {
      fail(std::string("cannot prepare \"") + sql + "\"");
    }
  }

  // One use of a prepared statement: binds, steps, and resets it on every exit path so the
  // next caller finds it clean and no read transaction stays open.
  class Use {
   public:
    Use(const Database& impl, const Stmt& s) : impl_(impl), s_(s.get()) {}
    Use(const Use&) = delete;
    Use& operator=(const Use&) = delete;
    ~Use() {
      sqlite3_reset(s_);
      sqlite3_clear_bindings(s_);
    }
    Use& text(int i, std::string_view v) {
      check(sqlite3_bind_text(s_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
      return *this;
    }
    Use& i64(int i, std::int64_t v) {
      check(sqlite3_bind_int64(s_, i, v));
      return *this;
    }
    Use& blob(int i, const void* p, std::size_t n) {
      check(sqlite3_bind_blob64(s_, i, p, n, SQLITE_STATIC));
      return *this;
    }
    /// True while a row is available.
    bool step() {
      const int rc = sqlite3_step(s_);
      if (rc == SQLITE_ROW) return true;
      if (rc == SQLITE_DONE) return false;
      impl_.fail("query failed");
    }
    void run() {
      while (step()) {
      }
    }
    std::string col_text(int i) const {
      const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, i));
      return p != nullptr ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(s_, i)))
                          : std::string();
    }
    std::int64_t col_i64(int i) const { return sqlite3_column_int64(s_, i); }
    bool col_null(int i) const { return sqlite3_column_type(s_, i) == SQLITE_NULL; }
    std::span<const unsigned char> col_blob(int i) const {
      const auto* p = static_cast<const unsigned char*>(sqlite3_column_blob(s_, i));
      return {p, static_cast<std::size_t>(sqlite3_column_bytes(s_, i))};
    }
    int changes() const { return sqlite3_changes(impl_.db); }

   private:
    void check(int rc) const {
      if (rc != SQLITE_OK) impl_.fail("cannot bind a value");
    }
    const Database& impl_;
    sqlite3_stmt* s_;
  };

  // A transaction that rolls back unless committed. Writes BEGIN IMMEDIATE: taking the write lock
  // up front makes another process writing at the same time wait (busy timeout) instead of failing
  // half-way with SQLITE_BUSY on the upgrade from read to write. Reads BEGIN DEFERRED, which in
  // WAL mode never blocks a writer.
  class Tx {
   public:
    Tx(const Database& impl, const Stmt& begin_stmt) : impl_(impl) { Use(impl_, begin_stmt).run(); }
    Tx(const Tx&) = delete;
    Tx& operator=(const Tx&) = delete;
    ~Tx() {
      if (!done_) {
        sqlite3_step(impl_.rollback.get());
        sqlite3_reset(impl_.rollback.get());
      }
    }
    void commit() {
      Use(impl_, impl_.commit).run();
      done_ = true;
    }

   private:
    const Database& impl_;
    bool done_ = false;
  };

  static StoredRun run_from(const Use& u) {
    return StoredRun{u.col_text(0), u.col_text(1), u.col_text(2), u.col_i64(3), u.col_i64(4),
                     u.col_text(5), u.col_text(6), u.col_text(7), u.col_i64(8)};
  }

  void open(const std::string& data_dir);
  void migrate();
  void prepare_all();
  void abort_left_running();
  template <class F>
  std::string insert_with_new_id(std::string_view kind, Stmt& s, F bind_rest);
};

void RunStore::Database::open(const std::string& data_dir) {
  make_private_dirs(data_dir);
  db_path = data_dir + "/armop.db";

  // SQLite creates new files 0644 (less the umask); create the database 0600 ourselves first. The
  // -wal and -shm files SQLite makes later copy the database file's mode.
  const int fd = ::open(db_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0600);
  if (fd < 0) {
    throw Error(ErrorKind::Io, "", db_path + ": cannot open (" + std::strerror(errno) + ")");
  }
  const bool chmod_ok = ::fchmod(fd, 0600) == 0;
  ::close(fd);
  if (!chmod_ok) {
    throw Error(ErrorKind::Io, "", db_path + ": cannot chmod 600 (" + std::strerror(errno) + ")");
  }

  if (sqlite3_open_v2(db_path.c_str(), &db,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                      nullptr) != SQLITE_OK) {
    if (db == nullptr) throw Error(ErrorKind::Io, "", db_path + ": cannot open (out of memory)");
    fail("cannot open");
  }
  sqlite3_extended_result_codes(db, 1);
  // Another armop process (a second server, a backup reader) may hold the write lock briefly.
  sqlite3_busy_timeout(db, 5000);

  {
    Stmt wal;
    prepare(wal, "PRAGMA journal_mode=WAL");
    Use u(*this, wal);
    if (!u.step() || u.col_text(0) != "wal") fail("cannot switch to WAL journal mode");
  }
  // NORMAL in WAL mode: a power cut may lose the last commits, never corrupt the database; FULL
  // would fsync on every sample batch.
  exec("PRAGMA synchronous=NORMAL");
  exec("PRAGMA foreign_keys=ON");

  migrate();
  prepare_all();

  // Only the process holding the data directory's lock may decide that runs marked "running"
  // were left by a dead process: a second store opened on the same directory while the server
  // lives (a reader, a test) must not abort the server's active run. flock is released by the
  // kernel when its holder dies, however it dies.
  const std::string lock_path = data_dir + "/armop.lock";
  lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0600);
  if (lock_fd < 0) {
    throw Error(ErrorKind::Io, "", lock_path + ": cannot open (" + std::strerror(errno) + ")");
  }
  if (::flock(lock_fd, LOCK_EX | LOCK_NB) == 0) {
    abort_left_running();
  } else if (errno != EWOULDBLOCK) {
    throw Error(ErrorKind::Io, "", lock_path + ": cannot lock (" + std::strerror(errno) + ")");
  }
}

void RunStore::Database::migrate() {
  exec("BEGIN IMMEDIATE");
  try {
    int version = 0;
    {
      Stmt v;
      prepare(v, "PRAGMA user_version");
      Use u(*this, v);
      if (u.step()) version = static_cast<int>(u.col_i64(0));
    }
    if (version > kSchemaVersion) {
      throw Error(ErrorKind::Io, "",
                  db_path + ": schema version " + std::to_string(version) +
                      " is newer than this armop understands (" + std::to_string(kSchemaVersion) +
                      "); use a newer armop or another data directory");
    }
    if (version < 1) {
      // plans.path_id and runs.plan_id are plain text, not foreign keys: deleting a path or plan
      // keeps the plans and runs made from it (history is the point of the store), and their ids
      // simply stop resolving.
      exec(R"sql(
        CREATE TABLE paths (
          id TEXT PRIMARY KEY, name TEXT NOT NULL, created_ms INTEGER NOT NULL,
          svg TEXT NOT NULL, info_json TEXT NOT NULL);
        CREATE TABLE plans (
          id TEXT PRIMARY KEY, path_id TEXT NOT NULL, created_ms INTEGER NOT NULL,
          status TEXT NOT NULL, request_json TEXT NOT NULL, result_json TEXT NOT NULL DEFAULT '',
          trajectory_csv TEXT NOT NULL DEFAULT '');
        CREATE TABLE runs (
          id TEXT PRIMARY KEY, plan_id TEXT NOT NULL, settings_json TEXT NOT NULL,
          started_ms INTEGER NOT NULL, ended_ms INTEGER NOT NULL DEFAULT 0,
          outcome TEXT NOT NULL, stop_reason TEXT NOT NULL DEFAULT '',
          metrics_json TEXT NOT NULL DEFAULT '', sample_count INTEGER NOT NULL DEFAULT 0,
          last_sample_ms INTEGER);
        CREATE INDEX runs_outcome ON runs(outcome);
        CREATE TABLE samples (
          run_id TEXT NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
          first_k INTEGER NOT NULL, last_k INTEGER NOT NULL, count INTEGER NOT NULL,
          rows BLOB NOT NULL,
          PRIMARY KEY (run_id, first_k)) WITHOUT ROWID;
      )sql");
    }
    exec(("PRAGMA user_version=" + std::to_string(kSchemaVersion)).c_str());
    exec("COMMIT");
  } catch (...) {
    sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

void RunStore::Database::prepare_all() {
  prepare(begin_write, "BEGIN IMMEDIATE");
  prepare(begin_read, "BEGIN DEFERRED");
  prepare(commit, "COMMIT");
  prepare(rollback, "ROLLBACK");
  prepare(ins_path, "INSERT INTO paths(id,name,created_ms,svg,info_json) VALUES(?1,?2,?3,?4,?5)");
  prepare(get_path, "SELECT id,name,created_ms,svg,info_json FROM paths WHERE id=?1");
  prepare(list_paths,
          "SELECT id,name,created_ms,info_json FROM paths ORDER BY created_ms DESC, rowid DESC");
  prepare(del_path, "DELETE FROM paths WHERE id=?1");
  prepare(ins_plan,
          "INSERT INTO plans(id,path_id,created_ms,status,request_json) "
          "VALUES(?1,?2,?3,'queued',?4)");
  prepare(upd_plan, "UPDATE plans SET status=?2,result_json=?3,trajectory_csv=?4 WHERE id=?1");
  prepare(get_plan,
          "SELECT id,path_id,created_ms,status,request_json,result_json,trajectory_csv "
          "FROM plans WHERE id=?1");
  prepare(list_plans,
          "SELECT id,path_id,created_ms,status,request_json FROM plans "
          "ORDER BY created_ms DESC, rowid DESC");
  prepare(del_plan, "DELETE FROM plans WHERE id=?1");
  prepare(ins_run,
          "INSERT INTO runs(id,plan_id,settings_json,started_ms,outcome) "
          "VALUES(?1,?2,?3,?4,'running')");
  prepare(fin_run,
          "UPDATE runs SET outcome=?2,stop_reason=?3,metrics_json=?4,ended_ms=?5 WHERE id=?1");
  static constexpr const char* kRunCols =
      "id,plan_id,settings_json,started_ms,ended_ms,outcome,stop_reason,metrics_json,"
      "sample_count FROM runs";
  prepare(get_run, (std::string("SELECT ") + kRunCols + " WHERE id=?1").c_str());
  prepare(list_runs,
          (std::string("SELECT ") + kRunCols + " ORDER BY started_ms DESC, rowid DESC").c_str());
  prepare(del_run, "DELETE FROM runs WHERE id=?1");
  prepare(last_k, "SELECT last_k FROM samples WHERE run_id=?1 ORDER BY first_k DESC LIMIT 1");
  prepare(ins_samples,
          "INSERT INTO samples(run_id,first_k,last_k,count,rows) VALUES(?1,?2,?3,?4,?5)");
  prepare(count_samples,
          "UPDATE runs SET sample_count=sample_count+?2, last_sample_ms=?3 WHERE id=?1");
  // The batch holding `from` is the last one starting at or before it; batches never overlap
  // (append_samples enforces increasing k), so the range starts there and reads on by the key.
  prepare(start_batch,
          "SELECT COALESCE(MAX(first_k),0) FROM samples WHERE run_id=?1 AND first_k<=?2");
  prepare(get_samples,
          "SELECT count,rows FROM samples WHERE run_id=?1 AND first_k>=?2 ORDER BY first_k");
}

void RunStore::Database::abort_left_running() {
  Stmt find, mark;
  prepare(find, "SELECT id FROM runs WHERE outcome='running' ORDER BY started_ms, rowid");
  prepare(mark,
          "UPDATE runs SET outcome='aborted', ended_ms=COALESCE(last_sample_ms,?2), "
          "stop_reason=CASE WHEN stop_reason='' THEN 'the server stopped during the run' "
          "ELSE stop_reason END WHERE id=?1");
  Tx tx(*this, begin_write);
  {
    Use u(*this, find);
    while (u.step()) aborted.push_back(u.col_text(0));
  }
  const std::int64_t now = now_ms();
  for (const std::string& id : aborted) Use(*this, mark).text(1, id).i64(2, now).run();
  tx.commit();
}

template <class F>
std::string RunStore::Database::insert_with_new_id(std::string_view kind, Stmt& s, F bind_rest) {
  // 48 random bits make a collision improbable, not impossible; a primary-key clash retries.
  for (int attempt = 0;; ++attempt) {
    std::string id = new_id(kind);
    Use u(*this, s);
    u.text(1, id);
    bind_rest(u);
    const int rc = sqlite3_step(s.get());
    if (rc == SQLITE_DONE) return id;
    if (rc != SQLITE_CONSTRAINT_PRIMARYKEY || attempt == 3) fail("cannot insert");
  }
}

RunStore::RunStore(const std::string& data_dir) : impl_(std::make_unique<Database>()) {
  impl_->open(data_dir);
}

RunStore::~RunStore() = default;

const std::vector<std::string>& RunStore::aborted_at_open() const { return impl_->aborted; }

std::string RunStore::insert_path(const std::string& name, const std::string& svg,
                                  const std::string& info_json) {
  std::lock_guard lock(impl_->mu);
  return impl_->insert_with_new_id("path", impl_->ins_path, [&](Database::Use& u) {
    u.text(2, name).i64(3, now_ms()).text(4, svg).text(5, info_json);
  });
}

std::optional<StoredPath> RunStore::path(const std::string& id) const {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->get_path);
  u.text(1, id);
  if (!u.step()) return std::nullopt;
  return StoredPath{u.col_text(0), u.col_text(1), u.col_i64(2), u.col_text(3), u.col_text(4)};
}

std::vector<StoredPath> RunStore::paths() const {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->list_paths);
  std::vector<StoredPath> out;
  while (u.step()) out.push_back({u.col_text(0), u.col_text(1), u.col_i64(2), "", u.col_text(3)});
  return out;
}

bool RunStore::delete_path(const std::string& id) {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->del_path);
  u.text(1, id).run();
  return u.changes() > 0;
}

std::string RunStore::insert_plan(const std::string& path_id, const std::string& request_json) {
  std::lock_guard lock(impl_->mu);
  return impl_->insert_with_new_id("plan", impl_->ins_plan, [&](Database::Use& u) {
    u.text(2, path_id).i64(3, now_ms()).text(4, request_json);
  });
}

void RunStore::update_plan(const std::string& id, const std::string& status,
                           const std::string& result_json, const std::string& trajectory_csv) {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->upd_plan);
  u.text(1, id).text(2, status).text(3, result_json).text(4, trajectory_csv).run();
  if (u.changes() == 0) throw Error(ErrorKind::NotFound, "plan_id", "no plan " + id);
}

std::optional<StoredPlan> RunStore::plan(const std::string& id) const {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->get_plan);
  u.text(1, id);
  if (!u.step()) return std::nullopt;
  return StoredPlan{u.col_text(0), u.col_text(1), u.col_i64(2), u.col_text(3),
                    u.col_text(4), u.col_text(5), u.col_text(6)};
}

std::vector<StoredPlan> RunStore::plans() const {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->list_plans);
  std::vector<StoredPlan> out;
  while (u.step()) {
    out.push_back(
        {u.col_text(0), u.col_text(1), u.col_i64(2), u.col_text(3), u.col_text(4), "", ""});
  }
  return out;
}

bool RunStore::delete_plan(const std::string& id) {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->del_plan);
  u.text(1, id).run();
  return u.changes() > 0;
}

std::string RunStore::insert_run(const std::string& plan_id, const std::string& settings_json,
                                 std::int64_t started_ms) {
  std::lock_guard lock(impl_->mu);
  return impl_->insert_with_new_id("run", impl_->ins_run, [&](Database::Use& u) {
    u.text(2, plan_id).text(3, settings_json).i64(4, started_ms);
  });
}

void RunStore::append_samples(const std::string& run_id, std::span<const control::RunLogRow> rows) {
  if (rows.empty()) return;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    if (rows[i].k <= rows[i - 1].k) {
      throw Error(ErrorKind::InvalidRequest, "k",
                  "samples of run " + run_id + " must come in increasing k, got " +
                      std::to_string(rows[i].k) + " after " + std::to_string(rows[i - 1].k));
    }
  }
  // Encoded outside the lock: readers of other runs need not wait for it.
  std::vector<unsigned char> blob(rows.size() * kRecordBytes);
  for (std::size_t i = 0; i < rows.size(); ++i) encode_row(rows[i], blob.data() + i * kRecordBytes);

  std::lock_guard lock(impl_->mu);
  Database& m = *impl_;
  Database::Tx tx(m, m.begin_write);
  {
    Database::Use u(m, m.last_k);
    u.text(1, run_id);
    if (u.step() && rows.front().k <= static_cast<std::uint32_t>(u.col_i64(0))) {
      throw Error(ErrorKind::InvalidRequest, "k",
                  "samples of run " + run_id + " must come in increasing k, got " +
                      std::to_string(rows.front().k) + " after " + std::to_string(u.col_i64(0)));
    }
  }
  {
    Database::Use u(m, m.count_samples);
    u.text(1, run_id).i64(2, static_cast<std::int64_t>(rows.size())).i64(3, now_ms()).run();
    if (u.changes() == 0) throw Error(ErrorKind::NotFound, "run_id", "no run " + run_id);
  }
  Database::Use(m, m.ins_samples)
      .text(1, run_id)
      .i64(2, rows.front().k)
      .i64(3, rows.back().k)
      .i64(4, static_cast<std::int64_t>(rows.size()))
      .blob(5, blob.data(), blob.size())
      .run();
  tx.commit();
}

void RunStore::finish_run(const std::string& id, const std::string& outcome,
                          const std::string& stop_reason, const std::string& metrics_json,
                          std::int64_t ended_ms) {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->fin_run);
  u.text(1, id).text(2, outcome).text(3, stop_reason).text(4, metrics_json).i64(5, ended_ms).run();
  if (u.changes() == 0) throw Error(ErrorKind::NotFound, "run_id", "no run " + id);
}

std::optional<StoredRun> RunStore::run(const std::string& id) const {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->get_run);
  u.text(1, id);
  if (!u.step()) return std::nullopt;
  return Database::run_from(u);
}

std::vector<StoredRun> RunStore::runs() const {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->list_runs);
  std::vector<StoredRun> out;
  while (u.step()) out.push_back(Database::run_from(u));
  return out;
}

std::vector<control::RunLogRow> RunStore::samples(const std::string& run_id, std::uint32_t from,
                                                  std::size_t limit) const {
  std::vector<control::RunLogRow> out;
  if (limit == 0) return out;
  std::lock_guard lock(impl_->mu);
  const Database& m = *impl_;
  // Both queries in one read transaction, so a batch committed between them cannot be half seen.
  Database::Tx tx(m, m.begin_read);
  std::int64_t start = 0;
  {
    Database::Use u(m, m.start_batch);
    u.text(1, run_id).i64(2, from);
    if (u.step()) start = u.col_i64(0);
  }
  {
    Database::Use u(m, m.get_samples);
    u.text(1, run_id).i64(2, start);
    while (out.size() < limit && u.step()) {
      const std::int64_t count = u.col_i64(0);
      const auto bytes = u.col_blob(1);
      if (count < 0 || bytes.size() != static_cast<std::size_t>(count) * kRecordBytes) {
        m.fail("damaged sample batch of run " + run_id);
      }
      for (std::int64_t i = 0; i < count && out.size() < limit; ++i) {
        control::RunLogRow r;
        if (!decode_row(bytes.data() + i * kRecordBytes, r)) {
          m.fail("damaged sample of run " + run_id);
        }
        if (r.k >= from) out.push_back(r);
      }
    }
  }
  tx.commit();
  return out;
}

bool RunStore::delete_run(const std::string& id) {
  std::lock_guard lock(impl_->mu);
  Database::Use u(*impl_, impl_->del_run);
  u.text(1, id).run();
  return u.changes() > 0;
}

bool RunStore::plausible_id(const std::string& id) {
  std::string_view rest;
  for (std::string_view kind : {"path_", "plan_", "run_"}) {
    if (id.starts_with(kind)) rest = std::string_view(id).substr(kind.size());
  }
  if (rest.size() != 12) return false;
  for (char c : rest) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

}  // namespace armop
