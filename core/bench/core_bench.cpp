// core_bench: the reference benchmark of a settled dense bed (the problem LIGGGHTS is
// timed on; see bench/README.md): d = 1 mm, ρ = 1521 kg/m³, k_n = 7000 N/m,
// k_t = 2000 N/m, e = 0.1 (γ from the unclamped law), μ = 0.36 / 0.7, box walls, gravity,
// skin 0.1 mm, dt = 1.2e-6 s.
//
// The bed is built as LIGGGHTS's deck builds it: particles placed at random at solid
// fraction 0.25 moving down at 0.5 m/s, 25 000 steps at dt = 2.4e-6 s to fall and settle,
// 10 000 steps at 1.2e-6 s to relax. Then `--warmup` untimed and `--steps` timed steps.
// The settled bed can be cached (--cache FILE) so repeated runs skip the settling.
// The last line of output is machine-readable:
//   particle_steps_per_s=<value> threads=<T> n=<N>
// T is the threads the run used: fewer than --threads for a bed too small to share
// (--min-particles-per-thread).
#include <CLI/CLI.hpp>
#include <omp.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "dem/system.hpp"

using namespace dem;

namespace {

constexpr double kDiameter = 1e-3;
constexpr double kDensity = 1521;
constexpr double kBedSolidFraction = 0.25;  // of the random initial placement
constexpr double kBenchDt = 1.2e-6;
constexpr double kSettleDt = 2.4e-6;

struct Box {
  double lx, ly;
};

// Floor sizes of the reference problem; other N scale the floor area with N.
Box floor_for(long n) {
  if (n == 90000) return {0.075, 0.060};
  const double area = 0.040 * 0.025 * double(n) / 20000.0;
  const double aspect = 0.040 / 0.025;
  return {std::sqrt(area * aspect), std::sqrt(area / aspect)};
}

Result<std::unique_ptr<System>> make_system(long n, int threads, int min_per_thread, double dt) {
  const Box box = floor_for(n);
  const double vol = double(n) * kPi / 6.0 * kDiameter * kDiameter * kDiameter;
  const double h_insert = vol / (kBedSolidFraction * box.lx * box.ly);
  SystemConfig cfg;
  cfg.domain_lo = Vec3(-0.001, -0.001, -0.001);
  cfg.domain_hi = Vec3(box.lx + 0.001, box.ly + 0.001, h_insert + 0.01);
  cfg.density = kDensity;
  cfg.dt = dt;
  cfg.skin = 1e-4;
  cfg.threads = threads;
  cfg.min_particles_per_thread = min_per_thread;
  for (contact::InteractionParams* ip : {&cfg.pp, &cfg.pw}) {
    ip->normal.stiffness = 7000;
    ip->normal.restitution = 0.1;
    ip->normal.law = contact::DashpotLaw::kUnclamped;
    ip->tangential.stiffness_ratio = 2000.0 / 7000.0;
    ip->tangential.damping_ratio = 1.0;
  }
  cfg.pp.tangential.friction = 0.36;
  cfg.pw.tangential.friction = 0.7;
  auto sys = System::create(cfg);
  if (!sys.ok()) return sys.error();
  System& s = **sys;
  auto plane = [&](const char* name, Vec3 point, Vec3 normal) -> Status {
    auto p = geom::Plane::make(point, normal);
    if (!p.ok()) return p.error();
    auto w = s.add_wall(Wall{name, *p, {}});
    return w.ok() ? Status::Ok() : Status(w.error());
  };
  for (Status st : {plane("floor", Vec3(0, 0, 0), Vec3::UnitZ()), plane("x0", Vec3(0, 0, 0), Vec3::UnitX()),
                    plane("x1", Vec3(box.lx, 0, 0), -Vec3::UnitX()), plane("y0", Vec3(0, 0, 0), Vec3::UnitY()),
                    plane("y1", Vec3(0, box.ly, 0), -Vec3::UnitY())})
    if (!st.ok()) return st.error();
  InsertionSpec ins;
  ins.name = "bed";
  ins.lo = Vec3(0, 0, 0.0005);
  ins.hi = Vec3(box.lx, box.ly, 0.0005 + h_insert);
  ins.rate = 1e15;
  ins.max_count = n;
  ins.interval = 1e9;  // one batch
  ins.velocity = Vec3(0, 0, -0.5);
  ins.size.diameter = kDiameter;
  ins.seed = 15485863;
  ins.attempts_per_particle = 1000;
  if (auto r = s.add_inserter(ins); !r.ok()) return r.error();
  return sys;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Reference DEM benchmark: a settled dense bed of 1 mm spheres"};
  long n = 20000;
  int threads = omp_get_max_threads();
  int min_per_thread = SystemConfig{}.min_particles_per_thread;
  long steps = 10000, warmup = 1000;
  long settle_steps = 25000, relax_steps = 10000;
  std::string cache;
  app.add_option("--n", n, "particles")->check(CLI::Range(100L, 2000000L));
  app.add_option("--threads", threads, "OpenMP threads")->check(CLI::Range(1, 256));
  app.add_option("--min-particles-per-thread", min_per_thread,
                 "use at most one thread per this many particles (0: all of --threads)")
      ->check(CLI::Range(0, 100000000));
  app.add_option("--steps", steps, "timed steps")->check(CLI::Range(1L, 100000000L));
  app.add_option("--warmup", warmup, "untimed steps before timing")->check(CLI::Range(0L, 100000000L));
  app.add_option("--settle-steps", settle_steps, "fall-and-settle steps at dt = 2.4e-6 s");
  app.add_option("--relax-steps", relax_steps, "relaxation steps at dt = 1.2e-6 s");
  app.add_option("--cache", cache, "checkpoint file of the settled bed (written if missing)");
  CLI11_PARSE(app, argc, argv);

  auto made = make_system(n, threads, min_per_thread, kSettleDt);
  if (!made.ok()) {
    std::cerr << "core_bench: " << made.error().to_string() << "\n";
    return 2;
  }
  System& sys = **made;
  using clock = std::chrono::steady_clock;
  auto fail = [](const Status& st) {
    std::cerr << "core_bench: " << st.error().to_string() << "\n";
    return 1;
  };
  if (!cache.empty() && std::filesystem::exists(cache)) {
    if (Status st = sys.set_time_step(kBenchDt); !st.ok()) return fail(st);
    // The bed's particles must exist before loading (same set-up); one step inserts them.
    if (Status st = sys.load_checkpoint(cache); !st.ok()) return fail(st);
    std::cout << "loaded settled bed from " << cache << "\n";
  } else {
    const auto t0 = clock::now();
    if (Status st = sys.run(settle_steps); !st.ok()) return fail(st);
    if (Status st = sys.set_time_step(kBenchDt); !st.ok()) return fail(st);
    if (Status st = sys.run(relax_steps); !st.ok()) return fail(st);
    std::cout << "settled " << sys.live_particles() << " particles in "
              << std::chrono::duration<double>(clock::now() - t0).count() << " s (" << settle_steps << " + "
              << relax_steps << " steps)\n";
    if (!cache.empty()) {
      if (Status st = sys.save_checkpoint(cache); !st.ok()) return fail(st);
    }
  }
  if (Status st = sys.run(warmup); !st.ok()) return fail(st);
  const auto before = sys.stats();
  const StepTimes times_before = sys.step_times();
  const auto t0 = clock::now();
  if (Status st = sys.run(steps); !st.ok()) return fail(st);
  const double wall = std::chrono::duration<double>(clock::now() - t0).count();
  const auto after = sys.stats();
  const StepTimes times_after = sys.step_times();
  const double ps = after.particle_steps - before.particle_steps;
  double zmax = 0;
  for (std::size_t i = 0; i < sys.particles().size(); ++i) zmax = std::max(zmax, sys.particles().x[i].z());
  std::printf("n=%zu contacts=%zu rebuilds=%lld bed_top=%.4f m kinetic_energy=%.3e J\n", sys.live_particles(),
              sys.contact_count(), (long long)(after.rebuilds - before.rebuilds), zmax, sys.kinetic_energy());
  std::printf("timed %ld steps in %.3f s wall\n", steps, wall);
  // Where the time went (System's own clocks; busy and wait are summed over the threads).
  const StepTimes& a = times_after;  // short names: the line below is long enough
  const StepTimes& b = times_before;
  const double us = 1e6 / double(steps);
  std::printf(
      "per step (us): integrate %.1f, bookkeeping %.1f, force phase %.1f; threads' sum: pair rows %.1f, "
      "barrier wait %.1f, walls %.1f, end wait %.1f\n",
      (a.integrate - b.integrate) * us, (a.bookkeeping - b.bookkeeping) * us, (a.force - b.force) * us,
      (a.rows_busy - b.rows_busy) * us, (a.barrier_wait - b.barrier_wait) * us, (a.walls_busy - b.walls_busy) * us,
      (a.end_wait - b.end_wait) * us);
  const int used = sys.team_size();
  if (used != threads)
    std::printf("ran on %d of the %d threads asked for: at most one per %d particles (--min-particles-per-thread)\n",
                used, threads, min_per_thread);
  std::printf("particle_steps_per_s=%.4e threads=%d n=%zu\n", ps / wall, used, sys.live_particles());
  return 0;
}
