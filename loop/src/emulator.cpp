#include "dem/loop/emulator.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <random>
#include <cmath>
#include <set>
#include <tuple>

namespace dem::loop {
namespace {

constexpr int kAddedPointBase = 1 << 24;  // the fit's index of the first added point (past any design's)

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

// The maximum-likelihood log-linear variance model: each sample variance s2 of nu
// degrees of freedom is sigma^2 chi^2_nu / nu, a gamma of shape nu / 2 (McCullagh &
// Nelder 1989, ch. 8, the gamma GLM with log link), fitted by Fisher scoring from the
// bias-corrected least squares on log s2. Unlike that least squares, one pair of
// near-identical replicates cannot drag the fit down by orders of magnitude.
Eigen::VectorXd fit_log_variance(const Eigen::MatrixXd& h, const Eigen::VectorXd& s2, const Eigen::VectorXd& nu) {
  const int m = static_cast<int>(h.rows());
  Eigen::VectorXd t(m);
  for (int k = 0; k < m; ++k)
    t(k) = std::log(std::max(s2(k), 1e-300)) - log_chi2_bias(static_cast<int>(nu(k)));
  Eigen::VectorXd beta = h.colPivHouseholderQr().solve(t);
  auto loglik = [&](const Eigen::VectorXd& b) {
    const Eigen::VectorXd eta = h * b;
    double l = 0;
    for (int k = 0; k < m; ++k) l -= 0.5 * nu(k) * (eta(k) + s2(k) * std::exp(-eta(k)));
    return l;
  };
  const Eigen::MatrixXd w_h = (0.5 * nu).asDiagonal() * h;
  const Eigen::MatrixXd info = h.transpose() * w_h;  // expected information, fixed for this link
  double l = loglik(beta);
  for (int it = 0; it < 100; ++it) {
    const Eigen::VectorXd eta = h * beta;
    Eigen::VectorXd r(m);
    for (int k = 0; k < m; ++k) r(k) = s2(k) * std::exp(-eta(k)) - 1;
    const Eigen::VectorXd step = info.ldlt().solve(w_h.transpose() * r);
    double f = 1;  // halved until the likelihood rises
    Eigen::VectorXd next = beta + step;
    double l_next = loglik(next);
    while (!(l_next >= l) && f > 1e-6) {
      f *= 0.5;
      next = beta + f * step;
      l_next = loglik(next);
    }
    if (!(l_next >= l)) break;
    const bool done = (next - beta).lpNorm<Eigen::Infinity>() < 1e-10;
    beta = next;
    l = l_next;
    if (done) break;
  }
  return beta;
}

double median(std::vector<double> v) {
  if (v.empty()) return kNan;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

double NoiseModel::sd_at(const Eigen::VectorXd& u) const {
  double l = coef.size() > 0 ? coef(0) : 0.0;
  for (int k = 1; k < coef.size() && k - 1 < u.size(); ++k) l += coef(k) * u(k - 1);
  return std::exp(0.5 * l);
}

Eigen::VectorXd ObservableEmulator::unit(const ParamMap& params) const {
  Eigen::VectorXd u(static_cast<int>(inputs.size()));
  for (size_t k = 0; k < inputs.size(); ++k) {
    auto it = params.find(inputs[k].param);
    u(static_cast<int>(k)) = it == params.end() ? 0.0 : inputs[k].to_unit(it->second);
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
  if (prior) p.mean += prior->predict(params).mean;
  const double sd = noise.sd_at(u.cwiseMax(0.0).cwiseMin(1.0));
  p.sim_var = sd * sd;
  return p;
}

Eigen::MatrixXd ObservableEmulator::latent_covariance(const std::vector<ParamMap>& at) const {
  Eigen::MatrixXd xs(static_cast<int>(at.size()), static_cast<int>(inputs.size()));
  for (size_t i = 0; i < at.size(); ++i) xs.row(static_cast<int>(i)) = unit(at[i]).transpose();
  return gp.covariance(xs);
}

const ObservableEmulator* Emulator::find(Experiment e, const std::string& observable) const {
  for (const auto& o : obs_)
    if (o.experiment == e && o.observable == observable) return &o;
  return nullptr;
}

Result<Emulator> Emulator::fit(const EmulatorData& data, const Emulator* prior) {
  if (auto o = check_emulator(data); !o.ok()) return o.error();
  Emulator em;
  em.data_ = data;
  for (Experiment e : data.experiments) {
    const auto inputs = data.inputs_of(e);
    const int d = static_cast<int>(inputs.size());
    // Per point and observable: the succeeded replicates.
    std::map<std::string, std::map<int, std::vector<double>>> values;
    std::map<int, ParamMap> where;  // point -> its inputs (base-line points are negative)
    // Added runs are grouped by their inputs (the same inputs: replicates of one point),
    // numbered past every design index.
    std::map<ParamMap, int> added_point;
    for (const auto& r : data.runs) {
      if (r.experiment != e || r.state != "succeeded") continue;
      int point = r.point;
      if (point == 0) {
        auto [it, fresh] = added_point.try_emplace(r.params, kAddedPointBase + static_cast<int>(added_point.size()));
        point = it->second;
      }
      where[point] = r.params;
      for (const auto& [name, v] : r.observables)
        if (std::isfinite(v)) values[name][point].push_back(v);
    }
    for (const auto& [name, by_point] : values) {
      ObservableEmulator oe;
      oe.experiment = e;
      oe.observable = name;
      oe.inputs = inputs;
      if (prior != nullptr)
        if (const ObservableEmulator* before = prior->find(e, name)) oe.prior = std::make_shared<ObservableEmulator>(*before);
      const int n = static_cast<int>(by_point.size());
      const std::string which = std::string(experiment_name(e)) + " " + name + ": ";
      if (n < d + 2) {
        em.not_fitted_.push_back(which + std::to_string(n) + " points with a run, " + std::to_string(d + 2) +
                                 " needed over " + std::to_string(d) + " inputs");
        continue;
      }
      Eigen::MatrixXd x(n, d);
      Eigen::VectorXd y(n), reps(n);
      std::vector<Eigen::VectorXd> rep_u;
      std::vector<double> rep_logvar;
      std::vector<int> rep_nu;
      std::vector<int> point_of;
      int i = 0;
      for (const auto& [point, vals] : by_point) {
        point_of.push_back(point);
        x.row(i) = oe.unit(where[point]).transpose();
        double mean = 0;
        for (double v : vals) mean += v;
        mean /= static_cast<double>(vals.size());
        y(i) = mean;
        if (oe.prior) y(i) -= oe.prior->predict(where[point]).mean;  // the new physics' difference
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
      // Noise model: log variance linear in the inputs where there are 3 replicated points
      // per coefficient, else in the adhesion alone (the noise that varies most: a
      // cohesive heap scatters ten times a free-flowing one), else a constant.
      const int m = static_cast<int>(rep_u.size());
      if (m == 0) {  // the noise is unknown, and with it the error table
        em.not_fitted_.push_back(which + "no point has two runs yet (the noise is unknown)");
        continue;
      }
      std::vector<int> slope_of;  // the inputs whose slope is fitted
      if (m >= 3 * (d + 1)) {
        for (int k = 0; k < d; ++k) slope_of.push_back(k);
      } else if (m >= 6 && inputs.front().param == "adhesion_force") {
        slope_of.push_back(0);
      }
      const int q = 1 + static_cast<int>(slope_of.size());
      Eigen::MatrixXd h(m, q);
      Eigen::VectorXd s2(m), nu(m);
      for (int k = 0; k < m; ++k) {
        h(k, 0) = 1;
        for (int j = 1; j < q; ++j) h(k, j) = rep_u[static_cast<size_t>(k)](slope_of[static_cast<size_t>(j - 1)]);
        s2(k) = std::exp(rep_logvar[static_cast<size_t>(k)]);
        nu(k) = rep_nu[static_cast<size_t>(k)];
      }
      const Eigen::VectorXd beta = fit_log_variance(h, s2, nu);
      oe.noise.coef = Eigen::VectorXd::Zero(d + 1);
      oe.noise.coef(0) = beta(0);
      for (int j = 1; j < q; ++j) oe.noise.coef(1 + slope_of[static_cast<size_t>(j - 1)]) = beta(j);
      oe.noise.points = m;
      Eigen::VectorXd noise_var(n);
      std::vector<double> sds;
      for (int k = 0; k < n; ++k) {
        const double sd = oe.noise.sd_at(x.row(k).transpose());
        sds.push_back(sd);
        noise_var(k) = sd * sd / reps(k);
      }
      oe.sim_sd_median = median(sds);
      if (!oe.gp.fit(x, y, noise_var)) {
        em.not_fitted_.push_back(which + "the Gaussian-process fit failed (values too large or degenerate)");
        continue;
      }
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
      double line_se = 0, line_se_sim = 0, line_z2 = 0, line_sum = 0;
      for (int k = 0; k < n; ++k) {
        if (point_of[static_cast<size_t>(k)] > 0) continue;
        const double r = y(k) - loo_mean(k);
        line_se += r * r;
        line_se_sim += (r / sds[static_cast<size_t>(k)]) * (r / sds[static_cast<size_t>(k)]);
        line_z2 += r * r / loo_var(k);
        line_sum += r;
        ++oe.line_points;
      }
      if (oe.line_points > 0) {
        oe.line_loo_rmse = std::sqrt(line_se / oe.line_points);
        oe.line_loo_rmse_in_sim_sd = std::sqrt(line_se_sim / oe.line_points);
        oe.line_loo_z_rms = std::sqrt(line_z2 / oe.line_points);
        oe.line_loo_bias = line_sum / oe.line_points;
      }
      em.obs_.push_back(std::move(oe));
    }
  }
  return em;
}

EmulatorSimulator::EmulatorSimulator(Emulator emulator) : em_(std::move(emulator)) {}

std::string EmulatorSimulator::name() const { return "emulator " + em_.data().name; }

namespace {
// FNV-1a: a stable 64-bit hash, so a point's draws do not depend on the standard library.
std::uint64_t stable_hash(const std::string& s, std::uint64_t h = 1469598103934665603ULL) {
  for (unsigned char ch : s) h = (h ^ ch) * 1099511628211ULL;
  return h;
}
}  // namespace

Result<std::vector<SimOutcome>> EmulatorSimulator::evaluate(const SimRequest& request) {
  const auto& data = em_.data();
  const double reps = std::max<double>(1.0, static_cast<double>(request.seeds.size()));
  std::vector<ParamMap> ats;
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
    ats.push_back(std::move(at));
  }
  std::string seeds_text = request.stage;
  for (auto sd : request.seeds) {
    seeds_text += ',';
    seeds_text += std::to_string(sd);
  }
  std::vector<SimOutcome> out(request.points.size());
  for (const auto& oe : em_.observables()) {
    std::vector<size_t> idx;
    std::vector<ParamMap> at;
    for (size_t i = 0; i < request.points.size(); ++i)
      if (request.points[i].experiment == oe.experiment) idx.push_back(i), at.push_back(ats[i]);
    if (idx.empty()) continue;
    // One plausible DEM: a draw of the latent function jointly over the request's points
    // (the emulator's error at nearby points is one error), then each run's noise, keyed
    // by point and seed as a DEM run is (the same spec and seed: the same number).
    const Eigen::MatrixXd c = oe.latent_covariance(at);
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(c);
    std::mt19937_64 rng(stable_hash(seeds_text + "|" + oe.observable));
    std::normal_distribution<double> z;
    Eigen::VectorXd e(static_cast<int>(idx.size()));
    for (int k = 0; k < e.size(); ++k) e(k) = z(rng);
    const Eigen::VectorXd d = ldlt.vectorD().cwiseMax(0.0).cwiseSqrt().cwiseProduct(e);
    const Eigen::VectorXd latent = ldlt.transpositionsP().transpose() * (ldlt.matrixL() * d);
    for (size_t k = 0; k < idx.size(); ++k) {
      const auto& point = request.points[idx[k]];
      const auto p = oe.predict(at[k]);
      if (p.extrapolated) {
        std::string where;
        for (const auto& [key, v] : at[k]) where += (where.empty() ? "" : ", ") + key + " = " + std::to_string(v);
        warnings_.insert(std::string(experiment_name(point.experiment)) + " at " + where +
                         " lies outside the emulator's design: extrapolated");
      }
      // The point as the emulator sees it (unset inputs at their base value), as a spec hash
      // sees the resolved spec.
      std::string key(experiment_name(point.experiment));
      for (const auto& [name, v] : at[k]) key += "|" + name + "=" + std::to_string(v);
      double noise = 0;
      for (auto sd : request.seeds) {
        std::mt19937_64 run_rng(stable_hash(key + "|" + oe.observable + "|" + std::to_string(sd)));
        std::normal_distribution<double> run_z;  // its own: a shared one caches the pair's second draw
        noise += std::sqrt(p.sim_var) * run_z(run_rng);
      }
      ObservableEstimate est;
      est.mean = p.mean + latent(static_cast<int>(k)) + noise / reps;
      est.std_error = std::sqrt(p.sim_var / reps);  // the mean's own noise, as a DEM mean's
      est.replicates = static_cast<int>(reps);
      out[idx[k]][oe.observable] = est;
    }
  }
  evaluations_ += static_cast<int>(request.points.size());
  return out;
}

nlohmann::json EmulatorSimulator::describe() const {
  const auto& d = em_.data();
  nlohmann::json errors = nlohmann::json::array();
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  for (const auto& o : em_.observables()) {
    errors.push_back({{"experiment", std::string(experiment_name(o.experiment))},
                      {"observable", o.observable},
                      {"points", o.points},
                      {"loo_rmse", o.loo_rmse},
                      {"loo_rmse_in_sim_sd", o.loo_rmse_in_sim_sd},
                      {"loo_z_rms", o.loo_z_rms}});
    if (o.line_points > 0)
      errors.back()["base_line"] = {{"points", o.line_points}, {"loo_rmse", num(o.line_loo_rmse)},
                                    {"loo_z_rms", num(o.line_loo_z_rms)}, {"bias", num(o.line_loo_bias)}};
  }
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
