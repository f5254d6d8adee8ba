// The loop end to end on the real DEM (test preset) through the real demd: `demctl synth`
// makes a dataset with a hidden term (rolling resistance) and imports it, `demctl loop`
// calibrates, diagnoses and tries candidates with every simulation a demd sweep job, and
// a second loop over the same dataset is answered from the database without simulating.
//
// The test preset is a reduced-scale model (6 mm particles, short pours): this checks
// the machinery (sweeps, reuse, determinism, report), not the physics; the statistics
// of naming an effect are tested on the stand-in in tests/loop.
#include <nlohmann/json.hpp>

#include "test_support.hpp"

namespace dem::test {
namespace {

using nlohmann::json;

class LoopEndToEnd : public ::testing::Test {
 protected:
  void SetUp() override {
    // Two jobs at once on one thread each: the loop's batches are many small runs.
    demd_ = std::make_unique<DemdProcess>(
        DEMD_PATH,
        std::vector<std::string>{"--db", dir_.file("loop.db"), "--listen", "127.0.0.1:0", "--workers", "2",
                                 "--threads-per-job", "1", "--insecure"},
        dir_.file("demd.log"));
    port_ = demd_->wait_for_port(std::chrono::milliseconds(10000));
    ASSERT_NE(port_, 0) << read_all(dir_.file("demd.log"));
  }

  CommandRun demctl(const std::string& args) {
    return run_command("cd " + dir_.path() + " && DEM_SERVER=127.0.0.1:" + std::to_string(port_) + " " +
                           DEMCTL_PATH + " " + args,
                       dir_.file("err.txt"));
  }

  TempDir dir_;
  std::unique_ptr<DemdProcess> demd_;
  int port_ = 0;
};

constexpr const char* kDem = " --preset test --set adhesion_scaling=bond";
constexpr const char* kLoop =
    " --candidates rolling_resistance,wall_adhesion --base-levels 4 --max-simulations 60 --rounds 1 --quiet";

TEST_F(LoopEndToEnd, HiddenRollingResistanceThroughTheServer) {
  ASSERT_NE(port_, 0);
  const auto synth = demctl(std::string("synth --out d.csv --truth t.json --moisture 4,8,12,16,20") +
                            " --observables repose_angle_deg,porosity --replicates 2 --seed 3" +
                            " --term rolling_friction=0.3 --option rolling_model=epsd --import hidden" + kDem);
  ASSERT_EQ(synth.code, 0) << synth.err;
  // The dataset declares nothing; the truth file alone names the term.
  const std::string data = read_all(dir_.file("d.csv"));
  EXPECT_EQ(data.find("rolling"), std::string::npos);
  EXPECT_NE(read_all(dir_.file("t.json")).find("rolling_friction"), std::string::npos);

  const auto first = demctl(std::string("loop hidden --json r1.json") + kDem + kLoop);
  ASSERT_EQ(first.code, 0) << first.err;
  const json r1 = json::parse(read_all(dir_.file("r1.json")));
  const int sims = r1["cost"]["simulations"].get<int>();
  EXPECT_GT(sims, 0);
  EXPECT_LE(sims, 60);
  EXPECT_GT(r1["cost"]["by_experiment"].size(), 0u);
  const std::string verdict = r1["verdict"].get<std::string>();
  EXPECT_TRUE(verdict == "explained" || verdict == "partly_explained" || verdict == "unexplained" ||
              verdict == "base_sufficient")
      << verdict;
  EXPECT_EQ(r1["predicted"].get<int>(), 10);
  for (const auto& p : r1["base"]["fitted"]) EXPECT_TRUE(p["predicted"].is_number()) << p.dump();
  EXPECT_EQ(r1["reproduction"]["simulator"]["preset"], "test");
  EXPECT_EQ(r1["reproduction"]["options"]["fixed_options"]["adhesion_scaling"], "bond");

  // Same dataset, same options: every run is in the database now, so nothing is simulated
  // and the report's numbers are the same (the DEM is deterministic, the loop too).
  const auto second = demctl(std::string("loop hidden --json r2.json") + kDem + kLoop);
  ASSERT_EQ(second.code, 0) << second.err;
  const json r2 = json::parse(read_all(dir_.file("r2.json")));
  EXPECT_EQ(r2["cost"]["simulations"].get<int>(), 0);
  EXPECT_EQ(r2["cost"]["reused"].get<int>(), sims + r1["cost"]["reused"].get<int>());
  EXPECT_EQ(r2["verdict"], r1["verdict"]);
  EXPECT_EQ(r2["base"]["fitted"].dump(), r1["base"]["fitted"].dump());
  EXPECT_EQ(r2["final"]["held_out_errors"].dump(), r1["final"]["held_out_errors"].dump());

  // The loop's runs are ordinary sweeps in the lab's database.
  const auto sweeps = demctl("--format json list --tag \"loop hidden / base design\" --limit 1000");
  ASSERT_EQ(sweeps.code, 0) << sweeps.err;
  EXPECT_GT(json::parse(sweeps.out)["jobs"].size(), 0u);
}

}  // namespace
}  // namespace dem::test
