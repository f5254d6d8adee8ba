#pragma once
// Constant adhesion: the seed's model, an attraction F_adh while the surfaces touch.
#include "dem/contact/term.hpp"

namespace dem::contact {

// The attraction over a step, N: F_adh for the part of the step the surfaces overlap
// (NormalContact::coverage), so a contact that begins or ends within a step takes its share.
DEM_KERNEL double constant_adhesion(double force, double coverage) { return force * coverage; }

inline Status check_adhesion(double force, const std::string& prefix) {
  if (!finite_nonneg(force) || force > 1.0)
    return bad_term_value(prefix, "adhesion_force", "adhesion force must lie in [0, 1] N");
  return Status::Ok();
}

}  // namespace dem::contact
