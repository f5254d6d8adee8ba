#include "dem/server/server.hpp"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <fcntl.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <thread>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>
#include <sstream>
#include <vector>

#include "dem/server/log.hpp"
#include "service.hpp"

namespace dem::server {
namespace {

// Results of a whole sweep with series can be large; requests stay at gRPC's 4 MiB.
constexpr int kMaxSendBytes = 256 * 1024 * 1024;
// Time given to open calls (watch streams) to end during shutdown.
constexpr auto kShutdownGrace = std::chrono::seconds(2);

// demrun in the directory of the running binary, else "demrun" (found through PATH on
// the compute node).
std::string default_demrun() {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const auto candidate = self.parent_path() / "demrun";
    if (std::filesystem::exists(candidate, ec)) return candidate.string();
  }
  return "demrun";
}

Result<std::string> read_pem(const std::string& path, const char* flag) {
  std::ifstream in(path);
  if (!in) return invalid(flag, "cannot read " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  if (ss.str().find("-----BEGIN") == std::string::npos) return invalid(flag, path + " is not a PEM file");
  return ss.str();
}

// Undoes what a start that failed half-way created: a directory or database file that did
// not exist before the start is removed again, so a failed start leaves nothing behind.
class CreatedOnFailure {
 public:
  void note_if_missing(const std::string& path) {
    std::error_code ec;
    if (!path.empty() && !std::filesystem::exists(path, ec)) created_.push_back(path);
  }
  void keep() { created_.clear(); }
  ~CreatedOnFailure() {
    for (auto it = created_.rbegin(); it != created_.rend(); ++it) {
      std::error_code ec;
      for (const char* suffix : {"", "-wal", "-shm", "-journal", ".lock"}) {
        const std::string p = *it + suffix;
        if (std::filesystem::is_directory(p, ec)) {
          std::filesystem::remove(p, ec);  // only when empty: never someone's files
        } else {
          std::filesystem::remove(p, ec);
        }
      }
    }
  }

 private:
  std::vector<std::string> created_;
};

// One demd per database: a second one would take the first's RUNNING jobs for a crash's,
// requeue them and run them twice, and through a hard link (its own WAL) lose confirmed
// writes. So the lock is on the database file itself, an advisory flock the kernel holds
// per file, not per name: a symlink, a hard link or a deleted "<db>.lock" reach the same
// lock. The kernel drops it when the holder dies, so a crash never leaves the database
// locked. "<db>.lock" is still taken too, so a demd of an older version sees this one.
// (flock and SQLite's own fcntl locks are independent; the descriptor stays open until the
// store has closed, so closing it never drops SQLite's.)
class DatabaseLock {
 public:
  DatabaseLock() = default;
  DatabaseLock(const DatabaseLock&) = delete;
  DatabaseLock& operator=(const DatabaseLock&) = delete;
  ~DatabaseLock() {
    for (int fd : fds_) ::close(fd);
  }

  Status take(const std::string& db_path) {
    if (db_path.empty() || db_path == ":memory:") return Status{};
    struct stat st {};
    if (::stat(db_path.c_str(), &st) == 0) {
      if (!S_ISREG(st.st_mode))
        return Error{Error::Code::kFailedPrecondition, "db", db_path + " is not a regular file"};
      // Refused at start, not served: root could write it anyway, and a server that reports
      // SERVING while every write fails loses what it is sent.
      if ((st.st_mode & (S_IWUSR | S_IWGRP | S_IWOTH)) == 0 || ::access(db_path.c_str(), W_OK) != 0)
        return Error{Error::Code::kFailedPrecondition, "db",
                     db_path + " is read-only (mode " + octal(st.st_mode & 07777) +
                         "): demd writes its queue and results there; give it a writable database"};
    }
    const std::string dir = std::filesystem::path(db_path).parent_path().string();
    if (::access(dir.empty() ? "." : dir.c_str(), W_OK) != 0)
      return Error{Error::Code::kFailedPrecondition, "db",
                   "the folder of " + db_path + " is not writable (SQLite keeps its journal beside the database)"};
    for (const std::string& path : {db_path, db_path + ".lock"}) {
      const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
      if (fd < 0)
        return Error{Error::Code::kFailedPrecondition, "db", "cannot open " + path + ": " + std::strerror(errno)};
      if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
        const int err = errno;
        ::close(fd);
        if (err == EWOULDBLOCK)
          return Error{Error::Code::kFailedPrecondition, "db",
                       "another demd is serving " + db_path + " (it holds the lock on " + path +
                           ", the same file under any name or link); stop it first, or give this one its own --db"};
        return Error{Error::Code::kFailedPrecondition, "db", "cannot lock " + path + ": " + std::strerror(err)};
      }
      fds_.push_back(fd);
    }
    return Status{};
  }

 private:
  static std::string octal(unsigned mode) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%04o", mode);
    return buf;
  }
  std::vector<int> fds_;
};

}  // namespace

bool is_loopback_listen_address(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0) return true;
  std::string host = listen;
  if (!host.empty() && host.front() == '[') {
    const auto close = host.find(']');
    if (close == std::string::npos) return false;
    host = host.substr(1, close - 1);
  } else if (const auto colon = host.rfind(':'); colon != std::string::npos) {
    host = host.substr(0, colon);
  }
  if (host == "localhost" || host == "::1" || host == "ip6-localhost") return true;
  // 127.0.0.0/8, written as four decimal parts.
  unsigned a = 0, b = 0, c = 0, d = 0;
  char tail = 0;
  return std::sscanf(host.c_str(), "%u.%u.%u.%u%c", &a, &b, &c, &d, &tail) == 4 && a == 127 && b < 256 && c < 256 &&
         d < 256;
}

// The PEM files' content, checked as OpenSSL reads it, so that a bad one is refused naming
// its flag (gRPC would only fail to listen): a certificate (chain) that parses, a private
// key that parses and belongs to it, a CA of certificates.
Status check_tls_content(const TlsFiles& f, const ServerConfig& c) {
  auto certificates = [](const std::string& pem) {
    std::unique_ptr<BIO, decltype(&BIO_free)> bio(BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size())), BIO_free);
    std::vector<std::unique_ptr<X509, decltype(&X509_free)>> out;
    while (bio) {
      X509* x = PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr);
      if (x == nullptr) break;
      out.emplace_back(x, X509_free);
    }
    ERR_clear_error();
    return out;
  };
  const auto chain = certificates(f.cert);
  if (chain.empty()) return invalid("tls_cert", c.tls_cert + " holds no certificate OpenSSL can read");
  std::unique_ptr<BIO, decltype(&BIO_free)> kb(BIO_new_mem_buf(f.key.data(), static_cast<int>(f.key.size())), BIO_free);
  std::unique_ptr<EVP_PKEY, decltype(&EVP_PKEY_free)> key(
      kb ? PEM_read_bio_PrivateKey(kb.get(), nullptr, nullptr, nullptr) : nullptr, EVP_PKEY_free);
  ERR_clear_error();
  if (!key) return invalid("tls_key", c.tls_key + " holds no private key OpenSSL can read (encrypted keys are not read)");
  if (X509_check_private_key(chain.front().get(), key.get()) != 1) {
    ERR_clear_error();
    return invalid("tls_key", c.tls_key + " is not the private key of the certificate in " + c.tls_cert);
  }
  if (!c.tls_client_ca.empty() && certificates(f.client_ca).empty())
    return invalid("tls_client_ca", c.tls_client_ca + " holds no certificate OpenSSL can read");
  return {};
}

Result<TlsFiles> read_tls_files(const ServerConfig& c) {
  TlsFiles f;
  if (c.tls_cert.empty() != c.tls_key.empty())
    return invalid(c.tls_cert.empty() ? "tls_cert" : "tls_key", "give both --tls-cert and --tls-key");
  if (c.tls_cert.empty()) {
    if (!c.tls_client_ca.empty()) return invalid("tls_client_ca", "--tls-client-ca needs --tls-cert and --tls-key");
    return f;
  }
  auto cert = read_pem(c.tls_cert, "tls_cert");
  if (!cert.ok()) return cert.error();
  auto key = read_pem(c.tls_key, "tls_key");
  if (!key.ok()) return key.error();
  f.cert = *cert;
  f.key = *key;
  if (!c.tls_client_ca.empty()) {
    auto ca = read_pem(c.tls_client_ca, "tls_client_ca");
    if (!ca.ok()) return ca.error();
    f.client_ca = *ca;
  }
  if (auto st = check_tls_content(f, c); !st.ok()) return st.error();
  return f;
}

struct DemServer::Impl {
  DatabaseLock db_lock;  // first: released after everything else has closed
  ServerConfig config;
  std::unique_ptr<JobExecutor> executor;
  std::unique_ptr<Store> store;
  JobHub hub;
  std::unique_ptr<WorkerPool> pool;
  std::unique_ptr<DemServiceImpl> service;
  std::unique_ptr<grpc::Server> server;
  int port = 0;
  std::once_flag shutdown_once;
};

DemServer::DemServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

DemServer::~DemServer() { shutdown(); }

int DemServer::port() const { return impl_->port; }

Result<std::unique_ptr<DemServer>> DemServer::start(const ServerConfig& config,
                                                      std::unique_ptr<JobExecutor> executor) {
  CreatedOnFailure created;  // declared first: it runs after the store has closed
  auto impl = std::make_unique<Impl>();
  impl->config = config;
  if (impl->config.checkpoint_dir.empty()) impl->config.checkpoint_dir = config.db_path + ".checkpoints";
  if (impl->config.files_dir.empty()) impl->config.files_dir = config.db_path + ".files";
  impl->config.files_dir = std::filesystem::absolute(impl->config.files_dir).string();
  // Transport first: refuse to start half-configured before touching anything.
  auto tls = read_tls_files(config);
  if (!tls.ok()) return tls.error();
  if (tls->cert.empty() && !config.plaintext) {
    return Error{Error::Code::kFailedPrecondition, "tls_cert",
                        "no TLS certificate: give --tls-cert and --tls-key, or --plaintext to serve without TLS"};
  }
  // Without tokens every caller is admin, and without TLS tokens cross the wire in clear
  // text: neither is allowed where other machines can reach the port.
  if (!is_loopback_listen_address(config.listen)) {
    if (config.no_auth) {
      return Error{Error::Code::kFailedPrecondition, "listen",
                          "--no-auth (or --insecure) would make everyone who can reach " + config.listen +
                              " an admin; it is allowed only on a loopback address (127.0.0.1, [::1], localhost)"};
    }
    if (tls->cert.empty() && !config.allow_plaintext_network) {
      return Error{Error::Code::kFailedPrecondition, "listen",
                          "--plaintext on " + config.listen +
                              " sends tokens in clear text over the network; use TLS (--tls-cert, --tls-key), a "
                              "loopback address, or --allow-plaintext-network behind a TLS-terminating proxy"};
    }
  }
  created.note_if_missing(impl->config.checkpoint_dir);
  created.note_if_missing(impl->config.files_dir);
  created.note_if_missing(config.db_path);
  std::error_code ec;
  std::filesystem::create_directories(impl->config.checkpoint_dir, ec);
  if (ec) {
    return Error{Error::Code::kFailedPrecondition, "checkpoint_dir",
                        "cannot create " + impl->config.checkpoint_dir + ": " + ec.message()};
  }
  std::filesystem::create_directories(impl->config.files_dir, ec);
  if (ec) {
    return Error{Error::Code::kFailedPrecondition, "files_dir",
                        "cannot create " + impl->config.files_dir + ": " + ec.message()};
  }
  if (config.executor == "slurm") {
    if (impl->config.slurm.work_dir.empty()) impl->config.slurm.work_dir = config.db_path + ".slurm";
    if (impl->config.slurm.demrun.empty()) impl->config.slurm.demrun = default_demrun();
    impl->config.slurm.work_dir = std::filesystem::absolute(impl->config.slurm.work_dir).string();
    created.note_if_missing(impl->config.slurm.work_dir);
    std::filesystem::create_directories(impl->config.slurm.work_dir, ec);
    if (ec) {
      return Error{Error::Code::kFailedPrecondition, "slurm_work_dir",
                          "cannot create " + impl->config.slurm.work_dir + ": " + ec.message()};
    }
    impl->config.workers = impl->config.slurm_max_jobs;
    executor = make_slurm_executor(std::move(executor), impl->config.slurm);
  } else if (config.executor != "local") {
    return invalid("executor", "unknown executor \"" + config.executor + "\" (local or slurm)");
  }
  impl->executor = std::move(executor);
  if (Status locked = impl->db_lock.take(config.db_path); !locked.ok()) return locked.error();
  auto store = Store::open(config.db_path, impl->executor->physics_version());
  if (!store.ok()) return store.error();
  impl->store = std::move(*store);

  // OpenMP threads spin while they wait at a barrier, so more threads than cores slows
  // every running job by orders of magnitude. By default the workers share the cores.
  int threads_per_job = impl->config.threads_per_job;
  if (impl->config.executor == "local") {
    const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    if (threads_per_job == 0) threads_per_job = std::max(1, cores / impl->config.workers);
    if (impl->config.workers * threads_per_job > cores) {
      log_line("warning: " + std::to_string(impl->config.workers) + " workers x " + std::to_string(threads_per_job) +
               " threads per job exceed the " + std::to_string(cores) +
               " cores: jobs running at once will slow each other down badly");
    }
  }
  PoolConfig pc{impl->config.workers,         threads_per_job,
                impl->config.checkpoint_dir,  impl->config.checkpoint_interval_s,
                impl->config.progress_interval_s, impl->config.files_dir};
  impl->pool = std::make_unique<WorkerPool>(*impl->store, *impl->executor, impl->hub, pc);

  // Jobs a crash left RUNNING go back to the queue before any worker starts.
  auto recovered = impl->store->recover_running("server restarted; requeued");
  if (!recovered.ok()) return recovered.error();
  for (const auto& r : *recovered) {
    if (!r.cluster_job_id.empty()) {
      log_line("job " + std::to_string(r.id) + ": was RUNNING (attempt " + std::to_string(r.attempts) +
               ") as Slurm job " + r.cluster_job_id + " when the server stopped; will follow it again" +
               (config.executor == "slurm" ? "" : " -- but this demd runs jobs locally and will run it here"));
      continue;
    }
    const std::string ckpt = impl->pool->checkpoint_path(r.id);
    const bool has_ckpt = !ckpt.empty() && std::filesystem::exists(ckpt);
    log_line("job " + std::to_string(r.id) + ": was RUNNING (attempt " + std::to_string(r.attempts) +
             ") when the server stopped; " +
             (has_ckpt ? "will resume from checkpoint " + ckpt : "no checkpoint, will restart from the beginning"));
  }

  // A demd killed between storing a result and removing the job's cluster folder left it
  // behind; the result is safe in the database, so the folder goes now. A FAILED job's
  // folder stays: its error message points there for the logs.
  int removed = 0;
  for (const int64_t id : impl->executor->kept_jobs()) {
    const auto job = impl->store->get_job(id);
    if (job.ok() && job->state() != v1::JOB_STATE_SUCCEEDED && job->state() != v1::JOB_STATE_CANCELLED) continue;
    if (!job.ok() && job.error().code != Error::Code::kNotFound) continue;
    impl->executor->release(id);
    ++removed;
  }
  if (removed > 0)
    log_line("removed " + std::to_string(removed) + " cluster job folder(s) of finished or deleted jobs left by an earlier demd");

  impl->service = std::make_unique<DemServiceImpl>(impl->config, *impl->store, *impl->pool, impl->hub,
                                                   *impl->executor);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  std::shared_ptr<grpc::ServerCredentials> creds;
  if (tls->cert.empty()) {
    creds = grpc::InsecureServerCredentials();
  } else {
    grpc::SslServerCredentialsOptions opt(tls->client_ca.empty()
                                              ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                              : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    opt.pem_root_certs = tls->client_ca;
    opt.pem_key_cert_pairs.push_back({tls->key, tls->cert});
    creds = grpc::SslServerCredentials(opt);
  }
  // One server a port: with SO_REUSEPORT (gRPC's default on Linux) a second demd would
  // start on a port another holds and the kernel would split the clients between two databases.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.AddListeningPort(config.listen, creds, &impl->port);
  builder.RegisterService(impl->service.get());
  builder.SetMaxSendMessageSize(kMaxSendBytes);
  impl->server = builder.BuildAndStart();
  if (!impl->server || impl->port == 0) {
    return Error{Error::Code::kFailedPrecondition, "listen", "cannot listen on " + config.listen};
  }
  created.keep();
  impl->pool->start();
  if (tls->cert.empty()) {
    log_line("WARNING: serving WITHOUT TLS (--plaintext): tokens, specs and results cross the network in "
             "clear text; use this only on loopback or a trusted network");
  } else {
    log_line(std::string("TLS on with ") + config.tls_cert +
             (tls->client_ca.empty() ? "" : "; clients must present a certificate signed by " + config.tls_client_ca));
  }
  if (config.no_auth) {
    log_line("WARNING: authentication is OFF (--no-auth): anyone who can reach " + config.listen +
             " may submit, cancel and delete jobs");
  } else {
    auto tokens = impl->store->count_valid_tokens();
    if (tokens.ok() && *tokens == 0)
      log_line("WARNING: no valid tokens in " + config.db_path +
               ": every call will be refused as UNAUTHENTICATED; create one with `demd token add`");
    else if (tokens.ok())
      log_line("bearer tokens required (" + std::to_string(*tokens) + " valid)");
  }
  if (config.user_active_bound() > 0 || config.user_particle_steps > 0) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "per-user bounds: %lld active jobs, %.3g particle-steps per %g h",
                  static_cast<long long>(config.user_active_bound()), config.user_particle_steps,
                  config.user_budget_window_h);
    log_line(buf);
  }
  log_line("jobs run " + (config.executor == "slurm" ? "through " + impl->executor->describe() : std::string("locally")));
  log_line("listening on " + config.listen + " (port " + std::to_string(impl->port) + "), database " +
           config.db_path + ", " + std::to_string(impl->config.workers) + " worker(s)" +
           (default_executor_is_real() ? "" : "; built without dem_jobs"));
  return std::unique_ptr<DemServer>(new DemServer(std::move(impl)));
}

void DemServer::shutdown() {
  if (!impl_) return;
  std::call_once(impl_->shutdown_once, [this] {
    log_line("shutting down: no new work, checkpointing running jobs");
    impl_->service->stop_taking_work();
    if (auto* health = impl_->server->GetHealthCheckService()) health->SetServingStatus(false);
    impl_->pool->shutdown();
    impl_->server->Shutdown(std::chrono::system_clock::now() + kShutdownGrace);
    impl_->server->Wait();
    log_line("stopped");
  });
}

int RunServer(const ServerConfig& config, std::unique_ptr<JobExecutor> executor) {
  // Block the stop signals before any thread exists, so every thread inherits the mask
  // and the signal is taken only by sigwait below, outside any handler.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  signal(SIGPIPE, SIG_IGN);

  auto server = DemServer::start(config, std::move(executor));
  if (!server.ok()) {
    log_line("cannot start: " + server.error().to_string());
    return 1;
  }
  int sig = 0;
  sigwait(&stop_signals, &sig);
  log_line(std::string("received ") + (sig == SIGTERM ? "SIGTERM" : "SIGINT"));
  (*server)->shutdown();
  return 0;
}

namespace {

std::string utc_text(int64_t unix_ms) {
  if (unix_ms == 0) return "-";
  const std::time_t t = unix_ms / 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace

int DemdMain(int argc, char** argv, const std::function<std::unique_ptr<JobExecutor>()>& make_executor,
             const std::function<void(CLI::App&)>& extra_flags) {
  ServerConfig config;
  CLI::App app{"demd: DEM job service (gRPC, SQLite queue and result database)"};
  app.fallthrough();
  add_server_flags(app, config);
  if (extra_flags) extra_flags(app);

  auto* token = app.add_subcommand("token", "manage bearer tokens in the database (also while demd runs)");
  token->require_subcommand(1);
  std::string user, role = "reader", note;
  double expires_days = 0;
  int64_t token_id = 0;
  auto* add = token->add_subcommand("add", "create a token; prints it once (only its hash is stored)");
  add->add_option("--user", user, "who the token is for")->required();
  add->add_option("--role", role, "reader, submitter or admin")
      ->check(CLI::IsMember({"reader", "submitter", "admin"}))
      ->capture_default_str();
  add->add_option("--expires-days", expires_days, "days until it stops working (0 = never)")
      ->check(CLI::NonNegativeNumber);
  add->add_option("--note", note, "free text, e.g. where the token is used");
  auto* list = token->add_subcommand("list", "list tokens (never their secrets)");
  auto* revoke = token->add_subcommand("revoke", "revoke a token by id; takes effect at the next call");
  revoke->add_option("id", token_id, "token id (the number in dem_<id>_...)")->required();
  CLI11_PARSE(app, argc, argv);

  if (*token) {
    auto store = Store::open(config.db_path);
    if (!store.ok()) {
      std::cerr << "demd token: " << store.error().to_string() << "\n";
      return 1;
    }
    if (*add) {
      if (user.empty() || user.size() > 64) {
        std::cerr << "demd token add: --user must be 1..64 characters\n";
        return 2;
      }
      const int64_t expires =
          expires_days > 0 ? now_unix_ms() + static_cast<int64_t>(expires_days * 86400.0 * 1000.0) : 0;
      auto t = (*store)->add_token(user, *parse_role(role), expires, note);
      if (!t.ok()) {
        std::cerr << "demd token add: " << t.error().to_string() << "\n";
        return 1;
      }
      std::cout << *t << "\n";
      std::cerr << "demd token add: token for " << user << " (" << role
                << "); it is shown only now. Give it to demctl in a mode-0600 file (DEM_TOKEN_FILE) or DEM_TOKEN.\n";
      return 0;
    }
    if (*list) {
      auto tokens = (*store)->list_tokens();
      if (!tokens.ok()) {
        std::cerr << "demd token list: " << tokens.error().to_string() << "\n";
        return 1;
      }
      std::printf("%-6s %-20s %-10s %-21s %-21s %-21s %s\n", "id", "user", "role", "created", "expires", "revoked",
                  "note");
      for (const auto& t : *tokens)
        std::printf("%-6lld %-20s %-10s %-21s %-21s %-21s %s\n", static_cast<long long>(t.id), t.user.c_str(),
                    t.role.c_str(), utc_text(t.created_unix_ms).c_str(), utc_text(t.expires_unix_ms).c_str(),
                    utc_text(t.revoked_unix_ms).c_str(), t.note.c_str());
      return 0;
    }
    if (*revoke) {
      auto r = (*store)->revoke_token(token_id);
      if (!r.ok()) {
        std::cerr << "demd token revoke: " << r.error().to_string() << "\n";
        return 1;
      }
      if (!*r) {
        std::cerr << "demd token revoke: no valid token " << token_id << "\n";
        return 4;
      }
      std::cerr << "demd token revoke: token " << token_id << " revoked\n";
      return 0;
    }
  }
  return RunServer(config, make_executor());
}

}  // namespace dem::server
