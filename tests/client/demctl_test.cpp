// demctl as a script would use it: exit codes, stable csv/json, watch output when piped.
#include <nlohmann/json.hpp>
#include <sqlite3.h>

#include <fstream>
#include <future>
#include <thread>
#include <tuple>

#include "output.hpp"
#include "plot.hpp"
#include "test_support.hpp"

namespace dem::test {
namespace {

using CtlRun = CommandRun;

class DemctlTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    demd_ = new DemdProcess(DEMD_FAKE_PATH,
                            {"--db", dir_->file("c.db"), "--listen", "127.0.0.1:0", "--workers", "2",
                             "--fake-wall-per-sim-second", "0.5", "--progress-interval", "0.05", "--insecure"},
                            dir_->file("demd.log"));
    port_ = demd_->wait_for_port(std::chrono::milliseconds(10000));
  }
  static void TearDownTestSuite() {
    delete demd_;
    delete dir_;
  }

  // Runs demctl with DEM_SERVER pointing at the test server (unless `server` is given).
  static CtlRun demctl(const std::string& args, const std::string& server = "") {
    const std::string addr = server.empty() ? "127.0.0.1:" + std::to_string(port_) : server;
    return run_command("DEM_SERVER=" + addr + " " + DEMCTL_PATH + " " + args, dir_->file("err.txt"));
  }

  static TempDir* dir_;
  static DemdProcess* demd_;
  static int port_;
};

TempDir* DemctlTest::dir_ = nullptr;
DemdProcess* DemctlTest::demd_ = nullptr;
int DemctlTest::port_ = 0;

TEST_F(DemctlTest, ExitCodesForUsageNotFoundAndUnreachable) {
  ASSERT_NE(port_, 0);
  EXPECT_EQ(demctl("").code, 2);
  EXPECT_EQ(demctl("submit powder_tester").code, 2);
  const auto unknown = demctl("submit repose --set stickiness=3");
  EXPECT_EQ(unknown.code, 2);
  EXPECT_NE(unknown.err.find("stickiness"), std::string::npos) << unknown.err;
  const auto bad_vary = demctl("sweep short_feeder --vary speed=1,2");
  EXPECT_EQ(bad_vary.code, 2);
  EXPECT_NE(bad_vary.err.find("speed"), std::string::npos);
  // Out of range is the server's verdict (INVALID_ARGUMENT), naming the field.
  const auto range = demctl("submit short_feeder --set rps=40");
  EXPECT_EQ(range.code, 2);
  EXPECT_NE(range.err.find("params.rps"), std::string::npos) << range.err;
  EXPECT_EQ(demctl("show 98765").code, 4);
  EXPECT_EQ(demctl("--timeout 2 list", "127.0.0.1:1").code, 3);
}

// Values CLI11 used to bend: "-1" read as 2^64 - 1, an empty preset as "quick".
TEST_F(DemctlTest, CarelessValuesAreUsageErrors) {
  const auto negative = demctl("submit repose --preset test --seed -1");
  EXPECT_EQ(negative.code, 2);
  EXPECT_NE(negative.err.find("--seed"), std::string::npos) << negative.err;
  const auto empty = demctl("submit repose --preset ''");
  EXPECT_EQ(empty.code, 2);
  EXPECT_NE(empty.err.find("--preset"), std::string::npos) << empty.err;
  EXPECT_EQ(demctl("emulator build e --preset test --inputs adhesion_force --seeds 1,-2").code, 2);
  // 2^64 was stored as 2^64 - 1; "nan" snapshots meant none. Both refused, naming the flag.
  for (const char* bad : {"--seed 18446744073709551616", "--seed 99999999999999999999999", "--snapshots nan",
                          "--snapshots inf", "--snapshots -1"}) {
    const auto r = demctl(std::string("submit repose --preset test ") + bad);
    EXPECT_EQ(r.code, 2) << bad;
    EXPECT_NE(r.err.find(std::string(bad).substr(0, std::string(bad).find(' '))), std::string::npos) << r.err;
  }
  EXPECT_NE(demctl("submit repose --preset test --seed 18446744073709551615 --snapshots 0").code, 2);
  // Non-UTF-8 text used to fail in serialisation as "demctl: " and nothing more.
  for (const char* bad : {"submit repose --preset test --tag \xff\xfe", "submit repose --preset test --owner=a\xc3"}) {
    const auto r = demctl(bad);
    EXPECT_EQ(r.code, 2) << bad;
    EXPECT_NE(r.err.find(std::string(bad).find("--tag") != std::string::npos ? "--tag" : "--owner"), std::string::npos)
        << r.err;
    EXPECT_NE(r.err.find("UTF-8"), std::string::npos) << r.err;
  }
  const std::string one = "emulator build e --preset test --inputs adhesion_force --experiments repose --points 4 ";
  for (const char* bad : {"short_feeder=2", "repose=x", "repose=5", "repose=-1", "repose"}) {
    const auto r = demctl(one + "--replicate-points " + bad);
    EXPECT_EQ(r.code, 2) << bad;
    EXPECT_NE(r.err.find("--replicate-points"), std::string::npos) << r.err;
  }
}

// A 3 MB file is refused before it is read (it used to be read whole, then refused by the
// server with the wrong limit in the message).
TEST_F(DemctlTest, AnOversizeDatasetIsRefusedBeforeItIsRead) {
  const std::string path = dir_->file("big.csv");
  {
    std::ofstream out(path);
    out << "moisture_pct,observable,value\n";
    const std::string row = "4,repose_angle_deg,36\n";
    for (size_t n = 0; n < (3u << 20) / row.size(); ++n) out << row;
  }
  const auto r = demctl("import " + path + " --name big");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("at most 2 MiB (2097152 bytes)"), std::string::npos) << r.err;
}

// `synth --measure-adhesion`: the grains' adhesion at every level, read through the
// preset's own coarse-graining (at `test` d_model / d_real = 6 mm / 45.4 um, area scaling),
// which the truth file records; a careless exponent is a usage error.
TEST_F(DemctlTest, SynthMeasuresTheGrainsAdhesionAtThePresetsCoarseGraining) {
  const std::string csv = dir_->file("adh.csv"), truth = dir_->file("adh.json");
  const std::string base = "synth --out " + csv + " --truth " + truth +
                           " --moisture 4,12 --observables repose_angle_deg --replicates 1 --preset test";
  EXPECT_EQ(demctl(base + " --measure-adhesion 7").code, 2);
  const auto made = demctl(base + " --measure-adhesion 2.5 --adhesion-noise 0.001");
  ASSERT_EQ(made.code, 0) << made.err;
  const std::string rows = read_all(csv);
  EXPECT_EQ(std::count(rows.begin(), rows.end(), '\n'), 5) << rows;  // header, 2 angles, 2 adhesions
  EXPECT_NE(rows.find("adhesion_force_n"), std::string::npos) << rows;
  std::ifstream in(truth);
  const auto t = nlohmann::json::parse(in);
  EXPECT_NEAR(t["adhesion_link"]["log10_coarse_grain_ratio"].get<double>(), std::log10(0.006 / 4.54e-5), 1e-9);
  EXPECT_NEAR(t["adhesion_link"]["log10_factor"].get<double>(), 2 * std::log10(0.006 / 4.54e-5), 1e-9);
}

TEST_F(DemctlTest, SubmitWaitPrintsResultsAndFailedJobsExitOne) {
  ASSERT_NE(port_, 0);
  const auto ok = demctl("submit repose --preset test --set sim_time=0.1 --wait --format json");
  ASSERT_EQ(ok.code, 0) << ok.err;
  const auto j = nlohmann::json::parse(ok.out);
  ASSERT_EQ(j["entries"].size(), 1u);
  EXPECT_EQ(j["entries"][0]["state"], "SUCCEEDED");
  EXPECT_TRUE(j["entries"][0]["scalars"].contains("repose_angle_deg"));
  EXPECT_EQ(j["entries"][0]["scalars"]["repose_angle_deg"]["unit"], "deg");

  const auto bad = demctl("submit repose --preset test --set sim_time=0.1 --set restitution=1 --wait");
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("unstable"), std::string::npos) << bad.err;
}

TEST_F(DemctlTest, WatchWhenPipedPrintsPlainLines) {
  ASSERT_NE(port_, 0);
  const auto sub = demctl("submit repose --preset test --set sim_time=0.2 --seed 5");
  ASSERT_EQ(sub.code, 0) << sub.err;
  const std::string id = sub.out.substr(0, sub.out.find('\n'));
  const auto w = demctl("watch " + id);
  EXPECT_EQ(w.code, 0) << w.err;
  EXPECT_EQ(w.out.find('\r'), std::string::npos);  // no redrawn bar in a pipe
  EXPECT_NE(w.out.find("job=" + id + " state=SUCCEEDED progress=1.000"), std::string::npos) << w.out;
}

// A fake demd that a test stops (SIGTERM, as an operator would) and starts again on the
// same database and port, while a client runs.
class RestartableDemd {
 public:
  RestartableDemd(const TempDir& dir, int workers) : dir_(dir), workers_(workers) {
    server_ = std::make_unique<DemdProcess>(DEMD_FAKE_PATH, args("127.0.0.1:0"), dir_.file("demd1.log"));
    port_ = server_->wait_for_port(std::chrono::milliseconds(10000));
  }
  int port() const { return port_; }
  std::string env() const { return "DEM_SERVER=127.0.0.1:" + std::to_string(port_) + " "; }
  // Stops the server, leaves it down for `down`, starts it again; false if a step failed.
  bool restart(std::chrono::milliseconds down) {
    server_->signal(SIGTERM);  // running jobs are stored and resumed by the next server
    if (server_->wait_exit(std::chrono::milliseconds(10000)) != 0) return false;
    std::this_thread::sleep_for(down);
    server_ = std::make_unique<DemdProcess>(DEMD_FAKE_PATH, args("127.0.0.1:" + std::to_string(port_)),
                                            dir_.file("demd2.log"));
    return server_->wait_for_port(std::chrono::milliseconds(10000)) == port_;
  }

 private:
  std::vector<std::string> args(const std::string& listen) const {
    return {"--db", dir_.file("restart.db"), "--workers", std::to_string(workers_), "--fake-wall-per-sim-second", "2",
            "--progress-interval", "0.05", "--insecure", "--listen", listen};
  }
  const TempDir& dir_;
  int workers_;
  std::unique_ptr<DemdProcess> server_;
  int port_ = 0;
};

// demd restarted while `demctl watch` follows a job: the watch waits for it and ends with
// the job's final state, where it used to exit 3 ("unreachable") with the job still running.
TEST(DemctlWatch, FollowsAJobThroughAServerRestart) {
  TempDir dir;
  RestartableDemd demd(dir, 1);
  ASSERT_NE(demd.port(), 0);
  const auto sub = run_command(demd.env() + DEMCTL_PATH + " submit repose --preset test --set sim_time=1", dir.file("e1"));
  ASSERT_EQ(sub.code, 0) << sub.err;
  const std::string id = sub.out.substr(0, sub.out.find('\n'));  // 2 s of wall on the fake
  // The future's destructor waits for the client, so a failed assertion cannot leave it running.
  auto watch = std::async(std::launch::async,
                          [&] { return run_command(demd.env() + DEMCTL_PATH + " watch " + id, dir.file("e2")); });
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  ASSERT_TRUE(demd.restart(std::chrono::milliseconds(1500)));
  const CommandRun w = watch.get();
  EXPECT_EQ(w.code, 0) << w.err;
  EXPECT_NE(w.err.find("server unreachable"), std::string::npos) << w.err;
  EXPECT_NE(w.out.find("job=" + id + " state=SUCCEEDED progress=1.000"), std::string::npos) << w.out;
}

// The same for an emulator build: the build waits, follows its stored runs and fits the
// emulator from all of them.
TEST(DemctlEmulatorBuild, WaitsOutAServerRestart) {
  TempDir dir;
  RestartableDemd demd(dir, 2);
  ASSERT_NE(demd.port(), 0);
  auto build = std::async(std::launch::async, [&] {
    // 6 runs of 0.6 s each on the fake's two workers (points 1-2 at both seeds, 3-4 at the first).
    return run_command(demd.env() + DEMCTL_PATH +
                           " emulator build small --preset test --inputs adhesion_force --experiments repose "
                           "--points 4 --seeds 1,2 --replicate-points repose=2 --set sim_time=0.3 --poll 0.2 "
                           "--format csv",
                       dir.file("e"));
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  ASSERT_TRUE(demd.restart(std::chrono::milliseconds(1500)));
  const CommandRun b = build.get();
  EXPECT_EQ(b.code, 0) << b.err;
  EXPECT_NE(b.err.find("server unreachable"), std::string::npos) << b.err;
  EXPECT_NE(b.err.find("6/6 runs done"), std::string::npos) << b.err;
  EXPECT_NE(b.err.find("the whole design (6 runs) at those rates"), std::string::npos) << b.err;
  EXPECT_NE(b.out.find("repose,repose_angle_deg,4,6,"), std::string::npos) << b.out;
}

TEST_F(DemctlTest, SweepResultsCsvAndAlphaJson) {
  ASSERT_NE(port_, 0);
  const auto sw = demctl("sweep short_feeder --preset test --set sim_time=0.1 --vary rps=0.4,0.6,0.8 "
                         "--vary adhesion_force=0,1e-6 --wait --format csv");
  ASSERT_EQ(sw.code, 0) << sw.err;
  // The csv header is a stable contract: fixed columns, then the axes in --vary order,
  // then the scalars, then error.
  EXPECT_EQ(sw.out.substr(0, sw.out.find('\n')),
            "job_id,state,replicate,rps,adhesion_force,feed_rate_g_s,alpha_g_per_rev,error,stale");
  EXPECT_EQ(std::count(sw.out.begin(), sw.out.end(), '\n'), 7);
  const auto list = demctl("list --format json --kind short_feeder --limit 1");
  ASSERT_EQ(list.code, 0) << list.err;
  const int64_t sid = std::stoll(nlohmann::json::parse(list.out)["jobs"][0]["sweep_id"].get<std::string>());
  // watch --sweep: one progress line per change when piped, ending at all done.
  const auto w = demctl("watch --sweep " + std::to_string(sid));
  EXPECT_EQ(w.code, 0) << w.err;
  EXPECT_NE(w.err.find("6/6 done"), std::string::npos) << w.err;
  EXPECT_EQ(demctl("watch --sweep 9999").code, 4);

  const auto alpha = demctl("alpha --sweep " + std::to_string(sid) + " --format json");
  ASSERT_EQ(alpha.code, 0) << alpha.err;
  const auto a = nlohmann::json::parse(alpha.out);
  ASSERT_EQ(a["fits"].size(), 2u);
  for (const auto& f : a["fits"]) {
    const double adhesion = std::stod(f["group"]["adhesion_force"].get<std::string>());
    EXPECT_NEAR(f["alpha_g_per_rev"].get<double>(), FakeExecutor::expected_alpha(adhesion), 1e-9);
    EXPECT_EQ(f["points"], 3);
    EXPECT_FALSE(f["nonlinear"].get<bool>());
  }
  const auto table = demctl("alpha --sweep " + std::to_string(sid));
  EXPECT_EQ(table.out.rfind("group", 0), 0u);
  const auto res = demctl("results --sweep " + std::to_string(sid) + " --format json");
  ASSERT_EQ(res.code, 0);
  EXPECT_EQ(nlohmann::json::parse(res.out)["entries"].size(), 6u);
}

// A result of other physics (here: its physics version rewritten in the database, as a
// demd upgrade leaves it) is listed as stale, warned about, and re-run by recheck.
TEST_F(DemctlTest, StaleResultsAreShownAndRechecked) {
  ASSERT_NE(port_, 0);
  const auto sub = demctl("submit repose --preset test --set sim_time=0.1 --seed 4242 --wait --format json");
  ASSERT_EQ(sub.code, 0) << sub.err;
  const int64_t id = nlohmann::json::parse(sub.out)["entries"][0]["job_id"].get<int64_t>();
  EXPECT_EQ(demctl("list --stale --format csv").out.find("stale"), std::string::npos);
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(dir_->file("c.db").c_str(), &db), SQLITE_OK);
  sqlite3_busy_timeout(db, 5000);
  const std::string q = "UPDATE jobs SET physics_version = 'old-physics' WHERE id = " + std::to_string(id);
  ASSERT_EQ(sqlite3_exec(db, q.c_str(), nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  sqlite3_close(db);

  const auto listed = demctl("list --stale --format csv");
  ASSERT_EQ(listed.code, 0) << listed.err;
  EXPECT_NE(listed.out.find(std::to_string(id) + ",repose,SUCCEEDED"), std::string::npos) << listed.out;
  EXPECT_NE(listed.out.find("old-physics stale"), std::string::npos) << listed.out;
  const auto shown = demctl("results " + std::to_string(id) + " --format csv");
  EXPECT_NE(shown.err.find("stale"), std::string::npos) << shown.err;

  const auto re = demctl("recheck --sample 1 --format csv");
  ASSERT_EQ(re.code, 0) << re.err;
  EXPECT_EQ(re.out.rfind("old_job,new_job,kind,old_physics,field,old,new,change,relative", 0), 0u) << re.out;
  EXPECT_NE(re.out.find(std::to_string(id) + ","), std::string::npos) << re.out;
  EXPECT_NE(re.out.find(",old-physics,repose_angle_deg,"), std::string::npos) << re.out;
  EXPECT_NE(re.err.find("1 stale result"), std::string::npos) << re.err;
}

// An emulator's design runs through demd; a second build submits nothing (every run is
// found by its tag, seed and values); the file goes out and back in unchanged.
TEST_F(DemctlTest, EmulatorBuildsResumesExportsAndImports) {
  ASSERT_NE(port_, 0);
  const std::string build =
      "emulator build tiny --preset test --inputs adhesion_force,rolling_friction --experiments repose "
      "--points 6 --seeds 1,2 --set sim_time=0.1";
  const auto first = demctl(build + " --format csv");
  ASSERT_EQ(first.code, 0) << first.err;
  EXPECT_NE(first.err.find("sweep"), std::string::npos) << first.err;
  EXPECT_NE(first.err.find("12/12 runs done"), std::string::npos) << first.err;
  EXPECT_EQ(first.out.rfind("experiment,observable,points,runs,sim_sd,loo_rmse", 0), 0u) << first.out;
  EXPECT_NE(first.out.find("repose,repose_angle_deg,6,12,"), std::string::npos) << first.out;

  const auto again = demctl(build + " --format csv");
  ASSERT_EQ(again.code, 0) << again.err;
  EXPECT_EQ(again.err.find("sweep"), std::string::npos) << again.err;  // nothing submitted
  EXPECT_NE(again.err.find("12 of 12 runs succeeded"), std::string::npos) << again.err;

  const std::string file = dir_->file("tiny.json");
  ASSERT_EQ(demctl("emulator export tiny " + file).code, 0);
  std::ifstream in(file);
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["format"], "dem-emulator/1");
  EXPECT_EQ(j["runs"].size(), 12u);
  EXPECT_EQ(j["physics_version"], "fake-physics-1");
  EXPECT_GT(j["runs"][0]["job_id"].get<int64_t>(), 0);
  const auto shown = demctl("emulator show " + file + " --format csv");
  EXPECT_EQ(shown.code, 0) << shown.err;
  EXPECT_NE(shown.out.find("repose,porosity,6,12,"), std::string::npos) << shown.out;
  EXPECT_EQ(demctl("emulator import " + file).code, 0);
  EXPECT_NE(demctl("emulator list --format csv").out.find("tiny,"), std::string::npos);

  // The loop decides on it: no DEM runs, a report with a verdict.
  const std::string csv = dir_->file("emu-data.csv");
  std::ofstream(csv) << "moisture_pct,observable,value,uncertainty\n8,repose_angle_deg,41,1\n8,porosity,0.452,0.01\n"
                        "12,repose_angle_deg,50,1\n12,porosity,0.4535,0.01\n";
  ASSERT_EQ(demctl("import " + csv + " --name emu-data").code, 0);
  const std::string report = dir_->file("emu-loop.json"), text = dir_->file("emu-loop.txt");
  const auto looped = demctl("loop emu-data --emulator tiny --bootstrap 19 --power-datasets 5 --confirm --confirm-runs 4 "
                             "--json " + report + " --text " + text);
  ASSERT_EQ(looped.code, 0) << looped.err;
  EXPECT_NE(looped.out.find("Verdict:"), std::string::npos) << looped.out;
  EXPECT_NE(looped.out.find("rolling_friction"), std::string::npos) << looped.out;
  std::ifstream rin(report);
  const auto rj = nlohmann::json::parse(rin);
  EXPECT_EQ(rj["emulator"], "tiny");
  EXPECT_NE(looped.out.find("Confirmation on the DEM"), std::string::npos) << looped.out;
  EXPECT_EQ(read_all(text), looped.out);  // the text file is the terminal's report, confirmation included
  EXPECT_LE(rj["confirmation"]["runs"].get<int>(), 4);
  EXPECT_EQ(rj["confirmation"]["points"][0]["experiment"], "repose");
  EXPECT_TRUE(rj.contains("verdict"));
  EXPECT_EQ(rj["emulator_sha256"].get<std::string>().size(), 64u);

  // Waves: the DEM at the decision's points, the runs added to the stored emulator (format
  // 2), the decision made again on the grown one.
  const std::string waved = dir_->file("emu-waves.json");
  const auto grown = demctl("loop emu-data --emulator tiny --bootstrap 19 --power-datasets 0 --waves 1 --wave-runs 2 "
                            "--json " + waved);
  ASSERT_EQ(grown.code, 0) << grown.err;
  EXPECT_NE(grown.out.find("Waves (decide on the emulator"), std::string::npos) << grown.out;
  std::ifstream win(waved);
  const auto wj = nlohmann::json::parse(win);
  ASSERT_EQ(wj["waves"]["waves"].size(), 2u) << wj["waves"].dump();
  EXPECT_LE(wj["waves"]["runs"].get<int>(), 2);
  const int added = wj["waves"]["added_runs"].get<int>();
  EXPECT_GT(added, 0) << grown.out << grown.err;
  const std::string grown_file = dir_->file("tiny-grown.json");
  ASSERT_EQ(demctl("emulator export tiny " + grown_file).code, 0);
  std::ifstream gin(grown_file);
  const auto gj = nlohmann::json::parse(gin);
  EXPECT_EQ(gj["format"], "dem-emulator/2");
  EXPECT_EQ(gj["runs"].size(), 12u + static_cast<size_t>(added));
  // A build under the same name keeps the waves' runs.
  const auto rebuilt = demctl(build + " --format csv");
  ASSERT_EQ(rebuilt.code, 0) << rebuilt.err;
  EXPECT_NE(rebuilt.err.find(std::to_string(12 + added) + " of " + std::to_string(12 + added) + " runs succeeded"),
            std::string::npos)
      << rebuilt.err;

  // A measured grain adhesion is read through the emulator preset's own coarse-graining,
  // which demctl resolves as the jobs do: at `test` d_model / d_real = 6 mm / 45.4 um.
  const std::string adh = dir_->file("emu-adhesion.csv");
  std::ofstream(adh) << "moisture_pct,observable,value,uncertainty\n8,repose_angle_deg,41,1\n8,adhesion_force_n,2e-7,4e-8\n"
                        "12,repose_angle_deg,50,1\n12,adhesion_force_n,5e-7,1e-7\n";
  ASSERT_EQ(demctl("import " + adh + " --name emu-adhesion").code, 0);
  const auto with_adhesion = demctl("loop emu-adhesion --emulator tiny --bootstrap 19 --power-datasets 0");
  ASSERT_EQ(with_adhesion.code, 0) << with_adhesion.err;
  EXPECT_NE(with_adhesion.out.find("d_model / d_real = 132.2"), std::string::npos) << with_adhesion.out;
  EXPECT_NE(with_adhesion.out.find("adhesion_scaling_exponent"), std::string::npos) << with_adhesion.out;

  // A dataset made from the emulator instead of the DEM: no job submitted, and its truth
  // file says which reduced model made it.
  const int jobs_before = static_cast<int>(nlohmann::json::parse(demctl("--format json list --limit 1000").out).size());
  const std::string made = dir_->file("from-emu.csv"), made_truth = dir_->file("from-emu.json");
  const auto from_emulator = demctl("synth --emulator tiny --out " + made + " --truth " + made_truth +
                                    " --moisture 8,12 --observables repose_angle_deg,porosity --measure-adhesion 2.5");
  ASSERT_EQ(from_emulator.code, 0) << from_emulator.err;
  std::ifstream tin(made_truth);
  const auto truth = nlohmann::json::parse(tin);
  EXPECT_EQ(truth["simulator"]["emulator"], "tiny");
  EXPECT_NE(truth["simulator"]["simulator"].get<std::string>().find("reduced model"), std::string::npos);
  EXPECT_NEAR(truth["adhesion_link"]["log10_coarse_grain_ratio"].get<double>(), std::log10(0.006 / 4.54e-5), 1e-9);
  EXPECT_EQ(static_cast<int>(nlohmann::json::parse(demctl("--format json list --limit 1000").out).size()), jobs_before);

  // Without --observables, a dataset from an emulator holds what the emulator has (the
  // default list asked for the feeders, which `tiny` has not, and the synth failed).
  const std::string def = dir_->file("def.csv"), def_truth = dir_->file("def.json");
  const auto defaults = demctl("synth --emulator tiny --out " + def + " --truth " + def_truth + " --moisture 8,12");
  ASSERT_EQ(defaults.code, 0) << defaults.err;
  EXPECT_NE(defaults.err.find("(those emulator tiny has"), std::string::npos) << defaults.err;
  EXPECT_NE(read_all(def).find("repose_angle_deg"), std::string::npos);
  EXPECT_EQ(read_all(def).find("alpha_short"), std::string::npos);

  const auto bad_input = demctl("emulator build x --inputs adhesion_force,stickiness");
  EXPECT_EQ(bad_input.code, 2);
  EXPECT_NE(bad_input.err.find("stickiness"), std::string::npos);
  EXPECT_NE(demctl("emulator show no-such-emulator").code, 0);
  // An emulator the server does not hold is NOT_FOUND (4), for the loop and synth alike (was 1).
  EXPECT_EQ(demctl("loop emu-data --emulator no-such-emulator").code, 4);
  // One loop: without --emulator it decides on the shipped `quick`, and says how to import
  // it where the server lacks it; the retired DEM-only loop's flags are refused.
  const auto no_quick = demctl("loop emu-data");
  EXPECT_EQ(no_quick.code, 4);
  EXPECT_NE(no_quick.err.find("demctl emulator import data/emulators/quick.json"), std::string::npos) << no_quick.err;
  EXPECT_EQ(demctl("loop emu-data --emulator tiny --max-simulations 10").code, 2);
  const auto bad_discrepancy = demctl("loop emu-data --emulator tiny --discrepancy porosity=-1");
  EXPECT_EQ(bad_discrepancy.code, 2);
  EXPECT_NE(bad_discrepancy.err.find("--discrepancy"), std::string::npos) << bad_discrepancy.err;
  EXPECT_EQ(demctl("synth --emulator no-such-emulator --out " + dir_->file("x.csv") + " --truth " +
                   dir_->file("x.json")).code, 4);
}

TEST_F(DemctlTest, CancelAQueuedJob) {
  ASSERT_NE(port_, 0);
  const auto sub = demctl("submit repose --preset test --set sim_time=100 --priority -100 --seed 77");
  ASSERT_EQ(sub.code, 0);
  const std::string id = sub.out.substr(0, sub.out.find('\n'));
  const auto c = demctl("cancel " + id);
  EXPECT_EQ(c.code, 0) << c.err;
  EXPECT_TRUE(wait_until([&] { return demctl("show " + id + " --format csv").out.find("CANCELLED") != std::string::npos; },
                         std::chrono::milliseconds(3000)));
  EXPECT_EQ(demctl("watch " + id).code, 6);
}

TEST_F(DemctlTest, ImportRefusesBadFilesWholeAndExportsTheFormat) {
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir_->file(name)) << text;
    return dir_->file(name);
  };
  const std::string good = write("good.csv",
                                 "moisture_pct,observable,value,uncertainty,feeder,rps,source,note\n"
                                 "4,repose_angle_deg,36,1.5,,,lab,\n"
                                 "8,feed_rate_g_s,6.2,0.2,short,0.6,lab,\"two, quoted\"\n");
  const auto ok = demctl("import " + good + " --name cli_good");
  ASSERT_EQ(ok.code, 0) << ok.err;
  EXPECT_NE(ok.out.find("2 measurements imported"), std::string::npos) << ok.out;
  EXPECT_EQ(demctl("import " + good + " --name cli_good").code, 11);

  const std::string bad = write("bad.csv", "moisture_pct,observable,value\n4,porosity,0.5\n8,porosity,-0.1\n");
  const auto refused = demctl("import " + bad + " --name cli_bad");
  EXPECT_EQ(refused.code, 2);
  EXPECT_NE(refused.err.find("row 3, column value"), std::string::npos) << refused.err;
  EXPECT_NE(refused.err.find("nothing imported"), std::string::npos) << refused.err;
  EXPECT_EQ(demctl("dataset cli_bad").code, 4);
  EXPECT_EQ(demctl("import " + good + " --name 'no spaces'").code, 2);

  // The export is the import format: it re-imports to the same rows.
  const auto csv = demctl("dataset cli_good --csv");
  ASSERT_EQ(csv.code, 0) << csv.err;
  EXPECT_NE(csv.out.find("\"two, quoted\""), std::string::npos) << csv.out;
  const auto again = demctl("import " + write("again.csv", csv.out) + " --name cli_again");
  ASSERT_EQ(again.code, 0) << again.err;
  EXPECT_EQ(demctl("dataset cli_again --csv").out, csv.out);
  const auto list = demctl("--format json datasets");
  ASSERT_EQ(list.code, 0);
  const auto j = nlohmann::json::parse(list.out);
  ASSERT_GE(j["datasets"].size(), 2u);
  EXPECT_EQ(j["datasets"][0]["name"], "cli_again");
  EXPECT_EQ(j["datasets"][0]["measurements"], 2);
}

}  // namespace
}  // namespace dem::test

namespace dem::test {
namespace {

// The ETA counts work since the first look: a batch half answered from the database
// at the start does not look twice as fast as it runs.
TEST(BatchProgress, EtaFromTheRateOfWorkSinceTheFirstLook) {
  auto job = [](v1::JobState s, double fraction = 0) {
    v1::Job j;
    j.set_state(s);
    j.mutable_progress()->set_fraction(fraction);
    return j;
  };
  client::BatchProgress p;
  p.update({job(v1::JOB_STATE_SUCCEEDED), job(v1::JOB_STATE_SUCCEEDED), job(v1::JOB_STATE_RUNNING, 0.5),
            job(v1::JOB_STATE_QUEUED)},
           10);
  EXPECT_NE(p.line(0).find("ETA ?"), std::string::npos) << p.line(0);  // no rate yet
  p.update({job(v1::JOB_STATE_SUCCEEDED), job(v1::JOB_STATE_SUCCEEDED), job(v1::JOB_STATE_FAILED),
            job(v1::JOB_STATE_RUNNING, 0.5)},
           20);
  EXPECT_NEAR(p.eta_s(), 5.0, 1e-9);  // 1 unit of work in 10 s, 0.5 left
  EXPECT_EQ(p.line(0), "3/4 done (1 failed), ETA 5s");
  EXPECT_EQ(p.line(8).substr(0, 10), "[#######.]");
}

}  // namespace
}  // namespace dem::test

namespace dem::test {
namespace {

// A replicate's result as GetResults returns it.
v1::JobResultEntry plot_entry(const std::string& rps, const std::string& adhesion, double feed) {
  v1::JobResultEntry e;
  e.set_state(v1::JOB_STATE_SUCCEEDED);
  (*e.mutable_sweep_point())["rps"] = rps;
  (*e.mutable_sweep_point())["adhesion_force"] = adhesion;
  auto* s = e.mutable_result()->add_scalars();
  s->set_name("feed_rate_g_s");
  s->set_value(feed);
  s->set_unit("g/s");
  return e;
}

TEST(Plot, MeansAndStandardErrorsPerSweptValueAndALinePerOtherValue) {
  v1::GetResultsResponse r;
  for (const auto& [rps, f, feed] : std::vector<std::tuple<const char*, const char*, double>>{
           {"0.4", "0", 4.0}, {"0.4", "0", 6.0}, {"0.8", "0", 9.0}, {"0.4", "1e-06", 3.0}, {"0.8", "1e-06", 7.0}})
    *r.add_entries() = plot_entry(rps, f, feed);
  v1::JobResultEntry failed;
  failed.set_state(v1::JOB_STATE_FAILED);
  (*failed.mutable_sweep_point())["rps"] = "0.8";
  *r.add_entries() = failed;
  v1::Dataset lab;
  lab.set_name("lab");
  auto* m = lab.add_measurements();
  m->set_observable("feed_rate_g_s");
  m->set_rps(0.6);
  m->set_value(5.5);
  m->set_uncertainty(0.3);

  auto plot = client::sweep_plot(r, 4, "rps", "feed_rate_g_s", &lab);
  ASSERT_TRUE(plot.ok()) << plot.error().to_string();
  ASSERT_EQ(plot->series.size(), 3u);
  const auto& zero = plot->series[0];
  EXPECT_EQ(zero.name, "adhesion_force=0");
  ASSERT_EQ(zero.x.size(), 2u);
  EXPECT_DOUBLE_EQ(zero.y[0], 5.0);
  EXPECT_DOUBLE_EQ(zero.err[0], 1.0);  // sd sqrt(2) over sqrt(2) replicates
  EXPECT_EQ(zero.n[0], 2);
  EXPECT_DOUBLE_EQ(zero.err[1], 0.0);  // one replicate: no bar
  EXPECT_EQ(plot->series[1].name, "adhesion_force=1e-06");
  EXPECT_TRUE(plot->series[2].measured);
  EXPECT_DOUBLE_EQ(plot->series[2].x[0], 0.6);
  EXPECT_EQ(plot->y_label, "feed_rate_g_s (g/s)");
  bool failed_said = false;
  for (const auto& n : plot->notes) failed_said |= n.find("1 failed job") != std::string::npos;
  EXPECT_TRUE(failed_said);

  const std::string svg = client::render_svg(*plot);
  auto count = [&](const std::string& what) {
    size_t n = 0;
    for (size_t at = svg.find(what); at != std::string::npos; at = svg.find(what, at + 1)) ++n;
    return n;
  };
  EXPECT_EQ(count("class=\"point\""), 5u);
  EXPECT_EQ(count("class=\"errorbar\""), 2u);  // the two-replicate mean and the measured point
  EXPECT_EQ(count("<polyline"), 2u);

  EXPECT_EQ(client::sweep_plot(r, 4, "pitch", "feed_rate_g_s").error().field, "x");
  EXPECT_EQ(client::sweep_plot(r, 4, "rps", "hold_up_g").error().field, "y");
}

}  // namespace
}  // namespace dem::test

namespace dem::test {
namespace {

// Tables for people: the seed's outputs first, units in the header, 4 significant digits,
// the standard error in its value's cell; csv keeps every field at full precision.
TEST(ReadableResults, SeedOutputsWithUnitsAndFourDigits) {
  v1::GetResultsResponse r;
  auto* e = r.add_entries();
  e->set_job_id(7);
  e->set_state(v1::JOB_STATE_SUCCEEDED);
  (*e->mutable_sweep_point())["rps"] = "0.43818181818181823";
  for (const auto& [name, value, unit] : std::vector<std::tuple<const char*, double, const char*>>{
           {"feed_rate_g_s", 5.977691662835155, "g/s"}, {"feed_rate_stderr_g_s", 0.012180898571916414, "g/s"},
           {"alpha_g_per_rev", 13.642034915183961, "g/rev"}, {"alpha_stderr_g_per_rev", 0.0278, "g/rev"},
           {"torque_n_m", 0.0627, "N m"}}) {
    auto* s = e->mutable_result()->add_scalars();
    s->set_name(name);
    s->set_value(value);
    s->set_unit(unit);
  }
  const auto t = client::readable_results_table(r, {"rps"}, {}, false);
  const std::vector<std::string> header = {"job", "state", "rep", "rps", "alpha_g_per_rev [g/rev] ± s.e.",
                                           "feed_rate_g_s [g/s] ± s.e.", "error"};
  EXPECT_EQ(t.header, header);
  ASSERT_EQ(t.rows.size(), 1u);
  EXPECT_EQ(t.rows[0][3], "0.4382");
  EXPECT_EQ(t.rows[0][4], "13.64 ± 0.0278");
  EXPECT_EQ(t.rows[0][5], "5.978 ± 0.01218");
  const auto every = client::readable_results_table(r, {"rps"}, {}, true);
  EXPECT_NE(std::find(every.header.begin(), every.header.end(), "torque_n_m [N m]"), every.header.end());
  const auto picked = client::readable_results_table(r, {"rps"}, {"torque_n_m"}, false);
  EXPECT_EQ(picked.header[4], "torque_n_m [N m]");
  EXPECT_EQ(picked.rows[0][4], "0.0627");
  // csv: full precision, every field.
  const auto csv = client::results_table(r, {"rps"});
  EXPECT_NE(std::find(csv.rows[0].begin(), csv.rows[0].end(), "13.642034915183961"), csv.rows[0].end());
}

}  // namespace
}  // namespace dem::test
