#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <sstream>

#include "dem/contact/kernels.hpp"
#include "dem/storage.hpp"

namespace dem {

using contact::RollingModel;

// ---------------------------------------------------------------- size distribution

double SizeDistribution::largest() const {
  if (kind == Kind::kMono) return diameter;
  return max_diameter > 0 ? max_diameter : diameter * std::exp(3.0 * sigma_ln);
}

double SizeDistribution::smallest() const {
  if (kind == Kind::kMono) return diameter;
  return min_diameter > 0 ? min_diameter : diameter * std::exp(-3.0 * sigma_ln);
}

double SizeDistribution::sample(Random& rng) const {
  if (kind == Kind::kMono) return diameter;
  // Redraw outside the clip range (bounded: the range holds ≥ 99.7 % of the mass of draws).
  constexpr int kMaxRedraws = 64;
  double d = diameter;
  for (int k = 0; k < kMaxRedraws; ++k) {
    d = diameter * std::exp(sigma_ln * rng.normal());
    if (d >= smallest() && d <= largest()) return d;
  }
  return std::clamp(d, smallest(), largest());
}

Status SizeDistribution::validate(const std::string& field) const {
  if (!(std::isfinite(diameter) && diameter > 0 && diameter < 1))
    return invalid_argument(field + ".diameter", "particle diameter must lie in (0, 1) m");
  if (kind == Kind::kLognormal) {
    if (!(std::isfinite(sigma_ln) && sigma_ln >= 0 && sigma_ln <= 1))
      return invalid_argument(field + ".size_spread", "lognormal spread (sigma of ln d) must lie in [0, 1]");
    if (smallest() <= 0 || smallest() > diameter || largest() < diameter)
      return invalid_argument(field + ".min_diameter", "clip range must contain the median diameter");
  }
  return Status::Ok();
}

// ---------------------------------------------------------------- set-up

Result<std::unique_ptr<System>> System::create(const SystemConfig& config) {
  SystemConfig c = config;
  if (!(c.domain_hi.array() > c.domain_lo.array()).all() || !c.domain_lo.allFinite() || !c.domain_hi.allFinite())
    return invalid_argument("domain", "domain box must have hi > lo in x, y and z, all finite");
  if (!c.gravity.allFinite()) return invalid_argument("gravity", "gravity must be finite");
  if (!(std::isfinite(c.density) && c.density > 0 && c.density < 1e5))
    return invalid_argument("density", "particle density must lie in (0, 1e5) kg/m^3");
  if (!(std::isfinite(c.dt) && c.dt > 0)) return invalid_argument("dt", "time step must be a finite number > 0 s");
  if (!(std::isfinite(c.skin) && c.skin > 0)) return invalid_argument("skin", "neighbour skin must be > 0 m");
  if (!(std::isfinite(c.wall_margin) && c.wall_margin >= 0))
    return invalid_argument("wall_margin", "wall margin must be >= 0 m");
  if (!(std::isfinite(c.max_speed) && c.max_speed > 0)) return invalid_argument("max_speed", "must be > 0 m/s");
  if (!(c.max_dt_fraction > 0 && c.max_dt_fraction <= 0.5))
    return invalid_argument("max_dt_fraction", "must lie in (0, 0.5]");
  if (c.threads < 0) return invalid_argument("threads", "thread count must be >= 0");
  if (c.min_particles_per_thread < 0)
    return invalid_argument("min_particles_per_thread", "must be >= 0 (0: no limit)");
  if (Status s = contact::validate(c.pp, "pp"); !s.ok()) return s.error();
  if (Status s = contact::validate(c.pw, "pw"); !s.ok()) return s.error();
  if (c.pp.rolling.model != RollingModel::kNone && c.pw.rolling.model != RollingModel::kNone &&
      c.pp.rolling.model != c.pw.rolling.model)
    return invalid_argument("pw.rolling_model", "particle-particle and particle-wall rolling models must be the same");
  contact::finalize(c.pp, c.max_dt_fraction);
  contact::finalize(c.pw, c.max_dt_fraction);
  std::unique_ptr<System> sys(new System(c));
  sys->threads_ = c.threads > 0 ? c.threads : omp_get_max_threads();
  return sys;
}

int System::team_size() const {
  if (cfg_.min_particles_per_thread <= 0) return threads_;
  const std::size_t allowed = p_.size() / std::size_t(cfg_.min_particles_per_thread);
  return int(std::clamp<std::size_t>(allowed, 1, std::size_t(threads_)));
}

Result<int> System::add_wall(Wall wall) {
  WallMotion& m = wall.motion;
  if (!m.axis_point.allFinite() || !m.axis_dir.allFinite() || m.axis_dir.norm() < 1e-12)
    return invalid_argument("walls." + wall.name + ".axis", "rotation axis must be a finite non-zero vector");
  if (!std::isfinite(m.angular_velocity))
    return invalid_argument("walls." + wall.name + ".angular_velocity", "must be finite");
  m.axis_dir.normalize();
  // Bound on how far the surface can be from the axis: from the corners of its box.
  const geom::Aabb box = std::visit([](const auto& s) { return s.bounds(); }, wall.shape);
  double bound = 0;
  const bool symmetric =
      std::visit([&](const auto& s) { return s.is_axisymmetric_about(m.axis_point, m.axis_dir); }, wall.shape);
  if (!symmetric) {
    for (int k = 0; k < 8; ++k) {
      const Vec3 corner((k & 1) ? box.hi.x() : box.lo.x(), (k & 2) ? box.hi.y() : box.lo.y(),
                        (k & 4) ? box.hi.z() : box.lo.z());
      const Vec3 r = corner - m.axis_point;
      bound = std::max(bound, (r - r.dot(m.axis_dir) * m.axis_dir).norm());
    }
    if (!std::isfinite(bound)) bound = 1e300;  // an unbounded shape that is not symmetric
  }
  walls_.push_back(std::move(wall));
  wall_angle_.push_back(0);
  wall_angle_at_build_.push_back(0);
  wall_bound_radius_.push_back(bound);
  wall_list_margin_.push_back(0);
  wall_list_drift_.push_back(0);
  wall_lists_.emplace_back();
  wall_loads_.emplace_back();
  wall_load_parts_.emplace_back();
  lists_valid_ = false;
  return int(walls_.size() - 1);
}

Result<int> System::add_inserter(const InsertionSpec& spec) {
  const std::string f = "inserters." + spec.name;
  if (!(std::isfinite(spec.rate) && spec.rate >= 0)) return invalid_argument(f + ".rate", "must be >= 0 particles/s");
  if (!(std::isfinite(spec.interval) && spec.interval > 0)) return invalid_argument(f + ".interval", "must be > 0 s");
  if (spec.region == InsertionSpec::Region::kBox && !(spec.hi.array() > spec.lo.array()).all())
    return invalid_argument(f + ".region", "insertion box must have hi > lo");
  if (spec.region == InsertionSpec::Region::kCylinderZ && !(spec.radius > 0 && spec.hi.z() > spec.lo.z()))
    return invalid_argument(f + ".region", "insertion cylinder needs radius > 0 and a z range");
  if (Status s = spec.size.validate(f + ".size"); !s.ok()) return s.error();
  Inserter ins;
  ins.spec = spec;
  ins.rng.reseed(spec.seed);
  ins.next_time = spec.start_time;
  inserters_.push_back(ins);
  max_radius_ = std::max(max_radius_, 0.5 * spec.size.largest());
  return int(inserters_.size() - 1);
}

Result<int> System::add_deletion_region(const DeletionSpec& spec) {
  if (!(spec.hi.array() > spec.lo.array()).all())
    return invalid_argument("outlets." + spec.name, "outlet box must have hi > lo");
  deletions_.push_back(spec);
  deletion_logs_.emplace_back();
  return int(deletions_.size() - 1);
}

Result<int> System::add_plane_counter(const PlaneCounterSpec& spec) {
  if (!spec.point.allFinite() || !spec.normal.allFinite() || spec.normal.norm() < 1e-12)
    return invalid_argument("counters." + spec.name, "counter plane needs a finite point and normal");
  PlaneCounterSpec s = spec;
  s.normal.normalize();
  planes_.push_back(s);
  plane_logs_.emplace_back();
  return int(planes_.size() - 1);
}

Status System::add_particle(const Vec3& x, const Vec3& v, double radius) {
  if (!(std::isfinite(radius) && radius > 0 && radius < 0.5))
    return invalid_argument("radius", "particle radius must lie in (0, 0.5) m");
  if (!x.allFinite() || !v.allFinite()) return invalid_argument("position", "position and velocity must be finite");
  const double m = cfg_.density * 4.0 / 3.0 * kPi * radius * radius * radius;
  // The lightest pair has m* = m/2; its time scale sets the largest stable step.
  const double tc = contact::step_time_scale(cfg_.pp.normal.stiffness, 0.5 * m);
  if (cfg_.dt > cfg_.max_dt_fraction * tc) {
    std::ostringstream msg;
    msg << "time step " << cfg_.dt << " s is too large for a particle of radius " << radius
        << " m: its spring's half period pi*sqrt(m*/k) is " << tc << " s with k_n = " << cfg_.pp.normal.stiffness
        << " N/m, and dt must not exceed " << cfg_.max_dt_fraction << " of it (" << cfg_.max_dt_fraction * tc
        << " s)";
    return invalid_argument("dt", msg.str());
  }
  min_mass_ = (p_.size() == 0 || live_particles() == 0) ? m : std::min(min_mass_, m);
  p_.push_back(x, v, radius, cfg_.density, next_id_++);
  max_radius_ = std::max(max_radius_, radius);
  wall_slots_.resize(p_.size() * kWallSlots);
  lists_valid_ = false;
  forces_valid_ = false;
  return Status::Ok();
}

}  // namespace dem

namespace dem {

std::size_t System::live_particles() const { return p_.size() - std::size_t(parked_); }

std::pair<std::size_t, double> System::remove_in_box(const Vec3& lo, const Vec3& hi) {
  std::size_t count = 0;
  double mass = 0;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    if (p_.inv_mass[i] == 0) continue;
    const Vec3& x = p_.x[i];
    if ((x.array() < lo.array()).any() || (x.array() > hi.array()).any()) continue;
    mass += p_.mass[i];
    ++count;
    remove_particle(i);
  }
  return {count, mass};
}

std::size_t System::contact_count() const {
  std::size_t c = 0;
  for (std::uint8_t a : pairs_.active) c += a;
  return c;
}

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

// ---------------------------------------------------------------- forces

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
  Vec3* __restrict shear = pairs_.shear.data();
  Vec3* __restrict roll = pairs_.roll.data();
  std::uint8_t* __restrict bridge = pairs_.bridge.data();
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
    shear[k].setZero();
    roll[k].setZero();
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
          pp, g, dt, contact::ContactHistoryRef{shear[k], roll[k], bridge[k]});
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
  Vec3* __restrict shear = pairs_.shear.data();
  Vec3* __restrict roll = pairs_.roll.data();
  std::uint8_t* __restrict bridge = pairs_.bridge.data();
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
    shear[k].setZero();
    roll[k].setZero();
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

// Wall w's forces on those of its candidates [k_begin, k_end) (particles of a thread's
// run starting at run_begin) whose pair forces are complete when the thread's rows are
// (complete_ones), or on the others, once their slots are added; returns how many
// contacts found no free history slot.
template <class Shape, RollingModel kRoll, bool kBridge>
std::int64_t System::wall_candidates(std::size_t w, const Shape& shape, std::size_t k_begin, std::size_t k_end,
                                     std::size_t run_begin, bool complete_ones) {
  const Wall& wall = walls_[w];
  const contact::InteractionParams& pw = cfg_.pw;
  const double dt = cfg_.dt;
  const double reach = pw.reach();
  const Mat3 rot = Eigen::AngleAxisd(wall_angle_[w], wall.motion.axis_dir).toRotationMatrix();
  const Mat3 rot_t = rot.transpose();
  const Vec3 c = wall.motion.axis_point;
  const Vec3 omega = wall.motion.angular_velocity * wall.motion.axis_dir;
  // A wall that never turned is in its body frame: skip the transforms.
  const bool moving = wall.motion.moving() || wall_angle_[w] != 0;
  const WallList& list = wall_lists_[w];
  const std::vector<std::uint32_t>& cand = list.particle;
  std::vector<WallLoad>& parts = wall_load_parts_[w];
  // A candidate that cannot have closed its clearance since the list was built (its own
  // travel plus the surface's) is not in contact: skip its surface query.
  const double surface_travel = wall_surface_travel_bound(w);
  // A contact acts from a gap it closes within half a step (contact::touching()).
  const double approach = wall_approach_margin(w);
  const std::int64_t step = stats_.steps;
  const std::int64_t key_base = std::int64_t(w) << 24;
  std::int64_t overflow = 0;
  const std::uint32_t* first_row = pairs_.first_row.data();
  for (std::size_t k = k_begin; k < k_end; ++k) {
    const std::size_t i = cand[k];
    if (k + kWallPrefetchAhead < k_end) prefetch_wall_candidate(cand[k + kWallPrefetchAhead]);
    if ((first_row[i] >= run_begin) != complete_ones) continue;
    WallLoad load;
    const double room = list.clearance[k] - surface_travel - approach;
    if (p_.inv_mass[i] == 0 || (room > 0 && (p_.x[i] - list.x_build[k]).squaredNorm() < room * room)) {
      parts[k] = load;
      continue;
    }
    const double ri = p_.radius[i];
    const Vec3 q = moving ? Vec3(c + rot_t * (p_.x[i] - c)) : p_.x[i];
    geom::SurfacePoint pts[geom::kMaxSurfacePoints];
    const int count = shape.query(q, ri + std::max(reach, approach), pts);
    Vec3 f = Vec3::Zero(), t = Vec3::Zero();
    WallContactSlot* slots = &wall_slots_[i * kWallSlots];
    for (int s = 0; s < count; ++s) {
      const std::int64_t key = key_base | pts[s].element;
      // Find this contact's history: a slot with this key alive last step, else a free one.
      WallContactSlot* slot = nullptr;
      WallContactSlot* free_slot = nullptr;
      for (int q2 = 0; q2 < kWallSlots; ++q2) {
        WallContactSlot& sl = slots[q2];
        const bool alive = sl.last_step >= step - 1;
        if (alive && sl.key == key) { slot = &sl; break; }
        if (!alive && !free_slot) free_slot = &sl;
      }
      WallContactSlot scratch;
      if (!slot) {
        slot = free_slot ? free_slot : (++overflow, &scratch);
        slot->key = key;
        slot->shear.setZero();
        slot->roll.setZero();
        slot->bridge = 0;
      }
      contact::ContactGeometry g;
      g.normal = moving ? Vec3(rot * pts[s].normal) : pts[s].normal;
      g.overlap = ri - pts[s].distance;
      if (g.overlap + approach <= 0 && !(kBridge && slot->bridge)) continue;
      const Vec3 contact_point = moving ? Vec3(c + rot * (pts[s].point - c)) : pts[s].point;
      const Vec3 v_wall = omega.cross(contact_point - c);
      g.radius_i = pts[s].distance;  // centre to the contact point on the wall
      g.radius_j = 0;
      g.r_eff = ri;
      g.gamma_n = contact::normal_damping(pw.normal, p_.mass[i], dt);
      if constexpr (kRoll == RollingModel::kEpsd) {
        g.i_roll = 1.4 * p_.mass[i] * ri * ri;
      } else {
        g.i_roll = 0;
      }
      g.v_rel = p_.v[i] - g.radius_i * p_.w[i].cross(g.normal) - v_wall;
      g.w_rel = p_.w[i] - omega;
      const contact::ContactForce cf = contact::evaluate_contact<kRoll, kBridge>(
          pw, g, dt, contact::ContactHistoryRef{slot->shear, slot->roll, slot->bridge});
      if (cf.touching || slot->bridge) slot->last_step = step;
      f += cf.force;
      t += cf.torque_i;
      load.force -= cf.force;
      load.axial_torque += (contact_point - c).cross(-cf.force).dot(wall.motion.axis_dir);
      ++load.contacts;
    }
    p_.f[i] += f;
    p_.t[i] += t;
    parts[k] = load;
  }
  return overflow;
}

// The force phase runs in one parallel region with one barrier. Each thread takes one
// contiguous run of particles: it computes their pair rows, then, still before the
// barrier, the walls' forces on those of them whose pair forces are already complete
// (every row naming them lies in the run: all but a band at the run's start). After the
// barrier it adds the slots of that band (the shares from the previous run's rows) and
// the band's walls. The first run has no band; it keeps the walls of its last particles
// for after the barrier, a share that follows the others' band work (without it, the
// first thread waited at the phase's end: 48 us a step summed over two threads on the
// 20 000-particle bed, 6-12 us with it). Every particle's force is summed in one order
// (its pair row, the partners' shares, gravity, the walls in turn) whatever the runs,
// so results do not depend on where they are split, and each particle stays with one
// thread (and cache) through the whole step. The split moves after every step so that the threads reach the
// barrier together (dem/thread_split.hpp): the costly particles (in contact with the
// screw, under the bed) cluster in index order. (Dealing the wall candidates out in small
// chunks instead spread each particle over both caches and ran 35 % slower. A second
// split for the walls, after the barrier, as before, moved the particles between the two
// bounds to the other core in mid-step; dropping it gained 0-3 % on two threads.)
template <RollingModel kRoll, bool kBridge, bool kUniform>
void System::force_phase() {
  const std::size_t n = p_.size();
  const int t_count = team_size();
  if (pair_split_.parts() != t_count) {
    // First split: equal shares of the pair list's entries.
    std::vector<double> bounds(std::size_t(t_count) + 1, 1.0);
    bounds[0] = 0.0;
    for (int t = 1; t < t_count; ++t)
      bounds[std::size_t(t)] = n > 0 ? double(pairs_.row_range(t, t_count).first) / double(n) : 0.0;
    pair_split_.reset(bounds);
  }
  // The batch kernel computes the common model only. When a batch must grow (batches
  // never shrink, so no step allocates once the lists have settled), each thread sizes its
  // own, so that its pages are first touched by the core that uses them.
  constexpr bool kBatchable = kRoll == RollingModel::kNone && !kBridge && kUniform;
  const bool batched = kBatchable && cfg_.vector_pair_kernel && contact::pair_batch_available();
  if (batched) {
    const std::size_t size = contact::PairBatch::capacity_for(pairs_.longest_row());
    if (pair_batches_.size() < std::size_t(t_count)) pair_batches_.resize(std::size_t(t_count));
    bool grow = false;
    for (const contact::PairBatch& b : pair_batches_) grow |= b.capacity() < size;
    if (grow) {
      bool failed = false;
#pragma omp parallel num_threads(t_count) reduction(|| : failed)
      try {
        pair_batches_[std::size_t(omp_get_thread_num())].reserve(size);
      } catch (const std::bad_alloc&) {
        failed = true;  // an exception must not leave the parallel region
      }
      if (failed) throw std::bad_alloc();
      for (contact::PairBatch& b : pair_batches_)  // a region given fewer threads
        if (b.capacity() < size) b.reserve(size);
    }
  }
  std::int64_t overflow = 0;
  if (thread_done_.size() < std::size_t(t_count)) thread_done_.resize(std::size_t(t_count));
  if (after_barrier_busy_.size() < std::size_t(t_count)) after_barrier_busy_.resize(std::size_t(t_count));
  const double deferred_fraction = deferred_walls_fraction_;  // used only by a team of two or more
  double first_walls_before = 0;  // the first run's wall time before the barrier
  int team_used = 1;              // the team OpenMP gave (at most t_count)
  double rows_busy = 0, barrier_wait = 0, walls_busy = 0;
  const double phase_start = omp_get_wtime();
#pragma omp parallel num_threads(t_count) reduction(+ : overflow, rows_busy, barrier_wait, walls_busy)
  {
    const int t = omp_get_thread_num(), team = omp_get_num_threads();
    const double start = omp_get_wtime();
    const auto [run_begin, run_end] = pair_split_.range(t, team, n);
    // The partners' shares are summed into the forces of this thread's particles as its
    // rows go, from zero (set as the rows first reach each, in the batched rows).
    if (batched) {
      pair_rows_batched(run_begin, run_end, run_begin, run_end, pair_batches_[std::size_t(t)]);
    } else {
      for (std::size_t i = run_begin; i < run_end; ++i) {
        p_.f[i].setZero();
        p_.t[i].setZero();
      }
      pair_rows<kRoll, kBridge, kUniform>(run_begin, run_end, run_begin, run_end);
    }
    const double rows_done = omp_get_wtime();
    // The walls' forces on the particles [lo, hi) of this run: on those whose pair forces
    // were complete when this run's rows were (complete_ones), or on the band.
    auto walls_of_run = [&](bool complete_ones, std::size_t lo, std::size_t hi) {
      for (std::size_t w = 0; w < walls_.size(); ++w) {
        const std::vector<std::uint32_t>& cand = wall_lists_[w].particle;  // ascending
        const auto k_begin = std::size_t(std::lower_bound(cand.begin(), cand.end(), lo) - cand.begin());
        const auto k_end = std::size_t(std::lower_bound(cand.begin(), cand.end(), hi) - cand.begin());
        std::visit(
            [&](const auto& shape) {
              overflow += wall_candidates<std::decay_t<decltype(shape)>, kRoll, kBridge>(w, shape, k_begin, k_end,
                                                                                         run_begin, complete_ones);
            },
            walls_[w].shape);
      }
    };
    // The first run (no band) leaves the walls of its last particles for after the
    // barrier. Each particle still gets its walls in wall order, after its pair forces.
    const std::size_t deferred_from =
        t == 0 && team > 1
            ? run_end - std::min(run_end - run_begin,
                                 std::size_t(std::llround(deferred_fraction * double(run_end - run_begin))))
            : run_end;
    walls_of_run(true, run_begin, deferred_from);
    const double ready = omp_get_wtime();
#pragma omp barrier
    const double resumed = omp_get_wtime();
    if (run_begin > 0) {
      complete_shared_forces(run_begin, run_end, team);
      walls_of_run(false, run_begin, run_end);
    } else if (deferred_from < run_end) {  // the first run: every row naming its particles is its own
      walls_of_run(true, deferred_from, run_end);
    }
    const double walls_done = omp_get_wtime();
    after_barrier_busy_[std::size_t(t)] = walls_done - resumed;
    if (t == 0) {
      first_walls_before = ready - rows_done;
      team_used = team;
    }
    pair_split_.record(t, ready - start);
    rows_busy += rows_done - start;
    walls_busy += (ready - rows_done) + (walls_done - resumed);
    barrier_wait += resumed - ready;
    thread_done_[std::size_t(t)] = walls_done;
  }
  const double phase_end = omp_get_wtime();
  times_.force += phase_end - phase_start;
  times_.rows_busy += rows_busy;
  times_.barrier_wait += barrier_wait;
  times_.walls_busy += walls_busy;
  for (int t = 0; t < t_count; ++t) times_.end_wait += phase_end - thread_done_[std::size_t(t)];
  stats_.wall_history_overflows += overflow;
  wall_loads_stale_ = true;  // summed when asked for (sum_wall_loads)
  pair_split_.rebalance();
  if (team_used > 1) {
    // Move the first run's deferred share so that its time after the barrier comes
    // halfway closer to the others' mean (its wall time taken as spread evenly over the
    // run; the error of that is corrected step by step).
    double others = 0;
    for (int t = 1; t < team_used; ++t) others += after_barrier_busy_[std::size_t(t)];
    others /= double(team_used - 1);
    const double first_walls = first_walls_before + after_barrier_busy_[0];
    if (first_walls > 0)
      deferred_walls_fraction_ = std::clamp(
          deferred_walls_fraction_ + 0.5 * (others - after_barrier_busy_[0]) / first_walls, 0.0, 1.0);
  }
}

void System::compute_forces() {
  // The model is chosen here, once per step; the loops are compiled for each choice.
  const bool bridge = cfg_.pp.bridge.enabled() || cfg_.pw.bridge.enabled();
  const RollingModel roll = cfg_.pp.rolling.model != RollingModel::kNone ? cfg_.pp.rolling.model : cfg_.pw.rolling.model;
  auto run = [&]<RollingModel R, bool B>() {
    if (uniform_) force_phase<R, B, true>(); else force_phase<R, B, false>();
  };
  switch (roll) {
    case RollingModel::kNone: bridge ? run.template operator()<RollingModel::kNone, true>() : run.template operator()<RollingModel::kNone, false>(); break;
    case RollingModel::kEpsd: bridge ? run.template operator()<RollingModel::kEpsd, true>() : run.template operator()<RollingModel::kEpsd, false>(); break;
    case RollingModel::kCdt: bridge ? run.template operator()<RollingModel::kCdt, true>() : run.template operator()<RollingModel::kCdt, false>(); break;
  }
  forces_valid_ = true;
}

}  // namespace dem

namespace dem {

// ---------------------------------------------------------------- insertion and removal

void System::insert_particles() {
  for (Inserter& ins : inserters_) {
    const InsertionSpec& s = ins.spec;
    if (time_ + 1e-15 < ins.next_time || time_ > s.end_time) continue;
    // How many the rate asks for by now, less those already inserted.
    const double elapsed = std::min(time_, s.end_time) - s.start_time;
    std::int64_t want = std::int64_t(std::floor(s.rate * elapsed + 1e-9)) - ins.inserted - ins.skipped;
    if (s.max_count >= 0) want = std::min(want, s.max_count - ins.inserted);
    ins.next_time += s.interval;
    if (want <= 0) continue;
    // Existing particles near the region (with their radii) must not be overlapped.
    const double dmax = s.size.largest();
    Vec3 lo = s.lo, hi = s.hi;
    if (s.region == InsertionSpec::Region::kCylinderZ) {
      lo = Vec3(s.center.x() - s.radius, s.center.y() - s.radius, s.lo.z());
      hi = Vec3(s.center.x() + s.radius, s.center.y() + s.radius, s.hi.z());
    }
    std::vector<Vec3> nx;
    std::vector<double> nr;
    for (std::size_t i = 0; i < p_.size(); ++i) {
      if (p_.inv_mass[i] == 0) continue;
      const Vec3& x = p_.x[i];
      if ((x.array() >= lo.array() - dmax).all() && (x.array() <= hi.array() + dmax).all()) {
        nx.push_back(x);
        nr.push_back(p_.radius[i]);
      }
    }
    // A hash grid over the region for the overlap test (cells of the largest diameter).
    const CellGrid g = CellGrid::make(lo - Vec3::Constant(dmax), hi + Vec3::Constant(dmax), dmax, 1 << 22);
    std::vector<std::vector<std::uint32_t>> bins(std::size_t(g.cell_count()));
    for (std::size_t k = 0; k < nx.size(); ++k) bins[std::size_t(g.cell_of(nx[k]))].push_back(std::uint32_t(k));
    auto overlaps = [&](const Vec3& x, double r) {
      const std::int32_t cx = g.coord(x.x(), g.lo.x(), g.nx), cy = g.coord(x.y(), g.lo.y(), g.ny),
                         cz = g.coord(x.z(), g.lo.z(), g.nz);
      for (std::int32_t z = std::max(0, cz - 1); z <= std::min(g.nz - 1, cz + 1); ++z)
        for (std::int32_t y = std::max(0, cy - 1); y <= std::min(g.ny - 1, cy + 1); ++y)
          for (std::int32_t xx = std::max(0, cx - 1); xx <= std::min(g.nx - 1, cx + 1); ++xx)
            for (std::uint32_t k : bins[std::size_t(g.index(xx, y, z))]) {
              const double rr = r + nr[k];
              if ((nx[k] - x).squaredNorm() < rr * rr) return true;
            }
      return false;
    };
    for (std::int64_t n = 0; n < want; ++n) {
      const double d = s.size.sample(ins.rng);
      const double r = 0.5 * d;
      bool placed = false;
      for (int a = 0; a < s.attempts_per_particle && !placed; ++a) {
        Vec3 x;
        if (s.region == InsertionSpec::Region::kBox) {
          // Keep the whole sphere inside the box.
          x = Vec3(ins.rng.uniform(s.lo.x() + r, s.hi.x() - r), ins.rng.uniform(s.lo.y() + r, s.hi.y() - r),
                   ins.rng.uniform(s.lo.z() + r, s.hi.z() - r));
        } else {
          const double rho = (s.radius - r) * std::sqrt(ins.rng.uniform());
          const double phi = 2.0 * kPi * ins.rng.uniform();
          x = Vec3(s.center.x() + rho * std::cos(phi), s.center.y() + rho * std::sin(phi),
                   ins.rng.uniform(s.lo.z() + r, s.hi.z() - r));
        }
        if (overlaps(x, r)) continue;
        if (!add_particle(x, s.velocity, r).ok()) break;  // dt checked when inserters were added
        nx.push_back(x);
        nr.push_back(r);
        bins[std::size_t(g.cell_of(x))].push_back(std::uint32_t(nx.size() - 1));
        placed = true;
      }
      if (placed) {
        ++ins.inserted;
      } else {
        ++ins.skipped;
        ++stats_.insertion_skipped;
      }
    }
  }
}

void System::remove_particle(std::size_t i) {
  // Park the particle: no mass to move it, zero size, far outside the domain, at its
  // build position so that it never triggers a rebuild. Compacted at the next rebuild.
  const Vec3 park = cfg_.domain_hi + Vec3::Constant(1.0 + 1e-3 * double(parked_));
  p_.x[i] = park;
  if (i < x_at_build_.size()) x_at_build_[i] = park;
  p_.v[i].setZero();
  p_.w[i].setZero();
  p_.f[i].setZero();
  p_.t[i].setZero();
  p_.radius[i] = 0;
  p_.inv_mass[i] = 0;
  p_.inv_inertia[i] = 0;
  ++parked_;
}

// ---------------------------------------------------------------- time loop

namespace {
// The blow-up guard's test of a particle's new velocity and spin (true for NaN speeds).
inline bool ran_away(const Vec3& v, const Vec3& w, double vmax2) {
  return !(v.squaredNorm() <= vmax2) || !w.allFinite();
}

// Inside a closed box; false for NaN coordinates.
inline bool inside(const Vec3& x, const Vec3& lo, const Vec3& hi) {
  return x.x() >= lo.x() && x.x() <= hi.x() && x.y() >= lo.y() && x.y() <= hi.y() && x.z() >= lo.z() &&
         x.z() <= hi.z();
}
}  // namespace

Status System::step() { return advance(false, true); }

Status System::run(std::int64_t steps, const std::function<bool()>& keep_going) {
  if (keep_going) {  // the callback may look at the state between steps: each step whole
    for (std::int64_t s = 0; s < steps; ++s) {
      if (!keep_going()) return Status::Ok();
      if (Status st = step(); !st.ok()) return st;
    }
    return Status::Ok();
  }
  for (std::int64_t s = 0; s < steps; ++s)
    if (Status st = advance(s > 0, s + 1 == steps); !st.ok()) return st;
  return Status::Ok();
}

Error System::blow_up(std::size_t i) const {
  std::ostringstream msg;
  msg << "simulation became unstable at step " << stats_.steps << " (t = " << time_ << " s): particle " << p_.id[i]
      << " at (" << p_.x[i].transpose() << ") has speed " << p_.v[i].norm() << " m/s (limit " << cfg_.max_speed
      << " m/s)";
  if (!p_.v[i].allFinite()) msg << " and non-finite velocity";
  msg << "; the time step or stiffness is likely wrong for this set-up";
  return Error{Error::Code::kNumericalFailure, "", msg.str()};
}

Status System::closing_kick() {
  const double h = 0.5 * cfg_.dt;
  const std::size_t n = p_.size();
  const double vmax2 = cfg_.max_speed * cfg_.max_speed;
  std::int64_t bad = std::int64_t(n);
  const double start = omp_get_wtime();
#pragma omp parallel num_threads(team_size()) reduction(min : bad)
  {
    const auto [run_begin, run_end] = pair_split_.range(omp_get_thread_num(), omp_get_num_threads(), n);
    // As in the drift pass (advance()): restrict pointers, the new state tested in
    // registers before the stores.
    Vec3* __restrict v = p_.v.data();
    Vec3* __restrict w = p_.w.data();
    const Vec3* __restrict f = p_.f.data();
    const Vec3* __restrict t = p_.t.data();
    const double* __restrict inv_mass = p_.inv_mass.data();
    const double* __restrict inv_inertia = p_.inv_inertia.data();
    std::int64_t first_bad = bad;
    for (std::size_t i = run_begin; i < run_end; ++i) {
      const Vec3 vi = v[i] + (h * inv_mass[i]) * f[i];
      const Vec3 wi = w[i] + (h * inv_inertia[i]) * t[i];
      v[i] = vi;
      w[i] = wi;
      if (ran_away(vi, wi, vmax2)) first_bad = std::min(first_bad, std::int64_t(i));
    }
    bad = std::min(bad, first_bad);
  }
  times_.integrate += omp_get_wtime() - start;
  if (bad < std::int64_t(n)) return blow_up(std::size_t(bad));
  return Status::Ok();
}

Status System::advance(bool kick_pending, bool close) {
  const double dt = cfg_.dt;
  if (kick_pending && (!lists_valid_ || !forces_valid_)) {
    // Forces about to be recomputed (or particles reordered): the pending kick first.
    if (Status st = closing_kick(); !st.ok()) return st;
    kick_pending = false;
  }
  if (!lists_valid_) rebuild_lists();  // may compact away removed particles
  if (!forces_valid_) {
    update_speed_bound();
    compute_forces();
  }
  const std::size_t n0 = p_.size();

  // 1. (the previous step's closing half kick, when left to this pass,) kick + drift, and
  // (2.) in the same pass: outlets, lost particles, displacement
  flags_.resize(n0);
  double max_disp2 = 0;
  double max_speed2 = 0;
  int any_flag = 0;
  const Vec3 dlo = cfg_.domain_lo, dhi = cfg_.domain_hi;
  const double h = 0.5 * dt;
  const double step_start = omp_get_wtime();
  const double vmax2 = cfg_.max_speed * cfg_.max_speed;
  std::int64_t bad = std::int64_t(n0);  // with kick_pending: the first particle that ran away last step
#pragma omp parallel num_threads(team_size()) reduction(max : max_disp2, max_speed2) reduction(| : any_flag) \
    reduction(min : bad)
  {
    // Each thread takes its force phase's run, so that a particle's state stays in the
    // cache of the core that computes its forces; OpenMP's even halves moved the
    // particles between the two bounds to the other core and back every step. (Before
    // any force phase has set the split, e.g. just after a checkpoint load, thread 0
    // takes all.)
    const auto [run_begin, run_end] = pair_split_.range(omp_get_thread_num(), omp_get_num_threads(), n0);
    // The loop compiled twice, with and without the pending kick. Its arrays are reached
    // through local restrict pointers and its sums are locals: a store to flags (a byte,
    // which may alias anything) would otherwise make the compiler reload every array's
    // address, and the region's reduction variables, reached by reference, after it.
    auto drift = [&]<bool kKickPending>() {
      Vec3* __restrict x = p_.x.data();
      Vec3* __restrict v = p_.v.data();
      Vec3* __restrict w = p_.w.data();
      const Vec3* __restrict f = p_.f.data();
      const Vec3* __restrict t = p_.t.data();
      const double* __restrict inv_mass = p_.inv_mass.data();
      const double* __restrict inv_inertia = p_.inv_inertia.data();
      const Vec3* __restrict x_build = x_at_build_.data();
      std::uint8_t* __restrict flags = flags_.data();
      const std::size_t deletion_count = deletions_.size();
      const DeletionSpec* deletions = deletions_.data();
      double disp2 = 0, speed2 = 0;
      int flagged = 0;
      std::int64_t first_bad = bad;
      for (std::size_t i = run_begin; i < run_end; ++i) {
        // The state is updated in registers and stored once: reading back a vector just
        // stored would stall on the store.
        const double kick = h * inv_mass[i], spin_kick = h * inv_inertia[i];
        Vec3 vi = v[i], wi = w[i];
        if constexpr (kKickPending) {  // the previous step's closing half kick, and its guard
          vi += kick * f[i];
          wi += spin_kick * t[i];
          if (ran_away(vi, wi, vmax2)) {
            v[i] = vi;
            w[i] = wi;
            first_bad = std::min(first_bad, std::int64_t(i));
            flags[i] = 0;
            continue;  // left as the guard found it, for the error message
          }
        }
        vi += kick * f[i];
        wi += spin_kick * t[i];
        const Vec3 xi = x[i] + dt * vi;
        v[i] = vi;
        w[i] = wi;
        x[i] = xi;
        std::uint8_t flag = 0;
        if (inv_mass[i] == 0) {  // removed: neither weighed nor lost again
          flags[i] = flag;
          continue;
        }
        for (std::size_t d = 0; d < deletion_count && !flag; ++d)
          if (inside(xi, deletions[d].lo, deletions[d].hi)) flag = std::uint8_t(1 + d);
        if (!flag && !inside(xi, dlo, dhi)) flag = 255;  // also catches NaN
        flags[i] = flag;
        flagged |= flag != 0;
        disp2 = std::max(disp2, (xi - x_build[i]).squaredNorm());
        speed2 = std::max(speed2, vi.squaredNorm());
      }
      max_disp2 = std::max(max_disp2, disp2);
      max_speed2 = std::max(max_speed2, speed2);
      any_flag |= flagged;
      bad = std::min(bad, first_bad);
    };
    if (kick_pending) drift.template operator()<true>(); else drift.template operator()<false>();
  }
  const double drifted = omp_get_wtime();
  if (bad < std::int64_t(n0)) {
    times_.integrate += drifted - step_start;
    return blow_up(std::size_t(bad));  // named with the step and time it ran away in
  }
  for (std::size_t w = 0; w < walls_.size(); ++w) wall_angle_[w] += walls_[w].motion.angular_velocity * dt;
  time_ += dt;
  ++stats_.steps;

  // 2. plane counters, then the removals flagged above (serially, in index order)
  for (std::size_t k = 0; k < planes_.size(); ++k) {
    const PlaneCounterSpec& pc = planes_[k];
    double net = 0;
    std::int64_t count = 0;
    for (std::size_t i = 0; i < n0; ++i) {
      if (p_.inv_mass[i] == 0) continue;
      const double s_new = (p_.x[i] - pc.point).dot(pc.normal);
      const double s_old = s_new - dt * p_.v[i].dot(pc.normal);
      if (s_old < 0 && s_new >= 0) { net += p_.mass[i]; ++count; }
      else if (s_old >= 0 && s_new < 0) { net -= p_.mass[i]; --count; }
    }
    if (count != 0 || net != 0) {
      std::vector<MassSample>& log = plane_logs_[k];
      const MassSample last = log.empty() ? MassSample{} : log.back();
      log.push_back({time_, last.mass + net, last.count + count});
    }
  }
  bool removed = false;
  for (std::size_t i = 0; any_flag && i < n0; ++i) {
    const std::uint8_t flag = flags_[i];
    if (!flag) continue;
    if (flag == 255) {
      ++stats_.lost_particles;
    } else {
      std::vector<MassSample>& log = deletion_logs_[flag - 1u];
      if (log.empty() || log.back().time != time_) {
        const MassSample last = log.empty() ? MassSample{} : log.back();
        log.push_back({time_, last.mass, last.count});
      }
      log.back().mass += p_.mass[i];
      ++log.back().count;
    }
    remove_particle(i);
    removed = true;
  }
  (void)removed;

  // 3. insertion, list validity
  const std::size_t before_insert = p_.size();
  insert_particles();
  const bool inserted = p_.size() != before_insert;
  for (std::size_t i = before_insert; i < p_.size(); ++i) max_speed2 = std::max(max_speed2, p_.v[i].squaredNorm());
  speed_bound_ = std::sqrt(max_speed2);
  approach_margin_ = speed_bound_ * dt;
  const double half_skin = 0.5 * cfg_.skin;
  if (inserted || max_disp2 > half_skin * half_skin) {
    rebuild_lists();
  } else {
    // Built between pair rebuilds, a list starts with the travel back to where the
    // particles stood at the last pair rebuild (up to half the skin) already counted.
    for (std::size_t w = 0; w < walls_.size(); ++w)
      if (wall_list_expired(w)) rebuild_wall_list(w, 0.5 * cfg_.skin);
  }

  // 4. forces
  const double forces_start = omp_get_wtime();
  compute_forces();

  // 5. the closing half kick and blow-up guard (or left to the next step's first pass)
  times_.integrate += drifted - step_start;
  times_.bookkeeping += forces_start - drifted;
  stats_.particle_steps += double(live_particles());
  return close ? closing_kick() : Status::Ok();
}

Status System::set_time_step(double dt) {
  if (!(std::isfinite(dt) && dt > 0)) return invalid_argument("dt", "time step must be a finite number > 0 s");
  const double tc = min_step_time_scale();
  if (tc > 0 && dt > cfg_.max_dt_fraction * tc) {
    std::ostringstream msg;
    msg << "time step " << dt << " s exceeds " << cfg_.max_dt_fraction << " of the lightest pair's pi*sqrt(m*/k), " << tc << " s";
    return invalid_argument("dt", msg.str());
  }
  cfg_.dt = dt;
  return Status::Ok();
}

// ---------------------------------------------------------------- diagnostics

double System::kinetic_energy() const {
  // Fixed-order serial sum: the same value whatever the thread count.
  double e = 0;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    if (p_.inv_mass[i] == 0) continue;
    e += 0.5 * p_.mass[i] * p_.v[i].squaredNorm() + 0.5 / p_.inv_inertia[i] * p_.w[i].squaredNorm();
  }
  return e;
}

double System::gravitational_energy() const {
  double e = 0;
  for (std::size_t i = 0; i < p_.size(); ++i)
    if (p_.inv_mass[i] != 0) e -= p_.mass[i] * cfg_.gravity.dot(p_.x[i]);
  return e;
}

double System::elastic_energy() const {
  double e = 0;
  const double kn = cfg_.pp.normal.stiffness, kt = kn * cfg_.pp.tangential.stiffness_ratio;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    for (std::uint32_t k = pairs_.offsets[i]; k < pairs_.offsets[i + 1]; ++k) {
      const std::uint32_t j = pairs_.partner[k];
      const double ov = p_.radius[i] + p_.radius[j] - (p_.x[i] - p_.x[j]).norm();
      if (ov > 0) e += 0.5 * kn * ov * ov + 0.5 * kt * pairs_.shear[k].squaredNorm();
    }
  }
  const double kw = cfg_.pw.normal.stiffness, ktw = kw * cfg_.pw.tangential.stiffness_ratio;
  for (std::size_t w = 0; w < walls_.size(); ++w) {
    const Wall& wall = walls_[w];
    const Mat3 rot_t = Eigen::AngleAxisd(wall_angle_[w], wall.motion.axis_dir).toRotationMatrix().transpose();
    const Vec3 c = wall.motion.axis_point;
    for (std::uint32_t i : wall_lists_[w].particle) {
      if (p_.inv_mass[i] == 0) continue;
      const Vec3 q = c + rot_t * (p_.x[i] - c);
      geom::SurfacePoint pts[geom::kMaxSurfacePoints];
      const int cnt = std::visit([&](const auto& s) { return s.query(q, p_.radius[i], pts); }, wall.shape);
      for (int s = 0; s < cnt; ++s) {
        const double ov = p_.radius[i] - pts[s].distance;
        if (ov > 0) e += 0.5 * kw * ov * ov;
      }
      for (int s = 0; s < kWallSlots; ++s) {
        const WallContactSlot& sl = wall_slots_[i * kWallSlots + s];
        if (sl.last_step == stats_.steps && (sl.key >> 24) == std::int64_t(w)) e += 0.5 * ktw * sl.shear.squaredNorm();
      }
    }
  }
  return e;
}

void System::update_speed_bound() {
  double v2 = 0;
  for (std::size_t i = 0; i < p_.size(); ++i)
    if (p_.inv_mass[i] != 0) v2 = std::max(v2, p_.v[i].squaredNorm());
  speed_bound_ = std::sqrt(v2);
  approach_margin_ = speed_bound_ * cfg_.dt;
}

double System::max_speed() const {
  double v2 = 0;
  for (std::size_t i = 0; i < p_.size(); ++i) v2 = std::max(v2, p_.v[i].squaredNorm());
  return std::sqrt(v2);
}

double System::min_step_time_scale() const {
  if (min_mass_ <= 0) return 0;
  return contact::step_time_scale(cfg_.pp.normal.stiffness, 0.5 * min_mass_);
}

}  // namespace dem
