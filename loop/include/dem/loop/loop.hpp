#pragma once
// The loop with measured data, one engine for every simulator (DESIGN.md, "The loop with
// measured data"): an emulator of the simulator (emulator.hpp) decides, by the likelihood
// ratio on its joint covariance (emulator_loop.hpp); waves grow it by simulator runs at the
// decision's own points; a confirmation runs the chosen model and the base on the
// simulator. demctl drives it with the DEM through demd, demloop with the analytic
// stand-in, through the same flags (cli.hpp) and this driver.
#include "dem/loop/dataset.hpp"
#include "dem/loop/emulator.hpp"
#include "dem/loop/emulator_file.hpp"
#include "dem/loop/emulator_loop.hpp"
#include "dem/loop/simulator.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace dem::loop {

struct LoopFlags;

// What one `loop` command decided, and on which emulator.
struct LoopRun {
  EmulatorLoopReport report;             // the decision (after the last wave, with waves)
  std::optional<WavesReport> waves;      // with --waves
  std::optional<Confirmation> confirmation;  // with --confirm
  EmulatorData emulator;                 // what it decided on: grown when a wave added runs
  int added_runs = 0;                    // runs the waves added to it
  SimCost confirmation_cost;             // the confirmation's runs (new and reused)
  std::string text() const;              // the report a person reads, every part
  nlohmann::json to_json() const;        // every number, every part
};

// Decides on `data` (fitted here); with waves or a confirmation, runs `simulator` (the
// simulator `data` emulates; null: neither is asked for, or an error naming the flag).
// `label` names the added runs' origin ("loop potato").
Result<LoopRun> run_loop(const Dataset& dataset, EmulatorData data, Simulator* simulator,
                         const EmulatorLoopOptions& options, const LoopFlags& flags, const std::string& label);

// The terminal report (unless --quiet) and the --text / --json files; `extra` fields
// (command, code version, provenance) are added to the JSON's top level.
Status write_loop_outputs(const LoopRun& run, const LoopFlags& flags, const nlohmann::json& extra);

// The emulator of a simulator: every run of `design`'s design (its inputs, experiments,
// points and seeds) asked of `simulator`, one request per experiment and seed; a point the
// simulator gives no number for is kept as a failed run (missing data, never a number).
// The DEM's goes through demd (`demctl emulator build`, which resumes and reuses jobs);
// this one is for simulators that answer at once (the stand-in, a test's world).
Result<EmulatorData> build_emulator(EmulatorData design, Simulator& simulator);

}  // namespace dem::loop
