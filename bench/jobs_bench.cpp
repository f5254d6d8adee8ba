// jobs_bench: speed of the three jobs and the issue-3 physics checks, as one report.
//
//   jobs_bench speed  [--threads T] [--paper-sim-time S] [--jobs repose,short_feeder,long_feeder]
//   jobs_bench checks [--threads T] [--seeds N] [--adhesions F,...] [--repose-seeds N]
//                     [--only NAME,...] [--set key=value ...]
//
// speed: each job at `quick` (as resolved, full length) and at `paper` scale (shortened
// to --paper-sim-time simulated seconds of its main phase and extrapolated to the full
// run, said so on the line), printing wall time, particle-steps/s, simulated seconds per
// wall hour and the extrapolated wall time of the full job.
//
// checks (all at `quick` unless --set changes it; each is one line of the report):
//   repose_adhesion   angle and porosity at adhesion 0, 1e-6, 5e-6 N (area scaling; other
//                     forces with --repose-adhesions) over --repose-seeds seeds: the
//                     seed-to-seed scatter
//   repose_rolling    angle at rolling friction 0, 0.1, 0.3
//   alpha_rps         X at rps 0.4, 0.5, 0.6, 0.7, 0.82: alpha through the origin, R^2, flag
//   alpha_adhesion    alpha at adhesion 0 and 5e-6 N (area scaling; other forces with
//                     --adhesions) over --seeds seeds
//   alpha_rpm_scale   alpha at rpm_scale 1, 8, 33 (rpm_scale 1 is long: see --set sim_time)
// Every run's wall time is printed; nothing is estimated unless the line says so.
#include <CLI/CLI.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "dem/analysis/alpha.hpp"
#include "dem/analysis/stats.hpp"
#include "dem/jobs/params_text.hpp"
#include "dem/jobs/run_job.hpp"

using namespace dem;

namespace {

struct Options {
  int threads = 0;
  int seeds = 3;
  double paper_sim_time = 0.02;
  double quick_sim_time = 0;  // 0: the full quick job
  int repose_seeds = 1;
  std::vector<double> adhesions = {0.0, 5e-6};
  std::vector<double> repose_adhesions = {0.0, 1e-6, 5e-6};
  std::vector<std::string> only, jobs, sets, presets = {"quick", "paper"};
};

std::map<std::string, double> scalars(const v1::JobResult& r) {
  std::map<std::string, double> m;
  for (const auto& s : r.scalars()) m[s.name()] = s.value();
  return m;
}

Result<v1::JobResult> run(v1::JobSpec spec, const Options& o, const std::vector<std::string>& extra = {}) {
  for (const auto& a : o.sets)
    if (Status s = jobs::set_param_assignment(*spec.mutable_params(), a); !s.ok()) return s.error();
  for (const auto& a : extra)
    if (Status s = jobs::set_param_assignment(*spec.mutable_params(), a); !s.ok()) return s.error();
  jobs::RunControl c;
  c.threads = o.threads;
  auto r = jobs::run_job(spec, c);
  if (!r.ok()) std::printf("  run failed: %s\n", r.error().to_string().c_str());
  return r;
}

v1::JobSpec spec_of(v1::JobKind kind, const std::string& preset, std::uint64_t seed = 1) {
  v1::JobSpec s;
  s.set_kind(kind);
  s.set_preset(preset);
  s.set_seed(seed);
  return s;
}

void speed_line(const char* job, const char* scale, const v1::JobResult& r, double full_sim_time, bool shortened) {
  const auto& p = r.provenance();
  const double per_hour = p.wall_seconds() > 0 ? 3600.0 * p.sim_time() / p.wall_seconds() : 0;
  const double full_wall = p.sim_time() > 0 ? p.wall_seconds() * full_sim_time / p.sim_time() : 0;
  std::printf("%-13s %-6s %9.1f %9.4g %12.4g %11.4g %10.0f %12.0f%s\n", job, scale, p.wall_seconds(), p.sim_time(),
              p.particle_steps_per_s(), per_hour, p.mean_particles(), full_wall,
              shortened ? "  (shortened run; full wall time extrapolated linearly)" : "");
  std::fflush(stdout);
}

int speed(const Options& o) {
  std::printf("# jobs_bench speed, %d threads (0 = OpenMP default)\n", o.threads);
  std::printf("%-13s %-6s %9s %9s %12s %11s %10s %12s\n", "job", "preset", "wall_s", "sim_s", "p-steps/s",
              "sim_s/hour", "particles", "full_wall_s");
  const std::vector<std::pair<const char*, v1::JobKind>> kinds = {
      {"repose", v1::REPOSE}, {"short_feeder", v1::SHORT_FEEDER}, {"long_feeder", v1::LONG_FEEDER}};
  for (const auto& [name, kind] : kinds) {
    if (!o.jobs.empty() && std::find(o.jobs.begin(), o.jobs.end(), name) == o.jobs.end()) continue;
    for (const std::string& preset : o.presets) {
      v1::JobSpec s = spec_of(kind, preset);
      auto resolved = jobs::resolve_spec(s);
      if (!resolved.ok()) return 1;
      const v1::Params& p = resolved->params();
      const bool feeder = kind != v1::REPOSE;
      // The full job's simulated time: fill + turning, or the longest pour + settling.
      const double full = feeder ? p.fill_time() + p.sim_time() : p.sim_time() + p.settle_time_max();
      std::vector<std::string> extra;
      bool shortened = false;
      const double short_time = preset == "paper" ? o.paper_sim_time : o.quick_sim_time;
      if (short_time > 0) {
        shortened = true;
        std::ostringstream v;
        v << short_time;
        extra.push_back("sim_time=" + v.str());
        if (!feeder) extra.push_back("settle_time_max=" + v.str());
      }
      auto r = run(s, o, extra);
      if (r.ok()) speed_line(name, preset.c_str(), *r, full, shortened);
    }
  }
  return 0;
}

bool wanted(const Options& o, const std::string& name) {
  return o.only.empty() || std::find(o.only.begin(), o.only.end(), name) != o.only.end();
}

// How a repose heap ended: settled after how long, or the kinetic energy it still had.
std::string settling(std::map<std::string, double>& m) {
  char text[96];
  if (m["settled"] == 1)
    std::snprintf(text, sizeof text, "settled in %.2f s", m["settle_time_s"]);
  else
    std::snprintf(text, sizeof text, "NOT settled (KE %.2g m g d)", m["kinetic_energy_rel"]);
  return text;
}

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

int checks(const Options& o) {
  std::printf("# jobs_bench checks, %d threads, seeds %d\n", o.threads, o.seeds);
  if (wanted(o, "repose_adhesion")) {
    for (double f : o.repose_adhesions) {
      std::vector<double> angle, porosity;
      for (int k = 0; k < o.repose_seeds; ++k) {
        auto r = run(spec_of(v1::REPOSE, "quick", std::uint64_t(k + 1)), o,
                     {"adhesion_force=" + num(f), "adhesion_scaling=area"});
        if (!r.ok()) continue;
        auto m = scalars(*r);
        angle.push_back(m["repose_angle_deg"]);
        porosity.push_back(m["porosity"]);
        std::printf("repose_adhesion  F=%-7g seed %d angle %6.2f +- %5.2f deg  porosity %.4f  heap %4.0f  %s  wall %.0f s\n",
                    f, k + 1, m["repose_angle_deg"], m["repose_angle_spread_deg"], m["porosity"], m["heap_particles"],
                    settling(m).c_str(), r->provenance().wall_seconds());
        std::fflush(stdout);
      }
      if (angle.size() > 1)
        std::printf("repose_adhesion  F=%-7g over %zu seeds: angle %.2f, seed-to-seed sd %.2f deg (standard error %.2f); "
                    "porosity %.4f, sd %.4f\n",
                    f, angle.size(), analysis::mean(angle), analysis::sample_std_dev(angle), analysis::std_error_of_mean(angle),
                    analysis::mean(porosity), analysis::sample_std_dev(porosity));
    }
  }
  if (wanted(o, "repose_rolling")) {
    for (double mu : {0.0, 0.1, 0.3}) {
      auto r = run(spec_of(v1::REPOSE, "quick"), o, {"rolling_friction=" + num(mu)});
      if (!r.ok()) continue;
      auto m = scalars(*r);
      std::printf("repose_rolling   mu_r=%-4g angle %6.2f +- %5.2f deg  porosity %.4f  heap %4.0f  %s  wall %.0f s\n", mu,
                  m["repose_angle_deg"], m["repose_angle_spread_deg"], m["porosity"], m["heap_particles"],
                  settling(m).c_str(), r->provenance().wall_seconds());
      std::fflush(stdout);
    }
  }
  if (wanted(o, "alpha_rps")) {
    std::vector<double> n, x;
    for (double rps : {0.4, 0.5, 0.6, 0.7, 0.82}) {
      auto r = run(spec_of(v1::SHORT_FEEDER, "quick"), o, {"rps=" + num(rps)});
      if (!r.ok()) continue;
      auto m = scalars(*r);
      n.push_back(rps);
      x.push_back(m["feed_rate_g_s"]);
      std::printf("alpha_rps        N=%-5g X %8.3f +- %6.3f g/s  alpha %7.3f g/rev  bound %6.2f  steady %5.3f s  wall %.0f s\n",
                  rps, m["feed_rate_g_s"], m["feed_rate_stderr_g_s"], m["alpha_g_per_rev"],
                  m["alpha_geometric_bound_g_per_rev"], m["steady_start_s"], r->provenance().wall_seconds());
      std::fflush(stdout);
    }
    if (n.size() >= 2) {
      auto fit = analysis::fit_alpha(n, x);
      if (fit.ok())
        std::printf("alpha_rps        fit: alpha %.4f +- %.4f g/rev, R^2 %.5f (centred %.4f), %s%s\n", fit->alpha,
                    fit->alpha_std_error, fit->r_squared, fit->r_squared_centred,
                    fit->nonlinear ? "FLAGGED non-linear: " : "linear", fit->reason.c_str());
    }
  }
  if (wanted(o, "alpha_adhesion")) {
    for (double f : o.adhesions) {
      std::vector<double> a;
      for (int k = 0; k < o.seeds; ++k) {
        auto r = run(spec_of(v1::SHORT_FEEDER, "quick", std::uint64_t(k + 1)), o,
                     {"adhesion_force=" + num(f), "adhesion_scaling=area"});
        if (!r.ok()) continue;
        a.push_back(scalars(*r)["alpha_g_per_rev"]);
        std::printf("alpha_adhesion   F=%-7g seed %d alpha %7.3f g/rev  wall %.0f s\n", f, k + 1, a.back(),
                    r->provenance().wall_seconds());
        std::fflush(stdout);
      }
      if (!a.empty())
        std::printf("alpha_adhesion   F=%-7g mean alpha %.3f g/rev, standard error %.3f over %zu seeds\n", f,
                    analysis::mean(a), a.size() > 1 ? analysis::std_error_of_mean(a) : std::nan(""), a.size());
    }
  }
  if (wanted(o, "alpha_rpm_scale")) {
    for (double sc : {33.0, 8.0, 1.0}) {
      auto r = run(spec_of(v1::SHORT_FEEDER, "quick"), o, {"rpm_scale=" + num(sc)});
      if (!r.ok()) continue;
      auto m = scalars(*r);
      std::printf("alpha_rpm_scale  scale=%-3g Fr %7.3f alpha %7.3f +- %6.3f g/rev  windows %2.0f  wall %.0f s\n", sc,
                  m["froude"], m["alpha_g_per_rev"], m["alpha_stderr_g_per_rev"], m["feed_windows"],
                  r->provenance().wall_seconds());
      std::fflush(stdout);
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Speed of the DEM jobs and the issue-3 physics checks"};
  Options o;
  app.require_subcommand(1);
  auto* sp = app.add_subcommand("speed", "wall time and particle-steps/s per job, quick and paper scale");
  auto* ch = app.add_subcommand("checks", "the physics checks (sweeps at the quick preset)");
  for (auto* c : {sp, ch}) {
    c->add_option("--threads", o.threads, "OpenMP threads (0 = default)");
    c->add_option("--set", o.sets, "key=value applied to every run")->take_all();
  }
  sp->add_option("--paper-sim-time", o.paper_sim_time, "simulated s of a shortened paper-scale run");
  sp->add_option("--quick-sim-time", o.quick_sim_time, "shorten the quick runs to this simulated s (0: full)");
  sp->add_option("--presets", o.presets, "which presets")->delimiter(',')->check(CLI::IsMember({"quick", "paper", "test"}));
  sp->add_option("--jobs", o.jobs, "which jobs")->delimiter(',');
  ch->add_option("--seeds", o.seeds, "seeds for alpha_adhesion");
  ch->add_option("--adhesions", o.adhesions, "adhesion forces (N) for alpha_adhesion")->delimiter(',');
  ch->add_option("--repose-seeds", o.repose_seeds, "seeds for repose_adhesion (its seed-to-seed scatter)");
  ch->add_option("--repose-adhesions", o.repose_adhesions, "adhesion forces (N) for repose_adhesion")->delimiter(',');
  ch->add_option("--only", o.only, "which checks")->delimiter(',');
  CLI11_PARSE(app, argc, argv);
  return sp->parsed() ? speed(o) : checks(o);
}
