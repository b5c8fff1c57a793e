// A servo whose pulses stopped (an e-stop's cut, a park's end, a disarm) is limp where it
// stood. When it is driven again its first pulse is that position, never a jump to rest: the
// hostile-input campaign's counterexamples (estop + clear + arm in one write, disarm then arm,
// clear during a park) each moved channel 2 by 200 us in one tick against a 500 us/s limit.
#include <gtest/gtest.h>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

using K = proto::ConfigKey;
using V = std::vector<std::uint16_t>;

// Channel 2 slow: 500 us/s, half a microsecond per 1 ms tick.
Config slow_config() {
  Config c = standard_config();
  c.channel[2] = {900, 2100, 1500, 500};
  return c;
}

// Armed, with channel 2 jogged to 1700 us at its slew limit and settled there.
void at_1700(Rig& rig) {
  rig.ready(slow_config());
  rig.arm();
  rig.tick();
  msg::jog j;
  j.channel = 2;
  j.target_pulse_us = 1700;
  j.speed_us_per_s = 500;
  for (int i = 0; i < 420; ++i) {  // 400 ms of travel, with heartbeats
    if (i % 50 == 0) rig.heartbeat();
    if (i == 0) rig.send(j);
    rig.tick();
  }
  ASSERT_EQ(rig.core().output_pulse_us(2), 1700);
}

// The pulses of channel 2 from mark `p`, zeros (no pulse) left out.
V driven(const Rig& rig, std::size_t p) {
  V out;
  for (std::uint16_t v : rig.pulses(2, p)) {
    if (v != kNoPulse) out.push_back(v);
  }
  return out;
}

TEST(FirmwareResume, EstopClearArmInOneWriteResumesWhereTheServoStands) {
  Rig rig;
  at_1700(rig);
  const std::size_t p = rig.pulse_mark();
  rig.send(msg::estop{});
  rig.control(3);  // clear
  rig.control(1);  // arm
  ASSERT_EQ(rig.core().state(), State::armed);
  rig.heartbeat();
  rig.tick(10);
  // The cut (one zero), then 1700 and on toward rest at 0.5 us a tick: the tenth pulse is
  // 1695.5 us, sent as 1696.
  EXPECT_EQ(rig.pulses(2, p).front(), kNoPulse);
  const V d = driven(rig, p);
  ASSERT_EQ(d.size(), 10u);
  EXPECT_EQ(d.front(), 1700);
  EXPECT_EQ(d.back(), 1696);
  for (std::size_t k = 1; k < d.size(); ++k) EXPECT_LE(std::abs(d[k] - d[k - 1]), 1);
}

TEST(FirmwareResume, DisarmThenArmATickLaterResumesFromTheLastPulse) {
  Rig rig;
  at_1700(rig);
  rig.control(2);  // disarm
  rig.tick();
  EXPECT_EQ(rig.core().output_pulse_us(2), kNoPulse);
  const std::size_t p = rig.pulse_mark();
  rig.arm();
  rig.tick(4);
  // 1700, 1699.5, 1699, 1698.5 us, rounded half up.
  EXPECT_EQ(driven(rig, p), (V{1700, 1700, 1699, 1699}));
}

TEST(FirmwareResume, ClearDuringAParkResumesFromWhereTheParkGotTo) {
  Rig rig;
  at_1700(rig);
  // Heartbeats stop: the watchdog parks, toward rest at 0.5 us a tick.
  rig.tick(rig.core().active_config().watchdog_timeout_ms + 2);
  ASSERT_EQ(rig.core().fault_code(), FaultCode::watchdog);
  rig.tick(100);  // 50 us of the way to rest
  const std::uint16_t parked_at = rig.core().output_pulse_us(2);
  ASSERT_LT(parked_at, 1700);  // on its way to rest, not there
  ASSERT_GT(parked_at, 1500);
  rig.heartbeat();
  rig.control(3);
  ASSERT_EQ(rig.core().state(), State::idle);
  rig.tick();
  const std::size_t p = rig.pulse_mark();
  rig.arm();
  rig.tick(2);
  const V d = driven(rig, p);
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d[0], parked_at);
}

TEST(FirmwareResume, WithFeedbackTheFirstPulseIsTheMeasuredPosition) {
  // The servo lagged its last pulse: feedback says 1650 where 1700 was commanded.
  Rig rig({42, 1000}, 0, std::array<std::uint16_t, 3>{1500, 1500, 1650});
  at_1700(rig);
  rig.send(msg::estop{});
  rig.control(3);
  const std::size_t p = rig.pulse_mark();
  rig.arm();
  rig.tick();
  EXPECT_EQ(driven(rig, p), (V{1650}));
}

TEST(FirmwareResume, BeforeItsFirstPulseSinceStartUpAServoStartsAtRest) {
  Rig rig;
  rig.ready(slow_config());
  const std::size_t p = rig.pulse_mark();
  rig.arm();
  rig.tick();
  EXPECT_EQ(driven(rig, p), (V{1500}));
}

TEST(FirmwareResume, LimitsThatLeaveALimpServoOutsideAreRefusedUntilItIsInside) {
  Rig rig;
  at_1700(rig);
  rig.send(msg::estop{});
  rig.control(3);
  ASSERT_EQ(rig.core().state(), State::idle);
  // Channel 2's max below where it stands (1700): its next pulse could only be a jump.
  rig.control(4);
  EXPECT_EQ(rig.set(K::channel_max_pulse_us, 2, 1650, true).result,
            static_cast<std::uint8_t>(Reject::outside_limits));
  EXPECT_EQ(rig.core().active_config().channel[2].max_pulse_us, 2100);
  // Armed under the old limits, it goes to rest at its slew limit; then the commit is taken.
  rig.arm();
  for (int i = 0; i < 450; ++i) {
    if (i % 50 == 0) rig.heartbeat();
    rig.tick();
  }
  ASSERT_EQ(rig.core().output_pulse_us(2), 1500);
  rig.control(2);
  rig.tick();
  rig.control(4);
  EXPECT_EQ(rig.set(K::channel_max_pulse_us, 2, 1650, true).result, 0);
  EXPECT_EQ(rig.core().active_config().channel[2].max_pulse_us, 1650);
}

}  // namespace
}  // namespace orni::fw::test
