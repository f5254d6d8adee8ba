// The whole loop on the analytic STAND-IN simulator (not DEM): datasets synthesised
// with an undeclared effect, and the loop must find it, or say it cannot.
#include "dem/loop/loop.hpp"
#include "dem/loop/report.hpp"
#include "dem/loop/standin.hpp"
#include "dem/loop/synth.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace dem::loop {
namespace {

constexpr int kBudget = 300;  // issue 5: a full loop on five moisture levels

struct Outcome {
  LoopReport report;
  Dataset dataset;
  nlohmann::json truth;
};

Outcome synth_and_run(SynthSpec spec) {
  StandinSimulator truth_sim;
  auto syn = synthesize(spec, truth_sim);
  EXPECT_TRUE(syn.ok()) << (syn.ok() ? "" : syn.error().to_string());
  StandinSimulator sim;  // a fresh one: the loop's cost is its own
  auto rep = run_loop(syn->dataset, sim, LoopOptions{});
  EXPECT_TRUE(rep.ok()) << (rep.ok() ? "" : rep.error().to_string());
  EXPECT_LE(rep->simulations, kBudget);
  EXPECT_EQ(sim.cost().simulations, rep->simulations);
  return {*rep, syn->dataset, syn->truth};
}

double param(const ModelFit& f, const std::string& name) {
  for (const auto& p : f.parameters)
    if (p.name == name) return p.value;
  return kNan;
}

TEST(Loop, HiddenRollingResistanceIsNamedAndRecovered) {
  SynthSpec spec;
  spec.seed = 5;
  spec.terms = {{"rolling_friction", {}, {0.1}}};
  spec.options = {{"rolling_model", "epsd"}};
  auto o = synth_and_run(spec);
  const auto& r = o.report;
  ASSERT_EQ(r.added_terms.size(), 1u) << report_text(r);
  EXPECT_EQ(r.added_terms[0].rfind("rolling_resistance", 0), 0u) << r.added_terms[0];
  // Constant or linear in moisture (both fit a constant truth): its value, or its mean.
  double mu_r = param(r.final_model, "rolling_friction");
  if (!std::isfinite(mu_r)) {
    double sum = 0;
    int n = 0;
    for (const auto& p : r.final_model.parameters)
      if (p.name.rfind("rolling_friction@", 0) == 0) sum += p.value, ++n;
    mu_r = n ? sum / n : kNan;
  }
  EXPECT_NEAR(mu_r, 0.1, 0.025) << report_text(r);
  EXPECT_LE(r.final_model.held_out_errors.overall.z_rms, 0.5 * r.base.held_out_errors.overall.z_rms);
  EXPECT_EQ(r.verdict, "explained");
}

TEST(Loop, HiddenMoistureDependentLiquidBridgesAreNamed) {
  SynthSpec spec;
  spec.seed = 7;
  spec.terms = {{"liquid_bridge_volume", {4, 20}, {0, 1e-15}}};
  auto o = synth_and_run(spec);
  const auto& r = o.report;
  ASSERT_FALSE(r.added_terms.empty()) << report_text(r);
  EXPECT_EQ(r.added_terms[0].rfind("liquid_bridges", 0), 0u) << r.added_terms[0];
  EXPECT_LT(r.final_model.held_out_errors.overall.z_rms, r.base.held_out_errors.overall.z_rms);
  EXPECT_LT(r.final_model.fitted_errors.overall.z_rms, r.base.fitted_errors.overall.z_rms);
}

TEST(Loop, NoHiddenEffectAddsNothing) {
  for (std::uint64_t seed : {3u, 11u}) {
    SynthSpec spec;
    spec.seed = seed;
    auto o = synth_and_run(spec);
    EXPECT_TRUE(o.report.added_terms.empty()) << "seed " << seed << "\n" << report_text(o.report);
    EXPECT_NE(o.report.verdict, "explained");
  }
}

TEST(Loop, EffectOutsideTheCandidatesIsReportedUnexplained) {
  // X ~ N^0.5 instead of X = alpha N: no model term bends the speed law.
  SynthSpec spec;
  spec.seed = 9;
  spec.distortions = {{"feed_rate_g_s", "speed_power", 0.5}};
  auto o = synth_and_run(spec);
  const auto& r = o.report;
  EXPECT_TRUE(r.added_terms.empty()) << report_text(r);
  EXPECT_EQ(r.verdict, "unexplained");
  EXPECT_NE(r.conclusion.find("unexplained"), std::string::npos);
  bool speed = false;
  for (const auto& t : r.rounds.front().diagnosis.trends) speed |= t.against == "speed" && t.significant;
  EXPECT_TRUE(speed) << report_text(r);
}

TEST(Loop, TruthIsNotInTheDataset) {
  SynthSpec spec;
  spec.terms = {{"rolling_friction", {}, {0.1}}};
  StandinSimulator sim;
  auto syn = synthesize(spec, sim);
  ASSERT_TRUE(syn.ok());
  const std::string csv = write_dataset_csv(syn->dataset);
  EXPECT_EQ(csv.find("rolling"), std::string::npos);
  EXPECT_NE(syn->truth.dump().find("rolling_friction"), std::string::npos);
  auto back = parse_dataset_csv(csv);
  ASSERT_TRUE(back.ok()) << back.error().to_string();
  EXPECT_EQ(back->rows.size(), syn->dataset.rows.size());
}

// `--measure-adhesion`: one adhesion_force_n row a level, the true adhesion read through the
// coarse-graining law, appended after the other rows, whose values do not change.
TEST(Loop, SynthMeasuresTheGrainsAdhesionThroughTheCoarseGrainingLaw) {
  SynthSpec spec;
  spec.noise_scale = 0;  // exact values, to check the law
  StandinSimulator sim;
  auto plain = synthesize(spec, sim);
  ASSERT_TRUE(plain.ok());
  spec.adhesion_exponent = 2.5;
  spec.adhesion_noise = 1e-9;
  spec.adhesion_log10_factor = 2 * 1.82, spec.log10_coarse_grain_ratio = 1.82;
  auto with = synthesize(spec, sim);
  ASSERT_TRUE(with.ok()) << with.error().to_string();
  ASSERT_EQ(with->dataset.rows.size(), plain->dataset.rows.size() + spec.moisture_pct.size());
  for (size_t i = 0; i < plain->dataset.rows.size(); ++i)
    EXPECT_EQ(with->dataset.rows[i].value, plain->dataset.rows[i].value);
  const auto& first = with->dataset.rows[plain->dataset.rows.size()];
  EXPECT_EQ(first.observable, "adhesion_force_n");
  EXPECT_EQ(first.moisture_pct, 4);
  // At 4 % the truth is 2e-8 N on the model's input: the grains' force 2e-8 x 10^(3.64 - 2.5 x 1.82).
  EXPECT_NEAR(first.value, 2e-8 * std::pow(10.0, 3.64 - 2.5 * 1.82), 1e-6 * first.value);
  EXPECT_TRUE(with->truth.contains("adhesion_link"));
  EXPECT_EQ(with->truth["spec"]["adhesion_exponent"].get<double>(), 2.5);
}

TEST(Loop, ReproducibleAndReported) {
  SynthSpec spec;
  spec.seed = 5;
  spec.terms = {{"rolling_friction", {}, {0.1}}};
  auto a = synth_and_run(spec), b = synth_and_run(spec);
  EXPECT_EQ(a.report.simulations, b.report.simulations);
  EXPECT_DOUBLE_EQ(a.report.final_model.chi2, b.report.final_model.chi2);
  const auto j = report_json(a.report);
  EXPECT_TRUE(j["standin"].get<bool>());
  EXPECT_EQ(j["cost"]["simulations"].get<int>(), a.report.simulations);
  EXPECT_FALSE(j["rounds"][0]["candidates"].empty());
  EXPECT_EQ(j["rounds"][0]["candidates"].size(), 10u);  // five candidates, two forms
  const std::string html = report_html(a.report, a.dataset);
  EXPECT_NE(html.find("<svg"), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_NE(html.find("STAND-IN"), std::string::npos);
  EXPECT_NE(report_text(a.report).find("STAND-IN"), std::string::npos);
}

TEST(Loop, ReferenceDatasetRunsWithinBudget) {
  auto ds = load_dataset(std::string(DEM_REPO_DIR) + "/data/reference/potato_starch.csv");
  ASSERT_TRUE(ds.ok()) << ds.error().to_string();
  StandinSimulator sim;
  auto r = run_loop(*ds, sim);
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  EXPECT_LE(r->simulations, kBudget);
  EXPECT_EQ(r->not_predicted.size(), 2u);  // internal_friction_deg rows
  EXPECT_EQ(r->predicted, 5);  // the two porosities are 1 - rho_b/rho_p of the bulk densities: counted once
  EXPECT_TRUE(r->added_terms.empty()) << report_text(*r);  // seven points cannot carry a term
}

TEST(Standin, ShapesHaveThePhysicalSigns) {
  auto at = [](Experiment e, ParamMap p) {
    SimPoint pt;
    pt.experiment = e;
    pt.params = std::move(p);
    return *StandinSimulator::response(pt);
  };
  auto lo = at(Experiment::kRepose, {{"adhesion_force", 1e-8}}), hi = at(Experiment::kRepose, {{"adhesion_force", 1.5e-6}});
  EXPECT_LT(lo["repose_angle_deg"], 36);
  EXPECT_GT(hi["repose_angle_deg"], 60);
  EXPECT_GT(hi["porosity"], lo["porosity"]);
  auto s = at(Experiment::kShortFeeder, {{"adhesion_force", 1e-7}}), l = at(Experiment::kLongFeeder, {{"adhesion_force", 1e-7}});
  EXPECT_LT(l["alpha_long"], s["alpha_short"]);
  auto s2 = at(Experiment::kShortFeeder, {{"adhesion_force", 1e-6}});
  EXPECT_LT(s2["alpha_short"], 0.5 * s["alpha_short"]);
  auto r = at(Experiment::kRepose, {{"adhesion_force", 1e-8}, {"rolling_friction", 0.1}});
  EXPECT_GT(r["repose_angle_deg"], lo["repose_angle_deg"] + 5);
}

}  // namespace
}  // namespace dem::loop
