#pragma once

// A thin RAII layer over SQLite's C API: prepared statements, one-shot SQL, write transactions
// and connections closed on every path. It knows nothing of the journal's schema; the journal
// (evolve/journal.cpp) builds on it. Every failure goes through the caller's `Fail`, which names
// the database by its path and throws the caller's error type (the journal's: JournalError).

#include <cstdint>
#include <string>
#include <string_view>

struct sqlite3;
struct sqlite3_stmt;

namespace orni::evolve::sqlite {

// Called with the database's path and what failed ("storing meta: disk I/O error"); it must
// throw (the wrapper never continues after it).
using Fail = void (*)(const std::string& path, const std::string& what);

// Calls `fail` with `what` and SQLite's last message on `db` ("what: message").
[[noreturn]] void fail_last_error(Fail fail, const std::string& path, const std::string& what,
                                  sqlite3* db);

// `s` with its line breaks replaced by spaces: SQLite's messages in a one-line error.
std::string one_line(std::string s);

// A prepared statement, finalized when it goes out of scope. `what` names it in errors.
class Stmt {
 public:
  Stmt(sqlite3* db, const std::string& path, const char* sql, std::string what, Fail fail);
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  ~Stmt();

  void bind(int i, std::int64_t v);
  void bind(int i, int v);
  void bind(int i, double v);
  void bind(int i, std::string_view v);
  void bind(int i, const char* v) { bind(i, std::string_view(v)); }
  void bind(int i, const std::string& v) { bind(i, std::string_view(v)); }
  void bind_null(int i);
  void bind_blob(int i, const std::string& v);

  // True for a row, false when done.
  bool step();
  void run() {
    while (step()) {
    }
  }
  // Runs to the end; false on an error (sqlite3_errmsg says which), for a caller that names
  // what failed itself.
  bool try_run();
  void reset();

  bool is_null(int col) const;
  std::int64_t int64(int col) const;
  int integer(int col) const;
  double real(int col) const;
  std::string text(int col) const;
  std::string blob(int col) const;

 private:
  void check(int rc);
  [[noreturn]] void fail_here();

  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  const std::string& path_;
  std::string what_;
  Fail fail_;
};

// Runs `sql` (any number of statements, no results).
void exec(sqlite3* db, const std::string& path, const char* sql, const std::string& what,
          Fail fail);

// A write transaction: BEGIN IMMEDIATE takes the write lock up front (so two writers wait for
// each other through the busy timeout instead of deadlocking), rolled back unless committed.
class Transaction {
 public:
  Transaction(sqlite3* db, const std::string& path, std::string what, Fail fail);
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction();
  void commit();

 private:
  sqlite3* db_;
  const std::string& path_;
  std::string what_;
  Fail fail_;
};

// Opens a connection (to `path`, or to the URI `uri` if given) with SQLite's flags `flags`, a
// busy timeout of `busy_timeout_ms` and primary result codes only; on failure closes the handle
// and calls `fail` ("cannot open: ...").
sqlite3* open(const std::string& path, int flags, const std::string& uri, int busy_timeout_ms,
              Fail fail);

// Closes `db` if an exception leaves the scope before release().
struct DbGuard {
  sqlite3* db;
  ~DbGuard();
  sqlite3* release();
};

}  // namespace orni::evolve::sqlite
