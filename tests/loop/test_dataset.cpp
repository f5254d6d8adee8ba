// Dataset CSV: the documented format is accepted, and a bad file is refused whole with
// the row (file line) and column named.
#include "dem/loop/dataset.hpp"
#include "dem/loop/synth.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <numeric>

namespace dem::loop {
namespace {

const char* kHeader = "moisture_pct,observable,value,uncertainty,feeder,rps,source,note\n";

std::string refused_field(const std::string& text) {
  auto r = parse_dataset_csv(text);
  EXPECT_FALSE(r.ok());
  return r.ok() ? "" : r.error().field;
}

TEST(Dataset, ParsesTheDocumentedFormat) {
  const std::string text = std::string(kHeader) +
                           "6,repose_angle_deg,38,1.5,,,lab,\"poured, 3 repeats\"\n"
                           "6,feed_rate_g_s,4.2,0.2,short,0.6,lab,\n"
                           "6,alpha_long,5.1,0.3,,,lab,\n"
                           "6,internal_friction_deg,33,,,,stasiak2014,\n";
  auto r = parse_dataset_csv(text, "t");
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  ASSERT_EQ(r->rows.size(), 4u);
  EXPECT_EQ(r->rows[0].note, "poured, 3 repeats");
  EXPECT_EQ(r->rows[0].row, 2);
  EXPECT_DOUBLE_EQ(r->rows[1].rps, 0.6);
  EXPECT_EQ(r->rows[1].feeder, "short");
  EXPECT_EQ(r->rows[2].feeder, "long");  // implied by the observable
  EXPECT_TRUE(r->rows[3].uncertainty_assumed);
  EXPECT_DOUBLE_EQ(r->rows[3].uncertainty, 2.0);
  // Round trip through the writer.
  auto again = parse_dataset_csv(write_dataset_csv(*r));
  ASSERT_TRUE(again.ok()) << again.error().to_string();
  EXPECT_EQ(again->rows.size(), 4u);
  EXPECT_EQ(again->rows[0].note, "poured, 3 repeats");
  EXPECT_TRUE(again->rows[3].uncertainty_assumed);
}

TEST(Dataset, ReadsTheReferenceFileWithoutFeederColumns) {
  auto r = load_dataset(std::string(DEM_REPO_DIR) + "/data/reference/potato_starch.csv");
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  EXPECT_EQ(r->rows.size(), 9u);
  EXPECT_EQ(r->moisture_levels().size(), 5u);
  for (const auto& m : r->rows) EXPECT_TRUE(m.uncertainty_assumed);
}

// A porosity derived from a bulk density at the same moisture is one measurement, not two:
// it is left out, naming the row it repeats; an independent porosity (not 1 - rho_b/rho_p
// of the bulk density) is kept. The reference file's two porosities are derived.
TEST(Dataset, APorosityDerivedFromABulkDensityIsOneMeasurement) {
  const std::string text = std::string(kHeader) +
                           "6,bulk_density_kg_m3,774,,,,lab,\n"
                           "6,porosity,0.491,,,,lab,derived\n"     // 1 - 774/1521 = 0.4911
                           "17,bulk_density_kg_m3,604,,,,lab,\n"
                           "17,porosity,0.58,,,,lab,measured\n";   // 1 - 604/1521 = 0.6029
  auto r = parse_dataset_csv(text, "t");
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  const auto again = repeated_rows(*r);
  ASSERT_EQ(again.size(), 1u);
  EXPECT_EQ(again[0].index, 1);
  EXPECT_EQ(again[0].same_as, 0);
  EXPECT_NE(again[0].why.find("row 3"), std::string::npos) << again[0].why;
  // At another particle density the same porosity is no longer derived.
  EXPECT_TRUE(repeated_rows(*r, 1400).empty());
  auto ref = load_dataset(std::string(DEM_REPO_DIR) + "/data/reference/potato_starch.csv");
  ASSERT_TRUE(ref.ok());
  EXPECT_EQ(repeated_rows(*ref).size(), 2u);
}

TEST(Dataset, RefusesUnknownObservable) {
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,porosity,0.5,,,,,\n7,flowability,3,,,,,\n"), "row 3, column observable");
}

TEST(Dataset, RefusesPorosityAboveOne) {
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,porosity,1.2,0.01,,,,\n"), "row 2, column value");
}

TEST(Dataset, RefusesMissingColumn) {
  EXPECT_EQ(refused_field("moisture_pct,observable,uncertainty\n6,porosity,0.01\n"), "header, column value");
  // A row short of fields names the first missing column.
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,porosity,0.5,0.01\n"), "row 2, column feeder");
}

TEST(Dataset, RefusesNonNumericValue) {
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,porosity,0.5,,,,,\n8,porosity,abc,,,,,\n"), "row 3, column value");
  EXPECT_EQ(refused_field(std::string(kHeader) + "six,porosity,0.5,,,,,\n"), "row 2, column moisture_pct");
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,porosity,0.5x,,,,,\n"), "row 2, column value");
}

TEST(Dataset, RefusesNegativeUncertainty) {
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,porosity,0.5,-0.01,,,,\n"), "row 2, column uncertainty");
}

TEST(Dataset, RefusesFeedRateWithoutSpeedOrFeeder) {
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,feed_rate_g_s,4,,short,,,\n"), "row 2, column rps");
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,feed_rate_g_s,4,,,0.5,,\n"), "row 2, column feeder");
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,alpha_short,4,,long,,,\n"), "row 2, column feeder");
}

TEST(Dataset, RefusesUnknownHeaderColumn) {
  EXPECT_EQ(refused_field("moisture_pct,observable,value,colour\n6,porosity,0.5,red\n"), "header, column 4");
}

TEST(Dataset, NothingHalfImported) {
  // Bad last row: the result is an error, not the good rows before it.
  auto r = parse_dataset_csv(std::string(kHeader) + "6,porosity,0.5,,,,,\n8,porosity,0.6,,,,,\n9,porosity,2,,,,,\n");
  EXPECT_FALSE(r.ok());
}

// A synth spec is refused by field before any run is asked for: levels repeated or
// outside 0-100 %, maps that do not rise, a term that is the adhesion or given twice, a
// distortion of an observable the dataset lacks or of an absurd size.
TEST(SynthSpec, RefusesImpossibleSpecsByField) {
  auto field = [](const std::function<void(SynthSpec&)>& edit) {
    SynthSpec s;
    edit(s);
    const auto st = check_synth_spec(s);
    return st.ok() ? std::string("accepted") : st.error().field;
  };
  EXPECT_EQ(field([](SynthSpec&) {}), "accepted");
  EXPECT_EQ(field([](SynthSpec& s) { s.moisture_pct = {4, 8, 4}; }), "moisture_pct");
  EXPECT_EQ(field([](SynthSpec& s) { s.moisture_pct = {4, 1e9}; }), "moisture_pct");
  EXPECT_EQ(field([](SynthSpec& s) { s.moisture_pct.assign(65, 0), std::iota(s.moisture_pct.begin(), s.moisture_pct.end(), 0.0); }),
            "moisture_pct");
  EXPECT_EQ(field([](SynthSpec& s) { s.adhesion_moisture_pct = {20, 4}; }), "adhesion_moisture_pct");
  EXPECT_EQ(field([](SynthSpec& s) { s.terms = {{"adhesion_force", {}, {1e-7}}}; }), "terms.adhesion_force");
  EXPECT_EQ(field([](SynthSpec& s) { s.terms = {{"rolling_friction", {}, {0.1}}, {"rolling_friction", {}, {0.2}}}; }),
            "terms.rolling_friction");
  EXPECT_EQ(field([](SynthSpec& s) { s.terms = {{"rolling_friction", {20, 4}, {0.1, 0.2}}}; }),
            "terms.rolling_friction.moisture_pct");
  EXPECT_EQ(field([](SynthSpec& s) { s.terms = {{"rolling_friction", {}, {std::nan("")}}}; }), "terms.rolling_friction");
  EXPECT_EQ(field([](SynthSpec& s) { s.terms = {{"rolling_friction", {4, 20}, {0.1, 0.3}}}; }), "accepted");
  EXPECT_EQ(field([](SynthSpec& s) { s.distortions = {{"internal_friction_deg", "scale", 2}}; }),
            "distortions.internal_friction_deg");
  EXPECT_EQ(field([](SynthSpec& s) { s.distortions = {{"alpha_short", "moisture_bump", 1e9}}; }),
            "distortions.alpha_short");
  EXPECT_EQ(field([](SynthSpec& s) { s.distortions = {{"alpha_short", "warp", 1}}; }), "distortions.alpha_short");
  EXPECT_EQ(field([](SynthSpec& s) { s.distortions = {{"alpha_short", "moisture_bump", 0.3}}; }), "accepted");
  EXPECT_EQ(field([](SynthSpec& s) { s.replicates = 0; }), "replicates");
  EXPECT_EQ(field([](SynthSpec& s) { s.noise_scale = -1; }), "noise_scale");
  EXPECT_EQ(field([](SynthSpec& s) { s.rps = {0}; }), "rps");
  // Measured grain adhesion: an exponent in [0, 4], a noise in (0, 2], and the model's link.
  auto linked = [](SynthSpec& s) { s.adhesion_log10_factor = 3.64, s.log10_coarse_grain_ratio = 1.82; };
  EXPECT_EQ(field([](SynthSpec& s) { s.adhesion_exponent = 2.5; }), "adhesion_exponent");  // no link given
  EXPECT_EQ(field([&](SynthSpec& s) { linked(s), s.adhesion_exponent = 2.5; }), "accepted");
  EXPECT_EQ(field([&](SynthSpec& s) { linked(s), s.adhesion_exponent = 9; }), "adhesion_exponent");
  EXPECT_EQ(field([&](SynthSpec& s) { linked(s), s.adhesion_exponent = INFINITY; }), "adhesion_exponent");
  EXPECT_EQ(field([&](SynthSpec& s) { linked(s), s.adhesion_exponent = 2, s.adhesion_noise = 0; }), "adhesion_noise");
}

TEST(Dataset, AGrainAdhesionIsAPositiveForceOfAtMostOneNewton) {
  EXPECT_TRUE(parse_dataset_csv(std::string(kHeader) + "6,adhesion_force_n,3e-7,6e-8,,,afm,\n").ok());
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,adhesion_force_n,0,,,,,\n"), "row 2, column value");
  EXPECT_EQ(refused_field(std::string(kHeader) + "6,adhesion_force_n,2,,,,,\n"), "row 2, column value");
}

}  // namespace
}  // namespace dem::loop
