#include "emulator_commands.hpp"
#include "session.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <thread>

#include "dem/loop/emulator.hpp"
#include "dem/server/params_text.hpp"
#include "job_pages.hpp"
#include "server_simulator.hpp"

namespace dem::client {
namespace {

constexpr int kMaxSweepPoints = 500;

// A finished run whose numbers are no measurement (docs/loop.md) says why in
// JobResult.not_a_measurement. Results stored before that field existed (the same physics
// version, so still valid) say it only in their notes, which begin with one of these.
constexpr const char* kMissingDataNotes[] = {"NOT AT STEADY STATE", "NOT A MEASUREMENT", "no steady state detected",
                                             "nothing was discharged", "the heap did not reach the settling threshold"};

std::string tag_of(const std::string& name, loop::Experiment e) {
  return "emulator " + name + "/" + std::string(loop::experiment_name(e));
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

// The design run a job is, by its resolved seed and input values (exact doubles).
struct RunKey {
  int point;
  std::uint64_t seed;
  bool operator<(const RunKey& o) const { return point != o.point ? point < o.point : seed < o.seed; }
};

bool job_matches(const v1::Job& job, const loop::EmulatorRun& run, const std::string& preset) {
  const auto& spec = job.resolved_spec();
  if (spec.seed() != run.seed || spec.preset() != preset) return false;
  for (const auto& [param, value] : run.params) {
    const std::string text = server::param_text(spec.params(), param);
    if (text.empty() || std::strtod(text.c_str(), nullptr) != value) return false;
  }
  return true;
}

// `gone_away`, if given, is set when the server could not be reached or went down mid-call.
Result<std::vector<v1::Job>> jobs_with_tag(Connection& c, const std::string& tag, bool* gone_away = nullptr) {
  std::vector<v1::Job> out;
  v1::ListJobsRequest req;
  req.set_tag(tag);
  const auto st = list_all_jobs(c.stub, [&c] { return c.context(true); }, req, out);
  if (gone_away) *gone_away = server_gone_away(st);
  if (!st.ok()) return Error{Error::Code::kIo, "server", st.error_message()};
  return out;
}


bool active(v1::JobState s) { return s == v1::JOB_STATE_QUEUED || s == v1::JOB_STATE_RUNNING; }

// For each design run, the job that answers it: a SUCCEEDED one first, then one still
// queued or running, then a FAILED one (a deterministic failure is missing data).
std::map<RunKey, v1::Job> match_jobs(const std::vector<v1::Job>& jobs, const std::vector<loop::EmulatorRun>& runs,
                                     const std::string& preset) {
  auto rank = [](v1::JobState s) {
    return s == v1::JOB_STATE_SUCCEEDED ? 0 : active(s) ? 1 : s == v1::JOB_STATE_FAILED ? 2 : 3;
  };
  std::map<RunKey, v1::Job> out;
  for (const auto& run : runs) {
    const RunKey key{run.point, run.seed};
    for (const auto& job : jobs) {
      // A stale run (other physics) is no run of this emulator: it is run again.
      if (job.state() == v1::JOB_STATE_CANCELLED || job.stale() || !job_matches(job, run, preset)) continue;
      auto it = out.find(key);
      if (it == out.end() || rank(job.state()) < rank(it->second.state()) ||
          (rank(job.state()) == rank(it->second.state()) && job.id() < it->second.id()))
        out[key] = job;
    }
  }
  return out;
}

Status submit_missing(Connection& c, const loop::EmulatorData& d, loop::Experiment e,
                      const std::vector<loop::EmulatorRun>& missing, const EmulatorBuildOptions& o) {
  // One explicit sweep per seed (a sweep's replicates take consecutive seeds from its base).
  std::map<std::uint64_t, std::vector<const loop::EmulatorRun*>> by_seed;
  for (const auto& r : missing) by_seed[r.seed].push_back(&r);
  for (const auto& [seed, runs] : by_seed) {
    for (size_t first = 0; first < runs.size(); first += kMaxSweepPoints) {
      v1::SubmitSweepRequest req;
      auto* base = req.mutable_base();
      base->set_kind(kind_of(e));
      base->set_preset(d.preset);
      base->set_seed(seed);
      base->set_tag(tag_of(d.name, e));
      for (size_t i = first; i < std::min(runs.size(), first + kMaxSweepPoints); ++i) {
        const loop::SimPoint p = d.sim_point(e, runs[i]->params);
        auto* values = req.add_points()->mutable_values();
        for (const auto& [k, v] : p.params) (*values)[k] = number(v);
        for (const auto& [k, v] : p.options) (*values)[k] = v;
      }
      req.set_replicates(1);
      req.set_priority(o.priority);
      req.set_owner(o.owner);
      v1::SubmitSweepResponse resp;
      auto ctx = c.context(true);
      const auto st = c.stub.SubmitSweep(ctx.get(), req, &resp);
      if (!st.ok()) return Error{Error::Code::kIo, "server", "submitting the design: " + st.error_message()};
      std::cerr << "demctl: emulator " << d.name << ": " << loop::experiment_name(e) << " seed " << seed << ": sweep "
                << resp.sweep().id() << ", " << resp.job_ids_size() << " runs (" << resp.cached_count()
                << " answered from the database)\n";
    }
  }
  return Status::Ok();
}

// Fills a design run from its job (results fetched for a SUCCEEDED one).
Status fill_run(Connection& c, loop::EmulatorRun& run, const v1::Job& job) {
  run.job_id = job.id();
  run.spec_hash = job.spec_hash();
  if (active(job.state())) {
    run.state = "pending";
    return Status::Ok();
  }
  if (job.state() != v1::JOB_STATE_SUCCEEDED) {
    run.state = "failed";
    run.error = job.error().message().empty() ? server::state_name(job.state()) : job.error().message();
    return Status::Ok();
  }
  v1::GetResultsRequest rr;
  rr.set_job_id(job.id());
  v1::GetResultsResponse resp;
  auto ctx = c.context(true);
  const auto st = c.stub.GetResults(ctx.get(), rr, &resp);
  if (!st.ok() || resp.entries_size() != 1)
    return Error{Error::Code::kIo, "server", "results of job " + std::to_string(job.id()) + ": " + st.error_message()};
  const auto& result = resp.entries(0).result();
  run.physics_version = result.provenance().physics_version();
  run.code_version = result.provenance().code_version();
  run.wall_s = result.provenance().wall_seconds();
  if (!result.not_a_measurement().empty()) {
    run.state = "failed";
    run.error = result.not_a_measurement();
    return Status::Ok();
  }
  for (const auto& note : result.provenance().notes())
    for (const char* flag : kMissingDataNotes)
      if (note.find(flag) != std::string::npos) {
        run.state = "failed";
        run.error = note;
        return Status::Ok();
      }
  run.observables = loop_observables(run.experiment, result);
  run.state = "succeeded";
  return Status::Ok();
}

std::string fixed4(double v) {
  if (!std::isfinite(v)) return "-";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

void print_summary(const loop::EmulatorData& d, const loop::Emulator* em, Format f) {
  std::map<std::string, std::map<std::string, int>> states;
  double wall = 0;
  for (const auto& r : d.runs) {
    ++states[std::string(loop::experiment_name(r.experiment))][r.state];
    wall += r.wall_s;
  }
  std::cerr << "emulator " << d.name << " (preset " << d.preset << ", physics "
            << (d.physics_version.empty() ? "(none yet)" : d.physics_version) << "): " << d.points
            << " Halton points"
            << (d.base_line > 0 ? " + " + std::to_string(d.base_line) + " on the base model's line" : std::string())
            << " x " << d.seeds.size() << " seeds";
  for (const auto& [e, n] : d.replicated_points)
    std::cerr << " (" << loop::experiment_name(e) << ": the later seeds at points 1.." << n << " and the base line only)";
  std::cerr << "; runs took " << fixed4(wall / 3600) << " core-h\n";
  for (const auto& in : d.inputs)
    std::cerr << "  input " << in.param << " " << (in.log_scale ? "log10 " : "") << "[" << in.lo << ", " << in.hi
              << "] " << in.unit << (in.feeders_only ? " (feeders)" : "") << "\n";
  // What the whole design costs at the rate of the runs done so far (an estimate, and said so).
  std::map<std::string, std::pair<double, int>> ran;  // experiment: summed wall, runs with one
  for (const auto& r : d.runs)
    if (r.state != "pending" && r.wall_s > 0) {
      auto& [sum, count] = ran[std::string(loop::experiment_name(r.experiment))];
      sum += r.wall_s, ++count;
    }
  double projected_s = 0;
  bool every_experiment_ran = true;
  for (const auto& [e, m] : states) {
    std::cerr << "  " << e << ":";
    int runs = 0;
    for (const auto& [s, n] : m) std::cerr << " " << s << " " << n, runs += n;
    const auto it = ran.find(e);
    if (it == ran.end()) {
      every_experiment_ran = false;
    } else {
      const double mean_s = it->second.first / it->second.second;
      projected_s += mean_s * runs;
      std::cerr << "; " << fixed4(mean_s / 60) << " core-min a run (mean of " << it->second.second << ")";
    }
    std::cerr << "\n";
  }
  if (every_experiment_ran && !d.runs.empty())
    std::cerr << "  the whole design (" << d.runs.size() << " runs) at those rates: " << fixed4(projected_s / 3600)
              << " core-h, " << fixed4(projected_s / 3600 / 2) << " h of 2 cores (an estimate from the runs done)\n";
  if (em == nullptr) return;
  for (const auto& why : em->not_fitted()) std::cerr << "  not emulated: " << why << "\n";
  Table t;
  t.header = {"experiment", "observable", "points", "runs", "sim_sd", "loo_rmse", "loo_rmse/sim_sd", "floor",
              "loo_z_rms", "coverage95", "bias"};
  for (const auto& o : em->observables()) {
    const bool human = f == Format::kTable;
    auto show = [&](double v) { return human ? fixed4(v) : number(v); };
    t.rows.push_back({std::string(loop::experiment_name(o.experiment)), o.observable, std::to_string(o.points),
                      std::to_string(o.runs), show(o.sim_sd_median), show(o.loo_rmse), show(o.loo_rmse_in_sim_sd),
                      show(o.loo_floor_in_sim_sd), show(o.loo_z_rms), show(o.loo_coverage95), "-"});
  }
  for (const auto& o : em->observables()) {
    if (o.line_points == 0) continue;
    const bool human = f == Format::kTable;
    auto show = [&](double v) { return human ? fixed4(v) : number(v); };
    t.rows.push_back({std::string(loop::experiment_name(o.experiment)), o.observable + " [base line]",
                      std::to_string(o.line_points), "-", "-", show(o.line_loo_rmse), show(o.line_loo_rmse_in_sim_sd),
                      "-", show(o.line_loo_z_rms), "-", show(o.line_loo_bias)});
  }
  std::cout << render(t, f == Format::kJson ? Format::kCsv : f);
  std::cerr << "leave-one-point-out at the full fit's hyperparameters: loo_rmse/sim_sd is the error of a point's "
               "replicate mean in units of one run's simulation noise (floor: what a perfect emulator scores, the "
               "mean's own noise); loo_z_rms near 1 and coverage95 near 0.95 mean its error bars are honest; "
               "[base line] rows: the same over the base model's slice alone, with the mean residual (DEM - "
               "emulator)\n";
}

Result<loop::EmulatorData> read_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Error{Error::Code::kIo, "file", "cannot read " + path};
  std::stringstream ss;
  ss << in.rdbuf();
  const auto j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) return invalid_argument("file", path + " is not JSON");
  return loop::emulator_from_json(j);
}

Result<loop::EmulatorData> fetch(Connection& c, const std::string& name, std::string* text = nullptr) {
  v1::GetEmulatorRequest req;
  req.set_name(name);
  v1::Emulator e;
  auto ctx = c.context(true);
  const auto st = c.stub.GetEmulator(ctx.get(), req, &e);
  if (!st.ok())
    return Error{st.error_code() == grpc::StatusCode::NOT_FOUND ? Error::Code::kNotFound : Error::Code::kIo, "server",
                 st.error_message()};
  if (e.stale())
    std::cerr << "demctl: emulator " << name << " is of physics " << e.physics_version()
              << ", not the server's: its runs are stale (rebuild it)\n";
  if (text) *text = e.json();
  const auto j = nlohmann::json::parse(e.json(), nullptr, false);
  if (j.is_discarded()) return invalid_argument("json", "the stored emulator is not JSON");
  return loop::emulator_from_json(j);
}

int put(Connection& c, const loop::EmulatorData& d, const std::string& owner) {
  v1::PutEmulatorRequest req;
  req.set_name(d.name);
  req.set_json(loop::to_json(d).dump(1));
  req.set_owner(owner);
  v1::Emulator e;
  auto ctx = c.context(true);
  const auto st = c.stub.PutEmulator(ctx.get(), req, &e);
  if (!st.ok()) return c.report(st);
  std::cerr << "demctl: emulator " << e.name() << " stored on the server: " << e.succeeded_runs() << " of " << e.runs()
            << " runs succeeded, sha256 " << e.sha256().substr(0, 12) << "\n";
  return kExitOk;
}

}  // namespace

int emulator_put(Connection& c, const loop::EmulatorData& d, const std::string& owner) { return put(c, d, owner); }

int emulator_build(Connection& c, const EmulatorBuildOptions& o) {
  loop::EmulatorData d;
  d.name = o.name;
  d.preset = o.preset;
  d.created_utc = utc_now();
  d.command = o.command;
  d.points = o.points;
  d.base_line = o.base_line;
  d.seeds = o.seeds;
  auto inputs = loop::emulator_inputs(o.inputs);
  if (!inputs.ok()) return std::cerr << "demctl: --inputs: " << inputs.error().message << "\n", kExitUsage;
  d.inputs = *inputs;
  for (const auto& e : o.experiments) {
    bool found = false;
    for (auto ex : {loop::Experiment::kRepose, loop::Experiment::kShortFeeder, loop::Experiment::kLongFeeder})
      if (loop::experiment_name(ex) == e) d.experiments.push_back(ex), found = true;
    if (!found) return std::cerr << "demctl: --experiments: unknown \"" << e << "\"\n", kExitUsage;
  }
  for (const auto& rp : o.replicate_points) {
    const auto eq = rp.find('=');
    const std::string e = rp.substr(0, eq);
    char* end = nullptr;
    const long n = eq == std::string::npos ? -1 : std::strtol(rp.c_str() + eq + 1, &end, 10);
    const auto ex = std::find_if(d.experiments.begin(), d.experiments.end(),
                                 [&](loop::Experiment x) { return loop::experiment_name(x) == e; });
    if (ex == d.experiments.end() || n < 0 || n > d.points || end == nullptr || *end != '\0' || end == rp.c_str() + eq + 1)
      return std::cerr << "demctl: --replicate-points: expected EXPERIMENT=N with an experiment of the design and N in 0.."
                       << d.points << ", got \"" << rp << "\"\n",
             kExitUsage;
    d.replicated_points[*ex] = static_cast<int>(n);
  }
  if (!split_sets(o.sets, d.fixed_params, d.fixed_options)) return kExitUsage;
  for (const auto& in : d.inputs)
    if (d.fixed_params.count(in.param))
      return std::cerr << "demctl: --set " << in.param << ": it is an input of the design\n", kExitUsage;

  // Runs of the stored emulator of this name (an imported file, or an earlier build whose
  // jobs this database no longer holds) count as done when the design and physics agree.
  std::map<loop::Experiment, std::map<RunKey, loop::EmulatorRun>> carried;
  std::vector<loop::EmulatorRun> carried_added;  // runs a loop's waves added: kept as they are
  {
    v1::GetEmulatorRequest req;
    req.set_name(d.name);
    v1::Emulator stored;
    auto ctx = c.context(true);
    if (c.stub.GetEmulator(ctx.get(), req, &stored).ok() && !stored.stale()) {
      const auto j = nlohmann::json::parse(stored.json(), nullptr, false);
      auto old = j.is_discarded() ? Result<loop::EmulatorData>(invalid_argument("json", "")) : loop::emulator_from_json(j);
      if (old.ok() && old->preset == d.preset && old->fixed_params == d.fixed_params &&
          old->fixed_options == d.fixed_options) {
        for (const auto& r : old->runs) {
          if (r.state == "pending") continue;
          if (r.point == 0) {
            if (std::find(d.experiments.begin(), d.experiments.end(), r.experiment) != d.experiments.end())
              carried_added.push_back(r);
            continue;
          }
          for (const auto& want : d.design_runs(r.experiment))
            if (want.point == r.point && want.seed == r.seed && want.params == r.params)
              carried[r.experiment][{r.point, r.seed}] = r;
        }
      }
    }
  }

  // Submit what the database neither holds nor runs, then wait for the design to finish.
  const auto started = std::chrono::steady_clock::now();
  int last_done = -1;
  BatchProgress progress;
  std::map<loop::Experiment, std::map<RunKey, v1::Job>> matched;
  double away_since_s = -1;  // the server unreachable since (s after the start); -1: reachable
  for (bool submitted = !o.submit;;) {
    int total = 0, done = 0;
    bool submitted_now = false, away = false;
    std::vector<v1::Job> design_jobs;  // for the progress line
    for (auto e : d.experiments) {
      const auto runs = d.design_runs(e);
      bool gone = false;
      auto jobs = jobs_with_tag(c, tag_of(d.name, e), &gone);
      if (!jobs.ok() && gone && submitted && o.wait) {
        // Once the design is submitted its jobs are stored: a restarted server goes on with them.
        const double now_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
        if (away_since_s < 0) {
          away_since_s = now_s;
          std::cerr << "demctl: emulator " << d.name << ": server unreachable (" << jobs.error().message
                    << "), waiting up to " << kReconnectS << " s for it\n";
        }
        if (now_s - away_since_s <= kReconnectS) {
          away = true;
          break;
        }
      }
      if (!jobs.ok()) return std::cerr << "demctl: " << jobs.error().message << "\n", kExitJobFailed;
      matched[e] = match_jobs(*jobs, runs, d.preset);
      for (const auto& [key, job] : matched[e]) design_jobs.push_back(job);
      std::vector<loop::EmulatorRun> missing;
      for (const auto& run : runs) {
        auto it = matched[e].find({run.point, run.seed});
        ++total;
        if (it == matched[e].end()) {
          if (carried[e].count({run.point, run.seed})) {
            ++done;
            v1::Job carried_run;  // done before this build: counted as finished work
            carried_run.set_state(v1::JOB_STATE_SUCCEEDED);
            design_jobs.push_back(carried_run);
          } else {
            missing.push_back(run);
          }
        } else if (!active(it->second.state())) {
          ++done;
        }
      }
      if (!submitted && !missing.empty()) {
        if (auto st = submit_missing(c, d, e, missing, o); !st.ok())
          return std::cerr << "demctl: " << st.error().message << "\n", kExitJobFailed;
        submitted_now = true;
      }
    }
    if (away) {
      std::this_thread::sleep_for(std::chrono::duration<double>(o.poll_s));
      continue;
    }
    away_since_s = -1;
    submitted = true;
    if (submitted_now) continue;  // list again: the new jobs now match
    progress.update(design_jobs, std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
    if (done != last_done) {
      std::cerr << "demctl: emulator " << d.name << ": " << done << "/" << total << " runs done, ETA "
                << (done == total ? std::string("0s") : duration_text(progress.eta_s())) << "\n";
      last_done = done;
    }
    if (!o.wait || done == total) break;
    std::this_thread::sleep_for(std::chrono::duration<double>(o.poll_s));
  }
  for (auto e : d.experiments) {
    for (auto run : d.design_runs(e)) {
      auto it = matched[e].find({run.point, run.seed});
      if (it != matched[e].end()) {
        if (auto st = fill_run(c, run, it->second); !st.ok())
          return std::cerr << "demctl: " << st.error().message << "\n", kExitJobFailed;
      } else if (auto kept = carried[e].find({run.point, run.seed}); kept != carried[e].end()) {
        run = kept->second;
      }
      d.runs.push_back(std::move(run));
    }
  }
  for (const auto& r : carried_added)  // inside this design's box, or the check below says which
    d.runs.push_back(r);
  for (const auto& r : d.runs)
    if (r.state == "succeeded") d.physics_version = r.physics_version;
  auto em = loop::Emulator::fit(d);
  if (!em.ok()) return std::cerr << "demctl: " << em.error().to_string() << "\n", kExitJobFailed;
  if (!o.out.empty()) {
    std::ofstream(o.out) << loop::to_json(d).dump(1) << "\n";
    std::cerr << "demctl: wrote " << o.out << "\n";
  }
  if (const int rc = put(c, d, o.owner); rc != kExitOk) return rc;
  print_summary(d, &*em, c.format);
  return kExitOk;
}

int emulator_show(Connection& c, const std::string& which) {
  const bool file =
      which.find('/') != std::string::npos || (which.size() > 5 && which.substr(which.size() - 5) == ".json");
  auto d = file ? read_file(which) : fetch(c, which);
  if (!d.ok()) return std::cerr << "demctl: " << d.error().to_string() << "\n", kExitJobFailed;
  auto em = loop::Emulator::fit(*d);
  if (!em.ok()) return std::cerr << "demctl: " << em.error().to_string() << "\n", kExitJobFailed;
  print_summary(*d, &*em, c.format);
  return kExitOk;
}

int emulator_export(Connection& c, const std::string& name, const std::string& path) {
  std::string text;
  auto d = fetch(c, name, &text);
  if (!d.ok()) return std::cerr << "demctl: " << d.error().to_string() << "\n", kExitJobFailed;
  std::ofstream out(path);
  out << text << (text.empty() || text.back() != '\n' ? "\n" : "");
  if (!out) return std::cerr << "demctl: cannot write " << path << "\n", kExitJobFailed;
  std::cerr << "demctl: wrote " << path << " (" << d->runs.size() << " runs)\n";
  return kExitOk;
}

int emulator_import(Connection& c, const std::string& path, const std::string& owner) {
  auto d = read_file(path);
  if (!d.ok()) return std::cerr << "demctl: " << d.error().to_string() << "\n", kExitUsage;
  return put(c, *d, owner);
}

Result<loop::EmulatorData> fetch_emulator(Connection& c, const std::string& name) { return fetch(c, name); }

int emulator_list(Connection& c) {
  v1::ListEmulatorsResponse resp;
  auto ctx = c.context(true);
  const auto st = c.stub.ListEmulators(ctx.get(), v1::ListEmulatorsRequest{}, &resp);
  if (!st.ok()) return c.report(st);
  Table t;
  t.header = {"name", "owner", "preset", "physics", "runs", "succeeded", "updated"};
  for (const auto& e : resp.emulators())
    t.rows.push_back({e.name(), e.owner(), e.preset(), e.physics_version() + (e.stale() ? " stale" : ""),
                      std::to_string(e.runs()), std::to_string(e.succeeded_runs()), iso_time(e.updated_unix_ms())});
  std::cout << render(t, c.format == Format::kJson ? Format::kCsv : c.format);
  return kExitOk;
}

}  // namespace dem::client
