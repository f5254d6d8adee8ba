// Engine-level tests: neighbour search against brute force, energy conservation,
// determinism, checkpoint/restart, validation, blow-up detection, insertion and outlets,
// moving walls.
#include <algorithm>
#include <filesystem>
#include <map>
#include <set>

#include "dem/io.hpp"
#include "test_support.hpp"

using namespace dem;

namespace {

// Random polydisperse spheres in a box (positions may overlap: only the search is tested).
Particles random_particles(std::size_t n, std::uint64_t seed, double box, double rmin, double rmax) {
  Random rng(seed);
  Particles p;
  for (std::size_t i = 0; i < n; ++i)
    p.push_back(Vec3(rng.uniform(0, box), rng.uniform(0, box), rng.uniform(0, box)), Vec3::Zero(),
                rng.uniform(rmin, rmax), 1521, std::int64_t(i));
  return p;
}

std::set<std::pair<std::int64_t, std::int64_t>> brute_force_pairs(const Particles& p, double extra) {
  std::set<std::pair<std::int64_t, std::int64_t>> out;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const double cut = p.radius[i] + p.radius[j] + extra;
      if ((p.x[i] - p.x[j]).squaredNorm() < cut * cut)
        out.insert({std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j])});
    }
  return out;
}

std::set<std::pair<std::int64_t, std::int64_t>> list_pairs(const Particles& p, const PairList& L) {
  std::set<std::pair<std::int64_t, std::int64_t>> out;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::uint32_t k = L.offsets[i]; k < L.offsets[i + 1]; ++k) {
      const std::int64_t a = p.id[i], b = p.id[L.partner[k]];
      out.insert({std::min(a, b), std::max(a, b)});
    }
  return out;
}

}  // namespace

// Cell-grid Verlet list = all O(N²) pairs within R_i + R_j + reach + skin (Cabana's
// neighbour unit test does the same comparison), for a wide size distribution, with the
// cells numbered in each of the six axis orders (on a grid of unequal cell counts).
TEST(NeighbourSearch, EqualsBruteForceOnRandomPolydisperseConfigurations) {
  const Vec3 extents[] = {{1, 2, 3}, {1, 3, 2}, {2, 1, 3}, {2, 3, 1}, {3, 1, 2}, {3, 2, 1}};
  for (std::uint64_t seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    Particles p = random_particles(1500, seed, 0.02, 0.2e-3, 1.0e-3);
    const double skin = 1e-4, reach = 5e-5;
    CellGrid grid = CellGrid::make(Vec3::Zero(), Vec3(0.02, 0.03, 0.025), 2 * 1.0e-3 + skin + reach, 1 << 20);
    const Vec3& extent = extents[seed - 1];
    grid.order_axes_by(extent);
    int longest = 0;
    extent.maxCoeff(&longest);
    ASSERT_EQ(grid.axes[0], longest) << "the longest extent varies slowest";
    p.apply_permutation(PairList::cell_order(p, grid));
    PairList L;
    L.build(p, grid, reach, skin, std::vector<std::int32_t>(p.size(), kNewParticle), 2);
    const auto expected = brute_force_pairs(p, reach + skin);
    EXPECT_EQ(list_pairs(p, L), expected) << "seed " << seed;
    EXPECT_EQ(L.pair_count(), expected.size()) << "no pair listed twice";
    // The gather slots are a permutation of the entries, and each entry's slot lies in
    // its partner's range of the transposed list.
    std::vector<int> seen(L.pair_count(), 0);
    for (std::size_t i = 0; i + 1 < L.offsets.size(); ++i)
      for (std::uint32_t k = L.offsets[i]; k < L.offsets[i + 1]; ++k) {
        const std::uint32_t slot = L.gather_slot[k], j = L.partner[k];
        ++seen[slot];
        EXPECT_GE(slot, L.rev_offsets[j]);
        EXPECT_LT(slot, L.rev_offsets[j + 1]);
      }
    EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int c) { return c == 1; }));
  }
}

namespace {

// 2 500 random polydisperse spheres in a 10 mm box, stored in cell order, and their
// first pair list (no history carried: every particle new to it).
struct ListedBed {
  Particles p;
  CellGrid grid;
  PairList list;
};
ListedBed listed_bed(std::uint64_t seed) {
  ListedBed bed;
  bed.p = random_particles(2500, seed, 0.01, 0.3e-3, 0.6e-3);
  bed.grid = CellGrid::make(Vec3::Zero(), Vec3::Constant(0.01), 1.3e-3, 1 << 20);
  bed.p.apply_permutation(PairList::cell_order(bed.p, bed.grid));
  bed.list.build(bed.p, bed.grid, 0, 1e-4, std::vector<std::int32_t>(bed.p.size(), kNewParticle), 1);
  return bed;
}

}  // namespace

// History follows its pair through a reordering, negated when the pair is stored from the
// other particle's side (it is then seen with the opposite normal).
TEST(NeighbourSearch, ContactHistoryFollowsPairsThroughReordering) {
  ListedBed bed = listed_bed(7);
  Particles& p = bed.p;
  PairList& L = bed.list;
  const CellGrid& grid = bed.grid;
  auto code = [](std::int64_t a, std::int64_t b) { return Vec3(double(a), double(b), 1.0); };
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::uint32_t k = L.offsets[i]; k < L.offsets[i + 1]; ++k) L.shear[k] = code(p.id[i], p.id[L.partner[k]]);
  // Reverse the storage order: every pair flips side.
  std::vector<std::uint32_t> perm(p.size());
  for (std::size_t a = 0; a < p.size(); ++a) perm[a] = std::uint32_t(p.size() - 1 - a);
  p.apply_permutation(perm);
  std::vector<std::int32_t> new_to_old(perm.begin(), perm.end());
  L.build(p, grid, 0, 1e-4, new_to_old, 1);
  std::size_t checked = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::uint32_t k = L.offsets[i]; k < L.offsets[i + 1]; ++k) {
      const std::int64_t a = p.id[i], b = p.id[L.partner[k]];
      // Stored first from the side of the smaller old index, i.e. from (b, a) now.
      EXPECT_EQ(L.shear[k], Vec3(-code(b, a))) << a << "-" << b;
      ++checked;
    }
  EXPECT_GT(checked, 100u);
}

// Each build is made in the arrays the build before last left behind (dem/storage.hpp),
// which still hold that list's values: history must still follow every pair, build after
// build, and a pair with a particle new to the build must start from zero, whatever the
// stale arrays held.
TEST(NeighbourSearch, ContactHistoryFollowsPairsThroughRepeatedBuilds) {
  ListedBed bed = listed_bed(11);
  Particles& p = bed.p;
  PairList& L = bed.list;
  const CellGrid& grid = bed.grid;
  // Every pair's history as seen from its lower id's side.
  using Key = std::pair<std::int64_t, std::int64_t>;
  std::map<Key, Vec3> history;
  auto record = [&] {
    history.clear();
    for (std::size_t i = 0; i < p.size(); ++i)
      for (std::uint32_t k = L.offsets[i]; k < L.offsets[i + 1]; ++k) {
        const std::int64_t a = p.id[i], b = p.id[L.partner[k]];
        history[{std::min(a, b), std::max(a, b)}] = a < b ? L.shear[k] : Vec3(-L.shear[k]);
      }
  };
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::uint32_t k = L.offsets[i]; k < L.offsets[i + 1]; ++k)
      L.shear[k] = Vec3(double(p.id[i]), double(p.id[L.partner[k]]), 1.0);
  record();
  const std::size_t pairs = history.size();
  Particles spare;
  for (int build = 1; build <= 4; ++build) {
    // Each cell's particles in reverse (the storage stays in cell order, as build()
    // requires): every pair within a cell flips side at each build, the others keep theirs.
    std::vector<std::uint32_t> perm(p.size());
    for (std::size_t a = 0; a < p.size();) {
      std::size_t e = a;
      while (e < p.size() && grid.cell_of(p.x[e]) == grid.cell_of(p.x[a])) ++e;
      for (std::size_t q = a; q < e; ++q) perm[q] = std::uint32_t(e - 1 - (q - a));
      a = e;
    }
    p.apply_permutation(perm, spare);
    // A particle in ten is taken as new to this build: its pairs have no history.
    auto is_new = [&](std::int64_t id) { return id % 10 == build; };
    std::vector<std::int32_t> new_to_old(perm.begin(), perm.end());
    for (std::size_t a = 0; a < p.size(); ++a)
      if (is_new(p.id[a])) new_to_old[a] = kNewParticle;
    L.build(p, grid, 0, 1e-4, new_to_old, 1);
    std::size_t checked = 0, fresh = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
      for (std::uint32_t k = L.offsets[i]; k < L.offsets[i + 1]; ++k) {
        const std::int64_t a = p.id[i], b = p.id[L.partner[k]];
        const auto it = history.find({std::min(a, b), std::max(a, b)});
        ASSERT_NE(it, history.end()) << "build " << build << ": pair " << a << "-" << b << " not in the first list";
        const Vec3 expected = is_new(a) || is_new(b) ? Vec3::Zero() : Vec3(a < b ? it->second : Vec3(-it->second));
        EXPECT_EQ(L.shear[k], expected) << "build " << build << ": " << a << "-" << b;
        EXPECT_EQ(L.active[k], 0);
        ++checked;
        fresh += expected == Vec3::Zero();
      }
    EXPECT_EQ(checked, pairs) << "build " << build;
    EXPECT_GT(fresh, pairs / 10) << "build " << build;
    record();
  }
}

namespace {

// A box of elastic, frictionless spheres (a granular gas), used for energy and
// determinism checks.
std::unique_ptr<System> gas(int threads, double restitution, double friction, std::size_t n = 200,
                            double dt_fraction = 0.01) {
  const double r = 0.5e-3;
  const double m = test::sphere_mass(r);
  const double tc = kPi / std::sqrt(7000 / (0.5 * m));
  SystemConfig c = test::base_config(dt_fraction * tc);
  c.gravity = Vec3(0, 0, -9.81);
  c.threads = threads;
  c.min_particles_per_thread = 0;  // the thread count asked for is the one used
  for (auto* ip : {&c.pp, &c.pw}) {
    ip->normal.restitution = restitution;
    ip->tangential.friction = friction;
  }
  auto sys = test::make(c);
  const double L = 0.01;
  test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ());
  test::add_plane(*sys, Vec3::Zero(), Vec3::UnitX());
  test::add_plane(*sys, Vec3(L, 0, 0), -Vec3::UnitX());
  test::add_plane(*sys, Vec3::Zero(), Vec3::UnitY());
  test::add_plane(*sys, Vec3(0, L, 0), -Vec3::UnitY());
  test::add_plane(*sys, Vec3(0, 0, L), -Vec3::UnitZ());
  Random rng(42);
  std::size_t placed = 0;
  for (int attempt = 0; attempt < 100000 && placed < n; ++attempt) {
    const Vec3 x(rng.uniform(r, L - r), rng.uniform(r, L - r), rng.uniform(r, L - r));
    bool free = true;
    for (std::size_t i = 0; i < sys->particles().size() && free; ++i)
      free = (sys->particles().x[i] - x).norm() > 2 * r;
    if (!free) continue;
    EXPECT_TRUE(sys->add_particle(x, Vec3(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)), r).ok());
    ++placed;
  }
  return sys;
}

double total_energy(const System& s) { return s.kinetic_energy() + s.gravitational_energy() + s.elastic_energy(); }

}  // namespace

// Without damping and friction the dynamics is Hamiltonian and velocity Verlet is
// symplectic: the energy error stays bounded, O(dt²) (Hairer, Lubich & Wanner,
// Geometric Numerical Integration, ch. IX). Here dt = t_c/100 keeps it below 1e-4.
TEST(Integrator, ConservesEnergyWithoutDampingAndFriction) {
  auto sys = gas(1, 1.0, 0.0);
  sys->evaluate_forces();
  const double e0 = total_energy(*sys);
  double worst = 0;
  for (int chunk = 0; chunk < 100; ++chunk) {
    ASSERT_TRUE(sys->run(1000).ok());
    worst = std::max(worst, std::abs(total_energy(*sys) - e0) / e0);
  }
  EXPECT_EQ(sys->step_count(), 100000);
  EXPECT_LT(worst, 1e-4);
}

TEST(Determinism, SameInputGivesTheSameTrajectoryAtOneAndAtTwoThreads) {
  auto a = gas(1, 0.5, 0.4, 300, 0.05);
  auto b = gas(2, 0.5, 0.4, 300, 0.05);
  auto c = gas(2, 0.5, 0.4, 300, 0.05);
  ASSERT_TRUE(a->run(20000).ok());
  ASSERT_TRUE(b->run(20000).ok());
  ASSERT_TRUE(c->run(20000).ok());
  ASSERT_EQ(a->particles().size(), b->particles().size());
  EXPECT_EQ(b->particles().x, c->particles().x) << "two runs at the same thread count";
  EXPECT_EQ(a->particles().x, b->particles().x) << "one thread against two";
  EXPECT_EQ(a->particles().w, b->particles().w);
}

// run() makes each step's closing half kick in the next step's first pass (one pass
// over the particles less per step); the operations and their order are unchanged, so
// the trajectory must equal that of single steps bit for bit, at one thread and two.
TEST(Integrator, RunFusesTheKicksWithoutChangingTheTrajectory) {
  for (int threads : {1, 2}) {
    auto fused = gas(threads, 0.5, 0.4, 300, 0.05);
    auto single = gas(threads, 0.5, 0.4, 300, 0.05);
    auto watched = gas(threads, 0.5, 0.4, 300, 0.05);
    ASSERT_TRUE(fused->run(3000).ok());
    for (int s = 0; s < 3000; ++s) ASSERT_TRUE(single->step().ok());
    int calls = 0;
    ASSERT_TRUE(watched->run(3000, [&] { return ++calls > 0; }).ok());  // a callback: steps one by one
    EXPECT_EQ(calls, 3000);
    for (const System* other : {single.get(), watched.get()}) {
      EXPECT_EQ(fused->step_count(), other->step_count()) << threads;
      EXPECT_EQ(fused->particles().x, other->particles().x) << threads;
      EXPECT_EQ(fused->particles().v, other->particles().v) << threads;
      EXPECT_EQ(fused->particles().w, other->particles().w) << threads;
      EXPECT_EQ(fused->particles().f, other->particles().f) << threads;
    }
  }
}

// The step's time accounting (core_bench prints it): each thread's share of the force
// phase is its busy and waiting time from its start to the phase's end, so the shares
// summed over the threads cannot exceed threads x the phase's wall time, and on one
// thread (no fork to wait for) they are nearly all of it. (Its "waits" are then the cost
// of the barrier and the region's end, about a microsecond each.)
TEST(StepTimes, ThreadSharesAddUpToTheForcePhase) {
  for (int threads : {1, 2}) {
    auto sys = gas(threads, 0.5, 0.4, 300, 0.05);
    ASSERT_TRUE(sys->run(2000).ok());
    const StepTimes& t = sys->step_times();
    const double shares = t.rows_busy + t.barrier_wait + t.walls_busy + t.end_wait;
    EXPECT_GT(t.force, 0) << threads;
    EXPECT_GT(t.rows_busy, 0) << threads;
    EXPECT_GT(t.walls_busy, 0) << threads;
    EXPECT_GT(t.integrate, 0) << threads;
    EXPECT_LE(shares, threads * t.force * (1 + 1e-9)) << threads;
    if (threads == 1) {
      EXPECT_GT(shares, 0.9 * t.force);
    }
  }
}

// A small system runs on fewer threads than asked for (see SystemConfig::
// min_particles_per_thread); the count follows the particles as they are added.
TEST(TeamSize, OneThreadPerMinimumNumberOfParticles) {
  SystemConfig c = test::base_config(1e-6);
  c.threads = 4;
  c.min_particles_per_thread = 100;
  auto sys = test::make(c);
  EXPECT_EQ(sys->team_size(), 1) << "no particles";
  auto add = [&](int count) {
    for (int k = 0; k < count; ++k) {
      const std::size_t i = sys->particles().size();
      const Vec3 x(0.1 + 0.002 * double(i % 100), 0.1 + 0.002 * double(i / 100), 0.5);
      ASSERT_TRUE(sys->add_particle(x, Vec3::Zero(), 0.5e-3).ok());
    }
  };
  add(199);
  EXPECT_EQ(sys->team_size(), 1) << "199 particles, 100 per thread";
  add(1);
  EXPECT_EQ(sys->team_size(), 2) << "200 particles";
  add(300);
  EXPECT_EQ(sys->team_size(), 4) << "500 particles: capped at the configured 4";
  SystemConfig unlimited = c;
  unlimited.min_particles_per_thread = 0;
  EXPECT_EQ(test::make(unlimited)->team_size(), 4) << "0: no minimum";
  SystemConfig bad = c;
  bad.min_particles_per_thread = -1;
  auto refused = System::create(bad);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().field, "min_particles_per_thread");
}

namespace {
// A small, busy set-up: insertion into a box over a turning screw-like paddle (a rotating
// tilted plane is enough to stir) with an outlet, so that the checkpoint has history,
// insertion state, outlet logs and wall angles to carry.
std::unique_ptr<System> busy_system() {
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.domain_lo = Vec3(-0.02, -0.02, -0.03);
  c.domain_hi = Vec3(0.02, 0.02, 0.03);
  c.pp.adhesion_force = 1e-6;
  c.pp.rolling.model = contact::RollingModel::kEpsd;
  c.pp.rolling.friction = 0.1;
  auto sys = test::make(c);
  auto barrel = geom::CylinderInside::make(Vec3::Zero(), Vec3::UnitZ(), 0.008, -0.01, 0.03);
  EXPECT_TRUE(barrel.ok());
  EXPECT_TRUE(sys->add_wall(Wall{"barrel", *barrel, {}}).ok());
  auto floor = geom::Plane::make(Vec3(0, 0, 0), Vec3(0.2, 0, 1));
  EXPECT_TRUE(floor.ok());
  EXPECT_TRUE(sys->add_wall(Wall{"paddle", *floor, WallMotion{Vec3::Zero(), Vec3::UnitZ(), 30}}).ok());
  InsertionSpec ins;
  ins.name = "top";
  ins.region = InsertionSpec::Region::kCylinderZ;
  ins.radius = 0.007;
  ins.lo = Vec3(0, 0, 0.005);
  ins.hi = Vec3(0, 0, 0.02);
  ins.rate = 40000;
  ins.interval = 2e-3;
  ins.size.kind = SizeDistribution::Kind::kLognormal;
  ins.size.diameter = 1e-3;
  ins.size.sigma_ln = 0.15;
  ins.seed = 9;
  EXPECT_TRUE(sys->add_inserter(ins).ok());
  DeletionSpec out{"low", Vec3(-0.02, -0.02, -0.03), Vec3(0.02, 0.02, -0.002)};
  EXPECT_TRUE(sys->add_deletion_region(out).ok());
  return sys;
}
}  // namespace

TEST(Checkpoint, RestartReproducesTheTrajectoryOfAnUninterruptedRun) {
  const std::string path = (std::filesystem::temp_directory_path() / "dem_ckpt_test.bin").string();
  auto through = busy_system();
  ASSERT_TRUE(through->run(6000).ok());
  ASSERT_TRUE(through->save_checkpoint(path).ok());
  ASSERT_TRUE(through->run(6000).ok());

  auto resumed = busy_system();
  ASSERT_TRUE(resumed->load_checkpoint(path).ok());
  EXPECT_EQ(resumed->step_count(), 6000);
  ASSERT_TRUE(resumed->run(6000).ok());
  ASSERT_GT(through->live_particles(), 100u);
  EXPECT_EQ(through->particles().x, resumed->particles().x);
  EXPECT_EQ(through->particles().w, resumed->particles().w);
  EXPECT_EQ(through->time(), resumed->time());
  EXPECT_EQ(through->inserted(0), resumed->inserted(0));
  EXPECT_EQ(through->wall_angle(1), resumed->wall_angle(1));
  std::filesystem::remove(path);
}

TEST(Checkpoint, RefusesAFileFromADifferentSetUp) {
  const std::string path = (std::filesystem::temp_directory_path() / "dem_ckpt_other.bin").string();
  auto sys = busy_system();
  ASSERT_TRUE(sys->run(10).ok());
  ASSERT_TRUE(sys->save_checkpoint(path).ok());
  auto other = test::make(test::base_config(2e-6));
  const Status st = other->load_checkpoint(path);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.error().message.find("different set-up"), std::string::npos);
  const Status missing = other->load_checkpoint(path + ".nope");
  EXPECT_FALSE(missing.ok());
  std::filesystem::remove(path);
}

TEST(Validation, BadParametersAreRefusedNamingTheField) {
  auto field_of = [](SystemConfig c) {
    auto r = System::create(c);
    return r.ok() ? std::string("accepted") : r.error().field;
  };
  SystemConfig c = test::base_config();
  c.pp.normal.restitution = 0;
  EXPECT_EQ(field_of(c), "pp.restitution");
  c = test::base_config();
  c.pw.normal.restitution = 1.5;
  EXPECT_EQ(field_of(c), "pw.restitution");
  c = test::base_config();
  c.pp.tangential.friction = -0.1;
  EXPECT_EQ(field_of(c), "pp.friction");
  c = test::base_config();
  c.pp.normal.stiffness = std::nan("");
  EXPECT_EQ(field_of(c), "pp.stiffness");
  c = test::base_config();
  c.pp.adhesion_force = std::nan("");
  EXPECT_EQ(field_of(c), "pp.adhesion_force");
  c = test::base_config();
  c.dt = -1;
  EXPECT_EQ(field_of(c), "dt");

  auto sys = test::make(test::base_config(1e-6));
  Status neg = sys->add_particle(Vec3::Zero(), Vec3::Zero(), -1e-3);
  ASSERT_FALSE(neg.ok());
  EXPECT_EQ(neg.error().field, "radius");
  EXPECT_FALSE(sys->add_particle(Vec3(std::nan(""), 0, 0), Vec3::Zero(), 1e-3).ok());
}

// The step must resolve a collision: t_c = π/√(k/m*) ≈ 2.4e-5 s for 1 mm spheres with
// k = 7000 N/m (bench/README's reference problem), so dt = 1e-5 s (> 0.2 t_c) is refused.
TEST(Validation, TimeStepTooLargeForTheStiffnessIsRefused) {
  auto sys = test::make(test::base_config(1e-5));
  const Status st = sys->add_particle(Vec3::Zero(), Vec3::Zero(), 0.5e-3);
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().field, "dt");
  EXPECT_NE(st.error().message.find("half period"), std::string::npos) << st.error().message;
  auto ok = test::make(test::base_config(1e-6));
  EXPECT_TRUE(ok->add_particle(Vec3::Zero(), Vec3::Zero(), 0.5e-3).ok());
}

TEST(BlowUp, RunawaySpeedStopsTheRunNamingStepAndParticle) {
  SystemConfig c = test::base_config(1e-6);
  c.max_speed = 1.0;
  auto sys = test::make(c);
  // Two spheres placed almost on top of each other: the spring fires them apart far faster
  // than 1 m/s.
  ASSERT_TRUE(sys->add_particle(Vec3(0, 0, 0), Vec3::Zero(), 0.5e-3).ok());
  ASSERT_TRUE(sys->add_particle(Vec3(0.1e-3, 0, 0), Vec3::Zero(), 0.5e-3).ok());
  const Status st = sys->run(1000);  // the guard runs in the next step's first pass
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, Error::Code::kNumericalFailure);
  EXPECT_NE(st.error().message.find("step 1 "), std::string::npos) << st.error().message;
  EXPECT_NE(st.error().message.find("particle"), std::string::npos);
  // Single steps (the guard at the end of each) name the same step, particle and speed.
  auto again = test::make(c);
  ASSERT_TRUE(again->add_particle(Vec3(0, 0, 0), Vec3::Zero(), 0.5e-3).ok());
  ASSERT_TRUE(again->add_particle(Vec3(0.1e-3, 0, 0), Vec3::Zero(), 0.5e-3).ok());
  Status single = Status::Ok();
  for (int s = 0; s < 1000 && single.ok(); ++s) single = again->step();
  ASSERT_FALSE(single.ok());
  EXPECT_EQ(single.error().message, st.error().message);
}

TEST(Insertion, InsertsAtTheRateWithoutOverlapsAndOutletWeighsWhatLeaves) {
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.domain_lo = Vec3(-0.02, -0.02, -0.05);
  c.domain_hi = Vec3(0.02, 0.02, 0.03);
  auto sys = test::make(c);
  InsertionSpec ins;
  ins.name = "box";
  ins.lo = Vec3(-0.01, -0.01, 0.0);
  ins.hi = Vec3(0.01, 0.01, 0.02);
  ins.rate = 100000;  // particles/s
  ins.interval = 1e-3;
  ins.size.diameter = 1e-3;
  ASSERT_TRUE(sys->add_inserter(ins).ok());
  ASSERT_TRUE(sys->add_deletion_region(DeletionSpec{"floor", Vec3(-0.02, -0.02, -0.05), Vec3(0.02, 0.02, -0.01)}).ok());
  // A counter plane just above the outlet, counting downward passage.
  ASSERT_TRUE(sys->add_plane_counter(PlaneCounterSpec{"z=-5mm", Vec3(0, 0, -0.005), -Vec3::UnitZ()}).ok());
  ASSERT_TRUE(sys->run(2500).ok());  // 5 ms: 5 batches of 100 after the first at t = 0
  const auto& p = sys->particles();
  EXPECT_EQ(sys->inserted(0), 500);
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j)
      ASSERT_GT((p.x[i] - p.x[j]).norm(), p.radius[i] + p.radius[j] - 1e-5);  // no overlaps beyond a collision's
  // Free fall from z ≥ 0 to z < −0.01 m takes √(2·0.01/g) = 45 ms: run 80 ms.
  ASSERT_TRUE(sys->run(40000).ok());
  const auto& log = sys->deletion_log(0);
  ASSERT_FALSE(log.empty());
  const double m = test::sphere_mass(0.5e-3);
  EXPECT_NEAR(log.back().mass, double(log.back().count) * m, 1e-12);
  EXPECT_GT(log.back().count, 0);
  EXPECT_EQ(std::size_t(log.back().count) + sys->live_particles(), std::size_t(sys->inserted(0)));
  EXPECT_TRUE(std::is_sorted(log.begin(), log.end(), [](auto& a, auto& b) { return a.time < b.time; }));
  // Everything weighed at the outlet crossed the counter plane first, and earlier.
  const auto& crossed = sys->plane_log(0);
  ASSERT_FALSE(crossed.empty());
  EXPECT_GE(crossed.back().count, log.back().count);
  EXPECT_NEAR(crossed.back().mass, double(crossed.back().count) * m, 1e-12);
  EXPECT_LT(crossed.front().time, log.front().time);
  // A step that starts with a rebuild compacts the removed particles away first
  // (regression: the step once kept the count from before the compaction).
  // Particles that leave in that very step are parked until the next rebuild.
  const std::size_t live = sys->live_particles();
  const std::int64_t weighed = sys->deletion_log(0).back().count;
  const std::int64_t lost = sys->stats().lost_particles;
  sys->invalidate_lists();
  ASSERT_TRUE(sys->step().ok());
  const std::int64_t left_now = sys->deletion_log(0).back().count - weighed + sys->stats().lost_particles - lost;
  EXPECT_EQ(sys->particles().size(), sys->live_particles() + std::size_t(left_now));
  EXPECT_LE(sys->live_particles(), live);
}

// A particle that finds no free spot is given up, not carried over: while the region is
// full the inserter places fewer, and when it clears the rate holds again, with no
// burst of the backlog (LIGGGHTS's insert/rate/region behaves so too).
TEST(Insertion, AFullRegionSkipsParticlesAndNeverBurstsLater) {
  SystemConfig c = test::base_config(2e-6);
  c.domain_lo = Vec3(-0.02, -0.02, -0.02);
  c.domain_hi = Vec3(0.02, 0.02, 0.02);
  auto sys = test::make(c);  // no gravity: what is inserted stays where it was put
  InsertionSpec ins;
  ins.name = "small box";
  ins.lo = Vec3(0, 0, 0);
  ins.hi = Vec3(0.003, 0.003, 0.001);  // room for 9 spheres of 1 mm, at most
  ins.rate = 100000;
  ins.interval = 1e-3;  // batches of 100
  ins.size.diameter = 1e-3;
  ins.attempts_per_particle = 50;
  ASSERT_TRUE(sys->add_inserter(ins).ok());
  ASSERT_TRUE(sys->add_deletion_region(DeletionSpec{"sink", Vec3(0.01, -0.02, -0.02), Vec3(0.02, 0.02, 0.02)}).ok());
  ASSERT_TRUE(sys->run(2500).ok());  // batches at t = 0 .. 5 ms
  const std::int64_t placed = sys->inserted(0);
  EXPECT_GT(placed, 0);
  EXPECT_LE(placed, 9);
  EXPECT_EQ(placed + sys->insertion_skipped(0), 500);  // every scheduled particle placed or given up
  // Clear the region: send everything into the sink. Later batches ask for one
  // interval's worth each (100), not for the ~490 given up; the tally stays exact.
  auto& p = sys->mutable_particles();
  for (std::size_t i = 0; i < p.size(); ++i) p.v[i] = Vec3(40.0, 0, 0);
  sys->invalidate_lists();
  ASSERT_TRUE(sys->run(1000).ok());  // 2 ms; at 40 m/s the first ones reach the sink in 0.25 ms
  const std::int64_t later = sys->inserted(0) - placed;
  EXPECT_EQ(sys->live_particles(), std::size_t(later));
  EXPECT_GE(later, 1);
  EXPECT_LE(later, 9);
  const std::int64_t scheduled = sys->inserted(0) + sys->insertion_skipped(0);
  EXPECT_TRUE(scheduled == 600 || scheduled == 700) << scheduled;
}

TEST(Removal, RemoveInBoxTakesExactlyTheParticlesInsideAndTheRunGoesOn) {
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.domain_lo = Vec3(-0.02, -0.02, -0.02);
  c.domain_hi = Vec3(0.02, 0.02, 0.02);
  auto sys = test::make(c);
  for (int k = 0; k < 10; ++k)
    ASSERT_TRUE(sys->add_particle(Vec3(0, 0, -0.0145 + 0.003 * k), Vec3::Zero(), 0.5e-3).ok());
  // Centres at z = 0.0005 .. 0.0125 (k = 5..9) lie in the box z >= 0.
  const auto [n, m] = sys->remove_in_box(Vec3(-0.01, -0.01, 0.0), Vec3(0.01, 0.01, 0.02));
  EXPECT_EQ(n, 5u);
  EXPECT_NEAR(m, 5 * test::sphere_mass(0.5e-3), 1e-15);
  EXPECT_EQ(sys->live_particles(), 5u);
  ASSERT_TRUE(sys->run(100).ok());
  EXPECT_EQ(sys->live_particles(), 5u);
  for (std::size_t i = 0; i < sys->particles().size(); ++i)
    if (sys->particles().inv_mass[i] > 0) {
      EXPECT_LT(sys->particles().x[i].z(), 0.0);
    }
  EXPECT_EQ(sys->remove_in_box(Vec3(-0.01, -0.01, 0.0), Vec3(0.01, 0.01, 0.02)).first, 0u);
}

// A wall's velocity ω × r enters friction: a sphere resting on a turntable (a plane turning
// about its normal) is dragged until its surface no longer slips on the turning plane,
// v + ω_p × (−R n) = Ω × r_contact (it then rolls on the table, as a ball on a turntable
// does, rather than co-moving with it).
TEST(MovingWalls, TurningPlaneDragsARestingSphereUntilItStopsSlipping) {
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.pw.tangential.friction = 0.7;
  auto sys = test::make(c);
  const double omega = 2.0;  // rad/s
  test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ(), omega, Vec3::Zero(), Vec3::UnitZ());
  const double r = 0.5e-3, m = test::sphere_mass(r);
  const double rho = 0.01;
  ASSERT_TRUE(sys->add_particle(Vec3(rho, 0, r - m * 9.81 / 7000), Vec3::Zero(), r).ok());
  ASSERT_TRUE(sys->run(5000).ok());  // 10 ms ≫ the slip time 2Ωρ/(7μg) ≈ 0.8 ms
  const auto& p = sys->particles();
  const Vec3 contact(p.x[0].x(), p.x[0].y(), 0);
  const Vec3 surface = Vec3(0, 0, omega).cross(contact);
  const Vec3 slip = p.v[0] + p.w[0].cross(Vec3(0, 0, -r)) - surface;
  EXPECT_GT(p.v[0].norm(), 0.1 * surface.norm()) << "the sphere was dragged";
  EXPECT_LT(slip.norm(), 0.02 * surface.norm());
}

// A wall's load is what it takes back of the forces it exerts (Newton's third law):
// spheres resting apart on a floor press it with their weight, sum of m g (statics). The
// load is summed from the wall's candidates only when asked for; reading it after every
// step or only at the end must give the same bits, on two threads (each adding its own
// candidates' parts), and a checkpoint must keep it.
TEST(WallLoads, RestingSpheresPressTheFloorWithTheirWeight) {
  const double r = 0.5e-3, m = test::sphere_mass(r), g = 9.81;
  constexpr int kSpheres = 40;
  auto make = [&] {
    SystemConfig c = test::base_config(2e-6);
    c.gravity = Vec3(0, 0, -g);
    c.threads = 2;
    c.min_particles_per_thread = 0;
    auto sys = test::make(c);
    test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ());
    for (int k = 0; k < kSpheres; ++k)  // 2 mm apart, at the overlap where k_n δ = m g
      EXPECT_TRUE(sys->add_particle(Vec3(-0.04 + 0.002 * k, 0.001 * (k % 3), r - m * g / 7000), Vec3::Zero(), r).ok());
    return sys;
  };
  auto every_step = make(), at_end = make();
  WallLoad seen;
  for (int s = 0; s < 3000; ++s) {
    ASSERT_TRUE(every_step->step().ok());
    seen = every_step->wall_load(0);
    ASSERT_EQ(seen.contacts, kSpheres) << "step " << s;
  }
  ASSERT_TRUE(at_end->run(3000).ok());
  const WallLoad last = at_end->wall_load(0);
  EXPECT_EQ(seen.force, last.force);
  EXPECT_EQ(seen.contacts, last.contacts);
  EXPECT_NEAR(last.force.z(), -kSpheres * m * g, 1e-3 * kSpheres * m * g);
  EXPECT_NEAR(last.force.x(), 0, 1e-9 * kSpheres * m * g);

  const std::string path = (std::filesystem::temp_directory_path() / "dem_wall_load_test.bin").string();
  ASSERT_TRUE(at_end->run(10).ok());
  ASSERT_TRUE(at_end->save_checkpoint(path).ok());
  auto resumed = make();
  ASSERT_TRUE(resumed->load_checkpoint(path).ok());
  EXPECT_EQ(resumed->wall_load(0).force, at_end->wall_load(0).force);
  EXPECT_EQ(resumed->wall_load(0).contacts, kSpheres);
  std::filesystem::remove(path);
}

TEST(Output, VtkAndCsvFilesAreWritten) {
  auto sys = gas(1, 0.5, 0.3, 20);
  const auto dir = std::filesystem::temp_directory_path();
  const std::string vtk = (dir / "dem_test.vtp").string(), csv = (dir / "dem_test.csv").string();
  ASSERT_TRUE(io::write_particles_vtp(vtk, sys->particles(), sys->time()).ok());
  // 20 particles of 104 bytes each in the appended data, and no half-written NAME.tmp left.
  EXPECT_GT(std::filesystem::file_size(vtk), 20u * 104u);
  EXPECT_FALSE(std::filesystem::exists(vtk + ".tmp"));
  ASSERT_TRUE(io::write_csv(csv, {"t", "e"}, {{0.0, 1.0}, {1.0, 2.0}}).ok());
  EXPECT_FALSE(io::write_csv(csv, {"t", "e"}, {{0.0}}).ok());
  std::filesystem::remove(vtk);
  std::filesystem::remove(csv);
}

namespace {

// A screw conveyor along +x: barrel (radius 22.5 mm) and shaft (9 mm) from x_lo to
// 0.35 m, a flight (outer radius 17.5 mm, pitch 30 mm, 2 mm thick, conveying to +x) from
// flight_x0 to 0.34 m turning with the shaft at rev_per_s, and an end plate at x = -5 mm.
// Walls 0-3 in that order.
void add_screw_conveyor(System& sys, double x_lo, double flight_x0, double rev_per_s) {
  const WallMotion turn{Vec3::Zero(), Vec3::UnitX(), 2 * kPi * rev_per_s};
  auto barrel = geom::CylinderInside::make(Vec3::Zero(), Vec3::UnitX(), 0.0225, x_lo, 0.35);
  auto shaft = geom::CylinderOutside::make(Vec3::Zero(), Vec3::UnitX(), 0.009, x_lo, 0.35);
  auto flight = geom::ScrewFlight::make(flight_x0, 0.34, 0.009, 0.0175, 0.03, 0.002, -1);
  auto end = geom::Plane::make(Vec3(-0.005, 0, 0), Vec3::UnitX());
  ASSERT_TRUE(barrel.ok() && shaft.ok() && flight.ok() && end.ok());
  ASSERT_TRUE(sys.add_wall(Wall{"barrel", *barrel, {}}).ok());
  ASSERT_TRUE(sys.add_wall(Wall{"shaft", *shaft, turn}).ok());
  ASSERT_TRUE(sys.add_wall(Wall{"flight", *flight, turn}).ok());
  ASSERT_TRUE(sys.add_wall(Wall{"end", *end, {}}).ok());
}

}  // namespace

// A turning helicoid screw conveys: particles in a barrel around a left-handed flight
// turning at +ω about +x advance along +x at about one pitch per revolution at most
// (the flight's mid-surface x = c(φ − ωt) + kp moves by p per turn). Here: 5 turns at
// 5 rev/s carry the charge forward, by more than two thirds of a pitch and less than 5.3
// pitches (the flight's own advance plus the slack of a loose charge).
TEST(MovingWalls, TurningScrewFlightConveysAlongItsAxis) {
  SystemConfig c = test::base_config(5e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.domain_lo = Vec3(-0.01, -0.03, -0.03);
  c.domain_hi = Vec3(0.35, 0.03, 0.03);
  auto sys = test::make(c);
  add_screw_conveyor(*sys, -0.01, 0.0, 5);
  const auto flight = geom::ScrewFlight::make(0.0, 0.34, 0.009, 0.0175, 0.03, 0.002, -1);
  // 300 particles of 3 mm in the first two pitches, below the axis.
  Random rng(3);
  const double r = 1.5e-3;
  int placed = 0;
  for (int a = 0; a < 200000 && placed < 300; ++a) {
    const Vec3 x(rng.uniform(0.002, 0.058), rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.0));
    const double rho = std::hypot(x.y(), x.z());
    if (rho > 0.0225 - r || rho < 0.009 + r) continue;
    geom::SurfacePoint pts[geom::kMaxSurfacePoints];
    if (flight->query(x, r, pts) > 0) continue;
    bool free = true;
    for (std::size_t i = 0; i < sys->particles().size() && free; ++i) free = (sys->particles().x[i] - x).norm() > 2 * r;
    if (!free) continue;
    ASSERT_TRUE(sys->add_particle(x, Vec3::Zero(), r).ok());
    ++placed;
  }
  ASSERT_EQ(placed, 300);
  auto mean_x = [&] {
    double s = 0;
    for (const Vec3& x : sys->particles().x) s += x.x();
    return s / double(sys->particles().size());
  };
  const double x0 = mean_x();
  std::int64_t flight_contacts = 0;
  double torque = 0;
  for (int s = 0; s < 200000; ++s) {  // 1 s = 5 turns
    ASSERT_TRUE(sys->step().ok());
    flight_contacts += sys->wall_load(2).contacts;
    torque += sys->wall_load(2).axial_torque / 200000;
  }
  const double advance = mean_x() - x0;
  EXPECT_GT(advance, 0.02);
  EXPECT_LT(advance, 0.16);
  // The charge resists the turning flight: the mean torque on it opposes ω, so the drive
  // does positive work (power −τω > 0).
  EXPECT_GT(flight_contacts, 0);
  EXPECT_LT(torque, 0.0);
}

// Wall candidate lists carried over pair rebuilds (renumbered, only new particles tested)
// must hold every wall contact: the trajectory is then the one of lists rebuilt from
// scratch at every pair rebuild, bit for bit. A fast screw (its surface travel forces
// rebuilds between pair rebuilds too) conveys a charge while particles keep arriving.
// The flight runs on past the end plate so that no particle meets its cut end.
TEST(MovingWalls, CarriedWallListsGiveTheTrajectoryOfListsRebuiltEachTime) {
  auto run = [](bool carry, SystemStats* stats) {
    SystemConfig c = test::base_config(5e-6);
    c.gravity = Vec3(0, 0, -9.81);
    c.domain_lo = Vec3(-0.02, -0.03, -0.03);
    c.domain_hi = Vec3(0.35, 0.03, 0.03);
    c.carry_wall_lists = carry;
    auto sys = test::make(c);
    add_screw_conveyor(*sys, -0.02, -0.015, 20);
    InsertionSpec ins;
    ins.name = "feed";
    ins.region = InsertionSpec::Region::kBox;
    ins.lo = Vec3(0.0, -0.005, -0.021);
    ins.hi = Vec3(0.05, 0.005, -0.012);
    ins.size.diameter = 3e-3;
    ins.rate = 4000;
    ins.interval = 5e-3;
    ins.seed = 5;
    EXPECT_TRUE(sys->add_inserter(ins).ok());
    for (int s = 0; s < 20000; ++s) EXPECT_TRUE(sys->step().ok());
    *stats = sys->stats();
    return sys->particles().x;
  };
  SystemStats carried, rebuilt;
  const std::vector<Vec3> a = run(true, &carried);
  const std::vector<Vec3> b = run(false, &rebuilt);
  ASSERT_GT(a.size(), 200u);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]) << "particle " << i;
  EXPECT_EQ(carried.rebuilds, rebuilt.rebuilds);
  // The carried lists were in fact carried: far fewer full wall-list builds.
  EXPECT_LT(2 * carried.wall_list_rebuilds, rebuilt.wall_list_rebuilds);
}

// A rigid STL mesh can turn like any wall: a square of two triangles, written to STL and
// read back, as a turntable (same no-slip check as the analytic plane).
TEST(MovingWalls, TurningStlMeshDragsARestingSphere) {
  const std::string path = (std::filesystem::temp_directory_path() / "dem_turntable.stl").string();
  const double L = 0.05;
  std::vector<geom::Triangle> tris = {{Vec3(-L, -L, 0), Vec3(L, -L, 0), Vec3(L, L, 0)},
                                      {Vec3(-L, -L, 0), Vec3(L, L, 0), Vec3(-L, L, 0)}};
  ASSERT_TRUE(geom::write_stl(path, tris, geom::StlFormat::kBinary).ok());
  auto mesh = geom::TriangleMesh::load_stl(path);
  ASSERT_TRUE(mesh.ok()) << mesh.error().to_string();
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.pw.tangential.friction = 0.7;
  auto sys = test::make(c);
  const double omega = 2.0;
  ASSERT_TRUE(sys->add_wall(Wall{"table", *mesh, WallMotion{Vec3::Zero(), Vec3::UnitZ(), omega}}).ok());
  const double r = 0.5e-3, m = test::sphere_mass(r);
  ASSERT_TRUE(sys->add_particle(Vec3(0.01, 0.003, r - m * 9.81 / 7000), Vec3::Zero(), r).ok());
  ASSERT_TRUE(sys->run(5000).ok());
  const auto& p = sys->particles();
  const Vec3 surface = Vec3(0, 0, omega).cross(Vec3(p.x[0].x(), p.x[0].y(), 0));
  const Vec3 slip = p.v[0] + p.w[0].cross(Vec3(0, 0, -r)) - surface;
  EXPECT_GT(p.v[0].norm(), 0.1 * surface.norm());
  EXPECT_LT(slip.norm(), 0.02 * surface.norm());
  std::filesystem::remove(path);
}

// A frictional bed at the jobs' time step (0.06 of the collision time, e = 0.1, mu = 0.7)
// must come to rest. With the tangential dashpot as strong as the normal one
// (gamma_t = gamma_n) it does not: a sticking contact damps its particles' spins at a
// rate 2.5 gamma_t / m each, and in a bed where most contacts stick the explicit step
// over-corrects the spins of neighbours turning together (rate x dt above 2 with five or
// six contacts); the spins ring, contacts slip now and then, and the bed creeps for ever
// (a quick repose heap at mu 0.71 still crept 0.1 d per 0.25 s 1.5 s after its pour; at
// half the step, or with gamma_t = (2/7) gamma_n, it was still within 0.5 s). The default,
// gamma_t = (2/7) gamma_n, gives a sphere's tangential oscillation the damping ratio of
// its normal one (its tangential effective mass is 2/7 of the normal one).
TEST(Stability, AFrictionalBedAtTheJobsStepComesToRest) {
  const double d = 3e-3, r = 0.5 * d, m = test::sphere_mass(r), g = 9.81;
  auto quantile95 = [&](double damping_ratio) {
    SystemConfig c = test::base_config();
    c.gravity = Vec3(0, 0, -g);
    c.domain_lo = Vec3(-0.02, -0.02, -0.01);
    c.domain_hi = Vec3(0.02, 0.02, 0.08);
    c.skin = 0.15 * d;
    for (contact::InteractionParams* ip : {&c.pp, &c.pw}) {
      ip->normal.stiffness = 7000;
      ip->normal.restitution = 0.1;
      ip->normal.law = contact::DashpotLaw::kClamped;
      ip->tangential.friction = 0.7;
      ip->tangential.damping_ratio = damping_ratio;
      contact::finalize(*ip);
    }
    c.dt = 0.06 * contact::step_time_scale(7000, 0.5 * m);
    c.threads = 1;
    auto sys = test::make(c);
    const double half = 0.009;  // a 6 x 6 d box
    test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ());
    test::add_plane(*sys, Vec3(-half, 0, 0), Vec3::UnitX());
    test::add_plane(*sys, Vec3(half, 0, 0), -Vec3::UnitX());
    test::add_plane(*sys, Vec3(0, -half, 0), Vec3::UnitY());
    test::add_plane(*sys, Vec3(0, half, 0), -Vec3::UnitY());
    std::uint64_t jitter = 12345;
    for (int k = 0; k < 8; ++k)
      for (int i = 0; i < 5; ++i)
        for (int j = 0; j < 5; ++j) {
          jitter = jitter * 6364136223846793005ULL + 1442695040888963407ULL;
          const double dx = 0.1 * d * (double(jitter >> 40) / double(1ULL << 24) - 0.5);
          EXPECT_TRUE(sys->add_particle(Vec3(-half + d * (0.6 + 1.15 * i) + dx, -half + d * (0.6 + 1.15 * j) - dx,
                                             d * (0.6 + 1.2 * k)),
                                        Vec3::Zero(), r)
                          .ok());
        }
    EXPECT_TRUE(sys->run(std::int64_t(0.5 / c.dt)).ok());
    const Particles& p = sys->particles();
    std::vector<double> e;
    for (std::size_t i = 0; i < p.size(); ++i)
      e.push_back((0.5 * p.mass[i] * p.v[i].squaredNorm() + 0.5 / p.inv_inertia[i] * p.w[i].squaredNorm()) / (m * g * d));
    std::sort(e.begin(), e.end());
    return e[std::size_t(0.95 * double(e.size() - 1))];
  };
  // The repose job's threshold for a heap at rest is 1e-4 m g d.
  const double with_default = quantile95(contact::TangentialParams{}.damping_ratio);
  EXPECT_LT(with_default, 1e-6) << "kinetic energy 95 % quantile after 0.5 s, in m g d";
  const double as_strong_as_normal = quantile95(1.0);
  std::printf("kinetic energy 95 %% quantile after 0.5 s: %.3g m g d (gamma_t = 2/7 gamma_n), %.3g (gamma_t = gamma_n)\n", with_default, as_strong_as_normal);
  EXPECT_GT(as_strong_as_normal, 1e-4) << "the reason for the default is gone: gamma_t = gamma_n now comes to rest";
}
