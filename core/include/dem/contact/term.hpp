#pragma once
// What a contact term declares about itself: the job parameters it takes (with their
// defaults and allowed ranges), how they fill its part of InteractionParams, how it checks
// and completes that part, and where its law comes from (the history a term keeps per
// contact is declared in law.hpp, DEM_CONTACT_HISTORY). Each term's header
// (dem/contact/terms/) holds one ContactTerm next to its kernel; law.hpp lists them, and
// the job layer, the core's validation and the docs' check all read that one list.
#include <cmath>
#include <span>
#include <string>
#include <string_view>

#include "dem/types.hpp"

// The kernels run once per contact per step: force inlining so that the compiler sees
// the whole contact law in the pair loop (no calls, no spills of the geometry).
#define DEM_KERNEL [[gnu::always_inline]] inline

namespace dem::contact {

// Geometry and kinematics of one contact, computed once by the caller; what every term's
// kernel sees. `normal` points from the partner (particle j or the wall) towards i.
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

struct InteractionParams;

// A job parameter's value as the job layer read it from the spec.
struct ParameterValue {
  double number = 0;       // kNumber
  std::string_view text;   // kChoice
  bool flag = false;       // kFlag
};

// Which class of contact a parameter fills.
enum class Fills { kBoth, kPairs, kWalls };

// One job parameter of a term: a field of dem.v1.Params (proto/dem/v1/spec.proto) and a
// `--set` key of every command line. A test checks each against the proto's field list.
struct TermParameter {
  enum class Kind { kNumber, kChoice, kFlag };
  const char* field;         // the Params field
  Kind kind;
  const char* default_text;  // the value an unset field takes, as `--set` reads it
  const char* default_from;  // or, when not null, the value of this other field
  // kNumber: the allowed values lo < v <= hi (open_below) or lo <= v <= hi, in `unit`.
  double lo = 0, hi = 0;
  bool open_below = false;
  const char* unit = "";
  // kChoice: the allowed texts.
  std::span<const char* const> choices = {};
  Fills fills = Fills::kBoth;
  // Stores the value into one class's parameters. A term's parameters are applied in the
  // order it lists them, so a later one may depend on an earlier one.
  void (*apply)(InteractionParams&, const ParameterValue&) = nullptr;
};

struct ContactTerm {
  const char* name;    // a heading of docs/physics.md, "Contact terms"
  const char* source;  // the law's reference
  std::span<const TermParameter> parameters;
  // The core-level check of this term's part of one class of contact ("pp" or "pw" in
  // the error's field) and the derived values it needs before a run (may be null).
  Status (*check)(const InteractionParams&, const std::string& prefix) = nullptr;
  void (*finalize)(InteractionParams&, double max_dt_fraction) = nullptr;
  // Whether the term acts with these parameters (null: always), and whether the batched
  // pair kernel (pair_batch.hpp) computes it: a pair law with an active term it lacks
  // runs on the scalar law.
  bool (*active)(const InteractionParams&) = nullptr;
  bool in_batch_law = false;
};

// An error naming "<prefix>.<field>".
inline Status bad_term_value(const std::string& prefix, const char* field, const std::string& why) {
  return Status(invalid_argument(prefix + "." + field, why));
}
inline bool finite_nonneg(double v) { return std::isfinite(v) && v >= 0; }

}  // namespace dem::contact
