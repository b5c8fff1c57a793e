#include "evolve/sqlite.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <cstdlib>
#include <utility>

namespace orni::evolve::sqlite {
namespace {

// `fail` must throw; should one return, the process stops rather than run on a failed call.
[[noreturn]] void fail_with(Fail fail, const std::string& path, const std::string& what) {
  fail(path, what);
  std::abort();
}

}  // namespace

void fail_last_error(Fail fail, const std::string& path, const std::string& what, sqlite3* db) {
  fail_with(fail, path,
            what + ": " + one_line(db != nullptr ? sqlite3_errmsg(db) : "out of memory"));
}

std::string one_line(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  std::replace(s.begin(), s.end(), '\r', ' ');
  return s;
}

// ---- Stmt -------------------------------------------------------------------------------------

Stmt::Stmt(sqlite3* db, const std::string& path, const char* sql, std::string what, Fail fail)
    : db_(db), path_(path), what_(std::move(what)), fail_(fail) {
  if (sqlite3_prepare_v2(db_, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
    sqlite3_finalize(stmt_);
    stmt_ = nullptr;
    fail_here();
  }
}

Stmt::~Stmt() { sqlite3_finalize(stmt_); }

void Stmt::bind(int i, std::int64_t v) { check(sqlite3_bind_int64(stmt_, i, v)); }
void Stmt::bind(int i, int v) { check(sqlite3_bind_int(stmt_, i, v)); }
void Stmt::bind(int i, double v) { check(sqlite3_bind_double(stmt_, i, v)); }
void Stmt::bind(int i, std::string_view v) {
  check(sqlite3_bind_text64(stmt_, i, v.data(), v.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
}
void Stmt::bind_null(int i) { check(sqlite3_bind_null(stmt_, i)); }
void Stmt::bind_blob(int i, const std::string& v) {
  check(sqlite3_bind_blob64(stmt_, i, v.data(), v.size(), SQLITE_TRANSIENT));
}

bool Stmt::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  fail_here();
}

bool Stmt::try_run() {
  int rc = 0;
  while ((rc = sqlite3_step(stmt_)) == SQLITE_ROW) {
  }
  return rc == SQLITE_DONE;
}

void Stmt::reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

bool Stmt::is_null(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
std::int64_t Stmt::int64(int col) const { return sqlite3_column_int64(stmt_, col); }
int Stmt::integer(int col) const { return sqlite3_column_int(stmt_, col); }
double Stmt::real(int col) const { return sqlite3_column_double(stmt_, col); }

std::string Stmt::text(int col) const {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, col));
  const int n = sqlite3_column_bytes(stmt_, col);
  return p != nullptr ? std::string(p, static_cast<std::size_t>(n)) : std::string();
}

std::string Stmt::blob(int col) const {
  const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, col));
  const int n = sqlite3_column_bytes(stmt_, col);
  return p != nullptr ? std::string(p, static_cast<std::size_t>(n)) : std::string();
}

void Stmt::check(int rc) {
  if (rc != SQLITE_OK) fail_here();
}

void Stmt::fail_here() { fail_last_error(fail_, path_, what_, db_); }

// ---- exec, Transaction ------------------------------------------------------------------------

void exec(sqlite3* db, const std::string& path, const char* sql, const std::string& what,
          Fail fail) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err != nullptr ? err : sqlite3_errmsg(db);
    sqlite3_free(err);
    fail_with(fail, path, what + ": " + one_line(msg));
  }
}

Transaction::Transaction(sqlite3* db, const std::string& path, std::string what, Fail fail)
    : db_(db), path_(path), what_(std::move(what)), fail_(fail) {
  exec(db_, path_, "BEGIN IMMEDIATE", what_, fail_);
}

Transaction::~Transaction() {
  // SQLite may already have rolled back on some errors; never throw from here.
  if (db_ != nullptr && sqlite3_get_autocommit(db_) == 0) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
}

void Transaction::commit() {
  exec(db_, path_, "COMMIT", what_, fail_);
  db_ = nullptr;
}

// ---- Connections ------------------------------------------------------------------------------

sqlite3* open(const std::string& path, int flags, const std::string& uri, int busy_timeout_ms,
              Fail fail) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(uri.empty() ? path.c_str() : uri.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    const std::string msg = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close_v2(db);
    fail_with(fail, path, "cannot open: " + one_line(msg));
  }
  sqlite3_busy_timeout(db, busy_timeout_ms);
  sqlite3_extended_result_codes(db, 0);
  return db;
}

DbGuard::~DbGuard() { sqlite3_close_v2(db); }

sqlite3* DbGuard::release() { return std::exchange(db, nullptr); }

}  // namespace orni::evolve::sqlite
