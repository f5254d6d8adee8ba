// The RPC surface over loopback with a FakeExecutor: queue semantics, watch, cancel,
// results, alpha, bad requests, shutdown with checkpoints.
#include <grpcpp/generic/generic_stub.h>

#include <cmath>

#include "test_support.hpp"

namespace dem::test {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;

class ServiceTest : public ::testing::Test {
 protected:
  void start(server::ServerConfig config = {}, double wall_per_sim_second = 1.0) {
    config.db_path = dir_.file("jobs.db");
    config.listen = "127.0.0.1:0";
    config.progress_interval_s = 0.05;
    config.plaintext = config.no_auth = true;  // explicitly insecure: these tests are about the queue
    config_ = config;
    auto exec = std::make_unique<FakeExecutor>(wall_per_sim_second);
    exec_ = exec.get();
    auto srv = server::DemServer::start(config, std::move(exec));
    ASSERT_TRUE(srv.ok()) << srv.error().to_string();
    server_ = std::move(*srv);
    addr_ = "127.0.0.1:" + std::to_string(server_->port());
    stub_ = make_stub(addr_);
  }

  grpc::Status submit(const v1::JobSpec& s, v1::SubmitJobResponse* out, int priority = 0, bool rerun = false) {
    grpc::ClientContext ctx;
    v1::SubmitJobRequest req;
    *req.mutable_spec() = s;
    req.set_priority(priority);
    req.set_rerun(rerun);
    req.set_owner("tester");
    return stub_->SubmitJob(&ctx, req, out);
  }

  int64_t submit_ok(const v1::JobSpec& s, int priority = 0) {
    v1::SubmitJobResponse resp;
    auto st = submit(s, &resp, priority);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return resp.job().id();
  }

  v1::Job wait_terminal(int64_t id, milliseconds timeout = milliseconds(10000)) {
    v1::Job job;
    wait_until(
        [&] {
          job = get_job(*stub_, id);
          return server::is_terminal(job.state());
        },
        timeout);
    return job;
  }

  TempDir dir_;
  server::ServerConfig config_;
  FakeExecutor* exec_ = nullptr;
  std::unique_ptr<server::DemServer> server_;
  std::string addr_;
  std::unique_ptr<v1::DemService::Stub> stub_;
};

TEST_F(ServiceTest, SubmitWatchAndResults) {
  start();
  const int64_t id = submit_ok(spec(v1::REPOSE, 0.3));
  grpc::ClientContext ctx;
  v1::WatchJobRequest wr;
  wr.set_id(id);
  auto reader = stub_->WatchJob(&ctx, wr);
  v1::JobEvent ev;
  std::vector<v1::JobEvent> events;
  while (reader->Read(&ev)) events.push_back(ev);
  ASSERT_TRUE(reader->Finish().ok());
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back().job().state(), v1::JOB_STATE_SUCCEEDED);
  bool saw_progress = false;
  for (const auto& e : events)
    if (e.job().state() == v1::JOB_STATE_RUNNING && e.job().progress().fraction() > 0) saw_progress = true;
  EXPECT_TRUE(saw_progress);

  grpc::ClientContext rctx;
  v1::GetResultsRequest rr;
  rr.set_job_id(id);
  v1::GetResultsResponse res;
  ASSERT_TRUE(stub_->GetResults(&rctx, rr, &res).ok());
  ASSERT_EQ(res.entries_size(), 1);
  const auto& r = res.entries(0).result();
  ASSERT_GE(r.scalars_size(), 2);
  EXPECT_EQ(r.scalars(0).name(), "repose_angle_deg");
  EXPECT_EQ(r.provenance().code_version(), "fake-1");
  const auto job = get_job(*stub_, id);
  EXPECT_EQ(job.owner(), "tester");
  EXPECT_EQ(job.attempts(), 1);
  EXPECT_EQ(job.resolved_spec().params().max_particles(), 1000);
}

TEST_F(ServiceTest, WatchUnknownJobIsNotFound) {
  start();
  grpc::ClientContext ctx;
  v1::WatchJobRequest wr;
  wr.set_id(4242);
  auto reader = stub_->WatchJob(&ctx, wr);
  v1::JobEvent ev;
  EXPECT_FALSE(reader->Read(&ev));
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceTest, HigherPriorityRunsFirst) {
  server::ServerConfig c;
  c.workers = 1;
  start(c);
  const int64_t blocker = submit_ok(spec(v1::REPOSE, 0.3));
  ASSERT_TRUE(wait_until([&] { return get_job(*stub_, blocker).state() == v1::JOB_STATE_RUNNING; }, seconds(5)));
  const int64_t low = submit_ok(spec(v1::REPOSE, 0.05), 0);
  auto s = spec(v1::REPOSE, 0.05);
  s.set_seed(9);
  const int64_t high = submit_ok(s, 10);
  const auto jl = wait_terminal(low);
  const auto jh = wait_terminal(high);
  ASSERT_EQ(jl.state(), v1::JOB_STATE_SUCCEEDED);
  ASSERT_EQ(jh.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_LT(jh.started_unix_ms(), jl.started_unix_ms());
}

TEST_F(ServiceTest, CancelQueuedAndRunning) {
  server::ServerConfig c;
  c.workers = 1;
  start(c);
  const int64_t running = submit_ok(spec(v1::REPOSE, 30));
  auto s = spec(v1::REPOSE, 30);
  s.set_seed(2);
  const int64_t queued = submit_ok(s);
  ASSERT_TRUE(wait_until([&] { return get_job(*stub_, running).state() == v1::JOB_STATE_RUNNING; }, seconds(5)));
  for (int64_t id : {queued, running}) {
    grpc::ClientContext ctx;
    v1::CancelJobRequest req;
    req.set_id(id);
    v1::Job job;
    ASSERT_TRUE(stub_->CancelJob(&ctx, req, &job).ok());
  }
  EXPECT_EQ(get_job(*stub_, queued).state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(wait_terminal(running, milliseconds(3000)).state(), v1::JOB_STATE_CANCELLED);
  grpc::ClientContext ctx;
  v1::CancelJobRequest req;
  req.set_id(777);
  v1::Job job;
  EXPECT_EQ(stub_->CancelJob(&ctx, req, &job).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceTest, FullQueueIsResourceExhausted) {
  server::ServerConfig c;
  c.workers = 1;
  c.max_queued = 2;
  start(c);
  const int64_t first = submit_ok(spec(v1::REPOSE, 30));
  ASSERT_TRUE(wait_until([&] { return get_job(*stub_, first).state() == v1::JOB_STATE_RUNNING; }, seconds(5)));
  for (uint64_t seed : {2, 3}) {
    auto s = spec(v1::REPOSE, 30);
    s.set_seed(seed);
    submit_ok(s);
  }
  auto s = spec(v1::REPOSE, 30);
  s.set_seed(4);
  v1::SubmitJobResponse resp;
  const auto st = submit(s, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(st.error_message().rfind("queue:", 0), 0u) << st.error_message();
}

TEST_F(ServiceTest, BadRequestsNameTheField) {
  server::ServerConfig c;
  c.max_particles = 5000;
  c.max_sweep_jobs = 10;
  start(c);
  auto expect = [&](const grpc::Status& st, grpc::StatusCode code, const std::string& field) {
    EXPECT_EQ(st.error_code(), code) << st.error_message();
    EXPECT_EQ(st.error_message().rfind(field + ":", 0), 0u) << st.error_message();
  };
  v1::SubmitJobResponse resp;
  auto bad_kind = spec(v1::REPOSE, 0.1);
  bad_kind.set_kind(static_cast<v1::JobKind>(42));
  expect(submit(bad_kind, &resp), grpc::StatusCode::INVALID_ARGUMENT, "spec.kind");
  auto no_kind = spec(v1::JOB_KIND_UNSPECIFIED, 0.1);
  expect(submit(no_kind, &resp), grpc::StatusCode::INVALID_ARGUMENT, "spec.kind");
  auto fast = spec(v1::SHORT_FEEDER, 0.1);
  fast.mutable_params()->set_rps(50);
  expect(submit(fast, &resp), grpc::StatusCode::INVALID_ARGUMENT, "params.rps");
  auto big = spec(v1::REPOSE, 0.1);
  big.mutable_params()->set_max_particles(1000000);
  expect(submit(big, &resp), grpc::StatusCode::INVALID_ARGUMENT, "params.max_particles");
  // A feeder of fine particles: 0.64 of the barrel annulus and hopper volume over the
  // sphere volume is ~1e9 particles at d = 0.1 mm, far over the limit.
  auto fine = spec(v1::SHORT_FEEDER, 0.1);
  auto* fp = fine.mutable_params();
  fp->set_particle_diameter(1e-4);
  fp->set_barrel_diameter(0.045);
  fp->set_shaft_diameter(0.018);
  fp->set_feeder_length(0.215);
  fp->set_hopper_length(0.06);
  fp->set_hopper_width(0.045);
  fp->set_hopper_height(0.03);
  expect(submit(fine, &resp), grpc::StatusCode::INVALID_ARGUMENT, "params.particle_diameter");
  auto preset = spec(v1::REPOSE, 0.1);
  preset.set_preset("huge");
  expect(submit(preset, &resp), grpc::StatusCode::INVALID_ARGUMENT, "preset");
  expect(submit(spec(v1::REPOSE, 0.1), &resp, 1000), grpc::StatusCode::INVALID_ARGUMENT, "priority");

  auto sweep = [&](const std::vector<std::pair<std::string, std::vector<std::string>>>& axes) {
    grpc::ClientContext ctx;
    v1::SubmitSweepRequest req;
    *req.mutable_base() = spec(v1::SHORT_FEEDER, 0.1);
    for (const auto& [name, values] : axes) {
      auto* a = req.add_axes();
      a->set_param(name);
      for (const auto& v : values) a->add_values(v);
    }
    v1::SubmitSweepResponse out;
    return stub_->SubmitSweep(&ctx, req, &out);
  };
  expect(sweep({}), grpc::StatusCode::INVALID_ARGUMENT, "axes");
  expect(sweep({{"rps", {"1", "2", "3", "4"}}, {"pitch", {"0.02", "0.03", "0.04"}}}),
         grpc::StatusCode::INVALID_ARGUMENT, "axes");
  expect(sweep({{"speed", {"1"}}}), grpc::StatusCode::INVALID_ARGUMENT, "axes[0].param");
  expect(sweep({{"rps", {"0.4", "fast"}}}), grpc::StatusCode::INVALID_ARGUMENT, "axes[0].values[1]");
  // Valid text but out of range at one point: resolve's field, and the point is named.
  auto st = sweep({{"rps", {"0.4", "9"}}});
  expect(st, grpc::StatusCode::INVALID_ARGUMENT, "params.rps");
  EXPECT_NE(st.error_message().find("rps=9"), std::string::npos);

  grpc::ClientContext ctx;
  v1::GetJobRequest gr;
  gr.set_id(99999);
  v1::Job job;
  EXPECT_EQ(stub_->GetJob(&ctx, gr, &job).error_code(), grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext lctx;
  v1::ListJobsRequest lr;
  lr.set_page_size(5000);
  v1::ListJobsResponse lresp;
  expect(stub_->ListJobs(&lctx, lr, &lresp), grpc::StatusCode::INVALID_ARGUMENT, "page_size");
  // Nothing was queued by any of these.
  grpc::ClientContext l2;
  v1::ListJobsRequest all;
  ASSERT_TRUE(stub_->ListJobs(&l2, all, &lresp).ok());
  EXPECT_EQ(lresp.jobs_size(), 0);
}

TEST_F(ServiceTest, DatasetsAreImportedWholeOrNotAtAll) {
  start();
  auto import = [&](const std::string& name, const std::string& csv, v1::Dataset* out) {
    grpc::ClientContext ctx;
    v1::ImportDatasetRequest req;
    req.set_name(name);
    req.set_csv(csv);
    req.set_owner("tester");
    return stub_->ImportDataset(&ctx, req, out);
  };
  auto count = [&] {
    grpc::ClientContext ctx;
    v1::ListDatasetsResponse resp;
    EXPECT_TRUE(stub_->ListDatasets(&ctx, v1::ListDatasetsRequest{}, &resp).ok());
    return resp.datasets_size();
  };
  const std::string good =
      "moisture_pct,observable,value,uncertainty,feeder,rps,source,note\n"
      "8,repose_angle_deg,41,1.5,,,lab,\n"
      "8,feed_rate_g_s,6.1,0.2,short,0.6,lab,\"load cell, 5 s windows\"\n"
      "12,porosity,0.55,,,,lab,\n";
  v1::Dataset ds;
  const auto ok = import("lab-2026.v1", good, &ds);
  ASSERT_TRUE(ok.ok()) << ok.error_message();
  EXPECT_EQ(ds.measurement_count(), 3);
  EXPECT_EQ(ds.owner(), "tester");
  EXPECT_EQ(ds.sha256().size(), 64u);

  // Bad rows refuse the whole file, naming row and column; nothing is stored.
  const std::string bad_row = good + "16,porosity,1.4,,,,lab,\n";
  auto st = import("other", bad_row, &ds);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("row 5, column value"), std::string::npos) << st.error_message();
  st = import("other", good + "16,stickiness,3,,,,lab,\n", &ds);
  EXPECT_NE(st.error_message().find("column observable"), std::string::npos) << st.error_message();
  st = import("other", "moisture_pct,value\n8,41\n", &ds);
  EXPECT_NE(st.error_message().find("observable"), std::string::npos) << st.error_message();
  st = import("other", good + "16,porosity,about half,,,,lab,\n", &ds);
  EXPECT_NE(st.error_message().find("column value"), std::string::npos) << st.error_message();
  EXPECT_EQ(count(), 1);

  EXPECT_EQ(import("lab-2026.v1", good, &ds).error_code(), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_EQ(import("", good, &ds).error_message().rfind("name:", 0), 0u);
  EXPECT_EQ(import("a/b", good, &ds).error_message().rfind("name:", 0), 0u);
  EXPECT_EQ(import("big", std::string(3u << 20, 'x'), &ds).error_message().rfind("csv:", 0), 0u);
  EXPECT_EQ(count(), 1);

  // Read back by name: every column survives, the missing uncertainty is flagged assumed.
  grpc::ClientContext gctx;
  v1::GetDatasetRequest greq;
  greq.set_name("lab-2026.v1");
  v1::Dataset back;
  ASSERT_TRUE(stub_->GetDataset(&gctx, greq, &back).ok());
  ASSERT_EQ(back.measurements_size(), 3);
  EXPECT_EQ(back.measurements(1).feeder(), "short");
  EXPECT_DOUBLE_EQ(back.measurements(1).rps(), 0.6);
  EXPECT_EQ(back.measurements(1).note(), "load cell, 5 s windows");
  EXPECT_EQ(back.measurements(1).line(), 3);
  EXPECT_TRUE(back.measurements(2).uncertainty_assumed());
  EXPECT_FALSE(back.measurements(0).uncertainty_assumed());
  grpc::ClientContext nctx;
  greq.set_name("nope");
  EXPECT_EQ(stub_->GetDataset(&nctx, greq, &back).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceTest, IdenticalSpecIsAnsweredFromTheDatabaseUnlessRerun) {
  start();
  auto s = spec(v1::REPOSE, 0.05);
  const int64_t first = submit_ok(s);
  ASSERT_EQ(wait_terminal(first).state(), v1::JOB_STATE_SUCCEEDED);
  const int runs = exec_->runs_started;
  s.set_tag("a different tag is not a different spec");
  v1::SubmitJobResponse resp;
  ASSERT_TRUE(submit(s, &resp).ok());
  EXPECT_TRUE(resp.cached());
  EXPECT_EQ(resp.job().state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(resp.job().cached_from_job_id(), first);
  ASSERT_TRUE(submit(s, &resp, 0, /*rerun=*/true).ok());
  EXPECT_FALSE(resp.cached());
  EXPECT_EQ(wait_terminal(resp.job().id()).state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(exec_->runs_started, runs + 1);
}

TEST_F(ServiceTest, FailingJobsAreStoredAndTheServerCarriesOn) {
  start();
  auto unstable = spec(v1::REPOSE, 0.05);
  unstable.mutable_params()->set_restitution(1.0);
  auto throwing = spec(v1::REPOSE, 0.05);
  throwing.mutable_params()->set_friction_pp(0.99);
  const auto a = wait_terminal(submit_ok(unstable));
  const auto b = wait_terminal(submit_ok(throwing));
  EXPECT_EQ(a.state(), v1::JOB_STATE_FAILED);
  EXPECT_NE(a.error().message().find("unstable"), std::string::npos);
  EXPECT_EQ(b.state(), v1::JOB_STATE_FAILED);
  EXPECT_NE(b.error().message().find("threw"), std::string::npos);
  EXPECT_EQ(wait_terminal(submit_ok(spec(v1::REPOSE, 0.05))).state(), v1::JOB_STATE_SUCCEEDED);
}

TEST_F(ServiceTest, SweepAlphaPerAdhesion) {
  server::ServerConfig c;
  c.workers = 2;
  start(c, 0.2);
  grpc::ClientContext ctx;
  v1::SubmitSweepRequest req;
  *req.mutable_base() = spec(v1::SHORT_FEEDER, 0.1);
  auto* a = req.add_axes();
  a->set_param("rps");
  for (const char* v : {"0.4", "0.6", "0.8"}) a->add_values(v);
  auto* b = req.add_axes();
  b->set_param("adhesion_force");
  for (const char* v : {"0", "1e-6"}) b->add_values(v);
  v1::SubmitSweepResponse resp;
  ASSERT_TRUE(stub_->SubmitSweep(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.job_ids_size(), 6);
  const int64_t sid = resp.sweep().id();
  ASSERT_TRUE(wait_until([&] { return get_sweep(*stub_, sid).done(); }, seconds(15)));
  EXPECT_EQ(get_sweep(*stub_, sid).state_counts().at("SUCCEEDED"), 6);

  grpc::ClientContext fctx;
  v1::FitAlphaRequest fr;
  fr.set_sweep_id(sid);
  v1::FitAlphaResponse fit;
  ASSERT_TRUE(stub_->FitAlpha(&fctx, fr, &fit).ok());
  ASSERT_EQ(fit.fits_size(), 2);
  for (const auto& f : fit.fits()) {
    const double adhesion = std::stod(f.group().at("adhesion_force"));
    EXPECT_EQ(f.points(), 3);
    EXPECT_NEAR(f.alpha(), FakeExecutor::expected_alpha(adhesion), 1e-9);
    EXPECT_NEAR(f.r_squared(), 1.0, 1e-9);
    EXPECT_FALSE(f.nonlinear());
  }

  // A repose sweep has no alpha.
  grpc::ClientContext r2;
  v1::SubmitSweepRequest rq;
  *rq.mutable_base() = spec(v1::REPOSE, 0.05);
  auto* ax = rq.add_axes();
  ax->set_param("adhesion_force");
  ax->add_values("0");
  v1::SubmitSweepResponse rresp;
  ASSERT_TRUE(stub_->SubmitSweep(&r2, rq, &rresp).ok());
  grpc::ClientContext f2;
  fr.set_sweep_id(rresp.sweep().id());
  EXPECT_EQ(stub_->FitAlpha(&f2, fr, &fit).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(ServiceTest, CurvedFeedRateIsFlaggedNonlinear) {
  server::ServerConfig c;
  c.workers = 2;
  start(c, 0.2);
  grpc::ClientContext ctx;
  v1::SubmitSweepRequest req;
  *req.mutable_base() = spec(v1::SHORT_FEEDER, 0.1);
  req.mutable_base()->mutable_params()->set_rolling_friction(2.0);  // fake: X = a N (1 + 2 N)
  auto* a = req.add_axes();
  a->set_param("rps");
  // A straight-line fit of 2N + 4N^2 over these 8 speeds has intercept t = -3.6 (6 dof).
  for (const char* v : {"0.2", "0.4", "0.6", "0.8", "1.0", "1.2", "1.4", "1.6"}) a->add_values(v);
  v1::SubmitSweepResponse resp;
  ASSERT_TRUE(stub_->SubmitSweep(&ctx, req, &resp).ok());
  const int64_t sid = resp.sweep().id();
  ASSERT_TRUE(wait_until([&] { return get_sweep(*stub_, sid).done(); }, seconds(15)));
  grpc::ClientContext fctx;
  v1::FitAlphaRequest fr;
  fr.set_sweep_id(sid);
  v1::FitAlphaResponse fit;
  ASSERT_TRUE(stub_->FitAlpha(&fctx, fr, &fit).ok());
  ASSERT_EQ(fit.fits_size(), 1);
  EXPECT_TRUE(fit.fits(0).nonlinear());
  EXPECT_LT(fit.fits(0).intercept(), 0);
}

TEST_F(ServiceTest, TwoClientsAtOnce) {
  server::ServerConfig c;
  c.workers = 2;
  start(c, 0.1);
  std::vector<int64_t> ids[2];
  auto client = [&](int k) {
    auto stub = make_stub(addr_);
    for (int i = 0; i < 8; ++i) {
      grpc::ClientContext ctx;
      v1::SubmitJobRequest req;
      *req.mutable_spec() = spec(v1::REPOSE, 0.05);
      req.mutable_spec()->set_seed(static_cast<uint64_t>(100 * k + i + 1));
      req.set_owner("client" + std::to_string(k));
      v1::SubmitJobResponse resp;
      ASSERT_TRUE(stub->SubmitJob(&ctx, req, &resp).ok());
      ids[k].push_back(resp.job().id());
      (void)get_job(*stub, ids[k].front());
    }
  };
  std::thread t0(client, 0), t1(client, 1);
  t0.join();
  t1.join();
  std::set<int64_t> all(ids[0].begin(), ids[0].end());
  all.insert(ids[1].begin(), ids[1].end());
  EXPECT_EQ(all.size(), 16u);
  for (int64_t id : all) EXPECT_EQ(wait_terminal(id).state(), v1::JOB_STATE_SUCCEEDED);
  grpc::ClientContext ctx;
  v1::ListJobsRequest lr;
  lr.set_owner("client1");
  lr.set_page_size(5);
  v1::ListJobsResponse page;
  ASSERT_TRUE(stub_->ListJobs(&ctx, lr, &page).ok());
  EXPECT_EQ(page.jobs_size(), 5);
  EXPECT_NE(page.next_page_token(), 0);
  for (const auto& j : page.jobs()) EXPECT_EQ(j.owner(), "client1");
}

TEST_F(ServiceTest, ShutdownCheckpointsAndTheNextStartResumes) {
  server::ServerConfig c;
  c.workers = 1;
  start(c);
  const int64_t id = submit_ok(spec(v1::REPOSE, 2.0));
  ASSERT_TRUE(wait_until([&] { return get_job(*stub_, id).progress().fraction() > 0.1; }, seconds(5)));
  server_->shutdown();
  EXPECT_TRUE(std::filesystem::exists(config_.db_path + ".checkpoints/job-" + std::to_string(id) + ".ckpt"));
  stub_.reset();
  server_.reset();
  start(c);
  const auto job = wait_terminal(id);
  EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(job.attempts(), 2);
  EXPECT_EQ(exec_->runs_resumed, 1);
  // The database keeps the whole provenance: a resumed result is told apart from a fresh one.
  grpc::ClientContext rctx;
  v1::GetResultsRequest rr;
  rr.set_job_id(id);
  v1::GetResultsResponse res;
  ASSERT_TRUE(stub_->GetResults(&rctx, rr, &res).ok());
  ASSERT_EQ(res.entries_size(), 1);
  const auto& pv = res.entries(0).result().provenance();
  EXPECT_TRUE(pv.resumed());
  EXPECT_EQ(pv.steps(), 2000);
  EXPECT_DOUBLE_EQ(pv.sim_time(), 2.0);
}

TEST_F(ServiceTest, SubmitAfterShutdownIsUnavailable) {
  start();
  server_->shutdown();
  // The listener is closed, so the call fails with UNAVAILABLE either way.
  v1::SubmitJobResponse resp;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + seconds(2));
  v1::SubmitJobRequest req;
  *req.mutable_spec() = spec(v1::REPOSE, 0.1);
  EXPECT_EQ(stub_->SubmitJob(&ctx, req, &resp).error_code(), grpc::StatusCode::UNAVAILABLE);
}

TEST_F(ServiceTest, HealthCheckServes) {
  start();
  // grpc.health.v1.Health/Check with an empty request; the reply is HealthCheckResponse
  // {status: SERVING = 1}, i.e. the bytes 08 01.
  grpc::GenericStub generic(grpc::CreateChannel(addr_, grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  grpc::ByteBuffer request, reply;
  grpc::Slice empty("");
  request = grpc::ByteBuffer(&empty, 1);
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  grpc::Status status;
  generic.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request, &reply,
                    [&](grpc::Status s) {
                      std::lock_guard lock(m);
                      status = s;
                      done = true;
                      cv.notify_one();
                    });
  std::unique_lock lock(m);
  cv.wait(lock, [&] { return done; });
  ASSERT_TRUE(status.ok()) << status.error_message();
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(reply.Dump(&slices).ok());
  std::string bytes;
  for (const auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  EXPECT_EQ(bytes, std::string("\x08\x01", 2));
}

}  // namespace
}  // namespace dem::test
