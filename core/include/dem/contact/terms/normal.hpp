#pragma once
// Normal term: the linear spring-dashpot (Hooke), damped to the set restitution at the
// core's own time step (restitution.hpp), with the dashpot clamped so that it never pulls
// (LIGGGHTS "limitForce", docs/physics.md: why).
#include "dem/contact/restitution.hpp"
#include "dem/contact/term.hpp"

namespace dem::contact {

struct NormalParams {
  double stiffness = 7000.0;  // k_n, N/m (the seed's Table 1)
  double restitution = 0.1;   // e, (0, 1]
  DashpotLaw law = DashpotLaw::kClamped;  // kClamped = LIGGGHTS limitForce (docs/physics.md: why)
  // Derived by finalize(): ζ that gives `restitution` under `law` in continuous time, and
  // the ζ that gives it through the core's time step, against the step (restitution.hpp).
  double damping_ratio = 0;
  StepDamping step_damping;
};

// Whether a contact acts during the step: the overlap reached at either half step,
// δ ± |v_n| dt/2, is positive (so a contact also acts from a gap it closes within half a step).
DEM_KERNEL bool touching(double overlap, double v_n, double dt) {
  return overlap + 0.5 * dt * std::abs(v_n) > 0;
}

struct NormalContact {
  double force;     // repulsive spring-dashpot force, positive = repulsive
  double coverage;  // the fraction of the step the surfaces overlap, in (0, 1]
};

// Linear spring-dashpot, F_n = k δ − γ_n v_n (v_n = v_rel·n < 0 while approaching),
// clamped at 0 under DashpotLaw::kClamped, averaged over the step the force acts for.
// A force evaluated once a step acts for the whole step; where the contact begins or ends
// within it, it is the average over the step of the law along δ(s) = δ − v_n s,
// s ∈ [−dt/2, dt/2], counting only where the law acts (δ > 0, and F > 0 when clamped).
// Away from the ends it is the law itself. Without the average, the dashpot's jump at
// first touch acts for a step whatever part of it the contact takes, and e = 0.1 varies
// from 0.67 to 0.89 e with that moment; with it, from 0.99 to 1.01 (docs/physics.md).
DEM_KERNEL NormalContact normal_force(const NormalParams& p, double overlap, double v_n, double gamma_n, double dt) {
  const double half = 0.5 * dt * std::abs(v_n);  // |δ'| dt/2
  const double top = overlap + half;             // the larger half-step overlap
  if (!(top > 0)) return {0.0, 0.0};
  const double bottom = overlap - half;
  const double span = half + half;
  const double law = p.stiffness * overlap - gamma_n * v_n;
  NormalContact out;
  out.coverage = bottom > 0 ? 1.0 : top / span;
  if (p.law == DashpotLaw::kClamped && v_n > 0) {
    // Leaving: the clamped law ends where the force reaches zero, which lies inside the
    // overlap; the force runs from law − k·half to law + k·half over the step.
    const double kh = p.stiffness * half;
    const double force_top = law + kh;
    out.force = law - kh > 0 ? law : (force_top > 0 ? 0.5 * force_top * (force_top / (kh + kh)) : 0.0);
  } else {
    // In contact for the part `coverage`, at the mean overlap top/2 there.
    out.force = bottom > 0 ? law : out.coverage * (p.stiffness * (0.5 * top) - gamma_n * v_n);
  }
  return out;
}

// γ_n = 2ζ√(k m*), with ζ the damping ratio that returns the set restitution at this step
// (StepDamping, restitution.hpp) for this pair's h = dt √(k/m*).
DEM_KERNEL double normal_damping(const NormalParams& p, double m_eff, double dt) {
  const double root = std::sqrt(p.stiffness * m_eff);
  return 2.0 * p.step_damping.at(dt * p.stiffness / root) * root;
}

inline Status check(const NormalParams& p, const std::string& prefix) {
  if (!(std::isfinite(p.stiffness) && p.stiffness > 0))
    return bad_term_value(prefix, "stiffness", "normal stiffness must be a finite number > 0 N/m");
  if (!(std::isfinite(p.restitution) && p.restitution > 0 && p.restitution <= 1))
    return bad_term_value(prefix, "restitution", "restitution coefficient must lie in (0, 1]");
  return Status::Ok();
}

// The damping ratios that give the restitution, in continuous time and at each step up to
// `max_dt_fraction` of step_time_scale().
inline void finalize(NormalParams& p, double max_dt_fraction) {
  p.damping_ratio = damping_ratio_for_restitution(p.restitution, p.law);
  p.step_damping = step_damping_for_restitution(p.restitution, p.law, max_dt_fraction);
}

}  // namespace dem::contact
