#include "dem/jobs/run_job.hpp"

#include <omp.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <limits>

#include "job_kinds.hpp"
#include "jobs_internal.hpp"
#include "model.hpp"

namespace dem::jobs {

Result<CostEstimate> estimate_cost(const v1::JobSpec& resolved) {
  const v1::Params& p = resolved.params();
  auto model = detail::make_model(p);
  if (!model.ok()) return model.error();
  const detail::JobKindInfo* job = detail::find_job_kind(resolved.kind());
  if (!job) return detail::unknown_job_kind();
  CostEstimate c;
  const double sim_time = job->longest_sim_time(p);
  c.particles = job->most_particles(p);
  const double dt = model->config.dt;
  c.steps = dt > 0 ? std::ceil(sim_time / dt) : std::numeric_limits<double>::infinity();
  c.particle_steps = c.particles * c.steps;
  // A particle is 104 bytes of a snapshot (position, radius, id, velocity, spin, its
  // vertex cell); the turning screw at most 4 MiB (the long feeder's is 2.5 MB).
  if (const double every = resolved.snapshots().every_s(); every > 0)
    c.snapshot_bytes = (std::floor(sim_time / every) + 1) * (104.0 * c.particles + 4.0 * 1024 * 1024);
  return c;
}

Result<v1::JobResult> run_job(const v1::JobSpec& spec, const RunControl& control) {
  // Whatever arrives is resolved again: resolving a resolved spec changes nothing, and a
  // caller that skipped it still gets a validated run.
  auto resolved = resolve_spec(spec);
  if (!resolved.ok()) return resolved.error();
  if (control.threads < 0) return invalid_argument("threads", "thread count must be >= 0");
  const v1::JobSpec& s = *resolved;
  RunControl run_control = control;
  run_control.vtk_every_s = s.snapshots().every_s();
  if (run_control.vtk_every_s > 0 && run_control.vtk_dir.empty())
    return invalid_argument("snapshots.every_s", "snapshots need a folder to go to (demrun --vtk-dir DIR; demd "
                                                 "keeps them with the job for demctl files)");
  if ((run_control.vtk_every > 0 || run_control.vtk_every_s > 0) && !run_control.vtk_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(run_control.vtk_dir, ec);
    if (ec) return Error{Error::Code::kIo, "vtk_dir", "cannot create " + run_control.vtk_dir + ": " + ec.message()};
  }
  auto out = detail::find_job_kind(s.kind())->run(s, run_control);  // resolve_spec refused unknown kinds
  if (!out.ok()) return out.error();
  detail::JobOutput& o = *out;
  v1::JobResult result = std::move(o.result);
  v1::Provenance& pv = *result.mutable_provenance();
  pv.set_spec_json(canonical_spec_json(s));
  pv.set_spec_hash(spec_hash(s));
  pv.set_code_version(code_version());
  pv.set_physics_version(physics_version());
  pv.set_seed(s.seed());
  pv.set_preset(s.preset());
  char host[256] = {};
  if (gethostname(host, sizeof(host) - 1) == 0) pv.set_host(host);
  pv.set_wall_seconds(o.wall_seconds);
  pv.set_particle_steps(o.particle_steps);
  pv.set_particle_steps_per_s(o.wall_seconds > 0 ? o.particle_steps / o.wall_seconds : 0.0);
  pv.set_threads(control.threads > 0 ? control.threads : omp_get_max_threads());
  pv.set_coarse_grain_ratio(s.params().particle_diameter() / s.params().real_particle_diameter());
  auto model = detail::make_model(s.params());
  if (model.ok()) pv.set_dt(model->config.dt);
  pv.set_sim_time(o.sim_time);
  pv.set_steps(o.steps);
  pv.set_list_rebuilds(o.list_rebuilds);
  pv.set_wall_list_rebuilds(o.wall_list_rebuilds);
  pv.set_mean_particles(o.steps > 0 ? o.particle_steps / double(o.steps) : 0.0);
  pv.set_resumed(o.resumed);
  for (const auto& n : o.notes) pv.add_notes(n);
  result.set_not_a_measurement(o.not_a_measurement);
  if (o.resumed) pv.add_notes("resumed from checkpoint " + control.checkpoint_path + "; wall_seconds counts every attempt");
  if (!control.checkpoint_path.empty()) {
    // The job is complete: its checkpoint has served.
    std::error_code ec;
    std::filesystem::remove(control.checkpoint_path, ec);
  }
  return result;
}

}  // namespace dem::jobs
