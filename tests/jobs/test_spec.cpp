// Presets, validation (errors name the field), canonical JSON and hash, Params by name.
#include <gtest/gtest.h>
#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <sys/wait.h>

#include "dem/jobs/params_text.hpp"
#include "dem/jobs/run_job.hpp"

using namespace dem;

namespace {

v1::JobSpec spec_of(v1::JobKind kind, const std::string& preset = "test") {
  v1::JobSpec s;
  s.set_kind(kind);
  s.set_preset(preset);
  return s;
}

std::string error_field(const v1::JobSpec& s) {
  auto r = jobs::resolve_spec(s);
  return r.ok() ? std::string("<ok>") : r.error().field;
}

}  // namespace

// Defaults are the seed's Table 1 (density, spring constant, restitution, friction) and
// its feeder (45 mm barrel, 35 mm flight, 18 mm shaft, 30 mm pitch, 215/1155 mm, 0.8 rps,
// RPM scale 33).
TEST(ResolveSpec, DefaultsAreTheSeedsTable1AndFeeder) {
  auto r = jobs::resolve_spec(spec_of(v1::SHORT_FEEDER, "paper"));
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  const v1::Params& p = r->params();
  EXPECT_EQ(p.density(), 1521);
  EXPECT_EQ(p.spring_constant(), 7000);
  EXPECT_EQ(p.restitution(), 0.1);
  EXPECT_EQ(p.friction_pp(), 0.36);
  EXPECT_EQ(p.friction_pw(), 0.7);
  EXPECT_EQ(p.adhesion_force(), 0);
  EXPECT_EQ(p.rps(), 0.8);
  EXPECT_EQ(p.rpm_scale(), 33);
  EXPECT_EQ(p.barrel_diameter(), 0.045);
  EXPECT_EQ(p.flight_diameter(), 0.035);
  EXPECT_EQ(p.shaft_diameter(), 0.018);
  EXPECT_EQ(p.pitch(), 0.030);
  EXPECT_EQ(p.feeder_length(), 0.215);
  EXPECT_EQ(p.feed_window(), 5);
  EXPECT_NEAR(p.particle_diameter(), 33 * 45.4e-6, 1e-9);  // reading (b): 33 x 45.4 um
  EXPECT_TRUE(p.has_sim_time());
  auto l = jobs::resolve_spec(spec_of(v1::LONG_FEEDER, "quick"));
  ASSERT_TRUE(l.ok());
  EXPECT_EQ(l->params().feeder_length(), 1.155);
  EXPECT_EQ(l->preset(), "quick");
  v1::JobSpec empty_preset = spec_of(v1::REPOSE, "");
  auto q = jobs::resolve_spec(empty_preset);
  ASSERT_TRUE(q.ok());
  EXPECT_EQ(q->preset(), "quick");
}

TEST(ResolveSpec, IsIdempotentAndKeepsWhatWasSet) {
  v1::JobSpec s = spec_of(v1::SHORT_FEEDER);
  s.mutable_params()->set_rps(0.4);
  auto a = jobs::resolve_spec(s);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->params().rps(), 0.4);
  auto b = jobs::resolve_spec(*a);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(jobs::canonical_spec_json(*a), jobs::canonical_spec_json(*b));
  // Wall adhesion follows the particle adhesion unless set.
  s.mutable_params()->set_adhesion_force(2e-6);
  auto c = jobs::resolve_spec(s);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->params().wall_adhesion_force(), 2e-6);
}

// The issue's bad specs: each error names the key.
TEST(ResolveSpec, BadSpecsNameTheField) {
  v1::JobSpec neg = spec_of(v1::SHORT_FEEDER);
  neg.mutable_params()->set_rps(-0.5);
  EXPECT_EQ(error_field(neg), "params.rps");

  v1::JobSpec pitch = spec_of(v1::SHORT_FEEDER);
  pitch.mutable_params()->set_pitch(0.3);  // longer than the 215 mm feeder
  EXPECT_EQ(error_field(pitch), "params.pitch");

  v1::JobSpec nan = spec_of(v1::REPOSE);
  nan.mutable_params()->set_adhesion_force(std::nan(""));
  EXPECT_EQ(error_field(nan), "params.adhesion_force");

  v1::JobSpec wrong_kind = spec_of(v1::REPOSE);
  wrong_kind.mutable_params()->set_rps(0.8);
  EXPECT_EQ(error_field(wrong_kind), "params.rps");

  v1::JobSpec preset = spec_of(v1::REPOSE, "huge");
  EXPECT_EQ(error_field(preset), "preset");

  v1::JobSpec kind;
  EXPECT_EQ(error_field(kind), "kind");

  v1::JobSpec model = spec_of(v1::REPOSE);
  model.mutable_params()->set_rolling_model("magic");
  EXPECT_EQ(error_field(model), "params.rolling_model");

  v1::JobSpec big = spec_of(v1::SHORT_FEEDER);
  big.mutable_params()->set_particle_diameter(0.02);  // does not fit between shaft and barrel
  EXPECT_EQ(error_field(big), "params.particle_diameter");

  // A subnormal density is refused as the density (it was blamed on params.sim_time).
  v1::JobSpec tiny = spec_of(v1::REPOSE);
  tiny.mutable_params()->set_density(5e-324);
  EXPECT_EQ(error_field(tiny), "params.density");
}

TEST(ResolveSpec, NanFromJsonIsRefusedNamingTheField) {
  v1::JobSpec s;
  const auto st = google::protobuf::util::JsonStringToMessage(
      R"({"kind":"REPOSE","preset":"test","params":{"adhesion_force":"NaN"}})", &s);
  ASSERT_TRUE(st.ok());
  auto r = jobs::resolve_spec(s);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().field, "params.adhesion_force");
  EXPECT_NE(r.error().message.find("finite"), std::string::npos);
}

TEST(SpecHash, IgnoresTheTagAndFollowsEveryParameter) {
  v1::JobSpec a = spec_of(v1::SHORT_FEEDER);
  a.set_seed(7);
  auto ra = jobs::resolve_spec(a);
  ASSERT_TRUE(ra.ok());
  v1::JobSpec tagged = *ra;
  tagged.set_tag("lab note");
  EXPECT_EQ(jobs::spec_hash(*ra), jobs::spec_hash(tagged));
  EXPECT_EQ(jobs::spec_hash(*ra).size(), 64u);
  v1::JobSpec other = *ra;
  other.mutable_params()->set_rps(0.4);
  EXPECT_NE(jobs::spec_hash(*ra), jobs::spec_hash(other));
  v1::JobSpec seed = *ra;
  seed.set_seed(8);
  EXPECT_NE(jobs::spec_hash(*ra), jobs::spec_hash(seed));
  EXPECT_EQ(jobs::canonical_spec_json(*ra).find("lab note"), std::string::npos);
  EXPECT_NE(std::string(jobs::code_version()), "");
}

TEST(ParamsText, SetsByNameAndRefusesUnknownKeys) {
  v1::Params p;
  ASSERT_TRUE(jobs::set_param(p, "rps", "0.4").ok());
  ASSERT_TRUE(jobs::set_param(p, "max_particles", "1200").ok());
  ASSERT_TRUE(jobs::set_param(p, "limit_force", "yes").ok());
  ASSERT_TRUE(jobs::set_param_assignment(p, "rolling_model=cdt").ok());
  EXPECT_EQ(p.rps(), 0.4);
  EXPECT_EQ(p.max_particles(), 1200);
  EXPECT_TRUE(p.limit_force());
  EXPECT_EQ(p.rolling_model(), "cdt");
  EXPECT_EQ(jobs::param_text(p, "rps"), "0.4");
  EXPECT_EQ(jobs::param_text(p, "pitch"), "");
  auto unknown = jobs::set_param(p, "stickiness", "1");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.error().field, "params.stickiness");
  EXPECT_NE(unknown.error().message.find("stickiness"), std::string::npos);
  EXPECT_EQ(jobs::set_param(p, "stickiness", "1", "set[2]").error().field, "set[2]");
  for (const char* bad : {"abc", "1.0x", "", "nan", "inf", " 1"}) EXPECT_FALSE(jobs::set_param(p, "rps", bad).ok()) << bad;
  EXPECT_FALSE(jobs::set_param(p, "max_particles", "1.5").ok());
  EXPECT_FALSE(jobs::set_param_assignment(p, "rps").ok());
  EXPECT_TRUE(jobs::is_param("adhesion_force"));
  EXPECT_FALSE(jobs::is_param("adhesion"));
  EXPECT_EQ(jobs::param_names().front(), "density");
  EXPECT_EQ(*jobs::parse_kind("short-feeder"), v1::SHORT_FEEDER);
  EXPECT_FALSE(jobs::parse_kind("hopper").ok());
}

namespace {
struct CliRun {
  int status = -1;
  std::string err;
};
CliRun demrun(const std::string& args) {
  const std::string err_file = testing::TempDir() + "demrun_err.txt";
  const std::string cmd = std::string(DEMRUN_PATH) + " " + args + " >/dev/null 2>" + err_file;
  CliRun r;
  const int raw = std::system(cmd.c_str());
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  std::ifstream in(err_file);
  r.err.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return r;
}
}  // namespace

// demrun refuses bad specs with exit status 2 and a message naming the key.
TEST(Demrun, BadSpecsExitNonZeroNamingTheKey) {
  struct Case {
    const char* args;
    const char* key;
  } cases[] = {
      {"short_feeder --preset test --set stickiness=1", "stickiness"},
      {"short_feeder --preset test --set rps=-1", "params.rps"},
      {"short_feeder --preset test --set pitch=0.3", "params.pitch"},
      {"repose --preset test --set adhesion_force=nan", "adhesion_force"},
      {"mixer --preset test", "kind"},
  };
  for (const Case& c : cases) {
    const CliRun r = demrun(c.args);
    EXPECT_EQ(r.status, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.key), std::string::npos) << c.args << ": " << r.err;
  }
  const std::string spec = testing::TempDir() + "nan_spec.json";
  std::ofstream(spec) << R"({"kind":"SHORT_FEEDER","preset":"test","params":{"adhesion_force":"NaN"}})";
  const CliRun r = demrun("--spec " + spec);
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("params.adhesion_force"), std::string::npos) << r.err;
  EXPECT_EQ(demrun("short_feeder --preset test --resolve").status, 0);
}
