#include "dem/pair_list.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "dem/storage.hpp"

namespace dem {

CellGrid CellGrid::make(const Vec3& lo, const Vec3& hi, double min_cell, std::int64_t max_cells) {
  CellGrid g;
  g.lo = lo;
  g.cell_size = min_cell;
  const Vec3 ext = hi - lo;
  // Grow the cells until the grid fits the budget (a huge, sparse domain must not
  // allocate billions of empty cells).
  for (int guard = 0; guard < 64; ++guard) {
    g.nx = std::max<std::int32_t>(1, std::int32_t(std::floor(ext.x() / g.cell_size)));
    g.ny = std::max<std::int32_t>(1, std::int32_t(std::floor(ext.y() / g.cell_size)));
    g.nz = std::max<std::int32_t>(1, std::int32_t(std::floor(ext.z() / g.cell_size)));
    if (g.cell_count() <= max_cells) break;
    g.cell_size *= 1.25;
  }
  // floor() keeps every cell at least cell_size wide; stretch them to cover the box.
  g.cell_size = std::max({ext.x() / g.nx, ext.y() / g.ny, ext.z() / g.nz, g.cell_size});
  return g;
}

void CellGrid::order_axes_by(const Vec3& extent) {
  axes = {2, 1, 0};
  std::stable_sort(axes.begin(), axes.end(), [&](std::int8_t a, std::int8_t b) { return extent[a] > extent[b]; });
}

std::vector<std::uint32_t> PairList::cell_order(const Particles& p, const CellGrid& grid) {
  const std::size_t n = p.size();
  std::vector<std::int64_t> cell(n);
  std::vector<std::uint32_t> order;
  order.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (p.inv_mass[i] == 0) continue;  // removed: compacted away here
    cell[i] = grid.cell_of(p.x[i]);
    order.push_back(std::uint32_t(i));
  }
  std::stable_sort(order.begin(), order.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return cell[a] < cell[b]; });
  return order;
}

namespace {

// Finds the history of pair (a, b) (new indices, a < b) in the previous list; returns
// the old entry and whether it was stored from b's side.
struct OldEntry {
  std::int64_t entry = -1;
  bool flipped = false;
};

OldEntry find_old(const std::vector<std::uint32_t>& old_offsets, const std::vector<std::uint32_t>& old_partner,
                  std::int32_t oa, std::int32_t ob) {
  if (oa < 0 || ob < 0) return {};
  const bool flipped = ob < oa;
  const std::uint32_t row = std::uint32_t(flipped ? ob : oa);
  const std::uint32_t want = std::uint32_t(flipped ? oa : ob);
  if (row + 1 >= old_offsets.size()) return {};
  for (std::uint32_t k = old_offsets[row]; k < old_offsets[row + 1]; ++k)
    if (old_partner[k] == want) return {std::int64_t(k), flipped};
  return {};
}

}  // namespace

void PairList::build(const Particles& p, const CellGrid& grid, double reach, double skin,
                     const std::vector<std::int32_t>& new_to_old, int threads) {
  const std::size_t n = p.size();
  const std::int64_t ncell = grid.cell_count();

  // Cell ranges: particles are stored sorted by cell.
  std::vector<std::uint32_t>& cell_start = cell_start_;
  assign_keeping(cell_start, std::size_t(ncell) + 1, 0u);
  std::vector<std::int64_t>& cell_of = cell_of_;
  resize_keeping(cell_of, n);
  for (std::size_t i = 0; i < n; ++i) {
    cell_of[i] = grid.cell_of(p.x[i]);
    ++cell_start[std::size_t(cell_of[i]) + 1];
  }
  std::partial_sum(cell_start.begin(), cell_start.end(), cell_start.begin());

  const double extra = reach + skin;
  // Row i holds the partners j > i. With the particles stored in cell order (as System
  // keeps them), j > i means j sits in i's own cell after i, or in one of the 13
  // neighbour cells with a larger index (those after i's in the slow, mid, fast visiting
  // order):
  // the other 13 are never visited. Within a row the partners appear in visiting order,
  // which depends only on the positions. Cell order is build()'s precondition (the cell
  // ranges index the storage); for storage in another order (a test that flips every
  // pair) all 27 cells are visited and j <= i skipped, as before this shortcut, but such
  // a list is not complete.
  const bool cell_sorted = std::is_sorted(cell_of.begin(), cell_of.end());
  // Cell coordinates along the grid's axes, slowest first: (s, m, f).
  const std::int32_t ns = grid.count(grid.axes[0]), nm = grid.count(grid.axes[1]), nf = grid.count(grid.axes[2]);
  auto visit_row = [&](std::size_t i, auto&& emit) {
    const Vec3 xi = p.x[i];
    const double ri = p.radius[i];
    const std::int64_t c = cell_of[i];
    const std::int32_t cf = std::int32_t(c % nf);
    const std::int32_t cm = std::int32_t((c / nf) % nm);
    const std::int32_t cs = std::int32_t(c / (std::int64_t(nf) * nm));
    for (std::int32_t ds = cell_sorted ? 0 : -1; ds <= 1; ++ds) {
      const std::int32_t s = cs + ds;
      if (s < 0 || s >= ns) continue;
      for (std::int32_t dm = (cell_sorted && ds == 0) ? 0 : -1; dm <= 1; ++dm) {
        const std::int32_t m = cm + dm;
        if (m < 0 || m >= nm) continue;
        for (std::int32_t df = (cell_sorted && ds == 0 && dm == 0) ? 0 : -1; df <= 1; ++df) {
          const std::int32_t f = cf + df;
          if (f < 0 || f >= nf) continue;
          const std::int64_t cc = (std::int64_t(s) * nm + m) * nf + f;
          std::uint32_t j = cell_start[std::size_t(cc)];
          if (cell_sorted && cc == c) j = std::uint32_t(i + 1);
          for (; j < cell_start[std::size_t(cc) + 1]; ++j) {
            if (!cell_sorted && j <= i) continue;
            const double cut = ri + p.radius[j] + extra;
            if ((p.x[j] - xi).squaredNorm() < cut * cut) emit(j);
          }
        }
      }
    }
  };

  // One search pass: blocks of rows are taken dynamically by the threads, each block
  // filling its own buffer; the buffers are then joined in row order.
  // The new list is built in the arrays the build before last left (spare_*), then
  // swapped in: the old list stays readable for the history carried over.
  std::vector<std::uint32_t>& new_offsets = spare_offsets_;
  assign_keeping(new_offsets, n + 1, 0u);
  constexpr std::size_t kRowsPerBlock = 1024;
  const std::size_t blocks = (n + kRowsPerBlock - 1) / kRowsPerBlock;
  if (block_partners_.size() < blocks) block_partners_.resize(blocks);
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
  for (std::size_t b = 0; b < blocks; ++b) {
    std::vector<std::uint32_t>& buf = block_partners_[b];
    buf.clear();
    const std::size_t end = std::min(n, (b + 1) * kRowsPerBlock);
    for (std::size_t i = b * kRowsPerBlock; i < end; ++i) {
      visit_row(i, [&](std::uint32_t j) { buf.push_back(j); });
      new_offsets[i + 1] = std::uint32_t(buf.size());  // within the block, made global below
    }
  }
  std::vector<std::uint32_t> block_base(blocks + 1, 0);
  for (std::size_t b = 0; b < blocks; ++b) block_base[b + 1] = block_base[b] + std::uint32_t(block_partners_[b].size());
  const std::size_t m = block_base[blocks];
  std::vector<std::uint32_t>& new_partner = spare_partner_;
  resize_keeping(new_partner, m);
#pragma omp parallel for num_threads(threads) schedule(static)
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t end = std::min(n, (b + 1) * kRowsPerBlock);
    for (std::size_t i = b * kRowsPerBlock; i < end; ++i) new_offsets[i + 1] += block_base[b];
    std::copy(block_partners_[b].begin(), block_partners_[b].end(), new_partner.begin() + block_base[b]);
  }

  // Carry contact history over from the previous list.
  SpareHistory& fresh = spare_history_;
  std::vector<std::uint8_t>& new_active = spare_active_;
#define DEM_HISTORY_CLEAR(T, name, life) assign_keeping(fresh.name, m, contact::empty_history<T>());
  DEM_CONTACT_HISTORY(DEM_HISTORY_CLEAR)
#undef DEM_HISTORY_CLEAR
  assign_keeping(new_active, m, std::uint8_t(0));
  if (!partner.empty()) {
#pragma omp parallel for num_threads(threads) schedule(dynamic, 512)
    for (std::size_t i = 0; i < n; ++i) {
      const std::int32_t oi = new_to_old[i];
      if (oi < 0) continue;
      for (std::uint32_t k = new_offsets[i]; k < new_offsets[i + 1]; ++k) {
        const OldEntry old = find_old(offsets, partner, oi, new_to_old[new_partner[k]]);
        if (old.entry < 0) continue;
        const double sign = old.flipped ? -1.0 : 1.0;
#define DEM_HISTORY_CARRY(T, name, life) \
  fresh.name[k] = contact::history_when_swapped(name[std::size_t(old.entry)], sign);
        DEM_CONTACT_HISTORY(DEM_HISTORY_CARRY)
#undef DEM_HISTORY_CARRY
        new_active[k] = active[std::size_t(old.entry)];
      }
    }
  }

  offsets.swap(new_offsets);
  longest_row_ = kUnknown;
  partner.swap(new_partner);
#define DEM_HISTORY_SWAP(T, name, life) name.swap(fresh.name);
  DEM_CONTACT_HISTORY(DEM_HISTORY_SWAP)
#undef DEM_HISTORY_SWAP
  // `active` goes with the history: a contact whose history is kept is still one, and
  // ends (its history dropped) when it parts, also in the first step after a build.
  active.swap(new_active);

  // Transposed list (serial: its order must not depend on threads, and it is O(m)).
  assign_keeping(rev_offsets, n + 1, 0u);
  for (std::size_t k = 0; k < m; ++k) ++rev_offsets[partner[k] + 1];
  std::partial_sum(rev_offsets.begin(), rev_offsets.end(), rev_offsets.begin());
  resize_keeping(gather_slot, m);
  std::vector<std::uint32_t>& fill = fill_;
  resize_keeping(fill, n);
  std::copy(rev_offsets.begin(), rev_offsets.end() - 1, fill.begin());
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t k = offsets[i]; k < offsets[i + 1]; ++k) gather_slot[k] = fill[partner[k]]++;
  assign_keeping(slot_force, m, Vec3(Vec3::Zero()));
  assign_keeping(slot_torque_neg, m, Vec3(Vec3::Zero()));
  find_first_rows();
}

void PairList::find_first_rows() {
  const std::size_t n = offsets.size() - 1;
  first_row.resize(n);
  for (std::size_t j = 0; j < n; ++j) first_row[j] = std::uint32_t(j);
  // Rows ascending: the first row to name j is the smallest (every row naming j is < j).
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t k = offsets[i]; k < offsets[i + 1]; ++k)
      if (first_row[partner[k]] == partner[k]) first_row[partner[k]] = std::uint32_t(i);
}

std::pair<std::size_t, std::size_t> PairList::row_range(int part, int parts) const {
  const std::size_t n = offsets.size() - 1;
  const std::size_t m = offsets[n];
  auto row_at_share = [&](int share) -> std::size_t {
    if (share <= 0) return 0;
    if (share >= parts) return n;
    const std::uint32_t target = std::uint32_t(m * std::size_t(share) / std::size_t(parts));
    return std::size_t(std::lower_bound(offsets.begin(), offsets.end() - 1, target) - offsets.begin());
  };
  return {row_at_share(part), row_at_share(part + 1)};
}

}  // namespace dem
