#include "dem/server/worker_pool.hpp"

#include <chrono>
#include <exception>
#include <filesystem>

#include "dem/server/log.hpp"

namespace dem::server {
namespace {

// Idle workers look at the queue this often even without a signal, which covers jobs
// queued by anything that forgot to notify.
constexpr auto kIdlePoll = std::chrono::seconds(1);
// After a database error, wait before trying again rather than spin.
constexpr auto kErrorBackoff = std::chrono::seconds(1);
// A finished job whose outcome cannot be stored (disk full, database locked) is retried
// with a backoff that doubles up to this, and logged at most this often.
constexpr auto kStoreBackoffMax = std::chrono::seconds(30);
constexpr auto kStoreLogEvery = std::chrono::seconds(60);

}  // namespace

WorkerPool::WorkerPool(Store& store, JobExecutor& executor, JobHub& hub, PoolConfig config)
    : store_(store), executor_(executor), hub_(hub), config_(std::move(config)) {}

WorkerPool::~WorkerPool() { shutdown(); }

void WorkerPool::start() {
  std::lock_guard lock(mutex_);
  for (int i = 0; i < config_.workers; ++i) threads_.emplace_back([this, i] { worker_loop(i); });
}

void WorkerPool::notify() {
  {
    std::lock_guard lock(mutex_);
    ++work_signals_;
  }
  wake_.notify_all();
}

std::string job_files_dir(const std::string& files_dir, int64_t job_id) {
  return (std::filesystem::path(files_dir) / ("job-" + std::to_string(job_id))).string();
}

std::string WorkerPool::checkpoint_path(int64_t job_id) const {
  if (config_.checkpoint_dir.empty()) return {};
  return (std::filesystem::path(config_.checkpoint_dir) / ("job-" + std::to_string(job_id) + ".ckpt")).string();
}

void WorkerPool::publish(int64_t job_id) {
  if (!hub_.has_subscribers(job_id)) return;
  auto job = store_.get_job(job_id);
  if (job.ok()) hub_.publish(*job);
}

Result<v1::JobState> WorkerPool::cancel(int64_t id, const std::string& why) {
  Result<v1::JobState> state = v1::JOB_STATE_UNSPECIFIED;
  std::string detached_cluster_job;
  {
    std::lock_guard lock(mutex_);
    auto before = store_.get_job(id);
    if (!before.ok()) return before.error();
    state = store_.cancel(id, why);
    if (!state.ok()) return state;
    if (*state == v1::JOB_STATE_RUNNING) {
      if (auto it = running_.find(id); it != running_.end()) {
        it->second->requested = true;
        it->second->why = why;
        it->second->cancel = true;
      } else {
        cancel_pending_[id] = why;
      }
    } else if (before->state() == v1::JOB_STATE_QUEUED && *state == v1::JOB_STATE_CANCELLED &&
               !before->cluster_job_id().empty()) {
      // Queued again after a restart but still on the cluster: stop it there too.
      detached_cluster_job = before->cluster_job_id();
    }
  }
  if (!detached_cluster_job.empty()) executor_.cancel_detached(id, detached_cluster_job);
  publish(id);
  return state;
}

void WorkerPool::shutdown() {
  std::vector<std::thread> threads;
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    for (auto& [id, r] : running_) {
      r->for_shutdown = true;
      r->detach = true;
      r->cancel = true;
    }
    threads.swap(threads_);
  }
  wake_.notify_all();
  for (auto& t : threads) t.join();
}

void WorkerPool::worker_loop(int index) {
  (void)index;
  uint64_t seen_signals = 0;
  for (;;) {
    std::optional<ClaimedJob> job;
    std::vector<int64_t> answered;  // queued duplicates of a spec stored since they were queued
    {
      std::unique_lock lock(mutex_);
      if (stopping_) return;
      auto claimed = store_.claim_next(&answered);
      if (!claimed.ok()) {
        log_line("queue error: " + claimed.error().to_string());
        wake_.wait_for(lock, kErrorBackoff, [&] { return stopping_; });
        continue;
      }
      if (!claimed->has_value() && !answered.empty()) {
        lock.unlock();
        for (int64_t id : answered) publish(id);
        continue;  // claim again: the queue changed
      }
      if (!claimed->has_value()) {
        wake_.wait_for(lock, kIdlePoll, [&] { return stopping_ || work_signals_ != seen_signals; });
        seen_signals = work_signals_;
        continue;
      }
      job = std::move(**claimed);
      auto running = std::make_shared<Running>();
      if (auto it = cancel_pending_.find(job->id); it != cancel_pending_.end()) {
        running->requested = true;
        running->why = it->second;
        running->cancel = true;
        cancel_pending_.erase(it);
      }
      running_[job->id] = running;
    }
    for (int64_t id : answered) publish(id);
    run_one(*job);
    {
      std::lock_guard lock(mutex_);
      running_.erase(job->id);
    }
    publish(job->id);
  }
}

void WorkerPool::run_one(const ClaimedJob& job) {
  std::shared_ptr<Running> running;
  {
    std::lock_guard lock(mutex_);
    running = running_.at(job.id);
  }
  publish(job.id);
  const std::string ckpt = checkpoint_path(job.id);
  const bool resuming = !ckpt.empty() && std::filesystem::exists(ckpt);
  if (job.cluster_job_id.empty()) {
    log_line("job " + std::to_string(job.id) + ": started (attempt " + std::to_string(job.attempt) +
             (resuming ? ", resuming from checkpoint " + ckpt : ", from the beginning") + ")");
  } else {
    log_line("job " + std::to_string(job.id) + ": following Slurm job " + job.cluster_job_id + " again (attempt " +
             std::to_string(job.attempt) + ")");
  }
  std::string cluster_job_id = job.cluster_job_id;
  RunContext context;
  context.job_id = job.id;
  context.attempt = job.attempt;
  context.cluster_job_id = job.cluster_job_id;
  context.detach = &running->detach;
  context.on_cluster_job_id = [this, &job, &cluster_job_id](const std::string& cid) {
    cluster_job_id = cid;
    if (auto o = store_.set_cluster_job_id(job.id, job.attempt, cid); !o.ok())
      log_line("job " + std::to_string(job.id) + ": could not record Slurm job " + cid + ": " + o.error().to_string());
    else
      log_line("job " + std::to_string(job.id) + ": submitted to Slurm as job " + cid);
    publish(job.id);
  };

  jobs::RunControl control;
  control.cancel = &running->cancel;
  control.threads = config_.threads_per_job;
  control.checkpoint_path = ckpt;
  if (job.resolved.snapshots().every_s() > 0) control.vtk_dir = job_files_dir(config_.files_dir, job.id);
  control.checkpoint_interval_s = config_.checkpoint_interval_s;
  control.progress_interval_s = config_.progress_interval_s;
  control.on_progress = [this, &job](const jobs::Progress& p) {
    v1::JobProgress progress;
    progress.set_fraction(p.fraction);
    progress.set_sim_time(p.sim_time);
    progress.set_sim_time_end(p.sim_time_end);
    progress.set_particles(p.particles);
    progress.set_eta_seconds(p.eta_seconds);
    progress.set_phase(p.phase);
    (void)store_.update_progress(job.id, job.attempt, progress);
    publish(job.id);
  };

  // A job must never take the server down: anything thrown is a FAILED job.
  std::optional<Result<v1::JobResult>> result;
  try {
    result.emplace(executor_.run_job(job.resolved, control, context));
  } catch (const std::exception& e) {
    result.emplace(Error{Error::Code::kInternal, "", std::string("job threw: ") + e.what()});
  } catch (...) {
    result.emplace(Error{Error::Code::kInternal, "", "job threw an unknown exception"});
  }

  bool for_shutdown = false;
  bool requested = false;
  std::string why;
  {
    std::lock_guard lock(mutex_);
    for_shutdown = running->for_shutdown;
    requested = running->requested;
    why = running->why;
  }
  const std::string tag = "job " + std::to_string(job.id) + ": ";
  // Stores the outcome once; the caller retries it while the database refuses writes.
  std::vector<int64_t> answered;  // its queued duplicates, answered from it
  auto store_outcome = [&]() -> Result<bool> {
    Result<bool> stored = false;
    if (result->ok()) {
      answered.clear();
      stored = store_.finish_succeeded(job.id, job.attempt, result->value(), &answered);
      if (stored.ok() && *stored) {
        std::string line = tag + "succeeded";
        if (!answered.empty()) line += ", and answered its " + std::to_string(answered.size()) + " queued duplicate(s)";
        log_line(line);
        executor_.release(job.id);
        if (!ckpt.empty()) {
          std::error_code ec;
          std::filesystem::remove(ckpt, ec);
        }
      }
    } else if (result->error().code == Error::Code::kCancelled) {
      if (for_shutdown && !cluster_job_id.empty()) {
        stored = store_.requeue(job.id, job.attempt,
                                "server shutting down; Slurm job " + cluster_job_id + " left running, will follow it again");
        if (stored.ok() && *stored) log_line(tag + "Slurm job " + cluster_job_id + " left running on the cluster");
      } else if (for_shutdown) {
        stored = store_.requeue(job.id, job.attempt, "server shutting down; back in the queue");
        if (stored.ok() && *stored)
          log_line(tag + "checkpointed and requeued for shutdown" +
                   (!ckpt.empty() && std::filesystem::exists(ckpt) ? " (checkpoint " + ckpt + ")" : ""));
      } else {
        // Asked for here: who asked, plus what the executor says (where the run stopped, the
        // scancel); otherwise the executor says why (e.g. scancel on the cluster).
        const std::string& said = result->error().message;
        std::string message = requested ? why : said;
        if (requested && !said.empty() && said != "cancelled" && said != why) message += " (" + said + ")";
        stored = store_.finish_cancelled(job.id, job.attempt, message.empty() ? "cancelled" : message);
        if (stored.ok() && *stored) {
          log_line(tag + "cancelled (" + message + ")");
          if (!ckpt.empty()) {
            std::error_code ec;
            std::filesystem::remove(ckpt, ec);
          }
        }
      }
    } else {
      v1::JobError err;
      err.set_field(result->error().field);
      err.set_message(result->error().message);
      stored = store_.finish_failed(job.id, job.attempt, err);
      if (stored.ok() && *stored) log_line(tag + "failed: " + result->error().to_string());
    }
    return stored;
  };
  const Result<bool> stored = store_with_retry(tag, store_outcome);
  if (stored.ok() && *stored)
    for (int64_t id : answered) publish(id);
  if (!stored.ok()) {
    log_line(tag + "outcome not stored before shutdown (" + stored.error().to_string() +
             "); the job stays RUNNING in the database and is requeued when demd starts again");
  } else if (!*stored) {
    log_line(tag + "outcome dropped: the job is no longer running under attempt " +
             std::to_string(job.attempt));
  }
}

Result<bool> WorkerPool::store_with_retry(const std::string& tag, const std::function<Result<bool>()>& store) {
  auto backoff = std::chrono::milliseconds(250);
  auto last_log = std::chrono::steady_clock::time_point{};
  int failures = 0;
  for (;;) {
    Result<bool> stored = store();
    if (stored.ok()) {
      if (failures > 0) log_line(tag + "outcome stored after " + std::to_string(failures) + " failed tries");
      return stored;
    }
    ++failures;
    const auto now = std::chrono::steady_clock::now();
    if (failures == 1 || now - last_log >= kStoreLogEvery) {
      log_line(tag + "could not store the outcome (" + stored.error().to_string() + "); retrying until it is stored");
      last_log = now;
    }
    std::unique_lock lock(mutex_);
    if (wake_.wait_for(lock, backoff, [&] { return stopping_; })) return stored;
    backoff = std::min<std::chrono::milliseconds>(backoff * 2, kStoreBackoffMax);
  }
}

}  // namespace dem::server
