#include "service.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>

#include "dem/server/alpha_fit.hpp"
#include "dem/server/log.hpp"
#include "dem/server/params_text.hpp"
#include "dem/server/sweep.hpp"
#include "dem/loop/dataset.hpp"
#include "dem/loop/emulator_file.hpp"
#include "dem/text.hpp"
#include "sha256.hpp"

namespace dem::server {

std::string wire_message(const std::string& text);  // below: what may go on the wire, or in a log

namespace {

constexpr int kMaxPriority = 100;
constexpr size_t kMaxOwnerLength = 64;
constexpr size_t kMaxTagLength = 256;
constexpr double kDefaultSignificance = 0.05;
constexpr const char* kAnonymous = "anonymous";
constexpr size_t kMaxDatasetName = 128;
constexpr size_t kMaxDatasetBytes = loop::kMaxDatasetFileBytes;
constexpr size_t kMaxEmulatorBytes = 3u << 20;  // under gRPC's 4 MiB message limit
constexpr size_t kMaxDatasetRows = 100000;
constexpr size_t kMaxSourceLength = 1024;

// A refused call (no or a bad token, a role without the right) leaves a log line, who
// and from where, so that an operator sees a probe; at most kRefusalLines per window, the
// rest counted, so that a flood of refusals cannot flood the log.
constexpr int kRefusalLines = 20;
constexpr auto kRefusalWindow = std::chrono::seconds(10);
void log_refusal(const grpc::CallbackServerContext* ctx, const Error& e) {
  if (e.code != Error::Code::kUnauthenticated && e.code != Error::Code::kPermissionDenied) return;
  static std::mutex mutex;
  static auto window_start = std::chrono::steady_clock::now();
  static int logged = 0, suppressed = 0;
  std::lock_guard lock(mutex);
  const auto now = std::chrono::steady_clock::now();
  if (now - window_start >= kRefusalWindow) {
    if (suppressed > 0)
      log_line(std::to_string(suppressed) + " more refused calls in the last " +
               std::to_string(std::chrono::duration_cast<std::chrono::seconds>(now - window_start).count()) +
               " s, not logged one by one");
    window_start = now;
    logged = suppressed = 0;
  }
  if (logged >= kRefusalLines) {
    ++suppressed;
    return;
  }
  ++logged;
  log_line(std::string("refused ") + (e.code == Error::Code::kUnauthenticated ? "UNAUTHENTICATED" : "PERMISSION_DENIED") +
           " from " + wire_message(ctx->peer()) + ": " + wire_message(e.to_string()));
}

grpc::ServerUnaryReactor* finish(grpc::CallbackServerContext* ctx, const Status& o) {
  if (!o.ok()) log_refusal(ctx, o.error());
  auto* r = ctx->DefaultReactor();
  r->Finish(o.ok() ? grpc::Status::OK : to_grpc(o.error()));
  return r;
}

template <class T, class Msg>
Status assign(Result<T> e, Msg& out) {
  if (!e.ok()) return e.error();
  out = std::move(*e);
  return {};
}

// Valid UTF-8 without controls or bidirectional overrides (dem/text.hpp).
bool printable(const std::string& s) { return dem::text::is_printable(s); }

// Streams a job's snapshots: the current one first, then each change; the newest
// snapshot replaces an unsent one, so a slow reader never holds a queue.
class WatchReactor final : public grpc::ServerWriteReactor<v1::JobEvent> {
 public:
  WatchReactor(JobHub& hub, Store& store, int64_t id) : hub_(hub) {
    token_ = hub_.subscribe(id, [this](const v1::Job& job) { offer(job); });
    auto job = store.get_job(id);
    if (!job.ok()) {
      std::lock_guard lock(mutex_);
      finish_locked(to_grpc(job.error()));
      return;
    }
    offer(*job);
  }

  void OnWriteDone(bool ok) override {
    std::lock_guard lock(mutex_);
    writing_ = false;
    if (!ok) {
      finish_locked(grpc::Status(grpc::StatusCode::CANCELLED, "stream closed"));
      return;
    }
    if (sent_terminal_) {
      finish_locked(grpc::Status::OK);
      return;
    }
    if (cancelled_) {
      finish_locked(grpc::Status(grpc::StatusCode::CANCELLED, "watch cancelled"));
      return;
    }
    if (pending_) write_locked();
  }

  void OnCancel() override {
    std::lock_guard lock(mutex_);
    cancelled_ = true;
    if (!writing_) finish_locked(grpc::Status(grpc::StatusCode::CANCELLED, "watch cancelled"));
  }

  void OnDone() override {
    hub_.unsubscribe(token_);  // after this no listener call can reach us
    delete this;
  }

 private:
  void offer(const v1::Job& job) {
    std::lock_guard lock(mutex_);
    if (finished_ || sent_terminal_) return;
    pending_ = job;
    if (!writing_) write_locked();
  }

  void write_locked() {
    if (finished_ || cancelled_) return;
    event_.mutable_job()->Swap(&*pending_);
    pending_.reset();
    sent_terminal_ = is_terminal(event_.job().state());
    writing_ = true;
    StartWrite(&event_);
  }

  void finish_locked(const grpc::Status& status) {
    if (finished_) return;
    finished_ = true;
    Finish(status);
  }

  JobHub& hub_;
  int64_t token_ = 0;
  std::mutex mutex_;
  v1::JobEvent event_;
  std::optional<v1::Job> pending_;
  bool writing_ = false;
  bool sent_terminal_ = false;
  bool cancelled_ = false;
  bool finished_ = false;
};

// A stream refused before it starts (bad credentials).
class RefusedWatch final : public grpc::ServerWriteReactor<v1::JobEvent> {
 public:
  explicit RefusedWatch(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

// Streams one file from an offset in chunks; the next chunk is read only when the last
// one has gone, so a slow client holds one chunk of memory, never the file.
class FileReactor final : public grpc::ServerWriteReactor<v1::FileChunk> {
 public:
  static constexpr std::size_t kChunkBytes = 1 << 20;

  FileReactor(const std::string& path, std::int64_t offset, std::int64_t size)
      : in_(path, std::ios::binary), offset_(offset) {
    chunk_.set_size(size);
    if (!in_ || !in_.seekg(offset)) {
      Finish(grpc::Status(grpc::StatusCode::NOT_FOUND, "cannot read " + std::filesystem::path(path).filename().string()));
      return;
    }
    next();
  }
  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "stream closed"));
      return;
    }
    next();
  }
  void OnDone() override { delete this; }

 private:
  void next() {
    buffer_.resize(kChunkBytes);
    in_.read(buffer_.data(), std::streamsize(buffer_.size()));
    const std::streamsize got = in_.gcount();
    if (got <= 0) {
      Finish(in_.bad() ? grpc::Status(grpc::StatusCode::DATA_LOSS, "read error") : grpc::Status::OK);
      return;
    }
    chunk_.set_offset(offset_);
    chunk_.set_data(buffer_.data(), std::size_t(got));
    offset_ += got;
    StartWrite(&chunk_);
  }

  std::ifstream in_;
  std::int64_t offset_;
  std::string buffer_;
  v1::FileChunk chunk_;
};

class RefusedFile final : public grpc::ServerWriteReactor<v1::FileChunk> {
 public:
  explicit RefusedFile(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

// A job's files as ListJobFiles shows them: plain files, no half-written NAME.tmp.
std::vector<v1::JobFile> job_files(const std::string& dir) {
  std::vector<v1::JobFile> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (!e.is_regular_file(ec) || name.ends_with(".tmp") || name.starts_with(".")) continue;
    v1::JobFile f;
    f.set_name(name);
    f.set_size(std::int64_t(e.file_size(ec)));
    out.push_back(std::move(f));
  }
  std::sort(out.begin(), out.end(), [](const v1::JobFile& a, const v1::JobFile& b) { return a.name() < b.name(); });
  return out;
}

bool over_tls(const grpc::CallbackServerContext* ctx) {
  const auto auth = ctx->auth_context();
  if (!auth) return false;
  for (const auto& v : auth->FindPropertyValues("transport_security_type"))
    if (std::string(v.data(), v.size()) == "ssl") return true;
  return false;
}

Error unauthenticated(std::string message) {
  return {Error::Code::kUnauthenticated, "", std::move(message)};
}
Error denied(std::string field, std::string message) {
  return {Error::Code::kPermissionDenied, std::move(field), std::move(message)};
}

}  // namespace

// An error message as it may go on the wire: gRPC carries it in a header (8 KiB for all of
// them), and it may echo what the caller sent. Control characters and bytes that are not
// UTF-8 are written as \xNN, and past kMaxErrorMessageBytes the rest is cut and counted.
constexpr size_t kMaxErrorMessageBytes = 1024;
std::string wire_message(const std::string& text) {
  std::string out;
  size_t i = 0;
  while (i < text.size() && out.size() < kMaxErrorMessageBytes) {
    char32_t cp = 0;
    const size_t len = dem::text::utf8_sequence(text, i, cp);  // 0: not UTF-8
    if (len > 0 && cp >= 0x20 && cp != 0x7F) {
      out.append(text, i, len);
      i += len;
    } else {
      char esc[8];
      std::snprintf(esc, sizeof esc, "\\x%02X", static_cast<unsigned char>(text[i]));
      out += esc;
      ++i;
    }
  }
  if (i < text.size()) out += " ... (" + std::to_string(text.size() - i) + " more bytes cut)";
  return out;
}

grpc::Status to_grpc(const Error& e) {
  using C = Error::Code;
  grpc::StatusCode code = grpc::StatusCode::INTERNAL;
  switch (e.code) {
    case C::kInvalidArgument: code = grpc::StatusCode::INVALID_ARGUMENT; break;
    case C::kNotFound: code = grpc::StatusCode::NOT_FOUND; break;
    case C::kResourceExhausted: code = grpc::StatusCode::RESOURCE_EXHAUSTED; break;
    case C::kFailedPrecondition: code = grpc::StatusCode::FAILED_PRECONDITION; break;
    case C::kUnavailable: code = grpc::StatusCode::UNAVAILABLE; break;
    case C::kCancelled: code = grpc::StatusCode::CANCELLED; break;
    case C::kInternal: code = grpc::StatusCode::INTERNAL; break;
    case C::kUnauthenticated: code = grpc::StatusCode::UNAUTHENTICATED; break;
    case C::kPermissionDenied: code = grpc::StatusCode::PERMISSION_DENIED; break;
    case C::kAlreadyExists: code = grpc::StatusCode::ALREADY_EXISTS; break;
    case C::kNumericalFailure: code = grpc::StatusCode::INTERNAL; break;  // a job's own failure
    case C::kIo: code = grpc::StatusCode::INTERNAL; break;                // the server's disk
  }
  return grpc::Status(code, wire_message(e.to_string()));
}


Result<Principal> DemServiceImpl::authorize(const grpc::CallbackServerContext* ctx, Rpc rpc) {
  if (config_.no_auth) return Principal{kAnonymous, Role::kAdmin, 0};
  const auto& md = ctx->client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) {
    return unauthenticated(std::string(rpc_name(rpc)) +
                           ": no bearer token; this server requires one (demctl: DEM_TOKEN or DEM_TOKEN_FILE)");
  }
  const std::string value(it->second.data(), it->second.size());
  constexpr std::string_view kBearer = "Bearer ";
  if (value.compare(0, kBearer.size(), kBearer) != 0)
    return unauthenticated("the authorization header must be \"Bearer <token>\"");
  auto who = store_.verify_token(value.substr(kBearer.size()));
  if (!who.ok()) return who.error();
  if (!who->has_value()) return unauthenticated("the token is not valid (unknown, revoked or expired)");
  const Principal& p = **who;
  const Role need = required_role(rpc);
  if (static_cast<int>(p.role) < static_cast<int>(need)) {
    return denied("", std::string(rpc_name(rpc)) + " needs role " + role_name(need) + " or higher; user " + p.user +
                          " has role " + role_name(p.role));
  }
  return p;
}

Result<std::string> DemServiceImpl::submission_owner(const std::string& requested, const Principal* who) {
  if (who == nullptr || config_.no_auth) return requested.empty() ? std::string(kAnonymous) : requested;
  if (requested.empty() || requested == who->user) return who->user;
  if (who->role == Role::kAdmin) return requested;
  return denied("owner", "user " + who->user + " may submit only as itself, not as " + requested +
                             " (only an admin submits for others)");
}

// Above 0 a job overtakes the lab's queue: an admin's call (with no authentication, the
// one user's); a submitter queues at 0 or below.
Status DemServiceImpl::check_priority(int priority, const Principal* who) const {
  if (priority <= 0 || who == nullptr || config_.no_auth || who->role == Role::kAdmin) return {};
  return denied("priority", "priority " + std::to_string(priority) + " overtakes the lab's queue: only an admin sets "
                            "it above 0; user " + who->user + " (" + role_name(who->role) + ") may use -100..0");
}

SubmitOptions DemServiceImpl::submit_options(int priority, const std::string& owner, bool rerun) const {
  SubmitOptions opt;
  opt.priority = priority;
  opt.owner = owner;
  opt.rerun = rerun;
  opt.max_queued = config_.max_queued;
  opt.user_max_active = config_.user_active_bound();
  opt.user_particle_steps = config_.user_particle_steps;
  opt.budget_since_unix_ms = now_unix_ms() - static_cast<int64_t>(config_.user_budget_window_h * 3600.0 * 1000.0);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g h", config_.user_budget_window_h);
  opt.budget_window_text = buf;
  return opt;
}

Status DemServiceImpl::check_owner(const Principal& who, const std::string& owner, const std::string& what) {
  if (config_.no_auth || who.role == Role::kAdmin || owner == who.user) return {};
  return denied("id", what + " belongs to " + owner + "; user " + who.user + " (" + role_name(who.role) +
                          ") may cancel only its own jobs");
}

Status DemServiceImpl::check_common(int priority, const std::string& owner, const std::string& tag) {
  if (draining_) return Error{Error::Code::kUnavailable, "", "the server is shutting down"};
  if (priority < -kMaxPriority || priority > kMaxPriority)
    return invalid("priority", "priority must be in -100..100, got " + std::to_string(priority));
  if (owner.size() > kMaxOwnerLength || !printable(owner))
    return invalid("owner", "owner must be at most 64 printable characters");
  if (tag.size() > kMaxTagLength || !printable(tag))
    return invalid("tag", "tag must be at most 256 printable characters");
  return {};
}

Result<NewJob> DemServiceImpl::prepare(const v1::JobSpec& spec, const std::string& field_prefix) {
  if (!v1::JobKind_IsValid(spec.kind()) || spec.kind() == v1::JOB_KIND_UNSPECIFIED) {
    return invalid(field_prefix + "kind", "unknown job kind " + std::to_string(spec.kind()) +
                                              " (REPOSE, SHORT_FEEDER or LONG_FEEDER)");
  }
  auto resolved = executor_.resolve(spec);
  if (!resolved.ok()) return resolved.error();
  const auto& p = resolved->params();
  if (p.has_max_particles() && p.max_particles() > config_.max_particles) {
    return invalid("params.max_particles", "the job asks for " + std::to_string(p.max_particles()) +
                                               " particles; this server allows at most " +
                                               std::to_string(config_.max_particles));
  }
  // Bounded before the job can hold a worker: memory (particles) and compute (steps).
  auto cost = executor_.estimate_cost(*resolved);
  if (!cost.ok()) return cost.error();
  if (resolved->kind() != v1::REPOSE && cost->particles > double(config_.max_particles)) {
    char msg[256];
    std::snprintf(msg, sizeof msg,
                  "particles of %.3g m fill this feeder with up to %.3g particles (barrel and hopper at "
                  "random close packing); this server allows at most %lld: use larger particles",
                  resolved->params().particle_diameter(), cost->particles, (long long)config_.max_particles);
    return invalid("params.particle_diameter", msg);
  }
  if (!(cost->particle_steps <= config_.max_job_particle_steps)) {
    char msg[320];
    std::snprintf(msg, sizeof msg,
                  "the job may take up to %.3g particle-steps (%.3g particles x %.3g time steps; dt_fraction %g, "
                  "sim_time %g s); this server allows at most %.3g per job: raise dt_fraction or shorten sim_time",
                  cost->particle_steps, cost->particles, cost->steps, p.dt_fraction(), p.sim_time(),
                  config_.max_job_particle_steps);
    // The usual culprit named: a tiny time step, else a long run.
    return invalid(p.dt_fraction() < 0.01 ? "params.dt_fraction" : "params.sim_time", msg);
  }
  if (!(cost->snapshot_bytes <= config_.max_job_file_bytes)) {
    char msg[320];
    std::snprintf(msg, sizeof msg,
                  "snapshots every %g s may take up to %.3g bytes (%.3g particles); this server keeps at most "
                  "%.3g per job: take them less often",
                  resolved->snapshots().every_s(), cost->snapshot_bytes, cost->particles, config_.max_job_file_bytes);
    return invalid("snapshots.every_s", msg);
  }
  NewJob job;
  job.spec = spec;
  job.spec_hash = executor_.spec_hash(*resolved);
  job.code_version = executor_.code_version();
  job.physics_version = executor_.physics_version();
  job.estimated_particle_steps = cost->particle_steps;
  job.resolved = std::move(*resolved);
  job.resolved.set_tag(spec.tag());
  return job;
}

Status DemServiceImpl::submit_job(const v1::SubmitJobRequest& req, v1::SubmitJobResponse& resp,
                                   const Principal* who) {
  if (auto o = check_common(req.priority(), req.owner(), req.spec().tag()); !o.ok()) return o;
  auto owner = submission_owner(req.owner(), who);
  if (!owner.ok()) return owner.error();
  if (auto o = check_priority(req.priority(), who); !o.ok()) return o;
  auto job = prepare(req.spec(), "spec.");
  if (!job.ok()) return job.error();
  const SubmitOptions opt = submit_options(req.priority(), *owner, req.rerun());
  auto out = store_.submit(std::nullopt, {*job}, opt);
  if (!out.ok()) return out.error();
  pool_.notify();
  auto stored = store_.get_job(out->job_ids.front());
  if (!stored.ok()) return stored.error();
  *resp.mutable_job() = std::move(*stored);
  resp.set_cached(out->cached.front());
  return {};
}

Status DemServiceImpl::submit_sweep(const v1::SubmitSweepRequest& req, v1::SubmitSweepResponse& resp,
                                     const Principal* who) {
  if (auto o = check_common(req.priority(), req.owner(), req.base().tag()); !o.ok()) return o;
  auto owner = submission_owner(req.owner(), who);
  if (!owner.ok()) return owner.error();
  if (auto o = check_priority(req.priority(), who); !o.ok()) return o;
  if (!v1::JobKind_IsValid(req.base().kind()) || req.base().kind() == v1::JOB_KIND_UNSPECIFIED)
    return invalid("base.kind", "unknown job kind (REPOSE, SHORT_FEEDER or LONG_FEEDER)");
  auto members = expand_sweep(req, config_.max_sweep_jobs);
  if (!members.ok()) return members.error();
  std::vector<NewJob> jobs;
  jobs.reserve(members->size());
  for (auto& m : *members) {
    auto job = prepare(m.spec, "base.");
    if (!job.ok()) {
      Error e = job.error();
      // Say which point was refused: the same field can be fine at other values.
      std::string where;
      for (const auto& [k, v] : m.point) where += (where.empty() ? "" : ", ") + k + "=" + v;
      e.message += " (at sweep point " + where + ")";
      return e;
    }
    job->sweep_point = m.point;
    job->replicate = m.replicate;
    jobs.push_back(std::move(*job));
  }
  NewSweep sweep{req.base(), {req.axes().begin(), req.axes().end()}, req.replicates() == 0 ? 1 : req.replicates(), {}};
  for (const auto& p : req.points()) sweep.points.emplace_back(p.values().begin(), p.values().end());
  const SubmitOptions opt = submit_options(req.priority(), *owner, req.rerun());
  auto out = store_.submit(sweep, jobs, opt);
  if (!out.ok()) return out.error();
  pool_.notify();
  auto stored = store_.get_sweep(out->sweep_id);
  if (!stored.ok()) return stored.error();
  *resp.mutable_sweep() = std::move(*stored);
  int cached = 0;
  for (size_t i = 0; i < out->job_ids.size(); ++i) {
    resp.add_job_ids(out->job_ids[i]);
    cached += out->cached[i] ? 1 : 0;
  }
  resp.set_cached_count(cached);
  return {};
}

Status DemServiceImpl::fit_alpha(const v1::FitAlphaRequest& req, v1::FitAlphaResponse& resp) {
  const double significance = req.significance() == 0 ? kDefaultSignificance : req.significance();
  if (!(significance > 0 && significance < 1))
    return invalid("significance", "significance must be in (0, 1)");
  auto sweep = store_.get_sweep(req.sweep_id());
  if (!sweep.ok()) return Error{sweep.error().code, "sweep_id", sweep.error().message};
  if (sweep->kind() != v1::SHORT_FEEDER && sweep->kind() != v1::LONG_FEEDER) {
    return Error{Error::Code::kFailedPrecondition, "sweep_id",
                        "sweep " + std::to_string(req.sweep_id()) + " is a " + kind_name(sweep->kind()) +
                            " sweep; alpha needs a feeder sweep"};
  }
  auto results = store_.results([&] {
    v1::GetResultsRequest r;
    r.set_sweep_id(req.sweep_id());
    return r;
  }());
  if (!results.ok()) return results.error();
  auto jobs = store_.sweep_jobs(req.sweep_id());
  if (!jobs.ok()) return jobs.error();
  std::map<int64_t, double> rps_of;
  for (const auto& j : *jobs) rps_of[j.id()] = j.resolved_spec().params().rps();

  // One fit per combination of the other swept parameters (e.g. per adhesion force).
  struct Group {
    std::map<std::string, std::string> key;
    std::vector<double> x, y;
    std::vector<int64_t> ids;
  };
  std::map<std::map<std::string, std::string>, Group> groups;
  int skipped = 0;
  for (const auto& e : results->entries()) {
    std::optional<double> feed;
    for (const auto& s : e.result().scalars())
      if (s.name() == "feed_rate_g_s" && std::isfinite(s.value())) feed = s.value();
    if (e.state() != v1::JOB_STATE_SUCCEEDED || !feed) {
      ++skipped;
      continue;
    }
    std::map<std::string, std::string> key(e.sweep_point().begin(), e.sweep_point().end());
    key.erase("rps");
    auto& g = groups[key];
    g.key = key;
    g.x.push_back(rps_of[e.job_id()]);
    g.y.push_back(*feed);
    g.ids.push_back(e.job_id());
  }
  resp.set_sweep_id(req.sweep_id());
  resp.set_skipped_jobs(skipped);
  if (groups.empty()) {
    return Error{Error::Code::kFailedPrecondition, "sweep_id",
                        "sweep " + std::to_string(req.sweep_id()) +
                            " has no succeeded job with feed_rate_g_s yet"};
  }
  for (const auto& [key, g] : groups) {
    auto fit = fit_through_origin(g.x, g.y, significance);
    if (!fit.ok()) return fit.error();
    auto* f = resp.add_fits();
    for (const auto& [k, v] : g.key) (*f->mutable_group())[k] = v;
    f->set_points(fit->points);
    f->set_alpha(fit->alpha);
    f->set_alpha_stderr(fit->alpha_stderr);
    f->set_r_squared(fit->r_squared);
    f->set_intercept(fit->intercept);
    f->set_intercept_stderr(fit->intercept_stderr);
    f->set_intercept_p_value(fit->intercept_p_value);
    f->set_nonlinear(fit->nonlinear);
    for (size_t i = 0; i < g.x.size(); ++i) {
      f->add_rps(g.x[i]);
      f->add_feed_rate_g_s(g.y[i]);
      f->add_job_ids(g.ids[i]);
    }
  }
  return {};
}

namespace {

// A stored object's name (`what`: "a dataset", "an emulator"): 1..128 of [A-Za-z0-9._-].
Status check_name(const std::string& name, const std::string& what) {
  if (name.empty() || name.size() > kMaxDatasetName)
    return invalid("name", what + " name is 1..128 characters, got " + std::to_string(name.size()));
  for (unsigned char c : name)
    if (!(std::isalnum(c) || c == '.' || c == '_' || c == '-'))
      return invalid("name", what + " name may hold only letters, digits, '.', '_' and '-'");
  return {};
}

}  // namespace

Status DemServiceImpl::import_dataset(const v1::ImportDatasetRequest& req, v1::Dataset& resp, const Principal* who) {
  if (draining_) return Error{Error::Code::kUnavailable, "", "the server is shutting down"};
  const std::string& name = req.name();
  if (auto o = check_name(name, "a dataset"); !o.ok()) return o;
  if (req.csv().size() > kMaxDatasetBytes)
    return invalid("csv", "the file has " + std::to_string(req.csv().size()) + " bytes; at most 2 MiB is accepted");
  if (req.source().size() > kMaxSourceLength || !printable(req.source()))
    return invalid("source", "source must be at most 1024 printable characters");
  if (auto o = check_common(0, req.owner(), ""); !o.ok()) return o;
  auto owner = submission_owner(req.owner(), who);
  if (!owner.ok()) return owner.error();
  // The same parser and checks demctl runs before sending: one definition of the format.
  auto parsed = loop::parse_dataset_csv(req.csv(), name);
  if (!parsed.ok()) return invalid("csv: " + parsed.error().field, parsed.error().message);
  if (parsed->rows.empty()) return invalid("csv", "the file has a header but no measurements");
  if (parsed->rows.size() > kMaxDatasetRows)
    return invalid("csv", "the file has " + std::to_string(parsed->rows.size()) + " rows; at most 100000");
  NewDataset ds{name, *owner, req.source(), req.csv(), sha256_hex(req.csv()), {}};
  ds.rows.reserve(parsed->rows.size());
  for (const auto& r : parsed->rows) {
    v1::Measurement m;
    m.set_moisture_percent(r.moisture_pct);
    m.set_observable(r.observable);
    m.set_value(r.value);
    m.set_uncertainty(r.uncertainty);
    m.set_rps(std::isfinite(r.rps) ? r.rps : 0.0);
    m.set_feeder(r.feeder);
    m.set_source(r.source);
    m.set_note(r.note);
    m.set_line(r.row);
    m.set_uncertainty_assumed(r.uncertainty_assumed);
    ds.rows.push_back(std::move(m));
  }
  auto stored = store_.import_dataset(ds);
  if (!stored.ok()) return stored.error();
  log_line("dataset " + std::to_string(stored->id()) + " \"" + name + "\": " + std::to_string(ds.rows.size()) +
           " measurements imported by " + *owner);
  resp = std::move(*stored);
  return {};
}

Status DemServiceImpl::put_emulator(const v1::PutEmulatorRequest& req, v1::Emulator& resp, const Principal* who) {
  if (draining_) return Error{Error::Code::kUnavailable, "", "the server is shutting down"};
  const std::string& name = req.name();
  if (auto o = check_name(name, "an emulator"); !o.ok()) return o;
  if (req.json().size() > kMaxEmulatorBytes)
    return invalid("json", "the file has " + std::to_string(req.json().size()) + " bytes; at most 3 MiB is accepted");
  if (auto o = check_common(0, req.owner(), ""); !o.ok()) return o;
  auto owner = submission_owner(req.owner(), who);
  if (!owner.ok()) return owner.error();
  // The loop's own reader: a file the server accepts is one every client can use.
  const auto parsed_json = nlohmann::json::parse(req.json(), nullptr, false);
  if (parsed_json.is_discarded()) return invalid("json", "not JSON");
  auto parsed = loop::emulator_from_json(parsed_json);
  if (!parsed.ok()) return invalid("json: " + parsed.error().field, parsed.error().message);
  if (parsed->name != name)
    return invalid("name", "the file is emulator \"" + parsed->name + "\", not \"" + name + "\"");
  // Checked, not fitted: a fit costs the cube of the points, which is the client's to pay.
  if (auto o = loop::check_emulator(*parsed); !o.ok()) return invalid("json: " + o.error().field, o.error().message);
  // Every run must be a job this server would accept: its inputs with the file's fixed
  // values and options resolve as a submitted spec does (names known, values within their
  // physical range), and so does each experiment at both ends of every input's range.
  auto resolves = [&](loop::Experiment ex, const loop::ParamMap& values, const std::string& field) -> Status {
    const loop::SimPoint p = parsed->sim_point(ex, values);
    v1::JobSpec spec;
    spec.set_kind(ex == loop::Experiment::kRepose        ? v1::REPOSE
                  : ex == loop::Experiment::kShortFeeder ? v1::SHORT_FEEDER
                                                         : v1::LONG_FEEDER);
    spec.set_preset(parsed->preset);
    char text[32];
    for (const auto& [k, v] : p.params) {
      std::snprintf(text, sizeof text, "%.17g", v);
      if (auto st = set_param(*spec.mutable_params(), k, text); !st.ok())
        return invalid(field + "." + k, st.error().message);
    }
    for (const auto& [k, v] : p.options)
      if (auto st = set_param(*spec.mutable_params(), k, v); !st.ok()) return invalid(field + "." + k, st.error().message);
    if (auto r = executor_.resolve(spec); !r.ok())
      return invalid(field + (r.error().field.empty() ? "" : "." + r.error().field), r.error().message);
    return {};
  };
  for (const auto ex : parsed->experiments)
    for (const bool upper : {false, true}) {
      loop::ParamMap end;
      for (const auto& in : parsed->inputs_of(ex)) end[in.param] = upper ? in.hi : in.lo;
      if (auto o = resolves(ex, end, std::string("json: inputs (") + (upper ? "hi" : "lo") + " ends)"); !o.ok())
        return o;
    }
  for (size_t i = 0; i < parsed->runs.size(); ++i)
    if (auto o = resolves(parsed->runs[i].experiment, parsed->runs[i].params, "json: runs[" + std::to_string(i) + "].params");
        !o.ok())
      return o;
  v1::Emulator e;
  e.set_name(name);
  e.set_owner(*owner);
  e.set_physics_version(parsed->physics_version);
  e.set_preset(parsed->preset);
  e.set_sha256(sha256_hex(req.json()));
  e.set_runs(static_cast<int32_t>(parsed->runs.size()));
  int ok = 0;
  for (const auto& r : parsed->runs) ok += r.state == "succeeded";
  e.set_succeeded_runs(ok);
  e.set_json(req.json());
  auto stored = store_.put_emulator(e, who == nullptr || who->role == Role::kAdmin);
  if (!stored.ok()) return stored.error();
  log_line("emulator \"" + name + "\": " + std::to_string(ok) + " of " + std::to_string(parsed->runs.size()) +
           " runs, physics " + parsed->physics_version + ", stored by " + *owner);
  resp = std::move(*stored);
  return {};
}

#define DEM_AUTHORIZE(rpc)                             \
  auto who = authorize(ctx, rpc);                      \
  if (!who.ok()) return finish(ctx, who.error())

grpc::ServerUnaryReactor* DemServiceImpl::SubmitJob(grpc::CallbackServerContext* ctx,
                                                    const v1::SubmitJobRequest* req, v1::SubmitJobResponse* resp) {
  DEM_AUTHORIZE(Rpc::kSubmitJob);
  return finish(ctx, submit_job(*req, *resp, config_.no_auth ? nullptr : &*who));
}

grpc::ServerUnaryReactor* DemServiceImpl::SubmitSweep(grpc::CallbackServerContext* ctx,
                                                      const v1::SubmitSweepRequest* req,
                                                      v1::SubmitSweepResponse* resp) {
  DEM_AUTHORIZE(Rpc::kSubmitSweep);
  return finish(ctx, submit_sweep(*req, *resp, config_.no_auth ? nullptr : &*who));
}

grpc::ServerUnaryReactor* DemServiceImpl::GetJob(grpc::CallbackServerContext* ctx, const v1::GetJobRequest* req,
                                                 v1::Job* resp) {
  DEM_AUTHORIZE(Rpc::kGetJob);
  return finish(ctx, assign(store_.get_job(req->id()), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::ListJobs(grpc::CallbackServerContext* ctx,
                                                   const v1::ListJobsRequest* req, v1::ListJobsResponse* resp) {
  DEM_AUTHORIZE(Rpc::kListJobs);
  if (req->page_size() < 0 || req->page_size() > 1000)
    return finish(ctx, invalid("page_size", "page_size must be 0..1000"));
  if (!v1::JobKind_IsValid(req->kind())) return finish(ctx, invalid("kind", "unknown job kind"));
  if (!v1::JobState_IsValid(req->state())) return finish(ctx, invalid("state", "unknown job state"));
  return finish(ctx, assign(store_.list_jobs(*req), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::GetSweep(grpc::CallbackServerContext* ctx,
                                                   const v1::GetSweepRequest* req, v1::Sweep* resp) {
  DEM_AUTHORIZE(Rpc::kGetSweep);
  return finish(ctx, assign(store_.get_sweep(req->id()), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::ListSweeps(grpc::CallbackServerContext* ctx,
                                                     const v1::ListSweepsRequest* req,
                                                     v1::ListSweepsResponse* resp) {
  DEM_AUTHORIZE(Rpc::kListSweeps);
  if (req->page_size() < 0 || req->page_size() > 1000)
    return finish(ctx, invalid("page_size", "page_size must be 0..1000"));
  return finish(ctx, assign(store_.list_sweeps(*req), *resp));
}

grpc::ServerWriteReactor<v1::JobEvent>* DemServiceImpl::WatchJob(grpc::CallbackServerContext* ctx,
                                                                 const v1::WatchJobRequest* req) {
  auto who = authorize(ctx, Rpc::kWatchJob);
  if (!who.ok()) return log_refusal(ctx, who.error()), new RefusedWatch(to_grpc(who.error()));
  return new WatchReactor(hub_, store_, req->id());
}

grpc::ServerUnaryReactor* DemServiceImpl::CancelJob(grpc::CallbackServerContext* ctx,
                                                    const v1::CancelJobRequest* req, v1::Job* resp) {
  DEM_AUTHORIZE(Rpc::kCancelJob);
  auto owner = store_.job_owner(req->id());
  if (!owner.ok()) return finish(ctx, owner.error());
  if (auto o = check_owner(*who, *owner, "job " + std::to_string(req->id())); !o.ok()) return finish(ctx, o);
  const std::string why = config_.no_auth ? "cancelled by request" : "cancelled by " + who->user;
  auto state = pool_.cancel(req->id(), why);
  if (!state.ok()) return finish(ctx, state.error());
  return finish(ctx, assign(store_.get_job(req->id()), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::CancelSweep(grpc::CallbackServerContext* ctx,
                                                      const v1::CancelSweepRequest* req, v1::Sweep* resp) {
  DEM_AUTHORIZE(Rpc::kCancelSweep);
  auto jobs = store_.sweep_jobs(req->id());
  if (!jobs.ok()) return finish(ctx, jobs.error());
  auto sweep = store_.get_sweep(req->id());
  if (!sweep.ok()) return finish(ctx, sweep.error());
  if (auto o = check_owner(*who, sweep->owner(), "sweep " + std::to_string(req->id())); !o.ok())
    return finish(ctx, o);
  const std::string why = config_.no_auth ? "cancelled by request" : "cancelled by " + who->user;
  for (const auto& j : *jobs) {
    if (is_terminal(j.state())) continue;
    if (auto s = pool_.cancel(j.id(), why); !s.ok()) return finish(ctx, s.error());
  }
  return finish(ctx, assign(store_.get_sweep(req->id()), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::GetResults(grpc::CallbackServerContext* ctx,
                                                     const v1::GetResultsRequest* req,
                                                     v1::GetResultsResponse* resp) {
  DEM_AUTHORIZE(Rpc::kGetResults);
  return finish(ctx, assign(store_.results(*req), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::FitAlpha(grpc::CallbackServerContext* ctx,
                                                   const v1::FitAlphaRequest* req, v1::FitAlphaResponse* resp) {
  DEM_AUTHORIZE(Rpc::kFitAlpha);
  return finish(ctx, fit_alpha(*req, *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::WhoAmI(grpc::CallbackServerContext* ctx, const v1::WhoAmIRequest*,
                                                 v1::WhoAmIResponse* resp) {
  DEM_AUTHORIZE(Rpc::kWhoAmI);
  resp->set_user(who->user);
  resp->set_role(role_name(who->role));
  resp->set_tokens_required(!config_.no_auth);
  resp->set_tls(over_tls(ctx));
  return finish(ctx, Status{});
}

grpc::ServerUnaryReactor* DemServiceImpl::DeleteJob(grpc::CallbackServerContext* ctx,
                                                    const v1::DeleteJobRequest* req, v1::DeleteJobResponse*) {
  DEM_AUTHORIZE(Rpc::kDeleteJob);
  auto o = store_.delete_job(req->id(), who->user);
  if (o.ok()) {
    log_line("job " + std::to_string(req->id()) + ": deleted by " + who->user);
    executor_.release(req->id());  // a FAILED cluster job's folder, kept for its logs until now
    std::error_code ec;
    std::filesystem::remove_all(job_files_dir(config_.files_dir, req->id()), ec);
  }
  return finish(ctx, o);
}

grpc::ServerUnaryReactor* DemServiceImpl::ImportDataset(grpc::CallbackServerContext* ctx,
                                                        const v1::ImportDatasetRequest* req, v1::Dataset* resp) {
  DEM_AUTHORIZE(Rpc::kImportDataset);
  return finish(ctx, import_dataset(*req, *resp, config_.no_auth ? nullptr : &*who));
}

grpc::ServerUnaryReactor* DemServiceImpl::GetDataset(grpc::CallbackServerContext* ctx,
                                                     const v1::GetDatasetRequest* req, v1::Dataset* resp) {
  DEM_AUTHORIZE(Rpc::kGetDataset);
  if (req->which_case() == v1::GetDatasetRequest::WHICH_NOT_SET)
    return finish(ctx, invalid("id", "give a dataset id or name"));
  return finish(ctx, assign(store_.get_dataset(req->id(), req->name()), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::ListDatasets(grpc::CallbackServerContext* ctx,
                                                       const v1::ListDatasetsRequest* req,
                                                       v1::ListDatasetsResponse* resp) {
  DEM_AUTHORIZE(Rpc::kListDatasets);
  if (req->page_size() < 0 || req->page_size() > 1000)
    return finish(ctx, invalid("page_size", "page_size must be 0..1000"));
  return finish(ctx, assign(store_.list_datasets(*req), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::PutEmulator(grpc::CallbackServerContext* ctx,
                                                      const v1::PutEmulatorRequest* req, v1::Emulator* resp) {
  DEM_AUTHORIZE(Rpc::kPutEmulator);
  return finish(ctx, put_emulator(*req, *resp, config_.no_auth ? nullptr : &*who));
}

grpc::ServerUnaryReactor* DemServiceImpl::GetEmulator(grpc::CallbackServerContext* ctx,
                                                      const v1::GetEmulatorRequest* req, v1::Emulator* resp) {
  DEM_AUTHORIZE(Rpc::kGetEmulator);
  return finish(ctx, assign(store_.get_emulator(req->name()), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::ListEmulators(grpc::CallbackServerContext* ctx,
                                                        const v1::ListEmulatorsRequest* req,
                                                        v1::ListEmulatorsResponse* resp) {
  DEM_AUTHORIZE(Rpc::kListEmulators);
  (void)req;
  return finish(ctx, assign(store_.list_emulators(), *resp));
}

grpc::ServerUnaryReactor* DemServiceImpl::ListJobFiles(grpc::CallbackServerContext* ctx,
                                                       const v1::ListJobFilesRequest* req,
                                                       v1::ListJobFilesResponse* resp) {
  DEM_AUTHORIZE(Rpc::kListJobFiles);
  auto job = store_.get_job(req->job_id());
  if (!job.ok()) return finish(ctx, job.error());
  resp->set_state(job->state());
  std::int64_t total = 0;
  for (auto& f : job_files(job_files_dir(config_.files_dir, req->job_id()))) {
    total += f.size();
    *resp->add_files() = std::move(f);
  }
  resp->set_total_bytes(total);
  return finish(ctx, Status{});
}

grpc::ServerWriteReactor<v1::FileChunk>* DemServiceImpl::GetJobFile(grpc::CallbackServerContext* ctx,
                                                                    const v1::GetJobFileRequest* req) {
  auto who = authorize(ctx, Rpc::kGetJobFile);
  if (!who.ok()) return log_refusal(ctx, who.error()), new RefusedFile(to_grpc(who.error()));
  auto job = store_.get_job(req->job_id());
  if (!job.ok()) return new RefusedFile(to_grpc(job.error()));
  // Only a name the listing shows: no path, no "..", no half-written file.
  const auto files = job_files(job_files_dir(config_.files_dir, req->job_id()));
  const auto it = std::find_if(files.begin(), files.end(), [&](const v1::JobFile& f) { return f.name() == req->name(); });
  if (it == files.end()) {
    return new RefusedFile(to_grpc(Error{Error::Code::kNotFound, "name",
                                                "job " + std::to_string(req->job_id()) + " has no file \"" +
                                                    wire_message(req->name()) + "\" (demctl files JOB --list)"}));
  }
  if (req->offset() < 0 || req->offset() > it->size()) {
    return new RefusedFile(to_grpc(invalid("offset", "is " + std::to_string(req->offset()) + "; the file has " +
                                                         std::to_string(it->size()) + " bytes")));
  }
  return new FileReactor(job_files_dir(config_.files_dir, req->job_id()) + "/" + it->name(), req->offset(), it->size());
}

#undef DEM_AUTHORIZE

}  // namespace dem::server
