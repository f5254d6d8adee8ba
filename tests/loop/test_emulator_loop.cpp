// The loop on an emulator (emulator_loop.hpp) on a known world: an analytic "DEM" whose
// heap angle rises with adhesion and rolling resistance, whose porosity rises with
// adhesion only a little with rolling resistance, and whose feed rate falls with adhesion
// and hardly moves with rolling resistance, emulated from a Halton design with
// replicate noise. Datasets are drawn from it at five moisture levels with the lab's
// uncertainties, with and without a hidden rolling resistance: the decision's measured
// false-positive rate and power, over many datasets, are what these tests check.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "dem/loop/emulator_loop.hpp"

using namespace dem;
using namespace dem::loop;

namespace {

double unit_adhesion(double f) { return (std::log10(f) + 8) / (std::log10(2e-6) + 8); }
double force_at(double unit) { return std::pow(10.0, -8 + unit * (std::log10(2e-6) + 8)); }

double g_bend = 0;  // a curve in the heap's response to adhesion, which a sparse design misses

double world(const std::string& obs, double f, double mu_r, double rps) {
  const double a = unit_adhesion(f), r = mu_r / 0.4;
  if (obs == "repose_angle_deg") return 17 + 15 * a + 25 * r + g_bend * std::sin(3.14159265358979 * a);
  if (obs == "porosity") return 0.34 + 0.1 * a + 0.01 * r;
  (void)rps;
  return 15 - 8 * a - 0.5 * r;  // alpha_short, g/rev
}

// The world's runs at a Halton design of `points` points, every point at every seed.
EmulatorData world_data(int points, std::vector<std::uint64_t> seeds) {
    EmulatorData d;
    d.name = "world";
    d.preset = "analytic";
    d.physics_version = "w";
    d.inputs = *emulator_inputs({"adhesion_force", "rolling_friction", "rps"});
    d.experiments = {Experiment::kRepose, Experiment::kShortFeeder};
    d.points = points;
    d.seeds = std::move(seeds);
    std::mt19937_64 rng(99);
    std::normal_distribution<double> z;
    for (auto e : d.experiments)
      for (auto run : d.design_runs(e)) {
        run.state = "succeeded";
        run.physics_version = "w";
        const double f = run.params["adhesion_force"], mu = run.params["rolling_friction"];
        const double rps = run.params.count("rps") ? run.params["rps"] : 0.8;
        if (e == Experiment::kRepose) {
          run.observables["repose_angle_deg"] = world("repose_angle_deg", f, mu, rps) + 0.3 * z(rng);
          run.observables["porosity"] = world("porosity", f, mu, rps) + 0.002 * z(rng);
        } else {
          run.observables["alpha_short"] = world("alpha_short", f, mu, rps) + 0.05 * z(rng);
        }
        d.runs.push_back(run);
      }
    return d;
}

const Emulator& emulator() {
  static const Emulator em = [] {
    auto fitted = Emulator::fit(world_data(30, {1, 2, 3}));
    EXPECT_TRUE(fitted.ok());
    return *fitted;
  }();
  return em;
}

// Five moisture levels, adhesion rising with moisture (log-linear, or a sigmoid: a map
// the base model's free per-level adhesion holds as well); angle, porosity, alpha at
// each. `alpha_scale`: an effect outside every candidate (the feeders deliver less than
// any adhesion or rolling resistance explains, as a hidden wall friction would).
Dataset dataset(double hidden_mu_r, std::uint64_t seed, bool sigmoid = false, double alpha_scale = 1.0) {
  Dataset ds;
  ds.name = "world-" + std::to_string(seed);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> z;
  const double u_angle = 1.5, u_por = 0.01, u_alpha = 0.3;
  for (int l = 0; l < 5; ++l) {
    const double moisture = 4 + 4 * l;
    // At fixed places of the emulator's log range (unit coordinates), as the world is.
    const double u = sigmoid ? 0.1438 + 0.7190 / (1 + std::exp(-2.5 * (l - 2))) : 0.2876 + 0.1438 * l;
    const double f = force_at(u);
    for (const auto& [obs, u] : {std::pair<const char*, double>{"repose_angle_deg", u_angle}, {"porosity", u_por},
                                 {"alpha_short", u_alpha}}) {
      Measurement m;
      m.moisture_pct = moisture;
      m.observable = obs;
      m.value = world(obs, f, hidden_mu_r, 0.8) * (std::string(obs) == "alpha_short" ? alpha_scale : 1.0) + u * z(rng);
      m.uncertainty = u;
      m.rps = 0.8;
      m.row = static_cast<int>(ds.rows.size()) + 2;
      ds.rows.push_back(m);
    }
  }
  return ds;
}

bool any_added(const EmulatorLoopReport& r) {
  for (const auto& t : r.terms)
    if (t.added) return true;
  return false;
}

TEST(EmulatorLoop, HiddenRollingResistanceIsNamedAndNothingHiddenAddsNothing) {
  EmulatorLoopOptions o;
  o.bootstrap = 49;
  // The constant-term rule over many datasets (the laws and the growing null cost five times
  // as much; the shipped rule's false-positive rate is EmulatorLoopCandidates.NothingHiddenAddsNothing).
  o.moisture_laws = false;
  o.bootstrap_refine = 0;
  o.power_datasets = 0;
  o.candidates = {"rolling_friction"};
  const int trials = 50;
  int named = 0, false_added = 0, base_ok = 0, halved = 0;
  double mu_sum = 0;
  for (int t = 0; t < trials; ++t) {
    o.seed = 1 + static_cast<std::uint64_t>(t);
    auto hidden = run_emulator_loop(dataset(0.2, 100 + t), emulator(), o);
    ASSERT_TRUE(hidden.ok()) << hidden.error().to_string();
    if (any_added(*hidden)) {
      ++named;
      mu_sum += hidden->terms[0].value;
      // The held-out error (rows left out one at a time) of the final model against the base's.
      halved += hidden->final_heldout.z_rms <= 0.5 * hidden->base_heldout.z_rms;
      EXPECT_EQ(hidden->base_heldout.rows, 15);
    }
    auto null = run_emulator_loop(dataset(0.0, 500 + t), emulator(), o);
    ASSERT_TRUE(null.ok());
    false_added += any_added(*null);
    base_ok += null->verdict == "base_sufficient";
  }
  std::printf("hidden mu_r = 0.2 named in %d of %d datasets (mean mu_r %.3f), held-out z-RMS at least halved in %d; "
              "nothing hidden: a term added in %d, base_sufficient in %d of %d\n",
              named, trials, named ? mu_sum / named : 0.0, halved, false_added, base_ok, trials);
  EXPECT_GE(halved, named * 8 / 10) << "the held-out error is not halved";
  EXPECT_GE(named, trials * 8 / 10) << "power";
  ASSERT_GT(named, 0);
  EXPECT_NEAR(mu_sum / named, 0.2, 0.05);  // within 25 %
  EXPECT_LE(false_added, trials / 10) << "false positives";
  EXPECT_GE(base_ok, trials * 7 / 10);
}

// Truths outside the model class: a sigmoid adhesion map with nothing hidden adds
// nothing; an effect no candidate has is called unexplained, not given to a candidate.
TEST(EmulatorLoop, OutsideTheModelClass) {
  EmulatorLoopOptions o;
  o.bootstrap = 49;
  // The constant-term rule over many datasets (the laws and the growing null cost five times
  // as much; the shipped rule's false-positive rate is EmulatorLoopCandidates.NothingHiddenAddsNothing).
  o.moisture_laws = false;
  o.bootstrap_refine = 0;
  o.power_datasets = 0;
  o.candidates = {"rolling_friction"};
  const int trials = 20;
  int sigmoid_added = 0, other_added = 0, other_unexplained = 0;
  for (int t = 0; t < trials; ++t) {
    o.seed = 1 + static_cast<std::uint64_t>(t);
    auto sig = run_emulator_loop(dataset(0.0, 900 + t, true), emulator(), o);
    ASSERT_TRUE(sig.ok());
    sigmoid_added += any_added(*sig);
    auto other = run_emulator_loop(dataset(0.0, 1300 + t, false, 0.7), emulator(), o);
    ASSERT_TRUE(other.ok());
    other_added += any_added(*other);
    other_unexplained += other->verdict == "unexplained";
  }
  std::printf("sigmoid adhesion map, nothing hidden: a term added in %d of %d; feeders at 0.7x (no candidate): "
              "a term added in %d, unexplained in %d of %d\n",
              sigmoid_added, trials, other_added, other_unexplained, trials);
  EXPECT_LE(sigmoid_added, trials / 10);
  EXPECT_LE(other_added, trials / 10);
  EXPECT_GE(other_unexplained, trials * 9 / 10);
}

// Measured grain adhesion (adhesion_force_n rows). The world's model particles are 3 mm,
// the real grains 45.4 um, its adhesion input area-scaled (the quick preset's link): a grain
// pull-off force F_real reads as the input F_real (d_model / d_real)^(p - 2) when the
// coarse-graining law's exponent is p. 20 % measurement uncertainty on each force.
constexpr double kLog10Ratio = 1.8201;  // log10(3 mm / 45.4 um)

EmulatorLoopOptions with_link(EmulatorLoopOptions o) {
  o.adhesion_log10_factor = 2 * kLog10Ratio;  // area scaling
  o.log10_coarse_grain_ratio = kLog10Ratio;
  return o;
}

// Five levels as in dataset(), the chosen observables at each and a measured adhesion.
Dataset adhesion_dataset(double hidden_mu_r, double exponent, std::uint64_t seed,
                         const std::vector<std::string>& observables) {
  Dataset ds;
  ds.name = "world-adhesion-" + std::to_string(seed);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> z;
  const std::map<std::string, double> u = {{"repose_angle_deg", 1.5}, {"porosity", 0.01}, {"alpha_short", 0.3}};
  auto add = [&](double moisture, const std::string& obs, double value, double unc) {
    Measurement m;
    m.moisture_pct = moisture;
    m.observable = obs;
    m.value = value;
    m.uncertainty = unc;
    m.rps = 0.8;
    m.row = static_cast<int>(ds.rows.size()) + 2;
    ds.rows.push_back(m);
  };
  for (int l = 0; l < 5; ++l) {
    const double moisture = 4 + 4 * l, f = force_at(0.2876 + 0.1438 * l);
    for (const auto& obs : observables) add(moisture, obs, world(obs, f, hidden_mu_r, 0.8) + u.at(obs) * z(rng), u.at(obs));
    const double grains = f * std::pow(10.0, (2 - exponent) * kLog10Ratio) * std::exp(0.2 * z(rng));
    add(moisture, "adhesion_force_n", grains, 0.2 * grains);
  }
  return ds;
}

// With a measured adhesion the coarse-graining exponent is a candidate like any term: a
// world whose grains scale between area and volume (p = 2.5) is named, one at area (the
// model as built) adds nothing. The rows without the link are not predicted, and say why.
TEST(EmulatorLoop, MeasuredAdhesionNamesTheCoarseGrainingExponent) {
  EmulatorLoopOptions o = with_link({});
  o.bootstrap = 49;
  // The constant-term rule over many datasets (the laws and the growing null cost five times
  // as much; the shipped rule's false-positive rate is EmulatorLoopCandidates.NothingHiddenAddsNothing).
  o.moisture_laws = false;
  o.bootstrap_refine = 0;
  o.power_datasets = 0;
  o.heldout = false;  // the decision alone over the trials; the report below is scored in full
  o.candidates = {"rolling_friction", kAdhesionExponentTerm};
  const std::vector<std::string> all = {"repose_angle_deg", "porosity", "alpha_short"};
  const int trials = 50;
  int named = 0, false_added = 0, covered = 0;
  double p_sum = 0;
  for (int t = 0; t < trials; ++t) {
    o.seed = 1 + static_cast<std::uint64_t>(t);
    auto hidden = run_emulator_loop(adhesion_dataset(0.0, 2.5, 2000 + t, all), emulator(), o);
    ASSERT_TRUE(hidden.ok()) << hidden.error().to_string();
    for (const auto& s : hidden->terms)
      if (s.added && s.term == kAdhesionExponentTerm) {
        ++named;
        p_sum += s.value;
        covered += s.lo <= 2.5 && 2.5 <= s.hi;
      }
    auto null = run_emulator_loop(adhesion_dataset(0.0, 2.0, 2500 + t, all), emulator(), o);
    ASSERT_TRUE(null.ok());
    false_added += any_added(*null);
  }
  std::printf("hidden coarse-graining exponent 2.5: named in %d of %d (mean %.3f, interval holds 2.5 in %d); "
              "exponent 2 (as built): a term added in %d of %d\n",
              named, trials, named ? p_sum / named : 0.0, covered, false_added, trials);
  EXPECT_GE(named, trials * 8 / 10) << "power";
  ASSERT_GT(named, 0);
  EXPECT_NEAR(p_sum / named, 2.5, 0.1);
  EXPECT_GE(covered, named * 8 / 10);
  EXPECT_LE(false_added, trials / 10) << "false positives";

  o.heldout = true;
  auto rep = run_emulator_loop(adhesion_dataset(0.0, 2.5, 7, all), emulator(), o);
  ASSERT_TRUE(rep.ok());
  EXPECT_LT(rep->final_heldout.z_rms, 0.5 * rep->base_heldout.z_rms) << rep->text();
  ASSERT_EQ(rep->cross.size(), 3u);  // the heap, the feeders, and the measured adhesion predicting both
  EXPECT_EQ(rep->cross[2].fitted_on, "adhesion");
  EXPECT_EQ(rep->cross[2].n, 15);
  EXPECT_LT(rep->cross[2].z_rms_final, 0.5 * rep->cross[2].z_rms_base) << rep->text();
  EXPECT_NE(rep->text().find("tie the real grains' force to the model's"), std::string::npos);

  EmulatorLoopOptions unlinked = o;  // the caller did not say how the model scales adhesion
  unlinked.adhesion_log10_factor = kNan;
  unlinked.candidates = {"rolling_friction"};
  auto without = run_emulator_loop(adhesion_dataset(0.0, 2.5, 7, all), emulator(), unlinked);
  ASSERT_TRUE(without.ok());
  EXPECT_EQ(without->not_predicted.size(), 5u);
  EXPECT_NE(without->not_predicted[0].find("coarse-graining"), std::string::npos);
  unlinked.candidates = {kAdhesionExponentTerm};
  EXPECT_FALSE(run_emulator_loop(adhesion_dataset(0.0, 2.5, 7, all), emulator(), unlinked).ok());
}

// One heap angle a level is not testable alone (five rows, five adhesions); with the
// grains' adhesion measured at each level a hidden rolling resistance is named on it.
TEST(EmulatorLoop, MeasuredAdhesionMakesOneRowALevelTestable) {
  EmulatorLoopOptions o = with_link({});
  o.bootstrap = 49;
  // The constant-term rule over many datasets (the laws and the growing null cost five times
  // as much; the shipped rule's false-positive rate is EmulatorLoopCandidates.NothingHiddenAddsNothing).
  o.moisture_laws = false;
  o.bootstrap_refine = 0;
  o.power_datasets = 0;
  o.heldout = false;
  o.candidates = {"rolling_friction"};
  const int trials = 50;
  int named = 0, false_added = 0;
  double mu_sum = 0;
  for (int t = 0; t < trials; ++t) {
    o.seed = 1 + static_cast<std::uint64_t>(t);
    auto hidden = run_emulator_loop(adhesion_dataset(0.2, 2.0, 3000 + t, {"repose_angle_deg"}), emulator(), o);
    ASSERT_TRUE(hidden.ok()) << hidden.error().to_string();
    if (any_added(*hidden)) ++named, mu_sum += hidden->terms[0].value;
    auto null = run_emulator_loop(adhesion_dataset(0.0, 2.0, 3500 + t, {"repose_angle_deg"}), emulator(), o);
    ASSERT_TRUE(null.ok());
    false_added += any_added(*null);
  }
  std::printf("one angle a level + measured adhesion, hidden mu_r = 0.2: named in %d of %d (mean %.3f); "
              "nothing hidden: a term added in %d of %d\n",
              named, trials, named ? mu_sum / named : 0.0, false_added, trials);
  EXPECT_GE(named, trials * 8 / 10) << "power";
  ASSERT_GT(named, 0);
  EXPECT_NEAR(mu_sum / named, 0.2, 0.05);
  EXPECT_LE(false_added, trials / 10) << "false positives";

  Dataset angles_only = adhesion_dataset(0.2, 2.0, 7, {"repose_angle_deg"});
  std::erase_if(angles_only.rows, [](const Measurement& m) { return m.observable == "adhesion_force_n"; });
  auto rep = run_emulator_loop(angles_only, emulator(), o);
  ASSERT_TRUE(rep.ok());
  EXPECT_TRUE(rep->terms.empty());
  // Offered both, the rolling resistance is chosen over a mis-scaled adhesion: lifting the
  // steepest heaps by a shift of adhesion alone runs past the emulator's adhesion range.
  o.candidates = {"rolling_friction", kAdhesionExponentTerm};
  auto both = run_emulator_loop(adhesion_dataset(0.2, 2.0, 7, {"repose_angle_deg"}), emulator(), o);
  ASSERT_TRUE(both.ok());
  EXPECT_EQ(both->final_model.term, "rolling_friction") << both->text();
}

TEST(EmulatorLoop, ReportsItsOwnPowerFalsePositivesAndCrossPrediction) {
  EmulatorLoopOptions o;
  o.bootstrap = 49;
  o.power_datasets = 40;
  o.candidates = {"rolling_friction"};
  auto rep = run_emulator_loop(dataset(0.2, 7), emulator(), o);
  ASSERT_TRUE(rep.ok()) << rep.error().to_string();
  ASSERT_EQ(rep->terms.size(), 1u);
  const auto& t = rep->terms[0];
  EXPECT_TRUE(t.added);
  EXPECT_TRUE(t.off_excluded);
  EXPECT_LT(t.lo, 0.2);
  EXPECT_GT(t.hi, 0.2);
  EXPECT_GT(t.power, 0.7);
  // Drawn from the null that set the critical value: reported as a check of the bootstrap,
  // never as the decision's false-positive rate (that needs data the emulator did not make).
  EXPECT_TRUE(std::isfinite(rep->null_self_check_rate));
  EXPECT_NE(rep->text().find("not a false-positive rate"), std::string::npos);
  EXPECT_FALSE(rep->to_json().contains("false_positive_rate"));
  EXPECT_EQ(rep->verdict_reason, "term_named");
  EXPECT_LT(rep->final_model.z_rms, 0.5 * rep->base.z_rms);
  ASSERT_EQ(rep->cross.size(), 2u);
  // Adhesion fitted to the heap alone mispredicts the feeder without the term.
  EXPECT_LT(rep->cross[0].z_rms_final, rep->cross[0].z_rms_base);
  EXPECT_NE(rep->text().find("ADDED"), std::string::npos);
  EXPECT_EQ(rep->to_json()["verdict"], "term_added");
}

// The world as a Simulator (what the DEM is to a real emulator), optionally biased on the
// heap angle so that the emulator no longer stands in for it.
class WorldSimulator final : public Simulator {
 public:
  explicit WorldSimulator(double angle_bias) : bias_(angle_bias) {}
  std::string name() const override { return "world"; }
  Result<std::vector<SimOutcome>> evaluate(const SimRequest& req) override {
    std::vector<SimOutcome> out;
    for (const auto& p : req.points) {
      const double f = p.params.at("adhesion_force"), mu = p.params.at("rolling_friction");
      SimOutcome o;
      if (p.experiment == Experiment::kRepose) {
        o["repose_angle_deg"] = {world("repose_angle_deg", f, mu, 0.8) + bias_, 0.3 / std::sqrt(2.0), 2};
        o["porosity"] = {world("porosity", f, mu, 0.8), 0.002 / std::sqrt(2.0), 2};
      } else {
        o["alpha_short"] = {world("alpha_short", f, mu, p.params.at("rps")), 0.05 / std::sqrt(2.0), 2};
      }
      runs_ += static_cast<int>(req.seeds.size());
      out.push_back(o);
    }
    return out;
  }
  SimCost cost() const override { return {}; }
  nlohmann::json describe() const override { return {}; }
  int runs() const { return runs_; }

 private:
  double bias_;
  int runs_ = 0;
};

TEST(EmulatorLoop, TheChosenModelIsConfirmedOnTheSimulatorItStandsFor) {
  EmulatorLoopOptions o;
  o.bootstrap = 39;
  o.power_datasets = 0;
  o.candidates = {"rolling_friction"};
  const Dataset ds = dataset(0.2, 7);
  auto rep = run_emulator_loop(ds, emulator(), o);
  ASSERT_TRUE(rep.ok());
  ASSERT_EQ(rep->final_model.term, "rolling_friction") << rep->text();
  WorldSimulator same(0.0), biased(5.0);
  auto good = confirm_on_simulator(*rep, emulator(), ds, same);
  ASSERT_TRUE(good.ok()) << good.error().to_string();
  // The chosen model and the base it was preferred to, 5 levels x (repose, short feeder)
  // each: 20 points, so one seed within the limit of 30 runs.
  EXPECT_EQ(good->runs, 20);
  EXPECT_EQ(same.runs(), 20);
  EXPECT_EQ(good->points.size(), 30u);
  EXPECT_TRUE(std::isfinite(good->base_z_rms));
  EXPECT_TRUE(good->consistent) << good->text();
  int base_points = 0;
  for (const auto& p : good->points) base_points += p.model == "base";
  EXPECT_EQ(base_points, 15);
  auto bad = confirm_on_simulator(*rep, emulator(), ds, biased);
  ASSERT_TRUE(bad.ok());
  EXPECT_FALSE(bad->consistent) << bad->text();
  auto capped = confirm_on_simulator(*rep, emulator(), ds, same, {1, 2}, 6);
  ASSERT_TRUE(capped.ok());
  EXPECT_LE(capped->runs, 6);
  EXPECT_FALSE(capped->note.empty());
}

// Waves on a sparse emulator of a curved world: each wave runs the simulator at the
// decision's points and adds them, so the emulator's sd where the loop decides falls; the
// grown emulator is a valid file of format 2 (the design's file stays format 1).
TEST(EmulatorLoop, WavesGrowTheEmulatorWhereItDecides) {
  g_bend = 6;
  const EmulatorData sparse = world_data(8, {1, 2});
  const Dataset ds = dataset(0.0, 3);
  WorldSimulator dem(0.0);
  EmulatorLoopOptions o;
  o.bootstrap = 39;
  o.power_datasets = 0;
  o.heldout = false;
  o.candidates = {"rolling_friction"};
  o.moisture_laws = false;
  o.bootstrap_refine = 0;
  WaveOptions w;
  w.max_waves = 3;
  w.runs_per_wave = 10;
  w.run_budget = 30;
  w.label = "loop test";
  auto out = run_emulator_waves(ds, sparse, dem, o, w);
  g_bend = 0;
  ASSERT_TRUE(out.ok()) << out.error().to_string();
  std::printf("%s", out->text().c_str());
  ASSERT_GE(out->waves.size(), 2u);
  EXPECT_LE(out->runs, w.run_budget);
  EXPECT_EQ(out->runs, dem.runs());
  EXPECT_GT(out->added_runs, 0);
  EXPECT_LT(out->waves.back().max_sd_ratio, out->waves.front().max_sd_ratio) << out->text();
  EXPECT_TRUE(out->stop_reason == "converged" || out->stop_reason == "wave limit" || out->stop_reason == "run budget");
  for (const auto& r : out->grown.runs)
    if (r.point == 0) EXPECT_EQ(r.added.rfind("loop test / wave ", 0), 0u) << r.added;
  const auto j = to_json(out->grown);
  EXPECT_EQ(j["format"], "dem-emulator/2");
  EXPECT_EQ(to_json(sparse)["format"], "dem-emulator/1");
  auto back = emulator_from_json(j);
  ASSERT_TRUE(back.ok()) << back.error().to_string();
  EXPECT_TRUE(check_emulator(*back).ok());
  EXPECT_EQ(back->runs.size(), out->grown.runs.size());
  EXPECT_EQ(out->to_json()["waves"].size(), out->waves.size());
  // Nothing hidden: the verdict keeps the base, and the rival candidate, plausible, is run
  // at its own best fit in every wave that ran (the history match rules out none here).
  for (const auto& wave : out->waves)
    if (wave.runs > 0) {
      EXPECT_EQ(wave.candidates_run, std::vector<std::string>{"rolling_friction"}) << out->text();
      EXPECT_TRUE(wave.ruled_out.empty());
    }
}

// History matching on the profile's grid: with mu_r = 0.2 hidden, the base model misfits
// some row by more than 3 (ruled out), and the candidate's plausible values hold the truth.
TEST(EmulatorLoop, TheHistoryMatchRulesOutTheBaseAndKeepsTheTruthPlausible) {
  EmulatorLoopOptions o;
  o.bootstrap = 39;
  o.bootstrap_refine = 0;
  o.power_datasets = 0;
  o.heldout = false;
  o.moisture_laws = false;
  auto rep = run_emulator_loop(dataset(0.2, 5), emulator(), o);
  ASSERT_TRUE(rep.ok()) << rep.error().to_string();
  EXPECT_GT(rep->base_implausibility, 3.0) << rep->text();
  ASSERT_EQ(rep->terms.size(), rep->candidate_fits.size());
  const auto& t = rep->terms.front();
  EXPECT_EQ(t.term, "rolling_friction");
  EXPECT_LE(t.implausibility, 3.0);
  EXPECT_LE(t.plausible_lo, 0.2) << rep->text();
  EXPECT_GE(t.plausible_hi, 0.2) << rep->text();
  EXPECT_LT(t.plausible_share, 1.0) << "the data rule some values out";
  EXPECT_NE(rep->text().find("history match"), std::string::npos);
}

// A base_sufficient verdict says what it rules out and what the design could have seen;
// where a candidate's power is low, the report names the rows that would raise it: here
// the heap's angle, the one observable that sees rolling resistance, left out of the data.
TEST(EmulatorLoop, SaysWhatTheDesignDetectsAndWhichRowsWouldRaiseItsPower) {
  EmulatorLoopOptions o;
  o.bootstrap = 39;
  o.power_datasets = 40;
  o.heldout = false;
  o.candidates = {"rolling_friction"};
  o.bootstrap_refine = 0;
  auto rep = run_emulator_loop(dataset(0.0, 11), emulator(), o);
  ASSERT_TRUE(rep.ok());
  ASSERT_EQ(rep->verdict, "base_sufficient") << rep->text();
  const auto& t = rep->terms[0];
  EXPECT_GT(t.detectable_size, 0.0);
  EXPECT_LT(t.detectable_size, 0.2);  // the clear size is named in 49 of 50 known-world datasets
  EXPECT_NE(rep->conclusion.find("this design detects it (power 0.8) from"), std::string::npos) << rep->conclusion;
  Dataset blind = dataset(0.0, 11);
  blind.rows.erase(std::remove_if(blind.rows.begin(), blind.rows.end(),
                                  [](const Measurement& m) { return m.observable == "repose_angle_deg"; }),
                   blind.rows.end());
  auto low = run_emulator_loop(blind, emulator(), o);
  ASSERT_TRUE(low.ok());
  ASSERT_EQ(low->terms.size(), 1u);
  EXPECT_LT(low->terms[0].power, 0.8) << low->text();
  ASSERT_FALSE(low->terms[0].suggested_rows.empty()) << low->text();
  EXPECT_EQ(low->terms[0].suggested_rows[0].rfind("repose_angle_deg at ", 0), 0u) << low->terms[0].suggested_rows[0];
}

TEST(EmulatorLoop, PreflightSaysWhenNoTermCanBeTested) {
  Dataset ds = dataset(0.0, 1);
  ds.rows.resize(3);  // one level, three rows: the base fits one adhesion
  ds.rows.erase(ds.rows.begin() + 1, ds.rows.end());
  EmulatorLoopOptions o;
  o.bootstrap = 19;
  o.power_datasets = 0;
  auto rep = run_emulator_loop(ds, emulator(), o);
  ASSERT_TRUE(rep.ok());
  EXPECT_TRUE(rep->terms.empty());
  bool said = false;
  bool unscored_slice = false;  // this emulator has no base line: the report says its slice is extrapolated
  for (const auto& p : rep->preflight) {
    said |= p.find("no term can be tested") != std::string::npos;
    unscored_slice |= p.find("no base line") != std::string::npos;
  }
  EXPECT_TRUE(said);
  EXPECT_TRUE(unscored_slice);
  // One row, one adhesion: met by construction, so neither "base_sufficient" nor a term.
  EXPECT_EQ(rep->verdict, "not_testable") << rep->conclusion;
  // A row beyond what the emulator's adhesion range reaches is a finding, not a fit.
  Dataset beyond = ds;
  beyond.rows[0].value = beyond.rows[0].observable == "porosity" ? 0.99 : 89.0;
  auto far = run_emulator_loop(beyond, emulator(), o);
  ASSERT_TRUE(far.ok());
  EXPECT_EQ(far->verdict, "unexplained") << far->text();
  o.candidates = {"liquid_bridge_volume"};
  EXPECT_FALSE(run_emulator_loop(dataset(0.0, 1), emulator(), o).ok());
}

}  // namespace
