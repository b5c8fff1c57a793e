// Calibration against the simulated rig in lockstep with the host, over the in-process
// loopback (tests/rig/lockstep_rig.hpp): random hidden end stops found from
// inside, the servo's speed from below, every anomaly aborting with the servos at rest, the
// load cell's gains and zero, limits files checked against the rig, tables refused by host and
// firmware.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <regex>

#include "rig/calibrate.hpp"
#include "rig/sim_rig.hpp"
#include "sim/presets.hpp"
#include "tests/rig/lockstep_host.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
using proto::FaultCode;
using proto::State;

// The simulated rig in lockstep with a connected session (tests/rig/lockstep_rig.hpp).
class CalRig : public test::LockstepRig {
 public:
  explicit CalRig(SimRigConfig cfg) : LockstepRig(std::move(cfg)) { session().connect(); }
  // A load on the stand (a calibration mass) from the next tick on.
  void load(const sim::Vec3& f) { sim().set_external_load_N(f); }
  // Lets `rig_s` of rig time pass, the session heartbeating all along.
  void wait_rig(double rig_s) {
    session().idle(std::chrono::microseconds(std::llround(rig_s * 1e6)));
  }
};

// The default plan: in lockstep no timeout needs slack for a loaded machine.
CalibrationPlan test_plan() { return CalibrationPlan{}; }

SimRigConfig stops_rig(std::uint64_t seed) {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.identity.rig_id = 5;
  // As `orni rig-sim --stops-seed`: hidden stops 50..250 us inside 1000..2000 us.
  randomize_stops(c, seed, 1000, 2000, 50, 250);
  return c;
}

// The servos are at rest and no longer driven (disarmed or parked: no pulse).
void expect_at_rest(SimRig& sim, const CalibrationPlan& p) {
  for (int ch = 0; ch < 3; ++ch) {
    SCOPED_TRACE(ch);
    EXPECT_NEAR(sim.servo_position_us(ch), p.rest_us[static_cast<std::size_t>(ch)], 3.0);
    EXPECT_EQ(sim.commanded_pulse_us(ch), 0);
  }
}

// Found limits vs the hidden stops: never beyond, and at most the margin plus one step inside
// (a force end is seen 2..7 us past the stop, a feedback end at the stop: 23..31 us inside).
constexpr double kInsideTolerance_us = 35;

void expect_inside_stops(const Limits& l, const SimRigConfig& c, const CalibrationPlan& p) {
  for (std::size_t ch = 0; ch < 3; ++ch) {
    SCOPED_TRACE("channel " + std::to_string(ch));
    const ServoSim& s = c.servo[ch];
    const proto::ChannelLimits& f = l.channel[ch].limits;
    EXPECT_GE(f.min_pulse_us, s.stop_lo_us);
    EXPECT_LE(f.min_pulse_us, s.stop_lo_us + kInsideTolerance_us);
    EXPECT_LE(f.max_pulse_us, s.stop_hi_us);
    EXPECT_GE(f.max_pulse_us, s.stop_hi_us - kInsideTolerance_us);
    EXPECT_EQ(f.rest_pulse_us, p.rest_us[ch]);
    EXPECT_EQ(l.channel[ch].margin_us, p.margin_us);
  }
}

TEST(CalibrateServos, RandomHiddenStopsAreFoundFromInsideAndTheSpeedFromBelow) {
  const CalibrationPlan plan = test_plan();
  for (std::uint64_t seed : {1, 2, 3, 4, 5}) {
    SCOPED_TRACE("stops seed " + std::to_string(seed));
    const SimRigConfig cfg = stops_rig(seed);
    CalRig r(cfg);
    std::vector<std::string> lines;
    const Limits l = calibrate_servos(r.session(), plan, [&](const std::string& s) {
      lines.push_back(s);
    });
    expect_inside_stops(l, cfg, plan);
    for (std::size_t ch = 0; ch < 3; ++ch) {
      SCOPED_TRACE("channel " + std::to_string(ch));
      EXPECT_EQ(l.channel[ch].min_found_by, FoundBy::force);
      EXPECT_EQ(l.channel[ch].max_found_by, FoundBy::force);
      // The servo's top speed is 6000 us/s: measured within 5 %, the slew limit below it.
      EXPECT_NEAR(l.channel[ch].measured_speed_us_per_s, cfg.servo[ch].max_speed_us_per_s, 300);
      EXPECT_LT(l.channel[ch].limits.max_speed_us_per_s, cfg.servo[ch].max_speed_us_per_s);
      EXPECT_EQ(l.channel[ch].limits.max_speed_us_per_s,
                std::floor(0.8 * l.channel[ch].measured_speed_us_per_s));
    }
    EXPECT_EQ(l.rig_id, 5u);
    // The rig enforces exactly what was found, and is left idle.
    EXPECT_EQ(static_cast<std::uint32_t>(r.session().get(proto::ConfigKey::limits_crc32).value),
              l.crc32());
      for (std::size_t ch = 0; ch < 3; ++ch) {
      EXPECT_EQ(r.sim().core().active_config().channel[ch], l.channel[ch].limits);
    }
    EXPECT_EQ(r.sim().core().state(), State::idle);
    expect_at_rest(r.sim(), plan);
    // A progress line per channel and direction.
    int ends = 0;
    for (const auto& s : lines) ends += s.find(": end of travel at ") != std::string::npos;
    EXPECT_EQ(ends, 6);
  }
}

TEST(CalibrateServos, EveryPresetsStandCalibratesWithTripsDerivedFromItsOwnMotion) {
  // The firmware's trips come from probes of each stand's own motion (the ceiling + 2 x the
  // peak force), not one number: the cable-Bezier stand's step responses load it with ~4 N,
  // direct drive jolts it with ~3 N a microsecond step; a fixed 5 N search trip and 20 N step
  // trip aborted the cable-Bezier calibration (over_force) before the servos had inertia.
  const CalibrationPlan plan = test_plan();
  for (const auto& name : sim::preset_names()) {
    SCOPED_TRACE(name);
    const SimRigConfig cfg = default_sim_rig(name);
    CalRig r(cfg);
    std::vector<std::string> lines;
    const Limits l = calibrate_servos(r.session(), plan, [&](const std::string& s) {
      lines.push_back(s);
    });
    expect_inside_stops(l, cfg, plan);
    EXPECT_EQ(r.sim().core().state(), State::idle);
    int derived = 0;
    for (const auto& s : lines) {
      derived += s.find("N of the wings' own motion") != std::string::npos;
      // Every derived trip sits under the stand's rating and above the ceiling.
      if (s.rfind("calibrate: trip while ", 0) == 0) {
        const double trip = std::stod(s.substr(s.find(": ", 12) + 2));
        EXPECT_GT(trip, plan.ceiling_force_N) << s;
        EXPECT_LE(trip, plan.stand_rating_N) << s;
      }
    }
    EXPECT_EQ(derived, 2);
  }
}

TEST(CalibrateServos, AnInterruptBringsTheServosToRestAndPutsThePreviousConfigurationBack) {
  const CalibrationPlan plan = test_plan();
  CalRig r(stops_rig(2));
  const Limits first = calibrate_servos(r.session(), plan);
  const proto::Config before = r.sim().core().active_config();
  // The second calibration is stopped (Ctrl-C) in the middle of channel 1's search.
  std::atomic<bool> stop{false};
  std::string what;
  try {
    calibrate_servos(r.session(), plan, [&](const std::string& s) {
      if (s.find("channel 0 down: end of travel") != std::string::npos) stop = true;
    }, &stop);
    ADD_FAILURE() << "not interrupted";
  } catch (const CalibrationInterrupted& e) {
    what = e.what();
  }
  EXPECT_EQ(what, "calibration interrupted: stopped by the operator; the servos are back at rest "
                  "and the rig disarmed with its previous configuration");
  EXPECT_EQ(r.sim().core().state(), State::idle);
  expect_at_rest(r.sim(), plan);
  for (std::size_t ch = 0; ch < 3; ++ch) {
    EXPECT_EQ(r.sim().core().active_config().channel[ch], first.channel[ch].limits);
    EXPECT_EQ(r.sim().core().active_config().channel[ch], before.channel[ch]);
  }
  for (std::size_t a = 0; a < 3; ++a) {
    EXPECT_EQ(r.sim().core().active_config().force_limit_mN[a], before.force_limit_mN[a]);
  }
  EXPECT_EQ(static_cast<std::uint32_t>(r.session().get(proto::ConfigKey::limits_crc32).value),
            first.crc32());
}

TEST(CalibrateServos, ATableBeyondTheFoundLimitsIsRefusedByTheHostAndByTheFirmware) {
  const CalibrationPlan plan = test_plan();
  CalRig r(stops_rig(1));
  const Limits l = calibrate_servos(r.session(), plan);
  Table t(10, {1500, 1500, 1500});
  EXPECT_FALSE(table_violation(l, t));
  t[5][1] = static_cast<std::uint16_t>(l.channel[1].limits.max_pulse_us + 1);
  ASSERT_TRUE(table_violation(l, t));
  EXPECT_EQ(*table_violation(l, t), "outside-limits (channel 1, sample 5)");
  try {
    r.session().upload(t);  // forced through
    FAIL() << "the firmware accepted a table beyond its limits";
  } catch (const SessionError& e) {
    EXPECT_STREQ(e.what(), "rig refused the table: outside-limits (channel 1, sample 5)");
  }
  // Inside the limits but faster than the slew limit found: refused as well, by both.
  Table fast(10, {1500, 1500, 1500});
  fast[3][0] = static_cast<std::uint16_t>(1500 + l.channel[0].limits.max_speed_us_per_s / 1000 + 1);
  ASSERT_TRUE(table_violation(l, fast));
  EXPECT_EQ(*table_violation(l, fast), "slew-exceeded (channel 0, sample 3)");
  EXPECT_THROW(r.session().upload(fast), SessionError);
  EXPECT_NO_THROW(r.session().upload(Table(10, {1500, 1500, 1500})));
}

TEST(CalibrateServos, FeedbackFindsAStopThatDoesNotPushAndAGivenSpeedStandsInForNoFeedback) {
  SimRigConfig cfg = stops_rig(7);
  cfg.servo[1].stop_stiffness_N_per_us = 0;  // a stop the load cell cannot see
  cfg.servo[2].feedback = false;
  CalibrationPlan plan = test_plan();
  plan.given_speed_us_per_s[2] = 5000;
  CalRig r(cfg);
  const Limits l = calibrate_servos(r.session(), plan);
  expect_inside_stops(l, cfg, plan);
  EXPECT_EQ(l.channel[1].min_found_by, FoundBy::feedback);
  EXPECT_EQ(l.channel[1].max_found_by, FoundBy::feedback);
  EXPECT_NEAR(l.channel[1].end_max_us, cfg.servo[1].stop_hi_us, 1.0);  // where the horn stopped
  EXPECT_EQ(l.channel[2].max_found_by, FoundBy::force);
  EXPECT_EQ(l.channel[2].measured_speed_us_per_s, 5000);
  EXPECT_EQ(l.channel[2].limits.max_speed_us_per_s, 4000);
}

TEST(CalibrateServos, AChannelWithoutFeedbackOrAGivenSpeedIsRefusedBeforeAnythingMoves) {
  SimRigConfig cfg = stops_rig(2);
  cfg.servo[0].feedback = false;
  CalRig r(cfg);
  try {
    calibrate_servos(r.session(), test_plan());
    FAIL() << "calibrated a channel whose speed cannot be measured";
  } catch (const CalibrationError& e) {
    EXPECT_NE(std::string(e.what()).find("channel 0 has no position feedback"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("--speed"), std::string::npos) << e.what();
  }
  EXPECT_EQ(r.sim().core().state(), State::idle);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(r.sim().commanded_pulse_us(ch), 0);
}

// An anomaly during the search of channel 0 (it starts some 0.3 s into the run).
struct Aborted {
  std::string what;
};
Aborted abort_with(CalRig& r, const CalibrationPlan& plan) {
  try {
    calibrate_servos(r.session(), plan);
  } catch (const CalibrationError& e) {
    return {e.what()};
  }
  ADD_FAILURE() << "the calibration did not abort";
  return {};
}

TEST(CalibrateServos, AStuckLoadCellAbortsWithTheServosBackAtRest) {
  SimRigConfig cfg = stops_rig(3);
  cfg.faults.stuck_loadcell_at_s = 1.7;
  const CalibrationPlan plan = test_plan();
  CalRig r(cfg);
  const Aborted a = abort_with(r, plan);
  // Stuck at 1.7 s, after the probes, during channel 0's search, near the tared zero (the
  // noise's reading of the moment): 200 ms of the same reading.
  EXPECT_TRUE(std::regex_match(a.what, std::regex("calibration aborted: the load cell is stuck: "
                                                  "the same reading \\(-?[0-9]+, -?[0-9]+, "
                                                  "-?[0-9]+ mN\\) for 200 ms")))
      << a.what;
  EXPECT_EQ(a.what.find('\n'), std::string::npos);
  EXPECT_GT(r.sim().time_s(), 1.7);
  EXPECT_EQ(r.sim().core().state(), State::idle);  // jogged back to rest, then disarmed
  expect_at_rest(r.sim(), plan);
}

TEST(CalibrateServos, ADeadLoadCellAbortsAndTheFirmwareParksTheServos) {
  SimRigConfig cfg = stops_rig(3);
  cfg.faults.dead_loadcell_at_s = 1.2;
  const CalibrationPlan plan = test_plan();
  CalRig r(cfg);
  const Aborted a = abort_with(r, plan);
  EXPECT_NE(a.what.find("stale_loadcell"), std::string::npos) << a.what;
  r.wait_rig(1.0);  // park: slew to rest, hold it 250 ms, stop pulsing
  EXPECT_EQ(r.sim().core().fault_code(), FaultCode::stale_loadcell);
  expect_at_rest(r.sim(), plan);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(r.sim().commanded_pulse_us(ch), 0);
}

TEST(CalibrateServos, ACutLinkAbortsAndTheWatchdogParksTheServos) {
  SimRigConfig cfg = stops_rig(3);
  cfg.faults.cut_link_at_s = 1.2;
  CalibrationPlan plan = test_plan();
  plan.watchdog_timeout_ms = 1000;  // the abort comes before any long wait
  CalRig r(cfg);
  const Aborted a = abort_with(r, plan);
  EXPECT_NE(a.what.find("calibration aborted"), std::string::npos) << a.what;
  EXPECT_NE(a.what.find("link"), std::string::npos) << a.what;
  r.wait_rig(2.5);  // the watchdog (1 s), then the park
  EXPECT_EQ(r.sim().core().fault_code(), FaultCode::watchdog);
  expect_at_rest(r.sim(), plan);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(r.sim().commanded_pulse_us(ch), 0);
}

TEST(CalibrateServos, AStopTooStiffForTheForceCeilingAbortsSafely) {
  SimRigConfig cfg = stops_rig(4);
  cfg.servo[0].stop_stiffness_N_per_us = 2.0;  // 1 us into the stop is 2 N: above the ceiling
  cfg.servo[0].stall_force_N = 10;
  const CalibrationPlan plan = test_plan();
  CalRig r(cfg);
  const Aborted a = abort_with(r, plan);
  // The host's check of a settled reading comes first: 1 us into the stop is 2 N, under the
  // firmware's 5 N search trip.
  EXPECT_EQ(a.what, "calibration aborted: channel 0 up: force 2.00 N at 1860 us is above the ceiling 1.00 N");
  EXPECT_EQ(r.sim().core().fault_code(), FaultCode::none);
  r.wait_rig(1.0);
  expect_at_rest(r.sim(), plan);
}

TEST(CalibrateServos, ABadPlanIsRefusedWithOneLine) {
  CalRig r(stops_rig(1));
  CalibrationPlan p = test_plan();
  p.rest_us[1] = 2100;
  try {
    calibrate_servos(r.session(), p);
    FAIL();
  } catch (const CalibrationError& e) {
    EXPECT_STREQ(e.what(), "bad calibration plan: the rest of channel 1 (2100 us) must lie inside "
                           "the absolute range 1000..2000 us");
  }
  p = CalibrationPlan{};
  p.margin_us = 2;
  EXPECT_THROW(check_plan(p), std::invalid_argument);
  const auto lines = describe_plan(CalibrationPlan{});
  ASSERT_GE(lines.size(), 6u);
  EXPECT_NE(lines.back().find("per channel"), std::string::npos);
}

// ---- limits files and the rig ----------------------------------------------------------------

Limits sample_limits(std::uint32_t rig_id) {
  Limits l;
  l.rig_id = rig_id;
  l.tick_us = 1000;
  l.calibrated_utc = "2026-12-13T23:30:00Z";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    l.channel[ch].limits = {1200, 1800, 1500, 4000};
    l.channel[ch].margin_us = 30;
    l.channel[ch].speed_fraction = 0.8;
  }
  return l;
}

TEST(UploadLimits, AFileForThisRigIsEnforcedAndOneForAnotherRigRefused) {
  CalRig r(stops_rig(1));
  try {
    upload_limits(r.session(), sample_limits(6), "other.toml");
    FAIL() << "took another rig's limits";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "other.toml: is for rig 6, but this is rig 5");
  }
  Limits wrong_tick = sample_limits(5);
  wrong_tick.tick_us = 500;
  EXPECT_THROW(upload_limits(r.session(), wrong_tick, "t.toml"), std::invalid_argument);
  upload_limits(r.session(), sample_limits(5), "mine.toml");
  EXPECT_EQ(static_cast<std::uint32_t>(r.session().get(proto::ConfigKey::limits_crc32).value),
            sample_limits(5).crc32());
  EXPECT_EQ(r.sim().core().active_config().channel[2], sample_limits(5).channel[2].limits);
}

// ---- load cell ---------------------------------------------------------------------------------

SimRigConfig loadcell_rig() {
  SimRigConfig c = default_sim_rig("direct-sine");
  c.identity.rig_id = 5;
  c.loadcell.counts_per_N = {850, 1200, -1000};
  c.loadcell.offset_counts = {1200, -800, 3500};
  return c;
}

LoadcellPlan quick_loadcell_plan() {
  LoadcellPlan p;
  p.mass_g = 200;
  p.settle_ms = 100;  // the simulated mass does not swing
  p.average_ms = 300;
  return p;
}

// An operator who does what is asked.
Operator operator_for(CalRig& r, bool removes = true, bool places = true) {
  return [&r, removes, places](int axis, int sign, LoadStep step, double mass_g) {
    sim::Vec3 f = sim::Vec3::Zero();
    f[axis] = sign * mass_g / 1000.0 * 9.80665;
    if (step == LoadStep::place && places) r.load(f);
    if (step == LoadStep::remove && removes) r.load(sim::Vec3::Zero());
  };
}

TEST(CalibrateLoadcell, FindsTheGainsAndTheZeroOfEveryAxis) {
  const SimRigConfig cfg = loadcell_rig();
  CalRig r(cfg);
  r.session().configure(test::LockstepHost::config_for(cfg));  // some earlier configuration
  std::vector<std::string> lines;
  const LoadCellCalibration c =
      calibrate_loadcell(r.session(), quick_loadcell_plan(), operator_for(r),
                         [&](const std::string& s) { lines.push_back(s); });
  const proto::Config back = r.session().read_config();
  const sim::Vec3 rest_N = r.sim().true_force_N();  // the ornithopter's weight, at rest
  for (std::size_t a = 0; a < 3; ++a) {
    SCOPED_TRACE("axis " + std::to_string(a));
    const double truth = 1e6 / cfg.loadcell.counts_per_N[a];
    // Within 0.5 %: 1700..2400 counts per mass, averaged over 300 samples of 3 counts noise.
    EXPECT_NEAR(c.gain_uN_per_count[a], truth, std::abs(truth) * 0.005);
    // The zero with the ornithopter mounted: the offset plus its weight, within 3 counts.
    EXPECT_NEAR(c.offset_counts[a],
                cfg.loadcell.offset_counts[a] + cfg.loadcell.counts_per_N[a] * rest_N[static_cast<int>(a)],
                3.0);
    EXPECT_EQ(back.gain_uN_per_count[a], c.gain_uN_per_count[a]);
    EXPECT_EQ(back.offset_counts[a], c.offset_counts[a]);
  }
  EXPECT_EQ(c.mass_g, 200);
  EXPECT_GE(lines.size(), 4u);
}

TEST(CalibrateLoadcell, AZeroThatDoesNotReturnAbortsAndRestoresTheRigsConfiguration) {
  const SimRigConfig cfg = loadcell_rig();
  CalRig r(cfg);
  const proto::Config before = test::LockstepHost::config_for(cfg);
  r.session().configure(before);
  try {
    calibrate_loadcell(r.session(), quick_loadcell_plan(), operator_for(r, /*removes=*/false));
    FAIL() << "the zero did not return and nobody noticed";
  } catch (const CalibrationError& e) {
    EXPECT_NE(std::string(e.what()).find("axis x: the zero did not return"), std::string::npos)
        << e.what();
  }
  const proto::Config back = r.session().read_config();
  for (std::size_t a = 0; a < 3; ++a) {
    EXPECT_EQ(back.gain_uN_per_count[a], before.gain_uN_per_count[a]);
    EXPECT_EQ(back.offset_counts[a], before.offset_counts[a]);
  }
}

TEST(CalibrateLoadcell, AMassNeverPlacedAndARigWithoutConfigurationAreRefused) {
  const SimRigConfig cfg = loadcell_rig();
  CalRig r(cfg);
  try {
    calibrate_loadcell(r.session(), quick_loadcell_plan(), operator_for(r));
    FAIL() << "calibrated a rig with no configuration";
  } catch (const CalibrationError& e) {
    EXPECT_NE(std::string(e.what()).find("no committed configuration"), std::string::npos) << e.what();
  }
  r.session().configure(test::LockstepHost::config_for(cfg));
  try {
    calibrate_loadcell(r.session(), quick_loadcell_plan(), operator_for(r, true, /*places=*/false));
    FAIL() << "calibrated without a mass";
  } catch (const CalibrationError& e) {
    EXPECT_NE(std::string(e.what()).find("axis x: no response to the mass"), std::string::npos)
        << e.what();
  }
}

// ---- the simulated rig keeps its configuration like the board ---------------------------------

TEST(SimRigFlash, ARestartedRigKeepsItsCommittedConfiguration) {
  const std::string path = ::testing::TempDir() + "orni_simrig_flash.bin";
  std::remove(path.c_str());
  SimRigConfig cfg = default_sim_rig("direct-sine");
  cfg.flash_file = path;
  const proto::Config c = test::LockstepHost::config_for(cfg, 1100, 1900);
  {
    test::LockstepHost h(cfg);
    EXPECT_EQ(h.rig().core().stored_config(), fw::StoredConfig::none);
    EXPECT_EQ(h.configure(c), proto::Reject::ok);
    h.tick();  // stored at the tick after the commit
  }
  test::LockstepHost h(cfg);
  EXPECT_EQ(h.rig().core().stored_config(), fw::StoredConfig::loaded);
  EXPECT_TRUE(h.rig().core().limits_valid());
  for (std::size_t ch = 0; ch < 3; ++ch) {
    EXPECT_EQ(h.rig().core().active_config().channel[ch], c.channel[ch]);
  }
  // It arms on heartbeats and a live load cell, with nothing uploaded (and the e-stop settled:
  // 20 ms of quiet reads after the first step).
  h.tick(21);
  h.arm();
  h.tick();
  EXPECT_EQ(h.rig().core().state(), State::armed);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace orni::rig
