#pragma once
// Parameters of the contact model, one plain struct per model term ("slot"). The model
// terms are evaluated in a fixed, documented order by dem::contact::evaluate_contact
// (kernels.hpp): geometry → normal → tangential → adhesion → liquid bridge → rolling.
// Validation lives in validate(); the kernels assume valid parameters.
#include <string>

#include "dem/contact/restitution.hpp"
#include "dem/types.hpp"

namespace dem::contact {

// Linear spring-dashpot normal force (Hooke), damping from the restitution coefficient.
struct NormalParams {
  double stiffness = 7000.0;  // k_n, N/m (the seed's Table 1)
  double restitution = 0.1;   // e, (0, 1]
  DashpotLaw law = DashpotLaw::kClamped;  // kClamped = LIGGGHTS limitForce (docs/physics.md: why)
  // Derived by finalize(): ζ that gives `restitution` under `law` in continuous time, and
  // the ζ that gives it through the core's time step, against the step (restitution.hpp).
  double damping_ratio = 0;
  StepDamping step_damping;
};

// Cundall–Strack tangential spring with history and Coulomb cap.
struct TangentialParams {
  double stiffness_ratio = 2.0 / 7.0;  // k_t / k_n
  // γ_t / γ_n: 2/7 gives a sphere's sticking tangential oscillation the normal one's damping
  // ratio; γ_t = γ_n (LIGGGHTS' default) rings in a sticking bed at 0.06 of the collision time
  // (tests/core/test_system.cpp, Stability).
  double damping_ratio = 2.0 / 7.0;
  double friction = 0.36;              // μ
};

enum class RollingModel { kNone, kEpsd, kCdt };

// Rolling resistance. kEpsd: elastic-plastic spring-dashpot (Ai, Chen, Rotter & Ooi,
// Powder Technol. 206 (2011) 269, "model C"); kCdt: constant directional torque ("model A").
struct RollingParams {
  RollingModel model = RollingModel::kNone;
  double friction = 0;        // μ_r (dimensionless; torque limit μ_r R* F_n)
  double damping_ratio = 0.3; // η_r of EPSD
};

// Pendular liquid bridge (Willett, Adams, Johnson & Seville, Langmuir 16 (2000) 9396)
// with rupture distance from Lian, Thornton & Adams, J. Colloid Interface Sci. 161 (1993) 138.
struct LiquidBridgeParams {
  double volume = 0;             // V, m³ per bridge (0 = no bridges)
  double surface_tension = 0.072;// Γ, N/m
  double contact_angle = 0;      // θ, rad
  // Derived by finalize():
  double rupture_distance = 0;   // s_c = (1 + θ/2) V^{1/3}
  bool enabled() const { return volume > 0; }
};

// Everything one class of contact (particle–particle or particle–wall) needs.
struct InteractionParams {
  NormalParams normal;
  TangentialParams tangential;
  double adhesion_force = 0;  // constant attraction while in contact, N (the seed's model)
  RollingParams rolling;
  LiquidBridgeParams bridge;

  // How far beyond contact this interaction reaches (a liquid bridge acts across a gap).
  double reach() const { return bridge.enabled() ? bridge.rupture_distance : 0.0; }
};

// Fills the derived fields (damping ratios, rupture distance); the step table covers
// steps up to `max_dt_fraction` of step_time_scale() (restitution.hpp).
void finalize(InteractionParams& p, double max_dt_fraction = 0.5);

// Rejects bad parameters; `prefix` names the group ("pp" or "pw") in the error's field.
Status validate(const InteractionParams& p, const std::string& prefix);

}  // namespace dem::contact
