#pragma once
// A job kind as one unit: its name, the Params group it takes and their defaults per
// preset, its validation, its phases, the results it reports, its run and its cost bound.
// resolve_spec, estimate_cost, longest_sim_time and run_job find a kind here and know
// nothing else about it. A new kind is its own file (its descriptor and its run, on the
// shared driver of phased_run.hpp), one line in job_kinds(), its value in spec.proto's
// JobKind, and its docs/jobs.md entry. Internal to dem_jobs.
#include <vector>

#include "job_common.hpp"

namespace dem::jobs::detail {

// A Params field's default, as the text `--set` takes.
struct Default {
  const char* name;
  const char* value;
};
struct PresetDefaults {
  const char* preset;           // "paper", "quick", "test"
  std::vector<Default> values;  // applied before the kind's own defaults
};

// Which of spec.proto's Params groups a kind takes (the material and numerics fields are
// every kind's); a field of the other group is refused, not ignored.
enum class ParamsGroup { kFeeder, kRepose };

struct JobKindInfo {
  v1::JobKind kind;
  const char* name;  // "repose", "short_feeder", ...: the CLI's and the server's word for it
  ParamsGroup params;
  std::vector<PresetDefaults> preset_defaults;  // one entry for every preset
  std::vector<Default> defaults;                // under every preset
  // Checks the kind's own group (errors name the field and its range) and fills what the
  // other fields imply (a feeder's sim_time); the common fields are checked already.
  Status (*validate)(v1::Params& params);
  std::vector<const char*> phases;   // in order, as progress reports them
  std::vector<const char*> results;  // the scalars a run reports
  Result<JobOutput> (*run)(const v1::JobSpec& resolved, const RunControl& control);
  double (*longest_sim_time)(const v1::Params& resolved);  // simulated s, every extension included
  double (*most_particles)(const v1::Params& resolved);    // at once, for the cost bound
};

const JobKindInfo& repose_kind();        // repose.cpp
const JobKindInfo& short_feeder_kind();  // feeder.cpp
const JobKindInfo& long_feeder_kind();   // feeder.cpp

// Every kind, in spec.proto's order.
const std::vector<const JobKindInfo*>& job_kinds();
const JobKindInfo* find_job_kind(v1::JobKind kind);  // nullptr for an unknown kind
// The error for a spec whose kind has no descriptor, naming the kinds there are.
Error unknown_job_kind();

}  // namespace dem::jobs::detail
