#include "evolve/journal.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <iterator>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;

// ---- Helpers --------------------------------------------------------------------------------

class JournalTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "orni_journal_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

std::uint64_t bits(double x) {
  return std::bit_cast<std::uint64_t>(x);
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

// One line, naming the file, containing `what`.
void expect_message(const std::string& msg, const std::string& path, const std::string& what) {
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  EXPECT_EQ(msg.rfind("journal " + path + ": ", 0), 0u) << msg;
  EXPECT_NE(msg.find(what), std::string::npos) << "'" << what << "' not in: " << msg;
}

Individual make(std::int64_t id, int generation, int slot, std::vector<double> genes,
                Origin origin = Origin::random, std::int64_t pa = -1, std::int64_t pb = -1) {
  Individual ind;
  ind.id = id;
  ind.generation = generation;
  ind.slot = slot;
  ind.genome.genes = std::move(genes);
  ind.origin = origin;
  ind.parent_a = pa;
  ind.parent_b = pb;
  return ind;
}

Result result(double fitness, bool ok = true,
              std::vector<std::pair<std::string, double>> metrics = {}) {
  Result r;
  r.fitness = fitness;
  r.ok = ok;
  r.outcome = ok ? "completed" : "exploded";
  r.reason = ok ? "" : "wing hit the ground";
  r.metrics = std::move(metrics);
  return r;
}

// A plain generation of `n` individuals with ids first.. and 3 genes each.
std::vector<Individual> plain_generation(int generation, std::int64_t first, int n) {
  std::vector<Individual> out;
  for (int i = 0; i < n; ++i) {
    const double x = static_cast<double>(i) / (n + 1);
    out.push_back(make(first + i, generation, i, {x, -x, 0.5}));
  }
  return out;
}

void expect_same_result(const Result& got, const Result& want) {
  EXPECT_EQ(bits(got.fitness), bits(want.fitness)) << got.fitness << " vs " << want.fitness;
  EXPECT_EQ(got.ok, want.ok);
  EXPECT_EQ(got.outcome, want.outcome);
  EXPECT_EQ(got.reason, want.reason);
  ASSERT_EQ(got.metrics.size(), want.metrics.size());
  for (std::size_t i = 0; i < want.metrics.size(); ++i) {
    EXPECT_EQ(got.metrics[i].first, want.metrics[i].first);
    if (std::isnan(want.metrics[i].second)) {
      EXPECT_TRUE(std::isnan(got.metrics[i].second)) << want.metrics[i].first;
    } else {
      EXPECT_EQ(bits(got.metrics[i].second), bits(want.metrics[i].second))
          << want.metrics[i].first << ": " << got.metrics[i].second;
    }
  }
}

void expect_same(const Individual& got, const Individual& want) {
  SCOPED_TRACE("individual " + std::to_string(want.id));
  EXPECT_EQ(got.id, want.id);
  EXPECT_EQ(got.generation, want.generation);
  EXPECT_EQ(got.slot, want.slot);
  ASSERT_EQ(got.genome.genes.size(), want.genome.genes.size());
  for (std::size_t i = 0; i < want.genome.genes.size(); ++i) {
    EXPECT_EQ(bits(got.genome.genes[i]), bits(want.genome.genes[i]))
        << "gene " << i << ": " << got.genome.genes[i] << " vs " << want.genome.genes[i];
  }
  EXPECT_EQ(got.origin, want.origin);
  EXPECT_EQ(got.parent_a, want.parent_a);
  EXPECT_EQ(got.parent_b, want.parent_b);
  EXPECT_EQ(got.inherited, want.inherited);
  ASSERT_EQ(got.result.has_value(), want.result.has_value());
  if (want.result) expect_same_result(*got.result, *want.result);
}

// Runs `sql` on the file directly through SQLite (to make foreign or tampered files).
void raw_exec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr),
            SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
  EXPECT_EQ(rc, SQLITE_OK) << (err != nullptr ? err : "");
  sqlite3_free(err);
  EXPECT_EQ(sqlite3_close(db), SQLITE_OK);
}

// First column of the first row, read-only.
std::string raw_query(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  std::string out;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW && sqlite3_column_text(st, 0) != nullptr) {
      out = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return out;
}

const std::vector<std::pair<std::string, std::string>> kConfig = {
    {"population", "5"},
    {"evaluator", "sim direct-sine"},
    {"awkward", "a = b; c\nsecond line \\ end"},
    {"population", "a repeated key keeps its place"},
    {"", ""},
};
constexpr std::uint64_t kMaxSeed = std::numeric_limits<std::uint64_t>::max();

// ---- Round trip -----------------------------------------------------------------------------

TEST_F(JournalTest, CreateThenOpenRoundTripsEverything) {
  const std::string path = file("run.orni");
  const double third = 1.0 / 3.0;
  const double inf = std::numeric_limits<double>::infinity();

  // Generation 0: four ok results (4, 1, 8, 2) and a failed one whose fitness (100) must not
  // count: best 8, worst 1, mean 15/4 = 3.75, median (2 + 4) / 2 = 3.
  std::vector<Individual> g0 = {
      make(0, 0, 0, {0.1, third, -0.0, 1e-300, 5e-324}),
      make(1, 0, 1, {-1.0, 1.0, std::nextafter(1.0, 0.0), 0.7, -1e-17}),
      make(2, 0, 2, {0.0, 0.25, -0.5, 2.0 / 3.0, 0.123456789012345678}),
      make(3, 0, 3, {0.9, -0.9, 0.3, -0.3, 1e-5}),
      make(4, 0, 4, {-0.1, -third, 0.0, -1e-300, -5e-324}),
  };
  g0[0].result = result(4, true,
                        {{"height (m)", third},
                         {"weird = name; with \\ and\nnewline", -0.0},
                         {"", 1e-300},
                         {"inf", inf},
                         {"-inf", -inf},
                         {"nan", std::numeric_limits<double>::quiet_NaN()}});
  g0[1].result = result(1, true, {{"height (m)", 0.1}});
  g0[2].result = result(8);
  g0[3].result = result(2, true, {{"a=b", 5e-324}});
  g0[4].result = result(100, false, {{"t (s)", 1.5}});

  // Generation 1: two survivors with inherited results, a crossover and a copy, evaluated with
  // fitness values that are not short in binary.
  std::vector<Individual> g1 = {
      make(5, 1, 0, g0[2].genome.genes, Origin::survivor, 2),
      make(6, 1, 1, g0[0].genome.genes, Origin::survivor, 0),
      make(7, 1, 2, {0.1, 0.25, -0.0, 0.7, 1e-5}, Origin::crossover, 2, 0),
      make(8, 1, 3, {0.9, -0.9, 0.3, -0.3, 0.0625}, Origin::copy, 3),
  };
  g1[0].result = g0[2].result;
  g1[0].inherited = true;
  g1[1].result = g0[0].result;
  g1[1].inherited = true;
  g1[2].result = result(0.1, true, {{"height (m)", 0.1}});
  g1[3].result = result(third, true, {{"height (m)", 1e-300}});

  auto unevaluated = [](std::vector<Individual> v) {
    for (auto& ind : v) {
      if (!ind.inherited) ind.result.reset();
    }
    return v;
  };

  {
    Journal j = Journal::create(path, kConfig, kMaxSeed);
    EXPECT_EQ(j.path(), path);
    EXPECT_EQ(j.last_generation(), -1);
    EXPECT_EQ(j.next_id(), 0);
    EXPECT_EQ(j.evaluations(), 0);
    EXPECT_TRUE(j.summaries().empty());

    j.add_generation(unevaluated(g0));
    EXPECT_EQ(j.last_generation(), 0);
    EXPECT_FALSE(j.generation_complete(0));
    EXPECT_EQ(j.next_id(), 5);
    const std::vector<std::pair<std::int64_t, Result>> first = {{3, *g0[3].result},
                                                                {0, *g0[0].result}};
    const std::vector<std::pair<std::int64_t, Result>> second = {
        {4, *g0[4].result}, {1, *g0[1].result}, {2, *g0[2].result}};
    j.record_results(first, 1.25);
    EXPECT_EQ(j.evaluations(), 2);
    j.record_results(second, 0.5);
    EXPECT_EQ(j.evaluations(), 5);
    j.complete_generation(0);
    EXPECT_TRUE(j.generation_complete(0));

    j.add_generation(unevaluated(g1));
    EXPECT_EQ(j.evaluations(), 5);  // inherited results are not evaluations
    EXPECT_FALSE(j.generation_complete(1));
    ASSERT_EQ(j.summaries().size(), 1u);
    const std::vector<std::pair<std::int64_t, Result>> third_batch = {{7, *g1[2].result},
                                                                      {8, *g1[3].result}};
    j.record_results(third_batch, 0.25);
    j.complete_generation(1);
    j.set_meta("status", "finished");
  }

  // The file is what it claims to be.
  EXPECT_EQ(raw_query(path, "PRAGMA application_id"), std::to_string(0x4F524E49));
  EXPECT_EQ(raw_query(path, "PRAGMA user_version"), std::to_string(kJournalSchemaVersion));
  EXPECT_EQ(raw_query(path, "PRAGMA journal_mode"), "wal");
  EXPECT_EQ(raw_query(path, "SELECT value FROM meta WHERE key = 'seed'"), "18446744073709551615");
  EXPECT_EQ(raw_query(path, "SELECT genes FROM individuals WHERE id = 0"),
            "[0.1,0.3333333333333333,-0,1e-300,5e-324]");

  auto check = [&](const Journal& j) {
    EXPECT_EQ(j.seed(), kMaxSeed);
    EXPECT_EQ(j.config(), kConfig);
    EXPECT_EQ(j.meta("status"), "finished");
    EXPECT_EQ(j.meta("schema_version"), std::to_string(kJournalSchemaVersion));
    EXPECT_EQ(j.meta("no such key"), std::nullopt);
    const std::string created = j.meta("created_utc").value_or("");
    EXPECT_EQ(created.size(), 20u) << created;  // 2024-01-02T03:04:05Z
    EXPECT_EQ(created.back(), 'Z') << created;
    EXPECT_EQ(j.last_generation(), 1);
    EXPECT_TRUE(j.generation_complete(0));
    EXPECT_TRUE(j.generation_complete(1));
    EXPECT_FALSE(j.generation_complete(2));
    EXPECT_EQ(j.next_id(), 9);
    EXPECT_EQ(j.evaluations(), 7);

    const auto r0 = j.generation(0);
    ASSERT_EQ(r0.size(), g0.size());
    for (std::size_t i = 0; i < g0.size(); ++i) expect_same(r0[i], g0[i]);
    const auto r1 = j.generation(1);
    ASSERT_EQ(r1.size(), g1.size());
    for (std::size_t i = 0; i < g1.size(); ++i) expect_same(r1[i], g1[i]);
    EXPECT_TRUE(j.generation(2).empty());

    const auto s = j.summaries();
    ASSERT_EQ(s.size(), 2u);
    EXPECT_EQ(s[0].generation, 0);
    EXPECT_EQ(s[0].evaluated, 5);
    EXPECT_EQ(s[0].failed, 1);
    EXPECT_EQ(s[0].best, 8.0);
    EXPECT_EQ(s[0].worst, 1.0);
    EXPECT_EQ(s[0].mean, 3.75);
    EXPECT_EQ(s[0].median, 3.0);
    EXPECT_EQ(s[0].wall_s, 1.75);
    // Generation 1 over 8, 4 (inherited), 0.1 and 1/3.
    EXPECT_EQ(s[1].generation, 1);
    EXPECT_EQ(s[1].evaluated, 2);
    EXPECT_EQ(s[1].failed, 0);
    EXPECT_EQ(s[1].best, 8.0);
    EXPECT_EQ(s[1].worst, 0.1);
    EXPECT_DOUBLE_EQ(s[1].median, (third + 4.0) / 2);
    EXPECT_DOUBLE_EQ(s[1].mean, (0.1 + third + 4.0 + 8.0) / 4);
    EXPECT_EQ(s[1].wall_s, 0.25);
  };
  {
    SCOPED_TRACE("open");
    const Journal j = Journal::open(path);
    check(j);
  }
  {
    SCOPED_TRACE("open_read_only");
    const Journal j = Journal::open_read_only(path);
    check(j);
  }
}

TEST_F(JournalTest, EmptyConfigAndZeroSeed) {
  const std::string path = file("run.orni");
  { Journal::create(path, {}, 0); }
  const Journal j = Journal::open(path);
  EXPECT_EQ(j.seed(), 0u);
  EXPECT_TRUE(j.config().empty());
  EXPECT_EQ(j.last_generation(), -1);
  EXPECT_EQ(j.next_id(), 0);
}

TEST_F(JournalTest, GenerationWithoutOkResultsSummarisesToZero) {
  Journal j = Journal::create(file("run.orni"), {}, 1);
  j.add_generation(plain_generation(0, 0, 2));
  const std::vector<std::pair<std::int64_t, Result>> rs = {{0, result(-3, false)},
                                                           {1, result(7, false)}};
  j.record_results(rs, 0);
  j.complete_generation(0);
  const auto s = j.summaries();
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].failed, 2);
  EXPECT_EQ(s[0].evaluated, 2);
  EXPECT_EQ(s[0].best, 0.0);
  EXPECT_EQ(s[0].mean, 0.0);
  EXPECT_EQ(s[0].median, 0.0);
  EXPECT_EQ(s[0].worst, 0.0);
}

TEST_F(JournalTest, OddCountMedianIsTheMiddle) {
  Journal j = Journal::create(file("run.orni"), {}, 1);
  j.add_generation(plain_generation(0, 0, 3));
  const std::vector<std::pair<std::int64_t, Result>> rs = {
      {0, result(5)}, {1, result(-1)}, {2, result(2)}};
  j.record_results(rs, 0);
  j.complete_generation(0);
  const auto s = j.summaries().at(0);
  EXPECT_EQ(s.median, 2.0);
  EXPECT_EQ(s.mean, 2.0);
  EXPECT_EQ(s.best, 5.0);
  EXPECT_EQ(s.worst, -1.0);
}

// SQLite stores an integral REAL as an integer, so the sign of a zero fitness is lost; it still
// compares equal (and so ranks the same). Genes and metrics (text) keep it.
TEST_F(JournalTest, NegativeZeroFitnessReadsBackAsZero) {
  Journal j = Journal::create(file("run.orni"), {}, 1);
  j.add_generation(std::vector<Individual>{make(0, 0, 0, {-0.0})});
  const std::vector<std::pair<std::int64_t, Result>> rs = {{0, result(-0.0, true, {{"m", -0.0}})}};
  j.record_results(rs, 0);
  const auto got = j.generation(0).at(0);
  EXPECT_EQ(got.result->fitness, 0.0);
  EXPECT_FALSE(std::signbit(got.result->fitness));
  EXPECT_TRUE(std::signbit(got.genome.genes.at(0)));
  EXPECT_TRUE(std::signbit(got.result->metrics.at(0).second));
}

TEST_F(JournalTest, NonFiniteFitnessIsRefused) {
  const std::string path = file("run.orni");
  Journal j = Journal::create(path, {}, 1);
  j.add_generation(plain_generation(0, 0, 2));
  for (const double bad :
       {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    const std::vector<std::pair<std::int64_t, Result>> rs = {{0, result(1)}, {1, result(bad)}};
    expect_message(journal_error([&] { j.record_results(rs, 1); }), path, "non-finite fitness");
  }
  EXPECT_EQ(j.evaluations(), 0);
  // An inherited result must be finite too.
  auto g1 = plain_generation(1, 2, 1);
  g1[0].inherited = true;
  g1[0].result = result(std::numeric_limits<double>::quiet_NaN());
  expect_message(journal_error([&] { j.add_generation(g1); }), path, "non-finite fitness");
  EXPECT_EQ(j.last_generation(), 0);
}

// ---- create refuses -------------------------------------------------------------------------

TEST_F(JournalTest, CreateRefusesAnExistingFileAndLeavesItUntouched) {
  const std::string path = file("precious.txt");
  const std::string bytes = std::string("precious bytes\0\x01\x02", 17) + std::string(5000, 'x');
  write_bytes(path, bytes);
  expect_message(journal_error([&] { Journal::create(path, kConfig, 7); }), path, "already exists");
  EXPECT_EQ(read_bytes(path), bytes);
  EXPECT_FALSE(fs::exists(path + "-wal"));

  // Nor an existing journal.
  const std::string journal = file("run.orni");
  {
    Journal j = Journal::create(journal, kConfig, 7);
    j.add_generation(plain_generation(0, 0, 3));
  }
  const std::string before = read_bytes(journal);
  expect_message(journal_error([&] { Journal::create(journal, {}, 8); }), journal,
                 "already exists");
  EXPECT_EQ(read_bytes(journal), before);
  EXPECT_EQ(Journal::open(journal).seed(), 7u);

  // Nor an empty file or a dangling symlink.
  const std::string empty = file("empty");
  write_bytes(empty, "");
  expect_message(journal_error([&] { Journal::create(empty, {}, 1); }), empty, "already exists");
  EXPECT_EQ(fs::file_size(empty), 0u);
  const std::string link = file("link");
  fs::create_symlink(file("nowhere"), link);
  expect_message(journal_error([&] { Journal::create(link, {}, 1); }), link, "already exists");
  EXPECT_FALSE(fs::exists(file("nowhere")));
}

// After a crash the WAL outlives its journal if only the journal is deleted; SQLite would
// replay it into a new file of the same name.
TEST_F(JournalTest, CreateRefusesALeftoverWal) {
  const std::string path = file("run.orni");
  write_bytes(path + "-wal", "old frames");
  expect_message(journal_error([&] { Journal::create(path, {}, 1); }), path, path + "-wal exists");
  EXPECT_FALSE(fs::exists(path));
  EXPECT_EQ(read_bytes(path + "-wal"), "old frames");
  fs::remove(path + "-wal");
  write_bytes(path + "-journal", "old journal");
  expect_message(journal_error([&] { Journal::create(path, {}, 1); }), path,
                 path + "-journal exists");
  EXPECT_FALSE(fs::exists(path));
}

TEST_F(JournalTest, CreateInAMissingDirectoryFails) {
  const std::string path = file("no/such/dir/run.orni");
  expect_message(journal_error([&] { Journal::create(path, {}, 1); }), path, "cannot create");
}

// ---- open refuses ---------------------------------------------------------------------------

// Both opens refuse `path` with `what`, and the file's bytes stay as they were.
void expect_refused(const std::string& path, const std::string& what) {
  const bool existed = fs::exists(path);
  const bool regular = fs::is_regular_file(path);
  const std::string before = regular ? read_bytes(path) : "";
  {
    SCOPED_TRACE("open");
    expect_message(journal_error([&] { Journal::open(path); }), path, what);
  }
  {
    SCOPED_TRACE("open_read_only");
    expect_message(journal_error([&] { Journal::open_read_only(path); }), path, what);
  }
  ASSERT_EQ(fs::exists(path), existed);
  if (regular) {
    EXPECT_EQ(read_bytes(path), before) << "the refused file was modified";
  }
}

TEST_F(JournalTest, OpenRefusesAMissingFile) {
  expect_refused(file("missing.orni"), "does not exist");
  EXPECT_FALSE(fs::exists(file("missing.orni")));
}

TEST_F(JournalTest, OpenRefusesATextFile) {
  const std::string path = file("hello.txt");
  write_bytes(path, "hello");
  expect_refused(path, "is not an Orni journal (not a SQLite database)");
  // Also a longer text file, longer than a SQLite header.
  write_bytes(path, std::string(10000, 'h'));
  expect_refused(path, "is not an Orni journal (not a SQLite database)");
}

TEST_F(JournalTest, OpenRefusesADirectory) {
  expect_refused(dir_.string(), "is not a regular file");
}

TEST_F(JournalTest, OpenRefusesAnotherApplicationsDatabase) {
  const std::string other = file("other.db");
  raw_exec(other,
           "PRAGMA application_id = 305419896; CREATE TABLE t(x); INSERT INTO t VALUES (1);");
  expect_refused(other, "is not an Orni journal");
  const std::string plain = file("plain.db");  // application_id 0
  raw_exec(plain, "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);");
  expect_refused(plain, "is not an Orni journal");
  const std::string empty = file("empty.db");  // SQLite takes an empty file as an empty database
  write_bytes(empty, "");
  expect_refused(empty, "is not an Orni journal");
}

TEST_F(JournalTest, OpenRefusesAnotherSchemaVersion) {
  const std::string path = file("run.orni");
  {
    Journal j = Journal::create(path, kConfig, 3);
    j.add_generation(plain_generation(0, 0, 4));
  }
  raw_exec(path, "PRAGMA user_version = 99;");
  expect_refused(path, "was written with journal schema 99; this orni reads schema 3");
}

// Schema 2 (metrics as k=v text, samples without measured positions): refused, naming it.
TEST_F(JournalTest, ASchemaTwoJournalIsRefusedNamingItsVersion) {
  const std::string path = file("run.orni");
  {
    Journal j = Journal::create(path, kConfig, 3);
    j.add_generation(plain_generation(0, 0, 4));
  }
  raw_exec(path, "PRAGMA user_version = 2;");
  expect_refused(path, "was written with journal schema 2 (metrics as k=v text, trial samples "
                       "without the measured servo positions); this orni reads schema 3 only");
}

// individuals.metrics is one JSON object in the evaluator's order; NaN and the infinities
// (which JSON lacks) are strings, and everything reads back bit for bit.
TEST_F(JournalTest, MetricsAreAJsonObject) {
  const std::string path = file("run.orni");
  const Result r = result(1.5, true,
                          {{"lift_N", 0.1}, {"a;b=c", -0.0}, {"nan_m", std::nan("")},
                           {"big", 1e300}, {"minus_inf", -HUGE_VAL}, {"third", 1.0 / 3}});
  {
    Journal j = Journal::create(path, {}, 1);
    j.add_generation(std::vector<Individual>{make(0, 0, 0, {0.5})});
    const std::vector<std::pair<std::int64_t, Result>> rs = {{0, r}};
    j.record_results(rs, 0);
  }
  EXPECT_EQ(raw_query(path, "SELECT metrics FROM individuals WHERE id = 0"),
            "{\"lift_N\":0.1,\"a;b=c\":-0.0,\"nan_m\":\"nan\",\"big\":1e+300,"
            "\"minus_inf\":\"-inf\",\"third\":0.3333333333333333}");
  expect_same_result(*Journal::open(path).generation(0).at(0).result, r);
}

TEST_F(JournalTest, OpenRefusesACorruptJournal) {
  const std::string path = file("run.orni");
  {
    Journal j = Journal::create(path, kConfig, 3);
    // Enough rows for many pages.
    std::vector<Individual> g;
    for (int i = 0; i < 300; ++i) {
      std::vector<double> genes;
      for (int k = 0; k < 20; ++k) genes.push_back(std::sin(i * 20 + k));
      g.push_back(make(i, 0, i, genes));
    }
    j.add_generation(g);
  }
  ASSERT_FALSE(fs::exists(path + "-wal")) << "closing should have checkpointed the WAL";
  std::string bytes = read_bytes(path);
  const std::size_t page = 4096;
  ASSERT_GE(bytes.size(), 10 * page);
  const std::size_t at = (bytes.size() / page / 2) * page;  // a whole page in the middle
  std::mt19937 rng(12345);
  for (std::size_t i = 0; i < page; ++i) bytes[at + i] = static_cast<char>(rng() & 0xff);
  write_bytes(path, bytes);
  expect_refused(path, "is corrupt");
}

TEST_F(JournalTest, OpenRefusesAJournalWithoutSeed) {
  const std::string path = file("run.orni");
  { Journal::create(path, kConfig, 3); }
  raw_exec(path, "DELETE FROM meta WHERE key = 'seed';");
  expect_refused(path, "is corrupt: it has no seed");
}

// ---- record_results -------------------------------------------------------------------------

TEST_F(JournalTest, RecordResultsTwiceKeepsTheFirst) {
  const std::string path = file("run.orni");
  Journal j = Journal::create(path, {}, 1);
  j.add_generation(plain_generation(0, 0, 3));
  const std::vector<std::pair<std::int64_t, Result>> first = {{0, result(1.5)}};
  j.record_results(first, 1);
  const std::vector<std::pair<std::int64_t, Result>> again = {{0, result(9.5)}};
  expect_message(journal_error([&] { j.record_results(again, 100); }), path,
                 "individual 0 already has a result");
  EXPECT_EQ(j.generation(0).at(0).result->fitness, 1.5);
  EXPECT_EQ(j.evaluations(), 1);

  // The same id twice in one batch is refused too, and nothing of that batch stays.
  const std::vector<std::pair<std::int64_t, Result>> twice = {{1, result(2)}, {1, result(3)}};
  expect_message(journal_error([&] { j.record_results(twice, 100); }), path,
                 "individual 1 already has a result");
  EXPECT_FALSE(j.generation(0).at(1).result.has_value());
  EXPECT_EQ(j.evaluations(), 1);

  // And nothing counted twice in the generation's time.
  const std::vector<std::pair<std::int64_t, Result>> rest = {{1, result(2)}, {2, result(3)}};
  j.record_results(rest, 2);
  j.complete_generation(0);
  EXPECT_EQ(j.summaries().at(0).wall_s, 3.0);
  EXPECT_EQ(j.evaluations(), 3);
}

TEST_F(JournalTest, RecordResultsBatchWithABadIdStoresNothing) {
  const std::string path = file("run.orni");
  Journal j = Journal::create(path, {}, 1);
  j.add_generation(plain_generation(0, 0, 4));
  const std::vector<std::pair<std::int64_t, Result>> bad = {
      {0, result(1)}, {1, result(2)}, {99, result(3)}, {2, result(4)}};
  expect_message(journal_error([&] { j.record_results(bad, 10); }), path,
                 "individual 99 does not exist");
  for (const auto& ind : j.generation(0)) EXPECT_FALSE(ind.result.has_value()) << ind.id;
  EXPECT_EQ(j.evaluations(), 0);

  // Still usable, and the refused batch's time was not added.
  const std::vector<std::pair<std::int64_t, Result>> good = {
      {0, result(1)}, {1, result(2)}, {2, result(3)}, {3, result(4)}};
  j.record_results(good, 0.5);
  j.complete_generation(0);
  EXPECT_EQ(j.summaries().at(0).wall_s, 0.5);
}

TEST_F(JournalTest, RecordResultsRefusesInheritedAndMixedGenerations) {
  const std::string path = file("run.orni");
  Journal j = Journal::create(path, {}, 1);
  j.add_generation(plain_generation(0, 0, 2));
  const std::vector<std::pair<std::int64_t, Result>> g0 = {{0, result(1)}, {1, result(2)}};
  j.record_results(g0, 1);
  j.complete_generation(0);
  std::vector<Individual> g1 = plain_generation(1, 2, 2);
  g1[0].inherited = true;
  g1[0].origin = Origin::survivor;
  g1[0].parent_a = 1;
  g1[0].result = result(2);
  j.add_generation(g1);
  const std::vector<std::pair<std::int64_t, Result>> inherited = {{2, result(5)}};
  expect_message(journal_error([&] { j.record_results(inherited, 1); }), path,
                 "individual 2 has an inherited result");
  EXPECT_EQ(j.generation(1).at(0).result->fitness, 2.0);

  j.add_generation(plain_generation(2, 4, 1));
  const std::vector<std::pair<std::int64_t, Result>> mixed = {{3, result(1)}, {4, result(1)}};
  expect_message(journal_error([&] { j.record_results(mixed, 1); }), path, "mixes generations");
  EXPECT_FALSE(j.generation(1).at(1).result.has_value());

  const std::vector<std::pair<std::int64_t, Result>> none;
  j.record_results(none, 0);  // nothing to do
  const std::vector<std::pair<std::int64_t, Result>> one = {{3, result(1)}};
  expect_message(journal_error([&] { j.record_results(one, -1); }), path, "wall time");
  EXPECT_EQ(j.evaluations(), 2);
}

// ---- add_generation -------------------------------------------------------------------------

TEST_F(JournalTest, AddGenerationWithADuplicateStoresNothing) {
  const std::string path = file("run.orni");
  Journal j = Journal::create(path, {}, 1);
  j.add_generation(plain_generation(0, 0, 3));

  // Duplicate (generation, slot) inside the batch: the first individual would be fine.
  std::vector<Individual> dup_slot = plain_generation(1, 3, 3);
  dup_slot[2].slot = 0;
  expect_message(journal_error([&] { j.add_generation(dup_slot); }), path, "UNIQUE constraint");
  EXPECT_EQ(j.last_generation(), 0);
  EXPECT_TRUE(j.generation(1).empty());
  EXPECT_EQ(j.next_id(), 3);

  // An id that is already stored (in generation 0).
  std::vector<Individual> dup_id = plain_generation(1, 3, 3);
  dup_id[2].id = 1;
  expect_message(journal_error([&] { j.add_generation(dup_id); }), path, "individual 1");
  EXPECT_EQ(j.last_generation(), 0);
  EXPECT_TRUE(j.generation(1).empty());
  EXPECT_EQ(j.generation(0).size(), 3u);

  // A generation that is already stored.
  expect_message(journal_error([&] { j.add_generation(plain_generation(0, 10, 2)); }), path,
                 "generation 0: it is already stored");
  EXPECT_EQ(j.generation(0).size(), 3u);
  EXPECT_EQ(j.next_id(), 3);

  // Mixed generations, empty, and a non-inherited result are refused before anything is written.
  std::vector<Individual> mixed = plain_generation(1, 3, 2);
  mixed[1].generation = 2;
  expect_message(journal_error([&] { j.add_generation(mixed); }), path, "is of generation 2");
  expect_message(journal_error([&] { j.add_generation(std::vector<Individual>{}); }), path,
                 "empty generation");
  std::vector<Individual> with_result = plain_generation(1, 3, 2);
  with_result[0].result = result(1);
  expect_message(journal_error([&] { j.add_generation(with_result); }), path, "not inherited");
  std::vector<Individual> inherited_without = plain_generation(1, 3, 2);
  inherited_without[0].inherited = true;
  expect_message(journal_error([&] { j.add_generation(inherited_without); }), path,
                 "inherited but has no result");
  EXPECT_EQ(j.last_generation(), 0);

  // After all that, a proper generation 1 goes in.
  j.add_generation(plain_generation(1, 3, 3));
  EXPECT_EQ(j.generation(1).size(), 3u);
  EXPECT_EQ(j.next_id(), 6);
}

// ---- complete_generation --------------------------------------------------------------------

TEST_F(JournalTest, CompleteGenerationNeedsEveryResult) {
  const std::string path = file("run.orni");
  Journal j = Journal::create(path, {}, 1);
  j.add_generation(plain_generation(0, 0, 3));
  const std::vector<std::pair<std::int64_t, Result>> some = {{0, result(1)}, {2, result(2)}};
  j.record_results(some, 1);
  expect_message(journal_error([&] { j.complete_generation(0); }), path,
                 "1 individual has no result (first: individual 1)");
  EXPECT_FALSE(j.generation_complete(0));
  EXPECT_TRUE(j.summaries().empty());
  expect_message(journal_error([&] { j.complete_generation(5); }), path,
                 "generation 5: it is not stored");

  const std::vector<std::pair<std::int64_t, Result>> rest = {{1, result(3)}};
  j.record_results(rest, 1);
  j.complete_generation(0);
  EXPECT_TRUE(j.generation_complete(0));
  EXPECT_EQ(j.summaries().size(), 1u);
}

// ---- meta, read-only, moves -----------------------------------------------------------------

TEST_F(JournalTest, MetaSetsAndReplaces) {
  const std::string path = file("run.orni");
  Journal j = Journal::create(path, {}, 42);
  EXPECT_EQ(j.meta("status"), std::nullopt);
  j.set_meta("status", "running");
  EXPECT_EQ(j.meta("status"), "running");
  j.set_meta("status", "stopped");
  EXPECT_EQ(j.meta("status"), "stopped");
  j.set_meta("empty", "");
  EXPECT_EQ(j.meta("empty"), "");
  expect_message(journal_error([&] { j.set_meta("seed", "1"); }), path, "reserved");
  EXPECT_EQ(j.seed(), 42u);
}

TEST_F(JournalTest, ReadOnlyOpenCannotWrite) {
  const std::string path = file("run.orni");
  {
    Journal j = Journal::create(path, kConfig, 5);
    j.add_generation(plain_generation(0, 0, 2));
    j.set_meta("status", "running");
  }
  Journal ro = Journal::open_read_only(path);
  EXPECT_EQ(ro.seed(), 5u);
  EXPECT_EQ(ro.generation(0).size(), 2u);
  expect_message(journal_error([&] { ro.set_meta("status", "stopped"); }), path, "status");
  const std::vector<std::pair<std::int64_t, Result>> rs = {{0, result(1)}};
  journal_error([&] { ro.record_results(rs, 1); });
  journal_error([&] { ro.add_generation(plain_generation(1, 2, 2)); });
  journal_error([&] { ro.complete_generation(0); });
  EXPECT_EQ(ro.meta("status"), "running");
  EXPECT_EQ(ro.evaluations(), 0);
  EXPECT_EQ(ro.last_generation(), 0);
}

TEST_F(JournalTest, ReaderSeesWhatAWriterCommits) {
  const std::string path = file("run.orni");
  Journal w = Journal::create(path, {}, 5);
  w.add_generation(plain_generation(0, 0, 2));
  const Journal r = Journal::open_read_only(path);
  EXPECT_EQ(r.evaluations(), 0);
  const std::vector<std::pair<std::int64_t, Result>> rs = {{0, result(1)}};
  w.record_results(rs, 1);
  EXPECT_EQ(r.evaluations(), 1);
}

TEST_F(JournalTest, MovesTransferTheConnection) {
  const std::string a = file("a.orni");
  const std::string b = file("b.orni");
  Journal ja = Journal::create(a, {}, 1);
  Journal moved(std::move(ja));
  EXPECT_EQ(moved.path(), a);
  EXPECT_EQ(moved.seed(), 1u);
  EXPECT_TRUE(fs::exists(a + "-wal"));

  Journal jb = Journal::create(b, {}, 2);
  moved = std::move(jb);  // closes a (and so checkpoints and removes its WAL)
  EXPECT_EQ(moved.path(), b);
  EXPECT_EQ(moved.seed(), 2u);
  EXPECT_FALSE(fs::exists(a + "-wal"));
  EXPECT_EQ(Journal::open(a).seed(), 1u);
}

// ---- Durability -----------------------------------------------------------------------------

// The result a kill test stores for individual `id`.
Result kill_result(std::int64_t id) {
  const double x = static_cast<double>(id);
  return result(std::sqrt(x) / 3.0, id % 7 != 0, {{"x (m)", 1.0 / (x + 3.0)}});
}

TEST_F(JournalTest, SurvivesSigkillAfterCommit) {
  const std::string path = file("run.orni");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    try {
      Journal j = Journal::create(path, kConfig, kMaxSeed);
      j.add_generation(plain_generation(0, 0, 6));
      std::vector<std::pair<std::int64_t, Result>> rs;
      for (std::int64_t id = 0; id < 4; ++id) rs.emplace_back(id, kill_result(id));
      j.record_results(rs, 0.75);
      j.set_meta("status", "running");
      ::kill(::getpid(), SIGKILL);  // no destructor, no checkpoint
    } catch (...) {
    }
    ::_exit(3);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << WEXITSTATUS(status);
  EXPECT_EQ(WTERMSIG(status), SIGKILL);
  EXPECT_TRUE(fs::exists(path + "-wal")) << "the kill should leave an uncheckpointed WAL";

  Journal j = Journal::open(path);
  EXPECT_EQ(j.seed(), kMaxSeed);
  EXPECT_EQ(j.config(), kConfig);
  EXPECT_EQ(j.meta("status"), "running");
  EXPECT_EQ(j.evaluations(), 4);
  const auto g = j.generation(0);
  ASSERT_EQ(g.size(), 6u);
  const auto want = plain_generation(0, 0, 6);
  for (std::size_t i = 0; i < g.size(); ++i) {
    Individual w = want[i];
    if (i < 4) w.result = kill_result(static_cast<std::int64_t>(i));
    expect_same(g[i], w);
  }
  // The run goes on from there.
  const std::vector<std::pair<std::int64_t, Result>> rest = {{4, kill_result(4)},
                                                             {5, kill_result(5)}};
  j.record_results(rest, 0.25);
  j.complete_generation(0);
  EXPECT_EQ(j.summaries().at(0).wall_s, 1.0);
}

// The child reports each committed batch through a pipe; the parent lets a random number of
// batches go by, then kills it at a random moment of the next one (often inside a commit).
TEST_F(JournalTest, SigkillAtARandomPointLeavesWholeBatches) {
  constexpr int kPopulation = 150;
  constexpr int kBatch = 3;
  constexpr int kBatches = kPopulation / kBatch;
  const unsigned seed = std::random_device{}();
  SCOPED_TRACE("random seed " + std::to_string(seed));
  std::mt19937 rng(seed);
  for (int round = 0; round < 4; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    const std::string path = file("run" + std::to_string(round) + ".orni");
    int pipefd[2];
    ASSERT_EQ(::pipe(pipefd), 0);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      ::close(pipefd[0]);
      try {
        Journal j = Journal::create(path, kConfig, seed);
        j.add_generation(plain_generation(0, 0, kPopulation));
        const char tick = 'b';
        if (::write(pipefd[1], &tick, 1) != 1) ::_exit(4);
        for (std::int64_t at = 0; at < kPopulation; at += kBatch) {
          std::vector<std::pair<std::int64_t, Result>> rs;
          for (std::int64_t id = at; id < at + kBatch; ++id) rs.emplace_back(id, kill_result(id));
          j.record_results(rs, 0.25);
          if (::write(pipefd[1], &tick, 1) != 1) ::_exit(4);
        }
        for (;;) ::pause();  // finished before the kill: wait for it
      } catch (...) {
      }
      ::_exit(3);
    }
    ::close(pipefd[1]);
    // Ticks: one when the generation is stored, then one per committed batch.
    const int wait_batches = static_cast<int>(rng() % kBatches);
    using clock = std::chrono::steady_clock;
    auto last = clock::now();
    auto interval = std::chrono::microseconds(10000);
    bool ok = true;
    for (int seen = 0; seen <= wait_batches && ok; ++seen) {
      char tick = 0;
      ok = ::read(pipefd[0], &tick, 1) == 1;
      const auto now = clock::now();
      if (seen > 0) {
        interval = std::chrono::duration_cast<std::chrono::microseconds>(now - last);
      }
      last = now;
    }
    const auto delay = std::chrono::microseconds(rng() % (interval.count() + 1));
    std::this_thread::sleep_for(delay);
    ::kill(pid, SIGKILL);
    ::close(pipefd[0]);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    ASSERT_TRUE(ok) << "child failed before batch " << wait_batches;
    ASSERT_TRUE(WIFSIGNALED(status));

    EXPECT_EQ(raw_query(path, "PRAGMA quick_check"), "ok");
    Journal j = Journal::open(path);
    const std::int64_t n = j.evaluations();
    std::cout << "[          ] round " << round << ": killed " << delay.count()
              << " us after batch " << wait_batches << " (batches take ~" << interval.count()
              << " us): " << n / kBatch << " of " << kBatches << " batches stored\n";
    EXPECT_EQ(n % kBatch, 0) << n << " results";
    EXPECT_GE(n / kBatch, wait_batches);
    // The results are exactly the first n ids, each as recorded.
    const auto g = j.generation(0);
    ASSERT_EQ(g.size(), static_cast<std::size_t>(kPopulation));
    for (const auto& ind : g) {
      ASSERT_EQ(ind.result.has_value(), ind.id < n) << "individual " << ind.id;
      if (ind.result) expect_same_result(*ind.result, kill_result(ind.id));
    }
    // Resume: the rest goes in, and the time is that of whole batches.
    for (std::int64_t at = n; at < kPopulation; at += kBatch) {
      std::vector<std::pair<std::int64_t, Result>> rs;
      for (std::int64_t id = at; id < at + kBatch; ++id) rs.emplace_back(id, kill_result(id));
      j.record_results(rs, 0.25);
    }
    j.complete_generation(0);
    EXPECT_EQ(j.summaries().at(0).wall_s, 0.25 * kBatches);
    EXPECT_EQ(j.evaluations(), kPopulation);
  }
}

}  // namespace
}  // namespace orni::evolve

namespace orni::evolve {
namespace {

TEST_F(JournalTest, AttemptsAreKeptEachWithItsBlobs) {
  const std::string path = file("run.orni");
  {
    Journal j = Journal::create(path, {}, 1);
    EXPECT_TRUE(j.attempts().empty());  // no table yet: nothing, no error
    j.add_generation(plain_generation(0, 0, 2));
    AttemptRecord t;
    t.individual = 1;
    t.attempt = 1;
    t.outcome = "aborted";
    t.reason = "fault over_force (axis 2, 12000 mN)";
    t.started_utc = "2026-12-13T23:59:00Z";
    t.duration_s = 2.5;
    t.summary_json = "{\"mean_fz_N\": 0.1}";
    t.input = std::string("\x00\x01\xff\x00", 4);  // binary, with NULs
    t.output = std::string(1000, '\0');
    j.add_attempt(t);
    t.attempt = 2;
    t.outcome = "scored";
    t.reason = "";
    j.add_attempt(t);
    // The same attempt twice is refused: nothing is measured twice by accident.
    EXPECT_THROW(j.add_attempt(t), JournalError);
    AttemptRecord nobody = t;
    nobody.individual = 99;
    nobody.attempt = 1;
    expect_message(journal_error([&] { j.add_attempt(nobody); }), path,
                   "cannot record an attempt: individual 99 does not exist");
  }
  const Journal r = Journal::open_read_only(path);
  const auto all = r.attempts();
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].outcome, "aborted");
  EXPECT_EQ(all[0].reason, "fault over_force (axis 2, 12000 mN)");
  EXPECT_EQ(all[0].input, std::string("\x00\x01\xff\x00", 4));
  EXPECT_EQ(all[0].output.size(), 1000u);
  EXPECT_EQ(all[1].attempt, 2);
  EXPECT_EQ(r.attempts(1).size(), 2u);
  EXPECT_TRUE(r.attempts(0).empty());
}

}  // namespace
}  // namespace orni::evolve
