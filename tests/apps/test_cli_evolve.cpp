// `orni evolve`, `report` and `replay` as a user runs them, including Ctrl-C and SIGKILL.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "evolve/repertoire.hpp"
#include "tests/apps/run_helpers.hpp"

namespace {

namespace fs = std::filesystem;

using orni::test::eventually;
using orni::test::slurp;
using orni::test::without_wall_time;

// The small run, with two threads.
const std::vector<std::string> kSmall = [] {
  auto v = orni::test::kSmallRun;
  v.insert(v.end(), {"--threads", "2"});
  return v;
}();

class EvolveCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_evolve_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Starts orni with args, stdout/stderr to files in dir_; returns the pid.
  pid_t start(std::vector<std::string> args, const std::string& tag) const {
    const pid_t pid = fork();
    if (pid == 0) {
      const std::string out = (dir_ / (tag + ".out")).string();
      const std::string err = (dir_ / (tag + ".err")).string();
      if (!freopen(out.c_str(), "w", stdout) || !freopen(err.c_str(), "w", stderr)) _exit(99);
      std::vector<char*> argv;
      std::string bin = ORNI_BINARY;
      argv.push_back(bin.data());
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(bin.c_str(), argv.data());
      _exit(98);
    }
    return pid;
  }
  static int wait_for(pid_t pid) {
    int status = 0;
    waitpid(pid, &status, 0);
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    return WIFSIGNALED(status) ? 128 + WTERMSIG(status) : -1;
  }
  int run(std::vector<std::string> args, const std::string& tag = "run") const {
    return wait_for(start(std::move(args), tag));
  }
  std::string err(const std::string& tag = "run") const { return slurp(dir_ / (tag + ".err")); }
  std::vector<std::string> small(const fs::path& out) const {
    auto a = kSmall;
    a.insert(a.begin(), "evolve");
    a.push_back("--out");
    a.push_back(out.string());
    return a;
  }

  fs::path dir_;
};

TEST_F(EvolveCli, RunLeavesJournalCsvBestAndFigures) {
  ASSERT_EQ(run(small(dir_ / "a")), 0) << err();
  for (const char* f : {"run.db", "generations.csv", "best.json", "fitness.svg", "fitness.png",
                        "pattern.svg", "pattern.png", "actuators.svg", "actuators.png",
                        "strip.svg", "strip.png", "trace.csv"}) {
    EXPECT_TRUE(fs::exists(dir_ / "a" / f)) << f;
  }
  const std::string csv = slurp(dir_ / "a" / "generations.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 6);  // header + 5 generations
  const auto best = nlohmann::json::parse(slurp(dir_ / "a" / "best.json"));
  EXPECT_EQ(best["preset"], "direct-sine");
  EXPECT_EQ(best["genes"].size(), 7u);
  EXPECT_TRUE(best.contains("decoded"));
  EXPECT_TRUE(best["decoded"]["frequency_hz"].get<double>() > 0);
  // Not a terminal: one plain line per generation on stderr.
  EXPECT_NE(err().find("generation 5/5:"), std::string::npos) << err();
  EXPECT_EQ(err().find('\r'), std::string::npos);
}

TEST_F(EvolveCli, SameConfigAndSeedSameRunWhateverTheThreads) {
  ASSERT_EQ(run(small(dir_ / "a")), 0) << err();
  auto one = small(dir_ / "b");
  one[one.size() - 3] = "1";  // --threads 1
  ASSERT_EQ(run(one), 0) << err();
  EXPECT_EQ(without_wall_time(slurp(dir_ / "a" / "generations.csv")),
            without_wall_time(slurp(dir_ / "b" / "generations.csv")));
  const auto a = nlohmann::json::parse(slurp(dir_ / "a" / "best.json"));
  const auto b = nlohmann::json::parse(slurp(dir_ / "b" / "best.json"));
  EXPECT_EQ(a["genes"], b["genes"]);
  EXPECT_EQ(a["fitness"], b["fitness"]);
}

TEST_F(EvolveCli, ExistingJournalIsNeverOverwrittenAndBadJournalsAreRefused) {
  ASSERT_EQ(run(small(dir_ / "a")), 0) << err();
  const std::string before = slurp(dir_ / "a" / "run.db");
  EXPECT_EQ(run(small(dir_ / "a")), 2);
  EXPECT_NE(err().find("exists"), std::string::npos) << err();
  EXPECT_EQ(slurp(dir_ / "a" / "run.db"), before);

  std::ofstream(dir_ / "junk.db") << "this is not a journal";
  EXPECT_EQ(run({"evolve", "--resume", (dir_ / "junk.db").string()}), 2);
  EXPECT_NE(err().find("junk.db"), std::string::npos) << err();
  EXPECT_EQ(slurp(dir_ / "junk.db"), "this is not a journal");
  const std::string e = err();
  EXPECT_EQ(std::count(e.begin(), e.end(), '\n'), 1) << e;
  EXPECT_EQ(run({"report", (dir_ / "missing.db").string()}), 2);
}

TEST_F(EvolveCli, KilledRunsResumeToTheUninterruptedResult) {
  ASSERT_EQ(run(small(dir_ / "ref")), 0) << err();
  const std::string reference = slurp(dir_ / "ref" / "generations.csv");
  const fs::path db = dir_ / "k" / "run.db";

  // SIGKILL at growing delays until a run gets through; resume each time.
  // The first kill once the journal exists (however long a loaded machine takes to start).
  pid_t pid = start(small(dir_ / "k"), "k0");
  eventually([&] { return fs::exists(db); }, std::chrono::seconds(30));
  kill(pid, SIGKILL);
  wait_for(pid);
  int rc = -1;
  for (int attempt = 1; attempt < 30 && rc != 0; ++attempt) {
    ASSERT_TRUE(fs::exists(db));
    pid = start({"evolve", "--resume", db.string(), "--threads", "2"}, "k");
    std::this_thread::sleep_for(std::chrono::milliseconds(100 + 40 * attempt));
    kill(pid, SIGKILL);
    rc = wait_for(pid);
  }
  if (rc != 0) {
    ASSERT_EQ(run({"evolve", "--resume", db.string()}), 0) << err();
  }
  // Generation statistics are bit-identical (wall time aside).
  EXPECT_EQ(without_wall_time(slurp(dir_ / "k" / "generations.csv")),
            without_wall_time(reference));
  EXPECT_EQ(nlohmann::json::parse(slurp(dir_ / "k" / "best.json"))["genes"],
            nlohmann::json::parse(slurp(dir_ / "ref" / "best.json"))["genes"]);
}

TEST_F(EvolveCli, CtrlCStopsAfterTheBatchAndLeavesAResumableJournal) {
  auto args = small(dir_ / "c");
  args[6] = "300";  // --generations 300: a couple of seconds, long enough to interrupt
  const pid_t pid = start(args, "c");
  eventually([&] { return fs::exists(dir_ / "c" / "run.db"); }, std::chrono::seconds(30));
  std::this_thread::sleep_for(std::chrono::milliseconds(600));  // some generations in
  kill(pid, SIGINT);
  EXPECT_EQ(wait_for(pid), 130);
  EXPECT_NE(err("c").find("--resume"), std::string::npos) << err("c");
  EXPECT_EQ(run({"evolve", "--resume", (dir_ / "c" / "run.db").string()}), 0) << err();
  const std::string csv = slurp(dir_ / "c" / "generations.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 301);
}

TEST_F(EvolveCli, ReportAndReplayRegenerateFromJournalAndBestJson) {
  ASSERT_EQ(run(small(dir_ / "a")), 0) << err();
  ASSERT_EQ(run({"report", (dir_ / "a" / "run.db").string(), "--out", (dir_ / "r").string()}), 0)
      << err();
  EXPECT_EQ(slurp(dir_ / "r" / "generations.csv"), slurp(dir_ / "a" / "generations.csv"));
  EXPECT_EQ(slurp(dir_ / "r" / "best.json"), slurp(dir_ / "a" / "best.json"));
  EXPECT_TRUE(fs::exists(dir_ / "r" / "fitness.png"));
  ASSERT_EQ(run({"replay", (dir_ / "a" / "best.json").string(), "--out",
                 (dir_ / "p").string()}),
            0)
      << err();
  EXPECT_TRUE(fs::exists(dir_ / "p" / "strip.png"));
  EXPECT_EQ(slurp(dir_ / "p" / "trace.csv"), slurp(dir_ / "a" / "trace.csv"));
  std::ofstream(dir_ / "bad.json") << "{\"genes\": [1]}";
  EXPECT_EQ(run({"replay", (dir_ / "bad.json").string()}), 2);
}

}  // namespace

namespace {

// An optimizer run in simulation: the small run's preset and flights, 12 evaluations.
std::vector<std::string> optimizer_run(const std::string& opt, const fs::path& out, int threads) {
  return {"evolve", "--preset", "direct-sine", "--seed", "3", "--set", "flight.duration_s=0.4",
          "--optimizer", opt, "--budget", "12", "--remeasure-every", "5", "--threads",
          std::to_string(threads), "--out", out.string()};
}

}  // namespace

TEST_F(EvolveCli, EachOptimizerRunsTheSameWhateverTheThreads) {
  for (const std::string opt : {"cmaes", "bobyqa", "dlib"}) {
    ASSERT_EQ(run(optimizer_run(opt, dir_ / (opt + "1"), 1)), 0) << err();
    ASSERT_EQ(run(optimizer_run(opt, dir_ / (opt + "2"), 2)), 0) << err();
    const std::string csv = slurp(dir_ / (opt + "1") / "generations.csv");
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 13) << opt;  // header + 12 evaluations
    EXPECT_EQ(without_wall_time(csv), without_wall_time(slurp(dir_ / (opt + "2") / "generations.csv")));
    const auto a = nlohmann::json::parse(slurp(dir_ / (opt + "1") / "best.json"));
    const auto b = nlohmann::json::parse(slurp(dir_ / (opt + "2") / "best.json"));
    EXPECT_EQ(a["genes"], b["genes"]) << opt;
    EXPECT_EQ(a["fitness"], b["fitness"]) << opt;
  }
  EXPECT_EQ(run({"evolve", "--optimizer", "simplex"}), 2);
  EXPECT_NE(err().find("--optimizer: optimizer 'simplex' is not ga, cmaes, bobyqa, dlib, ite or ite-bobyqa"),
            std::string::npos) << err();
  EXPECT_EQ(run({"evolve", "--optimizer", "cmaes", "--population", "10"}), 2);
}

TEST_F(EvolveCli, AFastStandRunKeepsThePlantOutOfTheJournal) {
  const std::string spec = "sim:preset=direct-sine,gap=severe,seed=2";
  const std::string limits = (dir_ / "limits.toml").string();
  ASSERT_EQ(run({"calibrate", "servos", "--link", spec, "--out", limits}, "cal"), 0) << err("cal");
  ASSERT_EQ(run({"evolve", "--backend", "rig", "--link", spec, "--limits", limits,
                 "--table-policy", "scale", "--optimizer", "bobyqa", "--budget", "4", "--out",
                 (dir_ / "a").string()}),
            0)
      << err();
  // Neither the link's settings nor the gap level are anywhere in the journal's bytes (its meta
  // keeps rig.link = sim: and the command line with sim: alone).
  const std::string db = slurp(dir_ / "a" / "run.db");
  ASSERT_GT(db.size(), 0u);
  EXPECT_EQ(db.find("gap="), std::string::npos);
  EXPECT_EQ(db.find("severe"), std::string::npos);
  EXPECT_NE(db.find("sim:"), std::string::npos);
  // A resume must name the stand again.
  EXPECT_EQ(run({"evolve", "--resume", (dir_ / "a" / "run.db").string()}, "resume"), 2);
  EXPECT_NE(err("resume").find("give --link sim:... again to resume it"), std::string::npos)
      << err("resume");
}

namespace {

// A repertoire of 12 elites of `kind` on a 3 x 4 grid over two descriptors: the first and third
// genes from the cell, the others fixed; the simulator's fitness the descriptors' sum.
void write_repertoire(const fs::path& path, orni::evolve::PatternKind kind) {
  orni::evolve::Repertoire r;
  r.pattern = kind;
  r.spec = {{"a", "b"}, {3, 4}, {0, 0}, {1, 1}};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 4; ++j) {
      orni::evolve::Elite e;
      e.cell = {i, j};
      e.descriptor = {(i + 0.5) / 3, (j + 0.5) / 4};
      e.genome.genes.assign(orni::evolve::gene_count(kind), 0.3);
      e.genome.genes[0] = 2 * e.descriptor[0] - 1;
      e.genome.genes[2] = 2 * e.descriptor[1] - 1;
      e.fitness = e.descriptor[0] + e.descriptor[1];
      r.elites.push_back(e);
    }
  }
  r.evaluations = 12;
  r.source = "test";
  orni::evolve::save_repertoire(path.string(), r);
}

std::vector<std::string> ite_run(const std::string& opt, const fs::path& rep, const fs::path& out,
                                 int threads) {
  return {"evolve", "--preset", "direct-sine", "--seed", "3", "--set", "flight.duration_s=0.4",
          "--optimizer", opt, "--repertoire", rep.string(), "--budget", "12",
          "--remeasure-every", "5", "--threads", std::to_string(threads), "--out", out.string()};
}

}  // namespace

TEST_F(EvolveCli, IteRunsTheSameWhateverTheThreads) {
  const fs::path rep = dir_ / "rep.json";
  write_repertoire(rep, orni::evolve::PatternKind::sine);
  for (const std::string opt : {"ite", "ite-bobyqa"}) {
    ASSERT_EQ(run(ite_run(opt, rep, dir_ / (opt + "1"), 1)), 0) << err();
    ASSERT_EQ(run(ite_run(opt, rep, dir_ / (opt + "2"), 2)), 0) << err();
    const std::string csv = slurp(dir_ / (opt + "1") / "generations.csv");
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 13) << opt;
    EXPECT_EQ(without_wall_time(csv), without_wall_time(slurp(dir_ / (opt + "2") / "generations.csv")));
    const auto a = nlohmann::json::parse(slurp(dir_ / (opt + "1") / "best.json"));
    const auto b = nlohmann::json::parse(slurp(dir_ / (opt + "2") / "best.json"));
    EXPECT_EQ(a["genes"], b["genes"]) << opt;
    EXPECT_EQ(a["fitness"], b["fitness"]) << opt;
    // A resume reads the repertoire the journal names (its absolute path), replays, adds none.
    const std::string db = (dir_ / (opt + "1") / "run.db").string();
    ASSERT_EQ(run({"evolve", "--resume", db}), 0) << err();
    EXPECT_EQ(without_wall_time(slurp(dir_ / (opt + "1") / "generations.csv")), without_wall_time(csv));
  }
  fs::remove(rep);
  EXPECT_EQ(run({"evolve", "--resume", (dir_ / "ite1" / "run.db").string()}), 2);
  EXPECT_NE(err().find("run.db's optimizer.repertoire: repertoire " + fs::absolute(rep).string() +
                       ": cannot be opened"),
            std::string::npos) << err();
}

TEST_F(EvolveCli, ARepertoireThatDoesNotFitIsRefusedInOneLine) {
  const fs::path bezier = dir_ / "bezier.json", bad = dir_ / "bad.json", rep = dir_ / "rep.json";
  write_repertoire(bezier, orni::evolve::PatternKind::bezier);
  write_repertoire(rep, orni::evolve::PatternKind::sine);
  std::ofstream(bad) << "{\"format\": ";
  auto refused = [&](const std::vector<std::string>& args, const std::string& want) {
    EXPECT_EQ(run(args), 2) << want;
    const std::string e = err();
    EXPECT_NE(e.find(want), std::string::npos) << e;
    EXPECT_EQ(std::count(e.begin(), e.end(), '\n'), 1) << e;
    EXPECT_FALSE(fs::exists(dir_ / "o" / "run.db")) << want;
  };
  refused(ite_run("ite", bezier, dir_ / "o", 1),
          "--repertoire: repertoire " + bezier.string() +
              ": the repertoire holds bezier patterns, the run sine ones");
  refused(ite_run("ite-bobyqa", bad, dir_ / "o", 1),
          "--repertoire: repertoire " + bad.string() + ": is not valid JSON");
  refused({"evolve", "--optimizer", "ite", "--out", (dir_ / "o").string()},
          "--optimizer ite needs --repertoire FILE (orni repertoire build)");
  refused({"evolve", "--optimizer", "bobyqa", "--repertoire", rep.string(), "--out", (dir_ / "o").string()},
          "--repertoire is for --optimizer ite or ite-bobyqa");
}
