// The emulator loop's false-positive rate measured on DEM runs the emulator did not see
// (docs/loop.md, "Power"): from an emulator file, each seed's runs on the base model's
// slice (the base line) are held out in turn and the emulator refitted without them; the
// held-out runs, one heap and one feeder run at each base-line point, ordered by adhesion,
// become null datasets of the lab's design (5 levels of angle, porosity and alpha; the
// lab's noise on top, u = sqrt(lab^2 + one run's simulation variance)); the loop decides on
// each with the shipped rule. Nothing is hidden in them, so every term added is a false
// positive, made by the emulator's error where no DEM run told it the answer.
//
// Honest limits, printed with the figure: the held-out runs' points are not held out (the
// other seed's runs at the same inputs stay in), and the datasets share runs (five of six
// points each), so they are not independent; the interval assumes they are.
//
//   build/loop/loop_heldout_null [--emulator data/emulators/quick.json] [--bootstrap 99]
//                                [--draws 1] [--seed 1] [--json out.json]
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "dem/loop/emulator_loop.hpp"

using namespace dem;
using namespace dem::loop;

namespace {

// The lab's repeatability, as `demctl synth` draws it (docs/measurements.md).
double lab_sd(const std::string& obs, double v) {
  if (obs == "repose_angle_deg") return 1.5;
  if (obs == "porosity") return 0.01;
  return std::max(0.05, 0.04 * std::abs(v));  // alpha_short, g/rev
}

// Wilson's score interval for k of n at 95 %.
std::pair<double, double> wilson(int k, int n) {
  const double z = 1.959964, p = static_cast<double>(k) / n, d = 1 + z * z / n;
  const double c = (p + z * z / (2.0 * n)) / d, h = z * std::sqrt(p * (1 - p) / n + z * z / (4.0 * n * n)) / d;
  return {std::max(0.0, c - h), std::min(1.0, c + h)};
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"the emulator loop's false-positive rate on held-out DEM runs of the base model's slice"};
  std::string path = "data/emulators/quick.json", json_out;
  int bootstrap = 99, draws = 1;
  std::uint64_t seed = 1;
  app.add_option("--emulator", path, "emulator file")->capture_default_str();
  app.add_option("--bootstrap", bootstrap, "null datasets of each decision")->check(CLI::Range(19, 100000))->capture_default_str();
  app.add_option("--draws", draws, "lab-noise draws per held-out dataset")->check(CLI::Range(1, 100))->capture_default_str();
  app.add_option("--seed", seed, "of the lab-noise draws")->capture_default_str();
  app.add_option("--json", json_out, "write every decision here");
  CLI11_PARSE(app, argc, argv);

  std::ifstream in(path);
  if (!in) return std::fprintf(stderr, "cannot read %s\n", path.c_str()), 1;
  auto data = emulator_from_json(nlohmann::json::parse(in, nullptr, false));
  if (!data.ok()) return std::fprintf(stderr, "%s\n", data.error().to_string().c_str()), 1;
  const auto t0 = std::chrono::steady_clock::now();
  std::printf("emulator %s (%zu runs, physics %s); held out: each seed's base-line runs in turn\n",
              data->name.c_str(), data->runs.size(), data->physics_version.c_str());

  nlohmann::json all = nlohmann::json::array();
  int decided = 0, added = 0;
  for (std::uint64_t held : data->seeds) {
    EmulatorData train = *data;
    std::map<int, std::pair<const EmulatorRun*, const EmulatorRun*>> at;  // point -> (repose, short feeder)
    train.runs.clear();
    for (const auto& r : data->runs) {
      if (r.point < 0 && r.seed == held) {
        if (r.state != "succeeded") continue;
        (r.experiment == Experiment::kRepose ? at[r.point].first : at[r.point].second) = &r;
        continue;
      }
      train.runs.push_back(r);
    }
    std::vector<std::pair<double, int>> points;  // (adhesion, point) with both runs held out
    for (const auto& [p, runs] : at)
      if (runs.first && runs.second) points.push_back({runs.first->params.at("adhesion_force"), p});
    std::sort(points.begin(), points.end());
    if (points.size() < 5) {
      std::printf("seed %llu: %zu base-line points with both runs, 5 needed: skipped\n",
                  static_cast<unsigned long long>(held), points.size());
      continue;
    }
    auto em = Emulator::fit(train);
    if (!em.ok()) return std::fprintf(stderr, "%s\n", em.error().to_string().c_str()), 1;
    // Five levels: every choice of one point to leave out (one choice when there are five).
    const size_t choices = points.size() == 5 ? 1 : points.size();
    for (size_t omit = 0; omit < choices; ++omit) {
      std::vector<int> levels;
      for (size_t k = 0; k < points.size() && levels.size() < 5; ++k)
        if (choices == 1 || k != omit) levels.push_back(points[k].second);
      for (int draw = 0; draw < draws; ++draw) {
        std::mt19937_64 rng(seed * 1000003ULL + held * 1009ULL + omit * 101ULL + static_cast<std::uint64_t>(draw));
        std::normal_distribution<double> z;
        Dataset ds;
        ds.name = "held-out seed " + std::to_string(held) + ", without point " +
                  std::to_string(choices == 1 ? 0 : points[omit].second);
        for (size_t l = 0; l < levels.size(); ++l) {
          const auto [heap, feeder] = at[levels[l]];
          auto row = [&](const EmulatorRun& run, const std::string& obs) {
            const auto* oe = em->find(run.experiment, obs);
            if (!oe || !run.observables.count(obs)) return;
            Measurement m;
            m.moisture_pct = 4.0 + 4.0 * static_cast<double>(l);
            m.observable = obs;
            const double v = run.observables.at(obs), lab = lab_sd(obs, v);
            m.value = v + lab * z(rng);
            m.uncertainty = std::sqrt(lab * lab + oe->predict(run.params).sim_var);  // one run's noise
            if (run.experiment != Experiment::kRepose) m.rps = run.params.at("rps");
            m.row = static_cast<int>(ds.rows.size()) + 2;
            ds.rows.push_back(m);
          };
          row(*heap, "repose_angle_deg");
          row(*heap, "porosity");
          row(*feeder, "alpha_short");
        }
        EmulatorLoopOptions o;
        o.bootstrap = bootstrap;
        o.power_datasets = 0;
        o.heldout = false;
        o.seed = seed + static_cast<std::uint64_t>(decided);
        auto rep = run_emulator_loop(ds, *em, o);
        if (!rep.ok()) return std::fprintf(stderr, "%s: %s\n", ds.name.c_str(), rep.error().to_string().c_str()), 1;
        ++decided;
        const bool term = rep->verdict == "term_added";
        added += term;
        std::printf("  %-36s %-16s %-14s %-20s p %.3f (%d nulls)\n", ds.name.c_str(), rep->verdict.c_str(),
                    rep->verdict_reason.c_str(), term ? rep->final_model.term.c_str() : "-", rep->p_family,
                    rep->bootstrap_used);
        std::fflush(stdout);
        all.push_back({{"dataset", ds.name}, {"verdict", rep->verdict}, {"verdict_reason", rep->verdict_reason},
                       {"term", rep->final_model.term}, {"p_family", rep->p_family}});
      }
    }
  }
  if (decided == 0) return std::fprintf(stderr, "no held-out dataset could be made\n"), 1;
  const auto [lo, hi] = wilson(added, decided);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("false positives (a term added where nothing is hidden): %d of %d, rate %.3f, 95 %% Wilson interval "
              "%.3f .. %.3f (the datasets share runs: the interval is narrower than their dependence allows); "
              "B = %d, %.0f s\n",
              added, decided, static_cast<double>(added) / decided, lo, hi, bootstrap, wall);
  if (!json_out.empty())
    std::ofstream(json_out) << nlohmann::json{{"decisions", all}, {"added", added}, {"datasets", decided},
                                              {"bootstrap", bootstrap}, {"wall_s", wall}}
                                   .dump(1)
                            << "\n";
  return 0;
}
