// System: set-up (walls, inserters, outlets, counters, particles), the sources and
// sinks of particles (insertion, removal), the time step, and the diagnostics (energies).
#include "dem/system.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "dem/contact/law.hpp"

namespace dem {

using contact::RollingModel;

// ---------------------------------------------------------------- size distribution

double SizeDistribution::largest() const {
  if (kind == Kind::kMono) return diameter;
  return max_diameter > 0 ? max_diameter : diameter * std::exp(3.0 * sigma_ln);
}

double SizeDistribution::smallest() const {
  if (kind == Kind::kMono) return diameter;
  return min_diameter > 0 ? min_diameter : diameter * std::exp(-3.0 * sigma_ln);
}

double SizeDistribution::sample(Random& rng) const {
  if (kind == Kind::kMono) return diameter;
  // Redraw outside the clip range (bounded: the range holds ≥ 99.7 % of the mass of draws).
  constexpr int kMaxRedraws = 64;
  double d = diameter;
  for (int k = 0; k < kMaxRedraws; ++k) {
    d = diameter * std::exp(sigma_ln * rng.normal());
    if (d >= smallest() && d <= largest()) return d;
  }
  return std::clamp(d, smallest(), largest());
}

Status SizeDistribution::validate(const std::string& field) const {
  if (!(std::isfinite(diameter) && diameter > 0 && diameter < 1))
    return invalid_argument(field + ".diameter", "particle diameter must lie in (0, 1) m");
  if (kind == Kind::kLognormal) {
    if (!(std::isfinite(sigma_ln) && sigma_ln >= 0 && sigma_ln <= 1))
      return invalid_argument(field + ".size_spread", "lognormal spread (sigma of ln d) must lie in [0, 1]");
    if (smallest() <= 0 || smallest() > diameter || largest() < diameter)
      return invalid_argument(field + ".min_diameter", "clip range must contain the median diameter");
  }
  return Status::Ok();
}

// ---------------------------------------------------------------- set-up

Result<std::unique_ptr<System>> System::create(const SystemConfig& config) {
  SystemConfig c = config;
  if (!(c.domain_hi.array() > c.domain_lo.array()).all() || !c.domain_lo.allFinite() || !c.domain_hi.allFinite())
    return invalid_argument("domain", "domain box must have hi > lo in x, y and z, all finite");
  if (!c.gravity.allFinite()) return invalid_argument("gravity", "gravity must be finite");
  if (!(std::isfinite(c.density) && c.density > 0 && c.density < 1e5))
    return invalid_argument("density", "particle density must lie in (0, 1e5) kg/m^3");
  if (!(std::isfinite(c.dt) && c.dt > 0)) return invalid_argument("dt", "time step must be a finite number > 0 s");
  if (!(std::isfinite(c.skin) && c.skin > 0)) return invalid_argument("skin", "neighbour skin must be > 0 m");
  if (!(std::isfinite(c.wall_margin) && c.wall_margin >= 0))
    return invalid_argument("wall_margin", "wall margin must be >= 0 m");
  if (!(std::isfinite(c.max_speed) && c.max_speed > 0)) return invalid_argument("max_speed", "must be > 0 m/s");
  if (!(c.max_dt_fraction > 0 && c.max_dt_fraction <= 0.5))
    return invalid_argument("max_dt_fraction", "must lie in (0, 0.5]");
  if (c.threads < 0) return invalid_argument("threads", "thread count must be >= 0");
  if (c.min_particles_per_thread < 0)
    return invalid_argument("min_particles_per_thread", "must be >= 0 (0: no limit)");
  if (Status s = contact::validate(c.pp, "pp"); !s.ok()) return s.error();
  if (Status s = contact::validate(c.pw, "pw"); !s.ok()) return s.error();
  if (c.pp.rolling.model != RollingModel::kNone && c.pw.rolling.model != RollingModel::kNone &&
      c.pp.rolling.model != c.pw.rolling.model)
    return invalid_argument("pw.rolling_model", "particle-particle and particle-wall rolling models must be the same");
  contact::finalize(c.pp, c.max_dt_fraction);
  contact::finalize(c.pw, c.max_dt_fraction);
  std::unique_ptr<System> sys(new System(c));
  sys->threads_ = c.threads > 0 ? c.threads : omp_get_max_threads();
  return sys;
}

int System::team_size() const {
  if (cfg_.min_particles_per_thread <= 0) return threads_;
  const std::size_t allowed = p_.size() / std::size_t(cfg_.min_particles_per_thread);
  return int(std::clamp<std::size_t>(allowed, 1, std::size_t(threads_)));
}

Result<int> System::add_wall(Wall wall) {
  WallMotion& m = wall.motion;
  if (!m.axis_point.allFinite() || !m.axis_dir.allFinite() || m.axis_dir.norm() < 1e-12)
    return invalid_argument("walls." + wall.name + ".axis", "rotation axis must be a finite non-zero vector");
  if (!std::isfinite(m.angular_velocity))
    return invalid_argument("walls." + wall.name + ".angular_velocity", "must be finite");
  m.axis_dir.normalize();
  // Bound on how far the surface can be from the axis: from the corners of its box.
  const geom::Aabb box = std::visit([](const auto& s) { return s.bounds(); }, wall.shape);
  double bound = 0;
  const bool symmetric =
      std::visit([&](const auto& s) { return s.is_axisymmetric_about(m.axis_point, m.axis_dir); }, wall.shape);
  if (!symmetric) {
    for (int k = 0; k < 8; ++k) {
      const Vec3 corner((k & 1) ? box.hi.x() : box.lo.x(), (k & 2) ? box.hi.y() : box.lo.y(),
                        (k & 4) ? box.hi.z() : box.lo.z());
      const Vec3 r = corner - m.axis_point;
      bound = std::max(bound, (r - r.dot(m.axis_dir) * m.axis_dir).norm());
    }
    if (!std::isfinite(bound)) bound = 1e300;  // an unbounded shape that is not symmetric
  }
  walls_.push_back(std::move(wall));
  wall_angle_.push_back(0);
  wall_angle_at_build_.push_back(0);
  wall_bound_radius_.push_back(bound);
  wall_list_margin_.push_back(0);
  wall_list_drift_.push_back(0);
  wall_lists_.emplace_back();
  wall_loads_.emplace_back();
  wall_load_parts_.emplace_back();
  lists_valid_ = false;
  return int(walls_.size() - 1);
}

Result<int> System::add_inserter(const InsertionSpec& spec) {
  const std::string f = "inserters." + spec.name;
  if (!(std::isfinite(spec.rate) && spec.rate >= 0)) return invalid_argument(f + ".rate", "must be >= 0 particles/s");
  if (!(std::isfinite(spec.interval) && spec.interval > 0)) return invalid_argument(f + ".interval", "must be > 0 s");
  if (spec.region == InsertionSpec::Region::kBox && !(spec.hi.array() > spec.lo.array()).all())
    return invalid_argument(f + ".region", "insertion box must have hi > lo");
  if (spec.region == InsertionSpec::Region::kCylinderZ && !(spec.radius > 0 && spec.hi.z() > spec.lo.z()))
    return invalid_argument(f + ".region", "insertion cylinder needs radius > 0 and a z range");
  if (Status s = spec.size.validate(f + ".size"); !s.ok()) return s.error();
  Inserter ins;
  ins.spec = spec;
  ins.rng.reseed(spec.seed);
  ins.next_time = spec.start_time;
  inserters_.push_back(ins);
  max_radius_ = std::max(max_radius_, 0.5 * spec.size.largest());
  return int(inserters_.size() - 1);
}

Result<int> System::add_deletion_region(const DeletionSpec& spec) {
  if (!(spec.hi.array() > spec.lo.array()).all())
    return invalid_argument("outlets." + spec.name, "outlet box must have hi > lo");
  deletions_.push_back(spec);
  deletion_logs_.emplace_back();
  return int(deletions_.size() - 1);
}

Result<int> System::add_plane_counter(const PlaneCounterSpec& spec) {
  if (!spec.point.allFinite() || !spec.normal.allFinite() || spec.normal.norm() < 1e-12)
    return invalid_argument("counters." + spec.name, "counter plane needs a finite point and normal");
  PlaneCounterSpec s = spec;
  s.normal.normalize();
  planes_.push_back(s);
  plane_logs_.emplace_back();
  return int(planes_.size() - 1);
}

Status System::add_particle(const Vec3& x, const Vec3& v, double radius) {
  if (!(std::isfinite(radius) && radius > 0 && radius < 0.5))
    return invalid_argument("radius", "particle radius must lie in (0, 0.5) m");
  if (!x.allFinite() || !v.allFinite()) return invalid_argument("position", "position and velocity must be finite");
  const double m = cfg_.density * 4.0 / 3.0 * kPi * radius * radius * radius;
  // The lightest pair has m* = m/2; its time scale sets the largest stable step.
  const double tc = contact::step_time_scale(cfg_.pp.normal.stiffness, 0.5 * m);
  if (cfg_.dt > cfg_.max_dt_fraction * tc) {
    std::ostringstream msg;
    msg << "time step " << cfg_.dt << " s is too large for a particle of radius " << radius
        << " m: its spring's half period pi*sqrt(m*/k) is " << tc << " s with k_n = " << cfg_.pp.normal.stiffness
        << " N/m, and dt must not exceed " << cfg_.max_dt_fraction << " of it (" << cfg_.max_dt_fraction * tc
        << " s)";
    return invalid_argument("dt", msg.str());
  }
  min_mass_ = (p_.size() == 0 || live_particles() == 0) ? m : std::min(min_mass_, m);
  p_.push_back(x, v, radius, cfg_.density, next_id_++);
  max_radius_ = std::max(max_radius_, radius);
  wall_slots_.resize(p_.size() * kWallSlots);
  lists_valid_ = false;
  forces_valid_ = false;
  return Status::Ok();
}

std::size_t System::live_particles() const { return p_.size() - std::size_t(parked_); }

std::pair<std::size_t, double> System::remove_in_box(const Vec3& lo, const Vec3& hi) {
  std::size_t count = 0;
  double mass = 0;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    if (p_.inv_mass[i] == 0) continue;
    const Vec3& x = p_.x[i];
    if ((x.array() < lo.array()).any() || (x.array() > hi.array()).any()) continue;
    mass += p_.mass[i];
    ++count;
    remove_particle(i);
  }
  return {count, mass};
}

std::size_t System::contact_count() const {
  std::size_t c = 0;
  for (std::uint8_t a : pairs_.active) c += a;
  return c;
}

// ---------------------------------------------------------------- insertion and removal

void System::insert_particles() {
  for (Inserter& ins : inserters_) {
    const InsertionSpec& s = ins.spec;
    if (time_ + 1e-15 < ins.next_time || time_ > s.end_time) continue;
    // How many the rate asks for by now, less those already inserted.
    const double elapsed = std::min(time_, s.end_time) - s.start_time;
    std::int64_t want = std::int64_t(std::floor(s.rate * elapsed + 1e-9)) - ins.inserted - ins.skipped;
    if (s.max_count >= 0) want = std::min(want, s.max_count - ins.inserted);
    ins.next_time += s.interval;
    if (want <= 0) continue;
    // Existing particles near the region (with their radii) must not be overlapped.
    const double dmax = s.size.largest();
    Vec3 lo = s.lo, hi = s.hi;
    if (s.region == InsertionSpec::Region::kCylinderZ) {
      lo = Vec3(s.center.x() - s.radius, s.center.y() - s.radius, s.lo.z());
      hi = Vec3(s.center.x() + s.radius, s.center.y() + s.radius, s.hi.z());
    }
    std::vector<Vec3> nx;
    std::vector<double> nr;
    for (std::size_t i = 0; i < p_.size(); ++i) {
      if (p_.inv_mass[i] == 0) continue;
      const Vec3& x = p_.x[i];
      if ((x.array() >= lo.array() - dmax).all() && (x.array() <= hi.array() + dmax).all()) {
        nx.push_back(x);
        nr.push_back(p_.radius[i]);
      }
    }
    // A hash grid over the region for the overlap test (cells of the largest diameter).
    const CellGrid g = CellGrid::make(lo - Vec3::Constant(dmax), hi + Vec3::Constant(dmax), dmax, 1 << 22);
    std::vector<std::vector<std::uint32_t>> bins(std::size_t(g.cell_count()));
    for (std::size_t k = 0; k < nx.size(); ++k) bins[std::size_t(g.cell_of(nx[k]))].push_back(std::uint32_t(k));
    auto overlaps = [&](const Vec3& x, double r) {
      const std::int32_t cx = g.coord(x.x(), g.lo.x(), g.nx), cy = g.coord(x.y(), g.lo.y(), g.ny),
                         cz = g.coord(x.z(), g.lo.z(), g.nz);
      for (std::int32_t z = std::max(0, cz - 1); z <= std::min(g.nz - 1, cz + 1); ++z)
        for (std::int32_t y = std::max(0, cy - 1); y <= std::min(g.ny - 1, cy + 1); ++y)
          for (std::int32_t xx = std::max(0, cx - 1); xx <= std::min(g.nx - 1, cx + 1); ++xx)
            for (std::uint32_t k : bins[std::size_t(g.index(xx, y, z))]) {
              const double rr = r + nr[k];
              if ((nx[k] - x).squaredNorm() < rr * rr) return true;
            }
      return false;
    };
    for (std::int64_t n = 0; n < want; ++n) {
      const double d = s.size.sample(ins.rng);
      const double r = 0.5 * d;
      bool placed = false;
      for (int a = 0; a < s.attempts_per_particle && !placed; ++a) {
        Vec3 x;
        if (s.region == InsertionSpec::Region::kBox) {
          // Keep the whole sphere inside the box.
          x = Vec3(ins.rng.uniform(s.lo.x() + r, s.hi.x() - r), ins.rng.uniform(s.lo.y() + r, s.hi.y() - r),
                   ins.rng.uniform(s.lo.z() + r, s.hi.z() - r));
        } else {
          const double rho = (s.radius - r) * std::sqrt(ins.rng.uniform());
          const double phi = 2.0 * kPi * ins.rng.uniform();
          x = Vec3(s.center.x() + rho * std::cos(phi), s.center.y() + rho * std::sin(phi),
                   ins.rng.uniform(s.lo.z() + r, s.hi.z() - r));
        }
        if (overlaps(x, r)) continue;
        if (!add_particle(x, s.velocity, r).ok()) break;  // dt checked when inserters were added
        nx.push_back(x);
        nr.push_back(r);
        bins[std::size_t(g.cell_of(x))].push_back(std::uint32_t(nx.size() - 1));
        placed = true;
      }
      if (placed) {
        ++ins.inserted;
      } else {
        ++ins.skipped;
        ++stats_.insertion_skipped;
      }
    }
  }
}

void System::remove_particle(std::size_t i) {
  // Park the particle: no mass to move it, zero size, far outside the domain, at its
  // build position so that it never triggers a rebuild. Compacted at the next rebuild.
  const Vec3 park = cfg_.domain_hi + Vec3::Constant(1.0 + 1e-3 * double(parked_));
  p_.x[i] = park;
  if (i < x_at_build_.size()) x_at_build_[i] = park;
  p_.v[i].setZero();
  p_.w[i].setZero();
  p_.f[i].setZero();
  p_.t[i].setZero();
  p_.radius[i] = 0;
  p_.inv_mass[i] = 0;
  p_.inv_inertia[i] = 0;
  ++parked_;
}

Status System::set_time_step(double dt) {
  if (!(std::isfinite(dt) && dt > 0)) return invalid_argument("dt", "time step must be a finite number > 0 s");
  const double tc = min_step_time_scale();
  if (tc > 0 && dt > cfg_.max_dt_fraction * tc) {
    std::ostringstream msg;
    msg << "time step " << dt << " s exceeds " << cfg_.max_dt_fraction << " of the lightest pair's pi*sqrt(m*/k), " << tc << " s";
    return invalid_argument("dt", msg.str());
  }
  cfg_.dt = dt;
  return Status::Ok();
}

// ---------------------------------------------------------------- diagnostics

double System::kinetic_energy() const {
  // Fixed-order serial sum: the same value whatever the thread count.
  double e = 0;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    if (p_.inv_mass[i] == 0) continue;
    e += 0.5 * p_.mass[i] * p_.v[i].squaredNorm() + 0.5 / p_.inv_inertia[i] * p_.w[i].squaredNorm();
  }
  return e;
}

double System::gravitational_energy() const {
  double e = 0;
  for (std::size_t i = 0; i < p_.size(); ++i)
    if (p_.inv_mass[i] != 0) e -= p_.mass[i] * cfg_.gravity.dot(p_.x[i]);
  return e;
}

double System::elastic_energy() const {
  double e = 0;
  const double kn = cfg_.pp.normal.stiffness, kt = kn * cfg_.pp.tangential.stiffness_ratio;
  for (std::size_t i = 0; i < p_.size(); ++i) {
    for (std::uint32_t k = pairs_.offsets[i]; k < pairs_.offsets[i + 1]; ++k) {
      const std::uint32_t j = pairs_.partner[k];
      const double ov = p_.radius[i] + p_.radius[j] - (p_.x[i] - p_.x[j]).norm();
      if (ov > 0) e += 0.5 * kn * ov * ov + 0.5 * kt * pairs_.shear[k].squaredNorm();
    }
  }
  const double kw = cfg_.pw.normal.stiffness, ktw = kw * cfg_.pw.tangential.stiffness_ratio;
  for (std::size_t w = 0; w < walls_.size(); ++w) {
    const Wall& wall = walls_[w];
    const Mat3 rot_t = Eigen::AngleAxisd(wall_angle_[w], wall.motion.axis_dir).toRotationMatrix().transpose();
    const Vec3 c = wall.motion.axis_point;
    for (std::uint32_t i : wall_lists_[w].particle) {
      if (p_.inv_mass[i] == 0) continue;
      const Vec3 q = c + rot_t * (p_.x[i] - c);
      geom::SurfacePoint pts[geom::kMaxSurfacePoints];
      const int cnt = std::visit([&](const auto& s) { return s.query(q, p_.radius[i], pts); }, wall.shape);
      for (int s = 0; s < cnt; ++s) {
        const double ov = p_.radius[i] - pts[s].distance;
        if (ov > 0) e += 0.5 * kw * ov * ov;
      }
      for (int s = 0; s < kWallSlots; ++s) {
        const WallContactSlot& sl = wall_slots_[i * kWallSlots + s];
        if (sl.last_step == stats_.steps && (sl.key >> 24) == std::int64_t(w)) e += 0.5 * ktw * sl.shear.squaredNorm();
      }
    }
  }
  return e;
}

double System::max_speed() const {
  double v2 = 0;
  for (std::size_t i = 0; i < p_.size(); ++i) v2 = std::max(v2, p_.v[i].squaredNorm());
  return std::sqrt(v2);
}

double System::min_step_time_scale() const {
  if (min_mass_ <= 0) return 0;
  return contact::step_time_scale(cfg_.pp.normal.stiffness, 0.5 * min_mass_);
}

}  // namespace dem
