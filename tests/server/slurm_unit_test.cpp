// The Slurm executor's reading of scontrol and its mapping of Slurm's end states onto
// job states (the cluster itself is exercised in tests/slurm).
#include <gtest/gtest.h>

#include <filesystem>

#include "dem/server/slurm_executor.hpp"
#include "dem/server/store.hpp"
#include "test_support.hpp"

namespace dem::test {
namespace {

using server::map_slurm_state;
using server::parse_scontrol_job;

TEST(SlurmMapping, ParsesScontrolOneLiner) {
  const auto info = parse_scontrol_job(
      "JobId=7 JobName=dem-3 UserId=root(0) JobState=FAILED Reason=NonZeroExitCode Dependency=(null) "
      "ExitCode=1:0 RunTime=00:00:01 TimeLimit=00:10:00 NodeList=node12 BatchHost=node12");
  EXPECT_EQ(info.state, "FAILED");
  EXPECT_EQ(info.reason, "NonZeroExitCode");
  EXPECT_EQ(info.exit_code, "1:0");
  EXPECT_EQ(info.time_limit, "00:10:00");
  EXPECT_EQ(info.node_list, "node12");
  EXPECT_EQ(parse_scontrol_job("JobState=PENDING NodeList=(null)").node_list, "");
}

TEST(SlurmMapping, EveryOutcomeHasAStateAndASentence) {
  auto info = [](const std::string& state) {
    server::SlurmJobInfo i;
    i.state = state;
    i.exit_code = "2:0";
    i.node_list = "node3";
    i.time_limit = "01:00:00";
    return i;
  };
  for (const char* going : {"PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "REQUEUED"})
    EXPECT_FALSE(map_slurm_state("9", info(going)).done) << going;

  EXPECT_EQ(map_slurm_state("9", info("COMPLETED")).state, v1::JOB_STATE_SUCCEEDED);
  const auto failed = map_slurm_state("9", info("FAILED"));
  EXPECT_EQ(failed.state, v1::JOB_STATE_FAILED);
  EXPECT_EQ(failed.message, "Slurm job 9: demrun exited with status 2 on node3");
  const auto timeout = map_slurm_state("9", info("TIMEOUT"));
  EXPECT_EQ(timeout.state, v1::JOB_STATE_FAILED);
  EXPECT_EQ(timeout.message, "Slurm job 9 reached its time limit (01:00:00) on node3");
  const auto node = map_slurm_state("9", info("NODE_FAIL"));
  EXPECT_EQ(node.state, v1::JOB_STATE_FAILED);
  EXPECT_EQ(node.message, "Slurm job 9: node failure on node3");
  const auto cancelled = map_slurm_state("9", info("CANCELLED"));
  EXPECT_EQ(cancelled.state, v1::JOB_STATE_CANCELLED);
  EXPECT_NE(cancelled.message.find("cancelled on the cluster"), std::string::npos);
  EXPECT_NE(map_slurm_state("9", info("OUT_OF_MEMORY")).message.find("out of memory"), std::string::npos);
  EXPECT_NE(map_slurm_state("9", info("PREEMPTED")).message.find("preempted"), std::string::npos);
  const auto odd = map_slurm_state("9", info("SOMETHING_NEW"));
  EXPECT_TRUE(odd.done);
  EXPECT_EQ(odd.state, v1::JOB_STATE_FAILED);
  EXPECT_NE(odd.message.find("SOMETHING_NEW"), std::string::npos);
  EXPECT_EQ(map_slurm_state("9", info("")).state, v1::JOB_STATE_FAILED);
}

// A demd killed between storing a job's result and removing its cluster folder leaves the
// folder behind, and no later demd follows that job again. The next start removes the
// folders of finished (SUCCEEDED, CANCELLED) and deleted jobs, keeps a FAILED job's (its
// error message sends the user there) until the job is deleted, and touches nothing else.
TEST(SlurmWorkDir, StartUpRemovesFoldersOfFinishedJobsAndDeleteRemovesAFailedOne) {
  namespace fs = std::filesystem;
  TempDir dir;
  const std::string db = dir.file("jobs.db");
  const fs::path work = dir.file("work");
  int64_t succeeded = 0, failed = 0, cancelled = 0;
  {
    auto store = std::move(*server::Store::open(db));
    auto job = [](const std::string& hash) {
      server::NewJob j;
      j.spec.set_kind(v1::SHORT_FEEDER);
      j.resolved = j.spec;
      j.spec_hash = hash;
      j.code_version = "v";
      j.physics_version = "p";
      return j;
    };
    server::SubmitOptions opt{0, "alice", false, 100};
    const auto ids = store->submit(std::nullopt, {job("h1"), job("h2"), job("h3")}, opt);
    ASSERT_TRUE(ids.ok()) << ids.error().to_string();
    auto first = store->claim_next();
    ASSERT_TRUE(first.ok() && first->has_value());
    succeeded = (*first)->id;
    ASSERT_TRUE(*store->finish_succeeded(succeeded, (*first)->attempt, v1::JobResult{}));
    auto second = store->claim_next();
    ASSERT_TRUE(second.ok() && second->has_value());
    failed = (*second)->id;
    v1::JobError err;
    err.set_message("demrun exited with status 2");
    ASSERT_TRUE(*store->finish_failed(failed, (*second)->attempt, err));
    for (int64_t id : ids->job_ids)
      if (id != succeeded && id != failed) cancelled = id;
    ASSERT_TRUE(store->cancel(cancelled, "test").ok());
  }
  for (const int64_t id : {succeeded, failed, cancelled, int64_t{999}}) {
    fs::create_directories(work / ("job-" + std::to_string(id)));
    std::ofstream(work / ("job-" + std::to_string(id)) / "result-7.json") << "{}";
  }
  fs::create_directories(work / "job-notes");  // not a job folder
  fs::create_directories(work / "other");

  server::ServerConfig config;
  config.db_path = db;
  config.listen = "127.0.0.1:0";
  config.plaintext = true;
  config.no_auth = true;
  config.executor = "slurm";
  config.slurm.work_dir = work.string();
  config.slurm_max_jobs = 1;
  auto server = server::DemServer::start(config, std::make_unique<FakeExecutor>());
  ASSERT_TRUE(server.ok()) << server.error().to_string();
  auto folder = [&](int64_t id) { return fs::exists(work / ("job-" + std::to_string(id))); };
  EXPECT_FALSE(folder(succeeded));
  EXPECT_FALSE(folder(cancelled));
  EXPECT_FALSE(folder(999)) << "a folder whose job was deleted";
  EXPECT_TRUE(folder(failed)) << "a FAILED job's files stay for its logs";
  EXPECT_TRUE(fs::exists(work / "job-notes"));
  EXPECT_TRUE(fs::exists(work / "other"));

  auto stub = make_stub("127.0.0.1:" + std::to_string((*server)->port()));
  grpc::ClientContext ctx;
  v1::DeleteJobRequest req;
  req.set_id(failed);
  v1::DeleteJobResponse resp;
  ASSERT_TRUE(stub->DeleteJob(&ctx, req, &resp).ok());
  EXPECT_FALSE(folder(failed)) << "deleting the job removes its folder";
}

}  // namespace
}  // namespace dem::test
