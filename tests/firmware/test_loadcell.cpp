// The load-cell sampler: counts -> mN with offset, tare and gain (hand-computed), the stream's
// rate and sequence numbers, tare averaging.
#include <gtest/gtest.h>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

using K = proto::ConfigKey;

TEST(FirmwareLoadcell, CountsToMilliNewtons) {
  Rig rig;
  rig.ready();
  // gains 1000, 2000, -500 uN/count; offsets 100, -200, 0
  rig.loadcell_on({1100, -1200, 4000});
  rig.tick();
  EXPECT_EQ(rig.core().force_mN(0), 1000);   // (1100 - 100) * 1000 / 1000
  EXPECT_EQ(rig.core().force_mN(1), -2000);  // (-1200 + 200) * 2000 / 1000
  EXPECT_EQ(rig.core().force_mN(2), -2000);  // 4000 * -500 / 1000
  const auto lc = rig.last<msg::loadcell>();
  ASSERT_TRUE(lc);
  EXPECT_EQ(lc->force_x_mN, 1000);
  EXPECT_EQ(lc->force_y_mN, -2000);
  EXPECT_EQ(lc->force_z_mN, -2000);
}

TEST(FirmwareLoadcell, TruncatesTowardZeroAndSaturatesTheFrame) {
  Rig rig;
  rig.ready();
  rig.loadcell_on({100 + 100000, -199, 3});
  rig.tick();
  EXPECT_EQ(rig.core().force_mN(0), 100000);
  EXPECT_EQ(rig.core().force_mN(1), 2);   // 1 * 2000 / 1000
  EXPECT_EQ(rig.core().force_mN(2), -1);  // 3 * -500 / 1000 = -1.5
  const auto lc = rig.last<msg::loadcell>();
  EXPECT_EQ(lc->force_x_mN, 32767);
  rig.loadcell_on({-2147483647, 2147483647, 0});
  rig.tick();
  EXPECT_EQ(rig.last<msg::loadcell>()->force_x_mN, -32767);
  EXPECT_EQ(rig.last<msg::loadcell>()->force_y_mN, 32767);
}

TEST(FirmwareLoadcell, TareAveragesTheNextSamples) {
  Rig rig;
  rig.ready();
  rig.loadcell_off();
  msg::tare t;
  t.samples = 4;
  const std::size_t m = rig.mark();
  rig.send(t);
  // counts - offset: axis 0: 10, 20, 30, 41 (mean 25.25); axis 1: 10, 10, 10, 11 (10.25);
  // axis 2: -1, -2, -2, -2 (-1.75, rounds to -2).
  rig.fake().queue = {{110, -190, -1}, {120, -190, -2}, {130, -190, -2}, {141, -189, -2}};
  rig.tick(3);
  EXPECT_FALSE(rig.core().tared());
  rig.tick();
  EXPECT_TRUE(rig.core().tared());
  EXPECT_EQ(rig.core().tare_counts(0), 25);
  EXPECT_EQ(rig.core().tare_counts(1), 10);
  EXPECT_EQ(rig.core().tare_counts(2), -2);
  const auto ev = rig.events(proto::EventCode::tared, m);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].value, 4);
  // The sample that completed the tare goes out after the event, so it already reads against
  // the new zero: (41, 11, -2) - (25, 10, -2) counts at gains 1, 2, -0.5 mN per count.
  const auto lc = rig.last<msg::loadcell>();
  ASSERT_TRUE(lc);
  EXPECT_EQ(lc->force_x_mN, 16);
  EXPECT_EQ(lc->force_y_mN, 2);
  EXPECT_EQ(lc->force_z_mN, 0);
  // Now zero force reads zero; 10 counts above reads the gain.
  rig.loadcell_on({125, -190, -2});
  rig.tick();
  EXPECT_EQ(rig.core().force_mN(0), 0);
  EXPECT_EQ(rig.core().force_mN(1), 0);
  EXPECT_EQ(rig.core().force_mN(2), 0);
  rig.loadcell_on({135, -180, 8});
  rig.tick();
  EXPECT_EQ(rig.core().force_mN(0), 10);
  EXPECT_EQ(rig.core().force_mN(1), 20);
  EXPECT_EQ(rig.core().force_mN(2), -5);
}

TEST(FirmwareLoadcell, ARepeatedTareCarriesOnAndADifferentOneRestarts) {
  // The host resends a tare whose reply it did not see in time: the same tare again while it
  // averages is that retry and must not restart (a restart could finish after the host has
  // moved on, shifting the zero under its next measurement).
  Rig rig;
  rig.ready();
  rig.loadcell_off();
  msg::tare t;
  t.samples = 4;
  const std::size_t m = rig.mark();
  rig.send(t);
  rig.fake().queue = {{110, -200, 0}, {120, -200, 0}, {130, -200, 0}, {140, -200, 0},
                      {150, -200, 0}, {160, -200, 0}};
  rig.tick(2);
  rig.send(t);  // the retry
  rig.tick(2);
  ASSERT_TRUE(rig.core().tared());
  EXPECT_EQ(rig.core().tare_counts(0), 25);  // 10, 20, 30, 40: not 30, 40, 50, 60
  EXPECT_EQ(rig.events(proto::EventCode::tared, m).size(), 1u);
  // A tare of another length is a new request: it starts over.
  rig.fake().queue = {{110, -200, 0}, {120, -200, 0}, {200, -200, 0}, {300, -200, 0}};
  t.samples = 3;
  rig.send(t);
  rig.tick(1);  // 10
  rig.send(t);  // same length: carries on
  rig.tick(1);  // 20
  msg::tare u;
  u.samples = 2;
  rig.send(u);  // another length: restarts on the next two
  rig.tick(2);  // 100, 200
  EXPECT_EQ(rig.core().tare_counts(0), 150);
  EXPECT_EQ(rig.events(proto::EventCode::tared, m).size(), 2u);
}

TEST(FirmwareLoadcell, TheStatusSaysWhileATareIsAveraging) {
  Rig rig;
  rig.ready();
  rig.loadcell_on({100, -200, 0});
  msg::tare t;
  t.samples = 300;
  rig.send(t);
  rig.tick(150);
  auto st = rig.last<msg::status>();
  ASSERT_TRUE(st);
  EXPECT_EQ(st->flags & 16, 16);
  EXPECT_EQ(st->flags & 4, 0);
  rig.tick(300);
  st = rig.last<msg::status>();
  EXPECT_EQ(st->flags & 16, 0);
  EXPECT_EQ(st->flags & 4, 4);
}

TEST(FirmwareLoadcell, HalfCountsRoundAwayFromZero) {
  Rig rig;
  rig.ready();
  rig.loadcell_off();
  msg::tare t;
  t.samples = 2;
  rig.send(t);
  rig.fake().queue = {{100, -200, 0}, {101, -201, 0}};  // 0.5 and -0.5
  rig.tick(2);
  EXPECT_EQ(rig.core().tare_counts(0), 1);
  EXPECT_EQ(rig.core().tare_counts(1), -1);
  EXPECT_EQ(rig.core().tare_counts(2), 0);
}

TEST(FirmwareLoadcell, StreamsAtTheSampleRateWithSequenceNumbers) {
  Rig rig;
  Config c = standard_config();
  c.sample_rate_hz = 100;  // every 10th tick
  rig.ready(c);
  const std::size_t m = rig.mark();
  rig.tick(250);
  const auto lc = rig.sent<msg::loadcell>(m);
  ASSERT_EQ(lc.size(), 25u);
  for (std::size_t i = 0; i < lc.size(); ++i) EXPECT_EQ(lc[i].seq, i);
  const auto sv = rig.sent<msg::servo>(m);
  ASSERT_EQ(sv.size(), 25u);
  for (std::size_t i = 0; i < sv.size(); ++i) {
    EXPECT_EQ(sv[i].seq, i);
    EXPECT_EQ(sv[i].pulse0_us, 0);  // idle: no pulse
  }
  const auto lt = rig.sent<msg::loadcell_time>(m);
  ASSERT_EQ(lt.size(), 3u);
  EXPECT_EQ(lt[0].seq, 0);
  EXPECT_EQ(lt[1].seq, 10);
  EXPECT_EQ(lt[2].seq, 20);
  // 10 ms apart, stamped with the time the sample was read.
  std::vector<std::uint32_t> times;
  for (std::size_t i = m; i < rig.fake().frames.size(); ++i) {
    if (rig.fake().frames[i].frame.id == static_cast<std::uint16_t>(proto::MessageId::loadcell)) {
      times.push_back(rig.fake().frames[i].t_us);
    }
  }
  for (std::size_t i = 1; i < times.size(); ++i) EXPECT_EQ(times[i] - times[i - 1], 10000u);
  EXPECT_EQ(lt[1].t_us, times[10]);
}

TEST(FirmwareLoadcell, MeasuredPositionsEveryTenthSampleWhereTheBoardHasFeedback) {
  // Channel 1 has no feedback: 0 in its field.
  Rig rig({42, 1000}, 0, std::array<std::uint16_t, 3>{1510, 0, 1490});
  Config c = standard_config();
  c.sample_rate_hz = 100;
  rig.ready(c);
  const std::size_t m = rig.mark();
  rig.tick(250);
  const auto sm = rig.sent<msg::servo_measured>(m);
  ASSERT_EQ(sm.size(), 2u);  // seq 5 and 15 of 0..24
  EXPECT_EQ(sm[0].seq, 5);
  EXPECT_EQ(sm[1].seq, 15);
  EXPECT_EQ(sm[0].pulse0_us, 1510);
  EXPECT_EQ(sm[0].pulse1_us, 0);
  EXPECT_EQ(sm[0].pulse2_us, 1490);
  rig.fake().feedback = std::array<std::uint16_t, 3>{1600, 1700, 1800};
  rig.tick(100);
  const auto later = rig.last<msg::servo_measured>();
  ASSERT_TRUE(later);
  EXPECT_EQ(later->seq, 25);
  EXPECT_EQ(later->pulse1_us, 1700);
}

TEST(FirmwareLoadcell, NoMeasuredFramesWithoutFeedback) {
  Rig rig;
  rig.ready();
  rig.tick(100);
  EXPECT_TRUE(rig.sent<msg::servo_measured>().empty());
}

TEST(FirmwareLoadcell, ServoFramesCarryTheCommandedPulses) {
  Rig rig;
  armed(rig);
  rig.tick();
  const auto sv = rig.last<msg::servo>();
  ASSERT_TRUE(sv);
  EXPECT_EQ(sv->pulse0_us, 1500);
  EXPECT_EQ(sv->pulse1_us, 1400);
  EXPECT_EQ(sv->pulse2_us, 1500);
  EXPECT_EQ(sv->seq, rig.last<msg::loadcell>()->seq);
}

TEST(FirmwareLoadcell, NothingStreamsBeforeAConfiguration) {
  Rig rig;
  rig.loadcell_on();
  rig.tick(50);
  EXPECT_TRUE(rig.sent<msg::loadcell>().empty());
  EXPECT_EQ(rig.set(K::sample_rate_hz, 0, 1000).result, 0);
  rig.tick(5);
  EXPECT_TRUE(rig.sent<msg::loadcell>().empty());  // pending only
}

}  // namespace
}  // namespace orni::fw::test
