// The one loop end to end on the real DEM (test preset) through the real demd: an emulator
// built by demd jobs, a dataset made from it with a hidden term (rolling resistance) and
// imported, `demctl loop` deciding on the emulator, a wave of DEM jobs at the decision's
// points added to the stored emulator, and a confirmation on the DEM reusing stored runs.
//
// The test preset is a reduced-scale model (6 mm particles, short pours): this checks the
// machinery (jobs, reuse, determinism, the grown emulator), not the physics; the statistics
// of naming an effect are tested on known worlds in tests/loop.
#include <nlohmann/json.hpp>

#include <fstream>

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

  json read_json(const std::string& name) {
    std::ifstream in(dir_.file(name));
    return json::parse(in);
  }

  TempDir dir_;
  std::unique_ptr<DemdProcess> demd_;
  int port_ = 0;
};

constexpr const char* kStats = " --bootstrap 19 --bootstrap-refine 0 --power-datasets 0 --quiet";

TEST_F(LoopEndToEnd, HiddenRollingResistanceThroughTheServer) {
  ASSERT_NE(port_, 0);
  // A longer pour and settle than the preset's, so that most test-preset heaps are
  // measurements; a cohesive heap that does not settle in time is a failed run (missing
  // data), which the emulator leaves out.
  const auto built = demctl("emulator build tiny --preset test --inputs adhesion_force,rolling_friction "
                            "--experiments repose --points 8 --base-line 3 --seeds 1,2 --poll 1 "
                            "--set sim_time=3 --set settle_time_max=1.5");
  ASSERT_EQ(built.code, 0) << built.err;
  EXPECT_NE(built.err.find(" of 22 runs succeeded"), std::string::npos) << built.err;
  const auto synth = demctl("synth --emulator tiny --out d.csv --truth t.json --moisture 4,8,12,16,20"
                            " --observables repose_angle_deg,porosity --replicates 2 --seed 3"
                            " --term rolling_friction=0.3 --import hidden");
  ASSERT_EQ(synth.code, 0) << synth.err;
  // The dataset declares nothing; the truth file alone names the term.
  EXPECT_EQ(read_all(dir_.file("d.csv")).find("rolling"), std::string::npos);
  EXPECT_NE(read_all(dir_.file("t.json")).find("rolling_friction"), std::string::npos);

  // The same decision twice on the same emulator: the loop is deterministic.
  ASSERT_EQ(demctl(std::string("loop hidden --emulator tiny --json r1.json") + kStats).code, 0);
  ASSERT_EQ(demctl(std::string("loop hidden --emulator tiny --json r2.json") + kStats).code, 0);
  const json r1 = read_json("r1.json"), r2 = read_json("r2.json");
  EXPECT_EQ(r1["verdict"], r2["verdict"]);
  EXPECT_EQ(r1["terms"].dump(), r2["terms"].dump());
  EXPECT_EQ(r1["emulator"], "tiny");
  EXPECT_FALSE(r1["verdict_reason"].get<std::string>().empty());

  // A wave: DEM jobs at the decision's points, added to the stored emulator.
  const auto waved = demctl(std::string("loop hidden --emulator tiny --waves 1 --wave-runs 4 --json w.json") + kStats);
  ASSERT_EQ(waved.code, 0) << waved.err;
  const json w = read_json("w.json");
  const int added = w["waves"]["added_runs"].get<int>();
  EXPECT_GT(added, 0) << w["waves"].dump();
  EXPECT_LE(w["waves"]["runs"].get<int>(), 4);
  ASSERT_EQ(demctl("emulator export tiny grown.json").code, 0);
  const json grown = read_json("grown.json");
  EXPECT_EQ(grown["format"], "dem-emulator/2");
  int added_in_file = 0;
  for (const auto& r : grown["runs"]) added_in_file += r["point"].get<int>() == 0 ? 1 : 0;
  EXPECT_EQ(added_in_file, added);
  // The wave's runs are ordinary jobs in the lab's database (a wave runs the decision's
  // points as a confirmation does).
  const auto jobs = demctl("--format json list --tag \"loop hidden on tiny / confirmation\" --limit 1000");
  ASSERT_EQ(jobs.code, 0) << jobs.err;
  EXPECT_GT(json::parse(jobs.out)["jobs"].size(), 0u) << jobs.out;

  // A confirmation on the DEM: its runs are jobs too, and those the wave ran are reused.
  const auto confirmed =
      demctl(std::string("loop hidden --emulator tiny --confirm --confirm-runs 4 --json c.json") + kStats);
  ASSERT_EQ(confirmed.code, 0) << confirmed.err;
  const json c = read_json("c.json");
  EXPECT_LE(c["confirmation"]["runs"].get<int>(), 4);
  EXPECT_GE(c["confirmation"]["new_runs"].get<int>() + c["confirmation"]["reused_runs"].get<int>(), 1);
}

}  // namespace
}  // namespace dem::test
