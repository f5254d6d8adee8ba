#pragma once
// Verlet pair list with a skin, built on a cell grid (count → scan → fill), holding the
// contact history of every pair and the pair forces of the current step.
//
// Half list: each pair (i, j) appears once, in row i with i < j. Forces are computed per
// pair. Every particle's pair force is (partners' shares, in row order) + (its own row's
// sum, in entry order), whatever the number of threads: results are identical bit for bit
// across thread counts, with no write races and no atomics. Each thread takes a run of
// rows; a partner whose rows all lie in that run (first_row) gets its share added
// straight into its force as the rows go, which are in order; any other partner's share
// goes to a slot and is added, in the same order, after all rows are done (through the
// transposed list). With one thread no slot is used.
#include <algorithm>
#include <array>
#include <cstdint>
#include <utility>
#include <vector>

#include "dem/contact/law.hpp"
#include "dem/particles.hpp"
#include "dem/types.hpp"

namespace dem {

// A uniform grid of cubic cells over the domain box. Cells are numbered along three axes,
// the first varying slowest: (c[slow] · n[mid] + c[mid]) · n[fast] + c[fast].
struct CellGrid {
  Vec3 lo = Vec3::Zero();
  double cell_size = 0;
  std::int32_t nx = 0, ny = 0, nz = 0;
  // The axes (0 = x, 1 = y, 2 = z) from the slowest-varying to the fastest.
  std::array<std::int8_t, 3> axes{2, 1, 0};

  // Cells at least `min_cell` wide, never more than `max_cells` in all; numbered z, y, x.
  static CellGrid make(const Vec3& lo, const Vec3& hi, double min_cell, std::int64_t max_cells);
  // Numbers the cells along the axes from the longest `extent` to the shortest (ties in
  // the order z, y, x). Particles stored in cell order then run along the longest axis:
  // the particles near a given one are close in index too, and a split of the index range
  // among threads cuts through the smallest cross-section.
  void order_axes_by(const Vec3& extent);
  std::int64_t cell_count() const { return std::int64_t(nx) * ny * nz; }
  std::int32_t count(int axis) const { return axis == 0 ? nx : (axis == 1 ? ny : nz); }
  std::int32_t coord(double v, double origin, std::int32_t n) const {
    std::int32_t c = std::int32_t((v - origin) / cell_size);
    return c < 0 ? 0 : (c >= n ? n - 1 : c);
  }
  std::int64_t index(std::int32_t cx, std::int32_t cy, std::int32_t cz) const {
    const std::int32_t c[3] = {cx, cy, cz};
    return (std::int64_t(c[axes[0]]) * count(axes[1]) + c[axes[1]]) * count(axes[2]) + c[axes[2]];
  }
  std::int64_t cell_of(const Vec3& p) const {
    return index(coord(p.x(), lo.x(), nx), coord(p.y(), lo.y(), ny), coord(p.z(), lo.z(), nz));
  }
};

// Maps a particle's index now to its index at the previous build (kNew if inserted since).
constexpr std::int32_t kNewParticle = -1;

class PairList {
 public:
  // Order in which particles should be stored for memory locality: sorted by cell, ties
  // kept in index order (deterministic). Removed particles (inv_mass == 0) are dropped.
  static std::vector<std::uint32_t> cell_order(const Particles& p, const CellGrid& grid);

  // Builds the list for particles already stored in cell order. A pair enters when
  // |x_i − x_j| < R_i + R_j + reach + skin. History of pairs present in the previous list
  // is carried over through `new_to_old`; a pair whose order flipped gets its history
  // negated (it is stored from the other particle's side).
  void build(const Particles& p, const CellGrid& grid, double reach, double skin,
             const std::vector<std::int32_t>& new_to_old, int threads);

  std::size_t pair_count() const { return partner.size(); }
  // Entries in the longest row (computed on demand after a build or a restore).
  std::size_t longest_row() const {
    if (longest_row_ == kUnknown) {
      longest_row_ = 0;
      for (std::size_t i = 0; i + 1 < offsets.size(); ++i)
        longest_row_ = std::max<std::size_t>(longest_row_, offsets[i + 1] - offsets[i]);
    }
    return longest_row_;
  }
  // Must be called when the list is replaced from outside build() (checkpoint restore):
  // recomputes what is derived from it.
  void restored() {
    longest_row_ = kUnknown;
    find_first_rows();
  }
  // Rows [first, second) of part `part` out of `parts` contiguous runs holding equal
  // shares of the entries (the force phase's first split among threads, before it has
  // timed any step).
  std::pair<std::size_t, std::size_t> row_range(int part, int parts) const;
  void clear() { *this = PairList(); }

  // Row i: entries offsets[i] .. offsets[i+1]-1, partner j > i.
  std::vector<std::uint32_t> offsets{0};
  std::vector<std::uint32_t> partner;
  // History per entry: one array per slot of contact::ContactHistoryRef (shear, roll,
  // bridge, ...: DEM_CONTACT_HISTORY in dem/contact/law.hpp).
#define DEM_HISTORY_ARRAY(T, name, life) std::vector<T> name;
  DEM_CONTACT_HISTORY(DEM_HISTORY_ARRAY)
  // Per entry: `active` = 1 while the contact has force and history (kept through a build).
  std::vector<std::uint8_t> active;
  // The partner's share of a pair force when it cannot be added straight in (see above),
  // stored where the partner's gather reads it: slot gather_slot[k] of the partner-ordered
  // arrays, which hold, for particle j, the entries naming j (in row order) at
  // rev_offsets[j] .. rev_offsets[j+1]-1. A slot is zero while its pair has no force, so
  // the gather needs no test (and x − (+0) = x keeps every sum bit for bit).
  std::vector<std::uint32_t> gather_slot;  // per entry
  std::vector<Vec3> slot_force;            // force on the row particle i (j takes −it)
  std::vector<Vec3> slot_torque_neg;       // minus the torque on the partner j
  std::vector<std::uint32_t> rev_offsets{0};
  // Per particle j: the first (smallest) row naming j, or j when no row does. A thread
  // whose rows [b, e) hold j and every row naming j (first_row[j] >= b) adds the partner
  // shares straight into j's force; other particles get theirs through the slots.
  std::vector<std::uint32_t> first_row;

 private:
  void find_first_rows();
  static constexpr std::size_t kUnknown = ~std::size_t(0);
  mutable std::size_t longest_row_ = kUnknown;
  // Scratch of build(), kept to reuse its memory (dem/storage.hpp): the partners found
  // for each block of rows, the cell ranges, and the arrays of the list before last,
  // which the next list is built in.
  std::vector<std::vector<std::uint32_t>> block_partners_;
  std::vector<std::uint32_t> cell_start_, fill_;
  std::vector<std::int64_t> cell_of_;
  std::vector<std::uint32_t> spare_offsets_, spare_partner_;
  struct SpareHistory {
    DEM_CONTACT_HISTORY(DEM_HISTORY_ARRAY)
  } spare_history_;
#undef DEM_HISTORY_ARRAY
  std::vector<std::uint8_t> spare_active_;
};

}  // namespace dem
