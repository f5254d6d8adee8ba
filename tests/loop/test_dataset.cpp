// Dataset CSV: the documented format is accepted, and a bad file is refused whole with
// the row (file line) and column named.
#include "dem/loop/dataset.hpp"

#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace dem::loop
