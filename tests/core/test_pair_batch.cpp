// The AVX2 pair kernel must be the scalar contact law, bit for bit: on single contacts
// drawn to cover every branch of the law (sticking and sliding friction, the history
// rescale as the contact turns, the clamped dashpot pulling, adhesion), and on a whole
// run of a settling, adhesive bed where contacts form, slide and part.
#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "dem/contact/law.hpp"
#include "dem/contact/pair_batch.hpp"
#include "test_support.hpp"

namespace dem::test {
namespace {

double& at(contact::PairBatch& b, std::size_t c, contact::PairBatch::Field f) {
  return b.contact(c)[f * contact::PairBatch::kGroup];
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

::testing::AssertionResult same_bits(const Vec3& a, const Vec3& b) {
  for (int c = 0; c < 3; ++c)
    if (!same_bits(a[c], b[c]))
      return ::testing::AssertionFailure() << "(" << a.transpose() << ") vs (" << b.transpose() << ") differ in component " << c;
  return ::testing::AssertionSuccess();
}

contact::InteractionParams law_params(contact::DashpotLaw law) {
  contact::InteractionParams p;
  p.normal.stiffness = 7000;
  p.normal.restitution = 0.1;
  p.normal.law = law;
  p.tangential.friction = 0.36;
  p.adhesion_force = 2e-6;
  contact::finalize(p);
  return p;
}

TEST(PairBatch, EveryContactEqualsTheScalarLawBitForBit) {
  if (!contact::pair_batch_available()) GTEST_SKIP() << "this CPU has no AVX2";
  constexpr double kR = 0.5e-3, kMass = 1521 * 4.0 / 3.0 * kPi * kR * kR * kR, kDt = 1e-5;
  for (const auto law_kind : {contact::DashpotLaw::kUnclamped, contact::DashpotLaw::kClamped}) {
    const contact::InteractionParams p = law_params(law_kind);
    contact::UniformPairLaw law;
    law.rsum = 2 * kR;
    law.radius = kR;
    law.stiffness = p.normal.stiffness;
    law.gamma_n = contact::normal_damping(p.normal, 0.5 * kMass, kDt);
    law.clamped = law_kind == contact::DashpotLaw::kClamped;
    law.k_t = p.tangential.stiffness_ratio * p.normal.stiffness;
    law.gamma_t = p.tangential.damping_ratio * law.gamma_n;
    law.friction = p.tangential.friction;
    law.adhesion = p.adhesion_force;
    law.dt = kDt;

    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1, 1);
    auto vec = [&](double scale) -> Vec3 { return Vec3(u(rng), u(rng), u(rng)) * scale; };
    constexpr std::size_t kN = 4001;  // not a multiple of 4: the padded tail is exercised
    contact::PairBatch batch;
    batch.reserve(kN + 3);
    using PB = contact::PairBatch;
    struct Case {
      Vec3 d, dv, wi, wj, shear;
    };
    std::vector<Case> cases(kN);
    int sliding = 0, rescaled = 0, pulling = 0, parted = 0, ends = 0;
    for (std::size_t c = 0; c < kN; ++c) {
      Case& k = cases[c];
      // Distances from deep overlap to just apart; speeds from resting to fast; springs
      // from none to far past the Coulomb limit, tilted out of the tangent plane or not.
      const double dist = 2 * kR * (1 - 0.02 * (u(rng) + 0.9));
      k.d = vec(1).normalized() * dist;
      k.dv = c % 6 == 1 ? Vec3(k.d.normalized() * 0.5) : vec(c % 3 == 0 ? 1e-4 : 0.3);  // some parting fast
      k.wi = vec(c % 5 == 0 ? 0 : 200);
      k.wj = vec(200);
      k.shear = c % 7 == 0 ? Vec3(Vec3::Zero()) : vec(c % 2 ? 1e-7 : 2e-5);
      if (c % 4 == 0) k.shear -= k.shear.dot(k.d.normalized()) * k.d.normalized();  // in the plane
      const Vec3 ws = k.wi + k.wj;
      const double values[PB::kFx] = {k.d.x(), k.d.y(), k.d.z(), k.d.squaredNorm(), k.dv.x(), k.dv.y(), k.dv.z(),
                                      ws.x(),  ws.y(),  ws.z(),  k.shear.x(),       k.shear.y(), k.shear.z()};
      for (int f = 0; f < PB::kFx; ++f) at(batch, c, PB::Field(f)) = values[f];
    }
    for (std::size_t c = kN; c < batch.capacity(); ++c)
      for (int f = 0; f < PB::kFieldCount; ++f) at(batch, c, PB::Field(f)) = at(batch, 0, PB::Field(f));
    contact::evaluate_pair_batch(law, batch, kN);

    for (std::size_t c = 0; c < kN; ++c) {
      const Case& k = cases[c];
      // The scalar path, as System::pair_rows computes a contact of equal spheres.
      const double r2 = k.d.squaredNorm();
      const double dist = std::sqrt(r2);
      contact::ContactGeometry g;
      g.normal = k.d * (1.0 / dist);
      g.overlap = law.rsum - dist;
      g.radius_i = kR - 0.5 * g.overlap;
      g.radius_j = kR - 0.5 * g.overlap;
      g.r_eff = 0.5 * kR;
      g.gamma_n = law.gamma_n;
      g.i_roll = 0;
      g.v_rel = k.dv - (g.radius_i * (k.wi + k.wj)).cross(g.normal);
      g.w_rel = k.wi - k.wj;
      const double v_n = g.v_rel.dot(g.normal);
      const bool valid = contact::touching(g.overlap, v_n, kDt);
      ASSERT_EQ(at(batch, c, PB::kValid), valid ? 1.0 : 0.0) << c;
      if (!valid) {
        ++parted;
        continue;
      }
      ends += g.overlap - 0.5 * kDt * std::abs(v_n) <= 0;  // the averaged force at an end
      Vec3 shear = k.shear, roll = Vec3::Zero();
      std::uint8_t bridge = 0;
      const double hn = shear.dot(g.normal);
      rescaled += hn * hn > contact::kRescaleTilt2 * shear.squaredNorm();
      pulling += p.normal.stiffness * g.overlap - law.gamma_n * v_n < 0;
      const contact::NormalContact nc = contact::normal_force(p.normal, g.overlap, v_n, law.gamma_n, kDt);
      const double fn = nc.force;
      const contact::ContactForce cf = contact::evaluate_contact<contact::RollingModel::kNone, false>(
          p, g, kDt, contact::ContactHistoryRef{shear, roll, bridge});
      // Sliding: the friction force sits on the Coulomb cap.
      const Vec3 ft = cf.force - (fn - p.adhesion_force * nc.coverage) * g.normal;
      sliding += fn > 0 && ft.norm() > (1 - 1e-9) * p.tangential.friction * fn;
      const Vec3 f(at(batch, c, PB::kFx), at(batch, c, PB::kFy), at(batch, c, PB::kFz));
      const Vec3 t(at(batch, c, PB::kTx), at(batch, c, PB::kTy), at(batch, c, PB::kTz));
      const Vec3 s(at(batch, c, PB::kSx), at(batch, c, PB::kSy), at(batch, c, PB::kSz));
      ASSERT_TRUE(same_bits(f, cf.force)) << "force, contact " << c;
      ASSERT_TRUE(same_bits(t, cf.torque_i)) << "torque on i, contact " << c;
      ASSERT_TRUE(same_bits(t, cf.torque_j)) << "torque on j, contact " << c;
      ASSERT_TRUE(same_bits(s, shear)) << "spring, contact " << c;
    }
    // The draw must have reached every branch, or the comparison proves little.
    EXPECT_GT(sliding, 100);
    EXPECT_GT(rescaled, 100);
    EXPECT_GT(pulling, 100);
    EXPECT_GT(parted, 10);
    EXPECT_GT(ends, 100);
  }
}

// A bed of equal adhesive spheres dropped into a box and settling: contacts form, slide,
// turn and part. Run through the batch kernel and through the scalar law, the two
// trajectories are the same bit for bit, at one and at two threads.
std::unique_ptr<System> settling_bed(bool vector_kernel, int threads) {
  SystemConfig c = base_config(2e-6);
  c.gravity = Vec3(0, 0, -9.81);
  c.domain_lo = Vec3(-0.006, -0.006, -0.001);
  c.domain_hi = Vec3(0.006, 0.006, 0.03);
  c.pp.adhesion_force = 1e-6;
  c.pw.adhesion_force = 1e-6;
  c.threads = threads;
  c.min_particles_per_thread = 0;  // the thread count asked for is the one used
  c.vector_pair_kernel = vector_kernel;
  auto sys = make(c);
  add_plane(*sys, Vec3(0, 0, 0), Vec3::UnitZ());
  add_plane(*sys, Vec3(-0.005, 0, 0), Vec3::UnitX());
  add_plane(*sys, Vec3(0.005, 0, 0), -Vec3::UnitX());
  add_plane(*sys, Vec3(0, -0.005, 0), Vec3::UnitY());
  add_plane(*sys, Vec3(0, 0.005, 0), -Vec3::UnitY());
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int iz = 0; iz < 12; ++iz)
    for (int iy = 0; iy < 8; ++iy)
      for (int ix = 0; ix < 8; ++ix) {
        // Nearly touching (gaps of 2 % of a diameter), so that the bed is in contact at once.
        const Vec3 x(-0.00357 + 0.00102 * ix + 1e-5 * u(rng), -0.00357 + 0.00102 * iy + 1e-5 * u(rng),
                     0.00051 + 0.00102 * iz);
        EXPECT_TRUE(sys->add_particle(x, Vec3(u(rng), u(rng), u(rng) - 1) * 0.02, 0.5e-3).ok());
      }
  return sys;
}

TEST(PairBatch, ASettlingBedRunsTheSameThroughTheVectorKernelAsThroughTheScalarLaw) {
  if (!contact::pair_batch_available()) GTEST_SKIP() << "this CPU has no AVX2";
  for (int threads : {1, 2}) {
    auto scalar = settling_bed(false, threads);
    auto vector = settling_bed(true, threads);
    ASSERT_TRUE(scalar->run(6000).ok());
    ASSERT_TRUE(vector->run(6000).ok());
    EXPECT_GT(scalar->contact_count(), 500u) << "the bed must be in contact for the test to mean anything";
    const Particles& a = scalar->particles();
    const Particles& b = vector->particles();
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
      ASSERT_TRUE(same_bits(a.x[i], b.x[i])) << "position of particle " << i << ", " << threads << " thread(s)";
      ASSERT_TRUE(same_bits(a.v[i], b.v[i])) << "velocity of particle " << i;
      ASSERT_TRUE(same_bits(a.w[i], b.w[i])) << "spin of particle " << i;
    }
  }
}

}  // namespace
}  // namespace dem::test
