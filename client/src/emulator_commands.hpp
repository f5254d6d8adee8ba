#pragma once
// `demctl emulator build|show|export|import|list` (docs/loop.md, "The emulator"). The
// design's runs are ordinary jobs, tagged "emulator NAME/EXPERIMENT": a build submits only
// the (point, seed) runs the database has neither finished nor queued, so it resumes where
// an earlier one stopped and reuses every stored run (the cache: spec hash + physics
// version). What it collected is stored on the server under NAME, one file with the runs
// and their provenance, which export and import move between labs.
#include <cstdint>
#include <string>
#include <vector>

#include "dem/loop/emulator.hpp"
#include "loop_commands.hpp"

namespace dem::client {

struct EmulatorBuildOptions {
  std::string name;
  std::string preset = "quick";
  std::vector<std::string> inputs = {"adhesion_force", "rolling_friction", "wall_adhesion_force", "friction_pp", "rps"};
  std::vector<std::string> experiments = {"repose", "short_feeder"};
  int points = 24;
  int base_line = 0;  // points on the base model's slice besides the Halton design
  std::vector<std::uint64_t> seeds = {1, 2};
  std::vector<std::string> replicate_points;  // EXPERIMENT=N: its later seeds at points 1..N only
  std::vector<std::string> sets;  // key=value held in every run
  std::string owner;
  int priority = 0;
  bool wait = true;    // false: submit what is missing and return
  bool submit = true;  // false: collect only (what the database holds now)
  double poll_s = 10;  // between looks at the design's jobs
  std::string out;     // also write the file here
  std::string command;
};

int emulator_build(Connection& c, const EmulatorBuildOptions& options);
// `which`: a stored emulator's name, or a file path (contains '/' or ends in .json).
int emulator_show(Connection& c, const std::string& which);
int emulator_export(Connection& c, const std::string& name, const std::string& path);
int emulator_import(Connection& c, const std::string& path, const std::string& owner);
int emulator_list(Connection& c);
// A stored emulator, read and checked (a stale one is reported on stderr).
Result<loop::EmulatorData> fetch_emulator(Connection& c, const std::string& name);
// Stores an emulator on the server under its name (owner or admin to replace one).
int emulator_put(Connection& c, const loop::EmulatorData& d, const std::string& owner);

}  // namespace dem::client
