// The `orni` command as a user meets it: exit codes, one-line errors, files left behind.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>

#include "drivers/link.hpp"
#include "protocols/codec.hpp"
#include "rig/qemu_board.hpp"

#include "rig/limits.hpp"
#include "rig/sim_rig.hpp"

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
  void TearDown() override { fs::remove_all(dir_); }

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
  Result run(const std::string& args) const {
    const std::string cmd = std::string(ORNI_BINARY) + " " + args + " >" + path("out") + " 2>" +
                            path("err") + " </dev/null";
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
  expect_usage_error("simulate --genome " + path("range.json"), "gene 3 is 1.5");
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
  const Result r = run("rig-sim --duration 0.1 --log " + path("no/such/dir/s.log"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("cannot create the session log"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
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
  const Result r = run("rig-sim --firmware qemu --image " + path("none.elf") + " --duration 0.1");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("no MCU image at " + path("none.elf")), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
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
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!fs::exists(path("board.pty")) && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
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

// `orni rig-sim` on a pty in the background, at 4x real time, until the test ends (stopped by
// its pid).
class RigSimProcess {
 public:
  RigSimProcess(const fs::path& dir, const std::string& args) : pty_((dir / "rig.pty").string()) {
    const std::string cmd = "exec " + std::string(ORNI_BINARY) + " rig-sim --link pty --speed 4" +
                            " --pty-link " + pty_ + " --log " + (dir / "s.log").string() + " " +
                            args + " >" + (dir / "rigsim.out").string() + " 2>&1 </dev/null";
    pid_ = fork();
    if (pid_ == 0) {
      execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    for (int i = 0; i < 1000 && !fs::is_symlink(pty_); ++i) usleep(10000);
    EXPECT_TRUE(fs::is_symlink(pty_)) << "rig-sim did not come up";
  }
  ~RigSimProcess() { stop(); }
  void stop() {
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
    EXPECT_NE(u.out.find("limits: rig 9 enforces "), std::string::npos) << u.out;
    std::string other = slurp(path("l.toml"));
    other.replace(other.find("id = 9"), 6, "id = 8");
    write("other.toml", other);
    expect_usage_error("limits upload --link " + sim.link() + " --limits " + path("other.toml") +
                           " --time-scale 4",
                       "other.toml: is for rig 8, but this is rig 9");
  }
  // Restarted on the same flash file, the rig starts with the calibrated limits.
  RigSimProcess again(dir_, "--stops-seed 3 --rig rig.id=9 --flash " + flash);
  usleep(200000);
  EXPECT_NE(slurp(path("rigsim.out")).find("stored configuration loaded"), std::string::npos)
      << slurp(path("rigsim.out"));
}

TEST_F(Cli, AFailedCalibrationLeavesTheOutputFileAsItWas) {
  write("l.toml", "precious\n");
  RigSimProcess sim(dir_, "--stops-seed 2 --rig faults.stuck_loadcell_at_s=4");
  const Result r = run("calibrate servos --link " + sim.link() + " --out " + path("l.toml") + kSim);
  EXPECT_EQ(r.status, 1) << r.out;
  // A reading stuck while a servo presses on a stop can be above the force ceiling, which then
  // aborts first (as in test_calibrate): either way the calibration stops and writes nothing.
  EXPECT_TRUE(r.err.find("orni: calibration aborted: the load cell is stuck") != std::string::npos ||
              (r.err.find("orni: calibration aborted: ") != std::string::npos &&
               r.err.find("above the ceiling") != std::string::npos))
      << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(slurp(path("l.toml")), "precious\n");
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find("l.toml."), std::string::npos) << e.path();
  }
}

TEST_F(Cli, CalibrateLoadcellNeedsAConfigurationAndAnOperator) {
  RigSimProcess sim(dir_, "--stops-seed 2");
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
