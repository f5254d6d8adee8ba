// Tests of the analytic wall shapes. Expected values are either textbook distances (point to
// plane, to a cylinder's axis, to a line in the meridian plane) or a brute-force minimum
// over a dense sampling of the surface.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "dem/geometry/shapes.hpp"

namespace dem::geom {
namespace {

constexpr double kTight = 1e-12;

// Every contact must satisfy the interface contract: unit normal and
// p == point + distance * normal.
void expect_consistent(const Vec3& p, const SurfacePoint& sp, double tol = 1e-10) {
  EXPECT_NEAR(sp.normal.norm(), 1.0, 1e-12);
  EXPECT_LT((sp.point + sp.distance * sp.normal - p).norm(), tol)
      << "p=" << p.transpose() << " point=" << sp.point.transpose() << " n=" << sp.normal.transpose()
      << " d=" << sp.distance;
}

// ----------------------------------------------------------------------------- Plane
TEST(GeometryPlane, SignedDistanceIsProjectionOnNormal) {
  auto pl = Plane::make(Vec3(0, 0, 1), Vec3(0, 0, 2));
  ASSERT_TRUE(pl.ok());
  SurfacePoint out[kMaxSurfacePoints];
  // Textbook point-plane distance (p - x0) . n with n normalised.
  Vec3 p(3, 4, 2.5);
  ASSERT_EQ(pl->query(p, 2.0, out), 1);
  EXPECT_NEAR(out[0].distance, 1.5, kTight);
  EXPECT_TRUE(out[0].point.isApprox(Vec3(3, 4, 1)));
  expect_consistent(p, out[0]);
  // Behind the one-sided plane: negative distance, normal still the plane normal.
  p = Vec3(0, 0, 0.2);
  ASSERT_EQ(pl->query(p, 0.1, out), 1);
  EXPECT_NEAR(out[0].distance, -0.8, kTight);
  EXPECT_TRUE(out[0].normal.isApprox(Vec3::UnitZ()));
  // Beyond max_distance: nothing.
  EXPECT_EQ(pl->query(Vec3(0, 0, 3), 1.0, out), 0);
  // Tilted plane: x + y = 1, distance (x + y - 1)/sqrt(2).
  auto tilt = Plane::make(Vec3(1, 0, 0), Vec3(1, 1, 0));
  ASSERT_TRUE(tilt.ok());
  p = Vec3(2, 2, 7);
  ASSERT_EQ(tilt->query(p, 10, out), 1);
  EXPECT_NEAR(out[0].distance, 3 / std::sqrt(2.0), kTight);
  expect_consistent(p, out[0]);
}

TEST(GeometryPlane, BoundsAxisymmetryAndValidation) {
  auto pl = Plane::make(Vec3(0, 0, 1), Vec3(0, 0, 1));
  ASSERT_TRUE(pl.ok());
  EXPECT_EQ(pl->bounds().lo.z(), 1.0);
  EXPECT_EQ(pl->bounds().hi.z(), 1.0);
  EXPECT_LT(pl->bounds().lo.x(), -1e299);
  EXPECT_TRUE(pl->is_axisymmetric_about(Vec3(5, 5, 0), Vec3(0, 0, -3)));
  EXPECT_FALSE(pl->is_axisymmetric_about(Vec3(0, 0, 0), Vec3(1, 0, 0)));
  auto bad = Plane::make(Vec3(0, 0, 0), Vec3(0, 0, 0));
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().field, "normal");
  EXPECT_FALSE(Plane::make(Vec3(NAN, 0, 0), Vec3(0, 0, 1)).ok());
}

// ----------------------------------------------------------------------------- Disk
TEST(GeometryDisk, FaceRimAndHole) {
  auto d = Disk::make(Vec3::Zero(), Vec3::UnitZ(), 1.0, 0.3);
  ASSERT_TRUE(d.ok());
  SurfacePoint out[kMaxSurfacePoints];
  // Above the annulus: straight down.
  Vec3 p(0.5, 0, 0.2);
  ASSERT_EQ(d->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, 0.2, kTight);
  EXPECT_TRUE(out[0].normal.isApprox(Vec3::UnitZ()));
  // Below it (two-sided): same distance, normal flipped.
  p = Vec3(0.5, 0, -0.2);
  ASSERT_EQ(d->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, 0.2, kTight);
  EXPECT_TRUE(out[0].normal.isApprox(-Vec3::UnitZ()));
  // Beyond the outer rim: distance to the rim circle, sqrt(0.3^2 + 0.4^2) = 0.5.
  p = Vec3(0, 1.3, 0.4);
  ASSERT_EQ(d->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, 0.5, kTight);
  EXPECT_TRUE(out[0].point.isApprox(Vec3(0, 1, 0)));
  expect_consistent(p, out[0]);
  // Over the hole: distance to the inner rim, sqrt(0.2^2 + 0.1^2).
  p = Vec3(0.1, 0, 0.1);
  ASSERT_EQ(d->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, std::sqrt(0.05), kTight);
  EXPECT_TRUE(out[0].point.isApprox(Vec3(0.3, 0, 0)));
  // On the axis above the hole: every inner-rim point is at sqrt(0.3^2 + 0.4^2).
  p = Vec3(0, 0, 0.4);
  ASSERT_EQ(d->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, 0.5, kTight);
  expect_consistent(p, out[0]);
  EXPECT_EQ(d->query(Vec3(0.5, 0, 0.2), 0.2, out), 0);  // distance must be strictly below
  EXPECT_TRUE(d->is_axisymmetric_about(Vec3(0, 0, 3), Vec3(0, 0, 1)));
  EXPECT_FALSE(d->is_axisymmetric_about(Vec3(0.1, 0, 3), Vec3(0, 0, 1)));
  EXPECT_NEAR(d->bounds().hi.x(), 1.0, kTight);
  EXPECT_NEAR(d->bounds().hi.z(), 0.0, kTight);
  EXPECT_EQ(Disk::make(Vec3::Zero(), Vec3::UnitZ(), 1.0, 1.0).error().field, "inner_radius");
  EXPECT_EQ(Disk::make(Vec3::Zero(), Vec3::UnitZ(), -1.0).error().field, "radius");
}

// ----------------------------------------------------------------------------- Cylinders
TEST(GeometryCylinder, InsideBarrelDistanceIsRadiusMinusRadialDistance) {
  auto c = CylinderInside::make(Vec3::Zero(), Vec3(0, 0, 2), 0.5, 0.0, 1.0);
  ASSERT_TRUE(c.ok());
  SurfacePoint out[kMaxSurfacePoints];
  Vec3 p(0.2, 0, 0.5);
  ASSERT_EQ(c->query(p, 0.4, out), 1);
  EXPECT_NEAR(out[0].distance, 0.3, kTight);
  EXPECT_TRUE(out[0].normal.isApprox(Vec3(-1, 0, 0)));
  EXPECT_TRUE(out[0].point.isApprox(Vec3(0.5, 0, 0.5)));
  expect_consistent(p, out[0]);
  p = Vec3(0, 0.7, 0.5);  // outside the barrel: behind the one-sided wall
  ASSERT_EQ(c->query(p, 0.4, out), 1);
  EXPECT_NEAR(out[0].distance, -0.2, kTight);
  expect_consistent(p, out[0]);
  EXPECT_EQ(c->query(Vec3(0.45, 0, 1.01), 0.4, out), 0);  // beyond the axial range
  EXPECT_EQ(c->query(Vec3(0.0, 0, 0.5), 0.4, out), 0);    // farther than max_distance
  EXPECT_TRUE(c->is_axisymmetric_about(Vec3(0, 0, -7), Vec3(0, 0, -1)));
  EXPECT_FALSE(c->is_axisymmetric_about(Vec3(0.01, 0, 0), Vec3(0, 0, 1)));
  EXPECT_FALSE(c->is_axisymmetric_about(Vec3(0, 0, 0), Vec3(0, 0.01, 1)));
  EXPECT_NEAR(c->bounds().lo.x(), -0.5, kTight);
  EXPECT_NEAR(c->bounds().hi.z(), 1.0, kTight);
  EXPECT_EQ(CylinderInside::make(Vec3::Zero(), Vec3::UnitZ(), 0.5, 1.0, 1.0).error().field, "s1");
}

TEST(GeometryCylinder, OutsideShaftDistanceIsRadialDistanceMinusRadius) {
  auto c = CylinderOutside::make(Vec3(1, 0, 0), Vec3::UnitX(), 0.1, -1.0, 1.0);
  ASSERT_TRUE(c.ok());
  SurfacePoint out[kMaxSurfacePoints];
  Vec3 p(1.5, 0.3, 0);
  ASSERT_EQ(c->query(p, 0.25, out), 1);
  EXPECT_NEAR(out[0].distance, 0.2, kTight);
  EXPECT_TRUE(out[0].normal.isApprox(Vec3::UnitY()));
  expect_consistent(p, out[0]);
  p = Vec3(1.5, 0, -0.05);  // inside the shaft
  ASSERT_EQ(c->query(p, 0.25, out), 1);
  EXPECT_NEAR(out[0].distance, -0.05, kTight);
  EXPECT_TRUE(out[0].normal.isApprox(-Vec3::UnitZ()));
  expect_consistent(p, out[0]);
  EXPECT_EQ(c->query(Vec3(2.01, 0.12, 0), 0.25, out), 0);  // open end
  EXPECT_TRUE(c->is_axisymmetric_about(Vec3(5, 0, 0), Vec3(1, 0, 0)));
}

// ----------------------------------------------------------------------------- Cone
TEST(GeometryCone, MeridianDistanceToGeneratingSegment) {
  // 45 degree funnel: rho = 0.1 + s for s in [0, 1].
  auto c = Cone::make(Vec3::Zero(), Vec3::UnitZ(), 0.0, 0.1, 1.0, 1.1);
  ASSERT_TRUE(c.ok());
  SurfacePoint out[kMaxSurfacePoints];
  // Point-line distance in the meridian plane: |rho - s - 0.1| / sqrt(2).
  Vec3 p(0, 0.5, 0.3);
  ASSERT_EQ(c->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, 0.1 / std::sqrt(2.0), kTight);
  expect_consistent(p, out[0]);
  // Outside the funnel the same formula, normal pointing outwards.
  p = Vec3(0.8, 0, 0.4);
  ASSERT_EQ(c->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, 0.3 / std::sqrt(2.0), kTight);
  EXPECT_GT(out[0].normal.x(), 0);
  expect_consistent(p, out[0]);
  // Below the small rim on the axis: the rim circle, sqrt(0.3^2 + 0.1^2) away.
  p = Vec3(0, 0, -0.3);
  ASSERT_EQ(c->query(p, 1, out), 1);
  EXPECT_NEAR(out[0].distance, std::sqrt(0.1), kTight);
  expect_consistent(p, out[0]);
  EXPECT_EQ(c->query(Vec3(0, 0, 2), 0.5, out), 0);
  EXPECT_TRUE(c->is_axisymmetric_about(Vec3(0, 0, 1), Vec3(0, 0, 1)));
  EXPECT_NEAR(c->bounds().hi.y(), 1.1, kTight);
  EXPECT_FALSE(Cone::make(Vec3::Zero(), Vec3::UnitZ(), 0.0, 0.0, 1.0, 0.0).ok());
}

// Brute force: minimum distance to a dense set of surface samples. Any sample is a surface
// point, so the exact distance can never exceed it; and the exact closest point has a sample
// within `resolution`, so the brute-force value exceeds the exact one by at most that.
double brute_min(const std::vector<Vec3>& samples, const Vec3& p) {
  double best = 1e300;
  for (const Vec3& s : samples) best = std::min(best, (s - p).squaredNorm());
  return std::sqrt(best);
}

TEST(GeometryBruteForce, ConeEqualsDenseSampling) {
  const Vec3 axis_point(0.1, -0.2, 0.3);
  const Vec3 axis_dir = Vec3(1, 2, 2).normalized();
  auto c = Cone::make(axis_point, axis_dir, -0.1, 0.05, 0.2, 0.25);
  ASSERT_TRUE(c.ok());
  // Orthonormal frame about the axis for sampling.
  const Vec3 e1 = axis_dir.cross(Vec3::UnitX()).normalized();
  const Vec3 e2 = axis_dir.cross(e1);
  std::vector<Vec3> samples;
  const int ns = 300, na = 1200;
  for (int i = 0; i <= ns; ++i) {
    const double s = -0.1 + 0.3 * i / ns;
    const double r = 0.05 + 0.2 * i / ns;
    for (int j = 0; j < na; ++j) {
      const double a = 2 * kPi * j / na;
      samples.push_back(axis_point + s * axis_dir + r * (std::cos(a) * e1 + std::sin(a) * e2));
    }
  }
  // Spacing: generator step sqrt(0.001^2 + 0.000667^2), arc step 2 pi 0.25 / 1200.
  const double resolution = 0.5 * std::hypot(std::hypot(0.001, 0.2 / 300), 2 * kPi * 0.25 / na);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.35, 0.35);
  SurfacePoint out[kMaxSurfacePoints];
  const double max_d = 0.08;
  int hits = 0;
  for (int k = 0; k < 400; ++k) {
    const Vec3 p = axis_point + Vec3(u(rng), u(rng), u(rng));
    const double ref = brute_min(samples, p);
    const int n = c->query(p, max_d, out);
    if (ref < max_d - resolution) {
      ASSERT_EQ(n, 1) << p.transpose();
    }
    if (n == 1) {
      ++hits;
      EXPECT_LE(out[0].distance, ref + 1e-12);
      EXPECT_GE(out[0].distance, ref - resolution);
      expect_consistent(p, out[0]);
    }
  }
  EXPECT_GT(hits, 40);
}

// ----------------------------------------------------------------------------- BoxHopper
TEST(GeometryBoxHopper, FacesCornersAndSharedEdges) {
  // Faces x = +-(0.1 + 0.4 z), y = +-(0.1 + 0.4 z), z in [0, 1].
  auto h = BoxHopper::make(Vec3::Zero(), 0.2, 0.2, 1.0, 1.0, 1.0);
  ASSERT_TRUE(h.ok());
  SurfacePoint out[kMaxSurfacePoints];
  const double k = std::sqrt(1.16);  // |(1, 0, -0.4)|
  // On the axis: all four faces at (0.1 + 0.4 * 0.5) / k (point-plane distance).
  Vec3 p(0, 0, 0.5);
  ASSERT_EQ(h->query(p, 0.5, out), 4);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(out[i].distance, 0.3 / k, kTight);
    expect_consistent(p, out[i]);
  }
  // Inside corner: touches the +x and +y faces, each at (0.3 - 0.25) / k.
  p = Vec3(0.25, 0.25, 0.5);
  ASSERT_EQ(h->query(p, 0.1, out), 2);
  EXPECT_EQ(out[0].element, 0);
  EXPECT_EQ(out[1].element, 2);
  for (int i = 0; i < 2; ++i) EXPECT_NEAR(out[i].distance, 0.05 / k, kTight);
  // Outside, facing the corner edge x = y = 0.1 + 0.4 z: one contact, on that edge.
  p = Vec3(0.5, 0.5, 0.5);
  ASSERT_EQ(h->query(p, 0.5, out), 1);
  EXPECT_NEAR(out[0].point.x(), out[0].point.y(), 1e-12);
  EXPECT_NEAR(out[0].point.x(), 0.1 + 0.4 * out[0].point.z(), 1e-12);
  EXPECT_EQ(out[0].element, 0);
  expect_consistent(p, out[0]);
  // Outside in front of the +x face near the edge: the +y face's edge point is not a
  // second contact.
  p = Vec3(0.45, 0.28, 0.5);
  ASSERT_EQ(h->query(p, 0.3, out), 1);
  EXPECT_EQ(out[0].element, 0);
  EXPECT_NEAR(out[0].distance, (0.45 - 0.3) / k, kTight);
  EXPECT_EQ(h->query(Vec3(0, 0, 1.5), 0.2, out), 0);
  EXPECT_FALSE(h->is_axisymmetric_about(Vec3::Zero(), Vec3::UnitZ()));
  EXPECT_NEAR(h->bounds().hi.x(), 0.5, kTight);
  EXPECT_EQ(BoxHopper::make(Vec3::Zero(), 0.2, 0.2, 1.0, 1.0, 0.0).error().field, "height");
}

TEST(GeometryBruteForce, BoxHopperEqualsDenseSampling) {
  auto h = BoxHopper::make(Vec3(0.0, 0.0, 0.1), 0.1, 0.06, 0.4, 0.3, 0.3);
  ASSERT_TRUE(h.ok());
  std::vector<Vec3> samples;
  const int n = 400;
  for (int f = 0; f < BoxHopper::kFaceCount; ++f) {
    for (int i = 0; i <= n; ++i) {
      for (int j = 0; j <= n; ++j) {
        const double a = double(i) / n, b = double(j) / n;
        // Bilinear walk over the trapezoid: along the bottom/top edges, then up.
        const Vec3 bottom = h->corner(f, 0) + a * (h->corner(f, 1) - h->corner(f, 0));
        const Vec3 top = h->corner(f, 3) + a * (h->corner(f, 2) - h->corner(f, 3));
        samples.push_back(bottom + b * (top - bottom));
      }
    }
  }
  // Largest grid cell: 0.4 / 400 along the top edge by slant height / 400.
  const double resolution = 0.5 * std::hypot(0.4 / n, std::hypot(0.3, 0.15) / n) + 1e-12;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> ux(-0.3, 0.3), uz(0.0, 0.5);
  SurfacePoint out[kMaxSurfacePoints];
  const double max_d = 0.05;
  int hits = 0;
  for (int k = 0; k < 400; ++k) {
    const Vec3 p(ux(rng), ux(rng), uz(rng));
    const double ref = brute_min(samples, p);
    const int m = h->query(p, max_d, out);
    if (ref < max_d - resolution) {
      ASSERT_GE(m, 1) << p.transpose();
    }
    if (m == 0) continue;
    ++hits;
    double best = 1e300;
    for (int i = 0; i < m; ++i) {
      expect_consistent(p, out[i]);
      best = std::min(best, out[i].distance);
    }
    EXPECT_LE(best, ref + 1e-12);
    EXPECT_GE(best, ref - resolution);
  }
  EXPECT_GT(hits, 40);
}

// ----------------------------------------------------------------------------- ScrewFlight
struct FlightCase {
  double x0 = 0.0, x1 = 0.1, rs = 0.01, ro = 0.04, pitch = 0.04, t = 0.008;
  int hand = 1;
  double phase = 0.3;
  ScrewFlight make() const { return *ScrewFlight::make(x0, x1, rs, ro, pitch, t, hand, phase); }
};

// Distance from a point at radius r to a helicoid of slope c whose sheet crosses the point's
// meridian `gap` away along x (radius never clamped: r cos psi stays inside the flight):
// min over psi of (gap - c psi)^2 + r^2 sin^2 psi, by a scan with step 1e-6 (error ~1e-16).
double helicoid_scan(double gap, double r, double c) {
  double best = 1e300;
  for (int i = -1000000; i <= 1000000; ++i) {
    const double psi = i * 1e-6;
    const double ax = gap - std::abs(c) * psi, sn = r * std::sin(psi);
    best = std::min(best, ax * ax + sn * sn);
  }
  return std::sqrt(best);
}

TEST(GeometryScrewFlight, Validation) {
  EXPECT_EQ(ScrewFlight::make(0, 1, 0.1, 0.05, 0.1, 0.01, 1).error().field, "outer_radius");
  EXPECT_EQ(ScrewFlight::make(0, 1, 0.01, 0.05, 0.1, 0.1, 1).error().field, "thickness");
  EXPECT_EQ(ScrewFlight::make(0, 1, 0.01, 0.05, 0.1, 0.01, 0).error().field, "handedness");
  EXPECT_EQ(ScrewFlight::make(1, 1, 0.01, 0.05, 0.1, 0.01, 1).error().field, "x1");
  EXPECT_EQ(ScrewFlight::make(0, 1, 0.01, 0.05, -0.1, 0.01, 1).error().field, "pitch");
  auto s = ScrewFlight::make(0, 1, 0.01, 0.05, 0.1, 0.01, -1);
  ASSERT_TRUE(s.ok());
  EXPECT_NEAR(s->axial_advance_per_radian(), -0.1 / (2 * kPi), kTight);
  EXPECT_FALSE(s->is_axisymmetric_about(Vec3::Zero(), Vec3::UnitX()));
  EXPECT_NEAR(s->bounds().hi.y(), 0.05, kTight);
  EXPECT_NEAR(s->bounds().lo.x(), 0.0, kTight);
}

TEST(GeometryScrewFlight, AnalyticPoints) {
  for (int hand : {1, -1}) {
    FlightCase fc;
    fc.hand = hand;
    const ScrewFlight s = fc.make();
    const double c = s.axial_advance_per_radian();
    SurfacePoint out[kMaxSurfacePoints];
    // A point on the mid-surface at radius r, angle a: x = c (a - phase) + k pitch.
    const double r = 0.025, a = 1.1;
    const Vec3 mid(c * (a - fc.phase) + fc.pitch, r * std::cos(a), r * std::sin(a));
    ASSERT_TRUE(s.contains(mid));
    ASSERT_EQ(s.query(mid, 0.001, out), 1);
    // Locally the face is a plane tilted by the helix angle atan(c / r) from the
    // cross-section, t/2 away along x: perpendicular distance about (t/2) r / sqrt(r^2 + c^2).
    // Exact reference: a fine scan of the distance to the face along its helix parameter.
    EXPECT_NEAR(out[0].distance, -0.5 * fc.t * r / std::hypot(r, c), 1e-7);
    EXPECT_NEAR(out[0].distance, -helicoid_scan(0.5 * fc.t, r, c), 1e-12);
    EXPECT_LT(out[0].distance, 0);
    expect_consistent(mid, out[0]);
    // The normal points out through the nearer face (+x side for element 0).
    EXPECT_TRUE(out[0].element == 0 || out[0].element == 1);

    // Radially outside the rim band, on the flight's own mid-surface angle: the rim.
    const double rr = fc.ro + 0.003;
    const Vec3 beyond(c * (a - fc.phase) + fc.pitch, rr * std::cos(a), rr * std::sin(a));
    ASSERT_EQ(s.query(beyond, 0.005, out), 1);
    EXPECT_EQ(out[0].element, 2);
    EXPECT_NEAR(out[0].distance, 0.003, 1e-14);
    EXPECT_NEAR(out[0].normal.x(), 0.0, 1e-14);
    expect_consistent(beyond, out[0]);

    // Half-way between two turns, gap (pitch - t) = 0.032: both neighbouring faces,
    // the +t/2 face of the lower turn (element 0) and the -t/2 face of the upper (1).
    const Vec3 gap(mid.x() + 0.5 * fc.pitch, mid.y(), mid.z());
    const int n = s.query(gap, 0.02, out);
    ASSERT_EQ(n, 2);
    EXPECT_NE(out[0].element, out[1].element);
    for (int i = 0; i < n; ++i) {
      EXPECT_GT(out[i].distance, 0);
      EXPECT_NEAR(out[i].distance, helicoid_scan(0.5 * (fc.pitch - fc.t), r, c), 1e-12);
      expect_consistent(gap, out[i]);
    }
    // Beyond the ends: no contact.
    EXPECT_EQ(s.query(Vec3(-0.001, 0.02, 0.0), 0.01, out), 0);
    EXPECT_EQ(s.query(Vec3(0.1001, 0.02, 0.0), 0.01, out), 0);
    // Far outside radially.
    EXPECT_EQ(s.query(Vec3(0.05, 0.06, 0.0), 0.01, out), 0);
  }
}

// Surface samples of the flight near axial position px (|x - px| <= window), spaced at
// most `step` (arc length) along both parameters: both faces and the rim band.
void flight_samples(const ScrewFlight& s, double px, double window, double step, std::vector<Vec3>& out) {
  out.clear();
  const double c = s.axial_advance_per_radian();
  const double dphi = step / std::hypot(s.outer_radius(), c);
  const int nr = static_cast<int>(std::ceil((s.outer_radius() - s.shaft_radius()) / step));
  const int nd = static_cast<int>(std::ceil(s.thickness() / step));
  auto add_sheet = [&](double dx, bool rim) {
    // x = c (phi - phase) + dx over the window: phi range from the linear relation.
    double pa = (px - window - dx) / c + s.phase(), pb = (px + window - dx) / c + s.phase();
    if (pa > pb) std::swap(pa, pb);
    const int np = static_cast<int>(std::ceil((pb - pa) / dphi));
    for (int i = 0; i <= np; ++i) {
      const double phi = pa + (pb - pa) * i / np;
      const double cs = std::cos(phi), sn = std::sin(phi);
      if (!rim) {
        const double x = c * (phi - s.phase()) + dx;
        if (x < s.x0() || x > s.x1()) continue;
        for (int j = 0; j <= nr; ++j) {
          const double r = s.shaft_radius() + (s.outer_radius() - s.shaft_radius()) * j / nr;
          out.emplace_back(x, r * cs, r * sn);
        }
      } else {
        for (int j = 0; j <= nd; ++j) {
          const double x = c * (phi - s.phase()) - 0.5 * s.thickness() + s.thickness() * j / nd;
          if (x < s.x0() || x > s.x1()) continue;
          out.emplace_back(x, s.outer_radius() * cs, s.outer_radius() * sn);
        }
      }
    }
  };
  add_sheet(+0.5 * s.thickness(), false);
  add_sheet(-0.5 * s.thickness(), false);
  add_sheet(0.0, true);
}

// Is q on the flight's reported surface (a face or the rim band)?
bool on_flight_surface(const ScrewFlight& s, const Vec3& q, double tol) {
  const double r = std::hypot(q.y(), q.z());
  const double off = s.axial_offset(q);
  const double ht = 0.5 * s.thickness();
  const bool on_rim = std::abs(r - s.outer_radius()) <= tol && std::abs(off) <= ht + tol;
  const bool on_face = r >= s.shaft_radius() - tol && r <= s.outer_radius() + tol &&
                       std::abs(std::abs(off) - ht) <= tol;
  // Without a shaft every face reaches the axis, and each axis point lies on it (some angle).
  const bool on_axis = s.shaft_radius() == 0 && r <= tol;
  return on_rim || on_face || on_axis;
}

// query() (lower-bound rejection, then Newton from the analytic guess) must give exactly what
// the robust windowed search query_reference() gives: same contacts in the same order, same
// elements, points and distances to 1e-12 of the flight size. Points cover the gap between
// turns, the inside of the flight, beyond the rim, inside the shaft and near the ends, with
// max_distance from 0 up to beyond rho / 2 (where query() itself uses the robust search).
TEST(GeometryScrewFlight, FastPathMatchesReference) {
  FlightCase feeder;  // the screw-feeder flight: r_o 17.5 mm, shaft 9 mm, pitch 30 mm, t 2 mm
  feeder.x0 = 0.0;
  feeder.x1 = 0.3;
  feeder.rs = 0.009;
  feeder.ro = 0.0175;
  feeder.pitch = 0.030;
  feeder.t = 0.002;
  feeder.phase = 0.0;
  FlightCase tight;
  tight.rs = 0.0;
  tight.ro = 0.05;
  tight.pitch = 0.015;
  tight.t = 0.01;
  tight.phase = -2.0;
  FlightCase left;
  left.hand = -1;
  const FlightCase cases[] = {feeder, FlightCase{}, left, tight};
  int seed = 11;
  for (const FlightCase& fc : cases) {
    const ScrewFlight s = fc.make();
    const double tol = 1e-11 * fc.ro;
    std::mt19937 rng(seed++);
    std::uniform_real_distribution<double> ux(fc.x0 - 0.01 * fc.pitch, fc.x1 + 0.01 * fc.pitch);
    std::uniform_real_distribution<double> ur(0.0, fc.ro + 0.2 * fc.ro), ua(-kPi, kPi), u01(0.0, 1.0);
    SurfacePoint a[kMaxSurfacePoints], b[kMaxSurfacePoints];
    int contacts = 0;
    for (int k = 0; k < 40000; ++k) {
      // Half the points within a few thicknesses of a face (axially), where contacts are.
      const double r = ur(rng), ang = ua(rng);
      double x = ux(rng);
      if (k % 2 == 0) {
        const double mid = s.axial_advance_per_radian() * (ang - fc.phase) +
                           fc.pitch * std::round((x - s.axial_advance_per_radian() * (ang - fc.phase)) / fc.pitch);
        x = mid + (u01(rng) - 0.5) * 4 * fc.t;
      }
      const Vec3 p(x, r * std::cos(ang), r * std::sin(ang));
      // Realistic ranges (particle radii) mostly, with 0, t/2 and large ones mixed in.
      const double choices[] = {0.0, 0.5 * fc.t, 0.3 * fc.ro, 0.75 * fc.ro};
      const double max_d = k % 8 < 4 ? choices[k % 8] : (0.0005 + 0.0025 * u01(rng));
      const int na = s.query(p, max_d, a);
      const int nb = s.query_reference(p, max_d, b);
      ASSERT_EQ(na, nb) << "p=" << p.transpose() << " max_d=" << max_d;
      for (int i = 0; i < na; ++i) {
        EXPECT_EQ(a[i].element, b[i].element) << p.transpose();
        EXPECT_LE((a[i].point - b[i].point).norm(), tol) << p.transpose() << " max_d=" << max_d;
        EXPECT_NEAR(a[i].distance, b[i].distance, tol) << p.transpose() << " max_d=" << max_d;
        EXPECT_LE((a[i].normal - b[i].normal).norm(), 1e-9) << p.transpose();
        expect_consistent(p, a[i], 1e-11);  // unit normal even for p very near the surface
      }
      contacts += na;
    }
    EXPECT_GT(contacts, 10000);
  }
}

// The rejection bound must never drop a contact: points at exactly the contact distance (by
// the reference search) along the normal of random face, rim and rim-edge points, queried
// with max_distance a hair above that distance, always get that contact.
TEST(GeometryScrewFlight, FastPathKeepsContactsAtTheRangeLimit) {
  FlightCase feeder;
  feeder.x0 = 0.0;
  feeder.x1 = 0.3;
  feeder.rs = 0.009;
  feeder.ro = 0.0175;
  feeder.pitch = 0.030;
  feeder.t = 0.002;
  feeder.phase = 0.0;
  const ScrewFlight s = feeder.make();
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> ux(0.05, 0.25), ur(feeder.rs, feeder.ro + 0.004), ua(-kPi, kPi),
      ud(0.00075, 0.0026);
  SurfacePoint ref[kMaxSurfacePoints], out[kMaxSurfacePoints];
  int checked = 0;
  for (int k = 0; k < 20000; ++k) {
    const double r = ur(rng), ang = ua(rng);
    const Vec3 p(ux(rng), r * std::cos(ang), r * std::sin(ang));
    if (s.contains(p)) continue;
    const int nr = s.query_reference(p, 0.003, ref);
    for (int i = 0; i < nr; ++i) {
      const double d = ref[i].distance;
      if (!(d > 0.0005) || d * 2 > r) continue;
      const int n = s.query(p, d * (1 + 1e-12), out);
      bool found = false;
      for (int j = 0; j < n; ++j) {
        if (out[j].element == ref[i].element && (out[j].point - ref[i].point).norm() < 1e-12) found = true;
      }
      EXPECT_TRUE(found) << p.transpose() << " d=" << d;
      ++checked;
    }
  }
  EXPECT_GT(checked, 2000);
}

TEST(GeometryBruteForce, HelicoidFlightEqualsDenseSampling) {
  // Two ordinary flights (right- and left-handed) and a tight one: pitch small against the
  // radius (a flat helicoid, wide search windows), no shaft, thick flight.
  FlightCase tight;
  tight.rs = 0.0;
  tight.ro = 0.05;
  tight.pitch = 0.015;
  tight.t = 0.01;
  tight.phase = -2.0;
  FlightCase left;
  left.hand = -1;
  const struct {
    FlightCase fc;
    int points;
    int seed;
  } cases[] = {{FlightCase{}, 1000, 3}, {left, 1000, 5}, {tight, 150, 8}};
  for (const auto& cs : cases) {
    const FlightCase& fc = cs.fc;
    const ScrewFlight s = fc.make();
    const double max_d = 0.006;
    const double step = 1.5e-4;
    // Spacing <= step along both parameters: a sample within step/sqrt(2) of any point.
    const double resolution = step / std::sqrt(2.0) + 1e-12;
    std::mt19937 rng(cs.seed);
    // Stay half a pitch away from the ends so that the cut ends do not matter.
    std::uniform_real_distribution<double> ux(fc.x0 + 0.5 * fc.pitch, fc.x1 - 0.5 * fc.pitch);
    std::uniform_real_distribution<double> ur(fc.rs, fc.ro + 0.008), ua(-kPi, kPi);
    std::vector<Vec3> samples;
    SurfacePoint out[kMaxSurfacePoints];
    int inside = 0, outside_hits = 0;
    for (int k = 0; k < cs.points; ++k) {
      const double r = ur(rng), a = ua(rng);
      const Vec3 p(ux(rng), r * std::cos(a), r * std::sin(a));
      flight_samples(s, p.x(), max_d + 0.002, step, samples);
      const double ref = brute_min(samples, p);
      const int n = s.query(p, max_d, out);
      for (int i = 0; i < n; ++i) {
        expect_consistent(p, out[i], 1e-11);
        EXPECT_TRUE(on_flight_surface(s, out[i].point, 1e-10)) << out[i].point.transpose();
        EXPECT_LT(out[i].distance, max_d);
      }
      if (s.contains(p)) {
        ++inside;
        ASSERT_EQ(n, 1) << p.transpose();
        EXPECT_LT(out[0].distance, 0);
        EXPECT_LE(-out[0].distance, ref + 1e-12) << p.transpose();
        EXPECT_GE(-out[0].distance, ref - resolution) << p.transpose();
        continue;
      }
      if (ref < max_d - resolution) {
        ASSERT_GE(n, 1) << p.transpose();
      }
      if (n == 0) continue;
      ++outside_hits;
      double best = 1e300;
      for (int i = 0; i < n; ++i) best = std::min(best, out[i].distance);
      EXPECT_GE(best, 0);
      EXPECT_LE(best, ref + 1e-12) << p.transpose();
      EXPECT_GE(best, ref - resolution) << p.transpose();
    }
    EXPECT_GT(inside, cs.points / 20);
    EXPECT_GT(outside_hits, cs.points / 5);
  }
}

}  // namespace
}  // namespace dem::geom

namespace dem::geom {
namespace {

// ----------------------------------------------------------------------------- Pictures
// The triangles a snapshot draws (append_triangles) lie on the surface the contacts see:
// every vertex the shape's own query finds is on the surface to 1e-9 of the shape's size,
// and at most a few (ends of open surfaces, rounded a hair outside) are not found at all.
template <class Shape>
void expect_picture_on_surface(const Shape& shape, double size, int least_triangles) {
  SurfaceTiling tiling;
  tiling.edge = size / 16;
  tiling.clip = Aabb{Vec3::Constant(-size), Vec3::Constant(size)};
  std::vector<Triangle> tris;
  shape.append_triangles(tiling, tris);
  ASSERT_GE(int(tris.size()), least_triangles);
  SurfacePoint out[kMaxSurfacePoints];
  int found = 0, vertices = 0;
  for (const Triangle& t : tris)
    for (const Vec3& v : t) {
      ++vertices;
      const int n = shape.query(v, 1e-6 * size, out);
      if (n == 0) continue;
      ++found;
      double best = 1e300;
      for (int k = 0; k < n; ++k) best = std::min(best, std::abs(out[k].distance));
      ASSERT_LT(best, 1e-9 * size) << "vertex " << v.transpose();
    }
  EXPECT_GE(found, vertices * 19 / 20) << found << " of " << vertices << " vertices on the surface";
}

TEST(GeometryPicture, EveryShapesTrianglesLieOnItsSurface) {
  expect_picture_on_surface(*Plane::make(Vec3(0, 0, 0.1), Vec3(0, 1, 1)), 1.0, 2);
  expect_picture_on_surface(*Disk::make(Vec3(0.1, 0, 0), Vec3::UnitZ(), 1.0, 0.3), 1.0, 24);
  expect_picture_on_surface(*CylinderInside::make(Vec3::Zero(), Vec3(0, 0, 2), 0.5, 0.0, 1.0), 1.0, 24);
  expect_picture_on_surface(*CylinderOutside::make(Vec3(1, 0, 0), Vec3::UnitX(), 0.1, -1.0, 1.0), 1.0, 24);
  expect_picture_on_surface(*Cone::make(Vec3::Zero(), Vec3::UnitZ(), 0.0, 0.1, 1.0, 1.1), 1.0, 24);
  expect_picture_on_surface(*BoxHopper::make(Vec3::Zero(), 0.2, 0.2, 1.0, 1.0, 1.0), 1.0, 8);
  expect_picture_on_surface(FlightCase{}.make(), 0.1, 100);
  FlightCase left;
  left.hand = -1;
  expect_picture_on_surface(left.make(), 0.1, 100);
}

}  // namespace
}  // namespace dem::geom
