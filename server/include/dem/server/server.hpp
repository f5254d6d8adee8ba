#pragma once
// demd: the gRPC job service over the SQLite queue and the worker pool.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "dem/server/job_executor.hpp"
#include "dem/server/errors.hpp"
#include "dem/server/slurm_executor.hpp"

namespace CLI {
class App;
}

namespace dem::server {

// Whether a listen address (host:port, [v6]:port or unix:path) can be reached only from
// this machine: 127.0.0.0/8, ::1, localhost or a Unix socket.
bool is_loopback_listen_address(const std::string& listen);

struct ServerConfig {
  std::string db_path = "demd.db";
  std::string listen = "127.0.0.1:50051";
  int workers = 1;
  int threads_per_job = 0;            // 0 = the cores shared among the workers (local executor)
  int64_t max_queued = 10000;         // RESOURCE_EXHAUSTED beyond this many queued jobs
  int max_sweep_jobs = 1000;          // INVALID_ARGUMENT for larger sweeps
  double max_job_particle_steps = 2e12;  // INVALID_ARGUMENT above: a job's most possible
                                        // particles x steps (jobs::estimate_cost); paper
                                        // presets need at most 6.1e11 (repose)
  int64_t max_particles = 2000000;    // INVALID_ARGUMENT when a resolved spec asks for more
                                      // (repose: max_particles; feeders: estimated from the volume)
  std::string checkpoint_dir;         // "" = <db>.checkpoints
  std::string files_dir;              // "" = <db>.files: each job's snapshots, job-<id>/
  double max_job_file_bytes = 4e9;    // INVALID_ARGUMENT above: a job's most possible
                                      // snapshot bytes (jobs::estimate_cost)
  double checkpoint_interval_s = 60;
  double progress_interval_s = 1.0;

  // Where jobs run: "local" (the worker pool runs them in this process) or "slurm"
  // (each job is an sbatch of demrun; see SlurmConfig).
  std::string executor = "local";
  SlurmConfig slurm;                  // work_dir "" = <db>.slurm, demrun "" = next to demd
  int slurm_max_jobs = 100;           // jobs demd keeps on the cluster at once

  // Transport and callers. Without TLS or without tokens the server starts only when
  // told so (plaintext / no_auth) and then says so in its log.
  std::string tls_cert;               // PEM server certificate (chain)
  std::string tls_key;                // PEM private key
  std::string tls_client_ca;          // PEM CA: clients must present a certificate it signed
  bool plaintext = false;             // serve without TLS
  bool no_auth = false;               // accept calls without a bearer token (everyone is admin)
  bool allow_plaintext_network = false;  // --plaintext on an address other than loopback

  // Per-user bounds, so that one user's sweep cannot starve the lab (0 = none).
  int64_t user_max_active = -1;       // QUEUED + RUNNING jobs per user; -1: user_active_bound()'s default
  double user_particle_steps = 0;     // particle-steps per user per window
  double user_budget_window_h = 24;

  // The per-user bound in force: as set, or by default half of max_queued on a server with
  // users (tokens), so that one of them cannot fill the queue; none without authentication
  // (one user: the queue is theirs).
  int64_t user_active_bound() const {
    if (user_max_active >= 0) return user_max_active;
    return no_auth ? 0 : (max_queued > 1 ? max_queued / 2 : 1);
  }
};

// Reads the PEM files named in `config` (errors name the flag).
struct TlsFiles {
  std::string cert, key, client_ca;
};
Result<TlsFiles> read_tls_files(const ServerConfig& config);

// Adds demd's flags (and --config FILE, TOML/INI with the same keys) to `app`.
void add_server_flags(CLI::App& app, ServerConfig& config);

class DemServer {
 public:
  // Opens the database, requeues jobs a crash left RUNNING, starts the workers and
  // listens. config.listen may end in ":0" to pick a free port (see port()).
  static Result<std::unique_ptr<DemServer>> start(const ServerConfig& config,
                                                    std::unique_ptr<JobExecutor> executor);
  ~DemServer();
  int port() const;
  // Stops taking work, checkpoints and requeues running jobs, closes the listener.
  void shutdown();

  struct Impl;

 private:
  explicit DemServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Runs until SIGTERM or SIGINT, then shuts down cleanly. Returns the process exit code.
// With config.executor == "slurm" the executor keeps validation and runs go to Slurm.
int RunServer(const ServerConfig& config, std::unique_ptr<JobExecutor> executor);

// demd's command line: the server, or `demd token add|list|revoke` (token management on
// the database, also while the server runs). `make_executor` gives the local executor.
int DemdMain(int argc, char** argv, const std::function<std::unique_ptr<JobExecutor>()>& make_executor,
             const std::function<void(CLI::App&)>& extra_flags = {});

}  // namespace dem::server
