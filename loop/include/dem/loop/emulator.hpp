#pragma once
// An emulator of the DEM: a fixed space-filling design over the model's inputs (log
// adhesion, candidate terms, the feeder's speed), run at fixed replicate seeds, and per
// (experiment, observable) a Gaussian process (surrogate.hpp) whose noise is the
// simulation's own, modelled as a function of the inputs from the replicates. Built once
// (the runs are ordinary jobs in the lab's database, reused by the cache), kept in one
// JSON file with the runs and their provenance, so that a lab can share it, and scored by
// its leave-one-out error in units of the simulation noise.
//
// The design is the Halton sequence (bases 2, 3, 5, 7, 11, ...; index 1 first): a design
// of n points is the first n of a larger one, so a design grows without discarding runs.
#include "dem/loop/dataset.hpp"
#include "dem/loop/simulator.hpp"
#include "dem/loop/surrogate.hpp"
#include "dem/types.hpp"

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace dem::loop {

// One input of the design, a Params field over [lo, hi] (log10-uniform when log_scale).
struct EmulatorInput {
  std::string param;
  bool log_scale = false;
  double lo = 0, hi = 1;
  std::string unit;
  bool feeders_only = false;  // rps: a repose job has no screw
  std::string description;
};

// The inputs of the committed emulator: adhesion (log, 1e-8..3e-5 N at the reference
// diameter: Bond numbers 0..1.1), EPSD rolling resistance 0..0.4, wall adhesion with its
// own value (log, same range), particle-particle friction 0.2..0.8, and the feeders'
// speed over the lab's 0.4..0.82 rev/s.
std::vector<EmulatorInput> default_emulator_inputs();
// The base model's value of an input it does not fit (the seed's model): friction_pp
// 0.36, rps 0.8, every other input 0 (rolling resistance, size spread; for wall adhesion
// a log10 ratio of 0 to the particles').
double emulator_base_value(const std::string& param);

// The experiment that predicts a measured row (its feeder for feed_rate_g_s), kNone if none.
Experiment experiment_of(const Measurement& m);

// Looks inputs up by param name among the defaults; an unknown name is an error naming it.
Result<std::vector<EmulatorInput>> emulator_inputs(const std::vector<std::string>& params);

// Radical inverse of `index` in `base`, exact to one rounding (an integer fraction).
double radical_inverse(std::uint64_t index, std::uint32_t base);

struct EmulatorRun {
  Experiment experiment = Experiment::kRepose;
  int point = 0;  // 1-based Halton index
  std::uint64_t seed = 0;
  ParamMap params;  // the inputs' values at the point
  // "succeeded" (observables set), "failed" (the run did not give a number: blow-up,
  // arching, not at steady state; missing data, never a number) or "pending".
  std::string state = "pending";
  std::map<std::string, double> observables;
  std::string error;
  std::int64_t job_id = 0;
  std::string spec_hash, physics_version, code_version;
  double wall_s = 0;
};

struct EmulatorData {
  std::string name;
  std::string preset = "quick";
  std::string physics_version;  // every succeeded run's; a mixture is refused
  std::string created_utc, command;
  std::vector<EmulatorInput> inputs;
  std::vector<Experiment> experiments;
  int points = 0;
  std::vector<std::uint64_t> seeds;
  ParamMap fixed_params;  // --set values held in every run
  OptionMap fixed_options;
  std::vector<EmulatorRun> runs;

  // The inputs an experiment varies (repose: all but rps).
  std::vector<EmulatorInput> inputs_of(Experiment e) const;
  // Every (point, seed) run of the design for one experiment, values filled, state pending.
  std::vector<EmulatorRun> design_runs(Experiment e) const;
  // The Params of a design point, fixed values and options included (what a job is given).
  SimPoint sim_point(Experiment e, const ParamMap& inputs) const;
};

// Consistency of a file: every run is a design point (index, seed, experiment, the
// design's values), one physics version across the succeeded runs, at most 4096 points.
Status check_emulator(const EmulatorData& d);

nlohmann::json to_json(const EmulatorData& d);
Result<EmulatorData> emulator_from_json(const nlohmann::json& j);

// Simulation noise of one (experiment, observable) as a function of the inputs:
// log sigma^2 linear in the unit-cube inputs, fitted to the replicates' sample
// variances (bias-corrected for log chi^2); a constant where too few points have
// replicates for the slope.
struct NoiseModel {
  Eigen::VectorXd coef;  // [intercept, slopes...] of log sigma^2; slopes empty: constant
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

  Eigen::VectorXd unit(const ParamMap& params) const;  // inputs -> unit cube (clamped)
  struct Prediction {
    double mean = kNan, latent_var = kNan, sim_var = kNan;  // sim_var: one run's noise
    bool extrapolated = false;  // some input outside its design range
  };
  Prediction predict(const ParamMap& params) const;
};

class Emulator {
 public:
  // Fits every (experiment, observable) with enough succeeded points (>= inputs + 2).
  static Result<Emulator> fit(const EmulatorData& data);
  const EmulatorData& data() const { return data_; }
  const std::vector<ObservableEmulator>& observables() const { return obs_; }
  const ObservableEmulator* find(Experiment e, const std::string& observable) const;

 private:
  EmulatorData data_;
  std::vector<ObservableEmulator> obs_;
};

// The loop's Simulator answered by an emulator, without a DEM run: per point and
// observable the emulator's mean, with the standard error of a mean over the request's
// R seeds, sqrt(latent variance + sigma_sim^2 / R). A point outside the design's box is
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

 private:
  Emulator em_;
  SimCost cost_;
  int evaluations_ = 0;
  std::set<std::string> warnings_;
};

}  // namespace dem::loop
