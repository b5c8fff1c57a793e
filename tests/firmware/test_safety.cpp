// Safety trips: heartbeat watchdog, protocol version, over-force, stale load cell, e-stop
// message and input; what each does to the outputs; what clears them.
#include <gtest/gtest.h>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

using V = std::vector<std::uint16_t>;

const Table kTable = {{1600, 1370, 1500}, {1700, 1390, 1700}, {1600, 1410, 1900}, {1500, 1400, 1700}};

// `held` ticks of the rest pulse, then `off` ticks without pulses.
V rest_then_off(std::uint16_t rest, int held, int off) {
  V v(static_cast<std::size_t>(held), rest);
  v.insert(v.end(), static_cast<std::size_t>(off), std::uint16_t{0});
  return v;
}

TEST(FirmwareSafety, WatchdogTripsWithinTimeoutPlusOneTick) {
  Rig rig;
  armed(rig);            // heartbeat at t = 0
  rig.tick(198);         // t = 200 ms: age == timeout
  EXPECT_EQ(rig.core().state(), State::armed);
  const std::size_t m = rig.mark();
  rig.tick();            // t = 201 ms
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::watchdog);
  const auto f = rig.sent<msg::fault>(m);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].code, static_cast<std::uint8_t>(FaultCode::watchdog));
  EXPECT_EQ(f[0].state, 1);
  EXPECT_EQ(f[0].channel, kNone);
  EXPECT_EQ(f[0].value, 201);
  // Parked at rest already: the rest pulse is held for kParkHoldUs, then no more pulses.
  const std::size_t p = rig.pulse_mark();
  rig.tick(kParkHoldUs / 1000 + 1);
  const V seen = rig.pulses(0, p);
  EXPECT_EQ(seen, rest_then_off(1500, kParkHoldUs / 1000 - 1, 2));
}

// Ticks until the state is no longer `s`; returns the pulse mark before the last tick (the
// one that changed it).
std::size_t tick_while(Rig& rig, State s) {
  std::size_t q = rig.pulse_mark();
  for (int n = 0; rig.core().state() == s; ++n) {
    if (n > 100000) {
      ADD_FAILURE() << "still in state " << int(s) << " after 100 s";
      break;
    }
    q = rig.pulse_mark();
    rig.tick();
  }
  return q;
}

TEST(FirmwareSafety, WatchdogWhileRunningRampsToRestAtTheSlewLimitThenStops) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  rig.send(run_msg(60000));
  rig.tick(3);  // k = 0, 1, 2
  rig.heartbeat();
  const std::uint32_t last_hb = rig.now();
  const std::size_t q = tick_while(rig, State::running);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::watchdog);
  EXPECT_EQ(rig.now() - last_hb, 201000u);  // the first tick past the 200 ms timeout
  rig.tick(kParkHoldUs / 1000 + 10);
  // The last sample played was k = 202 (index 2: 1600, 1410, 1900). From there every
  // channel moves only toward rest at its slew limit, holds rest for kParkHoldUs, then goes
  // quiet.
  const int hold = kParkHoldUs / 1000;
  EXPECT_EQ(rig.pulses(0, q), rest_then_off(1500, hold + 1, 10));
  EXPECT_EQ(rig.pulses(1, q), rest_then_off(1400, hold + 1, 10));
  V ch2{1700};
  const V rest2 = rest_then_off(1500, hold + 1, 9);
  ch2.insert(ch2.end(), rest2.begin(), rest2.end());
  EXPECT_EQ(rig.pulses(2, q), ch2);
}

TEST(FirmwareSafety, WatchdogParksFromFarAway) {
  Rig rig;
  armed(rig);
  msg::jog j;
  j.channel = 0;
  j.target_pulse_us = 2000;
  j.speed_us_per_s = 65535;
  rig.send(j);
  tick_hb(rig, 10);  // 1500 -> 2000 at 100 us per tick: there after 5 ticks
  ASSERT_EQ(rig.fake().last[0], 2000);
  const std::size_t q = tick_while(rig, State::armed);
  ASSERT_EQ(rig.core().fault_code(), FaultCode::watchdog);
  rig.tick(kParkHoldUs / 1000 + 7);
  V want{1900, 1800, 1700, 1600};
  const V rest = rest_then_off(1500, kParkHoldUs / 1000 + 1, 3);
  want.insert(want.end(), rest.begin(), rest.end());
  EXPECT_EQ(rig.pulses(0, q), want);
}

TEST(FirmwareSafety, ClearingAWatchdogFaultNeedsHeartbeats) {
  Rig rig;
  armed(rig);
  rig.tick(300);
  ASSERT_EQ(rig.core().fault_code(), FaultCode::watchdog);
  const std::size_t m = rig.mark();
  rig.control(3);
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  rig.heartbeat();
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::idle);
}

TEST(FirmwareSafety, WrongProtocolVersionFaultsInAnyState) {
  Rig rig;
  rig.ready();
  const std::size_t m = rig.mark();
  rig.heartbeat(2);
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::protocol_version);
  const auto f = rig.sent<msg::fault>(m);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].value, 2);
  EXPECT_EQ(f[0].state, 0);
  rig.control(3);
  EXPECT_EQ(rig.last_reject(m), Reject::faulted);
  rig.heartbeat(1);
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::idle);
}

TEST(FirmwareSafety, OverForceTripsOnAnyAxisWhileArmed) {
  Rig rig;
  rig.ready();
  // Idle: no trip. Axis 1: (-3200 + 200) * 2 = -6000 mN, limit 5000.
  rig.loadcell_on({100, -3200, 0});
  rig.tick();
  EXPECT_EQ(rig.core().state(), State::idle);
  rig.loadcell_on({100, -2700, 0});  // exactly -5000: not over
  rig.tick();
  rig.arm();
  rig.tick();
  EXPECT_EQ(rig.core().state(), State::armed);
  const std::size_t m = rig.mark();
  rig.loadcell_on({100, -3200, 0});
  rig.tick();
  EXPECT_EQ(rig.core().fault_code(), FaultCode::over_force);
  const auto f = rig.sent<msg::fault>(m);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].channel, 1);
  EXPECT_EQ(f[0].value, -6000);
  EXPECT_EQ(f[0].state, 1);
  // Cleared only once the force is back inside.
  rig.heartbeat();
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::fault);
  rig.loadcell_on();
  rig.tick();
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::idle);
}

TEST(FirmwareSafety, StaleLoadCellTripsAfterTwoSamplePeriods) {
  Rig rig;
  armed(rig);
  rig.loadcell_off();  // last sample at the last tick
  rig.tick(2);         // 2 ms = two periods: still fine
  EXPECT_EQ(rig.core().state(), State::armed);
  const std::size_t m = rig.mark();
  rig.tick();
  EXPECT_EQ(rig.core().fault_code(), FaultCode::stale_loadcell);
  EXPECT_EQ(rig.sent<msg::fault>(m)[0].value, 3000);
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::fault);
  rig.loadcell_on();
  rig.tick();
  rig.control(3);
  EXPECT_EQ(rig.core().state(), State::idle);
}

TEST(FirmwareSafety, StaleLoadCellDoesNotTripWhenIdle) {
  Rig rig;
  rig.ready();
  rig.loadcell_off();
  rig.tick(50);
  EXPECT_EQ(rig.core().state(), State::idle);
}

TEST(FirmwareSafety, EstopMessageCutsTheOutputsAtOnce) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  rig.send(run_msg(100));
  rig.tick(3);
  const std::size_t p = rig.pulse_mark();
  const std::size_t m = rig.mark();
  msg::estop e;
  e.reason = 77;
  rig.send(e);  // no tick yet
  EXPECT_EQ(rig.core().state(), State::fault);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_message);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(rig.pulses(ch, p), (V{0}));
  const auto f = rig.sent<msg::fault>(m);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].value, 77);
  EXPECT_EQ(f[0].state, 2);
  rig.tick(3);
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(rig.pulses(ch, p), (V{0, 0, 0, 0}));
}

TEST(FirmwareSafety, EstopMessageFaultsEvenWhenIdleOrMalformed) {
  Rig rig;
  rig.ready();
  proto::Frame f;
  f.id = static_cast<std::uint16_t>(proto::MessageId::estop);
  f.dlc = 0;
  const std::size_t m = rig.mark();
  rig.ingest(f);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_message);
  EXPECT_EQ(rig.last_reject(m), Reject::bad_length);
}

TEST(FirmwareSafety, EstopInputFaultsAtTheNextTickInAnyState) {
  for (bool arm : {false, true}) {
    Rig rig;
    rig.ready();
    if (arm) {
      rig.arm();
      rig.tick();
    }
    rig.fake().estop = true;
    const std::size_t p = rig.pulse_mark();
    rig.tick();
    EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_input);
    for (int ch = 0; ch < 3; ++ch) {
      for (std::uint16_t v : rig.pulses(ch, p)) EXPECT_EQ(v, 0);
    }
  }
}

TEST(FirmwareSafety, EstopEscalatesAParkingFault) {
  Rig rig;
  armed(rig);
  msg::jog j;
  j.channel = 0;
  j.target_pulse_us = 2000;
  j.speed_us_per_s = 65535;
  rig.send(j);
  tick_hb(rig, 10);
  tick_while(rig, State::armed);
  ASSERT_EQ(rig.fake().last[0], 1900);  // parking
  const std::size_t m = rig.mark();
  const std::size_t p = rig.pulse_mark();
  rig.send(msg::estop{});
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_message);
  EXPECT_EQ(rig.sent<msg::fault>(m).size(), 1u);
  rig.tick();
  EXPECT_EQ(rig.pulses(0, p), (V{0, 0}));
  // A park-type fault never replaces an e-stop.
  rig.loadcell_off();
  rig.tick(5);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::estop_message);
}

TEST(FirmwareSafety, BadIdentityLatchesAnInternalFault) {
  FakeHal fake;
  Core core(fake.hal(), Identity{1, 0});
  EXPECT_EQ(core.state(), State::fault);
  EXPECT_EQ(core.fault_code(), FaultCode::internal);
  core.step(0);
  core.step(1000);
  for (const auto& p : fake.pulses) EXPECT_EQ(p.pulse_us, 0);
}

TEST(FirmwareSafety, NullHalIsHarmless) {
  Core core(Hal{}, Identity{1, 1000});
  for (std::uint32_t t = 0; t < 10000; t += 1000) core.step(t);
  core.ingest(proto::encode(msg::estop{}), 10000);
  EXPECT_EQ(core.state(), State::fault);
}

}  // namespace
}  // namespace orni::fw::test

namespace orni::fw::test {
namespace {

// Frames the link lost (a full receive queue, an overrun) are reported: status flag bit 5 once
// any was lost, and the count as the read-only key rx_lost.
TEST(FirmwareSafety, FramesLostOnReceiveAreReportedInStatusAndAKey) {
  Rig rig;
  rig.ready();
  rig.tick(100);
  EXPECT_EQ(rig.last<msg::status>()->flags & 32, 0);
  EXPECT_EQ(rig.get(proto::ConfigKey::rx_lost).value, 0);
  rig.fake().rx_lost = 47675;
  rig.tick(100);
  EXPECT_EQ(rig.last<msg::status>()->flags & 32, 32);
  const auto v = rig.get(proto::ConfigKey::rx_lost);
  EXPECT_EQ(v.result, 0);
  EXPECT_EQ(v.value, 47675);
  EXPECT_EQ(rig.set(proto::ConfigKey::rx_lost, 0, 0).result,
            static_cast<std::uint8_t>(Reject::read_only));
}

}  // namespace
}  // namespace orni::fw::test
