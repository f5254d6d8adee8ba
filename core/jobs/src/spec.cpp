// Presets, validation and the canonical form of a job spec.
//
// resolve_spec: preset values fill every unset field (docs/jobs.md lists them), then every
// field the job uses is checked and an error names it ("params.rps") with the allowed
// range. A field that the job kind does not use is refused rather than ignored, so that a
// typo'd sweep axis cannot silently change nothing.
#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <set>
#include <sstream>

#include "dem/jobs/params_text.hpp"
#include "dem/jobs/run_job.hpp"
#include "dem/jobs/sha256.hpp"

#include "dem/code_version.h"  // generated at build time: DEM_CODE_VERSION
#include "dem/physics_version.hpp"

namespace dem::jobs {
namespace {

namespace pb = google::protobuf;

struct Default {
  const char* name;
  const char* value;
};

// The seed's Table 1 and the model terms switched off (docs/jobs.md, "Common").
constexpr Default kCommon[] = {
    {"density", "1521"},
    {"spring_constant", "7000"},
    {"tangential_stiffness_ratio", "0.2857142857142857"},  // 2/7
    {"tangential_damping_ratio", "0.2857142857142857"},  // 2/7: the normal damping ratio (core/include/dem/contact/params.hpp)
    {"restitution", "0.1"},
    {"friction_pp", "0.36"},
    {"friction_pw", "0.7"},
    {"limit_force", "true"},  // the dashpot never pulls (docs/physics.md: why)
    {"adhesion_force", "0"},
    {"rolling_friction", "0"},
    {"rolling_model", "epsd"},
    {"rolling_damping", "0.3"},
    {"liquid_bridge_volume", "0"},
    {"surface_tension", "0.072"},
    {"contact_angle_deg", "0"},
    {"size_distribution", "mono"},
    {"size_spread", "0.1"},
    {"real_particle_diameter", "4.54e-05"},
    // The seed's forces are those of its 1.4982 mm model particles: kept at their Bond
    // number at any model size (docs/physics.md, "Adhesion at the model's size").
    {"adhesion_scaling", "area"},
    {"adhesion_reference_diameter", "0.0014982"},
    // Of π√(m*/k): h = dt ω0 = 0.19, the step the jobs took before the dashpot was clamped
    // (0.05 of the unclamped contact time), about 10 steps a contact at e = 0.1.
    {"dt_fraction", "0.06"},
};

// The seed's feeders (Figure 1, Table 1) and the dimensions the seed does not give.
constexpr Default kFeeder[] = {
    {"rps", "0.8"},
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
    {"skin", "0.25"},
};

// The most snapshots a job may write (proto Snapshots).
constexpr int kMaxSnapshots = 1000;

constexpr Default kRepose[] = {
    {"settle_kinetic_energy", "1e-4"},
    {"overflow_fraction", "0.5"},
    {"table_roughness", "0.25"},
    {"pour_drop_diameters", "0"},
    {"skin", "0.15"},
};

struct PresetValues {
  const char* name;
  std::vector<Default> common;
  std::vector<Default> short_feeder;
  std::vector<Default> long_feeder;
  std::vector<Default> repose;
};

const std::vector<PresetValues>& presets() {
  static const std::vector<PresetValues> kPresets = {
      {"paper",
       {{"particle_diameter", "0.0014982"}},  // 33 x 45.4 um
       {{"feeder_length", "0.215"}, {"fill_time", "0.08"}, {"prefill_fraction", "0.6"},
        {"transient_revolutions", "12"}, {"steady_windows", "4"}, {"max_extra_windows", "4"}},
       {{"feeder_length", "1.155"}, {"fill_time", "0.08"}, {"prefill_fraction", "0.6"},
        {"transient_revolutions", "8"}, {"steady_windows", "4"}, {"max_extra_windows", "4"}},
       // Poured from a point 3 d above the heap's top (docs/jobs.md, "repose"), no higher
       // than 120 mm: room for a 70 degree heap. The funnel (pour_drop_diameters = 0) has a
       // 10 d outlet: narrower, cohesive model particles arch in it.
       {{"table_diameter", "0.08"}, {"funnel_outlet_diameter", "0.015"}, {"funnel_top_diameter", "0.03"},
        {"funnel_height", "0.12"}, {"pour_rate", "10000"}, {"max_particles", "60000"}, {"sim_time", "25"},
        {"settle_time_max", "1.5"}, {"pour_drop_diameters", "3"}}},
      {"quick",
       {{"particle_diameter", "0.003"}},
       {{"feeder_length", "0.215"}, {"fill_time", "0.08"}, {"prefill_fraction", "0.6"},
        {"transient_revolutions", "9"}, {"steady_windows", "3"}, {"max_extra_windows", "8"}},
       {{"feeder_length", "1.155"}, {"fill_time", "0.04"}, {"prefill_fraction", "0.6"},
        {"transient_revolutions", "2"}, {"steady_windows", "3"}, {"max_extra_windows", "4"}},
       // Poured from a point 3 d above the heap's top, no higher than 140 mm (room for a
       // 70 degree heap; one at Bo 21, mu_r 0.22 reached a 90 mm funnel at 62 deg). The
       // fixed funnel of before (18 mm = 6 d outlet, 90 mm up) discharged about 1 600
       // particles/s by Beverloo's law, below the pour rate, and arched at Bond numbers
       // 15-21: no heap of the emulator's first design overflowed its table in 2 s; a wide
       // one drops the stream 47 d onto the heap, which flattens cohesive heaps.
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
       {{"particle_diameter", "0.006"}, {"dt_fraction", "0.12"}},
       {{"feeder_length", "0.215"}, {"fill_time", "0.04"}, {"prefill_fraction", "0.6"},
        {"transient_revolutions", "2"}, {"steady_windows", "2"}, {"feed_window", "2"}, {"max_extra_windows", "0"}},
       {{"feeder_length", "1.155"}, {"fill_time", "0.04"}, {"prefill_fraction", "0.6"},
        {"transient_revolutions", "2"}, {"steady_windows", "2"}, {"feed_window", "2"}, {"max_extra_windows", "0"}},
       {{"table_diameter", "0.12"}, {"funnel_outlet_diameter", "0.03"}, {"funnel_top_diameter", "0.06"},
        {"funnel_height", "0.12"}, {"pour_rate", "2000"}, {"max_particles", "1500"}, {"sim_time", "1"},
        {"settle_time_max", "0.3"}, {"pour_drop_diameters", "3"}}},
  };
  return kPresets;
}

const pb::FieldDescriptor* field(const char* name) { return v1::Params::descriptor()->FindFieldByName(name); }

bool is_set(const v1::Params& p, const char* name) {
  return p.GetReflection()->HasField(p, field(name));
}

void apply_defaults(v1::Params& p, const std::vector<Default>& defaults) {
  for (const Default& d : defaults)
    if (!is_set(p, d.name)) (void)set_param(p, d.name, d.value);
}
template <std::size_t N>
void apply_defaults(v1::Params& p, const Default (&defaults)[N]) {
  apply_defaults(p, std::vector<Default>(defaults, defaults + N));
}

// Field numbers of the groups in spec.proto.
bool is_feeder_field(int number) { return number >= 40 && number < 60; }
bool is_repose_field(int number) { return number >= 60 && number < 80; }

std::string num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Range checks; each names the field and states the range.
class Checker {
 public:
  explicit Checker(const v1::Params& p) : p_(p) {}
  double get(const char* name) const { return p_.GetReflection()->GetDouble(p_, field(name)); }
  // lo < v <= hi (open below) or lo <= v <= hi (closed), always finite.
  Status range(const char* name, double lo, double hi, bool open_below, const char* unit) const {
    const double v = get(name);
    const bool ok = std::isfinite(v) && (open_below ? v > lo : v >= lo) && v <= hi;
    if (ok) return Status::Ok();
    std::string msg = std::isfinite(v) ? "is " + num(v) : "is not a finite number";
    msg += "; it must lie in " + std::string(open_below ? "(" : "[") + num(lo) + ", " + num(hi) + "]";
    if (*unit) msg += std::string(" ") + unit;
    return invalid_argument(std::string("params.") + name, msg);
  }

 private:
  const v1::Params& p_;
};

#define DEM_CHECK(expr)                 \
  do {                                  \
    if (Status s_ = (expr); !s_.ok()) return s_.error(); \
  } while (0)

Status check_one_of(const v1::Params& p, const char* name, std::initializer_list<const char*> allowed) {
  const std::string v = p.GetReflection()->GetString(p, field(name));
  std::string list;
  for (const char* a : allowed) {
    if (v == a) return Status::Ok();
    list += (list.empty() ? "" : ", ") + std::string(a);
  }
  return invalid_argument(std::string("params.") + name, "is \"" + v + "\"; it must be one of " + list);
}

}  // namespace

Result<v1::JobSpec> resolve_spec(const v1::JobSpec& spec) {
  v1::JobSpec out = spec;
  const v1::JobKind kind = spec.kind();
  if (kind != v1::REPOSE && kind != v1::SHORT_FEEDER && kind != v1::LONG_FEEDER)
    return invalid_argument("kind", "job kind must be repose, short_feeder or long_feeder");
  if (out.preset().empty()) out.set_preset("quick");
  const PresetValues* preset = nullptr;
  for (const PresetValues& pv : presets())
    if (out.preset() == pv.name) preset = &pv;
  if (!preset) return invalid_argument("preset", "unknown preset \"" + out.preset() + "\" (paper, quick or test)");
  const bool feeder = kind != v1::REPOSE;
  v1::Params& p = *out.mutable_params();

  // Fields that do not belong to this kind of job.
  {
    std::vector<const pb::FieldDescriptor*> set;
    p.GetReflection()->ListFields(p, &set);
    for (const auto* f : set) {
      if ((feeder && is_repose_field(f->number())) || (!feeder && is_feeder_field(f->number())))
        return invalid_argument("params." + f->name(), "does not apply to a " + kind_name(kind) + " job");
    }
  }

  apply_defaults(p, preset->common);
  apply_defaults(p, kCommon);
  if (!is_set(p, "wall_adhesion_force")) p.set_wall_adhesion_force(p.adhesion_force());
  if (feeder) {
    apply_defaults(p, kind == v1::SHORT_FEEDER ? preset->short_feeder : preset->long_feeder);
    apply_defaults(p, kFeeder);
  } else {
    apply_defaults(p, preset->repose);
    apply_defaults(p, kRepose);
  }

  // --- validation: material and numerics
  const Checker c(p);
  DEM_CHECK(c.range("density", 0, 1e5, true, "kg/m^3"));
  DEM_CHECK(c.range("spring_constant", 0, 1e9, true, "N/m"));
  DEM_CHECK(c.range("tangential_stiffness_ratio", 0, 10, true, ""));
  DEM_CHECK(c.range("tangential_damping_ratio", 0, 10, false, ""));
  DEM_CHECK(c.range("restitution", 0, 1, true, ""));
  DEM_CHECK(c.range("friction_pp", 0, 10, false, ""));
  DEM_CHECK(c.range("friction_pw", 0, 10, false, ""));
  DEM_CHECK(c.range("adhesion_force", 0, 1, false, "N"));
  DEM_CHECK(c.range("wall_adhesion_force", 0, 1, false, "N"));
  DEM_CHECK(c.range("rolling_friction", 0, 1, false, ""));
  DEM_CHECK(check_one_of(p, "rolling_model", {"epsd", "cdt"}));
  DEM_CHECK(c.range("rolling_damping", 0, 10, false, ""));
  DEM_CHECK(c.range("liquid_bridge_volume", 0, 1e-6, false, "m^3"));
  DEM_CHECK(c.range("surface_tension", 0, 1, false, "N/m"));
  DEM_CHECK(c.range("contact_angle_deg", 0, 89.9, false, "degrees"));
  DEM_CHECK(c.range("particle_diameter", 0, 0.05, true, "m"));
  DEM_CHECK(check_one_of(p, "size_distribution", {"mono", "lognormal"}));
  DEM_CHECK(c.range("size_spread", 0, 0.5, false, "(sigma of ln d)"));
  DEM_CHECK(c.range("real_particle_diameter", 0, p.particle_diameter(), true, "m (at most particle_diameter)"));
  DEM_CHECK(check_one_of(p, "adhesion_scaling", {"bond", "none", "area", "volume"}));
  DEM_CHECK(c.range("adhesion_reference_diameter", 0, 0.05, true, "m"));
  DEM_CHECK(c.range("dt_fraction", 0, 0.2, true, "of pi*sqrt(m*/k), the spring's half period"));
  DEM_CHECK(c.range("skin", 0, 1, true, "particle diameters"));
  const double d = p.particle_diameter();

  if (feeder) {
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
  } else {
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
  }
  DEM_CHECK(c.range("sim_time", 0, 1e4, true, "s"));

  // Snapshots: at most kMaxSnapshots over the job's whole simulated time.
  const double every = out.snapshots().every_s();
  if (!(every >= 0) || !std::isfinite(every))
    return invalid_argument("snapshots.every_s", "must be a finite number of seconds >= 0 (0 = no snapshots)");
  if (every > 0) {
    const double total = longest_sim_time(out);
    if (total / every > kMaxSnapshots) {
      std::ostringstream m;
      m << "is " << every << " s: " << std::ceil(total / every) << " snapshots over the job's " << total
        << " simulated s; at most " << kMaxSnapshots << " (every_s >= " << total / kMaxSnapshots << " s)";
      return invalid_argument("snapshots.every_s", m.str());
    }
  }
  return out;
}

double longest_sim_time(const v1::JobSpec& resolved) {
  const v1::Params& p = resolved.params();
  if (resolved.kind() == v1::REPOSE) return p.sim_time() + p.settle_time_max();
  return p.fill_time() + p.sim_time() + p.max_extra_windows() * p.feed_window() / p.rpm_scale();
}

std::string canonical_spec_json(const v1::JobSpec& resolved) {
  // Protobuf's JSON mapping prints fields in field-number order and doubles in their
  // shortest round-trip form, so equal specs print equal text; the tag is free text and is
  // left out.
  v1::JobSpec s = resolved;
  s.clear_tag();
  pb::util::JsonPrintOptions opt;
  opt.preserve_proto_field_names = true;
  std::string out;
  (void)pb::util::MessageToJsonString(s, &out, opt);
  return out;
}

std::string spec_hash(const v1::JobSpec& resolved) { return sha256_hex(canonical_spec_json(resolved)); }

const char* code_version() { return DEM_CODE_VERSION; }
const char* physics_version() { return kPhysicsVersion; }

}  // namespace dem::jobs
