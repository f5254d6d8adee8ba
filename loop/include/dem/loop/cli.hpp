#pragma once
// Command-line flags of the loop, shared by demloop (stand-in simulator, offline) and
// demctl (the DEM through the server), so both spell `synth` and `loop` the same way.
#include "dem/loop/dataset.hpp"
#include "dem/loop/emulator_loop.hpp"
#include "dem/loop/synth.hpp"

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace dem::loop {

// `synth`: the dataset to make and the hidden truth.
struct SynthFlags {
  std::string out, truth, spec_file, moisture, adhesion, observables, rps;
  std::vector<std::string> terms, options, distortions;
  std::uint64_t seed = 1;
  double noise_scale = 1.0;
  int replicates = 0;  // 0: the spec's (4)
  double adhesion_exponent = kNan, adhesion_noise = kNan;  // NaN: the spec's
};
void add_synth_flags(CLI::App& app, SynthFlags& flags);
// The SynthSpec the flags describe (the --spec file first, then the flags over it).
Result<SynthSpec> synth_spec_from_flags(const SynthFlags& flags);
// Writes dataset and truth (adding command and code version to the truth); prints a line.
Status write_synth_outputs(SynthResult& result, const SynthFlags& flags, const std::string& command,
                           const std::string& code_version);

// `loop` (demctl) / `run` (demloop): the one loop's flags, on an emulator of the
// simulator (loop_run.hpp): its statistics, waves, confirmation and report files.
struct LoopFlags {
  std::string json, text, candidates;
  bool quiet = false;
  int bootstrap = 199;          // null datasets of the likelihood-ratio test
  int bootstrap_refine = 999;   // the null grows to this where p falls within 0.01..0.1
  int power_datasets = 200;     // simulated datasets per power and self-check estimate
  std::vector<std::string> discrepancy;  // OBSERVABLE=SD: a stated model discrepancy
  int waves = 0;                // waves of simulator runs at the decision's points
  int wave_runs = 30;           // simulator runs a wave at most
  int run_budget = 60;          // simulator runs of all waves at most
  bool confirm = false;         // the chosen model and the base on the simulator, emulator vs it
  int confirm_runs = 30;        // at most this many runs for it
};
void add_loop_flags(CLI::App& app, LoopFlags& flags);
// The loop's options from the flags: --candidates NAME,... (the emulator's inputs, or the
// lab's names for them) and --discrepancy OBSERVABLE=SD checked, naming the bad item.
Result<EmulatorLoopOptions> loop_options_from_flags(const LoopFlags& flags);

// "4,8,12" -> numbers; "m1:v1,m2:v2" or "v" -> a moisture profile. Throw
// CLI::ValidationError naming the bad item.
std::vector<double> parse_number_list(const std::string& text);
void parse_moisture_profile(const std::string& text, std::vector<double>& moisture, std::vector<double>& values);

}  // namespace dem::loop
