#pragma once
// Synthetic "measured" datasets: a Simulator run with chosen model terms (true values,
// constant or varying with moisture) plus measurement noise. The dataset file declares
// nothing about the terms: they go to a separate truth file, so a dataset can carry an
// effect its file does not declare. Distortions act on the "measurements" after the
// simulation, i.e. outside every model term: an effect no candidate can represent.
#include "dem/loop/dataset.hpp"
#include "dem/loop/simulator.hpp"

#include <nlohmann/json.hpp>

namespace dem::loop {

// A Params field's true value: one value (constant) or values at moisture levels,
// linearly interpolated (held constant outside them).
struct TermTruth {
  std::string param;
  std::vector<double> moisture_pct;  // empty: constant
  std::vector<double> values;
};

struct Distortion {
  std::string observable;
  // "scale": value * f; "offset": value + f; "speed_power": X(N) = X(N_ref) (N/N_ref)^f
  // (a non-linear X(N), against the seed's eq. 2); "moisture_bump": value * (1 + f
  // exp(-((m - m_mid)/(range/6))^2)), a bump in mid-moisture.
  std::string kind;
  double value = 0;
};

struct SynthSpec {
  std::vector<double> moisture_pct = {4, 8, 12, 16, 20};
  // True adhesion map, log-linear between the points (the seed's 1e-8 .. 5e-6 N range).
  std::vector<double> adhesion_moisture_pct = {4, 20};
  std::vector<double> adhesion_n = {2e-8, 1.2e-6};
  std::vector<TermTruth> terms;
  OptionMap options;  // e.g. rolling_model, size_distribution
  ParamMap fixed;     // other Params for every run
  std::vector<std::string> observables = {"repose_angle_deg", "porosity", "bulk_density_kg_m3",
                                          "alpha_short",      "alpha_long", "feed_rate_g_s"};
  std::vector<double> rps = {0.4, 0.6, 0.82};  // speeds of the feed_rate_g_s rows (short feeder)
  double reference_rps = 0.8;                  // speed of the alpha runs
  std::vector<Distortion> distortions;
  // Measurement noise (standard deviation): max(absolute, relative * |value|) per
  // observable; defaults in synth.cpp. A row's uncertainty is this combined with the
  // standard error of the simulated mean it was drawn around.
  std::map<std::string, std::pair<double, double>> noise;
  double noise_scale = 1.0;
  int replicates = 4;  // seeds averaged per simulated point
  std::uint64_t seed = 1;
  // Measured grain adhesion: an adhesion_force_n row at every level when the exponent is
  // given, the true adhesion read as the real grains' through the coarse-graining law
  // F_model = F_real (d_model / d_real)^exponent, with this relative (log-normal) noise. The
  // model's side of that law (emulator_loop.hpp's two link figures) comes from the caller,
  // who resolves the model's spec; it is not part of the spec file.
  double adhesion_exponent = kNan;
  double adhesion_noise = 0.2;
  double adhesion_log10_factor = kNan, log10_coarse_grain_ratio = kNan;
};

struct SynthResult {
  Dataset dataset;
  nlohmann::json truth;
};

// Refuses a spec by field: levels, maps, terms, distortions and counts out of range.
Status check_synth_spec(const SynthSpec& spec);
Result<SynthResult> synthesize(const SynthSpec& spec, Simulator& simulator);
Result<SynthSpec> synth_spec_from_json(const nlohmann::json& j);
nlohmann::json synth_spec_to_json(const SynthSpec& spec);

}  // namespace dem::loop
