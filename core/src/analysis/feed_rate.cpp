#include "dem/analysis/feed_rate.hpp"

#include "dem/analysis/checks.hpp"
#include "dem/analysis/stats.hpp"

#include <algorithm>
#include <cmath>

namespace dem::analysis {
namespace {

constexpr double kGramsPerKg = 1000.0;
// Relative slack on time comparisons (a window "fits" when it ends within this fraction
// of the duration past the last sample), so that round-off in t_s + k W does not drop
// a whole window.
constexpr double kTimeSlack = 1e-9;
// The final rate needs a few samples even when final_fraction of the duration holds fewer.
constexpr size_t kMinFinalSamples = 3;

// Mass at time t by linear interpolation (t inside the series).
double interpolate(std::span<const double> t, std::span<const double> m, double at) {
  if (at <= t.front()) return m.front();
  if (at >= t.back()) return m.back();
  const auto it = std::upper_bound(t.begin(), t.end(), at);
  const size_t j = static_cast<size_t>(it - t.begin());
  const double w = (at - t[j - 1]) / (t[j] - t[j - 1]);
  return m[j - 1] + w * (m[j] - m[j - 1]);
}

}  // namespace

Result<FeedRateResult> measure_feed_rate(std::span<const double> time_s, std::span<const double> mass_kg,
                                         const FeedRateOptions& options) {
  if (auto e = detail::check_same_size(time_s.size(), mass_kg.size(), "mass_kg", "time_s")) return *e;
  if (auto e = detail::check_finite(time_s, "time_s")) return *e;
  if (auto e = detail::check_finite(mass_kg, "mass_kg")) return *e;
  const size_t n = time_s.size();
  if (n < 3) return invalid_argument("time_s", "a feed-rate series needs at least 3 samples");
  for (size_t i = 1; i < n; ++i) {
    if (!(time_s[i] > time_s[i - 1])) {
      return invalid_argument("time_s", "must be strictly increasing (entry " + std::to_string(i) + ")");
    }
  }
  if (!std::isfinite(options.window) || options.window <= 0) return invalid_argument("options.window", "must be positive");
  if (!std::isfinite(options.detection_window) || options.detection_window < 0) {
    return invalid_argument("options.detection_window", "must be >= 0 (0 = the measurement window)");
  }
  if (!(options.final_fraction > 0 && options.final_fraction <= 1)) {
    return invalid_argument("options.final_fraction", "must be in (0, 1]");
  }
  if (std::isnan(options.earliest_start)) return invalid_argument("options.earliest_start", "must not be NaN");
  if (!(options.relative_tolerance >= 0) || !(options.noise_sigmas >= 0)) {
    return invalid_argument("options.relative_tolerance", "tolerances must be >= 0");
  }

  const double t0 = time_s.front();
  const double t_last = time_s.back();
  const double duration = t_last - t0;
  const double slack = kTimeSlack * duration;
  const double detect_w = options.detection_window > 0 ? options.detection_window : options.window;
  FeedRateResult out;
  std::vector<std::string> notes;

  // 1. Final rate.
  const double final_begin = t_last - options.final_fraction * duration;
  size_t final_first = static_cast<size_t>(std::lower_bound(time_s.begin(), time_s.end(), final_begin) - time_s.begin());
  final_first = std::min(final_first, n - kMinFinalSamples);
  auto final_fit = fit_line(time_s.subspan(final_first), mass_kg.subspan(final_first));
  if (!final_fit.ok()) return final_fit.error();
  const double final_rate = final_fit->slope;
  out.final_rate_g_per_s = final_rate * kGramsPerKg;

  // 2. Sliding-window rates, by prefix sums over times and masses shifted to the first
  //    sample (keeps the sums' cancellation small).
  std::vector<double> s_t(n + 1, 0), s_m(n + 1, 0), s_tt(n + 1, 0), s_tm(n + 1, 0);
  for (size_t i = 0; i < n; ++i) {
    const double tt = time_s[i] - t0;
    const double mm = mass_kg[i] - mass_kg.front();
    s_t[i + 1] = s_t[i] + tt;
    s_m[i + 1] = s_m[i] + mm;
    s_tt[i + 1] = s_tt[i] + tt * tt;
    s_tm[i + 1] = s_tm[i] + tt * mm;
  }
  std::vector<double> window_start;
  std::vector<double> window_rate;
  size_t end = 0;  // one past the last sample of the window starting at i
  for (size_t i = 0; i < n; ++i) {
    const double w_end = time_s[i] + detect_w;
    if (w_end > t_last + slack) break;
    end = std::max(end, i + 1);
    while (end < n && time_s[end] <= w_end + slack) ++end;
    const double k = static_cast<double>(end - i);
    if (k < 2) continue;
    const double st = s_t[end] - s_t[i], sm = s_m[end] - s_m[i];
    const double stt = s_tt[end] - s_tt[i], stm = s_tm[end] - s_tm[i];
    const double sxx = stt - st * st / k;
    if (!(sxx > 0)) continue;
    window_start.push_back(time_s[i]);
    window_rate.push_back((stm - st * sm / k) / sxx);
  }

  double noise = 0;
  {
    std::vector<double> tail;
    for (size_t i = 0; i < window_start.size(); ++i) {
      if (window_start[i] >= final_begin - slack) tail.push_back(window_rate[i]);
    }
    if (tail.size() >= 2) noise = sample_std_dev(tail);
  }
  const double tolerance = std::max(options.relative_tolerance * std::abs(final_rate), options.noise_sigmas * noise);
  out.tolerance_g_per_s = tolerance * kGramsPerKg;

  if (window_start.empty()) {
    out.steady_start = t0;
    notes.push_back("series shorter than one detection window; the whole series is taken as steady");
  } else {
    size_t first_steady = 0;
    for (size_t i = window_start.size(); i-- > 0;) {
      if (std::abs(window_rate[i] - final_rate) > tolerance) {
        first_steady = i + 1;
        break;
      }
    }
    if (first_steady == window_start.size()) {
      first_steady = window_start.size() - 1;
      notes.push_back("the last detection window's rate is outside the tolerance: the rate may not have settled");
    }
    out.steady_start = window_start[first_steady];
  }
  if (out.steady_start < options.earliest_start) out.steady_start = std::min(options.earliest_start, t_last);

  // Regression over the steady part.
  const size_t steady_first =
      static_cast<size_t>(std::lower_bound(time_s.begin(), time_s.end(), out.steady_start) - time_s.begin());
  if (n - steady_first < 3) {
    return detail::failed_precondition("time_s", "the steady part of the series holds fewer than 3 samples");
  }
  auto steady_fit = fit_line(time_s.subspan(steady_first), mass_kg.subspan(steady_first));
  if (!steady_fit.ok()) return steady_fit.error();
  out.regression_rate_g_per_s = steady_fit->slope * kGramsPerKg;
  out.regression_std_error_g_per_s = steady_fit->slope_std_error * kGramsPerKg;

  // 3. Consecutive measurement windows from the steady start.
  const double steady_span = t_last - out.steady_start;
  const int n_windows = static_cast<int>(std::floor(steady_span / options.window + kTimeSlack));
  std::vector<double> rates;
  for (int k = 0; k < n_windows; ++k) {
    FeedWindow w;
    w.t_begin = out.steady_start + k * options.window;
    w.t_end = std::min(t_last, out.steady_start + (k + 1) * options.window);
    const double dm = interpolate(time_s, mass_kg, w.t_end) - interpolate(time_s, mass_kg, w.t_begin);
    w.rate_g_per_s = dm / options.window * kGramsPerKg;
    rates.push_back(w.rate_g_per_s);
    out.windows.push_back(w);
  }
  out.window_count = n_windows;
  if (n_windows == 0) {
    out.rate_g_per_s = out.regression_rate_g_per_s;
    out.std_error_g_per_s = out.regression_std_error_g_per_s;
    out.std_error_from_regression = true;
    notes.push_back("the steady part is shorter than one window; X is the slope of mass vs time over it");
  } else {
    out.rate_g_per_s = mean(rates);
    if (n_windows < kMinWindowsForScatter) {
      out.std_error_g_per_s = out.regression_std_error_g_per_s;
      out.std_error_from_regression = true;
      notes.push_back("only " + std::to_string(n_windows) +
                      " window(s); the standard error is that of the slope of mass vs time over the steady part");
    } else {
      out.std_error_g_per_s = std_error_of_mean(rates);
    }
  }
  for (size_t i = 0; i < notes.size(); ++i) out.note += (i ? "; " : "") + notes[i];
  return out;
}

}  // namespace dem::analysis
