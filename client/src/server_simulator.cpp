#include "server_simulator.hpp"

#include "job_pages.hpp"
#include "output.hpp"
#include "session.hpp"

#include "dem/server/params_text.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <ostream>
#include <thread>

namespace dem::client {

namespace {

constexpr double kResourceWaitS = 600;  // how long a full queue is waited out before giving up


// Shortest text that reads back as the same double: equal values give equal specs and
// so equal spec hashes, which is what lets the database answer a repeated point.
std::string number_text(double v) {
  char buf[32];
  // Whole numbers as integers, so that integer fields (max_particles, ...) parse them.
  if (v == std::trunc(v) && std::abs(v) < 1e15) {
    std::snprintf(buf, sizeof buf, "%.0f", v);
    return buf;
  }
  for (int precision = 1; precision <= 17; ++precision) {
    std::snprintf(buf, sizeof buf, "%.*g", precision, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

Error from_status(const grpc::Status& st, const std::string& what) {
  return Error{Error::Code::kIo, "server", what + ": " + st.error_message()};
}

}  // namespace

v1::JobKind kind_of(loop::Experiment e) {
  switch (e) {
    case loop::Experiment::kRepose: return v1::REPOSE;
    case loop::Experiment::kShortFeeder: return v1::SHORT_FEEDER;
    case loop::Experiment::kLongFeeder: return v1::LONG_FEEDER;
    case loop::Experiment::kNone: break;
  }
  return v1::JOB_KIND_UNSPECIFIED;
}

std::map<std::string, double> loop_observables(loop::Experiment experiment, const v1::JobResult& result) {
  std::map<std::string, double> scalars;
  for (const auto& s : result.scalars())
    if (std::isfinite(s.value())) scalars[s.name()] = s.value();
  std::map<std::string, double> out;
  auto take = [&](const char* from, const char* to) {
    if (auto it = scalars.find(from); it != scalars.end()) out[to] = it->second;
  };
  switch (experiment) {
    case loop::Experiment::kRepose:
      take("repose_angle_deg", "repose_angle_deg");
      take("porosity", "porosity");
      take("bulk_density_kg_m3", "bulk_density_kg_m3");
      break;
    case loop::Experiment::kShortFeeder:
      take("alpha_g_per_rev", "alpha_short");
      take("feed_rate_g_s", "feed_rate_g_s");
      break;
    case loop::Experiment::kLongFeeder:
      take("alpha_g_per_rev", "alpha_long");
      take("feed_rate_g_s", "feed_rate_g_s");
      break;
    case loop::Experiment::kNone: break;
  }
  return out;
}

ServerSimulator::ServerSimulator(v1::DemService::Stub& stub, ContextFactory context, ServerSimulatorOptions options)
    : stub_(stub), context_(std::move(context)), opt_(std::move(options)) {}

std::string ServerSimulator::name() const { return "dem (demd, preset " + opt_.preset + ")"; }

nlohmann::json ServerSimulator::describe() const {
  return {{"simulator", "DEM core through demd sweeps"},
          {"server", opt_.server},
          {"preset", opt_.preset},
          {"code_version", code_version_.empty() ? "unknown (no job ran)" : code_version_},
          {"sweep_ids", sweep_ids_},
          {"failed_runs", failed_runs_},
          {"note", opt_.preset == "paper" ? "the seed's scale"
                                          : "preset '" + opt_.preset +
                                                "': a reduced-scale model (coarser particles, shorter runs), "
                                                "not the seed's scale"}};
}

Result<ServerSimulator::Submitted> ServerSimulator::submit(const loop::SimRequest& request,
                                                           const std::vector<size_t>& points,
                                                           loop::Experiment experiment, uint64_t first_seed,
                                                           int replicates) {
  v1::SubmitSweepRequest req;
  auto* base = req.mutable_base();
  base->set_kind(kind_of(experiment));
  base->set_preset(opt_.preset);
  base->set_seed(first_seed);
  std::string tag = opt_.tag.empty() ? "loop" : opt_.tag;
  if (!request.stage.empty()) tag += " / " + request.stage;
  base->set_tag(tag.substr(0, 256));
  for (size_t i : points) {
    auto* p = req.add_points()->mutable_values();
    for (const auto& [k, v] : request.points[i].params) (*p)[k] = number_text(v);
    for (const auto& [k, v] : request.points[i].options) (*p)[k] = v;
  }
  req.set_replicates(replicates);
  req.set_priority(opt_.priority);
  req.set_owner(opt_.owner);
  const auto started = std::chrono::steady_clock::now();
  for (;;) {
    v1::SubmitSweepResponse resp;
    auto ctx = context_();
    const auto st = stub_.SubmitSweep(ctx.get(), req, &resp);
    if (st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count() < kResourceWaitS) {
      // The queue or this user's bound is full: earlier sweeps are draining it.
      if (opt_.progress) *opt_.progress << "loop: server busy (" << st.error_message() << "), retrying\n";
      std::this_thread::sleep_for(std::chrono::seconds(5));
      continue;
    }
    if (!st.ok()) {
      Error e = from_status(st, "submitting a " + std::string(loop::experiment_name(experiment)) + " sweep");
      if (st.error_code() == grpc::StatusCode::INVALID_ARGUMENT) e.code = Error::Code::kInvalidArgument;
      return e;
    }
    Submitted s;
    s.sweep_id = resp.sweep().id();
    s.experiment = std::string(loop::experiment_name(experiment));
    s.job_ids.assign(resp.job_ids().begin(), resp.job_ids().end());
    if (s.job_ids.size() != points.size() * static_cast<size_t>(replicates))
      return Error{Error::Code::kInternal, "server", "the sweep came back with an unexpected number of jobs"};
    // The server expands point-major, replicates inside (sweep.hpp).
    for (size_t i = 0; i < s.job_ids.size(); ++i) s.point_of_job.push_back(points[i / static_cast<size_t>(replicates)]);
    s.cached.assign(s.job_ids.size(), false);
    const int cached = resp.cached_count();
    cost_.reused += cached;
    cost_.simulations += static_cast<int>(s.job_ids.size()) - cached;
    cost_.simulations_by_experiment[s.experiment] += static_cast<int>(s.job_ids.size()) - cached;
    sweep_ids_.push_back(s.sweep_id);
    return s;
  }
}

Status ServerSimulator::submit_all(const loop::SimRequest& request, const std::vector<size_t>& points,
                                   loop::Experiment experiment, uint64_t first_seed, int replicates,
                                   std::vector<Submitted>& out) {
  auto s = submit(request, points, experiment, first_seed, replicates);
  if (s.ok()) {
    out.push_back(std::move(*s));
    return {};
  }
  if (s.error().code != Error::Code::kInvalidArgument) return s.error();
  if (points.size() == 1) {
    warnings_.push_back(std::string(loop::experiment_name(experiment)) + " point " + request.points[points[0]].key() +
                        " refused by the server, left out: " + s.error().message);
    return {};
  }
  for (size_t i : points)
    if (auto st = submit_all(request, {i}, experiment, first_seed, replicates, out); !st.ok()) return st;
  return {};
}

Status ServerSimulator::wait(const std::vector<Submitted>& sweeps, const std::string& stage) {
  int last_done = -1;
  const auto started = std::chrono::steady_clock::now();
  BatchProgress progress;  // done/running/queued and an ETA from the jobs' own progress
  bool away = false;        // the server unreachable, since away_since
  auto away_since = started;
  for (;;) {
    std::vector<v1::Job> jobs;
    grpc::Status failed;
    for (const auto& s : sweeps) {
      v1::ListJobsRequest lr;
      lr.set_sweep_id(s.sweep_id);
      if (const auto st = list_all_jobs(stub_, context_, lr, jobs); !st.ok()) {
        failed = st;
        if (!server_gone_away(st)) return from_status(st, "following sweep " + std::to_string(s.sweep_id));
        break;
      }
    }
    if (!failed.ok()) {
      const auto now = std::chrono::steady_clock::now();
      if (!away) {
        away = true;
        away_since = now;
        if (opt_.progress)
          *opt_.progress << "loop: server unreachable (" << failed.error_message() << "), waiting up to "
                         << opt_.reconnect_s << " s for it; its jobs are stored\n";
      }
      if (std::chrono::duration<double>(now - away_since).count() > opt_.reconnect_s)
        return from_status(failed, "following the batch (server unreachable for " +
                                       std::to_string(static_cast<int>(opt_.reconnect_s)) + " s)");
      std::this_thread::sleep_for(std::chrono::duration<double>(opt_.poll_s));
      continue;
    }
    if (away && opt_.progress) *opt_.progress << "loop: server back, following the batch again\n";
    away = false;
    progress.update(jobs, std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
    if (opt_.progress && progress.done() != last_done) {
      *opt_.progress << "loop: " << (stage.empty() ? "batch" : stage) << ": " << progress.line(0) << "\n";
      opt_.progress->flush();
      last_done = progress.done();
    }
    if (progress.done() == progress.total()) return {};
    std::this_thread::sleep_for(std::chrono::duration<double>(opt_.poll_s));
  }
}

Result<std::vector<loop::SimOutcome>> ServerSimulator::evaluate(const loop::SimRequest& request) {
  const auto started = std::chrono::steady_clock::now();
  std::vector<loop::SimOutcome> outcomes(request.points.size());
  if (request.points.empty()) return outcomes;
  if (request.seeds.empty()) return invalid_argument("seeds", "a batch needs at least one seed");

  // Seeds as runs of consecutive values: each run is one sweep's replicates.
  std::vector<std::pair<uint64_t, int>> seed_runs;
  for (uint64_t s : request.seeds) {
    if (!seed_runs.empty() && seed_runs.back().first + static_cast<uint64_t>(seed_runs.back().second) == s)
      ++seed_runs.back().second;
    else
      seed_runs.push_back({s, 1});
  }
  std::map<loop::Experiment, std::vector<size_t>> by_experiment;
  for (size_t i = 0; i < request.points.size(); ++i) {
    if (kind_of(request.points[i].experiment) == v1::JOB_KIND_UNSPECIFIED)
      return invalid_argument("experiment", "point " + std::to_string(i) + " names no experiment");
    by_experiment[request.points[i].experiment].push_back(i);
  }

  std::vector<Submitted> sweeps;
  for (const auto& [experiment, idx] : by_experiment) {
    for (const auto& [first_seed, replicates] : seed_runs) {
      // Within the server's per-sweep limit.
      const size_t per_sweep = std::max<size_t>(1, static_cast<size_t>(max_sweep_jobs_ / replicates));
      for (size_t from = 0; from < idx.size(); from += per_sweep) {
        const std::vector<size_t> chunk(idx.begin() + static_cast<std::ptrdiff_t>(from),
                                        idx.begin() + static_cast<std::ptrdiff_t>(std::min(idx.size(), from + per_sweep)));
        if (auto st = submit_all(request, chunk, experiment, first_seed, replicates, sweeps); !st.ok())
          return st.error();
      }
    }
  }
  if (auto st = wait(sweeps, request.stage); !st.ok()) return st.error();

  // Replicate values per point and observable.
  std::vector<std::map<std::string, std::vector<double>>> values(request.points.size());
  for (auto& s : sweeps) {
    // Which jobs the database answered: their wall time was spent by an earlier run.
    v1::ListJobsRequest lr;
    lr.set_sweep_id(s.sweep_id);
    lr.set_page_size(1000);
    v1::ListJobsResponse jobs;
    auto lctx = context_();
    if (const auto st = stub_.ListJobs(lctx.get(), lr, &jobs); !st.ok())
      return from_status(st, "listing the jobs of sweep " + std::to_string(s.sweep_id));
    std::map<int64_t, bool> cached;
    for (const auto& j : jobs.jobs()) cached[j.id()] = j.cached_from_job_id() != 0;
    for (size_t j = 0; j < s.job_ids.size(); ++j) s.cached[j] = cached[s.job_ids[j]];
    v1::GetResultsRequest rr;
    rr.set_sweep_id(s.sweep_id);
    v1::GetResultsResponse resp;
    auto ctx = context_();
    const auto st = stub_.GetResults(ctx.get(), rr, &resp);
    if (!st.ok()) return from_status(st, "fetching the results of sweep " + std::to_string(s.sweep_id));
    std::map<int64_t, const v1::JobResultEntry*> by_id;
    for (const auto& e : resp.entries()) by_id[e.job_id()] = &e;
    for (size_t j = 0; j < s.job_ids.size(); ++j) {
      const auto it = by_id.find(s.job_ids[j]);
      if (it == by_id.end())
        return Error{Error::Code::kInternal, "server", "job " + std::to_string(s.job_ids[j]) + " has no result entry"};
      const auto& e = *it->second;
      if (e.state() != v1::JOB_STATE_SUCCEEDED) {
        // One run's failure (e.g. a blow-up at an extreme point) is not the loop's: the
        // point goes on with the replicates that ran, or without data.
        ++failed_runs_;
        warnings_.push_back("job " + std::to_string(e.job_id()) + " (" + request.points[s.point_of_job[j]].key() +
                            ", replicate " + std::to_string(e.replicate()) + ") " +
                            server::state_name(e.state()) + ", left out: " + e.error().message());
        continue;
      }
      if (code_version_.empty()) code_version_ = e.result().provenance().code_version();
      if (e.result().provenance().wall_seconds() > 0 && !s.cached[j])
        cost_.wall_s_by_experiment[s.experiment] += e.result().provenance().wall_seconds();
      for (const auto& [name, v] : loop_observables(request.points[s.point_of_job[j]].experiment, e.result()))
        values[s.point_of_job[j]][name].push_back(v);
    }
  }
  for (size_t i = 0; i < request.points.size(); ++i) {
    for (const auto& [name, v] : values[i]) {
      loop::ObservableEstimate est;
      est.replicates = static_cast<int>(v.size());
      double mean = 0;
      for (double x : v) mean += x;
      mean /= static_cast<double>(v.size());
      est.mean = mean;
      if (v.size() > 1) {
        double ss = 0;
        for (double x : v) ss += (x - mean) * (x - mean);
        est.std_error = std::sqrt(ss / static_cast<double>(v.size() - 1) / static_cast<double>(v.size()));
      }
      outcomes[i][name] = est;
    }
  }
  cost_.wall_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return outcomes;
}

}  // namespace dem::client
