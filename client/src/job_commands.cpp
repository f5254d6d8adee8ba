// demctl's job commands: submit, sweep, list, show, watch, cancel, results, alpha, plot,
// whoami, delete. Each is a row of the command table (session.hpp): its options are its
// members, its run() one call or a few.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <thread>

#include "cli_checks.hpp"
#include "dem/server/params_text.hpp"
#include "job_commands.hpp"
#include "job_pages.hpp"
#include "output.hpp"
#include "plot.hpp"

namespace dem::client {
namespace {

using nlohmann::json;

const std::vector<std::string> kKinds = {"repose", "short_feeder", "long_feeder"};

void print_json(const json& j) { std::cout << j.dump(2) << "\n"; }

template <class Request, class Response, class Call>
grpc::Status call(Connection& c, Call rpc, const Request& req, Response& resp) {
  auto ctx = c.context(true);
  return (c.stub.*rpc)(ctx.get(), req, &resp);
}

// Stale results are still shown (they are the record), but never silently.
void warn_stale(const v1::GetResultsResponse& resp) {
  int stale = 0;
  for (const auto& e : resp.entries()) stale += e.stale();
  if (stale > 0)
    std::cerr << "demctl: " << stale << " of these results are stale (computed under another physics version than "
              << "the server's; the cache no longer uses them): demctl recheck re-runs a sample to compare\n";
}

int print_results(Connection& c, const v1::GetResultsRequest& req, const std::vector<std::string>& axes,
                  const std::vector<std::string>& columns = {}, bool all = false) {
  v1::GetResultsResponse resp;
  if (const auto st = call(c, &v1::DemService::Stub::GetResults, req, resp); !st.ok()) return c.report(st);
  if (c.format == Format::kJson)
    print_json(results_json(resp));
  else if (c.format == Format::kTable)
    std::cout << render(readable_results_table(resp, axes, columns, all), c.format);
  else
    std::cout << render(results_table(resp, axes), c.format);
  int code = kExitOk;
  for (const auto& e : resp.entries())
    if (e.state() == v1::JOB_STATE_FAILED) code = kExitJobFailed;
  warn_stale(resp);
  return code;
}

// "key=value" -> params; unknown keys are refused locally, naming the key.
bool apply_sets(const std::vector<std::string>& sets, v1::JobSpec& spec) {
  for (const auto& kv : sets) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos) {
      std::cerr << "demctl: --set " << kv << ": expected key=value\n";
      return false;
    }
    if (auto o = server::set_param(*spec.mutable_params(), kv.substr(0, eq), kv.substr(eq + 1),
                                   "--set " + kv.substr(0, eq));
        !o.ok()) {
      std::cerr << "demctl: " << o.error().to_string() << "\n";
      return false;
    }
  }
  return true;
}

// Unix seconds or an ISO date/time in UTC ("2024-05-01", "2024-05-01T12:00:00").
bool parse_time_ms(const std::string& text, int64_t& out) {
  char* end = nullptr;
  const long long secs = std::strtoll(text.c_str(), &end, 10);
  if (!text.empty() && *end == '\0') {
    out = secs * 1000;
    return true;
  }
  for (const char* f : {"%Y-%m-%dT%H:%M:%S", "%Y-%m-%dT%H:%M", "%Y-%m-%d"}) {
    std::tm tm{};
    const char* p = strptime(text.c_str(), f, &tm);
    if (p != nullptr && (*p == '\0' || (*p == 'Z' && p[1] == '\0'))) {
      out = static_cast<int64_t>(timegm(&tm)) * 1000;
      return true;
    }
  }
  return false;
}

int usage(const std::string& message) {
  std::cerr << "demctl: " << message << "\n";
  return kExitUsage;
}

// submit and sweep: the spec's options, shared.
class SpecCommand : public Command {
 public:
  void add_options(CLI::App& sub) override {
    sub.add_option("kind", kind_, "repose, short_feeder or long_feeder")->required()->check(CLI::IsMember(kKinds));
    sub.add_option("--preset", preset_, "paper, quick or test (server default: quick)")->check(non_empty());
    sub.add_option("--set", sets_, "key=value for a Params field of spec.proto (repeatable)");
    sub.add_option("--seed", seed_, "random seed")->check(unsigned_digits());
    sub.add_option("--tag", tag_, "free text for the lab");
    sub.add_option("--snapshots", snapshots_every_,
                   "particle and wall snapshots for ParaView every SECONDS simulated (fetch: demctl files JOB)")
        ->check(finite_non_negative());
    sub.add_option("--owner", owner_, "who submits (default: $USER)");
    sub.add_option("--priority", priority_, "higher runs first, -100..100 (above 0: an admin's)")->check(CLI::Range(-100, 100));
    sub.add_flag("--rerun", rerun_, "compute again even if an identical result is stored");
    sub.add_flag("--wait", wait_, "wait for the end and print the results");
  }

 protected:
  // The spec from the options, or nullopt (the reason printed).
  std::optional<v1::JobSpec> spec() const {
    v1::JobSpec spec;
    spec.set_kind(*server::parse_kind(kind_));
    spec.set_preset(preset_);
    spec.set_seed(seed_);
    spec.set_tag(tag_);
    if (snapshots_every_ > 0) spec.mutable_snapshots()->set_every_s(snapshots_every_);
    if (!apply_sets(sets_, spec)) return std::nullopt;
    return spec;
  }

  std::string kind_, preset_, tag_, owner_;
  uint64_t seed_ = 0;
  double snapshots_every_ = 0;
  int priority_ = 0;
  bool rerun_ = false, wait_ = false;
  std::vector<std::string> sets_;
};

class SubmitCommand final : public SpecCommand {
 public:
  const char* name() const override { return "submit"; }
  const char* help() const override { return "submit one job"; }
  int run(Session& s) override {
    Connection& c = s.conn;
    auto spec = this->spec();
    if (!spec) return kExitUsage;
    v1::SubmitJobRequest req;
    *req.mutable_spec() = *spec;
    req.set_priority(priority_);
    req.set_owner(s.owner(owner_));
    req.set_rerun(rerun_);
    v1::SubmitJobResponse resp;
    if (const auto st = call(c, &v1::DemService::Stub::SubmitJob, req, resp); !st.ok()) return c.report(st);
    const int64_t jid = resp.job().id();
    if (!wait_) {
      if (c.format == Format::kJson)
        print_json({{"job_id", jid}, {"cached", resp.cached()}, {"job", job_json(resp.job())}});
      else
        std::cout << jid << "\n";
      return kExitOk;
    }
    std::cerr << "demctl: job " << jid << (resp.cached() ? " (answered from the database)" : "") << "\n";
    const int rc = watch_job(c, jid, stderr, nullptr);
    if (rc == kExitUnreachable || rc == kExitNotFound || rc == kExitServerError) return rc;
    v1::GetResultsRequest rr;
    rr.set_job_id(jid);
    const int prc = print_results(c, rr, {});
    return rc != kExitOk ? rc : prc;
  }
};

class SweepCommand final : public SpecCommand {
 public:
  const char* name() const override { return "sweep"; }
  const char* help() const override { return "submit a sweep: the cartesian product of --vary axes"; }
  void add_options(CLI::App& sub) override {
    SpecCommand::add_options(sub);
    sub.add_option("--vary", varies_, "key=v1,v2,... (repeatable)")->required();
    sub.add_option("--replicates", replicates_, "seeds per point")->check(CLI::Range(1, 100000));
  }
  int run(Session& s) override {
    Connection& c = s.conn;
    auto spec = this->spec();
    if (!spec) return kExitUsage;
    v1::SubmitSweepRequest req;
    *req.mutable_base() = *spec;
    std::vector<std::string> axis_order;
    for (const auto& v : varies_) {
      const auto eq = v.find('=');
      if (eq == std::string::npos || eq == 0) return usage("--vary " + v + ": expected key=v1,v2,...");
      auto* axis = req.add_axes();
      axis->set_param(v.substr(0, eq));
      axis_order.push_back(axis->param());
      if (!server::is_param(axis->param()))
        return usage("--vary " + axis->param() + ": unknown parameter \"" + axis->param() +
                     "\" (the names are the Params fields of spec.proto)");
      std::stringstream ss(v.substr(eq + 1));
      std::string item;
      while (std::getline(ss, item, ',')) axis->add_values(item);
    }
    req.set_replicates(replicates_);
    req.set_priority(priority_);
    req.set_owner(s.owner(owner_));
    req.set_rerun(rerun_);
    v1::SubmitSweepResponse resp;
    if (const auto st = call(c, &v1::DemService::Stub::SubmitSweep, req, resp); !st.ok()) return c.report(st);
    const int64_t sid = resp.sweep().id();
    if (!wait_) {
      if (c.format == Format::kJson)
        print_json({{"sweep_id", sid}, {"job_ids", resp.job_ids()}, {"cached_count", resp.cached_count()}});
      else
        std::cout << sid << "\n";
      return kExitOk;
    }
    std::cerr << "demctl: sweep " << sid << ": " << resp.job_ids_size() << " jobs (" << resp.cached_count()
              << " from the database)\n";
    if (const int rc = watch_sweep(c, sid); rc != kExitOk) return rc;
    v1::GetResultsRequest rr;
    rr.set_sweep_id(sid);
    return print_results(c, rr, axis_order);
  }

 private:
  std::vector<std::string> varies_;
  int replicates_ = 1;
};

class ListCommand final : public Command {
 public:
  const char* name() const override { return "list"; }
  const char* help() const override { return "list jobs, newest first"; }
  void add_options(CLI::App& sub) override {
    sub.add_option("--kind", kind_)->check(CLI::IsMember(kKinds));
    sub.add_option("--state", state_, "queued, running, succeeded, failed, cancelled");
    sub.add_option("--sweep", sweep_);
    sub.add_option("--owner", owner_);
    sub.add_option("--tag", tag_);
    sub.add_option("--since", since_, "created at or after (unix s or YYYY-MM-DD[THH:MM[:SS]] UTC)");
    sub.add_option("--until", until_, "created before");
    sub.add_option("--limit", limit_)->check(CLI::Range(1, 1000))->capture_default_str();
    sub.add_flag("--stale", stale_, "only results of another physics version than the server's");
  }
  int run(Session& s) override {
    Connection& c = s.conn;
    v1::ListJobsRequest req;
    if (!kind_.empty()) req.set_kind(*server::parse_kind(kind_));
    if (!state_.empty()) {
      auto st = server::parse_state(state_);
      if (!st.ok()) return usage("--state: " + st.error().message);
      req.set_state(*st);
    }
    req.set_sweep_id(sweep_);
    req.set_owner(owner_);
    req.set_tag(tag_);
    int64_t t = 0;
    if (!since_.empty()) {
      if (!parse_time_ms(since_, t)) return usage("--since: cannot parse " + since_);
      req.set_created_after_unix_ms(t);
    }
    if (!until_.empty()) {
      if (!parse_time_ms(until_, t)) return usage("--until: cannot parse " + until_);
      req.set_created_before_unix_ms(t);
    }
    req.set_page_size(limit_);
    req.set_stale_only(stale_);
    v1::ListJobsResponse resp;
    if (const auto st = call(c, &v1::DemService::Stub::ListJobs, req, resp); !st.ok()) return c.report(st);
    if (c.format == Format::kJson) {
      json arr = json::array();
      for (const auto& j : resp.jobs()) arr.push_back(job_json(j));
      print_json({{"jobs", arr}, {"next_page_token", resp.next_page_token()}});
    } else {
      std::cout << render(jobs_table({resp.jobs().begin(), resp.jobs().end()}), c.format);
    }
    return kExitOk;
  }

 private:
  std::string kind_, state_, owner_, tag_, since_, until_;
  int64_t sweep_ = 0;
  int limit_ = 50;
  bool stale_ = false;
};

// A command on one job or, with --sweep, one sweep.
class JobOrSweepCommand : public Command {
 public:
  void add_options(CLI::App& sub) override {
    sub.add_option("id", id_);
    sub.add_option("--sweep", sweep_id_);
  }

 protected:
  bool one_given() const { return (id_ == 0) != (sweep_id_ == 0); }
  int64_t id_ = 0, sweep_id_ = 0;
};

class ShowCommand final : public JobOrSweepCommand {
 public:
  const char* name() const override { return "show"; }
  const char* help() const override { return "one job (or --sweep SID)"; }
  int run(Session& s) override {
    Connection& c = s.conn;
    if (!one_given()) return usage("show: give ID or --sweep SID");
    if (sweep_id_ != 0) {
      v1::GetSweepRequest req;
      req.set_id(sweep_id_);
      v1::Sweep sw;
      if (const auto st = call(c, &v1::DemService::Stub::GetSweep, req, sw); !st.ok()) return c.report(st);
      if (c.format == Format::kJson) {
        print_json(sweep_json(sw));
      } else {
        Table t{{"sweep", "kind", "jobs", "done", "states"}, {}};
        std::string states;
        for (const auto& [k, v] : std::map<std::string, int>(sw.state_counts().begin(), sw.state_counts().end()))
          states += (states.empty() ? "" : " ") + k + "=" + std::to_string(v);
        t.rows.push_back({std::to_string(sw.id()), server::kind_name(sw.kind()), std::to_string(sw.job_count()),
                          sw.done() ? "yes" : "no", states});
        std::cout << render(t, c.format);
      }
      return kExitOk;
    }
    v1::GetJobRequest req;
    req.set_id(id_);
    v1::Job job;
    if (const auto st = call(c, &v1::DemService::Stub::GetJob, req, job); !st.ok()) return c.report(st);
    if (c.format == Format::kJson) {
      print_json(job_json(job));
    } else {
      std::cout << render(jobs_table({job}), c.format);
      if (!job.error().message().empty()) std::cout << "error: " << job.error().message() << "\n";
    }
    return kExitOk;
  }
};

class WatchCommand final : public Command {
 public:
  const char* name() const override { return "watch"; }
  const char* help() const override {
    return "follow a job's (or with --sweep, a sweep's) progress until it ends";
  }
  void add_options(CLI::App& sub) override {
    auto* id = sub.add_option("id", id_, "the job");
    sub.add_option("--sweep", sweep_id_, "the sweep: one bar with done/running/queued and an ETA")->excludes(id);
  }
  int run(Session& s) override {
    if (sweep_id_ > 0) return watch_sweep(s.conn, sweep_id_);
    if (id_ <= 0) return usage("watch: give a job id or --sweep N");
    return watch_job(s.conn, id_, stdout, nullptr);
  }

 private:
  int64_t id_ = 0, sweep_id_ = 0;
};

class CancelCommand final : public JobOrSweepCommand {
 public:
  const char* name() const override { return "cancel"; }
  const char* help() const override { return "cancel a job (or --sweep SID)"; }
  int run(Session& s) override {
    Connection& c = s.conn;
    if (!one_given()) return usage("cancel: give ID or --sweep SID");
    grpc::Status st;
    if (sweep_id_ != 0) {
      v1::CancelSweepRequest req;
      req.set_id(sweep_id_);
      v1::Sweep sw;
      st = call(c, &v1::DemService::Stub::CancelSweep, req, sw);
      if (st.ok()) std::cout << (c.format == Format::kJson ? sweep_json(sw).dump(2) : std::to_string(sw.id())) << "\n";
    } else {
      v1::CancelJobRequest req;
      req.set_id(id_);
      v1::Job job;
      st = call(c, &v1::DemService::Stub::CancelJob, req, job);
      if (st.ok())
        std::cout << (c.format == Format::kJson ? job_json(job).dump(2)
                                                : std::to_string(job.id()) + " " + server::state_name(job.state()))
                  << "\n";
    }
    return st.ok() ? kExitOk : c.report(st);
  }
};

class ResultsCommand final : public JobOrSweepCommand {
 public:
  const char* name() const override { return "results"; }
  const char* help() const override { return "results of a job (or --sweep SID)"; }
  void add_options(CLI::App& sub) override {
    JobOrSweepCommand::add_options(sub);
    sub.add_flag("--series", series_, "include time series (json only)");
    sub.add_flag("--summary", summary_, "with --sweep: one row per point, mean ± standard error over its replicates");
    sub.add_flag("--all", all_, "table: every result field (default: the seed's outputs of the job kind)");
    sub.add_option("--columns", columns_,
                   "the result fields to show, a,b,c (table default: the seed's outputs; --summary: all)")
        ->delimiter(',');
  }
  int run(Session& s) override {
    Connection& c = s.conn;
    if (!one_given()) return usage("results: give ID or --sweep SID");
    v1::GetResultsRequest req;
    if (sweep_id_ != 0)
      req.set_sweep_id(sweep_id_);
    else
      req.set_job_id(id_);
    req.set_include_series(series_);
    std::vector<std::string> axes;
    if (sweep_id_ != 0) {
      v1::GetSweepRequest gr;
      gr.set_id(sweep_id_);
      v1::Sweep sw;
      if (call(c, &v1::DemService::Stub::GetSweep, gr, sw).ok())
        for (const auto& a : sw.axes()) axes.push_back(a.param());
    }
    if (!summary_) return print_results(c, req, axes, columns_, all_);
    if (sweep_id_ == 0) return usage("results: --summary needs --sweep SID");
    v1::GetResultsResponse resp;
    if (const auto st = call(c, &v1::DemService::Stub::GetResults, req, resp); !st.ok()) return c.report(st);
    warn_stale(resp);
    const auto table = summary_table(resp, axes, columns_, c.format == Format::kTable);
    if (c.format != Format::kJson) {
      std::cout << render(table, c.format);
      return kExitOk;
    }
    json rows = json::array();
    for (const auto& row : table.rows) {
      json o;
      for (std::size_t k = 0; k < row.size() && k < table.header.size(); ++k) {
        char* end = nullptr;
        const double v = std::strtod(row[k].c_str(), &end);
        if (!row[k].empty() && end && *end == '\0')
          o[table.header[k]] = json_number(v);
        else
          o[table.header[k]] = row[k];
      }
      rows.push_back(o);
    }
    print_json(rows);
    return kExitOk;
  }

 private:
  bool series_ = false, summary_ = false, all_ = false;
  std::vector<std::string> columns_;
};

class AlphaCommand final : public Command {
 public:
  const char* name() const override { return "alpha"; }
  const char* help() const override { return "alpha = X/N of a feeder sweep (line through the origin)"; }
  void add_options(CLI::App& sub) override {
    sub.add_option("--sweep", sweep_id_)->required();
    sub.add_option("--significance", significance_, "of the free-intercept test")->capture_default_str();
  }
  int run(Session& s) override {
    Connection& c = s.conn;
    v1::FitAlphaRequest req;
    req.set_sweep_id(sweep_id_);
    req.set_significance(significance_);
    v1::FitAlphaResponse resp;
    if (const auto st = call(c, &v1::DemService::Stub::FitAlpha, req, resp); !st.ok()) return c.report(st);
    if (c.format == Format::kJson)
      print_json(alpha_json(resp));
    else
      std::cout << render(alpha_table(resp), c.format);
    return kExitOk;
  }

 private:
  int64_t sweep_id_ = 0;
  double significance_ = 0.05;
};

class PlotCommand final : public Command {
 public:
  const char* name() const override { return "plot"; }
  const char* help() const override {
    return "plot an observable of a sweep against a swept parameter (SVG or HTML)";
  }
  void add_options(CLI::App& sub) override {
    sub.add_option("--sweep", sweep_, "the sweep")->required();
    sub.add_option("--x", x_, "a swept parameter, e.g. rps")->required();
    sub.add_option("--y", y_, "a result field, e.g. feed_rate_g_s, alpha_g_per_rev, repose_angle_deg")->required();
    sub.add_option("--dataset", dataset_, "overlay this dataset's measured points (by name)");
    sub.add_option("--out", out_, "FILE.svg or FILE.html (default: SVG on stdout)");
  }
  int run(Session& s) override {
    Connection& c = s.conn;
    v1::GetResultsRequest req;
    req.set_sweep_id(sweep_);
    v1::GetResultsResponse resp;
    if (const auto st = call(c, &v1::DemService::Stub::GetResults, req, resp); !st.ok()) return c.report(st);
    std::optional<v1::Dataset> measured;
    if (!dataset_.empty()) {
      v1::GetDatasetRequest dr;
      dr.set_name(dataset_);
      measured.emplace();
      if (const auto st = call(c, &v1::DemService::Stub::GetDataset, dr, *measured); !st.ok()) return c.report(st);
    }
    auto data = sweep_plot(resp, sweep_, x_, y_, measured ? &*measured : nullptr);
    if (!data.ok()) return usage("plot: " + data.error().to_string());
    const bool html = out_.size() >= 5 && out_.substr(out_.size() - 5) == ".html";
    const std::string text = html ? render_html(*data) : render_svg(*data);
    if (out_.empty()) {
      std::cout << text;
    } else {
      std::ofstream out(out_, std::ios::trunc);
      out << text;
      if (!out) return usage("plot: cannot write " + out_);
      std::cerr << "demctl: wrote " << out_ << "\n";
    }
    for (const auto& n : data->notes) std::cerr << "demctl: plot: " << n << "\n";
    return kExitOk;
  }

 private:
  int64_t sweep_ = 0;
  std::string x_, y_, dataset_, out_;
};

class WhoAmICommand final : public Command {
 public:
  const char* name() const override { return "whoami"; }
  const char* help() const override { return "who the server takes you for: user, role, TLS"; }
  void add_options(CLI::App&) override {}
  int run(Session& s) override {
    Connection& c = s.conn;
    v1::WhoAmIResponse resp;
    if (const auto st = call(c, &v1::DemService::Stub::WhoAmI, v1::WhoAmIRequest{}, resp); !st.ok())
      return c.report(st);
    if (c.format == Format::kJson)
      print_json({{"user", resp.user()}, {"role", resp.role()}, {"tokens_required", resp.tokens_required()},
                  {"tls", resp.tls()}});
    else
      std::cout << "user=" << resp.user() << " role=" << resp.role() << " tls=" << (resp.tls() ? "yes" : "no")
                << " tokens_required=" << (resp.tokens_required() ? "yes" : "no") << "\n";
    return kExitOk;
  }
};

class DeleteCommand final : public Command {
 public:
  const char* name() const override { return "delete"; }
  const char* help() const override {
    return "delete a finished job outside any sweep, with its results and files (admin)";
  }
  void add_options(CLI::App& sub) override { sub.add_option("id", id_)->required(); }
  int run(Session& s) override {
    v1::DeleteJobRequest req;
    req.set_id(id_);
    v1::DeleteJobResponse resp;
    if (const auto st = call(s.conn, &v1::DemService::Stub::DeleteJob, req, resp); !st.ok()) return s.conn.report(st);
    std::cout << id_ << " deleted\n";
    return kExitOk;
  }

 private:
  int64_t id_ = 0;
};

}  // namespace


int watch_job(Connection& c, int64_t id, FILE* out, v1::Job* final_job) {
  const bool tty = isatty(fileno(out)) != 0;
  v1::Job last;
  int last_percent = -1;
  v1::JobState last_state = v1::JOB_STATE_UNSPECIFIED;
  // A stream ends with the job's final state, or early when the server goes away (a restart):
  // the job is stored, so the watch opens a new stream until the server is back.
  const auto started = std::chrono::steady_clock::now();
  double away_since_s = -1;  // the server unreachable since (s after the start); -1: reachable
  for (;;) {
    auto ctx = c.context(false);
    v1::WatchJobRequest req;
    req.set_id(id);
    auto reader = c.stub.WatchJob(ctx.get(), req);
    v1::JobEvent ev;
    while (reader->Read(&ev)) {
      away_since_s = -1;
      const auto& j = ev.job();
      last = j;
      const int percent = static_cast<int>(std::floor(100 * j.progress().fraction()));
      if (tty) {
        constexpr int kBar = 30;
        const int filled = std::clamp(percent * kBar / 100, 0, kBar);
        std::fprintf(out, "\r\033[Kjob %lld %-9s [%s%s] %3d%%  %s  ETA %s", static_cast<long long>(id),
                     server::state_name(j.state()).c_str(), std::string(static_cast<size_t>(filled), '#').c_str(),
                     std::string(static_cast<size_t>(kBar - filled), '.').c_str(), percent,
                     j.progress().phase().c_str(),
                     j.state() == v1::JOB_STATE_RUNNING ? duration_text(j.progress().eta_seconds()).c_str() : "-");
        std::fflush(out);
      } else if (j.state() != last_state || percent != last_percent) {
        std::fprintf(out, "job=%lld state=%s progress=%.3f phase=%s eta_s=%s\n", static_cast<long long>(id),
                     server::state_name(j.state()).c_str(), j.progress().fraction(), j.progress().phase().c_str(),
                     number(std::round(j.progress().eta_seconds())).c_str());
        std::fflush(out);
      }
      last_state = j.state();
      last_percent = percent;
    }
    const auto st = reader->Finish();
    if (st.ok() && server::is_terminal(last.state())) break;
    if (!st.ok() && !server_gone_away(st)) {
      if (tty) std::fprintf(out, "\n");
      return c.report(st);
    }
    // Gone away mid-stream (or a stream that ended before the job did): wait and reconnect.
    const double now_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    if (away_since_s < 0) {
      away_since_s = now_s;
      std::fprintf(stderr, "%sdemctl: job %lld: server unreachable (%s), waiting up to %.0f s for it\n",
                   tty ? "\n" : "", static_cast<long long>(id),
                   st.ok() ? "the stream ended early" : st.error_message().c_str(), kReconnectS);
    } else if (now_s - away_since_s > kReconnectS) {
      return c.report(st.ok() ? grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server did not come back") : st);
    }
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  if (tty) std::fprintf(out, "\n");
  if (!last.error().message().empty() && last.state() != v1::JOB_STATE_SUCCEEDED)
    std::fprintf(stderr, "demctl: job %lld %s: %s\n", static_cast<long long>(id),
                 server::state_name(last.state()).c_str(), last.error().message().c_str());
  if (final_job) *final_job = last;
  return exit_for_state(last.state());
}


int watch_sweep(Connection& c, int64_t sid) {
  const bool tty = isatty(fileno(stderr)) != 0;
  const auto started = std::chrono::steady_clock::now();
  BatchProgress progress;
  int last_done = -1;
  double away_since_s = -1;  // the server unreachable since (s after the start); -1: reachable
  for (;;) {
    std::vector<v1::Job> jobs;
    v1::ListJobsRequest lr;
    lr.set_sweep_id(sid);
    if (const auto lst = list_all_jobs(c.stub, [&c] { return c.context(true); }, lr, jobs); !lst.ok()) {
      // A restart or a dropped connection: the sweep's jobs are stored, so it is waited for.
      const double now_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      const bool gone = server_gone_away(lst);
      if (gone && away_since_s < 0) {
        away_since_s = now_s;
        std::cerr << (tty ? "\n" : "") << "demctl: sweep " << sid << ": server unreachable (" << lst.error_message()
                  << "), waiting up to " << kReconnectS << " s for it\n";
      }
      if (!gone || now_s - away_since_s > kReconnectS) return c.report(lst);
      std::this_thread::sleep_for(std::chrono::seconds(1));
      continue;
    }
    away_since_s = -1;
    if (jobs.empty()) {
      std::cerr << "demctl: no sweep " << sid << " (or it has no jobs)\n";
      return kExitNotFound;
    }
    progress.update(jobs, std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count());
    if (tty) {
      std::cerr << "\r\033[Kdemctl: sweep " << sid << " " << progress.line() << std::flush;
    } else if (progress.done() != last_done) {
      std::cerr << "demctl: sweep " << sid << ": " << progress.line(0) << "\n";
    }
    last_done = progress.done();
    if (progress.done() == progress.total()) break;
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  if (tty) std::cerr << "\n";
  return kExitOk;
}

std::vector<std::unique_ptr<Command>> job_commands() {
  std::vector<std::unique_ptr<Command>> t;
  t.push_back(std::make_unique<SubmitCommand>());
  t.push_back(std::make_unique<SweepCommand>());
  t.push_back(std::make_unique<ListCommand>());
  t.push_back(std::make_unique<ShowCommand>());
  t.push_back(std::make_unique<WatchCommand>());
  t.push_back(std::make_unique<CancelCommand>());
  t.push_back(std::make_unique<ResultsCommand>());
  t.push_back(std::make_unique<WhoAmICommand>());
  t.push_back(std::make_unique<DeleteCommand>());
  t.push_back(std::make_unique<AlphaCommand>());
  t.push_back(std::make_unique<PlotCommand>());
  return t;
}

}  // namespace dem::client
