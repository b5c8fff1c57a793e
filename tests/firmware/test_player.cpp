// The waveform player: samples at the right ticks, ramp-in and ramp-out amplitudes (hand-
// computed), stop, table ticks longer than the firmware tick, jitter, and the clock wrap.
#include <gtest/gtest.h>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

using E = proto::EventCode;
using V = std::vector<std::uint16_t>;

// rest: ch0 1500, ch1 1400, ch2 1500
const Table kTable = {{1600, 1370, 1500}, {1700, 1390, 1500}, {1600, 1410, 1500}, {1500, 1400, 1500}};

TEST(FirmwarePlayer, PlaysTheTableAtItsTickThenHoldsRest) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  const std::size_t m = rig.mark();
  rig.send(run_msg(2));
  EXPECT_EQ(rig.core().state(), State::running);
  const std::size_t p = rig.pulse_mark();
  const std::uint32_t t0 = rig.now() + 1000;
  rig.tick(10);
  EXPECT_EQ(rig.pulses(0, p), (V{1600, 1700, 1600, 1500, 1600, 1700, 1600, 1500, 1500, 1500}));
  EXPECT_EQ(rig.pulses(1, p), (V{1370, 1390, 1410, 1400, 1370, 1390, 1410, 1400, 1400, 1400}));
  // Sample k goes out at t0 + k ms.
  int k = 0;
  for (std::size_t i = p; i < rig.fake().pulses.size(); ++i) {
    const auto& rec = rig.fake().pulses[i];
    if (rec.channel != 0) continue;
    EXPECT_EQ(rec.t_us, t0 + 1000u * static_cast<std::uint32_t>(k));
    ++k;
  }
  EXPECT_EQ(rig.core().state(), State::armed);
  const auto phases = rig.events(E::phase, m);
  ASSERT_EQ(phases.size(), 2u);
  EXPECT_EQ(phases[0].arg, static_cast<std::uint8_t>(Phase::steady));
  EXPECT_EQ(phases[1].arg, static_cast<std::uint8_t>(Phase::done));
  const auto changes = rig.events(E::state_changed, m);
  ASSERT_EQ(changes.size(), 2u);
  EXPECT_EQ(changes[0].arg, 2);
  EXPECT_EQ(changes[1].arg, 1);
}

TEST(FirmwarePlayer, RampInAndOutScaleTheAmplitudeAroundRest) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  const std::size_t m = rig.mark();
  rig.send(run_msg(1, 1, 1));
  const std::size_t p = rig.pulse_mark();
  rig.tick(13);
  // ch0, rest 1500. Ramp-in a = k/4: 1500 + 0, + 200/4, + 100*2/4, + 0.
  // Steady. Ramp-out a = (3-j)/4: + 100*3/4, + 200*2/4, + 100/4, + 0. Then rest.
  EXPECT_EQ(rig.pulses(0, p),
            (V{1500, 1550, 1550, 1500, 1600, 1700, 1600, 1500, 1575, 1600, 1525, 1500, 1500}));
  // ch1, rest 1400, truncated toward rest: -10/4 -> -2, 20/4 -> 5; -30*3/4 = -22.5 -> -22,
  // -10*2/4 = -5, 10/4 = 2.5 -> 2.
  EXPECT_EQ(rig.pulses(1, p),
            (V{1400, 1398, 1405, 1400, 1370, 1390, 1410, 1400, 1378, 1395, 1402, 1400, 1400}));
  EXPECT_EQ(rig.pulses(2, p), V(13, 1500));
  const auto phases = rig.events(E::phase, m);
  ASSERT_EQ(phases.size(), 4u);
  for (std::uint8_t i = 0; i < 4; ++i) EXPECT_EQ(phases[i].arg, i);
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwarePlayer, TableTickLongerThanTheFirmwareTickHoldsEachSample) {
  Rig rig;
  armed(rig);
  // 200 us steps at 2 ms: within channel 0's 100 us per 1 ms.
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1700, 1400, 1500}}, 3, 2000).result, 0);
  rig.send(run_msg(1));
  const std::size_t p = rig.pulse_mark();
  rig.tick(6);
  // Sample 1 (1700) is due at 2 ms; the output layer takes it there at 100 us per tick.
  EXPECT_EQ(rig.pulses(0, p), (V{1500, 1500, 1600, 1700, 1600, 1500}));
}

TEST(FirmwarePlayer, StopZeroGoesStraightToRestSlewLimited) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  rig.send(run_msg(100));
  rig.tick(2);  // at 1700
  rig.send(msg::stop{});
  const std::size_t p = rig.pulse_mark();
  rig.tick(3);
  EXPECT_EQ(rig.core().state(), State::armed);
  EXPECT_EQ(rig.pulses(0, p), (V{1600, 1500, 1500}));
}

TEST(FirmwarePlayer, StopRampsOutFromFullAmplitude) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  const std::size_t p = rig.pulse_mark();
  rig.send(run_msg(100));
  rig.tick(6);  // k = 0..5
  msg::stop s;
  s.ramp_out_cycles = 1;
  const std::size_t m = rig.mark();
  rig.send(s);
  rig.tick(5);  // k = 6..9 ramp out, then done
  // k6 (1600) at 3/4: 1575, but from 1700 the output may only fall to 1600 in one tick;
  // k7 (1500) at 2/4: 1500; k8 (1600) at 1/4: 1525; k9 at 0: 1500; then rest.
  EXPECT_EQ(rig.pulses(0, p),
            (V{1600, 1700, 1600, 1500, 1600, 1700, 1600, 1500, 1525, 1500, 1500}));
  const auto phases = rig.events(E::phase, m);
  ASSERT_EQ(phases.size(), 2u);
  EXPECT_EQ(phases[0].arg, static_cast<std::uint8_t>(Phase::ramp_out));
  EXPECT_EQ(phases[1].arg, static_cast<std::uint8_t>(Phase::done));
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwarePlayer, StopDuringRampInRampsOutFromTheAmplitudeReached) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  const std::size_t p = rig.pulse_mark();
  rig.send(run_msg(100, 2));  // ramp-in over 8 samples: a = k/8
  rig.tick(4);                // k = 0..3: 1500, 1500 + 200/8, 1500 + 100*2/8, 1500
  msg::stop s;
  s.ramp_out_cycles = 1;
  rig.send(s);
  rig.tick(5);
  // From a = 4/8: a_j = (4/8) * (3-j)/4 = (3-j)/8 at k = 4..7:
  // 1600 -> 1500 + 37.5 -> 1537, 1700 -> 1550, 1600 -> 1512, 1500 -> 1500; then rest.
  EXPECT_EQ(rig.pulses(0, p), (V{1500, 1525, 1525, 1500, 1537, 1550, 1512, 1500, 1500}));
}

TEST(FirmwarePlayer, AdvancesOnStepTimeNotOnFrames) {
  Rig rig;
  armed(rig);
  // Channel 2 allows 200 us per ms.
  const Table t = {{1500, 1400, 1500}, {1500, 1400, 1600}, {1500, 1400, 1700}, {1500, 1400, 1600}};
  ASSERT_EQ(rig.upload(t).result, 0);
  rig.send(run_msg(2));
  const std::size_t p = rig.pulse_mark();
  rig.step_by(1000);  // start: k = 0
  // Jittered ticks, with bus traffic in between that must not matter.
  for (std::uint32_t dt : {700u, 1300u, 1000u, 900u, 1100u}) {
    for (int i = 0; i < 5; ++i) {
      msg::config_get g;
      g.key = static_cast<std::uint8_t>(proto::ConfigKey::tick_us);
      rig.send(g);
    }
    rig.step_by(dt);
  }
  // elapsed 0.7 ms: k0; 2.0: k2; 3.0: k3; 3.9: k3; 5.0: k5 (sample 1)
  EXPECT_EQ(rig.pulses(2, p), (V{1500, 1500, 1700, 1600, 1600, 1600}));
}

TEST(FirmwarePlayer, SurvivesTheClockWrap) {
  Rig rig({1, 1000}, 0xFFFFFFFFu - 4500u);
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  rig.send(run_msg(3));
  const std::size_t p = rig.pulse_mark();
  rig.tick(13);
  EXPECT_EQ(rig.pulses(0, p), (V{1600, 1700, 1600, 1500, 1600, 1700, 1600, 1500, 1600, 1700, 1600,
                                 1500, 1500}));
  EXPECT_EQ(rig.core().state(), State::armed);
  EXPECT_EQ(rig.core().fault_code(), FaultCode::none);
}

TEST(FirmwarePlayer, LongRunsKeepPlayingUnderHeartbeats) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload(kTable).result, 0);
  rig.send(run_msg(1000));
  tick_hb(rig, 3000);
  EXPECT_EQ(rig.core().state(), State::running);
  tick_hb(rig, 1001);
  EXPECT_EQ(rig.core().state(), State::armed);
}

TEST(FirmwarePlayer, ChannelsNotInTheTableHoldRest) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload({{1600, 0, 0}, {1500, 0, 0}}, 1).result, 0);
  rig.send(run_msg(2));
  const std::size_t p = rig.pulse_mark();
  rig.tick(4);
  EXPECT_EQ(rig.pulses(0, p), (V{1600, 1500, 1600, 1500}));
  EXPECT_EQ(rig.pulses(1, p), V(4, 1400));
  EXPECT_EQ(rig.pulses(2, p), V(4, 1500));
}

}  // namespace
}  // namespace orni::fw::test
