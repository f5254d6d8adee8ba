// The real binary's lifecycle (demd_fake = demd with the fake executor): kill -9 in the
// middle of a sweep and start again, SIGTERM with a job running.
#include <sqlite3.h>

#include "test_support.hpp"

#ifndef DEMD_FAKE_PATH
#error "DEMD_FAKE_PATH must name the demd_fake binary"
#endif

namespace dem::test {
namespace {

using std::chrono::seconds;

std::vector<std::string> demd_args(const TempDir& dir) {
  return {"--db", dir.file("jobs.db"), "--listen", "127.0.0.1:0", "--workers", "2", "--progress-interval", "0.05", "--insecure"};
}

// Rows of one integer column.
std::vector<int64_t> query_ints(const std::string& db_path, const char* sql) {
  sqlite3* db = nullptr;
  std::vector<int64_t> out;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) return out;
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(db, sql, -1, &st, nullptr) == SQLITE_OK) {
    while (sqlite3_step(st) == SQLITE_ROW) out.push_back(sqlite3_column_int64(st, 0));
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return out;
}

TEST(Restart, KillNineMidSweepThenEveryJobEndsExactlyOnce) {
  TempDir dir;
  const std::string log = dir.file("demd.log");
  // Fake jobs of 0.6 simulated s at 2 wall s each: 1.2 s per job, so a job seen part-way
  // (below) is still running when the kill lands, however late a loaded machine polls.
  std::vector<std::string> args = demd_args(dir);
  args.insert(args.end(), {"--fake-wall-per-sim-second", "2"});
  auto first = std::make_unique<DemdProcess>(DEMD_FAKE_PATH, args, log);
  const int port = first->wait_for_port(std::chrono::milliseconds(10000));
  ASSERT_NE(port, 0) << read_all(log);
  auto stub = make_stub("127.0.0.1:" + std::to_string(port));

  grpc::ClientContext ctx;
  v1::SubmitSweepRequest req;
  *req.mutable_base() = spec(v1::SHORT_FEEDER, 0.6);
  auto* a = req.add_axes();
  a->set_param("rps");
  for (const char* v : {"0.3", "0.4", "0.5", "0.6", "0.7", "0.8"}) a->add_values(v);
  req.set_replicates(1);
  v1::SubmitSweepResponse resp;
  ASSERT_TRUE(stub->SubmitSweep(&ctx, req, &resp).ok());
  const int64_t sid = resp.sweep().id();

  // Kill once some jobs have finished and others are part-way. The part-way job must be
  // early in its run (fraction 0.2-0.6): one seen at 0.95 could finish before the kill,
  // and with it the checkpoint the restart is meant to resume from.
  ASSERT_TRUE(wait_until(
      [&] {
        const auto s = get_sweep(*stub, sid);
        const auto counts = s.state_counts();
        return counts.count("SUCCEEDED") > 0 && counts.count("RUNNING") > 0 && counts.count("QUEUED") > 0;
      },
      seconds(10)));
  ASSERT_TRUE(wait_until(
      [&] {
        v1::ListJobsRequest lr;
        lr.set_sweep_id(sid);
        lr.set_state(v1::JOB_STATE_RUNNING);
        grpc::ClientContext c;
        v1::ListJobsResponse out;
        if (!stub->ListJobs(&c, lr, &out).ok()) return false;
        for (const auto& j : out.jobs())
          if (j.progress().fraction() > 0.2 && j.progress().fraction() < 0.6) return true;
        return false;
      },
      seconds(5)));
  first->kill9();
  const size_t lines_before = count_lines(log);

  auto second = std::make_unique<DemdProcess>(DEMD_FAKE_PATH, args, log);
  const int port2 = second->wait_for_port(std::chrono::milliseconds(10000), lines_before);
  ASSERT_NE(port2, 0) << read_all(log);
  auto stub2 = make_stub("127.0.0.1:" + std::to_string(port2));
  ASSERT_TRUE(wait_until([&] { return get_sweep(*stub2, sid).done(); }, seconds(20))) << read_all(log);
  const auto sweep = get_sweep(*stub2, sid);
  EXPECT_EQ(sweep.state_counts().at("SUCCEEDED"), 6);

  second->signal(SIGTERM);
  EXPECT_EQ(second->wait_exit(std::chrono::milliseconds(10000)), 0);

  const std::string db = dir.file("jobs.db");
  // One terminal event per job, one result row per scalar (2 per fake feeder job).
  const auto terminal = query_ints(db,
                                   "SELECT count(*) FROM job_events WHERE state IN ('SUCCEEDED','FAILED','CANCELLED') "
                                   "GROUP BY job_id ORDER BY job_id");
  ASSERT_EQ(terminal.size(), 6u);
  for (int64_t n : terminal) EXPECT_EQ(n, 1);
  const auto results = query_ints(db, "SELECT count(*) FROM results GROUP BY job_id ORDER BY job_id");
  ASSERT_EQ(results.size(), 6u);
  for (int64_t n : results) EXPECT_EQ(n, 2);
  const auto provenance = query_ints(db, "SELECT count(*) FROM provenance");
  EXPECT_EQ(provenance.at(0), 6);
  // At least one job was interrupted and requeued, and the log says how it went on.
  const auto restarted = query_ints(db, "SELECT count(*) FROM jobs WHERE attempts > 1");
  EXPECT_GE(restarted.at(0), 1);
  const std::string text = read_all(log);
  EXPECT_NE(text.find("when the server stopped; will resume from checkpoint"), std::string::npos) << text;
  EXPECT_NE(text.find("resuming from checkpoint"), std::string::npos) << text;
}

// Fault injection: kill -9 at 20 random moments while a sweep runs and datasets are
// imported, then one clean start. Every job ends exactly once with its whole result, and
// every import is there whole or not at all.
TEST(Restart, TwentyKillsAtRandomMomentsLoseNothingAndHalfStoreNothing) {
  TempDir dir;
  const std::string log = dir.file("demd.log");
  std::vector<std::string> args = demd_args(dir);
  args.insert(args.end(), {"--fake-wall-per-sim-second", "1", "--checkpoint-interval", "0.1"});
  constexpr int kJobs = 12;
  constexpr int kKills = 20;
  constexpr int kRows = 3000;
  std::string csv = "moisture_pct,observable,value\n";
  for (int i = 0; i < kRows; ++i) csv += std::to_string(i % 20) + ",repose_angle_deg,35\n";

  std::mt19937 rng(20261220);  // fixed: the same kill moments on every run
  std::uniform_int_distribution<int> delay_ms(30, 450);
  int64_t sid = 0;
  for (int k = 0; k <= kKills; ++k) {
    const size_t lines_before = count_lines(log);
    DemdProcess demd(DEMD_FAKE_PATH, args, log);
    const int port = demd.wait_for_port(std::chrono::milliseconds(10000), lines_before);
    ASSERT_NE(port, 0) << read_all(log);
    auto stub = make_stub("127.0.0.1:" + std::to_string(port));
    if (k == 0) {
      grpc::ClientContext ctx;
      v1::SubmitSweepRequest req;
      *req.mutable_base() = spec(v1::SHORT_FEEDER, 0.4);
      auto* a = req.add_axes();
      a->set_param("rps");
      for (int i = 0; i < kJobs; ++i) a->add_values(std::to_string(0.2 + 0.05 * i));
      v1::SubmitSweepResponse resp;
      ASSERT_TRUE(stub->SubmitSweep(&ctx, req, &resp).ok());
      sid = resp.sweep().id();
    }
    if (k == kKills) {  // the clean run: everything finishes
      ASSERT_TRUE(wait_until([&] { return get_sweep(*stub, sid).done(); }, seconds(60))) << read_all(log);
      demd.signal(SIGTERM);
      EXPECT_EQ(demd.wait_exit(std::chrono::milliseconds(10000)), 0);
      break;
    }
    // An import in flight when the kill lands (or just before, or just after).
    std::thread import([&stub, &csv, k] {
      grpc::ClientContext ctx;
      v1::ImportDatasetRequest req;
      req.set_name("kill-" + std::to_string(k));
      req.set_csv(csv);
      v1::Dataset d;
      (void)stub->ImportDataset(&ctx, req, &d);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
    demd.kill9();
    import.join();
  }

  const std::string db = dir.file("jobs.db");
  const auto terminal = query_ints(db,
                                   "SELECT count(*) FROM job_events WHERE state IN ('SUCCEEDED','FAILED','CANCELLED') "
                                   "GROUP BY job_id ORDER BY job_id");
  ASSERT_EQ(terminal.size(), size_t(kJobs));
  for (int64_t n : terminal) EXPECT_EQ(n, 1);
  EXPECT_EQ(query_ints(db, "SELECT count(*) FROM jobs WHERE state = 'SUCCEEDED'").at(0), kJobs);
  const auto results = query_ints(db, "SELECT count(*) FROM results GROUP BY job_id ORDER BY job_id");
  ASSERT_EQ(results.size(), size_t(kJobs));
  for (int64_t n : results) EXPECT_EQ(n, 2);
  EXPECT_EQ(query_ints(db, "SELECT count(*) FROM provenance").at(0), kJobs);
  const auto rows = query_ints(db,
                               "SELECT (SELECT count(*) FROM measurements m WHERE m.dataset_id = d.id) "
                               "FROM datasets d");
  for (int64_t n : rows) EXPECT_EQ(n, kRows) << "a dataset was stored in part";
  EXPECT_GE(query_ints(db, "SELECT count(*) FROM jobs WHERE attempts > 1").at(0), 1);
}

TEST(Restart, SigtermCheckpointsRunningJobsAndExitsCleanly) {
  TempDir dir;
  const std::string log = dir.file("demd.log");
  DemdProcess demd(DEMD_FAKE_PATH, demd_args(dir), log);
  const int port = demd.wait_for_port(std::chrono::milliseconds(10000));
  ASSERT_NE(port, 0) << read_all(log);
  auto stub = make_stub("127.0.0.1:" + std::to_string(port));
  grpc::ClientContext ctx;
  v1::SubmitJobRequest req;
  *req.mutable_spec() = spec(v1::REPOSE, 30);
  v1::SubmitJobResponse resp;
  ASSERT_TRUE(stub->SubmitJob(&ctx, req, &resp).ok());
  const int64_t id = resp.job().id();
  ASSERT_TRUE(wait_until([&] { return get_job(*stub, id).progress().fraction() > 0; }, seconds(5)));
  demd.signal(SIGTERM);
  EXPECT_EQ(demd.wait_exit(std::chrono::milliseconds(10000)), 0);
  const auto queued = query_ints(dir.file("jobs.db"), "SELECT count(*) FROM jobs WHERE state = 'QUEUED'");
  EXPECT_EQ(queued.at(0), 1);
  EXPECT_TRUE(std::filesystem::exists(dir.file("jobs.db.checkpoints/job-" + std::to_string(id) + ".ckpt")));
  const std::string text = read_all(log);
  EXPECT_NE(text.find("requeued for shutdown"), std::string::npos) << text;
  EXPECT_NE(text.find("stopped"), std::string::npos) << text;
}

}  // namespace
}  // namespace dem::test
