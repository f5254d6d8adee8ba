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
  double nll = kNan;                // negative log likelihood (the constant left out)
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
  double lr = kNan;        // 2 (nll_base - nll_term)
  double p_value = kNan;   // bootstrap, of this term's LR alone
  double power = kNan;     // share of datasets simulated with the term at `power_size` where it is added
  double power_size = kNan;
  bool added = false;
  // Significant, but the residual stays too large for the uncertainties with it: one of
  // several effects, or a stand-in for one the candidates lack; not added.
  bool partial = false;
  std::string note;
  // Once added: its own moisture law (linear in moisture, so monotone), tested against
  // the constant by a parametric bootstrap from the fitted constant-term model.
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
  double critical_lr = kNan;              // the bootstrap (1 - significance) quantile
  double false_positive_rate = kNan;      // measured on power_datasets null datasets
  std::vector<CrossPrediction> cross;
  // "term_added" (and the residual consistent with the uncertainties), "base_sufficient",
  // "unexplained" (a significant term that leaves the residual too large is reported as
  // partial, not added), "not_testable" (no more rows than adhesions: the base model fits
  // them by construction).
  std::string verdict;
  std::string conclusion;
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

struct Confirmation {
  int runs = 0;
  std::vector<ConfirmationPoint> points;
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

Result<Confirmation> confirm_on_simulator(const EmulatorLoopReport& report, const Emulator& emulator,
                                          const Dataset& dataset, Simulator& simulator,
                                          std::vector<std::uint64_t> seeds = {1, 2}, int max_runs = 30);

Result<EmulatorLoopReport> run_emulator_loop(const Dataset& dataset, const Emulator& emulator,
                                             const EmulatorLoopOptions& options = {});

}  // namespace dem::loop
