// The one loop's driver (loop.hpp) on the analytic stand-in, as `demloop run` drives it:
// an emulator built by running its design on the stand-in, the decision on it, waves that
// add stand-in runs where it decides. The statistics themselves are pinned on known worlds
// in test_emulator_loop*.cpp; here, that the driver puts them together.
#include "dem/loop/cli.hpp"
#include "dem/loop/loop.hpp"
#include "dem/loop/standin.hpp"
#include "dem/loop/synth.hpp"

#include <gtest/gtest.h>

using namespace dem;
using namespace dem::loop;

namespace {

EmulatorData standin_design(int points) {
  EmulatorData d;
  d.name = "standin";
  d.preset = "standin";
  d.physics_version = "standin";
  d.points = points;
  d.base_line = 6;
  d.seeds = {1, 2};
  d.experiments = {Experiment::kRepose, Experiment::kShortFeeder};
  d.inputs = *emulator_inputs({"adhesion_force", "rolling_friction", "friction_pp", "rps"});
  return d;
}

const EmulatorData& standin_emulator() {
  static const EmulatorData d = [] {
    StandinSimulator sim;
    auto built = build_emulator(standin_design(40), sim);
    EXPECT_TRUE(built.ok()) << built.error().to_string();
    return *built;
  }();
  return d;
}

Dataset standin_dataset(double mu_r, std::uint64_t seed) {
  SynthSpec spec;
  spec.observables = {"repose_angle_deg", "porosity", "alpha_short"};
  spec.replicates = 2;
  spec.seed = seed;
  if (mu_r > 0) {
    spec.terms.push_back({"rolling_friction", {}, {mu_r}});
    spec.options["rolling_model"] = "epsd";
  }
  StandinSimulator sim;
  auto made = synthesize(spec, sim);
  EXPECT_TRUE(made.ok()) << made.error().to_string();
  return made->dataset;
}

EmulatorLoopOptions quick_options() {
  EmulatorLoopOptions o;
  o.bootstrap = 99;
  o.bootstrap_refine = 0;
  o.power_datasets = 0;
  return o;
}

}  // namespace

TEST(OneLoop, BuildsAnEmulatorOfAnyQuickSimulatorFromItsDesign) {
  const EmulatorData& d = standin_emulator();
  // (40 + 6 base line) points x 2 seeds, per experiment; every run answered.
  EXPECT_EQ(d.runs.size(), 2u * 46 * 2);
  for (const auto& r : d.runs) {
    EXPECT_EQ(r.state, "succeeded");
    EXPECT_EQ(r.observables.count(r.experiment == Experiment::kRepose ? "repose_angle_deg" : "alpha_short"), 1u);
  }
  EXPECT_TRUE(check_emulator(d).ok());
}

TEST(OneLoop, NamesAHiddenRollingResistanceOnTheStandin) {
  const Dataset ds = standin_dataset(0.15, 7);
  LoopFlags flags;
  auto run = run_loop(ds, standin_emulator(), nullptr, quick_options(), flags, "test");
  ASSERT_TRUE(run.ok()) << run.error().to_string();
  EXPECT_EQ(run->report.final_model.term, "rolling_friction") << run->report.text();
  EXPECT_EQ(run->report.verdict, "term_added") << run->report.text();
  EXPECT_NE(run->text().find("Verdict:"), std::string::npos);
  EXPECT_EQ(run->to_json()["verdict"], "term_added");
}

TEST(OneLoop, WavesAndAConfirmationNeedTheSimulatorAndAddItsRuns) {
  const Dataset ds = standin_dataset(0.15, 8);
  LoopFlags flags;
  flags.waves = 1;
  auto refused = run_loop(ds, standin_emulator(), nullptr, quick_options(), flags, "test");
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().field, "--waves");

  flags.wave_runs = 6;
  flags.confirm = true;
  flags.confirm_runs = 4;
  StandinSimulator sim;
  auto run = run_loop(ds, standin_emulator(), &sim, quick_options(), flags, "test");
  ASSERT_TRUE(run.ok()) << run.error().to_string();
  ASSERT_TRUE(run->waves.has_value());
  EXPECT_GT(run->added_runs, 0);
  EXPECT_LE(run->waves->runs, 6);
  EXPECT_EQ(run->emulator.runs.size(), standin_emulator().runs.size() + static_cast<size_t>(run->added_runs));
  ASSERT_TRUE(run->confirmation.has_value());
  EXPECT_LE(run->confirmation->runs, 4);
  EXPECT_EQ(run->to_json()["confirmation"]["new_runs"].get<int>(), run->confirmation_cost.simulations);
  EXPECT_NE(run->text().find("Waves"), std::string::npos);
}

TEST(OneLoop, FlagsAreCheckedByName) {
  LoopFlags flags;
  flags.discrepancy = {"repose_angle_deg=-1"};
  auto bad = loop_options_from_flags(flags);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().field, "--discrepancy");
  flags.discrepancy = {"repose_angle_deg=0.5"};
  flags.candidates = "rolling_resistance,liquid_bridges";  // the lab's names for the inputs
  auto ok = loop_options_from_flags(flags);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->discrepancy_sd.at("repose_angle_deg"), 0.5);
  EXPECT_EQ(ok->candidates, (std::vector<std::string>{"rolling_friction", "liquid_bridge_volume"}));
}
