#pragma once
// The one entry point through which the runner (demrun), the server's workers and the
// cluster executor run a job. Pure library code: no I/O beyond the optional checkpoint
// and VTK paths named in RunControl.
#include <atomic>
#include <functional>
#include <string>

#include "dem/types.hpp"
#include "dem/v1/spec.pb.h"

namespace dem::jobs {

struct Progress {
  double fraction = 0;       // of the job's simulated time, 0..1
  double sim_time = 0;       // s simulated so far
  double sim_time_end = 0;   // s to simulate in all
  int64_t particles = 0;     // particles in the system now
  double wall_seconds = 0;   // since the job (or its resume) started
  double eta_seconds = -1;   // estimated wall seconds left, -1 while unknown
  std::string phase;         // e.g. "filling", "steady", "settling"
};

struct RunControl {
  // Called between steps, at most every `progress_interval_s` wall seconds.
  std::function<void(const Progress&)> on_progress;
  double progress_interval_s = 1.0;
  // Set to true from another thread to stop the job between steps (result: kCancelled).
  const std::atomic<bool>* cancel = nullptr;
  // Threads for this job (OpenMP); 0 = the OpenMP default. Results do not depend on it.
  int threads = 0;
  // Periodic checkpoint; a job whose checkpoint file exists resumes from it.
  std::string checkpoint_path;          // empty = no checkpoints
  double checkpoint_interval_s = 60.0;  // wall seconds between checkpoints
  // Snapshots for ParaView (particles and walls, VTK XML, a .pvd time series) into
  // `vtk_dir`: every `vtk_every` steps, and every spec.snapshots.every_s simulated seconds
  // (run_job sets vtk_every_s from the spec).
  std::string vtk_dir;
  int64_t vtk_every = 0;
  double vtk_every_s = 0;
};

// Applies the preset, validates every parameter (errors name the field, e.g.
// "params.rps", and the allowed range) and fills in the defaults.
Result<v1::JobSpec> resolve_spec(const v1::JobSpec& spec);

// Simulated seconds of the longest run a resolved spec allows: a feeder's fill, its
// sim_time and every extra window it may add; the repose tester's longest pour and settling.
double longest_sim_time(const v1::JobSpec& resolved);

// What a resolved job will cost at most, known before it runs, so that a server can bound
// a request's compute (a tiny dt_fraction or a huge sim_time) before it holds a worker.
struct CostEstimate {
  double particles = 0;       // most particles the job holds at once
  double steps = 0;           // time steps of its longest possible run
  double particle_steps = 0;  // particles x steps: the unit of the server's budgets
  double snapshot_bytes = 0;  // most bytes its snapshots (spec.snapshots) can take
};
Result<CostEstimate> estimate_cost(const v1::JobSpec& resolved);

// Runs the job to completion (or until cancelled) and returns its result with
// provenance (resolved spec, spec hash, code version, seed, preset, wall time, ...).
Result<v1::JobResult> run_job(const v1::JobSpec& spec, const RunControl& control);

// How a resolved spec's given adhesion forces reach its model particles: the model's force
// is the given one times `factor` (params.adhesion_scaling), at the coarse-graining ratio
// d_model / d_real. The jobs build their model with it.
struct AdhesionScaling {
  double factor = 1, coarse_grain_ratio = 1;
};
AdhesionScaling adhesion_scaling(const v1::Params& resolved);

// Canonical JSON of a resolved spec and its SHA-256, the cache key of a result.
std::string canonical_spec_json(const v1::JobSpec& resolved);
std::string spec_hash(const v1::JobSpec& resolved);

// The code version compiled in (project version + git describe): provenance only.
const char* code_version();
// The physics version (dem/physics_version.hpp): with the spec hash, the cache key.
const char* physics_version();

}  // namespace dem::jobs
