// Faults a hostile or careless user finds (each of these failed before its fix): a result
// that cannot be stored, insecure modes off loopback, a failed start's leftovers, a damaged
// database, a compute bomb, oversize and control-character fields, seeds that wrap.
// tests/faults/run_faults.sh drives the real demd through disk-full and kill -9 as well.
#include <sqlite3.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>

#include "dem/server/store.hpp"
#include "test_support.hpp"

namespace dem::test {
namespace {

using std::chrono::milliseconds;
using std::chrono::seconds;

class FaultTest : public ::testing::Test {
 protected:
  void start(server::ServerConfig config = {}) {
    config.db_path = dir_.file("jobs.db");
    config.listen = "127.0.0.1:0";
    config.plaintext = config.no_auth = true;
    auto srv = server::DemServer::start(config, std::make_unique<FakeExecutor>());
    ASSERT_TRUE(srv.ok()) << srv.error().to_string();
    server_ = std::move(*srv);
    stub_ = make_stub("127.0.0.1:" + std::to_string(server_->port()));
  }
  grpc::Status submit(const v1::JobSpec& s, v1::SubmitJobResponse* out) {
    grpc::ClientContext ctx;
    v1::SubmitJobRequest req;
    *req.mutable_spec() = s;
    req.set_owner("tester");
    return stub_->SubmitJob(&ctx, req, out);
  }

  TempDir dir_;
  std::unique_ptr<server::DemServer> server_;
  std::unique_ptr<v1::DemService::Stub> stub_;
};

// A finished job whose outcome cannot be written (another process holds the database's
// write lock past the busy timeout, as a full disk refuses writes) used to stay RUNNING
// with no worker for ever. Now the worker retries until the write goes through.
TEST_F(FaultTest, AnOutcomeThatCannotBeStoredIsStoredOnceTheDatabaseTakesWritesAgain) {
  server::ServerConfig c;
  c.progress_interval_s = 60;  // no progress writes: the finish is the first write refused
  start(c);
  v1::SubmitJobResponse resp;
  ASSERT_TRUE(submit(spec(v1::REPOSE, 0.3), &resp).ok());
  const int64_t id = resp.job().id();
  ASSERT_TRUE(wait_until([&] { return get_job(*stub_, id).state() == v1::JOB_STATE_RUNNING; }, seconds(5)));

  sqlite3* other = nullptr;
  ASSERT_EQ(sqlite3_open(dir_.file("jobs.db").c_str(), &other), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(other, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
  // The job ends after 0.3 s; its first store waits out the 5 s busy timeout and fails.
  std::this_thread::sleep_for(seconds(7));
  EXPECT_EQ(get_job(*stub_, id).state(), v1::JOB_STATE_RUNNING);
  ASSERT_EQ(sqlite3_exec(other, "COMMIT", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(other);

  EXPECT_TRUE(wait_until([&] { return get_job(*stub_, id).state() == v1::JOB_STATE_SUCCEEDED; }, seconds(15)))
      << "the job stayed " << v1::JobState_Name(get_job(*stub_, id).state());
}

// A second demd on a database in use used to start (the port was free) and requeue the
// first one's RUNNING jobs as a crash's, so they ran twice. It is refused now, and the
// database is free again as soon as the first one stops.
TEST_F(FaultTest, ASecondDemdOnTheSameDatabaseIsRefused) {
  start();
  server::ServerConfig c;
  c.db_path = dir_.file("jobs.db");
  c.listen = "127.0.0.1:0";
  c.plaintext = c.no_auth = true;
  auto second = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().field, "db");
  EXPECT_NE(second.error().message.find("another demd"), std::string::npos) << second.error().message;

  server_->shutdown();
  server_.reset();
  auto third = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  EXPECT_TRUE(third.ok()) << third.error().to_string();
}

TEST(FaultStart, LoopbackAddressesAreRecognised) {
  for (const char* a : {"127.0.0.1:50051", "127.3.2.1:1", "localhost:80", "[::1]:50051", "unix:/tmp/demd.sock"})
    EXPECT_TRUE(server::is_loopback_listen_address(a)) << a;
  for (const char* a : {"0.0.0.0:50051", "[::]:50051", "10.0.0.5:1", "lab-server:50051", "127.0.0.1.example.org:1",
                        "1270.0.0.1:1", "[::1:5"})
    EXPECT_FALSE(server::is_loopback_listen_address(a)) << a;
}

// --insecure on 0.0.0.0 would make everyone on the network an admin.
TEST(FaultStart, InsecureModesAreRefusedOffLoopback) {
  TempDir dir;
  server::ServerConfig c;
  c.db_path = dir.file("n.db");
  c.listen = "0.0.0.0:0";
  c.plaintext = c.no_auth = true;
  auto s = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().field, "listen");
  EXPECT_NE(s.error().message.find("admin"), std::string::npos) << s.error().message;

  c.no_auth = false;  // tokens, but in clear text
  s = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().field, "listen");
  EXPECT_NE(s.error().message.find("clear text"), std::string::npos) << s.error().message;

  c.allow_plaintext_network = true;  // said explicitly: behind a TLS-terminating proxy
  s = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  EXPECT_TRUE(s.ok()) << s.error().to_string();
}

// A start that fails (here: an address of no interface of this machine, TEST-NET-1)
// creates neither the database nor the checkpoint folder.
// The lock used to be on the path "<db>.lock": a second demd through a symlink or a hard
// link to the database, or after the lock file was deleted, started, requeued the first
// one's jobs, and through a hard link (its own WAL) lost confirmed imports. The lock is on
// the database file now, whatever its name.
TEST_F(FaultTest, ASecondDemdThroughALinkOrWithoutTheLockFileIsRefused) {
  start();
  server::ServerConfig c;
  c.listen = "127.0.0.1:0";
  c.plaintext = c.no_auth = true;
  std::filesystem::create_symlink(dir_.file("jobs.db"), dir_.file("sym.db"));
  std::filesystem::create_hard_link(dir_.file("jobs.db"), dir_.file("hard.db"));
  for (const char* name : {"sym.db", "hard.db"}) {
    c.db_path = dir_.file(name);
    auto second = server::DemServer::start(c, std::make_unique<FakeExecutor>());
    ASSERT_FALSE(second.ok()) << name;
    EXPECT_NE(second.error().message.find("another demd"), std::string::npos) << second.error().message;
  }
  std::filesystem::remove(dir_.file("jobs.db.lock"));
  c.db_path = dir_.file("jobs.db");
  auto third = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(third.ok()) << "started once the lock file was deleted";
  EXPECT_NE(third.error().message.find("another demd"), std::string::npos) << third.error().message;
}

// gRPC listens with SO_REUSEPORT by default: a second demd on the port of a running one
// started and the kernel split the clients between two databases.
TEST_F(FaultTest, ASecondDemdOnAPortInUseIsRefused) {
  start();
  server::ServerConfig c;
  c.db_path = dir_.file("other.db");
  c.listen = "127.0.0.1:" + std::to_string(server_->port());
  c.plaintext = c.no_auth = true;
  auto second = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.error().field, "listen");
}

// A database of mode 0444 used to start a server that said SERVING while every write failed.
// A PEM file whose content OpenSSL cannot read is refused naming its flag (it was
// reported as "cannot listen"); valid files start (tests/client/tls_auth_test.cpp).
TEST(FaultStart, ABadTlsFileIsRefusedNamingIt) {
  TempDir dir;
  const std::string cert = dir.file("cert.pem"), key = dir.file("key.pem");
  std::ofstream(cert) << "-----BEGIN CERTIFICATE-----\nbm90IGEgY2VydGlmaWNhdGU=\n-----END CERTIFICATE-----\n";
  std::ofstream(key) << "-----BEGIN PRIVATE KEY-----\nbm90IGEga2V5\n-----END PRIVATE KEY-----\n";
  server::ServerConfig c;
  c.db_path = dir.file("jobs.db");
  c.listen = "127.0.0.1:0";
  c.tls_cert = cert;
  c.tls_key = key;
  auto s = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().field, "tls_cert");
  EXPECT_NE(s.error().message.find("no certificate OpenSSL can read"), std::string::npos) << s.error().message;
  EXPECT_FALSE(std::filesystem::exists(c.db_path)) << "refused before anything was created";
}

// A file that is no SQLite database is refused naming it (the message had no file name).
TEST(FaultStart, AFileThatIsNoDatabaseIsRefusedNamingIt) {
  TempDir dir;
  const std::string path = dir.file("notes.db");
  std::ofstream(path) << "these are a person's notes, not a database; they must stay as they are\n";
  auto store = server::Store::open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.error().field, "db");
  EXPECT_NE(store.error().message.find(path), std::string::npos) << store.error().message;
  EXPECT_NE(store.error().message.find("not a database"), std::string::npos) << store.error().message;
}

TEST(FaultStart, AReadOnlyDatabaseIsRefusedAtStart) {
  TempDir dir;
  const std::string path = dir.file("jobs.db");
  {
    auto store = server::Store::open(path);
    ASSERT_TRUE(store.ok()) << store.error().to_string();
  }
  std::filesystem::permissions(path, std::filesystem::perms::owner_read | std::filesystem::perms::group_read |
                                         std::filesystem::perms::others_read);
  server::ServerConfig c;
  c.db_path = path;
  c.listen = "127.0.0.1:0";
  c.plaintext = c.no_auth = true;
  auto s = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().field, "db");
  EXPECT_NE(s.error().message.find("read-only"), std::string::npos) << s.error().message;
}

// Emulator files used to be checked for form only: unknown Params, impossible fixed values
// and input ranges beyond what a job accepts were stored, and the loop decided on them.
// Each run, and each input's range ends, must now resolve as a submitted job's spec does.
TEST_F(FaultTest, AnEmulatorWhoseRunsNoJobWouldAcceptIsRefusedByField) {
  start();
  auto put = [&](const std::string& fixed, const std::string& rps_hi, v1::Emulator* out = nullptr) {
    v1::PutEmulatorRequest req;
    req.set_name("hostile");
    req.set_json(R"({"format":"dem-emulator/1","name":"hostile","preset":"test","design":{"points":1,"seeds":[1]},)"
                 R"("inputs":[{"param":"adhesion_force","scale":"log10","lo":1e-8,"hi":2e-6},)"
                 R"({"param":"rps","scale":"linear","lo":0.4,"hi":)" + rps_hi + R"(,"feeders_only":true}],)"
                 R"("experiments":["short_feeder"],"fixed_params":{)" + fixed + R"(},"runs":[]})");
    v1::Emulator e;
    grpc::ClientContext ctx;
    return stub_->PutEmulator(&ctx, req, out ? out : &e);
  };
  EXPECT_TRUE(put("", "0.82").ok());
  const auto unknown = put(R"("stickiness":3)", "0.82");
  EXPECT_EQ(unknown.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(unknown.error_message().find("stickiness"), std::string::npos) << unknown.error_message();
  const auto impossible = put(R"("sim_time":-7)", "0.82");
  EXPECT_EQ(impossible.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(impossible.error_message().find("sim_time"), std::string::npos) << impossible.error_message();
  const auto range = put("", "50");
  EXPECT_EQ(range.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(range.error_message().find("hi ends"), std::string::npos) << range.error_message();
  EXPECT_NE(range.error_message().find("rps"), std::string::npos) << range.error_message();
}

TEST(FaultStart, AFailedStartLeavesNothingBehind) {
  TempDir dir;
  server::ServerConfig c;
  c.db_path = dir.file("new.db");
  c.listen = "192.0.2.1:0";
  c.plaintext = c.allow_plaintext_network = true;
  auto s = server::DemServer::start(c, std::make_unique<FakeExecutor>());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().field, "listen");
  EXPECT_TRUE(std::filesystem::is_empty(dir.path())) << "left behind: "
                                                      << std::filesystem::directory_iterator(dir.path())->path();
}

// 8 KiB overwritten in the middle of the file: the database is refused at start rather
// than taking writes on top of the damage.
TEST(FaultStart, ADamagedDatabaseIsRefused) {
  TempDir dir;
  const std::string path = dir.file("jobs.db");
  {
    auto store = server::Store::open(path);
    ASSERT_TRUE(store.ok()) << store.error().to_string();
  }
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db,
                           "PRAGMA journal_mode=DELETE; CREATE TABLE filler(x BLOB); "
                           "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 3000) "
                           "INSERT INTO filler SELECT randomblob(100) FROM n; CREATE INDEX filler_x ON filler(x);",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(db);
  }
  ASSERT_GT(std::filesystem::file_size(path), 200000u);
  {
    FILE* f = std::fopen(path.c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::fseek(f, 96 * 1024, SEEK_SET);
    const std::string junk(8192, '\x55');
    std::fwrite(junk.data(), 1, junk.size(), f);
    std::fclose(f);
  }
  auto store = server::Store::open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.error().field, "db");
  EXPECT_NE(store.error().message.find("damaged"), std::string::npos) << store.error().message;
}

// dt_fraction = 1e-300 passed every range check and ran at t = 0 until cancelled.
TEST_F(FaultTest, AComputeBombIsRefusedBeforeItHoldsAWorker) {
  server::ServerConfig c;
  c.max_job_particle_steps = 1e9;
  start(c);
  auto s = spec(v1::REPOSE, 0.5);
  s.mutable_params()->set_dt_fraction(1e-300);
  v1::SubmitJobResponse r;
  auto st = submit(s, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("params.dt_fraction"), std::string::npos) << st.error_message();
  EXPECT_NE(st.error_message().find("at most 1e+09 per job"), std::string::npos) << st.error_message();

  s = spec(v1::REPOSE, 500);  // 5e8 particle-steps at the fake's rate: allowed
  EXPECT_TRUE(submit(s, &r).ok());
  s = spec(v1::REPOSE, 0.5);
  s.mutable_params()->set_dt_fraction(0.0001);  // 0.5 s at 600x the steps: 3e8, allowed
  EXPECT_TRUE(submit(s, &r).ok());
}

// A field of 20 kB echoed into the error overflowed gRPC's header limit and came back as
// RESOURCE_EXHAUSTED ("queue full, retry"); now the message is cut and the code is right.
TEST_F(FaultTest, OversizeFieldsAreCutInErrorsAndKeepTheirCode) {
  start();
  auto s = spec(v1::REPOSE, 0.1);
  s.set_preset(std::string(20000, 'p'));
  v1::SubmitJobResponse r;
  auto st = submit(s, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message().substr(0, 200);
  EXPECT_LT(st.error_message().size(), 1200u);
  EXPECT_NE(st.error_message().find("more bytes cut"), std::string::npos);

  grpc::ClientContext ctx;
  v1::SubmitSweepRequest sr;
  *sr.mutable_base() = spec(v1::REPOSE, 0.1);
  auto* axis = sr.add_axes();
  axis->set_param(std::string(20000, 'x'));
  axis->add_values("1");
  v1::SubmitSweepResponse sresp;
  st = stub_->SubmitSweep(&ctx, sr, &sresp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("axes[0].param"), std::string::npos) << st.error_message().substr(0, 200);
}

// Terminal escapes and a right-to-left override in a tag, an owner or a CSV note were
// stored and printed raw.
TEST_F(FaultTest, ControlCharactersAndNonUtf8AreRefusedWithTheirField) {
  start();
  v1::SubmitJobResponse r;
  auto s = spec(v1::REPOSE, 0.1);
  s.set_tag("heap \x1b[31mred");
  auto st = submit(s, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("tag"), std::string::npos) << st.error_message();
  {
    grpc::ClientContext ctx;
    v1::SubmitJobRequest req;
    *req.mutable_spec() = spec(v1::REPOSE, 0.1);
    req.set_owner("eve\xE2\x80\xAE" "gnp.exe");  // U+202E RIGHT-TO-LEFT OVERRIDE
    EXPECT_EQ(stub_->SubmitJob(&ctx, req, &r).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  const std::string header = "moisture_pct,observable,value,note\n";
  for (const auto& [csv, field] : std::vector<std::pair<std::string, std::string>>{
           {header + "10,repose_angle_deg,35,ok\n12,repose_angle_deg,36,\"\x1b]0;owned\x07\"\n", "row 3, column note"},
           {header + "10,repose_angle_deg,35,caf\xE9\n", "row 2"}}) {  // Latin-1, not UTF-8
    grpc::ClientContext ctx;
    v1::ImportDatasetRequest req;
    req.set_name("bad");
    req.set_csv(csv);
    v1::Dataset d;
    st = stub_->ImportDataset(&ctx, req, &d);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find(field), std::string::npos) << st.error_message();
  }
}

// A base seed of 2^64 - 1 with 3 replicates wrapped to 0, which means "no seed".
TEST_F(FaultTest, ReplicateSeedsThatWouldWrapAreRefused) {
  start();
  grpc::ClientContext ctx;
  v1::SubmitSweepRequest sr;
  *sr.mutable_base() = spec(v1::REPOSE, 0.1);
  sr.mutable_base()->set_seed(std::numeric_limits<uint64_t>::max());
  sr.set_replicates(3);
  auto* axis = sr.add_axes();
  axis->set_param("adhesion_force");
  axis->add_values("0");
  v1::SubmitSweepResponse resp;
  const auto st = stub_->SubmitSweep(&ctx, sr, &resp);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("base.seed"), std::string::npos) << st.error_message();
}

// `delete` removed the job's events, which are the durable audit log, and a new job could
// take the deleted one's id.
TEST_F(FaultTest, ADeletedJobKeepsItsAuditTrailAndItsIdIsNeverReused) {
  start();
  v1::SubmitJobResponse r;
  ASSERT_TRUE(submit(spec(v1::REPOSE, 0.1), &r).ok());
  const int64_t id = r.job().id();
  ASSERT_TRUE(wait_until([&] { return get_job(*stub_, id).state() == v1::JOB_STATE_SUCCEEDED; }, seconds(10)));
  {
    grpc::ClientContext ctx;
    v1::DeleteJobRequest req;
    req.set_id(id);
    v1::DeleteJobResponse resp;
    ASSERT_TRUE(stub_->DeleteJob(&ctx, req, &resp).ok());
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(dir_.file("jobs.db").c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT state FROM job_events WHERE job_id = ? ORDER BY id", -1, &st, nullptr),
            SQLITE_OK);
  sqlite3_bind_int64(st, 1, id);
  std::vector<std::string> states;
  while (sqlite3_step(st) == SQLITE_ROW) states.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)));
  sqlite3_finalize(st);
  sqlite3_close(db);
  ASSERT_GE(states.size(), 4u);
  EXPECT_EQ(states.front(), "QUEUED");
  EXPECT_EQ(states.back(), "DELETED");

  auto again = spec(v1::REPOSE, 0.1);
  again.set_seed(7);
  ASSERT_TRUE(submit(again, &r).ok());
  EXPECT_GT(r.job().id(), id);
}

}  // namespace
}  // namespace dem::test
