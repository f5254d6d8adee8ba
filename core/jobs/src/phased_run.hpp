#pragma once
// The time loop every job kind shares. A job kind supplies its phases as hooks and its own
// state as one list of fields; run_phased owns the rest: resuming from the job checkpoint
// (or starting fresh), the steps, and between steps cancel, progress, periodic checkpoints
// and snapshots (StepGuard). A kind cannot save a field and forget to restore it, nor
// write a checkpoint the driver does not read back: both go through the same list.
// Internal to dem_jobs.
#include <filesystem>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "injector.hpp"
#include "job_common.hpp"

namespace dem::jobs::detail {

// A job's state fields may name an Injector: its random stream is what a checkpoint keeps.
inline void to_json(nlohmann::json& j, const Injector& injector) { j = injector.rng_state(); }
inline void from_json(const nlohmann::json& j, Injector& injector) {
  injector.set_rng_state(j.get<std::array<std::uint64_t, 4>>());
}

// A job kind's phases, as the driver calls them. Only before_step is required.
struct JobPhases {
  std::function<void()> fresh_start;  // a run that does not resume: place the first particles
  std::function<void()> resumed;      // after the state was restored: what it implies for the System
  std::function<double()> sim_end;    // the planned end, for progress (the job may move it later)
  std::function<void(StepGuard&)> start;  // once, before the first step (e.g. the turning walls)
  // Before each step: the job's duties at this time; false when the job is done.
  std::function<bool(StepGuard&)> before_step;
  std::function<void()> after_step;   // after each step
  std::function<void()> finish;       // after the last step, before the job measures
};

// How the run went, for JobOutput.
struct PhasedRun {
  bool resumed = false;
  double wall_seconds = 0;  // all attempts together
};

// Runs `phases` on `sys` to the end. `phase` is the job's phase name (shown in progress,
// saved with the state); `fields(field)` calls field(name, variable&) for every other piece
// of the job's own state (numbers, strings, vectors, Injectors, anything nlohmann::json
// converts both ways). Restoring a missing or mistyped field fails the run (kIo,
// "checkpoint_path"), never half-restores it.
template <class Fields>
Result<PhasedRun> run_phased(System& sys, const std::string& spec_hash, const RunControl& control,
                             std::string& phase, Fields&& fields, const JobPhases& phases) {
  auto all_fields = [&](auto&& field) {
    field("phase", phase);
    fields(field);
  };
  PhasedRun run;
  double wall_before = 0;
  if (!control.checkpoint_path.empty() && std::filesystem::exists(control.checkpoint_path)) {
    auto state = read_job_checkpoint(control.checkpoint_path, sys, spec_hash);
    if (!state.ok()) return state.error();
    try {
      restore_state_fields(*state, all_fields);
      wall_before = state->at("wall_seconds");
    } catch (const std::exception& e) {
      return Error{Error::Code::kIo, "checkpoint_path", std::string("damaged job state: ") + e.what()};
    }
    if (phases.resumed) phases.resumed();
    run.resumed = true;
  } else if (phases.fresh_start) {
    phases.fresh_start();
  }
  StepGuard guard(control, phases.sim_end ? phases.sim_end() : 0.0, wall_before);
  if (phases.start) phases.start(guard);
  guard.set_phase(phase);
  auto save = [&]() {
    nlohmann::json j;
    j["spec_hash"] = spec_hash;
    save_state_fields(j, all_fields);
    j["wall_seconds"] = guard.total_wall_seconds();
    return write_job_checkpoint(control.checkpoint_path, j, sys);
  };
  guard.report(sys);
  while (phases.before_step(guard)) {
    if (Status st = sys.step(); !st.ok()) return st.error();
    if (phases.after_step) phases.after_step();
    if (Status st = guard.after_step(sys, save); !st.ok()) return st.error();
  }
  if (phases.finish) phases.finish();
  guard.report(sys);
  run.wall_seconds = guard.total_wall_seconds();
  return run;
}

// The run's counters in a job's output.
inline void record_run(JobOutput& out, const PhasedRun& run, const System& sys) {
  out.resumed = run.resumed;
  out.wall_seconds = run.wall_seconds;
  out.sim_time = sys.time();
  out.particle_steps = sys.stats().particle_steps;
  out.steps = sys.stats().steps;
  out.list_rebuilds = sys.stats().rebuilds;
  out.wall_list_rebuilds = sys.stats().wall_list_rebuilds;
}

}  // namespace dem::jobs::detail
