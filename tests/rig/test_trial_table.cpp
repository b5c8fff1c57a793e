// Genome -> servo table: positions against the closed-form integral of the sine pattern,
// the sampling of long periods, and each limits policy against the firmware's own check.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "evolve/pattern.hpp"
#include "rig/trial_table.hpp"

namespace orni::rig {
namespace {

using evolve::Genome;
using evolve::Pattern;
using evolve::PatternKind;

constexpr double kPi = 3.14159265358979323846;
const std::array<proto::ChannelLimits, 3> kLimits = {{{1130, 1870, 1500, 4800},
                                                   {1100, 1900, 1500, 4800},
                                                   {1200, 1800, 1500, 4800}}};

// unit(g) = (g + 1) / 2: amplitude = amax * unit(g0), phase = pi * g1, f = fmin + unit(g6) (fmax - fmin)
Pattern sine(double a0, double ph0, double a1, double ph1, double a2, double ph2, double fgene,
             evolve::PatternRanges r = {}) {
  r.amplitude_max = 20;
  r.freq_min_hz = 0.25;
  r.freq_max_hz = 5;
  return Pattern::decode(PatternKind::sine, Genome{{a0, ph0, a1, ph1, a2, ph2, fgene}}, r);
}

TEST(TrialTable, PositionsAreTheIntegratedSineAroundRest) {
  // Channel 0: A = 20 * unit(-0.9) = 1 rad/s, phase pi/2; f = 0.25 + 0.5 * 4.75 = 2.625 Hz.
  const Pattern p = sine(-0.9, 0.5, -1, 0, -1, 0, 0.0);
  const double A = p.amplitude()[0], w = 2 * kPi * p.frequency_hz(), phi = p.phase_rad()[0];
  EXPECT_NEAR(A, 1.0, 1e-12);
  EXPECT_NEAR(phi, kPi / 2, 1e-12);
  const ChannelMap m = default_channel_map(true);  // 573 us per rad
  const TableBuild b = build_table(p, m, kLimits, 1000, TablePolicy::refuse);
  ASSERT_FALSE(b.refused) << b.reason;
  EXPECT_EQ(b.sample_tick_us, 1000);
  ASSERT_EQ(b.table.size(), 381u);  // 1 / 2.625 Hz = 380.95 ms
  EXPECT_NEAR(b.period_s, 0.381, 1e-12);
  for (std::size_t i = 0; i < b.table.size(); i += 37) {
    const double t = p.period_s() * static_cast<double>(i) / 381.0;
    const double x = A / w * (std::cos(phi) - std::cos(w * t + phi));  // rad
    EXPECT_NEAR(b.table[i][0], 1500 + x * 180 / kPi * 10, 0.5) << i;
    EXPECT_EQ(b.table[i][1], 1500);  // zero amplitude: rest
  }
  EXPECT_EQ(b.table[0][0], 1500);  // a table starts at rest
}

TEST(TrialTable, LongPeriodsUseSeveralTicksPerSample) {
  // f = 0.25 Hz: 4 s, more than 512 ticks: 8 ticks per sample, 500 samples.
  const Pattern p = sine(-0.95, 0, -1, 0, -1, 0, -1.0);
  const TableBuild b = build_table(p, default_channel_map(true), kLimits, 1000,
                                   TablePolicy::refuse);
  ASSERT_FALSE(b.refused) << b.reason;
  EXPECT_EQ(b.sample_tick_us, 8000);
  EXPECT_EQ(b.table.size(), 500u);
}

TEST(TrialTable, SignAndServoMapping) {
  const Pattern p = sine(-0.9, 0.5, -1, 0, -1, 0, 0.0);
  ChannelMap m = default_channel_map(true);
  m.servo = {2, 1, 0};
  m.sign = {-1, 1, 1};
  const TableBuild plain = build_table(p, default_channel_map(true), kLimits, 1000,
                                       TablePolicy::refuse);
  const TableBuild b = build_table(p, m, kLimits, 1000, TablePolicy::refuse);
  ASSERT_FALSE(b.refused) << b.reason;
  for (std::size_t i = 0; i < b.table.size(); ++i) {
    EXPECT_NEAR(b.table[i][2] - 1500, -(plain.table[i][0] - 1500), 1) << i;
    EXPECT_EQ(b.table[i][0], 1500);
  }
}

TEST(TrialTable, RefuseSaysWhereAndWhy) {
  // A = 20 rad/s at 0.25 Hz: 25 rad of travel.
  const Pattern p = sine(1, 0, -1, 0, -1, 0, -1.0);
  const TableBuild b = build_table(p, default_channel_map(true), kLimits, 1000,
                                   TablePolicy::refuse);
  EXPECT_TRUE(b.refused);
  EXPECT_TRUE(b.table.empty());
  EXPECT_NE(b.reason.find("channel 0 sample "), std::string::npos) << b.reason;
  EXPECT_NE(b.reason.find("is outside 1130..1870 us"), std::string::npos) << b.reason;
}

TEST(TrialTable, ClampAndScaleGiveTablesTheFirmwareAccepts) {
  const Pattern p = sine(0.2, 0.3, 0.1, -0.4, -0.5, 0.9, 0.2);  // far too big for a servo
  const ChannelMap m = default_channel_map(true);
  ASSERT_TRUE(build_table(p, m, kLimits, 1000, TablePolicy::refuse).refused);

  const TableBuild c = build_table(p, m, kLimits, 1000, TablePolicy::clamp);
  ASSERT_FALSE(c.refused) << c.reason;
  EXPECT_EQ(check_table_against(c.table, kLimits, c.sample_tick_us), "");
  EXPECT_GT(c.clamped_samples, 0);
  EXPECT_NE(c.reason.find("clamped "), std::string::npos);

  const TableBuild s = build_table(p, m, kLimits, 1000, TablePolicy::scale);
  ASSERT_FALSE(s.refused) << s.reason;
  EXPECT_EQ(check_table_against(s.table, kLimits, s.sample_tick_us), "");
  EXPECT_GT(s.scale, 0.0);
  EXPECT_LT(s.scale, 1.0);
  // Scaled to fit, not shrunk for nothing: some limit is nearly reached (position or slew).
  double tightest = 1e9;
  for (std::size_t i = 0; i < s.table.size(); ++i) {
    for (std::size_t ch = 0; ch < 3; ++ch) {
      tightest = std::min<double>(tightest, std::min(kLimits[ch].max_pulse_us - s.table[i][ch],
                                                     s.table[i][ch] - kLimits[ch].min_pulse_us));
      const int step = std::abs(s.table[i][ch] - s.table[(i + s.table.size() - 1) % s.table.size()][ch]);
      tightest = std::min<double>(tightest, 4.8 * 1 - step + 0.0);  // 4800 us/s at 1 ms: 4.8 us
    }
  }
  EXPECT_LT(tightest, 3.0);
}

TEST(TrialTable, ASeedingSaysHowManySeedsFitAndWhatThePolicyDidToTheRest) {
  evolve::PatternRanges r;
  r.amplitude_max = 20;
  r.freq_min_hz = 0.25;
  r.freq_max_hz = 5;
  const Genome small{{-0.9, 0.5, -1, 0, -1, 0, 0.0}};      // fits whole (the first test's)
  const Genome big{{0.2, 0.3, 0.1, -0.4, -0.5, 0.9, 0.2}};  // far too big for a servo
  const std::vector<Genome> seeds = {small, big, small};
  const ChannelMap m = default_channel_map(true);
  const SeedFit refuse =
      fit_seeds(seeds, PatternKind::sine, r, m, kLimits, 1000, TablePolicy::refuse);
  EXPECT_EQ(refuse.whole, 2);
  EXPECT_EQ(refuse.refused, 1);
  const std::string why =
      build_table(Pattern::decode(PatternKind::sine, big, r), m, kLimits, 1000,
                  TablePolicy::refuse).reason;
  EXPECT_EQ(refuse.describe(TablePolicy::refuse),
            "3 seeds: 2 play whole, 1 refused by the refuse policy (the first: " + why + ")");
  const SeedFit scale =
      fit_seeds(seeds, PatternKind::sine, r, m, kLimits, 1000, TablePolicy::scale);
  EXPECT_EQ(scale.whole, 2);
  EXPECT_EQ(scale.scaled, 1);
  const double s = build_table(Pattern::decode(PatternKind::sine, big, r), m, kLimits, 1000,
                               TablePolicy::scale).scale;
  EXPECT_EQ(scale.min_scale, s);
  char want[160];
  std::snprintf(want, sizeof want, "3 seeds: 2 play whole, 1 scaled by the scale policy (down to x%.3g)", s);
  EXPECT_EQ(scale.describe(TablePolicy::scale), want);
}

TEST(TrialTable, ASlewBreakIsNamedWithItsNumbers) {
  Table t(10, {1500, 1500, 1500});
  t[4][1] = 1510;  // 10 us in 1 ms against 4.8 allowed
  EXPECT_EQ(check_table_against(t, kLimits, 1000),
            "channel 1 sample 4 moves 10 us in 1000 us, over the slew limit (4.8 us at 4800 us/s)");
  Table w(10, {1500, 1500, 1500});
  for (std::size_t i = 0; i < 10; ++i) w[i][2] = static_cast<std::uint16_t>(1500 + 4 * i);
  EXPECT_EQ(check_table_against(w, kLimits, 1000),
            "channel 2 wrap (last to first sample) moves 36 us in 1000 us, over the slew limit "
            "(4.8 us at 4800 us/s)");
}

TEST(TrialTable, PolicyNames) {
  EXPECT_EQ(table_policy_from_string("clamp"), TablePolicy::clamp);
  EXPECT_EQ(to_string(TablePolicy::scale), "scale");
  EXPECT_THROW(table_policy_from_string("squash"), std::invalid_argument);
}

}  // namespace
}  // namespace orni::rig

namespace orni::rig {
namespace {

// The planner's check (evolve) and the firmware's (proto::check_table) give the same verdict, the
// same rule at the same channel and sample, on tables built to sit on the boundaries: positions
// at min - 1, min, max, max + 1 and steps one µs either side of the slew limit, at tick lengths
// where the limit is not a whole number of µs. 20000 tables from a fixed seed.
TEST(TrialTable, PlannerAndFirmwareChecksAgreeOnBoundaryTables) {
  std::mt19937 rng(20261218);
  auto pick = [&](int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); };
  int refused_outside = 0, refused_slew = 0, passed = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    std::array<proto::ChannelLimits, 3> lim;
    for (auto& l : lim) {
      l.min_pulse_us = pick(900, 1400);
      l.max_pulse_us = pick(1600, 2100);
      l.rest_pulse_us = pick(l.min_pulse_us + 1, l.max_pulse_us - 1);
      l.max_speed_us_per_s = pick(100, 9000);
    }
    const auto tick = static_cast<std::uint32_t>(pick(1, 4) * 1000 + pick(0, 1) * 333);
    // A third of the tables keep every step at or one under the largest whole step (they pass
    // unless a limit is reached), a third break one rule once, a third break rules at random.
    Table t(static_cast<std::size_t>(pick(2, 12)));
    const int mode = pick(0, 2);
    const auto broken_sample = static_cast<std::size_t>(pick(0, static_cast<int>(t.size()) - 1));
    const auto broken_channel = static_cast<std::size_t>(pick(0, 2));
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const auto& l = lim[ch];
      const auto step = static_cast<int>(l.max_speed_us_per_s * std::int64_t{tick} / 1000000);
      int v = l.rest_pulse_us;
      for (std::size_t i = 0; i < t.size(); ++i) {
        const bool breaks = mode == 2 || (mode == 1 && i == broken_sample && ch == broken_channel);
        switch (breaks ? pick(0, 2) : 3) {
          case 0: v = l.min_pulse_us - pick(0, 1); break;
          case 1: v = l.max_pulse_us + pick(0, 1); break;
          case 2: v += pick(-1, 1) * (step + 1); break;
          default: v += pick(-1, 1) * (step - pick(0, 1)); break;
        }
        // Back to rest at the end of a smooth table, so the wrap is a small step too.
        if (!breaks && i + 1 == t.size()) v = l.rest_pulse_us + pick(-1, 1) * std::min(step, 1);
        t[i][ch] = static_cast<std::uint16_t>(std::clamp(v, 0, 65535));
      }
    }
    const std::string firmware = check_table_against(t, lim, tick);
    const evolve::ServoLimitSet planner_limits = servo_limits(lim);
    const evolve::TableCheck planner = evolve::check_servo_table(t, planner_limits, tick);
    ASSERT_EQ(evolve::describe(planner, t, planner_limits, tick), firmware) << "table " << trial;
    if (planner.rule == evolve::TableCheck::Rule::ok) ++passed;
    if (planner.rule == evolve::TableCheck::Rule::outside_limits) ++refused_outside;
    if (planner.rule == evolve::TableCheck::Rule::slew) ++refused_slew;
  }
  // The campaign reached every verdict, often.
  EXPECT_GT(passed, 1000);
  EXPECT_GT(refused_outside, 1000);
  EXPECT_GT(refused_slew, 1000);
}

}  // namespace
}  // namespace orni::rig
