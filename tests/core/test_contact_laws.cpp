// Contact laws against analytic results. Every expected value names its source.
#include <cmath>

#include "dem/contact/law.hpp"
#include "test_support.hpp"

using namespace dem;
using contact::DashpotLaw;

namespace {

constexpr double kR = 0.5e-3;  // 1 mm spheres, as in the reference benchmark
constexpr double kK = 7000;    // N/m, the seed's Table 1

struct CollisionResult {
  double restitution;
  double contact_time;  // duration of non-zero force
};

// Head-on collision of two equal spheres (pp) or a sphere and a plane (pw), no gravity,
// no friction; time step 1/2000 of the contact time.
CollisionResult collide(double e, DashpotLaw law, bool wall) {
  const double m = test::sphere_mass(kR);
  const double m_eff = wall ? m : 0.5 * m;
  const double zeta = contact::damping_ratio_for_restitution(e, law);
  const double tc = contact::contact_time(kK, m_eff, zeta, law);
  SystemConfig c = test::base_config(tc / 2000);
  for (auto* ip : {&c.pp, &c.pw}) {
    ip->normal.stiffness = kK;
    ip->normal.restitution = e;
    ip->normal.law = law;
    ip->tangential.friction = 0;
  }
  auto sys = test::make(c);
  const double v0 = 0.1;
  if (wall) {
    test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ());
    EXPECT_TRUE(sys->add_particle(Vec3(0, 0, kR + 1e-6), Vec3(0, 0, -v0), kR).ok());
  } else {
    EXPECT_TRUE(sys->add_particle(Vec3(-kR - 1e-6, 0, 0), Vec3(v0, 0, 0), kR).ok());
    EXPECT_TRUE(sys->add_particle(Vec3(kR + 1e-6, 0, 0), Vec3(-v0, 0, 0), kR).ok());
  }
  double t_on = -1, t_off = -1;
  for (int s = 0; s < 20000 && t_off < 0; ++s) {
    EXPECT_TRUE(sys->step().ok());
    const bool force = sys->particles().f[0].norm() > 0;
    if (force && t_on < 0) t_on = sys->time() - 0.5 * c.dt;
    if (!force && t_on >= 0) t_off = sys->time() - 0.5 * c.dt;
  }
  const auto& p = sys->particles();
  const std::size_t a = test::index_of(p, 0);
  const double v_out = wall ? p.v[a].z() : (p.v[test::index_of(p, 1)].x() - p.v[a].x()) / 2;
  return {v_out / v0, t_off - t_on};
}

}  // namespace

// Restitution and contact time of the linear spring-dashpot. Unclamped law: e = exp(−βπ/ω),
// t_c = π/ω, ω = √(k/m* − β²) (textbook; Schwager & Pöschel, PRE 78 051304 (2008) eq. 3).
// Clamped law: damping solved so that the collision still returns e (same paper, their
// force-free end of contact); e = 0.1 then needs an overdamped dashpot (ζ > 1).
class Restitution : public ::testing::TestWithParam<std::tuple<double, DashpotLaw, bool>> {};

TEST_P(Restitution, CollisionReturnsTheSetCoefficientAndContactTime) {
  const auto [e, law, wall] = GetParam();
  const CollisionResult r = collide(e, law, wall);
  EXPECT_NEAR(r.restitution, e, 0.01 * e);
  const double m = test::sphere_mass(kR);
  const double m_eff = wall ? m : 0.5 * m;
  const double zeta = contact::damping_ratio_for_restitution(e, law);
  double expected_tc;
  if (law == DashpotLaw::kUnclamped) {
    const double gamma = 2 * zeta * std::sqrt(kK * m_eff);
    const double beta = gamma / (2 * m_eff);
    expected_tc = kPi / std::sqrt(kK / m_eff - beta * beta);
  } else {
    expected_tc = contact::contact_time(kK, m_eff, zeta, law);
  }
  EXPECT_NEAR(r.contact_time, expected_tc, 0.02 * expected_tc);
}

INSTANTIATE_TEST_SUITE_P(
    PairAndWall, Restitution,
    ::testing::Combine(::testing::Values(0.1, 0.5, 0.9), ::testing::Values(DashpotLaw::kUnclamped, DashpotLaw::kClamped),
                       ::testing::Bool()));

TEST(RestitutionFormula, ClampedLawNeedsMoreDampingAndIsOverdampedBelowExpMinusTwo) {
  // Unclamped: ζ(e = 0.1) = −ln 0.1/√(π² + ln² 0.1) = 0.5912 (closed form).
  EXPECT_NEAR(contact::damping_ratio_for_restitution(0.1, DashpotLaw::kUnclamped), 0.59116, 1e-5);
  // Clamped: e(ζ → 1) → e^{−2} (Schwager & Pöschel 2008), so e = 0.1 needs ζ > 1.
  EXPECT_NEAR(contact::restitution_for_damping_ratio(1.0, DashpotLaw::kClamped), std::exp(-2.0), 1e-6);
  EXPECT_GT(contact::damping_ratio_for_restitution(0.1, DashpotLaw::kClamped), 1.0);
  for (double e : {0.05, 0.1, 0.3, 0.7, 0.95})
    for (DashpotLaw law : {DashpotLaw::kUnclamped, DashpotLaw::kClamped})
      EXPECT_NEAR(contact::restitution_for_damping_ratio(contact::damping_ratio_for_restitution(e, law), law), e, 1e-9);
}

// A sphere launched sliding without spin on a plane ends up rolling at 5/7 of its initial
// speed: friction acts until v = Rω, and m(v0 − v) = Iω/R with I = 2/5 m R² gives
// v = 5/7 v0 (e.g. Goldstein; MercuryDPM's and LAMMPS's standard granular test).
class SlidingToRolling : public ::testing::TestWithParam<double> {};

TEST_P(SlidingToRolling, EndsRollingAtFiveSeventhsOfItsSpeed) {
  const double mu = GetParam();
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.pw.tangential.friction = mu;
  auto sys = test::make(c);
  test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ());
  const double m = test::sphere_mass(kR);
  const double v0 = 0.1;
  ASSERT_TRUE(sys->add_particle(Vec3(0, 0, kR - m * 9.81 / kK), Vec3(v0, 0, 0), kR).ok());
  // Sliding lasts 2 v0/(7 μ g); run three times that, then average over 1 ms.
  const double t_slide = 2 * v0 / (7 * mu * 9.81);
  ASSERT_TRUE(sys->run(std::int64_t(3 * t_slide / c.dt)).ok());
  double v = 0;
  const int window = 500;
  for (int s = 0; s < window; ++s) {
    ASSERT_TRUE(sys->step().ok());
    v += sys->particles().v[0].x() / window;
  }
  EXPECT_NEAR(v, 5.0 / 7.0 * v0, 0.01 * 5.0 / 7.0 * v0);
  // Rolling without slip: v = R ω_y.
  EXPECT_NEAR(sys->particles().w[0].y() * kR, v, 0.02 * v);
}

INSTANTIATE_TEST_SUITE_P(TwoFrictionCoefficients, SlidingToRolling, ::testing::Values(0.3, 0.7));

// A resting adhesive contact parts only under a pull above F_adh: at rest the contact
// force balance kδ − F_adh + P = 0 has a solution δ > 0 only for P < F_adh (the seed's
// constant-adhesion model). Each sphere starts at rest at that loaded equilibrium (or just
// touching when there is none); a wrong adhesion term would move it off at once.
// Particle–wall: a sphere hangs under a ceiling, pulled by its weight P = m g.
// Particle–particle: a second sphere hangs under the first, which the ceiling holds firmly.
namespace {
bool hangs(double pull_ratio, bool pair) {
  const double m = test::sphere_mass(kR);
  const double f_adh = 2e-5;  // N
  const double pull = pull_ratio * f_adh;
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -pull / m);
  c.pp.adhesion_force = f_adh;
  c.pw.adhesion_force = pair ? 100 * f_adh : f_adh;
  auto sys = test::make(c);
  test::add_plane(*sys, Vec3::Zero(), -Vec3::UnitZ());  // ceiling at z = 0, particles below
  auto overlap = [](double f) { return std::max(f / kK, 1e-12); };
  const double d_w = overlap(c.pw.adhesion_force - (pair ? 2 : 1) * pull);
  EXPECT_TRUE(sys->add_particle(Vec3(0, 0, -kR + d_w), Vec3::Zero(), kR).ok());
  if (pair) {
    EXPECT_TRUE(sys->add_particle(Vec3(0, 0, -3 * kR + d_w + overlap(f_adh - pull)), Vec3::Zero(), kR).ok());
  }
  EXPECT_TRUE(sys->run(20000).ok());  // 40 ms, ≫ the contact time
  const auto& p = sys->particles();
  const std::size_t hanging = test::index_of(p, pair ? 1 : 0);
  const double z_expected = pair ? -3 * kR : -kR;
  return std::abs(p.x[hanging].z() - z_expected) < 0.1 * kR;
}
}  // namespace

TEST(Adhesion, ParticleWallContactPartsOnlyAboveTheAdhesionForce) {
  EXPECT_TRUE(hangs(0.95, false));
  EXPECT_FALSE(hangs(1.05, false));
}

TEST(Adhesion, ParticlePairPartsOnlyAboveTheAdhesionForce) {
  EXPECT_TRUE(hangs(0.95, true));
  EXPECT_FALSE(hangs(1.05, true));
}

// Liquid bridge: force against gap from the simulation equals Willett et al. (2000)
// eq. 12, F = 2πRΓcosθ/(1 + 2.1S⁺ + 10S⁺²), S⁺ = (S/2)√(R/V), R = 2R*; it forms on
// contact, acts across the gap, and is gone beyond s_c = (1 + θ/2)V^{1/3} (Lian et al. 1993).
TEST(LiquidBridge, ForceAgainstGapMatchesWillettAndRupturesAtLianDistance) {
  SystemConfig c = test::base_config(1e-6);
  const double volume = 1e-12;  // m³ (≈ 0.1 % of a 1 mm sphere)
  const double theta = 20 * kPi / 180;
  c.pp.bridge.volume = volume;
  c.pp.bridge.surface_tension = 0.072;
  c.pp.bridge.contact_angle = theta;
  auto sys = test::make(c);
  ASSERT_TRUE(sys->add_particle(Vec3(-kR, 0, 0), Vec3::Zero(), kR).ok());
  ASSERT_TRUE(sys->add_particle(Vec3(kR - 1e-6, 0, 0), Vec3::Zero(), kR).ok());  // touching: bridge forms
  sys->evaluate_forces();
  const double s_c = (1 + theta / 2) * std::cbrt(volume);
  const double r_w = kR;  // 2R* for equal spheres
  for (double gap : {0.0, 0.1 * s_c, 0.3 * s_c, 0.6 * s_c, 0.95 * s_c, 1.05 * s_c, 0.5 * s_c}) {
    auto& p = sys->mutable_particles();
    const std::size_t a = test::index_of(p, 0), b = test::index_of(p, 1);
    p.x[a] = Vec3(-kR, 0, 0);
    p.x[b] = Vec3(kR + gap + 1e-12, 0, 0);
    p.v[a].setZero();
    p.v[b].setZero();
    sys->invalidate_lists();
    sys->evaluate_forces();
    const std::size_t i0 = test::index_of(p, 0), i1 = test::index_of(p, 1);
    const double s_plus = gap / 2 * std::sqrt(r_w / volume);
    const double willett = 2 * kPi * r_w * 0.072 * std::cos(theta) / (1 + 2.1 * s_plus + 10 * s_plus * s_plus);
    const double expected = gap < s_c && !(gap == 0.5 * s_c) ? willett : 0.0;  // after rupture it does not re-form
    EXPECT_NEAR(p.f[i0].x(), expected, 1e-6 * willett) << "gap = " << gap;
    EXPECT_NEAR(p.f[i1].x(), -expected, 1e-6 * willett) << "gap = " << gap;
  }
}

// Rolling resistance slows a rolling sphere as its model predicts: with a resisting torque
// M = μ_r R F_n (constant torque, and EPSD at full mobilisation, Ai et al. 2011), rolling
// on a plane gives m a = F, Iα = −RF − M, a = αR, hence a = −(5/7) μ_r g.
class RollingResistance : public ::testing::TestWithParam<contact::RollingModel> {};

TEST_P(RollingResistance, DeceleratesAtFiveSeventhsMuRG) {
  SystemConfig c = test::base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.pw.tangential.friction = 0.7;
  c.pw.rolling.model = GetParam();
  c.pw.rolling.friction = 0.05;
  auto sys = test::make(c);
  test::add_plane(*sys, Vec3::Zero(), Vec3::UnitZ());
  const double m = test::sphere_mass(kR);
  const double v0 = 0.1;
  // Start rolling without slip.
  ASSERT_TRUE(sys->add_particle(Vec3(0, 0, kR - m * 9.81 / kK), Vec3(v0, 0, 0), kR).ok());
  sys->mutable_particles().w[0] = Vec3(0, v0 / kR, 0);
  ASSERT_TRUE(sys->run(5000).ok());  // let the contact settle (10 ms)
  const double t1 = sys->time(), v1 = sys->particles().v[0].x();
  ASSERT_TRUE(sys->run(25000).ok());  // 50 ms more
  const double t2 = sys->time(), v2 = sys->particles().v[0].x();
  const double decel = -(v2 - v1) / (t2 - t1);
  const double expected = 5.0 / 7.0 * 0.05 * 9.81;
  EXPECT_NEAR(decel, expected, 0.03 * expected);
}

INSTANTIATE_TEST_SUITE_P(EpsdAndConstantTorque, RollingResistance,
                         ::testing::Values(contact::RollingModel::kEpsd, contact::RollingModel::kCdt));

// Rotating a contacting pair rigidly rotates its forces with it: a pair with a loaded
// tangential spring spun as a rigid body (no relative motion at the contact) keeps the
// magnitude of its tangential force, which turns with the pair (frame indifference; the
// history is kept in the tangent plane as the contact turns).
TEST(ContactFrame, RigidRotationOfAPairRotatesItsForces) {
  SystemConfig c = test::base_config(5e-7);
  c.pp.normal.restitution = 0.9;
  c.pp.tangential.friction = 1.0;
  auto sys = test::make(c);
  const double overlap = 1e-5;
  const Vec3 r0(-kR + overlap / 2, 0, 0);  // particle 0; particle 1 sits at −r0
  ASSERT_TRUE(sys->add_particle(r0, Vec3::Zero(), kR).ok());
  ASSERT_TRUE(sys->add_particle(-r0, Vec3::Zero(), kR).ok());
  auto& p = sys->mutable_particles();
  // Load the tangential spring: a short relative slide along y (below the Coulomb limit).
  p.v[test::index_of(p, 0)] = Vec3(0, -0.001, 0);
  p.v[test::index_of(p, 1)] = Vec3(0, 0.001, 0);
  for (int s = 0; s < 5; ++s) sys->evaluate_forces();  // ξ grows by v_t dt per evaluation
  const Vec3 f0 = p.f[test::index_of(p, 0)];
  ASSERT_GT(std::abs(f0.y()), 0);
  // Spin the pair rigidly about z through its midpoint (v = Ω × r, ω = Ω: no relative
  // motion at the contact), imposing the kinematics exactly and evaluating as it turns.
  const double omega = 200;  // rad/s
  const std::int64_t steps = std::int64_t(std::llround(kPi / 2 / omega / c.dt));
  for (std::int64_t s = 1; s <= steps; ++s) {
    const Vec3 r = Eigen::AngleAxisd(omega * c.dt * double(s), Vec3::UnitZ()) * r0;
    for (std::int64_t id : {0, 1}) {
      const std::size_t i = test::index_of(p, id);
      p.x[i] = id == 0 ? r : Vec3(-r);
      p.v[i] = Vec3(0, 0, omega).cross(p.x[i]);
      p.w[i] = Vec3(0, 0, omega);
    }
    sys->invalidate_lists();
    sys->evaluate_forces();
  }
  const Vec3 f1 = p.f[test::index_of(p, 0)];
  const Vec3 expected = Eigen::AngleAxisd(omega * c.dt * double(steps), Vec3::UnitZ()) * f0;
  EXPECT_NEAR((f1 - expected).norm(), 0.0, 1e-3 * f0.norm()) << "f0 = " << f0.transpose() << " f1 = " << f1.transpose();
}

namespace {

// The force loops are compiled for the model of particle pairs and walls together: with
// liquid bridges or rolling resistance between particles only, a wall contact runs the
// same loop and must act without them (it gave NaN: a bridge of zero volume).
TEST(ContactLaw, AClassWithoutBridgesOrRollingIgnoresTheLoopsModel) {
  contact::InteractionParams wall;  // no bridge, no rolling resistance
  wall.adhesion_force = 6e-5;
  contact::finalize(wall);
  contact::ContactGeometry g{};
  g.normal = Vec3::UnitZ();
  g.overlap = 1e-6;
  g.radius_i = kR;
  g.r_eff = kR;
  g.gamma_n = 1e-3;
  g.v_rel = Vec3(0.01, 0, -0.1);
  g.w_rel = Vec3(0, 5, 0);
  auto eval = [&]<contact::RollingModel R, bool B>() {
    Vec3 shear = Vec3::Zero(), roll = Vec3::Zero();
    std::uint8_t bridge = 0;
    const auto cf = contact::evaluate_contact<R, B>(wall, g, 1e-6, contact::ContactHistoryRef{shear, roll, bridge});
    EXPECT_EQ(bridge, 0);
    EXPECT_TRUE(roll.isZero());
    return cf;
  };
  const auto plain = eval.template operator()<contact::RollingModel::kNone, false>();
  ASSERT_TRUE(plain.force.allFinite());
  for (const auto& cf : {eval.template operator()<contact::RollingModel::kNone, true>(),
                         eval.template operator()<contact::RollingModel::kEpsd, true>(),
                         eval.template operator()<contact::RollingModel::kCdt, false>()}) {
    EXPECT_EQ(cf.force, plain.force);
    EXPECT_EQ(cf.torque_i, plain.torque_i);
  }
}

}  // namespace
