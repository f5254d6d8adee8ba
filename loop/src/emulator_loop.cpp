#include "dem/loop/emulator_loop.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <tuple>

#include "dem/loop/significance.hpp"

namespace dem::loop {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kImplausible = 3.0;  // the history match's cut-off on max |z|
constexpr double kProfile95 = 3.84;  // chi-square(1) 95 % point: the profile interval
constexpr int kCoarse = 9;           // grid points before the golden-section refinement
constexpr int kGolden = 14;
constexpr int kLawRounds = 3;        // coordinate-descent rounds of a moisture law's two ends
constexpr int kLawGrid = 17;  // values of a law's profile per level (Catmull-Rom between them)
constexpr double kLog2Pi = 1.8378770664093453;  // log(2 pi), of a Gaussian density
// The chi-square p below which residuals are too large for the stated uncertainties: the base
// model is then not sufficient, and a term whose fit leaves them so is not named.
constexpr double kResidualLevel = 0.01;

// Whether a chi-square on dof degrees of freedom is consistent with the uncertainties (with no
// degree of freedom left there is nothing to test).
bool residual_consistent(double chi2, int dof) { return dof <= 0 || chi_square_sf(chi2, dof) >= kResidualLevel; }

// A term's size for the power calculation: what a lab would call a clear effect.
double power_size(const EmulatorInput& in) {
  if (in.param == "rolling_friction") return 0.2;
  if (in.param == "wall_adhesion_force") return std::log10(3.0);
  if (in.param == "friction_pp") return 0.55;
  if (in.param == "size_spread") return 0.1;
  return emulator_base_value(in.param) + 0.5 * (in.hi - emulator_base_value(in.param));
}

// The emulator's inputs for a model at one point: adhesion 10^log_f, the term (if any) at
// phi (wall adhesion: a log10 ratio to the particles'), everything else at its fixed or
// base value, the feeders at `rps`.
ParamMap model_inputs(const EmulatorData& data, const std::vector<EmulatorInput>& inputs, double log_f,
                      const std::string& term, double phi, double rps) {
  ParamMap at;
  const double f = std::pow(10.0, log_f);
  for (const auto& in : inputs) {
    if (in.param == "adhesion_force") at[in.param] = std::clamp(f, in.lo, in.hi);  // 10^log10(hi) may round past hi
    else if (in.param == "rps") at[in.param] = rps;
    else if (in.param == "wall_adhesion_force") {
      const double ratio = term == in.param ? phi : 0.0;
      at[in.param] = std::clamp(f * std::pow(10.0, ratio), in.lo, in.hi);
    } else if (in.param == term) at[in.param] = phi;
    else if (auto it = data.fixed_params.find(in.param); it != data.fixed_params.end()) at[in.param] = it->second;
    else at[in.param] = emulator_base_value(in.param);
  }
  return at;
}

// The families of observables the cross prediction fits one on and predicts another by.
enum class Family { kRepose, kFeeders, kAdhesion };

struct Row {
  int index = 0, level = 0;
  Family family = Family::kRepose;
  const ObservableEmulator* oe = nullptr;  // null for a measured adhesion row
  double rps = 0.8, y = 0, u = 0;           // an adhesion row: log10 of the force, and its sd
  double d2 = 0;                            // the stated model discrepancy's variance
};

// A model's joint score on all rows: the Gaussian negative log likelihood under the rows'
// joint covariance (the constant left out) and the residual's chi-square r' S^-1 r.
struct Joint {
  double nll = kNan, chi2 = kNan;
};

// How a measured grain adhesion reads in the emulator's adhesion input F: the model's force
// is F 10^log10_factor, the real grains' F_model (d_model / d_real)^-p, so in log10
// log_F + log10_factor - p log10_ratio. The model as built uses base_exponent, the p its
// own scaling implies.
struct AdhesionLink {
  double log10_factor = kNan, log10_ratio = kNan;
  bool known() const { return std::isfinite(log10_factor) && std::isfinite(log10_ratio) && log10_ratio > 0; }
  double base_exponent() const { return log10_factor / log10_ratio; }
};

struct Term {
  std::string param;  // "" = base
  double off = 0, lo = 0, hi = 0;
  // Its own moisture law: linear in moisture from phi at the lowest level to phi_hi at the
  // highest (monotone by construction), instead of one constant the levels share.
  bool law = false;
};

struct LawFit {
  double constant = 0, nll_constant = 0;  // the best constant, on the law's footing
  double lo = 0, hi = 0, nll_law = 0;     // the law's ends (lowest, highest level)
};

struct Fit {
  double nll = std::numeric_limits<double>::infinity();
  double phi = 0, phi_hi = kNan;  // phi_hi: the law's value at the highest level
  std::vector<double> log_f;
};

// Minimises f over [a, b]: a coarse grid, then golden section around its best point.
template <class F>
std::pair<double, double> minimise(F&& f, double a, double b) {
  double best_x = a, best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < kCoarse; ++i) {
    const double x = a + (b - a) * i / (kCoarse - 1);
    const double v = f(x);
    if (v < best) best = v, best_x = x;
  }
  const double step = (b - a) / (kCoarse - 1);
  double lo = std::max(a, best_x - step), hi = std::min(b, best_x + step);
  const double g = 0.5 * (std::sqrt(5.0) - 1);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo), f1 = f(x1), f2 = f(x2);
  for (int i = 0; i < kGolden; ++i) {
    if (f1 < f2) {
      hi = x2, x2 = x1, f2 = f1, x1 = hi - g * (hi - lo), f1 = f(x1);
    } else {
      lo = x1, x1 = x2, f1 = f2, x2 = lo + g * (hi - lo), f2 = f(x2);
    }
  }
  if (f1 < best) best = f1, best_x = x1;
  if (f2 < best) best = f2, best_x = x2;
  return {best_x, best};
}

class Problem {
 public:
  Problem(const EmulatorData& data, std::vector<Row> rows, const std::vector<double>& levels, double a_lo, double a_hi,
          AdhesionLink link)
      : data_(data), rows_(std::move(rows)), levels_(static_cast<int>(levels.size())), a_lo_(a_lo), a_hi_(a_hi),
        link_(link) {
    by_level_.resize(levels.size());
    for (size_t i = 0; i < rows_.size(); ++i) by_level_[static_cast<size_t>(rows_[i].level)].push_back(i);
    // Where each level sits between the lowest and the highest level that has rows.
    double m_lo = kNan, m_hi = kNan;
    for (size_t l = 0; l < levels.size(); ++l)
      if (!by_level_[l].empty()) {
        if (!std::isfinite(m_lo)) m_lo = levels[l];
        m_hi = levels[l];
      }
    frac_.assign(levels.size(), 0.0);
    for (size_t l = 0; l < levels.size(); ++l)
      if (m_hi > m_lo) frac_[l] = (levels[l] - m_lo) / (m_hi - m_lo);
  }

  const std::vector<Row>& rows() const { return rows_; }

  // The term's value at one level: the constant, or its moisture law there.
  double phi_at(int level, const Term& t, double phi, double phi_hi) const {
    return t.law ? phi + (phi_hi - phi) * frac_[static_cast<size_t>(level)] : phi;
  }
  double phi_at(int level, const Term& t, const Fit& f) const { return phi_at(level, t, f.phi, f.phi_hi); }

  ObservableEmulator::Prediction predict(const Row& r, double log_f, const Term& t, double phi) const {
    if (r.family == Family::kAdhesion) {  // exact: no emulator between the model's force and the grains'
      ObservableEmulator::Prediction p;
      const double exponent = t.param == kAdhesionExponentTerm ? phi : link_.base_exponent();
      p.mean = log_f + link_.log10_factor - exponent * link_.log10_ratio;
      p.latent_var = 0, p.sim_var = 0;
      return p;
    }
    return r.oe->predict(model_inputs(data_, r.oe->inputs, log_f, t.param, phi, r.rps));
  }

  // Negative log likelihood of one level's rows (in `mask`) at log10 adhesion log_f.
  double level_nll(int level, double log_f, const Term& t, double phi, const std::vector<double>& y,
                   const std::vector<char>* mask) const {  // phi: the term's value at this level
    double s = 0;
    for (size_t i : by_level_[static_cast<size_t>(level)]) {
      if (mask && !(*mask)[i]) continue;
      const auto p = predict(rows_[i], log_f, t, phi);
      const double var = rows_[i].u * rows_[i].u + rows_[i].d2 + p.latent_var;
      const double d = y[i] - p.mean;
      s += 0.5 * (d * d / var + std::log(var));
    }
    return s;
  }

  bool level_used(int level, const std::vector<char>* mask) const {
    for (size_t i : by_level_[static_cast<size_t>(level)])
      if (!mask || (*mask)[i]) return true;
    return false;
  }

  // Best adhesions for a fixed term value (a law: its values at the lowest and highest level).
  Fit fit_at(const Term& t, double phi, const std::vector<double>& y, const std::vector<char>* mask = nullptr,
             double phi_hi = kNan) const {
    Fit f;
    f.phi = phi;
    f.phi_hi = t.law ? phi_hi : kNan;
    f.nll = 0;
    f.log_f.assign(static_cast<size_t>(levels_), kNan);
    for (int l = 0; l < levels_; ++l) {
      if (!level_used(l, mask)) continue;
      const double at = phi_at(l, t, phi, phi_hi);
      auto [x, v] = minimise([&](double lf) { return level_nll(l, lf, t, at, y, mask); }, a_lo_, a_hi_);
      f.log_f[static_cast<size_t>(l)] = x;
      f.nll += v;
    }
    return f;
  }

  Fit fit(const Term& t, const std::vector<double>& y, const std::vector<char>* mask = nullptr) const {
    if (t.param.empty()) return fit_at(t, 0.0, y, mask);
    if (t.law) {
      const LawFit lf = fit_law(t, y, mask);
      return fit_at(t, lf.lo, y, mask, lf.hi);
    }
    Fit best;
    auto [x, v] = minimise(
        [&](double phi) {
          Fit f = fit_at(t, phi, y, mask);
          if (f.nll < best.nll) best = f;
          return f.nll;
        },
        t.lo, t.hi);
    (void)x;
    (void)v;
    return best;
  }

  // A moisture law against its constant, both on the same footing: per level, the best
  // negative log likelihood over adhesion at kLawGrid values of the term (a profile), so
  // any law is a sum over levels of interpolated profiles and its two ends are searched
  // at the cost of one constant fit.
  LawFit fit_law(const Term& t, const std::vector<double>& y, const std::vector<char>* mask = nullptr) const {
    std::vector<std::vector<double>> prof(static_cast<size_t>(levels_));
    for (int l = 0; l < levels_; ++l) {
      if (!level_used(l, mask)) continue;
      auto& g = prof[static_cast<size_t>(l)];
      for (int k = 0; k < kLawGrid; ++k) {
        const double phi = t.lo + (t.hi - t.lo) * k / (kLawGrid - 1);
        g.push_back(minimise([&](double lf) { return level_nll(l, lf, t, phi, y, mask); }, a_lo_, a_hi_).second);
      }
    }
    // Catmull-Rom through the profile's nodes, so the minima between nodes are not cut off.
    auto at = [&](const std::vector<double>& g, double phi) {
      const double u = std::clamp((phi - t.lo) / (t.hi - t.lo), 0.0, 1.0) * (kLawGrid - 1);
      const int k = std::min(kLawGrid - 2, static_cast<int>(u));
      const double x = u - k;
      const double p0 = g[static_cast<size_t>(std::max(0, k - 1))], p1 = g[static_cast<size_t>(k)];
      const double p2 = g[static_cast<size_t>(k + 1)], p3 = g[static_cast<size_t>(std::min(kLawGrid - 1, k + 2))];
      return p1 + 0.5 * x * (p2 - p0 + x * (2 * p0 - 5 * p1 + 4 * p2 - p3 + x * (3 * (p1 - p2) + p3 - p0)));
    };
    auto nll = [&](double lo, double hi) {
      double v = 0;
      for (int l = 0; l < levels_; ++l)
        if (!prof[static_cast<size_t>(l)].empty())
          v += at(prof[static_cast<size_t>(l)], lo + (hi - lo) * frac_[static_cast<size_t>(l)]);
      return v;
    };
    LawFit out;
    std::tie(out.constant, out.nll_constant) = minimise([&](double c) { return nll(c, c); }, t.lo, t.hi);
    double lo = out.constant, hi = out.constant, best = out.nll_constant;
    for (int i = 0; i < kLawGrid; ++i)
      for (int j = 0; j < kLawGrid; ++j) {
        const double x = t.lo + (t.hi - t.lo) * i / (kLawGrid - 1), z = t.lo + (t.hi - t.lo) * j / (kLawGrid - 1);
        if (const double v = nll(x, z); v < best) best = v, lo = x, hi = z;
      }
    for (int round = 0; round < kLawRounds; ++round) {
      std::tie(lo, best) = minimise([&](double x) { return nll(x, hi); }, t.lo, t.hi);
      std::tie(hi, best) = minimise([&](double x) { return nll(lo, x); }, t.lo, t.hi);
    }
    out.lo = lo, out.hi = hi;
    out.nll_law = std::min(best, out.nll_constant);
    return out;
  }

  std::vector<double> means(const Term& t, const Fit& f) const {
    std::vector<double> m(rows_.size());
    for (size_t i = 0; i < rows_.size(); ++i)
      m[i] = predict(rows_[i], f.log_f[static_cast<size_t>(rows_[i].level)], t, phi_at(rows_[i].level, t, f)).mean;
    return m;
  }
  std::vector<double> sds(const Term& t, const Fit& f) const {
    std::vector<double> s(rows_.size());
    for (size_t i = 0; i < rows_.size(); ++i) {
      const auto p = predict(rows_[i], f.log_f[static_cast<size_t>(rows_[i].level)], t, phi_at(rows_[i].level, t, f));
      s[i] = std::sqrt(rows_[i].u * rows_[i].u + rows_[i].d2 + p.latent_var);
    }
    return s;
  }

  // The rows' joint covariance under a model at its fit: each row's u^2 and the stated
  // discrepancy on the diagonal, and between the rows one Gaussian process predicts (one
  // experiment and observable) the emulator's latent covariance: nearby points share one
  // error, which a diagonal would count as independent evidence.
  Eigen::MatrixXd covariance(const Term& t, const Fit& f) const {
    const int n = static_cast<int>(rows_.size());
    Eigen::MatrixXd s = Eigen::MatrixXd::Zero(n, n);
    std::map<const ObservableEmulator*, std::vector<int>> by_emulator;
    for (int i = 0; i < n; ++i) {
      const Row& r = rows_[static_cast<size_t>(i)];
      s(i, i) = r.u * r.u + r.d2;
      if (r.oe && std::isfinite(f.log_f[static_cast<size_t>(r.level)])) by_emulator[r.oe].push_back(i);
    }
    for (const auto& [oe, idx] : by_emulator) {
      std::vector<ParamMap> at;
      for (int i : idx) {
        const Row& r = rows_[static_cast<size_t>(i)];
        at.push_back(model_inputs(data_, oe->inputs, f.log_f[static_cast<size_t>(r.level)], t.param,
                                  phi_at(r.level, t, f), r.rps));
      }
      const Eigen::MatrixXd c = oe->latent_covariance(at);
      for (size_t a = 0; a < idx.size(); ++a)
        for (size_t b = 0; b < idx.size(); ++b) s(idx[a], idx[b]) += c(static_cast<int>(a), static_cast<int>(b));
    }
    return s;
  }

  // The model's score on every row under their joint covariance, and the covariance's
  // Cholesky factor (what a dataset drawn from this model is made with).
  Joint joint(const Term& t, const Fit& f, const std::vector<double>& y, Eigen::MatrixXd* factor = nullptr) const {
    const auto mu = means(t, f);
    Eigen::LLT<Eigen::MatrixXd> llt(covariance(t, f));
    Joint j;
    if (llt.info() != Eigen::Success) return j;
    Eigen::VectorXd r(static_cast<int>(rows_.size()));
    for (size_t i = 0; i < rows_.size(); ++i) r(static_cast<int>(i)) = y[i] - mu[i];
    llt.matrixL().solveInPlace(r);
    j.chi2 = r.squaredNorm();
    j.nll = 0.5 * (j.chi2 + 2 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum());
    if (factor) *factor = llt.matrixL();
    return j;
  }

 private:
  const EmulatorData& data_;
  std::vector<Row> rows_;
  std::vector<std::vector<size_t>> by_level_;
  int levels_;
  double a_lo_, a_hi_;
  AdhesionLink link_;
  std::vector<double> frac_;  // per level: 0 at the lowest level with rows, 1 at the highest
};

std::string fmt(double v, int digits = 4) {
  if (!std::isfinite(v)) return "-";
  std::ostringstream s;
  s.precision(digits);
  s << v;
  return s.str();
}

}  // namespace

Result<EmulatorLoopReport> run_emulator_loop(const Dataset& ds, const Emulator& em, const EmulatorLoopOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  if (o.bootstrap < 19 || o.bootstrap > 100000) return invalid_argument("bootstrap", "must be 19..100000");
  if (o.bootstrap_refine < 0 || o.bootstrap_refine > 100000)
    return invalid_argument("bootstrap_refine", "must be 0..100000");
  if (o.power_datasets < 0 || o.power_datasets > 100000) return invalid_argument("power_datasets", "must be 0..100000");
  if (!(o.significance > 0 && o.significance < 0.5)) return invalid_argument("significance", "must lie in (0, 0.5)");
  const auto& data = em.data();
  EmulatorLoopReport rep;
  rep.dataset = ds.name;
  rep.emulator = data.name;

  const EmulatorInput* adhesion = nullptr;
  for (const auto& in : data.inputs)
    if (in.param == "adhesion_force") adhesion = &in;
  if (!adhesion) return invalid_argument("emulator", "the emulator has no adhesion_force input");

  const AdhesionLink link{o.adhesion_log10_factor, o.log10_coarse_grain_ratio};

  // Rows the emulator predicts.
  const auto levels = ds.moisture_levels();
  std::vector<Row> rows;
  std::vector<RowPrediction> row_info;
  const auto density = data.fixed_params.find("density");
  const auto repeated =
      repeated_rows(ds, density != data.fixed_params.end() ? density->second : kSeedParticleDensity);
  for (size_t i = 0; i < ds.rows.size(); ++i) {
    const auto& m = ds.rows[i];
    const auto again = std::find_if(repeated.begin(), repeated.end(),
                                    [&](const RepeatedRow& r) { return r.index == static_cast<int>(i); });
    if (again != repeated.end()) {
      rep.not_predicted.push_back(again->why);
      continue;
    }
    const Experiment e = experiment_of(m);
    const std::string& name = m.observable;
    // The row as the fit sees it (y, u: an adhesion row's in log10), and as the report shows it.
    auto keep = [&](Family family, const ObservableEmulator* oe, double y, double u, double shown_u) {
      Row r;
      r.index = static_cast<int>(i);
      r.level = static_cast<int>(std::lower_bound(levels.begin(), levels.end(), m.moisture_pct) - levels.begin());
      r.family = family;
      r.oe = oe;
      r.rps = std::isfinite(m.rps) ? m.rps : 0.8;
      r.y = y, r.u = u;
      if (auto d = o.discrepancy_sd.find(m.observable); d != o.discrepancy_sd.end()) r.d2 = d->second * d->second;
      rows.push_back(r);
      RowPrediction rp;
      rp.row = m.row;
      rp.moisture_pct = m.moisture_pct;
      rp.observable = m.observable;
      rp.measured = m.value;
      rp.uncertainty = shown_u;
      row_info.push_back(rp);
    };
    if (name == "adhesion_force_n") {
      if (!link.known()) {
        rep.not_predicted.push_back("row " + std::to_string(m.row) + ": adhesion_force_n at " + fmt(m.moisture_pct) +
                                    " % (the model's coarse-graining, d_model / d_real and its adhesion scaling, was "
                                    "not given to the loop)");
        continue;
      }
      // The dataset refuses a force <= 0; a relative uncertainty is an sd of log10.
      const double u = m.uncertainty > 0 ? m.uncertainty : find_observable(name)->default_rel_uncertainty * m.value;
      keep(Family::kAdhesion, nullptr, std::log10(m.value), u / (m.value * std::log(10.0)), u);
      continue;
    }
    const ObservableEmulator* oe = e == Experiment::kNone ? nullptr : em.find(e, name);
    if (!oe) {
      rep.not_predicted.push_back("row " + std::to_string(m.row) + ": " + m.observable + " at " + fmt(m.moisture_pct) +
                                  " % (" + (e == Experiment::kNone ? "no experiment of the model measures it"
                                                                   : "the emulator has no " + name + " for " +
                                                                         std::string(experiment_name(e))) + ")");
      continue;
    }
    const double u = m.uncertainty > 0 ? m.uncertainty : std::max(1e-9, 0.05 * std::abs(m.value));
    keep(e == Experiment::kRepose ? Family::kRepose : Family::kFeeders, oe, m.value, u, u);
  }
  if (rows.empty()) return invalid_argument("dataset", "the emulator predicts none of the dataset's rows");

  // Candidates.
  std::vector<Term> terms;
  std::vector<const EmulatorInput*> term_inputs;
  for (const auto& in : data.inputs) {
    if (in.param == "adhesion_force" || in.param == "rps") continue;
    if (!o.candidates.empty() && std::find(o.candidates.begin(), o.candidates.end(), in.param) == o.candidates.end())
      continue;
    Term t;
    t.param = in.param;
    t.off = emulator_base_value(in.param);
    if (in.param == "wall_adhesion_force") {
      t.lo = -2, t.hi = 2;  // log10 of wall / particle adhesion
    } else {
      t.lo = in.lo, t.hi = in.hi;
    }
    terms.push_back(t);
    term_inputs.push_back(&in);
  }
  const int adhesion_rows = static_cast<int>(
      std::count_if(rows.begin(), rows.end(), [](const Row& r) { return r.family == Family::kAdhesion; }));
  const bool exponent_wanted = o.candidates.empty() || std::find(o.candidates.begin(), o.candidates.end(),
                                                                 kAdhesionExponentTerm) != o.candidates.end();
  if (exponent_wanted && adhesion_rows > 0) {
    // Its range holds area (2) and volume (3) scaling and the model's own.
    Term t;
    t.param = kAdhesionExponentTerm;
    t.off = link.base_exponent();
    t.lo = std::min(2.0, t.off), t.hi = std::max(3.0, t.off);
    terms.push_back(t);
    term_inputs.push_back(nullptr);
  } else if (!o.candidates.empty() && exponent_wanted) {
    return invalid_argument("candidates", std::string(kAdhesionExponentTerm) +
                                              " needs measured adhesion rows (adhesion_force_n) to be tested on");
  }
  for (const auto& c : o.candidates)
    if (std::none_of(terms.begin(), terms.end(), [&](const Term& t) { return t.param == c; }))
      return invalid_argument("candidates", "the emulator has no input \"" + c + "\" to try as a term");

  int used_levels = 0;
  {
    std::vector<char> seen(levels.size(), 0);
    for (const auto& r : rows) seen[static_cast<size_t>(r.level)] = 1;
    for (char s : seen) used_levels += s;
  }
  const int n = static_cast<int>(rows.size());
  rep.preflight.push_back(std::to_string(n) + " predicted rows over " + std::to_string(used_levels) +
                          " moisture levels: the base model fits " + std::to_string(used_levels) +
                          " adhesions, a term one more");
  if (n <= used_levels + 1) {
    rep.preflight.push_back("no term can be tested: a term needs more rows than the base model's parameters + 1 (" +
                            std::to_string(used_levels + 1) + ")");
    terms.clear();
  }
  // The coarse-graining law of adhesion, (d_model / d_ref)^p with p between area (2) and
  // volume (3), only rescales the adhesion at one model size: the free adhesion of each
  // level absorbs it, so it cannot be a candidate of an emulator of one preset.
  if (adhesion_rows > 0 && !terms.empty() && terms.back().param == kAdhesionExponentTerm)
    rep.preflight.push_back(
        "the adhesion scaling exponent (area 2 .. volume 3, the Bond number's law) is a candidate: " +
        std::to_string(adhesion_rows) + " measured adhesion rows tie the real grains' force to the model's (d_model / "
        "d_real = " + fmt(std::pow(10.0, link.log10_ratio)) + ", the model as built: exponent " +
        fmt(link.base_exponent(), 3) + "); at one model size it is one factor on every level's adhesion, so a "
        "calibration offset of the adhesion measurement would read as this exponent");
  else
    rep.preflight.push_back("the adhesion scaling exponent (area 2 .. volume 3, the Bond number's law) is not testable "
                            "here: at one model size (preset " + data.preset + ") it rescales the adhesion, which the "
                            "base model fits freely per level; it needs measured grain adhesion (adhesion_force_n "
                            "rows) or emulators at two sizes");
  {
    // Where the null model lives: scored by the emulator's base line, or said to be unscored.
    std::string line;
    for (const auto& oe : em.observables())
      if (oe.line_points > 0)
        line += (line.empty() ? "" : "; ") + oe.observable + " LOO z-RMS " + fmt(oe.line_loo_z_rms, 3) +
                ", mean residual " + fmt(oe.line_loo_bias, 3) + " over " + std::to_string(oe.line_points) + " points";
    rep.preflight.push_back(line.empty() ? "the emulator has no points on the base model's slice (no base line): "
                                           "there it extrapolates, so a term it adds needs --confirm on the DEM"
                                         : "the emulator on the base model's slice (its base line): " + line);
  }
  const bool law_testable = used_levels >= 3 && n > used_levels + 2;  // two values of a law, one more dof
  if (!terms.empty())
    rep.preflight.push_back(
      law_testable
          ? (o.moisture_laws ? "each candidate's own moisture law (linear in moisture, two values) is a candidate too, "
                               "in the same family"
                             : "moisture laws are not tried (switched off)")
          : "a term's own moisture law is not testable here: it needs 3 or more levels and more rows than "
            "the adhesions + 2");
  if (!o.discrepancy_sd.empty()) {
    std::string d;
    for (const auto& [k, v] : o.discrepancy_sd) d += (d.empty() ? "" : ", ") + k + " " + fmt(v, 3);
    rep.preflight.push_back("stated model discrepancy (sd, added to every row's variance): " + d);
  }
  for (const auto& [k, v] : o.discrepancy_sd)
    if (!(v >= 0 && std::isfinite(v)) || !find_observable(k))
      return invalid_argument("discrepancy_sd", "'" + k + "': a known observable and a finite sd >= 0");
  rep.preflight.push_back("smallest attainable p of the bootstrap test: 1/(B+1) = " + fmt(1.0 / (o.bootstrap + 1)) +
                          (1.0 / (o.bootstrap + 1) >= o.significance ? " >= the significance level: raise --bootstrap"
                                                                      : " (below the level " + fmt(o.significance) + ")"));

  Problem prob(data, rows, levels, std::log10(adhesion->lo), std::log10(adhesion->hi), link);
  std::vector<double> y(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) y[i] = rows[i].y;

  auto describe = [&](const Term& t, const Fit& f, const std::string& label) {
    EmulatorFit out;
    out.label = label;
    out.term = t.param;
    out.term_value = t.param.empty() ? kNan : f.phi;
    out.term_law = t.law;
    if (!t.param.empty())
      for (size_t l = 0; l < levels.size(); ++l) out.term_values.push_back(prob.phi_at(static_cast<int>(l), t, f));
    out.levels = levels;
    out.log10_adhesion = f.log_f;
    if (t.param == "wall_adhesion_force") {
      const auto wall = std::find_if(data.inputs.begin(), data.inputs.end(),
                                     [](const EmulatorInput& in) { return in.param == "wall_adhesion_force"; });
      for (size_t l = 0; l < levels.size() && wall != data.inputs.end(); ++l) {
        const double log_w = f.log_f[l] + prob.phi_at(static_cast<int>(l), t, f);
        if (std::isfinite(log_w) && (log_w < std::log10(wall->lo) - 1e-9 || log_w > std::log10(wall->hi) + 1e-9))
          out.clamped_levels.push_back(levels[l]);
      }
    }
    // A level whose adhesion sits at the emulator's bound: the data there ask for more (or
    // less) than the emulator covers, whatever the verdict.
    for (size_t l = 0; l < levels.size(); ++l) {
      const double a = f.log_f[l];
      if (std::isfinite(a) && (a >= std::log10(adhesion->hi) - 1e-3 || a <= std::log10(adhesion->lo) + 1e-3))
        out.pinned_levels.push_back(levels[l]);
    }
    const Joint j = prob.joint(t, f, y);
    out.nll = j.nll;
    out.chi2 = j.chi2;
    out.n = n;
    out.k = used_levels + (t.param.empty() ? 0 : t.law ? 2 : 1);
    const auto mu = prob.means(t, f), sd = prob.sds(t, f);
    double z2 = 0;
    for (size_t i = 0; i < rows.size(); ++i) {
      RowPrediction rp = row_info[i];
      rp.predicted = rows[i].family == Family::kAdhesion ? std::pow(10.0, mu[i]) : mu[i];
      rp.predicted_sd = std::sqrt(std::max(0.0, sd[i] * sd[i] - rows[i].u * rows[i].u - rows[i].d2));
      rp.z = (y[i] - mu[i]) / sd[i];
      rp.extrapolated = prob.predict(rows[i], f.log_f[static_cast<size_t>(rows[i].level)], t,
                                     prob.phi_at(rows[i].level, t, f)).extrapolated;
      if (rp.extrapolated) out.extrapolated_rows.push_back(rp.row);
      z2 += rp.z * rp.z;
      out.rows.push_back(rp);
    }
    out.z_rms = std::sqrt(z2 / n);
    return out;
  };

  // A model's largest |z| over the rows at a fit: above kImplausible, ruled out.
  auto implausibility = [&](const Term& t, const Fit& f) {
    const auto mu = prob.means(t, f), sd = prob.sds(t, f);
    double worst = 0;
    for (size_t i = 0; i < rows.size(); ++i)
      if (std::isfinite(mu[i]) && sd[i] > 0) worst = std::max(worst, std::abs(y[i] - mu[i]) / sd[i]);
    return worst;
  };

  // Every model fitted to one dataset (the data, or one drawn from a model): the base, each
  // candidate's constant and, where testable, its own moisture law, each scored on the
  // rows' joint covariance. A candidate's statistic is the larger of its two LRs against
  // the base, so a law is a candidate in its own right, inside the same max-T family.
  const Term base_term;
  auto law_of = [](Term t) {
    t.law = true;
    return t;
  };
  auto has_law = [&](size_t c) { return o.moisture_laws && law_testable && terms[c].param != kAdhesionExponentTerm; };
  struct Evaluation {
    Fit base;
    Joint jb;
    std::vector<Fit> constant, law;
    std::vector<Joint> jc, jl;
    std::vector<double> lr, lr_law, stat;  // lr_law: NaN where no law is tested
    int best = -1;
    double max_stat = 0;
  };
  auto evaluate = [&](const std::vector<double>& yy) {
    Evaluation ev;
    ev.base = prob.fit(base_term, yy);
    ev.jb = prob.joint(base_term, ev.base, yy);
    const size_t m = terms.size();
    ev.constant.resize(m), ev.law.resize(m), ev.jc.resize(m), ev.jl.resize(m);
    ev.lr.assign(m, 0.0), ev.lr_law.assign(m, kNan), ev.stat.assign(m, 0.0);
    for (size_t c = 0; c < m; ++c) {
      ev.constant[c] = prob.fit(terms[c], yy);
      ev.jc[c] = prob.joint(terms[c], ev.constant[c], yy);
      ev.lr[c] = std::max(0.0, 2 * (ev.jb.nll - ev.jc[c].nll));
      if (!std::isfinite(ev.lr[c])) ev.lr[c] = 0;
      ev.stat[c] = ev.lr[c];
      if (has_law(c)) {
        const Term lt = law_of(terms[c]);
        ev.law[c] = prob.fit(lt, yy);
        ev.jl[c] = prob.joint(lt, ev.law[c], yy);
        const double l = 2 * (ev.jb.nll - ev.jl[c].nll);
        ev.lr_law[c] = std::isfinite(l) ? std::max(ev.lr[c], l) : ev.lr[c];
        ev.stat[c] = ev.lr_law[c];
      }
      if (ev.best < 0 || ev.stat[c] > ev.max_stat) ev.best = static_cast<int>(c), ev.max_stat = ev.stat[c];
    }
    return ev;
  };
  auto p_of = [](double stat, const std::vector<double>& null) {
    const auto above = std::count_if(null.begin(), null.end(), [&](double v) { return v >= stat; });
    return (1.0 + static_cast<double>(above)) / (static_cast<double>(null.size()) + 1.0);
  };
  auto quantile = [&](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? kNan
                     : v[std::min(v.size() - 1, static_cast<size_t>(std::ceil((1 - o.significance) * v.size())))];
  };

  // The decision rule, one for the data and for every simulated dataset: the candidate of the
  // largest statistic is added when its bootstrap p over the candidates is below the level,
  // its off value lies outside its profile interval, and its fit leaves a residual consistent
  // with the uncertainties (chi-square on the joint covariance); its form is its own moisture
  // law when the law's gain over the constant exceeds that term's bootstrap critical value.
  // Significant and off excluded but the residual still too large: a partial candidate.
  struct Decision {
    int term = -1;
    bool law = false, significant = false, off_excluded = false, consistent = false;
    double p = kNan, chi2 = kNan;
    int dof = 0;
    bool added() const { return significant && off_excluded && consistent; }
    bool partial() const { return significant && off_excluded && !consistent; }
  };
  constexpr double kProfile95Two = 5.99;  // chi-square(2) 95 % point: a law's two values
  auto decide = [&](const Evaluation& ev, const std::vector<double>& yy, const std::vector<double>& null,
                    const std::vector<double>& law_critical) {
    Decision d;
    if (ev.best < 0) return d;
    const size_t c = static_cast<size_t>(ev.best);
    d.term = ev.best;
    d.p = p_of(ev.max_stat, null);
    d.significant = d.p < o.significance;
    d.law = std::isfinite(ev.lr_law[c]) && std::isfinite(law_critical[c]) && ev.lr_law[c] - ev.lr[c] > law_critical[c];
    const Joint& j = d.law ? ev.jl[c] : ev.jc[c];
    // The term at its off value everywhere (for the candidates here, the base model itself).
    const Term& t = terms[c];
    const double j_off = prob.joint(t, prob.fit_at(t, t.off, yy), yy).nll;
    d.off_excluded = 2 * (j_off - j.nll) > (d.law ? kProfile95Two : kProfile95);
    d.dof = n - used_levels - (d.law ? 2 : 1);
    d.chi2 = j.chi2;
    d.consistent = std::isfinite(j.chi2) && residual_consistent(j.chi2, d.dof);
    return d;
  };

  const Evaluation ev = evaluate(y);
  const Fit& base = ev.base;
  rep.base = describe(base_term, base, "base");
  for (size_t c = 0; c < terms.size(); ++c) {
    const Fit& fit_c = ev.constant[c];
    const double j_c = ev.jc[c].nll;
    TermScore s;
    s.term = terms[c].param;
    s.off = terms[c].off;
    s.value = fit_c.phi;
    s.lr = ev.lr[c];
    // Profile interval: the profile on a grid and at the optimum (0 there), walked out
    // from the optimum to the first point above 3.84 on each side, interpolated linearly.
    constexpr int kProfile = 25;
    std::vector<std::pair<double, double>> prof = {{s.value, 0.0}};
    // History matching on the same grid (Vernon et al. 2010): at each term value, the
    // adhesions best for it, and the largest |residual| / sqrt(u^2 + emulator + discrepancy
    // variance) over the rows; values above 3 are ruled out (Pukelsheim's three-sigma rule).
    s.implausibility = implausibility(terms[c], fit_c);
    int plausible = 0;
    for (int k = 0; k < kProfile; ++k) {
      const double x = terms[c].lo + (terms[c].hi - terms[c].lo) * k / (kProfile - 1);
      const Fit fx = x == s.value ? fit_c : prob.fit_at(terms[c], x, y);
      if (x != s.value) prof.push_back({x, std::max(0.0, 2 * (prob.joint(terms[c], fx, y).nll - j_c))});
      if (implausibility(terms[c], fx) <= kImplausible) {
        ++plausible;
        if (!(x >= s.plausible_lo)) s.plausible_lo = x;
        s.plausible_hi = x;
      }
    }
    s.plausible_share = static_cast<double>(plausible) / kProfile;
    std::sort(prof.begin(), prof.end());
    const size_t at = static_cast<size_t>(
        std::find_if(prof.begin(), prof.end(), [&](const auto& q) { return q.first == s.value; }) - prof.begin());
    auto crossing = [&](size_t inner, size_t outer) {
      const auto [x0, p0] = prof[inner];
      const auto [x1, p1] = prof[outer];
      return x0 + (x1 - x0) * (kProfile95 - p0) / (p1 - p0);
    };
    s.lo = terms[c].lo, s.hi = terms[c].hi;
    for (size_t k = at; k-- > 0;)
      if (prof[k].second > kProfile95) {
        s.lo = crossing(k + 1, k);
        break;
      }
    for (size_t k = at + 1; k < prof.size(); ++k)
      if (prof[k].second > kProfile95) {
        s.hi = crossing(k - 1, k);
        break;
      }
    const double span = terms[c].hi - terms[c].lo;
    if (s.value <= terms[c].lo + 1e-3 * span || s.value >= terms[c].hi - 1e-3 * span)
      s.note = "it sits at the bound of the emulator's range: the data ask for more than it covers";
    s.off_excluded = 2 * (prob.joint(terms[c], prob.fit_at(terms[c], terms[c].off, y), y).nll - j_c) > kProfile95;
    s.power_size = term_inputs[c] ? power_size(*term_inputs[c]) : std::min(terms[c].hi, terms[c].off + 0.5);
    s.law_tested = has_law(c);
    if (s.law_tested) {
      s.law_lr = ev.lr_law[c] - ev.lr[c];
      const Fit& lf = ev.law[c];
      s.law_lo_value = lf.phi;
      s.law_hi_value = lf.phi_hi;
    }
    rep.terms.push_back(s);
    rep.candidate_fits.push_back(describe(terms[c], fit_c, "base + " + terms[c].param));
  }
  rep.base_implausibility = implausibility(base_term, base);

  // A dataset drawn from a model: its means plus the joint covariance's factor times N(0, 1).
  auto draw = [&](const std::vector<double>& mu, const Eigen::MatrixXd& factor, std::uint64_t stream) {
    std::mt19937_64 rng(stream);
    std::normal_distribution<double> z;
    Eigen::VectorXd e(static_cast<int>(mu.size()));
    for (int i = 0; i < e.size(); ++i) e(i) = z(rng);
    const Eigen::VectorXd d = factor * e;
    std::vector<double> yy(mu.size());
    for (size_t i = 0; i < mu.size(); ++i) yy[i] = mu[i] + d(static_cast<int>(i));
    return yy;
  };
  auto factor_of = [&](const Term& t, const Fit& f) {
    Eigen::MatrixXd l;
    if (!std::isfinite(prob.joint(t, f, y, &l).nll)) {  // never expected: u^2 > 0 keeps it positive definite
      l = Eigen::MatrixXd::Zero(n, n);
      const auto sd = prob.sds(t, f);
      for (int i = 0; i < n; ++i) l(i, i) = sd[static_cast<size_t>(i)];
    }
    return l;
  };

  Term final_term;  // the chosen model's term ("" = base)
  if (!terms.empty()) {
    // The null: datasets from the fitted base model, every model refitted to each. It
    // grows where p falls near the level, so that the Monte Carlo error cannot flip it.
    const auto mu0 = prob.means(base_term, base);
    const Eigen::MatrixXd l0 = factor_of(base_term, base);
    std::vector<double> null_max;
    std::vector<std::vector<double>> null_each;
    auto grow_null = [&](int to) {
      const int from = static_cast<int>(null_max.size());
      if (to <= from) return;
      null_max.resize(static_cast<size_t>(to));
      null_each.resize(static_cast<size_t>(to));
#pragma omp parallel for schedule(dynamic)
      for (int b = from; b < to; ++b) {
        const Evaluation e = evaluate(draw(mu0, l0, o.seed * 1000003ULL + static_cast<std::uint64_t>(b)));
        null_max[static_cast<size_t>(b)] = e.max_stat;
        null_each[static_cast<size_t>(b)] = e.stat;
      }
    };
    grow_null(o.bootstrap);
    double p = p_of(ev.max_stat, null_max);
    // Doubled while p lies within 0.01..0.1, up to bootstrap_refine: a p that the first
    // datasets already put far from the level stops early, one near it gets them all.
    while (p >= 0.01 && p <= 0.1 && static_cast<int>(null_max.size()) < o.bootstrap_refine) {
      grow_null(std::min(o.bootstrap_refine, 2 * static_cast<int>(null_max.size()) + 1));
      p = p_of(ev.max_stat, null_max);
    }
    rep.bootstrap_used = static_cast<int>(null_max.size());
    for (size_t c = 0; c < terms.size(); ++c) {
      std::vector<double> each;
      for (const auto& v : null_each) each.push_back(v[c]);
      rep.terms[c].p_value = p_of(ev.stat[c], each);
    }
    rep.max_lr = ev.max_stat;
    rep.p_family = p;
    rep.p_family_mc_se = std::sqrt(p * (1 - p) / static_cast<double>(null_max.size()));
    rep.critical_lr = quantile(null_max);

    // A law's gain over its constant is judged against chi-square(1)'s 95 % point: the
    // constant is the law with equal ends, one parameter less; at a bound of the term's range
    // the gain's null distribution is half that chi-square's, so the point is conservative
    // there. One fixed value, the same on the data and in every simulated dataset.
    std::vector<double> law_critical(terms.size(), kNan);
    for (size_t c = 0; c < terms.size(); ++c)
      if (has_law(c)) {
        law_critical[c] = kProfile95;
        rep.terms[c].law_p = chi_square_sf(std::max(0.0, rep.terms[c].law_lr), 1);
      }

    const Decision d = decide(ev, y, null_max, law_critical);
    auto& chosen = rep.terms[static_cast<size_t>(d.term)];
    const Term chosen_term = d.law ? law_of(terms[static_cast<size_t>(d.term)]) : terms[static_cast<size_t>(d.term)];
    const Fit& chosen_fit = d.law ? ev.law[static_cast<size_t>(d.term)] : ev.constant[static_cast<size_t>(d.term)];
    chosen.law_added = d.law && d.added();
    if (d.added()) {
      chosen.added = true;
      // A rival within 2 of the chosen statistic (a likelihood ratio of e below) fits the
      // data about as well: the data do not tell the two apart, and the report says so.
      for (size_t c = 0; c < terms.size(); ++c)
        if (static_cast<int>(c) != d.term && ev.stat[c] > ev.max_stat - 2.0)
          chosen.note += (chosen.note.empty() ? "" : "; ") + terms[c].param + " fits almost as well (LR " +
                         fmt(ev.stat[c], 3) + " against " + fmt(ev.max_stat, 3) + "): these data hardly tell them apart";
      rep.final_model = describe(chosen_term, chosen_fit,
                                 "base + " + chosen.term + (d.law ? " (its own moisture law)" : ""));
      final_term = chosen_term;
    } else if (d.partial()) {
      // One term at a time cannot tell one of several effects from a stand-in for an effect
      // the candidates lack (measured: a bump in alpha alone was given to the friction in 14
      // of 15 known-world datasets), so the residual is called unexplained.
      chosen.partial = true;
      const double span = terms[static_cast<size_t>(d.term)].hi - terms[static_cast<size_t>(d.term)].lo;
      const bool pinned = chosen.lo <= terms[static_cast<size_t>(d.term)].lo + 1e-3 * span ||
                          chosen.hi >= terms[static_cast<size_t>(d.term)].hi - 1e-3 * span;
      chosen.note = "it reduces the residual (LR " + fmt(ev.max_stat, 3) + ", bootstrap p " + fmt(d.p, 2) +
                    (d.law ? ", with its own moisture law" : "") + ") but leaves chi2 " + fmt(d.chi2) + " on " +
                    std::to_string(d.dof) +
                    " dof: it is one of several effects, or stands in for one the candidates lack" +
                    (pinned ? " (its interval runs to the bound of the emulator's range, " + fmt(chosen.lo) + " .. " +
                                  fmt(chosen.hi) + ", as a stand-in's does)"
                            : "");
    } else {
      chosen.note = !d.significant ? "the largest LR is not significant over the candidates"
                                   : "its interval does not exclude the off value";
    }

    // The rule's behaviour on this design, by the same rule: each term's power at a clear
    // size, and the share of datasets from the fitted null where it adds a term. That share
    // is drawn from the null that set the critical value, so it is a check of the
    // bootstrap's calibration (at most the level by construction), not a measured
    // false-positive rate: that needs data the emulator did not make.
    if (o.power_datasets > 0) {
      int fp = 0;
#pragma omp parallel for schedule(dynamic) reduction(+ : fp)
      for (int k = 0; k < o.power_datasets; ++k) {
        const auto yy = draw(mu0, l0, (o.seed + 7919) * 1000003ULL + static_cast<std::uint64_t>(k));
        fp += decide(evaluate(yy), yy, null_max, law_critical).added();
      }
      rep.null_self_check_rate = static_cast<double>(fp) / o.power_datasets;
      for (size_t c = 0; c < terms.size(); ++c) {
        Fit truth = base;
        truth.phi = rep.terms[c].power_size;
        const auto mu = prob.means(terms[c], truth);
        const Eigen::MatrixXd l = factor_of(terms[c], truth);
        int hits = 0;
#pragma omp parallel for schedule(dynamic) reduction(+ : hits)
        for (int k = 0; k < o.power_datasets; ++k) {
          const auto yy = draw(mu, l, (o.seed + 104729 + c) * 1000003ULL + static_cast<std::uint64_t>(k));
          const Decision dk = decide(evaluate(yy), yy, null_max, law_critical);
          hits += dk.added() && dk.term == static_cast<int>(c);
        }
        rep.terms[c].power = static_cast<double>(hits) / o.power_datasets;
      }
    }

    // What this design can see: per candidate the smallest size it detects with power 0.8,
    // and where the power at the clear size is below 0.8 the added rows that would raise it
    // most. Both from noise-free data (the expected LR is a chi-square(1)'s noncentrality,
    // so power 0.8 needs (sqrt(critical) + 0.84)^2): approximations, and said to be.
    const double need = std::pow(std::sqrt(std::max(rep.critical_lr, 0.0)) + 0.8416, 2);
    std::map<std::string, std::vector<double>> u_of;  // the dataset's u per observable
    for (const auto& r : rows)
      if (r.oe) u_of[r.oe->observable].push_back(r.u);
    for (size_t c = 0; c < terms.size(); ++c) {
      auto& s = rep.terms[c];
      const Term& t = terms[c];
      auto truth_at = [&](double size) {
        Fit truth = base;
        truth.phi = size;
        return truth;
      };
      auto expected_lr = [&](double size) {
        const auto mu = prob.means(t, truth_at(size));
        const double jb = prob.joint(base_term, prob.fit(base_term, mu), mu).nll;
        const double jt = prob.joint(t, prob.fit(t, mu), mu).nll;
        return std::isfinite(jb - jt) ? std::max(0.0, 2 * (jb - jt)) : 0.0;
      };
      const double end = s.power_size >= t.off ? t.hi : t.lo;
      constexpr int kSizes = 12;
      for (int k = 1; k <= kSizes; ++k) {
        const double size = t.off + (end - t.off) * k / kSizes;
        if (expected_lr(size) >= need) {
          s.detectable_size = size;
          break;
        }
      }
      if (!(s.power < 0.8) && std::isfinite(s.power)) continue;
      const Fit truth = truth_at(s.power_size);
      const Fit seen = prob.fit(base_term, prob.means(t, truth));  // the base model's best answer to it
      std::vector<std::pair<double, std::string>> gains;
      for (size_t l = 0; l < levels.size(); ++l) {
        if (!std::isfinite(truth.log_f[l]) || !std::isfinite(seen.log_f[l])) continue;
        for (const auto& oe : em.observables()) {
          const std::vector<double> speeds =
              oe.experiment == Experiment::kRepose ? std::vector<double>{0.8} : std::vector<double>{0.4, 0.6, 0.82};
          double u = kNan;
          if (auto it = u_of.find(oe.observable); it != u_of.end()) {
            auto v = it->second;
            std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
            u = v[v.size() / 2];
          }
          for (double speed : speeds) {
            Row r;
            r.level = static_cast<int>(l);
            r.family = oe.experiment == Experiment::kRepose ? Family::kRepose : Family::kFeeders;
            r.oe = &oe;
            r.rps = speed;
            const auto pt = prob.predict(r, truth.log_f[l], t, prob.phi_at(static_cast<int>(l), t, truth));
            const auto pb = prob.predict(r, seen.log_f[l], base_term, 0.0);
            const auto* info = find_observable(oe.observable);
            const double uu = std::isfinite(u) ? u
                              : info ? std::max(info->default_abs_uncertainty, info->default_rel_uncertainty * std::abs(pt.mean))
                                     : kNan;
            if (!(uu > 0)) continue;
            const double gain = (pt.mean - pb.mean) * (pt.mean - pb.mean) / (uu * uu + pt.latent_var);
            gains.push_back({gain, oe.observable + " at " + fmt(levels[l]) + " %" +
                                       (oe.experiment == Experiment::kRepose ? "" : " and " + fmt(speed, 2) + " rev/s") +
                                       " (u " + fmt(uu, 3) + "): expected LR gain " + fmt(gain, 3)});
          }
        }
      }
      std::sort(gains.begin(), gains.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
      for (size_t k = 0; k < gains.size() && k < 3; ++k) s.suggested_rows.push_back(gains[k].second);
    }
  }
  if (rep.final_model.label.empty()) rep.final_model = rep.base;

  // Held-out scores: each row left out in turn, the model refitted, the row predicted.
  auto held_out = [&](const Term& t) {
    HeldOut h;
    std::vector<double> lp(rows.size(), kNan), z(rows.size(), kNan);
#pragma omp parallel for schedule(dynamic)
    for (int i = 0; i < n; ++i) {
      std::vector<char> mask(rows.size(), 1);
      mask[static_cast<size_t>(i)] = 0;
      const int level = rows[static_cast<size_t>(i)].level;
      if (!prob.level_used(level, &mask)) continue;  // its level has no other row
      const Fit f = prob.fit(t, y, &mask);
      const auto p = prob.predict(rows[static_cast<size_t>(i)], f.log_f[static_cast<size_t>(level)], t,
                                  prob.phi_at(level, t, f));
      const double u = rows[static_cast<size_t>(i)].u, var = u * u + p.latent_var, d = y[static_cast<size_t>(i)] - p.mean;
      lp[static_cast<size_t>(i)] = -0.5 * (d * d / var + (kLog2Pi + std::log(var)));
      z[static_cast<size_t>(i)] = d / std::sqrt(var);
    }
    double sum_lp = 0, z2 = 0;
    for (size_t i = 0; i < rows.size(); ++i)
      if (std::isfinite(lp[i])) sum_lp += lp[i], z2 += z[i] * z[i], ++h.rows;
    if (h.rows > 0) h.lpd = sum_lp, h.z_rms = std::sqrt(z2 / h.rows);
    return h;
  };
  if (o.heldout) {
    rep.base_heldout = held_out(base_term);
    for (size_t c = 0; c < terms.size(); ++c) rep.terms[c].heldout = held_out(terms[c]);
    rep.final_heldout = final_term.param.empty() ? rep.base_heldout : held_out(final_term);
  }

  // Cross-experiment prediction: adhesion from one family predicts the other (the heap the
  // feeders and back; measured grain adhesion, where there is any, both).
  struct CrossPair {
    Family fitted;
    bool others;  // predict every other family, not only the other experiment
    const char *fitted_name, *predicted_name;
  };
  for (const CrossPair& pair : {CrossPair{Family::kRepose, false, "repose", "feeders"},
                                CrossPair{Family::kFeeders, false, "feeders", "repose"},
                                CrossPair{Family::kAdhesion, true, "adhesion", "repose + feeders"}}) {
    std::vector<char> mask(rows.size()), other(rows.size());
    int n_other = 0;
    for (size_t i = 0; i < rows.size(); ++i) {
      mask[i] = rows[i].family == pair.fitted;
      other[i] = !mask[i] && (pair.others || rows[i].family != Family::kAdhesion);
    }
    CrossPrediction cp;
    cp.fitted_on = pair.fitted_name;
    cp.predicted = pair.predicted_name;
    // The term is refitted on the fitted family alone, as the adhesions are: a value taken
    // from all the data would carry the predicted rows into their own prediction.
    auto score = [&](const Term& t) {
      const Fit f = prob.fit(t, y, &mask);
      double z2 = 0;
      int m = 0;
      for (size_t i = 0; i < rows.size(); ++i) {
        if (!other[i] || !std::isfinite(f.log_f[static_cast<size_t>(rows[i].level)])) continue;
        const auto p = prob.predict(rows[i], f.log_f[static_cast<size_t>(rows[i].level)], t, prob.phi_at(rows[i].level, t, f));
        const double z = (y[i] - p.mean) / std::sqrt(rows[i].u * rows[i].u + p.latent_var);
        z2 += z * z;
        ++m;
      }
      n_other = m;
      return m > 0 ? std::sqrt(z2 / m) : kNan;
    };
    cp.z_rms_base = score(Term{});
    cp.z_rms_final = final_term.param.empty() ? cp.z_rms_base : score(final_term);
    cp.n = n_other;
    if (cp.n > 0) rep.cross.push_back(cp);
  }

  // Verdict: a term added; else the base model suffices when its residual is consistent
  // with the stated uncertainties (chi-square on the joint covariance, p >= 0.01), or the
  // residual is unexplained; each with a machine-readable reason.
  const bool added = std::any_of(rep.terms.begin(), rep.terms.end(), [](const TermScore& s) { return s.added; });
  const bool partial = std::any_of(rep.terms.begin(), rep.terms.end(), [](const TermScore& s) { return s.partial; });
  const int dof = n - used_levels;
  const double chi2 = rep.base.chi2;
  const double p_fit = dof > 0 ? chi_square_sf(chi2, dof) : 1.0;
  std::ostringstream c;
  const int dof_final = n - rep.final_model.k;
  const double chi2_final = rep.final_model.chi2;
  const double p_final = dof_final > 0 ? chi_square_sf(chi2_final, dof_final) : 1.0;
  auto list_pct = [&](const std::vector<double>& v) {
    std::string out;
    for (size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + fmt(v[i]) + " %";
    return out;
  };
  const bool outside_box = !rep.base.pinned_levels.empty() || !rep.base.extrapolated_rows.empty();
  if (added) {
    const auto& s = *std::find_if(rep.terms.begin(), rep.terms.end(), [](const TermScore& t) { return t.added; });
    rep.verdict = "term_added";  // a term that left the residual too large was not added
    rep.verdict_reason = "term_named";
    c << "Added " << s.term << " = " << fmt(s.value) << " (95 % profile interval " << fmt(s.lo) << " .. " << fmt(s.hi)
      << ", off value " << fmt(s.off) << " excluded): LR " << fmt(rep.max_lr) << ", bootstrap p over the "
      << terms.size() << " candidates " << fmt(rep.p_family) << " (+- " << fmt(rep.p_family_mc_se, 2) << ", "
      << rep.bootstrap_used << " null datasets)."
      << (std::isfinite(rep.base_heldout.z_rms) && std::isfinite(rep.final_heldout.z_rms)
              ? " Held-out z-RMS " + fmt(rep.base_heldout.z_rms) + " -> " + fmt(rep.final_heldout.z_rms) + "."
              : "")
      << (s.law_added ? " It follows its own moisture law: " + fmt(s.law_lo_value) + " at " + fmt(levels.front()) +
                            " % -> " + fmt(s.law_hi_value) + " at " + fmt(levels.back()) + " % (gain " + fmt(s.law_lr) +
                            " over the constant, chi-square(1) p " + fmt(s.law_p, 2) + ")."
                      : "")
      << " Fitted z-RMS " << fmt(rep.base.z_rms) << " -> "
      << fmt(rep.final_model.z_rms) << " (chi2 " << fmt(chi2_final) << " on " << dof_final << " dof, p "
      << fmt(p_final, 2) << ")."
      << (s.note.empty() ? "" : " Note: " + s.note + ".");
    if (!rep.final_model.clamped_levels.empty())
      c << " Its wall adhesion is held at the emulator's bound at " << list_pct(rep.final_model.clamped_levels)
        << ": the model asks for more than the emulator covers there.";
  } else if (dof <= 0) {
    // As many rows as adhesions: the base model meets every row it can reach, so only a
    // level whose adhesion sits at the emulator's bound leaves a residual, and the data
    // can neither confirm the model nor call for a term. A level at its bound has no
    // adhesion left free: its rows are tested as they stand.
    if (!rep.base.pinned_levels.empty() && !residual_consistent(chi2, n)) {
      rep.verdict = "unexplained";
      rep.verdict_reason = "outside_box";
      c << "Unexplained: at " << list_pct(rep.base.pinned_levels)
        << " the measurements lie beyond what the base model reaches within the emulator's adhesion range ("
        << fmt(adhesion->lo) << " .. " << fmt(adhesion->hi) << " N; fitted z-RMS " << fmt(rep.base.z_rms)
        << "), and with " << n << " rows over " << used_levels
        << " levels no term could be tested. An emulator over a wider range, or more rows per level, is needed.";
    } else {
      rep.verdict = "not_testable";
      rep.verdict_reason = "too_few_rows";
      c << "Not testable: " << n << " predicted rows over " << used_levels
        << " moisture levels leave the base model no degrees of freedom (it fits them by construction), so the "
           "data can neither confirm it nor call for a term. More rows per level (another observable, the "
           "feeders' alpha, replicates) are needed.";
    }
  } else if (p_fit >= kResidualLevel) {
    rep.verdict = "base_sufficient";
    rep.verdict_reason = "consistent";
    c << "The base model suffices: its residual is consistent with the uncertainties (chi2 " << fmt(chi2) << " on "
      << dof << " dof, p " << fmt(p_fit, 2) << ") and no candidate improves it significantly.";
    // What that rules out, per candidate: the values its interval excludes, and the
    // smallest size this design would have detected.
    for (const auto& t : rep.terms)
      c << " " << t.term << ": the data exclude values outside " << fmt(t.lo, 3) << " .. " << fmt(t.hi, 3)
        << "; this design detects it (power 0.8) from "
        << (std::isfinite(t.detectable_size) ? fmt(t.detectable_size, 3) : std::string("no size within the emulator's range"))
        << ".";
  } else {
    rep.verdict = "unexplained";
    rep.verdict_reason = partial ? "partial_term" : terms.empty() ? "too_few_rows" : outside_box ? "outside_box"
                                                                                                 : "no_candidate";
    c << "Unexplained: the base model's residual is too large for the uncertainties (chi2 " << fmt(chi2) << " on "
      << dof << " dof, p " << fmt(p_fit, 2) << ") and no candidate term explains it"
      << (terms.empty() ? " (none could be tested)." : partial ? "." : " significantly.");
    for (const auto& t : rep.terms)
      if (t.partial) c << " The best candidate, " << t.term << ", is not named: " << t.note << ".";
  }
  // Where the data leave the emulator's box, whatever the verdict: said, never extrapolated silently.
  if (!rep.base.pinned_levels.empty() && !(rep.verdict_reason == "outside_box" && dof <= 0))
    c << " The base model's adhesion sits at the emulator's bound (" << fmt(adhesion->lo) << " .. " << fmt(adhesion->hi)
      << " N) at " << list_pct(rep.base.pinned_levels) << ": the data there ask for more than the emulator covers.";
  if (!rep.base.extrapolated_rows.empty()) {
    c << " Rows outside the emulator's design box, their predictions extrapolated:";
    for (size_t i = 0; i < rep.base.extrapolated_rows.size(); ++i) c << (i ? ", " : " ") << rep.base.extrapolated_rows[i];
    c << ".";
  }
  rep.conclusion = c.str();
  rep.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

nlohmann::json EmulatorLoopReport::to_json() const {
  using nlohmann::json;
  auto fit_json = [](const EmulatorFit& f) {
    json rows = json::array();
    for (const auto& r : f.rows)
      rows.push_back({{"row", r.row}, {"moisture_pct", r.moisture_pct}, {"observable", r.observable},
                      {"measured", r.measured}, {"uncertainty", r.uncertainty}, {"predicted", r.predicted},
                      {"predicted_sd", r.predicted_sd}, {"z", r.z}, {"extrapolated", r.extrapolated}});
    json adh = json::array();
    for (size_t i = 0; i < f.levels.size(); ++i)
      adh.push_back({{"moisture_pct", f.levels[i]},
                     {"adhesion_force_n", std::isfinite(f.log10_adhesion[i]) ? json(std::pow(10.0, f.log10_adhesion[i]))
                                                                              : json(nullptr)}});
    return json{{"label", f.label}, {"term", f.term},
                {"term_value", std::isfinite(f.term_value) ? json(f.term_value) : json(nullptr)},
                {"term_law", f.term_law}, {"term_values", f.term_values}, {"clamped_levels", f.clamped_levels},
                {"pinned_levels", f.pinned_levels}, {"extrapolated_rows", f.extrapolated_rows},
                {"adhesion", adh}, {"nll", f.nll}, {"chi2", f.chi2}, {"n", f.n}, {"k", f.k}, {"z_rms", f.z_rms},
                {"rows", rows}};
  };
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  json terms_j = json::array();
  for (const auto& t : terms)
    terms_j.push_back({{"term", t.term}, {"off", t.off}, {"value", num(t.value)}, {"lo", num(t.lo)}, {"hi", num(t.hi)},
                       {"off_excluded", t.off_excluded}, {"lr", num(t.lr)}, {"p_value", num(t.p_value)},
                       {"power", num(t.power)}, {"power_size", num(t.power_size)},
                       {"detectable_size", num(t.detectable_size)}, {"suggested_rows", t.suggested_rows}, {"added", t.added},
                       {"note", t.note}, {"partial", t.partial}, {"law_tested", t.law_tested}, {"law_added", t.law_added},
                       {"law_lo_value", num(t.law_lo_value)}, {"law_hi_value", num(t.law_hi_value)},
                       {"law_lr", num(t.law_lr)}, {"law_p", num(t.law_p)},
                       {"implausibility", num(t.implausibility)}, {"plausible_share", num(t.plausible_share)},
                       {"plausible_lo", num(t.plausible_lo)}, {"plausible_hi", num(t.plausible_hi)},
                       {"heldout", {{"rows", t.heldout.rows}, {"lpd", num(t.heldout.lpd)}, {"z_rms", num(t.heldout.z_rms)}}}});
  auto held_j = [&](const HeldOut& h) { return json{{"rows", h.rows}, {"lpd", num(h.lpd)}, {"z_rms", num(h.z_rms)}}; };
  json cross_j = json::array();
  for (const auto& c : cross)
    cross_j.push_back({{"fitted_on", c.fitted_on}, {"predicted", c.predicted}, {"n", c.n},
                       {"z_rms_base", num(c.z_rms_base)}, {"z_rms_final", num(c.z_rms_final)}});
  return {{"dataset", dataset},     {"emulator", emulator},         {"preflight", preflight},
          {"not_predicted", not_predicted}, {"base", fit_json(base)}, {"final_model", fit_json(final_model)},
          {"terms", terms_j},       {"max_lr", num(max_lr)},        {"p_family", num(p_family)},
          {"critical_lr", num(critical_lr)}, {"p_family_mc_se", num(p_family_mc_se)},
          {"bootstrap_used", bootstrap_used}, {"null_self_check_rate", num(null_self_check_rate)},
          {"verdict_reason", verdict_reason}, {"provenance", provenance},
          {"heldout_base", held_j(base_heldout)}, {"heldout_final", held_j(final_heldout)},
          {"cross_prediction", cross_j}, {"verdict", verdict},       {"conclusion", conclusion},
          {"base_implausibility", num(base_implausibility)}, {"wall_s", wall_s}};
}

std::string EmulatorLoopReport::text() const {
  std::ostringstream s;
  s << "Loop on emulator " << emulator << " (a reduced model of its simulator: see its error table), dataset " << dataset
    << (provenance.empty() ? "" : "\n" + provenance) << "\n\nPre-flight:\n";
  for (const auto& p : preflight) s << "  " << p << "\n";
  for (const auto& p : not_predicted) s << "  not predicted: " << p << "\n";
  s << "\nBase model: fitted z-RMS " << fmt(base.z_rms) << " over " << base.n << " rows\n";
  for (size_t i = 0; i < base.levels.size(); ++i)
    if (std::isfinite(base.log10_adhesion[i]))
      s << "  " << fmt(base.levels[i]) << " %: adhesion " << fmt(std::pow(10.0, base.log10_adhesion[i]), 3) << " N\n";
  s << "\nCandidates (parametric bootstrap LR test, max over candidates; power at the size shown, on this design):\n";
  s << "  term                      value      95% interval          off    LR      p      power@size\n";
  for (const auto& t : terms) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "  %-25s %-10s [%-8s, %-8s]  %-6s %-7s %-6s %s@%s%s\n", t.term.c_str(),
                  fmt(t.value).c_str(), fmt(t.lo).c_str(), fmt(t.hi).c_str(), fmt(t.off).c_str(), fmt(t.lr).c_str(),
                  fmt(t.p_value, 2).c_str(), fmt(t.power, 2).c_str(), fmt(t.power_size, 3).c_str(),
                  t.added ? "  ADDED" : t.partial ? "  PARTIAL (not named: see the verdict)" : "");
    s << buf;
  }
  for (const auto& t : terms)
    if (t.law_tested)
      s << "  " << t.term << ", its own moisture law (linear in moisture): " << fmt(t.law_lo_value) << " at the lowest level -> "
        << fmt(t.law_hi_value) << " at the highest, its gain over the constant " << fmt(t.law_lr)
        << ", chi-square(1) p " << fmt(t.law_p, 2)
        << (t.law_added ? "  ADOPTED" : t.added || t.partial ? "  (the constant is kept)" : "") << "\n";
  for (const auto& t : terms) {
    if (std::isfinite(t.detectable_size) || !t.suggested_rows.empty())
      s << "  " << t.term << ": this design detects it with power 0.8 from "
        << (std::isfinite(t.detectable_size) ? fmt(t.detectable_size, 3) : std::string("no size in the emulator's range"))
        << " (approximate: noncentral chi-square from noise-free data); the data exclude values outside "
        << fmt(t.lo, 3) << " .. " << fmt(t.hi, 3) << "\n";
    for (const auto& r : t.suggested_rows) s << "    a row that would raise its power most: " << r << "\n";
  }
  if (!terms.empty()) {
    s << "  history match (largest |z| over the rows, 3 rules a model out): base " << fmt(base_implausibility, 3);
    for (const auto& t : terms)
      s << "; " << t.term << " " << fmt(t.implausibility, 3) << " at its fit, plausible "
        << (t.plausible_share > 0 ? fmt(t.plausible_lo, 3) + " .. " + fmt(t.plausible_hi, 3) + " (" +
                                        fmt(100 * t.plausible_share, 2) + " % of its range)"
                                  : std::string("nowhere"));
    s << "\n";
  }
  if (std::isfinite(p_family))
    s << "  family: max LR " << fmt(max_lr) << ", bootstrap p " << fmt(p_family, 3) << " +- " << fmt(p_family_mc_se, 2)
      << " (" << bootstrap_used << " null datasets), critical LR " << fmt(critical_lr) << "\n"
      << "  the rule on datasets drawn from its own fitted null adds a term in " << fmt(null_self_check_rate, 2)
      << " of them: a check of the bootstrap (at most the level by construction), not a false-positive rate\n";
  if (base_heldout.rows > 0) {
    s << "\nHeld out (each row left out, the model refitted, the row predicted; log predictive density, z-RMS):\n";
    s << "  base: " << fmt(base_heldout.lpd) << ", " << fmt(base_heldout.z_rms) << " over " << base_heldout.rows
      << " rows\n";
    for (const auto& t : terms)
      if (t.heldout.rows > 0)
        s << "  + " << t.term << ": " << fmt(t.heldout.lpd) << ", " << fmt(t.heldout.z_rms) << "\n";
    if (final_model.term_law)
      s << "  final (its own moisture law): " << fmt(final_heldout.lpd) << ", " << fmt(final_heldout.z_rms) << "\n";
  }
  if (!cross.empty()) {
    s << "\nCross-experiment prediction (adhesion fitted on one family, z-RMS of the other; base -> final):\n";
    for (const auto& c : cross)
      s << "  " << c.fitted_on << " -> " << c.predicted << ": " << fmt(c.z_rms_base) << " -> " << fmt(c.z_rms_final)
        << " over " << c.n << " rows\n";
  }
  s << "\nVerdict: " << verdict << " (" << verdict_reason << "). " << conclusion << "\n";
  return s.str();
}

Result<Confirmation> confirm_on_simulator(const EmulatorLoopReport& rep, const Emulator& em, const Dataset& ds,
                                          Simulator& sim, std::vector<std::uint64_t> seeds, int max_runs,
                                          const std::vector<const EmulatorFit*>& also) {
  if (seeds.empty()) return invalid_argument("seeds", "at least one seed");
  if (max_runs < 1) return invalid_argument("max_runs", "at least one run");
  const auto& data = em.data();
  // The decision compares two models when a term was added: both must stand where the
  // emulator holds (an emulator biased at the base model's points makes a term look needed).
  std::vector<const EmulatorFit*> models = {&rep.final_model};
  const size_t base_index = rep.final_model.term.empty() ? 0 : 1;
  if (!rep.final_model.term.empty()) models.push_back(&rep.base);
  for (const EmulatorFit* fit : also)
    if (fit != nullptr && fit->term != rep.final_model.term && !fit->term.empty()) models.push_back(fit);
  // The points: per model, (level, experiment, rps) the dataset measures, at its fitted adhesion.
  struct Want {
    int model, level;
    Experiment e;
    double rps;
  };
  std::vector<std::vector<Want>> per_model(models.size());
  for (size_t k = 0; k < models.size(); ++k) {
    const auto& fit = *models[k];
    auto& wants = per_model[k];
    for (const auto& m : ds.rows) {
      const Experiment e = experiment_of(m);
      if (e == Experiment::kNone) continue;
      const int level = static_cast<int>(std::lower_bound(fit.levels.begin(), fit.levels.end(), m.moisture_pct) -
                                         fit.levels.begin());
      if (level >= static_cast<int>(fit.levels.size()) ||
          !std::isfinite(fit.log10_adhesion[static_cast<size_t>(level)]))
        continue;
      const double rps = e == Experiment::kRepose ? kNan : (std::isfinite(m.rps) ? m.rps : 0.8);
      bool seen = false;
      for (const auto& w : wants) seen |= w.level == level && w.e == e && (e == Experiment::kRepose || w.rps == rps);
      if (!seen) wants.push_back({static_cast<int>(k), level, e, rps});
    }
  }
  Confirmation out;
  if (per_model[0].empty()) return invalid_argument("dataset", "no row the fitted model predicts");
  size_t total = 0;
  for (const auto& w : per_model) total += w.size();
  while (seeds.size() > 1 && total * seeds.size() > static_cast<size_t>(max_runs)) seeds.pop_back();
  if (total * seeds.size() > static_cast<size_t>(max_runs)) {
    // An even share of the run limit per model, the chosen one first. Within a share the
    // points where the emulator is least sure come first, never the first levels in data
    // order: a level whose adhesion sits at the emulator's bound, then the largest latent
    // sd against the dataset's u there; and every level once before any level twice.
    const size_t share = std::max<size_t>(1, static_cast<size_t>(max_runs) / models.size());
    size_t left = static_cast<size_t>(max_runs);
    const auto adh = std::find_if(data.inputs.begin(), data.inputs.end(),
                                  [](const EmulatorInput& in) { return in.param == "adhesion_force"; });
    const double log_lo = adh != data.inputs.end() ? std::log10(adh->lo) : -kInf;
    const double log_hi = adh != data.inputs.end() ? std::log10(adh->hi) : kInf;
    for (size_t k = 0; k < per_model.size(); ++k) {
      const auto& fit = *models[k];
      auto& w = per_model[k];
      auto urgency = [&](const Want& x) {
        const double a = fit.log10_adhesion[static_cast<size_t>(x.level)];
        if (a >= log_hi - 1e-3 || a <= log_lo + 1e-3) return std::numeric_limits<double>::infinity();
        double worst = 0;
        for (const auto& r : fit.rows)
          if (r.moisture_pct == fit.levels[static_cast<size_t>(x.level)] && r.uncertainty > 0 &&
              std::isfinite(r.predicted_sd)) {
            const auto* info = find_observable(r.observable);
            if (info && info->experiment == x.e) worst = std::max(worst, r.predicted_sd / r.uncertainty);
          }
        return worst;
      };
      std::vector<std::pair<double, Want>> ranked;
      for (const auto& x : w) ranked.push_back({urgency(x), x});
      std::stable_sort(ranked.begin(), ranked.end(), [](const auto& p, const auto& q) { return p.first > q.first; });
      std::vector<Want> picked;
      std::map<int, int> taken;  // per level
      const size_t want = std::min({w.size(), share, left});
      for (int round = 0; picked.size() < want; ++round)
        for (const auto& [u, x] : ranked) {
          if (picked.size() >= want) break;
          if (taken[x.level] != round) continue;
          if (std::any_of(picked.begin(), picked.end(), [&](const Want& p) {
                return p.level == x.level && p.e == x.e && (x.e == Experiment::kRepose || p.rps == x.rps);
              }))
            continue;
          picked.push_back(x);
          ++taken[x.level];
        }
      w = picked;
      left -= w.size();
    }
    out.note = "only " + std::to_string(max_runs) + " of " + std::to_string(total) +
               " points run (the run limit): the least sure first, every level before a second point at any";
  }
  std::vector<Want> wants;
  for (const auto& w : per_model) wants.insert(wants.end(), w.begin(), w.end());
  SimRequest req;
  req.seeds = seeds;
  req.stage = "confirmation";
  std::vector<ParamMap> input_values;
  for (const auto& w : wants) {
    const auto& fit = *models[static_cast<size_t>(w.model)];
    SimPoint p;
    p.experiment = w.e;
    const auto inputs = data.inputs_of(w.e);
    const double term_here = fit.term_values.empty() ? fit.term_value : fit.term_values[static_cast<size_t>(w.level)];
    p.params = model_inputs(data, inputs, fit.log10_adhesion[static_cast<size_t>(w.level)], fit.term, term_here,
                            std::isfinite(w.rps) ? w.rps : 0.8);
    if (w.e == Experiment::kRepose) p.params.erase("rps");
    input_values.push_back(p.params);  // the emulator's inputs alone, before the fixed values join them
    for (const auto& [k, v] : data.fixed_params) p.params.emplace(k, v);
    p.options = data.fixed_options;
    if (p.params.count("rolling_friction") && !p.options.count("rolling_model")) p.options["rolling_model"] = "epsd";
    if (p.params.count("size_spread") && !p.options.count("size_distribution")) p.options["size_distribution"] = "lognormal";
    req.points.push_back(p);
  }
  auto res = sim.evaluate(req);
  if (!res.ok()) return res.error();
  out.runs = static_cast<int>(wants.size() * seeds.size());
  for (size_t i = 0; i < wants.size(); ++i) {
    ConfirmationRun run;
    run.experiment = wants[i].e;
    run.inputs = input_values[i];
    for (const auto& [name, est] : (*res)[i])
      if (std::isfinite(est.mean)) run.observables[name] = est.mean, run.replicates = est.replicates;
    if (!run.observables.empty()) out.simulated.push_back(std::move(run));
  }
  // Scored on what the decision used: the dataset's own observables (a bulk density and
  // the porosity it came from, or alpha and a feed rate, are one measurement, not two).
  std::set<std::string> measured;
  for (const auto& m : ds.rows) measured.insert(m.observable);
  std::vector<double> z2(models.size(), 0.0);
  std::vector<int> nz(models.size(), 0);
  std::vector<std::map<std::string, std::pair<double, int>>> signed_z(models.size());  // sum z, count
  for (size_t i = 0; i < wants.size(); ++i) {
    const auto& fit = *models[static_cast<size_t>(wants[i].model)];
    for (const auto& oe : em.observables()) {
      if (oe.experiment != wants[i].e || !measured.count(oe.observable)) continue;
      auto it = (*res)[i].find(oe.observable);
      if (it == (*res)[i].end()) continue;
      ConfirmationPoint cp;
      cp.model = wants[i].model == 0                                   ? "final"
                 : static_cast<size_t>(wants[i].model) == base_index ? "base"
                                                                     : fit.label;
      cp.moisture_pct = fit.levels[static_cast<size_t>(wants[i].level)];
      cp.experiment = std::string(experiment_name(wants[i].e));
      cp.observable = oe.observable;
      cp.rps = wants[i].rps;
      ParamMap at = req.points[i].params;
      const auto p = oe.predict(at);
      cp.emulator_mean = p.mean;
      cp.emulator_sd = std::sqrt(p.latent_var);
      cp.simulated_mean = it->second.mean;
      cp.replicates = it->second.replicates;
      cp.simulated_se = std::isfinite(it->second.std_error) && it->second.replicates > 1
                            ? it->second.std_error
                            : std::sqrt(p.sim_var / std::max(1, it->second.replicates));
      cp.z = (cp.simulated_mean - cp.emulator_mean) / std::sqrt(p.latent_var + cp.simulated_se * cp.simulated_se);
      if (std::isfinite(cp.z)) {
        const size_t k = static_cast<size_t>(wants[i].model);
        z2[k] += cp.z * cp.z, ++nz[k];
        auto& sz = signed_z[k][oe.observable];
        sz.first += cp.z, ++sz.second;
      }
      out.points.push_back(cp);
    }
  }
  // Consistent when, for each model, the z's scatter as they should (chi-square p >= 0.01)
  // and no observable is off to one side (its summed z, Bonferroni over observables): a
  // bias a few points share is what an emulator's extrapolation looks like.
  out.z_rms = nz[0] > 0 ? std::sqrt(z2[0] / nz[0]) : kNan;
  if (base_index > 0) out.base_z_rms = nz[base_index] > 0 ? std::sqrt(z2[base_index] / nz[base_index]) : kNan;
  out.consistent = nz[0] > 0;
  for (size_t k = 0; k < models.size(); ++k) {
    if (nz[k] == 0) continue;
    const double p = chi_square_sf(z2[k], nz[k]);
    if (p < kResidualLevel) {
      out.consistent = false;
      out.disagreements.push_back(std::string(k == 0 ? "chosen" : "base") + " model: chi2 " + fmt(z2[k], 3) + " on " +
                                  std::to_string(nz[k]) + " points, p " + fmt(p, 2));
    }
    for (const auto& [obs, sz] : signed_z[k]) {
      const double t = sz.first / std::sqrt(static_cast<double>(sz.second));
      const double p_bias = std::erfc(std::abs(t) / std::sqrt(2.0));  // two-sided
      if (p_bias < kResidualLevel / static_cast<double>(signed_z[k].size())) {
        out.consistent = false;
        out.disagreements.push_back(std::string(k == 0 ? "chosen" : "base") + " model: " + obs + " off to one side (mean z " +
                                    fmt(sz.first / sz.second, 3) + " over " + std::to_string(sz.second) + " points, p " +
                                    fmt(p_bias, 2) + ")");
      }
    }
  }
  return out;
}

nlohmann::json Confirmation::to_json() const {
  using nlohmann::json;
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  json pts = json::array();
  for (const auto& p : points)
    pts.push_back({{"model", p.model}, {"moisture_pct", p.moisture_pct}, {"experiment", p.experiment}, {"observable", p.observable},
                   {"rps", num(p.rps)}, {"emulator_mean", num(p.emulator_mean)}, {"emulator_sd", num(p.emulator_sd)},
                   {"simulated_mean", num(p.simulated_mean)}, {"simulated_se", num(p.simulated_se)},
                   {"replicates", p.replicates}, {"z", num(p.z)}});
  return {{"runs", runs},          {"points", pts},           {"z_rms", num(z_rms)},
          {"base_z_rms", num(base_z_rms)}, {"consistent", consistent}, {"disagreements", disagreements},
          {"note", note}};
}

std::string Confirmation::text() const {
  std::ostringstream s;
  s << "\nConfirmation on the DEM at the fitted points (" << runs << " runs):\n";
  s << "  model  moisture  experiment     observable           emulator          DEM               z\n";
  for (const auto& p : points) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "  %-5s  %-8s  %-13s  %-19s  %-8s +- %-6s %-8s +- %-6s %s\n", p.model.c_str(),
                  fmt(p.moisture_pct).c_str(),
                  p.experiment.c_str(), p.observable.c_str(), fmt(p.emulator_mean).c_str(), fmt(p.emulator_sd, 2).c_str(),
                  fmt(p.simulated_mean).c_str(), fmt(p.simulated_se, 2).c_str(), fmt(p.z, 2).c_str());
    s << buf;
  }
  s << "  z-RMS " << fmt(z_rms, 3) << " at the chosen model's points"
    << (std::isfinite(base_z_rms) ? ", " + fmt(base_z_rms, 3) + " at the base model's (the decision's other side)" : "")
    << ": "
    << (consistent ? "the emulator holds where the decision was made"
                   : "the emulator and the DEM disagree here: rebuild the emulator with more points before trusting the decision")
    << (note.empty() ? "" : " (" + note + ")") << "\n";
  for (const auto& d : disagreements) s << "    " << d << "\n";
  return s.str();
}


Result<WavesReport> run_emulator_waves(const Dataset& ds, const EmulatorData& start, Simulator& sim,
                                       const EmulatorLoopOptions& o, const WaveOptions& w) {
  if (w.max_waves < 0 || w.max_waves > 20) return invalid_argument("max_waves", "must be 0..20");
  if (w.runs_per_wave < 1 || w.runs_per_wave > 1000) return invalid_argument("runs_per_wave", "must be 1..1000");
  if (w.run_budget < 0 || w.run_budget > 10000) return invalid_argument("run_budget", "must be 0..10000");
  if (!(w.sd_ratio > 0 && w.sd_ratio <= 10)) return invalid_argument("sd_ratio", "must lie in (0, 10]");
  WavesReport out;
  out.grown = start;
  std::set<std::tuple<int, ParamMap, std::uint64_t>> have;
  for (const auto& r : out.grown.runs)
    if (r.point == 0) have.insert({static_cast<int>(r.experiment), r.params, r.seed});
  for (int k = 1;; ++k) {
    auto em = Emulator::fit(out.grown);
    if (!em.ok()) return em.error();
    auto rep = run_emulator_loop(ds, *em, o);
    if (!rep.ok()) return rep.error();
    Wave wave;
    wave.index = k;
    wave.verdict = rep->verdict;
    wave.verdict_reason = rep->verdict_reason;
    wave.term = rep->final_model.term;
    for (const auto& oe : em->observables()) wave.emulator_points = std::max<double>(wave.emulator_points, oe.points);
    // How sure the emulator is where this decision was made: both models' rows.
    double ratio = 0;
    for (const EmulatorFit* fit : {&rep->base, &rep->final_model})
      for (const auto& r : fit->rows)
        if (r.uncertainty > 0 && std::isfinite(r.predicted_sd) && r.observable != "adhesion_force_n")
          ratio = std::max(ratio, r.predicted_sd / r.uncertainty);
    wave.max_sd_ratio = ratio;
    out.report = *rep;
    const bool held = out.waves.size() >= 1 && out.waves.back().verdict == wave.verdict &&
                      out.waves.back().term == wave.term;
    const int left = w.run_budget - out.runs;
    if (held && ratio < w.sd_ratio) out.stop_reason = "converged";
    else if (k > w.max_waves) out.stop_reason = "wave limit";
    else if (left <= 0) out.stop_reason = "run budget";
    if (!out.stop_reason.empty()) {
      out.waves.push_back(wave);
      break;
    }
    const std::uint64_t seed = w.first_seed + static_cast<std::uint64_t>(k - 1);
    // The serious candidates: those the history match leaves a plausible value, each run
    // at its best fit too, so that the emulator learns where every rival decision lies.
    std::vector<const EmulatorFit*> rivals;
    for (size_t c = 0; c < rep->terms.size() && c < rep->candidate_fits.size(); ++c) {
      const TermScore& t = rep->terms[c];
      if (t.term == rep->final_model.term) continue;
      if (!(t.plausible_share > 0)) {
        wave.ruled_out.push_back(t.term);
        continue;
      }
      rivals.push_back(&rep->candidate_fits[c]);
      wave.candidates_run.push_back(t.term);
    }
    auto conf = confirm_on_simulator(*rep, *em, ds, sim, {seed}, std::min(w.runs_per_wave, left), rivals);
    if (!conf.ok()) return conf.error();
    wave.runs = conf->runs;
    wave.z_rms = conf->z_rms;
    wave.base_z_rms = conf->base_z_rms;
    wave.consistent = conf->consistent;
    wave.disagreements = conf->disagreements;
    out.runs += conf->runs;
    const std::string origin = w.label + " / wave " + std::to_string(k);
    for (const auto& run : conf->simulated) {
      EmulatorRun r;
      r.experiment = run.experiment;
      r.point = 0;
      r.seed = seed;
      r.params = run.inputs;
      r.state = "succeeded";
      r.observables = run.observables;
      r.physics_version = out.grown.physics_version;
      r.added = origin;
      if (!have.insert({static_cast<int>(r.experiment), r.params, r.seed}).second) continue;  // both models' point
      EmulatorData trial = out.grown;
      trial.runs.push_back(r);
      if (auto st = check_emulator(trial); !st.ok()) {
        out.notes.push_back("wave " + std::to_string(k) + ": a " + std::string(experiment_name(r.experiment)) +
                            " run not added (" + st.error().field + ": " + st.error().message + ")");
        continue;
      }
      out.grown.runs.push_back(std::move(r));
      ++out.added_runs;
    }
    out.waves.push_back(wave);
  }
  return out;
}

nlohmann::json WavesReport::to_json() const {
  using nlohmann::json;
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  json ws = json::array();
  for (const auto& w : waves)
    ws.push_back({{"wave", w.index}, {"verdict", w.verdict}, {"verdict_reason", w.verdict_reason}, {"term", w.term},
                  {"emulator_points", w.emulator_points}, {"max_sd_over_u", num(w.max_sd_ratio)}, {"runs", w.runs},
                  {"dem_vs_emulator_z_rms", num(w.z_rms)}, {"dem_vs_emulator_base_z_rms", num(w.base_z_rms)},
                  {"consistent", w.consistent}, {"disagreements", w.disagreements},
                  {"candidates_run", w.candidates_run}, {"ruled_out", w.ruled_out}});
  return {{"waves", ws}, {"stop_reason", stop_reason}, {"runs", runs}, {"added_runs", added_runs}, {"notes", notes}};
}

std::string WavesReport::text() const {
  std::ostringstream s;
  s << "\nWaves (decide on the emulator, run the DEM at the decision's points, add them, decide again):\n";
  s << "  wave  emulator points  verdict          term                  max sd/u  DEM runs  DEM vs emulator z-RMS\n";
  for (const auto& w : waves) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "  %-4d  %-15s  %-15s  %-20s  %-8s  %-8d  %s\n", w.index, fmt(w.emulator_points).c_str(),
                  w.verdict.c_str(), w.term.empty() ? "-" : w.term.c_str(), fmt(w.max_sd_ratio, 3).c_str(), w.runs,
                  w.runs > 0 ? (fmt(w.z_rms, 3) + (std::isfinite(w.base_z_rms) ? " (base " + fmt(w.base_z_rms, 3) + ")" : "") +
                                (w.consistent ? "" : ", disagree"))
                                   .c_str()
                             : "-");
    s << buf;
  }
  for (const auto& w : waves) {
    if (w.runs == 0) continue;
    auto list = [](const std::vector<std::string>& v) {
      std::string t;
      for (const auto& x : v) t += (t.empty() ? "" : ", ") + x;
      return t.empty() ? std::string("none") : t;
    };
    s << "  wave " << w.index << ": also ran the rival candidates " << list(w.candidates_run)
      << "; ruled out by the history match (no value with max |z| <= 3): " << list(w.ruled_out) << "\n";
  }
  s << "  stopped: " << stop_reason << " (" << runs << " DEM runs, " << added_runs << " added to the emulator)\n";
  for (const auto& n : notes) s << "  " << n << "\n";
  return s.str();
}

}  // namespace dem::loop
