#pragma once
// The loop on an emulator (emulator.hpp): a base model (the seed's: one adhesion per
// moisture level, every other input at its base value) and one candidate term at a time
// (a constant the moisture levels share; once added, its own moisture law is tested
// against the constant), fitted by maximum likelihood with the variance
// each prediction really has, u^2 + the emulator's latent variance; scored by
//   - a parametric-bootstrap likelihood-ratio test: null datasets drawn from the fitted
//     base model, every model refitted to each, the largest LR over the candidates as the
//     statistic (Westfall & Young's max-T: the family-wise error over candidates is the
//     level; a term at the boundary of its range, mu_r >= 0, needs no chi-square theory);
//   - the term's profile-likelihood interval (2 delta log L <= 3.84), which must exclude
//     its off value;
//   - cross-experiment prediction: adhesion fitted to one family of observables (the
//     heap) predicts the other (the feeders), and back;
// and, for this dataset's design, the decision's false-positive rate and each term's
// power, measured on datasets simulated from the fitted models. Measured grain adhesion
// (adhesion_force_n rows) is predicted from each level's adhesion through the
// coarse-graining law, whose exponent is then a candidate too (kAdhesionExponentTerm).
#include "dem/loop/dataset.hpp"
#include "dem/loop/emulator.hpp"
#include "dem/loop/simulator.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace dem::loop {

// The candidate that links measured grain adhesion (`adhesion_force_n` rows) to the
// model's: the coarse-graining exponent p of F_model = F_real (d_model / d_real)^p, between
// area (2) and volume (3) scaling, the Bond number's law. Not an emulator input: it moves
// only the adhesion rows' prediction.
inline constexpr char kAdhesionExponentTerm[] = "adhesion_scaling_exponent";

struct EmulatorLoopOptions {
  int bootstrap = 199;        // null datasets of the LR test (smallest p: 1 / (B + 1))
  // Where the family p falls within 0.01..0.1 the null grows to this many datasets, so
  // that its Monte Carlo error (+-0.015 at B = 199) cannot flip the decision; <= bootstrap: never.
  int bootstrap_refine = 999;
  // Each candidate's own moisture law (linear in moisture, two values) is a candidate too,
  // in the same max-T family, where the data can carry it.
  bool moisture_laws = true;
  // A stated model discrepancy, an sd per observable (its units; adhesion_force_n: log10),
  // added to every row's variance beside u^2 and the emulator's: what the model is allowed
  // to miss by without calling for a term.
  std::map<std::string, double> discrepancy_sd;
  int power_datasets = 200;   // per scenario, for the false-positive rate and each power
  double significance = 0.05; // family-wise over the candidates
  std::uint64_t seed = 1;
  bool heldout = true;        // score every model on rows left out one at a time
  // Candidate terms by emulator input; empty: every input but adhesion_force and rps.
  std::vector<std::string> candidates;
  // For `adhesion_force_n` rows, the adhesion of the real grains: the emulator's adhesion
  // input F is the model's force F 10^adhesion_log10_factor (its preset's adhesion_scaling),
  // and log10_coarse_grain_ratio is log10(d_model / d_real). NaN: not known to the caller,
  // and such rows are not predicted.
  double adhesion_log10_factor = kNan;
  double log10_coarse_grain_ratio = kNan;
};

// One row as the model sees it.
struct RowPrediction {
  int row = 0;
  double moisture_pct = 0;
  std::string observable;
  double measured = 0, uncertainty = 0, predicted = kNan, predicted_sd = kNan, z = kNan;
  bool extrapolated = false;  // the model's point lies outside the emulator's design box
};

struct EmulatorFit {
  std::string label;                // "base", "base + rolling_friction"
  std::string term;                 // "" for the base model
  double term_value = kNan;         // the fitted constant (wall_adhesion_force: log10 ratio to the particles')
  bool term_law = false;            // the term follows its own moisture law: term_values differ per level
  std::vector<double> term_values;  // the term at each level (empty for the base model)
  std::vector<double> levels, log10_adhesion;
  // Levels whose wall adhesion (the particles' times the term's ratio) lies outside the
  // emulator's range and was held at its bound: there the model asks for more than it covers.
  std::vector<double> clamped_levels;
  // Levels whose fitted adhesion sits at the bound of the emulator's adhesion range, and the
  // rows (their file row numbers) whose prediction lies outside its design box.
  std::vector<double> pinned_levels;
  std::vector<int> extrapolated_rows;
  // Negative log likelihood under the rows' joint covariance (u^2, the discrepancy and the
  // emulator's latent covariance; the constant left out), and the residual's chi-square on it.
  double nll = kNan, chi2 = kNan;
  int n = 0, k = 0;
  double z_rms = kNan;              // fitted rows, residual / sqrt(u^2 + emulator variance)
  std::vector<RowPrediction> rows;
};

// Each row left out in turn, the model refitted to the rest (its level's adhesion from the
// level's other rows), the row predicted: log predictive density and z-RMS over the rows
// whose level keeps another row. It scores how well a model ties one observable to the
// others at a level, which is what a mechanism changes.
struct HeldOut {
  int rows = 0;
  double lpd = kNan, z_rms = kNan;
};

struct TermScore {
  std::string term;
  HeldOut heldout;
  double off = 0, value = kNan, lo = kNan, hi = kNan;  // profile interval (95 %)
  bool off_excluded = false;
  double lr = kNan;        // 2 (nll_base - nll_term), the constant
  double p_value = kNan;   // bootstrap, of this term's statistic (the larger of its constant's and its law's LR) alone
  double power = kNan;     // share of datasets simulated with the term at `power_size` where it is added
  double power_size = kNan;
  // The smallest size (the term's value) this design detects with power 0.8, and where
  // the power is below 0.8 the rows that would raise it most if added (observable, level,
  // speed); both from noise-free data (a noncentral chi-square): approximations.
  double detectable_size = kNan;
  std::vector<std::string> suggested_rows;
  bool added = false;
  // Significant, but the residual stays too large for the uncertainties with it: one of
  // several effects, or a stand-in for one the candidates lack; not added.
  bool partial = false;
  std::string note;
  // Its own moisture law (linear in moisture, so monotone): a candidate in the family, and
  // the form chosen when its gain over the constant (law_lr) exceeds chi-square(1)'s 95 %
  // point (law_p: that chi-square's p; conservative where the constant sits at a bound).
  // History matching on the profile's grid of the term's values (adhesions refitted at
  // each): the largest |z| over the rows at the best fit, and the values whose largest |z|
  // is at most 3 (the share of the grid, and its lowest and highest). A candidate none of
  // whose values is plausible is ruled out: the waves spend no run on it.
  double implausibility = kNan;
  double plausible_share = kNan, plausible_lo = kNan, plausible_hi = kNan;
  bool law_tested = false, law_added = false;
  double law_lo_value = kNan, law_hi_value = kNan;  // at the lowest and highest level
  double law_lr = kNan, law_p = kNan;
};

struct CrossPrediction {
  std::string fitted_on, predicted;  // "repose", "feeders", "adhesion" (measured grain adhesion)
  int n = 0;
  double z_rms_base = kNan, z_rms_final = kNan;
};

struct EmulatorLoopReport {
  std::string dataset, emulator;
  std::vector<std::string> preflight;      // what this dataset can and cannot support
  std::vector<std::string> not_predicted;  // rows left out, as sentences
  EmulatorFit base, final_model;
  HeldOut base_heldout, final_heldout;
  std::vector<TermScore> terms;
  double max_lr = kNan, p_family = kNan;  // the max-LR statistic and its bootstrap p
  double p_family_mc_se = kNan;           // that p's Monte Carlo standard error
  int bootstrap_used = 0;                 // null datasets drawn (grown near the level)
  double critical_lr = kNan;              // the bootstrap (1 - significance) quantile
  // The share of power_datasets drawn from the fitted null where the rule adds a term: the
  // null that set the critical value, so at most the level by construction. A check of the
  // bootstrap, not a false-positive rate (that needs data the emulator did not make).
  double null_self_check_rate = kNan;
  std::vector<CrossPrediction> cross;
  // Each candidate's best constant fit (in terms' order) and the base model's largest |z|:
  // where the waves run besides the chosen model and the base.
  std::vector<EmulatorFit> candidate_fits;
  double base_implausibility = kNan;
  // "term_added" (and the residual consistent with the uncertainties), "base_sufficient",
  // "unexplained" (a significant term that leaves the residual too large is reported as
  // partial, not added), "not_testable" (no more rows than adhesions: the base model fits
  // them by construction).
  std::string verdict;
  // Why, for a machine: "term_named", "consistent", "too_few_rows", "outside_box" (the
  // data lie beyond the emulator's box: a level pinned at its adhesion bound, or rows
  // extrapolated), "partial_term" (a term helps but leaves a misfit), "no_candidate"
  // (structure no candidate explains).
  std::string verdict_reason;
  std::string conclusion;
  std::string provenance;  // set by the caller: the emulator's content hash, the code's version
  double wall_s = 0;
  nlohmann::json to_json() const;
  std::string text() const;  // the report a person reads
};

// The chosen model run on the simulator the emulator stands in for (the DEM through
// demd), at its fitted points: per moisture level, every experiment (and speed) the
// dataset measures there, at `seeds`; when a term was added, the base model at its
// fitted points too (the decision's other side). Scored on the dataset's own observables. At most `max_runs` runs: fewer seeds
// first, then fewer levels, an even share per model (said in `note`). Per observable the discrepancy
// z = (simulated mean - emulator mean) / sqrt(emulator latent variance + the simulated
// mean's own variance).
struct ConfirmationPoint {
  std::string model;  // "final" (the chosen model) or "base" (the model it was preferred to)
  double moisture_pct = 0;
  std::string experiment, observable;
  double rps = kNan;
  double emulator_mean = kNan, emulator_sd = kNan, simulated_mean = kNan, simulated_se = kNan, z = kNan;
  int replicates = 0;
};

// One point the confirmation ran: the emulator's inputs there and every observable the
// simulator gave (the mean over the seeds), what a wave adds to the emulator.
struct ConfirmationRun {
  Experiment experiment = Experiment::kRepose;
  ParamMap inputs;
  std::map<std::string, double> observables;
  int replicates = 0;
};

struct Confirmation {
  int runs = 0;
  std::vector<ConfirmationPoint> points;
  std::vector<ConfirmationRun> simulated;
  double z_rms = kNan;       // at the chosen model's points
  double base_z_rms = kNan;  // at the base model's, when a term was added (NaN otherwise)
  // Per model: the z's scatter as they should (chi-square p >= 0.01) and no observable is
  // off to one side (summed z, Bonferroni over observables): the emulator holds there.
  bool consistent = false;
  std::vector<std::string> disagreements;  // what failed, as sentences
  std::string note;
  nlohmann::json to_json() const;
  std::string text() const;
};

// `also`: further models to run at their fitted points (a wave's serious candidates), each
// an even share of the limit after the chosen model and the base.
Result<Confirmation> confirm_on_simulator(const EmulatorLoopReport& report, const Emulator& emulator,
                                          const Dataset& dataset, Simulator& simulator,
                                          std::vector<std::uint64_t> seeds = {1, 2}, int max_runs = 30,
                                          const std::vector<const EmulatorFit*>& also = {});

Result<EmulatorLoopReport> run_emulator_loop(const Dataset& dataset, const Emulator& emulator,
                                             const EmulatorLoopOptions& options = {});

// Waves: the emulator learns where the loop decides. Each wave decides on the emulator,
// runs the simulator it stands for (the DEM through demd) at the decision's points -- the
// chosen model's and the base model's fitted points at every level the dataset measures,
// the least sure first under the wave's run cap (confirm_on_simulator) -- adds those runs to
// the emulator (added runs, point 0, at the wave's own seed), refits it and decides again.
// It stops when the emulator's sd at every decision point is below sd_ratio x the row's u
// and the verdict held over two waves ("converged"), at the wave limit, or at the run budget.
struct WaveOptions {
  int max_waves = 3;          // waves of DEM runs at most (the decision after the last is the report's)
  int runs_per_wave = 30;     // DEM runs a wave at most
  int run_budget = 60;        // DEM runs in all
  double sd_ratio = 0.5;      // the emulator's sd at a decision point against the row's u
  std::uint64_t first_seed = 1001;  // wave k runs at seed first_seed + k - 1
  std::string label = "loop";       // the added runs' origin: "<label> / wave k"
};

struct Wave {
  int index = 0;
  int runs = 0;                 // DEM runs after this wave's decision (0 for the last)
  std::string verdict, verdict_reason, term;  // the decision at the start of the wave
  double max_sd_ratio = kNan;   // largest emulator sd / u over both models' rows
  double emulator_points = 0;   // points of the emulator this decision was made on
  // The DEM against the emulator at this wave's points, before they were added.
  double z_rms = kNan, base_z_rms = kNan;
  bool consistent = false;
  std::vector<std::string> disagreements;
  // The candidates whose best fits this wave also ran (plausible, not the chosen term),
  // and those the history match ruled out (no plausible value: no runs spent on them).
  std::vector<std::string> candidates_run, ruled_out;
};

struct WavesReport {
  std::vector<Wave> waves;
  EmulatorLoopReport report;  // the last decision
  EmulatorData grown;         // the emulator with every wave's runs added
  std::string stop_reason;    // "converged", "wave limit", "run budget"
  int runs = 0, added_runs = 0;
  std::vector<std::string> notes;  // runs not added, and why
  nlohmann::json to_json() const;
  std::string text() const;
};

Result<WavesReport> run_emulator_waves(const Dataset& dataset, const EmulatorData& emulator, Simulator& simulator,
                                       const EmulatorLoopOptions& options = {}, const WaveOptions& waves = {});

}  // namespace dem::loop
