#include "sqlite.hpp"

namespace dem::server::sql {

Db::~Db() {
  if (db_ != nullptr) sqlite3_close_v2(db_);
}

Db& Db::operator=(Db&& o) noexcept {
  if (this != &o) {
    if (db_ != nullptr) sqlite3_close_v2(db_);
    db_ = o.db_;
    o.db_ = nullptr;
  }
  return *this;
}

Result<Db> Db::open(const std::string& path, int busy_timeout_ms) {
  sqlite3* raw = nullptr;
  const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &raw, flags, nullptr);
  Db db(raw);  // owns raw even on failure, as sqlite3_open_v2 asks
  if (rc != SQLITE_OK) {
    return Error{Error::Code::kFailedPrecondition, "db",
                        "cannot open database " + path + ": " + db.last_error()};
  }
  sqlite3_busy_timeout(raw, busy_timeout_ms);
  sqlite3_extended_result_codes(raw, 1);
  return db;
}

Status Db::exec(const char* sql) {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &msg) != SQLITE_OK) {
    std::string text = msg != nullptr ? msg : "unknown SQLite error";
    sqlite3_free(msg);
    return internal("SQLite: " + text);
  }
  return {};
}

std::string Db::last_error() const {
  return db_ != nullptr ? sqlite3_errmsg(db_) : "no database";
}

Stmt::Stmt(Db& db, std::string_view sql) : db_(db) {
  if (sqlite3_prepare_v3(db.get(), sql.data(), static_cast<int>(sql.size()), 0, &st_, nullptr) !=
      SQLITE_OK) {
    prepare_error_ = db.last_error();
    st_ = nullptr;
    failed_ = true;
  }
}

Stmt::~Stmt() {
  if (st_ != nullptr) sqlite3_finalize(st_);
}

Stmt& Stmt::bind(int i, int64_t v) {
  if (st_ != nullptr && sqlite3_bind_int64(st_, i, v) != SQLITE_OK) failed_ = true;
  return *this;
}
Stmt& Stmt::bind(int i, double v) {
  if (st_ != nullptr && sqlite3_bind_double(st_, i, v) != SQLITE_OK) failed_ = true;
  return *this;
}
Stmt& Stmt::bind(int i, std::string_view v) {
  if (st_ != nullptr &&
      sqlite3_bind_text(st_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT) != SQLITE_OK)
    failed_ = true;
  return *this;
}
Stmt& Stmt::bind_null(int i) {
  if (st_ != nullptr && sqlite3_bind_null(st_, i) != SQLITE_OK) failed_ = true;
  return *this;
}
Stmt& Stmt::bind_opt(int i, std::optional<int64_t> v) {
  return v ? bind(i, *v) : bind_null(i);
}

bool Stmt::step() {
  if (st_ == nullptr || failed_) return false;
  const int rc = sqlite3_step(st_);
  if (rc == SQLITE_ROW) return true;
  if (rc != SQLITE_DONE) failed_ = true;
  return false;
}

bool Stmt::run() {
  step();
  return !failed_;
}

void Stmt::reset() {
  if (st_ == nullptr) return;
  sqlite3_reset(st_);
  sqlite3_clear_bindings(st_);
  failed_ = false;
}

std::string Stmt::error() const {
  if (st_ == nullptr) return "prepare failed: " + prepare_error_;
  return db_.last_error();
}

std::string Stmt::col_text(int i) const {
  const auto* p = sqlite3_column_text(st_, i);
  if (p == nullptr) return {};
  return std::string(reinterpret_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(st_, i)));
}

Transaction::Transaction(Db& db) : db_(db) { began_ = db_.exec("BEGIN IMMEDIATE").ok(); }

Transaction::~Transaction() {
  if (began_ && !done_) (void)db_.exec("ROLLBACK");
}

Status Transaction::commit() {
  if (!began_) return internal("transaction did not begin: " + db_.last_error());
  Status o = db_.exec("COMMIT");
  if (o.ok()) done_ = true;
  return o;
}

}  // namespace dem::server::sql
