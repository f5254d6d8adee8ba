#include <CLI/CLI.hpp>

#include "dem/server/server.hpp"

namespace dem::server {

void add_server_flags(CLI::App& app, ServerConfig& c) {
  app.set_config("--config", "", "TOML/INI file with the same keys as the long flags");
  // A misspelt key in the config file is an error, not a silently ignored setting.
  app.allow_config_extras(CLI::config_extras_mode::error);
  app.add_option("--db", c.db_path, "SQLite database file (created when missing)")->capture_default_str();
  app.add_option("--listen", c.listen, "address to listen on, host:port")->capture_default_str();
  app.add_option("--workers", c.workers, "jobs run at once")->check(CLI::Range(1, 256))->capture_default_str();
  app.add_option("--threads-per-job", c.threads_per_job, "OpenMP threads per job (0 = the cores shared among the workers)")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  app.add_option("--max-queued", c.max_queued, "queued jobs before RESOURCE_EXHAUSTED")
      ->check(CLI::Range(int64_t{1}, int64_t{100000000}))
      ->capture_default_str();
  app.add_option("--max-sweep-jobs", c.max_sweep_jobs, "largest sweep accepted")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--max-particles", c.max_particles, "largest particle count a job may ask for")
      ->check(CLI::Range(int64_t{1}, int64_t{1000000000}))
      ->capture_default_str();
  app.add_option("--max-job-particle-steps", c.max_job_particle_steps,
                 "most compute one job may ask for: particles x time steps of its longest possible run")
      ->check(CLI::Range(1e3, 1e18))
      ->capture_default_str();
  app.add_option("--max-job-file-bytes", c.max_job_file_bytes,
                 "most bytes of snapshots one job may ask for (spec.snapshots; its estimate at the most particles)")
      ->check(CLI::Range(0.0, 1e15))
      ->capture_default_str();
  app.add_option("--checkpoint-dir", c.checkpoint_dir, "checkpoint files (default: <db>.checkpoints)");
  app.add_option("--files-dir", c.files_dir, "each job's snapshot files, job-<id>/ (default: <db>.files)");
  app.add_option("--checkpoint-interval", c.checkpoint_interval_s, "wall seconds between checkpoints")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--progress-interval", c.progress_interval_s, "wall seconds between progress updates")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();

  // Where jobs run.
  app.add_option("--executor", c.executor, "local (worker threads here) or slurm (sbatch of demrun)")
      ->check(CLI::IsMember({"local", "slurm"}))
      ->capture_default_str();
  app.add_option("--demrun", c.slurm.demrun, "slurm: demrun as the compute nodes see it (default: next to demd)");
  app.add_option("--slurm-work-dir", c.slurm.work_dir,
                 "slurm: shared directory for spec and result files (default: <db>.slurm)");
  app.add_option("--slurm-partition", c.slurm.partition, "slurm: sbatch --partition");
  app.add_option("--slurm-account", c.slurm.account, "slurm: sbatch --account");
  app.add_option("--slurm-time-limit", c.slurm.time_limit, "slurm: sbatch --time, e.g. 02:00:00");
  app.add_option("--slurm-cpus-per-job", c.slurm.cpus_per_job, "slurm: sbatch --cpus-per-task (= OMP threads)")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--slurm-mem", c.slurm.memory, "slurm: sbatch --mem, e.g. 4G");
  app.add_option("--slurm-sbatch-arg", c.slurm.sbatch_args, "slurm: extra sbatch option (repeatable), e.g. --qos=lab");
  app.add_option("--slurm-bin-dir", c.slurm.bin_dir, "slurm: directory of sbatch/scontrol/scancel (default: PATH)");
  app.add_option("--slurm-job-name-prefix", c.slurm.job_name_prefix, "slurm: job name <prefix>-<job id>")
      ->capture_default_str();
  app.add_option("--slurm-poll-interval", c.slurm.poll_interval_s, "slurm: seconds between scontrol polls of a job")
      ->check(CLI::Range(0.05, 3600.0))
      ->capture_default_str();
  app.add_option("--slurm-max-jobs", c.slurm_max_jobs, "slurm: jobs demd keeps on the cluster at once")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();

  // Transport security and callers.
  app.add_option("--tls-cert", c.tls_cert, "PEM server certificate (chain)");
  app.add_option("--tls-key", c.tls_key, "PEM private key of the certificate");
  app.add_option("--tls-client-ca", c.tls_client_ca, "PEM CA; clients must present a certificate it signed (mTLS)");
  app.add_flag("--plaintext", c.plaintext, "serve without TLS (logged as a warning)");
  app.add_flag("--no-auth", c.no_auth, "accept calls without a token; every caller is admin (logged as a warning)");
  app.add_flag_callback(
      "--insecure", [&c] { c.plaintext = c.no_auth = true; }, "--plaintext and --no-auth (tests, a laptop; loopback only)");
  app.add_flag("--allow-plaintext-network", c.allow_plaintext_network,
               "--plaintext on a non-loopback --listen (a trusted network behind a TLS proxy); --no-auth never is");

  // Per-user bounds.
  app.add_option("--user-max-active", c.user_max_active,
                 "queued + running jobs per user (0 = no limit; -1, the default: half of --max-queued, so that "
                 "one user cannot fill the queue)")
      ->check(CLI::Range(int64_t{-1}, int64_t{100000000}))
      ->capture_default_str();
  app.add_option("--user-particle-steps", c.user_particle_steps,
                 "particle-steps per user per budget window (0 = no budget)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--user-budget-window", c.user_budget_window_h, "hours of the particle-steps budget window")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
}

}  // namespace dem::server
