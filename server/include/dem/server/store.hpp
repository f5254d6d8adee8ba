#pragma once
// The persistent queue and result database (SQLite, WAL). The server is the only writer.
// Every state transition is one transaction that also appends to job_events, so a
// crash leaves each job in exactly one state and a terminal state is written once.
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "dem/server/auth.hpp"
#include "dem/server/errors.hpp"
#include "dem/v1/service.pb.h"

namespace dem::server {

namespace sql {
class Db;
}

struct NewJob {
  v1::JobSpec spec;       // as submitted
  v1::JobSpec resolved;   // after resolve()
  std::string spec_hash;
  std::string code_version;     // provenance
  std::string physics_version;  // the cache key with spec_hash
  double estimated_particle_steps = 0;  // the most it can cost, charged to the budget while active
  std::map<std::string, std::string> sweep_point;
  int replicate = 0;
};

struct NewSweep {
  v1::JobSpec base;
  std::vector<v1::SweepAxis> axes;
  int replicates = 1;
  std::vector<std::map<std::string, std::string>> points;  // an explicit sweep's points
};

// A validated dataset (the service parsed and checked the file).
struct NewDataset {
  std::string name, owner, source;
  std::string csv;     // the file as imported, kept for reproduction
  std::string sha256;  // of csv
  std::vector<v1::Measurement> rows;
};

struct SubmitOptions {
  int priority = 0;
  std::string owner;
  bool rerun = false;
  int64_t max_queued = 0;  // RESOURCE_EXHAUSTED when queued + new would exceed it
  // Per-owner bounds, checked inside the same transaction (0 = none).
  int64_t user_max_active = 0;          // the owner's QUEUED + RUNNING jobs
  double user_particle_steps = 0;       // particle-steps the owner's jobs used since budget_since
  int64_t budget_since_unix_ms = 0;
  std::string budget_window_text = "";  // "24 h", for the refusal
};

struct SubmitOutcome {
  int64_t sweep_id = 0;
  std::vector<int64_t> job_ids;
  std::vector<bool> cached;
};

struct ClaimedJob {
  int64_t id = 0;
  int attempt = 0;  // attempts after this claim; finishing requires it to match
  v1::JobSpec resolved;
  std::string cluster_job_id;  // set by an earlier attempt that is still on the cluster
};

struct RecoveredJob {
  int64_t id = 0;
  int attempts = 0;
  std::string cluster_job_id;
};

struct TokenRecord {
  int64_t id = 0;
  std::string user;
  std::string role;
  std::string note;
  int64_t created_unix_ms = 0;
  int64_t expires_unix_ms = 0;  // 0 = never
  int64_t revoked_unix_ms = 0;  // 0 = valid
};

class Store {
 public:
  static constexpr int kSchemaVersion = 6;

  // Opens (creating and migrating) the database. `physics_version`: the server's; a
  // SUCCEEDED job stored under another one is reported stale (v1::Job.stale).
  static Result<std::unique_ptr<Store>> open(const std::string& path, std::string physics_version = "");
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  int schema_version();

  // Inserts a sweep (when given) and its jobs in one transaction. A job whose spec hash
  // and physics version match a SUCCEEDED job is stored SUCCEEDED with its results
  // copied, unless options.rerun.
  Result<SubmitOutcome> submit(const std::optional<NewSweep>& sweep, const std::vector<NewJob>& jobs,
                                 const SubmitOptions& options);

  Result<v1::Job> get_job(int64_t id);
  Result<v1::ListJobsResponse> list_jobs(const v1::ListJobsRequest& request);
  Result<std::vector<v1::Job>> sweep_jobs(int64_t sweep_id);
  Result<v1::Sweep> get_sweep(int64_t id);
  Result<v1::ListSweepsResponse> list_sweeps(const v1::ListSweepsRequest& request);
  Result<v1::GetResultsResponse> results(const v1::GetResultsRequest& request);
  Result<int64_t> count_queued();

  // Worker side. claim_next: the highest-priority, oldest QUEUED job becomes RUNNING.
  // A job whose spec is running already waits for it, and one whose spec has since been
  // stored is answered from it (its id added to `answered`), so the same spec submitted
  // twice before either ran is computed once.
  Result<std::optional<ClaimedJob>> claim_next(std::vector<int64_t>* answered = nullptr);
  Status update_progress(int64_t id, int attempt, const v1::JobProgress& progress);
  // The finishers return false (and change nothing) when the job is no longer RUNNING
  // under this attempt, so a stale worker can never finish a job twice.
  // A success also answers the job's queued duplicates from it (their ids to `answered`).
  Result<bool> finish_succeeded(int64_t id, int attempt, const v1::JobResult& result,
                                std::vector<int64_t>* answered = nullptr);
  Result<bool> finish_failed(int64_t id, int attempt, const v1::JobError& error);
  Result<bool> finish_cancelled(int64_t id, int attempt, const std::string& why);
  Result<bool> requeue(int64_t id, int attempt, const std::string& why);

  // QUEUED -> CANCELLED at once. Returns the state after the call (RUNNING: the caller
  // must stop the worker).
  Result<v1::JobState> cancel(int64_t id, const std::string& why);

  // On start: every RUNNING job (left by a crash) goes back to QUEUED.
  Result<std::vector<RecoveredJob>> recover_running(const std::string& why);

  // The cluster (Slurm) job that runs this attempt; recorded before demd waits on it, so
  // that a restarted demd finds the job again instead of submitting it twice.
  Status set_cluster_job_id(int64_t id, int attempt, const std::string& cluster_job_id);
  Result<std::string> cluster_job_id(int64_t id);
  // Owner name of a job (for "cancel your own").
  Result<std::string> job_owner(int64_t id);
  // Deletes a finished job outside any sweep with its results and events.
  // Removes a finished job and its results; its events stay (the audit log), closed by a
  // DELETED event naming `by`, and its id is never given to another job.
  Status delete_job(int64_t id, const std::string& by = "");

  // Datasets. import_dataset stores all rows in one transaction (ALREADY_EXISTS when the
  // name is taken); get_dataset finds by id, or by name when name is not empty.
  Result<v1::Dataset> import_dataset(const NewDataset& dataset);
  Result<v1::Dataset> get_dataset(int64_t id, const std::string& name);
  Result<v1::ListDatasetsResponse> list_datasets(const v1::ListDatasetsRequest& request);

  // Emulators, one per name: put_emulator inserts or replaces (PERMISSION_DENIED when the
  // name is another owner's, unless replace_any_owner); stale = another physics version.
  Result<v1::Emulator> put_emulator(const v1::Emulator& emulator, bool replace_any_owner);
  Result<v1::Emulator> get_emulator(const std::string& name);
  Result<v1::ListEmulatorsResponse> list_emulators();

  // Tokens. add_token returns the token text, shown once; only its hash is kept.
  Result<std::string> add_token(const std::string& user, Role role, int64_t expires_unix_ms,
                                  const std::string& note);
  Result<std::vector<TokenRecord>> list_tokens();
  Result<bool> revoke_token(int64_t id);
  Result<int64_t> count_valid_tokens();
  // nullopt: not a valid, unexpired, unrevoked token.
  Result<std::optional<Principal>> verify_token(const std::string& token);

 private:
  explicit Store(std::unique_ptr<sql::Db> db);
  Status migrate();
  Result<int64_t> owner_id(const std::string& name, int64_t now);
  Result<bool> finish(int64_t id, int attempt, v1::JobState state, const v1::JobError& error,
                        const v1::JobResult* result, const std::string& event_message,
                        std::vector<int64_t>* answered = nullptr);

  std::mutex mutex_;  // one connection, serialised: SQLite allows one writer anyway
  std::unique_ptr<sql::Db> db_;
  std::string physics_version_;
};

int64_t now_unix_ms();

}  // namespace dem::server
