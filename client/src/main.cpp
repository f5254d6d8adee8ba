// demctl: submit DEM jobs and sweeps to demd, watch them, fetch results and alpha.
// Exit codes (stable, for scripts): see kExit* below and docs/service.md.
#include <grpcpp/grpcpp.h>
#include <sys/stat.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <optional>
#include <iostream>
#include <sstream>
#include <thread>

#include "dem/server/params_text.hpp"
#include "dem/v1/service.grpc.pb.h"
#include "files_command.hpp"
#include "loop_commands.hpp"
#include "recheck.hpp"
#include "emulator_commands.hpp"
#include "cli_checks.hpp"
#include "job_pages.hpp"
#include "plot.hpp"
#include "output.hpp"

namespace {

namespace v1 = dem::v1;
using dem::client::Format;
using dem::client::non_empty;
using dem::client::unsigned_digits;
using nlohmann::json;

constexpr int kExitOk = 0;
constexpr int kExitJobFailed = 1;        // a job (or a job of the sweep) FAILED
constexpr int kExitUsage = 2;            // bad command line or INVALID_ARGUMENT
constexpr int kExitUnreachable = 3;      // UNAVAILABLE / DEADLINE_EXCEEDED
constexpr int kExitNotFound = 4;         // NOT_FOUND
constexpr int kExitBusy = 5;             // RESOURCE_EXHAUSTED (queue full; retry later)
constexpr int kExitCancelled = 6;        // a waited-for job was CANCELLED
constexpr int kExitPrecondition = 7;     // FAILED_PRECONDITION (e.g. alpha of a repose sweep)
constexpr int kExitServerError = 8;      // any other server error
constexpr int kExitUnauthenticated = 9;  // UNAUTHENTICATED: no or bad token (or TLS setup refused)
constexpr int kExitDenied = 10;          // PERMISSION_DENIED: the token's role may not do this
constexpr int kExitExists = 11;          // ALREADY_EXISTS: e.g. a dataset name that is taken

constexpr const char* kDefaultServer = "localhost:50051";
constexpr int kMaxReceiveBytes = 256 * 1024 * 1024;

struct Global {
  std::string server;
  double timeout_s = 30;
  std::string format = "table";
  // Credentials: the token from DEM_TOKEN or from a mode-0600 file; TLS verifies the
  // server against --ca (or the system's roots), optionally with a client certificate.
  std::string token_file;
  std::string token;
  bool tls = false;
  std::string ca, cert, key, server_name;
  Format fmt() const { return format == "csv" ? Format::kCsv : format == "json" ? Format::kJson : Format::kTable; }
};

int exit_for(const grpc::Status& st) {
  switch (st.error_code()) {
    case grpc::StatusCode::OK: return kExitOk;
    case grpc::StatusCode::INVALID_ARGUMENT: return kExitUsage;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED: return kExitUnreachable;
    case grpc::StatusCode::NOT_FOUND: return kExitNotFound;
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return kExitBusy;
    case grpc::StatusCode::FAILED_PRECONDITION: return kExitPrecondition;
    case grpc::StatusCode::CANCELLED: return kExitCancelled;
    case grpc::StatusCode::UNAUTHENTICATED: return kExitUnauthenticated;
    case grpc::StatusCode::PERMISSION_DENIED: return kExitDenied;
    case grpc::StatusCode::ALREADY_EXISTS: return kExitExists;
    default: return kExitServerError;
  }
}

int report(const grpc::Status& st, const Global& g) {
  if (st.error_code() == grpc::StatusCode::UNAVAILABLE || st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED)
    std::cerr << "demctl: cannot reach demd at " << g.server << ": " << st.error_message() << "\n";
  else
    std::cerr << "demctl: " << st.error_message() << "\n";
  return exit_for(st);
}

int exit_for_state(v1::JobState s) {
  if (s == v1::JOB_STATE_FAILED) return kExitJobFailed;
  if (s == v1::JOB_STATE_CANCELLED) return kExitCancelled;
  return kExitOk;
}

bool read_text(const std::string& path, std::string& out, std::string& why) {
  std::ifstream in(path);
  if (!in) {
    why = "cannot read " + path;
    return false;
  }
  std::stringstream ss;
  ss << in.rdbuf();
  out = ss.str();
  return true;
}

// The token from a file that only its owner may read (mode 0600 or 0400), or why not.
bool read_token_file(const std::string& path, std::string& token, std::string& why) {
  struct stat st {};
  if (stat(path.c_str(), &st) != 0) {
    why = "cannot read the token file " + path;
    return false;
  }
  if ((st.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    why = "the token file " + path + " has mode " + mode + "; it must be readable by you alone (chmod 600 " + path +
          ")";
    return false;
  }
  if (!read_text(path, token, why)) return false;
  while (!token.empty() && (token.back() == '\n' || token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.empty()) {
    why = "the token file " + path + " is empty";
    return false;
  }
  return true;
}

bool is_loopback(const std::string& server) {
  for (const char* p : {"localhost:", "127.", "[::1]:", "unix:"})
    if (server.rfind(p, 0) == 0) return true;
  return false;
}

// Channel credentials from the TLS options, or why not.
std::shared_ptr<grpc::ChannelCredentials> channel_credentials(const Global& g, std::string& why) {
  if (!g.tls) return grpc::InsecureChannelCredentials();
  grpc::SslCredentialsOptions opt;
  if (!g.ca.empty() && !read_text(g.ca, opt.pem_root_certs, why)) return nullptr;
  if (g.cert.empty() != g.key.empty()) {
    why = "give both --cert and --key for a client certificate";
    return nullptr;
  }
  if (!g.cert.empty()) {
    if (!read_text(g.cert, opt.pem_cert_chain, why) || !read_text(g.key, opt.pem_private_key, why)) return nullptr;
  }
  return grpc::SslCredentials(opt);
}

class Client {
 public:
  explicit Client(const Global& g, std::shared_ptr<grpc::ChannelCredentials> creds) : g_(g) {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(kMaxReceiveBytes);
    if (g.tls && !g.server_name.empty()) args.SetSslTargetNameOverride(g.server_name);
    stub_ = v1::DemService::NewStub(grpc::CreateCustomChannel(g.server, creds, args));
  }
  std::unique_ptr<grpc::ClientContext> ctx(bool deadline = true) const {
    auto c = std::make_unique<grpc::ClientContext>();
    if (!g_.token.empty()) c->AddMetadata("authorization", "Bearer " + g_.token);
    if (deadline)
      c->set_deadline(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<int64_t>(g_.timeout_s * 1000)));
    return c;
  }
  v1::DemService::Stub& stub() { return *stub_; }

 private:
  const Global& g_;
  std::unique_ptr<v1::DemService::Stub> stub_;
};

void print_json(const json& j) { std::cout << j.dump(2) << "\n"; }


// Follows a job until it ends. On a terminal: one redrawn progress bar with ETA; piped:
// one plain line per state change or per whole percent.
int watch(Client& c, const Global& g, int64_t id, FILE* out, v1::Job* final_job) {
  const bool tty = isatty(fileno(out)) != 0;
  auto ctx = c.ctx(false);
  v1::WatchJobRequest req;
  req.set_id(id);
  auto reader = c.stub().WatchJob(ctx.get(), req);
  v1::JobEvent ev;
  v1::Job last;
  int last_percent = -1;
  v1::JobState last_state = v1::JOB_STATE_UNSPECIFIED;
  while (reader->Read(&ev)) {
    const auto& j = ev.job();
    last = j;
    const int percent = static_cast<int>(std::floor(100 * j.progress().fraction()));
    if (tty) {
      constexpr int kBar = 30;
      const int filled = std::clamp(percent * kBar / 100, 0, kBar);
      std::fprintf(out, "\r\033[Kjob %lld %-9s [%s%s] %3d%%  %s  ETA %s", static_cast<long long>(id),
                   dem::server::state_name(j.state()).c_str(), std::string(static_cast<size_t>(filled), '#').c_str(),
                   std::string(static_cast<size_t>(kBar - filled), '.').c_str(), percent,
                   j.progress().phase().c_str(),
                   j.state() == v1::JOB_STATE_RUNNING ? dem::client::duration_text(j.progress().eta_seconds()).c_str() : "-");
      std::fflush(out);
    } else if (j.state() != last_state || percent != last_percent) {
      std::fprintf(out, "job=%lld state=%s progress=%.3f phase=%s eta_s=%s\n", static_cast<long long>(id),
                   dem::server::state_name(j.state()).c_str(), j.progress().fraction(), j.progress().phase().c_str(),
                   dem::client::number(std::round(j.progress().eta_seconds())).c_str());
      std::fflush(out);
    }
    last_state = j.state();
    last_percent = percent;
  }
  if (tty) std::fprintf(out, "\n");
  const auto st = reader->Finish();
  if (!st.ok()) return report(st, g);
  if (!last.error().message().empty() && last.state() != v1::JOB_STATE_SUCCEEDED)
    std::fprintf(stderr, "demctl: job %lld %s: %s\n", static_cast<long long>(id),
                 dem::server::state_name(last.state()).c_str(), last.error().message().c_str());
  if (final_job) *final_job = last;
  return exit_for_state(last.state());
}

// Stale results are still shown (they are the record), but never silently.
void warn_stale(const v1::GetResultsResponse& resp) {
  int stale = 0;
  for (const auto& e : resp.entries()) stale += e.stale();
  if (stale > 0)
    std::cerr << "demctl: " << stale << " of these results are stale (computed under another physics version than "
              << "the server's; the cache no longer uses them): demctl recheck re-runs a sample to compare\n";
}

int print_results(Client& c, const Global& g, const v1::GetResultsRequest& req, const std::vector<std::string>& axes,
                  bool* any_failed = nullptr, const std::vector<std::string>& columns = {}, bool all = false) {
  v1::GetResultsResponse resp;
  auto ctx = c.ctx();
  const auto st = c.stub().GetResults(ctx.get(), req, &resp);
  if (!st.ok()) return report(st, g);
  if (g.fmt() == Format::kJson)
    print_json(dem::client::results_json(resp));
  else if (g.fmt() == Format::kTable)
    std::cout << dem::client::render(dem::client::readable_results_table(resp, axes, columns, all), g.fmt());
  else
    std::cout << dem::client::render(dem::client::results_table(resp, axes), g.fmt());
  int code = kExitOk;
  for (const auto& e : resp.entries())
    if (e.state() == v1::JOB_STATE_FAILED) code = kExitJobFailed;
  warn_stale(resp);
  if (any_failed) *any_failed = code != kExitOk;
  return code;
}

// Follows a sweep until every job has ended: a redrawn bar with ETA on a terminal; piped,
// a line per change of the done count. Used by `sweep --wait` and `watch --sweep`.
int watch_sweep(Client& c, const Global& g, int64_t sid) {
  const bool tty = isatty(fileno(stderr)) != 0;
  const auto started = std::chrono::steady_clock::now();
  dem::client::BatchProgress progress;
  int last_done = -1;
  for (;;) {
    std::vector<v1::Job> jobs;
    v1::ListJobsRequest lr;
    lr.set_sweep_id(sid);
    if (const auto lst = dem::client::list_all_jobs(c.stub(), [&c] { return c.ctx(); }, lr, jobs); !lst.ok())
      return report(lst, g);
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

// "key=value" -> params; unknown keys are refused locally, naming the key.
bool apply_sets(const std::vector<std::string>& sets, v1::JobSpec& spec) {
  for (const auto& kv : sets) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos) {
      std::cerr << "demctl: --set " << kv << ": expected key=value\n";
      return false;
    }
    if (auto o = dem::server::set_param(*spec.mutable_params(), kv.substr(0, eq), kv.substr(eq + 1),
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

}  // namespace

int main(int argc, char** argv) {
  Global g;
  if (const char* env = std::getenv("DEM_SERVER"); env != nullptr && *env != '\0') g.server = env;
  if (g.server.empty()) g.server = kDefaultServer;

  CLI::App app{"demctl: client of the DEM job service (demd)"};
  app.require_subcommand(1);
  app.fallthrough();
  app.add_option("--server", g.server, "demd address (env DEM_SERVER)")->capture_default_str();
  app.add_option("--timeout", g.timeout_s, "seconds per call")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--format", g.format, "output: table, csv or json")
      ->check(CLI::IsMember({"table", "csv", "json"}))
      ->capture_default_str();
  if (const char* env = std::getenv("DEM_TOKEN_FILE"); env != nullptr) g.token_file = env;
  if (const char* env = std::getenv("DEM_CA"); env != nullptr && *env != '\0') g.ca = env;
  if (const char* env = std::getenv("DEM_CERT"); env != nullptr) g.cert = env;
  if (const char* env = std::getenv("DEM_KEY"); env != nullptr) g.key = env;
  if (const char* env = std::getenv("DEM_TLS"); env != nullptr && std::string(env) == "1") g.tls = true;
  app.add_option("--token-file", g.token_file, "file holding the bearer token, mode 0600 (env DEM_TOKEN_FILE; "
                                               "or the token itself in env DEM_TOKEN)");
  app.add_flag("--tls", g.tls, "use TLS, verifying the server against the system's CAs or --ca (env DEM_TLS=1)");
  app.add_option("--ca", g.ca, "PEM CA that signed the server's certificate; implies --tls (env DEM_CA)");
  app.add_option("--cert", g.cert, "PEM client certificate for mutual TLS (env DEM_CERT)");
  app.add_option("--key", g.key, "PEM key of --cert (env DEM_KEY)");
  app.add_option("--tls-server-name", g.server_name, "name to verify in the server's certificate (default: host of --server)");

  const std::vector<std::string> kinds = {"repose", "short_feeder", "long_feeder"};
  struct SpecOpts {
    std::string kind, preset, tag, owner;
    uint64_t seed = 0;
    double snapshots_every = 0;
    int priority = 0;
    bool rerun = false, wait = false;
    std::vector<std::string> sets;
  };
  SpecOpts so;
  auto add_spec_opts = [&](CLI::App* sub) {
    sub->add_option("kind", so.kind, "repose, short_feeder or long_feeder")->required()->check(CLI::IsMember(kinds));
    sub->add_option("--preset", so.preset, "paper, quick or test (server default: quick)")->check(non_empty());
    sub->add_option("--set", so.sets, "key=value for a Params field of spec.proto (repeatable)");
    sub->add_option("--seed", so.seed, "random seed")->check(unsigned_digits());
    sub->add_option("--tag", so.tag, "free text for the lab");
    sub->add_option("--snapshots", so.snapshots_every,
                    "particle and wall snapshots for ParaView every SECONDS simulated (fetch: demctl files JOB)")
        ->check(CLI::NonNegativeNumber);
    sub->add_option("--owner", so.owner, "who submits (default: $USER)");
    sub->add_option("--priority", so.priority, "higher runs first, -100..100")->check(CLI::Range(-100, 100));
    sub->add_flag("--rerun", so.rerun, "compute again even if an identical result is stored");
    sub->add_flag("--wait", so.wait, "wait for the end and print the results");
  };

  auto* submit = app.add_subcommand("submit", "submit one job");
  add_spec_opts(submit);
  auto* sweep = app.add_subcommand("sweep", "submit a sweep: the cartesian product of --vary axes");
  add_spec_opts(sweep);
  std::vector<std::string> varies;
  int replicates = 1;
  sweep->add_option("--vary", varies, "key=v1,v2,... (repeatable)")->required();
  sweep->add_option("--replicates", replicates, "seeds per point")->check(CLI::Range(1, 100000));

  auto* list = app.add_subcommand("list", "list jobs, newest first");
  std::string f_kind, f_state, f_owner, f_tag, f_since, f_until;
  int64_t f_sweep = 0;
  int f_limit = 50;
  list->add_option("--kind", f_kind)->check(CLI::IsMember(kinds));
  list->add_option("--state", f_state, "queued, running, succeeded, failed, cancelled");
  list->add_option("--sweep", f_sweep);
  list->add_option("--owner", f_owner);
  list->add_option("--tag", f_tag);
  list->add_option("--since", f_since, "created at or after (unix s or YYYY-MM-DD[THH:MM[:SS]] UTC)");
  list->add_option("--until", f_until, "created before");
  list->add_option("--limit", f_limit)->check(CLI::Range(1, 1000))->capture_default_str();
  bool f_stale = false;
  list->add_flag("--stale", f_stale, "only results of another physics version than the server's");

  int64_t id = 0, sweep_id = 0;
  auto* show = app.add_subcommand("show", "one job (or --sweep SID)");
  show->add_option("id", id);
  show->add_option("--sweep", sweep_id);
  auto* watch_cmd = app.add_subcommand("watch", "follow a job's (or with --sweep, a sweep's) progress until it ends");
  int64_t watch_sweep_id = 0;
  auto* watch_id = watch_cmd->add_option("id", id, "the job");
  watch_cmd->add_option("--sweep", watch_sweep_id, "the sweep: one bar with done/running/queued and an ETA")
      ->excludes(watch_id);
  auto* cancel = app.add_subcommand("cancel", "cancel a job (or --sweep SID)");
  cancel->add_option("id", id);
  cancel->add_option("--sweep", sweep_id);
  auto* results = app.add_subcommand("results", "results of a job (or --sweep SID)");
  results->add_option("id", id);
  results->add_option("--sweep", sweep_id);
  bool series = false;
  results->add_flag("--series", series, "include time series (json only)");
  bool summary = false;
  std::vector<std::string> summary_columns;
  results->add_flag("--summary", summary, "with --sweep: one row per point, mean ± standard error over its replicates");
  bool all_columns = false;
  results->add_flag("--all", all_columns, "table: every result field (default: the seed's outputs of the job kind)");
  results->add_option("--columns", summary_columns, "the result fields to show, a,b,c (table default: the seed's outputs; --summary: all)")
      ->delimiter(',');
  dem::client::RecheckOptions recheck_opt;
  auto* recheck = app.add_subcommand(
      "recheck", "re-run a sample of stale results (other physics version) under the current physics; old vs new");
  recheck->add_option("--sweep", recheck_opt.sweep_id, "only this sweep's stale jobs");
  recheck->add_option("--sample", recheck_opt.sample, "jobs re-run, spread evenly over the stale ones")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  recheck->add_option("--columns", recheck_opt.columns, "result fields compared, a,b,c (default: each kind's headline)")
      ->delimiter(',');
  recheck->add_option("--owner", recheck_opt.owner, "who submits the re-runs (default: $USER)");
  recheck->add_flag("--list", recheck_opt.list_only, "list the stale jobs, run nothing");
  auto* whoami = app.add_subcommand("whoami", "who the server takes you for: user, role, TLS");
  auto* del = app.add_subcommand("delete", "delete a finished job outside any sweep, with its results (admin)");
  del->add_option("id", id)->required();
  auto* alpha = app.add_subcommand("alpha", "alpha = X/N of a feeder sweep (line through the origin)");
  alpha->add_option("--sweep", sweep_id)->required();
  double significance = 0.05;
  alpha->add_option("--significance", significance, "of the free-intercept test")->capture_default_str();

  auto* plot = app.add_subcommand("plot", "plot an observable of a sweep against a swept parameter (SVG or HTML)");
  int64_t plot_sweep = 0;
  std::string plot_x, plot_y, plot_dataset, plot_out;
  plot->add_option("--sweep", plot_sweep, "the sweep")->required();
  plot->add_option("--x", plot_x, "a swept parameter, e.g. rps")->required();
  plot->add_option("--y", plot_y, "a result field, e.g. feed_rate_g_s, alpha_g_per_rev, repose_angle_deg")->required();
  plot->add_option("--dataset", plot_dataset, "overlay this dataset's measured points (by name)");
  plot->add_option("--out", plot_out, "FILE.svg or FILE.html (default: SVG on stdout)");

  auto* files_cmd = app.add_subcommand("files", "fetch a job's snapshot files into a folder (resumes a broken transfer)");
  dem::client::FilesOptions files_opt;
  files_cmd->add_option("id", files_opt.job_id, "the job")->required();
  files_cmd->add_option("--out", files_opt.out_dir, "folder (default: job-ID)");
  files_cmd->add_flag("--list", files_opt.list_only, "list the files and their sizes, fetch nothing");

  // Measured data and the loop (docs/loop.md).
  auto* import_cmd = app.add_subcommand("import", "store a measured dataset (CSV, docs/measurements.md) on the server");
  std::string import_file, import_name, import_source, data_owner;
  import_cmd->add_option("file", import_file, "the CSV file")->required();
  import_cmd->add_option("--name", import_name, "dataset name: letters, digits, . _ -")->required();
  import_cmd->add_option("--source", import_source, "where the data came from (default: the file's path)");
  import_cmd->add_option("--owner", data_owner, "who imports (default: $USER)");
  auto* datasets_cmd = app.add_subcommand("datasets", "list the stored datasets");
  int ds_limit = 100;
  datasets_cmd->add_option("--limit", ds_limit)->check(CLI::Range(1, 1000))->capture_default_str();
  auto* dataset_cmd = app.add_subcommand("dataset", "one dataset's measurements (NAME or ID)");
  std::string ds_which;
  bool ds_csv = false;
  dataset_cmd->add_option("dataset", ds_which, "name or id")->required();
  dataset_cmd->add_flag("--csv", ds_csv, "print it in the import format (to edit and re-import)");

  dem::client::DemLoopFlags dem_flags;
  auto add_dem_flags = [&](CLI::App* sub) {
    sub->add_option("--preset", dem_flags.preset, "DEM preset of every run: paper, quick or test")
        ->check(CLI::IsMember({"paper", "quick", "test"}))
        ->capture_default_str();
    sub->add_option("--set", dem_flags.sets, "key=value: a Params field fixed in every run (repeatable)");
    sub->add_option("--owner", dem_flags.owner, "who submits the runs (default: $USER)");
    sub->add_option("--priority", dem_flags.priority, "of the runs, -100..100")->check(CLI::Range(-100, 100));
  };
  auto* loop_cmd = app.add_subcommand(
      "loop", "calibrate the model on a stored dataset, diagnose the residual, try the candidate effects, report");
  std::string loop_dataset;
  dem::loop::RunFlags run_flags;
  loop_cmd->add_option("dataset", loop_dataset, "name or id of a stored dataset")->required();
  add_dem_flags(loop_cmd);
  loop_cmd->add_option("--emulator", dem_flags.emulator,
                       "fit and decide on this stored emulator (demctl emulator list) instead of running the DEM");
  loop_cmd->add_option("--bootstrap", dem_flags.bootstrap, "with --emulator: null datasets of the likelihood-ratio test")
      ->check(CLI::Range(19, 100000))
      ->capture_default_str();
  loop_cmd->add_flag("--confirm", dem_flags.confirm,
                     "with --emulator: run the chosen model on the DEM at its fitted points, emulator vs DEM");
  loop_cmd->add_option("--confirm-runs", dem_flags.confirm_runs, "with --confirm: at most this many DEM runs")
      ->check(CLI::Range(1, 30))
      ->capture_default_str();
  loop_cmd->add_option("--power-datasets", dem_flags.power_datasets,
                       "with --emulator: simulated datasets per power and false-positive estimate")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  dem::loop::add_run_flags(*loop_cmd, run_flags);
  auto* synth_cmd = app.add_subcommand(
      "synth", "make a 'measured' dataset from the DEM with hidden model terms (the truth goes to its own file)");
  dem::loop::SynthFlags synth_flags;
  std::string synth_import;
  dem::loop::add_synth_flags(*synth_cmd, synth_flags);
  add_dem_flags(synth_cmd);
  synth_cmd->add_option("--import", synth_import, "also store the dataset on the server under this name");

  // The emulator of the DEM (docs/loop.md, "The emulator").
  auto* emu = app.add_subcommand("emulator", "an emulator of the DEM: build its design through demd, show, export, import");
  emu->require_subcommand(1);
  dem::client::EmulatorBuildOptions emu_opt;
  std::string emu_which, emu_file, emu_owner;
  auto* emu_build = emu->add_subcommand(
      "build", "run the design (resumable: only runs the database lacks), fit, store on the server, print the error table");
  emu_build->add_option("name", emu_opt.name, "emulator name: letters, digits, . _ -")->required();
  emu_build->add_option("--preset", emu_opt.preset, "DEM preset of every run")
      ->check(CLI::IsMember({"paper", "quick", "test"}))
      ->capture_default_str();
  emu_build->add_option("--inputs", emu_opt.inputs, "design inputs, adhesion_force first (docs/loop.md)")
      ->delimiter(',')
      ->capture_default_str();
  emu_build->add_option("--experiments", emu_opt.experiments, "repose, short_feeder, long_feeder")
      ->delimiter(',')
      ->capture_default_str();
  emu_build->add_option("--points", emu_opt.points, "Halton points (a larger design extends a smaller one)")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  emu_build->add_option("--seeds", emu_opt.seeds, "replicate seeds of every point")
      ->delimiter(',')
      ->check(unsigned_digits())
      ->capture_default_str();
  emu_build->add_option("--set", emu_opt.sets, "key=value: a Params field fixed in every run (repeatable)");
  emu_build->add_option("--owner", emu_opt.owner, "who submits (default: $USER)");
  emu_build->add_option("--priority", emu_opt.priority, "of the runs, -100..100")->check(CLI::Range(-100, 100));
  emu_build->add_option("--out", emu_opt.out, "also write the emulator file here");
  bool emu_no_wait = false, emu_no_submit = false;
  emu_build->add_flag("--no-wait", emu_no_wait, "submit what is missing, store what is done, return");
  emu_build->add_flag("--collect-only", emu_no_submit, "submit nothing: store what the database holds now");
  auto* emu_show = emu->add_subcommand("show", "design, runs and leave-one-out error table of an emulator");
  emu_show->add_option("emulator", emu_which, "a stored emulator's name, or a file (path with / or .json)")->required();
  auto* emu_export = emu->add_subcommand("export", "write a stored emulator's file");
  emu_export->add_option("name", emu_which)->required();
  emu_export->add_option("file", emu_file)->required();
  auto* emu_import = emu->add_subcommand("import", "store an emulator file on the server (under the name it holds)");
  emu_import->add_option("file", emu_file)->required();
  emu_import->add_option("--owner", emu_owner, "who stores it (default: $USER)");
  auto* emu_list = emu->add_subcommand("list", "the stored emulators");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? kExitOk : kExitUsage;
  }

  if (!g.ca.empty() || !g.cert.empty()) g.tls = true;
  if (!g.token_file.empty()) {
    std::string why;
    if (!read_token_file(g.token_file, g.token, why)) {
      std::cerr << "demctl: " << why << "\n";
      return kExitUsage;
    }
  } else if (const char* env = std::getenv("DEM_TOKEN"); env != nullptr && *env != '\0') {
    g.token = env;
  }
  for (const char c : g.token) {
    if (c < 0x21 || c > 0x7e) {
      std::cerr << "demctl: the token contains spaces or other characters a header cannot carry; "
                   "check DEM_TOKEN / the token file\n";
      return kExitUsage;
    }
  }
  if (!g.token.empty() && !g.tls && !is_loopback(g.server))
    std::cerr << "demctl: warning: sending the token to " << g.server << " without TLS (use --tls / --ca)\n";
  std::string why;
  auto creds = channel_credentials(g, why);
  if (!creds) {
    std::cerr << "demctl: " << why << "\n";
    return kExitUsage;
  }
  Client c(g, creds);
  const Format fmt = g.fmt();

  if (*import_cmd || *datasets_cmd || *dataset_cmd || *loop_cmd || *synth_cmd || *recheck || *emu || *files_cmd) {
    dem::client::Connection conn{c.stub(), [&c](bool deadline) { return c.ctx(deadline); },
                                 [&g](const grpc::Status& st) { return report(st, g); }, g.server, fmt};
    std::string owner = *import_cmd ? data_owner
                        : *recheck  ? recheck_opt.owner
                        : *emu_build ? emu_opt.owner
                        : *emu_import ? emu_owner
                                      : dem_flags.owner;
    if (owner.empty() && g.token.empty())
      if (const char* u = std::getenv("USER")) owner = u;
    dem_flags.owner = owner;
    std::string cmdline;
    for (int i = 0; i < argc; ++i) cmdline += (i ? " " : "") + std::string(argv[i]);
    if (*files_cmd) return dem::client::files_command(conn, files_opt);
    if (*emu) {
      if (*emu_build) {
        emu_opt.owner = owner;
        emu_opt.wait = !emu_no_wait && !emu_no_submit;  // collecting only: what is there now
        emu_opt.submit = !emu_no_submit;
        emu_opt.command = cmdline;
        return dem::client::emulator_build(conn, emu_opt);
      }
      if (*emu_show) return dem::client::emulator_show(conn, emu_which);
      if (*emu_export) return dem::client::emulator_export(conn, emu_which, emu_file);
      if (*emu_import) return dem::client::emulator_import(conn, emu_file, owner);
      if (*emu_list) return dem::client::emulator_list(conn);
    }
    if (*recheck) {
      recheck_opt.owner = owner;
      return dem::client::recheck_command(conn, recheck_opt);
    }
    if (*import_cmd) return dem::client::import_dataset(conn, import_file, import_name, import_source, owner);
    if (*datasets_cmd) return dem::client::list_datasets(conn, ds_limit);
    if (*dataset_cmd) return dem::client::show_dataset(conn, ds_which, ds_csv);
    if (*loop_cmd) return dem::client::run_loop_command(conn, loop_dataset, dem_flags, run_flags, cmdline);
    return dem::client::synth_command(conn, synth_flags, dem_flags, synth_import, cmdline);
  }

  if (*whoami) {
    v1::WhoAmIResponse resp;
    auto ctx = c.ctx();
    const auto st = c.stub().WhoAmI(ctx.get(), v1::WhoAmIRequest{}, &resp);
    if (!st.ok()) return report(st, g);
    if (fmt == Format::kJson)
      print_json({{"user", resp.user()}, {"role", resp.role()}, {"tokens_required", resp.tokens_required()},
                  {"tls", resp.tls()}});
    else
      std::cout << "user=" << resp.user() << " role=" << resp.role() << " tls=" << (resp.tls() ? "yes" : "no")
                << " tokens_required=" << (resp.tokens_required() ? "yes" : "no") << "\n";
    return kExitOk;
  }

  if (*del) {
    v1::DeleteJobRequest req;
    req.set_id(id);
    v1::DeleteJobResponse resp;
    auto ctx = c.ctx();
    const auto st = c.stub().DeleteJob(ctx.get(), req, &resp);
    if (!st.ok()) return report(st, g);
    std::cout << id << " deleted\n";
    return kExitOk;
  }

  if (*submit || *sweep) {
    v1::JobSpec spec;
    spec.set_kind(*dem::server::parse_kind(so.kind));
    spec.set_preset(so.preset);
    spec.set_seed(so.seed);
    spec.set_tag(so.tag);
    if (so.snapshots_every > 0) spec.mutable_snapshots()->set_every_s(so.snapshots_every);
    if (!apply_sets(so.sets, spec)) return kExitUsage;
    std::string owner = so.owner;
    // With a token the server knows who we are; without one, say who submits.
    if (owner.empty() && g.token.empty())
      if (const char* u = std::getenv("USER")) owner = u;

    if (*submit) {
      v1::SubmitJobRequest req;
      *req.mutable_spec() = spec;
      req.set_priority(so.priority);
      req.set_owner(owner);
      req.set_rerun(so.rerun);
      v1::SubmitJobResponse resp;
      auto ctx = c.ctx();
      const auto st = c.stub().SubmitJob(ctx.get(), req, &resp);
      if (!st.ok()) return report(st, g);
      const int64_t jid = resp.job().id();
      if (!so.wait) {
        if (fmt == Format::kJson)
          print_json({{"job_id", jid}, {"cached", resp.cached()}, {"job", dem::client::job_json(resp.job())}});
        else
          std::cout << jid << "\n";
        return kExitOk;
      }
      std::cerr << "demctl: job " << jid << (resp.cached() ? " (answered from the database)" : "") << "\n";
      v1::Job final_job;
      const int rc = watch(c, g, jid, stderr, &final_job);
      if (rc == kExitUnreachable || rc == kExitNotFound || rc == kExitServerError) return rc;
      v1::GetResultsRequest rr;
      rr.set_job_id(jid);
      const int prc = print_results(c, g, rr, {});
      return rc != kExitOk ? rc : prc;
    }

    v1::SubmitSweepRequest req;
    *req.mutable_base() = spec;
    std::vector<std::string> axis_order;
    for (const auto& v : varies) {
      const auto eq = v.find('=');
      if (eq == std::string::npos || eq == 0) {
        std::cerr << "demctl: --vary " << v << ": expected key=v1,v2,...\n";
        return kExitUsage;
      }
      auto* axis = req.add_axes();
      axis->set_param(v.substr(0, eq));
      axis_order.push_back(axis->param());
      if (!dem::server::is_param(axis->param())) {
        std::cerr << "demctl: --vary " << axis->param() << ": unknown parameter \"" << axis->param()
                  << "\" (the names are the Params fields of spec.proto)\n";
        return kExitUsage;
      }
      std::stringstream ss(v.substr(eq + 1));
      std::string item;
      while (std::getline(ss, item, ',')) axis->add_values(item);
    }
    req.set_replicates(replicates);
    req.set_priority(so.priority);
    req.set_owner(owner);
    req.set_rerun(so.rerun);
    v1::SubmitSweepResponse resp;
    auto ctx = c.ctx();
    const auto st = c.stub().SubmitSweep(ctx.get(), req, &resp);
    if (!st.ok()) return report(st, g);
    const int64_t sid = resp.sweep().id();
    if (!so.wait) {
      if (fmt == Format::kJson)
        print_json({{"sweep_id", sid}, {"job_ids", resp.job_ids()}, {"cached_count", resp.cached_count()}});
      else
        std::cout << sid << "\n";
      return kExitOk;
    }
    std::cerr << "demctl: sweep " << sid << ": " << resp.job_ids_size() << " jobs (" << resp.cached_count()
              << " from the database)\n";
    if (const int rc = watch_sweep(c, g, sid); rc != kExitOk) return rc;
    v1::GetResultsRequest rr;
    rr.set_sweep_id(sid);
    return print_results(c, g, rr, axis_order);
  }

  if (*list) {
    v1::ListJobsRequest req;
    if (!f_kind.empty()) req.set_kind(*dem::server::parse_kind(f_kind));
    if (!f_state.empty()) {
      auto s = dem::server::parse_state(f_state);
      if (!s.ok()) {
        std::cerr << "demctl: --state: " << s.error().message << "\n";
        return kExitUsage;
      }
      req.set_state(*s);
    }
    req.set_sweep_id(f_sweep);
    req.set_owner(f_owner);
    req.set_tag(f_tag);
    int64_t t = 0;
    if (!f_since.empty()) {
      if (!parse_time_ms(f_since, t)) return std::cerr << "demctl: --since: cannot parse " << f_since << "\n", kExitUsage;
      req.set_created_after_unix_ms(t);
    }
    if (!f_until.empty()) {
      if (!parse_time_ms(f_until, t)) return std::cerr << "demctl: --until: cannot parse " << f_until << "\n", kExitUsage;
      req.set_created_before_unix_ms(t);
    }
    req.set_page_size(f_limit);
    req.set_stale_only(f_stale);
    v1::ListJobsResponse resp;
    auto ctx = c.ctx();
    const auto st = c.stub().ListJobs(ctx.get(), req, &resp);
    if (!st.ok()) return report(st, g);
    if (fmt == Format::kJson) {
      json arr = json::array();
      for (const auto& j : resp.jobs()) arr.push_back(dem::client::job_json(j));
      print_json({{"jobs", arr}, {"next_page_token", resp.next_page_token()}});
    } else {
      std::cout << dem::client::render(dem::client::jobs_table({resp.jobs().begin(), resp.jobs().end()}), fmt);
    }
    return kExitOk;
  }

  if (*show) {
    if ((id == 0) == (sweep_id == 0)) return std::cerr << "demctl: show: give ID or --sweep SID\n", kExitUsage;
    if (sweep_id != 0) {
      v1::GetSweepRequest req;
      req.set_id(sweep_id);
      v1::Sweep s;
      auto ctx = c.ctx();
      const auto st = c.stub().GetSweep(ctx.get(), req, &s);
      if (!st.ok()) return report(st, g);
      if (fmt == Format::kJson) {
        print_json(dem::client::sweep_json(s));
      } else {
        dem::client::Table t{{"sweep", "kind", "jobs", "done", "states"}, {}};
        std::string states;
        for (const auto& [k, v] : std::map<std::string, int>(s.state_counts().begin(), s.state_counts().end()))
          states += (states.empty() ? "" : " ") + k + "=" + std::to_string(v);
        t.rows.push_back({std::to_string(s.id()), dem::server::kind_name(s.kind()), std::to_string(s.job_count()),
                          s.done() ? "yes" : "no", states});
        std::cout << dem::client::render(t, fmt);
      }
      return kExitOk;
    }
    v1::GetJobRequest req;
    req.set_id(id);
    v1::Job job;
    auto ctx = c.ctx();
    const auto st = c.stub().GetJob(ctx.get(), req, &job);
    if (!st.ok()) return report(st, g);
    if (fmt == Format::kJson) {
      print_json(dem::client::job_json(job));
    } else {
      std::cout << dem::client::render(dem::client::jobs_table({job}), fmt);
      if (!job.error().message().empty()) std::cout << "error: " << job.error().message() << "\n";
    }
    return kExitOk;
  }

  if (*watch_cmd) {
    if (watch_sweep_id > 0) return watch_sweep(c, g, watch_sweep_id);
    if (id <= 0) {
      std::cerr << "demctl: watch: give a job id or --sweep N\n";
      return kExitUsage;
    }
    return watch(c, g, id, stdout, nullptr);
  }

  if (*cancel) {
    if ((id == 0) == (sweep_id == 0)) return std::cerr << "demctl: cancel: give ID or --sweep SID\n", kExitUsage;
    grpc::Status st;
    auto ctx = c.ctx();
    if (sweep_id != 0) {
      v1::CancelSweepRequest req;
      req.set_id(sweep_id);
      v1::Sweep s;
      st = c.stub().CancelSweep(ctx.get(), req, &s);
      if (st.ok()) std::cout << (fmt == Format::kJson ? dem::client::sweep_json(s).dump(2) : std::to_string(s.id())) << "\n";
    } else {
      v1::CancelJobRequest req;
      req.set_id(id);
      v1::Job job;
      st = c.stub().CancelJob(ctx.get(), req, &job);
      if (st.ok())
        std::cout << (fmt == Format::kJson ? dem::client::job_json(job).dump(2)
                                           : std::to_string(job.id()) + " " + dem::server::state_name(job.state()))
                  << "\n";
    }
    return st.ok() ? kExitOk : report(st, g);
  }

  if (*results) {
    if ((id == 0) == (sweep_id == 0)) return std::cerr << "demctl: results: give ID or --sweep SID\n", kExitUsage;
    v1::GetResultsRequest req;
    if (sweep_id != 0)
      req.set_sweep_id(sweep_id);
    else
      req.set_job_id(id);
    req.set_include_series(series);
    std::vector<std::string> axes;
    if (sweep_id != 0) {
      v1::GetSweepRequest gr;
      gr.set_id(sweep_id);
      v1::Sweep s;
      auto ctx = c.ctx();
      if (c.stub().GetSweep(ctx.get(), gr, &s).ok())
        for (const auto& a : s.axes()) axes.push_back(a.param());
    }
    if (summary) {
      if (sweep_id == 0) return std::cerr << "demctl: results: --summary needs --sweep SID\n", kExitUsage;
      v1::GetResultsResponse resp;
      auto ctx = c.ctx();
      const auto st = c.stub().GetResults(ctx.get(), req, &resp);
      if (!st.ok()) return report(st, g);
      warn_stale(resp);
      const bool human = g.fmt() == Format::kTable;
      const auto table = dem::client::summary_table(resp, axes, summary_columns, human);
      if (g.fmt() == Format::kJson) {
        nlohmann::json rows = nlohmann::json::array();
        for (const auto& row : table.rows) {
          nlohmann::json o;
          for (std::size_t k = 0; k < row.size() && k < table.header.size(); ++k) {
            char* end = nullptr;
            const double v = std::strtod(row[k].c_str(), &end);
            if (!row[k].empty() && end && *end == '\0') o[table.header[k]] = dem::client::json_number(v);
            else o[table.header[k]] = row[k];
          }
          rows.push_back(o);
        }
        print_json(rows);
      } else {
        std::cout << dem::client::render(table, g.fmt());
      }
      return kExitOk;
    }
    return print_results(c, g, req, axes, nullptr, summary_columns, all_columns);
  }

  if (*plot) {
    v1::GetResultsRequest req;
    req.set_sweep_id(plot_sweep);
    v1::GetResultsResponse resp;
    auto ctx = c.ctx();
    if (const auto st = c.stub().GetResults(ctx.get(), req, &resp); !st.ok()) return report(st, g);
    std::optional<v1::Dataset> measured;
    if (!plot_dataset.empty()) {
      v1::GetDatasetRequest dr;
      dr.set_name(plot_dataset);
      measured.emplace();
      auto dctx = c.ctx();
      if (const auto st = c.stub().GetDataset(dctx.get(), dr, &*measured); !st.ok()) return report(st, g);
    }
    auto data = dem::client::sweep_plot(resp, plot_sweep, plot_x, plot_y, measured ? &*measured : nullptr);
    if (!data.ok()) {
      std::cerr << "demctl: plot: " << data.error().to_string() << "\n";
      return kExitUsage;
    }
    const bool html = plot_out.size() >= 5 && plot_out.substr(plot_out.size() - 5) == ".html";
    const std::string text = html ? dem::client::render_html(*data) : dem::client::render_svg(*data);
    if (plot_out.empty()) {
      std::cout << text;
    } else {
      std::ofstream out(plot_out, std::ios::trunc);
      out << text;
      if (!out) {
        std::cerr << "demctl: plot: cannot write " << plot_out << "\n";
        return kExitUsage;
      }
      std::cerr << "demctl: wrote " << plot_out << "\n";
    }
    for (const auto& n : data->notes) std::cerr << "demctl: plot: " << n << "\n";
    return kExitOk;
  }

  if (*alpha) {
    v1::FitAlphaRequest req;
    req.set_sweep_id(sweep_id);
    req.set_significance(significance);
    v1::FitAlphaResponse resp;
    auto ctx = c.ctx();
    const auto st = c.stub().FitAlpha(ctx.get(), req, &resp);
    if (!st.ok()) return report(st, g);
    if (fmt == Format::kJson)
      print_json(dem::client::alpha_json(resp));
    else
      std::cout << dem::client::render(dem::client::alpha_table(resp), fmt);
    return kExitOk;
  }
  return kExitUsage;
}
