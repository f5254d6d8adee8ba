// The feeder's barrel with its inlet window, and the screw's conveying direction.
#include <gtest/gtest.h>

#include <cmath>

#include "dem/geometry/inlet_barrel.hpp"
#include "dem/geometry/shapes.hpp"

using namespace dem;

namespace {
// The short feeder's barrel: R = 22.5 mm, x in [0, 275] mm, open on top over [0, 60] mm.
geom::InletBarrel barrel() {
  auto b = geom::InletBarrel::make(Vec3::Zero(), Vec3::UnitX(), 0.0225, 0.0, 0.275, Vec3::UnitZ(), 0.0, 0.06,
                                   kPi / 2);
  EXPECT_TRUE(b.ok());
  return *b;
}
}  // namespace

TEST(InletBarrel, BehavesAsTheInsideOfTheCylinderAwayFromTheWindow) {
  const auto b = barrel();
  geom::SurfacePoint pts[geom::kMaxSurfacePoints];
  // Bottom of the barrel under the hopper: 2 mm above the wall.
  ASSERT_EQ(b.query(Vec3(0.03, 0, -0.0205), 0.003, pts), 1);
  EXPECT_NEAR(pts[0].distance, 0.002, 1e-12);
  EXPECT_NEAR(pts[0].normal.z(), 1.0, 1e-12);
  // Top of the barrel downstream of the hopper.
  ASSERT_EQ(b.query(Vec3(0.1, 0, 0.0205), 0.003, pts), 1);
  EXPECT_NEAR(pts[0].distance, 0.002, 1e-12);
  EXPECT_NEAR(pts[0].normal.z(), -1.0, 1e-12);
  // Outside the barrel (not in the window): pushed back at any depth.
  ASSERT_EQ(b.query(Vec3(0.1, 0, -0.03), 0.001, pts), 1);
  EXPECT_LT(pts[0].distance, 0);
  // Beyond the open outlet: nothing.
  EXPECT_EQ(b.query(Vec3(0.28, 0, -0.0205), 0.003, pts), 0);
}

TEST(InletBarrel, IsOpenUnderTheHopperWithARimAtTheWindowEdges) {
  const auto b = barrel();
  geom::SurfacePoint pts[geom::kMaxSurfacePoints];
  // Straight up under the hopper, near where the wall would be: open.
  EXPECT_EQ(b.query(Vec3(0.03, 0, 0.0215), 0.003, pts), 0);
  // Up in the hopper, above the barrel: open.
  EXPECT_EQ(b.query(Vec3(0.03, 0, 0.04), 0.003, pts), 0);
  // Next to the downstream rim (x = 60 mm) at the top: the arc edge, at the Euclidean distance.
  ASSERT_EQ(b.query(Vec3(0.0585, 0, 0.0225), 0.003, pts), 1);
  EXPECT_NEAR(pts[0].distance, 0.0015, 1e-12);
  EXPECT_NEAR(pts[0].normal.x(), -1.0, 1e-12);
  // Next to a side edge (y = -22.5 mm, z = 0), just above it: the line edge.
  ASSERT_EQ(b.query(Vec3(0.03, -0.021, 0.001), 0.003, pts), 1);
  EXPECT_NEAR(pts[0].distance, std::hypot(0.0015, 0.001), 1e-12);
  // The window's angle test.
  EXPECT_TRUE(b.in_window(0.03, 0.3));
  EXPECT_FALSE(b.in_window(0.07, 0.3));
  EXPECT_FALSE(b.in_window(0.03, 2.0));
}

// A particle on the hopper's end wall, above the barrel's top, straddling the plane of
// the window's downstream edge (x = 60 mm): the distance must not jump there. Without
// the rim's shadow the point just past the edge saw the barrel wall below it, 10 mm
// "deep" (an overlap of a whole diameter and more: a blow-up had it been listed).
TEST(InletBarrel, DistanceIsContinuousAboveTheBarrelAcrossTheWindowEdge) {
  const auto b = barrel();
  geom::SurfacePoint in[geom::kMaxSurfacePoints], out[geom::kMaxSurfacePoints];
  const double z = 0.0325;  // 10 mm above the barrel's top
  ASSERT_EQ(b.query(Vec3(0.06 - 1e-9, 0, z), 0.02, in), 1);
  ASSERT_EQ(b.query(Vec3(0.06 + 1e-9, 0, z), 0.02, out), 1);
  EXPECT_NEAR(in[0].distance, 0.01, 1e-8);
  EXPECT_NEAR(out[0].distance, 0.01, 1e-8);
  EXPECT_NEAR(out[0].normal.z(), 1.0, 1e-6);
  // Further along, the edge recedes: the distance is the Euclidean one to it.
  ASSERT_EQ(b.query(Vec3(0.065, 0, z), 0.02, out), 1);
  EXPECT_NEAR(out[0].distance, std::hypot(0.005, 0.01), 1e-12);
  // Past the shadow (further from the edge than above the barrel) a point outside the
  // barrel is pushed back into it again, at any depth.
  ASSERT_EQ(b.query(Vec3(0.08, 0, z), 0.001, out), 1);
  EXPECT_NEAR(out[0].distance, -0.01, 1e-12);
  // Outside the window's angle (beside the barrel) nothing changes: the wall.
  ASSERT_EQ(b.query(Vec3(0.061, -0.03, -0.005), 0.001, out), 1);
  EXPECT_NEAR(out[0].distance, 0.0225 - std::hypot(0.03, 0.005), 1e-12);
}

// Handedness -1 and a positive rotation about +x carry the flight surface toward +x (the
// outlet): at a fixed world angle, turning the body by +a moves the surface by -c a.
TEST(ScrewHandedness, LeftHandedFlightTurningPositiveConveysTowardPlusX) {
  auto s = geom::ScrewFlight::make(0.0, 0.275, 0.009, 0.0175, 0.03, 0.002, -1);
  ASSERT_TRUE(s.ok());
  const double c = s->axial_advance_per_radian();
  EXPECT_LT(c, 0);
  const double omega = 2 * kPi * 0.8 * 33;
  EXPECT_GT(-c * omega, 0) << "surface speed along x";
  EXPECT_NEAR(-c * omega, 0.03 * 0.8 * 33, 1e-12) << "one pitch per revolution";
}

// The barrel a snapshot draws: its vertices on the cylinder, none of its triangles over
// the opening (the window stays open in the picture).
TEST(InletBarrel, ItsPictureIsTheCylinderWithTheWindowOpen) {
  const auto b = barrel();
  geom::SurfaceTiling tiling;
  std::vector<geom::Triangle> tris;
  b.append_triangles(tiling, tris);
  ASSERT_GT(tris.size(), 100u);
  for (const auto& t : tris) {
    for (const Vec3& v : t) EXPECT_NEAR(std::hypot(v.y(), v.z()), 0.0225, 1e-12);
    const Vec3 c = (t[0] + t[1] + t[2]) / 3.0;
    EXPECT_FALSE(b.in_window(c.x(), std::atan2(c.y(), c.z()))) << "a triangle over the opening at " << c.transpose();
  }
}
