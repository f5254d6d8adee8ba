#pragma once
// A bounded pool of worker threads that take jobs off the SQLite queue (highest
// priority, then oldest) and run them through the JobExecutor, never on RPC threads.
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "dem/server/job_executor.hpp"
#include "dem/server/job_hub.hpp"
#include "dem/server/store.hpp"

namespace dem::server {

// Where job `job_id` keeps its files (snapshots) under `files_dir`.
std::string job_files_dir(const std::string& files_dir, int64_t job_id);

struct PoolConfig {
  int workers = 1;
  int threads_per_job = 0;          // OpenMP threads per job; 0 = the OpenMP default
  std::string checkpoint_dir;       // empty = no checkpoints
  double checkpoint_interval_s = 60;
  double progress_interval_s = 1.0;
  std::string files_dir;            // each job's snapshots in files_dir/job-<id>
};

class WorkerPool {
 public:
  WorkerPool(Store& store, JobExecutor& executor, JobHub& hub, PoolConfig config);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  void start();
  // Wakes an idle worker: new work was queued.
  void notify();
  // Cancels a queued (at once) or running (between steps) job; the job's state after.
  // `why` goes into the job's error message and events ("cancelled by alice").
  Result<v1::JobState> cancel(int64_t id, const std::string& why = "cancelled by request");
  // Stops taking work, cancels running jobs so that they checkpoint, puts them back in the
  // queue (they resume on the next start) and joins the workers.
  void shutdown();

  std::string checkpoint_path(int64_t job_id) const;
  // Sends the job's current snapshot to its watchers, if any.
  void publish(int64_t job_id);

 private:
  struct Running {
    std::atomic<bool> cancel{false};
    std::atomic<bool> detach{false};  // shutdown: leave cluster jobs running
    bool for_shutdown = false;        // under mutex_
    bool requested = false;           // under mutex_: cancel() asked for it
    std::string why;                  // under mutex_
  };
  void worker_loop(int index);
  void run_one(const ClaimedJob& job);
  // Calls `store` until it succeeds or the pool stops: a finished job is never left RUNNING
  // with no worker because one write failed (disk full). Returns the last try's answer.
  Result<bool> store_with_retry(const std::string& tag, const std::function<Result<bool>()>& store);

  Store& store_;
  JobExecutor& executor_;
  JobHub& hub_;
  const PoolConfig config_;

  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;
  uint64_t work_signals_ = 0;
  std::map<int64_t, std::shared_ptr<Running>> running_;
  std::map<int64_t, std::string> cancel_pending_;  // cancelled between claim and registration
  std::vector<std::thread> threads_;
};

}  // namespace dem::server
