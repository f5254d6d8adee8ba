#pragma once
// Rolling resistance. kEpsd: elastic-plastic spring-dashpot (Ai, Chen, Rotter & Ooi,
// Powder Technol. 206 (2011) 269, "model C"); kCdt: constant directional torque ("model A").
#include "dem/contact/term.hpp"
#include "dem/contact/terms/tangential.hpp"  // rotate_into_plane

namespace dem::contact {

enum class RollingModel { kNone, kEpsd, kCdt };

struct RollingParams {
  RollingModel model = RollingModel::kNone;
  double friction = 0;        // μ_r (dimensionless; torque limit μ_r R* F_n)
  double damping_ratio = 0.3; // η_r of EPSD
};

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

inline Status check(const RollingParams& p, const std::string& prefix) {
  if (!finite_nonneg(p.friction) || p.friction > 1)
    return bad_term_value(prefix, "rolling_friction", "rolling friction coefficient must lie in [0, 1]");
  if (p.model != RollingModel::kNone && p.friction == 0)
    return bad_term_value(prefix, "rolling_friction", "a rolling model needs a rolling friction coefficient > 0");
  if (!finite_nonneg(p.damping_ratio) || p.damping_ratio > 10)
    return bad_term_value(prefix, "rolling_damping", "EPSD rolling damping ratio must lie in [0, 10]");
  return Status::Ok();
}

}  // namespace dem::contact
