// The physics version guard (dem/physics_version.hpp). The server answers a spec from any
// earlier result of equal spec hash and physics version, so a change that moves a single
// bit of a result must come with a new version. This test hashes bit-exact results (every
// double as its 17-digit hex image) of
//   - every job kind at the `test` preset, seed 1, one thread, and
//   - contact trajectories of the core: a bed settling under adhesion against walls
//     (the AVX2 pair kernel where the CPU has it), a polydisperse bed with EPSD rolling
//     resistance, one with CDT rolling resistance, wall adhesion and liquid bridges,
// and compares them with tests/golden/physics.txt, which holds one line of hashes per
// physics version ever declared. It fails when the hashes move while the version stays,
// and when a new version has no line yet. DEM_UPDATE_GOLDEN=1 appends the line of a new
// version; it refuses to rewrite the line of a version already recorded.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>

#include "dem/contact/restitution.hpp"
#include "dem/jobs/run_job.hpp"
#include "dem/jobs/sha256.hpp"
#include "dem/physics_version.hpp"
#include "dem/system.hpp"

using namespace dem;

namespace {

const char* const kGoldenFile = DEM_GOLDEN_DIR "/physics.txt";

// Bit-exact text of a double: hex float ("%a"), so no rounding hides a change.
void put(std::string& out, double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%a;", v);
  out += buf;
}

std::string result_digest(const v1::JobResult& r) {
  std::string text;
  for (const auto& s : r.scalars()) {
    text += s.name() + "=";
    put(text, s.value());
  }
  for (const auto& s : r.series()) {
    text += s.name() + ":";
    for (const auto& c : s.columns()) text += c + ",";
    for (double v : s.values()) put(text, v);
  }
  const auto& p = r.provenance();
  text += "steps=" + std::to_string(p.steps()) + ";rebuilds=" + std::to_string(p.list_rebuilds());
  put(text, p.dt());
  put(text, p.sim_time());
  return jobs::sha256_hex(text);
}

std::string job_digest(v1::JobKind kind) {
  v1::JobSpec spec;
  spec.set_kind(kind);
  spec.set_preset("test");
  spec.set_seed(1);
  jobs::RunControl control;
  control.threads = 1;
  auto r = jobs::run_job(spec, control);
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().to_string());
  return r.ok() ? result_digest(*r) : "failed";
}

// The trajectory cases. Particles on a jittered lattice (a fixed LCG, not the core's RNG,
// so the case does not move with it) fall into an open box and settle.
enum class Case { kAdhesiveBed, kEpsdPolydisperse, kCdtBridgesWallAdhesion };

std::string trajectory_digest(Case which) {
  constexpr double kR = 1.5e-3, kK = 7000, kRho = 1521, kHalf = 6e-3;
  SystemConfig c;
  c.domain_lo = Vec3(-0.05, -0.05, -0.01);
  c.domain_hi = Vec3(0.05, 0.05, 0.1);
  c.density = kRho;
  c.threads = 1;
  c.skin = 0.3 * kR;
  const double m_light = kRho * 4.0 / 3.0 * kPi * std::pow(0.8 * kR, 3);
  c.dt = 0.06 * contact::step_time_scale(kK, 0.5 * m_light);
  for (auto* ip : {&c.pp, &c.pw}) {
    ip->normal.stiffness = kK;
    ip->adhesion_force = 2e-5;
  }
  if (which == Case::kEpsdPolydisperse) {
    for (auto* ip : {&c.pp, &c.pw}) {
      ip->rolling.model = contact::RollingModel::kEpsd;
      ip->rolling.friction = 0.2;
    }
  }
  if (which == Case::kCdtBridgesWallAdhesion) {
    c.pp.rolling.model = contact::RollingModel::kCdt;
    c.pp.rolling.friction = 0.1;
    c.pw.adhesion_force = 6e-5;
    c.pp.bridge.volume = 1e-3 * std::pow(2 * kR, 3);
  }
  auto sys = System::create(c);
  EXPECT_TRUE(sys.ok()) << (sys.ok() ? "" : sys.error().to_string());
  if (!sys.ok()) return "failed";
  System& s = **sys;
  struct PlaneSpec {
    Vec3 point, normal;
  };
  for (const auto& w : {PlaneSpec{Vec3::Zero(), Vec3::UnitZ()}, PlaneSpec{Vec3(-kHalf, 0, 0), Vec3::UnitX()},
                        PlaneSpec{Vec3(kHalf, 0, 0), -Vec3::UnitX()}, PlaneSpec{Vec3(0, -kHalf, 0), Vec3::UnitY()},
                        PlaneSpec{Vec3(0, kHalf, 0), -Vec3::UnitY()}}) {
    auto plane = geom::Plane::make(w.point, w.normal);
    EXPECT_TRUE(plane.ok());
    EXPECT_TRUE(s.add_wall(Wall{"plane", *plane, WallMotion{}}).ok());
  }
  std::uint64_t lcg = 12345;
  auto uniform = [&lcg] {
    lcg = lcg * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(lcg >> 11) * 0x1.0p-53;
  };
  const double pitch = 2.2 * kR;
  for (int layer = 0; layer < 4; ++layer)
    for (int i = -1; i <= 1; ++i)
      for (int j = -1; j <= 1; ++j) {
        const double r = which == Case::kAdhesiveBed ? kR : kR * (0.8 + 0.2 * uniform());
        const Vec3 x(i * pitch + 0.1 * kR * (uniform() - 0.5), j * pitch + 0.1 * kR * (uniform() - 0.5),
                     2 * kR + layer * pitch);
        const Vec3 v(0.05 * (uniform() - 0.5), 0.05 * (uniform() - 0.5), -0.1);
        EXPECT_TRUE(s.add_particle(x, v, r).ok());
      }
  s.invalidate_lists();
  std::string text;
  for (int block = 0; block < 12; ++block) {
    const auto st = s.run(250);
    EXPECT_TRUE(st.ok()) << st.error().to_string();
    if (!st.ok()) return "failed";
    const auto& p = s.particles();
    std::map<std::int64_t, std::size_t> by_id;
    for (std::size_t k = 0; k < p.size(); ++k) by_id[p.id[k]] = k;
    for (const auto& [id, k] : by_id) {
      text += std::to_string(id) + ":";
      for (const Vec3* q : {&p.x[k], &p.v[k], &p.w[k]})
        for (int d = 0; d < 3; ++d) put(text, (*q)[d]);
    }
  }
  return jobs::sha256_hex(text);
}

std::map<std::string, std::string> current_digests() {
  return {{"repose", job_digest(v1::REPOSE)},
          {"short_feeder", job_digest(v1::SHORT_FEEDER)},
          {"long_feeder", job_digest(v1::LONG_FEEDER)},
          {"contacts_adhesive_bed", trajectory_digest(Case::kAdhesiveBed)},
          {"contacts_epsd_polydisperse", trajectory_digest(Case::kEpsdPolydisperse)},
          {"contacts_cdt_bridges_wall_adhesion", trajectory_digest(Case::kCdtBridgesWallAdhesion)}};
}

std::string line_of(const std::string& version, const std::map<std::string, std::string>& digests) {
  std::string line = version;
  for (const auto& [name, hash] : digests) line += " " + name + "=" + hash;
  return line;
}

// version -> its line, from the golden file (comments and blank lines skipped).
std::map<std::string, std::string> recorded_lines() {
  std::map<std::string, std::string> out;
  std::ifstream in(kGoldenFile);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    out[line.substr(0, line.find(' '))] = line;
  }
  return out;
}

TEST(PhysicsVersion, BitExactResultsChangeOnlyWithTheVersion) {
  const std::string version = kPhysicsVersion;
  ASSERT_FALSE(version.empty());
  ASSERT_EQ(version.find_first_of(" \t#"), std::string::npos) << "a physics version is one word";
  const std::string now = line_of(version, current_digests());
  const auto recorded = recorded_lines();
  const auto it = recorded.find(version);
  const char* update = std::getenv("DEM_UPDATE_GOLDEN");
  if (it == recorded.end() && update != nullptr && std::string(update) == "1") {
    std::ofstream(kGoldenFile, std::ios::app) << now << "\n";
    GTEST_SKIP() << "recorded physics version " << version << " in " << kGoldenFile << "; commit it";
  }
  ASSERT_NE(it, recorded.end()) << "physics version " << version << " has no line in " << kGoldenFile
                                << ": run this test once with DEM_UPDATE_GOLDEN=1 to record it, and commit the file";
  EXPECT_EQ(it->second, now)
      << "results changed bit for bit while the physics version stayed " << version
      << ". If the physics changed on purpose, declare a new kPhysicsVersion (core/include/dem/physics_version.hpp) "
         "and record it (DEM_UPDATE_GOLDEN=1); the server then retires every stored result visibly. If it did not, "
         "find what moved the numbers: a line differs where the hashes below differ.\nrecorded: "
      << it->second << "\nnow:      " << now;
}

}  // namespace
