#include "dem/server/slurm_executor.hpp"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "dem/server/log.hpp"
#include "dem/server/params_text.hpp"
#include "subprocess.hpp"

namespace dem::server {
namespace {

namespace fs = std::filesystem;

constexpr auto kSlice = std::chrono::milliseconds(50);  // cancel/detach are seen this fast
constexpr double kCancelWaitS = 30;                     // for Slurm to confirm a scancel
constexpr size_t kTailChars = 600;                      // of stderr in a failure message

// Single-quoted for sh: 'it'\''s'.
std::string sh_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'')
      out += "'\\''";
    else
      out += c;
  }
  return out + "'";
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p);
  if (!in) return {};
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string trim(std::string s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

// The last kTailChars of a text, whole lines, on one line.
std::string tail(const std::string& text) {
  std::string t = trim(text);
  if (t.size() > kTailChars) {
    t = t.substr(t.size() - kTailChars);
    if (const auto nl = t.find('\n'); nl != std::string::npos) t = t.substr(nl + 1);
  }
  for (char& c : t)
    if (c == '\n' || c == '\r') c = ' ';
  return t;
}

bool transient_slurm_error(const ProcessResult& r) {
  if (r.timed_out) return true;
  for (const char* m : {"Unable to contact slurm controller", "Socket timed out", "temporarily unable",
                        "Resource temporarily unavailable", "Connection refused", "Zero Bytes were transmitted"})
    if (r.err.find(m) != std::string::npos) return true;
  return false;
}

Error job_error(std::string message) { return Error{Error::Code::kInternal, "", std::move(message)}; }

class SlurmExecutor final : public JobExecutor {
 public:
  SlurmExecutor(std::unique_ptr<JobExecutor> local, SlurmConfig config)
      : local_(std::move(local)), c_(std::move(config)) {}

  Result<v1::JobSpec> resolve(const v1::JobSpec& spec) override { return local_->resolve(spec); }
  Result<jobs::CostEstimate> estimate_cost(const v1::JobSpec& resolved) override {
    return local_->estimate_cost(resolved);
  }
  std::string spec_hash(const v1::JobSpec& resolved) override { return local_->spec_hash(resolved); }
  std::string code_version() override { return local_->code_version(); }
  std::string physics_version() override { return local_->physics_version(); }

  Result<v1::JobResult> run(const v1::JobSpec&, const jobs::RunControl&) override {
    return job_error("the Slurm executor runs jobs through run_job (it needs the job id)");
  }

  Result<v1::JobResult> run_job(const v1::JobSpec& resolved, const jobs::RunControl& control,
                                const RunContext& ctx) override;

  void release(int64_t job_id) override {
    std::error_code ec;
    fs::remove_all(job_dir(job_id), ec);
    if (ec) log_line("job " + std::to_string(job_id) + ": could not remove " + job_dir(job_id).string() + ": " + ec.message());
  }

  std::vector<int64_t> kept_jobs() override {
    std::vector<int64_t> ids;
    std::error_code ec;
    for (fs::directory_iterator it(c_.work_dir, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (name.rfind("job-", 0) != 0 || name.size() == 4 || name.size() > 22) continue;
      if (name.find_first_not_of("0123456789", 4) != std::string::npos) continue;
      if (!it->is_directory(ec)) continue;
      ids.push_back(std::stoll(name.substr(4)));
    }
    std::sort(ids.begin(), ids.end());
    return ids;
  }

  void cancel_detached(int64_t job_id, const std::string& cluster_job_id) override {
    const auto r = slurm({"scancel", cluster_job_id});
    log_line("job " + std::to_string(job_id) + ": scancel " + cluster_job_id +
             (r.exit_code == 0 ? "" : " failed: " + tail(r.err)));
  }

  std::string describe() override {
    std::string d = "slurm (demrun " + c_.demrun + ", work dir " + c_.work_dir;
    if (!c_.partition.empty()) d += ", partition " + c_.partition;
    if (!c_.account.empty()) d += ", account " + c_.account;
    if (!c_.time_limit.empty()) d += ", time limit " + c_.time_limit;
    return d + ", " + std::to_string(c_.cpus_per_job) + " cpu(s) per job)";
  }

 private:
  ProcessResult slurm(std::vector<std::string> argv) const {
    if (!c_.bin_dir.empty()) argv[0] = (fs::path(c_.bin_dir) / argv[0]).string();
    return run_process(argv, c_.command_timeout_s);
  }

  fs::path job_dir(int64_t id) const { return fs::path(c_.work_dir) / ("job-" + std::to_string(id)); }

  // Sleeps one poll interval; false when cancel or detach was set meanwhile.
  static bool nap(double seconds, const jobs::RunControl& control, const RunContext& ctx) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < end) {
      if ((control.cancel && control.cancel->load()) || (ctx.detach && ctx.detach->load())) return false;
      std::this_thread::sleep_for(kSlice);
    }
    return true;
  }

  // Writes spec.json and job.sh; "" or why not.
  std::string prepare(const fs::path& dir, const v1::JobSpec& resolved, int64_t id, int attempt,
                      const std::string& snapshot_dir) const {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) return "cannot create " + dir.string() + ": " + ec.message();
    std::string spec_json;
    google::protobuf::util::JsonPrintOptions opt;
    opt.preserve_proto_field_names = true;
    if (!google::protobuf::util::MessageToJsonString(resolved, &spec_json, opt).ok())
      return "cannot write the spec as JSON";
    {
      std::ofstream out(dir / "spec.json", std::ios::trunc);
      out << spec_json << "\n";
      if (!out) return "cannot write " + (dir / "spec.json").string();
    }
    std::ofstream sh(dir / "job.sh", std::ios::trunc);
    sh << "#!/bin/sh\n"
       << "# Written by demd for job " << id << " (attempt " << attempt << "). stdout of demrun is the\n"
       << "# JobResult JSON; the exit status goes to exit-$SLURM_JOB_ID so that demd can read the\n"
       << "# outcome even after Slurm has forgotten the job. A job Slurm requeues (node failure)\n"
       << "# resumes from its checkpoint.\n"
       << "cd " << sh_quote(dir.string()) << " || exit 111\n"
       << "export OMP_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-" << c_.cpus_per_job << "}\"\n"
       << sh_quote(c_.demrun) << " " << sh_quote(kind_name(resolved.kind()))
       << " --spec spec.json --json --checkpoint checkpoint.ckpt"
       << (snapshot_dir.empty() ? std::string() : " --vtk-dir " + sh_quote(snapshot_dir))
       << " > \"result-$SLURM_JOB_ID.part\" 2> \"stderr-$SLURM_JOB_ID.txt\"\n"
       << "rc=$?\n"
       << "if [ \"$rc\" -eq 0 ]; then mv \"result-$SLURM_JOB_ID.part\" \"result-$SLURM_JOB_ID.json\"; fi\n"
       << "echo \"$rc\" > \"exit-$SLURM_JOB_ID\"\n"
       << "exit \"$rc\"\n";
    if (!sh) return "cannot write " + (dir / "job.sh").string();
    fs::permissions(dir / "job.sh", fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec, ec);
    return {};
  }

  std::vector<std::string> sbatch_argv(const fs::path& dir, int64_t id) const {
    std::vector<std::string> a = {"sbatch", "--parsable", "--job-name=" + c_.job_name_prefix + "-" + std::to_string(id),
                                  "--chdir=" + dir.string(), "--output=" + (dir / "slurm-%j.out").string(),
                                  "--cpus-per-task=" + std::to_string(c_.cpus_per_job)};
    if (!c_.partition.empty()) a.push_back("--partition=" + c_.partition);
    if (!c_.account.empty()) a.push_back("--account=" + c_.account);
    if (!c_.time_limit.empty()) a.push_back("--time=" + c_.time_limit);
    if (!c_.memory.empty()) a.push_back("--mem=" + c_.memory);
    for (const auto& extra : c_.sbatch_args) a.push_back(extra);
    a.push_back((dir / "job.sh").string());
    return a;
  }

  // The outcome from the files the batch script leaves, once Slurm has forgotten the job.
  SlurmOutcome outcome_from_files(const fs::path& dir, const std::string& sid) const {
    const std::string rc = trim(read_file(dir / ("exit-" + sid)));
    if (rc.empty()) {
      return {true, v1::JOB_STATE_FAILED,
              "Slurm no longer knows job " + sid +
                  " and it left no exit status (purged after MinJobAge, or lost with its node)"};
    }
    if (rc == "0") return {true, v1::JOB_STATE_SUCCEEDED, ""};
    return {true, v1::JOB_STATE_FAILED, "Slurm job " + sid + ": demrun exited with status " + rc};
  }

  // Why demrun failed, from its stderr (its last "error" line, else its last line), or
  // Slurm's own output when demrun never ran.
  std::string failure_detail(const fs::path& dir, const std::string& sid) const {
    std::string t = last_error_line(read_file(dir / ("stderr-" + sid + ".txt")));
    if (t.empty()) t = tail(read_file(dir / ("slurm-" + sid + ".out")));
    return t.empty() ? "" : ": " + t;
  }

  static std::string last_error_line(const std::string& text) {
    std::istringstream in(text);
    std::string line, last, last_error;
    while (std::getline(in, line)) {
      line = trim(line);
      if (line.empty()) continue;
      last = line;
      if (line.find("error") != std::string::npos) last_error = line;
    }
    return tail(last_error.empty() ? last : last_error);
  }

  // demrun's progress lines on stderr ("[ 45.0%] steady t = ..."): the newest one.
  static bool read_progress(const fs::path& file, double& fraction, std::string& phase) {
    std::ifstream in(file, std::ios::binary | std::ios::ate);
    if (!in) return false;
    const std::streamoff size = in.tellg();
    const std::streamoff from = std::max<std::streamoff>(0, size - 4096);
    in.seekg(from);
    std::string chunk(static_cast<size_t>(size - from), '\0');
    in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
    std::istringstream lines(chunk);
    std::string line;
    bool found = false;
    while (std::getline(lines, line)) {
      double pct = 0;
      char word[64] = {};
      if (std::sscanf(line.c_str(), " [%lf%%] %63s", &pct, word) == 2 && pct >= 0 && pct <= 100) {
        fraction = pct / 100;
        phase = word;
        found = true;
      }
    }
    return found;
  }

  std::unique_ptr<JobExecutor> local_;
  const SlurmConfig c_;
};

Result<v1::JobResult> SlurmExecutor::run_job(const v1::JobSpec& resolved, const jobs::RunControl& control,
                                             const RunContext& ctx) {
  const fs::path dir = job_dir(ctx.job_id);
  const std::string tag = "job " + std::to_string(ctx.job_id) + ": ";
  const auto cancelled = [&] { return control.cancel && control.cancel->load(); };
  const auto detached = [&] { return ctx.detach && ctx.detach->load(); };
  auto report = [&](const std::string& phase, double fraction = 0) {
    if (!control.on_progress) return;
    jobs::Progress p;
    p.eta_seconds = -1;
    p.fraction = fraction;
    p.phase = phase;
    control.on_progress(p);
  };

  std::string sid = ctx.cluster_job_id;
  if (sid.empty()) {
    if (const auto why = prepare(dir, resolved, ctx.job_id, ctx.attempt, control.vtk_dir); !why.empty()) return job_error(why);
    bool logged = false;
    for (;;) {
      if (detached() || cancelled()) return Error{Error::Code::kCancelled, "", "cancelled before it reached Slurm"};
      const auto r = slurm(sbatch_argv(dir, ctx.job_id));
      if (r.exit_code == 0) {
        sid = trim(r.out.substr(0, r.out.find(';')));
        if (!sid.empty()) break;
        return job_error("sbatch printed no job id: " + tail(r.out));
      }
      if (!transient_slurm_error(r)) return job_error("sbatch refused the job: " + tail(r.err));
      if (!logged) log_line(tag + "sbatch cannot reach Slurm, will keep trying: " + tail(r.err));
      logged = true;
      report("waiting for the Slurm controller");
      if (!nap(std::max(5.0, c_.poll_interval_s), control, ctx)) continue;
    }
    if (ctx.on_cluster_job_id) ctx.on_cluster_job_id(sid);
  }

  std::string last_phase;
  double last_fraction = -1;
  bool unreachable_logged = false;
  SlurmOutcome outcome;
  for (;;) {
    if (detached()) return Error{Error::Code::kCancelled, "", "demd stopped following Slurm job " + sid};
    if (cancelled()) {
      const auto r = slurm({"scancel", sid});
      if (r.exit_code != 0) log_line(tag + "scancel " + sid + " failed: " + tail(r.err));
      // Wait for Slurm to confirm, so that the job's CPUs are free when we say CANCELLED.
      const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(kCancelWaitS);
      while (std::chrono::steady_clock::now() < end && !detached()) {
        const auto q = slurm({"scontrol", "show", "job", "-o", sid});
        if (q.exit_code != 0 || map_slurm_state(sid, parse_scontrol_job(q.out)).done) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
      }
      std::error_code ec;
      fs::remove_all(dir, ec);
      return Error{Error::Code::kCancelled, "", "scancel " + sid};
    }
    const auto q = slurm({"scontrol", "show", "job", "-o", sid});
    if (q.exit_code == 0) {
      unreachable_logged = false;
      const auto info = parse_scontrol_job(q.out);
      outcome = map_slurm_state(sid, info);
      if (outcome.done) break;
      std::string phase = "slurm " + info.state;
      if (info.state == "PENDING" && !info.reason.empty() && info.reason != "None") phase += " (" + info.reason + ")";
      if (info.state == "RUNNING" && !info.node_list.empty()) phase += " on " + info.node_list;
      double fraction = 0;
      std::string run_phase;
      if (info.state == "RUNNING" && read_progress(dir / ("stderr-" + sid + ".txt"), fraction, run_phase)) {
        phase += ": " + run_phase;
      }
      if (phase != last_phase || fraction != last_fraction) report(phase, fraction);
      last_phase = phase;
      last_fraction = fraction;
    } else if (q.err.find("Invalid job id") != std::string::npos) {
      outcome = outcome_from_files(dir, sid);
      break;
    } else if (!unreachable_logged) {
      log_line(tag + "scontrol cannot tell the state of Slurm job " + sid + ", will keep asking: " + tail(q.err));
      unreachable_logged = true;
    }
    nap(c_.poll_interval_s, control, ctx);
  }

  std::error_code ec;
  if (outcome.state == v1::JOB_STATE_CANCELLED) {
    fs::remove_all(dir, ec);
    return Error{Error::Code::kCancelled, "", outcome.message};
  }
  if (outcome.state == v1::JOB_STATE_FAILED)
    return job_error(outcome.message + failure_detail(dir, sid) + " (files in " + dir.string() + ")");

  const fs::path result_file = dir / ("result-" + sid + ".json");
  const std::string text = read_file(result_file);
  v1::JobResult result;
  google::protobuf::util::JsonParseOptions popt;
  popt.ignore_unknown_fields = true;
  if (text.empty() || !google::protobuf::util::JsonStringToMessage(text, &result, popt).ok()) {
    return job_error("Slurm job " + sid + " completed but " + result_file.string() +
                     (text.empty() ? " is missing or empty" : " is not a JobResult in JSON"));
  }
  // A result of other physics would be stored under this server's cache key: refused.
  if (result.provenance().physics_version() != physics_version()) {
    return job_error("demrun on the cluster computes physics version \"" + result.provenance().physics_version() +
                     "\", demd has \"" + physics_version() + "\"; install the same build on both");
  }
  const std::string expected = code_version();
  if (!result.provenance().code_version().empty() && result.provenance().code_version() != expected) {
    log_line(tag + "demrun on the cluster reports code version " + result.provenance().code_version() +
             ", demd has " + expected + "; install the same build on both");
  }
  // The job folder (with the result file) stays until the result is stored: release().
  return result;
}

}  // namespace

SlurmJobInfo parse_scontrol_job(const std::string& line) {
  SlurmJobInfo info;
  std::istringstream in(line);
  std::string word;
  while (in >> word) {
    const auto eq = word.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = word.substr(0, eq), value = word.substr(eq + 1);
    if (key == "JobState") info.state = value;
    else if (key == "Reason") info.reason = value;
    else if (key == "ExitCode") info.exit_code = value;
    else if (key == "NodeList") info.node_list = value == "(null)" ? "" : value;
    else if (key == "TimeLimit") info.time_limit = value;
  }
  return info;
}

SlurmOutcome map_slurm_state(const std::string& sid, const SlurmJobInfo& info) {
  static const std::set<std::string> kGoing = {"PENDING",  "CONFIGURING",  "RUNNING",    "COMPLETING",
                                               "SUSPENDED", "REQUEUED",    "REQUEUE_FED", "REQUEUE_HOLD",
                                               "RESIZING",  "SIGNALING",   "STAGE_OUT",  "RESV_DEL_HOLD",
                                               "STOPPED"};
  const std::string& s = info.state;
  const std::string job = "Slurm job " + sid;
  const std::string on = info.node_list.empty() ? "" : " on " + info.node_list;
  if (s.empty()) return {true, v1::JOB_STATE_FAILED, job + ": scontrol reported no JobState"};
  if (kGoing.count(s) > 0) return {false, v1::JOB_STATE_RUNNING, ""};
  if (s == "COMPLETED") return {true, v1::JOB_STATE_SUCCEEDED, ""};
  if (s == "CANCELLED")
    return {true, v1::JOB_STATE_CANCELLED, job + " was cancelled on the cluster (scancel or an administrator)"};
  if (s == "FAILED") {
    const std::string status = info.exit_code.substr(0, info.exit_code.find(':'));
    return {true, v1::JOB_STATE_FAILED, job + ": demrun exited with status " + status + on};
  }
  if (s == "TIMEOUT")
    return {true, v1::JOB_STATE_FAILED, job + " reached its time limit (" + info.time_limit + ")" + on};
  if (s == "NODE_FAIL") return {true, v1::JOB_STATE_FAILED, job + ": node failure" + on};
  if (s == "OUT_OF_MEMORY") return {true, v1::JOB_STATE_FAILED, job + " ran out of memory" + on};
  if (s == "PREEMPTED") return {true, v1::JOB_STATE_FAILED, job + " was preempted" + on};
  if (s == "BOOT_FAIL") return {true, v1::JOB_STATE_FAILED, job + ": its node failed to boot"};
  if (s == "DEADLINE") return {true, v1::JOB_STATE_FAILED, job + " missed its deadline"};
  return {true, v1::JOB_STATE_FAILED, job + " ended in Slurm state " + s + on};
}

std::unique_ptr<JobExecutor> make_slurm_executor(std::unique_ptr<JobExecutor> local, SlurmConfig config) {
  return std::make_unique<SlurmExecutor>(std::move(local), std::move(config));
}

}  // namespace dem::server
