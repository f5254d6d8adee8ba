#pragma once
// The pair contact law over a batch of contacts at once, four per AVX2 instruction, for
// the common case: all particles alike, no rolling resistance, no liquid bridge (normal
// spring-dashpot, Cundall–Strack friction with history, constant adhesion).
//
// System::pair_rows_batched() gathers the contacts of a run of rows into the batch's
// arrays (one array per component, so the kernel loads four contacts with one
// instruction), the kernel computes them, and the caller writes the results back in list
// order. The kernel performs, for every contact, the operations of
// contact::evaluate_contact() in the same order, without fused multiply-adds, and replaces
// each branch by computing both sides and selecting; IEEE arithmetic then gives the same
// result bit for bit as the scalar law (a test checks it on whole runs).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>

#include "dem/contact/law.hpp"

namespace dem::contact {

// The constants of the uniform no-rolling, no-bridge law.
struct UniformPairLaw {
  double rsum = 0;          // R_i + R_j
  double radius = 0;        // R
  double stiffness = 0;     // k_n
  double gamma_n = 0;       // normal damping of the pair
  bool clamped = false;     // DashpotLaw::kClamped
  double k_t = 0;           // stiffness_ratio · k_n
  double gamma_t = 0;       // damping_ratio · gamma_n
  double friction = 0;      // μ
  double adhesion = 0;      // F_adh
  double dt = 0;
};

// One thread's batch, in groups of four contacts: each group holds, field by field, the
// field's four values side by side, so that the kernel loads a field of four contacts
// with one instruction and the filling loop reaches every field of a contact from one
// address. capacity() is a multiple of 4 (the kernel's last group is always inside).
class PairBatch {
 public:
  enum Field {
    kDx, kDy, kDz,      // in: x_i − x_j
    kR2,                // in: |x_i − x_j|²
    kVx, kVy, kVz,      // in: v_i − v_j
    kWx, kWy, kWz,      // in: ω_i + ω_j (equal lever arms: (R ω_i + R ω_j) = R (ω_i + ω_j))
    kSx, kSy, kSz,      // in: tangential spring; out: updated spring
    kFx, kFy, kFz,      // out: force on i
    kTx, kTy, kTz,      // out: torque on i (the partner's is the same: equal radii)
    kValid,             // out: 1 where the overlap is positive (else the contact ended)
    kFieldCount
  };

  static constexpr std::size_t kGroup = 4;
  // Contacts gathered before the kernel runs (a batch also takes the longest row beyond
  // them): with these, the batch stays in the L1 cache.
  static constexpr std::size_t kTargetContacts = 128;
  // Capacity that holds kTargetContacts, a row of `longest_row` entries and the padding.
  static std::size_t capacity_for(std::size_t longest_row) { return kTargetContacts + longest_row + kGroup; }
  static constexpr std::size_t kGroupDoubles = kGroup * kFieldCount;

  // Room for n contacts and n rows; grows (never shrinks), so that steady runs do not
  // allocate. Call it from the thread that will use the batch: the pages are first
  // touched there.
  void reserve(std::size_t n);
  std::size_t capacity() const { return cap_; }
  // Contact c's values: field f at contact(c)[f * kGroup].
  double* contact(std::size_t c) { return contact_in(data_, c); }
  // The same, from the storage's address (group(0)) held by the caller.
  static double* contact_in(double* data, std::size_t c) { return data + c / kGroup * kGroupDoubles + c % kGroup; }
  // Group g (contacts 4g .. 4g+3): field f's four values at group(g) + f * kGroup.
  double* group(std::size_t g) { return data_ + g * kGroupDoubles; }
  std::uint32_t* entry() { return entry_; }      // per contact: its pair-list entry
  std::uint32_t* row_end() { return row_end_; }  // per row of the batch: contacts up to its end

 private:
  struct FreeBlock {
    void operator()(void* p) const { std::free(p); }
  };
  // One block of whole pages holds the fields, then the entries, then the row ends. Each
  // thread's batch has pages of its own: when two batches shared a page, the second
  // thread's rows ran 25-35 % slower on the 20 000-particle bed (most likely the
  // prefetcher of the core running through the end of one batch pulled in the start of
  // the other, which its thread then had to take back at every batch it filled).
  std::unique_ptr<void, FreeBlock> block_;
  std::size_t cap_ = 0;
  double* data_ = nullptr;
  std::uint32_t* entry_ = nullptr;
  std::uint32_t* row_end_ = nullptr;
};

// True where the CPU runs the AVX2 kernel (checked once).
bool pair_batch_available();

// Contacts [0, n) of the batch; entries from n up to the next multiple of 4 must hold
// finite inputs (their outputs are ignored).
void evaluate_pair_batch(const UniformPairLaw& law, PairBatch& batch, std::size_t n);

}  // namespace dem::contact
