#pragma once
// The contact law: small stateless inline functions over plain parameter structs.
// evaluate_contact() runs the model terms in a fixed order:
//   1. normal spring-dashpot     2. tangential spring (Cundall–Strack) with Coulomb cap
//   3. constant adhesion         4. liquid bridge (across a gap too)
//   5. rolling resistance (EPSD or constant torque)
// Sign conventions: `normal` points from the partner (particle j or the wall) towards
// particle i; all forces are those on i; the partner receives −force.
#include <cmath>
#include <cstdint>

#include "dem/contact/params.hpp"

// The kernels run once per contact per step: force inlining so that the compiler sees
// the whole contact law in the pair loop (no calls, no spills of the geometry).
#define DEM_KERNEL [[gnu::always_inline]] inline

namespace dem::contact {

// Geometry and kinematics of one contact, computed once by the caller.
struct ContactGeometry {
  Vec3 normal;       // unit, partner → i
  double overlap;    // δ = R_i + R_j − |x_i − x_j| (> 0 in contact; −δ is the gap)
  double radius_i;   // lever arm from i's centre to the contact point
  double radius_j;   // lever arm of j (0 for a wall)
  double r_eff;      // R* = R_i R_j/(R_i + R_j); R_i against a wall
  double gamma_n;    // normal damping 2ζ√(k m*), m* = m_i m_j/(m_i + m_j) (m_i against a wall)
  double i_roll;     // EPSD rolling inertia [1/(I_i + m_i R_i²) + 1/(I_j + m_j R_j²)]⁻¹
  Vec3 v_rel;        // velocity of i's surface at the contact relative to the partner's
  Vec3 w_rel;        // ω_i − ω_partner
};

// History carried by a contact from step to step (stored by the caller, per contact).
struct ContactHistoryRef {
  Vec3& shear;        // tangential spring elongation ξ (in the tangent plane)
  Vec3& roll;         // EPSD elastic rolling torque M_r^k (in the tangent plane)
  std::uint8_t& bridge;  // 1 while a liquid bridge exists
};

struct ContactForce {
  Vec3 force = Vec3::Zero();     // on i
  Vec3 torque_i = Vec3::Zero();
  Vec3 torque_j = Vec3::Zero();  // on the partner particle (unused for walls)
  bool touching = false;         // the surfaces overlap during the step (touching())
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

// Willett et al. (2000), closed form for equal spheres (their eq. 12), extended to
// unequal spheres and to a sphere on a plane through the Derjaguin radius R = 2R*:
//   F = 2π R Γ cos θ / (1 + 2.1 S⁺ + 10 S⁺²),  S⁺ = (S/2) √(R/V),
// S the surface separation (0 in contact). Attractive magnitude.
DEM_KERNEL double liquid_bridge_force(const LiquidBridgeParams& p, double r_eff, double gap) {
  const double r = 2.0 * r_eff;
  const double s_plus = 0.5 * (gap > 0 ? gap : 0.0) * std::sqrt(r / p.volume);
  return 2.0 * kPi * r * p.surface_tension * std::cos(p.contact_angle) /
         (1.0 + 2.1 * s_plus + 10.0 * s_plus * s_plus);
}

// EPSD rolling stiffness, Ai et al. (2011) eq. 13: k_r = 2.25 k_n μ_r² R*².
DEM_KERNEL double epsd_rolling_stiffness(const RollingParams& p, double k_n, double r_eff) {
  return 2.25 * k_n * p.friction * p.friction * r_eff * r_eff;
}

// Rolling resistance torque on i. ω_r is the rolling part of ω_i − ω_j (its normal,
// twisting, component removed).
template <RollingModel kRoll>
DEM_KERNEL Vec3 rolling_torque(const RollingParams& p, double k_n, double fn, const ContactGeometry& g,
                           double dt, Vec3& roll) {
  if constexpr (kRoll == RollingModel::kNone) {
    return Vec3::Zero();
  } else {
    const Vec3& n = g.normal;
    const Vec3 w_r = g.w_rel - g.w_rel.dot(n) * n;
    const double m_max = p.friction * g.r_eff * (fn > 0 ? fn : 0.0);
    if constexpr (kRoll == RollingModel::kCdt) {
      // Model A of Ai et al.: M_r = −μ_r R* F_n ω_r/|ω_r|.
      const double w2 = w_r.squaredNorm();
      if (w2 == 0) return Vec3::Zero();
      return -m_max / std::sqrt(w2) * w_r;
    } else {
      // Model C (EPSD), Ai et al. eqs. 12–17: incremental spring torque
      // M^k ← M^k − k_r ω_r dt capped at μ_r R* F_n; viscous torque −η_r·2√(I_r k_r) ω_r
      // only while the spring is below its limit (full mobilisation: f = 0).
      const double k_r = epsd_rolling_stiffness(p, k_n, g.r_eff);
      rotate_into_plane(roll, n);
      roll -= k_r * dt * w_r;
      const double m2 = roll.squaredNorm();
      if (m2 > m_max * m_max) {
        roll *= m_max / std::sqrt(m2);
        return roll;
      }
      const double c_r = p.damping_ratio * 2.0 * std::sqrt(g.i_roll * k_r);
      return roll - c_r * w_r;
    }
  }
}

// The whole contact law for one contact touching during the step (touching()) or bridged
// (gap < s_c). A contact that is neither drops its history.
template <RollingModel kRoll, bool kBridge>
DEM_KERNEL ContactForce evaluate_contact(const InteractionParams& p, const ContactGeometry& g, double dt,
                                     ContactHistoryRef h) {
  ContactForce out;
  const Vec3& n = g.normal;
  const double v_n = g.v_rel.dot(n);
  if (!touching(g.overlap, v_n, dt)) {
    // Not touching: only an existing liquid bridge acts, until it ruptures at s_c.
    h.shear.setZero();
    h.roll.setZero();
    if constexpr (kBridge) {
      const double gap = -g.overlap;
      if (h.bridge && gap < p.bridge.rupture_distance) {
        out.force = -liquid_bridge_force(p.bridge, g.r_eff, gap) * n;
      } else {
        h.bridge = 0;
      }
    }
    return out;
  }
  out.touching = true;
  const Vec3 v_t = g.v_rel - v_n * n;
  const double gamma_n = g.gamma_n;
  const NormalContact normal = normal_force(p.normal, g.overlap, v_n, gamma_n, dt);
  const double fn = normal.force;
  const Vec3 ft = tangential_force(p.tangential, p.normal.stiffness, gamma_n, fn, n, v_t, dt, h.shear);
  double f_normal = fn - p.adhesion_force * normal.coverage;
  // The loops are compiled for the model of particle pairs and walls together, so this
  // class of contact may have no bridges (or no rolling resistance) of its own.
  if constexpr (kBridge) {
    if (p.bridge.enabled()) {
      h.bridge = 1;  // a bridge forms on contact
      f_normal -= liquid_bridge_force(p.bridge, g.r_eff, 0.0);
    }
  }
  out.force = f_normal * n + ft;
  const Vec3 n_x_ft = n.cross(ft);
  out.torque_i = -g.radius_i * n_x_ft;
  out.torque_j = -g.radius_j * n_x_ft;
  if constexpr (kRoll != RollingModel::kNone) {
    if (p.rolling.model != kRoll) return out;
    const Vec3 m_r = rolling_torque<kRoll>(p.rolling, p.normal.stiffness, fn, g, dt, h.roll);
    out.torque_i += m_r;
    out.torque_j -= m_r;
  }
  return out;
}

}  // namespace dem::contact
