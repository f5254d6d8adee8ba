#include "dem/loop/emulator.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <set>
#include <tuple>

namespace dem::loop {
namespace {

constexpr std::uint32_t kPrimes[] = {2, 3, 5, 7, 11, 13, 17, 19, 23, 29};
constexpr const char* kFormat = "dem-emulator/1";

// digamma by recurrence and the asymptotic series (Abramowitz & Stegun 6.3.18).
double digamma(double x) {
  double r = 0;
  while (x < 6) {
    r -= 1 / x;
    x += 1;
  }
  const double f = 1 / (x * x);
  return r + std::log(x) - 0.5 / x - f * (1.0 / 12 - f * (1.0 / 120 - f * (1.0 / 252 - f * (1.0 / 240 - f / 132))));
}

// E[log(s^2 / sigma^2)] for a sample variance of nu degrees of freedom: log chi^2_nu / nu.
double log_chi2_bias(int nu) { return digamma(0.5 * nu) + std::log(2.0 / nu); }

double to_unit(const EmulatorInput& in, double v) {
  if (in.log_scale) return (std::log10(v) - std::log10(in.lo)) / (std::log10(in.hi) - std::log10(in.lo));
  return (v - in.lo) / (in.hi - in.lo);
}

double from_unit(const EmulatorInput& in, double u) {
  if (in.log_scale) {
    const double a = std::log10(in.lo), b = std::log10(in.hi);
    return std::pow(10.0, a + u * (b - a));
  }
  return in.lo + u * (in.hi - in.lo);
}

const std::vector<Experiment> kExperiments = {Experiment::kRepose, Experiment::kShortFeeder, Experiment::kLongFeeder};

Result<Experiment> parse_experiment(const std::string& s) {
  for (Experiment e : kExperiments)
    if (experiment_name(e) == s) return e;
  return invalid_argument("experiments", "unknown experiment \"" + s + "\" (repose, short_feeder, long_feeder)");
}

double median(std::vector<double> v) {
  if (v.empty()) return kNan;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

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

std::vector<EmulatorRun> EmulatorData::design_runs(Experiment e) const {
  std::vector<EmulatorRun> out;
  for (int i = 1; i <= points; ++i) {
    ParamMap params;
    // The Halton dimension of an input is its place in the full input list, so a repose
    // point and a feeder point of the same index share every common value.
    for (size_t k = 0; k < inputs.size(); ++k) {
      if (inputs[k].feeders_only && e == Experiment::kRepose) continue;
      params[inputs[k].param] = from_unit(inputs[k], radical_inverse(static_cast<std::uint64_t>(i), kPrimes[k]));
    }
    for (auto seed : seeds) {
      EmulatorRun r;
      r.experiment = e;
      r.point = i;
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
    runs.push_back(run);
  }
  return {{"format", kFormat},
          {"name", d.name},
          {"preset", d.preset},
          {"physics_version", d.physics_version},
          {"created_utc", d.created_utc},
          {"command", d.command},
          {"design", {{"sequence", "halton (bases 2, 3, 5, ... in input order; indices 1..points)"},
                      {"points", d.points},
                      {"seeds", d.seeds}}},
          {"inputs", inputs},
          {"experiments", experiments},
          {"fixed_params", d.fixed_params},
          {"fixed_options", d.fixed_options},
          {"runs", runs}};
}

Result<EmulatorData> emulator_from_json(const nlohmann::json& j) {
  try {
    if (!j.is_object() || j.value("format", "") != kFormat)
      return invalid_argument("format", std::string("not an emulator file (expected \"format\": \"") + kFormat + "\")");
    EmulatorData d;
    d.name = j.at("name").get<std::string>();
    d.preset = j.at("preset").get<std::string>();
    d.physics_version = j.value("physics_version", "");
    d.created_utc = j.value("created_utc", "");
    d.command = j.value("command", "");
    d.points = j.at("design").at("points").get<int>();
    d.seeds = j.at("design").at("seeds").get<std::vector<std::uint64_t>>();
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
  std::set<std::string> versions;
  std::set<std::tuple<int, int, std::uint64_t>> seen;
  for (size_t i = 0; i < d.runs.size(); ++i) {
    const auto& r = d.runs[i];
    const std::string field = "runs[" + std::to_string(i) + "]";
    if (std::find(d.experiments.begin(), d.experiments.end(), r.experiment) == d.experiments.end())
      return invalid_argument(field + ".experiment", "not one of the emulator's experiments");
    if (r.point < 1 || r.point > d.points)
      return invalid_argument(field + ".point", "must be 1.." + std::to_string(d.points));
    if (std::find(d.seeds.begin(), d.seeds.end(), r.seed) == d.seeds.end())
      return invalid_argument(field + ".seed", "not one of the design's seeds");
    if (!seen.insert({static_cast<int>(r.experiment), r.point, r.seed}).second)
      return invalid_argument(field, "the same experiment, point and seed twice");
    if (r.state != "succeeded" && r.state != "failed" && r.state != "pending")
      return invalid_argument(field + ".state", "succeeded, failed or pending");
    for (const auto& in : d.inputs_of(r.experiment)) {
      auto it = r.params.find(in.param);
      if (it == r.params.end() || !(it->second >= in.lo && it->second <= in.hi))
        return invalid_argument(field + ".params." + in.param, "missing or outside the input's range");
    }
    if (r.state == "succeeded") versions.insert(r.physics_version);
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

double NoiseModel::sd_at(const Eigen::VectorXd& u) const {
  double l = coef.size() > 0 ? coef(0) : 0.0;
  for (int k = 1; k < coef.size() && k - 1 < u.size(); ++k) l += coef(k) * u(k - 1);
  return std::exp(0.5 * l);
}

Eigen::VectorXd ObservableEmulator::unit(const ParamMap& params) const {
  Eigen::VectorXd u(static_cast<int>(inputs.size()));
  for (size_t k = 0; k < inputs.size(); ++k) {
    auto it = params.find(inputs[k].param);
    u(static_cast<int>(k)) = it == params.end() ? 0.0 : to_unit(inputs[k], it->second);
  }
  return u;
}

ObservableEmulator::Prediction ObservableEmulator::predict(const ParamMap& params) const {
  Prediction p;
  Eigen::VectorXd u = unit(params);
  for (int k = 0; k < u.size(); ++k) {
    if (!(u(k) >= -1e-9 && u(k) <= 1 + 1e-9)) p.extrapolated = true;
  }
  gp.mean_and_variance(u, p.mean, p.latent_var);
  const double sd = noise.sd_at(u.cwiseMax(0.0).cwiseMin(1.0));
  p.sim_var = sd * sd;
  return p;
}

const ObservableEmulator* Emulator::find(Experiment e, const std::string& observable) const {
  for (const auto& o : obs_)
    if (o.experiment == e && o.observable == observable) return &o;
  return nullptr;
}

Result<Emulator> Emulator::fit(const EmulatorData& data) {
  if (auto o = check_emulator(data); !o.ok()) return o.error();
  Emulator em;
  em.data_ = data;
  for (Experiment e : data.experiments) {
    const auto inputs = data.inputs_of(e);
    const int d = static_cast<int>(inputs.size());
    // Per point and observable: the succeeded replicates.
    std::map<std::string, std::map<int, std::vector<double>>> values;
    std::map<int, ParamMap> where;
    for (const auto& r : data.runs) {
      if (r.experiment != e || r.state != "succeeded") continue;
      where[r.point] = r.params;
      for (const auto& [name, v] : r.observables)
        if (std::isfinite(v)) values[name][r.point].push_back(v);
    }
    for (const auto& [name, by_point] : values) {
      ObservableEmulator oe;
      oe.experiment = e;
      oe.observable = name;
      oe.inputs = inputs;
      const int n = static_cast<int>(by_point.size());
      if (n < d + 2) continue;
      Eigen::MatrixXd x(n, d);
      Eigen::VectorXd y(n), reps(n);
      std::vector<Eigen::VectorXd> rep_u;
      std::vector<double> rep_logvar;
      std::vector<int> rep_nu;
      int i = 0;
      for (const auto& [point, vals] : by_point) {
        x.row(i) = oe.unit(where[point]).transpose();
        double mean = 0;
        for (double v : vals) mean += v;
        mean /= static_cast<double>(vals.size());
        y(i) = mean;
        reps(i) = static_cast<double>(vals.size());
        oe.runs += static_cast<int>(vals.size());
        oe.replicates_max = std::max(oe.replicates_max, static_cast<int>(vals.size()));
        if (vals.size() >= 2) {
          double ss = 0;
          for (double v : vals) ss += (v - mean) * (v - mean);
          const int nu = static_cast<int>(vals.size()) - 1;
          // A zero variance (identical replicates) has no log: floored far below the rest.
          rep_logvar.push_back(std::log(std::max(ss / nu, 1e-300)));
          rep_nu.push_back(nu);
          rep_u.push_back(x.row(i).transpose());
        }
        ++i;
      }
      oe.points = n;
      // Noise model: with at least 3 points per coefficient, log variance linear in the
      // inputs; else a constant. Either way corrected for E[log chi^2_nu / nu].
      const int m = static_cast<int>(rep_u.size());
      if (m == 0) continue;  // no replicates: the noise is unknown, and with it the error table
      const bool slopes = m >= 3 * (d + 1);
      Eigen::MatrixXd h(m, slopes ? d + 1 : 1);
      Eigen::VectorXd t(m);
      for (int k = 0; k < m; ++k) {
        h(k, 0) = 1;
        if (slopes) h.row(k).tail(d) = rep_u[static_cast<size_t>(k)].transpose();
        t(k) = rep_logvar[static_cast<size_t>(k)] - log_chi2_bias(rep_nu[static_cast<size_t>(k)]);
      }
      oe.noise.coef = h.colPivHouseholderQr().solve(t);
      oe.noise.points = m;
      Eigen::VectorXd noise_var(n);
      std::vector<double> sds;
      for (int k = 0; k < n; ++k) {
        const double sd = oe.noise.sd_at(x.row(k).transpose());
        sds.push_back(sd);
        noise_var(k) = sd * sd / reps(k);
      }
      oe.sim_sd_median = median(sds);
      if (!oe.gp.fit(x, y, noise_var)) continue;
      Eigen::VectorXd loo_mean, loo_var;
      oe.gp.leave_one_out(loo_mean, loo_var);
      double se = 0, se_sim = 0, z2 = 0, floor2 = 0;
      int covered = 0;
      for (int k = 0; k < n; ++k) {
        const double r = y(k) - loo_mean(k);
        se += r * r;
        se_sim += (r / sds[static_cast<size_t>(k)]) * (r / sds[static_cast<size_t>(k)]);
        z2 += r * r / loo_var(k);
        covered += std::abs(r) <= 1.96 * std::sqrt(loo_var(k));
        floor2 += 1.0 / reps(k);
      }
      oe.loo_rmse = std::sqrt(se / n);
      oe.loo_rmse_in_sim_sd = std::sqrt(se_sim / n);
      oe.loo_floor_in_sim_sd = std::sqrt(floor2 / n);
      oe.loo_z_rms = std::sqrt(z2 / n);
      oe.loo_coverage95 = static_cast<double>(covered) / n;
      em.obs_.push_back(std::move(oe));
    }
  }
  return em;
}

EmulatorSimulator::EmulatorSimulator(Emulator emulator) : em_(std::move(emulator)) {}

std::string EmulatorSimulator::name() const { return "emulator " + em_.data().name; }

Result<std::vector<SimOutcome>> EmulatorSimulator::evaluate(const SimRequest& request) {
  const auto& data = em_.data();
  const double reps = std::max<double>(1.0, static_cast<double>(request.seeds.size()));
  std::vector<SimOutcome> out;
  for (const auto& point : request.points) {
    const auto inputs = data.inputs_of(point.experiment);
    ParamMap at;
    for (const auto& in : inputs) {
      if (auto it = point.params.find(in.param); it != point.params.end()) {
        at[in.param] = it->second;
      } else if (auto f = data.fixed_params.find(in.param); f != data.fixed_params.end()) {
        at[in.param] = f->second;
      } else if (in.param == "wall_adhesion_force" && point.params.count("adhesion_force")) {
        at[in.param] = point.params.at("adhesion_force");  // unset: equal to the particles'
      } else {
        at[in.param] = emulator_base_value(in.param);
      }
    }
    for (const auto& [k, v] : point.params) {
      if (at.count(k) || (k == "rps" && point.experiment == Experiment::kRepose)) continue;
      auto f = data.fixed_params.find(k);
      if (f == data.fixed_params.end() || f->second != v)
        return invalid_argument("point." + k, "emulator " + data.name + " has no input " + k + " (the loop asks for " +
                                                  std::to_string(v) + "): build one that has it, or run on the DEM");
    }
    for (const auto& [k, v] : point.options) {
      auto f = data.fixed_options.find(k);
      const bool implied = (k == "rolling_model" && v == "epsd") || (k == "size_distribution" && v == "lognormal");
      if (!implied && (f == data.fixed_options.end() || f->second != v))
        return invalid_argument("point." + k, "emulator " + data.name + " was built without " + k + " = " + v);
    }
    SimOutcome o;
    for (const auto& oe : em_.observables()) {
      if (oe.experiment != point.experiment) continue;
      const auto p = oe.predict(at);
      if (p.extrapolated) {
        std::string where;
        for (const auto& [k, v] : at) where += (where.empty() ? "" : ", ") + k + " = " + std::to_string(v);
        warnings_.insert(std::string(experiment_name(point.experiment)) + " at " + where +
                         " lies outside the emulator's design: extrapolated");
      }
      ObservableEstimate est;
      est.mean = p.mean;
      est.std_error = std::sqrt(p.latent_var + p.sim_var / reps);
      est.replicates = static_cast<int>(reps);
      o[oe.observable] = est;
    }
    ++evaluations_;
    out.push_back(std::move(o));
  }
  return out;
}

nlohmann::json EmulatorSimulator::describe() const {
  const auto& d = em_.data();
  nlohmann::json errors = nlohmann::json::array();
  for (const auto& o : em_.observables())
    errors.push_back({{"experiment", std::string(experiment_name(o.experiment))},
                      {"observable", o.observable},
                      {"points", o.points},
                      {"loo_rmse", o.loo_rmse},
                      {"loo_rmse_in_sim_sd", o.loo_rmse_in_sim_sd},
                      {"loo_z_rms", o.loo_z_rms}});
  return {{"simulator", "emulator of the DEM (reduced model: a Gaussian process over a fixed design of DEM runs)"},
          {"emulator", d.name},
          {"preset", d.preset},
          {"physics_version", d.physics_version},
          {"points", d.points},
          {"seeds", d.seeds},
          {"evaluations", evaluations_},
          {"error_table", errors}};
}

std::vector<std::string> EmulatorSimulator::warnings() const { return {warnings_.begin(), warnings_.end()}; }

}  // namespace dem::loop
