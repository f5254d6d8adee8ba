#pragma once
// The loop's view of a simulator: a batch of parameter points, each run at every one of
// a list of replicate seeds, returns per point the mean of each observable over the
// seeds and its standard error. One batch maps onto one server sweep: the points are
// `--set key=value` maps of proto dem.v1.Params fields (plus the experiment, which is
// the JobKind), the seeds are the sweep's replicate seeds, and the production simulator
// may answer any (spec, seed) the database already holds without running it (reported
// as `reused` in its cost).
#include "dem/loop/dataset.hpp"
#include "dem/types.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace dem::loop {

// Numeric Params fields by their proto name (adhesion_force, rolling_friction, ...).
using ParamMap = std::map<std::string, double>;
// String-valued Params fields (rolling_model, size_distribution, adhesion_scaling).
using OptionMap = std::map<std::string, std::string>;

struct SimPoint {
  Experiment experiment = Experiment::kRepose;
  ParamMap params;
  OptionMap options;
  // Canonical text of the point (experiment, sorted keys, values to 12 digits): equal
  // points have equal keys, so a batch can be deduplicated and a cache keyed by it.
  std::string key() const;
};

struct SimRequest {
  std::vector<SimPoint> points;
  std::vector<std::uint64_t> seeds;  // every point runs once per seed
  std::string stage;                 // what the loop asked it for (cost accounting)
};

struct ObservableEstimate {
  double mean = 0;
  double std_error = kNan;  // over the replicate seeds; NaN with a single seed
  int replicates = 0;
};

// Per point: observable name -> estimate. The names are the dataset's: a repose job
// gives repose_angle_deg, porosity, bulk_density_kg_m3; a short-feeder job alpha_short
// and feed_rate_g_s (at the point's rps); a long-feeder job alpha_long and feed_rate_g_s.
using SimOutcome = std::map<std::string, ObservableEstimate>;

struct SimCost {
  int simulations = 0;  // (point, seed) runs actually executed
  int reused = 0;       // (point, seed) answered from earlier runs without simulating
  double wall_s = 0;    // wall time spent in evaluate()
  std::map<std::string, int> simulations_by_experiment;
  std::map<std::string, double> wall_s_by_experiment;
};

class Simulator {
 public:
  virtual ~Simulator() = default;
  virtual std::string name() const = 0;
  // Outcomes in the order of request.points. An error fails the whole batch; a single run
  // that fails may instead be left out (its point then has fewer replicates, or none:
  // an empty outcome), reported through warnings().
  virtual Result<std::vector<SimOutcome>> evaluate(const SimRequest& request) = 0;
  virtual SimCost cost() const = 0;
  // What a reader needs to reproduce its numbers (code version, preset, model).
  virtual nlohmann::json describe() const = 0;
  // Runs that gave no result (unstable, refused) and were left out of their point's
  // estimate, as sentences; the loop's report lists them.
  virtual std::vector<std::string> warnings() const { return {}; }
};

}  // namespace dem::loop
