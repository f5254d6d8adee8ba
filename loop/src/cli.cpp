#include "dem/loop/cli.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <map>
#include <fstream>
#include <iostream>
#include <sstream>

namespace dem::loop {

namespace {

Status write_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) return Error{Error::Code::kIo, path, "cannot write " + path};
  return {};
}

std::vector<std::string> split_commas(const std::string& text) {
  std::vector<std::string> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) v.push_back(item);
  return v;
}

}  // namespace

std::vector<double> parse_number_list(const std::string& text) {
  std::vector<double> v;
  for (const auto& item : split_commas(text)) {
    double x = 0;
    if (!parse_number(item, x)) throw CLI::ValidationError("'" + item + "' is not a number");
    v.push_back(x);
  }
  return v;
}

void parse_moisture_profile(const std::string& text, std::vector<double>& m, std::vector<double>& v) {
  m.clear();
  v.clear();
  for (const auto& item : split_commas(text)) {
    const auto c = item.find(':');
    double a = 0, b = 0;
    if (c == std::string::npos) {
      if (!parse_number(item, b)) throw CLI::ValidationError("'" + item + "' is not a number");
      v.push_back(b);
    } else {
      if (!parse_number(item.substr(0, c), a) || !parse_number(item.substr(c + 1), b))
        throw CLI::ValidationError("'" + item + "' is not moisture:value");
      m.push_back(a);
      v.push_back(b);
    }
  }
  if (v.size() > 1 && m.size() != v.size())
    throw CLI::ValidationError("mix of plain and moisture:value items in " + text);
}

void add_synth_flags(CLI::App& app, SynthFlags& f) {
  app.add_option("--out", f.out, "dataset CSV to write")->required();
  app.add_option("--truth", f.truth, "truth JSON to write (the terms used; not in the dataset)")->required();
  app.add_option("--spec", f.spec_file, "synth spec JSON (fields of SynthSpec); flags below override it");
  app.add_option("--moisture", f.moisture, "moisture levels, e.g. 4,8,12,16,20");
  app.add_option("--adhesion", f.adhesion, "true adhesion map moisture:N,..., log-linear, e.g. 4:2e-8,20:1.2e-6");
  app.add_option("--term", f.terms, "PARAM=VALUE or PARAM=m1:v1,m2:v2 (linear in moisture)");
  app.add_option("--option", f.options, "string Params, KEY=VALUE (rolling_model, size_distribution)");
  app.add_option("--distort", f.distortions, "OBSERVABLE:KIND:VALUE, KIND in scale|offset|speed_power|moisture_bump");
  app.add_option("--observables", f.observables, "comma-separated observables");
  app.add_option("--rps", f.rps, "speeds of the feed_rate_g_s rows, e.g. 0.4,0.6,0.82");
  // Digits only: CLI11 would read "-3" as 2^64 - 3.
  const CLI::Validator digits(
      [](const std::string& v) {
        return !v.empty() && std::all_of(v.begin(), v.end(), [](unsigned char c) { return std::isdigit(c); })
                   ? std::string()
                   : "a seed is a whole number >= 0, not '" + v + "'";
      },
      "UINT");
  app.add_option("--seed", f.seed, "measurement-noise seed")->check(digits);
  app.add_option("--noise-scale", f.noise_scale, "multiplies the measurement noise")->check(CLI::Range(0.0, 100.0));
  app.add_option("--replicates", f.replicates, "simulation seeds averaged per point (default 4)")
      ->check(CLI::Range(1, 64));
  app.add_option("--measure-adhesion", f.adhesion_exponent,
                 "add the grains' adhesion (adhesion_force_n) at every level, read from the true adhesion by the "
                 "coarse-graining law with this exponent (2 area .. 3 volume)")
      ->check(CLI::Range(0.0, 4.0));
  app.add_option("--adhesion-noise", f.adhesion_noise, "relative noise of those rows (default 0.2)")
      ->check(CLI::Range(0.001, 2.0));
}

Result<SynthSpec> synth_spec_from_flags(const SynthFlags& f) {
  SynthSpec spec;
  if (!f.spec_file.empty()) {
    bool ok = false;
    const std::string t = read_text_file(f.spec_file, ok);
    if (!ok) return Error{Error::Code::kIo, "--spec", "cannot read " + f.spec_file};
    const auto j = nlohmann::json::parse(t, nullptr, false);
    if (j.is_discarded()) return invalid_argument("--spec", f.spec_file + " is not JSON");
    auto sp = synth_spec_from_json(j);
    if (!sp.ok()) return sp.error();
    spec = *sp;
  }
  try {
    if (!f.moisture.empty()) spec.moisture_pct = parse_number_list(f.moisture);
    if (!f.adhesion.empty()) parse_moisture_profile(f.adhesion, spec.adhesion_moisture_pct, spec.adhesion_n);
    for (const auto& t : f.terms) {
      const auto eq = t.find('=');
      if (eq == std::string::npos) return invalid_argument("--term", "expected PARAM=VALUE, got " + t);
      TermTruth tt;
      tt.param = t.substr(0, eq);
      parse_moisture_profile(t.substr(eq + 1), tt.moisture_pct, tt.values);
      spec.terms.push_back(tt);
    }
    if (!f.rps.empty()) spec.rps = parse_number_list(f.rps);
  } catch (const CLI::ValidationError& e) {
    return invalid_argument("synth", e.what());
  }
  for (const auto& o : f.options) {
    const auto eq = o.find('=');
    if (eq == std::string::npos) return invalid_argument("--option", "expected KEY=VALUE, got " + o);
    spec.options[o.substr(0, eq)] = o.substr(eq + 1);
  }
  for (const auto& d : f.distortions) {
    const auto a = d.find(':'), b = d.rfind(':');
    double v = 0;
    if (a == std::string::npos || a == b || !parse_number(d.substr(b + 1), v))
      return invalid_argument("--distort", "expected OBSERVABLE:KIND:VALUE, got " + d);
    spec.distortions.push_back({d.substr(0, a), d.substr(a + 1, b - a - 1), v});
  }
  if (!f.observables.empty()) spec.observables = split_commas(f.observables);
  spec.seed = f.seed;
  spec.noise_scale = f.noise_scale;
  if (f.replicates > 0) spec.replicates = f.replicates;
  if (!std::isnan(f.adhesion_exponent)) spec.adhesion_exponent = f.adhesion_exponent;
  if (!std::isnan(f.adhesion_noise)) spec.adhesion_noise = f.adhesion_noise;
  return spec;
}

Status write_synth_outputs(SynthResult& res, const SynthFlags& f, const std::string& command,
                           const std::string& code_version) {
  res.truth["command"] = command;
  res.truth["code_version"] = code_version;
  if (auto st = save_dataset(res.dataset, f.out); !st.ok()) return st;
  if (auto st = write_file(f.truth, res.truth.dump(2) + "\n"); !st.ok()) return st;
  std::cout << "wrote " << res.dataset.rows.size() << " rows to " << f.out << ", truth to " << f.truth << "\n";
  return {};
}

void add_loop_flags(CLI::App& app, LoopFlags& f) {
  app.add_option("--json", f.json, "write the report as JSON");
  app.add_option("--text", f.text, "write the terminal report to a file too");
  app.add_option("--candidates", f.candidates,
                 "candidate effects to try, comma-separated: the emulator's inputs (rolling_friction, "
                 "wall_adhesion_force, friction_pp, size_spread, liquid_bridge_volume) or the lab's names for them "
                 "(rolling_resistance, wall_adhesion, moisture_friction, size_distribution, liquid_bridges); "
                 "default: every input of the emulator but adhesion and speed");
  app.add_flag("--quiet", f.quiet, "no terminal report");
  app.add_option("--bootstrap", f.bootstrap, "null datasets of the likelihood-ratio test")
      ->check(CLI::Range(19, 100000))
      ->capture_default_str();
  app.add_option("--bootstrap-refine", f.bootstrap_refine,
                 "where p falls within 0.01..0.1 the null grows to this many datasets")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  app.add_option("--power-datasets", f.power_datasets, "simulated datasets per power and self-check estimate")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  app.add_option("--discrepancy", f.discrepancy,
                 "OBSERVABLE=SD, a stated model discrepancy added to every such row's variance (repeatable)");
  app.add_option("--waves", f.waves,
                 "waves that run the simulator at the decision's points, add the runs to the emulator and decide "
                 "again (0: decide once)")
      ->check(CLI::Range(0, 20))
      ->capture_default_str();
  app.add_option("--wave-runs", f.wave_runs, "with --waves: simulator runs a wave at most")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  app.add_option("--run-budget", f.run_budget, "with --waves: simulator runs of all waves at most")
      ->check(CLI::Range(0, 10000))
      ->capture_default_str();
  app.add_flag("--confirm", f.confirm, "run the chosen model (and the base) on the simulator at its fitted points");
  app.add_option("--confirm-runs", f.confirm_runs, "with --confirm: at most this many runs")
      ->check(CLI::Range(1, 30))
      ->capture_default_str();
}

Result<EmulatorLoopOptions> loop_options_from_flags(const LoopFlags& f) {
  EmulatorLoopOptions o;
  o.bootstrap = f.bootstrap;
  o.bootstrap_refine = f.bootstrap_refine;
  o.power_datasets = f.power_datasets;
  for (const auto& item : f.discrepancy) {
    const auto eq = item.find('=');
    double sd = kNan;
    if (eq == std::string::npos || eq == 0 || !parse_number(item.substr(eq + 1), sd) || !(sd >= 0) ||
        !std::isfinite(sd))
      return invalid_argument("--discrepancy", "'" + item + "': OBSERVABLE=SD with a finite SD >= 0");
    o.discrepancy_sd[item.substr(0, eq)] = sd;
  }
  // The lab's names for the emulator's inputs (the names the loop's reports used before).
  const std::map<std::string, std::string> alias = {{"rolling_resistance", "rolling_friction"},
                                                    {"wall_adhesion", "wall_adhesion_force"},
                                                    {"moisture_friction", "friction_pp"},
                                                    {"size_distribution", "size_spread"},
                                                    {"liquid_bridges", "liquid_bridge_volume"}};
  for (const auto& item : split_commas(f.candidates)) {
    auto it = alias.find(item);
    o.candidates.push_back(it == alias.end() ? item : it->second);
  }
  return o;
}

}  // namespace dem::loop
