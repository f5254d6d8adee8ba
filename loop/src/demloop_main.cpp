// demloop: the loop with measured data, from the command line.
//   demloop synth --out D.csv --truth T.json [--term rolling_friction=0.1] ...
//   demloop run D.csv --simulator standin [--json R.json] [--waves 2] [--confirm]
//   demloop reduce-feed --run 0.4:log1.csv --run 0.6:log2.csv --moisture 8 --feeder short
//   demloop reduce-shear points.csv --preshear-sigma 10000 --bulk-density 650 --moisture 8
// Only the analytic stand-in simulator is available here: `run` builds an emulator of it
// over a Halton design and decides with the one loop (loop.hpp), as `demctl loop` does on
// the DEM's emulator through the server, with the same flags.
#include "dem/loop/cli.hpp"
#include "dem/loop/dataset.hpp"
#include "dem/loop/emulator_file.hpp"
#include "dem/loop/loop.hpp"
#include "dem/loop/reduction.hpp"
#include "dem/loop/standin.hpp"
#include "dem/loop/synth.hpp"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <fstream>
#include <iostream>
#include <sstream>

#include "dem/code_version.h"  // generated at build time: DEM_CODE_VERSION

using namespace dem::loop;

namespace {

std::unique_ptr<Simulator> make_simulator(const std::string& name, double noise_scale) {
  if (name == "standin") return std::make_unique<StandinSimulator>(StandinOptions{noise_scale});
  return nullptr;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"demloop: calibrate against measured data, find the residual, trace it to a missing model term"};
  app.require_subcommand(1);

  // ---- synth ----
  auto* synth = app.add_subcommand("synth", "make a 'measured' dataset from a simulator with chosen terms");
  SynthFlags sf;
  std::string s_sim = "standin";
  double s_sim_noise = 1.0;
  add_synth_flags(*synth, sf);
  synth->add_option("--simulator", s_sim, "simulator (standin; the DEM runs through demctl synth)");
  synth->add_option("--sim-noise", s_sim_noise, "stand-in simulation-noise scale");

  // ---- run ----
  auto* run = app.add_subcommand("run", "run the loop on a dataset");
  std::string r_data, r_sim = "standin";
  LoopFlags loop_flags;
  double r_sim_noise = 1.0;
  int r_points = 40, r_base_line = 6;
  run->add_option("dataset", r_data, "dataset CSV (docs/measurements.md)")->required();
  run->add_option("--simulator", r_sim, "simulator: standin (the DEM runs through demctl loop)");
  run->add_option("--sim-noise", r_sim_noise, "stand-in simulation-noise scale");
  run->add_option("--design-points", r_points, "Halton points of the stand-in's emulator")
      ->check(CLI::Range(8, 400))
      ->capture_default_str();
  run->add_option("--base-line", r_base_line, "points on the base model's slice besides them")
      ->check(CLI::Range(0, 40))
      ->capture_default_str();
  add_loop_flags(*run, loop_flags);

  // ---- reduce-feed ----
  auto* rf = app.add_subcommand("reduce-feed", "load-cell logs -> X per run and alpha (rows of the dataset format)");
  std::vector<std::string> rf_runs;
  double rf_moist = 0;
  std::string rf_feeder = "short", rf_source = "lab";
  rf->add_option("--run", rf_runs, "RPS:LOG.csv (columns time_s and mass_kg or mass_g)")->required();
  rf->add_option("--moisture", rf_moist, "moisture %")->required();
  rf->add_option("--feeder", rf_feeder, "short or long");
  rf->add_option("--source", rf_source, "source column");

  // ---- reduce-shear ----
  auto* rs = app.add_subcommand("reduce-shear", "yield-locus points -> f_c, sigma_1, FI, ffc (rows of the dataset format)");
  std::string rs_file, rs_source = "lab";
  double rs_sig = 0, rs_tau = kNan, rs_rho = 0, rs_moist = 0;
  rs->add_option("points", rs_file, "CSV with sigma_pa,tau_pa")->required();
  rs->add_option("--preshear-sigma", rs_sig, "normal stress of the consolidation, Pa")->required();
  rs->add_option("--preshear-tau", rs_tau, "steady-state shear stress at pre-shear, Pa (default: on the locus)");
  rs->add_option("--bulk-density", rs_rho, "bulk density of the consolidated sample, kg/m^3")->required();
  rs->add_option("--moisture", rs_moist, "moisture %")->required();
  rs->add_option("--source", rs_source, "source column");

  CLI11_PARSE(app, argc, argv);
  std::string cmdline;
  for (int i = 0; i < argc; ++i) cmdline += (i ? " " : "") + std::string(argv[i]);

  try {
    if (*synth) {
      auto spec = synth_spec_from_flags(sf);
      if (!spec.ok()) return std::cerr << spec.error().to_string() << "\n", 2;
      auto sim = make_simulator(s_sim, s_sim_noise);
      if (!sim) return std::cerr << "unknown simulator '" << s_sim << "'\n", 2;
      auto res = synthesize(*spec, *sim);
      if (!res.ok()) return std::cerr << res.error().to_string() << "\n", 1;
      if (auto st = write_synth_outputs(*res, sf, cmdline, DEM_CODE_VERSION); !st.ok())
        return std::cerr << st.error().to_string() << "\n", 1;
      return 0;
    }
    if (*run) {
      auto ds = load_dataset(r_data);
      if (!ds.ok()) return std::cerr << "refused: " << ds.error().to_string() << "\n", 1;
      auto sim = make_simulator(r_sim, r_sim_noise);
      if (!sim) return std::cerr << "unknown simulator '" << r_sim << "' (only 'standin' here)\n", 2;
      auto opt = loop_options_from_flags(loop_flags);
      if (!opt.ok()) return std::cerr << opt.error().to_string() << "\n", 2;
      // The stand-in's emulator: every input the stand-in has, all three experiments.
      EmulatorData design;
      design.name = "standin";
      design.preset = "standin";
      design.physics_version = "standin";
      design.command = cmdline;
      design.points = r_points;
      design.base_line = r_base_line;
      design.seeds = {1, 2};
      // The experiments the dataset's rows need, in a fixed order.
      for (auto e : {Experiment::kRepose, Experiment::kShortFeeder, Experiment::kLongFeeder})
        if (std::any_of(ds->rows.begin(), ds->rows.end(), [e](const Measurement& m) { return experiment_of(m) == e; }))
          design.experiments.push_back(e);
      if (design.experiments.empty())
        return std::cerr << "refused: no row of " << r_data << " is predicted by a repose or feeder run\n", 1;
      design.inputs = default_emulator_inputs();
      std::cerr << "demloop: the stand-in's emulator: " << r_points << " Halton points and " << r_base_line
                << " on the base line, " << design.inputs.size() << " inputs, " << design.experiments.size()
                << " experiments, seeds 1 and 2\n";
      auto data = build_emulator(design, *sim);
      if (!data.ok()) return std::cerr << data.error().to_string() << "\n", 1;
      const int design_runs = sim->cost().simulations;
      auto rep = run_loop(*ds, *data, sim.get(), *opt, loop_flags, "demloop " + ds->name);
      if (!rep.ok()) return std::cerr << rep.error().to_string() << "\n", 1;
      rep->report.provenance = "STAND-IN: an emulator of the analytic stand-in (loop/src/standin.cpp), not of the "
                               "DEM: " + std::to_string(design_runs) + " design runs, " +
                               std::to_string(sim->cost().simulations - design_runs) + " after; code " +
                               DEM_CODE_VERSION;
      const nlohmann::json extra = {{"command", cmdline}, {"code_version", DEM_CODE_VERSION},
                                    {"simulator", sim->describe()}};
      if (auto st = write_loop_outputs(*rep, loop_flags, extra); !st.ok())
        return std::cerr << st.error().to_string() << "\n", 1;
      return 0;
    }
    if (*rf) {
      std::vector<FeedRun> runs;
      for (const auto& r : rf_runs) {
        const auto c = r.find(':');
        double rps = 0;
        if (c == std::string::npos || !parse_number(r.substr(0, c), rps)) return std::cerr << "--run needs RPS:FILE\n", 2;
        bool ok = false;
        const std::string t = read_text_file(r.substr(c + 1), ok);
        if (!ok) return std::cerr << "cannot read " << r.substr(c + 1) << "\n", 1;
        auto log = parse_load_cell_csv(t);
        if (!log.ok()) return std::cerr << r.substr(c + 1) << ": " << log.error().to_string() << "\n", 1;
        auto fr = reduce_feed_run(*log, rps);
        if (!fr.ok()) return std::cerr << r.substr(c + 1) << ": " << fr.error().to_string() << "\n", 1;
        runs.push_back(*fr);
      }
      auto red = reduce_alpha(runs);
      if (!red.ok()) return std::cerr << red.error().to_string() << "\n", 1;
      Dataset d;
      d.rows = alpha_measurements(*red, rf_moist, rf_feeder, rf_source);
      std::cout << write_dataset_csv(d);
      return 0;
    }
    if (*rs) {
      bool ok = false;
      const std::string t = read_text_file(rs_file, ok);
      if (!ok) return std::cerr << "cannot read " << rs_file << "\n", 1;
      auto pts = parse_shear_csv(t);
      if (!pts.ok()) return std::cerr << pts.error().to_string() << "\n", 1;
      auto red = reduce_shear_test({*pts, rs_sig, rs_tau, rs_rho});
      if (!red.ok()) return std::cerr << red.error().to_string() << "\n", 1;
      Dataset d;
      d.rows = shear_measurements(*red, rs_moist, rs_source);
      std::cout << write_dataset_csv(d);
      return 0;
    }
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
