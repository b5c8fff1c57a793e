// The `orni` command as a user meets it: exit codes, one-line errors, files left behind.
#include <gtest/gtest.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <poll.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "apps/commands.hpp"
#include "drivers/link.hpp"
#include "evolve/journal.hpp"
#include "protocols/codec.hpp"
#include "rig/qemu_board.hpp"

#include "rig/limits.hpp"
#include "rig/session.hpp"
#include "rig/sim_rig.hpp"
#include "rig/trial_record.hpp"
#include "tests/apps/run_helpers.hpp"
#include "sim/presets.hpp"

namespace {

namespace fs = std::filesystem;

struct Result {
  int status;
  std::string out, err;
};

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_cli_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  // A failed test leaves its files (the rig-sim's candump and output) to be read.
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  void write(const std::string& name, const std::string& text) const {
    std::ofstream(path(name)) << text;
  }
  static std::string slurp(const std::string& p) {
    std::ifstream in(p);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }
  Result run(std::string args) const {
    // "--bounded-by-timeout ARGS": killed after 20 s (exit 124), so a hang fails the test.
    std::string prefix;
    const std::string bounded = "--bounded-by-timeout ";
    if (args.rfind(bounded, 0) == 0) {
      prefix = "timeout -s KILL 20 ";
      args = args.substr(bounded.size());
    }
    const std::string cmd = prefix + std::string(ORNI_BINARY) + " " + args + " >" + path("out") +
                            " 2>" + path("err") + " </dev/null";
    const int raw = std::system(cmd.c_str());
    return {WIFEXITED(raw) ? WEXITSTATUS(raw) : -1, slurp(path("out")), slurp(path("err"))};
  }
  // A user error: exit 2, exactly one line on stderr that contains `what`.
  void expect_usage_error(const std::string& args, const std::string& what) const {
    const Result r = run(args);
    EXPECT_EQ(r.status, 2) << args;
    EXPECT_NE(r.err.find(what), std::string::npos) << args << " -> " << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << " -> " << r.err;
    EXPECT_EQ(r.err.rfind("orni: ", 0), 0u) << r.err;
  }
  // Every entry of the test directory (but the captured out and err), recursively.
  std::vector<std::string> entries() const {
    std::vector<std::string> v;
    for (const auto& e : fs::recursive_directory_iterator(dir_)) {
      const std::string n = e.path().lexically_relative(dir_).string();
      if (n != "out" && n != "err") v.push_back(n);
    }
    std::sort(v.begin(), v.end());
    return v;
  }
  // A usage error that writes nothing: exit 2 within 20 s (a FIFO must not block it), one line
  // naming `what`, and no file or directory created or removed (no log, no output, no journal).
  void expect_refused(const std::string& args, const std::string& what) const {
    const auto before = entries();
    expect_usage_error("--bounded-by-timeout " + args, what);
    EXPECT_EQ(entries(), before) << args;
  }

  fs::path dir_;
};

TEST_F(Cli, BadFlagsAndValuesAreOneLineErrorsWithExitTwo) {
  expect_usage_error("", "subcommand");
  expect_usage_error("simulate --bogus", "--bogus");
  expect_usage_error("simulate --preset hover", "unknown preset 'hover'");
  expect_usage_error("simulate --set aero.cd=1", "unknown setting 'aero.cd'");
  expect_usage_error("simulate --set flight.dt_s=-1", "flight.dt_s");
  expect_usage_error("simulate --set flight.dt_s", "key=value");
  expect_usage_error("simulate --stand -3", "--stand");
  expect_usage_error("presets show nope", "unknown preset");
}

TEST_F(Cli, BadGenomeFilesAreNamedWithWhatIsWrong) {
  expect_usage_error("simulate --genome " + path("missing.json"), "cannot be opened");
  write("junk.json", "{\"genes\": [0.1, ");
  expect_usage_error("simulate --genome " + path("junk.json"), "not valid JSON");
  write("short.json", "{\"genes\": [0.1, 0.2]}");
  expect_usage_error("simulate --genome " + path("short.json"), "2 genes, pattern needs 7");
  write("range.json", "{\"genes\": [0, 0, 0, 1.5, 0, 0, 0]}");
  expect_usage_error("simulate --preset cable-sine --genome " + path("range.json"), "gene 3 is 1.5");
  write("text.json", "{\"genes\": [0, 0, \"x\", 0, 0, 0, 0]}");
  expect_usage_error("simulate --genome " + path("text.json"), "gene 2 is not a number");
  write("kind.json", "{\"pattern\": \"bezier\", \"genes\": [0, 0, 0, 0, 0, 0, 0]}");
  expect_usage_error("simulate --genome " + path("kind.json"), "needs sine");
  write("array.json", "[1, 2]");
  expect_usage_error("simulate --genome " + path("array.json"), "JSON object");
}

TEST_F(Cli, FailedRunLeavesAnExistingTraceUntouched) {
  write("trace.csv", "precious\n");
  write("short.json", "{\"genes\": [0.1]}");
  const Result r = run("simulate --genome " + path("short.json") + " --trace " + path("trace.csv"));
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(slurp(path("trace.csv")), "precious\n");
}

TEST_F(Cli, SimulateWritesTraceAndJson) {
  write("g.json", "{\"pattern\": \"sine\", \"genes\": [-0.5, -0.5, -1, 0, -0.6, 0, -0.6]}");
  const Result r = run("simulate --genome " + path("g.json") + " --set flight.duration_s=0.1 --json" +
                    " --trace " + path("trace.csv"));
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["outcome"], "completed");
  EXPECT_EQ(j["steps"], 50);
  EXPECT_NEAR(j["flap_frequency_hz"].get<double>(), 1.2, 1e-12);
  const std::string trace = slurp(path("trace.csv"));
  EXPECT_EQ(trace.rfind("t_s,body_x_m", 0), 0u);
  EXPECT_EQ(std::count(trace.begin(), trace.end(), '\n'), 51);  // header + one row a step
  EXPECT_FALSE(fs::exists(path("trace.csv.tmp")));
}

TEST_F(Cli, DefaultRunPrintsMetricsAndStandRunPrintsForces) {
  Result r = run("simulate --set flight.duration_s=0.5");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("fitness"), std::string::npos);
  EXPECT_NE(r.out.find("max lift"), std::string::npos);
  r = run("simulate --preset cable-bezier --stand 3 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["cycles"].get<int>(), 3);
  EXPECT_NEAR(j["weight_N"].get<double>(), 0.310 * 9.81, 1e-9);
}

TEST_F(Cli, PresetsListAndShow) {
  Result r = run("presets");
  ASSERT_EQ(r.status, 0);
  for (const char* n : {"direct-sine", "cable-sine", "cable-bezier"}) {
    EXPECT_NE(r.out.find(n), std::string::npos) << n;
  }
  r = run("presets show cable-sine --set cable.max_force_N=7");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("cable.max_force_N            7"), std::string::npos) << r.out;
}

}  // namespace

// ---- orni rig-sim ------------------------------------------------------------------------------

TEST_F(Cli, RigSimRefusesBadSettingsAndLinksWithOneLine) {
  expect_usage_error("rig-sim --rig servo0.stop_hi_us=abc --duration 0.1",
                     "servo0.stop_hi_us: 'abc' is not a number");
  expect_usage_error("rig-sim --rig bogus.key=1 --duration 0.1", "unknown rig setting 'bogus.key'");
  expect_usage_error("rig-sim --rig servo1.stop_lo_us=1600 --duration 0.1",
                     "servo1: the rest position must lie between the end stops");
  expect_usage_error("rig-sim --link loopback --duration 0.1", "in-process only");
  expect_usage_error("rig-sim --link serial:/dev/null@123 --duration 0.1", "--link: ");
  expect_usage_error("rig-sim --preset nope --duration 0.1", "unknown preset 'nope'");
  expect_usage_error("rig-sim --speed 0", "--speed");
}

TEST_F(Cli, RigSimListsEverySettingWithItsValue) {
  const Result r = run("rig-sim --list --preset cable-bezier --rig servo2.stop_hi_us=1888");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("servo2.stop_hi_us"), std::string::npos);
  EXPECT_NE(r.out.find("1888"), std::string::npos);
  EXPECT_NE(r.out.find("loadcell.noise_counts"), std::string::npos);
  EXPECT_NE(r.out.find("6e-05"), std::string::npos);  // cable: 60 um per us
}

TEST_F(Cli, RigSimServesAPtyForItsDurationAndLogsTheSession) {
  const Result r = run("rig-sim --link pty --duration 0.5 --speed 2 --log " + path("s.log") +
                       " --pty-link " + path("rig.pty"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("rig-sim: connect with serial:" + path("rig.pty") + "@"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("rig-sim: stopped at t=0.500 s"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(path("rig.pty")));  // the symlink is removed at the end
  // An idle rig sends status every 100 ms of rig time: 4 or 5 lines in 0.5 s.
  const std::string log = slurp(path("s.log"));
  const auto lines = std::count(log.begin(), log.end(), '\n');
  EXPECT_GE(lines, 4);
  EXPECT_LE(lines, 5);
  EXPECT_NE(log.find(" orni0 110#00000"), std::string::npos) << log;  // status: idle, no fault
}

TEST_F(Cli, RigSimCannotCreateItsLogAndSaysSo) {
  // Refused before the link is opened: a usage error, nothing created.
  expect_refused("rig-sim --duration 0.1 --log " + path("no/such/dir/s.log"),
                 "--log " + path("no/such/dir/s.log") + ": " + path("no/such/dir") +
                     " is not a directory");
}

// ---- orni evolve --backend rig: refusals before anything is written ---------------------------

TEST_F(Cli, RigBackendFlagsAreCheckedBeforeAnythingIsWritten) {
  const std::string out = " --out " + path("run");
  expect_usage_error("evolve --backend rig --limits x.toml" + out, "--backend rig needs --link");
  expect_usage_error("evolve --backend rig --link loopback" + out, "--backend rig needs --limits");
  expect_usage_error("evolve --link serial:/dev/null@115200" + out, "need --backend rig");
  expect_usage_error("evolve --backend lab" + out, "--backend lab is not sim or rig");
  expect_usage_error("evolve --backend rig --link loopback --limits " + path("none.toml") + out,
                     path("none.toml") + ": ");
  write("bad.toml", "[rig]\nid = 1\n");
  expect_usage_error("evolve --backend rig --link loopback --limits " + path("bad.toml") + out,
                     path("bad.toml") + ": [rig] missing key 'tick_us'");
  EXPECT_FALSE(fs::exists(path("run/run.db")));
}

// ---- orni rig-sim --firmware qemu --------------------------------------------------------------

TEST_F(Cli, RigSimFirmwareQemuRefusesWhatBelongsToTheSimulatedStand) {
  expect_usage_error("rig-sim --firmware qemu --rig servo0.tau_s=0.01 --duration 0.1",
                     "belong to the simulated stand");
  expect_usage_error("rig-sim --firmware qemu --speed 2 --duration 0.1",
                     "belong to the simulated stand");
  expect_usage_error("rig-sim --image x.elf --duration 0.1", "--image is for --firmware qemu");
  expect_usage_error("rig-sim --firmware fpga --duration 0.1", "--firmware");
  expect_refused("rig-sim --firmware qemu --image " + path("none.elf") + " --duration 0.1 --log " +
                     path("q.log"),
                 "--image " + path("none.elf") + ": No such file or directory");
}

TEST_F(Cli, RigSimServesTheMcuImageInQemuOnAPty) {
  const std::string image = orni::rig::QemuBoard::default_image();
  if (!fs::exists(image)) {
    const char* req = std::getenv("ORNI_REQUIRE_QEMU");
    if (req != nullptr && std::string(req) == "1") FAIL() << "no MCU image at " << image;
    GTEST_SKIP() << "no MCU image at " << image;
  }
  Result r{};
  std::thread orni([&] {
    r = run("rig-sim --firmware qemu --duration 3 --log " + path("q.log") + " --pty-link " +
            path("board.pty"));
  });
  // The served pty: a host gets the board's answers through the bridge.
  orni::test::eventually([&] { return fs::exists(path("board.pty")); });
  std::int32_t rig_id = 0;
  if (fs::exists(path("board.pty"))) {
    auto link = orni::drivers::open_link("serial:" + path("board.pty") + "@1000000");
    orni::proto::msg::config_get g{};
    g.key = static_cast<std::uint8_t>(orni::proto::ConfigKey::rig_id);
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    while (rig_id == 0 && std::chrono::steady_clock::now() < until) {
      link->send(orni::proto::encode(g));
      for (int i = 0; i < 20 && rig_id == 0; ++i) {
        auto f = link->receive(std::chrono::milliseconds(10));
        orni::proto::msg::config_value v{};
        if (f && f->id == 0x220 && orni::proto::decode(*f, v) == orni::proto::Reject::ok) {
          rig_id = v.value;
        }
      }
    }
  }
  orni.join();
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(static_cast<std::uint32_t>(rig_id), 0x0F405001u) << "the board's rig_id via the pty";
  EXPECT_NE(r.out.find("rig-sim: MCU image " + image), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rig-sim: connect with serial:" + path("board.pty") + "@1000000"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("rig-sim: stopped after"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(path("board.pty")));
  // Both directions logged: the board's status (idle, no fault) and its config_value, the
  // host's config_get.
  const std::string log = slurp(path("q.log"));
  EXPECT_NE(log.find(" orni0 110#00000"), std::string::npos) << log;
  EXPECT_NE(log.find(" orni0 210#1F00"), std::string::npos) << log;
  EXPECT_NE(log.find(" orni0 220#1F00"), std::string::npos) << log;
}

// ---- orni calibrate, orni limits --------------------------------------------------------------

namespace {

// `orni rig-sim` on a pty in the background, at `speed` x real time (4 unless said), until the
// test ends (stopped by its pid).
class RigSimProcess {
 public:
  // With `console`, its stdin is a pipe: console() writes a line to it.
  RigSimProcess(const fs::path& dir, const std::string& args, bool console = false,
                int speed = 4)
      : pty_((dir / "rig.pty").string()) {
    const std::string cmd = "exec " + std::string(ORNI_BINARY) + " rig-sim --link pty --speed " +
                            std::to_string(speed) +
                            " --pty-link " + pty_ + " --log " + (dir / "s.log").string() + " " +
                            args + " >" + (dir / "rigsim.out").string() + " 2>&1" +
                            (console ? "" : " </dev/null");
    int in[2] = {-1, -1};
    if (console && pipe(in) != 0) ADD_FAILURE() << "pipe";
    pid_ = fork();
    if (pid_ == 0) {
      if (console) {
        dup2(in[0], 0);
        close(in[0]);
        close(in[1]);
      }
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    if (console) {
      close(in[0]);
      console_fd_ = in[1];
    }
    orni::test::eventually([&] { return fs::is_symlink(pty_); });
    EXPECT_TRUE(fs::is_symlink(pty_)) << "rig-sim did not come up";
  }
  ~RigSimProcess() { stop(); }
  void console(const std::string& line) {
    const std::string l = line + "\n";
    EXPECT_EQ(::write(console_fd_, l.data(), l.size()), static_cast<ssize_t>(l.size()));
  }
  void stop() {
    if (console_fd_ >= 0) close(console_fd_);
    console_fd_ = -1;
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
  }
  std::string link() const { return "serial:" + pty_ + "@1000000"; }

 private:
  std::string pty_;
  pid_t pid_ = -1;
  int console_fd_ = -1;
};

// `orni ARGS` with its stdin and stdout on pipes, stderr to a file: a test answers its prompts.
class Interactive {
 public:
  Interactive(const std::string& args, const std::string& err_path) {
    int in[2], out[2];
    if (pipe(in) != 0 || pipe(out) != 0) ADD_FAILURE() << "pipe";
    const std::string cmd = "exec " + std::string(ORNI_BINARY) + " " + args + " 2>" + err_path;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(in[0], 0);
      dup2(out[1], 1);
      for (int fd : {in[0], in[1], out[0], out[1]}) close(fd);
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    close(in[0]);
    close(out[1]);
    to_ = in[1];
    from_ = out[0];
  }
  ~Interactive() {
    if (to_ >= 0) close(to_);
    if (from_ >= 0) close(from_);
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  // The next whole line on its stdout; nullopt when it ended (or nothing came for 120 s: a
  // hang fails the test instead of holding it).
  std::optional<std::string> line() {
    for (;;) {
      if (const auto nl = buf_.find('\n'); nl != std::string::npos) {
        std::string l = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        out_ += l + "\n";
        return l;
      }
      pollfd p{from_, POLLIN, 0};
      if (poll(&p, 1, 120000) <= 0) return std::nullopt;
      char b[512];
      const ssize_t n = read(from_, b, sizeof b);
      if (n <= 0) return std::nullopt;
      buf_.append(b, static_cast<std::size_t>(n));
    }
  }
  void answer(const std::string& l) {
    const std::string t = l + "\n";
    EXPECT_EQ(::write(to_, t.data(), t.size()), static_cast<ssize_t>(t.size()));
  }
  int wait() {
    close(to_);
    to_ = -1;
    int st = 0;
    waitpid(pid_, &st, 0);
    pid_ = -1;
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  }
  const std::string& out() const { return out_; }

 private:
  pid_t pid_ = -1;
  int to_ = -1, from_ = -1;
  std::string buf_, out_;
};

// Timeouts that survive a loaded machine (the rig-sim's time then runs behind the host's), and
// the session at the rig-sim's speed.
const std::string kSim = " --time-scale 4 --sample-timeout-ms 20000 --jog-timeout-slack-ms 20000"
                         " --watchdog-ms 5000";

}  // namespace

TEST_F(Cli, CalibrateDryRunPrintsThePlanAndMovesNothing) {
  const Result r = run("calibrate servos --dry-run --range 1100:1900 --step 4 --margin 25");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("plan: absolute range 1100..1900 us; rest 1500, 1500, 1500 us"),
            std::string::npos) << r.out;
  EXPECT_NE(r.out.find("steps of 4 us at 250 us/s"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("backed off 25 us"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("s per channel"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("plan: dry run: nothing was moved"), std::string::npos) << r.out;
}

TEST_F(Cli, CalibrateRefusesBadOptionsWithOneLine) {
  expect_usage_error("calibrate", "subcommand");
  expect_usage_error("calibrate servos --dry-run --range 2000:1000", "absolute range 2000..1000");
  expect_usage_error("calibrate servos --dry-run --range abc", "--range: 'abc' is not MIN:MAX");
  expect_usage_error("calibrate servos --dry-run --range 1000:x", "--range: 'x' is not a pulse");
  expect_usage_error("calibrate servos --dry-run --rest 1400,1500", "--rest");
  expect_usage_error("calibrate servos --dry-run --rest 2100", "rest of channel 0 (2100 us)");
  expect_usage_error("calibrate servos --dry-run --margin 1", "the margin (1 us)");
  expect_usage_error("calibrate servos --link serial:/dev/null@1000000", "--out is required");
  expect_usage_error("calibrate servos --out " + path("l.toml"), "--link is required");
  expect_usage_error("calibrate servos --link loopback --out " + path("l.toml"), "no rig behind it");
  expect_usage_error("calibrate servos --link serial:/x@123 --out " + path("l.toml"), "--link: ");
  expect_usage_error("calibrate servos --link serial:/x@1000000 --out " + path("no/dir/l.toml"),
                     "is not a directory");
  expect_usage_error("calibrate loadcell --link serial:/x@1000000", "--mass-g");
  expect_usage_error("limits upload --link serial:/x@1000000 --limits " + path("missing.toml"),
                     "missing.toml");
  EXPECT_FALSE(fs::exists(path("l.toml")));
}

TEST_F(Cli, CalibrateServosOnARigSimWritesALimitsFileThatTheRigKeeps) {
  // The rig-sim's hidden stops, as --stops-seed 3 draws them.
  orni::rig::SimRigConfig truth = orni::rig::default_sim_rig("direct-sine");
  orni::rig::randomize_stops(truth, 3, 1000, 2000, 50, 250);
  const std::string flash = path("flash.bin");
  {
    RigSimProcess sim(dir_, "--stops-seed 3 --rig rig.id=9 --flash " + flash);
    const Result r = run("calibrate servos --link " + sim.link() + " --out " + path("l.toml") + kSim);
    ASSERT_EQ(r.status, 0) << r.err << r.out;
    for (const char* s : {"calibrate: rig 9, tick 1000 us", "calibrate: channel 0 up: end of travel at ",
                          "calibrate: channel 2 down: end of travel at ", "calibrate: channel 1 speed: ",
                          "calibrate: the rig enforces them", "calibrate: wrote "}) {
      EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
    }
    const orni::rig::Limits l = orni::rig::load_limits(path("l.toml"));
    EXPECT_EQ(l.rig_id, 9u);
    for (std::size_t ch = 0; ch < 3; ++ch) {
      EXPECT_GE(l.channel[ch].limits.min_pulse_us, truth.servo[ch].stop_lo_us);
      EXPECT_LE(l.channel[ch].limits.max_pulse_us, truth.servo[ch].stop_hi_us);
      EXPECT_LT(l.channel[ch].limits.max_speed_us_per_s, truth.servo[ch].max_speed_us_per_s);
    }
    // Uploading it again is accepted and read back; the same limits for another rig are not.
    Result u = run("limits upload --link " + sim.link() + " --limits " + path("l.toml") +
                   " --time-scale 4");
    ASSERT_EQ(u.status, 0) << u.err;
    // The rig it talks to, named before anything is committed.
    const auto connected = u.out.find("limits: connected to rig 9 (tick 1000 us) on " + sim.link());
    EXPECT_NE(connected, std::string::npos) << u.out;
    EXPECT_NE(u.out.find("limits: rig 9 enforces "), std::string::npos) << u.out;
    EXPECT_LT(connected, u.out.find("limits: rig 9 enforces ")) << u.out;
    std::string other = slurp(path("l.toml"));
    other.replace(other.find("id = 9"), 6, "id = 8");
    write("other.toml", other);
    expect_usage_error("limits upload --link " + sim.link() + " --limits " + path("other.toml") +
                           " --time-scale 4",
                       "other.toml: is for rig 8, but this is rig 9");
  }
  // Restarted on the same flash file, the rig starts with the calibrated limits.
  // It says so at start-up, flushed with its "connect with" line (just after its pty is up).
  RigSimProcess again(dir_, "--stops-seed 3 --rig rig.id=9 --flash " + flash);
  orni::test::eventually([&] {
    return slurp(path("rigsim.out")).find("rig-sim: connect with") != std::string::npos;
  });
  EXPECT_NE(slurp(path("rigsim.out")).find("stored configuration loaded"), std::string::npos)
      << slurp(path("rigsim.out"));
}

// ---- orni rig status --------------------------------------------------------------------------

TEST_F(Cli, RigStatusShowsTheStateTheEStopAndTheDiagnostics) {
  {
    RigSimProcess sim(dir_, "--rig rig.id=5");
    const Result r = run("rig status --time-scale 4 --link " + sim.link());
    ASSERT_EQ(r.status, 0) << r.err << r.out;
    for (const char* s : {"rig 5, tick 1000 us\n", "state: idle, fault none\n", "e-stop: released\n",
                          "worst step: not measured by this board\n",
                          "clock: unknown, frequency not reported, not checked\n",
                          "lost on receive: 0 frames (serial overruns 0, CAN overruns 0)\n"}) {
      EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
    }
  }
  // A cut e-stop wire: the rig is in fault, and says why.
  RigSimProcess sim(dir_, "--rig rig.id=5 --rig faults.estop_open_at_s=0");
  const Result r = run("rig status --time-scale 4 --link " + sim.link());
  ASSERT_EQ(r.status, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("state: fault, fault estop_input\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("e-stop: demanded (pressed, or the circuit open)\n"), std::string::npos)
      << r.out;
  expect_usage_error("rig status", "--link");
  expect_usage_error("rig status --link loopback", "no rig behind it");
}

// The bring-up's logic is tested in lockstep (tests/rig/test_bringup.cpp); here the command:
// it asks on stdout, and with nobody at stdin it stops at the first question, writing nothing.
TEST_F(Cli, RigBringupAsksAndStopsWhenNobodyAnswers) {
  RigSimProcess sim(dir_, "--rig rig.id=5");
  const Result r = run("rig bringup --time-scale 4 --limits " + path("l.toml") + " --link " +
                       sim.link());
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("  rig id 5, control tick 1000 us, protocol version 1\n"),
            std::string::npos) << r.out;
  EXPECT_EQ(r.err,
            "orni: bringup stopped: no answer (input ended) to: Is this the rig you mean to bring "
            "up? [y/n]\n");
  EXPECT_FALSE(fs::exists(path("l.toml.bringup.json")));
  expect_usage_error("rig bringup --link " + sim.link(), "--limits");
  expect_usage_error("rig bringup --limits " + path("no/dir/l.toml") + " --link " + sim.link(),
                     "--limits");
}

// Every step of `orni rig bringup` against `orni rig-sim`: the operator's e-stop presses and
// calibration mass go to the rig-sim's console when the command asks for them, Enter when the
// rig-sim says they are done; to a limits file with the load-cell calibration and noise.
// At real time: at 4x the rig's 250 ms heartbeat watchdog is 62 ms of the host's time, and on a
// busy 2-core machine the host's heartbeats were seen 64 to 197 ms apart (the rig-sim's candump),
// so the servo step tripped it ("rig refused the jog: faulted", fault watchdog).
TEST_F(Cli, RigBringupEveryStepAgainstARigSim) {
  RigSimProcess sim(dir_, "--rig rig.id=6", /*console=*/true, /*speed=*/1);
  Interactive b("rig bringup --time-scale 1 --sample-timeout-ms 20000 --mass-g 200 --limits " +
                    path("l.toml") + " --link " + sim.link(),
                path("b.err"));
  int acks = 0;
  const auto console = [&](const std::string& line) {
    sim.console(line);
    ++acks;
    const bool answered = orni::test::eventually(
        [&] {
          const std::string o = slurp(path("rigsim.out"));
          int n = 0;
          for (auto at = o.find("rig-sim: console: "); at != std::string::npos;
               at = o.find("rig-sim: console: ", at + 1)) {
            ++n;
          }
          return n >= acks;
        },
        std::chrono::seconds(20));
    if (!answered) ADD_FAILURE() << "the rig-sim's console did not answer " << line;
  };
  const std::pair<const char*, const char*> deeds[] = {
      {"Press the e-stop", "estop.press=1"},         {"Release the e-stop", "estop.press=0"},
      {"Unplug the test connector", "estop.open=1"}, {"Plug the test connector", "estop.open=0"},
      {"Hang 200 g on +x", "load.mass_x_g=200"},     {"Remove the mass from +x", "load.mass_x_g=0"},
      {"Hang 200 g on +y", "load.mass_y_g=200"},     {"Remove the mass from +y", "load.mass_y_g=0"},
      {"Hang 200 g on -z", "load.mass_z_g=-200"},    {"Remove the mass from -z", "load.mass_z_g=0"}};
  int questions = 0;
  while (const auto l = b.line()) {
    const bool yn = l->find("[y/n]") != std::string::npos;
    const bool enter = l->find("press Enter.") != std::string::npos;
    if (!yn && !enter) continue;
    ++questions;
    for (const auto& [ask, deed] : deeds) {
      if (l->rfind(ask, 0) == 0) console(deed);
    }
    b.answer(yn ? "y" : "");
  }
  ASSERT_EQ(b.wait(), 0) << slurp(path("b.err")) << b.out();
  // identity, 4 + the connector question + 2 (e-stop), unloaded, 6 (masses), servos, play, look.
  EXPECT_EQ(questions, 1 + 6 + 1 + 6 + 3) << b.out();
  const orni::rig::Limits l = orni::rig::load_limits(path("l.toml"));
  EXPECT_EQ(l.rig_id, 6u);
  ASSERT_TRUE(l.loadcell && l.loadcell_noise);
  EXPECT_EQ(l.loadcell_noise->samples, 1000u);
  const std::string report = slurp(path("l.toml.bringup.md"));
  for (const char* s : {"## estop\n", "## loadcell\n", "## loadcell-cal\n", "## servos\n",
                        "## first-play\n", "- the operator saw the motion look right\n"}) {
    EXPECT_NE(report.find(s), std::string::npos) << s << "\n" << report;
  }
  EXPECT_NE(b.out().find("bringup: every step passed; the rig's limits are in " + path("l.toml")),
            std::string::npos) << b.out();
}

TEST_F(Cli, AFailedCalibrationLeavesTheOutputFileAsItWas) {
  write("l.toml", "precious\n");
  // Stuck from the rig's start: whenever the host comes, its first 200 ms of samples at rest
  // are one reading (tared to zero), so that is what aborts, before any servo nears a stop.
  RigSimProcess sim(dir_, "--stops-seed 2 --rig faults.stuck_loadcell_at_s=0");
  const Result r = run("calibrate servos --link " + sim.link() + " --out " + path("l.toml") + kSim);
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_EQ(r.err, "orni: calibration aborted: the load cell is stuck: the same reading (0, 0, 0 mN) for 200 ms\n");
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(slurp(path("l.toml")), "precious\n");
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find("l.toml."), std::string::npos) << e.path();
  }
}

TEST_F(Cli, CalibrateLoadcellNeedsAConfigurationAndAnOperator) {
  RigSimProcess sim(dir_, "--stops-seed 2 --rig rig.id=1");
  Result r = run("calibrate loadcell --mass-g 200 --link " + sim.link() + " --time-scale 4");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("no committed configuration"), std::string::npos) << r.err;
  // With a limits file to commit, it asks for the mass; stdin is closed: nobody is there.
  write("l.toml",
        "[rig]\nid = 1\ntick_us = 1000\ncalibrated_utc = \"x\"\nlimits_crc32 = 0\n"
        "[[channel]]\nmin_pulse_us = 1200\nmax_pulse_us = 1800\nrest_pulse_us = 1500\n"
        "max_speed_us_per_s = 4000\nmargin_us = 30\nspeed_fraction = 0.8\nmin_found_by = \"force\"\n"
        "max_found_by = \"force\"\nend_min_us = 0\nend_max_us = 0\nmeasured_speed_us_per_s = 5000\n");
  std::string text = slurp(path("l.toml"));
  const std::string ch = text.substr(text.find("[[channel]]"));
  text += ch + ch;
  orni::rig::Limits l;
  for (auto& c : l.channel) c.limits = {1200, 1800, 1500, 4000};
  char crc[16];
  std::snprintf(crc, sizeof crc, "0x%08X", l.crc32());
  text.replace(text.find("limits_crc32 = 0"), 16, std::string("limits_crc32 = ") + crc);
  write("l.toml", text);
  r = run("calibrate loadcell --mass-g 200 --limits " + path("l.toml") + " --link " + sim.link() +
          " --time-scale 4 --sample-timeout-ms 20000");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("calibrate: hang 200 g on +x"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("no operator: the input ended before the mass was placed on +x"),
            std::string::npos) << r.err;
  EXPECT_EQ(slurp(path("l.toml")), text);  // not rewritten
}

// ---- hostile input: every bad value, file or path is one line, exit 2, nothing written ------

namespace {

// A limits file the firmware accepts, for rig `id`.
orni::rig::Limits limits_for(std::uint32_t id) {
  orni::rig::Limits l;
  l.rig_id = id;
  l.calibrated_utc = "2026-12-18T00:00:00Z";
  for (auto& c : l.channel) {
    c.limits = {1200, 1800, 1500, 4000};
    c.margin_us = 30;
    c.speed_fraction = 0.8;
    c.min_found_by = c.max_found_by = orni::rig::FoundBy::force;
    c.measured_speed_us_per_s = 5000;
  }
  return l;
}

// `orni evolve --limits F` in simulation evolves under F's calibrated limits: the servo table
// the stand will play, with F's limits and the chosen policy as the run's drive.* settings (so a
// resume needs no file), and every flight's table policy in its metrics.
TEST_F(Cli, SimulationEvolvesUnderACalibratedLimitsFile) {
  orni::rig::save_limits(path("l.toml"), limits_for(1));
  const Result r = run("evolve --preset direct-sine --limits " + path("l.toml") +
                       " --table-policy scale --population 6 --generations 2 --threads 1"
                       " --set flight.duration_s=0.5 --out " + path("run"));
  ASSERT_EQ(r.status, 0) << r.err;
  std::map<std::string, std::string> config;
  {
    auto j = orni::evolve::Journal::open(path("run/run.db"));
    for (const auto& [k, v] : j.config()) config[k] = v;
  }
  EXPECT_EQ(config["drive.mode"], "servo-table");
  EXPECT_EQ(config["drive.policy"], "scale");
  EXPECT_EQ(config["drive.servo1.min_pulse_us"], "1200");
  EXPECT_EQ(config["drive.servo2.max_pulse_us"], "1800");
  EXPECT_EQ(config["drive.servo0.max_speed_us_per_s"], "4000");
  const auto best = nlohmann::json::parse(slurp(path("run/best.json")));
  EXPECT_TRUE(best["metrics"].contains("table_scale")) << best.dump();
  // A resume continues under the journal's limits, the file gone.
  fs::remove(path("l.toml"));
  const Result again = run("evolve --resume " + path("run/run.db"));
  EXPECT_EQ(again.status, 0) << again.err;
}

TEST_F(Cli, SimulationLimitsFlagsAreCheckedBeforeAnythingIsWritten) {
  write("bad.toml", "[rig]\nid = 1\n");
  expect_refused("evolve --limits " + path("bad.toml") + " --out " + path("run"),
                 path("bad.toml") + ": [rig] missing key 'tick_us'");
  expect_refused("evolve --table-policy scale --out " + path("run"),
                 "--table-policy in simulation goes with --limits");
  orni::rig::save_limits(path("l.toml"), limits_for(1));
  expect_refused("evolve --limits " + path("l.toml") + " --table-policy squash --out " + path("run"),
                 "table policy 'squash' is not refuse, clamp or scale");
}

// The id `orni rig-sim` says it serves ("rig-sim: rig N (...").
std::string served_rig_id(const std::string& out) {
  const std::string key = "rig-sim: rig ";
  const auto at = out.find(key);
  if (at == std::string::npos) return "";
  const auto end = out.find(' ', at + key.size());
  return out.substr(at + key.size(), end - at - key.size());
}

}  // namespace

// The general cause: CLI11's Range and PositiveNumber let NaN through (every comparison with
// NaN is false) and its integer conversion wraps "-1" to 2^64-1. Every numeric option now goes
// through one validator (finite, decimal, inside a documented range): each option here is one
// of the class, each refused with its own name.
TEST_F(Cli, EveryNumericOptionRefusesNanInfinityNegativesAndHugeValues) {
  const std::string log = " --log " + path("s.log");
  const std::string out = " --out " + path("run");
  const std::string rig = " --backend rig --link loopback --limits " + path("l.toml");
  orni::rig::save_limits(path("l.toml"), limits_for(1));
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"simulate --stand nan", "--stand: 'nan' is not a finite number"},
      {"simulate --stand inf", "--stand: 'inf' is not a finite number"},
      {"simulate --stand 1e9", "--stand: 1e9 is outside 0.01..3600"},
      {"simulate --stand 0x10", "--stand: '0x10' is not a finite number"},
      {"evolve --seed -1" + out, "--seed: '-1' is outside 0..18446744073709551615"},
      {"evolve --seed 18446744073709551616" + out, "--seed: '18446744073709551616' is outside"},
      {"evolve --seed 0x10" + out, "--seed: '0x10' is not a whole number"},
      {"evolve --generations 1e3" + out, "--generations: '1e3' is not a whole number"},
      {"evolve --generations 0" + out, "--generations: '0' is outside 1..1000000"},
      {"evolve --population nan" + out, "--population: 'nan' is not a whole number"},
      {"evolve --threads -1" + out, "--threads: '-1' is outside 0..4096"},
      {"evolve --batch 2.5" + out, "--batch: '2.5' is not a whole number"},
      {"evolve --time-scale nan" + rig + out, "--time-scale: 'nan' is not a finite number"},
      {"evolve --repeats 101" + rig + out, "--repeats: '101' is outside 1..100"},
      {"evolve --measure-cycles -3" + rig + out, "--measure-cycles: '-3' is outside 1..250"},
      {"evolve --mpi --mpi-timeout nan" + out, "--mpi-timeout: 'nan' is not a finite number"},
      {"rig-sim --stops-seed -1" + log, "--stops-seed: '-1' is outside 0..18446744073709551615"},
      {"rig-sim --speed nan" + log, "--speed: 'nan' is not a finite number"},
      {"rig-sim --speed 1000" + log, "--speed: 1000 is outside 0.01..100"},
      {"rig-sim --duration nan" + log, "--duration: 'nan' is not a finite number"},
      {"rig-sim --duration 1e308" + log, "--duration: 1e308 is outside 0..1000000"},
      {"rig-sim --duration -1" + log, "--duration: -1 is outside 0..1000000"},
      {"calibrate servos --dry-run --speed -1", "--speed: -1 is outside 1..65535"},
      {"calibrate servos --dry-run --speed nan", "--speed: 'nan' is not a finite number"},
      {"calibrate servos --dry-run --step nan", "--step: 'nan' is not a whole number"},
      {"calibrate servos --dry-run --jog-speed 0", "--jog-speed: '0' is outside 1..65535"},
      {"calibrate servos --dry-run --move-speed -5", "--move-speed: '-5' is outside"},
      {"calibrate servos --dry-run --settle-ms inf", "--settle-ms: 'inf' is not a finite number"},
      {"calibrate servos --dry-run --average-ms nan", "--average-ms: 'nan' is not a finite"},
      {"calibrate servos --dry-run --force-threshold nan", "--force-threshold: 'nan' is not"},
      {"calibrate servos --dry-run --follow-tolerance -1", "--follow-tolerance: '-1' is outside"},
      {"calibrate servos --dry-run --margin 1e9", "--margin: '1e9' is not a whole number"},
      {"calibrate servos --dry-run --speed-fraction nan", "--speed-fraction: 'nan' is not"},
      {"calibrate servos --dry-run --ceiling-force inf", "--ceiling-force: 'inf' is not"},
      {"calibrate servos --dry-run --ceiling-speed 70000", "--ceiling-speed: '70000' is outside"},
      {"calibrate servos --dry-run --ceiling-travel 0", "--ceiling-travel: '0' is outside"},
      {"calibrate servos --dry-run --search-trip nan", "--search-trip: 'nan' is not"},
      {"calibrate servos --dry-run --step-trip -1", "--step-trip: -1 is outside"},
      {"calibrate servos --dry-run --sample-timeout-ms inf", "--sample-timeout-ms: 'inf' is not"},
      {"calibrate servos --dry-run --jog-timeout-slack-ms nan", "--jog-timeout-slack-ms: 'nan'"},
      {"calibrate servos --dry-run --watchdog-ms 1", "--watchdog-ms: '1' is outside 20..5000"},
      {"calibrate servos --dry-run --gain 1.5", "--gain: '1.5' is not a whole number"},
      {"calibrate servos --dry-run --time-scale nan", "--time-scale: 'nan' is not a finite"},
      {"calibrate loadcell --link serial:/x@1000000 --mass-g nan", "--mass-g: 'nan' is not"},
      {"calibrate loadcell --link serial:/x@1000000 --mass-g 200 --settle-ms nan",
       "--settle-ms: 'nan'"},
      {"calibrate loadcell --link serial:/x@1000000 --mass-g 200 --average-ms inf",
       "--average-ms: 'inf'"},
      {"calibrate loadcell --link serial:/x@1000000 --mass-g 200 --zero-tolerance 2",
       "--zero-tolerance: 2 is outside 0..1"},
      {"calibrate loadcell --link serial:/x@1000000 --mass-g 200 --sample-timeout-ms nan",
       "--sample-timeout-ms: 'nan'"},
      {"calibrate loadcell --link serial:/x@1000000 --mass-g 200 --time-scale nan",
       "--time-scale: 'nan'"},
      {"limits upload --link serial:/x@1000000 --limits " + path("l.toml") + " --time-scale nan",
       "--time-scale: 'nan' is not a finite number"},
  };
  for (const auto& [args, what] : cases) expect_refused(args, what);
}

// The --set settings are checked for a finite value inside a documented maximum:
// flight.duration_s=1e308 overflowed the step count into a 0-step "completed" flight.
TEST_F(Cli, SetSettingsNeedFiniteValuesInsideTheirDocumentedRange) {
  expect_refused("simulate --set flight.duration_s=1e308",
                 "setting flight.duration_s: '1e308' must be <= 3600");
  expect_refused("simulate --set flight.duration_s=inf",
                 "setting flight.duration_s: 'inf' is not a finite number");
  expect_refused("simulate --set flight.dt_s=1e-300", "setting flight.dt_s: '1e-300' must be >= ");
  expect_refused("simulate --set aero.strips=100000", "setting aero.strips: '100000' must be <= 1000");
  expect_refused("evolve --set evolution.population=1e9 --out " + path("run"),
                 "setting evolution.population");
  expect_refused("rig-sim --set flight.duration_s=nan --log " + path("s.log"),
                 "setting flight.duration_s");
  expect_refused("rig-sim --rig servo0.tau_s=nan --log " + path("s.log"), "servo0.tau_s");
  expect_refused("rig-sim --rig rig.seed=-1 --log " + path("s.log"), "rig.seed");
  // The range is documented where the settings are listed.
  const Result r = run("presets show direct-sine");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("simulated time per evaluation, s (> 0, <= 3600)"), std::string::npos)
      << r.out;
}

// Files: an input is a regular file (a FIFO is refused before it is opened, so nothing hangs);
// an output's directory exists and nothing but a regular file is in its place.
TEST_F(Cli, FilesThatAreNotWhatTheyShouldBeAreRefusedWithoutBlockingOrWriting) {
  ASSERT_EQ(::mkfifo(path("fifo").c_str(), 0600), 0);
  fs::create_directories(path("adir"));
  write("afile", "precious\n");
  const std::string fifo = path("fifo");
  // FIFOs as inputs: refused at once (each case is killed after 20 s if it blocks).
  expect_refused("simulate --genome " + fifo, "is not a regular file");
  expect_refused("replay " + fifo, "replay " + fifo + " is a FIFO, not a regular file");
  expect_refused("report " + fifo, "report " + fifo + " is a FIFO, not a regular file");
  expect_refused("evolve --resume " + fifo, "--resume " + fifo + " is a FIFO");
  expect_refused("evolve --backend rig --link loopback --limits " + fifo + " --out " + path("run"),
                 fifo + ": is not a regular file");
  expect_refused("limits upload --link serial:/x@1000000 --limits " + fifo,
                 fifo + ": is not a regular file");
  expect_refused("calibrate loadcell --link serial:/x@1000000 --mass-g 200 --limits " + fifo,
                 fifo + ": is not a regular file");
  expect_refused("rig-sim --firmware qemu --image " + fifo + " --log " + path("q.log"),
                 "--image " + fifo + " is a FIFO");
  // Outputs: a directory, a missing parent, a FIFO in the way.
  expect_refused("simulate --set flight.duration_s=0.1 --trace " + path("adir"),
                 "--trace " + path("adir") + " is a directory, not a file to write");
  expect_refused("simulate --set flight.duration_s=0.1 --trace " + path("no/t.csv"),
                 "--trace " + path("no/t.csv") + ": " + path("no") + " is not a directory");
  expect_refused("evolve --out " + path("afile"),
                 "--out " + path("afile") + " is a regular file, not a directory");
  expect_refused("evolve --out " + path("afile/run"),
                 "--out " + path("afile/run") + ": " + path("afile") + " is a regular file, not a directory");
  expect_refused("report " + path("none.db") + " --out " + path("afile"), "report " + path("none.db"));
  expect_refused("replay " + path("afile") + " --out " + path("afile"),
                 "--out " + path("afile") + " is a regular file, not a directory");
  expect_refused("rig-sim --duration 0.1 --log " + path("adir"),
                 "--log " + path("adir") + " is a directory");
  expect_refused("rig-sim --duration 0.1 --log " + fifo, "--log " + fifo + " is a FIFO");
  expect_refused("rig-sim --duration 0.1 --flash " + path("adir") + " --log " + path("s.log"),
                 "--flash " + path("adir") + " is a directory, not a file to write");
  expect_refused("rig-sim --duration 0.1 --flash " + path("no/f.bin") + " --log " + path("s.log"),
                 "--flash " + path("no/f.bin") + ": " + path("no") + " is not a directory");
  expect_refused("calibrate servos --link serial:/x@1000000 --out " + path("adir"),
                 "--out " + path("adir") + " is a directory, not a file to write");
  expect_refused("rig-sim --duration 0.1 --log-iface 'orni0 123#00' --log " + path("s.log"),
                 "--log-iface: 'orni0 123#00' is not an interface name");
  EXPECT_EQ(slurp(path("afile")), "precious\n");
}

// A stale --pty-link is never reused: after a SIGKILL the old symlink is left behind, and a new
// rig-sim (or anything) may be given the same pty; a host using the old path would reach it.
TEST_F(Cli, AStaleOrTakenPtyLinkIsRefused) {
  const std::string link = path("rig.pty");
  // A rig-sim killed with SIGKILL leaves its symlink, now dangling.
  {
    const std::string cmd = "exec " + std::string(ORNI_BINARY) + " rig-sim --pty-link " + link +
                            " --log " + path("first.log") + " >/dev/null 2>&1 </dev/null";
    const pid_t pid = fork();
    if (pid == 0) {
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    orni::test::eventually([&] { return fs::is_symlink(link); });
    ASSERT_TRUE(fs::is_symlink(link));
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
  }
  ASSERT_TRUE(fs::is_symlink(fs::symlink_status(link)));
  const std::string target = fs::read_symlink(link).string();
  fs::remove(path("first.log"));
  expect_refused("rig-sim --duration 0.1 --pty-link " + link + " --log " + path("s.log"),
                 "--pty-link " + link + " is a stale symlink to " + target);
  // Pointing at something that exists (another rig-sim's pty, or a pty reused since): refused too.
  fs::remove(link);
  fs::create_symlink("/dev/null", link);
  expect_refused("rig-sim --duration 0.1 --pty-link " + link + " --log " + path("s.log"),
                 "--pty-link " + link + " already links to /dev/null");
  fs::remove(link);
  write("rig.pty", "not a link\n");
  expect_refused("rig-sim --duration 0.1 --link slcan-pty --pty-link " + link + " --log " +
                     path("s.log"),
                 "--pty-link " + link + " exists and is not a symlink");
  expect_refused("rig-sim --duration 0.1 --link serial:/x@1000000 --pty-link " + path("other") +
                     " --log " + path("s.log"),
                 "--pty-link is for --link pty or slcan-pty");
  EXPECT_EQ(slurp(link), "not a link\n");
}

// Every simulated rig its own id: set, stored in its flash file, or random (never the old
// universal 1), so a limits file or a stale path made for one rig is refused by another.
TEST_F(Cli, EachRigSimHasItsOwnRigId) {
  Result a = run("rig-sim --duration 0.05 --log " + path("a.log"));
  ASSERT_EQ(a.status, 0) << a.err;
  Result b = run("rig-sim --duration 0.05 --log " + path("b.log"));
  ASSERT_EQ(b.status, 0) << b.err;
  const std::string ida = served_rig_id(a.out), idb = served_rig_id(b.out);
  EXPECT_NE(a.out.find("rig-sim: rig " + ida + " (random; --rig rig.id=N fixes it)"),
            std::string::npos)
      << a.out;
  EXPECT_FALSE(ida.empty());
  EXPECT_NE(ida, "1");
  EXPECT_NE(ida, idb);
  // Set on the command line.
  Result c = run("rig-sim --duration 0.05 --rig rig.id=5 --log " + path("c.log"));
  ASSERT_EQ(c.status, 0) << c.err;
  EXPECT_NE(c.out.find("rig-sim: rig 5 (set by --rig rig.id)"), std::string::npos) << c.out;
  // Stored in the flash file by the rig that committed it.
  orni::proto::Config cfg = limits_for(4242).apply_to(orni::proto::Config{});
  for (std::size_t ax = 0; ax < 3; ++ax) {
    cfg.gain_uN_per_count[ax] = 1000;
    cfg.force_limit_mN[ax] = 20000;
  }
  cfg.watchdog_timeout_ms = 200;
  cfg.sample_rate_hz = 1000;
  std::uint8_t image[orni::fw::kConfigImageBytes];
  orni::fw::encode_config_image(cfg, orni::fw::Identity{4242, 1000}, image);
  std::ofstream(path("flash.bin"), std::ios::binary)
      .write(reinterpret_cast<const char*>(image), sizeof image);
  Result d = run("rig-sim --duration 0.05 --flash " + path("flash.bin") + " --log " + path("d.log"));
  ASSERT_EQ(d.status, 0) << d.err;
  EXPECT_NE(d.out.find("rig-sim: rig 4242 (stored in " + path("flash.bin") + ")"),
            std::string::npos)
      << d.out;
  EXPECT_NE(d.out.find("stored configuration loaded"), std::string::npos) << d.out;
}

// The closing summary reports the served link's receive-queue overflows (frames the rig never
// saw), beside the injected drops it already reported.
TEST_F(Cli, TheRigSimSummaryReportsReceiveQueueOverflows) {
  orni::rig::SimRigStats st;
  st.frames_in = 10;
  st.frames_out = 20;
  st.dropped_in = 1;
  orni::drivers::LinkStats ls;
  ls.decode_errors = 2;
  ls.rx_overflows = 7;
  EXPECT_EQ(orni::app::rig_sim_summary(1.5, st, ls, 30),
            "rig-sim: stopped at t=1.500 s: 10 frames in, 20 out, 1 dropped by injection, 2 decode "
            "errors, 7 receive-queue overflows, 0 late ticks; 30 lines logged");
  const Result r = run("rig-sim --duration 0.05 --log " + path("s.log"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find(" 0 receive-queue overflows, "), std::string::npos) << r.out;
}

// The session log records which way each frame went (python-can's R/T marker), so a host
// cannot forge rig-side lines by sending a rig-side id.
TEST_F(Cli, TheSessionLogMarksEveryFrameWithItsDirection) {
  RigSimProcess sim(dir_, "");
  {
    auto link = orni::drivers::open_link(sim.link());
    // A host frame with a rig-side id (0x420 servo): the rig ignores it; the log says host -> rig.
    link->send(orni::proto::Frame{0x420, 8, {0, 0, 0xDC, 0x05, 0xDC, 0x05, 0xDC, 0x05}});
    // A barrier, not a sleep: the rig takes frames in order, so once a config_get sent after
    // the forged frame is answered, the forged frame has been taken (and logged).
    orni::proto::msg::config_get q;
    q.key = static_cast<std::uint8_t>(orni::proto::ConfigKey::tick_us);
    link->send(orni::proto::encode(q));
    bool answered = false;
    for (int i = 0; i < 200 && !answered; ++i) {
      const auto f = link->receive(std::chrono::milliseconds(50));
      answered = f && f->id == static_cast<std::uint16_t>(orni::proto::MessageId::config_value);
    }
    ASSERT_TRUE(answered) << "the rig never answered the barrier";
  }
  sim.stop();
  const std::string log = slurp(path("s.log"));
  std::istringstream in(log);
  int forged = 0, from_rig = 0;
  for (std::string line; std::getline(in, line);) {
    ASSERT_GE(line.size(), 2u);
    const std::string mark = line.substr(line.size() - 2);
    ASSERT_TRUE(mark == " R" || mark == " T") << line;
    if (line.find(" orni0 420#0000DC05DC05DC05 ") != std::string::npos) {
      EXPECT_EQ(mark, " R") << line;
      ++forged;
    }
    // The rig's answer to the barrier (config_value, 0x220) is the rig's own: marked T.
    if (line.find(" orni0 220#") != std::string::npos) {
      EXPECT_EQ(mark, " T") << line;
      ++from_rig;
    }
  }
  EXPECT_EQ(forged, 1) << log;
  EXPECT_GE(from_rig, 1) << log;
}

// A journal is data, not a command: its rig.link decides where frames go only for a link on
// this machine. Edited to a network link, a resume refuses it (without connecting) and asks
// for --link; a local link is shown before it is used.
TEST_F(Cli, AResumeNeverFollowsAJournalsNetworkLinkAndShowsTheLinkItUses) {
  // A small finished run, its journal then edited as a hostile one would be.
  Result r = run("evolve --population 4 --generations 1 --set flight.duration_s=0.05 --threads 1"
                 " --out " + path("run"));
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string db = path("run/run.db");
  orni::rig::save_limits(path("l.toml"), limits_for(1));
  // A listener the edited link points to: it must never see a connection.
  const int srv = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK, 0);
  ASSERT_GE(srv, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(srv, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  ASSERT_EQ(::listen(srv, 4), 0);
  socklen_t len = sizeof addr;
  ASSERT_EQ(::getsockname(srv, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  const std::string tcp = "tcp:127.0.0.1:" + std::to_string(ntohs(addr.sin_port));
  {
    auto j = orni::evolve::Journal::open(db);
    j.set_meta("backend", "rig");
    j.set_meta("rig.link", tcp);
    j.set_meta("rig.limits", path("l.toml"));
  }
  const auto before = slurp(db);
  expect_usage_error("--bounded-by-timeout evolve --resume " + db,
                     "the journal's rig.link " + tcp + " is a network link");
  EXPECT_NE(run("evolve --resume " + db).err.find("give --link to resume on it"), std::string::npos);
  EXPECT_LT(::accept(srv, nullptr, nullptr), 0) << "the resume connected to " << tcp;
  ::close(srv);
  EXPECT_EQ(slurp(db), before);  // refused before anything was written
  // The journal's other numbers are checked like the options they came from.
  {
    auto j = orni::evolve::Journal::open(db);
    j.set_meta("rig.link", "serial:" + path("no-such-tty") + "@1000000");
    j.set_meta("rig.time_scale", "nan");
  }
  expect_usage_error("evolve --resume " + db, "the journal's rig.time_scale: 'nan' is not a finite");
  // A local link is used, and said first.
  {
    auto j = orni::evolve::Journal::open(db);
    j.set_meta("rig.time_scale", "1");
  }
  r = run("--bounded-by-timeout evolve --resume " + db);
  EXPECT_EQ(r.err.rfind("orni: rig link serial:" + path("no-such-tty") +
                            "@1000000 (stored in the journal)\n",
                        0),
            0u)
      << r.err;
}

// The stand journeys that broke at the seam (docs/rig.md): `--resume DIR/run.db --link X` was
// refused as needing --backend rig; a resume from another directory failed on the journal's
// relative limits path although the journal holds the file's content; a seeding that failed on
// a pattern mismatch left a run.db with the wrong config behind.
TEST_F(Cli, RigResumeTakesLinkAndStoredLimitsAndAFailedSeedingLeavesNoJournal) {
  Result r = run("evolve --population 4 --generations 1 --set flight.duration_s=0.05 --threads 1"
                 " --out " + path("run"));
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string db = path("run/run.db");
  {
    auto j = orni::evolve::Journal::open(db);
    j.set_meta("backend", "rig");
    j.set_meta("rig.link", "serial:" + path("gone-tty") + "@1000000");
    j.set_meta("rig.limits", "limits-beside-the-run.toml");  // relative: not in this directory
    j.set_meta("rig.limits_toml", orni::rig::format_limits(limits_for(1)));
  }
  // --link on resume is taken, and said first; the limits come from the journal's copy.
  const std::string tty = "serial:" + path("other-tty") + "@1000000";
  r = run("--bounded-by-timeout evolve --resume " + db + " --link " + tty);
  EXPECT_EQ(r.err.rfind("orni: rig link " + tty + " (from --link)\n", 0), 0u) << r.err;
  EXPECT_EQ(r.err.find("need --backend rig"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("limits-beside-the-run.toml: "), std::string::npos) << r.err;
  // A simulation run's journal takes no rig flags on resume.
  Result s = run("evolve --population 4 --generations 1 --set flight.duration_s=0.05 --threads 1"
                 " --out " + path("sim"));
  ASSERT_EQ(s.status, 0) << s.err;
  expect_usage_error("evolve --resume " + path("sim/run.db") + " --link " + tty,
                     "is a simulation run: --link");
  // Seeding a cable-Bezier stand run from a direct-sine run: refused, and no journal is left.
  orni::rig::save_limits(path("l.toml"), limits_for(1));
  expect_usage_error("evolve --backend rig --preset cable-bezier --link " + tty + " --limits " +
                         path("l.toml") + " --seed-from " + path("sim/run.db") + " --out " +
                         path("seeded"),
                     "evolved sine patterns, this run needs bezier");
  EXPECT_FALSE(fs::exists(path("seeded/run.db")));
}

// A stand run in which every table was refused measured nothing: one line, exit 4 (it used to
// say "run finished" with best 0 and exit 0).
TEST_F(Cli, ARigRunWhoseEveryTableWasRefusedExitsNonZero) {
  RigSimProcess rig(dir_, "--rig rig.id=1");
  // Limits 1490..1510 us: no random direct-sine pattern's table fits them.
  orni::rig::Limits l = limits_for(1);
  for (auto& c : l.channel) c.limits = {1490, 1510, 1500, 4000};
  orni::rig::save_limits(path("narrow.toml"), l);
  const Result r = run("evolve --backend rig --link " + rig.link() + " --limits " +
                       path("narrow.toml") + " --table-policy refuse --population 4"
                       " --generations 1 --time-scale 4 --out " + path("refused"));
  EXPECT_EQ(r.status, 4) << r.err;
  EXPECT_NE(r.err.find("orni: no trial was scored: 4 tables refused, the first: "),
            std::string::npos)
      << r.err;
}

// ---- orni rig clear-fault, tare, estop, play (issue 16) ---------------------------------------
// The commands' logic is tested in lockstep (tests/rig/test_rig_commands.cpp); here the
// commands against `orni rig-sim`: exit codes and their one line.

namespace {

// A rig-sim's state as `orni rig status` prints it ("state: fault, fault estop_message").
std::string state_line(const std::string& status_out) {
  const auto at = status_out.find("state: ");
  return at == std::string::npos ? "" : status_out.substr(at, status_out.find('\n', at) - at);
}

}  // namespace

TEST_F(Cli, RigEStopThenClearFaultThenTare) {
  RigSimProcess sim(dir_, "--rig rig.id=4");
  orni::rig::save_limits(path("l.toml"), limits_for(4));
  ASSERT_EQ(run("limits upload --time-scale 4 --link " + sim.link() + " --limits " + path("l.toml"))
                .status,
            0);
  Result r = run("rig estop --reason 9 --time-scale 4 --link " + sim.link());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, "rig 4: e-stop: the servos are cut, fault estop_message latched (orni rig "
                   "clear-fault lifts it)\n");
  EXPECT_EQ(state_line(run("rig status --time-scale 4 --link " + sim.link()).out),
            "state: fault, fault estop_message");
  r = run("rig clear-fault --time-scale 4 --link " + sim.link());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, "rig 4: cleared the estop_message fault; the rig is idle\n");
  EXPECT_EQ(state_line(run("rig status --time-scale 4 --link " + sim.link()).out),
            "state: idle, fault none");
  r = run("rig tare --samples 100 --time-scale 4 --link " + sim.link());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out, "rig 4: tared over 100 samples at rest\n");
  EXPECT_NE(run("rig status --time-scale 4 --link " + sim.link()).out.find("flags: limits valid, tared"),
            std::string::npos);
  expect_usage_error("rig clear-fault", "--link");
  expect_usage_error("rig tare --samples 0 --link " + sim.link(), "--samples");
  expect_usage_error("rig estop --reason 256 --link " + sim.link(), "--reason");
}

TEST_F(Cli, RigClearFaultAfterAnInjectedFaultAndRefusedForOneThatNeverClears) {
  {
    // The e-stop wire cut at t=0: refused while it stays open.
    RigSimProcess sim(dir_, "--rig rig.id=4 --rig faults.estop_open_at_s=0");
    const Result r = run("rig clear-fault --time-scale 4 --link " + sim.link());
    EXPECT_EQ(r.status, 1) << r.out;
    EXPECT_EQ(r.err, "orni: rig 4: the rig refused to clear its estop_input fault (faulted): it "
                     "clears once the e-stop input has read released at every step for 20 ms; "
                     "the e-stop is demanded (pressed, or the circuit open)\n");
  }
  {
    // A watchdog trip (a host that went away mid-arm) clears once heartbeats come again: the
    // clear-fault's own session brings them.
    RigSimProcess sim(dir_, "--rig rig.id=4");
    orni::rig::save_limits(path("l.toml"), limits_for(4));
    ASSERT_EQ(run("limits upload --time-scale 4 --link " + sim.link() + " --limits " +
                  path("l.toml")).status, 0);
    {
      auto s = orni::app::open_rig_session(sim.link(), 4);
      s->arm();
    }  // the session ends armed: no more heartbeats
    orni::test::eventually(
        [&] { return slurp(path("rigsim.out")).find("fault watchdog") != std::string::npos; },
        std::chrono::seconds(5));
    ASSERT_NE(slurp(path("rigsim.out")).find("fault watchdog"), std::string::npos);
    const Result r = run("rig clear-fault --time-scale 4 --link " + sim.link());
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(r.out, "rig 4: cleared the watchdog fault; the rig is idle\n");
  }
  RigSimProcess sim(dir_, "--rig rig.id=4 --rig faults.clock_mismatch_hz=150000000");
  const Result r = run("rig clear-fault --time-scale 4 --link " + sim.link());
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_EQ(r.err.rfind("orni: rig 4: the rig refused to clear its clock_mismatch fault (faulted): "
                        "it never clears: ", 0), 0u) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(state_line(run("rig status --time-scale 4 --link " + sim.link()).out),
            "state: fault, fault clock_mismatch");
}

// At real time, as the bring-up above: its one trial is exactly one (no abort from a late
// heartbeat on a busy machine; at 4x one was seen).
TEST_F(Cli, RigPlayMeasuresOneTrialWithinTheLimitsAndJournalsIt) {
  RigSimProcess sim(dir_, "--rig rig.id=4", /*console=*/false, /*speed=*/1);
  orni::rig::Limits wide = limits_for(4);
  for (auto& c : wide.channel) c.limits = {1000, 2000, 1500, 8000};
  orni::rig::save_limits(path("wide.toml"), wide);
  orni::rig::Limits narrow = limits_for(4);
  for (auto& c : narrow.channel) c.limits = {1490, 1510, 1500, 4000};
  orni::rig::save_limits(path("narrow.toml"), narrow);
  nlohmann::json g;
  g["preset"] = "direct-sine";
  // The demonstration's 2.6 Hz flap at 4 rad/s peak (+-14 deg), pitch the same, no sweep:
  // inside 1000..2000 us, outside 1490..1510 us.
  g["genes"] = std::vector<double>{-0.6, -0.5, -1.0, 0.0, -0.6, 0.0, 0.0};
  write("g.json", g.dump());
  // Beyond the limits: one line, before anything is written or moved.
  expect_refused("rig play " + path("g.json") + " --cycles 2 --time-scale 1 --link " + sim.link() +
                     " --limits " + path("narrow.toml") + " --journal " + path("no.db"),
                 "play refused: " + path("g.json") + " breaks the limits of " + path("narrow.toml"));
  Result r = run("rig play " + path("g.json") + " --cycles 2 --time-scale 1 --link " + sim.link() +
                 " --limits " + path("wide.toml") + " --journal " + path("play.db"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out.rfind("play: ", 0), 0u) << r.out;
  EXPECT_NE(r.out.find(" over 2 cycles); journal " + path("play.db") + "\n"), std::string::npos) << r.out;
  {
    auto j = orni::evolve::Journal::open_read_only(path("play.db"));
    EXPECT_EQ(j.meta("kind"), "play");
    EXPECT_EQ(j.meta("status"), "finished");
    const auto trials = orni::rig::trials(j);
    ASSERT_EQ(trials.size(), 1u);
    EXPECT_EQ(trials[0].outcome, orni::rig::TrialOutcome::scored);
    const auto summary = nlohmann::json::parse(trials[0].summary_json);
    EXPECT_EQ(summary["cycle_mean_z_N"].size(), 2u) << summary.dump();
    const auto gen = j.generation(0);
    ASSERT_EQ(gen.size(), 1u);
    ASSERT_TRUE(gen[0].result.has_value());
    EXPECT_EQ(gen[0].result->fitness, summary["fitness_N"].get<double>());
  }
  // The journal says which orni wrote it, and how it was asked to.
  {
    auto j = orni::evolve::Journal::open_read_only(path("play.db"));
    const std::string version = run("--version").out;
    EXPECT_EQ("orni " + j.meta("orni.version").value_or("?") + "\n", version);
    const std::string cmd = j.meta("orni.command_line").value_or("");
    EXPECT_NE(cmd.find(" rig play " + path("g.json") + " --cycles 2 "), std::string::npos) << cmd;
  }
  // Every sample of the trial, with its phase and the measured servo positions.
  r = run("report " + path("play.db") + " --out " + path("rep") + " --trials-csv " +
          path("t.csv") + " --trial-figures");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find(path("t.csv") + "\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(path("rep/trials/trial-1.png") + "\n"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(path("rep/trials/trial-1.svg")));
  std::istringstream csv(slurp(path("t.csv")));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "trial,individual,attempt,outcome,index,seq,phase,fx_N,fy_N,fz_N,cmd0_us,cmd1_us,"
                  "cmd2_us,meas0_us,meas1_us,meas2_us");
  std::map<std::string, int> phases;
  int rows = 0, with_measured = 0;
  while (std::getline(csv, line)) {
    ++rows;
    std::vector<std::string> cells;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    if (line.back() == ',') cells.push_back("");
    ASSERT_EQ(cells.size(), 16u) << line;
    EXPECT_EQ(cells[0], "1");
    ++phases[cells[6]];
    if (!cells[13].empty()) ++with_measured;
  }
  {
    auto j = orni::evolve::Journal::open_read_only(path("play.db"));
    const auto t = orni::rig::trials(j).at(0);
    EXPECT_EQ(rows, static_cast<int>(t.samples.size() / 24));
    const auto summary = nlohmann::json::parse(t.summary_json);
    EXPECT_EQ(phases["measured"], summary["samples_measured"].get<int>());
  }
  // Every phase the trial protocol plays has samples. Not "armed": the host sends the run as
  // soon as the arm is acknowledged, so how many samples fall between the two is the pty's and
  // the machine's timing (none, at times), not the protocol's.
  for (const char* ph : {"ramp-in", "settle", "measured", "ramp-out"}) {
    EXPECT_GT(phases[ph], 0) << ph;
  }
  EXPECT_NEAR(with_measured, rows / 10, 3);  // servo_measured every 10th sample
  // A table played as it is: one period of 200 samples at 1 ms, channel 0 +-80 us about rest.
  std::string table = "# us0,us1,us2\n";
  for (int k = 0; k < 200; ++k) {
    table += std::to_string(static_cast<int>(std::lround(1500 + 80 * std::sin(2 * M_PI * k / 200.0)))) +
             ",1500,1500\n";
  }
  write("t.csv", table);
  r = run("rig play " + path("t.csv") + " --cycles 2 --time-scale 1 --link " + sim.link() +
          " --limits " + path("wide.toml") + " --journal " + path("table.db"));
  ASSERT_EQ(r.status, 0) << r.err;
  {
    auto j = orni::evolve::Journal::open_read_only(path("table.db"));
    const auto t = orni::rig::trials(j).at(0);
    EXPECT_EQ(t.outcome, orni::rig::TrialOutcome::scored);
    EXPECT_EQ(t.table.size(), 200u * 6u);
    EXPECT_EQ(t.table.substr(0, 6), std::string("\xDC\x05\xDC\x05\xDC\x05", 6));  // 1500 x 3
  }
  ASSERT_EQ(run("report " + path("table.db") + " --out " + path("trep")).status, 0);
  write("far.csv", table + "2100,1500,1500\n");
  expect_refused("rig play " + path("far.csv") + " --time-scale 4 --link " + sim.link() +
                     " --limits " + path("wide.toml") + " --journal " + path("no.db"),
                 "play refused: " + path("far.csv") + " breaks the limits of " + path("wide.toml") +
                     ": channel 0 sample 200 at 2100 us is outside 1000..2000 us");
  write("bad.csv", "1500,1500\n1500,1500,1500\n");
  expect_refused("rig play " + path("bad.csv") + " --time-scale 4 --link " + sim.link() +
                     " --limits " + path("wide.toml") + " --journal " + path("no.db"),
                 "bad.csv line 1: not three pulses us0,us1,us2");
  // A play journal is never overwritten.
  expect_refused("rig play " + path("g.json") + " --time-scale 4 --link " + sim.link() +
                     " --limits " + path("wide.toml") + " --journal " + path("play.db"),
                 "exists");
}

// `orni calibrate loadcell` from start to stored gains against `orni rig-sim`: the operator's
// mass goes on the simulated stand through the rig-sim's console when the command asks for it,
// Enter when the rig-sim says it is there.
TEST_F(Cli, CalibrateLoadcellEndToEndAgainstARigSim) {
  const std::array<double, 3> truth = {850, 1200, -1000};  // counts per N
  RigSimProcess sim(dir_, "--rig rig.id=4 --rig loadcell.counts_per_N_x=850 --rig "
                          "loadcell.counts_per_N_y=1200 --rig loadcell.counts_per_N_z=-1000",
                    /*console=*/true);
  orni::rig::save_limits(path("l.toml"), limits_for(4));
  Interactive cal("calibrate loadcell --mass-g 200 --limits " + path("l.toml") + " --link " +
                      sim.link() + " --time-scale 4 --sample-timeout-ms 20000",
                  path("cal.err"));
  int acks = 0;
  const auto wait_ack = [&] {
    ++acks;
    const bool answered = orni::test::eventually(
        [&] {
          const std::string o = slurp(path("rigsim.out"));
          int n = 0;
          for (auto at = o.find("rig-sim: console: "); at != std::string::npos;
               at = o.find("rig-sim: console: ", at + 1)) {
            ++n;
          }
          return n >= acks;
        },
        std::chrono::seconds(20));
    if (!answered) ADD_FAILURE() << "the rig-sim's console did not answer";
  };
  std::string where;  // the axis the mass is on, e.g. "x"
  int prompts = 0;
  while (const auto l = cal.line()) {
    std::string axis, sign;
    if (l->rfind("calibrate: hang 200 g on ", 0) == 0) {
      sign = l->substr(25, 1);
      axis = l->substr(26, 1);
      sim.console("load.mass_" + axis + "_g=" + (sign == "-" ? "-200" : "200"));
    } else if (l->rfind("calibrate: remove the mass from ", 0) == 0) {
      axis = l->substr(33, 1);
      sim.console("load.mass_" + axis + "_g=0");
    } else {
      continue;
    }
    ++prompts;
    wait_ack();
    cal.answer("");
  }
  ASSERT_EQ(cal.wait(), 0) << slurp(path("cal.err")) << cal.out();
  EXPECT_EQ(prompts, 6) << cal.out();
  EXPECT_NE(slurp(path("rigsim.out")).find("rig-sim: console: 200 g on the stand, pulling -z"),
            std::string::npos);
  const orni::rig::Limits l = orni::rig::load_limits(path("l.toml"));
  ASSERT_TRUE(l.loadcell.has_value());
  auto s = orni::app::open_rig_session(sim.link(), 4);
  const orni::proto::Config stored = s->read_config();
  for (std::size_t a = 0; a < 3; ++a) {
    SCOPED_TRACE(a);
    const double want = 1e6 / truth[a];  // uN per count
    EXPECT_NEAR(l.loadcell->gain_uN_per_count[a], want, std::abs(want) * 0.01);
    EXPECT_EQ(stored.gain_uN_per_count[a], l.loadcell->gain_uN_per_count[a]);
  }
}

// ---- orni --version, unknown subcommands ------------------------------------------------------

TEST_F(Cli, VersionAndUnknownSubcommands) {
  const Result v = run("--version");
  EXPECT_EQ(v.status, 0);
  EXPECT_EQ(v.out.rfind("orni ", 0), 0u) << v.out;
  EXPECT_EQ(std::count(v.out.begin(), v.out.end(), '\n'), 1) << v.out;
  EXPECT_EQ(v.out.find("unknown"), std::string::npos) << v.out;  // built from a git checkout
  expect_usage_error("frobnicate", "unknown subcommand 'frobnicate' of orni (one of: simulate,");
  expect_usage_error("rig sttus --link x", "unknown subcommand 'sttus' of orni rig (one of: status,");
  expect_usage_error("calibrate lodcell", "unknown subcommand 'lodcell' of orni calibrate");
  // A run's journal records the orni and the command line that made it, and those that resumed it.
  ASSERT_EQ(run("evolve --population 4 --generations 1 --set flight.duration_s=0.05 --threads 1"
                " --out " + path("run")).status, 0);
  ASSERT_EQ(run("evolve --resume " + path("run/run.db") + " --threads 1").status, 0);
  auto j = orni::evolve::Journal::open_read_only(path("run/run.db"));
  EXPECT_EQ("orni " + j.meta("orni.version").value_or("?") + "\n", v.out);
  EXPECT_NE(j.meta("orni.command_line").value_or("").find(" evolve --population 4 --generations 1 "),
            std::string::npos);
  EXPECT_NE(j.meta("orni.resumed_command_line").value_or("").find(" evolve --resume " + path("run/run.db")),
            std::string::npos);
  EXPECT_EQ(j.meta("orni.resumed_version"), j.meta("orni.version"));
}

// The help shows each option's default as CLI11 captured it from the argument struct the option
// fills (or, where the struct holds 0 for "not given", the value a new run uses): the defaults
// below are read from those structs, so a changed default cannot leave the help behind.
TEST_F(Cli, HelpShowsTheDefaultsTheCommandUses) {
  // The entry of `option` in a help text: from its line to the next option's.
  const auto entry = [](const std::string& help, const std::string& option) {
    const std::size_t at = help.find("\n  " + option + " ");
    if (at == std::string::npos) return std::string("(no " + option + ")");
    return help.substr(at + 1, help.find("\n  -", at + 1) - at - 1);
  };
  const auto shown = [](auto value) {
    std::ostringstream s;
    s << value;
    return "(default " + s.str() + ")";
  };
  const orni::rig::CalibrationPlan plan;
  const Result servos = run("calibrate servos --help");
  ASSERT_EQ(servos.status, 0);
  EXPECT_NE(entry(servos.out, "--step").find(shown(plan.step_us)), std::string::npos);
  EXPECT_NE(entry(servos.out, "--jog-speed").find(shown(plan.jog_speed_us_per_s)), std::string::npos);
  EXPECT_NE(entry(servos.out, "--ceiling-travel").find(shown(plan.ceiling_travel_us)),
            std::string::npos);
  EXPECT_NE(entry(servos.out, "--range").find("(default " + std::to_string(plan.range_min_us) + ":" +
                                              std::to_string(plan.range_max_us) + ")"),
            std::string::npos);
  // 0 there means "derived by a probe": no number shown.
  EXPECT_EQ(entry(servos.out, "--search-trip").find("(default 0)"), std::string::npos);
  EXPECT_NE(entry(servos.out, "--search-trip").find("(default: derived by a probe)"),
            std::string::npos);

  const Result loadcell = run("calibrate loadcell --help");
  const orni::rig::LoadcellPlan lplan;
  EXPECT_NE(entry(loadcell.out, "--settle-ms").find(shown(lplan.settle_ms)), std::string::npos);
  // Required: the struct's value is never used, none is shown.
  EXPECT_EQ(entry(loadcell.out, "--mass-g").find("(default"), std::string::npos);

  const orni::app::RigSimArgs rs;
  const Result rigsim = run("rig-sim --help");
  EXPECT_NE(entry(rigsim.out, "--log-iface").find(shown(rs.log_iface)), std::string::npos);
  EXPECT_NE(entry(rigsim.out, "--log-keep").find(shown(rs.log_keep)), std::string::npos);
  EXPECT_NE(entry(rigsim.out, "--gap").find(shown(rs.gap)), std::string::npos);

  const orni::app::EvolveArgs ea;
  const Result evolve = run("evolve --help");
  EXPECT_NE(entry(evolve.out, "--seed").find(shown(ea.seed)), std::string::npos);
  EXPECT_NE(entry(evolve.out, "--mpi-timeout").find(shown(ea.mpi_timeout_s)), std::string::npos);
  EXPECT_NE(entry(evolve.out, "--budget").find(shown(orni::app::kDefaultBudget)), std::string::npos);
  EXPECT_NE(entry(evolve.out, "--repeats").find(shown(orni::app::kDefaultRepeats)),
            std::string::npos);
  EXPECT_EQ(entry(evolve.out, "--generations").find("(default 0)"), std::string::npos);
  // The range stays the validator's, the default is not glued to it ("..100=1").
  EXPECT_EQ(evolve.out.find("100=1"), std::string::npos);
}
