#include "dem/contact/params.hpp"

#include <cmath>

namespace dem::contact {

void finalize(InteractionParams& p, double max_dt_fraction) {
  p.normal.damping_ratio = damping_ratio_for_restitution(p.normal.restitution, p.normal.law);
  p.normal.step_damping = step_damping_for_restitution(p.normal.restitution, p.normal.law, max_dt_fraction);
  const double theta = p.bridge.contact_angle;
  p.bridge.rupture_distance = p.bridge.enabled() ? (1.0 + 0.5 * theta) * std::cbrt(p.bridge.volume) : 0.0;
}

namespace {
bool finite_nonneg(double v) { return std::isfinite(v) && v >= 0; }
}  // namespace

Status validate(const InteractionParams& p, const std::string& prefix) {
  auto bad = [&](const char* field, const std::string& why) {
    return Status(invalid_argument(prefix + "." + field, why));
  };
  if (!(std::isfinite(p.normal.stiffness) && p.normal.stiffness > 0))
    return bad("stiffness", "normal stiffness must be a finite number > 0 N/m");
  if (!(std::isfinite(p.normal.restitution) && p.normal.restitution > 0 && p.normal.restitution <= 1))
    return bad("restitution", "restitution coefficient must lie in (0, 1]");
  if (!(std::isfinite(p.tangential.stiffness_ratio) && p.tangential.stiffness_ratio > 0 &&
        p.tangential.stiffness_ratio <= 10))
    return bad("tangential_stiffness_ratio", "k_t/k_n must lie in (0, 10]");
  if (!finite_nonneg(p.tangential.damping_ratio) || p.tangential.damping_ratio > 10)
    return bad("tangential_damping_ratio", "gamma_t/gamma_n must lie in [0, 10]");
  if (!finite_nonneg(p.tangential.friction) || p.tangential.friction > 10)
    return bad("friction", "friction coefficient must lie in [0, 10]");
  if (!finite_nonneg(p.adhesion_force) || p.adhesion_force > 1.0)
    return bad("adhesion_force", "adhesion force must lie in [0, 1] N");
  if (!finite_nonneg(p.rolling.friction) || p.rolling.friction > 1)
    return bad("rolling_friction", "rolling friction coefficient must lie in [0, 1]");
  if (p.rolling.model != RollingModel::kNone && p.rolling.friction == 0)
    return bad("rolling_friction", "a rolling model needs a rolling friction coefficient > 0");
  if (!finite_nonneg(p.rolling.damping_ratio) || p.rolling.damping_ratio > 10)
    return bad("rolling_damping", "EPSD rolling damping ratio must lie in [0, 10]");
  if (!finite_nonneg(p.bridge.volume) || p.bridge.volume > 1e-6)
    return bad("liquid_bridge_volume", "liquid bridge volume must lie in [0, 1e-6] m^3");
  if (!finite_nonneg(p.bridge.surface_tension) || p.bridge.surface_tension > 1)
    return bad("surface_tension", "surface tension must lie in [0, 1] N/m");
  if (!finite_nonneg(p.bridge.contact_angle) || p.bridge.contact_angle >= kPi / 2)
    return bad("contact_angle", "liquid contact angle must lie in [0, 90) degrees");
  return Status::Ok();
}

}  // namespace dem::contact
