#include "dem/loop/emulator_file.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <tuple>

namespace dem::loop {
namespace {

constexpr std::uint32_t kPrimes[] = {2, 3, 5, 7, 11, 13, 17, 19, 23, 29};
constexpr const char* kFormat = "dem-emulator/2";    // written when a file holds added runs
constexpr const char* kFormatV1 = "dem-emulator/1";  // the design's runs only; still read

const std::vector<Experiment> kExperiments = {Experiment::kRepose, Experiment::kShortFeeder, Experiment::kLongFeeder};

Result<Experiment> parse_experiment(const std::string& s) {
  for (Experiment e : kExperiments)
    if (experiment_name(e) == s) return e;
  return invalid_argument("experiments", "unknown experiment \"" + s + "\" (repose, short_feeder, long_feeder)");
}

}  // namespace

double EmulatorInput::to_unit(double value) const {
  if (log_scale) return (std::log10(value) - std::log10(lo)) / (std::log10(hi) - std::log10(lo));
  return (value - lo) / (hi - lo);
}

double EmulatorInput::from_unit(double unit) const {
  if (log_scale) {
    const double a = std::log10(lo), b = std::log10(hi);
    return std::pow(10.0, a + unit * (b - a));
  }
  return lo + unit * (hi - lo);
}

double emulator_base_value(const std::string& param) {
  if (param == "friction_pp") return 0.36;
  if (param == "rps") return 0.8;
  return 0.0;
}

Experiment experiment_of(const Measurement& m) {
  const auto* info = find_observable(m.observable);
  if (info == nullptr) return Experiment::kNone;
  if (info->experiment == Experiment::kShortFeeder && m.feeder == "long") return Experiment::kLongFeeder;
  return info->experiment;
}

std::vector<EmulatorInput> default_emulator_inputs() {
  return {
      {"adhesion_force", true, 1e-8, 2e-6, "N", false,
       "particle-particle adhesion of the real grains, carried to the model by adhesion_scaling "
       "(area: Bond numbers about 0.2 to 41 at quick)"},
      {"rolling_friction", false, 0.0, 0.4, "-", false, "EPSD rolling resistance mu_r (Ai et al. 2011)"},
      {"wall_adhesion_force", true, 1e-8, 2e-6, "N", false, "particle-wall adhesion, its own value"},
      {"friction_pp", false, 0.2, 0.8, "-", false, "particle-particle Coulomb friction"},
      {"size_spread", false, 0.0, 0.2, "-", false, "lognormal size distribution, sigma of ln d"},
      // The stand-in's range: a DEM design scales a bridge's volume with its model particle's.
      {"liquid_bridge_volume", false, 0.0, 2e-15, "m^3", false,
       "capillary liquid bridges (Willett et al. 2000), volume per bridge"},
      {"rps", false, 0.4, 0.82, "rev/s", true, "screw speed of the real machine (the lab's range)"},
  };
}

Result<std::vector<EmulatorInput>> emulator_inputs(const std::vector<std::string>& params) {
  const auto all = default_emulator_inputs();
  std::vector<EmulatorInput> out;
  std::set<std::string> seen;
  for (const auto& p : params) {
    auto it = std::find_if(all.begin(), all.end(), [&](const EmulatorInput& in) { return in.param == p; });
    if (it == all.end()) {
      std::string names;
      for (const auto& in : all) names += (names.empty() ? "" : ", ") + in.param;
      return invalid_argument("inputs", "unknown emulator input \"" + p + "\" (known: " + names + ")");
    }
    if (!seen.insert(p).second) return invalid_argument("inputs", "input \"" + p + "\" given twice");
    out.push_back(*it);
  }
  if (out.empty() || out.front().param != "adhesion_force")
    return invalid_argument("inputs", "the first input must be adhesion_force (the base model's own parameter)");
  if (out.size() > std::size(kPrimes)) return invalid_argument("inputs", "at most 10 inputs");
  return out;
}

double radical_inverse(std::uint64_t index, std::uint32_t base) {
  // Digits reversed into an integer numerator over base^k: exact until one division.
  std::uint64_t num = 0, den = 1;
  while (index > 0) {
    num = num * base + index % base;
    den *= base;
    index /= base;
  }
  return static_cast<double>(num) / static_cast<double>(den);
}

std::vector<EmulatorInput> EmulatorData::inputs_of(Experiment e) const {
  std::vector<EmulatorInput> out;
  for (const auto& in : inputs)
    if (!(in.feeders_only && e == Experiment::kRepose)) out.push_back(in);
  return out;
}

std::vector<std::uint64_t> EmulatorData::seeds_of(Experiment e, int point) const {
  const auto it = replicated_points.find(e);
  if (point < 0 || it == replicated_points.end() || point <= it->second || seeds.empty()) return seeds;
  return {seeds.front()};
}

std::vector<EmulatorRun> EmulatorData::design_runs(Experiment e) const {
  std::vector<EmulatorRun> out;
  for (int i = 1; i <= points; ++i) {
    ParamMap params;
    // The Halton dimension of an input is its place in the full input list, so a repose
    // point and a feeder point of the same index share every common value.
    for (size_t k = 0; k < inputs.size(); ++k) {
      if (inputs[k].feeders_only && e == Experiment::kRepose) continue;
      params[inputs[k].param] = inputs[k].from_unit(radical_inverse(static_cast<std::uint64_t>(i), kPrimes[k]));
    }
    for (auto seed : seeds_of(e, i)) {
      EmulatorRun r;
      r.experiment = e;
      r.point = i;
      r.seed = seed;
      r.params = params;
      out.push_back(std::move(r));
    }
  }
  for (int j = 1; j <= base_line; ++j) {
    ParamMap params;
    const double adhesion = inputs.front().from_unit(radical_inverse(static_cast<std::uint64_t>(j), 2));
    for (const auto& in : inputs) {
      if (in.feeders_only && e == Experiment::kRepose) continue;
      double v = emulator_base_value(in.param);
      if (in.param == "adhesion_force") v = adhesion;
      else if (in.param == "rps") v = in.from_unit(radical_inverse(static_cast<std::uint64_t>(j), 3));
      else if (in.param == "wall_adhesion_force") v = std::clamp(adhesion, in.lo, in.hi);  // ratio 1
      params[in.param] = std::clamp(v, in.lo, in.hi);
    }
    for (auto seed : seeds) {
      EmulatorRun r;
      r.experiment = e;
      r.point = -j;
      r.seed = seed;
      r.params = params;
      out.push_back(std::move(r));
    }
  }
  return out;
}

SimPoint EmulatorData::sim_point(Experiment e, const ParamMap& values) const {
  SimPoint p;
  p.experiment = e;
  p.params = fixed_params;
  p.options = fixed_options;
  for (const auto& [k, v] : values) p.params[k] = v;
  if (values.count("rolling_friction") && !p.options.count("rolling_model")) p.options["rolling_model"] = "epsd";
  if (values.count("size_spread") && !p.options.count("size_distribution")) p.options["size_distribution"] = "lognormal";
  return p;
}

nlohmann::json to_json(const EmulatorData& d) {
  using nlohmann::json;
  json inputs = json::array();
  for (const auto& in : d.inputs)
    inputs.push_back({{"param", in.param}, {"scale", in.log_scale ? "log10" : "linear"}, {"lo", in.lo}, {"hi", in.hi},
                      {"unit", in.unit}, {"feeders_only", in.feeders_only}, {"description", in.description}});
  json experiments = json::array();
  for (auto e : d.experiments) experiments.push_back(std::string(experiment_name(e)));
  json replicated = json::object();  // experiment: N (seeds after the first at points 1..N only)
  for (const auto& [e, n] : d.replicated_points) replicated[std::string(experiment_name(e))] = n;
  json runs = json::array();
  for (const auto& r : d.runs) {
    json obs = json::object();
    for (const auto& [k, v] : r.observables) obs[k] = v;
    json run = {{"experiment", std::string(experiment_name(r.experiment))},
                {"point", r.point},
                {"seed", r.seed},
                {"params", r.params},
                {"state", r.state},
                {"observables", obs},
                {"job_id", r.job_id},
                {"spec_hash", r.spec_hash},
                {"physics_version", r.physics_version},
                {"code_version", r.code_version},
                {"wall_s", r.wall_s}};
    if (!r.error.empty()) run["error"] = r.error;
    if (!r.added.empty()) run["added"] = r.added;
    runs.push_back(run);
  }
  const bool added = std::any_of(d.runs.begin(), d.runs.end(), [](const EmulatorRun& r) { return r.point == 0; });
  return {{"format", added ? kFormat : kFormatV1},
          {"name", d.name},
          {"preset", d.preset},
          {"physics_version", d.physics_version},
          {"created_utc", d.created_utc},
          {"command", d.command},
          {"design", {{"sequence", "halton (bases 2, 3, 5, ... in input order; indices 1..points)"},
                      {"points", d.points},
                      {"base_line", d.base_line},
                      {"base_line_sequence", "points -1..-base_line: adhesion van der Corput base 2, rps base 3, "
                                             "every other input at its base value"},
                      {"seeds", d.seeds},
                      {"replicated_points", replicated}}},
          {"inputs", inputs},
          {"experiments", experiments},
          {"fixed_params", d.fixed_params},
          {"fixed_options", d.fixed_options},
          {"runs", runs}};
}

Result<EmulatorData> emulator_from_json(const nlohmann::json& j) {
  try {
    const std::string format = j.is_object() ? j.value("format", "") : "";
    if (format != kFormat && format != kFormatV1)
      return invalid_argument("format", std::string("not an emulator file (expected \"format\": \"") + kFormat +
                                            "\" or \"" + kFormatV1 + "\")");
    EmulatorData d;
    d.name = j.at("name").get<std::string>();
    d.preset = j.at("preset").get<std::string>();
    d.physics_version = j.value("physics_version", "");
    d.created_utc = j.value("created_utc", "");
    d.command = j.value("command", "");
    d.points = j.at("design").at("points").get<int>();
    d.seeds = j.at("design").at("seeds").get<std::vector<std::uint64_t>>();
    d.base_line = j.at("design").value("base_line", 0);  // files before the base line have none
    if (d.base_line < 0 || d.base_line > 4096) return invalid_argument("design.base_line", "must be 0..4096");
    if (d.points < 1 || d.points > 100000) return invalid_argument("design.points", "must be 1..100000");
    if (d.seeds.empty() || d.seeds.size() > 100) return invalid_argument("design.seeds", "1..100 seeds");
    for (const auto& in : j.at("inputs")) {
      EmulatorInput e;
      e.param = in.at("param").get<std::string>();
      e.log_scale = in.at("scale").get<std::string>() == "log10";
      e.lo = in.at("lo").get<double>();
      e.hi = in.at("hi").get<double>();
      e.unit = in.value("unit", "");
      e.feeders_only = in.value("feeders_only", false);
      e.description = in.value("description", "");
      if (!(e.hi > e.lo) || (e.log_scale && !(e.lo > 0)))
        return invalid_argument("inputs." + e.param, "needs lo < hi (and lo > 0 on a log scale)");
      d.inputs.push_back(e);
    }
    if (d.inputs.empty() || d.inputs.size() > std::size(kPrimes)) return invalid_argument("inputs", "1..10 inputs");
    for (const auto& e : j.at("experiments")) {
      auto ex = parse_experiment(e.get<std::string>());
      if (!ex.ok()) return ex.error();
      d.experiments.push_back(*ex);
    }
    // Files before the replicate limit replicate every point.
    const nlohmann::json none = nlohmann::json::object();
    const auto& design = j.at("design");
    const nlohmann::json& replicated = design.contains("replicated_points") ? design.at("replicated_points") : none;
    if (!replicated.is_object()) return invalid_argument("design.replicated_points", "an object {experiment: N}");
    for (const auto& [name, n] : replicated.items()) {
      auto ex = parse_experiment(name);
      if (!ex.ok() || std::find(d.experiments.begin(), d.experiments.end(), *ex) == d.experiments.end())
        return invalid_argument("design.replicated_points." + name, "not one of the emulator's experiments");
      const int v = n.get<int>();
      if (v < 0 || v > d.points)
        return invalid_argument("design.replicated_points." + name, "must be 0.." + std::to_string(d.points));
      d.replicated_points[*ex] = v;
    }
    d.fixed_params = j.value("fixed_params", ParamMap{});
    d.fixed_options = j.value("fixed_options", OptionMap{});
    for (const auto& r : j.at("runs")) {
      EmulatorRun run;
      auto ex = parse_experiment(r.at("experiment").get<std::string>());
      if (!ex.ok()) return ex.error();
      run.experiment = *ex;
      run.point = r.at("point").get<int>();
      run.seed = r.at("seed").get<std::uint64_t>();
      run.params = r.at("params").get<ParamMap>();
      run.state = r.at("state").get<std::string>();
      for (const auto& [k, v] : r.at("observables").items())
        if (v.is_number()) run.observables[k] = v.get<double>();
      run.error = r.value("error", "");
      run.job_id = r.value("job_id", std::int64_t{0});
      run.spec_hash = r.value("spec_hash", "");
      run.physics_version = r.value("physics_version", "");
      run.code_version = r.value("code_version", "");
      run.wall_s = r.value("wall_s", 0.0);
      run.added = r.value("added", "");
      if (format == kFormatV1 && run.point == 0) return invalid_argument("runs.point", "0 (an added run) needs format 2");
      d.runs.push_back(std::move(run));
    }
    return d;
  } catch (const nlohmann::json::exception& e) {
    return invalid_argument("emulator", std::string("malformed emulator file: ") + e.what());
  }
}

Status check_emulator(const EmulatorData& d) {
  constexpr int kMaxPoints = 4096;
  if (d.points < 1 || d.points > kMaxPoints) return invalid_argument("design.points", "must be 1..4096");
  if (d.base_line < 0 || d.base_line > kMaxPoints) return invalid_argument("design.base_line", "must be 0..4096");
  std::set<std::string> versions;
  std::set<std::tuple<int, int, std::uint64_t>> seen;
  std::set<std::tuple<int, ParamMap, std::uint64_t>> seen_added;
  for (size_t i = 0; i < d.runs.size(); ++i) {
    const auto& r = d.runs[i];
    const std::string field = "runs[" + std::to_string(i) + "]";
    if (std::find(d.experiments.begin(), d.experiments.end(), r.experiment) == d.experiments.end())
      return invalid_argument(field + ".experiment", "not one of the emulator's experiments");
    if (r.point == 0) {
      // An added run (a wave's, a confirmation's): anywhere in the box, at any seed, saying where it came from.
      if (r.added.empty() || r.added.size() > 200)
        return invalid_argument(field + ".added", "an added run (point 0) says what added it, 1..200 characters");
      if (r.params.size() != d.inputs_of(r.experiment).size())
        return invalid_argument(field + ".params", "exactly the experiment's inputs");
      if (!seen_added.insert({static_cast<int>(r.experiment), r.params, r.seed}).second)
        return invalid_argument(field, "the same experiment, inputs and seed twice");
    } else {
      if (r.point > d.points || r.point < -d.base_line)
        return invalid_argument(field + ".point", "must be 1.." + std::to_string(d.points) +
                                                      (d.base_line > 0 ? " or -1..-" + std::to_string(d.base_line) +
                                                                             " (the base line)"
                                                                       : "") +
                                                      ", or 0 for an added run");
      if (!r.added.empty()) return invalid_argument(field + ".added", "only an added run (point 0) has one");
      if (std::find(d.seeds.begin(), d.seeds.end(), r.seed) == d.seeds.end())
        return invalid_argument(field + ".seed", "not one of the design's seeds");
      if (const auto at = d.seeds_of(r.experiment, r.point); std::find(at.begin(), at.end(), r.seed) == at.end())
        return invalid_argument(field + ".seed", "point " + std::to_string(r.point) + " runs at the first seed only " +
                                                     "(design.replicated_points)");
      if (!seen.insert({static_cast<int>(r.experiment), r.point, r.seed}).second)
        return invalid_argument(field, "the same experiment, point and seed twice");
    }
    if (r.state != "succeeded" && r.state != "failed" && r.state != "pending")
      return invalid_argument(field + ".state", "succeeded, failed or pending");
    for (const auto& in : d.inputs_of(r.experiment)) {
      auto it = r.params.find(in.param);
      if (it == r.params.end() || !(it->second >= in.lo && it->second <= in.hi))
        return invalid_argument(field + ".params." + in.param, "missing or outside the input's range");
    }
    // A run's numbers are the emulator's data: each a known observable of the run's own
    // experiment, finite and within its physical range (a hand-edited or hostile file
    // would otherwise add an observable, or drop one from the fit, silently).
    for (const auto& [name, value] : r.observables) {
      const ObservableInfo* info = find_observable(name);
      // The feed rate is either feeder's (its feeder column says which).
      const bool feeder_rate = name == "feed_rate_g_s" && r.experiment == Experiment::kLongFeeder;
      if (info == nullptr || (info->experiment != r.experiment && !feeder_rate))
        return invalid_argument(field + ".observables." + name, std::string("not an observable of ") +
                                                                    std::string(experiment_name(r.experiment)));
      if (!std::isfinite(value) || value < info->min_value || value > info->max_value) {
        char range[96];
        std::snprintf(range, sizeof range, "%g outside its physical range [%g, %g]", value, info->min_value,
                      info->max_value);
        return invalid_argument(field + ".observables." + name, range);
      }
    }
    if (r.state == "succeeded") {
      versions.insert(r.physics_version);
      if (r.observables.empty())
        return invalid_argument(field + ".observables", "a succeeded run carries its experiment's numbers");
    }
  }
  // Every succeeded run of an experiment carries the same observables: a run without one
  // the others have would silently drop out of that observable's fit.
  std::map<Experiment, std::set<std::string>> carried;
  for (const auto& r : d.runs)
    if (r.state == "succeeded")
      for (const auto& [name, v] : r.observables) carried[r.experiment].insert(name);
  for (size_t i = 0; i < d.runs.size(); ++i) {
    const auto& r = d.runs[i];
    if (r.state != "succeeded") continue;
    for (const auto& name : carried[r.experiment])
      if (!r.observables.count(name))
        return invalid_argument("runs[" + std::to_string(i) + "].observables." + name,
                                "missing: the experiment's other succeeded runs carry it");
  }
  if (versions.size() > 1) {
    std::string list;
    for (const auto& v : versions) list += (list.empty() ? "" : ", ") + (v.empty() ? std::string("(none)") : v);
    return Status(Error{Error::Code::kFailedPrecondition, "runs",
                        "the runs come from several physics versions (" + list + "): rebuild under one"});
  }
  if (!versions.empty() && *versions.begin() != d.physics_version)
    return invalid_argument("physics_version", "the file says " + d.physics_version + ", its runs " + *versions.begin());
  return Status::Ok();
}

}  // namespace dem::loop
