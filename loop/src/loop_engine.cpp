// The loop's engine: design, surrogates, fits, held-out scores, diagnosis, candidates.
// Conventions:
//  - normalised coordinates: s in [0, 1] is log10(adhesion) between the bounds of
//    LoopOptions, t_c in [0, 1] is candidate c's value between its lo and hi;
//  - a record's coordinate vector is [s, t_0, ..., t_{C-1}], with t_c at the
//    candidate's base value when the term is off;
//  - a model with active terms S is predicted from the records whose inactive
//    coordinates are all at base, by one GP per (experiment, observable) over (s, t_S).
#include "dem/loop/loop.hpp"
#include "dem/loop/significance.hpp"
#include "dem/loop/surrogate.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <numeric>
#include <set>
#include <sstream>

namespace dem::loop {

std::vector<Candidate> default_candidates() {
  return {
      {"rolling_resistance", "rolling_friction", false, 0.0, 0.3, 0.0, "-", {{"rolling_model", "epsd"}},
       "rolling resistance mu_r (EPSD, Ai et al. 2011): steeper heaps at little change of packing"},
      {"liquid_bridges", "liquid_bridge_volume", false, 0.0, 2e-15, 0.0, "m^3", {},
       "capillary liquid bridges (Willett et al. 2000), volume per bridge"},
      {"wall_adhesion", "wall_adhesion_ratio", true, 0.0, 4.0, 1.0, "-", {},
       "particle-wall adhesion as a multiple of the particle-particle adhesion"},
      {"moisture_friction", "friction_pp", false, 0.2, 0.8, 0.36, "-", {},
       "particle-particle Coulomb friction (moisture-dependent when fitted linear in moisture)"},
      // Up to 0.2: the clipped lognormal spans median x e^(+-3 sigma), and at the coarse
      // presets a wider one puts particles larger than the feeder's channel (13.5 mm deep).
      {"size_distribution", "size_spread", false, 0.0, 0.2, 0.0, "-", {{"size_distribution", "lognormal"}},
       "lognormal size distribution, sigma of ln d"},
  };
}

std::string_view form_name(Form f) { return f == Form::kConstant ? "constant" : "linear in moisture"; }

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kBaseTol = 1e-9;

struct Record {
  SimPoint point;
  Eigen::VectorXd coords;
  SimOutcome outcome;
};

struct LmResult {
  std::vector<double> x;
  double cost = 0;
};

// Projected Levenberg-Marquardt (Marquardt 1963) on box bounds: a step that leaves the
// box is clipped to it. Small problems (<= ~10 parameters), forward-difference Jacobian.
LmResult levenberg_marquardt(const std::function<void(const std::vector<double>&, Eigen::VectorXd&)>& resid,
                             std::vector<double> x, const std::vector<double>& lo, const std::vector<double>& hi,
                             int max_iter = 60) {
  const int p = static_cast<int>(x.size());
  Eigen::VectorXd r, rt;
  resid(x, r);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  Eigen::MatrixXd jac(r.size(), p);
  for (int it = 0; it < max_iter && p > 0; ++it) {
    for (int j = 0; j < p; ++j) {
      std::vector<double> xh = x;
      double h = 1e-5 * std::max(1.0, hi[j] - lo[j]);
      if (xh[j] + h > hi[j]) h = -h;
      xh[j] += h;
      resid(xh, rt);
      jac.col(j) = (rt - r) / h;
    }
    const Eigen::MatrixXd jtj = jac.transpose() * jac;
    const Eigen::VectorXd g = jac.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 12; ++tries) {
      Eigen::MatrixXd a = jtj;
      for (int j = 0; j < p; ++j) a(j, j) += lambda * (jtj(j, j) + 1e-9);
      const Eigen::VectorXd step = a.ldlt().solve(-g);
      std::vector<double> xn = x;
      for (int j = 0; j < p; ++j) xn[j] = std::clamp(x[j] + step(j), lo[j], hi[j]);
      resid(xn, rt);
      const double cn = rt.squaredNorm();
      if (std::isfinite(cn) && cn < cost) {
        const double rel = (cost - cn) / std::max(cost, 1e-300);
        x = xn;
        r = rt;
        cost = cn;
        lambda = std::max(lambda / 3, 1e-9);
        improved = true;
        if (rel < 1e-9) return {x, cost};
        break;
      }
      lambda *= 4;
    }
    if (!improved) break;
  }
  return {x, cost};
}

Eigen::MatrixXd pseudo_inverse(const Eigen::MatrixXd& a) {
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const auto& sv = svd.singularValues();
  const double tol = 1e-10 * (sv.size() ? sv(0) : 1);
  Eigen::VectorXd inv(sv.size());
  for (int i = 0; i < sv.size(); ++i) inv(i) = sv(i) > tol ? 1 / sv(i) : 0;
  return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
}

std::string fmt(double v, int prec = 3) {
  std::ostringstream os;
  os.precision(prec);
  os << v;
  return os.str();
}

class Engine {
 public:
  Engine(const Dataset& ds, Simulator& sim, const LoopOptions& opt) : ds_(ds), sim_(sim), opt_(opt) {}
  Result<LoopReport> run();

 private:
  // ---- data ----
  struct Model {  // evaluation context of one model on one set of training levels
    std::vector<Term> terms;
    std::vector<int> active;       // candidate indices of the terms, in term order
    std::vector<int> train;        // level indices fitted
    std::vector<const GaussianProcess*> gp;  // per predicted row
    std::vector<double> factor;              // per predicted row (rps for X, else 1)
    // Rows sharing a surrogate and a moisture level share its prediction (the feed
    // rates at several speeds of one level, alpha of that feeder): one unit each.
    std::vector<int> unit;
    std::vector<std::pair<const GaussianProcess*, int>> units;
    int n_theta = 0;
  };

  Status setup();
  int sims_used() const { return sim_.cost().simulations - sims0_; }
  double t_base(int c) const {
    const auto& k = opt_.candidates[c];
    return (k.base - k.lo) / (k.hi - k.lo);
  }
  Eigen::VectorXd base_coords(double s) const {
    Eigen::VectorXd x(1 + opt_.candidates.size());
    x(0) = s;
    for (size_t c = 0; c < opt_.candidates.size(); ++c) x(1 + c) = t_base(static_cast<int>(c));
    return x;
  }
  SimPoint make_point(Experiment e, const Eigen::VectorXd& coords) const;
  Status run_points(const std::string& stage, const std::vector<std::pair<Experiment, Eigen::VectorXd>>& pts,
                    const std::vector<std::uint64_t>& seeds);
  const GaussianProcess* gp_for(const std::vector<int>& active, Experiment e, const std::string& obs);
  bool build_model(Model& m);
  // theta -> per-level s (of the training levels) and values at any moisture
  std::vector<double> train_s(const Model& m, const std::vector<double>& th) const;
  double s_at(const Model& m, const std::vector<double>& th, double moisture) const;
  double t_at(const Model& m, const std::vector<double>& th, int term, double moisture) const;
  Eigen::VectorXd inputs(const Model& m, const std::vector<double>& th, double moisture) const;
  void predict(const Model& m, const std::vector<double>& th, int ri, double& mean, double* var) const;
  int theta_size(const std::vector<Term>& terms, int n_train) const;
  std::vector<double> start_theta(const Model& m, double t_start, const std::vector<double>& v);
  std::vector<double> fit_theta(Model& m, const std::vector<std::vector<double>>& starts, double& chi2_out);
  std::vector<double> theta_without_level(const ModelFit& f, int level) const;
  ModelFit fit_model(const std::vector<Term>& terms, bool held_out, const std::vector<double>* start = nullptr);
  ErrorSummary summarise(const std::vector<PointResult>& pts, int k, bool fitted) const;
  PointResult point_result(int ri, double mean, double var) const;
  Diagnosis diagnose(const ModelFit& f);
  std::string label(const std::vector<Term>& terms) const;
  Status refine(const std::string& stage, const ModelFit& f);
  Status candidate_design(const std::string& stage, int c, const ModelFit& current);
  CandidateScore score(const ModelFit& cand, const ModelFit& current, int c, Form form, bool suggested) const;

  const Dataset& ds_;
  Simulator& sim_;
  const LoopOptions& opt_;
  int sims0_ = 0;
  double sim_wall0_ = 0;
  double log_lo_ = 0, log_hi_ = 0;
  std::vector<int> rows_;          // dataset row indices that are predicted
  std::vector<int> level_of_;      // level index per rows_ entry
  std::vector<double> levels_;
  std::vector<Experiment> exps_;
  double m_min_ = 0, m_max_ = 1;
  std::vector<Record> records_;
  std::map<std::string, int> by_key_;
  std::map<std::string, std::pair<double, int>> noise_;  // observable -> (sum dof*var, dof)
  std::map<std::string, std::unique_ptr<GaussianProcess>> gps_;
  std::map<std::string, int> gp_records_;  // records count when built
  std::vector<StageCost> costs_;
  std::vector<std::string> warnings_;
  std::uint64_t test_seed_ = 0;
};

Status Engine::setup() {
  if (opt_.adhesion_min_n <= 0 || opt_.adhesion_max_n <= opt_.adhesion_min_n)
    return invalid_argument("adhesion range", "needs 0 < min < max");
  log_lo_ = std::log10(opt_.adhesion_min_n);
  log_hi_ = std::log10(opt_.adhesion_max_n);
  for (const auto& c : opt_.candidates)
    if (!(c.hi > c.lo) || c.base < c.lo || c.base > c.hi)
      return invalid_argument("candidate " + c.name, "needs lo < hi and base within [lo, hi]");
  std::set<Experiment> ex;
  const auto density = opt_.fixed_params.find("density");
  const auto repeated =
      repeated_rows(ds_, density != opt_.fixed_params.end() ? density->second : kSeedParticleDensity);
  for (const RepeatedRow& r : repeated) warnings_.push_back(r.why);
  for (int i = 0; i < static_cast<int>(ds_.rows.size()); ++i) {
    const auto& m = ds_.rows[i];
    const auto* info = find_observable(m.observable);
    if (!info || info->experiment == Experiment::kNone) continue;
    if (std::any_of(repeated.begin(), repeated.end(), [&](const RepeatedRow& r) { return r.index == i; })) continue;
    rows_.push_back(i);
    if (m.observable == "feed_rate_g_s")
      ex.insert(m.feeder == "long" ? Experiment::kLongFeeder : Experiment::kShortFeeder);
    else
      ex.insert(info->experiment);
    levels_.push_back(m.moisture_pct);
  }
  if (rows_.empty()) return invalid_argument("dataset", "no row holds an observable the simulations predict");
  std::sort(levels_.begin(), levels_.end());
  levels_.erase(std::unique(levels_.begin(), levels_.end()), levels_.end());
  for (int ri : rows_)
    level_of_.push_back(static_cast<int>(std::lower_bound(levels_.begin(), levels_.end(), ds_.rows[ri].moisture_pct) -
                                         levels_.begin()));
  exps_.assign(ex.begin(), ex.end());
  m_min_ = levels_.front();
  m_max_ = levels_.back();
  if (m_max_ <= m_min_) m_max_ = m_min_ + 1;
  sims0_ = sim_.cost().simulations;
  sim_wall0_ = sim_.cost().wall_s;
  test_seed_ = opt_.test_seed;
  return Status::Ok();
}

SimPoint Engine::make_point(Experiment e, const Eigen::VectorXd& x) const {
  SimPoint p;
  p.experiment = e;
  p.params = opt_.fixed_params;
  p.options = opt_.fixed_options;
  const double a = std::pow(10.0, log_lo_ + x(0) * (log_hi_ - log_lo_));
  p.params["adhesion_force"] = a;
  for (size_t c = 0; c < opt_.candidates.size(); ++c) {
    const auto& k = opt_.candidates[c];
    const double t = x(1 + c);
    if (std::abs(t - t_base(static_cast<int>(c))) < kBaseTol) continue;
    const double v = k.lo + t * (k.hi - k.lo);
    if (k.ratio_to_adhesion)
      p.params["wall_adhesion_force"] = v * a;
    else
      p.params[k.param] = v;
    for (const auto& [o, val] : k.options) p.options[o] = val;
  }
  if (e != Experiment::kRepose) p.params["rps"] = opt_.reference_rps;
  return p;
}

Status Engine::run_points(const std::string& stage, const std::vector<std::pair<Experiment, Eigen::VectorXd>>& pts,
                          const std::vector<std::uint64_t>& seeds) {
  SimRequest req;
  req.seeds = seeds;
  req.stage = stage;
  std::vector<Eigen::VectorXd> coords;
  std::set<std::string> batch;
  for (const auto& [e, x] : pts) {
    SimPoint p = make_point(e, x);
    const std::string k = p.key();
    if (by_key_.count(k) || batch.count(k)) continue;
    batch.insert(k);
    req.points.push_back(std::move(p));
    coords.push_back(x);
  }
  const int room = (opt_.max_simulations - sims_used()) / static_cast<int>(seeds.size());
  if (static_cast<int>(req.points.size()) > room) {
    warnings_.push_back(stage + ": budget of " + std::to_string(opt_.max_simulations) + " simulations reached; ran " +
                        std::to_string(std::max(room, 0)) + " of " + std::to_string(req.points.size()) + " points");
    req.points.resize(std::max(room, 0));
  }
  if (req.points.empty()) return Status::Ok();
  const int before = sims_used();
  const double w0 = sim_.cost().wall_s;
  auto out = sim_.evaluate(req);
  if (!out.ok()) return out.error();
  if (out->size() != req.points.size()) return Error{Error::Code::kInternal, "simulator", "wrong number of outcomes"};
  for (size_t i = 0; i < req.points.size(); ++i) {
    by_key_[req.points[i].key()] = static_cast<int>(records_.size());
    for (const auto& [obs, est] : (*out)[i])
      if (est.replicates >= 2 && std::isfinite(est.std_error)) {
        auto& n = noise_[obs];
        n.first += (est.replicates - 1) * est.std_error * est.std_error * est.replicates;
        n.second += est.replicates - 1;
      }
    records_.push_back({req.points[i], coords[i], (*out)[i]});
  }
  bool merged = false;
  for (auto& c : costs_)
    if (c.stage == stage) {
      c.simulations += sims_used() - before;
      c.wall_s += sim_.cost().wall_s - w0;
      merged = true;
    }
  if (!merged) costs_.push_back({stage, sims_used() - before, sim_.cost().wall_s - w0});
  return Status::Ok();
}

const GaussianProcess* Engine::gp_for(const std::vector<int>& active_in, Experiment e, const std::string& obs) {
  std::vector<int> active = active_in;
  std::string key = std::string(experiment_name(e)) + "|" + obs + "|";
  for (int a : active) key += std::to_string(a) + ",";
  auto it = gps_.find(key);
  if (it != gps_.end() && gp_records_[key] == static_cast<int>(records_.size())) return it->second.get();
  std::vector<int> use;
  for (int i = 0; i < static_cast<int>(records_.size()); ++i) {
    const auto& r = records_[i];
    if (r.point.experiment != e || !r.outcome.count(obs)) continue;
    bool ok = true;
    for (size_t c = 0; c < opt_.candidates.size() && ok; ++c)
      if (std::find(active.begin(), active.end(), static_cast<int>(c)) == active.end() &&
          std::abs(r.coords(1 + c) - t_base(static_cast<int>(c))) > kBaseTol)
        ok = false;
    if (ok) use.push_back(i);
  }
  const int d = 1 + static_cast<int>(active.size());
  Eigen::MatrixXd x(use.size(), d);
  Eigen::VectorXd y(use.size()), nv(use.size());
  double pooled = 0;
  if (noise_.count(obs) && noise_.at(obs).second > 0) pooled = noise_.at(obs).first / noise_.at(obs).second;
  for (size_t i = 0; i < use.size(); ++i) {
    const auto& r = records_[use[i]];
    x(i, 0) = r.coords(0);
    for (int a = 0; a < static_cast<int>(active.size()); ++a) x(i, 1 + a) = r.coords(1 + active[a]);
    const auto& est = r.outcome.at(obs);
    y(i) = est.mean;
    // Without replicates anywhere, assume 1 % noise rather than none (an exact
    // interpolant of noisy runs would be overconfident).
    const double v1 = pooled > 0 ? pooled : std::pow(0.01 * std::abs(est.mean), 2);
    nv(i) = v1 / std::max(1, est.replicates);
  }
  auto gp = std::make_unique<GaussianProcess>();
  if (!gp->fit(x, y, nv)) gp.reset();
  gp_records_[key] = static_cast<int>(records_.size());
  gps_[key] = std::move(gp);
  return gps_[key].get();
}

bool Engine::build_model(Model& m) {
  m.active.clear();
  for (const auto& t : m.terms) m.active.push_back(t.candidate);
  m.gp.assign(rows_.size(), nullptr);
  m.factor.assign(rows_.size(), 1.0);
  for (size_t i = 0; i < rows_.size(); ++i) {
    const auto& row = ds_.rows[rows_[i]];
    const auto* info = find_observable(row.observable);
    Experiment e = info->experiment;
    std::string obs = row.observable;
    if (row.observable == "feed_rate_g_s") {
      // Seed eq. 2, X = alpha N: the feeder runs at the reference speed give alpha.
      e = row.feeder == "long" ? Experiment::kLongFeeder : Experiment::kShortFeeder;
      obs = row.feeder == "long" ? "alpha_long" : "alpha_short";
      m.factor[i] = row.rps;
    }
    m.gp[i] = gp_for(m.active, e, obs);
    if (!m.gp[i]) return false;
  }
  m.units.clear();
  m.unit.assign(rows_.size(), -1);
  for (size_t i = 0; i < rows_.size(); ++i) {
    const std::pair<const GaussianProcess*, int> u{m.gp[i], level_of_[i]};
    auto it = std::find(m.units.begin(), m.units.end(), u);
    m.unit[i] = static_cast<int>(it - m.units.begin());
    if (it == m.units.end()) m.units.push_back(u);
  }
  m.n_theta = theta_size(m.terms, static_cast<int>(m.train.size()));
  return true;
}

int Engine::theta_size(const std::vector<Term>& terms, int n_train) const {
  int k = n_train;
  for (const auto& t : terms) k += t.form == Form::kConstant ? 1 : 2;
  return k;
}

std::vector<double> Engine::train_s(const Model& m, const std::vector<double>& th) const {
  std::vector<double> s(m.train.size());
  double acc = 0;
  for (size_t j = 0; j < m.train.size(); ++j) {
    acc += th[j];  // th[0] = s of the first level, th[j>0] = increments >= 0 (monotone map)
    s[j] = std::min(1.0, acc);
  }
  return s;
}

double Engine::s_at(const Model& m, const std::vector<double>& th, double mo) const {
  const auto s = train_s(m, th);
  const size_t n = s.size();
  if (n == 1) return s[0];
  std::vector<double> x(n);
  for (size_t j = 0; j < n; ++j) x[j] = levels_[m.train[j]];
  size_t j = 0;
  if (mo <= x[0])
    j = 0;
  else if (mo >= x[n - 1])
    j = n - 2;
  else
    while (j + 1 < n - 1 && mo > x[j + 1]) ++j;
  // Linear in moisture between the neighbouring fitted levels, continued with the end
  // segment's slope outside them (a held-out end level is an extrapolation).
  const double v = s[j] + (s[j + 1] - s[j]) * (mo - x[j]) / (x[j + 1] - x[j]);
  return std::clamp(v, 0.0, 1.0);
}

double Engine::t_at(const Model& m, const std::vector<double>& th, int term, double mo) const {
  int off = static_cast<int>(m.train.size());
  for (int i = 0; i < term; ++i) off += m.terms[i].form == Form::kConstant ? 1 : 2;
  if (m.terms[term].form == Form::kConstant) return th[off];
  const double f = (mo - m_min_) / (m_max_ - m_min_);
  return std::clamp(th[off] + (th[off + 1] - th[off]) * f, 0.0, 1.0);
}

Eigen::VectorXd Engine::inputs(const Model& m, const std::vector<double>& th, double mo) const {
  Eigen::VectorXd x(1 + m.terms.size());
  x(0) = s_at(m, th, mo);
  for (size_t i = 0; i < m.terms.size(); ++i) x(1 + i) = t_at(m, th, static_cast<int>(i), mo);
  return x;
}

void Engine::predict(const Model& m, const std::vector<double>& th, int i, double& mean, double* var) const {
  const Eigen::VectorXd x = inputs(m, th, ds_.rows[rows_[i]].moisture_pct);
  mean = m.gp[i]->mean(x) * m.factor[i];
  if (var) *var = m.gp[i]->variance(x) * m.factor[i] * m.factor[i];
}

std::vector<double> Engine::start_theta(const Model& m, double t_start, const std::vector<double>& v) {
  std::vector<double> th(m.n_theta, t_start);
  for (int j = static_cast<int>(m.train.size()); j < m.n_theta; ++j) th[j] = t_start;
  // Adhesion: for each level on its own, the best s on a grid, then made monotone.
  std::vector<double> best(m.train.size(), 0);
  for (size_t j = 0; j < m.train.size(); ++j) {
    double bc = std::numeric_limits<double>::infinity();
    for (int g = 0; g <= 25; ++g) {
      const double s = g / 25.0;
      std::vector<double> tt = th;
      // a flat map at s makes every level s: only this level's rows are summed
      tt[0] = s;
      for (size_t q = 1; q < m.train.size(); ++q) tt[q] = 0;
      double c = 0;
      for (size_t i = 0; i < rows_.size(); ++i) {
        if (level_of_[i] != m.train[j]) continue;
        double mu = 0;
        predict(m, tt, static_cast<int>(i), mu, nullptr);
        const auto& row = ds_.rows[rows_[i]];
        c += std::pow(row.value - mu, 2) / (row.uncertainty * row.uncertainty + v[i]);
      }
      if (c < bc) bc = c, best[j] = s;
    }
  }
  double run = 0;
  for (size_t j = 0; j < m.train.size(); ++j) {
    const double s = std::max(run, best[j]);
    th[j] = j == 0 ? s : s - run;
    run = s;
  }
  return th;
}

std::vector<double> Engine::fit_theta(Model& m, const std::vector<std::vector<double>>& starts, double& chi2_out) {
  const int p = m.n_theta;
  std::vector<double> lo(p, 0.0), hi(p, 1.0);
  std::vector<int> fit_rows;
  for (size_t i = 0; i < rows_.size(); ++i)
    if (std::find(m.train.begin(), m.train.end(), level_of_[i]) != m.train.end()) fit_rows.push_back(static_cast<int>(i));
  std::vector<double> var(rows_.size(), 0.0);
  std::vector<char> unit_used(m.units.size(), 0);
  for (int i : fit_rows) unit_used[m.unit[i]] = 1;
  std::vector<double> unit_mean(m.units.size(), 0.0);
  std::vector<Eigen::VectorXd> level_x(levels_.size());
  auto resid_fn = [&](const std::vector<double>& th, Eigen::VectorXd& r) {
    r.resize(fit_rows.size());
    for (size_t lv = 0; lv < levels_.size(); ++lv) level_x[lv] = inputs(m, th, levels_[lv]);
    for (size_t u = 0; u < m.units.size(); ++u)
      if (unit_used[u]) unit_mean[u] = m.units[u].first->mean(level_x[m.units[u].second]);
    for (size_t q = 0; q < fit_rows.size(); ++q) {
      const int i = fit_rows[q];
      const double mu = unit_mean[m.unit[i]] * m.factor[i];
      const auto& row = ds_.rows[rows_[i]];
      r(q) = (row.value - mu) / std::sqrt(row.uncertainty * row.uncertainty + var[i]);
    }
  };
  auto update_var = [&](const std::vector<double>& th) {
    for (int i : fit_rows) {
      double mu = 0, v = 0;
      predict(m, th, i, mu, &v);
      var[i] = v;
    }
  };
  LmResult best{{}, std::numeric_limits<double>::infinity()};
  for (const auto& s0 : starts) {
    update_var(s0);
    auto r = levenberg_marquardt(resid_fn, s0, lo, hi);
    if (r.cost < best.cost) best = r;
  }
  // The surrogate's variance depends on where it is asked: reweight and refit (twice is
  // enough in practice; the variance changes little near the optimum).
  for (int outer = 0; outer < 2; ++outer) {
    update_var(best.x);
    best = levenberg_marquardt(resid_fn, best.x, lo, hi);
  }
  update_var(best.x);
  Eigen::VectorXd r;
  resid_fn(best.x, r);
  chi2_out = r.squaredNorm();
  return best.x;
}

PointResult Engine::point_result(int i, double mean, double var) const {
  const auto& row = ds_.rows[rows_[i]];
  PointResult p;
  p.row = rows_[i];
  p.moisture_pct = row.moisture_pct;
  p.observable = row.observable;
  p.measured = row.value;
  p.uncertainty = row.uncertainty;
  p.predicted = mean;
  p.predicted_sd = std::sqrt(std::max(0.0, var));
  p.z = (row.value - mean) / row.uncertainty;
  p.z_total = (row.value - mean) / std::sqrt(row.uncertainty * row.uncertainty + var);
  return p;
}

ErrorSummary Engine::summarise(const std::vector<PointResult>& pts, int k, bool fitted) const {
  ErrorSummary s;
  std::map<std::string, std::vector<const PointResult*>> by;
  for (const auto& p : pts)
    if (std::isfinite(p.predicted)) by[p.observable].push_back(&p);
  auto stats = [&](const std::string& name, const std::vector<const PointResult*>& v, int kk) {
    ErrorStats e;
    e.observable = name;
    e.n = static_cast<int>(v.size());
    double se = 0, sz = 0, sabs = 0, srel = 0;
    for (const auto* p : v) {
      se += std::pow(p->measured - p->predicted, 2);
      sz += p->z * p->z;
      e.chi2 += p->z_total * p->z_total;
      sabs += std::abs(p->measured);
      srel += std::pow((p->measured - p->predicted) / std::max(std::abs(p->measured), p->uncertainty), 2);
    }
    if (e.n == 0) return e;
    e.rmse = name == "overall" ? kNan : std::sqrt(se / e.n);
    // Normalised by the mean measured magnitude, or by the mean uncertainty where the
    // values sit near zero (a feed rate of 0 would otherwise divide by nothing).
    double su = 0;
    for (const auto* p : v) su += p->uncertainty;
    e.nrmse = name == "overall" ? std::sqrt(srel / e.n) : std::sqrt(se / e.n) / std::max(sabs / e.n, su / e.n);
    e.z_rms = std::sqrt(sz / e.n);
    const int dof = fitted ? e.n - kk : e.n;
    e.chi2_dof = dof > 0 ? e.chi2 / dof : kNan;
    return e;
  };
  std::vector<const PointResult*> all;
  for (auto& [name, v] : by) {
    s.per_observable.push_back(stats(name, v, 0));
    all.insert(all.end(), v.begin(), v.end());
  }
  s.overall = stats("overall", all, k);
  return s;
}

std::string Engine::label(const std::vector<Term>& terms) const {
  std::string l = "base";
  for (const auto& t : terms)
    l += " + " + opt_.candidates[t.candidate].name + " (" + std::string(form_name(t.form)) + ")";
  return l;
}

std::vector<double> Engine::theta_without_level(const ModelFit& f, int level) const {
  // Per-level s of the full fit, less one level, back to (first, increments).
  std::vector<double> s;
  double acc = 0;
  for (size_t j = 0; j < f.levels.size(); ++j) {
    acc = std::min(1.0, acc + f.theta[j]);
    if (static_cast<int>(j) != level) s.push_back(acc);
  }
  std::vector<double> th;
  for (size_t j = 0; j < s.size(); ++j) th.push_back(j == 0 ? s[0] : s[j] - s[j - 1]);
  th.insert(th.end(), f.theta.begin() + f.levels.size(), f.theta.end());
  return th;
}

ModelFit Engine::fit_model(const std::vector<Term>& terms, bool held_out, const std::vector<double>* start) {
  ModelFit f;
  f.terms = terms;
  f.label = label(terms);
  f.levels = levels_;
  Model m;
  m.terms = terms;
  for (int j = 0; j < static_cast<int>(levels_.size()); ++j) m.train.push_back(j);
  if (!build_model(m)) {
    f.note = "too few simulations for a surrogate of this model";
    return f;
  }
  std::vector<std::vector<double>> starts;
  std::vector<double> zero_var(rows_.size(), 0.0);
  if (start && static_cast<int>(start->size()) == m.n_theta) starts.push_back(*start);
  if (terms.empty()) {
    starts.push_back(start_theta(m, 0, zero_var));
  } else {
    // Previously added terms start from base; the new one from several values.
    for (double t0 : {0.1, 0.5, 0.9}) starts.push_back(start_theta(m, t0, zero_var));
    std::vector<double> b(m.n_theta, 0);
    int off = static_cast<int>(m.train.size());
    for (const auto& t : terms)
      for (int q = 0; q < (t.form == Form::kConstant ? 1 : 2); ++q) b[off++] = t_base(t.candidate);
    starts.push_back(start_theta(m, 0, zero_var));
    auto& sb = starts.back();
    for (size_t j = m.train.size(); j < sb.size(); ++j) sb[j] = b[j];
  }
  double chi2 = 0;
  f.theta = fit_theta(m, starts, chi2);
  f.chi2 = chi2;
  f.n = static_cast<int>(rows_.size());
  f.k = m.n_theta;
  // AICc = chi2 + 2k + 2k(k+1)/(n-k-1) (Hurvich & Tsai 1989; chi2 is -2 log L up to a
  // constant for Gaussian errors of known variance). Undefined (infinite) for n <= k + 1.
  f.aicc = f.n - f.k - 1 > 0 ? chi2 + 2.0 * f.k + 2.0 * f.k * (f.k + 1) / (f.n - f.k - 1)
                             : std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < rows_.size(); ++i) {
    double mu = 0, v = 0;
    predict(m, f.theta, static_cast<int>(i), mu, &v);
    f.fitted.push_back(point_result(static_cast<int>(i), mu, v));
  }
  f.fitted_errors = summarise(f.fitted, f.k, true);
  const auto s = train_s(m, f.theta);
  for (double sv : s) f.adhesion_n.push_back(std::pow(10.0, log_lo_ + sv * (log_hi_ - log_lo_)));

  // Covariance in the natural parameters phi = (s_1..s_K, term values), from the
  // Jacobian of the weighted residuals at the optimum: cov = (J^T J)^-1, scaled by
  // max(1, chi2/dof) so that an underestimated uncertainty widens, never narrows, it.
  {
    const int kk = static_cast<int>(levels_.size());
    std::vector<double> phi(s.begin(), s.end());
    phi.insert(phi.end(), f.theta.begin() + kk, f.theta.end());
    std::vector<double> var(rows_.size());
    for (size_t i = 0; i < rows_.size(); ++i) var[i] = std::pow(f.fitted[i].predicted_sd, 2);
    auto to_theta = [&](const std::vector<double>& ph) {
      std::vector<double> th(ph);
      for (int j = kk - 1; j > 0; --j) th[j] = ph[j] - ph[j - 1];  // may go negative: no projection here
      return th;
    };
    auto resid = [&](const std::vector<double>& ph, Eigen::VectorXd& r) {
      r.resize(rows_.size());
      // evaluate with unclamped per-level s: rebuild a theta that reproduces ph exactly
      std::vector<double> th = to_theta(ph);
      for (size_t i = 0; i < rows_.size(); ++i) {
        double mu = 0;
        predict(m, th, static_cast<int>(i), mu, nullptr);
        const auto& row = ds_.rows[rows_[i]];
        r(i) = (row.value - mu) / std::sqrt(row.uncertainty * row.uncertainty + var[i]);
      }
    };
    const int p = static_cast<int>(phi.size());
    Eigen::VectorXd r0, r1;
    resid(phi, r0);
    Eigen::MatrixXd jac(r0.size(), p);
    for (int j = 0; j < p; ++j) {
      std::vector<double> ph = phi;
      double h = 1e-4;
      if (ph[j] + h > 1) h = -h;
      ph[j] += h;
      resid(ph, r1);
      jac.col(j) = (r1 - r0) / h;
    }
    const int dof = f.n - f.k;
    const double scale = dof > 0 ? std::max(1.0, chi2 / dof) : 1.0;
    const Eigen::MatrixXd cov = pseudo_inverse(jac.transpose() * jac) * scale;
    f.correlation = Eigen::MatrixXd::Identity(p, p);
    for (int a = 0; a < p; ++a)
      for (int b = 0; b < p; ++b)
        if (cov(a, a) > 0 && cov(b, b) > 0) f.correlation(a, b) = cov(a, b) / std::sqrt(cov(a, a) * cov(b, b));
    for (int j = 0; j < kk; ++j) {
      FittedParameter fp;
      fp.name = "log10_adhesion_N@" + fmt(levels_[j], 4) + "%";
      fp.unit = "log10 N";
      fp.value = log_lo_ + phi[j] * (log_hi_ - log_lo_);
      fp.std_error = cov(j, j) > 0 ? std::sqrt(cov(j, j)) * (log_hi_ - log_lo_) : kNan;
      fp.at_bound = phi[j] < 1e-6 || phi[j] > 1 - 1e-6;
      f.parameters.push_back(fp);
    }
    int off = kk;
    for (const auto& t : terms) {
      const auto& c = opt_.candidates[t.candidate];
      const int nq = t.form == Form::kConstant ? 1 : 2;
      for (int q = 0; q < nq; ++q, ++off) {
        FittedParameter fp;
        fp.name = c.param + (nq == 1 ? "" : "@" + fmt(q == 0 ? m_min_ : m_max_, 4) + "%");
        fp.unit = c.unit;
        fp.value = c.lo + phi[off] * (c.hi - c.lo);
        fp.std_error = cov(off, off) > 0 ? std::sqrt(cov(off, off)) * (c.hi - c.lo) : kNan;
        fp.at_bound = phi[off] < 1e-6 || phi[off] > 1 - 1e-6;
        f.parameters.push_back(fp);
      }
    }
  }

  if (held_out && levels_.size() >= 3) {
    f.held_out.resize(rows_.size());
    for (int lv = 0; lv < static_cast<int>(levels_.size()); ++lv) {
      Model mh;
      mh.terms = terms;
      for (int j = 0; j < static_cast<int>(levels_.size()); ++j)
        if (j != lv) mh.train.push_back(j);
      build_model(mh);
      std::vector<std::vector<double>> st = {theta_without_level(f, lv)};
      double c2 = 0;
      const auto th = fit_theta(mh, st, c2);
      for (size_t i = 0; i < rows_.size(); ++i) {
        if (level_of_[i] != lv) continue;
        double mu = 0, v = 0;
        predict(mh, th, static_cast<int>(i), mu, &v);
        f.held_out[i] = point_result(static_cast<int>(i), mu, v);
      }
    }
    f.held_out_errors = summarise(f.held_out, 0, false);
  } else if (held_out) {
    f.note = "fewer than 3 moisture levels: no leave-one-level-out scores";
  }
  f.ok = true;
  return f;
}

Diagnosis Engine::diagnose(const ModelFit& f) {
  Diagnosis d;
  const auto& pts = f.fitted;
  std::map<std::string, std::vector<const PointResult*>> by;
  for (const auto& p : pts) by[p.observable].push_back(&p);
  std::uint64_t seed = test_seed_;
  // Trend against moisture, per observable.
  for (const auto& [obs, v] : by) {
    std::set<double> ms;
    for (const auto* p : v) ms.insert(p->moisture_pct);
    if (ms.size() < 3 || v.size() < 3) continue;
    std::vector<double> x, y;
    for (const auto* p : v) x.push_back(p->moisture_pct), y.push_back(p->z_total);
    auto t = correlation_permutation_test(x, y, seed++);
    d.trends.push_back({"moisture", obs, static_cast<int>(v.size()), t.statistic, t.p_value, 1, t.exact, false});
  }
  // Feeder length: residuals of short-feeder rows against long-feeder rows.
  {
    std::vector<double> a, b;
    for (const auto& p : pts) {
      const auto& row = ds_.rows[p.row];
      if (row.observable == "alpha_short" || (row.observable == "feed_rate_g_s" && row.feeder == "short")) a.push_back(p.z_total);
      if (row.observable == "alpha_long" || (row.observable == "feed_rate_g_s" && row.feeder == "long")) b.push_back(p.z_total);
    }
    if (a.size() >= 2 && b.size() >= 2) {
      auto t = mean_difference_permutation_test(a, b, seed++);
      d.trends.push_back({"feeder_length", "short - long", static_cast<int>(a.size() + b.size()), t.statistic,
                          t.p_value, 1, t.exact, false});
    }
  }
  // Speed: feed-rate residuals against rps.
  {
    std::vector<double> x, y;
    for (const auto& p : pts) {
      const auto& row = ds_.rows[p.row];
      if (row.observable == "feed_rate_g_s") x.push_back(row.rps), y.push_back(p.z_total);
    }
    std::set<double> distinct(x.begin(), x.end());
    if (x.size() >= 3 && distinct.size() >= 2) {
      auto t = correlation_permutation_test(x, y, seed++);
      d.trends.push_back({"speed", "feed_rate_g_s", static_cast<int>(x.size()), t.statistic, t.p_value, 1, t.exact, false});
    }
  }
  {
    std::vector<double> p;
    for (const auto& t : d.trends) p.push_back(t.p_value);
    const auto adj = holm_adjust(p);
    for (size_t i = 0; i < d.trends.size(); ++i) {
      d.trends[i].p_adjusted = adj[i];
      d.trends[i].significant = adj[i] < opt_.significance;
    }
  }
  const int dof = f.n - f.k;
  d.chi2_p_value = dof > 0 ? chi_square_sf(f.chi2, dof) : 1;

  // Per level and observable: the adhesion that observable alone asks for (other terms
  // at their fitted values), by a scan over s; its standard error from the chi2 + 1
  // interval (half-width; one-sided at a bound).
  Model m;
  m.terms = f.terms;
  for (int j = 0; j < static_cast<int>(levels_.size()); ++j) m.train.push_back(j);
  if (!build_model(m)) return d;
  std::vector<double> dis_p;
  for (int lv = 0; lv < static_cast<int>(levels_.size()); ++lv) {
    LevelDisagreement ld;
    ld.moisture_pct = levels_[lv];
    std::map<std::string, std::vector<int>> obs_rows;
    for (size_t i = 0; i < rows_.size(); ++i)
      if (level_of_[i] == lv) obs_rows[ds_.rows[rows_[i]].observable].push_back(static_cast<int>(i));
    for (const auto& [obs, ri] : obs_rows) {
      const int ng = 101;
      std::vector<double> c2(ng, 0), zmean(ng, 0);
      for (int g = 0; g < ng; ++g) {
        const double s = g / double(ng - 1);
        for (int i : ri) {
          Eigen::VectorXd x = inputs(m, f.theta, levels_[lv]);
          x(0) = s;
          const double mu = m.gp[i]->mean(x) * m.factor[i];
          const double v = m.gp[i]->variance(x) * m.factor[i] * m.factor[i];
          const auto& row = ds_.rows[rows_[i]];
          const double z = (row.value - mu) / std::sqrt(row.uncertainty * row.uncertainty + v);
          c2[g] += z * z;
          zmean[g] += z / ri.size();
        }
      }
      const int gb = static_cast<int>(std::min_element(c2.begin(), c2.end()) - c2.begin());
      // Where chi2 crosses its minimum + 1, linearly interpolated between grid points.
      auto cross = [&](int dir) -> double {
        const double target = c2[gb] + 1;
        for (int g = gb; g + dir >= 0 && g + dir < ng; g += dir)
          if (c2[g + dir] > target) {
            const double fr = (target - c2[g]) / (c2[g + dir] - c2[g]);
            return (g + dir * fr) / (ng - 1);
          }
        return kNan;
      };
      AdhesionEstimate e;
      e.observable = obs;
      const double sb = gb / double(ng - 1);
      const double slo = cross(-1), shi = cross(+1);
      double half = kNan;  // NaN: this observable does not constrain the adhesion
      if (std::isfinite(slo) && std::isfinite(shi))
        half = 0.5 * (shi - slo);
      else if (std::isfinite(slo))
        half = sb - slo;
      else if (std::isfinite(shi))
        half = shi - sb;
      e.log10_adhesion = log_lo_ + sb * (log_hi_ - log_lo_);
      e.std_error = half * (log_hi_ - log_lo_);
      e.best_z = zmean[gb];
      e.at_lower = gb == 0 && std::abs(e.best_z) > 2;
      e.at_upper = gb == ng - 1 && std::abs(e.best_z) > 2;
      if (e.at_lower || e.at_upper) {
        const auto& row = ds_.rows[rows_[ri[0]]];
        std::string dir = e.best_z < 0 ? "below" : "above";
        d.floors.push_back(obs + " at " + fmt(levels_[lv]) + " % moisture (measured " + fmt(row.value, 4) + ") lies " +
                           dir + " what the model reaches " +
                           (e.at_lower ? "even with no adhesion" : "even at the largest adhesion") + " (z = " +
                           fmt(e.best_z, 2) + ")");
      }
      ld.estimates.push_back(e);
    }
    // Consistency of the per-observable estimates (chi-square about their weighted mean).
    double sw = 0, swx = 0;
    int n = 0;
    for (const auto& e : ld.estimates)
      if (std::isfinite(e.std_error) && e.std_error > 0) sw += 1 / (e.std_error * e.std_error), swx += e.log10_adhesion / (e.std_error * e.std_error), ++n;
    if (n >= 2) {
      const double mean = swx / sw;
      for (const auto& e : ld.estimates)
        if (std::isfinite(e.std_error) && e.std_error > 0) ld.chi2 += std::pow((e.log10_adhesion - mean) / e.std_error, 2);
      ld.dof = n - 1;
      ld.p_value = chi_square_sf(ld.chi2, ld.dof);
      dis_p.push_back(ld.p_value);
    }
    d.disagreements.push_back(ld);
  }
  {
    const auto adj = holm_adjust(dis_p);
    size_t q = 0;
    int sig_levels = 0;
    for (auto& ld : d.disagreements)
      if (ld.dof > 0) {
        ld.significant = adj[q++] < opt_.significance;
        sig_levels += ld.significant;
      }
    bool trend_m = false;
    for (const auto& t : d.trends) trend_m |= t.significant && t.against == "moisture";
    d.suggests_moisture_dependence = trend_m || (sig_levels > 0 && sig_levels < static_cast<int>(d.disagreements.size()));
    for (const auto& t : d.trends)
      if (t.significant)
        d.findings.push_back("residual of " + t.observable + " trends with " + t.against + " (statistic " +
                             fmt(t.statistic, 2) + ", p = " + fmt(t.p_value, 2) + ", Holm-adjusted " +
                             fmt(t.p_adjusted, 2) + ")");
    for (const auto& s : d.floors) d.findings.push_back("floor/ceiling: " + s);
    for (const auto& ld : d.disagreements)
      if (ld.significant) {
        std::string s = "observables disagree about the adhesion at " + fmt(ld.moisture_pct) + " %:";
        for (const auto& e : ld.estimates)
          s += " " + e.observable + " " + fmt(e.log10_adhesion, 3) + "+-" + fmt(e.std_error, 2);
        d.findings.push_back(s + " (log10 N; p = " + fmt(ld.p_value, 2) + ")");
      }
    if (d.chi2_p_value < 0.01)
      d.findings.push_back("chi2 = " + fmt(f.chi2, 4) + " on " + std::to_string(dof) +
                           " dof is too large for the stated uncertainties (p = " + fmt(d.chi2_p_value, 2) + ")");
    d.structure = !d.findings.empty();
  }
  test_seed_ = seed;
  return d;
}

Status Engine::refine(const std::string& stage, const ModelFit& f) {
  if (!f.ok) return Status::Ok();
  Model m;
  m.terms = f.terms;
  for (int j = 0; j < static_cast<int>(levels_.size()); ++j) m.train.push_back(j);
  if (!build_model(m)) return Status::Ok();
  std::vector<std::pair<Experiment, Eigen::VectorXd>> pts;
  for (int lv = 0; lv < static_cast<int>(levels_.size()); ++lv) {
    // Refine a level only where the surrogate's spread is not small against the
    // measurement: elsewhere another run would not change the fit.
    double worst = 0;
    for (size_t i = 0; i < rows_.size(); ++i)
      if (level_of_[i] == lv) worst = std::max(worst, f.fitted[i].predicted_sd / f.fitted[i].uncertainty);
    if (worst < 0.2) continue;
    const Eigen::VectorXd xin = inputs(m, f.theta, levels_[lv]);
    Eigen::VectorXd x = base_coords(xin(0));
    for (size_t a = 0; a < m.active.size(); ++a) x(1 + m.active[a]) = xin(1 + a);
    for (auto e : exps_) pts.push_back({e, x});
  }
  return run_points(stage, pts, {opt_.refine_seed});
}

Status Engine::candidate_design(const std::string& stage, int c, const ModelFit& cur) {
  std::vector<std::pair<Experiment, Eigen::VectorXd>> pts;
  const double tb = t_base(c);
  std::vector<double> tl = tb <= 0.05 ? std::vector<double>{0.5, 1.0}
                           : tb >= 0.95 ? std::vector<double>{0.0, 0.5}
                                        : std::vector<double>{0.0, 1.0};
  Model m;
  m.terms = cur.terms;
  for (int j = 0; j < static_cast<int>(levels_.size()); ++j) m.train.push_back(j);
  if (!build_model(m)) return Status::Ok();
  if (cur.terms.empty()) {
    // Four adhesion levels spanning the fitted map, widened downwards: a term that adds
    // resistance needs less adhesion for the same data.
    double smin = 1, smax = 0;
    for (double a : cur.adhesion_n) {
      const double s = (std::log10(a) - log_lo_) / (log_hi_ - log_lo_);
      smin = std::min(smin, s), smax = std::max(smax, s);
    }
    double lo = std::max(0.0, smin - 0.25), hi = std::min(1.0, smax + 0.1);
    if (hi - lo < 0.3) lo = std::max(0.0, hi - 0.3), hi = std::min(1.0, lo + 0.3);
    for (double t : tl)
      for (int q = 0; q < 4; ++q) {
        Eigen::VectorXd x = base_coords(lo + (hi - lo) * q / 3.0);
        x(1 + c) = t;
        for (auto e : exps_) pts.push_back({e, x});
      }
  } else {
    // Later rounds: the current model's fitted points at the lowest, middle and highest
    // moisture, the new term at two values.
    for (int lv : {0, static_cast<int>(levels_.size()) / 2, static_cast<int>(levels_.size()) - 1}) {
      const Eigen::VectorXd xin = inputs(m, cur.theta, levels_[lv]);
      for (double t : tl) {
        Eigen::VectorXd x = base_coords(xin(0));
        for (size_t a = 0; a < m.active.size(); ++a) x(1 + m.active[a]) = xin(1 + a);
        x(1 + c) = t;
        for (auto e : exps_) pts.push_back({e, x});
      }
    }
  }
  return run_points(stage, pts, {opt_.refine_seed});
}

CandidateScore Engine::score(const ModelFit& cand, const ModelFit& cur, int c, Form form, bool suggested) const {
  CandidateScore s;
  s.candidate = opt_.candidates[c].name;
  s.form = std::string(form_name(form));
  s.label = cand.label;
  s.suggested = suggested;
  if (!cand.ok) {
    s.note = cand.note;
    return s;
  }
  s.parameters = cand.parameters;
  s.fitted_z_rms = cand.fitted_errors.overall.z_rms;
  s.aicc = cand.aicc;
  s.delta_aicc = std::isfinite(cand.aicc) && std::isfinite(cur.aicc) ? cand.aicc - cur.aicc : kNan;
  if (!std::isfinite(cand.aicc)) s.note = "AICc undefined (n <= k + 1)";
  if (cand.held_out.empty() || cur.held_out.empty()) {
    s.note = "no held-out scores (fewer than 3 moisture levels)";
    return s;
  }
  s.held_out_z_rms = cand.held_out_errors.overall.z_rms;
  s.held_out_z_rms_total = std::sqrt(cand.held_out_errors.overall.chi2 / std::max(1, cand.held_out_errors.overall.n));
  s.relative_improvement = 1 - s.held_out_z_rms / cur.held_out_errors.overall.z_rms;
  std::vector<double> dd;
  for (size_t i = 0; i < cand.held_out.size(); ++i)
    dd.push_back(cur.held_out[i].z_total * cur.held_out[i].z_total - cand.held_out[i].z_total * cand.held_out[i].z_total);
  s.p_value = sign_flip_test(dd, opt_.test_seed + 7 + c).p_value;
  return s;
}

Result<LoopReport> Engine::run() {
  const auto t0 = Clock::now();
  if (auto st = setup(); !st.ok()) return st.error();
  LoopReport rep;
  rep.dataset_name = ds_.name;
  rep.simulator_name = sim_.name();
  rep.measurements = static_cast<int>(ds_.rows.size());
  rep.predicted = static_cast<int>(rows_.size());
  rep.levels = levels_;
  for (const auto& r : ds_.rows) {
    rep.assumed_uncertainties += r.uncertainty_assumed;
    const auto* info = find_observable(r.observable);
    if (info->experiment == Experiment::kNone)
      rep.not_predicted.push_back(r.observable + " = " + fmt(r.value, 4) + " at " + fmt(r.moisture_pct) +
                                  " % (row " + std::to_string(r.row) + "): not predicted by the simulations; kept, not fitted");
  }
  if (rep.assumed_uncertainties > 0)
    warnings_.push_back(std::to_string(rep.assumed_uncertainties) +
                        " rows gave no uncertainty; the format's defaults were used (docs/measurements.md)");
  if (levels_.size() < 3) warnings_.push_back("fewer than 3 moisture levels: no held-out scores, no term can be added");

  // 1. base: coarse design at replicate seeds, fit, refine, refit.
  {
    std::vector<std::pair<Experiment, Eigen::VectorXd>> pts;
    for (int q = 0; q < opt_.base_levels; ++q)
      for (auto e : exps_) pts.push_back({e, base_coords(q / double(std::max(1, opt_.base_levels - 1)))});
    if (auto st = run_points("base design", pts, opt_.base_seeds); !st.ok()) return st.error();
  }
  ModelFit base = fit_model({}, false);
  if (!base.ok) return Error{Error::Code::kFailedPrecondition, "base", base.note};
  if (auto st = refine("base refinement", base); !st.ok()) return st.error();
  base = fit_model({}, true, &base.theta);
  rep.base = base;

  ModelFit current = base;
  for (int round = 1; round <= opt_.max_rounds; ++round) {
    Round rd;
    rd.index = round;
    rd.current_model = current.label;
    const int sims_before = sims_used();
    rd.diagnosis = diagnose(current);
    std::vector<int> remaining;
    for (int c = 0; c < static_cast<int>(opt_.candidates.size()); ++c) {
      bool used = false;
      for (const auto& t : current.terms) used |= t.candidate == c;
      if (!used) remaining.push_back(c);
    }
    // Round 1 always tries every candidate; later rounds only while structure remains.
    if (levels_.size() < 3 || (round > 1 && !rd.diagnosis.structure) || remaining.empty()) {
      rep.rounds.push_back(rd);
      break;
    }
    const std::string rs = round == 1 ? "" : " (round " + std::to_string(round) + ")";
    for (int c : remaining)
      if (auto st = candidate_design("candidate designs" + rs, c, current); !st.ok()) return st.error();

    const bool moist = rd.diagnosis.suggests_moisture_dependence;
    std::map<int, std::vector<std::pair<Form, ModelFit>>> fits;
    auto fit_candidate = [&](int c) {
      fits[c].clear();
      for (Form form : {Form::kConstant, Form::kMoistureLinear}) {
        auto terms = current.terms;
        terms.push_back({c, form});
        fits[c].push_back({form, fit_model(terms, true)});
      }
    };
    for (int c : remaining) fit_candidate(c);
    // Refine the two most promising candidates at their fitted points, then refit them.
    std::vector<std::pair<double, int>> rank;
    for (int c : remaining) {
      double b = std::numeric_limits<double>::infinity();
      for (auto& [form, f] : fits[c])
        if (f.ok && !f.held_out.empty()) b = std::min(b, f.held_out_errors.overall.z_rms);
      rank.push_back({b, c});
    }
    std::sort(rank.begin(), rank.end());
    for (size_t q = 0; q < rank.size() && q < 2; ++q) {
      const int c = rank[q].second;
      const ModelFit* bestf = nullptr;
      for (auto& [form, f] : fits[c])
        if (f.ok && (!bestf || f.held_out_errors.overall.z_rms < bestf->held_out_errors.overall.z_rms)) bestf = &f;
      if (bestf) {
        if (auto st = refine("candidate refinement" + rs, *bestf); !st.ok()) return st.error();
      }
    }
    for (size_t q = 0; q < rank.size() && q < 2; ++q) fit_candidate(rank[q].second);
    // The current model's surrogate may have gained runs too (a term fitted to its base value).
    current = fit_model(current.terms, true, &current.theta);
    if (round == 1) rep.base = current;

    int n_forms = 0;
    for (int c : remaining) n_forms += static_cast<int>(fits[c].size());
    const double thr = opt_.significance / std::max(1, n_forms);
    int best = -1;
    for (int c : remaining)
      for (auto& [form, f] : fits[c]) {
        auto s = score(f, current, c, form, (form == Form::kMoistureLinear) == moist);
        s.p_threshold = thr;
        s.significant = f.ok && !f.held_out.empty() && s.p_value < thr &&
                        s.relative_improvement >= opt_.min_relative_improvement && s.delta_aicc <= -opt_.min_aicc_gain;
        if (!s.significant && f.ok && !f.held_out.empty()) {
          std::vector<std::string> why;
          if (!(s.p_value < thr)) why.push_back("held-out gain not significant (p = " + fmt(s.p_value, 2) + " >= " + fmt(thr, 2) + ")");
          if (!(s.relative_improvement >= opt_.min_relative_improvement))
            why.push_back("held-out z-RMS change " + fmt(-100 * s.relative_improvement, 2) + " %");
          if (std::isfinite(s.delta_aicc) && !(s.delta_aicc <= -opt_.min_aicc_gain))
            why.push_back("AICc change " + fmt(s.delta_aicc, 3));
          for (size_t w = 0; w < why.size(); ++w) s.note += (s.note.empty() ? "" : "; ") + why[w];
        }
        rd.scores.push_back(s);
        if (s.significant && (best < 0 || s.held_out_z_rms < rd.scores[best].held_out_z_rms))
          best = static_cast<int>(rd.scores.size()) - 1;
      }
    if (best >= 0) {
      rd.scores[best].added = true;
      rd.added = rd.scores[best].label;
      for (int c : remaining)
        for (auto& [form, f] : fits[c])
          if (f.label == rd.added) current = f;
      rep.added_terms.push_back(opt_.candidates[current.terms.back().candidate].name + " (" +
                                std::string(form_name(current.terms.back().form)) + ")");
    }
    rd.simulations = sims_used() - sims_before;
    rep.rounds.push_back(rd);
    if (best < 0) break;
  }
  rep.final_model = current;
  rep.final_diagnosis = diagnose(current);
  // The base model's scores as the loop left it (its surrogate may have gained runs).
  if (current.terms.empty()) rep.base = current;

  const auto& d0 = rep.rounds.empty() ? rep.final_diagnosis : rep.rounds.front().diagnosis;
  std::ostringstream c;
  if (rep.added_terms.empty()) {
    if (d0.structure) {
      rep.verdict = "unexplained";
      c << "Residual unexplained: the base model's residual shows structure (" << d0.findings.front()
        << (d0.findings.size() > 1 ? "; and " + std::to_string(d0.findings.size() - 1) + " more finding(s)" : "")
        << "), and no candidate lowered the held-out error significantly. No effect is claimed.";
    } else {
      rep.verdict = "base_sufficient";
      c << "The base model (a monotone moisture-adhesion map) explains the data within their uncertainty; no "
           "candidate lowered the held-out error significantly, none was added.";
    }
  } else {
    c << "Added: ";
    for (size_t i = 0; i < rep.added_terms.size(); ++i) c << (i ? ", " : "") << rep.added_terms[i];
    c << ". Held-out z-RMS " << fmt(rep.base.held_out_errors.overall.z_rms) << " -> "
      << fmt(rep.final_model.held_out_errors.overall.z_rms) << ", fitted z-RMS "
      << fmt(rep.base.fitted_errors.overall.z_rms) << " -> " << fmt(rep.final_model.fitted_errors.overall.z_rms) << ".";
    if (rep.final_diagnosis.structure) {
      rep.verdict = "partly_explained";
      c << " A residual remains unexplained: " << rep.final_diagnosis.findings.front() << ".";
    } else {
      rep.verdict = "explained";
      c << " The remaining residual shows no structure.";
    }
  }
  rep.conclusion = c.str();
  rep.explained = rep.verdict == "explained";

  rep.costs = costs_;
  const auto sc = sim_.cost();
  rep.simulations = sc.simulations - sims0_;
  rep.reused = sc.reused;
  rep.simulation_wall_s = sc.wall_s - sim_wall0_;
  rep.simulations_by_experiment = sc.simulations_by_experiment;
  rep.total_wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  {
    const StageCost* top = nullptr;
    for (const auto& s : costs_)
      if (!top || s.simulations > top->simulations) top = &s;
    std::string exp_top;
    int en = -1;
    for (const auto& [e, n] : sc.simulations_by_experiment)
      if (n > en) en = n, exp_top = e;
    std::ostringstream os;
    if (top)
      os << "simulations: stage '" << top->stage << "' (" << top->simulations << " of " << rep.simulations
         << "), experiment '" << exp_top << "'; ";
    const double other = rep.total_wall_s - rep.simulation_wall_s;
    os << "wall time: " << (rep.simulation_wall_s >= other ? "simulations" : "surrogate fits and held-out refits")
       << " (" << fmt(std::max(rep.simulation_wall_s, other), 3) << " of " << fmt(rep.total_wall_s, 3) << " s)";
    rep.dominated_by = os.str();
  }
  nlohmann::json cands = nlohmann::json::array();
  for (const auto& k : opt_.candidates)
    cands.push_back({{"name", k.name}, {"param", k.param}, {"lo", k.lo}, {"hi", k.hi}, {"base", k.base}});
  rep.reproduction = {{"simulator", sim_.describe()},
                      {"dataset", ds_.name},
                      {"dataset_rows", ds_.rows.size()},
                      {"options",
                       {{"max_simulations", opt_.max_simulations},
                        {"max_rounds", opt_.max_rounds},
                        {"significance", opt_.significance},
                        {"min_relative_improvement", opt_.min_relative_improvement},
                        {"min_aicc_gain", opt_.min_aicc_gain},
                        {"base_levels", opt_.base_levels},
                        {"base_seeds", opt_.base_seeds},
                        {"refine_seed", opt_.refine_seed},
                        {"test_seed", opt_.test_seed},
                        {"reference_rps", opt_.reference_rps},
                        {"adhesion_range_n", {opt_.adhesion_min_n, opt_.adhesion_max_n}},
                        {"fixed_params", opt_.fixed_params},
                        {"fixed_options", opt_.fixed_options},
                        {"candidates", cands}}}};
  rep.warnings = warnings_;
  for (const auto& w : sim_.warnings()) rep.warnings.push_back("simulator: " + w);
  return rep;
}

}  // namespace

Result<LoopReport> run_loop(const Dataset& dataset, Simulator& simulator, const LoopOptions& options) {
  Engine e(dataset, simulator, options);
  return e.run();
}

}  // namespace dem::loop
