#include "evolve/atomic_file.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;

class AtomicFile : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "orni_atomic_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    root_ = tmpl;
    dir_ = root_ / "out";
    fs::create_directory(dir_);
    victim_ = (root_ / "victim.txt").string();
    write(victim_, kVictim);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }

  static void write(const std::string& path, const std::string& bytes) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << bytes;
  }
  static std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  // Every name in the output directory, hidden ones included.
  std::set<std::string> listing() const {
    std::set<std::string> names;
    for (const auto& e : fs::directory_iterator(dir_)) names.insert(e.path().filename().string());
    return names;
  }
  void expect_victim_untouched() const {
    EXPECT_EQ(slurp(victim_), kVictim) << "the file a planted symlink points at was written";
    EXPECT_TRUE(fs::is_regular_file(fs::symlink_status(victim_)));
  }

  static constexpr const char* kVictim = "the victim's precious bytes\n";
  fs::path root_, dir_;
  std::string victim_;
};

TEST_F(AtomicFile, WritesANewFileAndReplacesAnOldOneLeavingNothingElse) {
  const std::string path = file("trace.csv");
  write_file_atomically(path, "first\n");
  EXPECT_EQ(slurp(path), "first\n");
  write_file_atomically(path, std::string(100000, 'x'));
  EXPECT_EQ(slurp(path), std::string(100000, 'x'));
  write_file_atomically(path, "");
  EXPECT_EQ(slurp(path), "");
  EXPECT_EQ(listing(), std::set<std::string>{"trace.csv"});
  // A bare name writes in the working directory.
  const fs::path cwd = fs::current_path();
  fs::current_path(dir_);
  write_file_atomically("bare.txt", "bare");
  fs::current_path(cwd);
  EXPECT_EQ(slurp(file("bare.txt")), "bare");
  EXPECT_EQ(listing(), (std::set<std::string>{"bare.txt", "trace.csv"}));
}

// The old helper opened PATH.tmp with O_TRUNC and followed a symlink there.
TEST_F(AtomicFile, ASymlinkPlantedAtTheOldFixedTemporaryNameIsNeverFollowed) {
  const std::string path = file("trace.csv");
  fs::create_symlink(victim_, path + ".tmp");
  write_file_atomically(path, "new trace\n");
  expect_victim_untouched();
  EXPECT_EQ(slurp(path), "new trace\n");
  EXPECT_TRUE(fs::is_regular_file(fs::symlink_status(path)));
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(path + ".tmp")));  // not ours: left alone
  EXPECT_EQ(listing(), (std::set<std::string>{"trace.csv", "trace.csv.tmp"}));

  // A dangling one is not followed either (O_CREAT would have made the file it names).
  const std::string made = (root_ / "made-through-link").string();
  fs::create_symlink(made, file("limits.toml.tmp"));
  write_file_atomically(file("limits.toml"), "[limits]\n");
  EXPECT_FALSE(fs::exists(fs::symlink_status(made)));
  EXPECT_EQ(slurp(file("limits.toml")), "[limits]\n");
}

// Any name someone might guess, planted beforehand; and the existing target replaced.
TEST_F(AtomicFile, SymlinksAtPredictableNamesAndAtTheTargetAreNeverFollowed) {
  const std::string path = file("generations.csv");
  write(path, "old\n");
  const std::vector<std::string> guesses = {
      "generations.csv.tmp",  "generations.csv~",     "generations.csv.new",
      ".generations.csv.tmp", ".generations.csv.tmp-", ".generations.csv.tmp-0",
      "generations.csv.swp",  ".generations.csv.swp",  "generations.csv.tmp.0"};
  for (const auto& g : guesses) fs::create_symlink(victim_, file(g));
  for (int i = 0; i < 20; ++i) write_file_atomically(path, "rows " + std::to_string(i) + "\n");
  expect_victim_untouched();
  EXPECT_EQ(slurp(path), "rows 19\n");
  std::set<std::string> want(guesses.begin(), guesses.end());
  want.insert("generations.csv");
  EXPECT_EQ(listing(), want);

  // The target itself a symlink to the victim: the link is replaced by the new file.
  const std::string best = file("best.json");
  fs::create_symlink(victim_, best);
  write_file_atomically(best, "{}\n");
  expect_victim_untouched();
  EXPECT_TRUE(fs::is_regular_file(fs::symlink_status(best)));
  EXPECT_EQ(slurp(best), "{}\n");
}

// The names a write would try, made predictable by the test: whatever is at them (a symlink
// to the victim, a dangling one, a file, a directory) is skipped and left as it was.
TEST_F(AtomicFile, UniqueFileSkipsEveryTakenNameWithoutOpeningIt) {
  const std::string dangling_target = (root_ / "dangling-target").string();
  fs::create_symlink(victim_, file(".x.tmp-a"));
  fs::create_symlink(dangling_target, file(".x.tmp-b"));
  write(file(".x.tmp-c"), "someone's file");
  fs::create_directory(file(".x.tmp-d"));
  const std::vector<std::string> names = {"a", "b", "c", "d", "e"};
  std::size_t next = 0;
  std::string got;
  const int fd = create_unique_file(dir_.string(), ".x.tmp-", got, 0644,
                                    [&] { return names.at(next++); });
  ASSERT_GE(fd, 0);
  EXPECT_EQ(got, file(".x.tmp-e"));
  EXPECT_EQ(::write(fd, "mine", 4), 4);
  ::close(fd);
  expect_victim_untouched();
  EXPECT_FALSE(fs::exists(fs::symlink_status(dangling_target)));
  EXPECT_EQ(slurp(file(".x.tmp-c")), "someone's file");
  EXPECT_EQ(slurp(file(".x.tmp-e")), "mine");
  struct stat st {};
  ASSERT_EQ(::lstat(got.c_str(), &st), 0);
  EXPECT_TRUE(S_ISREG(st.st_mode));

  // Every name taken: an error, and nothing opened or made.
  const auto before = listing();
  std::string none;
  EXPECT_THROW(create_unique_file(dir_.string(), ".x.tmp-", none, 0644, [] { return "a"; }),
               std::runtime_error);
  EXPECT_EQ(listing(), before);
  expect_victim_untouched();
}

TEST_F(AtomicFile, RandomSuffixesAreLongAndDistinct) {
  std::set<std::string> seen;
  for (int i = 0; i < 1000; ++i) {
    const std::string s = random_suffix();
    ASSERT_EQ(s.size(), 16u);
    for (const char c : s) ASSERT_TRUE(std::isalnum(static_cast<unsigned char>(c))) << s;
    seen.insert(s);
  }
  EXPECT_EQ(seen.size(), 1000u);
}

// A write that fails half way (the file-size limit, which binds root too): the old target
// stays byte for byte and no temporary is left.
TEST_F(AtomicFile, AFailedWriteLeavesTheOldTargetAndNoTemporary) {
  const std::string path = file("limits.toml");
  write(path, "old limits\n");
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::signal(SIGXFSZ, SIG_IGN);
    const rlimit lim{1000, 1000};
    if (::setrlimit(RLIMIT_FSIZE, &lim) != 0) ::_exit(4);
    try {
      write_file_atomically(path, std::string(100000, 'n'));
    } catch (const std::runtime_error& e) {
      const std::string msg = e.what();
      ::_exit(msg.find(path) != std::string::npos && msg.find('\n') == std::string::npos ? 0 : 2);
    }
    ::_exit(3);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "3: the write did not fail; 2: bad message";
  EXPECT_EQ(slurp(path), "old limits\n");
  EXPECT_EQ(listing(), std::set<std::string>{"limits.toml"});
}

// The rename fails (a directory squats on the target): the directory is left as it was, the
// temporary removed.
TEST_F(AtomicFile, AFailedRenameLeavesNoTemporary) {
  const std::string path = file("best.json");
  fs::create_directory(path);
  write(path + "/inside", "inside");
  try {
    write_file_atomically(path, "{}");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_directory(path));
  EXPECT_EQ(slurp(path + "/inside"), "inside");
  EXPECT_EQ(listing(), std::set<std::string>{"best.json"});
}

TEST_F(AtomicFile, AMissingDirectoryIsAnErrorNamingThePath) {
  const std::string path = file("no/such/dir/trace.csv");
  try {
    write_file_atomically(path, "x");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
  EXPECT_TRUE(listing().empty());
}

}  // namespace
}  // namespace orni::evolve
