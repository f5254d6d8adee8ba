#pragma once
// The emulator's file: the design (inputs, Halton points, seeds), its runs with their
// provenance, and the checks a file must pass, in JSON ("dem-emulator/1"). What a server
// needs to accept a shared emulator without the loop's fitting (emulator.hpp fits it).
//
// The design is the Halton sequence (bases 2, 3, 5, 7, 11, ...; index 1 first): a design
// of n points is the first n of a larger one, so a design grows without discarding runs.
// Beside it, an optional base line: points -1, -2, ... on the base model's own slice
// (every input but adhesion and speed at its base value, the loop's null hypothesis),
// adhesion by the van der Corput sequence in base 2 and the feeders' speed in base 3, so
// it grows the same way. A space-filling design leaves that slice at the edge of its
// ranges (rolling resistance 0 is the range's bound), where an emulator is least sure.
#include "dem/loop/dataset.hpp"
#include "dem/loop/simulator.hpp"
#include "dem/types.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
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

  // The input's place in its range, 0..1 (on log10 for a log input), and back: the
  // design's coordinates and the emulator's.
  double to_unit(double value) const;
  double from_unit(double unit) const;
};

// The inputs an emulator may vary: adhesion (log, 1e-8..2e-6 N of the real grains), EPSD
// rolling resistance 0..0.4, wall adhesion with its own value (log, same range),
// particle-particle friction 0.2..0.8, lognormal size spread 0..0.2, liquid-bridge volume
// 0..2e-15 m^3, and the feeders' speed over the lab's 0.4..0.82 rev/s. Each emulator file
// names its own (the shipped one: all but size spread and liquid bridges).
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
  // 1-based Halton index; -j: the j-th point of the base line; 0: a run added anywhere in
  // the box (a loop's wave, a confirmation), with `added` saying what added it.
  int point = 0;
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
  std::string added;  // an added run's origin, e.g. "loop potato / wave 1"; empty for the design's
};

struct EmulatorData {
  std::string name;
  std::string preset = "quick";
  std::string physics_version;  // every succeeded run's; a mixture is refused
  std::string created_utc, command;
  std::vector<EmulatorInput> inputs;
  std::vector<Experiment> experiments;
  int points = 0;
  int base_line = 0;  // points on the base model's slice (point -1 .. -base_line)
  std::vector<std::uint64_t> seeds;
  // Replicates where the noise needs them: an experiment listed here runs the seeds after
  // the first only at Halton points 1..N (and the base line); its other points run once.
  // An experiment not listed runs every point at every seed.
  std::map<Experiment, int> replicated_points;
  ParamMap fixed_params;  // --set values held in every run
  OptionMap fixed_options;
  std::vector<EmulatorRun> runs;

  // The seeds a design point runs at (point < 0: the base line, always every seed).
  std::vector<std::uint64_t> seeds_of(Experiment e, int point) const;
  // The inputs an experiment varies (repose: all but rps).
  std::vector<EmulatorInput> inputs_of(Experiment e) const;
  // Every (point, seed) run of the design for one experiment, values filled, state pending.
  std::vector<EmulatorRun> design_runs(Experiment e) const;
  // The Params of a design point, fixed values and options included (what a job is given).
  SimPoint sim_point(Experiment e, const ParamMap& inputs) const;
};

// Consistency of a file: every run is a design point (index, seed, experiment, the
// design's values) or an added run inside the box (point 0, its origin named, each
// experiment, inputs and seed once), one physics version across the succeeded runs, at
// most 4096 points. Format 2 ("dem-emulator/2") is written when a file holds added runs;
// format 1 (the design alone) is still read.
Status check_emulator(const EmulatorData& d);

nlohmann::json to_json(const EmulatorData& d);
Result<EmulatorData> emulator_from_json(const nlohmann::json& j);

}  // namespace dem::loop
