#pragma once
// `demctl plot`: one observable of a sweep against one swept parameter, the replicates'
// mean with error bars, a line per combination of the other swept parameters, and the
// lab's measured points overlaid when a dataset is named. Written as a self-contained SVG,
// or an HTML page holding it (opens in any browser; nothing is fetched).
#include <string>
#include <vector>

#include "dem/types.hpp"
#include "dem/v1/service.pb.h"

namespace dem::client {

struct PlotSeries {
  std::string name;               // "adhesion_force=1e-06", "measured (potato)"
  std::vector<double> x, y, err;  // err: half-length of the error bar (0: none)
  std::vector<int> n;             // replicates behind each point (measured: 0)
  bool measured = false;
};

struct PlotData {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
  std::vector<std::string> notes;  // said under the plot: what the bars are, what was left out
};

// From a sweep's results: `x` must be one of its swept parameters, `y` a scalar result.
// Error bars: the standard error of the replicates' mean (sd / sqrt(n); none for n = 1).
// With `measured`, its rows of observable `y` join as their own series when they carry
// `x` (only `rps` is measured beside moisture); otherwise a note says why not.
Result<PlotData> sweep_plot(const v1::GetResultsResponse& results, int64_t sweep_id, const std::string& x,
                            const std::string& y, const v1::Dataset* measured = nullptr);

std::string render_svg(const PlotData& plot);
std::string render_html(const PlotData& plot);

}  // namespace dem::client
