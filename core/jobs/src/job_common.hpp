#pragma once
// What the jobs share: the between-steps duties (cancel, progress, periodic checkpoint,
// VTK snapshots), the job checkpoint file (job state + System state in one file) and
// result helpers. Internal to dem_jobs.
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "dem/jobs/run_job.hpp"
#include "dem/system.hpp"
#include "snapshots.hpp"

namespace dem::jobs::detail {

// What a job hands back to run_job, which adds the provenance.
struct JobOutput {
  v1::JobResult result;  // kind, scalars, series
  std::vector<std::string> notes;
  std::string not_a_measurement;  // JobResult.not_a_measurement: set by mark_not_a_measurement
  double wall_seconds = 0;  // all attempts together
  double sim_time = 0;
  double particle_steps = 0;
  std::int64_t steps = 0;
  std::int64_t list_rebuilds = 0;
  std::int64_t wall_list_rebuilds = 0;
  bool resumed = false;
};

// The job checkpoint: "DEMJOB1\n", uint64 length, the job's state as JSON, then the
// System checkpoint (system.hpp) verbatim. One file, written to PATH.tmp and renamed, so a
// crash while writing leaves the previous checkpoint whole; the job state and the System
// state in it always belong to the same step.
Status write_job_checkpoint(const std::string& path, const nlohmann::json& job_state, const System& sys);
// Loads the System part into `sys` (built with the same set-up) and returns the job state.
// Refuses a checkpoint written for another spec (kFailedPrecondition, field checkpoint_path).
Result<nlohmann::json> read_job_checkpoint(const std::string& path, System& sys, const std::string& spec_hash);

// Between-steps duties of a job's time loop.
class StepGuard {
 public:
  // `wall_before`: wall seconds spent by earlier attempts (from the checkpoint).
  StepGuard(const RunControl& control, double sim_time_end, double wall_before);

  void set_phase(std::string phase) { phase_ = std::move(phase); }
  // A job that runs on past its planned end (a feeder not yet steady) moves the end.
  void set_sim_end(double sim_time_end) { sim_end_ = sim_time_end; }
  // Walls that turn at some point of the job (snapshots draw them at every step's angle).
  void set_turning_walls(std::vector<int> walls) { snapshots_.set_turning_walls(std::move(walls)); }
  // Called after every step. `save` writes the job checkpoint. Returns kCancelled (after
  // saving, when a checkpoint path is set) if the cancel flag is up; an error if a
  // checkpoint or snapshot could not be written.
  Status after_step(const System& sys, const std::function<Status()>& save);
  // Forces a progress report now (e.g. at a phase change or at the end).
  void report(const System& sys);

  double wall_seconds() const;  // this attempt
  double total_wall_seconds() const { return wall_before_ + wall_seconds(); }
  const RunControl& control() const { return control_; }

 private:
  using Clock = std::chrono::steady_clock;
  const RunControl& control_;
  double sim_end_;
  double wall_before_;
  double sim_start_ = -1;  // simulated time when this attempt started (for the ETA)
  Clock::time_point start_, last_progress_, last_checkpoint_;
  std::string phase_;
  std::int64_t counter_ = 0;
  SnapshotWriter snapshots_;
};

// The run's numbers are no measurement: `why` goes to the notes, and the first reason to
// JobResult.not_a_measurement.
inline void mark_not_a_measurement(JobOutput& out, std::string why) {
  if (out.not_a_measurement.empty()) out.not_a_measurement = why;
  out.notes.push_back(std::move(why));
}

// Result building.
void add_scalar(v1::JobResult& r, const std::string& name, double value, const std::string& unit);
void add_series(v1::JobResult& r, const std::string& name, const std::vector<std::string>& columns,
                const std::vector<double>& row_major);

// A job's own state as one list of named variables: `fields` is called with a visitor
// taking (name, variable&), and the same list drives saving and restoring, so a field
// cannot be saved and then forgotten on restore. Restoring throws (nlohmann::json's
// exceptions) on a missing or mistyped field.
template <class Fields>
void save_state_fields(nlohmann::json& j, Fields&& fields) {
  fields([&](const char* name, auto& value) { j[name] = value; });
}
template <class Fields>
void restore_state_fields(const nlohmann::json& j, Fields&& fields) {
  fields([&](const char* name, auto& value) { j.at(name).get_to(value); });
}


}  // namespace dem::jobs::detail
