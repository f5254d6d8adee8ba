#include "model.hpp"

#include <cmath>
#include <sstream>

#include "dem/contact/restitution.hpp"
#include "dem/jobs/run_job.hpp"

namespace dem::jobs {

AdhesionScaling adhesion_scaling(const v1::Params& p) {
  AdhesionScaling s;
  s.coarse_grain_ratio = p.particle_diameter() / p.real_particle_diameter();
  // Coarse-graining of the constant adhesion force (an explicit, recorded choice): with
  // the contact area from the real powder ("area", the default, (d_model/d_real)^2: the
  // bulk cohesive stress ~ F/d^2, hence the flow index, is the real powder's), as given
  // ("none", what the seed did at its size), with the particle weight at the size the
  // forces are given for ("bond", (d_model/adhesion_reference_diameter)^3: the Bond number
  // F_adh / m g of the seed's model particles) or with the real powder's weight ("volume",
  // ^3, the real powder's Bond number). docs/physics.md gives the reasons.
  const std::string& scaling = p.adhesion_scaling();
  s.factor = scaling == "bond"     ? std::pow(p.particle_diameter() / p.adhesion_reference_diameter(), 3)
             : scaling == "area"   ? std::pow(s.coarse_grain_ratio, 2)
             : scaling == "volume" ? std::pow(s.coarse_grain_ratio, 3)
                                   : 1.0;
  return s;
}

}  // namespace dem::jobs

namespace dem::jobs::detail {
namespace {

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Each contact term's parameters from the spec into the class(es) of contact they fill,
// in the registry's order (dem/contact/law.hpp).
void apply_contact_terms(const v1::Params& p, contact::InteractionParams& pp, contact::InteractionParams& pw) {
  const auto* refl = p.GetReflection();
  for (const contact::ContactTerm& term : contact::contact_terms())
    for (const contact::TermParameter& tp : term.parameters) {
      const auto* f = v1::Params::descriptor()->FindFieldByName(tp.field);
      std::string text;
      contact::ParameterValue v;
      switch (tp.kind) {
        case contact::TermParameter::Kind::kNumber: v.number = refl->GetDouble(p, f); break;
        case contact::TermParameter::Kind::kFlag: v.flag = refl->GetBool(p, f); break;
        case contact::TermParameter::Kind::kChoice: text = refl->GetString(p, f); v.text = text; break;
      }
      if (tp.fills != contact::Fills::kWalls) tp.apply(pp, v);
      if (tp.fills != contact::Fills::kPairs) tp.apply(pw, v);
    }
}

}  // namespace

Result<Model> make_model(const v1::Params& p) {
  Model m;
  SystemConfig& c = m.config;
  c.density = p.density();
  m.diameter = p.particle_diameter();
  const AdhesionScaling given_to_model = adhesion_scaling(p);
  m.coarse_grain_ratio = given_to_model.coarse_grain_ratio;
  m.adhesion_factor = given_to_model.factor;
  const std::string& scaling = p.adhesion_scaling();

  apply_contact_terms(p, c.pp, c.pw);
  c.pp.adhesion_force *= m.adhesion_factor;
  c.pw.adhesion_force *= m.adhesion_factor;
  if (c.pp.adhesion_force > 1.0 || c.pw.adhesion_force > 1.0)
    return invalid_argument("params.adhesion_scaling",
                            "scaled adhesion force " + fmt(std::max(c.pp.adhesion_force, c.pw.adhesion_force)) +
                                " N exceeds the core's limit of 1 N");
  contact::finalize(c.pp);

  // Sizes: `particle_diameter` is the mean; a lognormal's median is mean / exp(sigma^2/2).
  if (p.size_distribution() == "lognormal" && p.size_spread() > 0) {
    m.size.kind = SizeDistribution::Kind::kLognormal;
    m.size.sigma_ln = p.size_spread();
    m.size.diameter = m.diameter / std::exp(0.5 * p.size_spread() * p.size_spread());
  } else {
    m.size.kind = SizeDistribution::Kind::kMono;
    m.size.diameter = m.diameter;
  }
  m.particle_mass = p.density() * sphere_volume(m.diameter);
  // Bond numbers of the mean particle: adhesion over weight.
  m.bond_number_pp = c.pp.adhesion_force / (m.particle_mass * kGravity);
  m.bond_number_pw = c.pw.adhesion_force / (m.particle_mass * kGravity);

  // Time step: a fraction of the spring's half period π√(m*/k) of the lightest pair (two
  // of the smallest particles, m* = m/2); the damping is solved for that step.
  const double m_min = p.density() * sphere_volume(m.size.smallest());
  m.step_time_scale = contact::step_time_scale(c.pp.normal.stiffness, 0.5 * m_min);
  m.contact_time = contact::contact_time(c.pp.normal.stiffness, 0.5 * m_min, c.pp.normal.damping_ratio, c.pp.normal.law);
  c.dt = p.dt_fraction() * m.step_time_scale;
  c.skin = p.skin() * m.size.smallest();

  m.notes.push_back("reduced-scale model: d = " + fmt(m.diameter * 1e3) + " mm (coarse_grain_ratio d_model/d_real = " +
                    fmt(m.coarse_grain_ratio) + ")");
  m.notes.push_back("adhesion_scaling = " + scaling + ": particle-particle adhesion " + fmt(c.pp.adhesion_force) +
                    " N (given " + fmt(p.adhesion_force()) + " N x " + fmt(m.adhesion_factor) +
                    "), Bond number F_adh/(m g) " + fmt(m.bond_number_pp) + " particle-particle, " +
                    fmt(m.bond_number_pw) + " particle-wall");
  m.notes.push_back("dt = " + fmt(c.dt) + " s = " + fmt(p.dt_fraction()) + " x pi*sqrt(m*/k) " +
                    fmt(m.step_time_scale) + " s of the lightest pair (" + fmt(m.contact_time / c.dt) +
                    " steps a contact)");
  return m;
}

}  // namespace dem::jobs::detail
