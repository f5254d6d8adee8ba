#pragma once
// Pendular liquid bridge (Willett, Adams, Johnson & Seville, Langmuir 16 (2000) 9396)
// with rupture distance from Lian, Thornton & Adams, J. Colloid Interface Sci. 161 (1993) 138.
#include "dem/contact/term.hpp"

namespace dem::contact {

struct LiquidBridgeParams {
  double volume = 0;             // V, m³ per bridge (0 = no bridges)
  double surface_tension = 0.072;// Γ, N/m
  double contact_angle = 0;      // θ, rad
  // Derived by finalize():
  double rupture_distance = 0;   // s_c = (1 + θ/2) V^{1/3}
  bool enabled() const { return volume > 0; }
};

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

inline Status check(const LiquidBridgeParams& p, const std::string& prefix) {
  if (!finite_nonneg(p.volume) || p.volume > 1e-6)
    return bad_term_value(prefix, "liquid_bridge_volume", "liquid bridge volume must lie in [0, 1e-6] m^3");
  if (!finite_nonneg(p.surface_tension) || p.surface_tension > 1)
    return bad_term_value(prefix, "surface_tension", "surface tension must lie in [0, 1] N/m");
  if (!finite_nonneg(p.contact_angle) || p.contact_angle >= kPi / 2)
    return bad_term_value(prefix, "contact_angle", "liquid contact angle must lie in [0, 90) degrees");
  return Status::Ok();
}

// The rupture distance s_c = (1 + θ/2) V^{1/3} (Lian et al. 1993).
inline void finalize(LiquidBridgeParams& p) {
  const double theta = p.contact_angle;
  p.rupture_distance = p.enabled() ? (1.0 + 0.5 * theta) * std::cbrt(p.volume) : 0.0;
}

}  // namespace dem::contact
