#pragma once
// Thin RAII over the SQLite C API, private to the server (no <sqlite3.h> in public
// headers). Handles are move-only; a Transaction rolls back unless committed; every
// statement is prepared and bound, never built from request text.
#include <sqlite3.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "dem/server/errors.hpp"

namespace dem::server::sql {

class Db {
 public:
  Db() = default;
  ~Db();
  Db(const Db&) = delete;
  Db& operator=(const Db&) = delete;
  Db(Db&& o) noexcept : db_(o.db_) { o.db_ = nullptr; }
  Db& operator=(Db&& o) noexcept;

  static Result<Db> open(const std::string& path, int busy_timeout_ms);
  sqlite3* get() const { return db_; }
  // For fixed DDL and pragmas only (no parameters, no request text).
  Status exec(const char* sql);
  std::string last_error() const;
  int64_t last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }
  int changes() const { return sqlite3_changes(db_); }

 private:
  explicit Db(sqlite3* db) : db_(db) {}
  sqlite3* db_ = nullptr;
};

class Stmt {
 public:
  Stmt(Db& db, std::string_view sql);  // check ok() before use
  ~Stmt();
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  bool ok() const { return st_ != nullptr; }
  const std::string& prepare_error() const { return prepare_error_; }

  // Binding: 1-based indices, as in SQLite.
  Stmt& bind(int i, int64_t v);
  Stmt& bind(int i, int v) { return bind(i, static_cast<int64_t>(v)); }
  Stmt& bind(int i, double v);
  Stmt& bind(int i, std::string_view v);
  Stmt& bind(int i, const char* v) { return bind(i, std::string_view(v)); }
  Stmt& bind(int i, const std::string& v) { return bind(i, std::string_view(v)); }
  Stmt& bind_null(int i);
  // Binds NULL for nullopt.
  Stmt& bind_opt(int i, std::optional<int64_t> v);

  // true: a row is ready; false: done. Errors land in error().
  bool step();
  // Runs a statement that returns no rows; false on error.
  bool run();
  void reset();
  bool failed() const { return failed_; }
  std::string error() const;

  int64_t col_int(int i) const { return sqlite3_column_int64(st_, i); }
  double col_double(int i) const { return sqlite3_column_double(st_, i); }
  bool col_null(int i) const { return sqlite3_column_type(st_, i) == SQLITE_NULL; }
  std::string col_text(int i) const;

 private:
  Db& db_;
  sqlite3_stmt* st_ = nullptr;
  std::string prepare_error_;
  bool failed_ = false;
};

// BEGIN IMMEDIATE so that two writers never deadlock upgrading a read lock; rolls back in
// the destructor unless commit() succeeded.
class Transaction {
 public:
  explicit Transaction(Db& db);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  bool began() const { return began_; }
  Status commit();

 private:
  Db& db_;
  bool began_ = false;
  bool done_ = false;
};

}  // namespace dem::server::sql
