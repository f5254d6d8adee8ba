// The jobs' particle placement: the barrel pre-fill's lattice and the random injector.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "../core/test_support.hpp"
#include "injector.hpp"

using namespace dem;
using dem::jobs::detail::InjectionRegion;
using dem::jobs::detail::Injector;

namespace {
constexpr double kD = 1e-3;  // diameter of the test spheres, m

SizeDistribution mono() {
  SizeDistribution s;
  s.diameter = kD;
  return s;
}

std::unique_ptr<System> empty_system() {
  SystemConfig c = test::base_config(1e-6);
  c.pp.normal.stiffness = 1000;
  c.pw.normal.stiffness = 1000;
  c.density = 1000;
  auto sys = test::make(c);
  return sys;
}

// Smallest centre distance between any two particles (brute force).
double closest_pair(const Particles& p) {
  double best = 1e300;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) best = std::min(best, (p.x[i] - p.x[j]).norm());
  return best;
}
}  // namespace

// Hexagonal close packing: every sphere of the bulk has 12 neighbours at the lattice
// spacing a and none closer (Conway & Sloane, Sphere Packings, Lattices and Groups, 1999,
// ch. 1 §2.1: kissing number 12, density pi/sqrt(18) = 0.7405 at contact).
TEST(LatticeInjector, FillsABoxFromTheBottomWithAHexagonalClosePacking) {
  auto sys = empty_system();
  InjectionRegion box;
  box.lo = Vec3(0, 0, 0);
  box.hi = Vec3(12 * kD, 12 * kD, 20 * kD);
  Injector inj(box, mono(), Vec3::Zero(), 7);
  const int asked = 2000;
  ASSERT_EQ(inj.inject_lattice(*sys, asked, false), asked);
  const Particles& p = sys->particles();
  ASSERT_EQ(p.size(), std::size_t(asked));
  const double a = (1 + Injector::kLatticeGap) * kD;
  EXPECT_NEAR(closest_pair(p), a, 1e-12);
  // The filled height (its top layer): the bulk below it is checked for the 12 kissing
  // neighbours, and the solid fraction is taken over it.
  double z_top = 0;
  for (std::size_t i = 0; i < p.size(); ++i) z_top = std::max(z_top, p.x[i].z());
  int bulk = 0, twelve = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& xi = p.x[i];
    if (xi.x() < 2 * a || xi.x() > box.hi.x() - 2 * a || xi.y() < 2 * a || xi.y() > box.hi.y() - 2 * a ||
        xi.z() < 2 * a || xi.z() > z_top - 2 * a)
      continue;
    int n = 0;
    for (std::size_t j = 0; j < p.size(); ++j)
      if (j != i && std::abs((p.x[j] - xi).norm() - a) < 1e-9) ++n;
    ++bulk;
    twelve += (n == 12);
  }
  ASSERT_GT(bulk, 20);
  EXPECT_EQ(twelve, bulk);
  // Solid fraction of the filled layers: below HCP's 0.7405 / (1 + gap)^3 = 0.698 by the
  // part rows and columns at the walls of a box 12 diameters wide (0.574 here), and far
  // above random placement's jamming limit of about 0.38.
  const double v_solid = asked * kPi / 6 * kD * kD * kD;
  const double v_filled = box.hi.x() * box.hi.y() * (z_top + 0.5 * kD);
  const double hcp = kPi / std::sqrt(18.0) / std::pow(1 + Injector::kLatticeGap, 3);
  EXPECT_GT(v_solid / v_filled, 0.5);
  EXPECT_LT(v_solid / v_filled, hcp);
}

// The pre-fill's region: the barrel's annulus, below a level, clear of the walls; and far
// denser than random placement can get.
TEST(LatticeInjector, StaysInsideTheAnnulusAndClearOfWallsAndBeatsRandomPlacement) {
  InjectionRegion bar;
  bar.kind = InjectionRegion::Kind::kCylinderX;
  bar.lo = Vec3(0, 0, 0);
  bar.hi = Vec3(30 * kD, 0, 0);
  bar.radius = 8 * kD;
  bar.inner_radius = 3 * kD;
  bar.z_max = 2 * kD;
  auto lattice = empty_system();
  const int wall = test::add_plane(*lattice, Vec3(15 * kD, 0, 0), Vec3(1, 0, 0));  // keeps x >= 15 d
  ASSERT_GE(wall, 0);
  Injector inj(bar, mono(), Vec3::Zero(), 3);
  const int placed = inj.inject_lattice(*lattice, 100000, true);
  const Particles& p = lattice->particles();
  ASSERT_EQ(p.size(), std::size_t(placed));
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double rho = std::hypot(p.x[i].y(), p.x[i].z());
    EXPECT_LE(rho, bar.radius - 0.5 * kD + 1e-12);
    EXPECT_GE(rho, bar.inner_radius + 0.5 * kD - 1e-12);
    EXPECT_LE(p.x[i].z(), bar.z_max);
    EXPECT_GE(p.x[i].x(), 15.5 * kD - 1e-12);
  }
  EXPECT_GE(closest_pair(p), (1 + Injector::kLatticeGap) * kD - 1e-12);
  // Random placement in the same space, 30 tries for each of 100 000 spheres, stalls near
  // its jamming limit (here 0.35 of the space against the lattice's 0.48; both lose the
  // most at the curved walls of a barrel only 16 diameters wide).
  auto random = empty_system();
  ASSERT_GE(test::add_plane(*random, Vec3(15 * kD, 0, 0), Vec3(1, 0, 0)), 0);
  Injector rnd(bar, mono(), Vec3::Zero(), 3);
  const int placed_random = rnd.inject(*random, 100000, 30, true);
  EXPECT_GE(closest_pair(random->particles()), kD - 1e-12);
  EXPECT_GT(placed, 1.25 * placed_random) << placed << " on the lattice, " << placed_random << " at random";
  // Asked for fewer, it places exactly those, and the lowest sites: none of the sites it
  // left is below one it filled.
  auto all = empty_system();
  Injector every(bar, mono(), Vec3::Zero(), 3);
  const int sites = every.inject_lattice(*all, 100000, false);
  auto part = empty_system();
  Injector few(bar, mono(), Vec3::Zero(), 3);
  ASSERT_EQ(few.inject_lattice(*part, 50, false), 50);
  ASSERT_GT(sites, 50);
  // (The system keeps its particles in cell order, so compare positions, not indices.)
  double z_filled = -1e300;
  for (std::size_t i = 0; i < 50; ++i) z_filled = std::max(z_filled, part->particles().x[i].z());
  int at_or_below = 0;
  for (std::size_t i = 0; i < all->particles().size(); ++i) {
    const Vec3& x = all->particles().x[i];
    if (x.z() > z_filled + 1e-12) continue;
    ++at_or_below;
    bool filled = false;
    for (std::size_t k = 0; k < 50; ++k) filled |= (part->particles().x[k] - x).norm() < 1e-12;
    // Every site below the highest one filled is filled; the top layer may be partial.
    if (x.z() < z_filled - 1e-12) {
      EXPECT_TRUE(filled) << "site left empty below the fill at z = " << x.z();
    }
  }
  EXPECT_GE(at_or_below, 50);
}
