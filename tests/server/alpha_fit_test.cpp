#include "dem/server/alpha_fit.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace dem::server {
namespace {

// x = 1, 2, 3; y = 2.1, 3.9, 6.2. Expected numbers worked by hand from the formulas in
// alpha_fit.hpp: alpha = 28.5 / 14; SS_res = 0.0421429; se = sqrt(SS_res / 2 / 14).
TEST(AlphaFit, ThroughOriginMatchesHandComputation) {
  auto fit = fit_through_origin({1, 2, 3}, {2.1, 3.9, 6.2}, 0.05);
  ASSERT_TRUE(fit.ok());
  EXPECT_EQ(fit->points, 3);
  EXPECT_NEAR(fit->alpha, 28.5 / 14.0, 1e-12);
  EXPECT_NEAR(fit->alpha_stderr, 0.0387956446114, 1e-10);
  EXPECT_NEAR(fit->r_squared, 0.995010711467, 1e-10);
  // Free fit: slope 2.05, intercept -1/30, se(intercept) 0.31180, one dof.
  EXPECT_NEAR(fit->intercept, -1.0 / 30.0, 1e-12);
  EXPECT_NEAR(fit->intercept_stderr, 0.311804782231, 1e-10);
  // With one dof Student's t is the Cauchy law: p = 1 - 2 atan(|t|) / pi.
  const double t = fit->intercept / fit->intercept_stderr;
  EXPECT_NEAR(fit->intercept_p_value, 1.0 - 2.0 * std::atan(std::fabs(t)) / 3.14159265358979323846, 1e-10);
  EXPECT_FALSE(fit->nonlinear);
}

TEST(AlphaFit, ExactProportionalDataIsLinear) {
  auto fit = fit_through_origin({0.4, 0.6, 0.8}, {0.8, 1.2, 1.6}, 0.05);
  ASSERT_TRUE(fit.ok());
  EXPECT_NEAR(fit->alpha, 2.0, 1e-12);
  EXPECT_NEAR(fit->alpha_stderr, 0.0, 1e-12);
  EXPECT_NEAR(fit->r_squared, 1.0, 1e-12);
  EXPECT_FALSE(fit->nonlinear);
}

TEST(AlphaFit, OffsetLineIsFlaggedNonlinear) {
  // y = 1 + 2x with small noise: clearly not through the origin.
  auto fit = fit_through_origin({0.4, 0.5, 0.6, 0.7, 0.8}, {1.80, 2.01, 2.19, 2.41, 2.60}, 0.05);
  ASSERT_TRUE(fit.ok());
  EXPECT_NEAR(fit->intercept, 1.0, 0.05);
  EXPECT_LT(fit->intercept_p_value, 1e-3);
  EXPECT_TRUE(fit->nonlinear);
}

TEST(AlphaFit, TooFewPoints) {
  auto one = fit_through_origin({0.8}, {1.6}, 0.05);
  ASSERT_TRUE(one.ok());
  EXPECT_NEAR(one->alpha, 2.0, 1e-12);
  EXPECT_TRUE(std::isnan(one->alpha_stderr));
  EXPECT_TRUE(std::isnan(one->intercept_p_value));
  EXPECT_FALSE(fit_through_origin({}, {}, 0.05).ok());
  EXPECT_FALSE(fit_through_origin({0, 0}, {1, 2}, 0.05).ok());
  // A non-finite feed rate is refused naming the feed rates, not the speeds.
  auto bad = fit_through_origin({0.4, 0.8}, {1.0, std::nan("")}, 0.05);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().field, "feed_rate_g_s");
}

// Two-sided critical values from any table of Student's t (e.g. Abramowitz & Stegun
// table 26.10): t_{0.975} = 12.706 (1 dof), 2.228 (10 dof), 4.303 (2 dof).
TEST(AlphaFit, StudentTAgainstTables) {
  EXPECT_NEAR(student_t_two_sided_p(12.706, 1), 0.05, 2e-4);
  EXPECT_NEAR(student_t_two_sided_p(2.228, 10), 0.05, 2e-4);
  EXPECT_NEAR(student_t_two_sided_p(4.303, 2), 0.05, 2e-4);
  EXPECT_NEAR(student_t_two_sided_p(0.0, 5), 1.0, 1e-12);
  EXPECT_NEAR(incomplete_beta(2, 3, 0.4), 0.5248, 1e-4);  // = P(Binomial(4, 0.4) >= 2)
}

}  // namespace
}  // namespace dem::server
