// repose: the powder tester (Hosokawa PE-T style, as the seed measured its angles).
//
// Frame: the round table's top at z = 0, centred on the z axis; gravity -z. A conical
// funnel (two-sided shell) has its outlet funnel_height above the table and widens upward
// at 30 degrees from the vertical to funnel_top_diameter. Particles are poured at
// pour_rate into a short cylinder just above the funnel's top, fall through it onto the
// table and build a heap; what rolls off the table's rim falls into the outlet box below
// and is weighed and removed.
//
// Phases: "pouring" until the heap overflows (over a check interval, at least
// overflow_fraction of the mass poured has fallen off the table, twice running, once the
// table holds at least a thin heap), or the heap reaches the funnel outlet, or
// max_particles were poured, or sim_time passed (only the first is the tester's heap: the
// others say NOT A MEASUREMENT in the notes);
// "settling" until 99 % of the particles have a kinetic energy below settle_kinetic_energy
// x m g d (or settle_time_max passed); when settling begins, the particles still in the
// funnel are taken away (the feed stops). Then the angle (analysis::measure_repose_angle) and
// the heap core's packing (analysis::heap_core_packing) are measured on the particles on
// the table below the funnel outlet.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "dem/analysis/analysis.hpp"
#include "dem/random.hpp"
#include "injector.hpp"
#include "job_kinds.hpp"
#include "jobs_internal.hpp"
#include "model.hpp"
#include "phased_run.hpp"
#include "spec_checks.hpp"

namespace dem::jobs::detail {
namespace {

constexpr double kFunnelWallFromVertical = 30.0 * kPi / 180.0;
constexpr double kPourInterval = 2e-3;     // s between pour batches
constexpr double kCheckInterval = 0.05;    // s between overflow checks
constexpr int kOverflowChecksInARow = 2;
constexpr int kPourAttempts = 20;
constexpr std::int64_t kEnergyEvery = 50;  // steps between kinetic-energy checks while settling
// Settling is judged on quantiles of the particles' own kinetic energies, not on their
// mean: without rolling resistance a few particles swing for ever on an adhesive contact
// or rattle in a cage (at Bond number 21, 1 % of the particles carried half the mean
// energy seconds after the heap stood still). The heap settles until 99 % of its
// particles are below the threshold (or settle_time_max); it counts as at rest when 95 %
// are, which the cohesive quick heaps reach while their swinging 1 % never does. Only
// stopping at 95 % would be too early: 0.1 s after the pour the top 5 % of quick heaps
// were still running down the flank.
constexpr double kSettledQuantile = 0.99;
constexpr double kAtRestQuantile = 0.95;
// The overflow check starts once the table holds a heap of at least this angle (tan of it,
// as a particle count for a cone of the table's radius): before that, particles rolling
// off a thin first layer would look like an overflow.
constexpr double kMinHeapAngleDeg = 8.0;
constexpr double kPouredSolidFraction = 0.6;
// The heap has reached the funnel when at least this many particles just below the outlet
// (centres 0.5 to 2 diameters below it, inside its radius: lower than a particle hanging
// on the rim) are slower than kAtOutletSpeed sqrt(g d): the stream falls through there at
// about sqrt(2 g d) or faster, a heap stands still.
constexpr int kAtOutletParticles = 3;
constexpr double kAtOutletSpeed = 0.1;
// The rising pour point: a cylinder of this radius and depth, in particle diameters.
constexpr double kRisingPourRadius = 3.0;
constexpr double kRisingPourDepth = 4.0;
// The words that mark a result the tester would not have measured (clients that collect
// results as data, such as an emulator, leave such runs out).
constexpr const char* kNotAMeasurement = "NOT A MEASUREMENT: ";
constexpr const char* kOverflowed = "the heap overflowed the table";  // the one tester's stop

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// The table top: a random rough surface, vertex heights uniform in [-depth, 0] on a grid
// of spacing d/2 with each vertex moved at random by up to 0.3 of the spacing in x and y,
// two triangles a cell (the diagonal drawn at random), only whole cells inside the radius.
// Spheres without rolling resistance roll off a smooth flat table for ever; on the
// tester's table the first layer is held by its roughness. A regular surface is a template:
// on square dimples of period d gently poured spheres of one size stacked in crystal
// layers (heap porosity 0.25-0.31, against 0.44-0.48 for the same heaps poured hard). The
// table is the same for every run (kTableSeed), as a lab's tester is.
constexpr std::uint64_t kTableSeed = 20261221;
std::vector<geom::Triangle> rough_table(double radius, double d, double depth) {
  const double h = 0.5 * d;
  const int n = int(std::floor(radius / h));
  const int side = 2 * n + 1;
  Random rng(kTableSeed);
  std::vector<Vec3> v(std::size_t(side) * side);
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j) {
      const double dx = rng.uniform(-0.3, 0.3) * h, dy = rng.uniform(-0.3, 0.3) * h;
      v[std::size_t(i + n) * side + (j + n)] = Vec3(i * h + dx, j * h + dy, -depth * rng.uniform());
    }
  auto at = [&](int i, int j) { return v[std::size_t(i + n) * side + (j + n)]; };
  std::vector<geom::Triangle> t;
  for (int i = -n; i < n; ++i)
    for (int j = -n; j < n; ++j) {
      const bool flip = rng.uniform() < 0.5;  // drawn for every cell, so the table is one
      const double far_x = std::max(std::abs(i), std::abs(i + 1)) * h + 0.3 * h;
      const double far_y = std::max(std::abs(j), std::abs(j + 1)) * h + 0.3 * h;
      if (far_x * far_x + far_y * far_y > radius * radius) continue;
      const Vec3 a = at(i, j), b = at(i + 1, j), c = at(i + 1, j + 1), e = at(i, j + 1);
      if (flip) {
        t.push_back({a, b, e});
        t.push_back({b, c, e});
      } else {
        t.push_back({a, b, c});
        t.push_back({a, c, e});
      }
    }
  return t;
}

struct Setup {
  std::unique_ptr<System> sys;
  bool rising_pour = false;  // a pour point that follows the heap's top, no funnel
  int outlet = -1;
  double table_r = 0, funnel_z0 = 0, funnel_z1 = 0, funnel_r0 = 0, funnel_r1 = 0;
};

Result<Setup> build(const v1::Params& p, const Model& model, int threads) {
  Setup s;
  s.rising_pour = p.pour_drop_diameters() > 0;
  s.table_r = 0.5 * p.table_diameter();
  s.funnel_r0 = 0.5 * p.funnel_outlet_diameter();
  s.funnel_r1 = 0.5 * p.funnel_top_diameter();
  s.funnel_z0 = p.funnel_height();
  s.funnel_z1 = s.funnel_z0 + (s.funnel_r1 - s.funnel_r0) / std::tan(kFunnelWallFromVertical);
  const double d = p.particle_diameter();
  SystemConfig cfg = model.config;
  cfg.threads = threads;
  const double half = std::max(s.table_r, s.funnel_r1) + 0.03;
  cfg.domain_lo = Vec3(-half, -half, -0.05);
  cfg.domain_hi = Vec3(half, half, s.funnel_z1 + 6 * d + 0.02);
  auto sys = System::create(cfg);
  if (!sys.ok()) return sys.error();
  s.sys = std::move(*sys);
  if (p.table_roughness() > 0) {
    auto table = geom::TriangleMesh::from_triangles(rough_table(s.table_r, d, p.table_roughness() * d), "rough table");
    if (!table.ok()) return table.error();
    if (auto w = s.sys->add_wall(Wall{"table", *table, {}}); !w.ok()) return w.error();
  } else {
    auto table = geom::Disk::make(Vec3::Zero(), Vec3::UnitZ(), s.table_r);
    if (!table.ok()) return table.error();
    if (auto w = s.sys->add_wall(Wall{"table", *table, {}}); !w.ok()) return w.error();
  }
  if (!s.rising_pour) {
    auto funnel = geom::Cone::make(Vec3::Zero(), Vec3::UnitZ(), s.funnel_z0, s.funnel_r0, s.funnel_z1, s.funnel_r1);
    if (!funnel.ok()) return funnel.error();
    if (auto w = s.sys->add_wall(Wall{"funnel", *funnel, {}}); !w.ok()) return w.error();
  }
  auto out = s.sys->add_deletion_region({"fallen", cfg.domain_lo, Vec3(cfg.domain_hi.x(), cfg.domain_hi.y(), -2 * d)});
  if (!out.ok()) return out.error();
  s.outlet = *out;
  return s;
}

double fallen_kg(const Setup& s) {
  const auto& log = s.sys->deletion_log(s.outlet);
  return log.empty() ? 0.0 : log.back().mass;
}

}  // namespace

Result<JobOutput> run_repose(const v1::JobSpec& spec, const RunControl& control) {
  const v1::Params& p = spec.params();
  auto model = make_model(p);
  if (!model.ok()) return model.error();
  auto setup = build(p, *model, control.threads);
  if (!setup.ok()) return setup.error();
  Setup& s = *setup;
  System& sys = *s.sys;
  const double dt = sys.config().dt;
  const double d = model->diameter;
  const std::string hash = spec_hash(spec);
  const double pour_end_max = p.sim_time();
  const double t_end_bound = pour_end_max + p.settle_time_max();

  // The fixed funnel is fed from just above its top; a rising pour point is a narrow
  // cylinder drop diameters above the heap's top (moved before every batch).
  const double drop = p.pour_drop_diameters() * d;
  auto pour_region_at = [&](double heap_top) {
    InjectionRegion r;
    r.kind = InjectionRegion::Kind::kCylinderZ;
    r.center = Vec3::Zero();
    if (s.rising_pour) {
      r.radius = kRisingPourRadius * d;
      r.lo = Vec3(0, 0, heap_top + drop);
      r.hi = Vec3(0, 0, heap_top + drop + kRisingPourDepth * d);
    } else {
      r.radius = std::max(s.funnel_r1 - d, 0.6 * s.funnel_r1);
      r.lo = Vec3(0, 0, s.funnel_z1 + d);
      r.hi = Vec3(0, 0, s.funnel_z1 + 4 * d);
    }
    return r;
  };
  Injector pourer(pour_region_at(0), model->size, Vec3(0, 0, -0.2), spec.seed() * 5 + 1);
  const double min_heap_particles =
      2.0 * std::pow(s.table_r / d, 3) * std::tan(kMinHeapAngleDeg * kPi / 180.0) * kPouredSolidFraction;

  // Job state.
  std::string phase = "pouring";
  double pour_credit = 0, next_pour = 0, next_check = kCheckInterval;
  double poured_mass_at_check = 0, fallen_at_check = 0, poured_mass = 0;
  std::int64_t poured = 0;
  int overflow_run = 0;
  double pour_end = -1, settle_end = -1, ke_rel = -1;
  std::int64_t funnel_removed = 0;
  double heap_top = 0;  // rising pour: the highest still particle near the axis, top of sphere
  std::string stop_reason;
  std::vector<double> pour_series;  // time, poured particles, fallen g, ke_rel
  // The job's own state, saved to and restored from the checkpoint by this one list.
  auto state_fields = [&](auto&& field) {
    field("pour_credit", pour_credit);
    field("next_pour", next_pour);
    field("next_check", next_check);
    field("poured_mass_at_check", poured_mass_at_check);
    field("fallen_at_check", fallen_at_check);
    field("poured_mass", poured_mass);
    field("poured", poured);
    field("overflow_run", overflow_run);
    field("pour_end", pour_end);
    field("settle_end", settle_end);
    field("ke_rel", ke_rel);
    field("funnel_removed", funnel_removed);
    field("stop_reason", stop_reason);
    field("heap_top", heap_top);
    field("pour_series", pour_series);
    field("pour_rng", pourer);
  };
  // Kinetic energy per particle in units of m g d (m of the mean particle).
  const double energy_unit = model->particle_mass * kGravity * d;
  auto kinetic_rel = [&]() {
    const double n = double(sys.live_particles());
    return n > 0 ? sys.kinetic_energy() / n / energy_unit : 0.0;
  };
  // A quantile of the particles' own kinetic energies (translation and spin), in m g d.
  std::vector<double> energies;
  auto kinetic_quantile_rel = [&](double quantile) {
    const Particles& pa = sys.particles();
    energies.clear();
    for (std::size_t i = 0; i < pa.size(); ++i)
      if (pa.inv_mass[i] != 0)
        energies.push_back(0.5 * pa.mass[i] * pa.v[i].squaredNorm() + 0.5 / pa.inv_inertia[i] * pa.w[i].squaredNorm());
    if (energies.empty()) return 0.0;
    const auto k = energies.begin() + std::ptrdiff_t(quantile * double(energies.size() - 1));
    std::nth_element(energies.begin(), k, energies.end());
    return *k / energy_unit;
  };
  // Particles standing still just below the funnel outlet: the heap has reached it.
  auto heap_at_outlet = [&]() {
    const Particles& pa = sys.particles();
    const double slow2 = kAtOutletSpeed * kAtOutletSpeed * kGravity * d;
    int n = 0;
    for (std::size_t i = 0; i < pa.size(); ++i) {
      if (pa.inv_mass[i] == 0) continue;
      const Vec3& x = pa.x[i];
      if (x.z() > s.funnel_z0 - 0.5 * d || x.z() < s.funnel_z0 - 2 * d || std::hypot(x.x(), x.y()) > s.funnel_r0) continue;
      if (pa.v[i].squaredNorm() < slow2 && ++n >= kAtOutletParticles) return true;
    }
    return false;
  };
  // Rising pour: the heap's top under the pour point, from the particles there that move
  // slower than a quarter of the speed the drop gives (the falling ones are faster).
  auto find_heap_top = [&]() {
    const Particles& pa = sys.particles();
    const double slow = 0.25 * std::sqrt(2 * kGravity * drop);
    const double reach = (kRisingPourRadius + 1) * d;
    double top = heap_top;
    for (std::size_t i = 0; i < pa.size(); ++i) {
      if (pa.inv_mass[i] == 0 || pa.v[i].squaredNorm() >= slow * slow) continue;
      const Vec3& x = pa.x[i];
      if (std::hypot(x.x(), x.y()) < reach) top = std::max(top, x.z() + pa.radius[i]);
    }
    return top;
  };
  JobPhases phases;
  phases.sim_end = [&] { return t_end_bound; };
  phases.before_step = [&](StepGuard& guard) {
    if (phase == "pouring") {
      if (sys.time() >= next_pour - 0.5 * dt) {
        if (s.rising_pour) {
          heap_top = find_heap_top();
          pourer.set_region(pour_region_at(heap_top));
        }
        pour_credit += p.pour_rate() * kPourInterval;
        const int want = int(std::min<double>(std::floor(pour_credit), double(p.max_particles() - poured)));
        const std::size_t before = sys.particles().size();
        const int placed = pourer.inject(sys, want, kPourAttempts, false);
        for (std::size_t i = before; i < sys.particles().size(); ++i) poured_mass += sys.particles().mass[i];
        poured += placed;
        pour_credit -= want;  // a full pour region does not build up a backlog
        next_pour += kPourInterval;
      }
      if (sys.time() >= next_check - 0.5 * dt) {
        const double fallen = fallen_kg(s);
        const double poured_in = poured_mass - poured_mass_at_check;
        const double fallen_in = fallen - fallen_at_check;
        const bool heap_there = double(poured) >= min_heap_particles;
        overflow_run = (heap_there && poured_in > 0 && fallen_in >= p.overflow_fraction() * poured_in) ? overflow_run + 1 : 0;
        poured_mass_at_check = poured_mass;
        fallen_at_check = fallen;
        next_check += kCheckInterval;
        pour_series.insert(pour_series.end(), {sys.time(), double(poured), fallen * 1e3, kinetic_rel()});
        if (overflow_run >= kOverflowChecksInARow) stop_reason = kOverflowed;
        else if (!s.rising_pour && heap_at_outlet()) stop_reason = "the heap reached the funnel outlet";
        else if (s.rising_pour && heap_top + drop + kRisingPourDepth * d > s.funnel_z0)
          stop_reason = "the heap reached funnel_height, the highest the pour point goes";
        else if (poured >= p.max_particles()) stop_reason = "max_particles were poured";
        else if (sys.time() >= pour_end_max - 0.5 * dt) stop_reason = "sim_time was reached";
        if (!stop_reason.empty()) {
          phase = "settling";
          guard.set_phase(phase);
          pour_end = sys.time();
          // The feed stops: what is still in the funnel and above it is taken away, as
          // a tester's feed stops when its sieve stops. Left in, a funnel poured faster
          // than its outlet discharges keeps feeding the heap for a second or more,
          // and the heap cannot settle.
          const double feed_bottom = s.rising_pour ? heap_top + drop : s.funnel_z0;
          const Vec3 lo(sys.config().domain_lo.x(), sys.config().domain_lo.y(), feed_bottom);
          funnel_removed = std::int64_t(sys.remove_in_box(lo, sys.config().domain_hi).first);
        }
      }
    } else if (phase == "settling" && sys.step_count() % kEnergyEvery == 0) {
      ke_rel = kinetic_quantile_rel(kSettledQuantile);
      if (ke_rel < p.settle_kinetic_energy() || sys.time() >= pour_end + p.settle_time_max() - 0.5 * dt) {
        settle_end = sys.time();
        phase = "done";
      }
    }
    return phase != "done";
  };
  auto run = run_phased(sys, hash, control, phase, state_fields, phases);
  if (!run.ok()) return run.error();

  // ---------------------------------------------------------------- measurement
  JobOutput out;
  v1::JobResult& r = out.result;
  r.set_kind(spec.kind());
  std::vector<std::string>& notes = out.notes;
  notes = model->notes;
  const Particles& pp = sys.particles();
  std::vector<Vec3> xs;
  std::vector<double> rs;
  double heap_mass = 0;
  for (std::size_t i = 0; i < pp.size(); ++i) {
    if (pp.inv_mass[i] == 0) continue;
    const Vec3& x = pp.x[i];
    // On the table and below the funnel: the heap (particles stuck in the funnel are not).
    if (x.z() < -pp.radius[i] - p.table_roughness() * d || x.z() > s.funnel_z0 - 0.5 * d) continue;
    if (std::hypot(x.x(), x.y()) > s.table_r + pp.radius[i]) continue;
    xs.push_back(x);
    rs.push_back(pp.radius[i]);
    heap_mass += pp.mass[i];
  }
  const analysis::RoundTable table{Vec3::Zero(), Vec3::UnitZ(), s.table_r};
  double angle = std::nan(""), spread = std::nan(""), porosity = std::nan(""), bulk = std::nan("");
  analysis::ReposeResult heap;
  bool have_heap = false;
  for (int sectors : {8, 6, 4}) {
    analysis::ReposeOptions ro;
    ro.sectors = sectors;
    auto rr = analysis::measure_repose_angle(xs, rs, table, ro);
    if (rr.ok()) {
      heap = *rr;
      have_heap = true;
      if (sectors != 8) notes.push_back("repose angle over " + std::to_string(sectors) + " sectors (8 had too few surface particles)");
      break;
    }
    if (sectors == 4) notes.push_back("no repose angle: " + rr.error().to_string());
  }
  if (have_heap) {
    angle = heap.mean_angle_deg;
    spread = heap.spread_deg;
    for (double margin : {2.0, 1.0, 0.5}) {
      analysis::HeapCoreOptions ho;
      ho.base_margin_diameters = margin;
      ho.surface_margin_diameters = margin;
      auto pk = analysis::heap_core_packing(xs, rs, p.density(), table, heap, ho);
      if (pk.ok()) {
        porosity = pk->packing.porosity;
        bulk = pk->bulk_density;
        if (margin != 2.0)
          notes.push_back("heap-core probe with margins of " + fmt(margin) + " diameters (the heap is too low for 2)");
        break;
      }
      if (margin == 0.5) notes.push_back("no heap-core porosity: " + pk.error().to_string());
    }
  }
  add_scalar(r, "repose_angle_deg", angle, "deg");
  add_scalar(r, "repose_angle_spread_deg", spread, "deg");
  add_scalar(r, "porosity", porosity, "1");
  add_scalar(r, "bulk_density_kg_m3", bulk, "kg/m^3");
  add_scalar(r, "heap_particles", double(xs.size()), "1");
  add_scalar(r, "heap_mass_g", heap_mass * 1e3, "g");
  add_scalar(r, "poured_particles", double(poured), "1");
  add_scalar(r, "fallen_mass_g", fallen_kg(s) * 1e3, "g");
  add_scalar(r, "pour_time_s", pour_end, "s");
  // What the pour point passed: less than pour_rate when it is full (it skips, never bursts).
  add_scalar(r, "pour_rate_achieved", pour_end > 0 ? double(poured) / pour_end : 0.0, "particles/s");
  add_scalar(r, "settle_time_s", settle_end - pour_end, "s");
  add_scalar(r, "funnel_removed_particles", double(funnel_removed), "1");
  const double at_rest_rel = kinetic_quantile_rel(kAtRestQuantile);
  const bool at_rest = ke_rel >= 0 && at_rest_rel < p.settle_kinetic_energy();
  add_scalar(r, "settled", at_rest ? 1.0 : 0.0, "1");
  add_scalar(r, "kinetic_energy_rel", kinetic_rel(), "1");
  add_scalar(r, "kinetic_energy_p95_rel", at_rest_rel, "1");
  add_scalar(r, "kinetic_energy_p99_rel", ke_rel, "1");
  add_scalar(r, "heap_apex_height_m", have_heap ? heap.mean_intercept : std::nan(""), "m");
  add_scalar(r, "coarse_grain_ratio", model->coarse_grain_ratio, "1");
  add_scalar(r, "bond_number", model->bond_number_pp, "1");
  add_scalar(r, "bond_number_wall", model->bond_number_pw, "1");
  std::vector<double> v;
  for (std::size_t k = 0; k < heap.sectors.size(); ++k) {
    const auto& sec = heap.sectors[k];
    v.insert(v.end(), {double(k), sec.angle_deg, sec.slope, sec.intercept, sec.r_squared, double(sec.surface_particles)});
  }
  add_series(r, "repose_sectors", {"sector", "angle_deg", "slope", "intercept_m", "r_squared", "surface_particles"}, v);
  add_series(r, "pour", {"time_s", "poured_particles", "fallen_g", "kinetic_energy_rel"}, pour_series);
  notes.push_back("table " + fmt(p.table_diameter() * 1e3) + " mm" +
                  (p.table_roughness() > 0 ? ", rough (random, depth " + fmt(p.table_roughness()) + " d)" : ", smooth") +
                  (s.rising_pour ? "; poured from a point kept " + fmt(p.pour_drop_diameters()) +
                                       " particle diameters above the heap's top (a funnel raised as the heap grows), no higher than " +
                                       fmt(p.funnel_height() * 1e3) + " mm; the heap's top under it ended at " + fmt(heap_top * 1e3) + " mm"
                                 : "; funnel outlet " + fmt(p.funnel_outlet_diameter() * 1e3) + " mm at " +
                                       fmt(p.funnel_height() * 1e3) + " mm above the table, top " +
                                       fmt(p.funnel_top_diameter() * 1e3) + " mm, walls 30 deg from vertical"));
  notes.push_back(std::to_string(funnel_removed) + " particles still in the " + (s.rising_pour ? "pour point" : "funnel") +
                  " when the pour stopped were taken away");
  notes.push_back("pour stopped at t = " + fmt(pour_end) + " s: " + stop_reason + "; settled to kinetic energy " +
                  fmt(ke_rel) + " m g d or less on 99 % of the particles at t = " + fmt(settle_end) + " s");
  if (stop_reason != kOverflowed)
    mark_not_a_measurement(out, std::string(kNotAMeasurement) + "the pour stopped because " + stop_reason +
                    ", not because the heap overflowed: the tester's angle is that of a heap covering its whole table (" +
                    (stop_reason.find("funnel") != std::string::npos ? "raise funnel_height"
                     : s.rising_pour ? "pour longer (sim_time) or allow more particles (max_particles)"
                                     : "widen funnel_outlet_diameter, pour longer (sim_time) or allow more particles (max_particles)") +
                    ")");
  if (!at_rest) {
    mark_not_a_measurement(out, "the heap did not reach the settling threshold within settle_time_max");
  } else if (!(ke_rel < p.settle_kinetic_energy())) {
    notes.push_back("at rest but for its fastest 1 % (particles swinging on adhesive contacts or rattling): " +
                    fmt(ke_rel) + " m g d at the 99 % quantile");
  }
  record_run(out, *run, sys);
  return out;
}


namespace {

Status validate_repose(v1::Params& p) {
  const Checker c(p);
  const double d = p.particle_diameter();
  DEM_CHECK(c.range("table_diameter", 4 * d, 1, false, "m (from 4 particle diameters)"));
  DEM_CHECK(c.range("funnel_outlet_diameter", 2 * d, p.table_diameter(), false,
                    "m (2 particle diameters to table_diameter)"));
  DEM_CHECK(c.range("funnel_top_diameter", p.funnel_outlet_diameter(), 1, true, "m (above funnel_outlet_diameter)"));
  DEM_CHECK(c.range("funnel_height", 2 * d, 2, false, "m"));
  DEM_CHECK(c.range("pour_rate", 0, 1e8, true, "particles/s"));
  if (!(p.max_particles() >= 10 && p.max_particles() <= 50000000))
    return invalid_argument("params.max_particles", "is " + std::to_string(p.max_particles()) +
                                                        "; it must lie in [10, 5e7]");
  DEM_CHECK(c.range("settle_kinetic_energy", 0, 1, true, "(kinetic energy per particle / m g d)"));
  DEM_CHECK(c.range("settle_time_max", 0, 100, true, "s"));
  DEM_CHECK(c.range("overflow_fraction", 0, 1, true, ""));
  DEM_CHECK(c.range("table_roughness", 0, 0.5, false, "particle diameters"));
  DEM_CHECK(c.range("pour_drop_diameters", 0, 100, false, "particle diameters (0 = the fixed funnel)"));
  return Status::Ok();
}

}  // namespace

const JobKindInfo& repose_kind() {
  static const JobKindInfo kKind{
      .kind = v1::REPOSE,
      .name = "repose",
      .params = ParamsGroup::kRepose,
      .preset_defaults =
          {// Poured from a point 3 d above the heap's top (docs/jobs.md, "repose"), no higher
           // than 120 mm: room for a 70 degree heap. The funnel (pour_drop_diameters = 0) has a
           // 10 d outlet: narrower, cohesive model particles arch in it.
           {"paper",
            {{"table_diameter", "0.08"}, {"funnel_outlet_diameter", "0.015"}, {"funnel_top_diameter", "0.03"},
             {"funnel_height", "0.12"}, {"pour_rate", "10000"}, {"max_particles", "60000"}, {"sim_time", "25"},
             {"settle_time_max", "1.5"}, {"pour_drop_diameters", "3"}}},
           // Poured from a point 3 d above the heap's top, no higher than 140 mm (room for a
           // 70 degree heap; one at Bo 21, mu_r 0.22 reached a 90 mm funnel at 62 deg). The
           // fixed funnel of before (18 mm = 6 d outlet, 90 mm up) discharged about 1 600
           // particles/s by Beverloo's law, below the pour rate, and arched at Bond numbers
           // 15-21: no heap of the emulator's first design overflowed its table in 2 s; a wide
           // one drops the stream 47 d onto the heap, which flattens cohesive heaps.
           {"quick",
            {{"table_diameter", "0.09"}, {"funnel_outlet_diameter", "0.03"}, {"funnel_top_diameter", "0.054"},
             // The pour point passes about 1 700 particles/s (pour_rate_achieved): a heap at Bo 21
             // overflowed the table after 3.95 s.
             {"funnel_height", "0.14"}, {"pour_rate", "4000"}, {"max_particles", "12000"}, {"sim_time", "6"},
             {"pour_drop_diameters", "3"},
             // A heap of spheres without rolling resistance creeps for long after the pour:
             // 0.5 s left all three quick seeds above a threshold on the mean kinetic energy
             // (2e-4 to 1.5e-3 m g d), 1.5 s settled one and brought the others to 1.3e-4 and
             // 2.4e-4 (the threshold is on the 99 % quantile since).
             {"settle_time_max", "1.5"}}},
           {"test",
            {{"table_diameter", "0.12"}, {"funnel_outlet_diameter", "0.03"}, {"funnel_top_diameter", "0.06"},
             {"funnel_height", "0.12"}, {"pour_rate", "2000"}, {"max_particles", "1500"}, {"sim_time", "1"},
             {"settle_time_max", "0.3"}, {"pour_drop_diameters", "3"}}}},
      .defaults = {{"settle_kinetic_energy", "1e-4"},
                   {"overflow_fraction", "0.5"},
                   {"table_roughness", "0.25"},
                   {"pour_drop_diameters", "0"},
                   {"skin", "0.15"}},
      .validate = validate_repose,
      .phases = {"pouring", "settling"},
      .results = {"repose_angle_deg", "repose_angle_spread_deg", "porosity", "bulk_density_kg_m3", "heap_particles",
                  "heap_mass_g", "poured_particles", "fallen_mass_g", "pour_time_s", "pour_rate_achieved",
                  "settle_time_s", "funnel_removed_particles", "settled", "kinetic_energy_rel",
                  "kinetic_energy_p95_rel", "kinetic_energy_p99_rel", "heap_apex_height_m", "coarse_grain_ratio",
                  "bond_number", "bond_number_wall"},
      .run = run_repose,
      .longest_sim_time = [](const v1::Params& p) { return p.sim_time() + p.settle_time_max(); },
      .most_particles = [](const v1::Params& p) { return double(p.max_particles()); },
  };
  return kKind;
}

}  // namespace dem::jobs::detail
