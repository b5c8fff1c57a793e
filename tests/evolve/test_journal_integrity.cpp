// The journal's integrity: damaged rows are refused up front, naming the first bad row, with
// the file left byte for byte as it was; and a journal is created whole or not at all, whatever
// moment the creating process is killed at.
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <bit>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <iterator>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "evolve/journal.hpp"
#include "evolve/run.hpp"

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;

class Integrity : public ::testing::Test {
 public:
  std::set<std::string> listing() const {
    std::set<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.insert(e.path().filename().string());
    return names;
  }

 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "orni_integrity_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    set_create_step_hook(nullptr);
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void spill(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

// A value bound into raw SQL.
struct Param {
  enum { text, real, blob } kind = text;
  std::string s;
  double d = 0;
};
Param text(std::string s) { return {Param::text, std::move(s), 0}; }
Param real(double d) { return {Param::real, "", d}; }
Param blob(std::string s) { return {Param::blob, std::move(s), 0}; }

// Runs `sql` on the file directly through SQLite, bypassing the journal (and its checksums).
void raw(const std::string& path, const std::string& sql, const std::vector<Param>& params = {}) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr), SQLITE_OK)
      << sqlite3_errmsg(db) << ": " << sql;
  for (std::size_t i = 0; i < params.size(); ++i) {
    const int at = static_cast<int>(i) + 1;
    const Param& p = params[i];
    if (p.kind == Param::real) sqlite3_bind_double(st, at, p.d);
    if (p.kind == Param::text) {
      sqlite3_bind_text(st, at, p.s.data(), static_cast<int>(p.s.size()), SQLITE_TRANSIENT);
    }
    if (p.kind == Param::blob) {
      sqlite3_bind_blob(st, at, p.s.data(), static_cast<int>(p.s.size()), SQLITE_TRANSIENT);
    }
  }
  EXPECT_EQ(sqlite3_step(st), SQLITE_DONE) << sqlite3_errmsg(db) << ": " << sql;
  EXPECT_EQ(sqlite3_changes(db), 1) << "the damage should change one row: " << sql;
  sqlite3_finalize(st);
  EXPECT_EQ(sqlite3_close(db), SQLITE_OK);
}

// Runs several statements (no check of how many rows they change).
void raw_script(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr),
            SQLITE_OK);
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK)
      << (err != nullptr ? err : "") << ": " << sql;
  sqlite3_free(err);
  EXPECT_EQ(sqlite3_close(db), SQLITE_OK);
}

// A column of one row, as text or as the raw bytes of a blob.
std::string raw_value(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  std::string out;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      const auto* p = static_cast<const char*>(sqlite3_column_blob(st, 0));
      out.assign(p != nullptr ? p : "", static_cast<std::size_t>(sqlite3_column_bytes(st, 0)));
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return out;
}

double raw_real(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  double out = 0;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      out = sqlite3_column_double(st, 0);
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return out;
}

// The message of the JournalError `f` throws ("" and a test failure if it throws none).
std::string journal_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const JournalError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "threw something else than JournalError: " << e.what();
    return "";
  }
  ADD_FAILURE() << "did not throw";
  return "";
}

Result result(double fitness, std::vector<std::pair<std::string, double>> metrics) {
  Result r;
  r.fitness = fitness;
  r.ok = true;
  r.outcome = "completed";
  r.metrics = std::move(metrics);
  return r;
}

Individual make(std::int64_t id, int generation, int slot) {
  Individual ind;
  ind.id = id;
  ind.generation = generation;
  ind.slot = slot;
  for (int k = 0; k < 5; ++k) ind.genome.genes.push_back(std::sin(1.7 * static_cast<double>(id * 5 + k)));
  return ind;
}

const std::vector<std::pair<std::string, std::string>> kConfig = {
    {"preset", "direct-sine"},
    {"evaluator", "sim direct-sine"},
    {"awkward", "a = b; c\nsecond line"},
    {"flight.duration_s", "10"},
    {"ga.population", "5"},
};

// A journal with something in every table: generation 0 complete (5 individuals), generation 1
// (5, two survivors) with three results, two trials, meta set after creation.
void make_journal(const std::string& path) {
  Journal j = Journal::create(path, kConfig, 1234, {{"backend", "sim"}});
  std::vector<Individual> g0;
  for (int i = 0; i < 5; ++i) g0.push_back(make(i, 0, i));
  j.add_generation(g0);
  std::vector<std::pair<std::int64_t, Result>> r0;
  for (int i = 0; i < 5; ++i) {
    r0.emplace_back(i, result(1.0 / (i + 3), {{"height (m)", 0.1 * i}, {"t (s)", 10}}));
  }
  j.record_results(std::span(r0).first(2), 0.5);
  j.record_results(std::span(r0).subspan(2), 0.75);
  j.complete_generation(0);
  std::vector<Individual> g1;
  for (int i = 0; i < 5; ++i) g1.push_back(make(5 + i, 1, i));
  g1[0].origin = Origin::survivor;
  g1[0].inherited = true;
  g1[0].parent_a = 0;
  g1[0].result = r0[0].second;
  g1[1].origin = Origin::survivor;
  g1[1].inherited = true;
  g1[1].parent_a = 1;
  g1[1].result = r0[1].second;
  j.add_generation(g1);
  const std::vector<std::pair<std::int64_t, Result>> r1 = {
      {7, result(0.25, {{"height (m)", 0.3}})}};
  j.record_results(r1, 0.25);
  AttemptRecord t;
  t.individual = 8;
  t.attempt = 1;
  t.outcome = "aborted";
  t.reason = "fault over_force";
  t.started_utc = "2026-01-02T03:04:05Z";
  t.duration_s = 2.5;
  t.summary_json = "{\"mean_fz_N\": 0.1}";
  t.input = std::string("\x00\x01\xff\x00", 4);
  t.output = std::string(300, '\x05');
  j.add_attempt(t);
  t.attempt = 2;
  t.outcome = "scored";
  t.reason = "";
  j.add_attempt(t);
  j.set_meta("status", "stopped");
}

// `path` is refused by both opens with one line naming it and containing `what`, and neither
// the file nor the directory changes.
void expect_refused(const Integrity& fixture, const std::string& path, const std::string& what) {
  const std::string before = slurp(path);
  const auto names = fixture.listing();
  for (const bool read_only : {false, true}) {
    SCOPED_TRACE(read_only ? "open_read_only" : "open");
    const std::string msg = journal_error([&] {
      if (read_only) {
        Journal::open_read_only(path);
      } else {
        Journal::open(path);
      }
    });
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    EXPECT_EQ(msg.rfind("journal " + path + ": is corrupt: ", 0), 0u) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << "'" << what << "' not in: " << msg;
  }
  EXPECT_TRUE(slurp(path) == before) << "the refused journal was modified";
  EXPECT_EQ(fixture.listing(), names);
}

std::string flip_byte(std::string s, std::size_t at, unsigned char mask) {
  s.at(at) = static_cast<char>(static_cast<unsigned char>(s.at(at)) ^ mask);
  return s;
}

// ---- Damage is refused, naming the first bad row ------------------------------------------

TEST(Crc64, MatchesTheCatalogueCheckValue) {
  EXPECT_EQ(crc64("123456789"), 0x995DC9BBDF1939FAull);  // CRC-64/XZ
  EXPECT_EQ(crc64(""), 0u);
}

TEST_F(Integrity, AnUndamagedJournalOpensBothWays) {
  const std::string path = file("run.db");
  make_journal(path);
  const std::string before = slurp(path);
  {
    const Journal r = Journal::open_read_only(path);
    EXPECT_EQ(r.attempts().size(), 2u);
  }
  EXPECT_TRUE(slurp(path) == before);
  Journal j = Journal::open(path);
  EXPECT_EQ(j.seed(), 1234u);
  EXPECT_EQ(j.config(), kConfig);
  EXPECT_EQ(j.meta("backend"), "sim");
  EXPECT_EQ(j.generation(1).size(), 5u);
  EXPECT_EQ(j.summaries().size(), 1u);
}

struct Damage {
  const char* name;
  std::function<void(const std::string& path)> apply;
  std::string message;  // what the refusal must say
};

std::vector<Damage> damages() {
  const std::string mismatch = ": its contents do not match its checksum";
  return {
      {"a byte of a gene flipped (the number still parses)",
       [](const std::string& p) {
         const std::string genes = raw_value(p, "SELECT genes FROM individuals WHERE id = 3");
         const std::size_t digit = genes.find_first_of("123456789", 4);
         raw(p, "UPDATE individuals SET genes = ? WHERE id = 3", {text(flip_byte(genes, digit, 0x01))});
       },
       "table individuals, individual 3" + mismatch},
      {"a gene made malformed",
       [](const std::string& p) {
         const std::string genes = raw_value(p, "SELECT genes FROM individuals WHERE id = 6");
         raw(p, "UPDATE individuals SET genes = ? WHERE id = 6", {text(flip_byte(genes, 2, 0x40))});
       },
       "table individuals, individual 6" + mismatch},
      {"the lowest bit of a fitness flipped",
       [](const std::string& p) {
         const double f = raw_real(p, "SELECT fitness FROM individuals WHERE id = 2");
         raw(p, "UPDATE individuals SET fitness = ? WHERE id = 2",
             {real(std::bit_cast<double>(std::bit_cast<std::uint64_t>(f) ^ 1))});
       },
       "table individuals, individual 2" + mismatch},
      {"a result removed (the individual would be evaluated again)",
       [](const std::string& p) {
         raw(p, "UPDATE individuals SET fitness = NULL, ok = NULL, outcome = NULL, reason = NULL, "
                "metrics = NULL, evaluated_utc = NULL WHERE id = 7");
       },
       "table individuals, individual 7" + mismatch},
      {"a byte of the metrics flipped",
       [](const std::string& p) {
         const std::string m = raw_value(p, "SELECT metrics FROM individuals WHERE id = 1");
         raw(p, "UPDATE individuals SET metrics = ? WHERE id = 1", {text(flip_byte(m, m.size() - 1, 0x01))});
       },
       "table individuals, individual 1" + mismatch},
      {"a parent changed",
       [](const std::string& p) { raw(p, "UPDATE individuals SET parent_a = 4 WHERE id = 5"); },
       "table individuals, individual 5" + mismatch},
      {"a config value changed",
       [](const std::string& p) {
         raw(p, "UPDATE config SET value = 'direct-sinf' WHERE ord = 0");
       },
       "table config, row 0" + mismatch},
      {"a byte of the multi-line config text flipped",
       [](const std::string& p) {
         const std::string v = raw_value(p, "SELECT value FROM config WHERE ord = 2");
         raw(p, "UPDATE config SET value = ? WHERE ord = 2", {text(flip_byte(v, 1, 0x20))});
       },
       "table config, row 2" + mismatch},
      {"the seed changed",
       [](const std::string& p) { raw(p, "UPDATE meta SET value = '1235' WHERE key = 'seed'"); },
       "table meta, key 'seed'" + mismatch},
      {"a meta value changed",
       [](const std::string& p) {
         raw(p, "UPDATE meta SET value = 'rig' WHERE key = 'backend'");
       },
       "table meta, key 'backend'" + mismatch},
      {"a generation's summary changed",
       [](const std::string& p) {
         raw(p, "UPDATE generations SET best = best * 2 WHERE generation = 0");
       },
       "table generations, generation 0" + mismatch},
      {"a generation marked incomplete",
       [](const std::string& p) {
         raw(p, "UPDATE generations SET complete = 0 WHERE generation = 0");
       },
       "table generations, generation 0" + mismatch},
      {"a byte of a trial's samples flipped",
       [](const std::string& p) {
         const std::string s = raw_value(p, "SELECT samples FROM trials WHERE id = 2");
         raw(p, "UPDATE trials SET samples = ? WHERE id = 2", {blob(flip_byte(s, 150, 0x80))});
       },
       "table trials, trial 2" + mismatch},
      {"a trial's outcome changed",
       [](const std::string& p) {
         raw(p, "UPDATE trials SET outcome = 'scored' WHERE id = 1");
       },
       "table trials, trial 1" + mismatch},
      {"a checksum changed",
       [](const std::string& p) { raw(p, "UPDATE individuals SET crc = crc + 1 WHERE id = 4"); },
       "table individuals, individual 4" + mismatch},
      {"two rows damaged: the first is named",
       [](const std::string& p) {
         raw(p, "UPDATE individuals SET genes = '[0.5]' WHERE id = 8");
         raw(p, "UPDATE individuals SET genes = '[0.5]' WHERE id = 2");
       },
       "table individuals, individual 2" + mismatch},
      {"a row deleted from the middle of a generation",
       [](const std::string& p) {
         raw(p, "DELETE FROM individuals WHERE generation = 0 AND slot = 2");
       },
       "table individuals: generation 0 has no individual in slot 2"},
      {"the last row of a generation deleted",
       [](const std::string& p) {
         raw(p, "DELETE FROM individuals WHERE generation = 1 AND slot = 4");
       },
       "table individuals: generation 1 has no individual in slot 4"},
      {"a row duplicated (with its checksum) under a new id and slot",
       [](const std::string& p) {
         raw(p, "INSERT INTO individuals SELECT 10, generation, 5, genes, origin, parent_a, "
                "parent_b, inherited, evaluated_utc, fitness, ok, outcome, reason, metrics, crc "
                "FROM individuals WHERE id = 9");
       },
       "table individuals, individual 10" + mismatch},
      {"a row duplicated into another generation",
       [](const std::string& p) {
         raw(p, "INSERT INTO individuals SELECT 10, 2, slot, genes, origin, parent_a, "
                "parent_b, inherited, evaluated_utc, fitness, ok, outcome, reason, metrics, crc "
                "FROM individuals WHERE id = 9");
       },
       "table individuals, individual 10" + mismatch},
      {"a config row duplicated",
       [](const std::string& p) {
         raw(p, "INSERT INTO config SELECT 5, key, value, crc FROM config WHERE ord = 4");
       },
       "table config, row 5" + mismatch},
      {"a trial duplicated",
       [](const std::string& p) {
         raw(p, "INSERT INTO trials SELECT 3, individual, 3, outcome, reason, started_utc, "
                "duration_s, summary, table_data, samples, crc FROM trials WHERE id = 2");
       },
       "table trials, trial 3" + mismatch},
      {"a config row deleted from the middle",
       [](const std::string& p) { raw(p, "DELETE FROM config WHERE ord = 2"); },
       "table config: row 2 is missing"},
      {"the last config row deleted",
       [](const std::string& p) { raw(p, "DELETE FROM config WHERE ord = 4"); },
       "table census: table config holds 4 rows, the census says 5"},
      {"a meta key deleted",
       [](const std::string& p) { raw(p, "DELETE FROM meta WHERE key = 'backend'"); },
       "table census: table meta holds 4 rows, the census says 5"},
      {"a generation's row deleted, its individuals left",
       [](const std::string& p) { raw(p, "DELETE FROM generations WHERE generation = 1"); },
       "table individuals: individual 5 is of generation 1, which is not stored"},
      {"the first trial deleted",
       [](const std::string& p) { raw(p, "DELETE FROM trials WHERE id = 1"); },
       "table trials: trial 1 is missing"},
      {"the last trial deleted",
       [](const std::string& p) { raw(p, "DELETE FROM trials WHERE id = 2"); },
       "table census: table trials holds 1 rows, the census says 2"},
      {"the census changed",
       [](const std::string& p) {
         raw(p, "UPDATE census SET rows = rows - 1 WHERE tbl = 'individuals'");
       },
       "table census, row 'individuals'" + mismatch},
      {"the seed deleted",
       [](const std::string& p) { raw(p, "DELETE FROM meta WHERE key = 'seed'"); },
       "it has no seed"},
  };
}

TEST_F(Integrity, DamagedRowsAreRefusedNamingTheFirstBadRowAndTheFileStaysAsItWas) {
  const std::string pristine = file("pristine.db");
  make_journal(pristine);
  ASSERT_FALSE(fs::exists(pristine + "-wal"));
  const std::string bytes = slurp(pristine);
  for (const Damage& d : damages()) {
    SCOPED_TRACE(d.name);
    const std::string path = file("damaged.db");
    spill(path, bytes);
    d.apply(path);
    ASSERT_FALSE(fs::exists(path + "-wal"));
    ASSERT_FALSE(slurp(path) == bytes) << "the damage changed nothing";
    expect_refused(*this, path, d.message);
    fs::remove(path);
  }
  // The pristine copy, for comparison, opens.
  EXPECT_NO_THROW(Journal::open(pristine));
}

// Damage that is still in the WAL (a run killed after the damage was committed, before a
// checkpoint) is found too: the checks read what SQLite reads.
TEST_F(Integrity, DamageStillInTheWalIsRefusedToo) {
  const std::string path = file("run.db");
  make_journal(path);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    sqlite3* db = nullptr;
    if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) ::_exit(3);
    if (sqlite3_exec(db, "UPDATE individuals SET fitness = 0.5 WHERE id = 0", nullptr, nullptr,
                     nullptr) != SQLITE_OK) {
      ::_exit(4);
    }
    ::kill(::getpid(), SIGKILL);  // no checkpoint
    ::_exit(5);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status)) << WEXITSTATUS(status);
  ASSERT_TRUE(fs::exists(path + "-wal"));
  const std::string wal = slurp(path + "-wal");
  expect_refused(*this, path, "table individuals, individual 0: its contents do not match");
  EXPECT_TRUE(slurp(path + "-wal") == wal);
}

// What the checks on opening require, add_generation requires of what it stores.
TEST_F(Integrity, AGenerationsSlotsAreZeroToItsSizeMinusOne) {
  const std::string path = file("run.db");
  Journal j = Journal::create(path, kConfig, 3);
  std::vector<Individual> gap = {make(0, 0, 0), make(1, 0, 2)};
  const std::string msg = journal_error([&] { j.add_generation(gap); });
  EXPECT_NE(msg.find("individual 1 is in slot 2 of a generation of 2"), std::string::npos) << msg;
  EXPECT_EQ(j.last_generation(), -1);
  std::vector<Individual> shuffled = {make(0, 0, 1), make(1, 0, 0)};
  j.add_generation(shuffled);
  EXPECT_EQ(j.generation(0).at(0).id, 1);
  EXPECT_NO_THROW(Journal::open_read_only(path));
}

// orni report reads a journal while a run writes it: the checks see one snapshot, so a census
// is never compared with the counts of a later commit.
TEST_F(Integrity, AJournalCheckedWhileARunWritesItIsNeverReportedDamaged) {
  const std::string path = file("run.db");
  { Journal j = Journal::create(path, kConfig, 3); }
  int pipefd[2];
  ASSERT_EQ(::pipe(pipefd), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(pipefd[0]);
    try {
      Journal j = Journal::open(path);
      const char go = 'g';
      if (::write(pipefd[1], &go, 1) != 1) ::_exit(4);
      for (int g = 0; g < 150; ++g) {
        std::vector<Individual> gen;
        for (int i = 0; i < 20; ++i) gen.push_back(make(g * 20 + i, g, i));
        j.add_generation(gen);
        std::vector<std::pair<std::int64_t, Result>> rs;
        for (int i = 0; i < 20; ++i) rs.emplace_back(g * 20 + i, result(i, {{"x", 1.0 * g}}));
        j.record_results(rs, 0.1);
        j.complete_generation(g);
        j.set_meta("generation " + std::to_string(g), "done");
      }
    } catch (...) {
      ::_exit(3);
    }
    ::_exit(0);
  }
  ::close(pipefd[1]);
  char go = 0;
  ASSERT_EQ(::read(pipefd[0], &go, 1), 1);
  ::close(pipefd[0]);
  int checks = 0;
  int status = 0;
  pid_t done = 0;
  while ((done = ::waitpid(pid, &status, WNOHANG)) == 0) {
    EXPECT_NO_THROW({ const Journal r = Journal::open_read_only(path); }) << "check " << checks;
    ++checks;
  }
  ASSERT_EQ(done, pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_GT(checks, 5);
  EXPECT_EQ(Journal::open(path).last_generation(), 149);
}

// A journal from before the checksums: refused, naming its version, and left as it was.
TEST_F(Integrity, ASchemaOneJournalIsRefusedNamingItsVersion) {
  const std::string path = file("old.db");
  raw_script(path,
             "PRAGMA journal_mode = WAL; PRAGMA application_id = 1330794057; "
             "PRAGMA user_version = 1;"
             "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);"
             "CREATE TABLE config(ord INTEGER PRIMARY KEY, key TEXT NOT NULL, value TEXT NOT NULL);"
             "CREATE TABLE individuals(id INTEGER PRIMARY KEY, generation INTEGER NOT NULL, "
             "  slot INTEGER NOT NULL, genes TEXT NOT NULL, origin TEXT NOT NULL, parent_a INTEGER,"
             "  parent_b INTEGER, inherited INTEGER NOT NULL, evaluated_utc TEXT, fitness REAL,"
             "  ok INTEGER, outcome TEXT, reason TEXT, metrics TEXT, UNIQUE(generation, slot));"
             "CREATE TABLE generations(generation INTEGER PRIMARY KEY, complete INTEGER NOT NULL,"
             "  evaluated INTEGER, failed INTEGER, best REAL, mean REAL, median REAL, worst REAL,"
             "  wall_s REAL);"
             "INSERT INTO meta VALUES ('schema_version', '1'), ('seed', '7'), "
             "  ('created_utc', '2025-01-01T00:00:00Z');"
             "INSERT INTO config VALUES (0, 'preset', 'direct-sine');"
             "INSERT INTO generations VALUES (0, 0, NULL, NULL, NULL, NULL, NULL, NULL, 0);"
             "INSERT INTO individuals VALUES (0, 0, 0, '[0.5]', 'random', NULL, NULL, 0, NULL, "
             "  NULL, NULL, NULL, NULL, NULL);");
  const std::string before = slurp(path);
  const auto names = listing();
  for (const bool read_only : {false, true}) {
    const std::string msg = journal_error([&] {
      if (read_only) {
        Journal::open_read_only(path);
      } else {
        Journal::open(path);
      }
    });
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    EXPECT_EQ(msg.rfind("journal " + path + ": was written with journal schema 1, ", 0), 0u) << msg;
    EXPECT_NE(msg.find("this orni reads schema 3"), std::string::npos) << msg;
  }
  EXPECT_TRUE(slurp(path) == before);
  EXPECT_EQ(listing(), names);
}

// Damage done while a journal is open (after its checks) is not sealed under a new checksum
// by the next write that builds on the damaged row.
TEST_F(Integrity, WritesRefuseToBuildOnRowsDamagedSinceOpen) {
  const std::string path = file("run.db");
  make_journal(path);
  Journal j = Journal::open(path);
  raw(path, "UPDATE individuals SET genes = '[0.5,0.5,0.5,0.5,0.5]' WHERE id = 8");
  const std::vector<std::pair<std::int64_t, Result>> r8 = {{8, result(0.5, {})}};
  std::string msg = journal_error([&] { j.record_results(r8, 1); });
  EXPECT_NE(msg.find("is corrupt: table individuals, individual 8: its contents do not match"),
            std::string::npos)
      << msg;
  EXPECT_EQ(raw_value(path, "SELECT fitness IS NULL FROM individuals WHERE id = 8"), "1");

  raw(path, "UPDATE generations SET wall_s = 99 WHERE generation = 1");
  const std::vector<std::pair<std::int64_t, Result>> r9 = {{9, result(0.5, {})}};
  msg = journal_error([&] { j.record_results(r9, 1); });
  EXPECT_NE(msg.find("is corrupt: table generations, generation 1"), std::string::npos) << msg;
  EXPECT_EQ(raw_value(path, "SELECT fitness IS NULL FROM individuals WHERE id = 9"), "1");

  raw(path, "UPDATE meta SET value = 'running' WHERE key = 'status'");
  msg = journal_error([&] { j.set_meta("status", "finished"); });
  EXPECT_NE(msg.find("is corrupt: table meta, key 'status'"), std::string::npos) << msg;
  msg = journal_error([&] { (void)j.meta("status"); });
  EXPECT_NE(msg.find("is corrupt: table meta, key 'status'"), std::string::npos) << msg;

  raw(path, "UPDATE individuals SET fitness = 3 WHERE id = 0");
  msg = journal_error([&] { (void)j.generation(0); });
  EXPECT_NE(msg.find("is corrupt: table individuals, individual 0"), std::string::npos) << msg;
  msg = journal_error([&] { j.complete_generation(0); });
  EXPECT_NE(msg.find("is corrupt: table individuals, individual 0"), std::string::npos) << msg;

  raw(path, "UPDATE census SET rows = 9 WHERE tbl = 'trials'");
  AttemptRecord t;
  t.individual = 9;
  t.attempt = 1;
  t.outcome = "scored";
  msg = journal_error([&] { j.add_attempt(t); });
  EXPECT_NE(msg.find("is corrupt: table census, row 'trials'"), std::string::npos) << msg;
  EXPECT_EQ(raw_value(path, "SELECT COUNT(*) FROM trials"), "2");
}

// ---- Whole runs: the undamaged journal resumes to the same result, a damaged one is refused
// before the run writes anything -----------------------------------------------------------

class QuadraticEvaluator : public Evaluator {
 public:
  ~QuadraticEvaluator() override { deactivate(); }
  bool deterministic() const override { return true; }
  std::size_t gene_count() const override { return 7; }
  std::string describe() const override { return "quadratic"; }

 protected:
  std::vector<Result> do_evaluate(std::span<const Candidate> batch) override {
    std::vector<Result> out;
    for (const Candidate& c : batch) {
      const Genome& g = c.genome;
      Result r;
      for (double x : g.genes) r.fitness -= (x - 0.3) * (x - 0.3);
      r.outcome = "completed";
      r.metrics = {{"first", g.genes[0]}};
      out.push_back(std::move(r));
    }
    return out;
  }
};

RunSettings small_run() {
  RunSettings s;
  s.ga.population = 20;
  s.ga.mutation_range = 1.0;
  s.generations = 8;
  s.seed = 5;
  s.batch_size = 4;
  return s;
}

TEST_F(Integrity, AStoppedRunResumesToTheSameResultAndADamagedCopyIsRefusedUntouched) {
  std::vector<Individual> reference;
  {
    Journal j = Journal::create(file("ref.db"), {{"preset", "quadratic"}}, 5);
    QuadraticEvaluator ev;
    std::atomic<bool> stop{false};
    ASSERT_EQ(run_evolution(j, ev, small_run(), nullptr, stop), RunStatus::finished);
    reference = j.generation(7);
  }
  const std::string path = file("run.db");
  {
    Journal j = Journal::create(path, {{"preset", "quadratic"}}, 5);
    QuadraticEvaluator ev;
    std::atomic<bool> stop{false};
    int batches = 0;
    const RunStatus st = run_evolution(j, ev, small_run(), [&](const Progress& p) {
      if (!p.generation_finished && p.generation == 4 && ++batches == 1) stop = true;
    }, stop);
    ASSERT_EQ(st, RunStatus::stopped);
  }
  // A damaged copy: a survivor's inherited fitness in the stopped generation, as a resume would
  // carry it into the next generations.
  const std::string damaged = file("damaged.db");
  fs::copy_file(path, damaged);
  raw(damaged, "UPDATE individuals SET fitness = 0 WHERE generation = 4 AND slot = 0");
  expect_refused(*this, damaged, "table individuals, individual 80: its contents do not match");

  Journal j = Journal::open(path);
  QuadraticEvaluator ev;
  std::atomic<bool> stop{false};
  ASSERT_EQ(run_evolution(j, ev, small_run(), nullptr, stop), RunStatus::finished);
  const auto got = j.generation(7);
  ASSERT_EQ(got.size(), reference.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].id, reference[i].id);
    EXPECT_EQ(got[i].genome.genes, reference[i].genome.genes);
    ASSERT_TRUE(got[i].result && reference[i].result);
    EXPECT_EQ(std::bit_cast<std::uint64_t>(got[i].result->fitness),
              std::bit_cast<std::uint64_t>(reference[i].result->fitness));
  }
}

// ---- Creation is atomic ------------------------------------------------------------------

const char* g_kill_at = nullptr;

void kill_at_step(const char* step) {
  if (g_kill_at != nullptr && std::strcmp(step, g_kill_at) == 0) ::kill(::getpid(), SIGKILL);
}

const char* const kSteps[] = {"temporary", "schema", "closed", "synced", "renamed",
                              "directory synced"};

// What a kill at each step of create() leaves: before the rename no journal at all (the next
// create succeeds and sweeps the temporary away), from the rename on a journal that open()
// accepts and a run can start in.
TEST_F(Integrity, CreationKilledAtEachStepLeavesNoJournalOrOneThatOpens) {
  bool renamed = false;
  for (const char* step : kSteps) {
    SCOPED_TRACE(std::string("killed at ") + step);
    renamed = renamed || std::strcmp(step, "renamed") == 0;
    const std::string path = file("run.db");
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      g_kill_at = step;
      set_create_step_hook(kill_at_step);
      try {
        Journal::create(path, kConfig, 99, {{"backend", "rig"}});
      } catch (...) {
        ::_exit(3);
      }
      ::_exit(4);
    }
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status)) << "exit " << WEXITSTATUS(status);
    ASSERT_EQ(WTERMSIG(status), SIGKILL);
    ASSERT_EQ(fs::exists(path), renamed);
    if (renamed) {
      Journal j = Journal::open(path);
      EXPECT_EQ(j.seed(), 99u);
      EXPECT_EQ(j.config(), kConfig);
      EXPECT_EQ(j.meta("backend"), "rig");
      EXPECT_EQ(j.last_generation(), -1);
      std::vector<Individual> g0;
      for (int i = 0; i < 3; ++i) g0.push_back(make(i, 0, i));
      j.add_generation(g0);
    } else {
      // A leftover temporary (hidden), and nothing at the journal's name.
      bool leftover = false;
      for (const auto& n : listing()) leftover = leftover || n.rfind(".run.db.creating-", 0) == 0;
      EXPECT_TRUE(leftover);
      { Journal j = Journal::create(path, kConfig, 99); }
    }
    // Either way: only the journal is left, no temporary.
    EXPECT_EQ(listing(), std::set<std::string>{"run.db"});
    EXPECT_NO_THROW(Journal::open(path));
    fs::remove(path);
  }
}

// The old create() made run.db first and filled it later: a kill in between left a stub that
// neither open() nor create() accepted. Killed at random moments of a creation now, the file is
// absent or whole.
TEST_F(Integrity, CreationKilledAtRandomMomentsLeavesNoJournalOrOneThatOpens) {
  using clock = std::chrono::steady_clock;
  auto t0 = clock::now();
  { Journal::create(file("timing.db"), kConfig, 1); }
  const auto create_us = std::chrono::duration_cast<std::chrono::microseconds>(clock::now() - t0);
  fs::remove(file("timing.db"));
  // A fixed seed: the kill moments still vary with the machine's speed (this is a real-time
  // stress; its assertion, absent or whole, holds at any moment), but not from run to run by
  // design. CreationKilledAtEachStepLeavesNoJournalOrOneThatOpens covers every step exactly.
  const unsigned seed = 20261218;
  SCOPED_TRACE("random seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  int absent = 0, whole = 0;
  for (int round = 0; round < 40; ++round) {
    const std::string path = file("run" + std::to_string(round) + ".db");
    int pipefd[2];
    ASSERT_EQ(::pipe(pipefd), 0);
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      ::close(pipefd[0]);
      const char go = 'g';
      if (::write(pipefd[1], &go, 1) != 1) ::_exit(4);
      try {
        Journal j = Journal::create(path, kConfig, 7);
        std::vector<Individual> g0;
        for (int i = 0; i < 3; ++i) g0.push_back(make(i, 0, i));
        j.add_generation(g0);
      } catch (...) {
        ::_exit(3);
      }
      for (;;) ::pause();
    }
    ::close(pipefd[1]);
    char go = 0;
    ASSERT_EQ(::read(pipefd[0], &go, 1), 1);
    ::close(pipefd[0]);
    std::this_thread::sleep_for(
        std::chrono::microseconds(rng() % static_cast<unsigned>(create_us.count() * 3 / 2 + 1)));
    ::kill(pid, SIGKILL);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << WEXITSTATUS(status);
    if (!fs::exists(path)) {
      ++absent;
      EXPECT_NO_THROW({ Journal::create(path, kConfig, 7); }) << "round " << round;
    } else {
      ++whole;
      EXPECT_NO_THROW({
        Journal j = Journal::open(path);
        EXPECT_EQ(j.seed(), 7u);
        EXPECT_EQ(j.config(), kConfig);
      }) << "round " << round;
    }
  }
  std::cout << "[          ] creation takes ~" << create_us.count() << " us; killed runs left "
            << absent << " absent and " << whole << " whole journals\n";
  for (const auto& n : listing()) {
    EXPECT_EQ(n.find(".creating-"), std::string::npos) << n << " left behind";
  }
}

// Between the checks and the rename a file appears at the journal's name: it is never
// replaced, and the temporary goes.
TEST_F(Integrity, CreationNeverReplacesAFileThatAppearedMeanwhile) {
  static std::string planted;
  planted = file("run.db");
  set_create_step_hook([](const char* step) {
    if (std::strcmp(step, "synced") == 0) spill(planted, "someone else's run.db");
  });
  const std::string msg = journal_error([&] { Journal::create(planted, kConfig, 1); });
  set_create_step_hook(nullptr);
  EXPECT_NE(msg.find("already exists"), std::string::npos) << msg;
  EXPECT_EQ(slurp(planted), "someone else's run.db");
  EXPECT_EQ(listing(), std::set<std::string>{"run.db"});
}

// Temporaries of killed creations are swept by the next creation of the same journal; one
// whose creator is alive (it holds the flock) is left alone, as is anything else.
TEST_F(Integrity, CreationSweepsStaleTemporariesOnly) {
  spill(file(".run.db.creating-AAAA"), "stale");
  spill(file(".run.db.creating-AAAA-wal"), "stale wal");
  spill(file(".run.db.creating-AAAA-shm"), "stale shm");
  spill(file(".run.db.creating-BBBB"), "alive");
  spill(file(".other.db.creating-CCCC"), "another journal's");
  fs::create_symlink(file("victim"), file(".run.db.creating-DDDD"));
  spill(file("victim"), "victim");
  const int held = ::open(file(".run.db.creating-BBBB").c_str(), O_RDONLY);
  ASSERT_GE(held, 0);
  ASSERT_EQ(::flock(held, LOCK_EX | LOCK_NB), 0);
  { Journal j = Journal::create(file("run.db"), kConfig, 1); }
  ::close(held);
  EXPECT_EQ(listing(), (std::set<std::string>{".other.db.creating-CCCC", ".run.db.creating-BBBB",
                                              ".run.db.creating-DDDD", "run.db", "victim"}));
  EXPECT_EQ(slurp(file("victim")), "victim");
}

}  // namespace
}  // namespace orni::evolve
