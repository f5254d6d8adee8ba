// Each job end to end at the `test` preset: results present, finite and inside physical
// bounds; the same spec and seed give the same numbers; a cancelled run leaves a
// checkpoint from which it resumes to the very same result.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>

#include "dem/jobs/run_job.hpp"
#include "dem/jobs/params_text.hpp"
#include "job_kinds.hpp"

using namespace dem;

namespace {

std::map<std::string, double> scalars(const v1::JobResult& r) {
  std::map<std::string, double> m;
  for (const auto& s : r.scalars()) m[s.name()] = s.value();
  return m;
}

v1::JobSpec test_spec(v1::JobKind kind, std::uint64_t seed = 1) {
  v1::JobSpec s;
  s.set_kind(kind);
  s.set_preset("test");
  s.set_seed(seed);
  return s;
}

Result<v1::JobResult> run(const v1::JobSpec& s, int threads = 1) {
  jobs::RunControl c;
  c.threads = threads;
  return jobs::run_job(s, c);
}

void expect_provenance(const v1::JobResult& r, const v1::JobSpec& spec) {
  const auto& p = r.provenance();
  auto resolved = jobs::resolve_spec(spec);
  ASSERT_TRUE(resolved.ok());
  EXPECT_EQ(p.spec_hash(), jobs::spec_hash(*resolved));
  EXPECT_EQ(p.spec_json(), jobs::canonical_spec_json(*resolved));
  EXPECT_EQ(p.code_version(), jobs::code_version());
  EXPECT_EQ(p.seed(), spec.seed());
  EXPECT_EQ(p.preset(), "test");
  EXPECT_GT(p.wall_seconds(), 0);
  EXPECT_GT(p.particle_steps(), 0);
  EXPECT_GT(p.particle_steps_per_s(), 0);
  EXPECT_GT(p.dt(), 0);
  EXPECT_GT(p.steps(), 0);
  EXPECT_NEAR(p.coarse_grain_ratio(), 0.006 / 45.4e-6, 1e-9);
  EXPECT_FALSE(p.notes().empty());
}

// The feeder at the test preset, kept for the checks below (it takes seconds).
const v1::JobResult& short_feeder_result() {
  static const v1::JobResult r = [] {
    auto res = run(test_spec(v1::SHORT_FEEDER));
    EXPECT_TRUE(res.ok()) << res.error().to_string();
    return res.ok() ? *res : v1::JobResult{};
  }();
  return r;
}

// A run that writes its checkpoint only when `cancel` is raised (the server's SIGTERM),
// reporting progress at every step.
jobs::RunControl cancellable(const std::string& checkpoint, std::atomic<bool>& cancel) {
  jobs::RunControl c;
  c.threads = 1;
  c.cancel = &cancel;
  c.checkpoint_path = checkpoint;
  c.checkpoint_interval_s = 1e9;
  c.progress_interval_s = 0;
  return c;
}

// The scalars a run reported are those its kind's descriptor declares (job_kinds.hpp).
void expect_declared_results(const v1::JobResult& r) {
  const jobs::detail::JobKindInfo* kind = jobs::detail::find_job_kind(r.kind());
  ASSERT_NE(kind, nullptr);
  std::set<std::string> reported, declared(kind->results.begin(), kind->results.end());
  for (const auto& sc : r.scalars()) reported.insert(sc.name());
  EXPECT_EQ(reported, declared) << kind->name;
  EXPECT_EQ(declared.size(), kind->results.size()) << kind->name << " declares a result twice";
}

}  // namespace

// Every job kind of spec.proto has one descriptor, under its proto name, with values for
// every preset and the phases its progress reports.
TEST(JobKinds, EveryProtoKindHasOneDescriptorWithValuesForEveryPreset) {
  const auto* kinds = v1::JobKind_descriptor();
  std::size_t named = 0;
  for (int i = 0; i < kinds->value_count(); ++i) {
    const auto kind = v1::JobKind(kinds->value(i)->number());
    if (kind == v1::JOB_KIND_UNSPECIFIED) continue;
    ++named;
    const jobs::detail::JobKindInfo* info = jobs::detail::find_job_kind(kind);
    ASSERT_NE(info, nullptr) << kinds->value(i)->name();
    EXPECT_EQ(info->name, jobs::kind_name(kind));
    EXPECT_EQ(jobs::parse_kind(info->name).value(), kind);
    std::set<std::string> presets;
    for (const auto& pd : info->preset_defaults) presets.insert(pd.preset);
    EXPECT_EQ(presets, (std::set<std::string>{"paper", "quick", "test"})) << info->name;
    EXPECT_FALSE(info->phases.empty());
    EXPECT_FALSE(info->results.empty());
    for (const char* preset : {"paper", "quick", "test"}) {
      v1::JobSpec spec;
      spec.set_kind(kind);
      spec.set_preset(preset);
      auto resolved = jobs::resolve_spec(spec);
      ASSERT_TRUE(resolved.ok()) << info->name << " " << preset << ": " << resolved.error().to_string();
      auto cost = jobs::estimate_cost(*resolved);
      ASSERT_TRUE(cost.ok());
      EXPECT_GT(cost->particles, 0);
      // The longest run covers at least the planned simulated time.
      EXPECT_GE(jobs::longest_sim_time(*resolved), resolved->params().sim_time()) << info->name << " " << preset;
    }
  }
  EXPECT_EQ(jobs::detail::job_kinds().size(), named);
}

TEST(ReposeJob, TestPresetGivesAFiniteAngleAndPackingInsidePhysicalBounds) {
  const v1::JobSpec spec = test_spec(v1::REPOSE);
  auto r = run(spec);
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  auto m = scalars(*r);
  for (const char* key : {"repose_angle_deg", "repose_angle_spread_deg", "porosity", "bulk_density_kg_m3"}) {
    ASSERT_TRUE(m.count(key)) << key;
    EXPECT_TRUE(std::isfinite(m[key])) << key;
  }
  EXPECT_GT(m["repose_angle_deg"], 0);
  EXPECT_LT(m["repose_angle_deg"], 90);
  EXPECT_GE(m["repose_angle_spread_deg"], 0);
  // A random packing of spheres: solid fraction between very loose (0.3) and random
  // close packing (0.64), with a margin for the small probe of the test preset.
  EXPECT_GT(m["porosity"], 0.25);
  EXPECT_LT(m["porosity"], 0.75);
  EXPECT_NEAR(m["bulk_density_kg_m3"], 1521 * (1 - m["porosity"]), 1e-6);
  EXPECT_GT(m["heap_particles"], 20);
  expect_provenance(*r, spec);
  expect_declared_results(*r);
  ASSERT_GE(r->series_size(), 1);

  // Same spec and seed: the same numbers. (One thread: a small system on an oversubscribed
  // machine spends its time in OpenMP barriers; the core's tests cover thread counts.)
  auto again = run(spec, 1);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(scalars(*again), m);

  // The fixed funnel (pour_drop_diameters = 0) pours a heap too.
  v1::JobSpec funnel = spec;
  funnel.mutable_params()->set_pour_drop_diameters(0);
  auto f = run(funnel);
  ASSERT_TRUE(f.ok()) << f.error().to_string();
  auto mf = scalars(*f);
  EXPECT_GT(mf["heap_particles"], 20);
  EXPECT_TRUE(std::isfinite(mf["repose_angle_deg"]));
  EXPECT_GT(mf["funnel_removed_particles"], 0) << "the funnel held powder when the pour stopped";
  // A pour cut short (a tenth of its time) has not overflowed the table: no measurement.
  v1::JobSpec short_pour = spec;
  short_pour.mutable_params()->set_sim_time(0.1);
  auto cut = run(short_pour);
  ASSERT_TRUE(cut.ok()) << cut.error().to_string();
  EXPECT_EQ(cut->not_a_measurement().rfind("NOT A MEASUREMENT", 0), 0u) << cut->not_a_measurement();
  EXPECT_NE(mf["repose_angle_deg"], m["repose_angle_deg"]);
}

// The repose job cancelled while it pours resumes to the uninterrupted run's numbers (its
// pour state and the pour's random stream are in the checkpoint); a checkpoint whose job
// state lacks a field is refused, naming the checkpoint, not half restored.
TEST(ReposeJob, CancelWhilePouringResumesBitForBitAndADamagedStateIsRefused) {
  const v1::JobSpec spec = test_spec(v1::REPOSE);
  auto whole = run(spec);
  ASSERT_TRUE(whole.ok()) << whole.error().to_string();
  const std::string ckpt = testing::TempDir() + "repose_resume.ckpt";
  std::filesystem::remove(ckpt);
  std::atomic<bool> cancel{false};
  jobs::RunControl c = cancellable(ckpt, cancel);
  c.on_progress = [&](const jobs::Progress& p) {
    if (p.phase == "pouring" && p.sim_time > 0.2 && !cancel) cancel = true;
  };
  auto first = jobs::run_job(spec, c);
  ASSERT_FALSE(first.ok());
  EXPECT_EQ(first.error().code, Error::Code::kCancelled);
  ASSERT_TRUE(std::filesystem::exists(ckpt));

  // The job state is JSON after an 8-byte magic and its length: take one field out.
  std::string bytes;
  {
    std::ifstream in(ckpt, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const std::string key = "\"poured_mass\":";
  const std::size_t at = bytes.find(key);
  ASSERT_NE(at, std::string::npos);
  std::string damaged = bytes;
  damaged.replace(at, key.size(), "\"poured_masX\":");
  {
    std::ofstream out(ckpt, std::ios::binary | std::ios::trunc);
    out << damaged;
  }
  cancel = false;
  c.on_progress = {};
  auto refused = jobs::run_job(spec, c);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().field, "checkpoint_path");
  EXPECT_NE(refused.error().message.find("poured_mass"), std::string::npos) << refused.error().message;

  {
    std::ofstream out(ckpt, std::ios::binary | std::ios::trunc);
    out << bytes;
  }
  auto resumed = jobs::run_job(spec, c);
  ASSERT_TRUE(resumed.ok()) << resumed.error().to_string();
  EXPECT_TRUE(resumed->provenance().resumed());
  EXPECT_EQ(scalars(*resumed), scalars(*whole));
  std::filesystem::remove(ckpt);
}

TEST(ShortFeederJob, TestPresetDischargesWithAlphaBelowTheGeometricBound) {
  const v1::JobResult& r = short_feeder_result();
  auto m = scalars(r);
  for (const char* key : {"feed_rate_g_s", "feed_rate_stderr_g_s", "alpha_g_per_rev", "holdup_g", "torque_n_m",
                          "froude", "porosity", "bulk_density_kg_m3", "power_w", "steady_start_s"}) {
    ASSERT_TRUE(m.count(key)) << key;
    EXPECT_TRUE(std::isfinite(m[key])) << key << " = " << m[key];
  }
  EXPECT_GT(m["alpha_g_per_rev"], 0);
  // Hard bound: a random close packed plug (0.64) filling the whole annulus over one pitch
  // per revolution, rho (pi/4)(D^2 - d_s^2) p.
  const double bound = 0.64 * 1521 * kPi / 4 * (0.045 * 0.045 - 0.018 * 0.018) * 0.03 * 1e3;
  EXPECT_LT(m["alpha_g_per_rev"], bound);
  EXPECT_LT(m["alpha_g_per_rev"], m["alpha_geometric_bound_g_per_rev"] * 1.0001);
  EXPECT_NEAR(m["alpha_g_per_rev"], m["feed_rate_g_s"] / 0.8, 1e-9);
  // Froude number omega^2 r / g at 0.8 rps x 33, r = 17.5 mm.
  const double omega = 2 * kPi * 0.8 * 33;
  EXPECT_NEAR(m["froude"], omega * omega * 0.0175 / 9.81, 1e-9);
  EXPECT_GT(m["holdup_g"], 0);
  EXPECT_GT(m["torque_n_m"], 0) << "the screw has to be driven";
  EXPECT_GT(m["porosity"], 0.25);
  EXPECT_LT(m["porosity"], 0.8);
  bool has_mass_series = false;
  for (const auto& s : r.series())
    if (s.name() == "discharged_mass") {
      has_mass_series = s.values_size() > 9;
      ASSERT_EQ(s.columns_size(), 3);
      EXPECT_GT(s.values(s.values_size() - 1), 0) << "mass discharged by the end";
    }
  EXPECT_TRUE(has_mass_series);
  expect_provenance(r, test_spec(v1::SHORT_FEEDER));
}

// Cancel half way (the flag as the server sets it on SIGTERM), resume from the checkpoint,
// and get the very numbers of the uninterrupted run: the job's own state is in the
// checkpoint with the System's.
TEST(ShortFeederJob, CancelWritesACheckpointAndTheResumedRunMatchesBitForBit) {
  const v1::JobResult& whole = short_feeder_result();
  const std::string ckpt = testing::TempDir() + "short_feeder_resume.ckpt";
  std::filesystem::remove(ckpt);
  std::atomic<bool> cancel{false};
  jobs::RunControl c = cancellable(ckpt, cancel);
  double cancelled_at = 0;
  c.on_progress = [&](const jobs::Progress& p) {
    if (p.phase == "turning" && p.fraction > 0.5 && !cancel) {
      cancelled_at = p.sim_time;
      cancel = true;
    }
  };
  auto first = jobs::run_job(test_spec(v1::SHORT_FEEDER), c);
  ASSERT_FALSE(first.ok());
  EXPECT_EQ(first.error().code, Error::Code::kCancelled);
  ASSERT_TRUE(std::filesystem::exists(ckpt)) << "checkpoint written on cancel";
  EXPECT_GT(cancelled_at, 0);

  cancel = false;
  c.on_progress = {};
  auto resumed = jobs::run_job(test_spec(v1::SHORT_FEEDER), c);
  ASSERT_TRUE(resumed.ok()) << resumed.error().to_string();
  EXPECT_TRUE(resumed->provenance().resumed());
  EXPECT_EQ(scalars(*resumed), scalars(whole));
  EXPECT_FALSE(std::filesystem::exists(ckpt)) << "a finished job removes its checkpoint";

  // A checkpoint of another spec is refused, naming the checkpoint.
  cancel = true;
  auto again = jobs::run_job(test_spec(v1::SHORT_FEEDER), c);
  ASSERT_FALSE(again.ok());
  cancel = false;
  v1::JobSpec other = test_spec(v1::SHORT_FEEDER);
  other.mutable_params()->set_rps(0.5);
  auto wrong = jobs::run_job(other, c);
  ASSERT_FALSE(wrong.ok());
  EXPECT_EQ(wrong.error().field, "checkpoint_path");
  std::filesystem::remove(ckpt);
}

// Snapshots of a job cancelled half way and resumed from its checkpoint: the series is
// the uninterrupted run's, file for file and byte for byte (docs/jobs.md, "Snapshots").
TEST(ShortFeederJob, SnapshotsOfAResumedRunAreTheUninterruptedRunsSeries) {
  namespace fs = std::filesystem;
  v1::JobSpec spec = test_spec(v1::SHORT_FEEDER);
  spec.mutable_params()->set_sim_time(0.1);
  spec.mutable_snapshots()->set_every_s(0.02);
  const fs::path root = fs::path(testing::TempDir()) / "snapshots_resume";
  fs::remove_all(root);
  jobs::RunControl whole;
  whole.threads = 1;
  whole.vtk_dir = (root / "whole").string();
  ASSERT_TRUE(jobs::run_job(spec, whole).ok());

  std::atomic<bool> cancel{false};
  jobs::RunControl c;
  c.threads = 1;
  c.cancel = &cancel;
  c.checkpoint_path = (root / "job.ckpt").string();
  c.checkpoint_interval_s = 1e9;
  c.progress_interval_s = 0;
  c.vtk_dir = (root / "resumed").string();
  c.on_progress = [&](const jobs::Progress& p) {
    if (p.phase == "turning" && p.fraction > 0.6) cancel = true;
  };
  ASSERT_EQ(jobs::run_job(spec, c).error().code, Error::Code::kCancelled);
  cancel = false;
  c.on_progress = {};
  ASSERT_TRUE(jobs::run_job(spec, c).ok());

  auto files = [](const fs::path& dir) {
    std::map<std::string, std::string> out;
    for (const auto& e : fs::directory_iterator(dir)) {
      std::ifstream in(e.path(), std::ios::binary);
      out[e.path().filename().string()] = std::string(std::istreambuf_iterator<char>(in), {});
    }
    return out;
  };
  const auto a = files(root / "whole"), b = files(root / "resumed");
  ASSERT_GE(a.size(), 10u) << "particles and screw at 5 times, the fixed walls, the series";
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [name, bytes] : a) {
    ASSERT_TRUE(b.count(name)) << name << " missing after the resume";
    EXPECT_TRUE(b.at(name) == bytes) << name << " differs after the resume";
  }
  fs::remove_all(root);
}

TEST(LongFeederJob, TestPresetRunsEndToEnd) {
  const v1::JobSpec spec = test_spec(v1::LONG_FEEDER);
  auto r = run(spec);
  ASSERT_TRUE(r.ok()) << r.error().to_string();
  auto m = scalars(*r);
  for (const char* key : {"feed_rate_g_s", "alpha_g_per_rev", "holdup_g", "torque_n_m", "froude", "porosity"}) {
    ASSERT_TRUE(m.count(key)) << key;
    EXPECT_TRUE(std::isfinite(m[key])) << key;
  }
  EXPECT_GT(m["alpha_g_per_rev"], 0);
  EXPECT_GT(m["holdup_g"], scalars(short_feeder_result())["holdup_g"]) << "a longer trough holds more";
  expect_provenance(*r, spec);
  expect_declared_results(*r);
  expect_declared_results(short_feeder_result());
}

// At the test preset the barrel's pre-fill is above its steady fill and still emptying
// when the planned windows end (drift -22 %): the run adds feed windows one at a time
// while its hold-up drifts (docs/jobs.md, "Presets"), measures its last windows, and a run
// cancelled in an added window resumes to the same numbers. Without the extra windows the
// same run is flagged NOT AT STEADY STATE.
TEST(ShortFeederJob, ADriftingHoldUpRunsOnWindowByWindowAndResumesBitForBit) {
  v1::JobSpec spec = test_spec(v1::SHORT_FEEDER);
  spec.mutable_params()->set_max_extra_windows(0);
  auto planned = run(spec);
  ASSERT_TRUE(planned.ok()) << planned.error().to_string();
  auto m0 = scalars(*planned);
  EXPECT_EQ(m0["extra_windows"], 0);
  ASSERT_GT(std::abs(m0["holdup_drift_fraction"]), 0.05) << "the barrel must still be drifting, or this test shows nothing";
  bool flagged = false;
  for (const auto& n : planned->provenance().notes()) flagged |= n.find("NOT AT STEADY STATE") != std::string::npos;
  EXPECT_TRUE(flagged);
  // The result itself says its numbers are no measurement, not only a note.
  EXPECT_EQ(planned->not_a_measurement().rfind("NOT AT STEADY STATE", 0), 0u) << planned->not_a_measurement();

  constexpr int kMaxExtra = 4;
  spec.mutable_params()->set_max_extra_windows(kMaxExtra);
  auto resolved = jobs::resolve_spec(spec);
  ASSERT_TRUE(resolved.ok());
  const double window = resolved->params().feed_window() / resolved->params().rpm_scale();
  const double planned_end = resolved->params().fill_time() + resolved->params().sim_time();
  auto longer = run(spec);
  ASSERT_TRUE(longer.ok()) << longer.error().to_string();
  auto m = scalars(*longer);
  ASSERT_GE(m["extra_windows"], 1);
  ASSERT_LE(m["extra_windows"], kMaxExtra);
  EXPECT_NEAR(longer->provenance().sim_time(), planned_end + m["extra_windows"] * window, 2 * longer->provenance().dt());
  EXPECT_LT(std::abs(m["holdup_drift_fraction"]), std::abs(m0["holdup_drift_fraction"]));
  if (m["extra_windows"] < kMaxExtra) {
    EXPECT_LE(std::abs(m["holdup_drift_fraction"]), 0.05);
    EXPECT_EQ(longer->not_a_measurement(), "") << "steady at last: a measurement";
  }
  // The windows measured are the last ones, after the planned start-up and the added windows.
  const double start_up = resolved->params().transient_revolutions() / (0.8 * 33);
  EXPECT_GE(m["steady_start_s"], start_up + m["extra_windows"] * window - 2 * longer->provenance().dt());

  // The cost bound counts every window the run may add.
  auto cost0 = jobs::estimate_cost(*resolved);
  v1::JobSpec none = *resolved;
  none.mutable_params()->set_max_extra_windows(0);
  auto cost_none = jobs::estimate_cost(none);
  ASSERT_TRUE(cost0.ok() && cost_none.ok());
  EXPECT_NEAR(cost0->steps - cost_none->steps, kMaxExtra * window / longer->provenance().dt(), 2);

  // Cancelled in an added window, resumed: the same numbers.
  const std::string ckpt = testing::TempDir() + "short_feeder_run_on.ckpt";
  std::filesystem::remove(ckpt);
  std::atomic<bool> cancel{false};
  jobs::RunControl c = cancellable(ckpt, cancel);
  c.on_progress = [&](const jobs::Progress& p) {
    if (p.sim_time > planned_end + 0.5 * window) cancel = true;
  };
  ASSERT_EQ(jobs::run_job(spec, c).error().code, Error::Code::kCancelled);
  cancel = false;
  c.on_progress = {};
  auto resumed = jobs::run_job(spec, c);
  ASSERT_TRUE(resumed.ok()) << resumed.error().to_string();
  EXPECT_TRUE(resumed->provenance().resumed());
  EXPECT_EQ(scalars(*resumed), m);
  std::filesystem::remove(ckpt);
}
