#pragma once
// Tangential term: the Cundall–Strack spring with history and a Coulomb cap.
#include "dem/contact/term.hpp"

namespace dem::contact {

struct TangentialParams {
  double stiffness_ratio = 2.0 / 7.0;  // k_t / k_n
  // γ_t / γ_n: 2/7 gives a sphere's sticking tangential oscillation the normal one's damping
  // ratio; γ_t = γ_n (LIGGGHTS' default) rings in a sticking bed at 0.06 of the collision time
  // (tests/core/test_system.cpp, Stability).
  double damping_ratio = 2.0 / 7.0;
  double friction = 0.36;              // μ
};

// Keeps a history vector in the current tangent plane as the contact turns: remove the
// normal component and restore the length, so a rigid rotation of the pair rotates the
// stored elongation with it (as in LIGGGHTS/LAMMPS "history rotation"). The length is
// restored only when the tilt is noticeable: below a relative normal component of 1e-4
// the projection changes the length by under 5e-9, and the square root and division
// are saved on almost every step of almost every contact.
constexpr double kRescaleTilt2 = 1e-8;  // (h·n)²/|h|² above which the length is restored
DEM_KERNEL void rotate_into_plane(Vec3& h, const Vec3& n) {
  const double hn = h.dot(n);
  const double len2 = h.squaredNorm();
  h -= hn * n;
  if (hn * hn > kRescaleTilt2 * len2) {
    const double new2 = len2 - hn * hn;
    if (new2 > 0) h *= std::sqrt(len2 / new2);
  }
}

// Cundall & Strack (Géotechnique 29 (1979) 47) tangential spring with Coulomb limit:
//   ξ ← ξ + v_t dt,  F_t = −k_t ξ − γ_t v_t;  |F_t| ≤ μ F_n, and when sliding the spring
//   alone carries the capped force, −k_t ξ = F_t (the dashpot acts while sticking only,
//   as in Cundall & Strack's model). Resetting the spring so that spring and dashpot
//   together make the cap (LIGGGHTS' rule) stores the dashpot's force in the spring with
//   the opposite sign; as the slip slows, that stored force cancels friction, and a
//   sphere sliding onto a plane got 37 % of the impulse μ J_n at e = 0.1.
// F_n here is the repulsive (spring-dashpot) part, so an adhesive contact at rest keeps
// its friction.
DEM_KERNEL Vec3 tangential_force(const TangentialParams& p, double k_n, double gamma_n, double fn,
                                 const Vec3& n, const Vec3& v_t, double dt, Vec3& shear) {
  rotate_into_plane(shear, n);
  shear += v_t * dt;
  const double k_t = p.stiffness_ratio * k_n;
  const double gamma_t = p.damping_ratio * gamma_n;
  Vec3 ft = -k_t * shear - gamma_t * v_t;
  const double cap = p.friction * (fn > 0 ? fn : 0.0);
  const double ft2 = ft.squaredNorm();
  if (ft2 > cap * cap) {
    ft *= cap / std::sqrt(ft2);
    shear = -ft / k_t;
  }
  return ft;
}

inline Status check(const TangentialParams& p, const std::string& prefix) {
  if (!(std::isfinite(p.stiffness_ratio) && p.stiffness_ratio > 0 && p.stiffness_ratio <= 10))
    return bad_term_value(prefix, "tangential_stiffness_ratio", "k_t/k_n must lie in (0, 10]");
  if (!finite_nonneg(p.damping_ratio) || p.damping_ratio > 10)
    return bad_term_value(prefix, "tangential_damping_ratio", "gamma_t/gamma_n must lie in [0, 10]");
  if (!finite_nonneg(p.friction) || p.friction > 10)
    return bad_term_value(prefix, "friction", "friction coefficient must lie in [0, 10]");
  return Status::Ok();
}

}  // namespace dem::contact
