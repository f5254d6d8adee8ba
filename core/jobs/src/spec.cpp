// Presets, validation and the canonical form of a job spec.
//
// resolve_spec: preset values fill every unset field (docs/jobs.md lists them), then every
// field the job uses is checked and an error names it ("params.rps") with the allowed
// range. A field that the job kind does not use is refused rather than ignored, so that a
// typo'd sweep axis cannot silently change nothing.
#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <cstdio>
#include <sstream>

#include "dem/jobs/params_text.hpp"
#include "dem/jobs/run_job.hpp"
#include "dem/jobs/sha256.hpp"

#include "dem/contact/law.hpp"
#include "dem/code_version.h"  // generated at build time: DEM_CODE_VERSION
#include "dem/physics_version.hpp"
#include "job_kinds.hpp"
#include "spec_checks.hpp"

namespace dem::jobs {
namespace {

namespace pb = google::protobuf;
using detail::Checker;
using detail::Default;
using detail::check_one_of;
using detail::is_set;
using detail::num;

// The seed's Table 1 for what is not a contact term; each contact term gives its own
// defaults (dem/contact/law.hpp), with the terms beyond the seed's switched off.
constexpr Default kCommon[] = {
    {"density", "1521"},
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


// The most snapshots a job may write (proto Snapshots).
constexpr int kMaxSnapshots = 1000;


// The presets and what they set for every kind; each kind's own values are in its
// descriptor (job_kinds.hpp).
struct Preset {
  const char* name;
  std::vector<Default> common;
};
const std::vector<Preset>& presets() {
  static const std::vector<Preset> kPresets = {
      {"paper", {{"particle_diameter", "0.0014982"}}},  // 33 x 45.4 um
      {"quick", {{"particle_diameter", "0.003"}}},
      {"test", {{"particle_diameter", "0.006"}, {"dt_fraction", "0.12"}}},
  };
  return kPresets;
}


// Each contact term's parameters: its default, or the value of the field it defaults to.
void apply_contact_term_defaults(v1::Params& p) {
  for (const contact::ContactTerm& term : contact::contact_terms())
    for (const contact::TermParameter& tp : term.parameters) {
      if (is_set(p, tp.field)) continue;
      if (tp.default_from) {  // a number copied as it is (the registry's only such case)
        p.GetReflection()->SetDouble(&p, detail::params_field(tp.field),
                                     p.GetReflection()->GetDouble(p, detail::params_field(tp.default_from)));
      } else {
        (void)set_param(p, tp.field, tp.default_text);
      }
    }
}

// Each contact term's parameters against their declared ranges and choices.
Status check_contact_terms(const v1::Params& p) {
  const Checker c(p);
  for (const contact::ContactTerm& term : contact::contact_terms())
    for (const contact::TermParameter& tp : term.parameters) {
      using Kind = contact::TermParameter::Kind;
      if (tp.kind == Kind::kNumber) {
        DEM_CHECK(c.range(tp.field, tp.lo, tp.hi, tp.open_below, tp.unit));
      } else if (tp.kind == Kind::kChoice) {
        DEM_CHECK(check_one_of(p, tp.field, tp.choices));
      }
    }
  return Status::Ok();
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
bool in_other_group(detail::ParamsGroup group, int number) {
  return group == detail::ParamsGroup::kFeeder ? is_repose_field(number) : is_feeder_field(number);
}

}  // namespace

Result<v1::JobSpec> resolve_spec(const v1::JobSpec& spec) {
  v1::JobSpec out = spec;
  const v1::JobKind kind = spec.kind();
  const detail::JobKindInfo* job = detail::find_job_kind(kind);
  if (!job) return detail::unknown_job_kind();
  if (out.preset().empty()) out.set_preset("quick");
  const Preset* preset = nullptr;
  for (const Preset& pv : presets())
    if (out.preset() == pv.name) preset = &pv;
  if (!preset) return invalid_argument("preset", "unknown preset \"" + out.preset() + "\" (paper, quick or test)");
  const detail::PresetDefaults* kind_preset = nullptr;
  for (const detail::PresetDefaults& pd : job->preset_defaults)
    if (out.preset() == pd.preset) kind_preset = &pd;
  if (!kind_preset)
    return Error{Error::Code::kInternal, "preset", std::string("the ") + job->name + " job has no values for preset " + out.preset()};
  v1::Params& p = *out.mutable_params();

  // Fields that do not belong to this kind of job.
  {
    std::vector<const pb::FieldDescriptor*> set;
    p.GetReflection()->ListFields(p, &set);
    for (const auto* f : set) {
      if (in_other_group(job->params, f->number()))
        return invalid_argument("params." + f->name(), "does not apply to a " + kind_name(kind) + " job");
      // A subnormal (below 2.2e-308) is no physical value, and the checks downstream would
      // blame the field it breaks (a time step, a run time), not this one.
      if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE &&
          std::fpclassify(p.GetReflection()->GetDouble(p, f)) == FP_SUBNORMAL) {
        char text[64];
        std::snprintf(text, sizeof text, "%.3g", p.GetReflection()->GetDouble(p, f));
        return invalid_argument("params." + f->name(), std::string("is ") + text +
                                                           ", a subnormal number (below 2.2e-308): no physical value");
      }
    }
  }

  apply_defaults(p, preset->common);
  apply_defaults(p, kCommon);
  apply_contact_term_defaults(p);
  apply_defaults(p, kind_preset->values);
  apply_defaults(p, job->defaults);

  // --- validation: material and numerics
  const Checker c(p);
  DEM_CHECK(c.range("density", 0, 1e5, true, "kg/m^3"));
  DEM_CHECK(check_contact_terms(p));
  DEM_CHECK(c.range("particle_diameter", 0, 0.05, true, "m"));
  DEM_CHECK(check_one_of(p, "size_distribution", {"mono", "lognormal"}));
  DEM_CHECK(c.range("size_spread", 0, 0.5, false, "(sigma of ln d)"));
  DEM_CHECK(c.range("real_particle_diameter", 0, p.particle_diameter(), true, "m (at most particle_diameter)"));
  DEM_CHECK(check_one_of(p, "adhesion_scaling", {"bond", "none", "area", "volume"}));
  DEM_CHECK(c.range("adhesion_reference_diameter", 0, 0.05, true, "m"));
  DEM_CHECK(c.range("dt_fraction", 0, 0.2, true, "of pi*sqrt(m*/k), the spring's half period"));
  DEM_CHECK(c.range("skin", 0, 1, true, "particle diameters"));
  DEM_CHECK(job->validate(p));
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
  const detail::JobKindInfo* job = detail::find_job_kind(resolved.kind());
  return job ? job->longest_sim_time(resolved.params()) : 0.0;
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
