// demd's Slurm executor against a real one-node Slurm on loopback: munged, slurmctld and
// slurmd started by deploy/slurm/local-cluster.sh in a fresh state directory with free
// ports, stopped afterwards. demd runs as a subprocess (--executor slurm) so that its
// flags, signals and restart are the real ones.
//
// Skipped, with the reason, when Slurm is not installed or the tests do not run as root.
#include <filesystem>
#include <thread>
#include <netinet/in.h>
#include <sqlite3.h>
#include <sys/socket.h>

#include <nlohmann/json.hpp>

#include "test_support.hpp"

#ifndef DEM_SLURM_CLUSTER_SCRIPT
#error "DEM_SLURM_CLUSTER_SCRIPT must name deploy/slurm/local-cluster.sh"
#endif

namespace dem::test {
namespace {

using std::chrono::seconds;

constexpr bool kRealDemrun = DEM_SLURM_REAL_DEMRUN != 0;

int free_port() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return 0;
  }
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

CommandRun sh(const std::string& cmd) { return run_command_merged(cmd); }

std::string slurm_state(const std::string& sid) {
  const auto r = sh("scontrol show job -o " + sid);
  static const std::regex re(R"(JobState=(\S+))");
  std::smatch m;
  if (std::regex_search(r.out, m, re)) return m[1];
  return "";
}

int64_t query_int(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  int64_t out = -1;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK && sqlite3_step(st) == SQLITE_ROW)
      out = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return out;
}

class SlurmTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!std::filesystem::exists("/usr/sbin/slurmctld") || !std::filesystem::exists("/usr/sbin/slurmd") ||
        sh("command -v sbatch").code != 0 || !std::filesystem::exists("/usr/sbin/munged")) {
      skip_ = "Slurm is not installed (apt-get install slurmctld slurmd slurm-client munge); .ci/run installs it";
      return;
    }
    if (geteuid() != 0) {
      skip_ = "the one-node Slurm of these tests must be started as root";
      return;
    }
    state_ = new TempDir();
    const std::string s = state_->file("slurm");
    const auto r = sh(std::string(DEM_SLURM_CLUSTER_SCRIPT) + " start " + s + " " + std::to_string(free_port()) +
                      " " + std::to_string(free_port()));
    started_ = true;
    if (r.code != 0) {
      fail_ = "could not start the one-node Slurm: " + r.out;
      return;
    }
    setenv("SLURM_CONF", (s + "/slurm.conf").c_str(), 1);
  }

  static void TearDownTestSuite() {
    if (started_) sh(std::string(DEM_SLURM_CLUSTER_SCRIPT) + " stop " + state_->file("slurm"));
    delete state_;
    state_ = nullptr;
  }

  void SetUp() override {
    if (!skip_.empty()) GTEST_SKIP() << skip_;
    ASSERT_TRUE(fail_.empty()) << fail_;
    runner_ = DEMRUN_PATH;
    if (kRealDemrun) {
      // The real demrun, except for a job tagged to fail: demd's failure path must be
      // seen with a runner that exits non-zero with a message, whatever the physics does.
      runner_ = dir_.file("demrun-wrapper.sh");
      std::ofstream w(runner_);
      w << "#!/bin/sh\n"
        << "if grep -q 'slurm-test-fail' \"$3\"; then echo 'forced failure for the Slurm test' >&2; exit 3; fi\n"
        << "exec '" << DEMRUN_PATH << "' \"$@\"\n";
      w.close();
      std::filesystem::permissions(runner_, std::filesystem::perms::owner_all);
    }
  }

  std::vector<std::string> demd_args() const {
    return {"--db", dir_.file("jobs.db"), "--listen", "127.0.0.1:0", "--insecure", "--executor", "slurm",
            "--demrun", runner_, "--slurm-work-dir", dir_.file("work"), "--slurm-poll-interval", "0.2",
            "--progress-interval", "0.1"};
  }

  std::unique_ptr<DemdProcess> start_demd(size_t skip_lines = 0) {
    auto d = std::make_unique<DemdProcess>(DEMD_PATH, demd_args(), log());
    port_ = d->wait_for_port(std::chrono::milliseconds(15000), skip_lines);
    EXPECT_NE(port_, 0) << read_all(log());
    stub_ = make_stub("127.0.0.1:" + std::to_string(port_));
    return d;
  }

  std::string log() const { return dir_.file("demd.log"); }

  // A short job: seconds with either runner.
  static v1::JobSpec quick_job(double rps = 0.8) {
    v1::JobSpec s;
    s.set_kind(v1::SHORT_FEEDER);
    s.set_preset("test");
    s.mutable_params()->set_rps(rps);
    if (!kRealDemrun) s.mutable_params()->set_sim_time(0.3);
    return s;
  }
  // A job that runs far longer than the test waits.
  static v1::JobSpec long_job() {
    v1::JobSpec s;
    s.set_kind(v1::SHORT_FEEDER);
    if (kRealDemrun) {
      s.set_preset("quick");
    } else {
      s.set_preset("test");
      s.mutable_params()->set_sim_time(300);
    }
    return s;
  }
  // A job that runs a few seconds, for restarts while it is on the cluster.
  static v1::JobSpec medium_job(uint64_t seed) {
    v1::JobSpec s = quick_job();
    s.set_seed(seed);
    if (!kRealDemrun) s.mutable_params()->set_sim_time(5);
    return s;
  }
  static v1::JobSpec failing_job() {
    v1::JobSpec s = quick_job();
    if (kRealDemrun)
      s.set_tag("slurm-test-fail");
    else
      s.mutable_params()->set_restitution(1.0);  // test_demrun: "the run became unstable"
    return s;
  }

  int64_t submit(const v1::JobSpec& s, int priority = 0) {
    grpc::ClientContext ctx;
    v1::SubmitJobRequest req;
    *req.mutable_spec() = s;
    req.set_priority(priority);
    req.set_rerun(true);
    v1::SubmitJobResponse resp;
    const auto st = stub_->SubmitJob(&ctx, req, &resp);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return resp.job().id();
  }

  v1::Job wait_for(int64_t id, const std::function<bool(const v1::Job&)>& pred, seconds timeout) {
    v1::Job job;
    wait_until(
        [&] {
          job = get_job(*stub_, id);
          return pred(job);
        },
        timeout);
    return job;
  }
  static bool on_cluster_running(const v1::Job& j) {
    return j.state() == v1::JOB_STATE_RUNNING && !j.cluster_job_id().empty() &&
           j.progress().phase().find("slurm RUNNING") != std::string::npos;
  }
  static bool terminal(const v1::Job& j) { return server::is_terminal(j.state()); }

  static std::string skip_, fail_;
  static TempDir* state_;
  static bool started_;
  TempDir dir_;
  std::string runner_;
  int port_ = 0;
  std::unique_ptr<v1::DemService::Stub> stub_;
};

std::string SlurmTest::skip_;
std::string SlurmTest::fail_;
TempDir* SlurmTest::state_ = nullptr;
bool SlurmTest::started_ = false;

TEST_F(SlurmTest, SweepCancelAndFailureEndToEnd) {
  auto demd = start_demd();
  ASSERT_NE(port_, 0);
  EXPECT_NE(read_all(log()).find("jobs run through slurm"), std::string::npos) << read_all(log());

  // Cancel through demd: scancel, and the job is CANCELLED on both sides.
  const int64_t cancel_id = submit(long_job(), 10);
  auto job = wait_for(cancel_id, on_cluster_running, seconds(60));
  ASSERT_TRUE(on_cluster_running(job)) << job.DebugString() << read_all(log());
  const std::string cancel_sid = job.cluster_job_id();
  {
    grpc::ClientContext ctx;
    v1::CancelJobRequest req;
    req.set_id(cancel_id);
    v1::Job out;
    ASSERT_TRUE(stub_->CancelJob(&ctx, req, &out).ok());
  }
  job = wait_for(cancel_id, terminal, seconds(30));
  EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED) << job.DebugString();
  EXPECT_NE(job.error().message().find("scancel " + cancel_sid), std::string::npos) << job.error().message();
  EXPECT_EQ(slurm_state(cancel_sid), "CANCELLED");

  // Cancelled on the cluster behind demd's back: CANCELLED, saying so.
  const int64_t external_id = submit(long_job(), 10);
  job = wait_for(external_id, on_cluster_running, seconds(60));
  ASSERT_TRUE(on_cluster_running(job)) << job.DebugString();
  ASSERT_EQ(sh("scancel " + job.cluster_job_id()).code, 0);
  job = wait_for(external_id, terminal, seconds(30));
  EXPECT_EQ(job.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_NE(job.error().message().find("cancelled on the cluster"), std::string::npos) << job.error().message();

  // A failing job: demrun exits non-zero, its message reaches the job.
  const int64_t fail_id = submit(failing_job());

  // The sweep, as a user runs it: demctl sweep --wait prints the results when all are done.
  const std::string cmd = std::string("DEM_SERVER=127.0.0.1:") + std::to_string(port_) + " " + DEMCTL_PATH +
                          " sweep short_feeder --preset test --rerun --vary rps=0.4,0.6,0.8 --format json" +
                          (kRealDemrun ? "" : " --set sim_time=0.3") + " --wait";
  const auto sweep = sh(cmd);
  ASSERT_EQ(sweep.code, 0) << sweep.out << read_all(log());
  const auto json_start = sweep.out.find("{\n");
  ASSERT_NE(json_start, std::string::npos) << sweep.out;
  const auto results = nlohmann::json::parse(sweep.out.substr(json_start), nullptr, false);
  ASSERT_TRUE(results.is_object()) << sweep.out;
  ASSERT_EQ(results["entries"].size(), 3u) << sweep.out;
  std::set<std::string> sids;
  for (const auto& e : results["entries"]) {
    EXPECT_EQ(e["state"], "SUCCEEDED") << e.dump();
    ASSERT_TRUE(e["scalars"].contains("feed_rate_g_s")) << e.dump();
    const double rps = std::stod(e["sweep_point"]["rps"].get<std::string>());
    const double feed = e["scalars"]["feed_rate_g_s"]["value"].get<double>();
    if (!kRealDemrun) {
      EXPECT_NEAR(feed, FakeExecutor::expected_alpha(0) * rps, 1e-9);
    }
    const auto j = get_job(*stub_, e["job_id"].get<int64_t>());
    EXPECT_FALSE(j.cluster_job_id().empty());
    EXPECT_EQ(slurm_state(j.cluster_job_id()), "COMPLETED");
    sids.insert(j.cluster_job_id());
  }
  EXPECT_EQ(sids.size(), 3u) << "one Slurm job per job";

  job = wait_for(fail_id, terminal, seconds(60));
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_NE(job.error().message().find("demrun exited with status"), std::string::npos) << job.error().message();
  EXPECT_NE(job.error().message().find(kRealDemrun ? "forced failure" : "unstable"), std::string::npos)
      << job.error().message();
  EXPECT_EQ(slurm_state(job.cluster_job_id()), "FAILED");

  demd->signal(SIGTERM);
  EXPECT_EQ(demd->wait_exit(std::chrono::milliseconds(15000)), 0);
}

TEST_F(SlurmTest, RestartOfDemdFollowsJobsStillOnTheCluster) {
  auto demd = start_demd();
  ASSERT_NE(port_, 0);
  const int64_t a = submit(medium_job(1)), b = submit(medium_job(2));
  auto ja = wait_for(a, on_cluster_running, seconds(60));
  auto jb = wait_for(b, [](const v1::Job& j) { return !j.cluster_job_id().empty(); }, seconds(60));
  ASSERT_TRUE(on_cluster_running(ja)) << ja.DebugString() << read_all(log());
  ASSERT_FALSE(jb.cluster_job_id().empty());

  // SIGTERM: demd stops following but leaves the Slurm jobs alone.
  demd->signal(SIGTERM);
  ASSERT_EQ(demd->wait_exit(std::chrono::milliseconds(15000)), 0) << read_all(log());
  EXPECT_NE(read_all(log()).find("left running on the cluster"), std::string::npos) << read_all(log());
  const std::string sa = slurm_state(ja.cluster_job_id());
  EXPECT_TRUE(sa == "RUNNING" || sa == "COMPLETING" || sa == "COMPLETED") << sa;

  // And a kill -9 of the next demd with a third job on the cluster.
  size_t lines = count_lines(log());
  demd = start_demd(lines);
  ASSERT_NE(port_, 0);
  const int64_t c = submit(medium_job(3));
  auto jc = wait_for(c, [](const v1::Job& j) { return !j.cluster_job_id().empty(); }, seconds(60));
  ASSERT_FALSE(jc.cluster_job_id().empty());
  demd->kill9();

  lines = count_lines(log());
  demd = start_demd(lines);
  ASSERT_NE(port_, 0);
  for (const auto& [id, sid] : {std::pair{a, ja.cluster_job_id()}, {b, jb.cluster_job_id()}, {c, jc.cluster_job_id()}}) {
    const auto j = wait_for(id, terminal, seconds(90));
    EXPECT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.DebugString() << read_all(log());
    EXPECT_EQ(j.cluster_job_id(), sid) << "followed the same Slurm job, not a new one";
    EXPECT_GE(j.attempts(), 2);
    // The job's folder (its result file) went only once the result was stored: a demd
    // killed between reading the result and storing it collects it again on restart.
    // (It goes just after the state is stored, so allow the worker a moment.)
    const std::string folder = dir_.file("work/job-" + std::to_string(id));
    for (int k = 0; k < 100 && std::filesystem::exists(folder); ++k) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    EXPECT_FALSE(std::filesystem::exists(folder));
    // Exactly one sbatch per job over all restarts.
    EXPECT_EQ(query_int(dir_.file("jobs.db"), "SELECT count(*) FROM job_events WHERE job_id = " + std::to_string(id) +
                                                  " AND message LIKE 'on the cluster as Slurm job%'"),
              1);
  }
  EXPECT_NE(read_all(log()).find("following Slurm job"), std::string::npos);
  demd->signal(SIGTERM);
  EXPECT_EQ(demd->wait_exit(std::chrono::milliseconds(15000)), 0);
}

}  // namespace
}  // namespace dem::test
