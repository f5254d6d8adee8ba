#pragma once
// Places particles in a region on demand: at random free spots (the jobs' hopper top-up
// and the repose pour) or on a lattice from the bottom up (the barrel pre-fill). Unlike the
// core's rate-based inserter it keeps no backlog: a call asks for n particles now, and a
// full region costs a bounded number of tries and places fewer. Its random state is part
// of the job's checkpoint.
#include <array>
#include <cstdint>

#include "dem/system.hpp"

namespace dem::jobs::detail {

struct InjectionRegion {
  enum class Kind { kBox, kCylinderZ, kCylinderX };
  Kind kind = Kind::kBox;
  Vec3 lo = Vec3::Zero(), hi = Vec3::Zero();  // box; for cylinders the axial range in lo/hi
  Vec3 center = Vec3::Zero();                 // cylinder axis point (x, y for kCylinderZ; y, z for kCylinderX)
  double radius = 0;                          // cylinder radius
  double inner_radius = 0;                    // kCylinderX: keep out of the shaft
  double z_max = 1e300;                       // kCylinderX: fill level (positions above are skipped)
};

class Injector {
 public:
  Injector(InjectionRegion region, SizeDistribution size, Vec3 velocity, std::uint64_t seed)
      : region_(region), size_(size), velocity_(velocity), rng_(seed) {}

  // Tries to place `count` particles, each with `attempts` random tries, clear of every
  // other particle and, when `check_walls`, of every wall (at its current angle).
  // Returns how many were placed.
  int inject(System& sys, int count, int attempts, bool check_walls);

  // Places up to `count` particles on a hexagonal close-packed lattice of spacing
  // (1 + kLatticeGap) x the largest diameter, filling the region's lowest sites first, clear
  // of every other particle and, when `check_walls`, of every wall. Random placement jams
  // at a solid fraction near 0.38 (Torquato, Random Heterogeneous Materials, 2002, §3.4),
  // short of a settled bed's 0.55-0.6; the lattice holds up to 0.74 / (1 + gap)^3, so a
  // pre-filled barrel can start at the fill a running feeder keeps. Returns how many.
  int inject_lattice(System& sys, int count, bool check_walls);
  static constexpr double kLatticeGap = 0.02;

  // A region that moves (the repose tester's pour point rising with the heap).
  void set_region(const InjectionRegion& region) { region_ = region; }

  const std::array<std::uint64_t, 4>& rng_state() const { return rng_.state(); }
  void set_rng_state(const std::array<std::uint64_t, 4>& s) { rng_.set_state(s); }

 private:
  Vec3 sample(double r);
  bool inside(const Vec3& x, double r) const;  // sphere (x, r) inside the region
  void bounds(Vec3& lo, Vec3& hi) const;       // the region's bounding box
  InjectionRegion region_;
  SizeDistribution size_;
  Vec3 velocity_;
  Random rng_;
};

// True when a sphere (x, r) is clear of every wall of the system (nothing closer than r,
// not behind a one-sided wall, not inside a solid).
bool clear_of_walls(const System& sys, const Vec3& x, double r);

}  // namespace dem::jobs::detail
