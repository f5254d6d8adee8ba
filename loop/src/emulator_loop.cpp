#include "dem/loop/emulator_loop.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <tuple>

#include "dem/loop/significance.hpp"

namespace dem::loop {
namespace {

constexpr double kProfile95 = 3.84;  // chi-square(1) 95 % point: the profile interval
constexpr int kCoarse = 9;           // grid points before the golden-section refinement
constexpr int kGolden = 14;
constexpr int kLawRounds = 3;        // coordinate-descent rounds of a moisture law's two ends
constexpr int kLawGrid = 33;
constexpr double kLog2Pi = 1.8378770664093453;  // log(2 pi), of a Gaussian density
// The chi-square p below which residuals are too large for the stated uncertainties: the base
// model is then not sufficient, and a term whose fit leaves them so is not named.
constexpr double kResidualLevel = 0.01;

// Whether a chi-square on dof degrees of freedom is consistent with the uncertainties (with no
// degree of freedom left there is nothing to test).
bool residual_consistent(double chi2, int dof) { return dof <= 0 || chi_square_sf(chi2, dof) >= kResidualLevel; }

double chi_square_of(const std::vector<double>& y, const std::vector<double>& mu, const std::vector<double>& sd) {
  double chi2 = 0;
  for (size_t i = 0; i < y.size(); ++i) chi2 += (y[i] - mu[i]) * (y[i] - mu[i]) / (sd[i] * sd[i]);
  return chi2;
}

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
    if (in.param == "adhesion_force") at[in.param] = f;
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
      const double var = rows_[i].u * rows_[i].u + p.latent_var;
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
      s[i] = std::sqrt(rows_[i].u * rows_[i].u + p.latent_var);
    }
    return s;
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
          ? "an added term's own moisture law (linear in moisture, two values) is tested against its constant"
          : "an added term's own moisture law is not testable here: it needs 3 or more levels and more rows than "
            "the adhesions + 2");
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
    out.nll = f.nll;
    out.n = n;
    out.k = used_levels + (t.param.empty() ? 0 : t.law ? 2 : 1);
    const auto mu = prob.means(t, f), sd = prob.sds(t, f);
    double z2 = 0;
    for (size_t i = 0; i < rows.size(); ++i) {
      RowPrediction rp = row_info[i];
      rp.predicted = rows[i].family == Family::kAdhesion ? std::pow(10.0, mu[i]) : mu[i];
      rp.predicted_sd = std::sqrt(std::max(0.0, sd[i] * sd[i] - rows[i].u * rows[i].u));
      rp.z = (y[i] - mu[i]) / sd[i];
      z2 += rp.z * rp.z;
      out.rows.push_back(rp);
    }
    out.z_rms = std::sqrt(z2 / n);
    return out;
  };

  const Term base_term;
  const Fit base = prob.fit(base_term, y);
  rep.base = describe(base_term, base, "base");
  std::vector<Fit> fits;
  for (size_t c = 0; c < terms.size(); ++c) {
    fits.push_back(prob.fit(terms[c], y));
    TermScore s;
    s.term = terms[c].param;
    s.off = terms[c].off;
    s.value = fits[c].phi;
    s.lr = std::max(0.0, 2 * (base.nll - fits[c].nll));
    // Profile interval: the profile on a grid and at the optimum (0 there), walked out
    // from the optimum to the first point above 3.84 on each side, interpolated linearly.
    constexpr int kProfile = 25;
    std::vector<std::pair<double, double>> prof = {{s.value, 0.0}};
    for (int k = 0; k < kProfile; ++k) {
      const double x = terms[c].lo + (terms[c].hi - terms[c].lo) * k / (kProfile - 1);
      if (x != s.value) prof.push_back({x, std::max(0.0, 2 * (prob.fit_at(terms[c], x, y).nll - fits[c].nll))});
    }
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
    s.off_excluded = 2 * (prob.fit_at(terms[c], terms[c].off, y).nll - fits[c].nll) > kProfile95;
    s.power_size = term_inputs[c] ? power_size(*term_inputs[c]) : std::min(terms[c].hi, terms[c].off + 0.5);
    rep.terms.push_back(s);
  }

  // The null distribution: datasets from the fitted base model, every model refitted.
  const auto mu0 = prob.means(base_term, base), sd0 = prob.sds(base_term, base);
  Term final_term;                // the chosen model's term ("" = base), its law's upper end
  double final_phi_hi = kNan;
  auto max_lr_of = [&](const std::vector<double>& yy, int* argmax, std::vector<double>* each) {
    const double nll0 = prob.fit(base_term, yy).nll;
    double best = -1;
    for (size_t c = 0; c < terms.size(); ++c) {
      const double lr = std::max(0.0, 2 * (nll0 - prob.fit(terms[c], yy).nll));
      if (each) (*each)[c] = lr;
      if (lr > best) {
        best = lr;
        if (argmax) *argmax = static_cast<int>(c);
      }
    }
    return std::max(best, 0.0);
  };
  auto draw = [&](const std::vector<double>& mu, const std::vector<double>& sd, std::uint64_t stream) {
    std::mt19937_64 rng(stream);
    std::normal_distribution<double> z;
    std::vector<double> yy(mu.size());
    for (size_t i = 0; i < mu.size(); ++i) yy[i] = mu[i] + sd[i] * z(rng);
    return yy;
  };
  if (!terms.empty()) {
    std::vector<double> null_max(static_cast<size_t>(o.bootstrap));
    std::vector<std::vector<double>> null_each(static_cast<size_t>(o.bootstrap), std::vector<double>(terms.size()));
#pragma omp parallel for schedule(dynamic)
    for (int b = 0; b < o.bootstrap; ++b) {
      const auto yy = draw(mu0, sd0, o.seed * 1000003ULL + static_cast<std::uint64_t>(b));
      null_max[static_cast<size_t>(b)] = max_lr_of(yy, nullptr, &null_each[static_cast<size_t>(b)]);
    }
    int best = 0;
    for (size_t c = 0; c < terms.size(); ++c) {
      int above = 0;
      for (int b = 0; b < o.bootstrap; ++b) above += null_each[static_cast<size_t>(b)][c] >= rep.terms[c].lr;
      rep.terms[c].p_value = (1.0 + above) / (o.bootstrap + 1.0);
      if (rep.terms[c].lr > rep.terms[static_cast<size_t>(best)].lr) best = static_cast<int>(c);
    }
    rep.max_lr = rep.terms[static_cast<size_t>(best)].lr;
    int above = 0;
    for (double v : null_max) above += v >= rep.max_lr;
    rep.p_family = (1.0 + above) / (o.bootstrap + 1.0);
    auto sorted = null_max;
    std::sort(sorted.begin(), sorted.end());
    rep.critical_lr = sorted[std::min(sorted.size() - 1, static_cast<size_t>(std::ceil((1 - o.significance) * o.bootstrap)))];

    auto& chosen = rep.terms[static_cast<size_t>(best)];
    if (rep.p_family < o.significance && chosen.off_excluded) {
      chosen.added = true;
      // A rival within 2 of the chosen LR (a likelihood ratio of e below) fits the data
      // about as well: the data do not tell the two apart, and the report says so.
      for (const auto& t : rep.terms)
        if (&t != &chosen && std::isfinite(t.lr) && t.lr > chosen.lr - 2.0)
          chosen.note += (chosen.note.empty() ? "" : "; ") + t.term + " fits almost as well (LR " + fmt(t.lr, 3) +
                         " against " + fmt(chosen.lr, 3) + "): these data hardly tell them apart";
    } else {
      chosen.note = rep.p_family >= o.significance ? "the largest LR is not significant over the candidates"
                                                   : "its interval does not exclude the off value";
    }

    // The decision's false-positive rate and each term's power on this design.
    if (o.power_datasets > 0) {
      // The whole rule, as on the data: significant, and the term's fit consistent with the
      // uncertainties (a term that leaves the residual too large is not added; below).
      auto adds = [&](const std::vector<double>& yy, int* arg) {
        if (!(max_lr_of(yy, arg, nullptr) > rep.critical_lr)) return false;
        const Term& t = terms[static_cast<size_t>(*arg)];
        const Fit f = prob.fit(t, yy);
        return residual_consistent(chi_square_of(yy, prob.means(t, f), prob.sds(t, f)), n - used_levels - 1);
      };
      int fp = 0;
#pragma omp parallel for schedule(dynamic) reduction(+ : fp)
      for (int k = 0; k < o.power_datasets; ++k) {
        const auto yy = draw(mu0, sd0, (o.seed + 7919) * 1000003ULL + static_cast<std::uint64_t>(k));
        int arg = -1;
        fp += adds(yy, &arg);
      }
      rep.false_positive_rate = static_cast<double>(fp) / o.power_datasets;
      for (size_t c = 0; c < terms.size(); ++c) {
        Fit truth = base;
        truth.phi = rep.terms[c].power_size;
        const auto mu = prob.means(terms[c], truth), sd = prob.sds(terms[c], truth);
        int hits = 0;
#pragma omp parallel for schedule(dynamic) reduction(+ : hits)
        for (int k = 0; k < o.power_datasets; ++k) {
          const auto yy = draw(mu, sd, (o.seed + 104729 + c) * 1000003ULL + static_cast<std::uint64_t>(k));
          int arg = -1;
          hits += adds(yy, &arg) && arg == static_cast<int>(c);
        }
        rep.terms[c].power = static_cast<double>(hits) / o.power_datasets;
      }
    }
    Term final_term_of_family = terms[static_cast<size_t>(best)];
    Fit final_fit = fits[static_cast<size_t>(best)];
    // The added term's own moisture law, where the data can carry two values of it.
    // (The coarse-graining exponent is a law of size, not of moisture: it has none.)
    if (chosen.added && law_testable && chosen.term != kAdhesionExponentTerm) {
      Term law = final_term_of_family;
      law.law = true;
      const LawFit observed = prob.fit_law(law, y);
      const Fit lf = prob.fit_at(law, observed.lo, y, nullptr, observed.hi);
      chosen.law_tested = true;
      chosen.law_lo_value = observed.lo;
      chosen.law_hi_value = observed.hi;
      chosen.law_lr = std::max(0.0, 2 * (observed.nll_constant - observed.nll_law));
      const auto mu1 = prob.means(final_term_of_family, final_fit), sd1 = prob.sds(final_term_of_family, final_fit);
      int above = 0;
#pragma omp parallel for schedule(dynamic) reduction(+ : above)
      for (int b = 0; b < o.bootstrap; ++b) {
        const auto yy = draw(mu1, sd1, (o.seed + 15485863) * 1000003ULL + static_cast<std::uint64_t>(b));
        const LawFit f = prob.fit_law(law, yy);
        above += 2 * (f.nll_constant - f.nll_law) >= chosen.law_lr;
      }
      chosen.law_p = (1.0 + above) / (o.bootstrap + 1.0);
      if (chosen.law_p < o.significance) {
        chosen.law_added = true;
        final_term_of_family = law;
        final_fit = lf;
      }
    }
    // A significant term that still leaves the residual too large for the uncertainties is
    // not named: one term at a time cannot tell one of several effects from a stand-in for
    // an effect the candidates lack (measured: a bump in alpha alone was given to the
    // friction in 14 of 15 known-world datasets), so the residual is called unexplained and
    // the term reported as the best partial candidate.
    if (chosen.added) {
      const EmulatorFit with = describe(final_term_of_family, final_fit, "");
      const int dof_with = n - with.k;
      const double chi2_with = with.z_rms * with.z_rms * n;
      if (!residual_consistent(chi2_with, dof_with)) {
        chosen.added = false;
        chosen.partial = true;
        const double span = final_term_of_family.hi - final_term_of_family.lo;
        const bool pinned = chosen.lo <= final_term_of_family.lo + 1e-3 * span ||
                            chosen.hi >= final_term_of_family.hi - 1e-3 * span;
        chosen.note = "it reduces the residual (LR " + fmt(chosen.lr, 3) + ", bootstrap p " + fmt(rep.p_family, 2) +
                      (chosen.law_added ? ", with its own moisture law" : "") + ") but leaves chi2 " +
                      fmt(chi2_with) + " on " + std::to_string(dof_with) +
                      " dof: it is one of several effects, or stands in for one the candidates lack" +
                      (pinned ? " (its interval runs to the bound of the emulator's range, " + fmt(chosen.lo) +
                                    " .. " + fmt(chosen.hi) + ", as a stand-in's does)"
                              : "");
      }
    }
    if (chosen.added) {
      rep.final_model = describe(final_term_of_family, final_fit,
                                 "base + " + chosen.term + (chosen.law_added ? " (its own moisture law)" : ""));
      final_term = final_term_of_family;
      final_phi_hi = final_fit.phi_hi;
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
    auto score = [&](const Term& t, double phi) {
      Fit f = prob.fit_at(t, phi, y, &mask, final_phi_hi);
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
    cp.z_rms_base = score(Term{}, 0.0);
    cp.z_rms_final = final_term.param.empty() ? cp.z_rms_base : score(final_term, rep.final_model.term_value);
    cp.n = n_other;
    if (cp.n > 0) rep.cross.push_back(cp);
  }

  // Verdict: a term added; else the base model suffices when its residual is consistent
  // with the stated uncertainties (chi-square, p >= 0.01), or the residual is unexplained.
  const bool added = std::any_of(rep.terms.begin(), rep.terms.end(), [](const TermScore& s) { return s.added; });
  const int dof = n - used_levels;
  const double chi2 = rep.base.z_rms * rep.base.z_rms * n;
  const double p_fit = dof > 0 ? chi_square_sf(chi2, dof) : 1.0;
  std::ostringstream c;
  const int dof_final = n - rep.final_model.k;
  const double chi2_final = rep.final_model.z_rms * rep.final_model.z_rms * n;
  const double p_final = dof_final > 0 ? chi_square_sf(chi2_final, dof_final) : 1.0;
  if (added) {
    const auto& s = *std::find_if(rep.terms.begin(), rep.terms.end(), [](const TermScore& t) { return t.added; });
    rep.verdict = "term_added";  // a term that left the residual too large was not added
    c << "Added " << s.term << " = " << fmt(s.value) << " (95 % profile interval " << fmt(s.lo) << " .. " << fmt(s.hi)
      << ", off value " << fmt(s.off) << " excluded): LR " << fmt(s.lr) << ", bootstrap p over the " << terms.size()
      << " candidates " << fmt(rep.p_family) << "."
      << (std::isfinite(rep.base_heldout.z_rms) && std::isfinite(rep.final_heldout.z_rms)
              ? " Held-out z-RMS " + fmt(rep.base_heldout.z_rms) + " -> " + fmt(rep.final_heldout.z_rms) + "."
              : "")
      << (s.law_added ? " It follows its own moisture law: " + fmt(s.law_lo_value) + " at " + fmt(levels.front()) +
                            " % -> " + fmt(s.law_hi_value) + " at " + fmt(levels.back()) + " % (LR " + fmt(s.law_lr) +
                            " against the constant, bootstrap p " + fmt(s.law_p, 2) + ")."
                      : "")
      << " Fitted z-RMS " << fmt(rep.base.z_rms) << " -> "
      << fmt(rep.final_model.z_rms) << " (chi2 " << fmt(chi2_final) << " on " << dof_final << " dof, p "
      << fmt(p_final, 2) << ")."
      << (s.note.empty() ? "" : " Note: " + s.note + ".");
    if (!rep.final_model.clamped_levels.empty()) {
      c << " Its wall adhesion is held at the emulator's bound at";
      for (size_t i = 0; i < rep.final_model.clamped_levels.size(); ++i)
        c << (i ? ", " : " ") << fmt(rep.final_model.clamped_levels[i]) << " %";
      c << ": the model asks for more than the emulator covers there.";
    }
  } else if (dof <= 0) {
    // As many rows as adhesions: the base model meets every row it can reach, so only a
    // level whose adhesion sits at the emulator's bound leaves a residual, and the data
    // can neither confirm the model nor call for a term.
    const double log_lo = std::log10(adhesion->lo), log_hi = std::log10(adhesion->hi);
    std::vector<std::string> bounded;
    for (size_t i = 0; i < rep.base.levels.size(); ++i) {
      const double a = rep.base.log10_adhesion[i];
      if (std::isfinite(a) && (a >= log_hi - 1e-3 || a <= log_lo + 1e-3))
        bounded.push_back(fmt(rep.base.levels[i]) + " %");
    }
    // A level at its bound has no adhesion left free: its rows are tested as they stand.
    if (!bounded.empty() && !residual_consistent(chi2, n)) {
      rep.verdict = "unexplained";
      c << "Unexplained: at ";
      for (size_t i = 0; i < bounded.size(); ++i) c << (i ? ", " : "") << bounded[i];
      c << " the measurements lie beyond what the base model reaches within the emulator's adhesion range ("
        << fmt(adhesion->lo) << " .. " << fmt(adhesion->hi) << " N; fitted z-RMS " << fmt(rep.base.z_rms)
        << "), and with " << n << " rows over " << used_levels
        << " levels no term could be tested. An emulator over a wider range, or more rows per level, is needed.";
    } else {
      rep.verdict = "not_testable";
      c << "Not testable: " << n << " predicted rows over " << used_levels
        << " moisture levels leave the base model no degrees of freedom (it fits them by construction), so the "
           "data can neither confirm it nor call for a term. More rows per level (another observable, the "
           "feeders' alpha, replicates) are needed.";
    }
  } else if (p_fit >= kResidualLevel) {
    rep.verdict = "base_sufficient";
    c << "The base model suffices: its residual is consistent with the uncertainties (chi2 " << fmt(chi2) << " on "
      << dof << " dof, p " << fmt(p_fit, 2) << ") and no candidate improves it significantly.";
  } else {
    rep.verdict = "unexplained";
    c << "Unexplained: the base model's residual is too large for the uncertainties (chi2 " << fmt(chi2) << " on "
      << dof << " dof, p " << fmt(p_fit, 2) << ") and no candidate term explains it"
      << (terms.empty() ? " (none could be tested)."
          : std::any_of(rep.terms.begin(), rep.terms.end(), [](const TermScore& t) { return t.partial; })
              ? "."
              : " significantly.");
    for (const auto& t : rep.terms)
      if (t.partial) c << " The best candidate, " << t.term << ", is not named: " << t.note << ".";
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
                      {"predicted_sd", r.predicted_sd}, {"z", r.z}});
    json adh = json::array();
    for (size_t i = 0; i < f.levels.size(); ++i)
      adh.push_back({{"moisture_pct", f.levels[i]},
                     {"adhesion_force_n", std::isfinite(f.log10_adhesion[i]) ? json(std::pow(10.0, f.log10_adhesion[i]))
                                                                              : json(nullptr)}});
    return json{{"label", f.label}, {"term", f.term},
                {"term_value", std::isfinite(f.term_value) ? json(f.term_value) : json(nullptr)},
                {"term_law", f.term_law}, {"term_values", f.term_values}, {"clamped_levels", f.clamped_levels},
                {"adhesion", adh}, {"nll", f.nll}, {"n", f.n}, {"k", f.k}, {"z_rms", f.z_rms}, {"rows", rows}};
  };
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  json terms_j = json::array();
  for (const auto& t : terms)
    terms_j.push_back({{"term", t.term}, {"off", t.off}, {"value", num(t.value)}, {"lo", num(t.lo)}, {"hi", num(t.hi)},
                       {"off_excluded", t.off_excluded}, {"lr", num(t.lr)}, {"p_value", num(t.p_value)},
                       {"power", num(t.power)}, {"power_size", num(t.power_size)}, {"added", t.added},
                       {"note", t.note}, {"partial", t.partial}, {"law_tested", t.law_tested}, {"law_added", t.law_added},
                       {"law_lo_value", num(t.law_lo_value)}, {"law_hi_value", num(t.law_hi_value)},
                       {"law_lr", num(t.law_lr)}, {"law_p", num(t.law_p)},
                       {"heldout", {{"rows", t.heldout.rows}, {"lpd", num(t.heldout.lpd)}, {"z_rms", num(t.heldout.z_rms)}}}});
  auto held_j = [&](const HeldOut& h) { return json{{"rows", h.rows}, {"lpd", num(h.lpd)}, {"z_rms", num(h.z_rms)}}; };
  json cross_j = json::array();
  for (const auto& c : cross)
    cross_j.push_back({{"fitted_on", c.fitted_on}, {"predicted", c.predicted}, {"n", c.n},
                       {"z_rms_base", num(c.z_rms_base)}, {"z_rms_final", num(c.z_rms_final)}});
  return {{"dataset", dataset},     {"emulator", emulator},         {"preflight", preflight},
          {"not_predicted", not_predicted}, {"base", fit_json(base)}, {"final_model", fit_json(final_model)},
          {"terms", terms_j},       {"max_lr", num(max_lr)},        {"p_family", num(p_family)},
          {"critical_lr", num(critical_lr)}, {"false_positive_rate", num(false_positive_rate)},
          {"heldout_base", held_j(base_heldout)}, {"heldout_final", held_j(final_heldout)},
          {"cross_prediction", cross_j}, {"verdict", verdict},       {"conclusion", conclusion},
          {"wall_s", wall_s}};
}

std::string EmulatorLoopReport::text() const {
  std::ostringstream s;
  s << "Loop on emulator " << emulator << " (a reduced model of the DEM: see its error table), dataset " << dataset
    << "\n\nPre-flight:\n";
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
        << fmt(t.law_hi_value) << " at the highest, LR against the constant " << fmt(t.law_lr) << ", bootstrap p "
        << fmt(t.law_p, 2) << (t.law_added ? "  ADOPTED" : "  (the constant is kept)") << "\n";
  if (std::isfinite(p_family))
    s << "  family: max LR " << fmt(max_lr) << ", bootstrap p " << fmt(p_family, 3) << ", critical LR " << fmt(critical_lr)
      << "; false-positive rate of this decision on null datasets " << fmt(false_positive_rate, 2) << "\n";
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
  s << "\nVerdict: " << verdict << ". " << conclusion << "\n";
  return s.str();
}

Result<Confirmation> confirm_on_simulator(const EmulatorLoopReport& rep, const Emulator& em, const Dataset& ds,
                                          Simulator& sim, std::vector<std::uint64_t> seeds, int max_runs) {
  if (seeds.empty()) return invalid_argument("seeds", "at least one seed");
  if (max_runs < 1) return invalid_argument("max_runs", "at least one run");
  const auto& data = em.data();
  // The decision compares two models when a term was added: both must stand where the
  // emulator holds (an emulator biased at the base model's points makes a term look needed).
  std::vector<const EmulatorFit*> models = {&rep.final_model};
  if (!rep.final_model.term.empty()) models.push_back(&rep.base);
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
    // An even share of the run limit per model, the chosen one first.
    const size_t share = std::max<size_t>(1, static_cast<size_t>(max_runs) / models.size());
    size_t left = static_cast<size_t>(max_runs);
    for (auto& w : per_model) {
      w.resize(std::min({w.size(), share, left}));
      left -= w.size();
    }
    out.note = "only " + std::to_string(max_runs) + " of " + std::to_string(total) + " points run (the run limit)";
  }
  std::vector<Want> wants;
  for (const auto& w : per_model) wants.insert(wants.end(), w.begin(), w.end());
  SimRequest req;
  req.seeds = seeds;
  req.stage = "confirmation";
  for (const auto& w : wants) {
    const auto& fit = *models[static_cast<size_t>(w.model)];
    SimPoint p;
    p.experiment = w.e;
    const auto inputs = data.inputs_of(w.e);
    const double term_here = fit.term_values.empty() ? fit.term_value : fit.term_values[static_cast<size_t>(w.level)];
    p.params = model_inputs(data, inputs, fit.log10_adhesion[static_cast<size_t>(w.level)], fit.term, term_here,
                            std::isfinite(w.rps) ? w.rps : 0.8);
    if (w.e == Experiment::kRepose) p.params.erase("rps");
    for (const auto& [k, v] : data.fixed_params) p.params.emplace(k, v);
    p.options = data.fixed_options;
    if (p.params.count("rolling_friction") && !p.options.count("rolling_model")) p.options["rolling_model"] = "epsd";
    if (p.params.count("size_spread") && !p.options.count("size_distribution")) p.options["size_distribution"] = "lognormal";
    req.points.push_back(p);
  }
  auto res = sim.evaluate(req);
  if (!res.ok()) return res.error();
  out.runs = static_cast<int>(wants.size() * seeds.size());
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
      cp.model = wants[i].model == 0 ? "final" : "base";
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
  if (models.size() > 1) out.base_z_rms = nz[1] > 0 ? std::sqrt(z2[1] / nz[1]) : kNan;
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

}  // namespace dem::loop
