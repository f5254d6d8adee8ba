#include "dem/loop/surrogate.hpp"

#include <cmath>
#include <limits>

namespace dem::loop {

Eigen::VectorXd GaussianProcess::basis(const Eigen::VectorXd& x) const {
  Eigen::VectorXd h(x.size() + 1);
  h(0) = 1;
  h.tail(x.size()) = x;
  return h;
}

double GaussianProcess::kernel(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const {
  return kernel_raw(a.data(), b.data());
}

// Matern 5/2 on scaled distance r: k = sf2 (1 + sqrt5 r + 5 r^2 / 3) exp(-sqrt5 r)
// (R&W eq. 4.17). Raw pointers: this is the innermost loop of every fit.
double GaussianProcess::kernel_raw(const double* a, const double* b) const {
  double r2 = 0;
  for (int k = 0; k < length_.size(); ++k) {
    const double d = (a[k] - b[k]) * inv_length_[k];
    r2 += d * d;
  }
  const double r = std::sqrt(r2);
  const double s5r = std::sqrt(5.0) * r;
  return sf2_ * (1 + s5r + 5.0 * r2 / 3.0) * std::exp(-s5r);
}

bool GaussianProcess::fit(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, const Eigen::VectorXd& noise_var) {
  const int n = static_cast<int>(x.rows()), d = static_cast<int>(x.cols());
  if (n < d + 2) return false;
  x_ = x;
  y_ = y;
  xt_ = x.transpose();  // column i = point i, contiguous
  // Linear mean by least squares: the GP models what the plane misses, which keeps
  // extrapolation to the edges of the design sane.
  Eigen::MatrixXd h(n, d + 1);
  for (int i = 0; i < n; ++i) h.row(i) = basis(x.row(i).transpose()).transpose();
  beta_ = h.colPivHouseholderQr().solve(y);
  Eigen::VectorXd r = y - h * beta_;
  y_scale_ = std::sqrt(r.squaredNorm() / n);
  const double yscale_floor = 1e-12 * (1 + y.cwiseAbs().maxCoeff());
  if (!(y_scale_ > yscale_floor)) y_scale_ = yscale_floor;
  const Eigen::VectorXd rs = r / y_scale_;
  const Eigen::VectorXd nv = noise_var / (y_scale_ * y_scale_);

  const std::vector<double> lgrid = {0.12, 0.2, 0.35, 0.6, 1.0, 2.0};
  const std::vector<double> sgrid = {0.1, 0.3, 1.0, 3.0, 10.0};
  int combos = 1;
  for (int k = 0; k < d; ++k) combos *= static_cast<int>(lgrid.size());
  double best = -std::numeric_limits<double>::infinity();
  Eigen::VectorXd best_l(d);
  double best_s = 1;
  length_.resize(d);
  inv_length_.resize(d);
  for (int c = 0; c < combos; ++c) {
    int cc = c;
    for (int k = 0; k < d; ++k) {
      length_(k) = lgrid[cc % lgrid.size()];
      inv_length_(k) = 1 / length_(k);
      cc /= static_cast<int>(lgrid.size());
    }
    for (double s : sgrid) {
      sf2_ = s;
      Eigen::MatrixXd kmat(n, n);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j <= i; ++j) kmat(i, j) = kmat(j, i) = kernel_raw(xt_.col(i).data(), xt_.col(j).data());
      kmat.diagonal() += nv + Eigen::VectorXd::Constant(n, 1e-8 * s);
      Eigen::LLT<Eigen::MatrixXd> llt(kmat);
      if (llt.info() != Eigen::Success) continue;
      const Eigen::VectorXd a = llt.solve(rs);
      const double logdet = 2 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
      const double lml = -0.5 * rs.dot(a) - 0.5 * logdet;  // R&W eq. 2.30 less the constant
      if (lml > best) {
        best = lml;
        best_l = length_;
        best_s = s;
      }
    }
  }
  if (!std::isfinite(best)) return false;
  length_ = best_l;
  inv_length_ = best_l.cwiseInverse();
  sf2_ = best_s;
  Eigen::MatrixXd kmat(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j) kmat(i, j) = kmat(j, i) = kernel_raw(xt_.col(i).data(), xt_.col(j).data());
  kmat.diagonal() += nv + Eigen::VectorXd::Constant(n, 1e-8 * sf2_);
  llt_.compute(kmat);
  alpha_ = llt_.solve(rs);
  return llt_.info() == Eigen::Success;
}

double GaussianProcess::mean(const Eigen::VectorXd& x) const {
  double m = 0;
  for (int i = 0; i < xt_.cols(); ++i) m += kernel_raw(x.data(), xt_.col(i).data()) * alpha_(i);
  double lin = beta_(0);
  for (int k = 0; k < x.size(); ++k) lin += beta_(1 + k) * x(k);
  return lin + y_scale_ * m;
}

double GaussianProcess::variance(const Eigen::VectorXd& x) const {
  double m = 0, v = 0;
  mean_and_variance(x, m, v);
  return v;
}

void GaussianProcess::mean_and_variance(const Eigen::VectorXd& x, double& mean, double& variance) const {
  Eigen::VectorXd k(xt_.cols());
  double m = 0;
  for (int i = 0; i < xt_.cols(); ++i) {
    k(i) = kernel_raw(x.data(), xt_.col(i).data());
    m += k(i) * alpha_(i);
  }
  double lin = beta_(0);
  for (int j = 0; j < x.size(); ++j) lin += beta_(1 + j) * x(j);
  mean = lin + y_scale_ * m;
  // k' K^-1 k = |L^-1 k|^2: one triangular solve instead of two.
  llt_.matrixL().solveInPlace(k);
  variance = std::max(0.0, sf2_ - k.squaredNorm()) * y_scale_ * y_scale_;
}

Eigen::MatrixXd GaussianProcess::covariance(const Eigen::MatrixXd& xs) const {
  const int m = static_cast<int>(xs.rows()), n = static_cast<int>(xt_.cols());
  const Eigen::MatrixXd xst = xs.transpose();  // column j = point j, contiguous
  Eigen::MatrixXd v(n, m);                      // K(train, xs), then L^-1 of it
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) v(i, j) = kernel_raw(xst.col(j).data(), xt_.col(i).data());
  llt_.matrixL().solveInPlace(v);
  Eigen::MatrixXd c = -(v.transpose() * v);
  for (int j = 0; j < m; ++j)
    for (int i = 0; i <= j; ++i) {
      c(i, j) += kernel_raw(xst.col(i).data(), xst.col(j).data());
      c(j, i) = c(i, j);
    }
  for (int j = 0; j < m; ++j) c(j, j) = std::max(0.0, c(j, j));  // as variance(): rounding never makes it negative
  return c * (y_scale_ * y_scale_);
}

void GaussianProcess::leave_one_out(Eigen::VectorXd& mean, Eigen::VectorXd& var) const {
  const int n = static_cast<int>(xt_.cols());
  const Eigen::MatrixXd kinv = llt_.solve(Eigen::MatrixXd::Identity(n, n));
  mean.resize(n);
  var.resize(n);
  for (int i = 0; i < n; ++i) {
    const double d = kinv(i, i);
    mean(i) = y_(i) - y_scale_ * alpha_(i) / d;
    var(i) = y_scale_ * y_scale_ / d;
  }
}

}  // namespace dem::loop
