// What a physics change costs when the old emulator is the new one's prior mean
// (emulator.hpp, ObservableEmulator::prior): from an old and a new emulator file of the
// same inputs, k of the new design's points (every run at each) are drawn at random; an
// emulator of the new physics is fitted from that sample alone, with the old emulator as
// its prior mean and without; each is scored on the new design's other points: the RMS of
// (the points' replicate mean - its prediction), in the observable's units. The full new
// design's leave-one-out RMSE is what a rebuild reaches; "old as is" the old emulator
// unchanged. Fewer points than inputs + 2 fit nothing (the GP's linear mean needs them).
//
// Two cases: the real physics change between two shipped files (--old, --new), and one
// that moves little, constructed: the new file's emulator stands for the old physics, and
// the "new" runs are its mean plus a stated smooth shift (the angle + 1 deg + 1 deg x the
// adhesion's place in its range, porosity + 0.005, alpha and feed rate x 1.03) plus fresh
// simulation noise from its noise model, at the same design points and seeds. It asks how
// many runs teach the prior a small change when the old emulator is right about the old
// physics; the output says it is constructed.
//
//   build/loop/emulator_prior_sample [--old data/emulators/quick-2026.12-a.json]
//                                    [--new data/emulators/quick.json] [--samples 7,10,15,20]
//                                    [--repeats 20] [--seed 1]
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "dem/loop/emulator.hpp"

using namespace dem;
using namespace dem::loop;

namespace {

Result<EmulatorData> read(const std::string& path) {
  std::ifstream in(path);
  if (!in) return invalid_argument("file", "cannot read " + path);
  return emulator_from_json(nlohmann::json::parse(in, nullptr, false));
}

// The constructed small change at a run: the old emulator's mean, the shift, fresh noise.
void shifted_run(EmulatorRun& r, const EmulatorData& d, const Emulator& old, std::mt19937_64& rng) {
  double u_adh = 0;
  for (const auto& in : d.inputs)
    if (in.param == "adhesion_force") u_adh = in.to_unit(r.params.at("adhesion_force"));
  std::normal_distribution<double> z;
  for (auto& [name, v] : r.observables) {
    const ObservableEmulator* oe = old.find(r.experiment, name);
    if (oe == nullptr) continue;
    const auto p = oe->predict(r.params);
    v = p.mean + std::sqrt(p.sim_var) * z(rng);
    if (name == "repose_angle_deg") v += 1.0 + 1.0 * u_adh;
    else if (name == "porosity") v += 0.005;
    else if (name == "bulk_density_kg_m3") v -= 0.005 * 1521;  // rho_p (1 - porosity), rho_p of the material
    else if (name == "alpha_short" || name == "feed_rate_g_s") v *= 1.03;
  }
}

double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

// Per (experiment, observable): RMS over the points not in `sample` of (mean - prediction).
std::map<std::string, double> score(const Emulator& em, const EmulatorData& truth, const std::set<int>& sample) {
  std::map<std::string, double> out;
  for (const auto& oe : em.observables()) {
    std::map<int, std::vector<double>> by_point;
    std::map<int, ParamMap> where;
    for (const auto& r : truth.runs) {
      if (r.experiment != oe.experiment || r.state != "succeeded" || sample.count(r.point)) continue;
      auto it = r.observables.find(oe.observable);
      if (it == r.observables.end()) continue;
      by_point[r.point].push_back(it->second);
      where[r.point] = r.params;
    }
    double s = 0;
    int n = 0;
    for (const auto& [point, vals] : by_point) {
      double mean = 0;
      for (double v : vals) mean += v;
      mean /= static_cast<double>(vals.size());
      const double r = mean - oe.predict(where[point]).mean;
      s += r * r;
      ++n;
    }
    if (n > 0) out[std::string(experiment_name(oe.experiment)) + " " + oe.observable] = std::sqrt(s / n);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"the runs a physics change needs when the old emulator is the new one's prior mean"};
  std::string old_path = "data/emulators/quick-2026.12-a.json", new_path = "data/emulators/quick.json";
  std::vector<int> samples = {7, 10, 15, 20};
  int repeats = 20;
  std::uint64_t seed = 1;
  app.add_option("--old", old_path, "the emulator of the physics before the change");
  app.add_option("--new", new_path, "the emulator of the physics after it (its full design)");
  app.add_option("--samples", samples, "design points in a sample")->delimiter(',');
  app.add_option("--repeats", repeats, "random samples per size")->check(CLI::Range(1, 1000));
  app.add_option("--seed", seed, "of the samples");
  CLI11_PARSE(app, argc, argv);

  auto old_data = read(old_path), new_data = read(new_path);
  if (!old_data.ok() || !new_data.ok())
    return std::fprintf(stderr, "%s\n", (!old_data.ok() ? old_data : new_data).error().to_string().c_str()), 1;
  struct Case {
    std::string what;
    EmulatorData before, after;
  };
  std::vector<Case> cases;
  cases.push_back({"real change: " + old_data->physics_version + " -> " + new_data->physics_version, *old_data, *new_data});
  {
    auto old_em = Emulator::fit(*new_data);
    if (!old_em.ok()) return std::fprintf(stderr, "%s\n", old_em.error().to_string().c_str()), 1;
    EmulatorData shifted = *new_data;
    std::mt19937_64 noise(seed + 1000);
    for (auto& r : shifted.runs)
      if (r.state == "succeeded") shifted_run(r, shifted, *old_em, noise);
    cases.push_back({"CONSTRUCTED small change: the emulator of " + new_data->physics_version +
                         " as the old physics, new runs = its mean + a smooth shift (angle +1..2 deg, porosity "
                         "+0.005, alpha x1.03) + fresh noise",
                     *new_data, shifted});
  }

  std::printf("# emulator_prior_sample: old %s, new %s, %d random samples per size, seed %llu\n", old_path.c_str(),
              new_path.c_str(), repeats, static_cast<unsigned long long>(seed));
  std::printf("# error: RMS over the new design's points outside the sample of (replicate mean - prediction), in "
              "the observable's units; median over the samples; '-': nothing fitted\n");
  for (const auto& c : cases) {
    auto prior = Emulator::fit(c.before);
    auto full = Emulator::fit(c.after);
    if (!prior.ok() || !full.ok()) return std::fprintf(stderr, "fit failed\n"), 1;
    std::printf("\n## %s\n", c.what.c_str());
    std::map<std::string, double> full_loo, no_change;
    for (const auto& oe : full->observables())
      full_loo[std::string(experiment_name(oe.experiment)) + " " + oe.observable] = oe.loo_rmse;
    no_change = score(*prior, c.after, {});
    std::vector<int> points;  // design points with a succeeded run
    for (const auto& r : c.after.runs)
      if (r.state == "succeeded" && std::find(points.begin(), points.end(), r.point) == points.end())
        points.push_back(r.point);
    std::printf("%-32s %7s %5s %12s %12s %12s %12s\n", "observable", "points", "runs", "with prior", "no prior",
                "old as is", "full LOO");
    std::mt19937_64 rng(seed);
    for (int k : samples) {
      std::map<std::string, std::vector<double>> with, without;
      int runs_total = 0;
      for (int rep = 0; rep < repeats; ++rep) {
        std::vector<int> pick = points;
        std::shuffle(pick.begin(), pick.end(), rng);
        pick.resize(std::min<size_t>(static_cast<size_t>(k), pick.size()));
        const std::set<int> sample(pick.begin(), pick.end());
        EmulatorData part = c.after;
        part.runs.clear();
        for (const auto& r : c.after.runs)
          if (sample.count(r.point)) part.runs.push_back(r);
        runs_total += static_cast<int>(part.runs.size());
        if (auto em = Emulator::fit(part, &*prior); em.ok())
          for (const auto& [name, v] : score(*em, c.after, sample)) with[name].push_back(v);
        if (auto em = Emulator::fit(part); em.ok())
          for (const auto& [name, v] : score(*em, c.after, sample)) without[name].push_back(v);
      }
      for (const auto& [name, loo] : full_loo) {
        auto cell = [](const std::vector<double>& v) {
          char t[32] = "-";
          if (!v.empty()) std::snprintf(t, sizeof t, "%.4g", median(v));
          return std::string(t);
        };
        const auto old_it = no_change.find(name);
        const std::string old_cell = old_it == no_change.end() ? "-" : cell({old_it->second});
        std::printf("%-32s %7d %5.1f %12s %12s %12s %12.4g\n", name.c_str(), k,
                    static_cast<double>(runs_total) / repeats, cell(with[name]).c_str(), cell(without[name]).c_str(),
                    old_cell.c_str(), loo);
      }
    }
  }
  return 0;
}
