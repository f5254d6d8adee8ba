// short_feeder and long_feeder: the seed's screw feeders (Figure 1).
//
// Frame (the same as the peer LIGGGHTS deck, ../shared/bench/liggghts-feeder): barrel axis
// along +x through the origin, gravity -z. The barrel runs from the end cap at x = 0 to
// the open outlet at x = L_tot = hopper_length + feeder_length; the hopper (a box of
// hopper_length x hopper_width, open into the barrel's top) sits over x in [0,
// hopper_length] and rises hopper_height above the barrel top. The screw (helicoid flight
// on a shaft) runs the whole barrel and turns about +x at omega = 2 pi rps rpm_scale; its
// handedness is chosen so that it conveys toward +x (geom::ScrewFlight: turning by +alpha
// moves the flight surface by -c alpha with c = handedness p / 2 pi, so handedness -1).
//
// Phases: "filling" (fill_time, screw at rest): the barrel is pre-filled to
// prefill_fraction of its free volume (on a lattice, from the bottom up) and the hopper
// filled at random, both settling under gravity (a shortcut to steady state; 0 starts
// from an empty barrel, as the lab).
// "turning" (sim_time): the screw turns, the hopper is topped up at its top, particles
// leaving the barrel end fall into the outlet box and are weighed and removed.
// Measurements are sampled kSamplesPerWindow times per feed window and averaged over the
// steady part detected afterwards from the discharged mass.
#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>

#include "dem/analysis/analysis.hpp"
#include "injector.hpp"
#include "job_kinds.hpp"
#include "jobs_internal.hpp"
#include "model.hpp"
#include "phased_run.hpp"
#include "spec_checks.hpp"

namespace dem::jobs::detail {
namespace {

// Packings used to size the initial placement (monodisperse spheres): random sequential
// addition (the hopper) stays well below its jamming limit of about 0.38 at
// kPlacementSolidFraction, and a poured bed settles to about kSettledSolidFraction (random
// loose packing 0.55-0.60), the count the barrel's lattice pre-fill is asked for.
constexpr double kPlacementSolidFraction = 0.30;
constexpr double kSettledSolidFraction = 0.57;
constexpr int kPlacementAttempts = 30;
constexpr int kTopUpAttempts = 10;
// The hopper is topped up this often (model s); its top layer is refilled each time.
constexpr double kTopUpInterval = 2e-3;
constexpr int kSamplesPerWindow = 25;
// Random close packing of equal spheres: the densest a random bed gets, used for the
// geometric bound on alpha when the trough probe had no reading.
constexpr double kRandomClosePacking = 0.64;
// Largest hold-up drift over the feed windows, as a fraction of the feed rate, that still
// counts as steady (the hold-up of a steady feeder wanders by a few per cent with the
// flights' phase; a barrel still filling drifts by tens of per cent).
constexpr double kMaxHoldupDrift = 0.05;
constexpr double kMeshTile = 0.005;  // m, edge of the hopper-wall mesh tiles
constexpr int kHopperArcStrips = 48;

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

struct Geometry {
  double R = 0, r_o = 0, r_s = 0, pitch = 0, thick = 0;
  double L_h = 0, L = 0, L_tot = 0, hw = 0, H = 0, z_top = 0;
  double half_angle = 0;  // of the inlet window, from the top
  double d = 0;
  double free_area = 0;   // cross-section free of shaft and (on average) flight, m^2
};

Geometry make_geometry(const v1::Params& p) {
  Geometry g;
  g.R = 0.5 * p.barrel_diameter();
  g.r_o = 0.5 * p.flight_diameter();
  g.r_s = 0.5 * p.shaft_diameter();
  g.pitch = p.pitch();
  g.thick = p.flight_thickness();
  g.L_h = p.hopper_length();
  g.L = p.feeder_length();
  g.L_tot = g.L_h + g.L;
  g.hw = 0.5 * p.hopper_width();
  g.H = p.hopper_height();
  g.z_top = g.R + g.H;
  g.half_angle = std::asin(std::min(1.0, g.hw / g.R));
  g.d = p.particle_diameter();
  // The flight fills thickness/pitch of every axial line through it (it is periodic in x).
  g.free_area = kPi * (g.R * g.R - g.r_s * g.r_s) - kPi * (g.r_o * g.r_o - g.r_s * g.r_s) * g.thick / g.pitch;
  return g;
}

// Hopper walls as a mesh: the two side walls y = +-hw from where they meet the barrel up
// to the top, and the downstream wall x = L_h from the barrel's top surface up (strips
// uniform in angle, so the chord never strays more than R (1 - cos(dtheta/2)) from the
// barrel). The upstream wall is the end cap plane x = 0.
std::vector<geom::Triangle> hopper_triangles(const Geometry& g) {
  std::vector<geom::Triangle> t;
  auto quad = [&](const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
    t.push_back({a, b, c});
    t.push_back({a, c, d});
  };
  const double z_edge = std::sqrt(std::max(0.0, g.R * g.R - g.hw * g.hw));
  const int nx = std::max(1, int(std::ceil(g.L_h / kMeshTile)));
  const int nz = std::max(1, int(std::ceil((g.z_top - z_edge) / kMeshTile)));
  for (int s : {-1, 1})
    for (int i = 0; i < nx; ++i)
      for (int k = 0; k < nz; ++k) {
        const double xa = g.L_h * i / nx, xb = g.L_h * (i + 1) / nx;
        const double za = z_edge + (g.z_top - z_edge) * k / nz, zb = z_edge + (g.z_top - z_edge) * (k + 1) / nz;
        quad(Vec3(xa, s * g.hw, za), Vec3(xb, s * g.hw, za), Vec3(xb, s * g.hw, zb), Vec3(xa, s * g.hw, zb));
      }
  for (int j = 0; j < kHopperArcStrips; ++j) {
    const double ta = -g.half_angle + 2 * g.half_angle * j / kHopperArcStrips;
    const double tb = -g.half_angle + 2 * g.half_angle * (j + 1) / kHopperArcStrips;
    const double ya = g.R * std::sin(ta), za = g.R * std::cos(ta);
    const double yb = g.R * std::sin(tb), zb = g.R * std::cos(tb);
    const int m = std::max(1, int(std::ceil((g.z_top - std::min(za, zb)) / kMeshTile)));
    for (int k = 0; k < m; ++k) {
      const double fa = double(k) / m, fb = double(k + 1) / m;
      quad(Vec3(g.L_h, ya, za + (g.z_top - za) * fa), Vec3(g.L_h, yb, zb + (g.z_top - zb) * fa),
           Vec3(g.L_h, yb, zb + (g.z_top - zb) * fb), Vec3(g.L_h, ya, za + (g.z_top - za) * fb));
    }
  }
  return t;
}

struct Setup {
  std::unique_ptr<System> sys;
  Geometry g;
  int screw = -1, shaft = -1, shaft_end = -1;
  int outlet_end = -1, outlet_below = -1;
  std::vector<int> outlet_outside;  // beside and above the barrel, downstream of the hopper
  double omega = 0;
};

Result<Setup> build(const v1::Params& p, const Model& model, int threads) {
  Setup s;
  s.g = make_geometry(p);
  const Geometry& g = s.g;
  SystemConfig cfg = model.config;
  cfg.threads = threads;
  cfg.domain_lo = Vec3(-0.01, -g.R - 0.02, -g.R - 0.05);
  cfg.domain_hi = Vec3(g.L_tot + 0.05, g.R + 0.02, g.z_top + 0.03);
  auto sys = System::create(cfg);
  if (!sys.ok()) return sys.error();
  s.sys = std::move(*sys);
  System& y = *s.sys;
  s.omega = 2.0 * kPi * p.rps() * p.rpm_scale();

  auto add = [&](const std::string& name, auto shape_result, WallMotion motion = {}) -> Result<int> {
    if (!shape_result.ok()) return shape_result.error();
    return y.add_wall(Wall{name, *shape_result, motion});
  };
  const WallMotion rest{Vec3::Zero(), Vec3::UnitX(), 0.0};
  auto barrel = add("barrel", geom::InletBarrel::make(Vec3::Zero(), Vec3::UnitX(), g.R, 0.0, g.L_tot, Vec3::UnitZ(),
                                                      0.0, g.L_h, g.half_angle));
  if (!barrel.ok()) return barrel.error();
  auto cap = add("end_cap", geom::Plane::make(Vec3::Zero(), Vec3::UnitX()));
  if (!cap.ok()) return cap.error();
  auto hopper = add("hopper", geom::TriangleMesh::from_triangles(hopper_triangles(g), "hopper walls"));
  if (!hopper.ok()) return hopper.error();
  auto shaft = add("shaft", geom::CylinderOutside::make(Vec3::Zero(), Vec3::UnitX(), g.r_s, 0.0, g.L_tot), rest);
  if (!shaft.ok()) return shaft.error();
  auto screw = add("screw", geom::ScrewFlight::make(0.0, g.L_tot, g.r_s, g.r_o, g.pitch, g.thick, -1), rest);
  if (!screw.ok()) return screw.error();
  auto shaft_end = add("shaft_end", geom::Disk::make(Vec3(g.L_tot, 0, 0), Vec3::UnitX(), g.r_s), rest);
  if (!shaft_end.ok()) return shaft_end.error();
  s.shaft = *shaft;
  s.screw = *screw;
  s.shaft_end = *shaft_end;

  // The outlet: past the barrel end (one diameter, clear of its rim), and anything that
  // drops below the barrel there. Together they are the load cell.
  auto out_end = y.add_deletion_region({"outlet", Vec3(g.L_tot + g.d, cfg.domain_lo.y(), cfg.domain_lo.z()),
                                        Vec3(cfg.domain_hi.x(), cfg.domain_hi.y(), cfg.domain_hi.z())});
  if (!out_end.ok()) return out_end.error();
  auto out_below = y.add_deletion_region({"outlet_below", Vec3(g.L_tot, cfg.domain_lo.y(), cfg.domain_lo.z()),
                                          Vec3(cfg.domain_hi.x(), cfg.domain_hi.y(), -g.R - g.d)});
  if (!out_below.ok()) return out_below.error();
  s.outlet_end = *out_end;
  s.outlet_below = *out_below;
  // A particle the screw throws out of the open end can come back over the barrel's
  // outside. The barrel is the inside of a cylinder, solid beyond (a half-space, so that
  // nothing tunnels out of it): a particle landing on its outside would sit deep inside
  // that solid and blow up. Whatever is beside or above the barrel downstream of the hopper
  // has left the feeder and is weighed with the rest, one diameter before it could touch.
  const double clear = g.R + g.d;
  const std::pair<Vec3, Vec3> outside[] = {
      {Vec3(g.L_h, cfg.domain_lo.y(), clear), cfg.domain_hi},
      {Vec3(g.L_h, clear, cfg.domain_lo.z()), cfg.domain_hi},
      {Vec3(g.L_h, cfg.domain_lo.y(), cfg.domain_lo.z()), Vec3(cfg.domain_hi.x(), -clear, cfg.domain_hi.z())}};
  for (const auto& [lo, hi] : outside) {
    auto id = y.add_deletion_region({"outlet_outside", lo, hi});
    if (!id.ok()) return id.error();
    s.outlet_outside.push_back(*id);
  }
  return s;
}

double discharged_kg(const Setup& s) {
  double m = 0;
  std::vector<int> ids = {s.outlet_end, s.outlet_below};
  ids.insert(ids.end(), s.outlet_outside.begin(), s.outlet_outside.end());
  for (int id : ids) {
    const auto& log = s.sys->deletion_log(id);
    if (!log.empty()) m += log.back().mass;
  }
  return m;
}

// One measurement of the barrel's contents.
struct Sample {
  double t = 0;             // since the screw started, s
  double discharged = 0;    // kg since the screw started
  double torque = 0;        // mean drive torque over the interval before, N m
  double holdup = 0;        // kg in the conveying section
  double holdup_total = 0;  // kg in the whole barrel (inlet section too)
  double porosity = -1;     // trough probe; -1 when the probe held nothing
  std::vector<double> pitch_mass;  // kg per whole pitch of the conveying section
  double particles = 0;
};

void to_json(nlohmann::json& j, const Sample& s) {
  j = {{"t", s.t},   {"m", s.discharged},          {"tq", s.torque}, {"h", s.holdup}, {"ht", s.holdup_total},
       {"por", s.porosity}, {"pm", s.pitch_mass}, {"n", s.particles}};
}
void from_json(const nlohmann::json& j, Sample& s) {
  s.t = j.at("t");
  s.discharged = j.at("m");
  s.torque = j.at("tq");
  s.holdup = j.at("h");
  s.holdup_total = j.at("ht");
  s.porosity = j.at("por");
  s.pitch_mass = j.at("pm").get<std::vector<double>>();
  s.particles = j.at("n");
}

// The hold-up's drift over the samples from t_from on, as a fraction of the discharge
// rate over the same samples (mass balance: 0 at steady state); NaN when nothing left.
double holdup_drift_since(const std::vector<Sample>& samples, double t_from) {
  std::vector<double> t, held, out;
  for (const Sample& x : samples)
    if (x.t + 1e-12 >= t_from) {
      t.push_back(x.t);
      held.push_back(x.holdup);
      out.push_back(x.discharged);
    }
  if (t.size() < 3) return std::nan("");
  auto held_fit = analysis::fit_line(t, held);
  auto out_fit = analysis::fit_line(t, out);
  if (!held_fit.ok() || !out_fit.ok() || !(out_fit->slope > 0)) return std::nan("");
  return held_fit->slope / out_fit->slope;
}

// The trough probe: a box under the shaft spanning whole pitches in the middle of the
// conveying section, inside the barrel; the flight fills thickness/pitch of it in the
// annulus r_s..r_o, whatever its angle (see make_geometry).
struct Probe {
  analysis::Box box;
  double free_volume = 0;
};

Probe make_probe(const Geometry& g) {
  Probe pr;
  const int whole = int(std::floor(g.L / g.pitch));
  const int k = std::max(1, whole - 2);
  const double x0 = g.L_h + (whole >= 3 ? g.pitch : 0.0);
  double a = std::min(g.r_s, 0.6 * g.R);
  const double z1 = -g.r_s;
  const double z0 = -std::sqrt(std::max(0.0, g.R * g.R - a * a));
  pr.box.lo = Vec3(x0, -a, z0);
  pr.box.hi = Vec3(x0 + k * g.pitch, a, z1);
  const double len = k * g.pitch;
  const double flight_area = analysis::disk_rectangle_intersection_area(g.r_o, -a, a, z0, z1) -
                             analysis::disk_rectangle_intersection_area(g.r_s, -a, a, z0, z1);
  pr.free_volume = pr.box.volume() - flight_area * len * g.thick / g.pitch;
  return pr;
}

Sample measure(const Setup& s, const Probe& probe, double density) {
  const Geometry& g = s.g;
  const Particles& p = s.sys->particles();
  std::vector<Vec3> xs;
  std::vector<double> rs, ms;
  xs.reserve(p.size());
  rs.reserve(p.size());
  ms.reserve(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.inv_mass[i] == 0) continue;
    // In the barrel: not in the hopper above it, not falling past the outlet.
    const double rho2 = p.x[i].y() * p.x[i].y() + p.x[i].z() * p.x[i].z();
    if (p.x[i].x() > g.L_tot || rho2 > g.R * g.R) continue;
    xs.push_back(p.x[i]);
    rs.push_back(p.radius[i]);
    ms.push_back(p.mass[i]);
  }
  (void)density;
  Sample out;
  out.particles = double(s.sys->live_particles());
  const analysis::AxialFrame frame{Vec3::Zero(), Vec3::UnitX()};
  if (auto h = analysis::hold_up(xs, ms, frame, g.L_h, g.L_tot); h.ok()) out.holdup = h->mass_kg;
  if (auto h = analysis::hold_up(xs, ms, frame, 0.0, g.L_tot); h.ok()) out.holdup_total = h->mass_kg;
  if (auto bins = analysis::fill_per_pitch(xs, ms, frame, g.pitch, g.L_h, g.L_tot); bins.ok())
    for (const auto& b : *bins) out.pitch_mass.push_back(b.mass_kg);
  if (!xs.empty())
    if (auto pk = analysis::solid_fraction_in_box(xs, rs, probe.box); pk.ok() && probe.free_volume > 0)
      out.porosity = 1.0 - pk->solid_volume / probe.free_volume;
  return out;
}

}  // namespace

Result<JobOutput> run_feeder(const v1::JobSpec& spec, const RunControl& control) {
  const v1::Params& p = spec.params();
  auto model = make_model(p);
  if (!model.ok()) return model.error();
  auto setup = build(p, *model, control.threads);
  if (!setup.ok()) return setup.error();
  Setup& s = *setup;
  System& sys = *s.sys;
  const Geometry& g = s.g;
  const double dt = sys.config().dt;
  const double window_model = p.feed_window() / p.rpm_scale();  // the seed's 5 physical s
  const double sample_dt = std::max(dt, window_model / kSamplesPerWindow);
  const double fill_time = p.fill_time();
  // The planned end; a run whose hold-up still drifts over its last steady_windows feed
  // windows there adds one window at a time, at most max_extra_windows of them.
  double t_end = fill_time + p.sim_time();
  const int max_extra = int(p.max_extra_windows());
  const Probe probe = make_probe(g);
  const double v_p = sphere_volume(model->diameter);
  const std::string hash = spec_hash(spec);

  // The hopper's top layer, refilled every kTopUpInterval.
  const double layer = std::min(g.H, std::max(3.0 * g.d, 0.3 * g.H));
  InjectionRegion top;
  top.lo = Vec3(0.0, -g.hw, g.z_top - layer);
  top.hi = Vec3(g.L_h, g.hw, g.z_top);
  Injector topup(top, model->size, Vec3(0, 0, -0.3), spec.seed() * 3 + 1);
  const int topup_count = int(std::ceil(g.L_h * 2 * g.hw * layer * kPlacementSolidFraction / v_p));

  // Job state (what the System checkpoint does not hold).
  std::string phase = "filling";
  double t_screw = fill_time, m0 = 0, next_topup = 0, next_sample = 0;
  double torque_sum = 0;
  std::int64_t torque_steps = 0;
  double prefill_asked = 0, prefill_placed = 0;  // particles
  std::int64_t extra_windows = 0;
  std::vector<Sample> samples;

  // The job's own state, saved to and restored from the checkpoint by this one list.
  auto state_fields = [&](auto&& field) {
    field("t_screw", t_screw);
    field("m0", m0);
    field("next_topup", next_topup);
    field("next_sample", next_sample);
    field("torque_sum", torque_sum);
    field("torque_steps", torque_steps);
    field("prefill_asked", prefill_asked);
    field("prefill_placed", prefill_placed);
    field("extra_windows", extra_windows);
    field("topup_rng", topup);
    field("samples", samples);
  };
  JobPhases phases;
  phases.resumed = [&] {
    if (phase == "turning")
      for (int w : {s.screw, s.shaft, s.shaft_end}) sys.set_wall_angular_velocity(w, s.omega);
    t_end += double(extra_windows) * window_model;  // a resumed run that had run on
  };
  phases.fresh_start = [&] {
    // Pre-fill the barrel from the bottom up on a lattice (dense enough for the fill a
    // running feeder keeps), and fill the hopper at random, clear of the walls.
    const double prefill_n = p.prefill_fraction() * g.free_area * g.L_tot * kSettledSolidFraction / v_p;
    if (prefill_n >= 1) {
      InjectionRegion bar;
      bar.kind = InjectionRegion::Kind::kCylinderX;
      bar.lo = Vec3(0.0, 0, 0);
      bar.hi = Vec3(g.L_tot, 0, 0);
      bar.radius = g.R;
      bar.inner_radius = g.r_s;
      Injector pre(bar, model->size, Vec3::Zero(), spec.seed() * 3 + 2);
      prefill_asked = double(int(prefill_n));
      prefill_placed = pre.inject_lattice(sys, int(prefill_n), true);
    }
    InjectionRegion hop;
    hop.lo = Vec3(0.0, -g.hw, 0.0);
    hop.hi = Vec3(g.L_h, g.hw, g.z_top);
    Injector fill(hop, model->size, Vec3(0, 0, -0.3), spec.seed() * 3 + 3);
    fill.inject(sys, int(g.L_h * 2 * g.hw * g.z_top * kPlacementSolidFraction / v_p), kPlacementAttempts, true);
  };
  phases.sim_end = [&] { return t_end; };
  // The screw and shaft turn only after the fill: still while the hopper fills.
  phases.start = [&](StepGuard& guard) { guard.set_turning_walls({s.screw, s.shaft, s.shaft_end}); };
  auto torque_now = [&]() {
    return -(sys.wall_load(s.screw).axial_torque + sys.wall_load(s.shaft).axial_torque +
             sys.wall_load(s.shaft_end).axial_torque);
  };
  auto take_sample = [&]() {
    Sample x = measure(s, probe, p.density());
    x.t = sys.time() - t_screw;
    x.discharged = discharged_kg(s) - m0;
    x.torque = torque_steps > 0 ? torque_sum / double(torque_steps) : 0.0;
    torque_sum = 0;
    torque_steps = 0;
    samples.push_back(std::move(x));
  };
  const double measured_span = p.steady_windows() * window_model;
  phases.before_step = [&](StepGuard& guard) {
    if (sys.time() >= t_end - 0.5 * dt) {
      if (phase != "turning" || extra_windows >= max_extra) return false;
      const double t_now = sys.time() - t_screw;
      if (t_now > samples.back().t + 0.5 * dt) take_sample();
      const double drift = holdup_drift_since(samples, t_now - measured_span);
      if (!(std::abs(drift) > kMaxHoldupDrift)) return false;  // steady, or nothing discharged
      ++extra_windows;
      t_end += window_model;
      guard.set_sim_end(t_end);
    }
    if (phase == "filling" && sys.time() >= fill_time - 0.5 * dt) {
      for (int w : {s.screw, s.shaft, s.shaft_end}) sys.set_wall_angular_velocity(w, s.omega);
      phase = "turning";
      guard.set_phase(phase);
      t_screw = sys.time();
      m0 = discharged_kg(s);
      Sample first = measure(s, probe, p.density());
      first.t = 0;
      first.discharged = 0;
      samples.push_back(first);
      next_sample = t_screw + sample_dt;
    }
    if (sys.time() >= next_topup - 0.5 * dt) {
      topup.inject(sys, topup_count, kTopUpAttempts, false);
      next_topup += kTopUpInterval;
    }
    return true;
  };
  phases.after_step = [&] {
    if (phase == "turning") {
      torque_sum += torque_now();
      ++torque_steps;
      if (sys.time() >= next_sample - 0.5 * dt) {
        take_sample();
        next_sample += sample_dt;
      }
    }
  };
  // A last sample at the very end, so that the last whole window (which ends there) is
  // measured, not cut short by the sampling interval.
  phases.finish = [&] {
    if (phase == "turning" && !samples.empty() && sys.time() - t_screw > samples.back().t + 0.5 * dt) take_sample();
  };
  auto run = run_phased(sys, hash, control, phase, state_fields, phases);
  if (!run.ok()) return run.error();

  // ---------------------------------------------------------------- analysis
  JobOutput out;
  v1::JobResult& r = out.result;
  r.set_kind(spec.kind());
  std::vector<std::string>& notes = out.notes;
  notes = model->notes;
  std::vector<double> ts, ms;
  for (const Sample& x : samples) {
    ts.push_back(x.t);
    ms.push_back(x.discharged);
  }
  double x_model = 0, x_se = 0, steady_start = 0;
  int windows = 0;
  std::vector<analysis::FeedWindow> window_list;
  const double total = ms.empty() ? 0.0 : ms.back();
  if (samples.size() < 3 || total <= 0) {
    mark_not_a_measurement(out, total <= 0 ? "nothing was discharged: feed rate 0" : "too few samples for a feed rate");
    x_se = std::nan("");
  } else {
    analysis::FeedRateOptions fo;
    fo.window = window_model;
    // The windows start after transient_revolutions at the earliest: a start-up shorter
    // than a window (the first turn of a barrel pre-filled to its steady fill) is too
    // short for the detection to see and would enter the first window.
    // (One step early: the run ends within half a step of its planned end, and the
    // windows planned after the start-up must still fit whole.)
    // A run that ran on measures its last windows: the ones before drifted.
    fo.earliest_start = p.transient_revolutions() / (p.rps() * p.rpm_scale()) + double(extra_windows) * window_model - dt;
    auto fr = analysis::measure_feed_rate(ts, ms, fo);
    if (fr.ok()) {
      x_model = fr->rate_g_per_s;
      x_se = fr->std_error_g_per_s;
      steady_start = fr->steady_start;
      windows = fr->window_count;
      window_list = fr->windows;
      if (!fr->note.empty()) notes.push_back("feed rate: " + fr->note);
    } else {
      // No steady part found: the slope of the second half, said so.
      const std::size_t h = ts.size() / 2;
      auto fit = analysis::fit_line(std::span(ts).subspan(h), std::span(ms).subspan(h));
      if (!fit.ok()) return fit.error();
      x_model = fit->slope * 1e3;
      x_se = fit->slope_std_error * 1e3;
      steady_start = ts[h];
      mark_not_a_measurement(out, "no steady state detected (" + fr.error().message +
                                      "); feed rate from the regression over the second half of the run (estimated)");
    }
  }
  // Steady averages.
  std::vector<double> tq, hold, hold_tot, por, np;
  std::vector<double> pitch_mass;
  int pitch_n = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const Sample& x = samples[k];
    if (x.t + 1e-12 < steady_start) continue;
    if (k > 0) tq.push_back(x.torque);
    hold.push_back(x.holdup);
    hold_tot.push_back(x.holdup_total);
    if (x.porosity >= 0) por.push_back(x.porosity);
    np.push_back(x.particles);
    if (pitch_mass.empty()) pitch_mass.assign(x.pitch_mass.size(), 0.0);
    if (x.pitch_mass.size() == pitch_mass.size()) {
      for (std::size_t b = 0; b < pitch_mass.size(); ++b) pitch_mass[b] += x.pitch_mass[b];
      ++pitch_n;
    }
  }
  for (double& v : pitch_mass) v /= std::max(1, pitch_n);
  auto mean_or_nan = [](const std::vector<double>& v) { return v.empty() ? std::nan("") : analysis::mean(v); };
  const double porosity = mean_or_nan(por);
  const double solid = std::isfinite(porosity) ? 1.0 - porosity : std::nan("");
  const double rho_b = std::isfinite(solid) ? solid * p.density() : std::nan("");
  const double torque = mean_or_nan(tq);
  const double feed = x_model / p.rpm_scale();  // physical-equivalent g/s, reading (a)
  const double feed_se = x_se / p.rpm_scale();
  const double alpha = feed / p.rps();
  const double annulus = 0.25 * kPi * (p.barrel_diameter() * p.barrel_diameter() - p.shaft_diameter() * p.shaft_diameter());
  const double rho_bound = std::isfinite(rho_b) ? rho_b : kRandomClosePacking * p.density();
  const double bound = rho_bound * annulus * g.pitch * 1e3;  // g/rev
  const double froude = s.omega * s.omega * g.r_o / kGravity;
  const double pitch_free = g.free_area * g.pitch;
  double fill_mean = 0;
  for (double m : pitch_mass) fill_mean += m;
  fill_mean = pitch_mass.empty() ? std::nan("") : fill_mean / double(pitch_mass.size());
  const double fill_solid = fill_mean / (p.density() * pitch_free);  // solid fraction of the free pitch volume

  // Mass balance: at steady state the hold-up stays put. A discharge rate that looks
  // steady while the hold-up still grows (a long barrel filling from the inlet, its fill
  // front not yet at the outlet) is the rate of a transient, whatever the windows say.
  // Over the last steady_windows windows, as the run judged it when it decided to stop.
  const double drift = samples.empty() ? std::nan("") : holdup_drift_since(samples, samples.back().t - measured_span);
  if (std::isfinite(drift) && std::abs(drift) > kMaxHoldupDrift) {
    mark_not_a_measurement(out, "NOT AT STEADY STATE: over the feed windows the hold-up " +
                    std::string(drift > 0 ? "grew" : "fell") + " at " + fmt(std::abs(drift) * 100) +
                    " % of the feed rate (mass balance: at steady state it stays put) after " +
                    std::to_string(extra_windows) + " extra feed windows (max_extra_windows " + fmt(p.max_extra_windows()) +
                    "); alpha is that of a transient; allow more (max_extra_windows, transient_revolutions) or "
                    "pre-fill closer to the steady fill (prefill_fraction)");
  }

  add_scalar(r, "feed_rate_g_s", feed, "g/s");
  add_scalar(r, "feed_rate_stderr_g_s", feed_se, "g/s");
  add_scalar(r, "alpha_g_per_rev", alpha, "g/rev");
  add_scalar(r, "alpha_stderr_g_per_rev", feed_se / p.rps(), "g/rev");
  add_scalar(r, "holdup_g", mean_or_nan(hold) * 1e3, "g");
  add_scalar(r, "holdup_total_g", mean_or_nan(hold_tot) * 1e3, "g");
  add_scalar(r, "holdup_drift_fraction", drift, "1");
  add_scalar(r, "extra_windows", double(extra_windows), "1");
  add_scalar(r, "prefill_placed_fraction", prefill_asked > 0 ? prefill_placed / prefill_asked : 1.0, "1");  // 0 of 0: all
  add_scalar(r, "fill_per_pitch_g", fill_mean * 1e3, "g");
  add_scalar(r, "fill_solid_fraction", fill_solid, "1");
  add_scalar(r, "fill_degree", std::isfinite(solid) ? fill_solid / solid : std::nan(""), "1");
  add_scalar(r, "porosity", porosity, "1");
  add_scalar(r, "bulk_density_kg_m3", rho_b, "kg/m^3");
  add_scalar(r, "torque_n_m", torque, "N m");
  add_scalar(r, "power_w", torque * s.omega, "W");
  add_scalar(r, "froude", froude, "1");
  add_scalar(r, "model_feed_rate_g_s", x_model, "g/s");
  add_scalar(r, "model_rps", p.rps() * p.rpm_scale(), "rev/s");
  add_scalar(r, "omega_rad_s", s.omega, "rad/s");
  add_scalar(r, "steady_start_s", steady_start, "s");
  add_scalar(r, "steady_start_rev", steady_start * p.rps() * p.rpm_scale(), "rev");
  add_scalar(r, "feed_windows", windows, "1");
  add_scalar(r, "discharged_g", total * 1e3, "g");
  add_scalar(r, "alpha_geometric_bound_g_per_rev", bound, "g/rev");
  add_scalar(r, "volumetric_efficiency", alpha / bound, "1");
  add_scalar(r, "mean_particles", mean_or_nan(np), "1");
  add_scalar(r, "coarse_grain_ratio", model->coarse_grain_ratio, "1");
  add_scalar(r, "bond_number", model->bond_number_pp, "1");
  add_scalar(r, "bond_number_wall", model->bond_number_pw, "1");

  std::vector<double> v;
  for (const Sample& x : samples) v.insert(v.end(), {x.t, x.t * p.rpm_scale(), x.discharged * 1e3});
  add_series(r, "discharged_mass", {"time_s", "physical_time_s", "mass_g"}, v);
  v.clear();
  for (const auto& w : window_list) v.insert(v.end(), {w.t_begin, w.t_end, w.rate_g_per_s / p.rpm_scale()});
  add_series(r, "feed_windows", {"t_begin_s", "t_end_s", "feed_rate_g_s"}, v);
  v.clear();
  for (std::size_t k = 1; k < samples.size(); ++k) v.insert(v.end(), {samples[k].t, samples[k].torque});
  add_series(r, "torque", {"time_s", "torque_n_m"}, v);
  v.clear();
  for (const Sample& x : samples) v.insert(v.end(), {x.t, x.holdup * 1e3, x.holdup_total * 1e3, x.particles});
  add_series(r, "holdup", {"time_s", "holdup_g", "holdup_total_g", "particles"}, v);
  v.clear();
  for (const Sample& x : samples) v.insert(v.end(), {x.t, x.porosity >= 0 ? x.porosity : std::nan("")});
  add_series(r, "trough_porosity", {"time_s", "porosity"}, v);
  v.clear();
  for (std::size_t b = 0; b < pitch_mass.size(); ++b)
    v.insert(v.end(), {g.L_h + b * g.pitch, g.L_h + (b + 1) * g.pitch, pitch_mass[b] * 1e3,
                       pitch_mass[b] / (p.density() * pitch_free)});
  add_series(r, "fill_per_pitch", {"x_begin_m", "x_end_m", "mass_g", "solid_fraction_of_free_volume"}, v);

  notes.push_back("screw at " + fmt(p.rps() * p.rpm_scale()) + " rev/s in the model = rpm_scale " + fmt(p.rpm_scale()) +
                  " x rps " + fmt(p.rps()) + "; Froude number omega^2 r/g = " + fmt(froude) +
                  " (r = flight radius); feed_rate_g_s = model rate / rpm_scale (reading (a): alpha = X/N carries over)");
  notes.push_back("sim_time " + fmt(p.sim_time()) + " s with the screw turning, after fill_time " + fmt(fill_time) +
                  " s at rest; barrel pre-filled to " + fmt(p.prefill_fraction()) +
                  " of its free volume (a shortcut to steady state)");
  if (prefill_asked > 0 && prefill_placed < 0.98 * prefill_asked)
    notes.push_back("the pre-fill placed " + fmt(prefill_placed) + " of the " + fmt(prefill_asked) +
                    " particles prefill_fraction asks for: the barrel's lattice sites clear of the screw hold no more");
  notes.push_back("feed windows of " + fmt(p.feed_window()) + " physical s = " + fmt(window_model) +
                  " model s; steady state detected from " + fmt(steady_start) + " s after the screw started");
  notes.push_back("porosity and bulk_density_kg_m3: trough probe x in [" + fmt(probe.box.lo.x()) + ", " +
                  fmt(probe.box.hi.x()) + "] m under the shaft, flight volume (thickness/pitch of the annulus) removed");
  if (!std::isfinite(rho_b))
    notes.push_back("alpha_geometric_bound_g_per_rev uses random close packing 0.64 (estimated): the trough probe was empty");
  if (sys.stats().lost_particles > 0)
    notes.push_back(std::to_string(sys.stats().lost_particles) + " particles left the domain outside the outlet");
  record_run(out, *run, sys);
  return out;
}


namespace {

Status validate_feeder(v1::Params& p) {
  const Checker c(p);
  const double d = p.particle_diameter();
  DEM_CHECK(c.range("rps", 0, 10, true, "rev/s"));
  DEM_CHECK(c.range("rpm_scale", 0, 1000, true, ""));
  DEM_CHECK(c.range("barrel_diameter", 0, 0.5, true, "m"));
  DEM_CHECK(c.range("flight_diameter", 0, p.barrel_diameter(), true, "m (at most barrel_diameter)"));
  DEM_CHECK(c.range("shaft_diameter", 0, p.flight_diameter(), true, "m (below flight_diameter)"));
  if (p.shaft_diameter() >= p.flight_diameter())
    return invalid_argument("params.shaft_diameter", "must be smaller than flight_diameter");
  DEM_CHECK(c.range("feeder_length", 0, 10, true, "m"));
  DEM_CHECK(c.range("pitch", 0, p.feeder_length(), true, "m (at most feeder_length)"));
  DEM_CHECK(c.range("flight_thickness", 0, 0.5 * p.pitch(), true, "m (at most half the pitch)"));
  if (p.pitch() - p.flight_thickness() <= d)
    return invalid_argument("params.pitch", "the gap between flight turns (pitch - flight_thickness = " +
                                                num(p.pitch() - p.flight_thickness()) +
                                                " m) must exceed the particle diameter " + num(d) + " m");
  if (0.5 * (p.barrel_diameter() - p.shaft_diameter()) <= d)
    return invalid_argument("params.particle_diameter",
                            "particles must fit between shaft and barrel ((barrel_diameter - shaft_diameter)/2 = " +
                                num(0.5 * (p.barrel_diameter() - p.shaft_diameter())) + " m)");
  DEM_CHECK(c.range("hopper_length", 2 * d, p.feeder_length(), false, "m (2 particle diameters to feeder_length)"));
  DEM_CHECK(c.range("hopper_width", 2 * d, p.barrel_diameter(), false, "m (2 particle diameters to barrel_diameter)"));
  DEM_CHECK(c.range("hopper_height", 2 * d, 1, false, "m (from 2 particle diameters)"));
  DEM_CHECK(c.range("feed_window", 0, 1000, true, "physical s"));
  DEM_CHECK(c.range("fill_time", 0, 100, false, "s"));
  DEM_CHECK(c.range("prefill_fraction", 0, 0.9, false, ""));
  DEM_CHECK(c.range("transient_revolutions", 0, 1e4, false, "rev"));
  DEM_CHECK(c.range("steady_windows", 1, 1e3, false, "windows"));
  DEM_CHECK(c.range("max_extra_windows", 0, 1e3, false, "windows"));
  if (p.max_extra_windows() != std::floor(p.max_extra_windows()))
    return invalid_argument("params.max_extra_windows", "is " + num(p.max_extra_windows()) + "; it must be a whole number");
  if (!is_set(p, "sim_time")) {
    // Long enough for the start-up and then the asked-for number of feed windows.
    const double model_rps = p.rps() * p.rpm_scale();
    p.set_sim_time(p.transient_revolutions() / model_rps + p.steady_windows() * p.feed_window() / p.rpm_scale());
  }
  return Status::Ok();
}

// The barrel annulus (hopper to outlet) and the hopper, at random close packing.
double feeder_most_particles(const v1::Params& p) {
  const double d = p.particle_diameter();
  const double annulus = 0.25 * kPi * (p.barrel_diameter() * p.barrel_diameter() - p.shaft_diameter() * p.shaft_diameter());
  const double volume = annulus * (p.hopper_length() + p.feeder_length()) +
                        p.hopper_length() * p.hopper_width() * (p.hopper_height() + p.barrel_diameter());
  return kRandomClosePacking * volume / (kPi / 6.0 * d * d * d);
}

// The short and the long feeder differ in their preset values only.
JobKindInfo feeder_kind(v1::JobKind kind, const char* name, std::vector<PresetDefaults> preset_defaults) {
  return JobKindInfo{
      .kind = kind,
      .name = name,
      .params = ParamsGroup::kFeeder,
      .preset_defaults = std::move(preset_defaults),
      // The seed's feeders (Figure 1, Table 1) and the dimensions the seed does not give.
      .defaults = {{"rps", "0.8"},
                   {"rpm_scale", "33"},
                   {"pitch", "0.03"},
                   {"flight_thickness", "0.002"},
                   {"barrel_diameter", "0.045"},
                   {"flight_diameter", "0.035"},
                   {"shaft_diameter", "0.018"},
                   {"hopper_length", "0.06"},
                   {"hopper_width", "0.045"},
                   {"hopper_height", "0.03"},
                   {"feed_window", "5"},
                   // The turning screw moves particles fast: a wider skin rebuilds the lists less often
                   // (quick short feeder, 2 threads: skin 0.15 -> 117 s, 0.25 -> 100 s, 0.4 -> 103 s).
                   {"skin", "0.25"}},
      .validate = validate_feeder,
      .phases = {"filling", "turning"},
      .results = {"feed_rate_g_s", "feed_rate_stderr_g_s", "alpha_g_per_rev", "alpha_stderr_g_per_rev", "holdup_g",
                  "holdup_total_g", "holdup_drift_fraction", "extra_windows", "prefill_placed_fraction",
                  "fill_per_pitch_g", "fill_solid_fraction", "fill_degree", "porosity", "bulk_density_kg_m3",
                  "torque_n_m", "power_w", "froude", "model_feed_rate_g_s", "model_rps", "omega_rad_s",
                  "steady_start_s", "steady_start_rev", "feed_windows", "discharged_g",
                  "alpha_geometric_bound_g_per_rev", "volumetric_efficiency", "mean_particles",
                  "coarse_grain_ratio", "bond_number", "bond_number_wall"},
      .run = run_feeder,
      // The fill, sim_time and every extra window the job may add.
      .longest_sim_time = [](const v1::Params& p) {
        return p.fill_time() + p.sim_time() + p.max_extra_windows() * p.feed_window() / p.rpm_scale();
      },
      .most_particles = feeder_most_particles,
  };
}

}  // namespace

const JobKindInfo& short_feeder_kind() {
  static const JobKindInfo kKind = feeder_kind(
      v1::SHORT_FEEDER, "short_feeder",
      {{"paper",
        {{"feeder_length", "0.215"}, {"fill_time", "0.08"}, {"prefill_fraction", "0.6"},
         {"transient_revolutions", "12"}, {"steady_windows", "4"}, {"max_extra_windows", "4"}}},
       {"quick",
        {{"feeder_length", "0.215"}, {"fill_time", "0.08"}, {"prefill_fraction", "0.6"},
         {"transient_revolutions", "9"}, {"steady_windows", "3"}, {"max_extra_windows", "8"}}},
       {"test",
        {{"feeder_length", "0.215"}, {"fill_time", "0.04"}, {"prefill_fraction", "0.6"},
         {"transient_revolutions", "2"}, {"steady_windows", "2"}, {"feed_window", "2"}, {"max_extra_windows", "0"}}}});
  return kKind;
}

const JobKindInfo& long_feeder_kind() {
  static const JobKindInfo kKind = feeder_kind(
      v1::LONG_FEEDER, "long_feeder",
      {{"paper",
        {{"feeder_length", "1.155"}, {"fill_time", "0.08"}, {"prefill_fraction", "0.6"},
         {"transient_revolutions", "8"}, {"steady_windows", "4"}, {"max_extra_windows", "4"}}},
       {"quick",
        {{"feeder_length", "1.155"}, {"fill_time", "0.04"}, {"prefill_fraction", "0.6"},
         {"transient_revolutions", "2"}, {"steady_windows", "3"}, {"max_extra_windows", "4"}}},
       {"test",
        {{"feeder_length", "1.155"}, {"fill_time", "0.04"}, {"prefill_fraction", "0.6"},
         {"transient_revolutions", "2"}, {"steady_windows", "2"}, {"feed_window", "2"}, {"max_extra_windows", "0"}}}});
  return kKind;
}

}  // namespace dem::jobs::detail
