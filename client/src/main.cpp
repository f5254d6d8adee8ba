// demctl: the command-line client of demd. main() parses the global options (server,
// format, credentials), connects, and runs the one command chosen from the command table
// (session.hpp; the commands are in job_commands.cpp and data_commands.cpp).
// Exit codes (stable, for scripts): session.hpp and docs/service.md.
#include <grpcpp/grpcpp.h>
#include <sys/stat.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>

#include "dem/text.hpp"
#include "dem/v1/service.grpc.pb.h"
#include "session.hpp"

namespace {

namespace v1 = dem::v1;
using dem::client::Format;
using dem::client::kExitOk;
using dem::client::kExitUsage;

constexpr const char* kDefaultServer = "localhost:50051";
constexpr int kMaxReceiveBytes = 256 * 1024 * 1024;

struct Global {
  std::string server;
  double timeout_s = 30;
  std::string format = "table";
  // Credentials: the token from DEM_TOKEN or from a mode-0600 file; TLS verifies the
  // server against --ca (or the system's roots), optionally with a client certificate.
  std::string token_file;
  std::string token;
  bool tls = false;
  std::string ca, cert, key, server_name;
  Format fmt() const { return format == "csv" ? Format::kCsv : format == "json" ? Format::kJson : Format::kTable; }
};

int report(const grpc::Status& st, const Global& g) {
  if (st.error_code() == grpc::StatusCode::UNAVAILABLE || st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED)
    std::cerr << "demctl: cannot reach demd at " << g.server << ": " << st.error_message() << "\n";
  else
    std::cerr << "demctl: " << st.error_message() << "\n";
  return dem::client::exit_for(st);
}

bool read_text(const std::string& path, std::string& out, std::string& why) {
  std::ifstream in(path);
  if (!in) {
    why = "cannot read " + path;
    return false;
  }
  std::stringstream ss;
  ss << in.rdbuf();
  out = ss.str();
  return true;
}

// The token from a file that only its owner may read (mode 0600 or 0400), or why not.
bool read_token_file(const std::string& path, std::string& token, std::string& why) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0) {
    why = "cannot read the token file " + path;
    return false;
  }
  if ((st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    why = "the token file " + path + " has mode " + mode + "; it must be readable by you alone (chmod 600 " + path +
          ")";
    return false;
  }
  if (!read_text(path, token, why)) return false;
  while (!token.empty() && (token.back() == '\n' || token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.empty()) {
    why = "the token file " + path + " is empty";
    return false;
  }
  return true;
}

bool is_loopback(const std::string& server) {
  for (const char* p : {"localhost:", "127.", "[::1]:", "unix:"})
    if (server.rfind(p, 0) == 0) return true;
  return false;
}

// Channel credentials from the TLS options, or why not.
std::shared_ptr<grpc::ChannelCredentials> channel_credentials(const Global& g, std::string& why) {
  if (!g.tls) return grpc::InsecureChannelCredentials();
  grpc::SslCredentialsOptions opt;
  if (!g.ca.empty() && !read_text(g.ca, opt.pem_root_certs, why)) return nullptr;
  if (g.cert.empty() != g.key.empty()) {
    why = "give both --cert and --key for a client certificate";
    return nullptr;
  }
  if (!g.cert.empty()) {
    if (!read_text(g.cert, opt.pem_cert_chain, why) || !read_text(g.key, opt.pem_private_key, why)) return nullptr;
  }
  return grpc::SslCredentials(opt);
}

class Client {
 public:
  explicit Client(const Global& g, std::shared_ptr<grpc::ChannelCredentials> creds) : g_(g) {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(kMaxReceiveBytes);
    if (g.tls && !g.server_name.empty()) args.SetSslTargetNameOverride(g.server_name);
    stub_ = v1::DemService::NewStub(grpc::CreateCustomChannel(g.server, creds, args));
  }
  std::unique_ptr<grpc::ClientContext> ctx(bool deadline = true) const {
    auto c = std::make_unique<grpc::ClientContext>();
    if (!g_.token.empty()) c->AddMetadata("authorization", "Bearer " + g_.token);
    if (deadline)
      c->set_deadline(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<int64_t>(g_.timeout_s * 1000)));
    return c;
  }
  v1::DemService::Stub& stub() { return *stub_; }

 private:
  const Global& g_;
  std::unique_ptr<v1::DemService::Stub> stub_;
};

}  // namespace

int main(int argc, char** argv) {
  Global g;
  if (const char* env = std::getenv("DEM_SERVER"); env != nullptr && *env != '\0') g.server = env;
  if (g.server.empty()) g.server = kDefaultServer;

  CLI::App app{"demctl: client of the DEM job service (demd)"};
  app.require_subcommand(1);
  app.fallthrough();
  app.add_option("--server", g.server, "demd address (env DEM_SERVER)")->capture_default_str();
  app.add_option("--timeout", g.timeout_s, "seconds per call")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--format", g.format, "output: table, csv or json")
      ->check(CLI::IsMember({"table", "csv", "json"}))
      ->capture_default_str();
  if (const char* env = std::getenv("DEM_TOKEN_FILE"); env != nullptr) g.token_file = env;
  if (const char* env = std::getenv("DEM_CA"); env != nullptr && *env != '\0') g.ca = env;
  if (const char* env = std::getenv("DEM_CERT"); env != nullptr) g.cert = env;
  if (const char* env = std::getenv("DEM_KEY"); env != nullptr) g.key = env;
  if (const char* env = std::getenv("DEM_TLS"); env != nullptr && std::string(env) == "1") g.tls = true;
  app.add_option("--token-file", g.token_file, "file holding the bearer token, mode 0600 (env DEM_TOKEN_FILE; "
                                               "or the token itself in env DEM_TOKEN)");
  app.add_flag("--tls", g.tls, "use TLS, verifying the server against the system's CAs or --ca (env DEM_TLS=1)");
  app.add_option("--ca", g.ca, "PEM CA that signed the server's certificate; implies --tls (env DEM_CA)");
  app.add_option("--cert", g.cert, "PEM client certificate for mutual TLS (env DEM_CERT)");
  app.add_option("--key", g.key, "PEM key of --cert (env DEM_KEY)");
  app.add_option("--tls-server-name", g.server_name, "name to verify in the server's certificate (default: host of --server)");

  auto commands = dem::client::all_commands();
  std::vector<CLI::App*> subs;
  for (auto& cmd : commands) {
    subs.push_back(app.add_subcommand(cmd->name(), cmd->help()));
    cmd->add_options(*subs.back());
  }
  // Every text demctl sends is a protobuf string, which must be UTF-8: an argument that is
  // not used to fail in serialisation with an empty message. Refused here, by its flag.
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg(argv[i]);
    if (const auto bad = dem::text::first_invalid_utf8(arg)) {
      const bool value_of_flag = i > 1 && argv[i - 1][0] == '-' && arg.rfind("-", 0) != 0;
      const std::string_view flag = arg.rfind("--", 0) == 0 ? arg.substr(0, arg.find('=')) : std::string_view{};
      std::cerr << "demctl: " << (value_of_flag ? "the value of " + std::string(argv[i - 1])
                                  : !flag.empty() ? "the value of " + std::string(flag)
                                                  : "argument " + std::to_string(i))
                << " is not valid UTF-8 (byte " << *bad + 1 << "): names, tags, owners and sources are UTF-8 text\n";
      return kExitUsage;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? kExitOk : kExitUsage;
  }

  if (!g.ca.empty() || !g.cert.empty()) g.tls = true;
  if (!g.token_file.empty()) {
    std::string why;
    if (!read_token_file(g.token_file, g.token, why)) {
      std::cerr << "demctl: " << why << "\n";
      return kExitUsage;
    }
  } else if (const char* env = std::getenv("DEM_TOKEN"); env != nullptr && *env != '\0') {
    g.token = env;
  }
  for (const char c : g.token) {
    if (c < 0x21 || c > 0x7e) {
      std::cerr << "demctl: the token contains spaces or other characters a header cannot carry; "
                   "check DEM_TOKEN / the token file\n";
      return kExitUsage;
    }
  }
  if (!g.token.empty() && !g.tls && !is_loopback(g.server))
    std::cerr << "demctl: warning: sending the token to " << g.server << " without TLS (use --tls / --ca)\n";
  std::string why;
  auto creds = channel_credentials(g, why);
  if (!creds) {
    std::cerr << "demctl: " << why << "\n";
    return kExitUsage;
  }
  Client c(g, creds);
  dem::client::Connection conn{c.stub(), [&c](bool deadline) { return c.ctx(deadline); },
                               [&g](const grpc::Status& st) { return report(st, g); }, g.server, g.fmt()};
  std::string cmdline;
  for (int i = 0; i < argc; ++i) cmdline += (i ? " " : "") + std::string(argv[i]);
  dem::client::Session session{conn, !g.token.empty(), cmdline};
  for (std::size_t i = 0; i < commands.size(); ++i)
    if (*subs[i]) return commands[i]->run(session);
  return kExitUsage;
}
