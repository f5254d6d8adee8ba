#include "dem/server/alpha_fit.hpp"

#include "dem/analysis/stats.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace dem::server {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// The continued fraction converges in a few dozen terms for the dof seen here; the cap
// only guards against a pathological argument.
constexpr int kMaxFractionTerms = 500;
constexpr double kFractionTolerance = 1e-15;
constexpr double kTiny = 1e-300;

// Continued fraction of I_x(a, b) (Abramowitz & Stegun 26.5.8), evaluated with the
// modified Lentz method: K = 1 + d1/(1 + d2/(1 + ...)), with
//   d_{2m+1} = -(a+m)(a+b+m) x / ((a+2m)(a+2m+1)),  d_{2m} = m(b-m) x / ((a+2m-1)(a+2m)).
double beta_fraction(double a, double b, double x) {
  double f = 1.0;
  double c = 1.0;
  double d = 0.0;
  for (int j = 1; j <= kMaxFractionTerms; ++j) {
    const int m = j / 2;
    double coeff = 0;
    if (j % 2 == 1) {
      coeff = -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1));
    } else {
      coeff = m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m));
    }
    d = 1.0 + coeff * d;
    if (std::fabs(d) < kTiny) d = kTiny;
    d = 1.0 / d;
    c = 1.0 + coeff / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    const double step = c * d;
    f *= step;
    if (std::fabs(step - 1.0) < kFractionTolerance) break;
  }
  return f;
}

}  // namespace

double incomplete_beta(double a, double b, double x) {
  if (x <= 0) return 0;
  if (x >= 1) return 1;
  // The fraction converges fast for x < (a+1)/(a+b+2); use the symmetry otherwise.
  if (x > (a + 1) / (a + b + 2)) return 1.0 - incomplete_beta(b, a, 1.0 - x);
  const double log_front = a * std::log(x) + b * std::log1p(-x) -
                           (std::lgamma(a) + std::lgamma(b) - std::lgamma(a + b)) - std::log(a);
  return std::exp(log_front) / beta_fraction(a, b, x);
}

double student_t_two_sided_p(double t, double dof) {
  if (!std::isfinite(t)) return 0;
  if (dof <= 0) return kNaN;
  // P(|T| >= t) = I_{dof/(dof+t^2)}(dof/2, 1/2).
  return incomplete_beta(dof / 2, 0.5, dof / (dof + t * t));
}

Result<OriginLineFit> fit_through_origin(const std::vector<double>& x, const std::vector<double>& y,
                                           double significance) {
  if (x.size() != y.size() || x.empty()) {
    return Error{Error::Code::kFailedPrecondition, "sweep_id",
                        "no succeeded feeder job with a feed rate to fit"};
  }
  // The fits are the core's (the same numbers the jobs and benchmarks report); the
  // service adds the t test's p-value, which its API states.
  auto origin = analysis::fit_line_through_origin(x, y);
  if (!origin.ok()) {
    // The core names its inputs x and y; say which of the service's fields was at fault.
    if (std::all_of(x.begin(), x.end(), [](double v) { return v == 0; })) {
      return Error{Error::Code::kFailedPrecondition, "params.rps",
                          "every speed is zero; alpha needs at least one non-zero rps"};
    }
    const bool rates = origin.error().field == "y";
    return Error{Error::Code::kFailedPrecondition, rates ? "feed_rate_g_s" : "params.rps",
                        std::string(rates ? "feed rates: " : "speeds: ") + origin.error().message};
  }
  OriginLineFit fit;
  fit.points = origin->n;
  fit.alpha = origin->slope;
  fit.alpha_stderr = origin->slope_std_error;
  fit.r_squared = origin->r_squared_centred;
  fit.intercept = kNaN;
  fit.intercept_stderr = kNaN;
  fit.intercept_p_value = kNaN;
  auto line = analysis::fit_line(x, y);  // fails with fewer than 2 distinct speeds
  if (!line.ok()) return fit;
  fit.intercept = line->intercept;
  if (line->dof < 1) return fit;
  fit.intercept_stderr = line->intercept_std_error;
  double y_scale = 0;
  for (double v : y) y_scale = std::max(y_scale, std::fabs(v));
  // An exact line: the intercept is zero or not up to rounding, nothing to test.
  const double rounding = 1e-12 * std::max(y_scale, 1.0);
  if (fit.intercept_stderr <= rounding) {
    fit.intercept_p_value = std::fabs(fit.intercept) <= rounding ? 1.0 : 0.0;
  } else {
    fit.intercept_p_value = student_t_two_sided_p(fit.intercept / fit.intercept_stderr, line->dof);
  }
  fit.nonlinear = fit.intercept_p_value < significance;
  return fit;
}

}  // namespace dem::server
