// `orni repertoire build` as a user runs it: the files it leaves, SIGKILL and Ctrl-C resumed to
// the same repertoire.json bytes, the same for any thread count, bad flags in one line.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "tests/apps/run_helpers.hpp"

namespace {

namespace fs = std::filesystem;

using orni::test::eventually;
using orni::test::slurp;

// Small but real: the stand's score on the servo table, 48 evaluations in batches of 8 (two
// random), a 4 x 4 x 4 grid.
const std::vector<std::string> kSmallBuild = {
    "repertoire", "build", "--preset", "direct-sine", "--set", "drive.mode=servo-table",
    "--set", "drive.policy=scale", "--set", "flight.score=stand", "--budget", "48",
    "--batch", "8", "--initial", "16", "--bins", "4,4,4", "--seed", "5"};

class RepertoireCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_repertoire_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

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
  std::vector<std::string> small(const fs::path& out, std::vector<std::string> more = {}) const {
    auto a = kSmallBuild;
    a.insert(a.end(), {"--out", out.string()});
    a.insert(a.end(), more.begin(), more.end());
    return a;
  }
  // One line on stderr, exit 2, and `fragment` in it.
  void expect_usage_error(std::vector<std::string> args, const std::string& fragment) {
    EXPECT_EQ(run(std::move(args), "bad"), 2) << err("bad");
    const std::string e = err("bad");
    EXPECT_NE(e.find(fragment), std::string::npos) << e;
    EXPECT_EQ(std::count(e.begin(), e.end(), '\n'), 1) << e;
  }

  fs::path dir_;
};

TEST_F(RepertoireCli, ABuildLeavesItsJournalRepertoireAndMap) {
  ASSERT_EQ(run(small(dir_ / "a", {"--threads", "2"})), 0) << err();
  for (const char* f : {"run.db", "repertoire.json", "repertoire.png", "repertoire.svg"}) {
    EXPECT_TRUE(fs::is_regular_file(dir_ / "a" / f)) << f;
  }
  const auto j = nlohmann::json::parse(slurp(dir_ / "a" / "repertoire.json"));
  EXPECT_EQ(j["evaluations"], 48);
  EXPECT_EQ(j["pattern"], "sine");
  EXPECT_EQ(j["spec"]["names"], (nlohmann::json{"flap_hz", "stroke_us", "phase_rad"}));
  EXPECT_EQ(j["spec"]["bins"], (nlohmann::json{4, 4, 4}));
  EXPECT_GT(j["elites"].size(), 3u);
  EXPECT_NE(j["source"].get<std::string>().find("flight.score=stand"), std::string::npos);
  EXPECT_NE(slurp(dir_ / "run.out").find("cells filled"), std::string::npos);
  // Plain lines off a terminal: two per batch, the second the map's growth.
  const std::string e = err();
  EXPECT_EQ(std::count(e.begin(), e.end(), '\n'), 1 + 2 * 6) << e;
  EXPECT_NE(e.find("repertoire: " + std::to_string(j["elites"].size()) + " of 64 cells after 48 evaluations"),
            std::string::npos)
      << e;
}

TEST_F(RepertoireCli, TheSameRepertoireForOneAndThreeThreads) {
  ASSERT_EQ(run(small(dir_ / "t1", {"--threads", "1"})), 0) << err();
  ASSERT_EQ(run(small(dir_ / "t3", {"--threads", "3"})), 0) << err();
  EXPECT_EQ(slurp(dir_ / "t1" / "repertoire.json"), slurp(dir_ / "t3" / "repertoire.json"));
}

TEST_F(RepertoireCli, KilledBuildsResumeToTheSameRepertoireBytes) {
  ASSERT_EQ(run(small(dir_ / "ref", {"--threads", "2"})), 0) << err();
  const std::string reference = slurp(dir_ / "ref" / "repertoire.json");
  const fs::path db = dir_ / "k" / "run.db";
  pid_t pid = start(small(dir_ / "k", {"--threads", "2"}), "k0");
  eventually([&] { return fs::exists(db); }, std::chrono::seconds(30));
  kill(pid, SIGKILL);
  wait_for(pid);
  int rc = -1;
  int kills = 0;
  for (int attempt = 1; attempt < 40 && rc != 0; ++attempt) {
    ASSERT_TRUE(fs::exists(db));
    pid = start({"repertoire", "build", "--out", (dir_ / "k").string(), "--resume", "--threads", "2"}, "k");
    std::this_thread::sleep_for(std::chrono::milliseconds(200 + 150 * attempt));
    kill(pid, SIGKILL);
    rc = wait_for(pid);
    kills += rc != 0;
  }
  if (rc != 0) {
    ASSERT_EQ(run({"repertoire", "build", "--out", (dir_ / "k").string(), "--resume"}), 0) << err();
  }
  EXPECT_GT(kills, 0);
  EXPECT_EQ(slurp(dir_ / "k" / "repertoire.json"), reference);
}

TEST_F(RepertoireCli, CtrlCStopsAfterTheSubBatchAndTheBuildResumes) {
  ASSERT_EQ(run(small(dir_ / "ref", {"--threads", "1"})), 0) << err();
  const pid_t pid = start(small(dir_ / "c", {"--threads", "1"}), "c");
  // Interrupted once the first batch is in: five batches (40 stand evaluations) are left.
  ASSERT_TRUE(eventually([&] { return err("c").find("generation 1/6") != std::string::npos; },
                         std::chrono::seconds(60)))
      << err("c");
  kill(pid, SIGINT);
  EXPECT_EQ(wait_for(pid), 130) << err("c");
  EXPECT_NE(err("c").find("orni repertoire build --out " + (dir_ / "c").string() + " --resume"),
            std::string::npos)
      << err("c");
  EXPECT_FALSE(fs::exists(dir_ / "c" / "repertoire.json"));
  ASSERT_EQ(run({"repertoire", "build", "--out", (dir_ / "c").string(), "--resume"}), 0) << err();
  EXPECT_EQ(slurp(dir_ / "c" / "repertoire.json"), slurp(dir_ / "ref" / "repertoire.json"));
}

TEST_F(RepertoireCli, BadFlagsAreOneLineErrorsAndWriteNothing) {
  const std::string out = (dir_ / "x").string();
  expect_usage_error({"repertoire", "build", "--budget", "10"}, "--out");
  expect_usage_error({"repertoire", "build", "--out", out}, "drive.mode=servo-table");
  auto bins = [&](const std::string& b) {
    auto a = small(dir_ / "x");
    *(std::find(a.begin(), a.end(), "--bins") + 1) = b;
    return a;
  };
  expect_usage_error(bins("4,4"), "--bins 4,4: three bin counts");
  expect_usage_error(bins("4,0,4"), "--bins 4,0,4: '0' is not");
  expect_usage_error(bins("4,x,4"), "--bins 4,x,4: 'x' is not");
  expect_usage_error({"repertoire", "build", "--out", out, "--table-policy", "scale"}, "--limits");
  expect_usage_error({"repertoire", "build", "--out", out, "--limits", out + "/none.toml"},
                     "none.toml");
  expect_usage_error({"repertoire", "build", "--out", out, "--resume"}, "run.db");
  auto preset = small(dir_ / "x");
  *(std::find(preset.begin(), preset.end(), "--preset") + 1) = "nope";
  expect_usage_error(preset, "nope");
  EXPECT_FALSE(fs::exists(dir_ / "x" / "run.db"));
  ASSERT_EQ(run(small(dir_ / "y")), 0) << err();
  expect_usage_error(small(dir_ / "y"), "exists: continue it with --resume");
  expect_usage_error({"repertoire", "build", "--out", (dir_ / "y").string(), "--resume", "--budget", "9"},
                     "--resume continues the journal's own build");
  expect_usage_error({"repertoire", "build", "--out", (dir_ / "y").string(), "--resume", "--seed", "1"},
                     "--resume continues the journal's own build");
}

}  // namespace
