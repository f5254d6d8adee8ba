#pragma once
// The contact law: which terms it has, in which order they act, and the parameters each
// takes. Each term is a unit in dem/contact/terms/ (its parameters, check and kernel);
// this file folds them into one law for particle pairs and particle–wall contacts:
//   1. normal spring-dashpot     2. tangential spring (Cundall–Strack) with Coulomb cap
//   3. constant adhesion         4. liquid bridge (across a gap too)
//   5. rolling resistance (EPSD or constant torque)
// and lists them in contact_terms(), from which the jobs take each term's spec fields,
// defaults and ranges, and validate() and finalize() their checks. Adding a term: its
// header in terms/ with its test, its member, registry entry, call (and history slot,
// if it keeps one) here, its section
// in docs/physics.md ("Contact terms"), and its Params field in proto/dem/v1/spec.proto
// (tests/core/test_contact_terms.cpp holds the registry against the proto and the docs).
// Sign conventions: `normal` points from the partner (particle j or the wall) towards
// particle i; all forces are those on i; the partner receives −force.
#include <cstdint>
#include <type_traits>

#include "dem/contact/term.hpp"
#include "dem/contact/terms/adhesion.hpp"
#include "dem/contact/terms/liquid_bridge.hpp"
#include "dem/contact/terms/normal.hpp"
#include "dem/contact/terms/rolling.hpp"
#include "dem/contact/terms/tangential.hpp"

namespace dem::contact {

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

// --- the registry: each term's job parameters, check and derived values -------------
namespace registry {
using P = InteractionParams;
using V = ParameterValue;
using K = TermParameter::Kind;

inline constexpr TermParameter kNormal[] = {
    {"spring_constant", K::kNumber, "7000", nullptr, 0, 1e9, true, "N/m", {}, Fills::kBoth,
     [](P& p, const V& v) { p.normal.stiffness = v.number; }},
    {"restitution", K::kNumber, "0.1", nullptr, 0, 1, true, "", {}, Fills::kBoth,
     [](P& p, const V& v) { p.normal.restitution = v.number; }},
    // The dashpot never pulls (docs/physics.md: why).
    {"limit_force", K::kFlag, "true", nullptr, 0, 0, false, "", {}, Fills::kBoth,
     [](P& p, const V& v) { p.normal.law = v.flag ? DashpotLaw::kClamped : DashpotLaw::kUnclamped; }},
};
inline constexpr TermParameter kTangential[] = {
    {"tangential_stiffness_ratio", K::kNumber, "0.2857142857142857", nullptr, 0, 10, true, "", {}, Fills::kBoth,
     [](P& p, const V& v) { p.tangential.stiffness_ratio = v.number; }},  // 2/7
    // 2/7: the normal damping ratio (TangentialParams).
    {"tangential_damping_ratio", K::kNumber, "0.2857142857142857", nullptr, 0, 10, false, "", {}, Fills::kBoth,
     [](P& p, const V& v) { p.tangential.damping_ratio = v.number; }},
    {"friction_pp", K::kNumber, "0.36", nullptr, 0, 10, false, "", {}, Fills::kPairs,
     [](P& p, const V& v) { p.tangential.friction = v.number; }},
    {"friction_pw", K::kNumber, "0.7", nullptr, 0, 10, false, "", {}, Fills::kWalls,
     [](P& p, const V& v) { p.tangential.friction = v.number; }},
};
// The jobs scale both forces by the coarse-graining factor (adhesion_scaling) after this.
inline constexpr TermParameter kAdhesion[] = {
    {"adhesion_force", K::kNumber, "0", nullptr, 0, 1, false, "N", {}, Fills::kPairs,
     [](P& p, const V& v) { p.adhesion_force = v.number; }},
    {"wall_adhesion_force", K::kNumber, nullptr, "adhesion_force", 0, 1, false, "N", {}, Fills::kWalls,
     [](P& p, const V& v) { p.adhesion_force = v.number; }},
};
inline constexpr TermParameter kLiquidBridge[] = {
    {"liquid_bridge_volume", K::kNumber, "0", nullptr, 0, 1e-6, false, "m^3", {}, Fills::kBoth,
     [](P& p, const V& v) { p.bridge.volume = v.number; }},
    {"surface_tension", K::kNumber, "0.072", nullptr, 0, 1, false, "N/m", {}, Fills::kBoth,
     [](P& p, const V& v) { p.bridge.surface_tension = v.number; }},
    {"contact_angle_deg", K::kNumber, "0", nullptr, 0, 89.9, false, "degrees", {}, Fills::kBoth,
     [](P& p, const V& v) { p.bridge.contact_angle = v.number * kPi / 180.0; }},
};
inline constexpr const char* kRollingModels[] = {"epsd", "cdt"};
inline constexpr TermParameter kRolling[] = {
    {"rolling_model", K::kChoice, "epsd", nullptr, 0, 0, false, "", kRollingModels, Fills::kBoth,
     [](P& p, const V& v) { p.rolling.model = v.text == "cdt" ? RollingModel::kCdt : RollingModel::kEpsd; }},
    {"rolling_damping", K::kNumber, "0.3", nullptr, 0, 10, false, "", {}, Fills::kBoth,
     [](P& p, const V& v) { p.rolling.damping_ratio = v.number; }},
    // Last: μ_r = 0 switches the term off whatever the model.
    {"rolling_friction", K::kNumber, "0", nullptr, 0, 1, false, "", {}, Fills::kBoth,
     [](P& p, const V& v) {
       p.rolling.friction = v.number;
       if (!(v.number > 0)) p.rolling.model = RollingModel::kNone;
     }},
};

inline constexpr ContactTerm kTerms[] = {
    {"Normal spring-dashpot", "Hooke; damping from e at the step (Schwager & Poeschel, PRE 78 (2008) 051304)", kNormal,
     [](const P& p, const std::string& pre) { return check(p.normal, pre); },
     [](P& p, double max_dt_fraction) { finalize(p.normal, max_dt_fraction); }, nullptr, true},
    {"Tangential spring", "Cundall & Strack, Geotechnique 29 (1979) 47", kTangential,
     [](const P& p, const std::string& pre) { return check(p.tangential, pre); }, nullptr, nullptr, true},
    {"Constant adhesion", "the seed's model (a constant force while in contact)", kAdhesion,
     [](const P& p, const std::string& pre) { return check_adhesion(p.adhesion_force, pre); }, nullptr, nullptr, true},
    {"Liquid bridge", "Willett et al., Langmuir 16 (2000) 9396; rupture: Lian et al., JCIS 161 (1993) 138",
     kLiquidBridge, [](const P& p, const std::string& pre) { return check(p.bridge, pre); },
     [](P& p, double) { finalize(p.bridge); }, [](const P& p) { return p.bridge.enabled(); }, false},
    {"Rolling resistance", "Ai, Chen, Rotter & Ooi, Powder Technol. 206 (2011) 269 (models A and C)", kRolling,
     [](const P& p, const std::string& pre) { return check(p.rolling, pre); }, nullptr,
     [](const P& p) { return p.rolling.model != RollingModel::kNone; }, false},
};
}  // namespace registry

// Every term of the law, in the order it acts.
inline std::span<const ContactTerm> contact_terms() { return registry::kTerms; }

// Fills the derived fields (damping ratios, rupture distance); the step table covers
// steps up to `max_dt_fraction` of step_time_scale() (restitution.hpp).
inline void finalize(InteractionParams& p, double max_dt_fraction = 0.5) {
  for (const ContactTerm& t : contact_terms())
    if (t.finalize) t.finalize(p, max_dt_fraction);
}

// Whether the batched pair kernel (pair_batch.hpp) computes every term active in `p`.
inline bool batch_law_covers(const InteractionParams& p) {
  for (const ContactTerm& t : contact_terms())
    if (!t.in_batch_law && (!t.active || t.active(p))) return false;
  return true;
}

// Rejects bad parameters; `prefix` names the group ("pp" or "pw") in the error's field.
inline Status validate(const InteractionParams& p, const std::string& prefix) {
  for (const ContactTerm& t : contact_terms())
    if (Status s = t.check(p, prefix); !s.ok()) return s;
  return Status::Ok();
}

// --- the law ----------------------------------------------------------------------

// The history a contact keeps from step to step: one slot per term that keeps one, declared
// here once as X(type, name, life) and stored per contact by the pair list, the wall
// contacts and the checkpoints, in this order. `life` says when the slot is dropped:
// HistoryLife::kContact when the surfaces part (a term's spring state, a vector in the
// pair's frame, negated when the pair's order swaps), kBridge when the liquid bridge
// ruptures (a flag the loops read to keep a bridged pair alive across the gap).
enum class HistoryLife { kContact, kBridge };
#define DEM_CONTACT_HISTORY(X)                                                  \
  X(Vec3, shear, kContact)         /* Tangential spring: the spring's elongation */ \
  X(Vec3, roll, kContact)          /* Rolling resistance: EPSD's spring torque */   \
  X(std::uint8_t, bridge, kBridge) /* Liquid bridge: 1 while a bridge exists */

// A slot's value with nothing stored, and the value a pair carries when its order swaps.
template <class T>
inline T empty_history() {
  if constexpr (std::is_same_v<T, Vec3>) return Vec3::Zero(); else return T(0);
}
inline Vec3 history_when_swapped(const Vec3& h, double sign) { return sign * h; }
inline std::uint8_t history_when_swapped(std::uint8_t h, double) { return h; }

// One contact's history, as the kernels see it (stored by the caller, per contact).
struct ContactHistoryRef {
#define DEM_HISTORY_MEMBER(T, name, life) T& name;
  DEM_CONTACT_HISTORY(DEM_HISTORY_MEMBER)
#undef DEM_HISTORY_MEMBER
  // Drops the slots that live while the surfaces touch.
  DEM_KERNEL void part() {
#define DEM_HISTORY_PART(T, name, life) \
  if constexpr (HistoryLife::life == HistoryLife::kContact) name = empty_history<T>();
    DEM_CONTACT_HISTORY(DEM_HISTORY_PART)
#undef DEM_HISTORY_PART
  }
};

struct ContactForce {
  Vec3 force = Vec3::Zero();     // on i
  Vec3 torque_i = Vec3::Zero();
  Vec3 torque_j = Vec3::Zero();  // on the partner particle (unused for walls)
  bool touching = false;         // the surfaces overlap during the step (touching())
};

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
    h.part();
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
  double f_normal = fn - constant_adhesion(p.adhesion_force, normal.coverage);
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
