// The simulated rig: the real firmware core against the stand plant, driven by a host in
// lockstep over the in-process loopback. Physics checked against hand-computed values (the
// ornithopter's weight on the load cell), hidden end stops, servo speed, and every injected fault.
#include <gtest/gtest.h>

#include <algorithm>

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>

#include "rig/sim_rig.hpp"
#include "tests/rig/lockstep_host.hpp"

namespace orni::rig {
namespace {

namespace msg = proto::msg;
using test::LockstepHost;
using test::Table;
using proto::ConfigKey;
using proto::FaultCode;
using proto::State;

SimRigConfig quiet_rig() {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.loadcell.noise_counts = 0;
  return c;
}

// Configured, heartbeat running, a few ticks for the stream to start and the e-stop to settle
// (the firmware holds the rig for 20 ms of quiet reads after start-up).
void ready(LockstepHost& h) {
  ASSERT_EQ(h.configure(LockstepHost::config_for(h.rig().config())), proto::Reject::ok);
  h.tick(20);
  while (h.rig().core().estop_held()) h.tick();
}

double mean_force_z_mN(const LockstepHost& h, std::size_t from) {
  const auto lc = h.all<msg::loadcell>(from);
  EXPECT_FALSE(lc.empty());
  double s = 0;
  for (const auto& m : lc) s += m.force_z_mN;
  return s / static_cast<double>(lc.size());
}

TEST(SimRig, IdleRigSendsStatusTenTimesASecondAndNoStreamBeforeConfiguration) {
  LockstepHost h(quiet_rig());
  h.tick(1001);  // the first step starts the clock: 1000 ms of step time
  const auto st = h.all<msg::status>();
  EXPECT_EQ(st.size(), 10u);
  EXPECT_EQ(st.back().state, static_cast<std::uint8_t>(State::idle));
  EXPECT_TRUE(h.all<msg::loadcell>().empty());
  EXPECT_EQ(h.rig().time_us(), 1001000u);
}

TEST(SimRig, LoadCellReadsTheOrnithoptersWeight) {
  // Body 30 g + four wings of 5 g, at rest on the stand: the cell reads -m g on z, and nothing
  // on x and y (the default gain is 1 mN per count and the configured offsets are the true ones).
  LockstepHost h(quiet_rig());
  ready(h);
  const std::size_t m = h.mark();
  h.tick(200);
  const double weight_mN = -0.050 * 9.81 * 1000;
  EXPECT_NEAR(mean_force_z_mN(h, m), weight_mN, 2.0);
  const auto lc = h.all<msg::loadcell>(m);
  ASSERT_GE(lc.size(), 199u);
  EXPECT_NEAR(lc.back().force_x_mN, 0, 1);
  EXPECT_NEAR(lc.back().force_y_mN, 0, 1);
  // Sequence numbers count up without gaps.
  for (std::size_t i = 1; i < lc.size(); ++i) {
    EXPECT_EQ(static_cast<std::uint16_t>(lc[i].seq - lc[i - 1].seq), 1);
  }
}

TEST(SimRig, TareZeroesTheWeightAndAnExternalLoadShowsUpInNewtons) {
  LockstepHost h(quiet_rig());
  ready(h);
  msg::tare t;
  t.samples = 50;
  h.send(t);
  h.tick(60);
  ASSERT_TRUE(h.rig().core().tared());
  std::size_t m = h.mark();
  h.tick(50);
  EXPECT_NEAR(mean_force_z_mN(h, m), 0, 1.0);
  // 100 g hung on the stand: -981 mN on z.
  h.rig().set_external_load_N(sim::Vec3(0, 0, -0.100 * 9.81));
  h.tick(5);
  m = h.mark();
  h.tick(50);
  EXPECT_NEAR(mean_force_z_mN(h, m), -981, 1.0);
}

TEST(SimRig, NoiseAndQuantisationGiveIntegerCountsAroundTheTruth) {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.loadcell.noise_counts = 20;
  LockstepHost h(c);
  ready(h);
  const std::size_t m = h.mark();
  h.tick(2000);
  const auto lc = h.all<msg::loadcell>(m);
  double s = 0, s2 = 0;
  for (const auto& x : lc) {
    s += x.force_x_mN;
    s2 += static_cast<double>(x.force_x_mN) * x.force_x_mN;
  }
  const double n = static_cast<double>(lc.size());
  const double mean = s / n, sd = std::sqrt(s2 / n - mean * mean);
  EXPECT_NEAR(mean, 0, 2.0);   // 20/sqrt(2000) = 0.45 standard error
  EXPECT_NEAR(sd, 20, 2.0);
}

TEST(SimRig, JogMovesTheServoAndFeedbackReportsWhereItIs) {
  LockstepHost h(quiet_rig());
  ready(h);
  h.arm();
  h.tick(10);
  ASSERT_EQ(h.rig().core().state(), State::armed);
  EXPECT_NEAR(h.rig().servo_position_us(0), 1500, 1.0);
  h.jog(0, 1700, 2000);  // 200 us at 2000 us/s: 0.1 s
  h.tick(200);
  EXPECT_NEAR(h.rig().servo_position_us(0), 1700, 2.0);
  const auto fb = h.last<msg::servo_measured>();
  ASSERT_TRUE(fb);
  EXPECT_NEAR(fb->pulse0_us, 1700, 2);
  EXPECT_NEAR(fb->pulse1_us, 1500, 2);
}

TEST(SimRig, TheServoNeverBeatsItsOwnTopSpeed) {
  // Firmware slew allows 5000 us/s, the servo does 3000: it lags the command.
  SimRigConfig c = quiet_rig();
  c.servo[1].max_speed_us_per_s = 3000;
  LockstepHost h(c);
  ready(h);
  h.arm();
  h.tick(5);
  h.jog(1, 1800, 20000);
  double prev = h.rig().servo_position_us(1);
  double fastest = 0;
  for (int i = 0; i < 200; ++i) {
    h.tick();
    const double p = h.rig().servo_position_us(1);
    fastest = std::max(fastest, (p - prev) / 1e-3);
    prev = p;
  }
  EXPECT_LE(fastest, 3000 * 1.02);
  EXPECT_GE(fastest, 3000 * 0.9);
  EXPECT_NEAR(h.rig().servo_position_us(1), 1800, 2.0);
}

TEST(SimRig, AHiddenStopHoldsTheServoAndPushesOnTheLoadCell) {
  SimRigConfig c = quiet_rig();
  c.servo[0].stop_hi_us = 1750;
  LockstepHost h(c);
  ready(h);
  msg::tare t;
  t.samples = 20;
  h.send(t);
  h.tick(30);
  h.arm();
  h.tick(5);
  h.jog(0, 1800, 1000);  // the firmware allows 1800 (max 2000); the mechanism stops at 1750
  h.tick(400);
  EXPECT_NEAR(h.rig().servo_position_us(0), 1750, 2.5);
  EXPECT_EQ(h.rig().commanded_pulse_us(0), 1800);
  // 50 us of overtravel at 0.05 N/us: 2.5 N up on z (channel 0 pushes along z).
  const std::size_t m = h.mark();
  h.tick(20);
  EXPECT_NEAR(mean_force_z_mN(h, m), 2500, 20);
  const auto fb = h.last<msg::servo_measured>();
  ASSERT_TRUE(fb);
  EXPECT_NEAR(fb->pulse0_us, 1750, 3);  // feedback shows the servo not following
}

TEST(SimRig, StopContactBeyondTheForceLimitTripsTheFirmware) {
  SimRigConfig c = quiet_rig();
  c.servo[0].stop_hi_us = 1600;
  c.servo[0].stall_force_N = 8;  // 100 us of overtravel: 5 N of contact
  LockstepHost h(c);
  proto::Config f = LockstepHost::config_for(c);
  // The jog's first 1 us step jolts the stand by 3.2 N (the servo model changes speed within a
  // plant step, and the cell averages over the tick); the weight (-490 mN) plus up to 5 N of
  // contact trips it past that.
  f.force_limit_mN[2] = 4000;
  ASSERT_EQ(h.configure(f), proto::Reject::ok);
  h.tick(21);  // the stream started, the e-stop settled
  h.arm();
  h.tick(5);
  h.jog(0, 1700, 1000);
  h.tick(300);
  EXPECT_EQ(h.rig().core().state(), State::fault);
  EXPECT_EQ(h.rig().core().fault_code(), FaultCode::over_force);
  const auto fault = h.last<msg::fault>();
  ASSERT_TRUE(fault);
  EXPECT_EQ(fault->channel, 2);  // axis z
  EXPECT_GT(fault->value, 4000);
}

TEST(SimRig, ATablePlaysOnTheServosAndFlappingChangesTheForce) {
  LockstepHost h(quiet_rig());
  ready(h);
  // 200 ms period, +-150 us on flap (+-15 deg): well inside speed (4712 us/s peak < 6000).
  Table t;
  for (int k = 0; k < 200; ++k) {
    const double a = std::sin(2 * M_PI * k / 200.0);
    t.push_back({static_cast<std::uint16_t>(std::lround(1500 + 150 * a)), 1500, 1500});
  }
  ASSERT_EQ(h.upload(t).result, 0);
  h.arm();
  h.tick(5);
  msg::run r;
  r.cycles = 5;
  r.ramp_in_cycles = 1;
  r.ramp_out_cycles = 1;
  h.send(r);
  h.tick(300);  // into steady
  ASSERT_EQ(h.rig().core().state(), State::running);
  // The servo follows the commanded pulse within the position loop's lag.
  double worst = 0;
  for (int i = 0; i < 200; ++i) {
    h.tick();
    worst = std::max(worst, std::abs(h.rig().servo_position_us(0) - h.rig().commanded_pulse_us(0)));
  }
  // At the peak speed v = 4712 us/s the lag's own share is v tau = 19 us, but a servo that can
  // brake only at a = 300000 us/s^2 goes that fast only e = ((v + h)^2 - h^2) / 2a = 38.2 us
  // short of its pulse (h = a dt / 2 = 75 us/s, dt 0.5 ms: sim/servo_drive.hpp), and it follows
  // the pulse a tick late (v x 1 ms = 4.7 us): at most 43 us.
  EXPECT_LT(worst, 43);
  EXPECT_GT(worst, 19);
  // The force on z swings with the flapping (drag of the wings), beyond the weight alone.
  const auto lc = h.all<msg::loadcell>(h.mark() - 400);
  int lo = 0, hi = -100000;
  lo = 100000;
  for (const auto& m : lc) {
    lo = std::min<int>(lo, m.force_z_mN);
    hi = std::max<int>(hi, m.force_z_mN);
  }
  EXPECT_GT(hi - lo, 20);
  h.tick(1000);
  EXPECT_EQ(h.rig().core().state(), State::armed);  // done, holding rest
  EXPECT_NEAR(h.rig().servo_position_us(0), 1500, 2);
}

TEST(SimRig, DeadLoadCellTripsStaleWithinTwoPeriods) {
  SimRigConfig c = quiet_rig();
  c.faults.dead_loadcell_at_s = 0.5;
  LockstepHost h(c);
  ready(h);
  h.arm();
  h.tick(600 - static_cast<int>(h.rig().stats().ticks));
  EXPECT_EQ(h.rig().core().state(), State::fault);
  EXPECT_EQ(h.rig().core().fault_code(), FaultCode::stale_loadcell);
}

TEST(SimRig, StuckLoadCellRepeatsTheSameCountsExactly) {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.loadcell.noise_counts = 10;
  c.faults.stuck_loadcell_at_s = 0.2;
  LockstepHost h(c);
  ready(h);
  h.tick(250);
  const std::size_t m = h.mark();
  h.tick(100);
  const auto lc = h.all<msg::loadcell>(m);
  ASSERT_GE(lc.size(), 99u);
  for (const auto& x : lc) {
    EXPECT_EQ(x.force_x_mN, lc.front().force_x_mN);
    EXPECT_EQ(x.force_z_mN, lc.front().force_z_mN);
  }
  // Not a firmware fault: the samples keep coming. Catching it is the host's job.
  EXPECT_NE(h.rig().core().state(), State::fault);
}

TEST(SimRig, DroppedFramesAreCountedAndAllDroppedStarvesTheWatchdog) {
  SimRigConfig c = quiet_rig();
  c.faults.drop_every = 3;
  LockstepHost h(c);
  h.tick(1000);
  EXPECT_EQ(h.rig().stats().dropped_out, h.rig().stats().frames_out / 2);  // 1 in 3 of all tried
  EXPECT_GT(h.rig().stats().dropped_in, 0u);

  SimRigConfig all = quiet_rig();
  all.faults.drop_every = 1;
  LockstepHost g(all);
  // Configured directly on the core is impossible: with every frame lost the host cannot even
  // configure. Nothing ever reaches the core, and the rig stays idle and silent.
  g.tick(500);
  EXPECT_EQ(g.rig().stats().frames_in, 0u);
  EXPECT_TRUE(g.received().empty());
  EXPECT_EQ(g.rig().core().state(), State::idle);
}

TEST(SimRig, ACutLinkParksTheServosAndLatchesTheWatchdog) {
  SimRigConfig c = quiet_rig();
  c.faults.cut_link_at_s = 0.3;
  LockstepHost h(c);
  ready(h);
  h.arm();
  h.tick(5);
  h.jog(2, 1700, 2000);
  h.tick(150);
  ASSERT_GT(h.rig().servo_position_us(2), 1650);
  h.tick(400);  // cut at 0.3 s, watchdog 200 ms later
  EXPECT_TRUE(h.rig().link_cut());
  EXPECT_FALSE(h.host_link().up());
  EXPECT_EQ(h.rig().core().fault_code(), FaultCode::watchdog);
  // Parked at rest, then the pulses cut.
  h.tick(1000);
  EXPECT_NEAR(h.rig().servo_position_us(2), 1500, 1);
  EXPECT_EQ(h.rig().commanded_pulse_us(2), fw::kNoPulse);
}

TEST(SimRig, ARigBehindRealTimeStillTakesItsFramesEveryTick) {
  // run() at a speed no CPU can follow: every tick is late, so the wait for frames between
  // ticks never opens. Heartbeats sent while it runs must still reach the core (as the MCU's
  // receive interrupt would take them), or a slow host would trip the watchdog.
  LockstepHost h(quiet_rig());
  ready(h);
  h.arm();
  const std::uint64_t in_before = h.rig().stats().frames_in;
  int sent = 0;
  const std::uint64_t last_tick = h.rig().stats().ticks + 1000;
  bool sent_at_last_tick = false;
  h.rig().run(1e6, 1.0, [&](const SimRig& r) {
    if (r.stats().ticks % 20 == 0) {  // straight onto the wire: no pump() as send() does
      sent_at_last_tick = r.stats().ticks == last_tick;
      msg::heartbeat hb;
      hb.protocol_version = proto::kProtocolVersion;
      hb.counter = static_cast<std::uint8_t>(sent);
      hb.host_time_ms = static_cast<std::uint32_t>(r.time_us() / 1000);
      h.host_link().send(proto::encode(hb));
      ++sent;
    }
  });
  EXPECT_GT(h.rig().stats().late_ticks, 900u);
  // Every one but a heartbeat sent after the last tick, which is still on the wire.
  ASSERT_EQ(h.rig().stats().ticks, last_tick);
  EXPECT_EQ(h.rig().stats().frames_in - in_before,
            static_cast<std::uint64_t>(sent - (sent_at_last_tick ? 1 : 0)));
  EXPECT_EQ(h.rig().core().state(), State::armed);  // 1 s of rig time, no watchdog fault
}

TEST(SimRig, EStopInputCutsThePulsesAtOnce) {
  SimRigConfig c = quiet_rig();
  c.faults.estop_at_s = 0.25;
  LockstepHost h(c);
  ready(h);
  h.arm();
  h.tick(5);
  h.jog(0, 1650, 2000);
  h.tick(250 - static_cast<int>(h.rig().stats().ticks) - 1);
  EXPECT_NE(h.rig().commanded_pulse_us(0), fw::kNoPulse);
  h.tick(1);
  EXPECT_EQ(h.rig().core().fault_code(), FaultCode::estop_input);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(h.rig().commanded_pulse_us(ch), fw::kNoPulse);
}

// The e-stop loop is normally closed: a cut wire stops the rig exactly as a press does, and it
// holds the rig until the loop has been closed for the firmware's debounce time.
TEST(SimRig, AnOpenEStopCircuitStopsTheRigAndHoldsItUntilClosed) {
  SimRigConfig c = quiet_rig();
  c.faults.estop_open_at_s = 0.25;
  LockstepHost h(c);
  ready(h);
  h.arm();
  h.tick(5);
  h.jog(0, 1650, 2000);
  h.tick(250 - static_cast<int>(h.rig().stats().ticks) - 1);
  ASSERT_EQ(h.rig().core().state(), State::armed);
  EXPECT_FALSE(h.rig().estop_demanded());
  h.tick(1);
  EXPECT_TRUE(h.rig().estop_demanded());
  EXPECT_EQ(h.rig().core().fault_code(), FaultCode::estop_input);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(h.rig().commanded_pulse_us(ch), fw::kNoPulse);
  // Open for half a second: every clear refused, nothing driven.
  for (int i = 0; i < 5; ++i) {
    h.tick(100);
    h.control(3);
    h.tick(1);
    EXPECT_EQ(h.rig().core().state(), State::fault);
    for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(h.rig().commanded_pulse_us(ch), fw::kNoPulse);
  }
  const auto st = h.all<msg::status>();
  ASSERT_FALSE(st.empty());
  EXPECT_EQ(st.back().flags & (8 | 128), 8 | 128);
  // The wire repaired: the clear is taken once the loop has read closed for 20 ms of ticks.
  h.rig().open_estop_circuit(false);
  h.tick(1 + static_cast<int>(fw::kEstopDebounceUs / 1000) - 1);  // one tick short
  h.control(3);
  EXPECT_EQ(h.rig().core().state(), State::fault);
  h.tick(1);
  h.control(3);
  EXPECT_EQ(h.rig().core().state(), State::idle);
  // And the button, on its own, is the same demand.
  h.rig().press_estop(true);
  h.tick(1);
  EXPECT_EQ(h.rig().core().fault_code(), FaultCode::estop_input);
}

// ---- the reality gap (plant settings the host's model does not have) ---------------------------

// The mean of the cell's z, x and y over `ticks` ticks at rest, mN.
std::array<double, 3> mean_force_mN(LockstepHost& h, int ticks) {
  const std::size_t m = h.mark();
  h.tick(ticks);
  const auto lc = h.all<msg::loadcell>(m);
  std::array<double, 3> s = {0, 0, 0};
  for (const auto& x : lc) {
    s[0] += x.force_x_mN;
    s[1] += x.force_y_mN;
    s[2] += x.force_z_mN;
  }
  for (double& v : s) v /= static_cast<double>(lc.size());
  return s;
}

TEST(SimRigGap, AMisalignedCellLeaksAVerticalLoadIntoXAndY) {
  // Roll 3 deg, pitch 4 deg: the cell's frame is the stand's turned by Ry(4) Rx(3), so a
  // vertical load F reads (-sin 4, cos 4 sin 3, cos 4 cos 3) F in the cell's axes.
  SimRigConfig c = quiet_rig();
  c.loadcell.roll_deg = 3;
  c.loadcell.pitch_deg = 4;
  LockstepHost h(c);
  ready(h);
  const auto rest = mean_force_mN(h, 100);
  h.rig().set_external_load_N(sim::Vec3(0, 0, -0.981));
  h.tick(5);
  const auto loaded = mean_force_mN(h, 100);
  const double p = 4 * M_PI / 180, r = 3 * M_PI / 180;
  EXPECT_NEAR(loaded[0] - rest[0], -std::sin(p) * -981, 1.0);                // +68.4
  EXPECT_NEAR(loaded[1] - rest[1], std::cos(p) * std::sin(r) * -981, 1.0);  // -51.2
  EXPECT_NEAR(loaded[2] - rest[2], std::cos(p) * std::cos(r) * -981, 1.0);  // -977.3
}

TEST(SimRigGap, HeavierWingsWeighMoreOnTheStand) {
  // Body 30 g + four wings of 5 g x 1.6 = 8 g: -62 g x 9.81 on z, against -50 g unscaled.
  SimRigConfig c = quiet_rig();
  c.gap.wing_mass_scale = 1.6;
  LockstepHost h(c);
  ready(h);
  EXPECT_NEAR(mean_force_mN(h, 200)[2], -0.062 * 9.81 * 1000, 2.0);
}

TEST(SimRigGap, TheCellDriftsSinusoidallyWithASeededPhase) {
  // 100 counts (mN at the default gain) over a 2 s period: over one whole period the reading
  // spans 200 mN around the weight and averages to it; the same seed drifts the same way, another
  // seed with another phase.
  auto readings = [](std::uint64_t seed) {
    SimRigConfig c = quiet_rig();
    c.loadcell.drift_counts = 100;
    c.loadcell.drift_period_s = 2;
    c.seed = seed;
    LockstepHost h(c);
    ready(h);
    const std::size_t m = h.mark();
    h.tick(2000);
    std::vector<double> z;
    for (const auto& x : h.all<msg::loadcell>(m)) z.push_back(x.force_z_mN);
    return z;
  };
  const std::vector<double> a = readings(5), b = readings(5), other = readings(6);
  ASSERT_GE(a.size(), 1990u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, other);
  const auto [lo, hi] = std::minmax_element(a.begin(), a.end());
  EXPECT_NEAR(*hi - *lo, 200, 2.0);
  const double mean = std::accumulate(a.begin(), a.end(), 0.0) / static_cast<double>(a.size());
  EXPECT_NEAR(mean, -0.050 * 9.81 * 1000, 2.0);
}

TEST(SimRigGap, NamedLevelsSetTheirDocumentedValuesAndNoneChangesNothing) {
  const SimRigConfig plain = default_sim_rig("cable-bezier");
  SimRigConfig none = plain;
  apply_gap(none, "none");
  EXPECT_EQ(sim_rig_settings(none), sim_rig_settings(plain));
  SimRigConfig severe = plain;
  apply_gap(severe, "severe");
  EXPECT_EQ(severe.gap.drag_scale, 1.40);
  EXPECT_EQ(severe.gap.wing_mass_scale, 1.30);
  for (const ServoSim& s : severe.servo) {
    EXPECT_NEAR(s.tau_s, 0.012, 1e-15);
    EXPECT_NEAR(s.max_speed_us_per_s, 3600, 1e-9);
  }
  EXPECT_EQ(severe.loadcell.roll_deg, 3.0);
  EXPECT_EQ(severe.loadcell.pitch_deg, 4.0);
  EXPECT_EQ(severe.loadcell.noise_counts, 30.0);
  EXPECT_EQ(severe.loadcell.drift_counts, 80.0);
  SimRigConfig mild = plain;
  apply_gap(mild, "mild");
  EXPECT_EQ(mild.gap.drag_scale, 1.15);
  EXPECT_EQ(mild.loadcell.noise_counts, 10.0);
  // One setting on top of a level.
  set_sim_rig(mild, "plant.drag_scale=1.3");
  EXPECT_EQ(mild.gap.drag_scale, 1.3);
  try {
    apply_gap(mild, "huge");
    ADD_FAILURE() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "gap level 'huge' is not none, mild or severe");
  }
}

TEST(SimRigSettings, EveryKeyRoundTripsAndBadOnesAreNamed) {
  SimRigConfig c = default_sim_rig("cable-bezier");
  EXPECT_NEAR(c.servo[0].unit_per_us, 60e-6, 1e-12);
  set_sim_rig(c, "servo2.stop_hi_us=1888");
  set_sim_rig(c, "loadcell.counts_per_N_y=-1234.5");
  set_sim_rig(c, "faults.drop_every=7");
  EXPECT_EQ(c.servo[2].stop_hi_us, 1888);
  EXPECT_EQ(c.loadcell.counts_per_N[1], -1234.5);
  EXPECT_EQ(c.faults.drop_every, 7u);
  for (const auto& [k, v] : sim_rig_settings(c)) {
    SimRigConfig d = default_sim_rig("cable-bezier");
    set_sim_rig(d, k + "=" + v);
    EXPECT_FALSE(sim_rig_setting_doc(k).empty()) << k;
  }
  auto msg_of = [&](const std::string& a) {
    try {
      set_sim_rig(c, a);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(msg_of("servo9.zero_us=1500"), "unknown rig setting 'servo9.zero_us' (see orni rig-sim --list)");
  EXPECT_EQ(msg_of("servo0.zero_us=abc"), "servo0.zero_us: 'abc' is not a number");
  EXPECT_EQ(msg_of("faults.drop_every=1.5"), "faults.drop_every: 1.5 is not a whole number");
  EXPECT_EQ(msg_of("servo0.contact_axis=3"), "servo0.contact_axis: 3 is outside [0, 2]");
  EXPECT_EQ(msg_of("nonsense"), "rig setting 'nonsense' is not key=value");
}

TEST(SimRigSettings, ARestOutsideTheStopsIsRefused) {
  SimRigConfig c = quiet_rig();
  c.servo[1].stop_lo_us = 1600;
  auto [a, b] = drivers::make_loopback_pair();
  EXPECT_THROW(SimRig(c, *b), std::invalid_argument);
}

TEST(SimRigSettings, RandomStopsAreReproducibleAndInsideTheirBand) {
  SimRigConfig a = quiet_rig(), b = quiet_rig();
  randomize_stops(a, 7, 1000, 2000, 50, 250);
  randomize_stops(b, 7, 1000, 2000, 50, 250);
  for (std::size_t ch = 0; ch < 3; ++ch) {
    EXPECT_EQ(a.servo[ch].stop_lo_us, b.servo[ch].stop_lo_us);
    EXPECT_GE(a.servo[ch].stop_lo_us, 1050);
    EXPECT_LE(a.servo[ch].stop_lo_us, 1250);
    EXPECT_GE(a.servo[ch].stop_hi_us, 1750);
    EXPECT_LE(a.servo[ch].stop_hi_us, 1950);
  }
  EXPECT_NE(a.servo[0].stop_lo_us, a.servo[1].stop_lo_us);
}

TEST(Candump, GoldenLines) {
  EXPECT_EQ(candump_line(proto::Frame{0x123, 3, {0x11, 0x22, 0x33}}, 1700000000123456, "orni0",
                         LogDir::host_to_rig),
            "(1700000000.123456) orni0 123#112233 R");
  EXPECT_EQ(candump_line(proto::Frame{0x010, 0, {}}, 5, "can0", LogDir::rig_to_host),
            "(0.000005) can0 010# T");
  EXPECT_EQ(candump_line(proto::Frame{0x7FF, 8, {0, 1, 0xAB, 0xCD, 0xEF, 0x10, 0x20, 0xFF}},
                         1000000, "x", LogDir::rig_to_host),
            "(1.000000) x 7FF#0001ABCDEF1020FF T");
}

std::string slurp_file(const std::string& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Rotation by size: never more than max_bytes a file, keep + 1 files in all; the files hold the
// newest lines, consecutive and whole (the oldest rotated out), each a candump log of its own.
TEST(Candump, RotatesBySizeKeepingTheNewestLinesUnderTheCap) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "orni_candump_rotate";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "s.log").string();
  const std::uint64_t max_bytes = 1000;
  std::uint64_t lines = 0, rotations = 0;
  {
    CandumpLog log(path, "orni0", LogRotation{max_bytes, 2});
    for (std::uint8_t i = 0; i < 200; ++i) log.write(proto::Frame{0x100, 1, {i}}, LogDir::host_to_rig);
    lines = log.lines();
    rotations = log.rotations();
  }
  EXPECT_EQ(lines, 200u);
  EXPECT_GE(rotations, 3u);
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files.push_back(e.path().filename());
  std::sort(files.begin(), files.end());
  EXPECT_EQ(files, (std::vector<std::string>{"s.log", "s.log.1", "s.log.2"}));
  std::string all;
  for (const char* f : {"s.log.2", "s.log.1", "s.log"}) {
    const std::string text = slurp_file((dir / f).string());
    EXPECT_LE(text.size(), max_bytes) << f;
    EXPECT_EQ(text.back(), '\n') << f;
    all += text;
  }
  // The data bytes of the kept lines run on without a gap and end with the last one written.
  std::istringstream in(all);
  int expect = -1, kept = 0;
  for (std::string line; std::getline(in, line);) {
    const auto at = line.find("100#");
    ASSERT_NE(at, std::string::npos) << line;
    const int v = std::stoi(line.substr(at + 4, 2), nullptr, 16);
    if (expect >= 0) {
      EXPECT_EQ(v, expect) << line;
    }
    expect = v + 1;
    ++kept;
  }
  EXPECT_EQ(expect, 200);
  EXPECT_GT(kept, 50);
  EXPECT_LE(all.size(), 3 * max_bytes);
  std::filesystem::remove_all(dir);
}

// The log says which way a frame went; it never infers it from the id. A host that sends a
// frame with a rig-side id (0x420 servo, 0x110 status) is logged as host -> rig, so nobody
// reading the log can take it for what the rig commanded.
TEST(Candump, AHostFrameWithARigSideIdIsLoggedAsHostToRig) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "orni_candump_direction.log").string();
  {
    CandumpLog log(path, "orni0");
    auto [host, dev] = drivers::make_loopback_pair();
    SimRig rig(quiet_rig(), *dev, &log);
    ASSERT_TRUE(host->send(proto::Frame{0x420, 8, {0, 0, 0xDC, 0x05, 0xDC, 0x05, 0xDC, 0x05}}));
    ASSERT_TRUE(host->send(proto::Frame{0x110, 3, {0, 0, 0}}));
    rig.pump();
    for (int i = 0; i < 150; ++i) rig.tick();  // the rig's own status (every 100 ms)
  }
  const std::string text = slurp_file(path);
  std::istringstream in(text);
  int forged = 0, status_from_rig = 0, status_from_host = 0;
  for (std::string line; std::getline(in, line);) {
    ASSERT_TRUE(line.size() > 2 && (line.substr(line.size() - 2) == " R" ||
                                    line.substr(line.size() - 2) == " T"))
        << line;
    const bool rx = line.back() == 'R';
    if (line.find(" orni0 420#0000DC05DC05DC05") != std::string::npos) {
      EXPECT_TRUE(rx) << line;
      ++forged;
    }
    if (line.find(" orni0 110#") != std::string::npos) ++(rx ? status_from_host : status_from_rig);
  }
  EXPECT_EQ(forged, 1) << text;
  EXPECT_EQ(status_from_host, 1) << text;
  EXPECT_GE(status_from_rig, 1) << text;
  std::filesystem::remove(path);
}

TEST(Candump, RefusesAnInterfaceNameThatWouldSplitALineAndAFifo) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "orni_candump_iface.log").string();
  EXPECT_THROW(CandumpLog(path, "orni0 123#00 T\n(0.0) orni0"), std::invalid_argument);
  EXPECT_THROW(CandumpLog(path, ""), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(path));
  const std::string fifo =
      (std::filesystem::temp_directory_path() / "orni_candump_fifo.log").string();
  std::filesystem::remove(fifo);
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_THROW(CandumpLog(fifo, "orni0"), std::runtime_error);  // at once: no reader, no wait
  std::filesystem::remove(fifo);
}

// orni rig-sim --flash keeps its rig's id: the id of an intact stored image, nothing else.
TEST(SimRigSettings, TheStoredRigIdIsTheFlashImages) {
  const std::string path =
      (std::filesystem::temp_directory_path() / "orni_stored_rig_id.bin").string();
  std::filesystem::remove(path);
  EXPECT_FALSE(stored_rig_id(path, 1000));
  proto::Config c;
  for (std::size_t ch = 0; ch < 3; ++ch) c.channel[ch] = {1200, 1800, 1500, 4000};
  for (std::size_t a = 0; a < 3; ++a) {
    c.gain_uN_per_count[a] = 1000;
    c.force_limit_mN[a] = 20000;
  }
  c.watchdog_timeout_ms = 200;
  c.sample_rate_hz = 1000;
  std::uint8_t image[fw::kConfigImageBytes];
  fw::encode_config_image(c, fw::Identity{31337, 1000}, image);
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(image), sizeof image);
  EXPECT_EQ(stored_rig_id(path, 1000), std::optional<std::uint32_t>(31337));
  EXPECT_FALSE(stored_rig_id(path, 500));  // another tick: the firmware would not load it
  image[20] ^= 1;                          // damaged: its CRC fails
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(image), sizeof image);
  EXPECT_FALSE(stored_rig_id(path, 1000));
  std::filesystem::remove(path);
  EXPECT_FALSE(stored_rig_id(std::filesystem::temp_directory_path().string(), 1000));  // a dir
}

}  // namespace
}  // namespace orni::rig
