// System: the pair forces of a run of pair-list rows, through the scalar contact law
// (pair_rows) or the AVX2 batch kernel (pair_rows_batched), and the partners' shares
// gathered after the barrier (complete_shared_forces). force_phase.cpp calls them.
#include "dem/system.hpp"

#include <algorithm>
#include <cmath>

#include "dem/contact/law.hpp"

namespace dem {

using contact::RollingModel;

// The history slots (DEM_CONTACT_HISTORY, contact/law.hpp) in the loops: a restrict
// pointer to each slot's array, a contact's slots dropped as its surfaces part, and the
// references the kernel takes.
#define DEM_HISTORY_POINTER(T, name, life) T* __restrict name = pairs_.name.data();
#define DEM_HISTORY_PART_AT_K(T, name, life) \
  if constexpr (contact::HistoryLife::life == contact::HistoryLife::kContact) name[k] = contact::empty_history<T>();
#define DEM_HISTORY_REF_AT_K(T, name, life) name[k],

template <RollingModel kRoll, bool kBridge, bool kUniform>
void System::pair_rows(std::size_t row_begin, std::size_t row_end, std::size_t own_begin, std::size_t own_end) {
  // Everything the loop reads is copied into locals and restrict pointers first. The
  // loop stores bytes (the active and bridge flags), and a byte store may alias any
  // object: through members, the compiler would reload every array's address and every
  // constant after each such store.
  const contact::InteractionParams pp = cfg_.pp;
  const double dt = cfg_.dt;
  const double reach = pp.reach();
  // A pair acts from a gap it closes within half a step (contact::touching()): at most
  // the sum of the two speeds times dt/2.
  const double approach = approach_margin_;
  const Vec3* __restrict x = p_.x.data();
  const Vec3* __restrict v = p_.v.data();
  const Vec3* __restrict w = p_.w.data();
  const double* __restrict radius = p_.radius.data();
  const double* __restrict inv_mass = p_.inv_mass.data();
  const double* __restrict mass = p_.mass.data();
  Vec3* __restrict f_out = p_.f.data();
  Vec3* __restrict t_out = p_.t.data();
  const std::uint32_t* __restrict offsets = pairs_.offsets.data();
  const std::uint32_t* __restrict partner = pairs_.partner.data();
  const std::uint32_t* __restrict gather_slot = pairs_.gather_slot.data();
  DEM_CONTACT_HISTORY(DEM_HISTORY_POINTER)
  std::uint8_t* __restrict active = pairs_.active.data();
  Vec3* __restrict slot_force = pairs_.slot_force.data();
  Vec3* __restrict slot_torque_neg = pairs_.slot_torque_neg.data();
  const std::uint32_t* __restrict first_row = pairs_.first_row.data();
  const Vec3 g_accel = cfg_.gravity;
  // All particles alike (the usual case): the pair constants are the same for every
  // contact, which saves a square root and two divisions per contact.
  constexpr double kSphereAboutContact = 1.4;  // I + m R² = (2/5 + 1) m R²
  const double u_rsum = 2.0 * uniform_radius_;
  const double u_r_eff = 0.5 * uniform_radius_;
  const double u_gamma = contact::normal_damping(pp.normal, 0.5 * uniform_mass_, dt);
  const double u_i_roll = 0.5 * kSphereAboutContact * uniform_mass_ * uniform_radius_ * uniform_radius_;
  // A contact that ended drops its history, and its slot goes back to zero (a gather
  // adds every slot of the particle it completes).
  auto end_contact = [&](std::uint32_t k) {
    DEM_CONTACT_HISTORY(DEM_HISTORY_PART_AT_K)
    active[k] = 0;
    slot_force[gather_slot[k]].setZero();
    slot_torque_neg[gather_slot[k]].setZero();
  };
  for (std::size_t i = row_begin; i < row_end; ++i) {
    const Vec3 xi = x[i];
    const double ri = radius[i];
    // The row particle's own sum is kept in registers; the partner's share goes straight
    // to the partner when this thread owns it and all its naming rows, else to the pair's
    // slot, which complete_shared_forces() adds after the barrier.
    Vec3 f_i = Vec3::Zero(), t_i = Vec3::Zero();
    const std::uint32_t k_end = offsets[i + 1];
    for (std::uint32_t k = offsets[i]; k < k_end; ++k) {
      const std::uint32_t j = partner[k];
      const Vec3 d = xi - x[j];
      const double rsum = kUniform ? u_rsum : ri + radius[j];
      const double range = rsum + std::max(reach, approach);
      const double r2 = d.squaredNorm();
      if (r2 >= range * range) {
        if (active[k] || bridge[k]) {  // contact (or bridge) ended
          end_contact(k);
          bridge[k] = 0;
        }
        continue;
      }
      const double dist = std::sqrt(r2);
      contact::ContactGeometry g;
      g.normal = d * (1.0 / dist);
      g.overlap = rsum - dist;
      if (g.overlap + approach <= 0 && !(kBridge && bridge[k])) {
        if (active[k]) end_contact(k);
        continue;
      }
      const double rj = radius[j];
      // Lever arms reach the contact point, which sits half the overlap inside each
      // surface; with them, a pair turning as a rigid body has no slip at the contact.
      g.radius_i = ri - 0.5 * g.overlap;
      g.radius_j = rj - 0.5 * g.overlap;
      if constexpr (kUniform) {
        g.r_eff = u_r_eff;
        g.gamma_n = u_gamma;
        g.i_roll = u_i_roll;
      } else {
        g.r_eff = ri * rj / rsum;
        g.gamma_n = contact::normal_damping(pp.normal, 1.0 / (inv_mass[i] + inv_mass[j]), dt);
        g.i_roll = 0;
        if constexpr (kRoll == RollingModel::kEpsd)
          g.i_roll = 1.0 / (1.0 / (kSphereAboutContact * mass[i] * ri * ri) +
                            1.0 / (kSphereAboutContact * mass[j] * rj * rj));
      }
      if constexpr (kUniform)  // equal lever arms: one product (the batch kernel's form)
        g.v_rel = v[i] - v[j] - (g.radius_i * (w[i] + w[j])).cross(g.normal);
      else
        g.v_rel = v[i] - v[j] - (g.radius_i * w[i] + g.radius_j * w[j]).cross(g.normal);
      g.w_rel = w[i] - w[j];
      const contact::ContactForce cf = contact::evaluate_contact<kRoll, kBridge>(
          pp, g, dt, contact::ContactHistoryRef{DEM_CONTACT_HISTORY(DEM_HISTORY_REF_AT_K)});
      if (!cf.touching && !(kBridge && bridge[k])) {  // apart this step, and no bridge
        if (active[k]) end_contact(k);
        continue;
      }
      f_i += cf.force;
      t_i += cf.torque_i;
      if (j < own_end && first_row[j] >= own_begin) {
        f_out[j] -= cf.force;
        t_out[j] += cf.torque_j;
      } else {
        const std::uint32_t slot = gather_slot[k];
        slot_force[slot] = cf.force;
        slot_torque_neg[slot] = -cf.torque_j;
      }
      active[k] = 1;
    }
    finish_row(i, f_i, t_i, first_row[i] >= own_begin, f_out, t_out, g_accel);
  }
}

// Every model compute_forces() can choose (force_phase.cpp): rolling model × liquid
// bridge × equal particles.
#define DEM_PAIR_ROWS(R, B, U) \
  template void System::pair_rows<RollingModel::R, B, U>(std::size_t, std::size_t, std::size_t, std::size_t);
DEM_PAIR_ROWS(kNone, false, false) DEM_PAIR_ROWS(kNone, false, true)
DEM_PAIR_ROWS(kNone, true, false) DEM_PAIR_ROWS(kNone, true, true)
DEM_PAIR_ROWS(kEpsd, false, false) DEM_PAIR_ROWS(kEpsd, false, true)
DEM_PAIR_ROWS(kEpsd, true, false) DEM_PAIR_ROWS(kEpsd, true, true)
DEM_PAIR_ROWS(kCdt, false, false) DEM_PAIR_ROWS(kCdt, false, true)
DEM_PAIR_ROWS(kCdt, true, false) DEM_PAIR_ROWS(kCdt, true, true)
#undef DEM_PAIR_ROWS

// pair_rows<kNone, false, true> through the AVX2 batch kernel (contact/pair_batch.hpp),
// with the same results bit for bit. Three passes over each run of rows: (1) the
// entries in range are copied into the batch's per-component arrays, those out of range
// end their contacts as in pair_rows; (2) the kernel computes the batch four contacts at
// a time; (3) in list order, each contact's results go to the history, the slots and its
// row's sum (the same order of additions as pair_rows).
void System::pair_rows_batched(std::size_t row_begin, std::size_t row_end, std::size_t own_begin,
                               std::size_t own_end, contact::PairBatch& batch) {
  using PB = contact::PairBatch;
  const std::size_t cap = batch.capacity();
  const contact::InteractionParams& pp = cfg_.pp;
  contact::UniformPairLaw law;
  law.rsum = 2.0 * uniform_radius_;
  law.radius = uniform_radius_;
  law.stiffness = pp.normal.stiffness;
  law.gamma_n = contact::normal_damping(pp.normal, 0.5 * uniform_mass_, cfg_.dt);
  law.clamped = pp.normal.law == contact::DashpotLaw::kClamped;
  law.k_t = pp.tangential.stiffness_ratio * pp.normal.stiffness;
  law.gamma_t = pp.tangential.damping_ratio * law.gamma_n;
  law.friction = pp.tangential.friction;
  law.adhesion = pp.adhesion_force;
  law.dt = cfg_.dt;
  const double range = law.rsum + std::max(pp.reach(), approach_margin_);  // as in pair_rows
  const double range2 = range * range;
  const Vec3* __restrict x = p_.x.data();
  const Vec3* __restrict v = p_.v.data();
  const Vec3* __restrict w = p_.w.data();
  Vec3* __restrict f_out = p_.f.data();
  Vec3* __restrict t_out = p_.t.data();
  const std::uint32_t* __restrict offsets = pairs_.offsets.data();
  const std::uint32_t* __restrict partner = pairs_.partner.data();
  const std::uint32_t* __restrict gather_slot = pairs_.gather_slot.data();
  DEM_CONTACT_HISTORY(DEM_HISTORY_POINTER)
  std::uint8_t* __restrict active = pairs_.active.data();
  Vec3* __restrict slot_force = pairs_.slot_force.data();
  Vec3* __restrict slot_torque_neg = pairs_.slot_torque_neg.data();
  const std::uint32_t* __restrict first_row = pairs_.first_row.data();
  const Vec3 g_accel = cfg_.gravity;
  const std::size_t n_particles = p_.size();
  constexpr std::size_t kEdgeAhead = 16;
  std::uint32_t* __restrict entry = batch.entry();
  std::uint32_t* __restrict row_end_count = batch.row_end();
  constexpr std::size_t G = PB::kGroup;  // field f of a contact at contact(c)[f * G]
  // The batch's storage through a local pointer: its address would otherwise be reloaded
  // from the batch after every byte store (a byte may alias anything).
  double* __restrict batch_data = batch.group(0);
  auto contact = [batch_data](std::size_t c) { return PB::contact_in(batch_data, c); };
  // A contact that ended drops its history, and its slot goes back to zero (a gather
  // adds every slot of the particle it completes).
  auto end_contact = [&](std::uint32_t k) {
    DEM_CONTACT_HISTORY(DEM_HISTORY_PART_AT_K)
    active[k] = 0;
    slot_force[gather_slot[k]].setZero();
    slot_torque_neg[gather_slot[k]].setZero();
  };
  // The forces of [row_begin, own_end) start from zero, each set just before the rows
  // first reach it (as a partner, or as the row): a pass over them all before the rows
  // would fetch every line once more on a bed larger than the caches.
  std::size_t zeroed_end = row_begin;
  auto zero_forces_to = [&](std::size_t end) {
    for (end = std::min(end, own_end); zeroed_end < end; ++zeroed_end) {
      f_out[zeroed_end].setZero();
      t_out[zeroed_end].setZero();
    }
  };
  std::size_t i = row_begin;
  while (i < row_end) {
    // (1) whole rows, while the next fits (the batch holds kTargetContacts plus the
    // longest row, and as many rows).
    const std::size_t batch_first = i;
    std::size_t n = 0;
    std::uint32_t last_partner = 0;  // the largest partner index of the batch's rows
    for (; i < row_end && n < PB::kTargetContacts && i - batch_first < cap; ++i) {
      if (n + (offsets[i + 1] - offsets[i]) + 3 > cap) break;  // the row does not fit (+3: padding)
      const Vec3 xi = x[i], vi = v[i], wi = w[i];
      // A particle's state is first reached as the partner at a row's far end (one slab of
      // cells ahead, an edge that moves on by about one particle a row): its lines are
      // asked for a few particles beyond that edge, before the rows that reach them.
      if (offsets[i + 1] > offsets[i]) {
        const std::size_t ahead = partner[offsets[i + 1] - 1] + kEdgeAhead;
        if (ahead < n_particles) {
          __builtin_prefetch(&x[ahead]);
          __builtin_prefetch(&v[ahead]);
          __builtin_prefetch(&w[ahead]);
          __builtin_prefetch(&f_out[ahead], 1);
          __builtin_prefetch(&t_out[ahead], 1);
        }
      }
      // Every entry's geometry is written at n and kept (n advances) only if in range: no
      // branch on a test that goes either way from one entry to the next. The kinematics
      // and history are then copied for the entries kept only.
      const std::size_t row_first = n;
      const std::uint32_t k_end = offsets[i + 1];
      for (std::uint32_t k = offsets[i]; k < k_end; ++k) {
        const Vec3 d = xi - x[partner[k]];
        const double r2 = d.squaredNorm();
        const unsigned in_range = !(r2 >= range2);
        double* e = contact(n);
        e[PB::kDx * G] = d.x(), e[PB::kDy * G] = d.y(), e[PB::kDz * G] = d.z(), e[PB::kR2 * G] = r2;
        entry[n] = k;
        last_partner = std::max(last_partner, partner[k]);
        n += in_range;
        // Bitwise, so that the compiler does not branch on in_range first.
        if (__builtin_expect((in_range ^ 1u) & unsigned(active[k] | bridge[k]), 0)) {  // contact (or bridge) ended
          end_contact(k);
          bridge[k] = 0;
        }
      }
      for (std::size_t c = row_first; c < n; ++c) {
        const std::uint32_t k = entry[c];
        const std::uint32_t j = partner[k];
        const Vec3 dv = vi - v[j];
        const Vec3 ws = wi + w[j];
        const Vec3& s = shear[k];
        double* e = contact(c);
        e[PB::kVx * G] = dv.x(), e[PB::kVy * G] = dv.y(), e[PB::kVz * G] = dv.z();
        e[PB::kWx * G] = ws.x(), e[PB::kWy * G] = ws.y(), e[PB::kWz * G] = ws.z();
        e[PB::kSx * G] = s.x(), e[PB::kSy * G] = s.y(), e[PB::kSz * G] = s.z();
      }
      row_end_count[i - batch_first] = std::uint32_t(n);
    }
    if (i == batch_first) {
      // A row longer than the batch (the batch is sized for the longest row, so only if
      // the list changed behind its back): the scalar law, same results.
      std::size_t reached = i + 1;
      for (std::uint32_t k = offsets[i]; k < offsets[i + 1]; ++k) reached = std::max<std::size_t>(reached, partner[k] + 1);
      zero_forces_to(reached);
      pair_rows<RollingModel::kNone, false, true>(i, i + 1, own_begin, own_end);
      ++i;
      continue;
    }
    // (2) the last group of four is padded with copies of the first contact.
    if (n > 0) {
      const double* first = contact(0);
      for (std::size_t c = n; c % G != 0; ++c)
        for (std::size_t field = 0; field < PB::kFieldCount; ++field) contact(c)[field * G] = first[field * G];
      contact::evaluate_pair_batch(law, batch, n);
    }
    // (3)
    zero_forces_to(std::max<std::size_t>(i, std::size_t(last_partner) + 1));
    std::size_t c = 0;
    for (std::size_t r = batch_first; r < i; ++r) {
      Vec3 f_i = Vec3::Zero(), t_i = Vec3::Zero();
      for (const std::size_t c_end = row_end_count[r - batch_first]; c < c_end; ++c) {
        const std::uint32_t k = entry[c];
        const double* e = contact(c);
        if (e[PB::kValid * G] == 0) {
          if (active[k]) end_contact(k);
          continue;
        }
        const Vec3 force(e[PB::kFx * G], e[PB::kFy * G], e[PB::kFz * G]);
        const Vec3 torque(e[PB::kTx * G], e[PB::kTy * G], e[PB::kTz * G]);
        f_i += force;
        t_i += torque;
        shear[k] = Vec3(e[PB::kSx * G], e[PB::kSy * G], e[PB::kSz * G]);
        const std::uint32_t j = partner[k];  // the partner's torque equals i's (equal radii)
        if (j < own_end && first_row[j] >= own_begin) {
          f_out[j] -= force;
          t_out[j] += torque;
        } else {
          const std::uint32_t slot = gather_slot[k];
          slot_force[slot] = force;
          slot_torque_neg[slot] = -torque;
        }
        active[k] = 1;
      }
      finish_row(r, f_i, t_i, first_row[r] >= own_begin, f_out, t_out, g_accel);
    }
  }
  zero_forces_to(own_end);  // any the rows did not reach
}

// Particles of [begin, end) whose partners' shares went to slots (those named by a row
// of another thread's run: `own` gives the runs) add them, in list order, to their own
// row's sum, then gravity: the same additions, in the same order, as finish_row() makes
// for the others. All rows must be done first.
void System::complete_shared_forces(std::size_t begin, std::size_t end, int team) {
  const PairList& L = pairs_;
  const Vec3 g = cfg_.gravity;
  const std::size_t n = p_.size();
  int owner = 0;
  std::pair<std::size_t, std::size_t> own = pair_split_.range(0, team, n);
  for (std::size_t i = begin; i < end; ++i) {
    while (i >= own.second && owner + 1 < team) own = pair_split_.range(++owner, team, n);
    if (L.first_row[i] >= own.first) continue;  // finished by its row
    Vec3 f = Vec3::Zero(), t = Vec3::Zero();
    for (std::uint32_t r = L.rev_offsets[i]; r < L.rev_offsets[i + 1]; ++r) {
      f -= L.slot_force[r];
      t -= L.slot_torque_neg[r];  // t − (−τ) is t + τ bit for bit
    }
    p_.f[i] = (f + p_.f[i]) + p_.mass[i] * g;
    p_.t[i] = t + p_.t[i];
  }
}

#undef DEM_HISTORY_POINTER
#undef DEM_HISTORY_PART_AT_K
#undef DEM_HISTORY_REF_AT_K

}  // namespace dem
