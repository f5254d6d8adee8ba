// System: the neighbour lists. Pair lists are rebuilt when a particle has moved half the
// skin since the last build; each wall keeps its own candidate list, carried over pair
// rebuilds while a travel bound says it is still complete.
#include "dem/system.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dem/contact/law.hpp"
#include "dem/storage.hpp"

namespace dem {

// ---------------------------------------------------------------- lists

void System::rebuild_lists() {
  // The grid covers the domain; cells hold the largest interaction range.
  const double reach = std::max(cfg_.pp.reach(), 0.0);
  const double min_cell = 2.0 * max_radius_ + reach + cfg_.skin;
  constexpr std::int64_t kMinCellBudget = 1 << 20;
  grid_ = CellGrid::make(cfg_.domain_lo, cfg_.domain_hi, min_cell,
                         std::max<std::int64_t>(kMinCellBudget, 8 * std::int64_t(p_.size())));
  // Cells numbered along the particles' longest extent first (not the domain's: a tall
  // domain above a flat bed, a long barrel).
  Vec3 p_lo = Vec3::Constant(std::numeric_limits<double>::infinity()), p_hi = -p_lo;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    if (p_.inv_mass[i] == 0) continue;
    p_lo = p_lo.cwiseMin(p_.x[i]);
    p_hi = p_hi.cwiseMax(p_.x[i]);
  }
  if ((p_hi.array() >= p_lo.array()).all()) grid_.order_axes_by(p_hi - p_lo);

  // Compact away removed particles and store the rest in cell order (memory locality).
  const std::vector<std::uint32_t> order = PairList::cell_order(p_, grid_);
  // How far the particles kept have moved since the last build (exact). The wall lists,
  // whose margin is wider than the skin, are carried over while this travel summed over
  // the builds since theirs stays below their margin.
  const std::size_t n_old_build = std::min(n_at_build_, x_at_build_.size());
  double drift2 = 0;
  for (const std::uint32_t old : order)
    if (old < n_old_build) drift2 = std::max(drift2, (p_.x[old] - x_at_build_[old]).squaredNorm());
  std::vector<std::int32_t> new_to_old(order.size());
  for (std::size_t a = 0; a < order.size(); ++a)
    new_to_old[a] = order[a] < n_at_build_ ? std::int32_t(order[a]) : kNewParticle;
  const std::size_t n_before = p_.size();
  p_.apply_permutation(order, permute_spare_);
  {
    // Into a kept buffer (dem/storage.hpp): the slots are the largest per-particle array
    // (6 x 72 bytes); a fresh one at every rebuild made the paper-scale feeder spend a
    // tenth of its CPU time in the kernel (118 million page faults).
    std::vector<WallContactSlot>& slots = wall_slots_scratch_;
    resize_keeping(slots, order.size() * kWallSlots);
    for (std::size_t a = 0; a < order.size(); ++a)
      for (int s = 0; s < kWallSlots; ++s) slots[a * kWallSlots + s] = wall_slots_[order[a] * kWallSlots + s];
    wall_slots_.swap(slots);
  }
  parked_ = 0;
  uniform_ = !p_.radius.empty();
  uniform_radius_ = uniform_ ? p_.radius[0] : 0;
  uniform_mass_ = uniform_ ? p_.mass[0] : 0;
  for (std::size_t i = 1; i < p_.size() && uniform_; ++i)
    uniform_ = p_.radius[i] == uniform_radius_ && p_.mass[i] == uniform_mass_;
  if (!lists_valid_ && n_at_build_ == 0) pairs_.clear();
  pairs_.build(p_, grid_, reach, cfg_.skin, new_to_old, team_size());
  x_at_build_ = p_.x;
  n_at_build_ = p_.size();
  const double drift = std::sqrt(drift2);
  for (std::size_t w = 0; w < walls_.size(); ++w) {
    wall_list_drift_[w] += drift;
    if (!cfg_.carry_wall_lists || wall_lists_stale_ || wall_list_expired(w)) {
      rebuild_wall_list(w, 0.0);
    } else {
      carry_wall_list(w, order, n_old_build, n_before);
    }
  }
  wall_lists_stale_ = false;
  lists_valid_ = true;
  ++stats_.rebuilds;
}

bool System::wall_list_expired(std::size_t w) const {
  // Until the next pair rebuild a particle moves at most half the skin from where it is.
  // (A list never built has margin 0: always expired.)
  return wall_list_drift_[w] + 0.5 * cfg_.skin + wall_surface_travel_bound(w) >= wall_list_margin_[w];
}

double System::wall_surface_travel_bound(std::size_t w) const {
  return std::abs(wall_angle_[w] - wall_angle_at_build_[w]) * wall_bound_radius_[w];
}

namespace {

constexpr double kFar = std::numeric_limits<double>::infinity();

// For the particle at x (body frame of a wall turned back by rot_t about c): how far
// it may still close in on the wall's surface before it touches, i.e. the distance to
// the nearest surface point less the contact range; kFar when no surface point lies
// within `range` (not a candidate).
template <class Shape>
double wall_clearance(const Shape& shape, const geom::Aabb& box, const Mat3& rot_t, const Vec3& c, const Vec3& x,
                      double contact_range, double range) {
  const Vec3 q = c + rot_t * (x - c);
  if ((q.array() < box.lo.array() - range).any() || (q.array() > box.hi.array() + range).any()) return kFar;
  geom::SurfacePoint pts[geom::kMaxSurfacePoints];
  const int count = shape.query(q, range, pts);
  if (count == 0) return kFar;
  double nearest = pts[0].distance;
  for (int s = 1; s < count; ++s) nearest = std::min(nearest, pts[s].distance);
  return nearest - contact_range;
}

}  // namespace

// The walls' loads are summed from their candidates' parts when asked for, not after
// every force phase: reading every part on one thread each step took the cache lines of
// the other threads' candidates from their cores, which then had to take them back to
// write the next step's parts (on two threads the walls took 221-231 us a step with the
// sum after every phase, 189-204 us without, on the 20 000-particle bed).
void System::sum_wall_loads() const {
  if (!wall_loads_stale_) return;
  for (std::size_t w = 0; w < walls_.size(); ++w) {
    WallLoad total;
    for (const WallLoad& l : wall_load_parts_[w]) {  // in candidate order: deterministic
      total.force += l.force;
      total.axial_torque += l.axial_torque;
      total.contacts += l.contacts;
    }
    wall_loads_[w] = total;
  }
  wall_loads_stale_ = false;
}

void System::rebuild_wall_list(std::size_t w, double drift) {
  sum_wall_loads();  // before the parts are cleared
  const Wall& wall = walls_[w];
  const double margin = cfg_.skin + (cfg_.wall_margin > 0 ? cfg_.wall_margin : max_radius_);
  const double reach = cfg_.pw.reach();
  const Mat3 rot_t = Eigen::AngleAxisd(wall_angle_[w], wall.motion.axis_dir).toRotationMatrix().transpose();
  const Vec3 c = wall.motion.axis_point;
  const std::size_t n = p_.size();
  clearance_scratch_.assign(n, kFar);
  std::visit(
      [&](const auto& shape) {
        const geom::Aabb box = shape.bounds();
        // Dynamic: the costly queries cluster (particles near the surface, in index order).
#pragma omp parallel for num_threads(team_size()) schedule(dynamic, 256)
        for (std::size_t i = 0; i < n; ++i) {
          if (p_.inv_mass[i] == 0) continue;
          const double contact_range = p_.radius[i] + reach;
          clearance_scratch_[i] = wall_clearance(shape, box, rot_t, c, p_.x[i], contact_range, contact_range + margin);
        }
      },
      wall.shape);
  WallList& list = wall_lists_[w];
  list.clear();
  for (std::size_t i = 0; i < n; ++i)
    if (clearance_scratch_[i] != kFar) list.push_back(std::uint32_t(i), clearance_scratch_[i], p_.x[i]);
  wall_load_parts_[w].assign(list.size(), WallLoad{});
  wall_angle_at_build_[w] = wall_angle_[w];
  wall_list_margin_[w] = margin;
  wall_list_drift_[w] = drift;
  ++stats_.wall_list_rebuilds;
}

// Carries wall w's candidates over a pair rebuild that stored the particles in `order`
// (new index a holds old index order[a]): the old candidates keep their place in the
// list, and particles inserted since the last build (old index >= n_old_build) are
// measured against the surface as it stood when the list was built, which the travel
// bound of wall_list_expired() counts from.
void System::carry_wall_list(std::size_t w, const std::vector<std::uint32_t>& order, std::size_t n_old_build,
                             std::size_t n_before) {
  sum_wall_loads();  // before the parts are cleared
  const Wall& wall = walls_[w];
  const double margin = wall_list_margin_[w];
  const double reach = cfg_.pw.reach();
  const Mat3 rot_t = Eigen::AngleAxisd(wall_angle_at_build_[w], wall.motion.axis_dir).toRotationMatrix().transpose();
  const Vec3 c = wall.motion.axis_point;
  WallList& old_list = carry_list_scratch_;  // swapped in: its memory is reused
  std::swap(old_list, wall_lists_[w]);
  carry_slot_scratch_.assign(n_before, -1);
  for (std::size_t k = 0; k < old_list.size(); ++k) carry_slot_scratch_[old_list.particle[k]] = std::int32_t(k);
  WallList& list = wall_lists_[w];
  list.clear();
  std::visit(
      [&](const auto& shape) {
        const geom::Aabb box = shape.bounds();
        for (std::size_t a = 0; a < order.size(); ++a) {
          const std::uint32_t old = order[a];
          if (old < n_old_build) {
            const std::int32_t k = carry_slot_scratch_[old];
            if (k >= 0) list.push_back(std::uint32_t(a), old_list.clearance[std::size_t(k)], old_list.x_build[std::size_t(k)]);
          } else {
            const double contact_range = p_.radius[a] + reach;
            const double cl = wall_clearance(shape, box, rot_t, c, p_.x[a], contact_range, contact_range + margin);
            if (cl != kFar) list.push_back(std::uint32_t(a), cl, p_.x[a]);
          }
        }
      },
      wall.shape);
  wall_load_parts_[w].assign(list.size(), WallLoad{});
}

void System::update_speed_bound() {
  double v2 = 0;
  for (std::size_t i = 0; i < p_.size(); ++i)
    if (p_.inv_mass[i] != 0) v2 = std::max(v2, p_.v[i].squaredNorm());
  speed_bound_ = std::sqrt(v2);
  approach_margin_ = speed_bound_ * cfg_.dt;
}

}  // namespace dem
