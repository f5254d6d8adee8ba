#pragma once
// An emulator of the DEM: a fixed space-filling design over the model's inputs (log
// adhesion, candidate terms, the feeder's speed), run at fixed replicate seeds, and per
// (experiment, observable) a Gaussian process (surrogate.hpp) whose noise is the
// simulation's own, modelled as a function of the inputs from the replicates. Built once
// (the runs are ordinary jobs in the lab's database, reused by the cache), kept in one
// JSON file with the runs and their provenance, so that a lab can share it, and scored by
// its leave-one-out error in units of the simulation noise. The file and its design:
// emulator_file.hpp.
#include "dem/loop/emulator_file.hpp"
#include "dem/loop/simulator.hpp"
#include "dem/loop/surrogate.hpp"
#include "dem/types.hpp"

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace dem::loop {

// Simulation noise of one (experiment, observable) as a function of the inputs:
// log sigma^2 linear in the unit-cube inputs, fitted by maximum likelihood to the
// replicates' sample variances; in the adhesion alone, or a constant, where too few
// points have replicates for every slope.
struct NoiseModel {
  Eigen::VectorXd coef;  // [intercept, slopes...] of log sigma^2 (a slope not fitted is 0)
  int points = 0;        // points with >= 2 replicates
  double sd_at(const Eigen::VectorXd& u) const;
};

struct ObservableEmulator {
  Experiment experiment = Experiment::kRepose;
  std::string observable;
  std::vector<EmulatorInput> inputs;
  GaussianProcess gp;
  NoiseModel noise;
  int points = 0, runs = 0, replicates_max = 0;
  // Leave-one-point-out (hyperparameters of the full fit; Rasmussen & Williams eq. 5.12).
  double loo_rmse = kNan;          // native units, of the replicate means
  double loo_rmse_in_sim_sd = kNan;// RMS of (mean - LOO prediction) / sigma_sim(x): a perfect
                                   // emulator scores sqrt(1/R) (the replicate mean's own noise)
  double loo_floor_in_sim_sd = kNan; // that sqrt(mean 1/R)
  double loo_z_rms = kNan;         // RMS of residual / LOO predictive sd: 1 when calibrated
  double loo_coverage95 = kNan;    // share of points within +-1.96 LOO predictive sd
  double sim_sd_median = kNan;     // median sigma_sim over the design's points
  // The same leave-one-point-out figures over the base line's points alone (the base
  // model's slice, emulator_file.hpp), and their mean residual (DEM - emulator): whether
  // the emulator holds where the loop's null model lives. NaN without base-line points.
  int line_points = 0;
  double line_loo_rmse = kNan, line_loo_rmse_in_sim_sd = kNan, line_loo_z_rms = kNan, line_loo_bias = kNan;

  // A physics change carried from an earlier emulator (Kennedy & O'Hagan 2000, with the
  // scale fixed at 1): the old emulator's mean is this one's prior mean and the GP fits only
  // the difference the new physics makes, so a sample of re-runs can stand for a rebuild.
  // The old mean is taken as known: its own error is in the difference the GP fits. Null:
  // none (the GP fits the runs themselves).
  std::shared_ptr<const ObservableEmulator> prior;

  Eigen::VectorXd unit(const ParamMap& params) const;  // inputs -> unit cube (clamped)
  struct Prediction {
    double mean = kNan, latent_var = kNan, sim_var = kNan;  // sim_var: one run's noise
    bool extrapolated = false;  // some input outside its design range
  };
  Prediction predict(const ParamMap& params) const;
  // The latent joint covariance of predictions at several points (the GP's posterior,
  // surrogate.hpp): an emulator's errors at nearby points are one error, not several.
  Eigen::MatrixXd latent_covariance(const std::vector<ParamMap>& at) const;
};

class Emulator {
 public:
  // Fits every (experiment, observable) with enough succeeded points (>= inputs + 2).
  // With a prior (an emulator of the physics before a change), each (experiment,
  // observable) the prior has takes its mean as the prior mean, so that `data` need only
  // hold a sample of runs under the new physics.
  static Result<Emulator> fit(const EmulatorData& data, const Emulator* prior = nullptr);
  const EmulatorData& data() const { return data_; }
  const std::vector<ObservableEmulator>& observables() const { return obs_; }
  // The observables with runs but no emulator, each "experiment observable: why" (too few
  // points or replicates yet, or a fit that failed): a table without them says so.
  const std::vector<std::string>& not_fitted() const { return not_fitted_; }
  const ObservableEmulator* find(Experiment e, const std::string& observable) const;

 private:
  EmulatorData data_;
  std::vector<ObservableEmulator> obs_;
  std::vector<std::string> not_fitted_;
};

// The loop's Simulator answered by an emulator, without a DEM run, as one plausible DEM
// would answer: per observable a draw of the emulator's latent function jointly over the
// request's points (its error at nearby points is one error; seeded by the request's
// stage and seeds), plus each run's simulation noise (keyed by point and seed, as a DEM
// run is), averaged over the R seeds; the standard error is that mean's own noise,
// sigma_sim / sqrt(R), as a DEM mean's is. A point outside the design's box is
// answered (the GP extrapolates to its linear mean) and listed in warnings(); a Params
// value the emulator has no input for is refused, naming it, unless it equals the
// emulator's fixed value. Inputs a point leaves unset take the base model's value
// (rolling_friction 0, wall adhesion = particle adhesion, friction_pp 0.36,
// size_spread 0, rps 0.8).
class EmulatorSimulator final : public Simulator {
 public:
  explicit EmulatorSimulator(Emulator emulator);
  std::string name() const override;
  Result<std::vector<SimOutcome>> evaluate(const SimRequest& request) override;
  SimCost cost() const override { return cost_; }
  nlohmann::json describe() const override;
  std::vector<std::string> warnings() const override;
  int evaluations() const { return evaluations_; }
  const Emulator& emulator() const { return em_; }

 private:
  Emulator em_;
  SimCost cost_;
  int evaluations_ = 0;
  std::set<std::string> warnings_;
};

}  // namespace dem::loop
