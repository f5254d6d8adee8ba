#pragma once
// The feeder's law X = alpha * N (seed: straight lines through the origin for every
// moisture), fitted by least squares, with a free-intercept test for deviation from it.
#include <vector>

#include "dem/server/errors.hpp"

namespace dem::server {

struct OriginLineFit {
  int points = 0;
  double alpha = 0;             // slope through the origin: sum(x y) / sum(x^2)
  double alpha_stderr = 0;      // sqrt(s^2 / sum(x^2)), s^2 = SS_res / (n - 1); NaN for n < 2
  double r_squared = 0;         // 1 - SS_res / sum((y - mean y)^2): centred, so comparable
                                // with the free fit and not inflated by the origin
  double intercept = 0;         // free fit y = a + b x (NaN for fewer than 2 distinct x)
  double intercept_stderr = 0;  // sqrt(s_f^2 (1/n + mean(x)^2 / Sxx)), s_f^2 = SS_res,f / (n - 2)
  double intercept_p_value = 0; // two-sided Student t, n - 2 dof; NaN when n < 3
  bool nonlinear = false;       // intercept_p_value < significance
};

// x: screw speeds (rps), y: feed rates (g/s). FAILED_PRECONDITION without a usable point.
Result<OriginLineFit> fit_through_origin(const std::vector<double>& x, const std::vector<double>& y,
                                           double significance);

// P(|T| >= |t|) for Student's t with `dof` degrees of freedom.
double student_t_two_sided_p(double t, double dof);

// Regularised incomplete beta I_x(a, b).
double incomplete_beta(double a, double b, double x);

}  // namespace dem::server
