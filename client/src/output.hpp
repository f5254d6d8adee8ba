#pragma once
// demctl's renderings. The csv and json forms are the stable, machine-readable ones:
// columns and keys are only ever added, never renamed or reordered.
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dem/v1/service.pb.h"

namespace dem::client {

enum class Format { kTable, kCsv, kJson };

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

std::string render(const Table& t, Format f);  // table or csv (json is built separately)
std::string number(double v);                  // shortest round-trip text; "nan" for NaN
nlohmann::json json_number(double v);          // null for NaN/inf
std::string iso_time(int64_t unix_ms);         // "" for 0
std::string duration_text(double seconds);     // "1h03m", "4m05s", "12s"; "?" when unknown

// Progress of a batch of jobs (a sweep, an emulator's design): finished jobs count 1,
// running ones their progress fraction. The ETA is the remaining work over the rate of
// work since the first look (so jobs answered from the database do not make it optimistic).
class BatchProgress {
 public:
  void update(const std::vector<v1::Job>& jobs, double elapsed_s);
  int total() const { return total_; }
  int done() const { return done_; }
  int failed() const { return failed_; }
  double eta_s() const;
  // "[########............] 12/48 done (1 failed), ETA 1h02m"; `width` 0: no bar.
  std::string line(int width = 24) const;

 private:
  int total_ = 0, done_ = 0, failed_ = 0;
  double work_ = 0, first_work_ = -1, elapsed_ = 0, first_elapsed_ = 0;
};

Table results_table(const v1::GetResultsResponse& r, const std::vector<std::string>& axis_order);
// The same jobs for a person to read: 4 significant digits, units in the header, a
// standard error in the cell of its value ("13.64 ± 0.028"), and by default only the
// seed's outputs of the job kind (heap: angle, its spread, porosity, bulk density; feeder:
// alpha, feed rate, hold-up, Froude number). `columns` picks the result fields instead,
// `all` shows every one. csv and json keep results_table's full precision.
Table readable_results_table(const v1::GetResultsResponse& r, const std::vector<std::string>& axis_order,
                             const std::vector<std::string>& columns, bool all);
// One row per sweep point: over its succeeded replicates, each column's mean, its
// standard error (sd/√n) and n; `columns` empty: every scalar. `human`: 4 significant
// digits and "mean ± se" in one cell (csv keeps full precision in separate columns).
Table summary_table(const v1::GetResultsResponse& r, const std::vector<std::string>& axis_order,
                    const std::vector<std::string>& columns, bool human);
nlohmann::json results_json(const v1::GetResultsResponse& r);
Table jobs_table(const std::vector<v1::Job>& jobs);
nlohmann::json job_json(const v1::Job& job);   // the proto JSON mapping, field names as in the proto
Table alpha_table(const v1::FitAlphaResponse& r);
nlohmann::json alpha_json(const v1::FitAlphaResponse& r);
nlohmann::json sweep_json(const v1::Sweep& s);

}  // namespace dem::client
