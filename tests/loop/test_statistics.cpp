// Permutation tests, chi-square tail, Holm, and the Gaussian-process surrogate.
#include "dem/loop/significance.hpp"
#include "dem/loop/surrogate.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace dem::loop {
namespace {

TEST(Significance, ExactPermutationOfAPerfectTrend) {
  // n = 5, a perfectly monotone y: only the identity and the reversal reach |r| = 1,
  // so the exact two-sided p is 2 / 5! = 1/60.
  std::vector<double> x = {1, 2, 3, 4, 5}, y = {2, 4, 6, 8, 10};
  auto t = correlation_permutation_test(x, y, 1);
  EXPECT_TRUE(t.exact);
  EXPECT_NEAR(t.p_value, 2.0 / 120, 1e-12);
}

TEST(Significance, SignFlipExact) {
  // All four differences positive: only the identity pattern is as large: p = 1/16.
  std::vector<double> d = {1, 2, 3, 4};
  auto t = sign_flip_test(d, 1);
  EXPECT_NEAR(t.p_value, 1.0 / 16, 1e-12);
}

TEST(Significance, ChiSquareTail) {
  EXPECT_NEAR(chi_square_sf(3.841458820694124, 1), 0.05, 1e-6);
  EXPECT_NEAR(chi_square_sf(18.307038053275146, 10), 0.05, 1e-6);
  EXPECT_NEAR(chi_square_sf(2.0, 2), std::exp(-1.0), 1e-9);  // k = 2: exp(-x/2)
}

TEST(Significance, Holm) {
  std::vector<double> p = {0.01, 0.04, 0.03};
  auto a = holm_adjust(p);
  EXPECT_NEAR(a[0], 0.03, 1e-12);
  EXPECT_NEAR(a[2], 0.06, 1e-12);
  EXPECT_NEAR(a[1], 0.06, 1e-12);  // monotone step-down
}

TEST(Surrogate, InterpolatesASmoothResponseWithNoise) {
  const int n = 9;
  Eigen::MatrixXd x(n, 1);
  Eigen::VectorXd y(n), nv = Eigen::VectorXd::Constant(n, 1e-6);
  auto f = [](double s) { return 30 + 35 * s / (s + 0.3); };
  for (int i = 0; i < n; ++i) x(i, 0) = i / double(n - 1), y(i) = f(x(i, 0));
  GaussianProcess gp;
  ASSERT_TRUE(gp.fit(x, y, nv));
  for (double s : {0.07, 0.33, 0.61, 0.93}) {
    Eigen::VectorXd q(1);
    q(0) = s;
    EXPECT_NEAR(gp.mean(q), f(s), 0.5) << s;  // 1.5 % of the range between design points
    EXPECT_LT(std::abs(gp.mean(q) - f(s)), 3 * std::sqrt(gp.variance(q)) + 0.05) << s;
    EXPECT_LT(std::sqrt(gp.variance(q)), 1.0);
  }
}

// The joint posterior covariance of predictions (R&W eq. 2.24): symmetric, positive
// semi-definite, variance() on its diagonal, and nearby points' errors nearly one error.
TEST(Surrogate, JointCovarianceOfPredictions) {
  const int n = 7;
  Eigen::MatrixXd x(n, 1);
  Eigen::VectorXd y(n), nv = Eigen::VectorXd::Constant(n, 0.04);
  for (int i = 0; i < n; ++i) x(i, 0) = i / double(n - 1), y(i) = std::sin(4 * x(i, 0));
  GaussianProcess gp;
  ASSERT_TRUE(gp.fit(x, y, nv));
  Eigen::MatrixXd q(4, 1);
  q << 0.05, 0.09, 0.5, 0.95;
  const Eigen::MatrixXd c = gp.covariance(q);
  for (int i = 0; i < 4; ++i) {
    Eigen::VectorXd p(1);
    p(0) = q(i, 0);
    EXPECT_NEAR(c(i, i), gp.variance(p), 1e-12 + 1e-9 * gp.variance(p));
    for (int j = 0; j < 4; ++j) EXPECT_DOUBLE_EQ(c(i, j), c(j, i));
  }
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(c).eigenvalues().minCoeff(), -1e-12);
  const auto corr = [&](int i, int j) { return c(i, j) / std::sqrt(c(i, i) * c(j, j)); };
  EXPECT_GT(corr(0, 1), 0.9);               // 0.04 apart: one error
  EXPECT_LT(std::abs(corr(0, 3)), corr(0, 1));  // 0.9 apart: far less
}

}  // namespace
}  // namespace dem::loop
