#include "evolve/journal.hpp"

#include <sys/file.h>

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "evolve/atomic_file.hpp"
#include "evolve/sqlite.hpp"
#include "evolve/text.hpp"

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
//  * Every row carries a CRC-64 of its columns (below, "Row checksums"), computed in the
//    statement that writes it; open() checks them all before anything is written, and each
//    write checks the rows it builds on. The census table counts every table's rows.

namespace orni::evolve {
namespace {

constexpr int kApplicationId = 0x4F524E49;  // 'ORNI'
constexpr int kBusyTimeoutMs = 10000;

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw JournalError("journal " + path + ": " + what);
}

// ---- Text encodings -------------------------------------------------------------------------

std::string format_double(double v) { return shortest_text(v); }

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

// Metrics as one JSON object, name -> value, in the evaluator's order (schema 3; schema 2 had
// "name=value;..." text). A finite value is a JSON number: nlohmann writes the shortest text that
// reads back as the same double. JSON has no NaN or infinity, so those are the strings "nan",
// "inf" and "-inf". A name given twice keeps its last value.
std::string encode_metrics(const std::vector<std::pair<std::string, double>>& metrics) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const auto& [name, v] : metrics) {
    if (std::isfinite(v)) {
      j[name] = v;
    } else {
      j[name] = std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf");
    }
  }
  return j.dump();
}

bool decode_metrics(std::string_view s, std::vector<std::pair<std::string, double>>& out) {
  out.clear();
  const auto j = nlohmann::ordered_json::parse(s, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return false;
  for (const auto& [name, v] : j.items()) {
    if (v.is_number()) {
      out.emplace_back(name, v.get<double>());
    } else if (v == "nan") {
      out.emplace_back(name, std::numeric_limits<double>::quiet_NaN());
    } else if (v == "inf" || v == "-inf") {
      out.emplace_back(name, (v == "inf" ? 1 : -1) * std::numeric_limits<double>::infinity());
    } else {
      return false;
    }
  }
  return true;
}

// ---- The SQLite wrapper (evolve/sqlite.hpp), failing as the journal does -------------------

using sqlite::one_line;

[[noreturn]] void fail_sqlite(const std::string& path, const std::string& what, sqlite3* db) {
  sqlite::fail_last_error(fail, path, what, db);
}

class Stmt : public sqlite::Stmt {
 public:
  Stmt(sqlite3* db, const std::string& path, const char* sql, std::string what)
      : sqlite::Stmt(db, path, sql, std::move(what), fail) {}
};

class Transaction : public sqlite::Transaction {
 public:
  Transaction(sqlite3* db, const std::string& path, std::string what)
      : sqlite::Transaction(db, path, std::move(what), fail) {}
};

void exec(sqlite3* db, const std::string& path, const char* sql, const std::string& what) {
  sqlite::exec(db, path, sql, what, fail);
}

using sqlite::DbGuard;

// ---- Row checksums ----------------------------------------------------------------------------
//
// Every row carries in its `crc` column the CRC-64 of a canonical serialisation of its other
// columns, in schema order, preceded by the table's name:
//   NULL    'N'
//   number  'I' + the value as a little-endian int64, if it is an integer (a REAL that is
//           integral and in range counts as one: SQLite stores such a REAL as an integer, and
//           reads -0.0 back as 0, so the value, not the storage class, is what is summed);
//           otherwise 'F' + the double's 64 bits, little-endian
//   TEXT    'T' + the byte length (int64, little-endian) + the bytes
//   BLOB    'B' + the byte length + the bytes
// It is computed by the SQL function orni_crc(table, col, ...), registered on every connection
// this file opens, in the very statement that writes the row (from the values written), and
// checked by the same function over the values read. A row changed by anything but this file
// (a raw UPDATE, a flipped bit on disk that SQLite's own checks miss) no longer matches.

constexpr std::array<std::uint64_t, 256> make_crc64_table() {
  std::array<std::uint64_t, 256> t{};
  for (std::uint64_t i = 0; i < 256; ++i) {
    std::uint64_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) != 0 ? (c >> 1) ^ 0xC96C5795D7870F42ull : c >> 1;
    t[i] = c;
  }
  return t;
}
constexpr std::array<std::uint64_t, 256> kCrc64Table = make_crc64_table();

struct Crc64 {
  std::uint64_t state = ~0ull;
  void add(const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) state = kCrc64Table[(state ^ p[i]) & 0xff] ^ (state >> 8);
  }
  void add_byte(unsigned char b) { add(&b, 1); }
  void add_u64(std::uint64_t v) {
    unsigned char le[8];
    for (int i = 0; i < 8; ++i) le[i] = static_cast<unsigned char>(v >> (8 * i));
    add(le, sizeof le);
  }
  std::uint64_t value() const { return ~state; }
};

void sql_row_crc(sqlite3_context* ctx, int argc, sqlite3_value** argv) {
  Crc64 c;
  for (int i = 0; i < argc; ++i) {
    sqlite3_value* v = argv[i];
    switch (sqlite3_value_type(v)) {
      case SQLITE_NULL:
        c.add_byte('N');
        break;
      case SQLITE_INTEGER:
        c.add_byte('I');
        c.add_u64(static_cast<std::uint64_t>(sqlite3_value_int64(v)));
        break;
      case SQLITE_FLOAT: {
        const double d = sqlite3_value_double(v);
        if (d >= -9223372036854775808.0 && d < 9223372036854775808.0 && d == std::trunc(d)) {
          c.add_byte('I');
          c.add_u64(static_cast<std::uint64_t>(static_cast<std::int64_t>(d)));
        } else {
          c.add_byte('F');
          std::uint64_t bits = 0;
          std::memcpy(&bits, &d, sizeof bits);
          c.add_u64(bits);
        }
        break;
      }
      case SQLITE_TEXT: {
        const unsigned char* p = sqlite3_value_text(v);
        const int n = sqlite3_value_bytes(v);
        c.add_byte('T');
        c.add_u64(static_cast<std::uint64_t>(n));
        if (p != nullptr) c.add(p, static_cast<std::size_t>(n));
        break;
      }
      default: {  // SQLITE_BLOB
        const void* p = sqlite3_value_blob(v);
        const int n = sqlite3_value_bytes(v);
        c.add_byte('B');
        c.add_u64(static_cast<std::uint64_t>(n));
        if (p != nullptr) c.add(p, static_cast<std::size_t>(n));
        break;
      }
    }
  }
  sqlite3_result_int64(ctx, static_cast<sqlite3_int64>(c.value()));
}

// A table: its name, its columns in schema order (the checksummed ones: all but `crc`), the
// column that names a row in messages, and how: "individual 7", "key 'status'".
struct Table {
  const char* name;
  std::vector<const char*> columns;
  const char* key;
  const char* row_word;  // "individual", "generation", ...; quoted keys when text
  bool text_key = false;
};

const Table kMeta{"meta", {"key", "value"}, "key", "key", true};
const Table kConfig{"config", {"ord", "key", "value"}, "ord", "row"};
const Table kGenerations{
    "generations",
    {"generation", "size", "complete", "evaluated", "failed", "best", "mean", "median", "worst",
     "wall_s"},
    "generation",
    "generation"};
const Table kIndividuals{"individuals",
                         {"id", "generation", "slot", "genes", "origin", "parent_a", "parent_b",
                          "inherited", "evaluated_utc", "fitness", "ok", "outcome", "reason",
                          "metrics"},
                         "id",
                         "individual"};
const Table kTrials{"trials",
                    {"id", "individual", "attempt", "outcome", "reason", "started_utc",
                     "duration_s", "summary", "table_data", "samples"},
                    "id",
                    "trial"};
const Table kCensus{"census", {"tbl", "rows"}, "tbl", "row", true};

// Checked in this order on open, so "the first bad row" is well defined.
const Table* const kTables[] = {&kMeta, &kConfig, &kGenerations, &kIndividuals, &kTrials,
                                &kCensus};

// orni_crc('table', col, ...), with some columns replaced by expressions (an UPDATE's new
// values: in SQLite every SET expression sees the old row).
std::string crc_expr(const Table& t,
                     const std::vector<std::pair<std::string, std::string>>& replace = {}) {
  std::string s = std::string("orni_crc('") + t.name + "'";
  for (const char* c : t.columns) {
    s += ", ";
    const auto it = std::find_if(replace.begin(), replace.end(),
                                 [&](const auto& r) { return r.first == c; });
    s += it != replace.end() ? it->second : std::string(c);
  }
  return s + ")";
}

// INSERT INTO t(c1, ..., cn, crc) VALUES (?1, ..., ?n, orni_crc('t', ?1, ..., ?n)).
std::string insert_sql(const Table& t) {
  std::string cols, params;
  for (std::size_t i = 0; i < t.columns.size(); ++i) {
    if (i > 0) {
      cols += ", ";
      params += ", ";
    }
    cols += t.columns[i];
    params += "?" + std::to_string(i + 1);
  }
  return std::string("INSERT INTO ") + t.name + "(" + cols + ", crc) VALUES (" + params +
         ", orni_crc('" + t.name + "', " + params + "))";
}

// "individual 7", "key 'status'" (text keys quoted, on one line, cut short).
std::string row_name(const Table& t, const std::string& key) {
  if (!t.text_key) return std::string(t.row_word) + " " + key;
  std::string k = one_line(key);
  if (k.size() > 60) k = k.substr(0, 57) + "...";
  return std::string(t.row_word) + " '" + k + "'";
}

[[noreturn]] void fail_row(const std::string& path, const Table& t, const std::string& key) {
  fail(path, std::string("is corrupt: table ") + t.name + ", " + row_name(t, key) +
                 ": its contents do not match its checksum");
}

[[noreturn]] void fail_structure(const std::string& path, const Table& t,
                                 const std::string& what) {
  fail(path, std::string("is corrupt: table ") + t.name + ": " + what);
}

// The key of the current row of a statement whose column `col` is the table's key, as text.
std::string key_text(sqlite3_stmt* st, int col) {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, col));
  return p != nullptr ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(st, col)))
                      : std::string("NULL");
}

// Opens a connection (to `path`, or to the URI `uri` if given); on failure closes the handle
// and throws. Every connection gets the checksum function.
sqlite3* open_db(const std::string& path, int flags, const std::string& uri = "") {
  sqlite3* db = sqlite::open(path, flags, uri, kBusyTimeoutMs, fail);
  if (sqlite3_create_function_v2(db, "orni_crc", -1, SQLITE_UTF8 | SQLITE_DETERMINISTIC, nullptr,
                                 sql_row_crc, nullptr, nullptr, nullptr) != SQLITE_OK) {
    const std::string msg = sqlite3_errmsg(db);
    sqlite3_close_v2(db);
    fail(path, "cannot register the checksum function: " + one_line(msg));
  }
  return db;
}

// A file descriptor closed unless released.
struct Fd {
  int fd = -1;
  Fd() = default;
  explicit Fd(int f) : fd(f) {}
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  int release() { return std::exchange(fd, -1); }
};

// ---- Checking a journal before use ----------------------------------------------------------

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

// A read-only query for the checks: errors go through refuse().
class Check {
 public:
  Check(const std::string& path, sqlite3* db, const std::string& sql, std::string what)
      : path_(path), db_(db), what_(std::move(what)) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st_, nullptr) != SQLITE_OK) {
      const int code = sqlite3_errcode(db);
      const std::string msg = sqlite3_errmsg(db);
      sqlite3_finalize(st_);
      st_ = nullptr;
      refuse(path_, code, msg, what_);
    }
  }
  Check(const Check&) = delete;
  Check& operator=(const Check&) = delete;
  ~Check() { sqlite3_finalize(st_); }
  void bind(int i, std::int64_t v) { sqlite3_bind_int64(st_, i, v); }
  void reset() { sqlite3_reset(st_); }
  bool step() {
    const int rc = sqlite3_step(st_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    const int code = sqlite3_errcode(db_);
    const std::string msg = sqlite3_errmsg(db_);
    refuse(path_, code, msg, what_);
  }
  sqlite3_stmt* stmt() const { return st_; }
  bool is_null(int col) const { return sqlite3_column_type(st_, col) == SQLITE_NULL; }
  std::int64_t int64(int col) const { return sqlite3_column_int64(st_, col); }
  std::string text(int col) const { return key_text(st_, col); }

 private:
  const std::string& path_;
  sqlite3* db_;
  sqlite3_stmt* st_ = nullptr;
  std::string what_;
};

// First column of the first row of `sql` (NULL / no row: empty), or refuse().
std::string check_query(const std::string& path, sqlite3* db, const char* sql,
                        const std::string& what, int* extra_rows = nullptr) {
  Check q(path, db, sql, what);
  std::string first;
  int rows = 0;
  while (q.step()) {
    if (rows == 0 && !q.is_null(0)) first = q.text(0);
    ++rows;
  }
  if (extra_rows != nullptr) *extra_rows = rows > 1 ? rows - 1 : 0;
  return first;
}

// Every row of every table against its checksum, in table order and key order.
void check_checksums(const std::string& path, sqlite3* db) {
  for (const Table* t : kTables) {
    Check q(path, db,
            std::string("SELECT ") + t->key + ", crc IS " + crc_expr(*t) + " FROM " + t->name +
                " ORDER BY " + t->key,
            std::string("checking table ") + t->name);
    while (q.step()) {
      if (q.int64(1) == 0) fail_row(path, *t, q.text(0));
    }
  }
}

// What checksums cannot see: rows deleted, or added whole with a checksum of their own.
void check_structure(const std::string& path, sqlite3* db) {
  // meta: the keys create() writes.
  {
    Check q(path, db, "SELECT value FROM meta WHERE key = ?", "checking table meta");
    for (const char* key : {"seed", "schema_version", "created_utc"}) {
      q.reset();
      sqlite3_bind_text(q.stmt(), 1, key, -1, SQLITE_STATIC);
      if (!q.step()) {
        if (std::string(key) == "seed") fail(path, "is corrupt: it has no seed");
        fail_structure(path, kMeta, std::string("key '") + key + "' is missing");
      }
      if (std::string(key) == "schema_version" &&
          q.text(0) != std::to_string(kJournalSchemaVersion)) {
        fail_structure(path, kMeta, "key 'schema_version' says " + one_line(q.text(0)) +
                                        ", the file says " +
                                        std::to_string(kJournalSchemaVersion));
      }
    }
  }
  // config: rows 0, 1, 2, ... (written once, by create()).
  {
    Check q(path, db, "SELECT ord FROM config ORDER BY ord", "checking table config");
    for (std::int64_t want = 0; q.step(); ++want) {
      if (q.int64(0) != want) {
        fail_structure(path, kConfig, "row " + std::to_string(want) + " is missing");
      }
    }
  }
  // individuals: each generation holds exactly slots 0 .. size-1, and every individual
  // belongs to a stored generation.
  {
    Check gens(path, db, "SELECT generation, size FROM generations ORDER BY generation",
               "checking table generations");
    Check slots(path, db, "SELECT id, slot FROM individuals WHERE generation = ? ORDER BY slot",
                "checking table individuals");
    while (gens.step()) {
      const std::int64_t g = gens.int64(0);
      const std::int64_t size = gens.int64(1);
      const std::string gen = "generation " + std::to_string(g);
      slots.reset();
      slots.bind(1, g);
      std::int64_t want = 0;
      while (slots.step()) {
        const std::int64_t id = slots.int64(0);
        const std::int64_t slot = slots.int64(1);
        if (slot < 0 || slot >= size) {
          fail_structure(path, kIndividuals,
                         "individual " + std::to_string(id) + " is in slot " +
                             std::to_string(slot) + " of " + gen + ", which has " +
                             std::to_string(size) + " slots");
        }
        if (slot != want) {
          fail_structure(path, kIndividuals,
                         gen + " has no individual in slot " + std::to_string(want));
        }
        ++want;
      }
      if (want < size) {
        fail_structure(path, kIndividuals,
                       gen + " has no individual in slot " + std::to_string(want));
      }
    }
    Check orphans(path, db,
                  "SELECT id, generation FROM individuals WHERE generation NOT IN "
                  "(SELECT generation FROM generations) ORDER BY id LIMIT 1",
                  "checking table individuals");
    if (orphans.step()) {
      fail_structure(path, kIndividuals,
                     "individual " + orphans.text(0) + " is of generation " + orphans.text(1) +
                         ", which is not stored");
    }
  }
  // trials: numbered 1, 2, ..., each of a stored individual.
  {
    Check q(path, db,
            "SELECT t.id, t.individual, i.id IS NULL FROM trials t "
            "LEFT JOIN individuals i ON i.id = t.individual ORDER BY t.id",
            "checking table trials");
    for (std::int64_t want = 1; q.step(); ++want) {
      if (q.int64(0) != want) {
        fail_structure(path, kTrials, "trial " + std::to_string(want) + " is missing");
      }
      if (q.int64(2) != 0) {
        fail_structure(path, kTrials, "trial " + q.text(0) + " is of individual " + q.text(1) +
                                          ", which is not stored");
      }
    }
  }
  // census: every table's row count, so that no row goes missing unseen (a whole generation,
  // the last trial, a meta key).
  {
    Check q(path, db, "SELECT tbl, rows FROM census ORDER BY tbl", "checking table census");
    std::vector<std::pair<std::string, std::int64_t>> census;
    while (q.step()) census.emplace_back(q.text(0), q.int64(1));
    for (const Table* t : kTables) {
      if (t == &kCensus) continue;
      const auto it = std::find_if(census.begin(), census.end(),
                                   [&](const auto& c) { return c.first == t->name; });
      if (it == census.end()) {
        fail_structure(path, kCensus, std::string("row '") + t->name + "' is missing");
      }
      Check count(path, db, std::string("SELECT COUNT(*) FROM ") + t->name,
                  std::string("counting table ") + t->name);
      const std::int64_t n = count.step() ? count.int64(0) : 0;
      if (n != it->second) {
        fail_structure(path, kCensus,
                       std::string("table ") + t->name + " holds " + std::to_string(n) +
                           " rows, the census says " + std::to_string(it->second));
      }
    }
    if (census.size() != std::size(kTables) - 1) {
      for (const auto& [name, rows] : census) {
        if (std::none_of(std::begin(kTables), std::end(kTables),
                         [&](const Table* t) { return name == t->name && t != &kCensus; })) {
          fail_structure(path, kCensus, "row '" + one_line(name) + "' names no table");
        }
      }
    }
  }
}

void check_journal(const std::string& path, sqlite3* db) {
  // One read transaction: every check sees the same snapshot, even while a run is writing
  // (orni report), so a census is never compared with counts from a later commit.
  exec(db, path, "BEGIN", "checking the journal");
  struct EndRead {
    sqlite3* db;
    ~EndRead() { sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr); }
  } end_read{db};
  const std::string app = check_query(path, db, "PRAGMA application_id", "application_id");
  if (app != std::to_string(kApplicationId)) fail(path, "is not an Orni journal");
  const std::string version = check_query(path, db, "PRAGMA user_version", "user_version");
  if (version == "1") {
    fail(path, "was written with journal schema 1, whose rows carry no checksums; this orni "
               "reads schema " + std::to_string(kJournalSchemaVersion) +
               " only (finish or report that run with the orni that wrote it)");
  }
  if (version == "2") {
    fail(path, "was written with journal schema 2 (metrics as k=v text, trial samples without "
               "the measured servo positions); this orni reads schema " +
               std::to_string(kJournalSchemaVersion) +
               " only (finish or report that run with the orni that wrote it)");
  }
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
  check_checksums(path, db);
  check_structure(path, db);
}

void check_regular_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) fail(path, "does not exist");
    fail(path, std::string("cannot open: ") + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) fail(path, "is not a regular file");
}

// "file:" URI of a path, every byte but the unreserved ones and '/' percent-encoded.
std::string file_uri(const std::string& path, const char* query) {
  std::string uri = "file:";
  for (const char c : path) {
    const auto u = static_cast<unsigned char>(c);
    if (std::isalnum(u) || c == '/' || c == '-' || c == '.' || c == '_' || c == '~') {
      uri += c;
    } else {
      static constexpr char kHex[] = "0123456789ABCDEF";
      uri += '%';
      uri += kHex[u >> 4];
      uri += kHex[u & 15];
    }
  }
  return uri + "?" + query;
}

sqlite3* open_checked(const std::string& path, bool read_only) {
  {
    // Without a WAL nobody has the journal open (a connection to a WAL database keeps its
    // -wal file), so the file alone is the journal and is checked as an immutable database:
    // a read-only connection would otherwise leave an empty -wal and -shm beside a file it
    // refuses. With a WAL (a killed run, or a run going on while `orni report` reads), an
    // ordinary read-only connection reads it.
    struct stat st {};
    const bool has_wal = ::lstat((path + "-wal").c_str(), &st) == 0;
    DbGuard ro{has_wal ? open_db(path, SQLITE_OPEN_READONLY)
                       : open_db(path, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI,
                                 file_uri(path, "immutable=1"))};
    check_journal(path, ro.db);
    if (read_only && has_wal) return ro.release();
  }
  if (read_only) return open_db(path, SQLITE_OPEN_READONLY);
  DbGuard rw{open_db(path, SQLITE_OPEN_READWRITE)};
  exec(rw.db, path, "PRAGMA synchronous = FULL", "setting synchronous");  // per connection
  return rw.release();
}

// One writer per journal: two runs appending to one journal would fail on their first
// duplicate row at best. flock is independent of SQLite's own POSIX locks on Linux, and the
// kernel drops it when the process dies, so a killed run never leaves a stale lock.
int lock_journal(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path, "cannot be opened for locking");
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd);
    fail(path, "is in use by another orni process");
  }
  return fd;
}

bool is_reserved_meta(const std::string& key) {
  return key == "schema_version" || key == "seed" || key == "created_utc";
}

// ---- Checks inside write transactions -------------------------------------------------------
//
// A write derives a row's new checksum from its stored columns, so it first checks that they
// still match: damage done since open() is refused, never sealed under a new checksum.

// Refuses unless the row of `t` whose key is `key` exists and matches its checksum.
template <typename Key>
void expect_intact(sqlite3* db, const std::string& path, const Table& t, const Key& key,
                   const std::string& what) {
  Stmt st(db, path,
          (std::string("SELECT crc IS ") + crc_expr(t) + " FROM " + t.name + " WHERE " + t.key +
           " = ?")
              .c_str(),
          what);
  st.bind(1, key);
  std::string name;
  if constexpr (std::is_same_v<Key, std::string>) {
    name = key;
  } else {
    name = std::to_string(key);
  }
  if (!st.step()) fail(path, what + ": table " + t.name + ", " + row_name(t, name) + " is missing");
  if (st.integer(0) == 0) fail_row(path, t, name);
}

// Adds `delta` to a table's row count in the census.
void count_rows(sqlite3* db, const std::string& path, const Table& t, std::int64_t delta,
                const std::string& what) {
  expect_intact(db, path, kCensus, std::string(t.name), what);
  Stmt st(db, path,
          ("UPDATE census SET rows = rows + ?1, crc = " +
           crc_expr(kCensus, {{"rows", "rows + ?1"}}) + " WHERE tbl = ?2")
              .c_str(),
          what);
  st.bind(1, delta);
  st.bind(2, t.name);
  st.run();
  if (sqlite3_changes(db) != 1) fail(path, what + ": the census was not updated");
}

void bind_result(Stmt& st, int first, const Result& r) {
  st.bind(first, r.fitness);
  st.bind(first + 1, r.ok ? 1 : 0);
  st.bind(first + 2, r.outcome);
  st.bind(first + 3, r.reason);
  st.bind(first + 4, encode_metrics(r.metrics));
}

// ---- Creating -------------------------------------------------------------------------------

std::atomic<CreateStepHook> g_create_hook{nullptr};

void step_reached(const char* step) {
  if (const CreateStepHook hook = g_create_hook.load()) hook(step);
}

constexpr const char* kSchema =
    "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL, crc INTEGER NOT NULL);"
    "CREATE TABLE config(ord INTEGER PRIMARY KEY, key TEXT NOT NULL, value TEXT NOT NULL,"
    "  crc INTEGER NOT NULL);"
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
    "  crc INTEGER NOT NULL,"
    "  UNIQUE(generation, slot));"
    "CREATE TABLE generations("
    "  generation INTEGER PRIMARY KEY,"
    "  size INTEGER NOT NULL,"
    "  complete INTEGER NOT NULL,"
    "  evaluated INTEGER,"
    "  failed INTEGER,"
    "  best REAL,"
    "  mean REAL,"
    "  median REAL,"
    "  worst REAL,"
    "  wall_s REAL,"
    "  crc INTEGER NOT NULL);"
    "CREATE TABLE trials("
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
    "  crc INTEGER NOT NULL,"
    "  UNIQUE(individual, attempt));"
    "CREATE TABLE census(tbl TEXT PRIMARY KEY, rows INTEGER NOT NULL, crc INTEGER NOT NULL);";

// Writes the schema, the reserved meta, `meta`, the config and the census into an empty
// database, in one transaction.
void write_new_journal(sqlite3* db, const std::string& path,
                       const std::vector<std::pair<std::string, std::string>>& config,
                       std::uint64_t seed,
                       const std::vector<std::pair<std::string, std::string>>& meta) {
  {
    Stmt mode(db, path, "PRAGMA journal_mode = WAL", "setting WAL journal mode");
    if (!mode.step() || mode.text(0) != "wal") fail(path, "cannot use WAL journal mode");
  }
  exec(db, path, "PRAGMA synchronous = FULL", "setting synchronous");
  Transaction tx(db, path, "creating the journal");
  const std::string pragmas = "PRAGMA application_id = " + std::to_string(kApplicationId) +
                              "; PRAGMA user_version = " + std::to_string(kJournalSchemaVersion) +
                              ";";
  exec(db, path, pragmas.c_str(), "creating the journal");
  exec(db, path, kSchema, "creating the schema");
  Stmt ins_meta(db, path, insert_sql(kMeta).c_str(), "storing meta");
  std::int64_t meta_rows = 0;
  auto put_meta = [&](const std::string& k, const std::string& v) {
    ins_meta.reset();
    ins_meta.bind(1, k);
    ins_meta.bind(2, v);
    ins_meta.run();
    ++meta_rows;
  };
  put_meta("schema_version", std::to_string(kJournalSchemaVersion));
  put_meta("seed", std::to_string(seed));
  put_meta("created_utc", utc_now());
  for (const auto& [k, v] : meta) put_meta(k, v);
  Stmt cfg(db, path, insert_sql(kConfig).c_str(), "storing the config");
  std::int64_t ord = 0;
  for (const auto& [k, v] : config) {
    cfg.reset();
    cfg.bind(1, ord++);
    cfg.bind(2, k);
    cfg.bind(3, v);
    cfg.run();
  }
  Stmt census(db, path, insert_sql(kCensus).c_str(), "storing the census");
  for (const Table* t : kTables) {
    if (t == &kCensus) continue;
    census.reset();
    census.bind(1, t->name);
    census.bind(2, t == &kMeta ? meta_rows : t == &kConfig ? ord : std::int64_t{0});
    census.run();
  }
  tx.commit();
}

// The hidden temporaries create() builds journals under: ".run.db.creating-XXXX".
std::string temp_prefix(const std::string& path) {
  return "." + std::filesystem::path(path).filename().string() + ".creating-";
}

void unlink_with_sidecars(const std::string& file) {
  for (const char* suffix : {"-wal", "-shm", "-journal"}) ::unlink((file + suffix).c_str());
  ::unlink(file.c_str());
}

// Removes the temporaries of earlier creations of `path` that were killed: those nobody holds
// the lock of (a live creation holds its temporary's flock from the moment it exists).
void remove_stale_temporaries(const std::string& path) {
  const std::string dir = directory_of(path);
  const std::string prefix = temp_prefix(path);
  std::error_code ec;
  std::vector<std::string> stale;
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    const std::string rest = name.substr(prefix.size());
    if (rest.find('-') != std::string::npos) continue;  // a -wal / -shm / -journal sidecar
    stale.push_back(dir + "/" + name);
  }
  for (const std::string& file : stale) {
    Fd fd(::open(file.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC));
    if (fd.fd < 0) continue;
    struct stat st {};
    if (::fstat(fd.fd, &st) != 0 || !S_ISREG(st.st_mode)) continue;
    if (::flock(fd.fd, LOCK_EX | LOCK_NB) != 0) continue;  // being built right now
    unlink_with_sidecars(file);
  }
}

// rename(2) that never replaces: EEXIST if `to` exists.
int rename_no_replace(const std::string& from, const std::string& to) {
  if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE) == 0) return 0;
  if (errno != EINVAL && errno != ENOSYS) return -1;
  // A file system without RENAME_NOREPLACE: link(2) refuses an existing name too.
  if (::link(from.c_str(), to.c_str()) != 0) return -1;
  ::unlink(from.c_str());
  return 0;
}

}  // namespace

std::uint64_t crc64(std::string_view bytes) {
  Crc64 c;
  c.add(bytes.data(), bytes.size());
  return c.value();
}

void set_create_step_hook(CreateStepHook hook) { g_create_hook.store(hook); }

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

Journal Journal::create(const std::string& path,
                        const std::vector<std::pair<std::string, std::string>>& config,
                        std::uint64_t seed,
                        const std::vector<std::pair<std::string, std::string>>& meta) {
  if (path.empty()) throw JournalError("journal: empty path");
  for (std::size_t i = 0; i < meta.size(); ++i) {
    if (is_reserved_meta(meta[i].first)) fail(path, "meta key '" + meta[i].first + "' is reserved");
    for (std::size_t k = 0; k < i; ++k) {
      if (meta[k].first == meta[i].first) fail(path, "meta key '" + meta[i].first + "' is given twice");
    }
  }
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) fail(path, "already exists; refusing to overwrite it");
  // A WAL (or rollback journal) left by a deleted database of the same name would be replayed
  // into the new file by SQLite: refuse it rather than resurrect or remove it.
  for (const char* suffix : {"-wal", "-shm", "-journal"}) {
    if (::lstat((path + suffix).c_str(), &st) == 0) {
      fail(path, path + suffix + " exists (left by an earlier database?); refusing to create");
    }
  }
  const std::string dir = directory_of(path);
  remove_stale_temporaries(path);

  // 1. A new hidden file beside `path` (O_EXCL | O_NOFOLLOW, unpredictable name), locked at
  //    once: the lock is the journal's writer lock from now on (flock follows the inode through
  //    the rename), and tells remove_stale_temporaries that it is alive.
  std::string tmp;
  Fd lock;
  try {
    lock.fd = create_unique_file(dir, temp_prefix(path), tmp);
  } catch (const std::runtime_error& e) {
    fail(path, e.what());  // "cannot create a temporary file in DIR: why"
  }
  struct RemoveTemp {
    const std::string& tmp;
    bool keep = false;
    ~RemoveTemp() {
      if (!keep) unlink_with_sidecars(tmp);
    }
  } remove_temp{tmp};
  if (::flock(lock.fd, LOCK_EX | LOCK_NB) != 0) fail(path, "cannot lock " + tmp);
  step_reached("temporary");

  // 2. The whole journal in it, then closed: the last connection's close checkpoints the WAL
  //    into the file and removes it, so the file alone is the journal.
  {
    DbGuard db{open_db(tmp, SQLITE_OPEN_READWRITE)};
    write_new_journal(db.db, tmp, config, seed, meta);
    step_reached("schema");
    if (sqlite3_close(db.db) != SQLITE_OK) fail(path, "cannot close " + tmp);
    db.release();
  }
  if (::lstat((tmp + "-wal").c_str(), &st) == 0) fail(path, "the WAL of " + tmp + " outlived it");
  step_reached("closed");
  if (::fsync(lock.fd) != 0) fail(path, "cannot sync " + tmp + ": " + std::strerror(errno));
  step_reached("synced");

  // 3. Into place, never over anything, and the directory synced.
  if (rename_no_replace(tmp, path) != 0) {
    if (errno == EEXIST) fail(path, "already exists; refusing to overwrite it");
    fail(path, "cannot rename " + tmp + " to it: " + std::strerror(errno));
  }
  remove_temp.keep = true;
  step_reached("renamed");
  // From here on `path` is a whole journal; should what follows fail, it is removed again
  // (if it is still ours), so that a failed create leaves nothing.
  struct RemoveJournal {
    const std::string& path;
    int fd;
    bool keep = false;
    ~RemoveJournal() {
      struct stat mine {}, there {};
      if (keep || ::fstat(fd, &mine) != 0 || ::lstat(path.c_str(), &there) != 0) return;
      if (mine.st_dev == there.st_dev && mine.st_ino == there.st_ino) unlink_with_sidecars(path);
    }
  } remove_journal{path, lock.fd};
  if (!sync_directory(dir)) fail(path, "cannot sync its directory " + dir);
  step_reached("directory synced");

  DbGuard db{open_db(path, SQLITE_OPEN_READWRITE)};
  exec(db.db, path, "PRAGMA synchronous = FULL", "setting synchronous");
  {
    // The file at `path` is the one built and locked here (nobody swapped it meanwhile).
    struct stat mine {}, there {};
    if (::fstat(lock.fd, &mine) != 0 || ::stat(path.c_str(), &there) != 0 ||
        mine.st_dev != there.st_dev || mine.st_ino != there.st_ino) {
      fail(path, "was replaced while being created");
    }
  }
  remove_journal.keep = true;
  Journal j(db.release(), path);
  j.lock_fd_ = lock.release();
  return j;
}

Journal Journal::open(const std::string& path) {
  check_regular_file(path);
  // The lock first: no other orni writes while the file is checked, and none after.
  Fd lock(lock_journal(path));
  Journal j(open_checked(path, false), path);
  j.lock_fd_ = lock.release();
  return j;
}

Journal Journal::open_read_only(const std::string& path) {
  check_regular_file(path);
  return Journal(open_checked(path, true), path);
}

namespace {
sqlite3* live(sqlite3* db, const std::string& path) {
  if (db == nullptr) fail(path, "used after being moved from");
  return db;
}
}  // namespace

std::uint64_t Journal::seed() const {
  const std::string text = meta("seed").value_or("");
  if (text.empty()) fail(path_, "is corrupt: it has no seed");
  std::uint64_t seed = 0;
  const auto r = std::from_chars(text.data(), text.data() + text.size(), seed);
  if (r.ec != std::errc() || r.ptr != text.data() + text.size()) {
    fail(path_, "is corrupt: its seed '" + one_line(text) + "' is not a 64-bit unsigned number");
  }
  return seed;
}

std::vector<std::pair<std::string, std::string>> Journal::config() const {
  Stmt st(live(db_, path_), path_,
          ("SELECT ord, key, value, crc IS " + crc_expr(kConfig) + " FROM config ORDER BY ord")
              .c_str(),
          "reading the config");
  std::vector<std::pair<std::string, std::string>> out;
  while (st.step()) {
    if (st.integer(3) == 0) fail_row(path_, kConfig, std::to_string(st.int64(0)));
    out.emplace_back(st.text(1), st.text(2));
  }
  return out;
}

void Journal::set_meta(const std::string& key, const std::string& value) {
  sqlite3* db = live(db_, path_);
  if (is_reserved_meta(key)) fail(path_, "meta key '" + key + "' is reserved");
  const std::string what = "storing meta '" + key + "'";
  Transaction tx(db, path_, what);
  bool exists = false;
  {
    Stmt look(db, path_, ("SELECT crc IS " + crc_expr(kMeta) + " FROM meta WHERE key = ?").c_str(),
              what);
    look.bind(1, key);
    if (look.step()) {
      exists = true;
      if (look.integer(0) == 0) fail_row(path_, kMeta, key);
    }
  }
  if (exists) {
    Stmt st(db, path_,
            ("UPDATE meta SET value = ?2, crc = " + crc_expr(kMeta, {{"value", "?2"}}) +
             " WHERE key = ?1")
                .c_str(),
            what);
    st.bind(1, key);
    st.bind(2, value);
    st.run();
  } else {
    Stmt st(db, path_, insert_sql(kMeta).c_str(), what);
    st.bind(1, key);
    st.bind(2, value);
    st.run();
    count_rows(db, path_, kMeta, 1, what);
  }
  tx.commit();
}

std::optional<std::string> Journal::meta(const std::string& key) const {
  Stmt st(live(db_, path_), path_,
          ("SELECT value, crc IS " + crc_expr(kMeta) + " FROM meta WHERE key = ?").c_str(),
          "reading meta '" + key + "'");
  st.bind(1, key);
  if (!st.step()) return std::nullopt;
  if (st.integer(1) == 0) fail_row(path_, kMeta, key);
  return st.text(0);
}

void Journal::add_generation(std::span<const Individual> planned) {
  sqlite3* db = live(db_, path_);
  if (planned.empty()) fail(path_, "cannot store an empty generation");
  const int g = planned.front().generation;
  const std::string gen = "generation " + std::to_string(g);
  if (g < 0) fail(path_, "cannot store " + gen + ": generations are numbered from 0");
  const auto size = static_cast<std::int64_t>(planned.size());
  for (const Individual& ind : planned) {
    const std::string who = "individual " + std::to_string(ind.id);
    if (ind.generation != g) {
      fail(path_, "cannot store " + gen + ": " + who + " is of generation " +
                      std::to_string(ind.generation));
    }
    if (ind.id < 0) fail(path_, "cannot store " + gen + ": " + who + " has no id");
    if (ind.slot < 0) fail(path_, "cannot store " + gen + ": " + who + " has a negative slot");
    // Slots in 0 .. size-1, and (by the UNIQUE constraint) each once: 0 .. size-1 exactly.
    if (ind.slot >= size) {
      fail(path_, "cannot store " + gen + ": " + who + " is in slot " + std::to_string(ind.slot) +
                      " of a generation of " + std::to_string(size));
    }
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
    Stmt row(db, path_, insert_sql(kGenerations).c_str(), "storing " + gen);
    row.bind(1, g);
    row.bind(2, size);
    row.bind(3, 0);
    for (int i = 4; i <= 9; ++i) row.bind_null(i);
    row.bind(10, 0.0);
    row.run();
  }
  Stmt st(db, path_, insert_sql(kIndividuals).c_str(), "storing " + gen);
  for (const Individual& ind : planned) {
    st.reset();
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
    st.bind_null(9);  // evaluated_utc: inherited results were evaluated in their own generation
    if (ind.result) {
      bind_result(st, 10, *ind.result);
    } else {
      for (int i = 10; i <= 14; ++i) st.bind_null(i);
    }
    if (!st.try_run()) {
      fail_sqlite(path_,
                  "storing individual " + std::to_string(ind.id) + " (slot " +
                      std::to_string(ind.slot) + ") of " + gen,
                  db);
    }
  }
  count_rows(db, path_, kGenerations, 1, "storing " + gen);
  count_rows(db, path_, kIndividuals, size, "storing " + gen);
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
            ("SELECT generation, inherited, fitness IS NOT NULL, crc IS " + crc_expr(kIndividuals) +
             " FROM individuals WHERE id = ?")
                .c_str(),
            "recording results");
  Stmt update(db, path_,
              ("UPDATE individuals SET evaluated_utc = ?1, fitness = ?2, ok = ?3, outcome = ?4, "
               "reason = ?5, metrics = ?6, crc = " +
               crc_expr(kIndividuals, {{"evaluated_utc", "?1"},
                                       {"fitness", "?2"},
                                       {"ok", "?3"},
                                       {"outcome", "?4"},
                                       {"reason", "?5"},
                                       {"metrics", "?6"}}) +
               " WHERE id = ?7 AND fitness IS NULL AND inherited = 0")
                  .c_str(),
              "recording results");
  const std::string now = utc_now();
  int generation = -1;
  for (const auto& [id, r] : results) {
    const std::string who = "individual " + std::to_string(id);
    look.reset();
    look.bind(1, id);
    if (!look.step()) fail(path_, "cannot record results: " + who + " does not exist");
    if (look.integer(3) == 0) fail_row(path_, kIndividuals, std::to_string(id));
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
  expect_intact(db, path_, kGenerations, std::int64_t{generation}, "recording results");
  Stmt wall(db, path_,
            ("UPDATE generations SET wall_s = COALESCE(wall_s, 0) + ?1, crc = " +
             crc_expr(kGenerations, {{"wall_s", "(COALESCE(wall_s, 0) + ?1)"}}) +
             " WHERE generation = ?2")
                .c_str(),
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
  std::int64_t size = 0;
  {
    Stmt exists(db, path_,
                ("SELECT size, crc IS " + crc_expr(kGenerations) +
                 " FROM generations WHERE generation = ?")
                    .c_str(),
                "completing " + gen);
    exists.bind(1, generation);
    if (!exists.step()) fail(path_, "cannot complete " + gen + ": it is not stored");
    if (exists.integer(1) == 0) fail_row(path_, kGenerations, std::to_string(generation));
    size = exists.int64(0);
  }
  std::vector<double> ok;
  int evaluated = 0;
  int failed = 0;
  int missing = 0;
  std::int64_t rows = 0;
  std::int64_t first_missing = -1;
  {
    Stmt st(db, path_,
            ("SELECT id, fitness, ok, inherited, crc IS " + crc_expr(kIndividuals) +
             " FROM individuals WHERE generation = ? ORDER BY slot")
                .c_str(),
            "completing " + gen);
    st.bind(1, generation);
    while (st.step()) {
      ++rows;
      if (st.integer(4) == 0) fail_row(path_, kIndividuals, std::to_string(st.int64(0)));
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
  if (rows != size) {
    fail_structure(path_, kIndividuals,
                   gen + " holds " + std::to_string(rows) + " individuals, its row says " +
                       std::to_string(size));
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
          ("UPDATE generations SET complete = 1, evaluated = ?1, failed = ?2, best = ?3, "
           "mean = ?4, median = ?5, worst = ?6, crc = " +
           crc_expr(kGenerations, {{"complete", "1"},
                                   {"evaluated", "?1"},
                                   {"failed", "?2"},
                                   {"best", "?3"},
                                   {"mean", "?4"},
                                   {"median", "?5"},
                                   {"worst", "?6"}}) +
           " WHERE generation = ?7")
              .c_str(),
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
  Stmt st(live(db_, path_), path_,
          ("SELECT complete, crc IS " + crc_expr(kGenerations) +
           " FROM generations WHERE generation = ?")
              .c_str(),
          "reading generation " + std::to_string(generation));
  st.bind(1, generation);
  if (!st.step()) return false;
  if (st.integer(1) == 0) fail_row(path_, kGenerations, std::to_string(generation));
  return st.integer(0) != 0;
}

std::vector<Individual> Journal::generation(int generation) const {
  const std::string gen = "generation " + std::to_string(generation);
  Stmt st(live(db_, path_), path_,
          ("SELECT id, slot, genes, origin, parent_a, parent_b, inherited, fitness, ok, outcome, "
           "reason, metrics, crc IS " +
           crc_expr(kIndividuals) + " FROM individuals WHERE generation = ? ORDER BY slot")
              .c_str(),
          "reading " + gen);
  st.bind(1, generation);
  std::vector<Individual> out;
  while (st.step()) {
    Individual ind;
    ind.id = st.int64(0);
    if (st.integer(12) == 0) fail_row(path_, kIndividuals, std::to_string(ind.id));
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
          ("SELECT generation, evaluated, failed, best, mean, median, worst, wall_s, crc IS " +
           crc_expr(kGenerations) + " FROM generations WHERE complete = 1 ORDER BY generation")
              .c_str(),
          "reading the generation summaries");
  std::vector<GenerationSummary> out;
  while (st.step()) {
    if (st.integer(8) == 0) fail_row(path_, kGenerations, std::to_string(st.int64(0)));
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

void Journal::add_attempt(const AttemptRecord& t) {
  sqlite3* db = live(db_, path_);
  Transaction tx(db, path_, "recording an attempt");
  {
    Stmt who(db, path_, "SELECT 1 FROM individuals WHERE id = ?", "recording an attempt");
    who.bind(1, t.individual);
    if (!who.step()) {
      fail(path_, "cannot record an attempt: individual " + std::to_string(t.individual) +
                      " does not exist");
    }
  }
  std::int64_t id = 1;
  {
    Stmt next(db, path_, "SELECT COALESCE(MAX(id), 0) + 1 FROM trials", "recording an attempt");
    if (next.step()) id = next.int64(0);
  }
  Stmt ins(db, path_, insert_sql(kTrials).c_str(), "recording an attempt");
  ins.bind(1, id);
  ins.bind(2, t.individual);
  ins.bind(3, t.attempt);
  ins.bind(4, t.outcome);
  ins.bind(5, t.reason);
  ins.bind(6, t.started_utc);
  ins.bind(7, std::isfinite(t.duration_s) ? t.duration_s : 0.0);
  ins.bind(8, t.summary_json);
  ins.bind_blob(9, t.input);
  ins.bind_blob(10, t.output);
  ins.run();
  count_rows(db, path_, kTrials, 1, "recording an attempt");
  tx.commit();
}

std::vector<AttemptRecord> Journal::attempts(std::int64_t individual) const {
  sqlite3* db = live(db_, path_);
  std::vector<AttemptRecord> out;
  const std::string cols =
      "SELECT id, individual, attempt, outcome, reason, started_utc, duration_s, summary, "
      "table_data, samples, crc IS " +
      crc_expr(kTrials) + " FROM trials";
  Stmt q(db, path_,
         (individual < 0 ? cols + " ORDER BY id" : cols + " WHERE individual = ? ORDER BY id")
             .c_str(),
         "reading attempts");
  if (individual >= 0) q.bind(1, individual);
  while (q.step()) {
    if (q.integer(10) == 0) fail_row(path_, kTrials, std::to_string(q.int64(0)));
    AttemptRecord t;
    t.individual = q.int64(1);
    t.attempt = q.integer(2);
    t.outcome = q.text(3);
    t.reason = q.text(4);
    t.started_utc = q.text(5);
    t.duration_s = q.real(6);
    t.summary_json = q.text(7);
    t.input = q.blob(8);
    t.output = q.blob(9);
    out.push_back(std::move(t));
  }
  return out;
}

}  // namespace orni::evolve
