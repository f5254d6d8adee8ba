#include "injector.hpp"

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <vector>

namespace dem::jobs::detail {

bool clear_of_walls(const System& sys, const Vec3& x, double r) {
  const auto& walls = sys.walls();
  for (std::size_t w = 0; w < walls.size(); ++w) {
    const Wall& wall = walls[w];
    const Vec3 c = wall.motion.axis_point;
    const Mat3 rot_t = Eigen::AngleAxisd(sys.wall_angle(int(w)), wall.motion.axis_dir).toRotationMatrix().transpose();
    const Vec3 q = c + rot_t * (x - c);
    geom::SurfacePoint pts[geom::kMaxSurfacePoints];
    const int n = std::visit([&](const auto& s) { return s.query(q, r, pts); }, wall.shape);
    for (int k = 0; k < n; ++k)
      if (pts[k].distance < r) return false;
  }
  return true;
}

Vec3 Injector::sample(double r) {
  const InjectionRegion& g = region_;
  switch (g.kind) {
    case InjectionRegion::Kind::kBox:
      return Vec3(rng_.uniform(g.lo.x() + r, g.hi.x() - r), rng_.uniform(g.lo.y() + r, g.hi.y() - r),
                  rng_.uniform(g.lo.z() + r, g.hi.z() - r));
    case InjectionRegion::Kind::kCylinderZ: {
      const double rho = (g.radius - r) * std::sqrt(rng_.uniform());
      const double phi = 2.0 * kPi * rng_.uniform();
      return Vec3(g.center.x() + rho * std::cos(phi), g.center.y() + rho * std::sin(phi),
                  rng_.uniform(g.lo.z() + r, g.hi.z() - r));
    }
    case InjectionRegion::Kind::kCylinderX: {
      // Uniform over the annulus area: rho^2 uniform between the radii.
      const double r_in = g.inner_radius + r, r_out = g.radius - r;
      const double rho = std::sqrt(rng_.uniform(r_in * r_in, r_out * r_out));
      const double phi = 2.0 * kPi * rng_.uniform();
      return Vec3(rng_.uniform(g.lo.x() + r, g.hi.x() - r), g.center.y() + rho * std::cos(phi),
                  g.center.z() + rho * std::sin(phi));
    }
  }
  return Vec3::Zero();
}

bool Injector::inside(const Vec3& x, double r) const {
  const InjectionRegion& g = region_;
  switch (g.kind) {
    case InjectionRegion::Kind::kBox:
      return (x.array() - r >= g.lo.array()).all() && (x.array() + r <= g.hi.array()).all();
    case InjectionRegion::Kind::kCylinderZ: {
      const double rho = std::hypot(x.x() - g.center.x(), x.y() - g.center.y());
      return rho <= g.radius - r && x.z() - r >= g.lo.z() && x.z() + r <= g.hi.z();
    }
    case InjectionRegion::Kind::kCylinderX: {
      const double rho = std::hypot(x.y() - g.center.y(), x.z() - g.center.z());
      return rho <= g.radius - r && rho >= g.inner_radius + r && x.x() - r >= g.lo.x() &&
             x.x() + r <= g.hi.x() && x.z() <= g.z_max;
    }
  }
  return false;
}

void Injector::bounds(Vec3& lo, Vec3& hi) const {
  lo = region_.lo;
  hi = region_.hi;
  if (region_.kind == InjectionRegion::Kind::kCylinderZ) {
    lo = Vec3(region_.center.x() - region_.radius, region_.center.y() - region_.radius, region_.lo.z());
    hi = Vec3(region_.center.x() + region_.radius, region_.center.y() + region_.radius, region_.hi.z());
  } else if (region_.kind == InjectionRegion::Kind::kCylinderX) {
    lo = Vec3(region_.lo.x(), region_.center.y() - region_.radius, region_.center.z() - region_.radius);
    hi = Vec3(region_.hi.x(), region_.center.y() + region_.radius,
              std::min(region_.center.z() + region_.radius, region_.z_max));
  }
}

namespace {

// The particles already in (or near) a box, binned in cells of the largest diameter, for
// the overlap test of a new one.
class Occupancy {
 public:
  Occupancy(const System& sys, Vec3 lo, Vec3 hi, double cell) : lo_(lo), cell_(cell) {
    const Particles& p = sys.particles();
    for (std::size_t i = 0; i < p.size(); ++i) {
      if (p.inv_mass[i] == 0) continue;
      if ((p.x[i].array() < lo.array()).any() || (p.x[i].array() > hi.array()).any()) continue;
      add(p.x[i], p.radius[i]);
    }
  }
  void add(const Vec3& x, double r) {
    bins_[key(x)].push_back(std::uint32_t(xs_.size()));
    xs_.push_back(x);
    rs_.push_back(r);
  }
  bool overlaps(const Vec3& x, double r) const {
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const auto it = bins_.find(key(x + cell_ * Vec3(dx, dy, dz)));
          if (it == bins_.end()) continue;
          for (std::uint32_t k : it->second) {
            const double rr = r + rs_[k];
            if ((xs_[k] - x).squaredNorm() < rr * rr) return true;
          }
        }
    return false;
  }

 private:
  std::int64_t key(const Vec3& x) const {
    const auto cx = std::int64_t(std::floor((x.x() - lo_.x()) / cell_));
    const auto cy = std::int64_t(std::floor((x.y() - lo_.y()) / cell_));
    const auto cz = std::int64_t(std::floor((x.z() - lo_.z()) / cell_));
    return (cz * 1000003 + cy) * 1000003 + cx;
  }
  Vec3 lo_;
  double cell_;
  std::vector<Vec3> xs_;
  std::vector<double> rs_;
  std::unordered_map<std::int64_t, std::vector<std::uint32_t>> bins_;
};

}  // namespace

int Injector::inject(System& sys, int count, int attempts, bool check_walls) {
  if (count <= 0) return 0;
  const double dmax = size_.largest();
  Vec3 lo, hi;
  bounds(lo, hi);
  Occupancy occupied(sys, lo - Vec3::Constant(dmax), hi + Vec3::Constant(dmax), dmax);
  int placed = 0;
  for (int n = 0; n < count; ++n) {
    const double r = 0.5 * size_.sample(rng_);
    for (int a = 0; a < attempts; ++a) {
      const Vec3 x = sample(r);
      if (region_.kind == InjectionRegion::Kind::kCylinderX && x.z() > region_.z_max) continue;
      if (occupied.overlaps(x, r)) continue;
      if (check_walls && !clear_of_walls(sys, x, r)) continue;
      if (!sys.add_particle(x, velocity_, r).ok()) break;  // dt was checked at set-up
      occupied.add(x, r);
      ++placed;
      break;
    }
  }
  // Rebuild the lists and forces now, not at the start of the next step: System::step()
  // takes its particle count before that rebuild compacts away removed particles, so a
  // step that opens with a rebuild after removals would run past its arrays (core issue,
  // reported). evaluate_forces() does exactly what the step would have done first.
  if (placed > 0) sys.evaluate_forces();
  return placed;
}

int Injector::inject_lattice(System& sys, int count, bool check_walls) {
  if (count <= 0) return 0;
  const double dmax = size_.largest();
  const double a = (1.0 + kLatticeGap) * dmax;  // nearest-neighbour distance of the lattice
  Vec3 lo, hi;
  bounds(lo, hi);
  // Hexagonal close packing: triangular layers (rows a apart in x, a*sqrt(3)/2 in y, odd
  // rows shifted by a/2), a*sqrt(2/3) apart in z, every other layer shifted to the hollows.
  const double row = a * std::sqrt(3.0) / 2.0, layer = a * std::sqrt(2.0 / 3.0);
  std::vector<Vec3> sites;
  const double r_site = 0.5 * dmax;
  for (int k = 0;; ++k) {
    const double z = lo.z() + r_site + k * layer;
    if (z > hi.z() - r_site + 1e-12) break;
    const double sx = (k % 2) ? 0.5 * a : 0.0, sy = (k % 2) ? row / 3.0 : 0.0;
    for (int j = 0;; ++j) {
      const double y = lo.y() + r_site + sy + j * row;
      if (y > hi.y() - r_site + 1e-12) break;
      const double shift = (j % 2) ? 0.5 * a : 0.0;
      for (int i = 0;; ++i) {
        const double x = lo.x() + r_site + sx + shift + i * a;
        if (x > hi.x() - r_site + 1e-12) break;
        const Vec3 site(x, y, z);
        if (inside(site, r_site)) sites.push_back(site);
      }
    }
  }
  // Lowest first (layers are generated bottom up, so the order is already by z).
  Occupancy occupied(sys, lo - Vec3::Constant(dmax), hi + Vec3::Constant(dmax), dmax);
  int placed = 0;
  for (const Vec3& x : sites) {
    if (placed == count) break;
    if (occupied.overlaps(x, r_site)) continue;
    if (check_walls && !clear_of_walls(sys, x, r_site)) continue;
    const double r = 0.5 * size_.sample(rng_);  // <= r_site: clear of the site's neighbours
    if (!sys.add_particle(x, velocity_, r).ok()) break;
    occupied.add(x, r);
    ++placed;
  }
  if (placed > 0) sys.evaluate_forces();  // as in inject()
  return placed;
}

}  // namespace dem::jobs::detail
