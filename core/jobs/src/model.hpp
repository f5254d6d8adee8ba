#pragma once
// What every job builds from a resolved spec: the contact model and particle sizes of the
// core, the time step, and the provenance notes that go with those choices. Internal to
// dem_jobs.
#include <string>
#include <vector>

#include "dem/system.hpp"
#include "dem/v1/spec.pb.h"

namespace dem::jobs::detail {

constexpr double kGravity = 9.81;  // m/s^2, the jobs' gravity (SystemConfig's default)

struct Model {
  SystemConfig config;     // materials, dt, skin (domain and gravity set by the job)
  SizeDistribution size;   // of inserted particles
  double diameter = 0;     // mean model diameter, m
  double particle_mass = 0;  // of a particle of the mean diameter, kg
  double coarse_grain_ratio = 0;  // d_model / d_real
  double adhesion_factor = 1;     // the adhesion_scaling factor on the given forces
  double bond_number_pp = 0;      // F_adh / (m g) of the mean particle, particle-particle
  double bond_number_pw = 0;      // and particle-wall
  double contact_time = 0;        // of the lightest pair, s
  double step_time_scale = 0;     // π√(m*/k) of the lightest pair, s (dt is measured in it)
  std::vector<std::string> notes;
};

// Builds the model from resolved Params (resolve_spec has validated them).
Result<Model> make_model(const v1::Params& p);

// Volume of a sphere of diameter d.
inline double sphere_volume(double d) { return kPi / 6.0 * d * d * d; }

}  // namespace dem::jobs::detail
