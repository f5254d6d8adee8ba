// Authentication and authorisation over loopback: token hashing and lifecycle, every
// role against every RPC, ownership of cancels, owner spoofing, per-user bounds, and the
// refusal to start without TLS or tokens unless told so.
#include <sqlite3.h>

#include <map>

#include "../../server/src/sha256.hpp"
#include "dem/server/auth.hpp"
#include "dem/server/store.hpp"
#include "test_support.hpp"

namespace dem::test {
namespace {

using server::Role;
using std::chrono::milliseconds;
using std::chrono::seconds;

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(server::sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(server::sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(server::sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(server::sha256_hex(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  EXPECT_TRUE(server::constant_time_equal("abc", "abc"));
  EXPECT_FALSE(server::constant_time_equal("abc", "abd"));
  EXPECT_FALSE(server::constant_time_equal("abc", "ab"));
}

TEST(Tokens, StoredHashedVerifiedRevokedAndExpired) {
  TempDir dir;
  auto store = server::Store::open(dir.file("t.db"));
  ASSERT_TRUE(store.ok());
  auto& s = **store;
  auto t = s.add_token("alice", Role::kSubmitter, 0, "laptop");
  ASSERT_TRUE(t.ok());
  ASSERT_TRUE(server::parse_token(*t).has_value()) << *t;
  auto who = s.verify_token(*t);
  ASSERT_TRUE(who.ok() && who->has_value());
  EXPECT_EQ((*who)->user, "alice");
  EXPECT_EQ((*who)->role, Role::kSubmitter);

  // The secret is not in the database, only a salted hash.
  const std::string secret = server::parse_token(*t)->secret;
  EXPECT_EQ(read_all(dir.file("t.db")).find(secret), std::string::npos);

  // A wrong secret under a real id, garbage, and an unknown id are all refused.
  std::string wrong = *t;
  wrong.back() = wrong.back() == '0' ? '1' : '0';
  EXPECT_FALSE(s.verify_token(wrong)->has_value());
  EXPECT_FALSE(s.verify_token("hello")->has_value());
  EXPECT_FALSE(s.verify_token(server::format_token(999, secret))->has_value());

  // A user or note that would act on the terminal of `token list` is refused.
  EXPECT_EQ(s.add_token("eve", Role::kReader, 0, "laptop\x1b[2J").error().field, "note");
  EXPECT_EQ(s.add_token("eve\xE2\x80\xAEnimda", Role::kReader, 0, "").error().field, "user");

  auto expired = s.add_token("bob", Role::kReader, server::now_unix_ms() - 1, "");
  ASSERT_TRUE(expired.ok());
  EXPECT_FALSE(s.verify_token(*expired)->has_value());
  EXPECT_EQ(*s.count_valid_tokens(), 1);

  EXPECT_TRUE(*s.revoke_token(server::parse_token(*t)->id));
  EXPECT_FALSE(*s.revoke_token(server::parse_token(*t)->id));
  EXPECT_FALSE(s.verify_token(*t)->has_value());
  EXPECT_EQ(s.list_tokens()->size(), 2u);
}

TEST(Migration, Version1DatabaseGainsClusterIdsTokensAndDatasetColumns) {
  TempDir dir;
  {
    auto store = server::Store::open(dir.file("m.db"));
    ASSERT_TRUE(store.ok());
  }
  // Roll the schema back to what a version-1 demd wrote: drop what migrations 2 to 6 add.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(dir.file("m.db").c_str(), &db), SQLITE_OK);
  for (const char* q : {"ALTER TABLE jobs DROP COLUMN estimated_particle_steps",
                        "ALTER TABLE provenance DROP COLUMN provenance_json", "DROP TABLE emulators", "DROP INDEX jobs_cache", "ALTER TABLE jobs DROP COLUMN physics_version",
                        "CREATE INDEX jobs_cache ON jobs(spec_hash, code_version, state)", "DROP TABLE tokens", "DROP INDEX jobs_owner_state", "ALTER TABLE jobs DROP COLUMN cluster_job_id",
                        "ALTER TABLE sweeps DROP COLUMN points_json", "ALTER TABLE datasets DROP COLUMN sha256",
                        "ALTER TABLE datasets DROP COLUMN csv_text", "ALTER TABLE measurements DROP COLUMN feeder",
                        "ALTER TABLE measurements DROP COLUMN source", "ALTER TABLE measurements DROP COLUMN note",
                        "ALTER TABLE measurements DROP COLUMN line",
                        "ALTER TABLE measurements DROP COLUMN uncertainty_assumed", "PRAGMA user_version = 1"})
    ASSERT_EQ(sqlite3_exec(db, q, nullptr, nullptr, nullptr), SQLITE_OK) << q << ": " << sqlite3_errmsg(db);
  sqlite3_close(db);
  auto store = server::Store::open(dir.file("m.db"));
  ASSERT_TRUE(store.ok()) << store.error().to_string();
  EXPECT_EQ((*store)->schema_version(), server::Store::kSchemaVersion);
  EXPECT_TRUE((*store)->add_token("a", Role::kAdmin, 0, "").ok());
  server::NewDataset ds{"d", "o", "", "moisture_pct,observable,value\n8,porosity,0.5\n", "", {}};
  ds.rows.emplace_back();
  ds.rows.back().set_observable("porosity");
  ds.rows.back().set_feeder("short");
  auto stored = (*store)->import_dataset(ds);
  ASSERT_TRUE(stored.ok()) << stored.error().to_string();
  EXPECT_EQ(stored->measurement_count(), 1);
}

TEST(StartUp, RefusesPlaintextOrNoTlsUnlessExplicit) {
  TempDir dir;
  server::ServerConfig c;
  c.db_path = dir.file("s.db");
  c.listen = "127.0.0.1:0";
  auto srv = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(srv.ok());
  EXPECT_NE(srv.error().message.find("--plaintext"), std::string::npos) << srv.error().to_string();
  c.tls_cert = dir.file("missing.pem");
  c.tls_key = dir.file("missing.key");
  srv = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(srv.ok());
  EXPECT_EQ(srv.error().field, "tls_cert");
}

// One call of each RPC with a given token; the status code is what matters.
class AuthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server::ServerConfig c;
    c.db_path = dir_.file("auth.db");
    c.listen = "127.0.0.1:0";
    c.plaintext = true;  // tokens, no TLS (TLS is tested with demctl)
    c.progress_interval_s = 0.05;
    config_ = c;
  }
  void start(server::ServerConfig c, double wall_per_sim_second = 1.0) {
    auto store = server::Store::open(c.db_path);
    ASSERT_TRUE(store.ok());
    for (auto [user, role] : {std::pair{"rita", Role::kReader}, {"sam", Role::kSubmitter}, {"sue", Role::kSubmitter},
                              {"ada", Role::kAdmin}}) {
      auto t = (*store)->add_token(user, role, 0, "test");
      ASSERT_TRUE(t.ok());
      tokens_[user] = *t;
    }
    store->reset();
    auto srv = server::DemServer::start(c, std::make_unique<FakeExecutor>(wall_per_sim_second));
    ASSERT_TRUE(srv.ok()) << srv.error().to_string();
    server_ = std::move(*srv);
    stub_ = make_stub("127.0.0.1:" + std::to_string(server_->port()));
  }
  void context(grpc::ClientContext& ctx, const std::string& token) {
    if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
    ctx.set_deadline(std::chrono::system_clock::now() + seconds(10));
  }
  grpc::Status submit_as(const std::string& token, const v1::JobSpec& s, v1::SubmitJobResponse* out,
                         const std::string& owner = "", int priority = 0) {
    grpc::ClientContext ctx;
    context(ctx, token);
    v1::SubmitJobRequest req;
    *req.mutable_spec() = s;
    req.set_owner(owner);
    req.set_priority(priority);
    req.set_rerun(true);
    return stub_->SubmitJob(&ctx, req, out);
  }
  int64_t submit_ok(const std::string& token, const v1::JobSpec& s, int priority = 0) {
    v1::SubmitJobResponse r;
    const auto st = submit_as(token, s, &r, "", priority);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return r.job().id();
  }

  // Calls `rpc` with `token` on fixtures: jobs and a sweep owned by sam and by sue.
  grpc::StatusCode call(server::Rpc rpc, const std::string& token) {
    using server::Rpc;
    grpc::ClientContext ctx;
    context(ctx, token);
    switch (rpc) {
      case Rpc::kSubmitJob: {
        v1::SubmitJobRequest req;
        *req.mutable_spec() = spec(v1::REPOSE, 0.05);
        v1::SubmitJobResponse r;
        return stub_->SubmitJob(&ctx, req, &r).error_code();
      }
      case Rpc::kSubmitSweep: {
        v1::SubmitSweepRequest req;
        *req.mutable_base() = spec(v1::SHORT_FEEDER, 0.05);
        auto* a = req.add_axes();
        a->set_param("rps");
        a->add_values("0.5");
        v1::SubmitSweepResponse r;
        return stub_->SubmitSweep(&ctx, req, &r).error_code();
      }
      case Rpc::kGetJob: {
        v1::GetJobRequest req;
        req.set_id(sue_job_);
        v1::Job r;
        return stub_->GetJob(&ctx, req, &r).error_code();
      }
      case Rpc::kListJobs: {
        v1::ListJobsResponse r;
        return stub_->ListJobs(&ctx, v1::ListJobsRequest{}, &r).error_code();
      }
      case Rpc::kGetSweep: {
        v1::GetSweepRequest req;
        req.set_id(sue_sweep_);
        v1::Sweep r;
        return stub_->GetSweep(&ctx, req, &r).error_code();
      }
      case Rpc::kListSweeps: {
        v1::ListSweepsResponse r;
        return stub_->ListSweeps(&ctx, v1::ListSweepsRequest{}, &r).error_code();
      }
      case Rpc::kWatchJob: {
        v1::WatchJobRequest req;
        req.set_id(sue_done_job_);
        auto reader = stub_->WatchJob(&ctx, req);
        v1::JobEvent ev;
        while (reader->Read(&ev)) {
        }
        return reader->Finish().error_code();
      }
      case Rpc::kCancelJob: {  // someone else's job (sue's)
        v1::CancelJobRequest req;
        req.set_id(sue_job_);
        v1::Job r;
        return stub_->CancelJob(&ctx, req, &r).error_code();
      }
      case Rpc::kCancelSweep: {  // someone else's sweep (sue's)
        v1::CancelSweepRequest req;
        req.set_id(sue_sweep_);
        v1::Sweep r;
        return stub_->CancelSweep(&ctx, req, &r).error_code();
      }
      case Rpc::kGetResults: {
        v1::GetResultsRequest req;
        req.set_job_id(sue_done_job_);
        v1::GetResultsResponse r;
        return stub_->GetResults(&ctx, req, &r).error_code();
      }
      case Rpc::kFitAlpha: {
        v1::FitAlphaRequest req;
        req.set_sweep_id(sue_sweep_);
        v1::FitAlphaResponse r;
        return stub_->FitAlpha(&ctx, req, &r).error_code();
      }
      case Rpc::kWhoAmI: {
        v1::WhoAmIResponse r;
        return stub_->WhoAmI(&ctx, v1::WhoAmIRequest{}, &r).error_code();
      }
      case Rpc::kDeleteJob: {
        v1::DeleteJobRequest req;
        req.set_id(sue_done_job_);
        v1::DeleteJobResponse r;
        return stub_->DeleteJob(&ctx, req, &r).error_code();
      }
      case Rpc::kImportDataset: {  // a fresh name each call: a taken one is ALREADY_EXISTS
        v1::ImportDatasetRequest req;
        req.set_name("imported_" + std::to_string(++datasets_made_));
        req.set_csv(kDatasetCsv);
        v1::Dataset r;
        return stub_->ImportDataset(&ctx, req, &r).error_code();
      }
      case Rpc::kGetDataset: {
        v1::GetDatasetRequest req;
        req.set_id(sue_dataset_);
        v1::Dataset r;
        return stub_->GetDataset(&ctx, req, &r).error_code();
      }
      case Rpc::kListDatasets: {
        v1::ListDatasetsResponse r;
        return stub_->ListDatasets(&ctx, v1::ListDatasetsRequest{}, &r).error_code();
      }
      case Rpc::kPutEmulator: {  // a fresh name each call: another's is PERMISSION_DENIED
        const std::string name = "emu_" + std::to_string(++emulators_made_);
        v1::PutEmulatorRequest req;
        req.set_name(name);
        req.set_json(emulator_json(name));
        v1::Emulator r;
        return stub_->PutEmulator(&ctx, req, &r).error_code();
      }
      case Rpc::kGetEmulator: {
        v1::GetEmulatorRequest req;
        req.set_name("sue_emu");
        v1::Emulator r;
        return stub_->GetEmulator(&ctx, req, &r).error_code();
      }
      case Rpc::kListEmulators: {
        v1::ListEmulatorsResponse r;
        return stub_->ListEmulators(&ctx, v1::ListEmulatorsRequest{}, &r).error_code();
      }
      case Rpc::kListJobFiles: {
        v1::ListJobFilesRequest req;
        req.set_job_id(sue_done_job_);
        v1::ListJobFilesResponse r;
        return stub_->ListJobFiles(&ctx, req, &r).error_code();
      }
      case Rpc::kGetJobFile: {  // the fixture wrote no snapshots: allowed, it is NOT_FOUND
        v1::GetJobFileRequest req;
        req.set_job_id(sue_done_job_);
        req.set_name("snapshots.pvd");
        auto reader = stub_->GetJobFile(&ctx, req);
        v1::FileChunk chunk;
        while (reader->Read(&chunk)) {
        }
        const grpc::StatusCode code = reader->Finish().error_code();
        return code == grpc::StatusCode::NOT_FOUND ? grpc::StatusCode::OK : code;
      }
    }
    return grpc::StatusCode::UNKNOWN;
  }

  // Fresh fixtures owned by sue (some calls cancel or delete them): a long job to cancel,
  // a finished job and a finished feeder sweep (high priority: ahead of the long ones).
  void make_fixtures() {
    sue_job_ = submit_ok(tokens_["sue"], spec(v1::REPOSE, 30));
    {  // ahead of the long ones: an admin's priority, for sue
      v1::SubmitJobResponse r;
      const auto st = submit_as(tokens_["ada"], spec(v1::REPOSE, 0.02), &r, "sue", 100);
      ASSERT_TRUE(st.ok()) << st.error_message();
      sue_done_job_ = r.job().id();
    }
    grpc::ClientContext ctx;
    context(ctx, tokens_["ada"]);
    v1::SubmitSweepRequest req;
    req.set_owner("sue");
    req.set_priority(100);
    *req.mutable_base() = spec(v1::SHORT_FEEDER, 0.02);
    auto* a = req.add_axes();
    a->set_param("rps");
    a->add_values("0.4");
    a->add_values("0.8");
    req.set_rerun(true);
    v1::SubmitSweepResponse r;
    ASSERT_TRUE(stub_->SubmitSweep(&ctx, req, &r).ok());
    sue_sweep_ = r.sweep().id();
    if (sue_dataset_ == 0) {
      grpc::ClientContext dctx;
      context(dctx, tokens_["sue"]);
      v1::ImportDatasetRequest dreq;
      dreq.set_name("sue_data");
      dreq.set_csv(kDatasetCsv);
      v1::Dataset ds;
      ASSERT_TRUE(stub_->ImportDataset(&dctx, dreq, &ds).ok());
      sue_dataset_ = ds.id();
      grpc::ClientContext ectx;
      context(ectx, tokens_["sue"]);
      v1::PutEmulatorRequest ereq;
      ereq.set_name("sue_emu");
      ereq.set_json(emulator_json("sue_emu"));
      v1::Emulator em;
      ASSERT_TRUE(stub_->PutEmulator(&ectx, ereq, &em).ok());
    }
    ASSERT_TRUE(wait_until(
        [&] {
          if (get(sue_done_job_).state() != v1::JOB_STATE_SUCCEEDED) return false;
          grpc::ClientContext c;
          context(c, tokens_["ada"]);
          v1::GetSweepRequest gr;
          gr.set_id(sue_sweep_);
          v1::Sweep sw;
          return stub_->GetSweep(&c, gr, &sw).ok() && sw.done();
        },
        seconds(20)));
  }
  v1::Job get(int64_t id) {
    grpc::ClientContext ctx;
    context(ctx, tokens_["ada"]);
    v1::GetJobRequest req;
    req.set_id(id);
    v1::Job j;
    (void)stub_->GetJob(&ctx, req, &j);
    return j;
  }

  TempDir dir_;
  server::ServerConfig config_;
  std::map<std::string, std::string> tokens_;
  std::unique_ptr<server::DemServer> server_;
  std::unique_ptr<v1::DemService::Stub> stub_;
  int64_t sue_job_ = 0, sue_done_job_ = 0, sue_sweep_ = 0, sue_dataset_ = 0;
  int datasets_made_ = 0;
  static constexpr const char* kDatasetCsv = "moisture_pct,observable,value,uncertainty\n8,repose_angle_deg,41,1\n";
  // The smallest valid emulator file (docs/loop.md): a design, no runs yet.
  static std::string emulator_json(const std::string& name) {
    return R"({"format":"dem-emulator/1","name":")" + name +
           R"(","preset":"test","design":{"points":1,"seeds":[1]},"inputs":[{"param":"adhesion_force",)"
           R"("scale":"log10","lo":1e-8,"hi":3e-5}],"experiments":["repose"],"runs":[]})";
  }
  int emulators_made_ = 0;
};

TEST_F(AuthTest, EveryRoleAgainstEveryRpc) {
  config_.workers = 3;
  start(config_, 0.1);
  using server::Rpc;
  const std::vector<Rpc> rpcs = {Rpc::kSubmitJob, Rpc::kSubmitSweep, Rpc::kGetJob,     Rpc::kListJobs, Rpc::kGetSweep,
                                 Rpc::kListSweeps, Rpc::kWatchJob,   Rpc::kCancelJob,  Rpc::kCancelSweep,
                                 Rpc::kGetResults, Rpc::kFitAlpha,   Rpc::kWhoAmI,     Rpc::kDeleteJob,
                                 Rpc::kImportDataset, Rpc::kGetDataset, Rpc::kListDatasets,
                                 Rpc::kPutEmulator, Rpc::kGetEmulator, Rpc::kListEmulators,
                                 Rpc::kListJobFiles, Rpc::kGetJobFile};
  // What each role may do with sue's jobs; a reader only reads, a submitter (sam) may
  // not touch sue's jobs, an admin may do anything.
  const std::set<Rpc> reads = {Rpc::kGetJob,   Rpc::kListJobs,  Rpc::kGetSweep, Rpc::kListSweeps,
                               Rpc::kWatchJob, Rpc::kGetResults, Rpc::kFitAlpha, Rpc::kWhoAmI,
                               Rpc::kGetDataset, Rpc::kListDatasets, Rpc::kGetEmulator, Rpc::kListEmulators,
                               Rpc::kListJobFiles, Rpc::kGetJobFile};
  const std::set<Rpc> submits = {Rpc::kSubmitJob, Rpc::kSubmitSweep, Rpc::kImportDataset, Rpc::kPutEmulator};
  std::string revoked;
  {
    auto store = server::Store::open(config_.db_path);
    auto t = (*store)->add_token("rex", Role::kAdmin, 0, "");
    revoked = *t;
    ASSERT_TRUE(*(*store)->revoke_token(server::parse_token(revoked)->id));
  }
  for (const Rpc rpc : rpcs) {
    SCOPED_TRACE(server::rpc_name(rpc));
    make_fixtures();
    EXPECT_EQ(call(rpc, ""), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(call(rpc, "dem_1_" + std::string(64, 'f')), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(call(rpc, "not-a-token"), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(call(rpc, revoked), grpc::StatusCode::UNAUTHENTICATED);

    const auto reader = call(rpc, tokens_["rita"]);
    if (reads.count(rpc) > 0)
      EXPECT_EQ(reader, grpc::StatusCode::OK) << "reader";
    else
      EXPECT_EQ(reader, grpc::StatusCode::PERMISSION_DENIED) << "reader";

    const auto submitter = call(rpc, tokens_["sam"]);
    if (reads.count(rpc) > 0 || submits.count(rpc) > 0)
      EXPECT_EQ(submitter, grpc::StatusCode::OK) << "submitter";
    else
      EXPECT_EQ(submitter, grpc::StatusCode::PERMISSION_DENIED) << "submitter, someone else's job";

    EXPECT_EQ(call(rpc, tokens_["ada"]), grpc::StatusCode::OK) << "admin";
  }
}

TEST_F(AuthTest, SubmitterCancelsOwnJobsAndSubmitsOnlyAsItself) {
  start(config_);
  const int64_t own = submit_ok(tokens_["sam"], spec(v1::REPOSE, 30));
  EXPECT_EQ(get(own).owner(), "sam");
  grpc::ClientContext ctx;
  context(ctx, tokens_["sam"]);
  v1::CancelJobRequest req;
  req.set_id(own);
  v1::Job out;
  ASSERT_TRUE(stub_->CancelJob(&ctx, req, &out).ok());
  ASSERT_TRUE(wait_until([&] { return get(own).state() == v1::JOB_STATE_CANCELLED; }, seconds(10)));
  EXPECT_EQ(get(own).error().message(), "cancelled by sam");

  v1::SubmitJobResponse r;
  const auto spoof = submit_as(tokens_["sam"], spec(v1::REPOSE, 0.05), &r, "sue");
  EXPECT_EQ(spoof.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_NE(spoof.error_message().find("only an admin"), std::string::npos) << spoof.error_message();
  ASSERT_TRUE(submit_as(tokens_["ada"], spec(v1::REPOSE, 0.05), &r, "sue").ok());
  EXPECT_EQ(r.job().owner(), "sue");

  grpc::ClientContext who_ctx;
  context(who_ctx, tokens_["rita"]);
  v1::WhoAmIResponse who;
  ASSERT_TRUE(stub_->WhoAmI(&who_ctx, v1::WhoAmIRequest{}, &who).ok());
  EXPECT_EQ(who.user(), "rita");
  EXPECT_EQ(who.role(), "reader");
  EXPECT_TRUE(who.tokens_required());
  EXPECT_FALSE(who.tls());

  const auto denied = call(server::Rpc::kSubmitJob, tokens_["rita"]);
  EXPECT_EQ(denied, grpc::StatusCode::PERMISSION_DENIED);
}

TEST_F(AuthTest, RevokedTokenStopsWorkingAtTheNextCall) {
  start(config_);
  EXPECT_EQ(call(server::Rpc::kWhoAmI, tokens_["sam"]), grpc::StatusCode::OK);
  auto store = server::Store::open(config_.db_path);  // as `demd token revoke` does, beside the server
  ASSERT_TRUE(*(*store)->revoke_token(server::parse_token(tokens_["sam"])->id));
  EXPECT_EQ(call(server::Rpc::kWhoAmI, tokens_["sam"]), grpc::StatusCode::UNAUTHENTICATED);
}

// A priority above 0 overtakes the lab's queue: an admin's call; a submitter queues at
// 0 or below, and is told so by field.
TEST_F(AuthTest, APriorityAboveZeroIsAnAdminsCall) {
  start(config_);
  v1::SubmitJobResponse r;
  const auto refused = submit_as(tokens_["sam"], spec(v1::REPOSE, 30), &r, "", 1);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_NE(refused.error_message().find("priority"), std::string::npos) << refused.error_message();
  EXPECT_NE(refused.error_message().find("-100..0"), std::string::npos) << refused.error_message();
  EXPECT_TRUE(submit_as(tokens_["sam"], spec(v1::REPOSE, 30), &r, "", -5).ok());
  EXPECT_TRUE(submit_as(tokens_["ada"], spec(v1::REPOSE, 30), &r, "", 100).ok());
  grpc::ClientContext ctx;
  context(ctx, tokens_["sam"]);
  v1::SubmitSweepRequest sr;
  *sr.mutable_base() = spec(v1::SHORT_FEEDER, 30);
  sr.set_priority(50);
  auto* a = sr.add_axes();
  a->set_param("rps");
  a->add_values("0.4");
  v1::SubmitSweepResponse sresp;
  EXPECT_EQ(stub_->SubmitSweep(&ctx, sr, &sresp).error_code(), grpc::StatusCode::PERMISSION_DENIED);
}

// With users (tokens) and no --user-max-active, one user may hold half of --max-queued.
TEST_F(AuthTest, ByDefaultOneUserHoldsAtMostHalfTheQueue) {
  server::ServerConfig c = config_;
  c.max_queued = 4;
  c.user_max_active = -1;
  EXPECT_EQ(c.user_active_bound(), 2);
  server::ServerConfig open = c;
  open.no_auth = true;
  EXPECT_EQ(open.user_active_bound(), 0) << "one user without authentication: the queue is theirs";
  start(c);
  v1::SubmitJobResponse r;
  auto s = spec(v1::REPOSE, 30);
  for (int i = 0; i < 2; ++i) {
    s.set_seed(static_cast<uint64_t>(10 + i));
    ASSERT_TRUE(submit_as(tokens_["sam"], s, &r).ok());
  }
  s.set_seed(20);
  const auto st = submit_as(tokens_["sam"], s, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("per-user limit is 2"), std::string::npos) << st.error_message();
  EXPECT_TRUE(submit_as(tokens_["sue"], s, &r).ok()) << "another user still gets in";
}

// A refused call leaves a log line (what was refused, from where); a flood of them is
// logged 20 to a window of 10 s, the rest counted when the window ends.
TEST_F(AuthTest, RefusedCallsAreLoggedAndAFloodIsCounted) {
  start(config_);
  testing::internal::CaptureStderr();
  EXPECT_EQ(call(server::Rpc::kWhoAmI, "not-a-token"), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(call(server::Rpc::kSubmitJob, tokens_["rita"]), grpc::StatusCode::PERMISSION_DENIED);
  for (int i = 0; i < 40; ++i) call(server::Rpc::kWhoAmI, "");
  const std::string log = testing::internal::GetCapturedStderr();
  EXPECT_NE(log.find("refused UNAUTHENTICATED from "), std::string::npos) << log;
  EXPECT_NE(log.find("refused PERMISSION_DENIED from "), std::string::npos) << log;
  EXPECT_NE(log.find("user rita has role reader"), std::string::npos) << log;
  size_t lines = 0;
  for (size_t at = log.find("refused "); at != std::string::npos; at = log.find("refused ", at + 1)) ++lines;
  EXPECT_LE(lines, 20u) << "a flood is not logged one by one";
}

TEST_F(AuthTest, PerUserActiveJobBoundSaysWhy) {
  server::ServerConfig c = config_;
  c.user_max_active = 2;
  start(c);
  submit_ok(tokens_["sam"], spec(v1::REPOSE, 30));
  submit_ok(tokens_["sam"], spec(v1::REPOSE, 30));
  v1::SubmitJobResponse r;
  const auto st = submit_as(tokens_["sam"], spec(v1::REPOSE, 30), &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("user sam has 2 jobs queued or running"), std::string::npos) << st.error_message();
  EXPECT_NE(st.error_message().find("per-user limit is 2"), std::string::npos) << st.error_message();
  // Another user is not held back by sam's queue.
  EXPECT_TRUE(submit_as(tokens_["sue"], spec(v1::REPOSE, 30), &r).ok());
  // A sweep that would cross the bound is refused as a whole.
  grpc::ClientContext ctx;
  context(ctx, tokens_["sue"]);
  v1::SubmitSweepRequest sr;
  *sr.mutable_base() = spec(v1::SHORT_FEEDER, 30);
  auto* a = sr.add_axes();
  a->set_param("rps");
  for (const char* v : {"0.4", "0.5"}) a->add_values(v);
  v1::SubmitSweepResponse sresp;
  EXPECT_EQ(stub_->SubmitSweep(&ctx, sr, &sresp).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(AuthTest, PerUserParticleStepsBudgetSaysWhy) {
  server::ServerConfig c = config_;
  c.user_particle_steps = 1e5;  // the fake executor reports 1e6 particle-steps per simulated second
  start(c);
  const int64_t id = submit_ok(tokens_["sam"], spec(v1::REPOSE, 0.1));
  ASSERT_TRUE(wait_until([&] { return get(id).state() == v1::JOB_STATE_SUCCEEDED; }, seconds(10)));
  v1::SubmitJobResponse r;
  auto s = spec(v1::REPOSE, 0.1);
  s.set_seed(2);
  const auto st = submit_as(tokens_["sam"], s, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("budget: user sam has 1e+05 particle-steps done in the last 24 h"),
            std::string::npos)
      << st.error_message();
  EXPECT_TRUE(submit_as(tokens_["sue"], s, &r).ok()) << "another user still has budget";
}

// A burst of submissions cannot overrun the budget before any job ends: a queued job is
// charged its most possible cost (particles x steps) at once.
TEST_F(AuthTest, QueuedJobsAreChargedTheirEstimatedCostAtSubmission) {
  server::ServerConfig c = config_;
  c.user_particle_steps = 1.5e5;  // one 0.1 s fake job costs 1e5 at most
  start(c);
  v1::SubmitJobResponse r;
  auto s = spec(v1::REPOSE, 0.1);
  ASSERT_TRUE(submit_as(tokens_["sam"], s, &r).ok());
  s.set_seed(2);
  const auto st = submit_as(tokens_["sam"], s, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(st.error_message().find("up to 2e+05 in jobs queued or running"), std::string::npos)
      << st.error_message();
}

TEST(NoAuth, ExplicitNoAuthServesEveryoneAsAdmin) {
  TempDir dir;
  server::ServerConfig c;
  c.db_path = dir.file("n.db");
  c.listen = "127.0.0.1:0";
  c.plaintext = c.no_auth = true;
  auto srv = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_TRUE(srv.ok());
  auto stub = make_stub("127.0.0.1:" + std::to_string((*srv)->port()));
  grpc::ClientContext ctx;
  v1::WhoAmIResponse who;
  ASSERT_TRUE(stub->WhoAmI(&ctx, v1::WhoAmIRequest{}, &who).ok());
  EXPECT_EQ(who.role(), "admin");
  EXPECT_FALSE(who.tokens_required());
}

}  // namespace
}  // namespace dem::test
