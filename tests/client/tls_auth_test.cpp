// demd (demd_fake) with TLS, mutual TLS and tokens, driven by demctl as a user would:
// tokens made with `demd token add`, read by demctl from a mode-0600 file or DEM_TOKEN,
// the server verified against the test CA, and the exit codes of each refusal.
#include <sys/stat.h>

#include "dem/server/auth.hpp"
#include "test_support.hpp"

#ifndef MAKE_TEST_CERTS
#error "MAKE_TEST_CERTS must name tests/client/make_test_certs.sh"
#endif

namespace dem::test {
namespace {

// Runs `cmd` with stderr merged into the output, unless `merge_stderr` is false (then
// stderr is dropped: for commands whose stdout is a value).
CommandRun shell(const std::string& cmd, bool merge_stderr = true) {
  return merge_stderr ? run_command_merged(cmd) : run_command(cmd, "/dev/null");
}

std::string trim(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

class TlsAuthTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    certs_ = dir_->file("certs");
    const auto made = shell(std::string(MAKE_TEST_CERTS) + " " + certs_);
    ASSERT_EQ(made.code, 0) << made.out;
    const std::string db = dir_->file("tls.db");
    for (const auto& [user, role] : std::vector<std::pair<std::string, std::string>>{
             {"alice", "submitter"}, {"rita", "reader"}, {"ada", "admin"}}) {
      const auto t = shell(std::string(DEMD_FAKE_PATH) + " token add --db " + db + " --user " + user + " --role " +
                           role + " --note test", false);
      ASSERT_EQ(t.code, 0) << t.out;
      tokens_[user] = trim(t.out);
    }
    demd_ = new DemdProcess(DEMD_FAKE_PATH,
                            {"--db", db, "--listen", "127.0.0.1:0", "--tls-cert", certs_ + "/server.pem", "--tls-key",
                             certs_ + "/server.key", "--tls-client-ca", certs_ + "/ca.pem",
                             "--fake-wall-per-sim-second", "0.1"},
                            dir_->file("demd.log"));
    port_ = demd_->wait_for_port(std::chrono::milliseconds(10000));
  }
  static void TearDownTestSuite() {
    delete demd_;
    delete dir_;
  }

  void SetUp() override { ASSERT_NE(port_, 0) << read_all(dir_->file("demd.log")); }

  // A token file of the given mode.
  static std::string token_file(const std::string& user, mode_t mode) {
    const std::string path = dir_->file(user + "-" + std::to_string(mode) + ".token");
    {
      std::ofstream out(path);
      out << tokens_[user] << "\n";
    }
    chmod(path.c_str(), mode);
    return path;
  }
  static std::string tls_flags(const std::string& ca = "ca.pem", bool client_cert = true) {
    std::string f = " --ca " + certs_ + "/" + ca;
    if (client_cert) f += " --cert " + certs_ + "/client.pem --key " + certs_ + "/client.key";
    return f;
  }
  static CommandRun demctl(const std::string& args, const std::string& env = "") {
    return shell(env + " DEM_SERVER=127.0.0.1:" + std::to_string(port_) + " " + DEMCTL_PATH + " --timeout 5 " + args);
  }

  static TempDir* dir_;
  static std::string certs_;
  static std::map<std::string, std::string> tokens_;
  static DemdProcess* demd_;
  static int port_;
};

TempDir* TlsAuthTest::dir_ = nullptr;
std::string TlsAuthTest::certs_;
std::map<std::string, std::string> TlsAuthTest::tokens_;
DemdProcess* TlsAuthTest::demd_ = nullptr;
int TlsAuthTest::port_ = 0;

TEST_F(TlsAuthTest, TokenFromFileOverMutualTls) {
  const auto r = demctl("--token-file " + token_file("alice", 0600) + tls_flags() + " whoami");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("user=alice role=submitter tls=yes tokens_required=yes"), std::string::npos) << r.out;
  const auto env = demctl(tls_flags() + " whoami", "DEM_TOKEN=" + tokens_["rita"]);
  EXPECT_EQ(env.code, 0) << env.out;
  EXPECT_NE(env.out.find("user=rita role=reader"), std::string::npos) << env.out;
  // The log says TLS is on and does not warn about plaintext.
  const std::string log = read_all(dir_->file("demd.log"));
  EXPECT_NE(log.find("TLS on"), std::string::npos) << log;
  EXPECT_EQ(log.find("WARNING"), std::string::npos) << log;
}

TEST_F(TlsAuthTest, SubmitAsSubmitterThenCancelAndDeleteByRole) {
  const std::string alice = "--token-file " + token_file("alice", 0600) + tls_flags();
  const auto sub = demctl(alice + " submit repose --preset test --set sim_time=60");
  ASSERT_EQ(sub.code, 0) << sub.out;
  const std::string id = trim(sub.out);
  const auto shown = demctl(alice + " show " + id + " --format json");
  EXPECT_NE(shown.out.find("\"owner\": \"alice\""), std::string::npos) << shown.out;

  const std::string rita = "--token-file " + token_file("rita", 0600) + tls_flags();
  const auto denied = demctl(rita + " cancel " + id);
  EXPECT_EQ(denied.code, 10) << denied.out;
  EXPECT_NE(denied.out.find("needs role submitter"), std::string::npos) << denied.out;
  EXPECT_EQ(demctl(rita + " submit repose --preset test").code, 10);

  EXPECT_EQ(demctl(alice + " cancel " + id).code, 0);
  EXPECT_EQ(demctl(alice + " delete " + id).code, 10) << "deleting is for admins";
  const std::string ada = "--token-file " + token_file("ada", 0400) + tls_flags();
  const auto del = demctl(ada + " delete " + id);
  EXPECT_EQ(del.code, 0) << del.out;
  EXPECT_EQ(demctl(ada + " show " + id).code, 4);
}

TEST_F(TlsAuthTest, RefusalsHaveTheirExitCodes) {
  // No token, a wrong one, a revoked one: UNAUTHENTICATED (9).
  const auto none = demctl(tls_flags() + " list");
  EXPECT_EQ(none.code, 9) << none.out;
  EXPECT_NE(none.out.find("no bearer token"), std::string::npos) << none.out;
  EXPECT_EQ(demctl(tls_flags() + " list", "DEM_TOKEN=dem_1_" + std::string(64, '0')).code, 9);
  // A token that cannot go into a header is refused by demctl, not sent.
  const auto bad = demctl(tls_flags() + " list", "DEM_TOKEN='two words'");
  EXPECT_EQ(bad.code, 2) << bad.out;

  // A token file others can read is refused before anything is sent (2).
  const auto loose = demctl("--token-file " + token_file("alice", 0644) + tls_flags() + " whoami");
  EXPECT_EQ(loose.code, 2) << loose.out;
  EXPECT_NE(loose.out.find("mode 0644"), std::string::npos) << loose.out;

  // The client verifies the server: an untrusted CA, no client certificate for mTLS,
  // or plaintext against a TLS server never get through (3: unreachable).
  const std::string tok = "--token-file " + token_file("alice", 0600);
  EXPECT_EQ(demctl(tok + tls_flags("other-ca.pem") + " whoami").code, 3);
  EXPECT_EQ(demctl(tok + tls_flags("ca.pem", false) + " whoami").code, 3);
  EXPECT_EQ(demctl(tok + " whoami").code, 3);
  // Verifying against a name the certificate does not carry fails too.
  EXPECT_EQ(demctl(tok + tls_flags() + " --tls-server-name wrong.example whoami").code, 3);
}

TEST_F(TlsAuthTest, TokenCommandsListAndRevoke) {
  const std::string db = dir_->file("tls.db");
  auto t = shell(std::string(DEMD_FAKE_PATH) + " token add --db " + db + " --user tmp --role reader", false);
  ASSERT_EQ(t.code, 0);
  const std::string token = trim(t.out);
  const auto parsed = server::parse_token(token);
  ASSERT_TRUE(parsed.has_value());
  EXPECT_EQ(demctl(tls_flags() + " whoami", "DEM_TOKEN=" + token).code, 0);
  const auto list = shell(std::string(DEMD_FAKE_PATH) + " token list --db " + db);
  EXPECT_EQ(list.code, 0);
  EXPECT_NE(list.out.find("tmp"), std::string::npos) << list.out;
  EXPECT_EQ(list.out.find(parsed->secret), std::string::npos) << "secrets are never listed";
  EXPECT_EQ(shell(std::string(DEMD_FAKE_PATH) + " token revoke --db " + db + " " + std::to_string(parsed->id)).code, 0);
  EXPECT_EQ(demctl(tls_flags() + " whoami", "DEM_TOKEN=" + token).code, 9);
}

TEST(InsecureMode, OnlyWhenAskedAndWithWarnings) {
  TempDir dir;
  // Neither TLS nor --plaintext: demd refuses to start and says what to do.
  DemdProcess refused(DEMD_FAKE_PATH, {"--db", dir.file("a.db"), "--listen", "127.0.0.1:0"}, dir.file("a.log"));
  EXPECT_EQ(refused.wait_exit(std::chrono::milliseconds(10000)), 1);
  EXPECT_NE(read_all(dir.file("a.log")).find("--plaintext"), std::string::npos) << read_all(dir.file("a.log"));

  DemdProcess insecure(DEMD_FAKE_PATH, {"--db", dir.file("b.db"), "--listen", "127.0.0.1:0", "--insecure"},
                       dir.file("b.log"));
  ASSERT_NE(insecure.wait_for_port(std::chrono::milliseconds(10000)), 0);
  const std::string log = read_all(dir.file("b.log"));
  EXPECT_NE(log.find("WARNING: serving WITHOUT TLS"), std::string::npos) << log;
  EXPECT_NE(log.find("WARNING: authentication is OFF"), std::string::npos) << log;

  // Tokens without TLS: allowed with --plaintext, warned about too.
  DemdProcess tokens_plain(DEMD_FAKE_PATH, {"--db", dir.file("c.db"), "--listen", "127.0.0.1:0", "--plaintext"},
                           dir.file("c.log"));
  ASSERT_NE(tokens_plain.wait_for_port(std::chrono::milliseconds(10000)), 0);
  EXPECT_NE(read_all(dir.file("c.log")).find("no valid tokens"), std::string::npos) << read_all(dir.file("c.log"));
}

}  // namespace
}  // namespace dem::test
