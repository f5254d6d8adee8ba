// System: the force phase. Its thread schedule (one parallel region, one barrier, the
// threading contract of dem/system.hpp), the walls' contacts with each thread's run of
// particles (wall_candidates), and the choice of the compiled model (compute_forces).
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <new>
#include <variant>

#include "dem/contact/law.hpp"

namespace dem {

using contact::RollingModel;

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
        const std::int64_t last_step = slot->last_step;
        *slot = WallContactSlot{};
        slot->key = key;
        slot->last_step = last_step;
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
          pw, g, dt, slot->history());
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
// 20 000-particle bed, 6-12 us with it). The order of each particle's sums is the
// threading contract's (dem/system.hpp), and each particle stays with one thread (and
// cache) through the whole step. The split moves after every step so that the threads
// reach the barrier together (dem/thread_split.hpp): the costly particles (in contact with the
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
  // The batch kernel computes the common model only (normal, tangential, adhesion). When a batch must grow (batches
  // never shrink, so no step allocates once the lists have settled), each thread sizes its
  // own, so that its pages are first touched by the core that uses them.
  constexpr bool kBatchable = kRoll == RollingModel::kNone && !kBridge && kUniform;
  const bool batched = kBatchable && cfg_.vector_pair_kernel && contact::pair_batch_available() &&
                       contact::batch_law_covers(cfg_.pp);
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
