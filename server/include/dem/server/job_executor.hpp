#pragma once
// What the worker pool needs from the physics: validate/resolve a spec and run it. The
// production binding calls dem::jobs (dem_jobs); tests inject an executor that takes
// real time and honours cancel and checkpoints, so queue semantics are tested without
// running DEM.
#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dem/jobs/run_job.hpp"
#include "dem/types.hpp"
#include "dem/v1/spec.pb.h"

namespace dem::server {

// What the pool tells an executor about the job beyond its spec. Local executors ignore
// it; the Slurm executor uses it to record and find again the cluster job.
struct RunContext {
  int64_t job_id = 0;
  int attempt = 0;
  // Left by an earlier attempt of this job that may still be on the cluster: reattach.
  std::string cluster_job_id;
  // Set (together with control.cancel) when demd shuts down: stop following the job but
  // leave work that runs elsewhere running; return kCancelled.
  const std::atomic<bool>* detach = nullptr;
  // Called with the cluster's job id as soon as it is known, before waiting on it.
  std::function<void(const std::string&)> on_cluster_job_id;
};

class JobExecutor {
 public:
  virtual ~JobExecutor() = default;
  // Presets applied, every parameter validated (errors name the field), defaults filled.
  virtual Result<v1::JobSpec> resolve(const v1::JobSpec& spec) = 0;
  // Runs a resolved spec; returns kCancelled when control.cancel was set. Must be safe to
  // call from several worker threads at once.
  virtual Result<v1::JobResult> run(const v1::JobSpec& resolved, const jobs::RunControl& control) = 0;
  // The most a resolved job can cost (particles, steps), for the server's compute bounds.
  virtual Result<jobs::CostEstimate> estimate_cost(const v1::JobSpec& resolved) = 0;
  // Cache key of a resolved spec.
  virtual std::string spec_hash(const v1::JobSpec& resolved) = 0;
  virtual std::string code_version() = 0;
  // The model's version (dem/physics_version.hpp): with the spec hash, the cache key.
  virtual std::string physics_version() = 0;

  // The pool calls this one; executors that run elsewhere override it.
  virtual Result<v1::JobResult> run_job(const v1::JobSpec& resolved, const jobs::RunControl& control,
                                        const RunContext& context) {
    (void)context;
    return run(resolved, control);
  }
  // A job cancelled while demd was not following it (queued again after a restart)
  // may still be on the cluster: stop it there. No-op for local executors.
  virtual void cancel_detached(int64_t job_id, const std::string& cluster_job_id) {
    (void)job_id;
    (void)cluster_job_id;
  }
  // The job's result is in the database: what the executor kept so that a restarted
  // demd could still collect it (a cluster job's result file) may go now. Until this is
  // called, a crash loses nothing. No-op for local executors.
  virtual void release(int64_t job_id) { (void)job_id; }
  // The jobs whose files the executor still keeps (a cluster job's folder). A demd killed
  // between storing a result and release() leaves one behind; at start-up the server
  // releases those whose job is finished or deleted. Empty for local executors.
  virtual std::vector<int64_t> kept_jobs() { return {}; }
  // For the start-up log: "local" or "slurm (partition ...)".
  virtual std::string describe() { return "local"; }
};

// dem::jobs when demd was built with dem_jobs; otherwise an executor whose resolve()
// refuses every job with FAILED_PRECONDITION, so the service still starts and answers.
std::unique_ptr<JobExecutor> make_default_executor();
// Whether make_default_executor() runs real DEM jobs.
bool default_executor_is_real();

}  // namespace dem::server
