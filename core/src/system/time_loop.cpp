// System: the time loop. Velocity Verlet (kick, drift, kick) with the outlets, plane
// counters, insertion and list checks between the drift and the force phase, and the
// blow-up guard in the closing kick.
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace dem {

using contact::RollingModel;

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

}  // namespace dem
