#pragma once
// Command-line flags of the loop, shared by demloop (stand-in simulator, offline) and
// demctl (the DEM through the server), so both spell `synth` and `loop` the same way.
#include "dem/loop/dataset.hpp"
#include "dem/loop/loop.hpp"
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

// `run` / `loop`: budget, candidates and report files.
struct RunFlags {
  std::string json, html, text, candidates;
  int max_simulations = 300, rounds = 2, base_levels = 0;
  bool quiet = false;
};
void add_run_flags(CLI::App& app, RunFlags& flags);
// Options from the flags; --candidates NAME,... keeps only those (unknown name: error).
Result<LoopOptions> loop_options_from_flags(const RunFlags& flags);
// The terminal report (unless quiet) and the files asked for.
Status write_loop_outputs(LoopReport& report, const Dataset& dataset, const RunFlags& flags,
                          const std::string& command, const std::string& code_version);

// "4,8,12" -> numbers; "m1:v1,m2:v2" or "v" -> a moisture profile. Throw
// CLI::ValidationError naming the bad item.
std::vector<double> parse_number_list(const std::string& text);
void parse_moisture_profile(const std::string& text, std::vector<double>& moisture, std::vector<double>& values);

}  // namespace dem::loop
