#pragma once
// Steady feed rate X from a discharged-mass-vs-time series, the way the seed reads its
// load cell: the mean of the mass fed in consecutive windows of 5 s.
//
// Method:
//  1. Final rate: least-squares slope of mass vs time over the last `final_fraction` of
//     the series' duration (the part most surely steady).
//  2. Steady start: a window of length `detection_window` slides over the series, one
//     start per sample; in each, the rate is the least-squares slope of the samples it
//     holds (a slope, not an end-point difference, because it averages the load-cell
//     noise). The steady start is the earliest sample time t_s such that every window
//     starting at or after t_s has a rate within `tolerance` of the final rate, where
//       tolerance = max(relative_tolerance x |final rate|,
//                       noise_sigmas x sample std dev of the window rates inside the
//                       final segment).
//     The noise term keeps a noisy but steady series from looking unsteady; the relative
//     term keeps a noiseless one from demanding exact equality. A slow ramp-up is
//     detected early by at most the span over which the window-rate deficit stays below
//     the tolerance; the bias this puts on X is at most about tolerance x (that span /
//     steady duration) and shrinks with longer runs. A start-up shorter than about one
//     window hides inside the first window that way; `earliest_start` (the caller's
//     known start-up, e.g. a feeder's first revolutions) puts a floor under t_s.
//  3. Measurement windows: consecutive, non-overlapping windows of `window` from t_s to
//     the end (a last partial window is dropped); each window's rate is the mass fed in
//     it (mass linearly interpolated at its ends) divided by its length. X is their mean,
//     its standard error s / sqrt(n) over windows. With fewer than 3 windows that spread
//     says little, so the standard error is taken from the regression of mass vs time
//     over [t_s, end] instead, and a note says so (with no whole window at all, X is that
//     regression slope).
// The window is in the series' own time unit: when the model screw turns faster than the
// real one (rpm_scale), the job passes 5 s of physical time converted to model time.
// Outputs are in g/s (inputs in s and kg).
#include "dem/types.hpp"

#include <span>
#include <string>
#include <vector>

namespace dem::analysis {

// Seed: "the feed speed was calculated from the mean of a feed provided every five seconds".
constexpr double kSeedFeedWindowS = 5.0;
// Fewest windows whose scatter gives a standard error worth reporting.
constexpr int kMinWindowsForScatter = 3;

struct FeedRateOptions {
  double window = kSeedFeedWindowS;  // measurement window, in the series' time unit
  double detection_window = 0;       // 0 = the measurement window
  double final_fraction = 0.25;      // tail of the duration that defines the final rate
  double relative_tolerance = 0.05;
  double noise_sigmas = 3.0;
  double earliest_start = -1e300;    // t_s is never earlier (series time unit)
};

struct FeedWindow {
  double t_begin = 0;
  double t_end = 0;
  double rate_g_per_s = 0;
};

struct FeedRateResult {
  double steady_start = 0;       // t_s
  double final_rate_g_per_s = 0;  // step 1
  double tolerance_g_per_s = 0;   // step 2
  std::vector<FeedWindow> windows;
  int window_count = 0;
  double rate_g_per_s = 0;        // X
  double std_error_g_per_s = 0;   // of X
  bool std_error_from_regression = false;
  double regression_rate_g_per_s = 0;       // slope of mass vs time over [t_s, end]
  double regression_std_error_g_per_s = 0;  // its standard error
  std::string note;  // empty unless something about the estimate needs saying
};

// time: strictly increasing; mass: cumulative discharged mass, same length, at least
// 3 samples. Errors: invalid_argument for bad inputs, failed_precondition when the
// steady part holds fewer than 3 samples.
Result<FeedRateResult> measure_feed_rate(std::span<const double> time_s, std::span<const double> mass_kg,
                                         const FeedRateOptions& options = {});

}  // namespace dem::analysis
