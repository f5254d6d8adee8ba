#pragma once
// Linear spring-dashpot collisions: the damping that yields a set restitution
// coefficient e, and the contact duration, for both dashpot laws.
//
// Equation of the overlap δ during a collision (reduced mass m*, stiffness k, damping
// coefficient γ = 2ζ√(k m*), β = γ/(2m*) = ζω0, ω0 = √(k/m*), ω = √(ω0² − β²)):
//     m* δ'' + γ δ' + k δ = 0,  δ(0) = 0, δ'(0) = v0,
// so δ(t) = (v0/ω) e^{−βt} sin ωt.
//
// Unclamped law (the dashpot may pull): contact ends when δ = 0 at t = π/ω, and
//     e = exp(−βπ/ω)  ⇔  ζ = −ln e / √(π² + ln² e)
// (textbook; e.g. Schwager & Pöschel, Phys. Rev. E 78, 051304 (2008), eq. 3).
//
// Clamped law (force max(0, kδ + γδ'), LIGGGHTS "limitForce"): the contact ends when the
// force first reaches zero, kδ + γδ' = 0, i.e. (ω0² − 2β²) sin ωt + 2βω cos ωt = 0, at
//     t_c = (π − φ)/ω,  φ = atan2(2βω, ω0² − 2β²)
// after which the sphere leaves with the velocity it has then; the restitution is
//     e = −δ'(t_c)/v0 = e^{−β t_c} (β/ω · sin ωt_c − cos ωt_c)
// (Schwager & Pöschel, Phys. Rev. E 78, 051304 (2008), "Coefficient of restitution
// and linear-dashpot model revisited", their eqs. for the force-free end of contact).
// For ζ → 1 this tends to e^{−2} ≈ 0.135: smaller e (the seed's e = 0.1) needs an
// overdamped dashpot, ζ > 1, where δ(t) = v0/(2Ω)(e^{λ₊t} − e^{λ₋t}), λ± = −β ± Ω,
// Ω = √(β² − ω0²); the force vanishes at
//     t_c = ln[(ω0² + 2βλ₋)/(ω0² + 2βλ₊)] / (2Ω),   e = −δ'(t_c)/v0.
// e(ζ) is monotone decreasing over ζ ∈ (0, ∞), so ζ is found by bisection.
//
// Those are the laws in continuous time. The core integrates them with a time step dt,
// and at the jobs' step (h = dt ω0 = 0.19) the explicit dashpot, which acts on the
// half-step velocity, dissipates more than the continuous law: e = 0.1 came out at 0.081
// sphere-wall and 0.067 sphere-sphere. StepDamping holds, for each step size
// h = dt ω0, the damping ratio that gives e through the core's own integrator (its
// kick-drift-kick step and its interval-averaged normal force, terms/normal.hpp), solved on
// the exact one-dimensional recurrence of a head-on impact and averaged over where in a
// step the contact begins (docs/physics.md, "The contact law at the jobs' time step").
#include <array>
#include <cmath>

#include "dem/types.hpp"

namespace dem::contact {

enum class DashpotLaw { kUnclamped, kClamped };

// Damping ratio against h = dt·ω0 (ω0 = √(k/m*)), tabulated on [0, h_max] and linear in
// between; h = 0 is the continuous law. Above h_max (a step the core refuses) the last value.
struct StepDamping {
  static constexpr int kNodes = 49;
  double h_max = 0;
  double inv_spacing = 0;
  std::array<double, kNodes> zeta{};

  double at(double h) const {
    const double u = h * inv_spacing;
    if (!(u < double(kNodes - 1))) return zeta[kNodes - 1];
    const int k = int(u);
    const double w = u - double(k);
    return zeta[std::size_t(k)] + w * (zeta[std::size_t(k) + 1] - zeta[std::size_t(k)]);
  }
};

// The table for restitution e under `law`, covering every step up to `max_dt_fraction` of
// step_time_scale() (the largest step the core accepts).
StepDamping step_damping_for_restitution(double e, DashpotLaw law, double max_dt_fraction);

// Restitution of a head-on impact integrated by the core's step at h = dt·ω0 with damping
// ratio ζ, averaged over `phases` evenly spaced positions of the contact's start within a
// step (phases = 1: the contact starts exactly at a step). Also gives the spread.
struct SteppedImpact {
  double mean = 0, min = 0, max = 0;
};
SteppedImpact stepped_restitution(double zeta, double h, DashpotLaw law, int phases);

// Damping ratio ζ > 0 (above 1 for clamped e < e^{-2}) that gives restitution e ∈ (0, 1] under `law`.
double damping_ratio_for_restitution(double e, DashpotLaw law);

// Restitution the law gives for damping ratio ζ ≥ 0 (ζ ≥ 1 only for the clamped law;
// the unclamped law has no rebound then and returns 0).
double restitution_for_damping_ratio(double zeta, DashpotLaw law);

// Contact duration for stiffness k, reduced mass m_eff and damping ratio ζ.
double contact_time(double k, double m_eff, double zeta, DashpotLaw law);

// The time scale the time step is measured in: the spring's half period π√(m*/k). Not the
// contact duration, which the damping and the dashpot law shorten (to 0.59 of it at
// e = 0.1 under the clamped law): the step the integrator needs is set by the stiffness,
// and the damping is solved for whatever step is used (StepDamping).
inline double step_time_scale(double k, double m_eff) { return kPi * std::sqrt(m_eff / k); }

}  // namespace dem::contact
