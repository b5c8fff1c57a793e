// The guided bring-up against the simulated rig in lockstep, with a scripted operator who does
// to the simulated rig what each question asks (the e-stop loop, the calibration mass) or, to
// break it, does not; through every step to a limits file, and stopped at each kind of fault.
#include <gtest/gtest.h>

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "rig/bringup.hpp"
#include "rig/calibrate.hpp"
#include "rig/limits.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

namespace fs = std::filesystem;

struct Script : BringupOperator {
  explicit Script(SimRig& r) : rig(r) {}
  std::string ask(const std::string& q) override {
    asked.push_back(q);
    const auto has = [&](const char* s) { return q.find(s) != std::string::npos; };
    if (has("Press the e-stop") && !dead_button) rig.press_estop(true);
    if (has("Release the e-stop")) rig.press_estop(false);
    if (has("Unplug the test connector") && nc_loop) rig.open_estop_circuit(true);
    if (has("Plug the test connector back")) rig.open_estop_circuit(false);
    if (has("Is this the rig")) return "y";
    if (has("test connector? [y/n]")) return connector ? "y" : "n";
    // "Hang 200 g on +x ...", "Remove the mass from -z ...": the mass on the simulated stand.
    for (int a = 0; a < 3; ++a) {
      for (const char* sign : {"+", "-"}) {
        const std::string where = std::string(sign) + "xyz"[a];
        if (has(("g on " + where).c_str())) rig.place_mass(a, (sign[0] == '+' ? 1 : -1) * mass_g);
        if (has(("mass from " + where).c_str())) rig.place_mass(a, 0);
      }
    }
    if (has("Start? [y/n]")) return start ? "y" : "n";
    if (has("look right")) return looked_right ? "y" : "n";
    return "";
  }
  void say(const std::string& line) override { said.push_back(line); }
  SimRig& rig;
  bool dead_button = false;  // the button's wire goes nowhere
  bool nc_loop = true;       // false: a loop wired so that opening it reads "no stop"
  bool connector = true;
  bool start = true;         // the servos may move
  bool looked_right = true;  // the first play
  double mass_g = 200;
  std::vector<std::string> asked, said;
};

class Bringup : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("orni-bringup-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    opt_.state_path = (dir_ / "limits.toml.bringup.json").string();
    opt_.report_path = (dir_ / "limits.toml.bringup.md").string();
    opt_.limits_path = (dir_ / "limits.toml").string();
    opt_.loadcell = quick_loadcell();
    opt_.calibrated_utc = [] { return std::string("2026-12-18T12:00:00Z"); };
  }
  // The simulated mass does not swing: a short settle.
  static LoadcellPlan quick_loadcell() {
    LoadcellPlan p;
    p.mass_g = 200;
    p.settle_ms = 100;
    p.average_ms = 300;
    return p;
  }
  void TearDown() override { fs::remove_all(dir_); }
  static SimRigConfig cfg(std::uint32_t id = 12) {
    SimRigConfig c = default_sim_rig("direct-sine");
    c.identity.rig_id = id;
    return c;
  }
  std::string slurp(const std::string& p) {
    std::ifstream in(p);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  fs::path dir_;
  BringupOptions opt_;
};

TEST_F(Bringup, TheFirstStepsAgainstTheSimulatedRigAndARerunResumesPastThem) {
  test::LockstepRig r(cfg());
  r.session().connect();
  Script op(r.sim());
  opt_.until = "estop";
  const BringupOutcome out = run_bringup(r.session(), op, opt_);
  EXPECT_FALSE(out.complete);
  EXPECT_EQ(out.passed, (std::vector<std::string>{"identity", "clock", "estop"}));
  EXPECT_EQ(r.sim().core().state(), proto::State::idle);  // the e-stop fault cleared
  const std::string report = slurp(opt_.report_path);
  for (const char* s : {"# Bring-up of rig 12\n", "## identity\n", "- rig id 12, control tick 1000 us",
                        "## clock\n\n- the board made no clock check",
                        "- the rig showed the e-stop pressed\n",
                        "- the rig showed the open circuit as a stop\n",
                        "- the rig showed the loop closed again\n"}) {
    EXPECT_NE(report.find(s), std::string::npos) << s << "\n" << report;
  }
  EXPECT_NE(slurp(opt_.state_path).find("\"rig_id\": 12"), std::string::npos);
  EXPECT_FALSE(fs::exists(opt_.limits_path));  // written only by the servos step
  // Run again: nothing is asked, every step is skipped.
  Script again(r.sim());
  const BringupOutcome second = run_bringup(r.session(), again, opt_);
  EXPECT_FALSE(second.complete);
  EXPECT_TRUE(second.passed.empty());
  EXPECT_EQ(second.skipped.size(), 3u);
  EXPECT_TRUE(again.asked.empty());
}

TEST_F(Bringup, AStepThatFailsKeepsTheStepsBeforeItAndResumesThere) {
  test::LockstepRig r(cfg());
  r.session().connect();
  Script op(r.sim());
  op.dead_button = true;
  try {
    run_bringup(r.session(), op, opt_);
    FAIL() << "a dead e-stop button passed";
  } catch (const BringupStopped& e) {
    EXPECT_STREQ(e.what(),
                 "e-stop: the rig did not show the e-stop pressed within 2000 ms: the input does "
                 "not follow the button: check the wiring to the e-stop pin");
  }
  const std::string state = slurp(opt_.state_path);
  EXPECT_NE(state.find("\"clock\""), std::string::npos);
  EXPECT_EQ(state.find("\"estop\""), std::string::npos);
  Script fixed(r.sim());
  opt_.until = "estop";
  const BringupOutcome out = run_bringup(r.session(), fixed, opt_);
  EXPECT_EQ(out.skipped, (std::vector<std::string>{"identity", "clock"}));
  EXPECT_EQ(out.passed, (std::vector<std::string>{"estop"}));
}

TEST_F(Bringup, ALoopThatIsNotNormallyClosedFailsTheOpenCircuitTest) {
  test::LockstepRig r(cfg());
  r.session().connect();
  Script op(r.sim());
  op.nc_loop = false;
  try {
    run_bringup(r.session(), op, opt_);
    FAIL() << "an open loop that does not stop the rig passed";
  } catch (const BringupStopped& e) {
    EXPECT_NE(std::string(e.what()).find("an open loop must stop the rig: the wiring is not NC"),
              std::string::npos)
        << e.what();
  }
}

TEST_F(Bringup, WithoutATestConnectorTheReportSaysSo) {
  test::LockstepRig r(cfg());
  r.session().connect();
  Script op(r.sim());
  op.connector = false;
  opt_.until = "estop";
  EXPECT_EQ(run_bringup(r.session(), op, opt_).passed.size(), 3u);
  EXPECT_NE(slurp(opt_.report_path).find("no test connector: the open-circuit test was not made"),
            std::string::npos);
}

TEST_F(Bringup, AStateFileOfAnotherRigIsRefused) {
  {
    test::LockstepRig r(cfg(12));
    r.session().connect();
    Script op(r.sim());
    opt_.until = "identity";
    run_bringup(r.session(), op, opt_);
  }
  test::LockstepRig other(cfg(13));
  other.session().connect();
  Script op(other.sim());
  try {
    run_bringup(other.session(), op, opt_);
    FAIL() << "another rig's bring-up record was taken";
  } catch (const BringupStopped& e) {
    EXPECT_EQ(std::string(e.what()),
              opt_.state_path + ": is the bring-up of rig 12, but this is rig 13");
  }
  EXPECT_TRUE(op.asked.empty());
}

// What `orni calibrate loadcell` then `orni calibrate servos` find on a rig like `c`, in the
// bring-up's order, as the limits file they make together.
Limits calibrated_alone(const SimRigConfig& c, const BringupOptions& o) {
  test::LockstepRig r(c);
  r.session().connect();
  LoadcellPlan p = o.loadcell;
  p.base = nominal_config(o.servos);
  const Operator place = [&r](int axis, int sign, LoadStep step, double mass_g) {
    r.sim().place_mass(axis, step == LoadStep::place ? sign * mass_g : 0.0);
  };
  const LoadCellCalibration cal = calibrate_loadcell(r.session(), p, place);
  Limits l = calibrate_servos(r.session(), o.servos);
  l.loadcell = cal;
  return l;
}

TEST_F(Bringup, EveryStepToALimitsFileThatHoldsWhatCalibrationFinds) {
  test::LockstepRig r(cfg());
  r.session().connect();
  Script op(r.sim());
  const BringupOutcome out = run_bringup(r.session(), op, opt_);
  EXPECT_TRUE(out.complete);
  EXPECT_EQ(out.passed, (std::vector<std::string>{"identity", "clock", "estop", "loadcell",
                                                  "loadcell-cal", "servos", "first-play"}));
  // The file `orni evolve --backend rig --limits F` reads: it parses, is this rig's, and holds
  // exactly what the two calibrations find on the same rig and seed.
  const Limits l = load_limits(opt_.limits_path);
  check_limits_match(l, opt_.limits_path, 12, 1000);
  ASSERT_TRUE(l.loadcell && l.loadcell_noise);
  Limits alone = calibrated_alone(cfg(), opt_);
  alone.calibrated_utc = "2026-12-18T12:00:00Z";
  alone.loadcell_noise = l.loadcell_noise;
  // The figures that depend on when each calibration runs (the bring-up's earlier steps take
  // rig time and noise draws): a step response's speed is read from the 100 Hz feedback, so
  // where the step falls among the readings moves it by up to a few us/s (its slew limit with
  // it): within 1 %; a gain or offset whose true value lies near a rounding boundary (the
  // simulated cell's 3 counts of noise over 300 samples) may round the other way: within 1.
  // Everything else byte for byte.
  for (std::size_t a = 0; a < 3; ++a) {
    SCOPED_TRACE("axis " + std::to_string(a));
    EXPECT_NEAR(l.loadcell->gain_uN_per_count[a], alone.loadcell->gain_uN_per_count[a], 1);
    EXPECT_NEAR(l.loadcell->offset_counts[a], alone.loadcell->offset_counts[a], 1);
  }
  alone.loadcell = l.loadcell;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    SCOPED_TRACE("channel " + std::to_string(ch));
    EXPECT_NEAR(l.channel[ch].measured_speed_us_per_s, alone.channel[ch].measured_speed_us_per_s,
                0.01 * alone.channel[ch].measured_speed_us_per_s);
    alone.channel[ch].measured_speed_us_per_s = l.channel[ch].measured_speed_us_per_s;
    alone.channel[ch].limits.max_speed_us_per_s = l.channel[ch].limits.max_speed_us_per_s;
  }
  EXPECT_EQ(slurp(opt_.limits_path), format_limits(alone));
  // The noise: the simulated cell's 3 counts (1000 samples: within 10 %); the zero its offsets.
  for (std::size_t a = 0; a < 3; ++a) {
    SCOPED_TRACE(a);
    EXPECT_NEAR(l.loadcell_noise->sd_counts[a], 3.0, 0.3);
    EXPECT_EQ(l.loadcell_noise->samples, 1000u);
  }
  EXPECT_NEAR(l.loadcell_noise->mean_counts[0], 1200, 1.0);
  EXPECT_NEAR(l.loadcell_noise->mean_counts[1], -800, 1.0);
  const std::string report = slurp(opt_.report_path);
  for (const char* s : {"## loadcell\n\n- axis x: mean ", "## loadcell-cal\n\n- axis x: gain ",
                        "## servos\n\n- channel 0: ", "## first-play\n\n- played 500 samples a cycle",
                        "- the operator saw the motion look right\n"}) {
    EXPECT_NE(report.find(s), std::string::npos) << s << "\n" << report;
  }
  EXPECT_EQ(r.sim().core().state(), proto::State::idle);
}

TEST_F(Bringup, ADeadLoadCellStopsAtTheLoadcellStep) {
  SimRigConfig c = cfg();
  c.faults.dead_loadcell_at_s = 0;
  test::LockstepRig r(c);
  r.session().connect();
  Script op(r.sim());
  try {
    run_bringup(r.session(), op, opt_);
    FAIL() << "a dead load cell passed";
  } catch (const BringupStopped& e) {
    EXPECT_STREQ(e.what(),
                 "loadcell: dead: no conversions from axis x, y, z (the reading does not follow "
                 "an offset change): the board reads the three HX711 together, so one that never "
                 "converts stops all: check each HX711's DOUT and SCK wiring and its supply");
  }
  const std::string state = slurp(opt_.state_path);
  EXPECT_NE(state.find("\"estop\""), std::string::npos);
  EXPECT_EQ(state.find("\"loadcell\""), std::string::npos);
  EXPECT_FALSE(fs::exists(opt_.limits_path));
}

TEST_F(Bringup, AStuckAxisStopsAtTheLoadcellStepNamingIt) {
  SimRigConfig c = cfg();
  c.faults.stuck_loadcell_at_s = 0;
  c.faults.stuck_loadcell_axis = 1;
  test::LockstepRig r(c);
  r.session().connect();
  Script op(r.sim());
  try {
    run_bringup(r.session(), op, opt_);
    FAIL() << "a stuck axis passed";
  } catch (const BringupStopped& e) {
    // Stuck from the rig's start: the amplifier's register never left 0.
    EXPECT_STREQ(e.what(),
                 "loadcell: axis y stuck: the same reading (0 counts) in all 1000 samples: check "
                 "the wiring of axis y's HX711 (DOUT and SCK)");
  }
  EXPECT_EQ(slurp(opt_.state_path).find("\"loadcell\""), std::string::npos);
  EXPECT_FALSE(fs::exists(opt_.limits_path));
}

// The bring-up stopped at servos (the operator not ready), then resumed: the passed steps
// skipped, the load-cell figures of the state carried into the limits file, byte for byte the
// file of an uninterrupted run.
TEST_F(Bringup, AResumeAfterAStopAtServosEndsWithTheSameLimitsFile) {
  std::string whole;
  {
    test::LockstepRig r(cfg());
    r.session().connect();
    Script op(r.sim());
    ASSERT_TRUE(run_bringup(r.session(), op, opt_).complete);
    whole = slurp(opt_.limits_path);
    for (const auto& p : {opt_.limits_path, opt_.state_path, opt_.report_path}) fs::remove(p);
  }
  test::LockstepRig r(cfg());
  r.session().connect();
  Script op(r.sim());
  op.start = false;
  try {
    run_bringup(r.session(), op, opt_);
    FAIL() << "the servos were calibrated without the operator";
  } catch (const BringupStopped& e) {
    EXPECT_STREQ(e.what(), "servos: the operator did not start the calibration; nothing moved");
  }
  EXPECT_FALSE(fs::exists(opt_.limits_path));
  EXPECT_NE(slurp(opt_.state_path).find("\"loadcell-cal\""), std::string::npos);
  EXPECT_EQ(slurp(opt_.state_path).find("\"servos\""), std::string::npos);
  Script again(r.sim());
  const BringupOutcome out = run_bringup(r.session(), again, opt_);
  EXPECT_EQ(out.skipped, (std::vector<std::string>{"identity", "clock", "estop", "loadcell",
                                                   "loadcell-cal"}));
  EXPECT_EQ(out.passed, (std::vector<std::string>{"servos", "first-play"}));
  EXPECT_EQ(slurp(opt_.limits_path), whole);
}

// Ctrl-C in the middle of the servo calibration: the servos back at rest, nothing written, and
// the bring-up resumes at servos. (The resumed calibration finds the same limits; its measured
// speed depends on where the step falls among the 100 Hz feedback readings, so it may differ
// by a few us/s from an uninterrupted run's.)
TEST_F(Bringup, CtrlCDuringTheServoCalibrationWritesNothingAndResumesThere) {
  test::LockstepRig r(cfg());
  r.session().connect();
  std::atomic<bool> stop{false};
  struct Interrupting : Script {
    using Script::Script;
    void say(const std::string& line) override {
      Script::say(line);
      if (line.find("channel 0 down: end of travel") != std::string::npos) flag->store(true);
    }
    std::atomic<bool>* flag = nullptr;
  } op(r.sim());
  op.flag = &stop;
  opt_.interrupt = &stop;
  try {
    run_bringup(r.session(), op, opt_);
    FAIL() << "the interrupt did not stop the bring-up";
  } catch (const BringupStopped& e) {
    EXPECT_EQ(std::string(e.what()),
              "servos: calibration interrupted: stopped by the operator; the servos are back at "
              "rest and the rig disarmed with its previous configuration; " +
                  opt_.limits_path + " was not written: run the bring-up again to resume at servos");
  }
  EXPECT_FALSE(fs::exists(opt_.limits_path));
  EXPECT_EQ(r.sim().core().state(), proto::State::idle);
  for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(r.sim().servo_position_us(ch), 1500, 3.0) << ch;
  stop.store(false);
  Script again(r.sim());
  const BringupOutcome out = run_bringup(r.session(), again, opt_);
  EXPECT_EQ(out.passed, (std::vector<std::string>{"servos", "first-play"}));
  const Limits l = load_limits(opt_.limits_path);
  for (std::size_t ch = 0; ch < 3; ++ch) {
    EXPECT_EQ(l.channel[ch].limits.min_pulse_us, 1125) << ch;
    EXPECT_EQ(l.channel[ch].limits.max_pulse_us, 1875) << ch;
  }
}

}  // namespace
}  // namespace orni::rig
