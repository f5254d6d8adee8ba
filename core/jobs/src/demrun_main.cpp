// demrun: runs one job on this machine, the way the server's workers do.
//
//   demrun KIND [--preset P] [--set key=value ...] [--spec FILE.json] [--seed N] [--json]
//          [--threads T] [--checkpoint FILE] [--checkpoint-interval S]
//          [--vtk-dir D --vtk-every K] [--resolve]
//
// KIND: repose, short_feeder or long_feeder (may be left out when --spec names it). The
// spec is a dem.v1.JobSpec; --spec reads it as JSON (protobuf's JSON mapping), then KIND,
// --preset, --seed and each --set override it, in that order. Progress goes to stderr,
// the result to stdout (a table, or the JobResult as JSON with --json).
// Exit status: 0 done, 2 bad spec or arguments, 3 cancelled (SIGINT/SIGTERM; with
// --checkpoint the state is saved and the same command resumes), 1 any other failure.
#include <CLI/CLI.hpp>
#include <google/protobuf/util/json_util.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

#include "dem/jobs/params_text.hpp"
#include "dem/jobs/run_job.hpp"

namespace {

std::atomic<bool> g_cancel{false};

void on_signal(int) { g_cancel.store(true); }

int fail(const dem::Error& e) {
  std::fprintf(stderr, "demrun: error: %s\n", e.to_string().c_str());
  if (e.code == dem::Error::Code::kCancelled) return 3;
  return e.code == dem::Error::Code::kInvalidArgument ? 2 : 1;
}

std::string json_of(const google::protobuf::Message& m, bool pretty) {
  google::protobuf::util::JsonPrintOptions opt;
  opt.preserve_proto_field_names = true;
  opt.always_print_primitive_fields = true;
  opt.add_whitespace = pretty;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(m, &out, opt);
  return out;
}

void print_table(const dem::v1::JobResult& r) {
  std::printf("%-34s %16s  %s\n", "result", "value", "unit");
  for (const auto& s : r.scalars()) std::printf("%-34s %16.6g  %s\n", s.name().c_str(), s.value(), s.unit().c_str());
  std::printf("\nseries:");
  for (const auto& s : r.series())
    std::printf(" %s (%d rows)", s.name().c_str(), s.columns_size() > 0 ? s.values_size() / s.columns_size() : 0);
  const auto& p = r.provenance();
  std::printf("\n\npreset %s, seed %llu, spec hash %s\ncode %s on %s, %d threads\n", p.preset().c_str(),
              static_cast<unsigned long long>(p.seed()), p.spec_hash().c_str(), p.code_version().c_str(),
              p.host().c_str(), p.threads());
  std::printf("simulated %.4g s in %lld steps of %.4g s, %.0f particles on average\n", p.sim_time(),
              static_cast<long long>(p.steps()), p.dt(), p.mean_particles());
  std::printf("neighbour list rebuilt %lld times (every %.1f steps), wall lists %lld times\n",
              static_cast<long long>(p.list_rebuilds()),
              p.list_rebuilds() > 0 ? double(p.steps()) / double(p.list_rebuilds()) : 0.0,
              static_cast<long long>(p.wall_list_rebuilds()));
  std::printf("wall %.1f s, %.4g particle-steps, %.4g particle-steps/s\n", p.wall_seconds(), p.particle_steps(),
              p.particle_steps_per_s());
  for (const auto& n : p.notes()) std::printf("note: %s\n", n.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Runs one DEM job (repose, short_feeder, long_feeder) and prints its result"};
  std::string kind_text, preset, spec_file, checkpoint, vtk_dir;
  std::vector<std::string> sets;
  bool as_json = false, resolve_only = false, estimate_only = false;
  int threads = 0;
  long long vtk_every = 0;
  double checkpoint_interval = 60;
  std::uint64_t seed = 0;
  app.add_option("kind", kind_text, "repose, short_feeder or long_feeder");
  app.add_option("--preset", preset, "paper, quick (default) or test")
      ->check(CLI::Validator([](std::string& v) -> std::string { return v.empty() ? "must not be empty" : ""; }, "TEXT"));
  // Digits only: CLI11 would read "-1" as 2^64 - 1.
  auto* seed_opt = app.add_option("--seed", seed, "random seed")
                       ->check(CLI::Validator(
                           [](std::string& v) -> std::string {
                             return v.empty() || v.find_first_not_of("0123456789") != std::string::npos
                                        ? "must be a whole number from 0 to 18446744073709551615"
                                        : "";
                           },
                           "UINT64"));
  app.add_option("--set", sets, "key=value: a Params field (spec.proto), repeatable")->take_all();
  app.add_option("--spec", spec_file, "JobSpec as JSON (protobuf JSON mapping)");
  app.add_flag("--json", as_json, "print the JobResult as JSON");
  app.add_flag("--resolve", resolve_only, "print the resolved spec as JSON and exit");
  app.add_flag("--estimate", estimate_only, "print the job's most possible cost (particles, steps) and exit");
  app.add_option("--threads", threads, "OpenMP threads (0 = OpenMP's default)")->check(CLI::NonNegativeNumber);
  app.add_option("--checkpoint", checkpoint, "checkpoint file: written periodically and on SIGINT/SIGTERM; resumed from if present");
  app.add_option("--checkpoint-interval", checkpoint_interval, "wall seconds between checkpoints")->check(CLI::PositiveNumber);
  app.add_option("--vtk-dir", vtk_dir, "folder for snapshots (particles and walls, VTK XML, snapshots.pvd)");
  app.add_option("--vtk-every", vtk_every, "a snapshot every K steps")->check(CLI::NonNegativeNumber);
  double snapshots_every = 0;
  app.add_option("--snapshots", snapshots_every, "a snapshot every S simulated seconds (spec.snapshots.every_s)")
      ->check(CLI::NonNegativeNumber);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }

  dem::v1::JobSpec spec;
  if (!spec_file.empty()) {
    std::ifstream in(spec_file);
    if (!in) return fail(dem::invalid_argument("spec", "cannot read " + spec_file));
    std::stringstream text;
    text << in.rdbuf();
    const auto st = google::protobuf::util::JsonStringToMessage(text.str(), &spec);
    if (!st.ok()) return fail(dem::invalid_argument("spec", spec_file + ": " + std::string(st.message())));
  }
  if (!kind_text.empty()) {
    auto k = dem::jobs::parse_kind(kind_text);
    if (!k.ok()) return fail(k.error());
    spec.set_kind(*k);
  }
  if (!preset.empty()) spec.set_preset(preset);
  if (seed_opt->count() > 0) spec.set_seed(seed);
  if (snapshots_every > 0) spec.mutable_snapshots()->set_every_s(snapshots_every);
  for (const auto& a : sets)
    if (dem::Status s = dem::jobs::set_param_assignment(*spec.mutable_params(), a); !s.ok()) return fail(s.error());

  auto resolved = dem::jobs::resolve_spec(spec);
  if (!resolved.ok()) return fail(resolved.error());
  if (resolve_only) {
    std::printf("%s\n", json_of(*resolved, true).c_str());
    return 0;
  }
  if (estimate_only) {
    auto cost = dem::jobs::estimate_cost(*resolved);
    if (!cost.ok()) return fail(cost.error());
    std::printf("at most %.4g particles x %.4g time steps = %.4g particle-steps (an upper bound, known before the run)\n",
                cost->particles, cost->steps, cost->particle_steps);
    return 0;
  }

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  dem::jobs::RunControl control;
  control.cancel = &g_cancel;
  control.threads = threads;
  control.checkpoint_path = checkpoint;
  control.checkpoint_interval_s = checkpoint_interval;
  control.vtk_dir = vtk_dir;
  control.vtk_every = vtk_every;
  control.progress_interval_s = 2.0;
  control.on_progress = [](const dem::jobs::Progress& p) {
    std::fprintf(stderr, "[%5.1f%%] %-8s t = %.4g / %.4g s, %lld particles, wall %.0f s%s\n", 100 * p.fraction,
                 p.phase.c_str(), p.sim_time, p.sim_time_end, static_cast<long long>(p.particles), p.wall_seconds,
                 p.eta_seconds >= 0 ? (", about " + std::to_string(int(p.eta_seconds)) + " s left").c_str() : "");
  };
  auto result = dem::jobs::run_job(*resolved, control);
  if (!result.ok()) return fail(result.error());
  if (as_json)
    std::printf("%s\n", json_of(*result, false).c_str());
  else
    print_table(*result);
  return 0;
}
