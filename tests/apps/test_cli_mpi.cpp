// `mpirun -np 3 orni evolve --mpi` as a user runs it: the journal equals a threaded run's bit for
// bit; a worker that dies stops rank 0 with one line and the run resumes (threaded or MPI) to
// the uninterrupted result; --mpi outside mpirun and bad flags are one-line usage errors.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "tests/apps/run_helpers.hpp"

namespace {

namespace fs = std::filesystem;

using Env = std::vector<std::pair<std::string, std::string>>;

using orni::test::slurp;
using orni::test::without_wall_time;

int count_lines_with(const std::string& text, const std::string& what) {
  int n = 0;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) n += line.find(what) != std::string::npos;
  return n;
}

// Every row of a query, every column as text; REAL columns as their 64 bits in hex, so two
// journals compare equal only when every double is the same double.
std::vector<std::string> rows(const fs::path& db, const char* sql) {
  sqlite3* h = nullptr;
  std::vector<std::string> out;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "cannot open " << db;
    sqlite3_close(h);
    return out;
  }
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(h, sql, -1, &st, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << sqlite3_errmsg(h);
    sqlite3_close(h);
    return out;
  }
  while (sqlite3_step(st) == SQLITE_ROW) {
    std::string row;
    for (int c = 0; c < sqlite3_column_count(st); ++c) {
      switch (sqlite3_column_type(st, c)) {
        case SQLITE_NULL:
          row += "NULL";
          break;
        case SQLITE_INTEGER:
          row += std::to_string(sqlite3_column_int64(st, c));
          break;
        case SQLITE_FLOAT: {
          const double v = sqlite3_column_double(st, c);
          std::uint64_t bits = 0;
          std::memcpy(&bits, &v, sizeof bits);
          char hex[24];
          std::snprintf(hex, sizeof hex, "f%016llx", static_cast<unsigned long long>(bits));
          row += hex;
          break;
        }
        default:
          row += reinterpret_cast<const char*>(sqlite3_column_text(st, c));
      }
      row += '|';
    }
    out.push_back(row);
  }
  sqlite3_finalize(st);
  sqlite3_close(h);
  return out;
}

const char* kIndividuals =
    "SELECT id, generation, slot, genes, origin, parent_a, parent_b, inherited, fitness, ok, "
    "outcome, reason, metrics FROM individuals ORDER BY id";
const char* kGenerations =
    "SELECT generation, complete, evaluated, failed, best, mean, median, worst FROM generations "
    "ORDER BY generation";

// The two runs' journals hold the same individuals and generations, bit for bit.
void expect_same_run(const fs::path& a, const fs::path& b) {
  const auto ia = rows(a / "run.db", kIndividuals);
  const auto ib = rows(b / "run.db", kIndividuals);
  EXPECT_FALSE(ia.empty());
  ASSERT_EQ(ia.size(), ib.size());
  for (std::size_t i = 0; i < ia.size(); ++i) ASSERT_EQ(ia[i], ib[i]) << "individual row " << i;
  EXPECT_EQ(rows(a / "run.db", kGenerations), rows(b / "run.db", kGenerations));
  EXPECT_EQ(without_wall_time(slurp(a / "generations.csv")),
            without_wall_time(slurp(b / "generations.csv")));
  EXPECT_EQ(slurp(a / "best.json"), slurp(b / "best.json"));
}

int complete_generations(const fs::path& run) {
  const auto r = rows(run / "run.db", "SELECT count(*) FROM generations WHERE complete = 1");
  return r.empty() ? -1 : std::stoi(r.front());
}

const std::vector<std::string>& kSmall = orni::test::kSmallRun;

class MpiCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_mpi_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Runs `program args` with `env` added, stdout/stderr to files in dir_; the exit status.
  int run(const std::string& program, std::vector<std::string> args, const Env& env = {},
          const std::string& tag = "run") const {
    const pid_t pid = fork();
    if (pid == 0) {
      const std::string out = (dir_ / (tag + ".out")).string();
      const std::string err = (dir_ / (tag + ".err")).string();
      if (!freopen(out.c_str(), "w", stdout) || !freopen(err.c_str(), "w", stderr)) _exit(99);
      for (const auto& [k, v] : env) setenv(k.c_str(), v.c_str(), 1);
      std::vector<char*> argv;
      std::string bin = program;
      argv.push_back(bin.data());
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(bin.c_str(), argv.data());
      _exit(98);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    return WIFSIGNALED(status) ? 128 + WTERMSIG(status) : -1;
  }
  int orni(std::vector<std::string> args, const std::string& tag = "run") const {
    return run(ORNI_BINARY, std::move(args), {}, tag);
  }
  // mpirun -np 3 orni args (as root here, on 2 cores).
  int mpirun(std::vector<std::string> args, const Env& env = {},
             const std::string& tag = "run") const {
    std::vector<std::string> a = {
        "--allow-run-as-root", "--oversubscribe", "-q", "-np", "3", ORNI_BINARY};
    a.insert(a.end(), args.begin(), args.end());
    return run(ORNI_MPIEXEC, a, env, tag);
  }
  std::string err(const std::string& tag = "run") const { return slurp(dir_ / (tag + ".err")); }
  std::vector<std::string> small(const fs::path& out, std::vector<std::string> extra) const {
    std::vector<std::string> a = {"evolve"};
    a.insert(a.end(), kSmall.begin(), kSmall.end());
    a.insert(a.end(), extra.begin(), extra.end());
    a.push_back("--out");
    a.push_back(out.string());
    return a;
  }

  fs::path dir_;
};

TEST_F(MpiCli, ThreeRanksGiveTheThreadedRunBitForBit) {
  ASSERT_EQ(orni(small(dir_ / "threads", {"--threads", "2"})), 0) << err();
  ASSERT_EQ(mpirun(small(dir_ / "mpi", {"--mpi", "--threads", "1"})), 0) << err();
  EXPECT_NE(err().find("2 MPI workers"), std::string::npos) << err();
  EXPECT_NE(err().find("orni: MPI: "), std::string::npos) << err();
  expect_same_run(dir_ / "threads", dir_ / "mpi");
  // Other batch sizes and threads per worker change nothing either.
  ASSERT_EQ(mpirun(small(dir_ / "mpi2", {"--mpi", "--threads", "2", "--batch", "3"})), 0) << err();
  expect_same_run(dir_ / "threads", dir_ / "mpi2");
}

TEST_F(MpiCli, ADeadWorkerStopsRank0WithOneLineAndTheRunResumes) {
  ASSERT_EQ(orni(small(dir_ / "ref", {"--threads", "2"})), 0) << err();
  // Worker 2 leaves with _exit(1) when its third batch arrives; mpirun is told to let rank 0
  // live (by default it would end the whole job itself: the next test).
  const Env env = {{"ORNI_TEST_MPI_WORKER_EXIT", "2:2"},
                   {"OMPI_MCA_orte_abort_on_non_zero_status", "0"}};
  const int rc = mpirun(small(dir_ / "k", {"--mpi", "--threads", "1", "--mpi-timeout", "3"}), env);
  EXPECT_NE(rc, 0);
  const std::string e = err();
  EXPECT_NE(e.find("\norni: MPI worker 2 died (on "), std::string::npos) << e;
  EXPECT_EQ(count_lines_with(e, "died"), 1) << e;
  EXPECT_NE(e.find("continue with orni evolve --resume " + (dir_ / "k" / "run.db").string()),
            std::string::npos)
      << e;
  EXPECT_EQ(rows(dir_ / "k" / "run.db", "SELECT value FROM meta WHERE key = 'status'"),
            std::vector<std::string>{"stopped|"});
  EXPECT_FALSE(fs::exists(dir_ / "k" / "best.json"));
  EXPECT_LT(complete_generations(dir_ / "k"), 5);
  // Resumed with threads, it ends where the uninterrupted run ended.
  ASSERT_EQ(orni({"evolve", "--resume", (dir_ / "k" / "run.db").string(), "--threads", "2"}), 0)
      << err();
  expect_same_run(dir_ / "ref", dir_ / "k");
}

TEST_F(MpiCli, UnderDefaultMpirunSettingsRank0SaysTheJobWasEndedAndTheRunResumesOnMpi) {
  ASSERT_EQ(orni(small(dir_ / "ref", {"--threads", "2"})), 0) << err();
  const int rc = mpirun(small(dir_ / "k", {"--mpi", "--threads", "1"}),
                        {{"ORNI_TEST_MPI_WORKER_EXIT", "2:2"}});
  EXPECT_NE(rc, 0);
  const std::string e = err();
  EXPECT_NE(e.find("orni: terminated by SIGTERM"), std::string::npos) << e;
  EXPECT_NE(e.find("--resume " + (dir_ / "k" / "run.db").string()), std::string::npos) << e;
  EXPECT_LT(complete_generations(dir_ / "k"), 5);
  ASSERT_EQ(
      mpirun({"evolve", "--resume", (dir_ / "k" / "run.db").string(), "--mpi", "--threads", "1"}),
      0)
      << err();
  expect_same_run(dir_ / "ref", dir_ / "k");
}

TEST_F(MpiCli, MpiWithoutMpirunAndBadFlagsAreOneLineUsageErrors) {
  EXPECT_EQ(orni(small(dir_ / "a", {"--mpi"})), 2);
  EXPECT_NE(err().find("orni: --mpi needs 2 or more MPI processes"), std::string::npos) << err();
  EXPECT_EQ(count_lines_with(err(), ""), 1) << err();
  EXPECT_FALSE(fs::exists(dir_ / "a" / "run.db"));

  EXPECT_EQ(orni(small(dir_ / "b", {"--mpi-timeout", "5"})), 2);
  EXPECT_NE(err().find("--mpi-timeout requires --mpi"), std::string::npos) << err();

  // The rig has one stand: nothing to spread.
  EXPECT_EQ(orni(small(dir_ / "r", {"--mpi", "--backend", "rig", "--link", "loopback"})), 2);
  EXPECT_NE(err().find("orni: --mpi spreads simulations over processes; a rig run has one stand"),
            std::string::npos)
      << err();
  EXPECT_FALSE(fs::exists(dir_ / "r"));

  // Every rank parses the same bad line; one says so.
  EXPECT_EQ(mpirun(small(dir_ / "c", {"--mpi", "--bogus"})), 2);
  EXPECT_EQ(count_lines_with(err(), "orni: "), 1) << err();

  // Rank 0 slower than the others (a loaded machine): its line still arrives. A worker that
  // failed on the bad line would have mpirun kill rank 0 before it prints.
  std::string line = "if [ \"$OMPI_COMM_WORLD_RANK\" = 0 ]; then sleep 1; fi; exec " +
                     std::string(ORNI_BINARY);
  for (const std::string& a : small(dir_ / "slow", {"--mpi", "--bogus"})) line += " '" + a + "'";
  EXPECT_EQ(run(ORNI_MPIEXEC, {"--allow-run-as-root", "--oversubscribe", "-q", "-np", "3",
                               "/bin/sh", "-c", line}),
            2);
  EXPECT_EQ(count_lines_with(err(), "orni: "), 1) << err();
  EXPECT_NE(err().find("orni: The following argument was not expected: --bogus"),
            std::string::npos)
      << err();

  // Rank 0's refusal ends the workers too, and mpirun fails with rank 0's status.
  ASSERT_EQ(mpirun(small(dir_ / "d", {"--mpi", "--threads", "1"})), 0) << err();
  EXPECT_EQ(mpirun(small(dir_ / "d", {"--mpi", "--threads", "1"})), 2);
  EXPECT_NE(err().find("exists: continue it with --resume"), std::string::npos) << err();
  EXPECT_EQ(mpirun({"evolve", "--resume", (dir_ / "missing.db").string(), "--mpi"}), 2);
  EXPECT_EQ(count_lines_with(err(), "orni: "), 1) << err();
}

}  // namespace

namespace {

// `mpirun -np 3 orni repertoire build --mpi`: two workers build the threaded repertoire, byte for
// byte, journal included; resumed threaded after a worker dies, the same again.
const std::vector<std::string> kSmallRepertoire = {
    "repertoire", "build", "--preset", "direct-sine", "--set", "drive.mode=servo-table",
    "--set", "drive.policy=scale", "--set", "flight.score=stand", "--budget", "32",
    "--batch", "8", "--initial", "8", "--bins", "4,4,4", "--seed", "4"};

TEST_F(MpiCli, TwoWorkersBuildTheThreadedRepertoire) {
  auto build = [&](const fs::path& out, std::vector<std::string> extra) {
    auto a = kSmallRepertoire;
    a.insert(a.end(), {"--out", out.string()});
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  };
  ASSERT_EQ(orni(build(dir_ / "threads", {"--threads", "2"})), 0) << err();
  ASSERT_EQ(mpirun(build(dir_ / "mpi", {"--mpi", "--threads", "1"})), 0) << err();
  EXPECT_NE(err().find("2 MPI workers"), std::string::npos) << err();
  EXPECT_EQ(slurp(dir_ / "mpi" / "repertoire.json"), slurp(dir_ / "threads" / "repertoire.json"));
  EXPECT_EQ(rows(dir_ / "mpi" / "run.db", kIndividuals), rows(dir_ / "threads" / "run.db", kIndividuals));
  EXPECT_EQ(rows(dir_ / "mpi" / "run.db", kGenerations), rows(dir_ / "threads" / "run.db", kGenerations));

  // A worker that dies stops rank 0 with the resume line; resumed with threads, the same bytes.
  const Env env = {{"ORNI_TEST_MPI_WORKER_EXIT", "2:2"},
                   {"OMPI_MCA_orte_abort_on_non_zero_status", "0"}};
  EXPECT_NE(mpirun(build(dir_ / "k", {"--mpi", "--threads", "1", "--mpi-timeout", "3"}), env), 0);
  EXPECT_NE(err().find("continue with orni repertoire build --out " + (dir_ / "k").string() +
                       " --resume"),
            std::string::npos)
      << err();
  EXPECT_FALSE(fs::exists(dir_ / "k" / "repertoire.json"));
  ASSERT_EQ(orni({"repertoire", "build", "--out", (dir_ / "k").string(), "--resume"}), 0) << err();
  EXPECT_EQ(slurp(dir_ / "k" / "repertoire.json"), slurp(dir_ / "threads" / "repertoire.json"));
}

}  // namespace
