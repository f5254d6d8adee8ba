#include "dem/contact/restitution.hpp"

#include <algorithm>
#include <cmath>

#include "dem/contact/law.hpp"

namespace dem::contact {
namespace {

// The collision in units where ω0 = 1: contact duration and exit speed ratio.
struct Collision {
  double duration;     // ω0·t_c
  double restitution;  // −δ'(t_c)/v0
};

// Near ζ = 1 both closed forms lose precision (ω or Ω → 0); the collision is a smooth
// function of ζ there, so evaluate just off the critical point.
constexpr double kCriticalGap = 1e-7;

Collision underdamped(double zeta, DashpotLaw law) {
  const double w = std::sqrt(1.0 - zeta * zeta);  // ω/ω0
  const double b = zeta;                           // β/ω0
  double wt = kPi;                                 // ω·t_c
  if (law == DashpotLaw::kClamped) wt = kPi - std::atan2(2.0 * b * w, 1.0 - 2.0 * b * b);
  const double t = wt / w;
  const double decay = std::exp(-b * t);
  const double e = (law == DashpotLaw::kUnclamped) ? decay
                                                   : decay * (b / w * std::sin(wt) - std::cos(wt));
  return {t, e};
}

Collision overdamped_clamped(double zeta) {
  const double b = zeta;
  const double big_omega = std::sqrt(b * b - 1.0);
  const double l_plus = -b + big_omega, l_minus = -b - big_omega;
  const double t = std::log((1.0 + 2.0 * b * l_minus) / (1.0 + 2.0 * b * l_plus)) / (2.0 * big_omega);
  const double rate = (l_plus * std::exp(l_plus * t) - l_minus * std::exp(l_minus * t)) / (2.0 * big_omega);
  return {t, -rate};
}

Collision collision(double zeta, DashpotLaw law) {
  if (law == DashpotLaw::kUnclamped) {
    if (zeta >= 1.0) return {INFINITY, 0.0};  // no rebound without a pulling dashpot... nor with one
    return underdamped(zeta, law);
  }
  if (std::abs(zeta - 1.0) < kCriticalGap) zeta = 1.0 + kCriticalGap;
  return zeta < 1.0 ? underdamped(zeta, law) : overdamped_clamped(zeta);
}

}  // namespace

double restitution_for_damping_ratio(double zeta, DashpotLaw law) {
  if (zeta <= 0) return 1.0;
  return collision(zeta, law).restitution;
}

double damping_ratio_for_restitution(double e, DashpotLaw law) {
  if (e >= 1.0) return 0.0;
  if (law == DashpotLaw::kUnclamped) {
    const double l = std::log(e);
    return -l / std::sqrt(kPi * kPi + l * l);
  }
  // Bracket: e(ζ) falls below any e > 0 for ζ large enough (e ~ 1/(4ζ²) as ζ → ∞).
  constexpr int kMaxBracketDoublings = 60;
  constexpr int kBisectionSteps = 200;
  double lo = 0.0, hi = 1.0;
  for (int i = 0; i < kMaxBracketDoublings && restitution_for_damping_ratio(hi, law) > e; ++i) hi *= 2.0;
  for (int it = 0; it < kBisectionSteps && hi - lo > 1e-15 * hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (restitution_for_damping_ratio(mid, law) > e) lo = mid; else hi = mid;
  }
  return 0.5 * (lo + hi);
}

double contact_time(double k, double m_eff, double zeta, DashpotLaw law) {
  return collision(zeta, law).duration / std::sqrt(k / m_eff);
}

SteppedImpact stepped_restitution(double zeta, double h, DashpotLaw law, int phases) {
  // Units with k = m* = 1 (ω0 = 1, dt = h). The relative motion of a head-on pair, or of a
  // sphere and a wall, under the core's step: the force is evaluated after the drift
  // with the half-step velocity, and kicks the velocity for a whole step.
  NormalParams normal;
  normal.stiffness = 1.0;
  normal.law = law;
  const double gamma = 2.0 * zeta;
  const long max_steps = long(40.0 / h) + 100;  // ~10 contact times: an impact is over by then
  SteppedImpact out{0.0, INFINITY, -INFINITY};
  for (int k = 0; k < phases; ++k) {
    const double phase = (double(k) + 0.5) / double(phases);
    double rate = 1.0;                          // dδ/dt, approaching at unit speed
    double overlap = -(2.0 + phase) * h;        // a little before the first force
    bool touched = false;
    for (long s = 0; s < max_steps; ++s) {
      overlap += h * rate;
      const double v_n = -rate;
      if (!touching(overlap, v_n, h)) {
        if (touched) break;  // the contact is over
        continue;
      }
      touched = true;
      rate -= h * normal_force(normal, overlap, v_n, gamma, h).force;
    }
    const double e = -rate;
    out.mean += e / double(phases);
    out.min = std::min(out.min, e);
    out.max = std::max(out.max, e);
  }
  return out;
}

StepDamping step_damping_for_restitution(double e, DashpotLaw law, double max_dt_fraction) {
  StepDamping table;
  const double zeta0 = damping_ratio_for_restitution(e, law);
  table.zeta.fill(zeta0);
  // The lightest pair has the largest h: dt = f π√(m*/k) gives h = f π.
  table.h_max = max_dt_fraction * kPi;
  if (e >= 1.0 || !(table.h_max > 0)) return table;
  const double spacing = table.h_max / double(StepDamping::kNodes - 1);
  table.inv_spacing = 1.0 / spacing;
  // Eight start positions: the averaged force leaves a spread of about 1 % at e = 0.1
  // between them, so their mean is what an impact at a random moment gives.
  constexpr int kPhases = 8;
  constexpr int kBisectionSteps = 48;
  double previous = zeta0;
  for (int node = 1; node < StepDamping::kNodes; ++node) {
    const double h = spacing * double(node);
    // A larger step dissipates more, so the previous node's ratio is usually too much:
    // widen upwards until it is, then bisect.
    double lo = 0.0, hi = previous;
    for (int i = 0; i < 20 && stepped_restitution(hi, h, law, kPhases).mean > e; ++i) hi *= 1.25;
    for (int it = 0; it < kBisectionSteps; ++it) {
      const double mid = 0.5 * (lo + hi);
      if (stepped_restitution(mid, h, law, kPhases).mean > e) lo = mid; else hi = mid;
    }
    previous = 0.5 * (lo + hi);
    table.zeta[std::size_t(node)] = previous;
  }
  return table;
}

}  // namespace dem::contact
