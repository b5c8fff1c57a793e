// The guided bring-up against the simulated rig in lockstep, with a scripted operator who does
// to the simulated e-stop loop what each question asks (or, to break it, does not).
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "rig/bringup.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

namespace fs = std::filesystem;

struct Script final : BringupOperator {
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
    return "";
  }
  void say(const std::string& line) override { said.push_back(line); }
  SimRig& rig;
  bool dead_button = false;  // the button's wire goes nowhere
  bool nc_loop = true;       // false: a loop wired so that opening it reads "no stop"
  bool connector = true;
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

TEST_F(Bringup, EveryStepAgainstTheSimulatedRigAndARerunResumesPastThem) {
  test::LockstepRig r(cfg());
  r.session().connect();
  Script op(r.sim());
  const BringupOutcome out = run_bringup(r.session(), op, opt_);
  EXPECT_TRUE(out.complete);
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
  // Run again: nothing is asked, every step is skipped.
  Script again(r.sim());
  const BringupOutcome second = run_bringup(r.session(), again, opt_);
  EXPECT_TRUE(second.complete);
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
  EXPECT_TRUE(run_bringup(r.session(), op, opt_).complete);
  EXPECT_NE(slurp(opt_.report_path).find("no test connector: the open-circuit test was not made"),
            std::string::npos);
}

TEST_F(Bringup, AStateFileOfAnotherRigIsRefused) {
  {
    test::LockstepRig r(cfg(12));
    r.session().connect();
    Script op(r.sim());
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

}  // namespace
}  // namespace orni::rig
