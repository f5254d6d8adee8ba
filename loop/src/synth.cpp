#include "dem/loop/synth.hpp"

#include <algorithm>
#include <cmath>
#include <random>

namespace dem::loop {

namespace {

// Interpolates linearly in x (log-linear when `log_y`), constant outside the points.
double interp(const std::vector<double>& x, const std::vector<double>& y, double at, bool log_y) {
  if (y.size() == 1 || x.empty()) return y.front();
  if (at <= x.front()) return y.front();
  if (at >= x.back()) return y.back();
  size_t j = 0;
  while (j + 2 < x.size() && at > x[j + 1]) ++j;
  const double f = (at - x[j]) / (x[j + 1] - x[j]);
  if (log_y) return std::exp(std::log(y[j]) + f * (std::log(y[j + 1]) - std::log(y[j])));
  return y[j] + f * (y[j + 1] - y[j]);
}

// Default measurement noise: a careful lab's repeatability (see docs/measurements.md).
std::pair<double, double> default_noise(const std::string& obs) {
  if (obs == "repose_angle_deg") return {1.5, 0};
  if (obs == "porosity") return {0.01, 0};
  if (obs == "bulk_density_kg_m3") return {15, 0};
  if (obs == "alpha_short" || obs == "alpha_long") return {0.05, 0.04};
  if (obs == "feed_rate_g_s") return {0.02, 0.04};
  return {0, 0.05};
}

constexpr size_t kMaxLevels = 64;  // moisture levels of one dataset

// Moisture points of a map (the adhesion's, a term's): in [0, 100] % and strictly rising,
// as the interpolation between them needs.
Status check_moisture_points(const std::vector<double>& m, const std::string& field) {
  for (size_t i = 0; i < m.size(); ++i) {
    if (!(m[i] >= 0 && m[i] <= 100)) return invalid_argument(field, "moisture must lie in [0, 100] %");
    if (i > 0 && !(m[i] > m[i - 1])) return invalid_argument(field, "moisture points must rise strictly");
  }
  return Status::Ok();
}

}  // namespace

Status check_synth_spec(const SynthSpec& spec) {
  if (spec.moisture_pct.empty() || spec.moisture_pct.size() > kMaxLevels)
    return invalid_argument("moisture_pct", "1.." + std::to_string(kMaxLevels) + " moisture levels");
  for (size_t i = 0; i < spec.moisture_pct.size(); ++i) {
    const double m = spec.moisture_pct[i];
    if (!(m >= 0 && m <= 100)) return invalid_argument("moisture_pct", "moisture must lie in [0, 100] %");
    if (std::count(spec.moisture_pct.begin(), spec.moisture_pct.end(), m) > 1)
      return invalid_argument("moisture_pct", "each level once (repeated measurements are replicates)");
  }
  if (spec.adhesion_n.empty() || (spec.adhesion_n.size() > 1 && spec.adhesion_n.size() != spec.adhesion_moisture_pct.size()))
    return invalid_argument("adhesion", "adhesion_n needs one value per adhesion_moisture_pct");
  if (spec.adhesion_n.size() > 1)
    if (auto st = check_moisture_points(spec.adhesion_moisture_pct, "adhesion_moisture_pct"); !st.ok()) return st;
  for (double a : spec.adhesion_n)
    if (!(a > 0 && std::isfinite(a))) return invalid_argument("adhesion_n", "adhesion must be positive (use 1e-9 for none)");
  for (size_t i = 0; i < spec.terms.size(); ++i) {
    const auto& t = spec.terms[i];
    const std::string field = "terms." + t.param;
    if (t.param.empty() || t.param == "adhesion_force" || t.param == "rps")
      return invalid_argument(field, "a term is a model Params field other than the adhesion (--adhesion) and rps");
    for (size_t j = 0; j < i; ++j)
      if (spec.terms[j].param == t.param) return invalid_argument(field, "given twice");
    if (t.values.empty() || (t.values.size() > 1 && t.values.size() != t.moisture_pct.size()))
      return invalid_argument(field, "needs one value, or one per moisture_pct");
    if (t.values.size() > 1)
      if (auto st = check_moisture_points(t.moisture_pct, field + ".moisture_pct"); !st.ok()) return st;
    for (double v : t.values)
      if (!std::isfinite(v)) return invalid_argument(field, "values must be finite numbers");
  }
  for (const auto& o : spec.observables) {
    const auto* info = find_observable(o);
    if (!info || info->experiment == Experiment::kNone) return invalid_argument("observables", "cannot synthesise " + o);
  }
  for (const auto& d : spec.distortions) {
    const std::string field = "distortions." + d.observable;
    if (std::find(spec.observables.begin(), spec.observables.end(), d.observable) == spec.observables.end())
      return invalid_argument(field, "distorts an observable the dataset does not hold");
    // Bounds that keep a distorted value a measurement (a positive scale, a bump that
    // neither flips the sign nor multiplies by more than 10).
    const double v = d.value;
    const bool ok = d.kind == "scale"           ? v > 0 && v <= 10
                    : d.kind == "offset"        ? std::isfinite(v)
                    : d.kind == "speed_power"   ? v >= 0 && v <= 3
                    : d.kind == "moisture_bump" ? v > -1 && v <= 9
                                                : false;
    if (!ok)
      return invalid_argument(field, "kind '" + d.kind + "' with value " + std::to_string(v) +
                                         ": scale in (0, 10], offset finite, speed_power in [0, 3], "
                                         "moisture_bump in (-1, 9]");
  }
  if (!std::isnan(spec.adhesion_exponent)) {  // asked for (an infinity is refused below)
    if (!(spec.adhesion_exponent >= 0 && spec.adhesion_exponent <= 4))
      return invalid_argument("adhesion_exponent", "the coarse-graining exponent lies in [0, 4] (area 2, volume 3)");
    if (!(spec.adhesion_noise > 0 && spec.adhesion_noise <= 2))
      return invalid_argument("adhesion_noise", "a relative noise in (0, 2]");
    if (!std::isfinite(spec.adhesion_log10_factor) || !(spec.log10_coarse_grain_ratio > 0))
      return invalid_argument("adhesion_exponent", "measured adhesion rows need the model's coarse-graining (its "
                                                   "d_model / d_real and adhesion scaling), which this simulator "
                                                   "does not give");
  }
  if (spec.replicates < 1 || spec.replicates > 64) return invalid_argument("replicates", "1..64");
  if (!(spec.noise_scale >= 0 && spec.noise_scale <= 100)) return invalid_argument("noise_scale", "0..100");
  for (double n : spec.rps)
    if (!(n > 0 && n <= 10)) return invalid_argument("rps", "speeds in (0, 10] rev/s");
  return Status::Ok();
}

Result<SynthResult> synthesize(const SynthSpec& spec, Simulator& sim) {
  if (auto st = check_synth_spec(spec); !st.ok()) return st.error();
  std::vector<std::uint64_t> seeds;
  for (int r = 0; r < spec.replicates; ++r) seeds.push_back(spec.seed * 1000 + r + 1);

  const double m_lo = *std::min_element(spec.moisture_pct.begin(), spec.moisture_pct.end());
  const double m_hi = *std::max_element(spec.moisture_pct.begin(), spec.moisture_pct.end());
  std::mt19937_64 rng(spec.seed);
  std::normal_distribution<double> z(0, 1);
  SynthResult out;
  out.dataset.name = "synth";
  nlohmann::json levels = nlohmann::json::array();

  // One request for every level, so a server runs the whole design at once instead of
  // waiting out one level before it sees the next; rows and noise draws keep level order.
  struct Want {
    double moisture_pct;
    std::string obs;
    Experiment e;
    double rps;
    size_t point;  // index into req.points
  };
  std::vector<Want> wants;
  SimRequest req;
  req.seeds = seeds;
  req.stage = "synth";
  std::vector<std::string> keys;
  for (double m : spec.moisture_pct) {
    ParamMap p = spec.fixed;
    p["adhesion_force"] = interp(spec.adhesion_moisture_pct, spec.adhesion_n, m, true);
    for (const auto& t : spec.terms) p[t.param] = interp(t.moisture_pct, t.values, m, false);
    levels.push_back({{"moisture_pct", m}, {"params", p}});
    auto want = [&](const std::string& obs, Experiment e, double rps) {
      SimPoint pt;
      pt.experiment = e;
      pt.params = p;
      pt.options = spec.options;
      if (e != Experiment::kRepose) pt.params["rps"] = rps;
      const std::string k = pt.key();
      size_t idx = std::find(keys.begin(), keys.end(), k) - keys.begin();
      if (idx == keys.size()) {
        keys.push_back(k);
        req.points.push_back(pt);
      }
      wants.push_back({m, obs, e, rps, idx});
    };
    for (const auto& o : spec.observables) {
      if (o == "feed_rate_g_s") {
        for (double n : spec.rps) want(o, Experiment::kShortFeeder, n);
      } else {
        want(o, find_observable(o)->experiment, spec.reference_rps);
      }
    }
  }
  auto res = sim.evaluate(req);
  if (!res.ok()) return res.error();
  for (const auto& w : wants) {
    const double m = w.moisture_pct;
    const auto& oc = (*res)[w.point];
    if (!oc.count(w.obs)) {
      // Every run of the point failed or was refused: the simulator's warning says why.
      const auto warned = sim.warnings();
      return Error{Error::Code::kInternal, w.obs,
                   "the simulator did not give it at " + std::to_string(m) + " %" +
                       (warned.empty() ? std::string() : " (" + warned.front() + ")")};
    }
    double v = oc.at(w.obs).mean;
    const double simulated = v;
    for (const auto& d : spec.distortions) {
      if (d.observable != w.obs) continue;
      if (d.kind == "scale")
        v *= d.value;
      else if (d.kind == "offset")
        v += d.value;
      else if (d.kind == "speed_power")
        v *= std::pow(w.rps / spec.reference_rps, d.value - 1);  // X ~ N becomes X ~ N^f
      else if (d.kind == "moisture_bump") {
        const double mid = 0.5 * (m_lo + m_hi), w6 = std::max(1e-9, (m_hi - m_lo) / 6);
        v *= 1 + d.value * std::exp(-std::pow((m - mid) / w6, 2));
      } else
        return invalid_argument("distortions", "unknown kind '" + d.kind + "'");
    }
    auto nz = default_noise(w.obs);
    if (auto it = spec.noise.find(w.obs); it != spec.noise.end()) nz = it->second;
    const double sd = std::max(nz.first, nz.second * std::abs(v)) * spec.noise_scale;
    // The row's uncertainty is all the noise it carries: the measurement's and that of
    // the mean over its own runs (scaled with a distortion), so a dataset made without
    // hidden terms is consistent with its base model.
    const double se_raw = oc.at(w.obs).std_error;
    const double se = std::isfinite(se_raw) ? se_raw * (simulated != 0 ? std::abs(v / simulated) : 1.0) : 0.0;
    const double u = std::sqrt(sd * sd + se * se);
    Measurement row;
    row.moisture_pct = m;
    row.observable = w.obs;
    row.value = v + sd * z(rng);
    const auto* info = find_observable(w.obs);
    row.value = std::clamp(row.value, info->min_value, info->max_value);
    row.uncertainty = u > 0 ? u : 1e-9;
    if (w.obs == "feed_rate_g_s") {
      row.feeder = "short";
      row.rps = w.rps;
    }
    row.source = "synth";
    out.dataset.rows.push_back(row);
  }
  // The grains' adhesion, after every other row so that those rows' draws do not depend on it.
  if (std::isfinite(spec.adhesion_exponent)) {
    const double to_grains =
        std::pow(10.0, spec.adhesion_log10_factor - spec.adhesion_exponent * spec.log10_coarse_grain_ratio);
    for (double m : spec.moisture_pct) {
      Measurement row;
      row.moisture_pct = m;
      row.observable = "adhesion_force_n";
      const double grains = interp(spec.adhesion_moisture_pct, spec.adhesion_n, m, true) * to_grains;
      row.value = std::clamp(grains * std::exp(spec.adhesion_noise * z(rng)), 1e-12, 1.0);
      row.uncertainty = spec.adhesion_noise * row.value;
      row.source = "synth";
      out.dataset.rows.push_back(row);
    }
  }
  out.truth = {{"spec", synth_spec_to_json(spec)}, {"levels", levels}, {"simulator", sim.describe()},
               {"note", "the terms and distortions here are NOT declared in the dataset file"}};
  if (std::isfinite(spec.adhesion_exponent))
    out.truth["adhesion_link"] = {{"log10_factor", spec.adhesion_log10_factor},
                                  {"log10_coarse_grain_ratio", spec.log10_coarse_grain_ratio}};
  return out;
}

nlohmann::json synth_spec_to_json(const SynthSpec& s) {
  nlohmann::json terms = nlohmann::json::array(), dist = nlohmann::json::array(), noise = nlohmann::json::object();
  for (const auto& t : s.terms) terms.push_back({{"param", t.param}, {"moisture_pct", t.moisture_pct}, {"values", t.values}});
  for (const auto& d : s.distortions) dist.push_back({{"observable", d.observable}, {"kind", d.kind}, {"value", d.value}});
  for (const auto& [k, v] : s.noise) noise[k] = {{"abs", v.first}, {"rel", v.second}};
  nlohmann::json j = {{"moisture_pct", s.moisture_pct}, {"adhesion_moisture_pct", s.adhesion_moisture_pct},
          {"adhesion_n", s.adhesion_n},     {"terms", terms},
          {"options", s.options},           {"fixed", s.fixed},
          {"observables", s.observables},   {"rps", s.rps},
          {"reference_rps", s.reference_rps}, {"distortions", dist},
          {"noise", noise},                 {"noise_scale", s.noise_scale},
          {"replicates", s.replicates},     {"seed", s.seed}};
  if (std::isfinite(s.adhesion_exponent)) j["adhesion_exponent"] = s.adhesion_exponent, j["adhesion_noise"] = s.adhesion_noise;
  return j;
}

Result<SynthSpec> synth_spec_from_json(const nlohmann::json& j) {
  SynthSpec s;
  try {
    if (j.contains("moisture_pct")) s.moisture_pct = j["moisture_pct"].get<std::vector<double>>();
    if (j.contains("adhesion_moisture_pct")) s.adhesion_moisture_pct = j["adhesion_moisture_pct"].get<std::vector<double>>();
    if (j.contains("adhesion_n")) s.adhesion_n = j["adhesion_n"].get<std::vector<double>>();
    if (j.contains("terms"))
      for (const auto& t : j["terms"])
        s.terms.push_back({t.at("param").get<std::string>(), t.value("moisture_pct", std::vector<double>{}),
                           t.at("values").get<std::vector<double>>()});
    if (j.contains("options")) s.options = j["options"].get<OptionMap>();
    if (j.contains("fixed")) s.fixed = j["fixed"].get<ParamMap>();
    if (j.contains("observables")) s.observables = j["observables"].get<std::vector<std::string>>();
    if (j.contains("rps")) s.rps = j["rps"].get<std::vector<double>>();
    s.reference_rps = j.value("reference_rps", s.reference_rps);
    if (j.contains("distortions"))
      for (const auto& d : j["distortions"])
        s.distortions.push_back({d.at("observable").get<std::string>(), d.at("kind").get<std::string>(), d.at("value").get<double>()});
    if (j.contains("noise"))
      for (auto it = j["noise"].begin(); it != j["noise"].end(); ++it)
        s.noise[it.key()] = {it.value().value("abs", 0.0), it.value().value("rel", 0.0)};
    s.noise_scale = j.value("noise_scale", s.noise_scale);
    s.replicates = j.value("replicates", s.replicates);
    s.seed = j.value("seed", s.seed);
    if (j.contains("adhesion_exponent")) s.adhesion_exponent = j["adhesion_exponent"].get<double>();
    s.adhesion_noise = j.value("adhesion_noise", s.adhesion_noise);
  } catch (const std::exception& e) {
    return invalid_argument("synth spec", e.what());
  }
  return s;
}

}  // namespace dem::loop
