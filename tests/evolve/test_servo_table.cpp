// The planner's table check against hand-computed limits, and the channel map's refusals. (The
// table built from a genome is tested through the rig's adapter, tests/rig/test_trial_table.cpp,
// and held to the firmware's verdict there.)
#include <gtest/gtest.h>

#include <cmath>
#include <utility>
#include <stdexcept>

#include "evolve/rng.hpp"
#include "evolve/servo_table.hpp"

namespace orni::evolve {
namespace {

const ServoLimitSet kLimits{{{1125, 1875, 1500, 4800}, {1100, 1900, 1400, 3000},
                             {1200, 1800, 1500, 10000}}};

ServoTable rest_table(std::size_t n) {
  return ServoTable(n, std::array<std::uint16_t, 3>{1500, 1400, 1500});
}

TEST(ServoTable, SlewLimitIsSpeedTimesSampleTickInWholeMicroseconds) {
  // Channel 0 at 4800 us/s: 4.8 us per 1 ms sample; at 1333 us, 6.3984 us.
  ServoTable t = rest_table(4);
  t[1][0] = 1504;  // 4 us: inside
  t[2][0] = 1508;
  t[3][0] = 1504;  // and the wrap back to 1500: 4 us
  EXPECT_EQ(check_servo_table(t, kLimits, 1000).rule, TableCheck::Rule::ok);
  t[2][0] = 1509;  // 5 us in 1 ms: over
  TableCheck v = check_servo_table(t, kLimits, 1000);
  EXPECT_EQ(v.rule, TableCheck::Rule::slew);
  EXPECT_EQ(v.channel, 0);
  EXPECT_EQ(v.index, 2u);
  EXPECT_FALSE(v.wrap);
  EXPECT_EQ(describe(v, t, kLimits, 1000),
            "channel 0 sample 2 moves 5 us in 1000 us, over the slew limit (4.8 us at 4800 us/s)");
  EXPECT_EQ(check_servo_table(t, kLimits, 1333).rule, TableCheck::Rule::ok);  // 5 < 6.4
}

TEST(ServoTable, TheWrapIsAStep) {
  ServoTable t = rest_table(3);
  t[1][1] = 1403;
  t[2][1] = 1406;  // channel 1: 3 us per ms; the wrap 1406 -> 1400 is 6 us
  const TableCheck v = check_servo_table(t, kLimits, 1000);
  EXPECT_EQ(v.rule, TableCheck::Rule::slew);
  EXPECT_EQ(v.channel, 1);
  EXPECT_EQ(v.index, 0u);
  EXPECT_TRUE(v.wrap);
  EXPECT_EQ(describe(v, t, kLimits, 1000),
            "channel 1 wrap (last to first sample) moves 6 us in 1000 us, over the slew limit "
            "(3.0 us at 3000 us/s)");
}

TEST(ServoTable, LimitsAreInclusiveAndCheckedBeforeSlew) {
  ServoTable t = rest_table(2);
  t[0][2] = 1800;  // channel 2's max, 300 us from the other sample: a slew break too
  EXPECT_EQ(check_servo_table(t, kLimits, 1000).rule, TableCheck::Rule::slew);
  t[0][2] = 1801;
  const TableCheck v = check_servo_table(t, kLimits, 1000);
  EXPECT_EQ(v.rule, TableCheck::Rule::outside_limits);
  EXPECT_EQ(v.channel, 2);
  EXPECT_EQ(v.index, 0u);
  EXPECT_EQ(describe(v, t, kLimits, 1000), "channel 2 sample 0 at 1801 us is outside 1200..1800 us");
}

TEST(ServoTable, SizeIsTwoToFiveHundredTwelve) {
  EXPECT_EQ(check_servo_table(rest_table(1), kLimits, 1000).rule, TableCheck::Rule::size);
  EXPECT_EQ(check_servo_table(rest_table(2), kLimits, 1000).rule, TableCheck::Rule::ok);
  EXPECT_EQ(check_servo_table(rest_table(512), kLimits, 1000).rule, TableCheck::Rule::ok);
  const ServoTable big = rest_table(513);
  EXPECT_EQ(describe(check_servo_table(big, kLimits, 1000), big, kLimits, 1000),
            "a table has 2..512 samples, not 513");
}

TEST(ServoTable, ChannelMapRefusalsNameTheChannel) {
  ChannelMap m = default_channel_map(true);
  EXPECT_NO_THROW(check_channel_map(m));
  auto message = [](const ChannelMap& bad) {
    try {
      check_channel_map(bad);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  ChannelMap twice = m;
  twice.servo = {0, 0, 2};
  EXPECT_EQ(message(twice), "pattern channel 1 drives servo 0, which another channel already drives");
  ChannelMap range = m;
  range.servo[2] = 3;
  EXPECT_EQ(message(range), "pattern channel 2 drives servo 3, not one of 0..2");
  ChannelMap sign = m;
  sign.sign[0] = 0;
  EXPECT_EQ(message(sign), "pattern channel 0 has sign 0, not +1 or -1");
  ChannelMap scale = m;
  scale.us_per_unit[1] = -2;
  EXPECT_EQ(message(scale), "pattern channel 1 has scale -2.000000 us per unit, not a finite positive number");
}

TEST(ServoTable, DefaultMapIsTheSimulatedRigsServoScaling) {
  // Direct: 0.1 deg per us = 572.96 us per rad; cable: 60 um per us = 16666.7 us per m.
  EXPECT_NEAR(default_channel_map(true).us_per_unit[0], 180.0 / 3.14159265358979323846 * 10, 1e-9);
  EXPECT_NEAR(default_channel_map(false).us_per_unit[2], 1.0 / 60e-6, 1e-9);
}

}  // namespace
}  // namespace orni::evolve

// scaled_genome and played_genome: the genome of the motion a scale policy played.
namespace orni::evolve {
namespace {

TEST(ScaledGenome, IsTheSameMotionTimesTheFactor) {
  PatternRanges r;  // sine: A = 20 (g + 1) / 2; bezier: q = 10 g
  const Genome sine{{0.5, 0.2, -0.5, 0.1, 0.0, 0.3, 0.4}};
  const Genome bez = [] {
    Genome g;
    for (int i = 0; i < 31; ++i) g.genes.push_back(0.9 * std::sin(1.3 * i + 0.2));
    g.genes[7] = 0.6;
    return g;
  }();
  for (const auto& [kind, g] : {std::pair{PatternKind::sine, sine}, std::pair{PatternKind::bezier, bez}}) {
    const Pattern a = Pattern::decode(kind, g, r);
    const Pattern b = Pattern::decode(kind, scaled_genome(kind, g, 0.4), r);
    EXPECT_DOUBLE_EQ(b.period_s(), a.period_s());
    for (double t : {0.0, 0.013, 0.1, 0.377}) {
      const ChannelValues va = a.velocity(t), vb = b.velocity(t);
      const ChannelValues xa = a.displacement(t), xb = b.displacement(t);
      for (std::size_t c = 0; c < kChannels; ++c) {
        EXPECT_NEAR(vb[c], 0.4 * va[c], 1e-12 * (1 + std::abs(va[c])));
        EXPECT_NEAR(xb[c], 0.4 * xa[c], 1e-12 * (1 + std::abs(xa[c])));
      }
    }
  }
  // Hand-computed: the sine's first amplitude gene 0.5 (A = 15) at 0.4 is A = 6: g = -0.4.
  EXPECT_DOUBLE_EQ(scaled_genome(PatternKind::sine, sine, 0.4).genes[0], 0.4 * 1.5 - 1);
  EXPECT_DOUBLE_EQ(scaled_genome(PatternKind::bezier, bez, 0.5).genes[7], 0.3);
  EXPECT_THROW(scaled_genome(PatternKind::sine, sine, 0.0), std::invalid_argument);
  EXPECT_THROW(scaled_genome(PatternKind::sine, sine, 1.5), std::invalid_argument);
}

// What seeding from a scale-policy run relies on: the played genome's own table, under the same
// limits and the refuse policy, is the scaled table, sample for sample.
TEST(PlayedGenome, ItsTablePlaysWholeAndIsTheScaledTable) {
  const ServoLimitSet lim{{{1125, 1875, 1500, 4800}, {1100, 1900, 1400, 3000},
                           {1200, 1800, 1500, 10000}}};
  int scaled = 0;
  for (PatternKind kind : {PatternKind::sine, PatternKind::bezier}) {
    PatternRanges r;
    r.amplitude_max = 20.0;
    r.freq_max_hz = 5.0;
    const ChannelMap map = default_channel_map(kind == PatternKind::sine);
    Rng rng(7, static_cast<std::uint64_t>(kind));
    for (int n = 0; n < 150; ++n) {
      Genome g;
      for (std::size_t i = 0; i < gene_count(kind); ++i) g.genes.push_back(rng.uniform(-1, 1));
      const TableBuild b =
          build_servo_table(Pattern::decode(kind, g, r), map, lim, 1000, TablePolicy::scale);
      if (b.refused || b.scale == 1.0) continue;
      ++scaled;
      Individual ind;
      ind.genome = g;
      ind.result = Result{};
      ind.result->metrics = {{"fitness_N", 0.1}, {"table_scale", b.scale}};
      const Genome played = played_genome(kind, ind);
      const TableBuild p =
          build_servo_table(Pattern::decode(kind, played, r), map, lim, 1000, TablePolicy::refuse);
      SCOPED_TRACE("genome " + std::to_string(n) + " scale " + std::to_string(b.scale));
      ASSERT_FALSE(p.refused) << p.reason;
      EXPECT_EQ(p.scale, 1.0);
      EXPECT_EQ(p.sample_tick_us, b.sample_tick_us);
      EXPECT_EQ(p.table, b.table);
    }
  }
  EXPECT_GT(scaled, 100);  // the property was tested on scaled tables, not vacuously
  Individual unscaled;
  unscaled.genome = Genome{{0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7}};
  EXPECT_EQ(played_genome(PatternKind::sine, unscaled).genes, unscaled.genome.genes);
}

}  // namespace
}  // namespace orni::evolve
