// RunStore: everything stored comes back exactly (samples bit for bit), survives a reopen, and a
// run a dead process left running is closed as aborted. Database details (WAL, schema version,
// file modes, no orphaned samples) are checked through a separate raw SQLite connection.
#include "armop/server/run_store.hpp"

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <sys/stat.h>

#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <set>
#include <thread>

#include "armop/model/error.hpp"

namespace armop {
namespace {

namespace fs = std::filesystem;
using control::RunLogRow;

class RunStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "armop-run-store-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    dir_ = root_ + "/data";  // not there yet: the store creates it
  }
  void TearDown() override { fs::remove_all(root_); }

  static unsigned mode_of(const std::string& path) {
    struct stat st {};
    EXPECT_EQ(::stat(path.c_str(), &st), 0) << path;
    return st.st_mode & 0777;
  }

  // A query through its own connection, independent of the store's code.
  std::string raw_query(const std::string& sql) const {
    sqlite3* db = nullptr;
    EXPECT_EQ(sqlite3_open_v2((dir_ + "/armop.db").c_str(), &db, SQLITE_OPEN_READWRITE, nullptr),
              SQLITE_OK);
    sqlite3_stmt* s = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr), SQLITE_OK)
        << sqlite3_errmsg(db);
    std::string out;
    if (sqlite3_step(s) == SQLITE_ROW) {
      const auto* t = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
      out = t != nullptr ? t : "NULL";
    }
    sqlite3_finalize(s);
    sqlite3_close(db);
    return out;
  }

  std::string root_, dir_;
};

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Doubles that break naive text or float formats, mixed with arbitrary bit patterns (which include
// NaNs with payloads and infinities).
double awkward_double(std::mt19937_64& rng) {
  static const double kSpecial[] = {0.0,
                                    -0.0,
                                    std::numeric_limits<double>::denorm_min(),
                                    -std::numeric_limits<double>::denorm_min(),
                                    2.2250738585072009e-308,  // largest denormal
                                    std::numeric_limits<double>::max(),
                                    -std::numeric_limits<double>::max(),
                                    1e300,
                                    -1e-300,
                                    0.1,
                                    1.0 / 3.0,
                                    std::numeric_limits<double>::infinity(),
                                    std::numeric_limits<double>::quiet_NaN()};
  const auto pick = rng() % 4;
  if (pick == 0) return kSpecial[rng() % std::size(kSpecial)];
  if (pick == 1) return std::bit_cast<double>(rng());
  if (pick == 2)
    return std::ldexp(static_cast<double>(rng() % 1000000) - 500000.0,
                      -1070 + static_cast<int>(rng() % 40));
  return std::uniform_real_distribution<double>(-1e6, 1e6)(rng);
}

RunLogRow random_row(std::mt19937_64& rng, std::uint32_t k) {
  RunLogRow r;
  auto d = [&] { return awkward_double(rng); };
  r.t = d();
  r.q_des = {d(), d()};
  r.qd_des = {d(), d()};
  r.q = {d(), d()};
  r.qd = {d(), d()};
  r.u = {d(), d()};
  r.u_ff = {d(), d()};
  r.q_true = {d(), d()};
  r.e_ee = d();
  r.e_ee_true = d();
  r.iterations = static_cast<int>(static_cast<std::uint32_t>(rng()));  // negatives too
  r.solve_time = d();
  r.status = static_cast<control::StepStatus>(rng() % 3);
  r.constrained = (rng() & 1) != 0;
  r.qp_status = static_cast<control::QpStatus>(rng() % 7);
  r.solved_qp = (rng() & 1) != 0;
  r.phase = static_cast<control::RunPhase>(rng() % 2);
  r.k = k;
  r.lateness = d();
  r.t_estimate = d();
  r.t_build = d();
  r.t_solve = d();
  r.t_io = d();
  return r;
}

std::uint64_t bits(double v) { return std::bit_cast<std::uint64_t>(v); }

void expect_same_row(const RunLogRow& a, const RunLogRow& b) {
  const auto same = [&](double x, double y, const char* name) {
    EXPECT_EQ(bits(x), bits(y)) << name << " of k=" << a.k << ": " << x << " vs " << y;
  };
  same(a.t, b.t, "t");
  for (int i = 0; i < 2; ++i) {
    same(a.q_des[i], b.q_des[i], "q_des");
    same(a.qd_des[i], b.qd_des[i], "qd_des");
    same(a.q[i], b.q[i], "q");
    same(a.qd[i], b.qd[i], "qd");
    same(a.u[i], b.u[i], "u");
    same(a.u_ff[i], b.u_ff[i], "u_ff");
    same(a.q_true[i], b.q_true[i], "q_true");
  }
  same(a.e_ee, b.e_ee, "e_ee");
  same(a.e_ee_true, b.e_ee_true, "e_ee_true");
  EXPECT_EQ(a.iterations, b.iterations);
  same(a.solve_time, b.solve_time, "solve_time");
  EXPECT_EQ(a.status, b.status);
  EXPECT_EQ(a.constrained, b.constrained);
  EXPECT_EQ(a.qp_status, b.qp_status);
  EXPECT_EQ(a.solved_qp, b.solved_qp);
  EXPECT_EQ(a.phase, b.phase);
  EXPECT_EQ(a.k, b.k);
  same(a.lateness, b.lateness, "lateness");
  same(a.t_estimate, b.t_estimate, "t_estimate");
  same(a.t_build, b.t_build, "t_build");
  same(a.t_solve, b.t_solve, "t_solve");
  same(a.t_io, b.t_io, "t_io");
}

std::vector<RunLogRow> rows_k(std::uint32_t first, std::uint32_t count) {
  std::vector<RunLogRow> rows(count);
  for (std::uint32_t i = 0; i < count; ++i) {
    rows[i].k = first + i;
    rows[i].t = 0.02 * (first + i);
  }
  return rows;
}

TEST_F(RunStoreTest, EveryRunLogFieldRoundTripsBitExactAlsoAfterReopen) {
  std::mt19937_64 rng(20240611);
  std::vector<RunLogRow> written;
  std::string run;
  {
    RunStore store(dir_);
    run = store.insert_run("plan_000000000000", "{}", now_ms());
    std::uint32_t k = 0;
    for (std::size_t batch : {1u, 7u, 50u, 3u, 200u}) {
      std::vector<RunLogRow> rows;
      for (std::size_t i = 0; i < batch; ++i) rows.push_back(random_row(rng, k++));
      store.append_samples(run, rows);
      written.insert(written.end(), rows.begin(), rows.end());
    }
    const auto back = store.samples(run);
    ASSERT_EQ(back.size(), written.size());
    for (std::size_t i = 0; i < back.size(); ++i) expect_same_row(written[i], back[i]);
    EXPECT_EQ(store.run(run)->samples, static_cast<std::int64_t>(written.size()));
  }
  RunStore reopened(dir_);
  const auto back = reopened.samples(run);
  ASSERT_EQ(back.size(), written.size());
  for (std::size_t i = 0; i < back.size(); ++i) expect_same_row(written[i], back[i]);
}

TEST_F(RunStoreTest, SamplesFromAndLimitSelectByK) {
  RunStore store(dir_);
  const std::string run = store.insert_run("", "{}", 1);
  // Batches of different sizes with a gap in k (a stopped approach, say): 0..9, 10..29, 40..44.
  store.append_samples(run, rows_k(0, 10));
  store.append_samples(run, rows_k(10, 20));
  store.append_samples(run, rows_k(40, 5));

  const auto ks = [](const std::vector<RunLogRow>& rows) {
    std::vector<std::uint32_t> out;
    for (const auto& r : rows) out.push_back(r.k);
    return out;
  };
  EXPECT_EQ(store.samples(run).size(), 35u);
  EXPECT_EQ(ks(store.samples(run, 15, 7)),
            (std::vector<std::uint32_t>{15, 16, 17, 18, 19, 20, 21}));
  EXPECT_EQ(ks(store.samples(run, 8, 4)), (std::vector<std::uint32_t>{8, 9, 10, 11}));
  EXPECT_EQ(ks(store.samples(run, 10, 1)), (std::vector<std::uint32_t>{10}));
  EXPECT_EQ(ks(store.samples(run, 28)), (std::vector<std::uint32_t>{28, 29, 40, 41, 42, 43, 44}));
  EXPECT_EQ(ks(store.samples(run, 30)), (std::vector<std::uint32_t>{40, 41, 42, 43, 44}));
  EXPECT_TRUE(store.samples(run, 45).empty());
  EXPECT_TRUE(store.samples(run, 0, 0).empty());
  EXPECT_TRUE(store.samples("run_ffffffffffff").empty());
}

TEST_F(RunStoreTest, AppendRefusesUnorderedSamplesAndUnknownRuns) {
  RunStore store(dir_);
  const std::string run = store.insert_run("", "{}", 1);
  store.append_samples(run, rows_k(0, 5));
  try {
    store.append_samples(run, rows_k(4, 2));  // overlaps the stored k = 4
    FAIL() << "overlap accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::InvalidRequest);
  }
  auto shuffled = rows_k(10, 3);
  std::swap(shuffled[0], shuffled[2]);
  EXPECT_THROW(store.append_samples(run, shuffled), Error);
  try {
    store.append_samples("run_ffffffffffff", rows_k(0, 1));
    FAIL() << "unknown run accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::NotFound);
  }
  // The refused calls left nothing behind.
  EXPECT_EQ(store.samples(run).size(), 5u);
  EXPECT_EQ(store.run(run)->samples, 5);
  store.append_samples(run, rows_k(5, 1));
  EXPECT_EQ(store.samples(run).size(), 6u);
}

TEST_F(RunStoreTest, RunsComeNewestFirstAndFinishRunRecordsTheOutcome) {
  RunStore store(dir_);
  const std::string a = store.insert_run("plan_a", R"({"controller":"mpc"})", 1000);
  const std::string b = store.insert_run("plan_b", "{}", 3000);
  const std::string c = store.insert_run("plan_c", "{}", 2000);
  const std::string d = store.insert_run("plan_d", "{}", 3000);  // same start: later insert first
  std::vector<std::string> order;
  for (const auto& r : store.runs()) order.push_back(r.id);
  EXPECT_EQ(order, (std::vector<std::string>{d, b, c, a}));

  const auto running = store.run(a);
  ASSERT_TRUE(running);
  EXPECT_EQ(running->outcome, "running");
  EXPECT_EQ(running->ended_ms, 0);
  EXPECT_EQ(running->plan_id, "plan_a");
  EXPECT_EQ(running->settings_json, R"({"controller":"mpc"})");
  EXPECT_EQ(running->started_ms, 1000);

  store.append_samples(a, rows_k(0, 12));
  store.finish_run(a, "stopped", "operator pressed stop", R"({"max_e_ee":0.001})", 5000);
  const auto done = store.run(a);
  EXPECT_EQ(done->outcome, "stopped");
  EXPECT_EQ(done->stop_reason, "operator pressed stop");
  EXPECT_EQ(done->metrics_json, R"({"max_e_ee":0.001})");
  EXPECT_EQ(done->ended_ms, 5000);
  EXPECT_EQ(done->samples, 12);
  EXPECT_FALSE(store.run("run_ffffffffffff"));
  EXPECT_THROW(store.finish_run("run_ffffffffffff", "completed", "", "{}", 1), Error);
}

TEST_F(RunStoreTest, ReopenKeepsPathsPlansAndRuns) {
  std::string path, plan, run;
  {
    RunStore store(dir_);
    path = store.insert_path("scenario 1", "<svg>stroke</svg>", R"({"candidates":1})");
    plan = store.insert_plan(path, R"({"elbow":"up"})");
    EXPECT_EQ(store.plan(plan)->status, "queued");
    store.update_plan(plan, "done", R"({"duration":9.5})", "t,q1\n0,0\n");
    run = store.insert_run(plan, "{}", 42);
    store.append_samples(run, rows_k(0, 3));
    store.finish_run(run, "completed", "", "{}", 43);
  }
  RunStore store(dir_);
  EXPECT_TRUE(store.aborted_at_open().empty());
  const auto p = store.path(path);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->name, "scenario 1");
  EXPECT_EQ(p->svg, "<svg>stroke</svg>");
  EXPECT_EQ(p->info_json, R"({"candidates":1})");
  EXPECT_GT(p->created_ms, 0);
  ASSERT_EQ(store.paths().size(), 1u);
  EXPECT_EQ(store.paths()[0].svg, "");  // lists leave the document out
  EXPECT_EQ(store.paths()[0].info_json, R"({"candidates":1})");

  const auto pl = store.plan(plan);
  ASSERT_TRUE(pl);
  EXPECT_EQ(pl->path_id, path);
  EXPECT_EQ(pl->status, "done");
  EXPECT_EQ(pl->request_json, R"({"elbow":"up"})");
  EXPECT_EQ(pl->result_json, R"({"duration":9.5})");
  EXPECT_EQ(pl->trajectory_csv, "t,q1\n0,0\n");
  ASSERT_EQ(store.plans().size(), 1u);
  EXPECT_EQ(store.plans()[0].result_json, "");
  EXPECT_EQ(store.plans()[0].trajectory_csv, "");
  EXPECT_EQ(store.plans()[0].status, "done");

  const auto r = store.run(run);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->outcome, "completed");
  EXPECT_EQ(r->ended_ms, 43);
  EXPECT_EQ(store.samples(run).size(), 3u);
}

TEST_F(RunStoreTest, ARunLeftRunningIsAbortedAtReopenWithItsSamples) {
  std::string left, empty, finished;
  std::int64_t before = 0, after = 0;
  {
    RunStore store(dir_);
    left = store.insert_run("plan_x", "{}", 100);
    empty = store.insert_run("plan_x", "{}", 200);
    finished = store.insert_run("plan_x", "{}", 300);
    store.finish_run(finished, "completed", "", "{}", 400);
    before = now_ms();
    store.append_samples(left, rows_k(0, 25));
    after = now_ms();
  }  // the "crash": the store goes without finishing two runs
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const std::int64_t reopen = now_ms();
  RunStore store(dir_);
  EXPECT_EQ(store.aborted_at_open(), (std::vector<std::string>{left, empty}));
  const auto l = store.run(left);
  EXPECT_EQ(l->outcome, "aborted");
  EXPECT_GE(l->ended_ms, before);  // when its last samples were stored, not the reopen
  EXPECT_LE(l->ended_ms, after);
  EXPECT_FALSE(l->stop_reason.empty());
  EXPECT_EQ(l->samples, 25);
  EXPECT_EQ(store.samples(left).size(), 25u);
  const auto e = store.run(empty);
  EXPECT_EQ(e->outcome, "aborted");
  EXPECT_GE(e->ended_ms, reopen);  // no samples: the time of the reopen
  EXPECT_EQ(store.run(finished)->outcome, "completed");
  EXPECT_EQ(store.run(finished)->ended_ms, 400);
}

TEST_F(RunStoreTest, ASecondStoreReadsWhileTheFirstWritesAndLeavesItsRunAlone) {
  RunStore writer(dir_);
  const std::string run = writer.insert_run("plan_x", "{}", 1);
  RunStore reader(dir_);  // the writer is alive: its running run is not aborted
  EXPECT_TRUE(reader.aborted_at_open().empty());
  EXPECT_EQ(reader.run(run)->outcome, "running");

  constexpr std::uint32_t kBatch = 10, kBatches = 300;
  std::atomic<bool> done{false};
  std::thread t([&] {
    for (std::uint32_t b = 0; b < kBatches; ++b)
      writer.append_samples(run, rows_k(b * kBatch, kBatch));
    done = true;
  });
  std::size_t last_seen = 0;
  int reads = 0;
  std::string broken;  // no ASSERT while the writer thread runs: it must be joined first
  while (broken.empty() && (!done || last_seen < kBatch * kBatches) && reads < 1000000) {
    const auto rows = reader.samples(run);
    // Only whole batches are ever visible, always a prefix, and never fewer than before.
    if (rows.size() % kBatch != 0 || rows.size() < last_seen) {
      broken = "saw " + std::to_string(rows.size()) + " rows after " + std::to_string(last_seen);
    }
    for (std::size_t i = 0; i < rows.size() && broken.empty(); ++i) {
      if (rows[i].k != i)
        broken = "row " + std::to_string(i) + " has k " + std::to_string(rows[i].k);
    }
    last_seen = rows.size();
    ++reads;
  }
  t.join();
  EXPECT_EQ(broken, "");
  EXPECT_EQ(last_seen, kBatch * kBatches);
  EXPECT_GT(reads, 1);
  EXPECT_EQ(reader.run(run)->samples, std::int64_t{kBatch * kBatches});
}

TEST_F(RunStoreTest, DeleteRunRemovesItsSamples) {
  RunStore store(dir_);
  const std::string keep = store.insert_run("", "{}", 1);
  const std::string gone = store.insert_run("", "{}", 2);
  store.append_samples(keep, rows_k(0, 4));
  store.append_samples(gone, rows_k(0, 4));
  store.append_samples(gone, rows_k(4, 4));
  EXPECT_EQ(raw_query("SELECT COUNT(*) FROM samples"), "3");
  EXPECT_TRUE(store.delete_run(gone));
  EXPECT_FALSE(store.delete_run(gone));
  EXPECT_FALSE(store.run(gone));
  EXPECT_TRUE(store.samples(gone).empty());
  EXPECT_EQ(raw_query("SELECT COUNT(*) FROM samples WHERE run_id='" + gone + "'"), "0");
  EXPECT_EQ(store.samples(keep).size(), 4u);
}

TEST_F(RunStoreTest, DeletingAPathOrPlanKeepsWhatWasMadeFromIt) {
  RunStore store(dir_);
  const std::string path = store.insert_path("p", "<svg/>", "{}");
  const std::string plan = store.insert_plan(path, "{}");
  const std::string run = store.insert_run(plan, "{}", 1);
  EXPECT_TRUE(store.delete_path(path));
  EXPECT_FALSE(store.delete_path(path));
  EXPECT_FALSE(store.path(path));
  ASSERT_TRUE(store.plan(plan));
  EXPECT_EQ(store.plan(plan)->path_id, path);
  EXPECT_TRUE(store.delete_plan(plan));
  EXPECT_FALSE(store.plan(plan));
  ASSERT_TRUE(store.run(run));
  EXPECT_EQ(store.run(run)->plan_id, plan);
  EXPECT_THROW(store.update_plan(plan, "done", "{}", ""), Error);
}

TEST_F(RunStoreTest, IdsHaveOneShapeAndPlausibleIdRefusesEverythingElse) {
  RunStore store(dir_);
  std::set<std::string> ids;
  for (int i = 0; i < 100; ++i) {
    for (const std::string& id : {store.insert_path("p", "", "{}"), store.insert_plan("", "{}"),
                                  store.insert_run("", "{}", i)}) {
      EXPECT_TRUE(RunStore::plausible_id(id)) << id;
      ids.insert(id);
    }
  }
  EXPECT_EQ(ids.size(), 300u);
  EXPECT_TRUE(ids.begin()->starts_with("path_") || ids.begin()->starts_with("plan_") ||
              ids.begin()->starts_with("run_"));
  EXPECT_TRUE(RunStore::plausible_id("run_0123456789ab"));
  EXPECT_TRUE(RunStore::plausible_id("path_ffffffffffff"));
  for (const std::string& bad : std::vector<std::string>{
           "", "run_", "../etc/passwd", "run_1;drop", "run_../../../x", "run_0123456789a",
           "run_0123456789abc", "run_0123456789AB", "run_0123456789a/", "job_0123456789ab",
           "RUN_0123456789ab", "run-0123456789ab", " run_0123456789ab", "run_0123456789ab\n",
           "run_0123456789ab/..", "runs_0123456789ab", std::string("run_0123456789a\0", 16)}) {
    EXPECT_FALSE(RunStore::plausible_id(bad)) << bad;
  }
}

TEST_F(RunStoreTest, DatabaseIsPrivateWalAndVersioned) {
  const std::string nested = dir_ + "/deeper/still";
  dir_ = nested;
  {
    RunStore store(nested);
    const std::string run = store.insert_run("", "{}", 1);
    store.append_samples(run, rows_k(0, 2));
    EXPECT_EQ(mode_of(nested), 0700u);
    EXPECT_EQ(mode_of(root_ + "/data"), 0700u);
    EXPECT_EQ(mode_of(nested + "/armop.db"), 0600u);
    ASSERT_TRUE(fs::exists(nested + "/armop.db-wal"));
    EXPECT_EQ(mode_of(nested + "/armop.db-wal"), 0600u);
    EXPECT_EQ(raw_query("PRAGMA journal_mode"), "wal");
    EXPECT_EQ(raw_query("PRAGMA user_version"), "1");
    EXPECT_EQ(raw_query("SELECT COUNT(*) FROM sqlite_master WHERE type='table' AND name IN "
                        "('paths','plans','runs','samples')"),
              "4");
  }
  // A widened database file is narrowed again at open.
  fs::permissions(nested + "/armop.db", fs::perms(0644));
  RunStore again(nested);
  EXPECT_EQ(mode_of(nested + "/armop.db"), 0600u);
}

TEST_F(RunStoreTest, OpenErrorsNameTheFile) {
  fs::create_directories(root_);
  std::ofstream(root_ + "/plain") << "not a directory";
  try {
    RunStore store(root_ + "/plain/data");
    FAIL() << "opened under a regular file";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_NE(std::string(e.what()).find(root_ + "/plain"), std::string::npos) << e.what();
  }

  { RunStore store(dir_); }
  raw_query("PRAGMA user_version=99");
  try {
    RunStore store(dir_);
    FAIL() << "opened a database from a newer schema";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_NE(std::string(e.what()).find(dir_ + "/armop.db"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("99"), std::string::npos) << e.what();
  }

  fs::remove_all(dir_);
  fs::create_directories(dir_);
  std::ofstream(dir_ + "/armop.db") << "this is not an SQLite database, it is long enough to tell";
  try {
    RunStore store(dir_);
    FAIL() << "opened a file that is not a database";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Io);
    EXPECT_NE(std::string(e.what()).find(dir_ + "/armop.db"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not a database"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace armop
