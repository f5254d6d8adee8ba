// The emulator (loop/include/dem/loop/emulator.hpp): its design (the Halton sequence,
// Halton 1960, Numer. Math. 2, 84), its file, and its fit scored against a simulator
// whose truth and input-dependent noise are known.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "dem/loop/emulator.hpp"
#include "dem/physics_version.hpp"

#include <fstream>

using namespace dem;
using namespace dem::loop;

namespace {

TEST(Emulator, RadicalInverseIsExact) {
  EXPECT_EQ(radical_inverse(1, 2), 0.5);
  EXPECT_EQ(radical_inverse(6, 2), 0.375);        // 110b -> 0.011b
  EXPECT_EQ(radical_inverse(5, 3), 7.0 / 9.0);    // 12 (base 3) -> 0.21
  EXPECT_EQ(radical_inverse(0, 7), 0.0);
}

EmulatorData design(int points, std::vector<std::string> params) {
  EmulatorData d;
  d.name = "t";
  d.inputs = *emulator_inputs(params);
  d.experiments = {Experiment::kRepose, Experiment::kShortFeeder};
  d.points = points;
  d.seeds = {1, 2};
  return d;
}

TEST(Emulator, DesignGrowsAsAPrefixAndReposeHasNoSpeed) {
  const auto small = design(8, {"adhesion_force", "rolling_friction", "rps"});
  const auto large = design(16, {"adhesion_force", "rolling_friction", "rps"});
  const auto a = small.design_runs(Experiment::kShortFeeder), b = large.design_runs(Experiment::kShortFeeder);
  ASSERT_EQ(a.size(), 16u);
  ASSERT_EQ(b.size(), 32u);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].params, b[i].params);
    EXPECT_EQ(a[i].seed, b[i].seed);
  }
  const auto repose = small.design_runs(Experiment::kRepose);
  EXPECT_EQ(repose[0].params.count("rps"), 0u);
  EXPECT_EQ(repose[0].params.at("adhesion_force"), a[0].params.at("adhesion_force"));
  // Point 1 is 1/2, 1/3, 1/5 of the first three axes: the log-centre of the adhesion
  // range, a fifth of the way up the speed's.
  EXPECT_NEAR(std::log10(a[0].params.at("adhesion_force")), 0.5 * (std::log10(1e-8) + std::log10(2e-6)), 1e-12);
  EXPECT_DOUBLE_EQ(a[0].params.at("rolling_friction"), 0.4 / 3);
  EXPECT_DOUBLE_EQ(a[0].params.at("rps"), 0.4 + 0.2 * 0.42);
  // Rolling resistance runs as EPSD.
  EXPECT_EQ(small.sim_point(Experiment::kRepose, repose[0].params).options.at("rolling_model"), "epsd");
}

// The base line: points on the loop's null slice (rolling 0, wall adhesion equal to the
// particles', friction 0.36), adhesion by van der Corput in base 2, speed in base 3, so a
// longer line extends a shorter one; its runs pass the file's check and survive a round
// trip, and a point beyond the line is refused.
TEST(Emulator, TheBaseLineLiesOnTheBaseModelsSliceAndGrowsAsAPrefix) {
  auto d = design(4, {"adhesion_force", "rolling_friction", "wall_adhesion_force", "friction_pp", "rps"});
  d.base_line = 3;
  auto longer = d;
  longer.base_line = 6;
  const auto runs = d.design_runs(Experiment::kShortFeeder), more = longer.design_runs(Experiment::kShortFeeder);
  ASSERT_EQ(runs.size(), (4u + 3u) * 2u);
  std::vector<EmulatorRun> line;
  for (const auto& r : runs)
    if (r.point < 0) line.push_back(r);
  ASSERT_EQ(line.size(), 6u);
  for (size_t i = 0; i < runs.size(); ++i) EXPECT_EQ(runs[i].params, more[i].params);
  const auto& first = line[0].params;  // point -1: the log-centre of adhesion, a third up the speed's range
  EXPECT_EQ(line[0].point, -1);
  EXPECT_NEAR(std::log10(first.at("adhesion_force")), 0.5 * (std::log10(1e-8) + std::log10(2e-6)), 1e-12);
  EXPECT_DOUBLE_EQ(first.at("rps"), 0.4 + 0.42 / 3);
  for (const auto& r : line) {
    EXPECT_EQ(r.params.at("rolling_friction"), 0.0);
    EXPECT_EQ(r.params.at("friction_pp"), 0.36);
    EXPECT_EQ(r.params.at("wall_adhesion_force"), r.params.at("adhesion_force"));
  }
  EXPECT_NEAR(std::log10(line[2].params.at("adhesion_force")), std::log10(1e-8) + 0.25 * (std::log10(2e-6) + 8), 1e-12);

  for (auto r : runs) {
    r.state = "pending";
    d.runs.push_back(r);
  }
  ASSERT_TRUE(check_emulator(d).ok()) << check_emulator(d).error().to_string();
  auto back = emulator_from_json(nlohmann::json::parse(to_json(d).dump()));
  ASSERT_TRUE(back.ok()) << back.error().to_string();
  EXPECT_EQ(back->base_line, 3);
  EXPECT_TRUE(check_emulator(*back).ok());
  d.runs.back().point = -4;
  const auto refused = check_emulator(d);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message.find("-1..-3"), std::string::npos) << refused.error().message;
}

TEST(Emulator, RefusesUnknownOrMisorderedInputs) {
  EXPECT_FALSE(emulator_inputs({"adhesion_force", "stickiness"}).ok());
  EXPECT_NE(emulator_inputs({"adhesion_force", "stickiness"}).error().message.find("stickiness"), std::string::npos);
  EXPECT_FALSE(emulator_inputs({"rolling_friction"}).ok());
  EXPECT_FALSE(emulator_inputs({"adhesion_force", "adhesion_force"}).ok());
}

// A known simulator on [0,1]^2: a smooth truth, noise sd rising 1 -> 3 along the first input.
double truth(double u0, double u1) { return 20 + 8 * std::sin(2.5 * u0) + 4 * u1 * u1; }
double noise_sd(double u0) { return 1 + 2 * u0; }

EmulatorData simulated(int points, int replicates, std::uint64_t rng_seed, double truth_scale = 1.0, int base_line = 0) {
  EmulatorData d = design(points, {"adhesion_force", "rolling_friction"});
  d.base_line = base_line;
  d.experiments = {Experiment::kRepose};
  d.seeds.clear();
  for (int s = 1; s <= replicates; ++s) d.seeds.push_back(static_cast<std::uint64_t>(s));
  d.physics_version = "p";
  std::mt19937_64 rng(rng_seed);
  std::normal_distribution<double> z;
  for (auto run : d.design_runs(Experiment::kRepose)) {
    const double u0 = (std::log10(run.params["adhesion_force"]) + 8) / (std::log10(2e-6) + 8);
    const double u1 = run.params["rolling_friction"] / 0.4;
    run.state = "succeeded";
    run.physics_version = "p";
    run.observables["repose_angle_deg"] = truth_scale * truth(u0, u1) + noise_sd(u0) * z(rng);
    d.runs.push_back(run);
  }
  return d;
}

// A physics change carried by a sample (Kennedy & O'Hagan 2000, the scale fixed at 1): the
// old emulator, of 30 points, is the prior mean; 8 points under the new physics (the
// truth + 1.5 + 1.5 u0, a change smaller than the response) teach it the difference. Scored
// against the new truth on a grid, it beats an emulator of the same 8 points alone, and the
// old one as it was.
TEST(Emulator, AnOldEmulatorAsPriorMeanCarriesASmallPhysicsChangeFromASample) {
  auto old_em = Emulator::fit(simulated(30, 2, 5));
  ASSERT_TRUE(old_em.ok());
  EmulatorData sample = simulated(8, 2, 11);
  for (auto& r : sample.runs) {
    const double u0 = (std::log10(r.params["adhesion_force"]) + 8) / (std::log10(2e-6) + 8);
    r.observables["repose_angle_deg"] += 1.5 + 1.5 * u0;
  }
  auto with_prior = Emulator::fit(sample, &*old_em);
  auto alone = Emulator::fit(sample);
  ASSERT_TRUE(with_prior.ok() && alone.ok());
  const auto* carried = with_prior->find(Experiment::kRepose, "repose_angle_deg");
  const auto* fresh = alone->find(Experiment::kRepose, "repose_angle_deg");
  const auto* before = old_em->find(Experiment::kRepose, "repose_angle_deg");
  ASSERT_TRUE(carried && fresh && before);
  ASSERT_NE(carried->prior, nullptr);
  EXPECT_EQ(fresh->prior, nullptr);
  double se_carried = 0, se_fresh = 0, se_before = 0;
  int n = 0;
  for (int i = 0; i <= 10; ++i)
    for (int j = 0; j <= 10; ++j) {
      const double u0 = i / 10.0, u1 = j / 10.0;
      const ParamMap at = {{"adhesion_force", std::pow(10.0, -8 + u0 * (std::log10(2e-6) + 8))},
                           {"rolling_friction", 0.4 * u1}};
      const double want = truth(u0, u1) + 1.5 + 1.5 * u0;
      se_carried += std::pow(carried->predict(at).mean - want, 2);
      se_fresh += std::pow(fresh->predict(at).mean - want, 2);
      se_before += std::pow(before->predict(at).mean - want, 2);
      ++n;
    }
  const double carried_rms = std::sqrt(se_carried / n), fresh_rms = std::sqrt(se_fresh / n),
               before_rms = std::sqrt(se_before / n);
  EXPECT_LT(carried_rms, 0.8 * fresh_rms) << carried_rms << " against " << fresh_rms << ", old " << before_rms;
  EXPECT_LT(carried_rms, 0.6 * before_rms) << carried_rms << " against the old one's " << before_rms;
}

// With a base line, the error table also scores the base model's slice alone (its points
// counted, their LOO error, z and mean residual); a design without one has none.
TEST(Emulator, TheErrorTableScoresTheBaseLineOnItsOwn) {
  const EmulatorData d = simulated(30, 2, 5, 1.0, 6);
  auto em = Emulator::fit(d);
  ASSERT_TRUE(em.ok()) << em.error().to_string();
  const auto* o = em->find(Experiment::kRepose, "repose_angle_deg");
  ASSERT_NE(o, nullptr);
  EXPECT_EQ(o->points, 36);
  EXPECT_EQ(o->line_points, 6);
  EXPECT_TRUE(std::isfinite(o->line_loo_rmse));
  EXPECT_TRUE(std::isfinite(o->line_loo_bias));
  EXPECT_LT(o->line_loo_z_rms, 3.0);
  const auto plain = Emulator::fit(simulated(10, 2, 7));
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->find(Experiment::kRepose, "repose_angle_deg")->line_points, 0);
}

// Replicates where the noise needs them: a limited experiment runs its later seeds only
// at Halton points 1..N and the base line, the other experiment everywhere; the limit
// goes through the file, and a run the design does not hold is refused.
TEST(Emulator, AReplicateLimitRunsTheLaterSeedsOnlyWhereAsked) {
  auto d = design(10, {"adhesion_force", "rolling_friction", "rps"});
  d.base_line = 3;
  d.replicated_points[Experiment::kShortFeeder] = 4;
  EXPECT_EQ(d.design_runs(Experiment::kRepose).size(), 26u);       // (10 + 3) x 2
  EXPECT_EQ(d.design_runs(Experiment::kShortFeeder).size(), 20u);  // 4 x 2 + 6 x 1 + 3 x 2
  for (const auto& r : d.design_runs(Experiment::kShortFeeder)) {
    if (r.point > 4) {
      EXPECT_EQ(r.seed, 1u);
    }
  }
  d.physics_version = "p";
  for (auto e : d.experiments)
    for (auto r : d.design_runs(e)) d.runs.push_back(r);
  auto back = emulator_from_json(nlohmann::json::parse(to_json(d).dump()));
  ASSERT_TRUE(back.ok()) << back.error().to_string();
  EXPECT_EQ(back->replicated_points, d.replicated_points);
  EXPECT_TRUE(check_emulator(*back).ok());
  auto extra = d;
  EmulatorRun r = d.design_runs(Experiment::kShortFeeder).back();
  r.point = 7;
  r.seed = 2;
  r.params = d.design_runs(Experiment::kShortFeeder)[2 * 4 + 2].params;  // point 7's values
  extra.runs.push_back(r);
  const auto st = check_emulator(extra);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.error().message.find("first seed only"), std::string::npos) << st.error().message;
  auto bad = to_json(d);
  bad["design"]["replicated_points"]["long_feeder"] = 2;  // not an experiment of the design
  EXPECT_FALSE(emulator_from_json(bad).ok());
  bad = to_json(d);
  bad["design"]["replicated_points"]["short_feeder"] = 11;  // above the design's points
  EXPECT_FALSE(emulator_from_json(bad).ok());
}

TEST(Emulator, FileRoundTripKeepsEveryRunBitForBit) {
  const auto d = simulated(10, 2, 7);
  auto back = emulator_from_json(nlohmann::json::parse(to_json(d).dump()));
  ASSERT_TRUE(back.ok()) << back.error().to_string();
  ASSERT_EQ(back->runs.size(), d.runs.size());
  for (size_t i = 0; i < d.runs.size(); ++i) {
    EXPECT_EQ(back->runs[i].params, d.runs[i].params);
    EXPECT_EQ(back->runs[i].observables, d.runs[i].observables);
  }
  EXPECT_FALSE(emulator_from_json(nlohmann::json::parse(R"({"format":"other"})")).ok());
  auto broken = to_json(d);
  broken["inputs"][0]["lo"] = -1.0;
  EXPECT_FALSE(emulator_from_json(broken).ok());
}

// A file's run numbers are the emulator's data: an unknown observable, one of another
// experiment or a value outside its physical range is refused by name, and an observable
// the fit cannot emulate is listed as such (it used to vanish from the error table).
TEST(Emulator, RefusesForeignOrImpossibleRunNumbersAndListsWhatItCannotFit) {
  const auto d = simulated(10, 2, 7);
  size_t first = 0;
  while (d.runs[first].state != "succeeded" || d.runs[first].experiment != Experiment::kRepose) ++first;
  const std::string field = "runs[" + std::to_string(first) + "].observables.";
  auto refused = [&](const std::string& name, double value) {
    auto bad = d;
    bad.runs[first].observables[name] = value;
    const auto st = check_emulator(bad);
    return st.ok() ? std::string("accepted") : st.error().field;
  };
  EXPECT_EQ(refused("junk", 1.0), field + "junk");
  EXPECT_EQ(refused("alpha_short", 10.0), field + "alpha_short");  // a feeder's, on a repose run
  EXPECT_EQ(refused("repose_angle_deg", 1e300), field + "repose_angle_deg");
  EXPECT_EQ(refused("porosity", std::nan("")), field + "porosity");
  EXPECT_EQ(refused("repose_angle_deg", 33.0), "accepted");
  // One run's porosity the others lack (or a null dropped from one run's numbers): the
  // rest would silently leave its fit. Refused, at the first run without it.
  EXPECT_NE(refused("porosity", 0.45).find(".observables.porosity"), std::string::npos);
  auto empty = d;
  empty.runs[first].observables.clear();
  EXPECT_EQ(check_emulator(empty).error().field, "runs[" + std::to_string(first) + "].observables");

  auto huge = d;  // within its range (bulk density has no upper bound) but beyond any fit
  for (auto& r : huge.runs) r.observables["bulk_density_kg_m3"] = 1500 - 10 * r.observables["repose_angle_deg"];
  huge.runs[first].observables["bulk_density_kg_m3"] = 1e300;
  const auto em = Emulator::fit(huge);
  ASSERT_TRUE(em.ok()) << em.error().to_string();
  EXPECT_EQ(em->find(Experiment::kRepose, "bulk_density_kg_m3"), nullptr);
  ASSERT_EQ(em->not_fitted().size(), 1u);
  EXPECT_EQ(em->not_fitted()[0].rfind("repose bulk_density_kg_m3: ", 0), 0u) << em->not_fitted()[0];
  EXPECT_TRUE(Emulator::fit(d)->not_fitted().empty());
}

// Over 20 simulated emulators: the noise model finds the input-dependent noise, the
// leave-one-out error is near the replicate mean's own noise, and its predictive sd is
// calibrated (z RMS near 1, about 95 % coverage).
TEST(Emulator, ScoresItselfInUnitsOfTheSimulationNoise) {
  double z_sum = 0, cov_sum = 0, ratio_sum = 0, lo_sd = 0, hi_sd = 0;
  const int trials = 20;
  for (int t = 0; t < trials; ++t) {
    auto em = Emulator::fit(simulated(40, 3, 100 + static_cast<std::uint64_t>(t)));
    ASSERT_TRUE(em.ok()) << em.error().to_string();
    const auto* o = em->find(Experiment::kRepose, "repose_angle_deg");
    ASSERT_NE(o, nullptr);
    EXPECT_EQ(o->points, 40);
    z_sum += o->loo_z_rms;
    cov_sum += o->loo_coverage95;
    ratio_sum += o->loo_rmse_in_sim_sd / o->loo_floor_in_sim_sd;
    Eigen::VectorXd u(2);
    u << 0, 0.5;
    lo_sd += o->noise.sd_at(u);
    u << 1, 0.5;
    hi_sd += o->noise.sd_at(u);
  }
  EXPECT_NEAR(lo_sd / trials, noise_sd(0), 0.3 * noise_sd(0));
  EXPECT_NEAR(hi_sd / trials, noise_sd(1), 0.3 * noise_sd(1));
  EXPECT_NEAR(z_sum / trials, 1.0, 0.2);
  EXPECT_GT(cov_sum / trials, 0.88);
  EXPECT_LT(ratio_sum / trials, 1.4);  // within 40 % of a perfect emulator's score
}

// As the lab's design is run: most points once, 7 replicated; noise sd rising 0.15 -> 2.5
// along the adhesion (a free-flowing heap against a cohesive one). The noise model finds
// the rise from 7 pairs (a constant, as before, could not), its median sd within 1.6x of
// the truth's. (Maximum likelihood against least squares on log s^2, measured here: RMS
// log error of the sd at the quiet end 0.81 vs 0.91, at the cohesive end 0.61 vs 0.92;
// its median 0.81x the truth's vs 0.96x.)
TEST(Emulator, FindsTheNoiseRiseAlongTheAdhesionFromFewReplicates) {
  auto sd_of = [](double u0) { return 0.15 * std::pow(2.5 / 0.15, u0); };
  double log_ratio = 0, median_ratio = 0;
  const int trials = 40;
  for (int t = 0; t < trials; ++t) {
    EmulatorData d = simulated(24, 1, 300 + static_cast<std::uint64_t>(t));
    std::mt19937_64 rng(900 + static_cast<std::uint64_t>(t));
    std::normal_distribution<double> z;
    std::vector<EmulatorRun> extra;
    for (auto& r : d.runs) {
      const double u0 = (std::log10(r.params["adhesion_force"]) + 8) / (std::log10(2e-6) + 8);
      const double u1 = r.params["rolling_friction"] / 0.4;
      r.observables["repose_angle_deg"] = truth(u0, u1) + sd_of(u0) * z(rng);
      if (r.point <= 7) {  // a second seed at the first 7 points
        EmulatorRun twin = r;
        twin.seed = 2;
        twin.observables["repose_angle_deg"] = truth(u0, u1) + sd_of(u0) * z(rng);
        extra.push_back(twin);
      }
    }
    d.runs.insert(d.runs.end(), extra.begin(), extra.end());
    d.seeds = {1, 2};
    auto em = Emulator::fit(d);
    ASSERT_TRUE(em.ok()) << em.error().to_string();
    const auto* o = em->find(Experiment::kRepose, "repose_angle_deg");
    ASSERT_NE(o, nullptr);
    EXPECT_EQ(o->noise.points, 7);
    Eigen::VectorXd u(2);
    u << 1, 0.5;
    const double hi = o->noise.sd_at(u);
    u << 0, 0.5;
    log_ratio += std::log(hi / o->noise.sd_at(u));
    std::vector<double> true_sds;
    for (const auto& r : d.runs)
      if (r.seed == 1) true_sds.push_back(sd_of((std::log10(r.params.at("adhesion_force")) + 8) / (std::log10(2e-6) + 8)));
    std::sort(true_sds.begin(), true_sds.end());
    median_ratio += std::log(o->sim_sd_median / true_sds[true_sds.size() / 2]);
  }
  EXPECT_GT(log_ratio / trials, std::log(4.0));  // the truth's rise is 16.7x
  EXPECT_LT(std::abs(median_ratio / trials), std::log(1.6));
}

// A truth far rougher than the design resolves scores far above the floor: the table
// tells a bad emulator from a good one.
TEST(Emulator, AnUnresolvedTruthShowsInTheErrorTable) {
  EmulatorData d = simulated(20, 2, 3, 0.0);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> z;
  for (auto& r : d.runs) {
    const double u0 = (std::log10(r.params["adhesion_force"]) + 8) / (std::log10(2e-6) + 8);
    r.observables["repose_angle_deg"] = 45 + 30 * std::sin(60 * u0) + 0.1 * z(rng);  // 15 .. 75 deg
  }
  auto em = Emulator::fit(d);
  ASSERT_TRUE(em.ok());
  const auto* o = em->find(Experiment::kRepose, "repose_angle_deg");
  ASSERT_NE(o, nullptr);
  EXPECT_GT(o->loo_rmse_in_sim_sd, 10 * o->loo_floor_in_sim_sd);
}

TEST(Emulator, RefusesRunsOfSeveralPhysicsVersions) {
  auto d = simulated(10, 2, 1);
  d.runs[3].physics_version = "q";
  auto em = Emulator::fit(d);
  ASSERT_FALSE(em.ok());
  EXPECT_NE(em.error().message.find("physics"), std::string::npos);
}

// The loop's Simulator on an emulator: the truth within the error it states, a wider
// error for fewer seeds, unset inputs at the base model's value, an input it lacks refused
// by name, a point outside its box answered and warned about.
TEST(Emulator, AnswersTheLoopAsASimulator) {
  auto em = Emulator::fit(simulated(40, 3, 11));
  ASSERT_TRUE(em.ok());
  EmulatorSimulator sim(std::move(*em));
  SimRequest req;
  SimPoint p;
  p.experiment = Experiment::kRepose;
  p.params = {{"adhesion_force", std::pow(10.0, -8 + 0.3 * (std::log10(2e-6) + 8))}, {"rolling_friction", 0.2}};
  req.points = {p};
  req.seeds = {1, 2, 3};
  auto out = sim.evaluate(req);
  ASSERT_TRUE(out.ok()) << out.error().to_string();
  const auto& est = (*out)[0].at("repose_angle_deg");
  const auto* oe = sim.emulator().find(Experiment::kRepose, "repose_angle_deg");
  ASSERT_NE(oe, nullptr);
  const auto pred = oe->predict(p.params);
  // One plausible DEM: the truth within the emulator's latent error and the runs' noise.
  EXPECT_NEAR(est.mean, truth(0.3, 0.5), 3 * std::sqrt(pred.latent_var + est.std_error * est.std_error));
  // Its standard error is the mean's own noise over the seeds, as a DEM mean's.
  EXPECT_NEAR(est.std_error, std::sqrt(pred.sim_var / 3.0), 1e-12);
  req.seeds = {1};
  EXPECT_GT((*sim.evaluate(req))[0].at("repose_angle_deg").std_error, est.std_error);
  // rolling_friction unset: the base model's 0.
  SimPoint base = p;
  base.params.erase("rolling_friction");
  SimPoint zero = p;
  zero.params["rolling_friction"] = 0;
  req.points = {base, zero};
  auto both = sim.evaluate(req);
  ASSERT_TRUE(both.ok());
  EXPECT_EQ((*both)[0].at("repose_angle_deg").mean, (*both)[1].at("repose_angle_deg").mean);
  SimPoint other = p;
  other.params["liquid_bridge_volume"] = 1e-12;
  req.points = {other};
  auto refused = sim.evaluate(req);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message.find("liquid_bridge_volume"), std::string::npos);
  SimPoint outside = p;
  outside.params["adhesion_force"] = 1e-3;
  req.points = {outside};
  ASSERT_TRUE(sim.evaluate(req).ok());
  ASSERT_EQ(sim.warnings().size(), 1u);
  EXPECT_NE(sim.warnings()[0].find("outside"), std::string::npos);
}

// A dataset made from an emulator must carry the noise its rows' uncertainties state: the
// emulator's latent error (one draw a dataset) and the runs' noise, never the one without
// the other (before, the latent sd went into u while the values sat on the emulator's mean,
// so the loop's z-RMS at the truth was 0.3-0.5 and such examples leaned to base_sufficient).
TEST(Emulator, AnswersAsOnePlausibleDemWithTheNoiseItStates) {
  auto em = Emulator::fit(simulated(12, 2, 5));  // a sparse design: a latent error worth seeing
  ASSERT_TRUE(em.ok());
  EmulatorSimulator sim(std::move(*em));
  SimPoint p;
  p.experiment = Experiment::kRepose;
  p.params = {{"adhesion_force", std::pow(10.0, -8 + 0.45 * (std::log10(2e-6) + 8))}, {"rolling_friction", 0.15}};
  const auto pred = sim.emulator().find(Experiment::kRepose, "repose_angle_deg")->predict(p.params);
  ASSERT_GT(pred.latent_var, 0.0);
  SimRequest req;
  req.points = {p, p};
  req.seeds = {1, 2};
  double sum = 0, sum2 = 0;
  constexpr int kDraws = 2000;
  for (int k = 0; k < kDraws; ++k) {
    req.seeds = {2 * static_cast<std::uint64_t>(k) + 1, 2 * static_cast<std::uint64_t>(k) + 2};  // other runs, another DEM
    auto out = sim.evaluate(req);
    ASSERT_TRUE(out.ok());
    const auto& a = (*out)[0].at("repose_angle_deg");
    // The same spec and seeds in one request: the same number, as the DEM gives.
    ASSERT_EQ(a.mean, (*out)[1].at("repose_angle_deg").mean);
    ASSERT_NEAR(a.std_error, std::sqrt(pred.sim_var / 2), 1e-12);
    sum += a.mean - pred.mean;
    sum2 += (a.mean - pred.mean) * (a.mean - pred.mean);
  }
  const double mean = sum / kDraws, var = sum2 / kDraws - mean * mean;
  const double want = pred.latent_var + pred.sim_var / 2;
  EXPECT_NEAR(mean, 0.0, 4 * std::sqrt(want / kDraws));
  EXPECT_NEAR(var / want, 1.0, 0.1);  // the sd of a variance of 2000 Gaussian draws is 3 %
  // The same request again: the same answer (a dataset is reproducible from its seed).
  req.seeds = {1, 2};
  EXPECT_EQ((*sim.evaluate(req))[0].at("repose_angle_deg").mean, (*sim.evaluate(req))[0].at("repose_angle_deg").mean);
}

// Runs added anywhere in the box (a loop's waves): point 0, their origin named, inside the
// inputs' ranges, each experiment, inputs and seed once; fitted as points of their own.
TEST(Emulator, TakesAddedRunsInsideItsBoxOnly) {
  EmulatorData d = simulated(10, 2, 7);
  const auto plain = Emulator::fit(d);
  ASSERT_TRUE(plain.ok());
  EmulatorRun r = d.runs.front();
  r.point = 0;
  r.seed = 77;
  r.params = {{"adhesion_force", 3e-7}, {"rolling_friction", 0.11}};
  r.added = "loop x / wave 1";
  EmulatorData with = d;
  with.runs.push_back(r);
  EXPECT_TRUE(check_emulator(with).ok());
  const auto grown = Emulator::fit(with);
  ASSERT_TRUE(grown.ok());
  EXPECT_EQ(grown->find(Experiment::kRepose, "repose_angle_deg")->points,
            plain->find(Experiment::kRepose, "repose_angle_deg")->points + 1);
  auto again = with;
  again.runs.push_back(r);
  EXPECT_FALSE(check_emulator(again).ok());  // the same inputs and seed twice
  auto unnamed = d;
  unnamed.runs.push_back(r);
  unnamed.runs.back().added.clear();
  EXPECT_EQ(check_emulator(unnamed).error().field, "runs[" + std::to_string(d.runs.size()) + "].added");
  auto outside = d;
  outside.runs.push_back(r);
  outside.runs.back().params["rolling_friction"] = 0.9;
  EXPECT_FALSE(check_emulator(outside).ok());
  // Format 2 carries them; a format-1 file may not.
  auto j = to_json(with);
  EXPECT_EQ(j["format"], "dem-emulator/2");
  ASSERT_TRUE(emulator_from_json(j).ok());
  j["format"] = "dem-emulator/1";
  EXPECT_FALSE(emulator_from_json(j).ok());
}

// The emulator the repository ships (data/emulators/quick.json, docs/loop.md): a valid
// file whose runs are one physics version, and one the fit accepts. A physics change
// makes it stale (said here, not failed: its rebuild takes hours of compute).
TEST(Emulator, TheShippedFileIsValid) {
  std::ifstream in(DEM_REPO_DIR "/data/emulators/quick.json");
  ASSERT_TRUE(in.good());
  const auto d = emulator_from_json(nlohmann::json::parse(in));
  ASSERT_TRUE(d.ok()) << d.error().to_string();
  EXPECT_TRUE(check_emulator(*d).ok());
  EXPECT_EQ(d->preset, "quick");
  size_t design_runs = 0;
  for (auto e : d->experiments) design_runs += d->design_runs(e).size();
  EXPECT_EQ(design_runs, d->runs.size());
  auto em = Emulator::fit(*d);
  ASSERT_TRUE(em.ok()) << em.error().to_string();
  if (d->physics_version != kPhysicsVersion)
    std::printf("note: data/emulators/quick.json is of physics %s, the code's is %s: stale, rebuild it\n",
                d->physics_version.c_str(), kPhysicsVersion);
}

}  // namespace
