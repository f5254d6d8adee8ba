#pragma once
// Surrogate of one simulated observable over the unit cube of the (normalised) model
// parameters: a Gaussian process (Rasmussen & Williams, Gaussian Processes for Machine
// Learning, 2006, ch. 2) with a linear mean, a Matern-5/2 kernel with one length scale
// per input (R&W eq. 4.17), and known, per-point noise (the replicate noise of each
// simulated mean), so that the simulation noise enters every prediction's variance.
// Hyperparameters (length scales, signal variance) maximise the log marginal likelihood
// (R&W eq. 2.30) over a small grid: with tens of points a grid is robust and cheap.
#include <Eigen/Dense>

#include <vector>

namespace dem::loop {

class GaussianProcess {
 public:
  // x: n points of dimension d (rows), y: n values, noise_var: n variances of y.
  // Needs n >= d + 2 so the linear mean leaves residual information.
  bool fit(const Eigen::MatrixXd& x, const Eigen::VectorXd& y, const Eigen::VectorXd& noise_var);
  double mean(const Eigen::VectorXd& x) const;
  // Variance of the latent function (what the simulator would give with infinitely
  // many replicates) at x.
  double variance(const Eigen::VectorXd& x) const;
  // Both at once: the kernel vector is computed once (the emulator loop's hot path).
  void mean_and_variance(const Eigen::VectorXd& x, double& mean, double& variance) const;
  // The latent function's joint posterior covariance at m points (rows of xs; R&W eq.
  // 2.24): what the simulator would give there with infinitely many replicates is
  // uncertain jointly, and nearby points share their error. Its diagonal is variance().
  Eigen::MatrixXd covariance(const Eigen::MatrixXd& xs) const;
  // Leave-one-out predictions of the training values with the fitted hyperparameters
  // (R&W eq. 5.12): per point the mean and variance of its value (its noise included)
  // given all the others. The linear mean stays the full fit's.
  void leave_one_out(Eigen::VectorXd& mean, Eigen::VectorXd& var) const;
  int dims() const { return static_cast<int>(length_.size()); }
  int points() const { return static_cast<int>(x_.rows()); }
  const Eigen::VectorXd& length_scales() const { return length_; }
  double signal_variance() const { return sf2_; }

 private:
  double kernel(const Eigen::VectorXd& a, const Eigen::VectorXd& b) const;
  double kernel_raw(const double* a, const double* b) const;
  Eigen::VectorXd basis(const Eigen::VectorXd& x) const;
  Eigen::MatrixXd x_, xt_;
  Eigen::VectorXd y_, beta_, alpha_, length_, inv_length_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  double sf2_ = 1, y_scale_ = 1;
};

}  // namespace dem::loop
