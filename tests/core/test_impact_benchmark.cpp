// The DEM benchmark suite of Chung & Ooi (Granular Matter 13 (2011) 643, "Benchmark tests
// for verifying discrete element modelling codes at particle impact level"), tests 1-8,
// run through the core at the jobs' own time step: dt = 0.06 π√(m*/k) of the lightest pair
// (what make_model gives at the default dt_fraction; about 10 steps a contact at e = 0.1). The impact conditions
// are the benchmark's (normal impacts, oblique impacts over the incident angle, impacts
// with spin, two spheres of different size); the material is the seed's (linear spring
// k = 7000 N/m, 1521 kg/m^3, 3 mm spheres), because the question here is whether the
// core's law, at the jobs' step, is the law the docs state. Expectations are analytic:
//   - normal impact: rebound at the set e; contact duration and largest overlap of the
//     linear spring (t_c = π/ω0, δ_max = v/ω0 for e = 1);
//   - gross sliding (the contact slides throughout): the rigid-body impulse law, normal
//     impulse J_n = m*(1 + e) v_n and friction impulse μ J_n opposing the slip, e.g.
//     v_t,f = v_t,i − μ(1 + e) v_n and ω_f R = 5/2 μ(1 + e) v_n for a sphere on a plane
//     (Chung & Ooi's analytic curves for their tests 4-8; Maw, Barber & Fawcett 1976);
//   - sticking (small incident angles): the friction impulse stays below μ J_n and the
//     slip velocity does not grow.
// Each impact is started at several positions within a step (where in a step the surfaces
// first meet), since a granular flow meets them at every one.
#include <cmath>
#include <optional>

#include "dem/contact/law.hpp"
#include "test_support.hpp"

using namespace dem;
using contact::DashpotLaw;

namespace {

constexpr double kK = 7000;       // N/m, the seed's Table 1
constexpr double kRho = 1521;     // kg/m^3
constexpr double kR = 1.5e-3;     // m, the quick preset's spheres
constexpr double kJobStep = 0.06; // dt / π√(m*/k) of the lightest pair (the jobs' dt_fraction)
constexpr int kPhases = 4;        // start positions within a step

struct Sphere {
  double radius = kR;
  Vec3 v = Vec3::Zero();
  Vec3 w = Vec3::Zero();
  double mass() const { return test::sphere_mass(radius, kRho); }
  double inertia() const { return 0.4 * mass() * radius * radius; }
};

struct Material {
  double restitution = 0.1;
  DashpotLaw law = DashpotLaw::kClamped;
  double friction = 0.36;
};

struct Outcome {
  Sphere a, b;          // after the impact (b unused against the wall)
  double duration = 0;  // of non-zero force, s
  double max_overlap = 0;
};

// Sphere `a` above the plane z = 0 (no `b`) or above sphere `b` (centre at the origin),
// meeting along z. `phase` in [0, 1): where in a step the surfaces first meet.
Outcome impact(const Material& mat, Sphere a, std::optional<Sphere> b, double phase) {
  const bool wall = !b.has_value();
  const double m_light = std::min(a.mass(), wall ? a.mass() : b->mass());
  SystemConfig c = test::base_config(kJobStep * contact::step_time_scale(kK, 0.5 * m_light));
  c.density = kRho;
  c.skin = 0.2 * kR;
  for (auto* ip : {&c.pp, &c.pw}) {
    ip->normal.stiffness = kK;
    ip->normal.restitution = mat.restitution;
    ip->normal.law = mat.law;
    ip->tangential.friction = mat.friction;
  }
  auto sys = test::make(c);
  const double v_n = -(a.v - (wall ? Vec3::Zero() : b->v)).z();  // closing speed
  // The surfaces meet `phase` of a step after a step's end: start a few steps short.
  const double gap = v_n * c.dt * (3.0 - phase);
  const double below = wall ? 0.0 : b->radius;
  if (wall) test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ());
  EXPECT_TRUE(sys->add_particle(Vec3(0, 0, below + a.radius + gap), a.v, a.radius).ok());
  sys->mutable_particles().w[0] = a.w;  // in the order added until the first list build
  if (!wall) {
    EXPECT_TRUE(sys->add_particle(Vec3::Zero(), b->v, b->radius).ok());
    sys->mutable_particles().w[1] = b->w;
  }
  sys->invalidate_lists();
  Outcome out;
  int force_steps = 0;
  bool started = false;
  for (int s = 0; s < 100000; ++s) {
    EXPECT_TRUE(sys->step().ok());
    const auto& p = sys->particles();
    const std::size_t ia = test::index_of(p, 0);
    const bool force = p.f[ia].squaredNorm() > 0;
    force_steps += force;
    started |= force;
    const double dz = p.x[ia].z() - (wall ? 0.0 : p.x[test::index_of(p, 1)].z());
    out.max_overlap = std::max(out.max_overlap, below + a.radius - dz);
    if (started && !force && dz > below + a.radius + 2 * v_n * c.dt) break;
  }
  out.duration = force_steps * c.dt;
  const auto& p = sys->particles();
  const std::size_t ia = test::index_of(p, 0);
  out.a = a;
  out.a.v = p.v[ia];
  out.a.w = p.w[ia];
  if (!wall) {
    const std::size_t ib = test::index_of(p, 1);
    out.b = *b;
    out.b.v = p.v[ib];
    out.b.w = p.w[ib];
  }
  return out;
}

// The rigid-body impulse law in gross sliding: normal impulse m*(1 + e) v_n on `a` along
// +z, friction impulse μ of it against the initial slip of a's surface over b's.
Outcome sliding_impulse_law(const Material& mat, Sphere a, std::optional<Sphere> b) {
  const bool wall = !b.has_value();
  const Vec3 n = Vec3::UnitZ();
  const Vec3 vb = wall ? Vec3::Zero() : b->v;
  const Vec3 wb = wall ? Vec3::Zero() : b->w;
  const double rb = wall ? 0.0 : b->radius;
  const double v_n = -(a.v - vb).dot(n);
  const double m_eff = wall ? a.mass() : a.mass() * b->mass() / (a.mass() + b->mass());
  const double j_n = m_eff * (1 + mat.restitution) * v_n;
  const Vec3 slip = (a.v - vb) - (a.radius * a.w + rb * wb).cross(n);
  const Vec3 slip_t = slip - slip.dot(n) * n;
  const Vec3 j_t = -mat.friction * j_n * slip_t.normalized();
  Outcome out;
  out.a = a;
  out.a.v += (j_n * n + j_t) / a.mass();
  out.a.w += (-a.radius * n).cross(j_t) / a.inertia();
  if (!wall) {
    out.b = *b;
    out.b.v -= (j_n * n + j_t) / b->mass();
    out.b.w += (rb * n).cross(-j_t) / b->inertia();
  }
  return out;
}

// Whether the slip lasts the whole contact (the impulse law's premise): the friction
// impulse cannot stop the slip, 7/2 μ J_n Σ 1/m_i < |slip|.
bool slides_throughout(const Material& mat, const Sphere& a, const std::optional<Sphere>& b) {
  const bool wall = !b.has_value();
  const Vec3 n = Vec3::UnitZ();
  const Vec3 vb = wall ? Vec3::Zero() : b->v;
  const Vec3 slip = (a.v - vb) - (a.radius * a.w + (wall ? Vec3::Zero() : Vec3(b->radius * b->w))).cross(n);
  const double slip_t = (slip - slip.dot(n) * n).norm();
  const double v_n = -(a.v - vb).dot(n);
  const double m_eff = wall ? a.mass() : a.mass() * b->mass() / (a.mass() + b->mass());
  const double inv_mt = 3.5 * (1 / a.mass() + (wall ? 0.0 : 1 / b->mass()));
  return mat.friction * m_eff * (1 + mat.restitution) * v_n * inv_mt < slip_t;
}

// Every start position, against the impulse law: velocity changes within 1 % of the
// friction's share, μ(1 + e) v_n (and the normal rebound within 1 % of e v_n).
void expect_impulse_law(const Material& mat, const Sphere& a, const std::optional<Sphere>& b, const char* what) {
  ASSERT_TRUE(slides_throughout(mat, a, b)) << what << ": the case must slide throughout";
  const Outcome want = sliding_impulse_law(mat, a, b);
  const double v_n = -(a.v - (b ? b->v : Vec3::Zero())).z();
  const double scale = mat.friction * (1 + mat.restitution) * v_n;
  for (int k = 0; k < kPhases; ++k) {
    const Outcome got = impact(mat, a, b, double(k) / kPhases);
    SCOPED_TRACE(std::string(what) + ", start phase " + std::to_string(k));
    EXPECT_NEAR(got.a.v.x(), want.a.v.x(), 0.01 * scale);
    EXPECT_NEAR(got.a.v.y(), want.a.v.y(), 0.01 * scale);
    // The rebound: within 1 % of e v_n on a plane; between spheres, whose line of centres
    // turns a little as they slide past each other, within 1 % of the normal impulse.
    EXPECT_NEAR(got.a.v.z(), want.a.v.z(), 0.01 * (b ? 1.0 : mat.restitution) * v_n);
    EXPECT_NEAR(got.a.w.x() * a.radius, want.a.w.x() * a.radius, 0.01 * 2.5 * scale);
    EXPECT_NEAR(got.a.w.y() * a.radius, want.a.w.y() * a.radius, 0.01 * 2.5 * scale);
    if (b) {
      EXPECT_NEAR(got.b.v.x(), want.b.v.x(), 0.01 * scale);
      EXPECT_NEAR(got.b.w.y() * b->radius, want.b.w.y() * b->radius, 0.01 * 2.5 * scale);
    }
  }
}

// Normal rebound e = −(relative normal velocity after)/(before), at each start position.
double rebound(const Material& mat, const Sphere& a, const std::optional<Sphere>& b, double phase) {
  const Outcome got = impact(mat, a, b, phase);
  const double before = (a.v - (b ? b->v : Vec3::Zero())).z();
  const double after = (got.a.v - (b ? got.b.v : Vec3::Zero())).z();
  return -after / before;
}

Sphere falling(double v_n, double v_t = 0, double radius = kR) {
  Sphere s;
  s.radius = radius;
  s.v = Vec3(v_t, 0, -v_n);
  return s;
}

}  // namespace

// Tests 1 and 2: elastic normal impact of two identical spheres and of a sphere on a
// plane. The linear spring gives e = 1, t_c = π/ω0 and δ_max = v/ω0, ω0 = √(k/m*).
TEST(ImpactBenchmark, Tests1And2ElasticNormalImpactOfTwoSpheresAndOfASphereOnAPlane) {
  const Material elastic{1.0, DashpotLaw::kClamped, 0.0};
  for (bool wall : {false, true}) {
    SCOPED_TRACE(wall ? "sphere-plane" : "sphere-sphere");
    const Sphere a = falling(0.5);
    const std::optional<Sphere> b = wall ? std::nullopt : std::optional<Sphere>(Sphere{});
    const double m_eff = wall ? a.mass() : 0.5 * a.mass();
    const double w0 = std::sqrt(kK / m_eff);
    const double dt = kJobStep * contact::step_time_scale(kK, 0.5 * a.mass());
    for (int k = 0; k < kPhases; ++k) {
      const Outcome got = impact(elastic, a, b, double(k) / kPhases);
      const double after = (got.a.v - (b ? got.b.v : Vec3::Zero())).z();
      EXPECT_NEAR(after / 0.5, 1.0, 0.001);                 // e = 1 within 0.1 %
      // Steps with force, partial ones at either end included: within two steps.
      EXPECT_NEAR(got.duration, kPi / w0, 2.01 * dt);
      EXPECT_NEAR(got.max_overlap, 0.5 / w0, 0.01 * 0.5 / w0);
    }
  }
}

// Test 3 (and the normal part of tests 1-2 with damping): the rebound returns the set
// restitution within 1 % at the jobs' step, sphere-plane and sphere-sphere, equal and
// unequal masses, both dashpot laws, at every start position within a step.
class ImpactRestitution : public ::testing::TestWithParam<std::tuple<double, DashpotLaw>> {};

TEST_P(ImpactRestitution, ReboundsAtTheSetRestitutionAtTheJobsStep) {
  const auto [e, law] = GetParam();
  const Material mat{e, law, 0.0};
  struct Case {
    const char* name;
    Sphere a;
    std::optional<Sphere> b;
  };
  const Case cases[] = {
      {"sphere-plane", falling(0.5), std::nullopt},
      {"equal spheres", falling(0.5), Sphere{}},
      {"unequal spheres (radius 1:2, mass 1:8)", falling(0.5), Sphere{2 * kR}},
  };
  for (const Case& c : cases) {
    double mean = 0;
    for (int k = 0; k < 2 * kPhases; ++k) {
      const double got = rebound(mat, c.a, c.b, double(k) / (2 * kPhases));
      EXPECT_NEAR(got, e, 0.015 * e) << c.name << ", start phase " << k;  // each start
      mean += got / (2 * kPhases);
    }
    EXPECT_NEAR(mean, e, 0.01 * e) << c.name << ": mean over start positions";
  }
}

INSTANTIATE_TEST_SUITE_P(SeedAndBenchmarkValues, ImpactRestitution,
                         ::testing::Combine(::testing::Values(0.1, 0.3, 0.5, 0.9),
                                            ::testing::Values(DashpotLaw::kClamped, DashpotLaw::kUnclamped)));

// Test 4: oblique impacts on a plane at one speed over the incident angle. Above the
// angle where the contact slides throughout, the impulse law. Below it (sticking, then
// sliding), the bounds any Coulomb contact obeys: the friction impulse stays below μ J_n
// and the slip of the surface does not grow. (The sticking regime's rebound is not
// compared with a finer step here: at the jobs' step it moves by up to a third of v_t
// with the start position, see docs/physics.md.)
TEST(ImpactBenchmark, Test4ObliqueImpactOnAPlaneOverTheIncidentAngle) {
  const Material mat{0.1, DashpotLaw::kClamped, 0.7};  // the seed's particle-wall friction
  const double speed = 0.5;
  int sliding = 0, sticking = 0;
  for (double angle_deg = 5; angle_deg < 86; angle_deg += 5) {
    const double th = angle_deg * kPi / 180;
    const Sphere a = falling(speed * std::cos(th), speed * std::sin(th));
    SCOPED_TRACE("incident angle " + std::to_string(angle_deg) + " deg");
    if (slides_throughout(mat, a, std::nullopt)) {
      ++sliding;
      expect_impulse_law(mat, a, std::nullopt, "sliding");
      continue;
    }
    ++sticking;
    const double v_n = speed * std::cos(th), v_t = speed * std::sin(th);
    for (int k = 0; k < kPhases; ++k) {
      const Outcome got = impact(mat, a, std::nullopt, double(k) / kPhases);
      const double j_t = a.mass() * std::abs(got.a.v.x() - v_t);
      const double j_n = a.mass() * (got.a.v.z() + v_n);
      EXPECT_LE(j_t, mat.friction * j_n * 1.001);
      const double slip_after = got.a.v.x() - kR * got.a.w.y();
      EXPECT_LE(std::abs(slip_after), v_t * 1.001);
      EXPECT_NEAR(got.a.v.z(), mat.restitution * v_n, 0.01 * mat.restitution * v_n);
    }
  }
  EXPECT_GE(sliding, 3);
  EXPECT_GE(sticking, 1);
}

// Test 5: a plane, one normal speed, tangential speeds from small to large; the seed's
// e = 0.1 and both friction coefficients of the seed, in gross sliding.
TEST(ImpactBenchmark, Test5ObliqueImpactOnAPlaneAtOneNormalSpeedOverTheTangentialSpeed) {
  for (double mu : {0.36, 0.7})
    for (double v_t : {0.75, 1.0, 2.0, 4.0}) {
      const Material mat{0.1, DashpotLaw::kClamped, mu};
      expect_impulse_law(mat, falling(0.2, v_t), std::nullopt,
                         ("mu " + std::to_string(mu) + ", v_t " + std::to_string(v_t)).c_str());
    }
}

// Test 6: a plane, one normal speed, no tangential speed, spin from slow to fast: the spun
// surface slides, is slowed by μ J_n and drives the sphere sideways.
TEST(ImpactBenchmark, Test6ImpactOnAPlaneWithSpin) {
  const Material mat{0.1, DashpotLaw::kClamped, 0.7};
  for (double w : {-1200.0, -600.0, 600.0, 1200.0}) {
    Sphere a = falling(0.2);
    a.w = Vec3(0, w, 0);
    expect_impulse_law(mat, a, std::nullopt, ("spin " + std::to_string(w) + " rad/s").c_str());
  }
}

// Test 7: two identical spheres, one normal speed, spins from slow to fast (both turning
// the same way, so their surfaces slide over each other at 2Rω).
TEST(ImpactBenchmark, Test7TwoIdenticalSpheresWithSpin) {
  const Material mat{0.1, DashpotLaw::kClamped, 0.36};
  for (double w : {200.0, 500.0, 1500.0}) {
    Sphere a = falling(0.2), b;
    a.w = Vec3(0, w, 0);
    b.w = Vec3(0, w, 0);
    expect_impulse_law(mat, a, b, ("spin " + std::to_string(w) + " rad/s").c_str());
  }
}

// Test 8: spheres of different size (radius 1:2) and so different mass, one normal speed,
// tangential speeds from where the contact starts to slide throughout to three times
// that. Slow, so that the line of centres turns little while they slide past each other
// (the instantaneous impulse law does not see it turn: at 1 m/s it turns by 2 degrees,
// which moves the rebound, e v_n, by 5 %).
TEST(ImpactBenchmark, Test8TwoSpheresOfDifferentSizeOverTheTangentialSpeed) {
  const Material mat{0.1, DashpotLaw::kClamped, 0.36};
  for (double v_t : {0.035, 0.05, 0.08}) {
    Sphere b;
    b.radius = 2 * kR;
    expect_impulse_law(mat, falling(0.02, v_t), b, ("v_t " + std::to_string(v_t)).c_str());
  }
}

// Both dashpot laws in gross sliding. The clamped law (the default) follows the impulse
// law; the unclamped dashpot pulls at the end of the contact while the Coulomb cap
// μ max(F_n, 0) is zero, so its friction impulse is μ times the repulsive part of the
// normal impulse only. Up to the moment the force first reaches zero the two laws are the
// same motion, so that part is m*(1 + e₊) v_n with e₊ the clamped law's restitution at the
// unclamped law's damping (Schwager & Pöschel 2008): the spin is 5/2 μ (1 + e₊) v_n / R,
// 14 % above the impulse law at e = 0.1.
TEST(ImpactBenchmark, TheUnclampedDashpotGivesFrictionTheRepulsiveImpulseOnly) {
  const double e = 0.1, mu = 0.36, v_n = 0.2, v_t = 2.0;
  const double zeta = contact::damping_ratio_for_restitution(e, DashpotLaw::kUnclamped);
  const double e_plus = contact::restitution_for_damping_ratio(zeta, DashpotLaw::kClamped);
  ASSERT_GT(e_plus, e * 1.5);
  const Material unclamped{e, DashpotLaw::kUnclamped, mu};
  for (int k = 0; k < kPhases; ++k) {
    const Outcome got = impact(unclamped, falling(v_n, v_t), std::nullopt, double(k) / kPhases);
    EXPECT_NEAR(got.a.w.y() * kR, 2.5 * mu * (1 + e_plus) * v_n, 0.02 * 2.5 * mu * (1 + e_plus) * v_n) << k;
    EXPECT_NEAR(got.a.v.z(), e * v_n, 0.01 * e * v_n) << k;  // the normal rebound is still e
  }
}
