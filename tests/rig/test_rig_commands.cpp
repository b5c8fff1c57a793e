// `orni rig clear-fault`, `tare` and `estop` (rig/rig_commands.hpp) against the simulated rig in
// lockstep (tests/rig/lockstep_rig.hpp): the firmware decides every answer; the host's line
// names the fault and what it waits for. Also the simulated rig's calibration mass and its
// board clock check, which these commands and `orni calibrate loadcell` are tested with.
#include <gtest/gtest.h>

#include <cmath>

#include "rig/rig_commands.hpp"
#include "rig/sim_rig.hpp"
#include "tests/rig/lockstep_host.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
using proto::FaultCode;
using proto::State;

class CmdRig : public test::LockstepRig {
 public:
  explicit CmdRig(SimRigConfig cfg) : LockstepRig(cfg), cfg_(std::move(cfg)) {
    session().connect();
  }
  void configure() { session().configure(test::LockstepHost::config_for(cfg_)); }
  void wait_rig(double rig_s) {
    session().idle(std::chrono::microseconds(std::llround(rig_s * 1e6)));
  }
  // The mean force the stream reads over `n` samples, N.
  std::array<double, 3> mean_force_N(std::size_t n) {
    session().take_samples();
    session().capture(true);
    EXPECT_TRUE(session().wait_samples(n, 2s));
    session().capture(false);
    const auto samples = session().take_samples();
    std::array<double, 3> m = {0, 0, 0};
    for (const auto& s : samples) {
      for (std::size_t a = 0; a < 3; ++a) m[a] += s.force_mN[a] * 1e-3 / static_cast<double>(samples.size());
    }
    return m;
  }

 private:
  SimRigConfig cfg_;
};

SimRigConfig rig_with(const std::vector<std::string>& settings) {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.identity.rig_id = 7;
  for (const auto& s : settings) set_sim_rig(c, s);
  return c;
}

TEST(RigClearFault, AnInjectedEStopIsRefusedWhileHeldAndClearedOnceReleased) {
  CmdRig r(rig_with({"faults.estop_at_s=0.05"}));
  r.configure();
  r.wait_rig(0.1);
  ASSERT_EQ(r.session().status().fault, FaultCode::estop_input);
  CommandOutcome o = clear_fault(r.session());
  EXPECT_FALSE(o.ok);
  EXPECT_EQ(o.line,
            "rig 7: the rig refused to clear its estop_input fault (faulted): it clears once the "
            "e-stop input has read released at every step for 20 ms; the e-stop is demanded "
            "(pressed, or the circuit open)");
  EXPECT_EQ(r.sim().core().state(), State::fault);
  r.sim().press_estop(false);
  r.wait_rig(0.05);
  o = clear_fault(r.session());
  EXPECT_TRUE(o.ok) << o.line;
  EXPECT_EQ(o.line, "rig 7: cleared the estop_input fault; the rig is idle");
  EXPECT_EQ(r.sim().core().state(), State::idle);
  // Nothing left to clear: the firmware says wrong_state, the command says so and succeeds.
  o = clear_fault(r.session());
  EXPECT_TRUE(o.ok);
  EXPECT_EQ(o.line, "rig 7: no fault to clear (the rig is idle)");
}

TEST(RigClearFault, AWrongBoardClockNeverClears) {
  CmdRig r(rig_with({"faults.clock_mismatch_hz=150000000"}));
  r.wait_rig(0.2);
  ASSERT_EQ(r.session().status().fault, FaultCode::clock_mismatch);
  for (int i = 0; i < 3; ++i) {
    const CommandOutcome o = clear_fault(r.session());
    EXPECT_FALSE(o.ok);
    EXPECT_EQ(o.line.rfind("rig 7: the rig refused to clear its clock_mismatch fault (faulted): it "
                           "never clears: the board's core clock differs",
                           0),
              0u)
        << o.line;
    r.wait_rig(0.5);
  }
  EXPECT_EQ(r.sim().core().state(), State::fault);
  EXPECT_EQ(r.sim().core().fault_code(), FaultCode::clock_mismatch);
}

TEST(RigClearFault, TheHostsWordsFollowTheFirmwaresRule) {
  for (FaultCode f : {FaultCode::estop_message, FaultCode::estop_input, FaultCode::watchdog,
                      FaultCode::over_force, FaultCode::stale_loadcell,
                      FaultCode::protocol_version}) {
    EXPECT_TRUE(fault_ever_clears(f));
    EXPECT_EQ(clear_condition(f).rfind("clears ", 0), 0u) << clear_condition(f);
  }
  for (FaultCode f : {FaultCode::internal, FaultCode::clock_mismatch}) {
    EXPECT_FALSE(fault_ever_clears(f));
    EXPECT_EQ(clear_condition(f).rfind("never clears", 0), 0u);
  }
}

TEST(RigEStop, CutsAnArmedRigAndLatchesAFaultThatClearFaultLifts) {
  CmdRig r(rig_with({}));
  r.configure();
  r.session().arm();
  r.wait_rig(0.05);
  ASSERT_NE(r.sim().commanded_pulse_us(0), 0);
  CommandOutcome o = estop(r.session(), 42);
  EXPECT_TRUE(o.ok) << o.line;
  EXPECT_EQ(o.line, "rig 7: e-stop: the servos are cut, fault estop_message latched (orni rig "
                    "clear-fault lifts it)");
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(r.sim().commanded_pulse_us(ch), 0) << ch;
  EXPECT_EQ(r.sim().core().fault_code(), FaultCode::estop_message);
  o = clear_fault(r.session());
  EXPECT_TRUE(o.ok) << o.line;
  EXPECT_EQ(r.sim().core().state(), State::idle);
}

TEST(RigTare, ALoadAtRestReadsZeroAfterTheTare) {
  CmdRig r(rig_with({}));
  r.configure();
  r.sim().set_external_load_N(sim::Vec3(0, 0.3, 0));
  r.wait_rig(0.05);
  const auto before = r.mean_force_N(100);
  EXPECT_NEAR(before[1], 0.3, 0.01);
  const CommandOutcome o = tare(r.session(), 200);
  EXPECT_TRUE(o.ok) << o.line;
  EXPECT_EQ(o.line, "rig 7: tared over 200 samples at rest");
  const auto after = r.mean_force_N(200);
  for (std::size_t a = 0; a < 3; ++a) EXPECT_NEAR(after[a], 0, 0.003) << a;
}

// The simulated rig's calibration mass: m x g on one axis, signed, one axis at a time.
TEST(SimRigMass, AMassWeighsOnItsAxisOnlyAndMovesToAnother) {
  SimRigConfig cfg = rig_with({"load.mass_y_g=100"});
  CmdRig r(cfg);
  r.wait_rig(0.01);
  const sim::Vec3 with_setting = r.sim().true_force_N();
  r.sim().place_mass(1, 0);
  r.wait_rig(0.01);
  const sim::Vec3 rest = r.sim().true_force_N();
  const double g = sim::preset("direct-sine").model.gravity_mps2;
  EXPECT_NEAR(with_setting.y() - rest.y(), 0.100 * g, 1e-3);
  r.sim().place_mass(0, 250);
  r.wait_rig(0.01);
  EXPECT_NEAR(r.sim().true_force_N().x() - rest.x(), 0.250 * g, 1e-3);
  r.sim().place_mass(2, -200);  // hung from the stand: the +x mass comes off
  r.wait_rig(0.01);
  EXPECT_NEAR(r.sim().true_force_N().x() - rest.x(), 0, 1e-3);
  EXPECT_NEAR(r.sim().true_force_N().z() - rest.z(), -0.200 * g, 1e-3);
  EXPECT_EQ(r.sim().masses_g(), (std::array<double, 3>{0, 0, -200}));
  EXPECT_THROW(r.sim().place_mass(3, 1), std::invalid_argument);
  EXPECT_THROW(r.sim().place_mass(0, std::nan("")), std::invalid_argument);
  SimRigConfig two = default_sim_rig("direct-sine");
  set_sim_rig(two, "load.mass_x_g=10");
  set_sim_rig(two, "load.mass_z_g=10");
  EXPECT_THROW(check_sim_rig(two), std::invalid_argument);
}

}  // namespace
}  // namespace orni::rig
