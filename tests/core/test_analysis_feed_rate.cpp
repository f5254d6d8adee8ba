// Feed rate from synthetic load-cell series whose true rate and steady start are known.
#include "dem/analysis/feed_rate.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace dem::analysis {
namespace {

constexpr double kDt = 0.02;  // s, a 50 Hz load cell

struct Series {
  std::vector<double> t, m;
};

// Rate rising linearly from 0 to `rate` over [0, ramp], then constant, up to `duration`;
// cumulative mass m(t) = rate t^2 / (2 ramp) on the ramp, then linear. Gaussian noise of
// `noise_kg` on every sample.
Series ramp_then_constant(double rate_kg_s, double ramp, double duration, double noise_kg, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  Series s;
  const int n = static_cast<int>(std::round(duration / kDt));
  for (int i = 0; i <= n; ++i) {
    const double t = i * kDt;
    double m = t < ramp ? rate_kg_s * t * t / (2 * ramp) : rate_kg_s * ramp / 2 + rate_kg_s * (t - ramp);
    if (noise_kg > 0) m += noise_kg * g(rng);
    s.t.push_back(t);
    s.m.push_back(m);
  }
  return s;
}

TEST(FeedRate, ConstantRateIsExact) {
  const double rate = 2e-3;  // 2 g/s
  const Series s = ramp_then_constant(rate, 0.0, 60.0, 0.0);
  auto res = measure_feed_rate(s.t, s.m);
  ASSERT_TRUE(res.ok()) << res.error().to_string();
  EXPECT_NEAR(res->steady_start, 0.0, 1e-12);
  EXPECT_EQ(res->window_count, 12);  // 60 s / 5 s
  ASSERT_EQ(res->windows.size(), 12u);
  EXPECT_NEAR(res->rate_g_per_s, 2.0, 1e-9);
  EXPECT_NEAR(res->std_error_g_per_s, 0.0, 1e-9);
  EXPECT_FALSE(res->std_error_from_regression);
  EXPECT_TRUE(res->note.empty()) << res->note;
  EXPECT_NEAR(res->windows[3].t_begin, 15.0, 1e-9);
  EXPECT_NEAR(res->windows[3].t_end, 20.0, 1e-9);
}

TEST(FeedRate, RampThenNoisyConstantRate) {
  const double rate = 2e-3;   // kg/s: 2 g/s
  const double ramp = 10.0;   // true steady start, s
  const double noise = 0.5e-3;  // 0.5 g load-cell noise
  const Series s = ramp_then_constant(rate, ramp, 80.0, noise, 11);
  auto res = measure_feed_rate(s.t, s.m);
  ASSERT_TRUE(res.ok()) << res.error().to_string();
  // The ramp's end is a smooth corner, found early by the span over which the window
  // rate's deficit stays inside the tolerance (header); a few seconds here.
  EXPECT_GT(res->steady_start, ramp - 4.0);
  EXPECT_LT(res->steady_start, ramp + 1.0);
  EXPECT_EQ(res->window_count, static_cast<int>(std::floor((80.0 - res->steady_start) / 5.0)));
  EXPECT_GE(res->window_count, kMinWindowsForScatter);
  EXPECT_NEAR(res->rate_g_per_s, 2.0, res->std_error_g_per_s);
  EXPECT_GT(res->std_error_g_per_s, 0.0);
  EXPECT_NEAR(res->final_rate_g_per_s, 2.0, 0.05);
  EXPECT_NEAR(res->regression_rate_g_per_s, 2.0, 3 * res->regression_std_error_g_per_s);
}

// A start-up much shorter than a window (a feeder that starts full: one slow turn) hides
// in the first window, whose rate it lowers; the caller's earliest_start keeps it out.
TEST(FeedRate, EarliestStartKeepsAShortStartUpOutOfTheWindows) {
  const double rate = 2e-3;
  const Series s = ramp_then_constant(rate, 1.0, 61.0, 0.0);  // m = rate (t - 0.5) after t = 1
  auto hidden = measure_feed_rate(s.t, s.m);
  ASSERT_TRUE(hidden.ok());
  ASSERT_LT(hidden->steady_start, 1.0);  // detection sees no start-up ...
  // ... and the first window [t_s, t_s + 5] lost rate x (1 - t_s)^2 / 2 of mass to it.
  const double t_s = hidden->steady_start;
  EXPECT_NEAR(hidden->windows[0].rate_g_per_s, 2.0 - 2.0 * (1 - t_s) * (1 - t_s) / 2 / 5.0, 1e-6);
  FeedRateOptions o;
  o.earliest_start = 1.0;
  auto floored = measure_feed_rate(s.t, s.m, o);
  ASSERT_TRUE(floored.ok());
  EXPECT_NEAR(floored->steady_start, 1.0, 1e-12);
  EXPECT_EQ(floored->window_count, 12);  // 60 s after the floor / 5 s
  EXPECT_NEAR(floored->rate_g_per_s, 2.0, 1e-9);
  EXPECT_NEAR(floored->std_error_g_per_s, 0.0, 1e-9);
  o.earliest_start = std::nan("");
  EXPECT_EQ(measure_feed_rate(s.t, s.m, o).error().field, "options.earliest_start");
}

TEST(FeedRate, ModelTimeWindow) {
  // rpm_scale 33 (seed Table 1): 5 physical seconds are 5/33 s of model time.
  constexpr double kRpmScale = 33.0;
  const double window = kSeedFeedWindowS / kRpmScale;
  Series s;
  for (int i = 0; i <= 2000; ++i) {  // 2 s of model time at 1 ms
    s.t.push_back(i * 1e-3);
    s.m.push_back(0.05 * i * 1e-3);  // 50 g/s
  }
  FeedRateOptions o;
  o.window = window;
  auto res = measure_feed_rate(s.t, s.m, o);
  ASSERT_TRUE(res.ok());
  EXPECT_EQ(res->window_count, static_cast<int>(std::floor(2.0 / window)));  // 13
  EXPECT_NEAR(res->rate_g_per_s, 50.0, 1e-9);
}

TEST(FeedRate, FewWindowsUseRegressionError) {
  const Series s = ramp_then_constant(1e-3, 0.0, 12.0, 0.2e-3, 5);  // room for 2 windows
  auto res = measure_feed_rate(s.t, s.m);
  ASSERT_TRUE(res.ok()) << res.error().to_string();
  EXPECT_LT(res->window_count, kMinWindowsForScatter);
  EXPECT_GE(res->window_count, 1);
  EXPECT_TRUE(res->std_error_from_regression);
  EXPECT_DOUBLE_EQ(res->std_error_g_per_s, res->regression_std_error_g_per_s);
  EXPECT_FALSE(res->note.empty());
  EXPECT_NEAR(res->rate_g_per_s, 1.0, 0.1);
}

TEST(FeedRate, SeriesShorterThanAWindow) {
  const Series s = ramp_then_constant(1e-3, 0.0, 3.0, 0.0);
  auto res = measure_feed_rate(s.t, s.m);
  ASSERT_TRUE(res.ok());
  EXPECT_EQ(res->window_count, 0);
  EXPECT_TRUE(res->std_error_from_regression);
  EXPECT_NEAR(res->rate_g_per_s, 1.0, 1e-9);
  EXPECT_FALSE(res->note.empty());
}

TEST(FeedRate, BlockedFeederFeedsNothing) {
  // Seed: at 25.4 % moisture the powder "could hardly feed": a flat series is X = 0.
  Series s;
  for (int i = 0; i <= 1000; ++i) {
    s.t.push_back(i * kDt);
    s.m.push_back(0.0);
  }
  auto res = measure_feed_rate(s.t, s.m);
  ASSERT_TRUE(res.ok()) << res.error().to_string();
  EXPECT_EQ(res->rate_g_per_s, 0.0);
  EXPECT_EQ(res->window_count, 4);  // 20 s / 5 s
}

TEST(FeedRate, RefusesBadSeries) {
  const std::vector<double> t = {0, 1, 1, 2};
  const std::vector<double> m = {0, 1, 2, 3};
  auto res = measure_feed_rate(t, m);
  ASSERT_FALSE(res.ok());
  EXPECT_EQ(res.error().field, "time_s");
  const std::vector<double> t2 = {0, 1};
  EXPECT_FALSE(measure_feed_rate(t2, t2).ok());
  const std::vector<double> t3 = {0, 1, 2};
  const std::vector<double> m3 = {0, 1};
  EXPECT_EQ(measure_feed_rate(t3, m3).error().field, "mass_kg");
  FeedRateOptions o;
  o.window = 0;
  EXPECT_FALSE(measure_feed_rate(t3, t3, o).ok());
}

}  // namespace
}  // namespace dem::analysis
