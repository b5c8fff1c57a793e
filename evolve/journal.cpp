#include "evolve/journal.hpp"

#include <sys/file.h>

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <ctime>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

// Storage choices, once for the whole file:
//  * WAL journal mode: `orni report` can read a journal while a run writes it without either
//    blocking the other, and a reader opened after a crash simply ignores uncommitted frames
//    (no hot-journal rollback, which a read-only connection could not do).
//  * synchronous=FULL: the WAL is fsync'ed at every commit. For a process kill (SIGKILL, OOM)
//    NORMAL would already suffice — a committed WAL transaction is in the OS page cache when
//    COMMIT returns and survives the process — but FULL also survives power loss or a kernel
//    crash, and costs one fsync per batch of evaluations, which is nothing next to them.
//  * Genes and metrics are text with the shortest representation that reads back as the same
//    double (std::to_chars / std::from_chars: exact, locale-independent, readable in the
//    sqlite3 shell). Fitness is a REAL column (an IEEE double, exact) except that SQLite stores
//    an integral REAL as an integer, so a fitness of -0.0 reads back as +0.0 (equal by ==, so it
//    ranks the same). Non-finite fitness is refused: SQLite would store NaN as NULL, i.e. "no
//    result".

namespace orni::evolve {
namespace {

constexpr int kApplicationId = 0x4F524E49;  // 'ORNI'
constexpr int kBusyTimeoutMs = 10000;

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw JournalError("journal " + path + ": " + what);
}

std::string one_line(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  std::replace(s.begin(), s.end(), '\r', ' ');
  return s;
}

[[noreturn]] void fail_sqlite(const std::string& path, const std::string& what, sqlite3* db) {
  fail(path, what + ": " + one_line(db != nullptr ? sqlite3_errmsg(db) : "out of memory"));
}

// ---- Text encodings -------------------------------------------------------------------------

std::string format_double(double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

bool parse_double(std::string_view s, double& out) {
  if (s.empty()) return false;
  const char* first = s.data();
  const char* last = s.data() + s.size();
  // from_chars takes no leading '+' (to_chars never writes one) and no spaces.
  const auto r = std::from_chars(first, last, out);
  return r.ec == std::errc() && r.ptr == last;
}

// "[g0,g1,...]": a JSON array.
std::string encode_genes(const std::vector<double>& genes) {
  std::string s = "[";
  for (std::size_t i = 0; i < genes.size(); ++i) {
    if (i > 0) s += ',';
    s += format_double(genes[i]);
  }
  s += ']';
  return s;
}

bool decode_genes(std::string_view s, std::vector<double>& out) {
  out.clear();
  if (s.size() < 2 || s.front() != '[' || s.back() != ']') return false;
  s = s.substr(1, s.size() - 2);
  if (s.empty()) return true;
  for (;;) {
    const std::size_t comma = s.find(',');
    double v = 0;
    if (!parse_double(s.substr(0, comma), v)) return false;
    out.push_back(v);
    if (comma == std::string_view::npos) return true;
    s.remove_prefix(comma + 1);
  }
}

// "name=value;name=value": in names '\' ';' and newline are escaped as "\\" "\;" "\n" (so the
// text stays one line); a value is never escaped and holds no '=' or ';', so the value of an
// item is what follows its last '='.
std::string encode_metrics(const std::vector<std::pair<std::string, double>>& metrics) {
  std::string s;
  for (std::size_t i = 0; i < metrics.size(); ++i) {
    if (i > 0) s += ';';
    for (const char c : metrics[i].first) {
      if (c == '\\' || c == ';') {
        s += '\\';
        s += c;
      } else if (c == '\n') {
        s += "\\n";
      } else {
        s += c;
      }
    }
    s += '=';
    s += format_double(metrics[i].second);
  }
  return s;
}

bool decode_metrics(std::string_view s, std::vector<std::pair<std::string, double>>& out) {
  out.clear();
  if (s.empty()) return true;
  std::size_t i = 0;
  for (;;) {
    // One item, up to an unescaped ';' or the end; the name is unescaped as we go and the
    // position of the last '=' remembered.
    std::string item;
    std::size_t last_eq = std::string::npos;
    while (i < s.size() && s[i] != ';') {
      if (s[i] == '\\') {
        if (i + 1 >= s.size()) return false;
        const char e = s[i + 1];
        if (e == '\\' || e == ';') {
          item += e;
        } else if (e == 'n') {
          item += '\n';
        } else {
          return false;
        }
        i += 2;
      } else {
        if (s[i] == '=') last_eq = item.size();
        item += s[i];
        ++i;
      }
    }
    if (last_eq == std::string::npos) return false;
    double v = 0;
    if (!parse_double(std::string_view(item).substr(last_eq + 1), v)) return false;
    out.emplace_back(item.substr(0, last_eq), v);
    if (i >= s.size()) return true;
    ++i;                              // the ';'
    if (i >= s.size()) return false;  // a trailing ';'
  }
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  const std::size_t n = std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return std::string(buf, n);
}

// ---- Thin RAII over the C API ---------------------------------------------------------------

class Stmt {
 public:
  Stmt(sqlite3* db, const std::string& path, const char* sql, std::string what)
      : db_(db), path_(path), what_(std::move(what)) {
    if (sqlite3_prepare_v2(db_, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
      sqlite3_finalize(stmt_);
      stmt_ = nullptr;
      fail_sqlite(path_, what_, db_);
    }
  }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  ~Stmt() { sqlite3_finalize(stmt_); }

  void bind(int i, std::int64_t v) { check(sqlite3_bind_int64(stmt_, i, v)); }
  void bind(int i, int v) { check(sqlite3_bind_int(stmt_, i, v)); }
  void bind(int i, double v) { check(sqlite3_bind_double(stmt_, i, v)); }
  void bind(int i, std::string_view v) {
    check(sqlite3_bind_text64(stmt_, i, v.data(), v.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
  }
  void bind(int i, const char* v) { bind(i, std::string_view(v)); }
  void bind(int i, const std::string& v) { bind(i, std::string_view(v)); }
  void bind_null(int i) { check(sqlite3_bind_null(stmt_, i)); }
  void bind_blob(int i, const std::string& v) {
    check(sqlite3_bind_blob64(stmt_, i, v.data(), v.size(), SQLITE_TRANSIENT));
  }

  // True for a row, false when done.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail_sqlite(path_, what_, db_);
  }
  void run() {
    while (step()) {
    }
  }
  void reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }

  bool is_null(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  std::int64_t int64(int col) const { return sqlite3_column_int64(stmt_, col); }
  int integer(int col) const { return sqlite3_column_int(stmt_, col); }
  double real(int col) const { return sqlite3_column_double(stmt_, col); }
  std::string text(int col) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, col));
    const int n = sqlite3_column_bytes(stmt_, col);
    return p != nullptr ? std::string(p, static_cast<std::size_t>(n)) : std::string();
  }
  std::string blob(int col) const {
    const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, col));
    const int n = sqlite3_column_bytes(stmt_, col);
    return p != nullptr ? std::string(p, static_cast<std::size_t>(n)) : std::string();
  }

 private:
  void check(int rc) {
    if (rc != SQLITE_OK) fail_sqlite(path_, what_, db_);
  }

  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  const std::string& path_;
  std::string what_;
};

void exec(sqlite3* db, const std::string& path, const char* sql, const std::string& what) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err != nullptr ? err : sqlite3_errmsg(db);
    sqlite3_free(err);
    fail(path, what + ": " + one_line(msg));
  }
}

// A write transaction: BEGIN IMMEDIATE takes the write lock up front (so two writers wait for
// each other through the busy timeout instead of deadlocking), rolled back unless committed.
class Transaction {
 public:
  Transaction(sqlite3* db, const std::string& path, std::string what)
      : db_(db), path_(path), what_(std::move(what)) {
    exec(db_, path_, "BEGIN IMMEDIATE", what_);
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction() {
    // SQLite may already have rolled back on some errors; never throw from here.
    if (db_ != nullptr && sqlite3_get_autocommit(db_) == 0) {
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    }
  }
  void commit() {
    exec(db_, path_, "COMMIT", what_);
    db_ = nullptr;
  }

 private:
  sqlite3* db_;
  const std::string& path_;
  std::string what_;
};

// Opens a connection; on failure closes the handle and throws.
sqlite3* open_db(const std::string& path, int flags) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    const std::string msg = db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
    sqlite3_close_v2(db);
    fail(path, "cannot open: " + one_line(msg));
  }
  sqlite3_busy_timeout(db, kBusyTimeoutMs);
  sqlite3_extended_result_codes(db, 0);
  return db;
}

// Closes `db` if an exception leaves the scope before release().
struct DbGuard {
  sqlite3* db;
  ~DbGuard() { sqlite3_close_v2(db); }
  sqlite3* release() { return std::exchange(db, nullptr); }
};

// The checks before a journal is used run on a read-only connection, so that a refused file is
// never written. A failed statement is classified by SQLite's result code.
[[noreturn]] void refuse(const std::string& path, int code, const std::string& msg,
                         const std::string& what) {
  switch (code) {
    case SQLITE_NOTADB:
      fail(path, "is not an Orni journal (not a SQLite database)");
    case SQLITE_CORRUPT:
      fail(path, "is corrupt: " + one_line(msg));
    default:
      fail(path, "cannot read it (" + what + "): " + one_line(msg));
  }
}

// First column of the first row of `sql` (NULL / no row: empty), or refuse().
std::string check_query(const std::string& path, sqlite3* db, const char* sql,
                        const std::string& what, int* extra_rows = nullptr) {
  sqlite3_stmt* stmt = nullptr;
  if (sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr) != SQLITE_OK) {
    const int code = sqlite3_errcode(db);
    const std::string msg = sqlite3_errmsg(db);
    sqlite3_finalize(stmt);
    refuse(path, code, msg, what);
  }
  std::string first;
  int rows = 0;
  int rc = 0;
  while ((rc = sqlite3_step(stmt)) == SQLITE_ROW) {
    if (rows == 0) {
      const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
      if (p != nullptr) first = p;
    }
    ++rows;
  }
  if (rc != SQLITE_DONE) {
    const int code = sqlite3_errcode(db);
    const std::string msg = sqlite3_errmsg(db);
    sqlite3_finalize(stmt);
    refuse(path, code, msg, what);
  }
  sqlite3_finalize(stmt);
  if (extra_rows != nullptr) *extra_rows = rows > 1 ? rows - 1 : 0;
  return first;
}

void check_journal(const std::string& path, sqlite3* db) {
  const std::string app = check_query(path, db, "PRAGMA application_id", "application_id");
  if (app != std::to_string(kApplicationId)) fail(path, "is not an Orni journal");
  const std::string version = check_query(path, db, "PRAGMA user_version", "user_version");
  if (version != std::to_string(kJournalSchemaVersion)) {
    fail(path, "was written with journal schema " + version + "; this orni reads schema " +
                   std::to_string(kJournalSchemaVersion));
  }
  int more = 0;
  const std::string check = check_query(path, db, "PRAGMA quick_check", "quick_check", &more);
  if (check != "ok") {
    fail(path, "is corrupt: " + one_line(check) +
                   (more > 0 ? " (and " + std::to_string(more) + " more problems)" : ""));
  }
  const std::string seed =
      check_query(path, db, "SELECT value FROM meta WHERE key = 'seed'", "its seed");
  if (seed.empty()) fail(path, "is corrupt: it has no seed");
}

sqlite3* open_checked(const std::string& path, bool read_only) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) fail(path, "does not exist");
    fail(path, std::string("cannot open: ") + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) fail(path, "is not a regular file");
  DbGuard ro{open_db(path, SQLITE_OPEN_READONLY)};
  check_journal(path, ro.db);
  if (read_only) return ro.release();
  sqlite3_close_v2(ro.release());
  DbGuard rw{open_db(path, SQLITE_OPEN_READWRITE)};
  exec(rw.db, path, "PRAGMA synchronous = FULL", "setting synchronous");  // per connection
  return rw.release();
}

bool is_reserved_meta(const std::string& key) {
  return key == "schema_version" || key == "seed" || key == "created_utc";
}

void bind_result(Stmt& st, int first, const Result& r) {
  st.bind(first, r.fitness);
  st.bind(first + 1, r.ok ? 1 : 0);
  st.bind(first + 2, r.outcome);
  st.bind(first + 3, r.reason);
  st.bind(first + 4, encode_metrics(r.metrics));
}

}  // namespace

// ---- Journal --------------------------------------------------------------------------------

Journal::Journal(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}

Journal::Journal(Journal&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)),
      path_(std::move(other.path_)),
      lock_fd_(std::exchange(other.lock_fd_, -1)) {}

Journal& Journal::operator=(Journal&& other) noexcept {
  if (this != &other) {
    sqlite3_close_v2(db_);
    if (lock_fd_ >= 0) ::close(lock_fd_);
    db_ = std::exchange(other.db_, nullptr);
    path_ = std::move(other.path_);
    lock_fd_ = std::exchange(other.lock_fd_, -1);
  }
  return *this;
}

Journal::~Journal() {
  sqlite3_close_v2(db_);
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

void Journal::lock_for_writing() {
  // One writer per journal: two runs appending to one journal would fail on their first
  // duplicate row at best. flock is independent of SQLite's own POSIX locks on Linux, and the
  // kernel drops it when the process dies, so a killed run never leaves a stale lock.
  const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path_, "cannot be opened for locking");
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd);
    fail(path_, "is in use by another orni process");
  }
  lock_fd_ = fd;
}

Journal Journal::create(const std::string& path,
                        const std::vector<std::pair<std::string, std::string>>& config,
                        std::uint64_t seed) {
  if (path.empty()) throw JournalError("journal: empty path");
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) fail(path, "already exists; refusing to overwrite it");
  // A WAL (or rollback journal) left by a deleted database of the same name would be replayed
  // into the new file by SQLite: refuse it rather than resurrect or remove it.
  for (const char* suffix : {"-wal", "-shm", "-journal"}) {
    if (::lstat((path + suffix).c_str(), &st) == 0) {
      fail(path, path + suffix + " exists (left by an earlier database?); refusing to create");
    }
  }
  // O_CREAT | O_EXCL checks and creates in one step, so a file that appeared since is refused
  // too: an existing file (or a symlink, even a dangling one) is never opened.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    if (errno == EEXIST) fail(path, "already exists; refusing to overwrite it");
    fail(path, std::string("cannot create: ") + std::strerror(errno));
  }
  ::close(fd);
  // From here on the file (and any -wal / -shm) is ours: remove them if creation fails.
  struct Remove {
    const std::string& path;
    bool keep = false;
    ~Remove() {
      if (keep) return;
      ::unlink(path.c_str());
      ::unlink((path + "-wal").c_str());
      ::unlink((path + "-shm").c_str());
    }
  } remove{path};

  DbGuard db{open_db(path, SQLITE_OPEN_READWRITE)};
  {
    Stmt mode(db.db, path, "PRAGMA journal_mode = WAL", "setting WAL journal mode");
    if (!mode.step() || mode.text(0) != "wal") fail(path, "cannot use WAL journal mode");
  }
  exec(db.db, path, "PRAGMA synchronous = FULL", "setting synchronous");
  {
    Transaction tx(db.db, path, "creating the journal");
    const std::string pragmas = "PRAGMA application_id = " + std::to_string(kApplicationId) +
                                "; PRAGMA user_version = " + std::to_string(kJournalSchemaVersion) +
                                ";";
    exec(db.db, path, pragmas.c_str(), "creating the journal");
    exec(db.db, path,
         "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);"
         "CREATE TABLE config(ord INTEGER PRIMARY KEY, key TEXT NOT NULL, value TEXT NOT NULL);"
         "CREATE TABLE individuals("
         "  id INTEGER PRIMARY KEY,"
         "  generation INTEGER NOT NULL,"
         "  slot INTEGER NOT NULL,"
         "  genes TEXT NOT NULL,"
         "  origin TEXT NOT NULL,"
         "  parent_a INTEGER,"
         "  parent_b INTEGER,"
         "  inherited INTEGER NOT NULL,"
         "  evaluated_utc TEXT,"
         "  fitness REAL,"
         "  ok INTEGER,"
         "  outcome TEXT,"
         "  reason TEXT,"
         "  metrics TEXT,"
         "  UNIQUE(generation, slot));"
         "CREATE TABLE generations("
         "  generation INTEGER PRIMARY KEY,"
         "  complete INTEGER NOT NULL,"
         "  evaluated INTEGER,"
         "  failed INTEGER,"
         "  best REAL,"
         "  mean REAL,"
         "  median REAL,"
         "  worst REAL,"
         "  wall_s REAL);",
         "creating the schema");
    {
      Stmt meta(db.db, path, "INSERT INTO meta(key, value) VALUES (?, ?)", "storing meta");
      const std::pair<const char*, std::string> rows[] = {
          {"schema_version", std::to_string(kJournalSchemaVersion)},
          {"seed", std::to_string(seed)},
          {"created_utc", utc_now()},
      };
      for (const auto& [k, v] : rows) {
        meta.reset();
        meta.bind(1, k);
        meta.bind(2, v);
        meta.run();
      }
      Stmt cfg(db.db, path, "INSERT INTO config(ord, key, value) VALUES (?, ?, ?)",
               "storing the config");
      std::int64_t ord = 0;
      for (const auto& [k, v] : config) {
        cfg.reset();
        cfg.bind(1, ord++);
        cfg.bind(2, k);
        cfg.bind(3, v);
        cfg.run();
      }
    }
    tx.commit();
  }
  remove.keep = true;
  Journal j(db.release(), path);
  j.lock_for_writing();
  return j;
}

Journal Journal::open(const std::string& path) {
  Journal j(open_checked(path, false), path);
  j.lock_for_writing();
  return j;
}

Journal Journal::open_read_only(const std::string& path) {
  return Journal(open_checked(path, true), path);
}

namespace {
sqlite3* live(sqlite3* db, const std::string& path) {
  if (db == nullptr) fail(path, "used after being moved from");
  return db;
}
}  // namespace

std::uint64_t Journal::seed() const {
  Stmt st(live(db_, path_), path_, "SELECT value FROM meta WHERE key = 'seed'", "reading the seed");
  if (!st.step()) fail(path_, "is corrupt: it has no seed");
  const std::string text = st.text(0);
  std::uint64_t seed = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), seed);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size() || text.empty()) {
    fail(path_, "is corrupt: its seed '" + one_line(text) + "' is not a 64-bit unsigned number");
  }
  return seed;
}

std::vector<std::pair<std::string, std::string>> Journal::config() const {
  Stmt st(live(db_, path_), path_, "SELECT key, value FROM config ORDER BY ord",
          "reading the config");
  std::vector<std::pair<std::string, std::string>> out;
  while (st.step()) out.emplace_back(st.text(0), st.text(1));
  return out;
}

void Journal::set_meta(const std::string& key, const std::string& value) {
  if (is_reserved_meta(key)) fail(path_, "meta key '" + key + "' is reserved");
  Stmt st(live(db_, path_), path_,
          "INSERT INTO meta(key, value) VALUES (?, ?) "
          "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
          "storing meta '" + key + "'");
  st.bind(1, key);
  st.bind(2, value);
  st.run();
}

std::optional<std::string> Journal::meta(const std::string& key) const {
  Stmt st(live(db_, path_), path_, "SELECT value FROM meta WHERE key = ?",
          "reading meta '" + key + "'");
  st.bind(1, key);
  if (!st.step()) return std::nullopt;
  return st.text(0);
}

void Journal::add_generation(std::span<const Individual> planned) {
  sqlite3* db = live(db_, path_);
  if (planned.empty()) fail(path_, "cannot store an empty generation");
  const int g = planned.front().generation;
  const std::string gen = "generation " + std::to_string(g);
  if (g < 0) fail(path_, "cannot store " + gen + ": generations are numbered from 0");
  for (const Individual& ind : planned) {
    const std::string who = "individual " + std::to_string(ind.id);
    if (ind.generation != g) {
      fail(path_, "cannot store " + gen + ": " + who + " is of generation " +
                      std::to_string(ind.generation));
    }
    if (ind.id < 0) fail(path_, "cannot store " + gen + ": " + who + " has no id");
    if (ind.slot < 0) fail(path_, "cannot store " + gen + ": " + who + " has a negative slot");
    for (const double x : ind.genome.genes) {
      if (!std::isfinite(x))
        fail(path_, "cannot store " + gen + ": " + who + " has a non-finite gene");
    }
    if (ind.inherited && !ind.result) {
      fail(path_, "cannot store " + gen + ": " + who + " is inherited but has no result");
    }
    if (!ind.inherited && ind.result) {
      fail(path_, "cannot store " + gen + ": " + who +
                      " has a result but is not inherited (evaluations go through record_results)");
    }
    if (ind.result && !std::isfinite(ind.result->fitness)) {
      fail(path_, "cannot store " + gen + ": " + who + " has a non-finite fitness");
    }
  }

  Transaction tx(db, path_, "storing " + gen);
  {
    Stmt exists(db, path_, "SELECT 1 FROM generations WHERE generation = ?", "storing " + gen);
    exists.bind(1, g);
    if (exists.step()) fail(path_, "cannot store " + gen + ": it is already stored");
  }
  {
    Stmt row(db, path_, "INSERT INTO generations(generation, complete, wall_s) VALUES (?, 0, 0)",
             "storing " + gen);
    row.bind(1, g);
    row.run();
  }
  for (const Individual& ind : planned) {
    Stmt st(db, path_,
            "INSERT INTO individuals(id, generation, slot, genes, origin, parent_a, parent_b, "
            "inherited, fitness, ok, outcome, reason, metrics) "
            "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            "storing individual " + std::to_string(ind.id) + " (slot " + std::to_string(ind.slot) +
                ") of " + gen);
    st.bind(1, ind.id);
    st.bind(2, g);
    st.bind(3, ind.slot);
    st.bind(4, encode_genes(ind.genome.genes));
    st.bind(5, to_string(ind.origin));
    if (ind.parent_a >= 0)
      st.bind(6, ind.parent_a);
    else
      st.bind_null(6);
    if (ind.parent_b >= 0)
      st.bind(7, ind.parent_b);
    else
      st.bind_null(7);
    st.bind(8, ind.inherited ? 1 : 0);
    if (ind.result) bind_result(st, 9, *ind.result);  // else the result columns stay NULL
    st.run();
  }
  tx.commit();
}

void Journal::record_results(std::span<const std::pair<std::int64_t, Result>> results,
                             double wall_s) {
  sqlite3* db = live(db_, path_);
  if (!std::isfinite(wall_s) || wall_s < 0) {
    fail(path_, "cannot record results: wall time " + format_double(wall_s) + " s");
  }
  for (const auto& [id, r] : results) {
    if (!std::isfinite(r.fitness)) {
      fail(path_, "cannot record results: individual " + std::to_string(id) +
                      " has a non-finite fitness (" + format_double(r.fitness) + ")");
    }
  }
  if (results.empty()) return;

  Transaction tx(db, path_, "recording results");
  Stmt look(db, path_,
            "SELECT generation, inherited, fitness IS NOT NULL FROM individuals "
            "WHERE id = ?",
            "recording results");
  Stmt update(db, path_,
              "UPDATE individuals SET evaluated_utc = ?, fitness = ?, ok = ?, outcome = ?, "
              "reason = ?, metrics = ? WHERE id = ? AND fitness IS NULL AND inherited = 0",
              "recording results");
  const std::string now = utc_now();
  int generation = -1;
  for (const auto& [id, r] : results) {
    const std::string who = "individual " + std::to_string(id);
    look.reset();
    look.bind(1, id);
    if (!look.step()) fail(path_, "cannot record results: " + who + " does not exist");
    const int g = look.integer(0);
    if (look.integer(1) != 0)
      fail(path_, "cannot record results: " + who + " has an inherited result");
    if (look.integer(2) != 0)
      fail(path_, "cannot record results: " + who + " already has a result");
    if (generation < 0) {
      generation = g;
    } else if (g != generation) {
      fail(path_, "cannot record results: the batch mixes generations " +
                      std::to_string(generation) + " and " + std::to_string(g));
    }
    update.reset();
    update.bind(1, now);
    bind_result(update, 2, r);
    update.bind(7, id);
    update.run();
    if (sqlite3_changes(db) != 1) fail(path_, "cannot record results: " + who + " was not updated");
  }
  Stmt wall(db, path_,
            "UPDATE generations SET wall_s = COALESCE(wall_s, 0) + ? WHERE generation = ?",
            "recording results");
  wall.bind(1, wall_s);
  wall.bind(2, generation);
  wall.run();
  tx.commit();
}

void Journal::complete_generation(int generation) {
  sqlite3* db = live(db_, path_);
  const std::string gen = "generation " + std::to_string(generation);
  Transaction tx(db, path_, "completing " + gen);
  {
    Stmt exists(db, path_, "SELECT 1 FROM generations WHERE generation = ?", "completing " + gen);
    exists.bind(1, generation);
    if (!exists.step()) fail(path_, "cannot complete " + gen + ": it is not stored");
  }
  std::vector<double> ok;
  int evaluated = 0;
  int failed = 0;
  int missing = 0;
  std::int64_t first_missing = -1;
  {
    Stmt st(db, path_,
            "SELECT id, fitness, ok, inherited FROM individuals WHERE generation = ? ORDER BY slot",
            "completing " + gen);
    st.bind(1, generation);
    while (st.step()) {
      if (st.is_null(1)) {
        if (missing++ == 0) first_missing = st.int64(0);
        continue;
      }
      if (st.integer(3) == 0) ++evaluated;
      if (st.integer(2) == 0) {
        ++failed;
      } else {
        ok.push_back(st.real(1));
      }
    }
  }
  if (missing > 0) {
    fail(path_, "cannot complete " + gen + ": " + std::to_string(missing) +
                    (missing == 1 ? " individual has" : " individuals have") +
                    " no result (first: individual " + std::to_string(first_missing) + ")");
  }
  GenerationSummary s;
  if (!ok.empty()) {
    // Sorted first, so the sums never depend on the order rows come back in.
    std::sort(ok.begin(), ok.end());
    const std::size_t n = ok.size();
    s.worst = ok.front();
    s.best = ok.back();
    double sum = 0;
    for (const double f : ok) sum += f;
    s.mean = sum / static_cast<double>(n);
    s.median = n % 2 == 1 ? ok[n / 2] : (ok[n / 2 - 1] + ok[n / 2]) / 2;
  }
  Stmt st(db, path_,
          "UPDATE generations SET complete = 1, evaluated = ?, failed = ?, best = ?, mean = ?, "
          "median = ?, worst = ? WHERE generation = ?",
          "completing " + gen);
  st.bind(1, evaluated);
  st.bind(2, failed);
  st.bind(3, s.best);
  st.bind(4, s.mean);
  st.bind(5, s.median);
  st.bind(6, s.worst);
  st.bind(7, generation);
  st.run();
  tx.commit();
}

int Journal::last_generation() const {
  Stmt st(live(db_, path_), path_, "SELECT MAX(generation) FROM generations",
          "reading the last generation");
  if (!st.step() || st.is_null(0)) return -1;
  return st.integer(0);
}

bool Journal::generation_complete(int generation) const {
  Stmt st(live(db_, path_), path_, "SELECT complete FROM generations WHERE generation = ?",
          "reading generation " + std::to_string(generation));
  st.bind(1, generation);
  return st.step() && st.integer(0) != 0;
}

std::vector<Individual> Journal::generation(int generation) const {
  const std::string gen = "generation " + std::to_string(generation);
  Stmt st(live(db_, path_), path_,
          "SELECT id, slot, genes, origin, parent_a, parent_b, inherited, fitness, ok, outcome, "
          "reason, metrics FROM individuals WHERE generation = ? ORDER BY slot",
          "reading " + gen);
  st.bind(1, generation);
  std::vector<Individual> out;
  while (st.step()) {
    Individual ind;
    ind.id = st.int64(0);
    ind.generation = generation;
    ind.slot = st.integer(1);
    const std::string who = "individual " + std::to_string(ind.id);
    if (!decode_genes(st.text(2), ind.genome.genes)) {
      fail(path_, "is corrupt: " + who + " has malformed genes");
    }
    try {
      ind.origin = origin_from_string(st.text(3));
    } catch (const std::invalid_argument& e) {
      fail(path_, "is corrupt: " + who + ": " + e.what());
    }
    ind.parent_a = st.is_null(4) ? -1 : st.int64(4);
    ind.parent_b = st.is_null(5) ? -1 : st.int64(5);
    ind.inherited = st.integer(6) != 0;
    if (!st.is_null(7)) {
      Result r;
      r.fitness = st.real(7);
      r.ok = st.integer(8) != 0;
      r.outcome = st.text(9);
      r.reason = st.text(10);
      if (!decode_metrics(st.text(11), r.metrics)) {
        fail(path_, "is corrupt: " + who + " has malformed metrics");
      }
      ind.result = std::move(r);
    }
    out.push_back(std::move(ind));
  }
  return out;
}

std::vector<GenerationSummary> Journal::summaries() const {
  Stmt st(live(db_, path_), path_,
          "SELECT generation, evaluated, failed, best, mean, median, worst, wall_s "
          "FROM generations WHERE complete = 1 ORDER BY generation",
          "reading the generation summaries");
  std::vector<GenerationSummary> out;
  while (st.step()) {
    GenerationSummary s;
    s.generation = st.integer(0);
    s.evaluated = st.integer(1);
    s.failed = st.integer(2);
    s.best = st.real(3);
    s.mean = st.real(4);
    s.median = st.real(5);
    s.worst = st.real(6);
    s.wall_s = st.real(7);
    out.push_back(s);
  }
  return out;
}

std::int64_t Journal::next_id() const {
  Stmt st(live(db_, path_), path_, "SELECT MAX(id) FROM individuals", "reading the next id");
  if (!st.step() || st.is_null(0)) return 0;
  return st.int64(0) + 1;
}

std::int64_t Journal::evaluations() const {
  Stmt st(live(db_, path_), path_,
          "SELECT COUNT(*) FROM individuals WHERE inherited = 0 AND fitness IS NOT NULL",
          "counting evaluations");
  return st.step() ? st.int64(0) : 0;
}

namespace {
constexpr const char* kTrialsSchema =
    "CREATE TABLE IF NOT EXISTS trials("
    "  id INTEGER PRIMARY KEY,"
    "  individual INTEGER NOT NULL,"
    "  attempt INTEGER NOT NULL,"
    "  outcome TEXT NOT NULL,"
    "  reason TEXT NOT NULL,"
    "  started_utc TEXT NOT NULL,"
    "  duration_s REAL NOT NULL,"
    "  summary TEXT NOT NULL,"
    "  table_data BLOB,"
    "  samples BLOB,"
    "  UNIQUE(individual, attempt));";
}  // namespace

void Journal::add_trial(const TrialRecord& t) {
  sqlite3* db = live(db_, path_);
  Transaction tx(db, path_, "recording a trial");
  exec(db, path_, kTrialsSchema, "recording a trial");
  {
    Stmt who(db, path_, "SELECT 1 FROM individuals WHERE id = ?", "recording a trial");
    who.bind(1, t.individual);
    if (!who.step()) {
      fail(path_, "cannot record a trial: individual " + std::to_string(t.individual) +
                      " does not exist");
    }
  }
  Stmt ins(db, path_,
           "INSERT INTO trials(individual, attempt, outcome, reason, started_utc, duration_s, "
           "summary, table_data, samples) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
           "recording a trial");
  ins.bind(1, t.individual);
  ins.bind(2, t.attempt);
  ins.bind(3, t.outcome);
  ins.bind(4, t.reason);
  ins.bind(5, t.started_utc);
  ins.bind(6, std::isfinite(t.duration_s) ? t.duration_s : 0.0);
  ins.bind(7, t.summary_json);
  ins.bind_blob(8, t.table);
  ins.bind_blob(9, t.samples);
  ins.run();
  tx.commit();
}

std::vector<TrialRecord> Journal::trials(std::int64_t individual) const {
  sqlite3* db = live(db_, path_);
  std::vector<TrialRecord> out;
  {
    Stmt has(db, path_, "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'trials'",
             "reading trials");
    if (!has.step()) return out;
  }
  Stmt q(db, path_,
         individual < 0
             ? "SELECT individual, attempt, outcome, reason, started_utc, duration_s, summary, "
               "table_data, samples FROM trials ORDER BY id"
             : "SELECT individual, attempt, outcome, reason, started_utc, duration_s, summary, "
               "table_data, samples FROM trials WHERE individual = ? ORDER BY id",
         "reading trials");
  if (individual >= 0) q.bind(1, individual);
  while (q.step()) {
    TrialRecord t;
    t.individual = q.int64(0);
    t.attempt = q.integer(1);
    t.outcome = q.text(2);
    t.reason = q.text(3);
    t.started_utc = q.text(4);
    t.duration_s = q.real(5);
    t.summary_json = q.text(6);
    t.table = q.blob(7);
    t.samples = q.blob(8);
    out.push_back(std::move(t));
  }
  return out;
}

}  // namespace orni::evolve
