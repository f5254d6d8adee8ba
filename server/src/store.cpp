#include "dem/server/store.hpp"

#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>

#include "dem/server/params_text.hpp"
#include "sha256.hpp"
#include "dem/text.hpp"
#include "sqlite.hpp"

namespace dem::server {
namespace {

using nlohmann::json;
using sql::Stmt;
using sql::Transaction;

constexpr int kBusyTimeoutMs = 5000;
constexpr int kDefaultPageSize = 100;
constexpr int kMaxPageSize = 1000;

// Migration i takes the schema from version i to i + 1. Append only: a released
// migration is never edited. Readable with the sqlite3 shell; docs/schema.md explains it.
constexpr const char* kMigrations[] = {
    R"sql(
CREATE TABLE owners (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE,
  created_unix_ms INTEGER NOT NULL
);
CREATE TABLE sweeps (
  id INTEGER PRIMARY KEY,
  kind TEXT NOT NULL,
  owner_id INTEGER NOT NULL REFERENCES owners(id),
  tag TEXT NOT NULL DEFAULT '',
  base_spec_json TEXT NOT NULL,
  axes_json TEXT NOT NULL,
  replicates INTEGER NOT NULL,
  job_count INTEGER NOT NULL,
  created_unix_ms INTEGER NOT NULL
);
CREATE TABLE jobs (
  id INTEGER PRIMARY KEY,
  sweep_id INTEGER REFERENCES sweeps(id),
  kind TEXT NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('QUEUED','RUNNING','SUCCEEDED','FAILED','CANCELLED')),
  priority INTEGER NOT NULL DEFAULT 0,
  owner_id INTEGER NOT NULL REFERENCES owners(id),
  tag TEXT NOT NULL DEFAULT '',
  sweep_point_json TEXT NOT NULL DEFAULT '{}',
  replicate INTEGER NOT NULL DEFAULT 0,
  spec_json TEXT NOT NULL,
  resolved_spec_json TEXT NOT NULL,
  spec_hash TEXT NOT NULL,
  code_version TEXT NOT NULL,
  seed INTEGER NOT NULL,
  rerun INTEGER NOT NULL DEFAULT 0,
  cached_from_job_id INTEGER REFERENCES jobs(id),
  attempts INTEGER NOT NULL DEFAULT 0,
  created_unix_ms INTEGER NOT NULL,
  started_unix_ms INTEGER,
  finished_unix_ms INTEGER,
  progress_fraction REAL NOT NULL DEFAULT 0,
  progress_phase TEXT NOT NULL DEFAULT '',
  progress_sim_time REAL NOT NULL DEFAULT 0,
  progress_sim_time_end REAL NOT NULL DEFAULT 0,
  progress_particles INTEGER NOT NULL DEFAULT 0,
  progress_eta_s REAL NOT NULL DEFAULT -1,
  error_field TEXT NOT NULL DEFAULT '',
  error_message TEXT NOT NULL DEFAULT ''
);
CREATE INDEX jobs_queue ON jobs(state, priority DESC, id);
CREATE INDEX jobs_sweep ON jobs(sweep_id);
CREATE INDEX jobs_cache ON jobs(spec_hash, code_version, state);
CREATE INDEX jobs_created ON jobs(created_unix_ms);
CREATE TABLE results (
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  name TEXT NOT NULL,
  value REAL,
  unit TEXT NOT NULL DEFAULT '',
  PRIMARY KEY (job_id, name)
);
CREATE TABLE series (
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  name TEXT NOT NULL,
  columns_json TEXT NOT NULL,
  row_count INTEGER NOT NULL,
  values_json TEXT NOT NULL,
  PRIMARY KEY (job_id, name)
);
CREATE TABLE provenance (
  job_id INTEGER PRIMARY KEY REFERENCES jobs(id),
  spec_json TEXT NOT NULL,
  spec_hash TEXT NOT NULL,
  code_version TEXT NOT NULL,
  seed INTEGER NOT NULL,
  preset TEXT NOT NULL,
  host TEXT NOT NULL,
  wall_seconds REAL NOT NULL,
  particle_steps REAL NOT NULL,
  particle_steps_per_s REAL NOT NULL,
  threads INTEGER NOT NULL,
  notes_json TEXT NOT NULL
);
CREATE TABLE job_events (
  id INTEGER PRIMARY KEY,
  job_id INTEGER NOT NULL REFERENCES jobs(id),
  at_unix_ms INTEGER NOT NULL,
  state TEXT NOT NULL,
  attempt INTEGER NOT NULL,
  message TEXT NOT NULL DEFAULT ''
);
CREATE INDEX job_events_job ON job_events(job_id);
CREATE TABLE datasets (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE,
  owner_id INTEGER REFERENCES owners(id),
  source TEXT NOT NULL DEFAULT '',
  created_unix_ms INTEGER NOT NULL
);
CREATE TABLE measurements (
  id INTEGER PRIMARY KEY,
  dataset_id INTEGER NOT NULL REFERENCES datasets(id),
  moisture_percent REAL NOT NULL,
  observable TEXT NOT NULL,
  value REAL NOT NULL,
  uncertainty REAL NOT NULL DEFAULT 0,
  rps REAL
);
CREATE INDEX measurements_dataset ON measurements(dataset_id);
)sql",
    // 2: jobs run through Slurm remember their Slurm job id; bearer tokens (hashed).
    R"sql(
ALTER TABLE jobs ADD COLUMN cluster_job_id TEXT NOT NULL DEFAULT '';
CREATE TABLE tokens (
  id INTEGER PRIMARY KEY,
  user TEXT NOT NULL,
  role TEXT NOT NULL CHECK (role IN ('reader','submitter','admin')),
  salt TEXT NOT NULL,
  hash TEXT NOT NULL,
  note TEXT NOT NULL DEFAULT '',
  created_unix_ms INTEGER NOT NULL,
  expires_unix_ms INTEGER,
  revoked_unix_ms INTEGER
);
CREATE INDEX jobs_owner_state ON jobs(owner_id, state);
)sql",
    // 3: explicit sweeps (a list of points, for calibration designs); datasets keep the
    // imported file and every column of the measurement format.
    R"sql(
ALTER TABLE sweeps ADD COLUMN points_json TEXT NOT NULL DEFAULT '[]';
ALTER TABLE datasets ADD COLUMN sha256 TEXT NOT NULL DEFAULT '';
ALTER TABLE datasets ADD COLUMN csv_text TEXT NOT NULL DEFAULT '';
ALTER TABLE measurements ADD COLUMN feeder TEXT NOT NULL DEFAULT '';
ALTER TABLE measurements ADD COLUMN source TEXT NOT NULL DEFAULT '';
ALTER TABLE measurements ADD COLUMN note TEXT NOT NULL DEFAULT '';
ALTER TABLE measurements ADD COLUMN line INTEGER NOT NULL DEFAULT 0;
ALTER TABLE measurements ADD COLUMN uncertainty_assumed INTEGER NOT NULL DEFAULT 0;
)sql",
    // 4: the cache key is spec hash + physics version (dem/physics_version.hpp), not the
    // code version: results outlive commits that leave the physics alone. Jobs stored
    // before it have no physics version, so no cache hit, and show as stale.
    R"sql(
ALTER TABLE jobs ADD COLUMN physics_version TEXT NOT NULL DEFAULT '';
DROP INDEX jobs_cache;
CREATE INDEX jobs_cache ON jobs(spec_hash, physics_version, state);
)sql",
    // 5: emulators of the DEM, each the file its build wrote (design, runs, provenance).
    R"sql(
CREATE TABLE emulators (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE,
  owner_id INTEGER NOT NULL REFERENCES owners(id),
  physics_version TEXT NOT NULL,
  preset TEXT NOT NULL,
  sha256 TEXT NOT NULL,
  runs INTEGER NOT NULL,
  succeeded_runs INTEGER NOT NULL,
  json TEXT NOT NULL,
  created_unix_ms INTEGER NOT NULL,
  updated_unix_ms INTEGER NOT NULL
);
)sql",
    // 6: a queued job's most possible compute (particles x steps, known before it runs),
    // charged to its owner's budget while it waits; the whole provenance of a result
    // (resumed, steps, dt, simulated time...), not only the columns of migration 1.
    R"sql(
ALTER TABLE jobs ADD COLUMN estimated_particle_steps REAL NOT NULL DEFAULT 0;
ALTER TABLE provenance ADD COLUMN provenance_json TEXT NOT NULL DEFAULT '';
-- job_events is the durable audit log: it outlives a deleted job, so it no longer
-- references jobs (SQLite drops a foreign key only by rebuilding the table).
CREATE TABLE job_events_v6 (
  id INTEGER PRIMARY KEY,
  job_id INTEGER NOT NULL,
  at_unix_ms INTEGER NOT NULL,
  state TEXT NOT NULL,
  attempt INTEGER NOT NULL,
  message TEXT NOT NULL DEFAULT ''
);
INSERT INTO job_events_v6 SELECT id, job_id, at_unix_ms, state, attempt, message FROM job_events;
DROP TABLE job_events;
ALTER TABLE job_events_v6 RENAME TO job_events;
CREATE INDEX job_events_job ON job_events(job_id);
)sql",
};
static_assert(std::size(kMigrations) == Store::kSchemaVersion);

constexpr const char* kJobColumns =
    "j.id, j.kind, j.state, j.priority, o.name, j.tag, j.sweep_id, j.sweep_point_json, j.spec_json, "
    "j.resolved_spec_json, j.spec_hash, j.code_version, j.created_unix_ms, j.started_unix_ms, "
    "j.finished_unix_ms, j.attempts, j.progress_fraction, j.progress_sim_time, j.progress_sim_time_end, "
    "j.progress_particles, j.progress_eta_s, j.progress_phase, j.error_field, j.error_message, "
    "j.cached_from_job_id, j.replicate, j.cluster_job_id, j.physics_version";
constexpr const char* kJobFrom = " FROM jobs j JOIN owners o ON o.id = j.owner_id";

Error db_error(const Stmt& st) { return internal("database: " + st.error()); }

std::string to_json(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions opt;
  opt.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(m, &out, opt);
  return out;
}

template <class M>
M from_json(const std::string& text) {
  M m;
  if (!text.empty()) (void)google::protobuf::util::JsonStringToMessage(text, &m);
  return m;
}

double nan_if_null(const Stmt& st, int i) {
  return st.col_null(i) ? std::numeric_limits<double>::quiet_NaN() : st.col_double(i);
}

// `physics_version`: the server's, against which a finished job is stale.
v1::Job row_to_job(const Stmt& st, const std::string& physics_version) {
  v1::Job job;
  job.set_id(st.col_int(0));
  auto kind = parse_kind(st.col_text(1));
  job.set_kind(kind.ok() ? *kind : v1::JOB_KIND_UNSPECIFIED);
  auto state = parse_state(st.col_text(2));
  job.set_state(state.ok() ? *state : v1::JOB_STATE_UNSPECIFIED);
  job.set_priority(static_cast<int32_t>(st.col_int(3)));
  job.set_owner(st.col_text(4));
  job.set_tag(st.col_text(5));
  job.set_sweep_id(st.col_null(6) ? 0 : st.col_int(6));
  const json point = json::parse(st.col_text(7), nullptr, false);
  if (point.is_object()) {
    for (const auto& [k, v] : point.items()) {
      if (v.is_string()) (*job.mutable_sweep_point())[k] = v.get<std::string>();
    }
  }
  *job.mutable_spec() = from_json<v1::JobSpec>(st.col_text(8));
  *job.mutable_resolved_spec() = from_json<v1::JobSpec>(st.col_text(9));
  job.set_spec_hash(st.col_text(10));
  job.set_code_version(st.col_text(11));
  job.set_created_unix_ms(st.col_int(12));
  job.set_started_unix_ms(st.col_null(13) ? 0 : st.col_int(13));
  job.set_finished_unix_ms(st.col_null(14) ? 0 : st.col_int(14));
  job.set_attempts(static_cast<int32_t>(st.col_int(15)));
  auto* p = job.mutable_progress();
  p->set_fraction(st.col_double(16));
  p->set_sim_time(st.col_double(17));
  p->set_sim_time_end(st.col_double(18));
  p->set_particles(st.col_int(19));
  p->set_eta_seconds(st.col_double(20));
  p->set_phase(st.col_text(21));
  if (!st.col_text(23).empty() || !st.col_text(22).empty()) {
    job.mutable_error()->set_field(st.col_text(22));
    job.mutable_error()->set_message(st.col_text(23));
  }
  job.set_cached_from_job_id(st.col_null(24) ? 0 : st.col_int(24));
  job.set_replicate(static_cast<int32_t>(st.col_int(25)));
  job.set_cluster_job_id(st.col_text(26));
  job.set_physics_version(st.col_text(27));
  job.set_stale(job.state() == v1::JOB_STATE_SUCCEEDED && job.physics_version() != physics_version);
  return job;
}

Status add_event(sql::Db& db, int64_t job_id, int64_t at, const std::string& state, int attempt,
                  const std::string& message) {
  Stmt st(db, "INSERT INTO job_events(job_id, at_unix_ms, state, attempt, message) VALUES (?,?,?,?,?)");
  st.bind(1, job_id).bind(2, at).bind(3, state).bind(4, attempt).bind(5, message);
  if (!st.run()) return db_error(st);
  return {};
}

// The stored result of one job (scalars, optionally series, provenance).
Result<v1::JobResult> load_result(sql::Db& db, int64_t job_id, v1::JobKind kind, bool include_series) {
  v1::JobResult r;
  r.set_kind(kind);
  Stmt sc(db, "SELECT name, value, unit FROM results WHERE job_id = ? ORDER BY rowid");
  sc.bind(1, job_id);
  while (sc.step()) {
    auto* s = r.add_scalars();
    s->set_name(sc.col_text(0));
    s->set_value(nan_if_null(sc, 1));
    s->set_unit(sc.col_text(2));
  }
  if (sc.failed()) return db_error(sc);
  if (include_series) {
    Stmt se(db, "SELECT name, columns_json, values_json FROM series WHERE job_id = ? ORDER BY rowid");
    se.bind(1, job_id);
    while (se.step()) {
      auto* s = r.add_series();
      s->set_name(se.col_text(0));
      const json cols = json::parse(se.col_text(1), nullptr, false);
      if (cols.is_array())
        for (const auto& c : cols)
          if (c.is_string()) s->add_columns(c.get<std::string>());
      const json vals = json::parse(se.col_text(2), nullptr, false);
      if (vals.is_array())
        for (const auto& v : vals)
          s->add_values(v.is_number() ? v.get<double>() : std::numeric_limits<double>::quiet_NaN());
    }
    if (se.failed()) return db_error(se);
  }
  Stmt pv(db,
          "SELECT spec_json, spec_hash, code_version, seed, preset, host, wall_seconds, particle_steps, "
          "particle_steps_per_s, threads, notes_json, provenance_json FROM provenance WHERE job_id = ?");
  pv.bind(1, job_id);
  const bool has_provenance = pv.step();
  if (has_provenance && !pv.col_text(11).empty()) {
    *r.mutable_provenance() = from_json<v1::Provenance>(pv.col_text(11));
  } else if (has_provenance) {
    // Stored before migration 6: the columns are all there is.
    auto* p = r.mutable_provenance();
    p->set_spec_json(pv.col_text(0));
    p->set_spec_hash(pv.col_text(1));
    p->set_code_version(pv.col_text(2));
    p->set_seed(static_cast<uint64_t>(pv.col_int(3)));
    p->set_preset(pv.col_text(4));
    p->set_host(pv.col_text(5));
    p->set_wall_seconds(pv.col_double(6));
    p->set_particle_steps(pv.col_double(7));
    p->set_particle_steps_per_s(pv.col_double(8));
    p->set_threads(static_cast<int32_t>(pv.col_int(9)));
    const json notes = json::parse(pv.col_text(10), nullptr, false);
    if (notes.is_array())
      for (const auto& n : notes)
        if (n.is_string()) p->add_notes(n.get<std::string>());
  }
  if (pv.failed()) return db_error(pv);
  return r;
}

Status store_result(sql::Db& db, int64_t job_id, const v1::JobResult& r) {
  Stmt sc(db, "INSERT INTO results(job_id, name, value, unit) VALUES (?,?,?,?)");
  for (const auto& s : r.scalars()) {
    sc.reset();
    sc.bind(1, job_id).bind(2, s.name()).bind(4, s.unit());
    if (std::isfinite(s.value()))
      sc.bind(3, s.value());
    else
      sc.bind_null(3);  // SQLite has no NaN; NULL reads back as NaN
    if (!sc.run()) return db_error(sc);
  }
  Stmt se(db, "INSERT INTO series(job_id, name, columns_json, row_count, values_json) VALUES (?,?,?,?,?)");
  for (const auto& s : r.series()) {
    json cols = json::array();
    for (const auto& c : s.columns()) cols.push_back(c);
    json vals = json::array();
    for (double v : s.values()) vals.push_back(std::isfinite(v) ? json(v) : json(nullptr));
    const int64_t rows = s.columns_size() > 0 ? s.values_size() / s.columns_size() : 0;
    se.reset();
    se.bind(1, job_id).bind(2, s.name()).bind(3, cols.dump()).bind(4, rows).bind(5, vals.dump());
    if (!se.run()) return db_error(se);
  }
  const auto& p = r.provenance();
  json notes = json::array();
  for (const auto& n : p.notes()) notes.push_back(n);
  Stmt pv(db,
          "INSERT INTO provenance(job_id, spec_json, spec_hash, code_version, seed, preset, host, "
          "wall_seconds, particle_steps, particle_steps_per_s, threads, notes_json, provenance_json) "
          "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)");
  pv.bind(1, job_id).bind(2, p.spec_json()).bind(3, p.spec_hash()).bind(4, p.code_version());
  pv.bind(5, static_cast<int64_t>(p.seed())).bind(6, p.preset()).bind(7, p.host());
  pv.bind(8, p.wall_seconds()).bind(9, p.particle_steps()).bind(10, p.particle_steps_per_s());
  pv.bind(11, p.threads()).bind(12, notes.dump()).bind(13, to_json(p));
  if (!pv.run()) return db_error(pv);
  return {};
}

Status copy_result(sql::Db& db, int64_t to, int64_t from) {
  Stmt a(db, "INSERT INTO results(job_id, name, value, unit) SELECT ?, name, value, unit FROM results "
             "WHERE job_id = ? ORDER BY rowid");
  a.bind(1, to).bind(2, from);
  if (!a.run()) return db_error(a);
  Stmt b(db, "INSERT INTO series(job_id, name, columns_json, row_count, values_json) "
             "SELECT ?, name, columns_json, row_count, values_json FROM series WHERE job_id = ? ORDER BY rowid");
  b.bind(1, to).bind(2, from);
  if (!b.run()) return db_error(b);
  Stmt c(db, "INSERT INTO provenance SELECT ?, spec_json, spec_hash, code_version, seed, preset, host, "
             "wall_seconds, particle_steps, particle_steps_per_s, threads, notes_json, provenance_json "
             "FROM provenance WHERE job_id = ?");
  c.bind(1, to).bind(2, from);
  if (!c.run()) return db_error(c);
  return {};
}

// The stored run a job can be answered from instead of computed: the first original
// (not itself answered from another) that succeeded with the same spec and physics
// version. One statement for submission and claim, so the two agree on what a twin is.
class StoredTwin {
 public:
  explicit StoredTwin(sql::Db& db)
      : st_(db,
            "SELECT id FROM jobs WHERE spec_hash = ? AND physics_version = ? AND physics_version != '' "
            "AND state = 'SUCCEEDED' AND cached_from_job_id IS NULL ORDER BY id LIMIT 1") {}

  Result<std::optional<int64_t>> find(const std::string& spec_hash, const std::string& physics_version) {
    st_.reset();
    st_.bind(1, spec_hash).bind(2, physics_version);
    if (st_.step()) return std::optional<int64_t>(st_.col_int(0));
    if (st_.failed()) return db_error(st_);
    return std::optional<int64_t>();
  }

 private:
  Stmt st_;
};

// A job answered from its stored twin: the twin's results, series and provenance, and
// the audit event that says where they came from.
Status answer_from_twin(sql::Db& db, int64_t id, int64_t twin, int64_t now, const std::string& note) {
  if (auto o = copy_result(db, id, twin); !o.ok()) return o;
  return add_event(db, id, now, "SUCCEEDED", 0, "answered from job " + std::to_string(twin) + note);
}

// A QUEUED job answered from its twin, which finished while it waited.
Status answer_queued_from_twin(sql::Db& db, int64_t id, int64_t twin, int64_t now) {
  Stmt up(db,
          "UPDATE jobs SET state = 'SUCCEEDED', cached_from_job_id = ?, finished_unix_ms = ?, "
          "progress_fraction = 1, progress_eta_s = 0 WHERE id = ? AND state = 'QUEUED'");
  up.bind(1, twin).bind(2, now).bind(3, id);
  if (!up.run()) return db_error(up);
  return answer_from_twin(db, id, twin, now, ", which finished while this one waited");
}

v1::Sweep row_to_sweep(const Stmt& st) {
  v1::Sweep s;
  s.set_id(st.col_int(0));
  auto kind = parse_kind(st.col_text(1));
  s.set_kind(kind.ok() ? *kind : v1::JOB_KIND_UNSPECIFIED);
  s.set_owner(st.col_text(2));
  s.set_tag(st.col_text(3));
  *s.mutable_base() = from_json<v1::JobSpec>(st.col_text(4));
  const json axes = json::parse(st.col_text(5), nullptr, false);
  if (axes.is_array()) {
    for (const auto& a : axes) {
      auto* ax = s.add_axes();
      ax->set_param(a.value("param", ""));
      if (a.contains("values") && a["values"].is_array())
        for (const auto& v : a["values"])
          if (v.is_string()) ax->add_values(v.get<std::string>());
    }
  }
  s.set_replicates(static_cast<int32_t>(st.col_int(6)));
  s.set_job_count(static_cast<int32_t>(st.col_int(7)));
  s.set_created_unix_ms(st.col_int(8));
  const json points = json::parse(st.col_text(9), nullptr, false);
  if (points.is_array()) {
    for (const auto& p : points) {
      if (!p.is_object()) continue;
      auto* sp = s.add_points();
      for (const auto& [k, v] : p.items())
        if (v.is_string()) (*sp->mutable_values())[k] = v.get<std::string>();
    }
  }
  return s;
}

constexpr const char* kSweepSelect =
    "SELECT s.id, s.kind, o.name, s.tag, s.base_spec_json, s.axes_json, s.replicates, s.job_count, "
    "s.created_unix_ms, s.points_json FROM sweeps s JOIN owners o ON o.id = s.owner_id";

Status fill_sweep_counts(sql::Db& db, v1::Sweep& s) {
  Stmt st(db, "SELECT state, count(*) FROM jobs WHERE sweep_id = ? GROUP BY state");
  st.bind(1, s.id());
  int64_t terminal = 0;
  while (st.step()) {
    const std::string state = st.col_text(0);
    (*s.mutable_state_counts())[state] = static_cast<int32_t>(st.col_int(1));
    if (state == "SUCCEEDED" || state == "FAILED" || state == "CANCELLED") terminal += st.col_int(1);
  }
  if (st.failed()) return db_error(st);
  s.set_done(terminal == s.job_count());
  return {};
}

}  // namespace

int64_t now_unix_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

Store::Store(std::unique_ptr<sql::Db> db) : db_(std::move(db)) {}
Store::~Store() = default;

Result<std::unique_ptr<Store>> Store::open(const std::string& path, std::string physics_version) {
  auto db = sql::Db::open(path, kBusyTimeoutMs);
  if (!db.ok()) return db.error();
  auto dbp = std::make_unique<sql::Db>(std::move(*db));
  // WAL: readers (the sqlite3 shell of the lab) never block the server's writes.
  // synchronous=NORMAL is durable against a killed process, which is what we test.
  for (const char* pragma : {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=NORMAL", "PRAGMA foreign_keys=ON"}) {
    // The first read of the file: a file that is no SQLite database fails here, named.
    if (auto o = dbp->exec(pragma); !o.ok())
      return Error{Error::Code::kFailedPrecondition, "db", path + ": " + o.error().message};
  }
  // A damaged file must not take writes that bury the damage: quick_check reads every
  // page (seconds for a large database) and refuses to start on any complaint.
  {
    Stmt check(*dbp, "PRAGMA quick_check(5)");
    std::string complaints;
    while (check.step()) {
      const std::string line = check.col_text(0);
      if (line != "ok") complaints += (complaints.empty() ? "" : "; ") + line;
    }
    if (check.failed()) complaints = check.error();
    if (!complaints.empty()) {
      return Error{Error::Code::kFailedPrecondition, "db",
                          path + " is damaged (" + complaints.substr(0, 400) +
                              "); restore it from a backup (docs/operations.md) or start with a new file"};
    }
  }
  std::unique_ptr<Store> store(new Store(std::move(dbp)));
  store->physics_version_ = std::move(physics_version);
  if (auto o = store->migrate(); !o.ok()) return o.error();
  return store;
}

Status Store::migrate() {
  std::lock_guard lock(mutex_);
  int64_t version = 0;
  {  // finalized before the migrations: an open statement locks the schema (DROP INDEX)
    Stmt v(*db_, "PRAGMA user_version");
    if (!v.step()) return db_error(v);
    version = v.col_int(0);
  }
  if (version > kSchemaVersion) {
    return Error{Error::Code::kFailedPrecondition, "db",
                        "database schema version " + std::to_string(version) +
                            " is newer than this demd understands (" + std::to_string(kSchemaVersion) + ")"};
  }
  for (int64_t i = version; i < kSchemaVersion; ++i) {
    Transaction tx(*db_);
    if (auto o = db_->exec(kMigrations[i]); !o.ok()) return o.error();
    // PRAGMA takes no bound parameters; the value is our own integer.
    const std::string bump = "PRAGMA user_version = " + std::to_string(i + 1);
    if (auto o = db_->exec(bump.c_str()); !o.ok()) return o.error();
    if (auto o = tx.commit(); !o.ok()) return o.error();
  }
  return {};
}

int Store::schema_version() {
  std::lock_guard lock(mutex_);
  Stmt v(*db_, "PRAGMA user_version");
  return v.step() ? static_cast<int>(v.col_int(0)) : -1;
}

Result<int64_t> Store::owner_id(const std::string& name, int64_t now) {
  Stmt ins(*db_, "INSERT OR IGNORE INTO owners(name, created_unix_ms) VALUES (?, ?)");
  ins.bind(1, name).bind(2, now);
  if (!ins.run()) return db_error(ins);
  Stmt sel(*db_, "SELECT id FROM owners WHERE name = ?");
  sel.bind(1, name);
  if (!sel.step()) return db_error(sel);
  return sel.col_int(0);
}

Result<SubmitOutcome> Store::submit(const std::optional<NewSweep>& sweep, const std::vector<NewJob>& jobs,
                                      const SubmitOptions& options) {
  std::lock_guard lock(mutex_);
  const int64_t now = now_unix_ms();
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  auto owner = owner_id(options.owner, now);
  if (!owner.ok()) return owner.error();

  SubmitOutcome out;
  if (sweep) {
    json axes = json::array();
    for (const auto& a : sweep->axes) {
      json values = json::array();
      for (const auto& v : a.values()) values.push_back(v);
      axes.push_back({{"param", a.param()}, {"values", values}});
    }
    json points = json::array();
    for (const auto& p : sweep->points) points.push_back(json(p));
    Stmt st(*db_,
            "INSERT INTO sweeps(kind, owner_id, tag, base_spec_json, axes_json, replicates, job_count, "
            "created_unix_ms, points_json) VALUES (?,?,?,?,?,?,?,?,?)");
    st.bind(1, kind_name(sweep->base.kind())).bind(2, *owner).bind(3, sweep->base.tag());
    st.bind(4, to_json(sweep->base)).bind(5, axes.dump()).bind(6, sweep->replicates);
    st.bind(7, static_cast<int64_t>(jobs.size())).bind(8, now).bind(9, points.dump());
    if (!st.run()) return db_error(st);
    out.sweep_id = db_->last_insert_rowid();
  }

  StoredTwin twin(*db_);
  Stmt ins(*db_,
           "INSERT INTO jobs(sweep_id, kind, state, priority, owner_id, tag, sweep_point_json, replicate, "
           "spec_json, resolved_spec_json, spec_hash, code_version, seed, rerun, cached_from_job_id, "
           "created_unix_ms, finished_unix_ms, progress_fraction, physics_version, estimated_particle_steps, id) "
           "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,"
           // A new id above every id the audit log has seen: a deleted job's id is never reused.
           "1 + max(coalesce((SELECT max(id) FROM jobs), 0), coalesce((SELECT max(job_id) FROM job_events), 0)))");
  int64_t queued_new = 0;
  for (const auto& job : jobs) {
    std::optional<int64_t> cached_from;
    if (!options.rerun) {
      auto found = twin.find(job.spec_hash, job.physics_version);
      if (!found.ok()) return found.error();
      cached_from = *found;
    }
    json point = json::object();
    for (const auto& [k, v] : job.sweep_point) point[k] = v;
    ins.reset();
    ins.bind_opt(1, sweep ? std::optional<int64_t>(out.sweep_id) : std::nullopt);
    ins.bind(2, kind_name(job.resolved.kind())).bind(3, cached_from ? "SUCCEEDED" : "QUEUED");
    ins.bind(4, options.priority).bind(5, *owner).bind(6, job.spec.tag()).bind(7, point.dump());
    ins.bind(8, job.replicate).bind(9, to_json(job.spec)).bind(10, to_json(job.resolved));
    ins.bind(11, job.spec_hash).bind(12, job.code_version);
    ins.bind(13, static_cast<int64_t>(job.resolved.seed())).bind(14, options.rerun ? 1 : 0);
    ins.bind_opt(15, cached_from).bind(16, now);
    ins.bind_opt(17, cached_from ? std::optional<int64_t>(now) : std::nullopt);
    ins.bind(18, cached_from ? 1.0 : 0.0).bind(19, job.physics_version);
    ins.bind(20, job.estimated_particle_steps);
    if (!ins.run()) return db_error(ins);
    const int64_t id = db_->last_insert_rowid();
    if (cached_from) {
      if (auto o = answer_from_twin(*db_, id, *cached_from, now, ""); !o.ok()) return o.error();
    } else {
      ++queued_new;
      if (auto o = add_event(*db_, id, now, "QUEUED", 0, "submitted"); !o.ok()) return o.error();
    }
    out.job_ids.push_back(id);
    out.cached.push_back(cached_from.has_value());
  }

  if (options.max_queued > 0 && queued_new > 0) {
    // Counted inside the transaction, so two concurrent sweeps cannot both slip in.
    Stmt count(*db_, "SELECT count(*) FROM jobs WHERE state = 'QUEUED'");
    if (!count.step()) return db_error(count);
    const int64_t queued = count.col_int(0);
    if (queued > options.max_queued) {
      return exhausted("queue", "the queue holds " + std::to_string(queued - queued_new) +
                                    " jobs and this request adds " + std::to_string(queued_new) +
                                    "; the limit is " + std::to_string(options.max_queued) +
                                    " (retry later)");
    }
  }
  if (queued_new > 0 && options.user_max_active > 0) {
    Stmt count(*db_, "SELECT count(*) FROM jobs WHERE owner_id = ? AND state IN ('QUEUED','RUNNING')");
    count.bind(1, *owner);
    if (!count.step()) return db_error(count);
    const int64_t active = count.col_int(0);
    if (active > options.user_max_active) {
      return exhausted("queue", "user " + options.owner + " has " + std::to_string(active - queued_new) +
                                    " jobs queued or running and this request adds " +
                                    std::to_string(queued_new) + "; the per-user limit is " +
                                    std::to_string(options.user_max_active) +
                                    " (wait for some to finish or cancel some)");
    }
  }
  if (queued_new > 0 && options.user_particle_steps > 0) {
    // Work actually done (provenance of the owner's own runs, not answers from the
    // cache) since the start of the budget window.
    Stmt used(*db_,
              "SELECT coalesce(sum(p.particle_steps), 0) FROM jobs j JOIN provenance p ON p.job_id = j.id "
              "WHERE j.owner_id = ? AND j.cached_from_job_id IS NULL AND j.finished_unix_ms >= ?");
    used.bind(1, *owner).bind(2, options.budget_since_unix_ms);
    if (!used.step()) return db_error(used);
    const double steps = used.col_double(0);
    // Jobs waiting or running (this request's among them) are charged their most possible
    // cost now, so a burst of submissions cannot overrun the budget before any job ends.
    Stmt active(*db_,
                "SELECT coalesce(sum(estimated_particle_steps), 0) FROM jobs "
                "WHERE owner_id = ? AND state IN ('QUEUED','RUNNING')");
    active.bind(1, *owner);
    if (!active.step()) return db_error(active);
    const double committed = active.col_double(0);
    if (steps + committed > options.user_particle_steps) {
      char buf[320];
      std::snprintf(buf, sizeof buf,
                    "%.3g particle-steps done in the last %s and up to %.3g in jobs queued or running "
                    "(this request's included); the per-user budget is %.3g",
                    steps, options.budget_window_text.c_str(), committed, options.user_particle_steps);
      return exhausted("budget", "user " + options.owner + " has " + buf +
                                     " (retry when jobs finish or leave the window, or ask an admin)");
    }
  }
  if (auto o = tx.commit(); !o.ok()) return o.error();
  return out;
}

Result<v1::Job> Store::get_job(int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string("SELECT ") + kJobColumns + kJobFrom + " WHERE j.id = ?");
  st.bind(1, id);
  if (st.step()) return row_to_job(st, physics_version_);
  if (st.failed()) return db_error(st);
  return not_found("id", "no job " + std::to_string(id));
}

Result<v1::ListJobsResponse> Store::list_jobs(const v1::ListJobsRequest& req) {
  // The WHERE clause is assembled from fixed fragments; every value is bound.
  std::string where = " WHERE 1";
  if (req.kind() != v1::JOB_KIND_UNSPECIFIED) where += " AND j.kind = ?";
  if (req.state() != v1::JOB_STATE_UNSPECIFIED) where += " AND j.state = ?";
  if (req.sweep_id() != 0) where += " AND j.sweep_id = ?";
  if (!req.owner().empty()) where += " AND o.name = ?";
  if (!req.tag().empty()) where += " AND j.tag = ?";
  if (req.created_after_unix_ms() != 0) where += " AND j.created_unix_ms >= ?";
  if (req.created_before_unix_ms() != 0) where += " AND j.created_unix_ms < ?";
  if (req.page_token() != 0) where += " AND j.id < ?";
  if (req.stale_only()) where += " AND j.state = 'SUCCEEDED' AND j.physics_version != ?";
  const int page = req.page_size() <= 0 ? kDefaultPageSize : std::min(req.page_size(), kMaxPageSize);

  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string("SELECT ") + kJobColumns + kJobFrom + where + " ORDER BY j.id DESC LIMIT ?");
  int i = 1;
  if (req.kind() != v1::JOB_KIND_UNSPECIFIED) st.bind(i++, kind_name(req.kind()));
  if (req.state() != v1::JOB_STATE_UNSPECIFIED) st.bind(i++, state_name(req.state()));
  if (req.sweep_id() != 0) st.bind(i++, req.sweep_id());
  if (!req.owner().empty()) st.bind(i++, req.owner());
  if (!req.tag().empty()) st.bind(i++, req.tag());
  if (req.created_after_unix_ms() != 0) st.bind(i++, req.created_after_unix_ms());
  if (req.created_before_unix_ms() != 0) st.bind(i++, req.created_before_unix_ms());
  if (req.page_token() != 0) st.bind(i++, req.page_token());
  if (req.stale_only()) st.bind(i++, physics_version_);
  st.bind(i++, static_cast<int64_t>(page + 1));
  v1::ListJobsResponse resp;
  while (st.step()) {
    if (resp.jobs_size() == page) {
      resp.set_next_page_token(resp.jobs(page - 1).id());
      break;
    }
    *resp.add_jobs() = row_to_job(st, physics_version_);
  }
  if (st.failed()) return db_error(st);
  return resp;
}

Result<std::vector<v1::Job>> Store::sweep_jobs(int64_t sweep_id) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string("SELECT ") + kJobColumns + kJobFrom + " WHERE j.sweep_id = ? ORDER BY j.id");
  st.bind(1, sweep_id);
  std::vector<v1::Job> jobs;
  while (st.step()) jobs.push_back(row_to_job(st, physics_version_));
  if (st.failed()) return db_error(st);
  return jobs;
}

Result<v1::Sweep> Store::get_sweep(int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string(kSweepSelect) + " WHERE s.id = ?");
  st.bind(1, id);
  if (!st.step()) {
    if (st.failed()) return db_error(st);
    return not_found("id", "no sweep " + std::to_string(id));
  }
  v1::Sweep s = row_to_sweep(st);
  if (auto o = fill_sweep_counts(*db_, s); !o.ok()) return o.error();
  return s;
}

Result<v1::ListSweepsResponse> Store::list_sweeps(const v1::ListSweepsRequest& req) {
  std::string where = " WHERE 1";
  if (!req.owner().empty()) where += " AND o.name = ?";
  if (req.page_token() != 0) where += " AND s.id < ?";
  const int page = req.page_size() <= 0 ? kDefaultPageSize : std::min(req.page_size(), kMaxPageSize);
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string(kSweepSelect) + where + " ORDER BY s.id DESC LIMIT ?");
  int i = 1;
  if (!req.owner().empty()) st.bind(i++, req.owner());
  if (req.page_token() != 0) st.bind(i++, req.page_token());
  st.bind(i++, static_cast<int64_t>(page + 1));
  v1::ListSweepsResponse resp;
  while (st.step()) {
    if (resp.sweeps_size() == page) {
      resp.set_next_page_token(resp.sweeps(page - 1).id());
      break;
    }
    *resp.add_sweeps() = row_to_sweep(st);
  }
  if (st.failed()) return db_error(st);
  for (auto& s : *resp.mutable_sweeps())
    if (auto o = fill_sweep_counts(*db_, s); !o.ok()) return o.error();
  return resp;
}

Result<v1::GetResultsResponse> Store::results(const v1::GetResultsRequest& req) {
  std::lock_guard lock(mutex_);
  std::string where;
  int64_t key = 0;
  if (req.target_case() == v1::GetResultsRequest::kJobId) {
    where = " WHERE j.id = ?";
    key = req.job_id();
  } else if (req.target_case() == v1::GetResultsRequest::kSweepId) {
    Stmt chk(*db_, "SELECT 1 FROM sweeps WHERE id = ?");
    chk.bind(1, req.sweep_id());
    if (!chk.step()) {
      if (chk.failed()) return db_error(chk);
      return not_found("sweep_id", "no sweep " + std::to_string(req.sweep_id()));
    }
    where = " WHERE j.sweep_id = ?";
    key = req.sweep_id();
  } else {
    return invalid("target", "give job_id or sweep_id");
  }
  Stmt st(*db_, std::string("SELECT ") + kJobColumns + kJobFrom + where + " ORDER BY j.id");
  st.bind(1, key);
  std::vector<v1::Job> jobs;
  while (st.step()) jobs.push_back(row_to_job(st, physics_version_));
  if (st.failed()) return db_error(st);
  if (jobs.empty() && req.target_case() == v1::GetResultsRequest::kJobId)
    return not_found("job_id", "no job " + std::to_string(req.job_id()));
  v1::GetResultsResponse resp;
  for (const auto& job : jobs) {
    auto* e = resp.add_entries();
    e->set_job_id(job.id());
    e->set_state(job.state());
    *e->mutable_sweep_point() = job.sweep_point();
    e->set_replicate(job.replicate());
    if (job.has_error()) *e->mutable_error() = job.error();
    if (job.state() == v1::JOB_STATE_SUCCEEDED) {
      auto r = load_result(*db_, job.id(), job.kind(), req.include_series());
      if (!r.ok()) return r.error();
      *e->mutable_result() = std::move(*r);
      e->mutable_result()->mutable_provenance()->set_physics_version(job.physics_version());
      e->set_stale(job.stale());
    }
  }
  return resp;
}

Result<int64_t> Store::count_queued() {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, "SELECT count(*) FROM jobs WHERE state = 'QUEUED'");
  if (!st.step()) return db_error(st);
  return st.col_int(0);
}

Result<std::optional<ClaimedJob>> Store::claim_next(std::vector<int64_t>* answered) {
  std::lock_guard lock(mutex_);
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  // Reruns and cluster-held jobs always run; any other job waits while its spec is running.
  // Among the rest: a cluster-held job first, then priority, then fair share, then age.
  Stmt sel(*db_,
           "SELECT id, attempts, resolved_spec_json, cluster_job_id, spec_hash, physics_version, rerun "
           "FROM jobs q WHERE state = 'QUEUED' AND (q.rerun = 1 OR q.cluster_job_id != '' OR "
           "q.physics_version = '' OR NOT EXISTS (SELECT 1 FROM jobs r WHERE r.spec_hash = q.spec_hash "
           "AND r.physics_version = q.physics_version AND r.state = 'RUNNING')) "
           "ORDER BY cluster_job_id != '' DESC, priority DESC, "
           // Fair share at equal priority: the owner with the fewest jobs running goes first,
           // so one user's sweep of thousands cannot hold every worker while another waits.
           "(SELECT count(*) FROM jobs f WHERE f.owner_id = q.owner_id AND f.state = 'RUNNING') ASC, "
           "id ASC LIMIT 1");
  StoredTwin twin(*db_);
  const int64_t now = now_unix_ms();
  for (;;) {
    sel.reset();
    if (!sel.step()) {
      if (sel.failed()) return db_error(sel);
      if (auto o = tx.commit(); !o.ok()) return o.error();
      return std::optional<ClaimedJob>();
    }
    ClaimedJob c;
    c.id = sel.col_int(0);
    c.attempt = static_cast<int>(sel.col_int(1)) + 1;
    c.cluster_job_id = sel.col_text(3);
    const std::string physics_version = sel.col_text(5);
    if (sel.col_int(6) == 0 && c.cluster_job_id.empty()) {
      auto found = twin.find(sel.col_text(4), physics_version);
      if (!found.ok()) return found.error();
      if (*found) {
        if (auto o = answer_queued_from_twin(*db_, c.id, **found, now); !o.ok()) return o.error();
        if (answered) answered->push_back(c.id);
        continue;
      }
    }
    c.resolved = from_json<v1::JobSpec>(sel.col_text(2));
    Stmt up(*db_,
            "UPDATE jobs SET state = 'RUNNING', attempts = ?, started_unix_ms = ?, progress_eta_s = -1 "
            "WHERE id = ? AND state = 'QUEUED'");
    up.bind(1, c.attempt).bind(2, now).bind(3, c.id);
    if (!up.run()) return db_error(up);
    if (auto o = add_event(*db_, c.id, now, "RUNNING", c.attempt, "started"); !o.ok()) return o.error();
    if (auto o = tx.commit(); !o.ok()) return o.error();
    return std::optional<ClaimedJob>(std::move(c));
  }
}

Status Store::update_progress(int64_t id, int attempt, const v1::JobProgress& p) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_,
          "UPDATE jobs SET progress_fraction = ?, progress_sim_time = ?, progress_sim_time_end = ?, "
          "progress_particles = ?, progress_eta_s = ?, progress_phase = ? "
          "WHERE id = ? AND state = 'RUNNING' AND attempts = ?");
  st.bind(1, p.fraction()).bind(2, p.sim_time()).bind(3, p.sim_time_end()).bind(4, p.particles());
  st.bind(5, p.eta_seconds()).bind(6, p.phase()).bind(7, id).bind(8, attempt);
  if (!st.run()) return db_error(st);
  return {};
}

Result<bool> Store::finish(int64_t id, int attempt, v1::JobState state, const v1::JobError& error,
                             const v1::JobResult* result, const std::string& event_message,
                             std::vector<int64_t>* answered) {
  std::lock_guard lock(mutex_);
  const int64_t now = now_unix_ms();
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  const bool back_to_queue = state == v1::JOB_STATE_QUEUED;
  Stmt up(*db_, back_to_queue
                    ? "UPDATE jobs SET state = ?, error_field = ?, error_message = ?, started_unix_ms = NULL "
                      "WHERE id = ? AND state = 'RUNNING' AND attempts = ?"
                    : "UPDATE jobs SET state = ?, error_field = ?, error_message = ?, finished_unix_ms = ?, "
                      "progress_fraction = CASE WHEN ? THEN 1 ELSE progress_fraction END, progress_eta_s = 0 "
                      "WHERE id = ? AND state = 'RUNNING' AND attempts = ?");
  up.bind(1, state_name(state)).bind(2, error.field()).bind(3, error.message());
  if (back_to_queue) {
    up.bind(4, id).bind(5, attempt);
  } else {
    up.bind(4, now).bind(5, state == v1::JOB_STATE_SUCCEEDED ? 1 : 0).bind(6, id).bind(7, attempt);
  }
  if (!up.run()) return db_error(up);
  if (db_->changes() == 0) return false;  // stale: someone else owns this job now
  if (result != nullptr) {
    if (auto o = store_result(*db_, id, *result); !o.ok()) return o.error();
    // The key is the physics that computed it: a job queued before demd was upgraded
    // and run after is stored under the new version, not the one it was queued with.
    if (!result->provenance().physics_version().empty()) {
      Stmt pv(*db_, "UPDATE jobs SET physics_version = ? WHERE id = ?");
      pv.bind(1, result->provenance().physics_version()).bind(2, id);
      if (!pv.run()) return db_error(pv);
    }
  }
  if (auto o = add_event(*db_, id, now, state_name(state), attempt, event_message); !o.ok()) return o.error();
  if (state == v1::JOB_STATE_SUCCEEDED) {
    // Its queued duplicates are answered now, whatever their place in the queue: a
    // duplicate of low priority would otherwise wait behind every other job for a result
    // that is already stored. Reruns and cluster-held jobs run as asked.
    Stmt dup(*db_,
             "SELECT q.id FROM jobs q JOIN jobs d ON d.id = ? WHERE q.state = 'QUEUED' AND q.rerun = 0 "
             "AND q.cluster_job_id = '' AND q.spec_hash = d.spec_hash AND q.physics_version = d.physics_version "
             "AND d.physics_version != '' AND d.cached_from_job_id IS NULL ORDER BY q.id");
    dup.bind(1, id);
    std::vector<int64_t> twins;
    while (dup.step()) twins.push_back(dup.col_int(0));
    if (dup.failed()) return db_error(dup);
    for (int64_t q : twins) {
      if (auto o = answer_queued_from_twin(*db_, q, id, now); !o.ok()) return o.error();
      if (answered) answered->push_back(q);
    }
  }
  if (auto o = tx.commit(); !o.ok()) return o.error();
  return true;
}

Result<bool> Store::finish_succeeded(int64_t id, int attempt, const v1::JobResult& result,
                                     std::vector<int64_t>* answered) {
  return finish(id, attempt, v1::JOB_STATE_SUCCEEDED, {}, &result, "finished", answered);
}

Result<bool> Store::finish_failed(int64_t id, int attempt, const v1::JobError& error) {
  return finish(id, attempt, v1::JOB_STATE_FAILED, error, nullptr,
                error.field().empty() ? error.message() : error.field() + ": " + error.message());
}

Result<bool> Store::finish_cancelled(int64_t id, int attempt, const std::string& why) {
  v1::JobError e;
  e.set_message(why);
  return finish(id, attempt, v1::JOB_STATE_CANCELLED, e, nullptr, why);
}

Result<bool> Store::requeue(int64_t id, int attempt, const std::string& why) {
  return finish(id, attempt, v1::JOB_STATE_QUEUED, {}, nullptr, why);
}

Result<v1::JobState> Store::cancel(int64_t id, const std::string& why) {
  std::lock_guard lock(mutex_);
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  Stmt sel(*db_, "SELECT state, attempts FROM jobs WHERE id = ?");
  sel.bind(1, id);
  if (!sel.step()) {
    if (sel.failed()) return db_error(sel);
    return not_found("id", "no job " + std::to_string(id));
  }
  auto state = parse_state(sel.col_text(0));
  const int attempts = static_cast<int>(sel.col_int(1));
  if (!state.ok()) return internal("bad state in database for job " + std::to_string(id));
  if (*state != v1::JOB_STATE_QUEUED) return *state;
  const int64_t now = now_unix_ms();
  Stmt up(*db_,
          "UPDATE jobs SET state = 'CANCELLED', error_message = ?, finished_unix_ms = ? WHERE id = ?");
  up.bind(1, why).bind(2, now).bind(3, id);
  if (!up.run()) return db_error(up);
  if (auto o = add_event(*db_, id, now, "CANCELLED", attempts, why); !o.ok()) return o.error();
  if (auto o = tx.commit(); !o.ok()) return o.error();
  return v1::JOB_STATE_CANCELLED;
}

Result<std::vector<RecoveredJob>> Store::recover_running(const std::string& why) {
  std::lock_guard lock(mutex_);
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  Stmt sel(*db_, "SELECT id, attempts, cluster_job_id FROM jobs WHERE state = 'RUNNING' ORDER BY id");
  std::vector<RecoveredJob> out;
  while (sel.step()) out.push_back({sel.col_int(0), static_cast<int>(sel.col_int(1)), sel.col_text(2)});
  if (sel.failed()) return db_error(sel);
  const int64_t now = now_unix_ms();
  Stmt up(*db_, "UPDATE jobs SET state = 'QUEUED', started_unix_ms = NULL WHERE id = ?");
  for (const auto& r : out) {
    up.reset();
    up.bind(1, r.id);
    if (!up.run()) return db_error(up);
    if (auto o = add_event(*db_, r.id, now, "QUEUED", r.attempts, why); !o.ok()) return o.error();
  }
  if (auto o = tx.commit(); !o.ok()) return o.error();
  return out;
}

Status Store::set_cluster_job_id(int64_t id, int attempt, const std::string& cluster_job_id) {
  std::lock_guard lock(mutex_);
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  Stmt up(*db_, "UPDATE jobs SET cluster_job_id = ? WHERE id = ? AND state = 'RUNNING' AND attempts = ?");
  up.bind(1, cluster_job_id).bind(2, id).bind(3, attempt);
  if (!up.run()) return db_error(up);
  if (db_->changes() == 0) return internal("job " + std::to_string(id) + " is no longer running under attempt " +
                                           std::to_string(attempt));
  if (auto o = add_event(*db_, id, now_unix_ms(), "RUNNING", attempt, "on the cluster as Slurm job " + cluster_job_id);
      !o.ok())
    return o.error();
  return tx.commit();
}

Result<std::string> Store::cluster_job_id(int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, "SELECT cluster_job_id FROM jobs WHERE id = ?");
  st.bind(1, id);
  if (st.step()) return st.col_text(0);
  if (st.failed()) return db_error(st);
  return not_found("id", "no job " + std::to_string(id));
}

Result<std::string> Store::job_owner(int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, "SELECT o.name FROM jobs j JOIN owners o ON o.id = j.owner_id WHERE j.id = ?");
  st.bind(1, id);
  if (st.step()) return st.col_text(0);
  if (st.failed()) return db_error(st);
  return not_found("id", "no job " + std::to_string(id));
}

Status Store::delete_job(int64_t id, const std::string& by) {
  std::lock_guard lock(mutex_);
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  Stmt sel(*db_, "SELECT state, sweep_id FROM jobs WHERE id = ?");
  sel.bind(1, id);
  if (!sel.step()) {
    if (sel.failed()) return db_error(sel);
    return not_found("id", "no job " + std::to_string(id));
  }
  const std::string state = sel.col_text(0);
  if (state == "QUEUED" || state == "RUNNING")
    return Error{Error::Code::kFailedPrecondition, "id",
                        "job " + std::to_string(id) + " is " + state + "; cancel it before deleting it"};
  if (!sel.col_null(1))
    return Error{Error::Code::kFailedPrecondition, "id",
                        "job " + std::to_string(id) + " belongs to sweep " + std::to_string(sel.col_int(1)) +
                            "; jobs of a sweep are kept with it"};
  // Jobs answered from this one keep their copied results; only the link goes.
  for (const char* q : {"UPDATE jobs SET cached_from_job_id = NULL WHERE cached_from_job_id = ?",
                        "DELETE FROM results WHERE job_id = ?", "DELETE FROM series WHERE job_id = ?",
                        "DELETE FROM provenance WHERE job_id = ?", "DELETE FROM jobs WHERE id = ?"}) {
    Stmt st(*db_, q);
    st.bind(1, id);
    if (!st.run()) return db_error(st);
  }
  // The job's events stay, closed by who deleted it.
  if (auto o = add_event(*db_, id, now_unix_ms(), "DELETED", 0, by.empty() ? "deleted" : "deleted by " + by); !o.ok())
    return o.error();
  return tx.commit();
}

Result<std::string> Store::add_token(const std::string& user, Role role, int64_t expires_unix_ms,
                                       const std::string& note) {
  // Both are printed by `token list` and in logs: nothing in them may act on a terminal.
  if (user.empty() || user.size() > 64 || !dem::text::is_printable(user))
    return invalid("user", "a token's user is 1..64 printable characters (no control characters)");
  if (note.size() > 1024 || !dem::text::is_printable(note))
    return invalid("note", "a token's note is at most 1024 printable characters (no control characters)");
  std::string salt, secret;
  try {
    salt = random_hex(16);
    secret = random_hex(32);
  } catch (const std::exception& e) {
    return internal(e.what());
  }
  std::lock_guard lock(mutex_);
  Stmt ins(*db_,
           "INSERT INTO tokens(user, role, salt, hash, note, created_unix_ms, expires_unix_ms) "
           "VALUES (?,?,?,?,?,?,?)");
  ins.bind(1, user).bind(2, role_name(role)).bind(3, salt).bind(4, token_hash(salt, secret)).bind(5, note);
  ins.bind(6, now_unix_ms()).bind_opt(7, expires_unix_ms > 0 ? std::optional<int64_t>(expires_unix_ms) : std::nullopt);
  if (!ins.run()) return db_error(ins);
  return format_token(db_->last_insert_rowid(), secret);
}

Result<std::vector<TokenRecord>> Store::list_tokens() {
  std::lock_guard lock(mutex_);
  Stmt st(*db_,
          "SELECT id, user, role, note, created_unix_ms, coalesce(expires_unix_ms, 0), "
          "coalesce(revoked_unix_ms, 0) FROM tokens ORDER BY id");
  std::vector<TokenRecord> out;
  while (st.step())
    out.push_back({st.col_int(0), st.col_text(1), st.col_text(2), st.col_text(3), st.col_int(4), st.col_int(5),
                   st.col_int(6)});
  if (st.failed()) return db_error(st);
  return out;
}

Result<bool> Store::revoke_token(int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt up(*db_, "UPDATE tokens SET revoked_unix_ms = ? WHERE id = ? AND revoked_unix_ms IS NULL");
  up.bind(1, now_unix_ms()).bind(2, id);
  if (!up.run()) return db_error(up);
  return db_->changes() > 0;
}

Result<int64_t> Store::count_valid_tokens() {
  std::lock_guard lock(mutex_);
  Stmt st(*db_,
          "SELECT count(*) FROM tokens WHERE revoked_unix_ms IS NULL AND "
          "(expires_unix_ms IS NULL OR expires_unix_ms > ?)");
  st.bind(1, now_unix_ms());
  if (!st.step()) return db_error(st);
  return st.col_int(0);
}

Result<std::optional<Principal>> Store::verify_token(const std::string& token) {
  const auto parsed = parse_token(token);
  if (!parsed) return std::optional<Principal>();
  std::lock_guard lock(mutex_);
  Stmt st(*db_,
          "SELECT user, role, salt, hash, coalesce(expires_unix_ms, 0), coalesce(revoked_unix_ms, 0) "
          "FROM tokens WHERE id = ?");
  st.bind(1, parsed->id);
  if (!st.step()) {
    if (st.failed()) return db_error(st);
    return std::optional<Principal>();
  }
  const std::string hash = token_hash(st.col_text(2), parsed->secret);
  if (!constant_time_equal(hash, st.col_text(3))) return std::optional<Principal>();
  const int64_t expires = st.col_int(4);
  if (st.col_int(5) != 0 || (expires != 0 && expires <= now_unix_ms())) return std::optional<Principal>();
  const auto role = parse_role(st.col_text(1));
  if (!role) return std::optional<Principal>();
  return std::optional<Principal>(Principal{st.col_text(0), *role, parsed->id});
}

}  // namespace dem::server

namespace dem::server {

namespace {

constexpr const char* kDatasetSelect =
    "SELECT d.id, d.name, coalesce(o.name, ''), d.source, d.created_unix_ms, d.sha256, "
    "(SELECT count(*) FROM measurements m WHERE m.dataset_id = d.id) "
    "FROM datasets d LEFT JOIN owners o ON o.id = d.owner_id";

v1::Dataset row_to_dataset(const Stmt& st) {
  v1::Dataset d;
  d.set_id(st.col_int(0));
  d.set_name(st.col_text(1));
  d.set_owner(st.col_text(2));
  d.set_source(st.col_text(3));
  d.set_created_unix_ms(st.col_int(4));
  d.set_sha256(st.col_text(5));
  d.set_measurement_count(static_cast<int32_t>(st.col_int(6)));
  return d;
}

}  // namespace

Result<v1::Dataset> Store::import_dataset(const NewDataset& ds) {
  int64_t id = 0;
  {
    std::lock_guard lock(mutex_);
    const int64_t now = now_unix_ms();
    Transaction tx(*db_);
    if (!tx.began()) return internal("database busy: " + db_->last_error());
    Stmt taken(*db_, "SELECT id FROM datasets WHERE name = ?");
    taken.bind(1, ds.name);
    if (taken.step())
      return Error{Error::Code::kAlreadyExists, "name",
                          "a dataset named \"" + ds.name + "\" exists already (id " +
                              std::to_string(taken.col_int(0)) + "); import under another name"};
    if (taken.failed()) return db_error(taken);
    auto owner = owner_id(ds.owner, now);
    if (!owner.ok()) return owner.error();
    Stmt st(*db_, "INSERT INTO datasets(name, owner_id, source, created_unix_ms, sha256, csv_text) "
                  "VALUES (?,?,?,?,?,?)");
    st.bind(1, ds.name).bind(2, *owner).bind(3, ds.source).bind(4, now).bind(5, ds.sha256).bind(6, ds.csv);
    if (!st.run()) return db_error(st);
    id = db_->last_insert_rowid();
    Stmt ins(*db_, "INSERT INTO measurements(dataset_id, moisture_percent, observable, value, uncertainty, rps, "
                   "feeder, source, note, line, uncertainty_assumed) VALUES (?,?,?,?,?,?,?,?,?,?,?)");
    for (const auto& m : ds.rows) {
      ins.reset();
      ins.bind(1, id).bind(2, m.moisture_percent()).bind(3, m.observable()).bind(4, m.value());
      ins.bind(5, m.uncertainty());
      if (m.rps() > 0)
        ins.bind(6, m.rps());
      else
        ins.bind_null(6);
      ins.bind(7, m.feeder()).bind(8, m.source()).bind(9, m.note()).bind(10, m.line());
      ins.bind(11, m.uncertainty_assumed() ? 1 : 0);
      if (!ins.run()) return db_error(ins);
    }
    // All rows or none: a failure above rolls the whole import back.
    if (auto o = tx.commit(); !o.ok()) return o.error();
  }
  return get_dataset(id, "");
}

Result<v1::Dataset> Store::get_dataset(int64_t id, const std::string& name) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string(kDatasetSelect) + (name.empty() ? " WHERE d.id = ?" : " WHERE d.name = ?"));
  if (name.empty())
    st.bind(1, id);
  else
    st.bind(1, name);
  if (!st.step()) {
    if (st.failed()) return db_error(st);
    return name.empty() ? not_found("id", "no dataset " + std::to_string(id))
                        : not_found("name", "no dataset named \"" + name + "\"");
  }
  v1::Dataset d = row_to_dataset(st);
  Stmt m(*db_, "SELECT moisture_percent, observable, value, uncertainty, rps, feeder, source, note, line, "
               "uncertainty_assumed FROM measurements WHERE dataset_id = ? ORDER BY id");
  m.bind(1, d.id());
  while (m.step()) {
    auto* r = d.add_measurements();
    r->set_moisture_percent(m.col_double(0));
    r->set_observable(m.col_text(1));
    r->set_value(m.col_double(2));
    r->set_uncertainty(m.col_double(3));
    r->set_rps(m.col_null(4) ? 0.0 : m.col_double(4));
    r->set_feeder(m.col_text(5));
    r->set_source(m.col_text(6));
    r->set_note(m.col_text(7));
    r->set_line(static_cast<int32_t>(m.col_int(8)));
    r->set_uncertainty_assumed(m.col_int(9) != 0);
  }
  if (m.failed()) return db_error(m);
  return d;
}

Result<v1::ListDatasetsResponse> Store::list_datasets(const v1::ListDatasetsRequest& req) {
  const int page = req.page_size() <= 0 ? kDefaultPageSize : std::min(req.page_size(), kMaxPageSize);
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string(kDatasetSelect) + (req.page_token() != 0 ? " WHERE d.id < ?" : " WHERE 1") +
                    " ORDER BY d.id DESC LIMIT ?");
  int i = 1;
  if (req.page_token() != 0) st.bind(i++, req.page_token());
  st.bind(i, static_cast<int64_t>(page + 1));
  v1::ListDatasetsResponse resp;
  while (st.step()) {
    if (resp.datasets_size() == page) {
      resp.set_next_page_token(resp.datasets(page - 1).id());
      break;
    }
    *resp.add_datasets() = row_to_dataset(st);
  }
  if (st.failed()) return db_error(st);
  return resp;
}

namespace {

constexpr const char* kEmulatorSelect =
    "SELECT e.name, o.name, e.physics_version, e.preset, e.created_unix_ms, e.updated_unix_ms, e.sha256, e.runs, "
    "e.succeeded_runs FROM emulators e JOIN owners o ON o.id = e.owner_id";

v1::Emulator row_to_emulator(const Stmt& st, const std::string& physics_version) {
  v1::Emulator e;
  e.set_name(st.col_text(0));
  e.set_owner(st.col_text(1));
  e.set_physics_version(st.col_text(2));
  e.set_preset(st.col_text(3));
  e.set_created_unix_ms(st.col_int(4));
  e.set_updated_unix_ms(st.col_int(5));
  e.set_sha256(st.col_text(6));
  e.set_runs(static_cast<int32_t>(st.col_int(7)));
  e.set_succeeded_runs(static_cast<int32_t>(st.col_int(8)));
  e.set_stale(e.physics_version() != physics_version);
  return e;
}

}  // namespace

Result<v1::Emulator> Store::put_emulator(const v1::Emulator& e, bool replace_any_owner) {
  std::lock_guard lock(mutex_);
  const int64_t now = now_unix_ms();
  Transaction tx(*db_);
  if (!tx.began()) return internal("database busy: " + db_->last_error());
  auto owner = owner_id(e.owner(), now);
  if (!owner.ok()) return owner.error();
  {
    Stmt cur(*db_, "SELECT o.name FROM emulators e JOIN owners o ON o.id = e.owner_id WHERE e.name = ?");
    cur.bind(1, e.name());
    if (cur.step() && cur.col_text(0) != e.owner() && !replace_any_owner)
      return Error{Error::Code::kPermissionDenied, "name",
                          "emulator \"" + e.name() + "\" belongs to " + cur.col_text(0) +
                              ": only its owner or an admin may replace it"};
    if (cur.failed()) return db_error(cur);
  }
  Stmt up(*db_,
          "INSERT INTO emulators(name, owner_id, physics_version, preset, sha256, runs, succeeded_runs, json, "
          "created_unix_ms, updated_unix_ms) VALUES (?,?,?,?,?,?,?,?,?,?) ON CONFLICT(name) DO UPDATE SET "
          "owner_id = excluded.owner_id, physics_version = excluded.physics_version, preset = excluded.preset, "
          "sha256 = excluded.sha256, runs = excluded.runs, succeeded_runs = excluded.succeeded_runs, "
          "json = excluded.json, updated_unix_ms = excluded.updated_unix_ms");
  up.bind(1, e.name()).bind(2, *owner).bind(3, e.physics_version()).bind(4, e.preset()).bind(5, e.sha256());
  up.bind(6, static_cast<int64_t>(e.runs())).bind(7, static_cast<int64_t>(e.succeeded_runs())).bind(8, e.json());
  up.bind(9, now).bind(10, now);
  if (!up.run()) return db_error(up);
  if (auto o = tx.commit(); !o.ok()) return o.error();
  Stmt st(*db_, std::string(kEmulatorSelect) + " WHERE e.name = ?");
  st.bind(1, e.name());
  if (!st.step()) return db_error(st);
  return row_to_emulator(st, physics_version_);
}

Result<v1::Emulator> Store::get_emulator(const std::string& name) {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string(kEmulatorSelect) + " WHERE e.name = ?");
  st.bind(1, name);
  if (!st.step()) {
    if (st.failed()) return db_error(st);
    return not_found("name", "no emulator named \"" + name + "\"");
  }
  v1::Emulator e = row_to_emulator(st, physics_version_);
  Stmt j(*db_, "SELECT json FROM emulators WHERE name = ?");
  j.bind(1, name);
  if (!j.step()) return db_error(j);
  e.set_json(j.col_text(0));
  return e;
}

Result<v1::ListEmulatorsResponse> Store::list_emulators() {
  std::lock_guard lock(mutex_);
  Stmt st(*db_, std::string(kEmulatorSelect) + " ORDER BY e.name LIMIT 10000");
  v1::ListEmulatorsResponse resp;
  while (st.step()) *resp.add_emulators() = row_to_emulator(st, physics_version_);
  if (st.failed()) return db_error(st);
  return resp;
}

}  // namespace dem::server
