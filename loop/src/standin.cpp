// STAND-IN simulator: analytic, not DEM. Shapes assumed (x/(x + x0) saturation for each
// cohesive or resisting term, because each such term stops mattering once it dominates
// the contact):
//
//   kappa_a = a / (a + 4e-7 N)                 particle-particle adhesion a
//   kappa_w = a_w / (a_w + 4e-7 N)             particle-wall adhesion (a_w = a when unset)
//   kappa_b = V / (V + 4e-16 m^3) * gamma cos(theta) / 0.072
//             capillary bridges: the Willett force at contact barely depends on the
//             volume V, but the rupture distance (~V^(1/3)) and so the reach of the
//             bridge network grows with it, and the force scales with gamma cos(theta)
//   m_r     = mu_r / (mu_r + 0.15)             rolling resistance
//   phi_f   = atan(mu_pp) in degrees           Coulomb friction
//   s       = sigma of ln d (0 for "mono")     size spread
//
//   repose [deg] = 0.9 phi_f + 14 + 45 kappa_a + 15 kappa_b + 30 m_r - 8 s
//   porosity     = 0.40 + 0.02 (mu_pp - 0.36) + 0.30 kappa_a + 0.35 kappa_b + 0.05 m_r - 0.15 s
//   rho_b        = rho_p (1 - porosity)
//   alpha [g/rev]= rho_b V_rev eta,  V_rev = pi/4 (D_f^2 - D_s^2) pitch (swept volume)
//   eta          = 0.62 exp(-[2.0 kappa_a + 1.0 kappa_b + 0.25 m_r + 1.2 (mu_pp - 0.36)])
//                       exp(-sqrt(L / 0.215 m) [0.12 + 0.6 kappa_w + 0.5 (mu_pw - 0.7)])
//   X [g/s]      = alpha N   (the seed's eq. 2 holds exactly in the stand-in)
//
// Meaning of the coefficients: with the seed's Table 1 material the repose angle runs
// from ~32 deg without adhesion to ~67 deg at ~1.5e-6 N (the seed's 35-67 deg), the
// porosity from 0.40 to ~0.63, and alpha falls by an order of magnitude, more in the
// long feeder (wall contact grows with the length; sqrt because the plug is not in
// contact with the barrel all the way). Terms are made distinguishable on purpose, as
// they are in DEM: adhesion loosens the packing strongly, rolling resistance steepens
// the heap with little effect on packing or feed, bridges loosen packing more than they
// steepen the heap, friction lowers the feed rate strongly, a size spread packs denser,
// wall adhesion only touches the feeders.
//
// Noise per run (one seed): repose 0.8 deg, porosity 0.004 (bulk density follows it),
// alpha 2 % (feed rate follows it), drawn from a generator seeded by (point, seed), so
// the same point and seed always give the same numbers.
#include "dem/loop/standin.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

namespace dem::loop {

namespace {

// FNV-1a: a hash that is the same on every platform, so noise is reproducible anywhere.
std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

double get(const ParamMap& p, const char* k, double def) {
  auto it = p.find(k);
  return it == p.end() ? def : it->second;
}

}  // namespace

Result<std::map<std::string, double>> StandinSimulator::response(const SimPoint& pt) {
  const ParamMap& p = pt.params;
  const double a = get(p, "adhesion_force", 0);
  const double aw = get(p, "wall_adhesion_force", a);
  const double mu = get(p, "friction_pp", 0.36), muw = get(p, "friction_pw", 0.7);
  const double mur = get(p, "rolling_friction", 0);
  const double v = get(p, "liquid_bridge_volume", 0);
  const double gamma = get(p, "surface_tension", 0.072), theta = get(p, "contact_angle_deg", 0);
  const double rho_p = get(p, "density", 1521);
  auto opt = pt.options.find("size_distribution");
  const bool lognormal = opt != pt.options.end() && opt->second == "lognormal";
  const double spread = lognormal ? get(p, "size_spread", 0.1) : 0.0;
  if (a < 0 || aw < 0 || mur < 0 || v < 0 || mu < 0 || muw < 0 || spread < 0 || !(rho_p > 0))
    return invalid_argument("params", "stand-in: negative or invalid parameter");

  const double ka = a / (a + 4e-7), kw = aw / (aw + 4e-7);
  const double kb = v / (v + 4e-16) * gamma * std::cos(theta * kPi / 180) / 0.072;
  const double mr = mur / (mur + 0.15);
  const double phif = std::atan(mu) * 180 / kPi;
  std::map<std::string, double> out;
  if (pt.experiment == Experiment::kRepose) {
    double rep = 0.9 * phif + 14 + 45 * ka + 15 * kb + 30 * mr - 8 * spread;
    double por = 0.40 + 0.02 * (mu - 0.36) + 0.30 * ka + 0.35 * kb + 0.05 * mr - 0.15 * spread;
    rep = std::clamp(rep, 5.0, 89.0);
    por = std::clamp(por, 0.26, 0.95);
    out["repose_angle_deg"] = rep;
    out["porosity"] = por;
    out["bulk_density_kg_m3"] = rho_p * (1 - por);
    return out;
  }
  if (pt.experiment == Experiment::kNone) return invalid_argument("experiment", "nothing to simulate");
  const bool shortf = pt.experiment == Experiment::kShortFeeder;
  const double len = get(p, "feeder_length", shortf ? 0.215 : 1.155);
  const double df = get(p, "flight_diameter", 0.035), ds = get(p, "shaft_diameter", 0.018);
  const double pitch = get(p, "pitch", 0.030), rps = get(p, "rps", 0.8);
  double por = std::clamp(0.40 + 0.02 * (mu - 0.36) + 0.30 * ka + 0.35 * kb + 0.05 * mr - 0.15 * spread, 0.26, 0.95);
  const double rho_b = rho_p * (1 - por);
  const double vrev = kPi / 4 * (df * df - ds * ds) * pitch;
  const double eta = 0.62 * std::exp(-(2.0 * ka + 1.0 * kb + 0.25 * mr + 1.2 * (mu - 0.36))) *
                     std::exp(-std::sqrt(len / 0.215) * (0.12 + 0.6 * kw + 0.5 * (muw - 0.7)));
  const double alpha = rho_b * vrev * eta * 1000;  // g/rev
  out[shortf ? "alpha_short" : "alpha_long"] = alpha;
  out["feed_rate_g_s"] = alpha * rps;
  return out;
}

Result<std::vector<SimOutcome>> StandinSimulator::evaluate(const SimRequest& req) {
  const auto t0 = std::chrono::steady_clock::now();
  if (req.seeds.empty()) return invalid_argument("seeds", "at least one replicate seed");
  std::vector<SimOutcome> outs;
  for (const auto& pt : req.points) {
    auto clean = response(pt);
    if (!clean.ok()) return clean.error();
    std::map<std::string, std::vector<double>> reps;
    for (auto seed : req.seeds) {
      const std::uint64_t h = fnv1a(pt.key());
      std::seed_seq sq{static_cast<std::uint32_t>(h), static_cast<std::uint32_t>(h >> 32),
                       static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)};
      std::mt19937_64 rng(sq);
      std::normal_distribution<double> z(0, 1);
      const double s = options_.noise_scale;
      if (pt.experiment == Experiment::kRepose) {
        // The noise keeps a heap a heap: no angle beyond 90 deg, no porosity beyond 0..1.
        const double por = std::clamp((*clean)["porosity"] + s * 0.004 * z(rng), 0.0, 0.99);
        reps["repose_angle_deg"].push_back(std::clamp((*clean)["repose_angle_deg"] + s * 0.8 * z(rng), 0.0, 90.0));
        reps["porosity"].push_back(por);
        reps["bulk_density_kg_m3"].push_back((*clean)["bulk_density_kg_m3"] / (1 - (*clean)["porosity"]) * (1 - por));
      } else {
        const double f = 1 + s * 0.02 * z(rng);
        for (const auto& [k, v] : *clean) reps[k].push_back(v * f);
      }
      ++cost_.simulations;
      ++cost_.simulations_by_experiment[std::string(experiment_name(pt.experiment))];
    }
    SimOutcome o;
    for (const auto& [k, vals] : reps) {
      double m = 0;
      for (double v : vals) m += v;
      m /= vals.size();
      double ss = 0;
      for (double v : vals) ss += (v - m) * (v - m);
      const int n = static_cast<int>(vals.size());
      o[k] = {m, n > 1 ? std::sqrt(ss / (n - 1) / n) : kNan, n};
    }
    outs.push_back(std::move(o));
  }
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  cost_.wall_s += dt;
  return outs;
}

nlohmann::json StandinSimulator::describe() const {
  return {{"simulator", "standin"},
          {"what", "analytic stand-in for the DEM (closed-form shapes in loop/src/standin.cpp); not DEM results"},
          {"noise_scale", options_.noise_scale}};
}

}  // namespace dem::loop
