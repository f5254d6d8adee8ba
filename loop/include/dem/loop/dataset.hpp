#pragma once
// Measured datasets: the lab's table of observables per moisture level, in the CSV
// format documented in docs/measurements.md:
//
//   moisture_pct, observable, value, uncertainty, feeder, rps, source, note
//
// Columns are found by the header, so their order is free. moisture_pct, observable and
// value are required; uncertainty, feeder, rps, source and note may be absent as
// columns (the reference file has no feeder/rps columns) or empty in a row.
//
// A file is accepted whole or refused whole: the first bad row refuses it, and the
// error names the row (the file's line number, header = line 1) and the column.
#include "dem/types.hpp"

#include <limits>
#include <span>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace dem::loop {

// Which simulated experiment predicts an observable. Named after the jobs' JobKind.
enum class Experiment { kRepose, kShortFeeder, kLongFeeder, kNone };

std::string_view experiment_name(Experiment e);  // "repose", "short_feeder", "long_feeder", "none"

struct ObservableInfo {
  std::string_view name;
  std::string_view unit;
  // kNone: the observable is known (it may be measured and stored) but no simulated
  // experiment predicts it; the loop reports it as "not predicted" and leaves it out
  // of every fit and score.
  Experiment experiment = Experiment::kNone;
  bool needs_rps = false;  // feed_rate_g_s is measured at a screw speed
  double min_value = 0;    // inclusive physical range; a value outside refuses the file
  double max_value = std::numeric_limits<double>::infinity();
  // Used when a row gives no uncertainty: u = max(absolute, relative * |value|). These
  // are typical repeatabilities of the lab methods (powder tester, load cell), flagged
  // as assumed wherever they are used.
  double default_abs_uncertainty = 0;
  double default_rel_uncertainty = 0;
  std::string_view description;
};

// Every observable the format knows, predicted or not.
std::span<const ObservableInfo> observable_registry();
const ObservableInfo* find_observable(std::string_view name);

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

struct Measurement {
  double moisture_pct = 0;
  std::string observable;
  double value = 0;
  double uncertainty = 0;             // standard uncertainty, same unit as value
  bool uncertainty_assumed = false;   // true: the row gave none, the default was used
  std::string feeder;                 // "", "short" or "long"
  double rps = kNan;                  // screw speed, rev/s (NaN when not given)
  std::string source;
  std::string note;
  int row = 0;                        // line in the file it came from (0: made in code)
};

struct Dataset {
  std::string name;
  std::vector<Measurement> rows;

  std::vector<double> moisture_levels() const;  // distinct, ascending
};

// Parse and validate a whole file's text. Errors are invalid_argument with field
// "row N, column NAME" (or "header, column NAME").
// A row that repeats another row's information for the model: a porosity equal to
// 1 - rho_b / rho_p of a bulk density at the same moisture (within kDerivedPorosityTolerance,
// a three-decimal porosity's rounding and a pycnometer's spread of rho_p), which the model
// predicts from the same heap. Fitting both would count one measurement twice (and double
// its weight in every likelihood ratio); the porosity row is the one left out.
struct RepeatedRow {
  int index = 0;    // into Dataset::rows: the row left out
  int same_as = 0;  // the row kept
  std::string why;  // one sentence for the report
};
inline constexpr double kSeedParticleDensity = 1521.0;  // kg/m^3, the seed's Table 1 (the jobs' default)
inline constexpr double kDerivedPorosityTolerance = 0.002;
std::vector<RepeatedRow> repeated_rows(const Dataset& dataset, double particle_density = kSeedParticleDensity);

Result<Dataset> parse_dataset_csv(std::string_view text, std::string name = "");
Result<Dataset> load_dataset(const std::string& path);

// Writes the documented format (all eight columns, RFC 4180 quoting).
std::string write_dataset_csv(const Dataset& dataset);
Status save_dataset(const Dataset& dataset, const std::string& path);

// Splits one CSV record (RFC 4180: "" escapes a quote inside a quoted field). Exposed
// for the raw-log readers, which share it.
Result<std::vector<std::string>> split_csv_record(std::string_view line);
// Splits text into records, honouring quoted newlines; returns (line number, record).
std::vector<std::pair<int, std::string>> csv_records(std::string_view text);
// Strict number parse: the whole trimmed field must be a finite number.
bool parse_number(std::string_view field, double& out);

std::string read_text_file(const std::string& path, bool& ok);

// The largest dataset file the service takes (ImportDataset), and a reader that checks
// the size before reading a byte, so a huge file costs no memory.
inline constexpr std::size_t kMaxDatasetFileBytes = std::size_t{2} << 20;  // 2 MiB
Result<std::string> read_dataset_file(const std::string& path);

}  // namespace dem::loop
