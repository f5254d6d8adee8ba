#pragma once
// The DEM system: particles, walls, insertion and outlets, and the time loop.
//
// One step (velocity Verlet, "kick–drift–kick"):
//   1. v += ½dt F/m, ω += ½dt τ/I;  x += dt v;  walls turn by ω_w dt
//   2. outlets weigh and remove particles, plane counters record crossings, insertion
//   3. the pair and wall lists are rebuilt when a particle has moved half the skin (or a
//      wall's surface has moved its margin) since they were built
//   4. forces: pairs (per pair, then gathered per particle), then walls, then gravity
//   5. v += ½dt F/m, ω += ½dt τ/I; a NaN or runaway speed stops the run with an error
//      naming the step and the particle
//
// Threading contract (the one place it is stated): in every pass of a step, each thread
// owns one contiguous run of particles (the split of dem/thread_split.hpp, moved between
// steps to balance the threads); it writes only its own particles' state, and the pair
// forces it owes a particle of another run go to that pair's slot, gathered by the owner
// after the force phase's one barrier. Every particle's force is summed in one fixed
// order (its pair row, its partners' shares, gravity, the walls in turn), so a result is
// the same bit for bit at any thread count and wherever the runs are split.
//
// The rooms (core/src/system/): setup.cpp (set-up, insertion and removal, diagnostics),
// lists.cpp (pair and wall neighbour lists), pair_forces.cpp (pair rows, scalar and
// AVX2), force_phase.cpp (the threads' schedule, wall contacts, the model's dispatch),
// time_loop.cpp (integration, outlets and counters, the blow-up guard).
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "dem/contact/pair_batch.hpp"
#include "dem/contact/law.hpp"
#include "dem/pair_list.hpp"
#include "dem/particles.hpp"
#include "dem/random.hpp"
#include "dem/thread_split.hpp"
#include "dem/walls.hpp"

namespace dem {

struct SystemConfig {
  Vec3 domain_lo = Vec3::Constant(-1);  // particles leaving this box are removed as lost
  Vec3 domain_hi = Vec3::Constant(1);
  Vec3 gravity = Vec3(0, 0, -9.81);
  double density = 1521;                // particle density, kg/m³ (the seed's Table 1)
  double dt = 1e-6;                     // time step, s
  double skin = 1e-4;                   // neighbour-list skin, m
  double wall_margin = 0;               // extra reach of wall candidate lists beyond the
                                        // skin, m (0: the largest particle radius)
  // Keep each wall's candidate list over pair rebuilds (renumbered, new particles tested)
  // while the travel bound allows, instead of querying every particle again. The set of
  // wall contacts is the same either way; false is for tests that check just that.
  bool carry_wall_lists = true;
  contact::InteractionParams pp;        // particle–particle
  contact::InteractionParams pw;        // particle–wall
  double max_speed = 100;               // m/s; faster means the run has blown up
  // The step must resolve a collision: dt ≤ max_dt_fraction · π√(m*/k) of the lightest
  // pair (contact::step_time_scale). 0.2 gives at least three steps per contact at e = 0.1
  // under the clamped law, five without damping.
  double max_dt_fraction = 0.2;
  int threads = 0;                      // OpenMP threads (0 = OpenMP's default)
  // Fewer threads for a small system: at most one per this many particles (0: no limit).
  // A step forks and joins three times, which a small system does not repay: core_bench
  // on two cores, 2026-12-18, one thread against two: 8.7e6 against 7.2e6 particle-steps/s
  // at N = 500, 9.1e6 against 1.2e7 at N = 1 000. On a machine with more runnable threads
  // than cores each join can wait a scheduler time slice, so a small system on several
  // threads runs many times slower there. Results are the same at any thread count.
  int min_particles_per_thread = 400;
  // Particle pairs through the AVX2 batch kernel where the CPU has AVX2 and the model is
  // the common one (equal particles, no rolling resistance, no liquid bridge). Results
  // are the same bit for bit either way; false is for the test that checks just that.
  bool vector_pair_kernel = true;
};

// Particle diameters: all equal, or lognormal (σ of ln d) clipped to [min, max].
struct SizeDistribution {
  enum class Kind { kMono, kLognormal };
  Kind kind = Kind::kMono;
  double diameter = 1e-3;   // mono: the diameter; lognormal: the median
  double sigma_ln = 0;      // lognormal spread
  double min_diameter = 0;  // lognormal clip (0: median·e^{−3σ})
  double max_diameter = 0;  // lognormal clip (0: median·e^{+3σ})

  double largest() const;
  double smallest() const;
  double sample(Random& rng) const;
  Status validate(const std::string& field) const;
};

// Inserts particles at random positions inside a region, without overlaps, at a rate.
struct InsertionSpec {
  std::string name;
  enum class Region { kBox, kCylinderZ };
  Region region = Region::kBox;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();  // box, or the cylinder's z range in lo/hi.z
  Vec3 center = Vec3::Zero();                 // cylinder axis (x, y)
  double radius = 0;                          // cylinder radius
  double rate = 0;                            // particles per second
  std::int64_t max_count = -1;                // total cap (−1: none)
  double start_time = 0, end_time = 1e300;
  double interval = 1e-3;                     // s between insertion batches
  Vec3 velocity = Vec3::Zero();
  SizeDistribution size;
  std::uint64_t seed = 1;
  // Random tries before a particle is skipped. A skipped particle is given up, not
  // carried over: a region kept full inserts fewer, never a burst once it clears (so the
  // rate is an upper bound at every moment; LIGGGHTS's insert/rate/region does the same).
  int attempts_per_particle = 30;
};

// A box whose particles are removed and weighed (an open outlet onto a load cell).
struct DeletionSpec {
  std::string name;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();
};

// Net mass through a plane in the direction of its normal.
struct PlaneCounterSpec {
  std::string name;
  Vec3 point = Vec3::Zero();
  Vec3 normal = Vec3::UnitX();
};

// Cumulative mass and count at a time; one sample per step in which something changed.
struct MassSample {
  double time = 0;
  double mass = 0;
  std::int64_t count = 0;
};

struct SystemStats {
  std::int64_t steps = 0;
  std::int64_t rebuilds = 0;
  std::int64_t wall_list_rebuilds = 0;
  std::int64_t lost_particles = 0;          // left the domain box
  std::int64_t insertion_skipped = 0;       // no free spot found
  std::int64_t wall_history_overflows = 0;  // more simultaneous wall contacts than slots
  double particle_steps = 0;
};

// Where the wall-clock time of the steps went (seconds, summed over steps). The "busy"
// and "wait" entries are summed over the threads: wait is a thread's time between
// finishing its part and the slowest thread finishing (at the force phase's barrier,
// and at its end). For benchmarks: not part of the state (not in checkpoints), and no
// result depends on it.
struct StepTimes {
  double integrate = 0;     // both half kicks and the drift
  double bookkeeping = 0;   // outlets, counters, insertion, list checks and rebuilds
  double force = 0;         // the force phase
  double rows_busy = 0;     // pair rows
  double barrier_wait = 0;  // after the pair rows
  double walls_busy = 0;    // walls, and the band's partner shares after the barrier
  double end_wait = 0;      // after the walls
};

class System {
 public:
  static Result<std::unique_ptr<System>> create(const SystemConfig& config);

  // Set-up. Walls, inserters, outlets and counters are numbered in the order added.
  Result<int> add_wall(Wall wall);
  Result<int> add_inserter(const InsertionSpec& spec);
  Result<int> add_deletion_region(const DeletionSpec& spec);
  Result<int> add_plane_counter(const PlaneCounterSpec& spec);
  // Adds one particle (refused when it overlaps nothing checks: the caller places it).
  // Refused when the time step is too large for its mass, naming the field "dt".
  Status add_particle(const Vec3& x, const Vec3& v, double radius);

  Status step();
  // Recomputes forces and torques for the current state without advancing time (contact
  // history advances by one step's tangential motion, as in a step).
  void evaluate_forces() {
    if (!lists_valid_) rebuild_lists();
    compute_forces();
  }
  // Changes the time step (checked against the shortest contact time, as at set-up).
  Status set_time_step(double dt);
  // Runs `steps` steps; stops early (OK) when `keep_going` returns false. Without a
  // `keep_going`, each step's closing half kick is made in the same pass over the
  // particles as the next step's opening one (the same operations in the same order, so
  // the same results bit for bit as `steps` calls of step(), one pass over the particles
  // less per step); the state is whole again when run() returns.
  Status run(std::int64_t steps, const std::function<bool()>& keep_going = {});

  // State.
  const Particles& particles() const { return p_; }
  // For tests and set-up: direct access; call invalidate_lists() after moving particles.
  Particles& mutable_particles() { return p_; }
  void invalidate_lists() { lists_valid_ = false; forces_valid_ = false; wall_lists_stale_ = true; }
  // Takes away (unweighed, not through an outlet) every live particle whose centre lies
  // in the box; returns their count and mass. For a job that stops a feed, e.g. empties
  // a funnel when the pour ends.
  std::pair<std::size_t, double> remove_in_box(const Vec3& lo, const Vec3& hi);
  double time() const { return time_; }
  std::int64_t step_count() const { return stats_.steps; }
  const SystemConfig& config() const { return cfg_; }
  const SystemStats& stats() const { return stats_; }
  const StepTimes& step_times() const { return times_; }
  // Threads a step uses now: the configured count, but no more than one per
  // min_particles_per_thread particles (at least one). Results do not depend on it.
  int team_size() const;
  std::size_t live_particles() const;
  std::size_t contact_count() const;  // pair contacts with force last step

  const std::vector<Wall>& walls() const { return walls_; }
  const WallLoad& wall_load(int wall) const {
    sum_wall_loads();
    return wall_loads_[std::size_t(wall)];
  }
  double wall_angle(int wall) const { return wall_angle_[std::size_t(wall)]; }
  // Changes a wall's rotation rate from now on (its angle so far is kept).
  void set_wall_angular_velocity(int wall, double omega) { walls_[std::size_t(wall)].motion.angular_velocity = omega; }
  const std::vector<MassSample>& deletion_log(int id) const { return deletion_logs_[std::size_t(id)]; }
  const std::vector<MassSample>& plane_log(int id) const { return plane_logs_[std::size_t(id)]; }
  std::int64_t inserted(int inserter) const { return inserters_[std::size_t(inserter)].inserted; }
  std::int64_t insertion_skipped(int inserter) const { return inserters_[std::size_t(inserter)].skipped; }

  // Energies (J): translational + rotational kinetic; gravitational (−Σ m g·x); elastic
  // energy stored in normal and tangential springs of current contacts.
  double kinetic_energy() const;
  double gravitational_energy() const;
  double elastic_energy() const;
  double max_speed() const;

  // Contact time of the lightest particle pair and the fraction dt/t_c in use.
  double min_step_time_scale() const;  // contact::step_time_scale() of the lightest pair

  // Checkpoint: the complete dynamic state (particles, contact history, lists, walls'
  // angles, insertion RNGs, counters). The set-up (config, walls, inserters) is not
  // stored: rebuild it as for the original run, then load. Written atomically.
  Status save_checkpoint(const std::string& path) const;
  Status load_checkpoint(const std::string& path);

 private:
  struct Inserter {
    InsertionSpec spec;
    Random rng;
    std::int64_t inserted = 0;
    std::int64_t skipped = 0;  // found no free spot; given up, not retried later
    double next_time = 0;
  };
  struct WallContactSlot {
    std::int64_t key = -1;        // (wall << 24) | element
    std::int64_t last_step = -2;  // step in which it last carried a contact
    // The contact's history, one member per slot (DEM_CONTACT_HISTORY, contact/law.hpp).
#define DEM_HISTORY_MEMBER(T, name, life) T name = contact::empty_history<T>();
    DEM_CONTACT_HISTORY(DEM_HISTORY_MEMBER)
#undef DEM_HISTORY_MEMBER
    contact::ContactHistoryRef history() {
#define DEM_HISTORY_REF(T, name, life) name,
      return {DEM_CONTACT_HISTORY(DEM_HISTORY_REF)};
#undef DEM_HISTORY_REF
    }
  };
  static constexpr int kWallSlots = 6;

  explicit System(const SystemConfig& c) : cfg_(c) {}
  void rebuild_lists();
  // `drift`: particle travel since the last pair rebuild already counted against the margin.
  void rebuild_wall_list(std::size_t w, double drift);
  void carry_wall_list(std::size_t w, const std::vector<std::uint32_t>& order, std::size_t n_old_build,
                       std::size_t n_before);
  bool wall_list_expired(std::size_t w) const;
  void compute_forces();
  // One step. `kick_pending`: the previous step left its closing half kick to this step's
  // first pass; `close`: this step makes its own closing half kick (else it leaves it
  // to the next).
  Status advance(bool kick_pending, bool close);
  // The closing half kick and the blow-up guard, as a pass of their own.
  Status closing_kick();
  // The error naming the step, time and particle i that ran away.
  Error blow_up(std::size_t i) const;
  template <contact::RollingModel kRoll, bool kBridge, bool kUniform> void force_phase();
  // Rows [row_begin, row_end) of a thread whose run of particles is [own_begin, own_end).
  template <contact::RollingModel kRoll, bool kBridge, bool kUniform>
  void pair_rows(std::size_t row_begin, std::size_t row_end, std::size_t own_begin, std::size_t own_end);
  void pair_rows_batched(std::size_t row_begin, std::size_t row_end, std::size_t own_begin, std::size_t own_end,
                         contact::PairBatch& batch);
  // Row i's own sums f_i, t_i are done. A particle whose partners' shares all came
  // straight in (`complete`) gets its total: (those shares + own sum) + gravity; the
  // others keep their own sum until complete_shared_forces() adds the slots to it.
  void finish_row(std::size_t i, const Vec3& f_i, const Vec3& t_i, bool complete, Vec3* f, Vec3* t,
                  const Vec3& gravity) const {
    if (complete) {
      f[i] = (f[i] + f_i) + p_.mass[i] * gravity;
      t[i] = t[i] + t_i;
    } else {
      f[i] = f_i;
      t[i] = t_i;
    }
  }
  void complete_shared_forces(std::size_t begin, std::size_t end, int team);
  // A wall's candidates lie scattered through the particle arrays (a floor's come one
  // column of cells at a time when the cells run along x first), so each would wait for
  // its own cache lines: wall_candidates() asks for those of the candidate this many
  // places ahead while it computes the current one.
  static constexpr std::size_t kWallPrefetchAhead = 6;
  void prefetch_wall_candidate(std::size_t i) const {
    __builtin_prefetch(&wall_slots_[i * kWallSlots]);
    __builtin_prefetch(&p_.x[i]);
    __builtin_prefetch(&p_.v[i]);
    __builtin_prefetch(&p_.w[i]);
    __builtin_prefetch(&p_.f[i]);
    __builtin_prefetch(&p_.t[i]);
  }
  template <class Shape, contact::RollingModel kRoll, bool kBridge>
  std::int64_t wall_candidates(std::size_t w, const Shape& shape, std::size_t k_begin, std::size_t k_end,
                               std::size_t run_begin, bool complete_ones);
  void insert_particles();
  void remove_particle(std::size_t i);
  double wall_surface_travel_bound(std::size_t w) const;
  // How far beyond touching a contact may start to act this step (contact::touching():
  // a gap closed within half a step): the largest speed of the particles, and of a
  // turning wall's surface along its normal, times dt/2.
  double wall_approach_margin(std::size_t w) const {
    const double surface_speed = std::abs(walls_[w].motion.angular_velocity) * wall_bound_radius_[w];
    return 0.5 * cfg_.dt * (speed_bound_ + surface_speed);
  }
  void update_speed_bound();  // speed_bound_ and approach_margin_ from the velocities

  SystemConfig cfg_;
  int threads_ = 1;
  Particles p_;
  PairList pairs_;
  CellGrid grid_;
  double max_radius_ = 0;
  bool uniform_ = false;  // all live particles have the same radius and mass
  double uniform_radius_ = 0;
  double uniform_mass_ = 0;
  double min_mass_ = 0;
  std::vector<Vec3> x_at_build_;
  std::size_t n_at_build_ = 0;
  bool lists_valid_ = false;
  bool forces_valid_ = false;
  // The largest particle speed at the last force phase (set by the drift pass), and the
  // pair range beyond touching it gives: two such speeds for dt/2.
  double speed_bound_ = 0;
  double approach_margin_ = 0;
  bool pending_insertions_ = false;

  std::vector<Wall> walls_;
  std::vector<double> wall_angle_;
  std::vector<double> wall_angle_at_build_;
  std::vector<double> wall_bound_radius_;  // max distance of the shape from its motion axis
  // A wall's candidate list holds every particle within radius + reach + margin of its
  // surface when it was built; it stays complete while no particle can have closed that
  // margin: (bound on particle travel since) + (travel of the surface) < margin.
  std::vector<double> wall_list_margin_;   // margin the list was built with (0: never built)
  std::vector<double> wall_list_drift_;    // bound on particle travel since, at the last pair rebuild
  bool wall_lists_stale_ = true;           // particles were moved or resized by hand: rebuild all
  // A wall's candidates (ascending particle index), each with its clearance (distance to
  // the surface less the contact range) measured at `x_build`.
  struct WallList {
    std::vector<std::uint32_t> particle;
    std::vector<double> clearance;
    std::vector<Vec3> x_build;
    std::size_t size() const { return particle.size(); }
    void clear() { particle.clear(); clearance.clear(); x_build.clear(); }
    void push_back(std::uint32_t i, double c, const Vec3& x) {
      particle.push_back(i);
      clearance.push_back(c);
      x_build.push_back(x);
    }
  };
  std::vector<WallList> wall_lists_;
  std::vector<double> clearance_scratch_;         // per particle, for rebuild_wall_list
  std::vector<std::int32_t> carry_slot_scratch_;  // per old particle, for carry_wall_list
  WallList carry_list_scratch_;                  // the list being carried over
  // The last force phase's load on each wall, summed from wall_load_parts_ on demand.
  mutable std::vector<WallLoad> wall_loads_;
  mutable bool wall_loads_stale_ = false;
  void sum_wall_loads() const;
  // Each thread's run of particles: its pair rows, its particles' walls, their integration.
  ThreadSplit pair_split_;
  // The first run has no band to finish after the barrier, so it would wait there while
  // the others finish theirs: it keeps the walls of its last particles (this fraction of
  // its run, moved each step towards an equal share) for after the barrier instead.
  double deferred_walls_fraction_ = 0;
  std::vector<double> after_barrier_busy_;  // per thread, this step
  std::vector<contact::PairBatch> pair_batches_;  // per thread, for pair_rows_batched
  std::vector<double> thread_done_;               // per thread: when its force phase ended
  std::vector<WallContactSlot> wall_slots_;  // kWallSlots per particle
  std::vector<WallContactSlot> wall_slots_scratch_;  // rebuild_lists() reorders into it
  Particles permute_spare_;  // rebuild_lists() reorders the particles into its arrays
  std::vector<std::vector<WallLoad>> wall_load_parts_;  // per candidate, summed in order

  std::vector<Inserter> inserters_;
  std::vector<DeletionSpec> deletions_;
  std::vector<std::vector<MassSample>> deletion_logs_;
  std::vector<PlaneCounterSpec> planes_;
  std::vector<std::vector<MassSample>> plane_logs_;
  std::vector<std::uint8_t> flags_;  // per particle, scratch for removal

  double time_ = 0;
  SystemStats stats_;
  StepTimes times_;
  std::int64_t parked_ = 0;  // removed particles awaiting compaction
  std::int64_t next_id_ = 0;
};

}  // namespace dem
