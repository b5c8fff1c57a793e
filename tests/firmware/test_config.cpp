// Configuration: pending versus active, whole-set validation at commit, read-only keys,
// refusals by state.
#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

using K = proto::ConfigKey;

std::uint8_t res(Reject r) { return static_cast<std::uint8_t>(r); }

TEST(FirmwareConfig, TheItemsCoverEveryValueOnce) {
  // Item i gets i + 1: each field of the Config must hold the number of its item, in the
  // documented order (per channel min, max, rest, speed; per axis gain, offset, force limit;
  // watchdog; sample rate last).
  Config c;
  for (std::size_t i = 0; i < kConfigItemCount; ++i) {
    config_value(c, kConfigItems.item[i]) = static_cast<std::int32_t>(i + 1);
  }
  EXPECT_EQ(kConfigItemCount, 23u);
  EXPECT_EQ(c.channel[0].min_pulse_us, 1);
  EXPECT_EQ(c.channel[1].rest_pulse_us, 7);
  EXPECT_EQ(c.channel[2].max_speed_us_per_s, 12);
  EXPECT_EQ(c.gain_uN_per_count[0], 13);
  EXPECT_EQ(c.offset_counts[1], 17);
  EXPECT_EQ(c.force_limit_mN[2], 21);
  EXPECT_EQ(c.watchdog_timeout_ms, 22);
  EXPECT_EQ(c.sample_rate_hz, 23);
  const Config& k = c;
  for (std::size_t i = 0; i < kConfigItemCount; ++i) {
    EXPECT_EQ(config_value(k, kConfigItems.item[i]), static_cast<std::int32_t>(i + 1));
  }
}

TEST(FirmwareConfig, StartsWithoutLimits) {
  Rig rig;
  EXPECT_FALSE(rig.core().limits_valid());
  EXPECT_EQ(rig.core().state(), State::idle);
  const auto v = rig.get(K::limits_crc32);
  EXPECT_EQ(v.result, res(Reject::no_limits));
  EXPECT_EQ(rig.get(K::channel_rest_pulse_us, 1).value, 0);
}

TEST(FirmwareConfig, SetGoesToPendingCommitMakesItActive) {
  Rig rig;
  const auto v = rig.set(K::channel_min_pulse_us, 0, 1000);
  EXPECT_EQ(v.result, res(Reject::ok));
  EXPECT_EQ(v.key, static_cast<std::uint8_t>(K::channel_min_pulse_us));
  EXPECT_EQ(v.value, 1000);
  EXPECT_EQ(rig.core().pending_config().channel[0].min_pulse_us, 1000);
  EXPECT_EQ(rig.get(K::channel_min_pulse_us, 0).value, 0);  // get reads the active set

  const std::size_t m = rig.mark();
  EXPECT_EQ(rig.configure(), Reject::ok);
  EXPECT_TRUE(rig.core().limits_valid());
  EXPECT_EQ(rig.events(proto::EventCode::config_committed, m).size(), 1u);
  EXPECT_EQ(rig.get(K::channel_min_pulse_us, 0).value, 1000);
  EXPECT_EQ(rig.get(K::channel_max_speed_us_per_s, 2).value, 200000);
  EXPECT_EQ(rig.get(K::loadcell_gain_uN_per_count, 2).value, -500);
  EXPECT_EQ(rig.get(K::loadcell_offset_counts, 1).value, -200);
  EXPECT_EQ(rig.get(K::force_limit_mN, 2).value, 10000);
  EXPECT_EQ(rig.get(K::watchdog_timeout_ms).value, 200);
  EXPECT_EQ(rig.get(K::sample_rate_hz).value, 1000);
}

TEST(FirmwareConfig, ReadOnlyKeysAndLimitsCrc) {
  Rig rig({0xDEADBEEFu, 500});
  for (K key : {K::tick_us, K::limits_crc32, K::rig_id}) {
    EXPECT_EQ(rig.set(key, 0, 1, true).result, res(Reject::read_only));
  }
  EXPECT_EQ(rig.get(K::tick_us).value, 500);
  EXPECT_EQ(rig.set(K::tick_us, 0, 1).value, 500);
  EXPECT_EQ(static_cast<std::uint32_t>(rig.get(K::rig_id).value), 0xDEADBEEFu);

  ASSERT_EQ(rig.configure(), Reject::ok);
  // Hand-built layout: per channel min, max, rest, max_speed as little-endian int32.
  std::vector<std::uint8_t> bytes;
  for (const ChannelLimits& c : standard_config().channel) {
    for (std::int32_t v : {c.min_pulse_us, c.max_pulse_us, c.rest_pulse_us, c.max_speed_us_per_s}) {
      const auto u = static_cast<std::uint32_t>(v);
      for (int i = 0; i < 4; ++i) bytes.push_back(static_cast<std::uint8_t>(u >> (8 * i)));
    }
  }
  ASSERT_EQ(bytes.size(), 48u);
  const auto v = rig.get(K::limits_crc32);
  EXPECT_EQ(v.result, res(Reject::ok));
  EXPECT_EQ(static_cast<std::uint32_t>(v.value), Rig::bitwise_crc32(bytes));
  EXPECT_EQ(limits_crc32(rig.core().active_config()), Rig::bitwise_crc32(bytes));
}

TEST(FirmwareConfig, UnknownKeysAndBadIndices) {
  Rig rig;
  EXPECT_EQ(rig.set(static_cast<K>(7), 0, 1).result, res(Reject::unknown_key));
  EXPECT_EQ(rig.get(static_cast<K>(99)).result, res(Reject::unknown_key));
  EXPECT_EQ(rig.set(K::channel_rest_pulse_us, 3, 1500).result, res(Reject::bad_index));
  EXPECT_EQ(rig.set(K::force_limit_mN, 3, 100).result, res(Reject::bad_index));
  EXPECT_EQ(rig.set(K::watchdog_timeout_ms, 1, 100).result, res(Reject::bad_index));
  EXPECT_EQ(rig.get(K::loadcell_gain_uN_per_count, 200).result, res(Reject::bad_index));
  EXPECT_EQ(rig.get(K::tick_us, 1).result, res(Reject::bad_index));
}

struct Mutation {
  const char* what;
  std::function<void(Config&)> apply;
};

TEST(FirmwareConfig, CommitRefusesEveryInconsistency) {
  const std::vector<Mutation> bad = {
      {"min == rest", [](Config& c) { c.channel[0].min_pulse_us = 1500; }},
      {"rest == max", [](Config& c) { c.channel[1].rest_pulse_us = 1900; }},
      {"rest below min", [](Config& c) { c.channel[2].rest_pulse_us = 800; }},
      {"speed 0", [](Config& c) { c.channel[1].max_speed_us_per_s = 0; }},
      {"speed negative", [](Config& c) { c.channel[2].max_speed_us_per_s = -5; }},
      {"gain 0", [](Config& c) { c.gain_uN_per_count[1] = 0; }},
      {"force limit 0", [](Config& c) { c.force_limit_mN[2] = 0; }},
      {"force limit negative", [](Config& c) { c.force_limit_mN[0] = -1; }},
      {"watchdog 19 ms", [](Config& c) { c.watchdog_timeout_ms = 19; }},
      {"rate 0", [](Config& c) { c.sample_rate_hz = 0; }},
      {"rate 2001", [](Config& c) { c.sample_rate_hz = 2001; }},
      {"rate 2000 > tick rate", [](Config& c) { c.sample_rate_hz = 2000; }},
      {"rate 300: 3333.3 us period", [](Config& c) { c.sample_rate_hz = 300; }},
      {"rate 400: 2.5 ticks", [](Config& c) { c.sample_rate_hz = 400; }},
  };
  for (const Mutation& m : bad) {
    SCOPED_TRACE(m.what);
    Config c = standard_config();
    m.apply(c);
    EXPECT_EQ(validate_config(c, 1000, kTestCeilings), Reject::inconsistent);
    Rig rig;
    ASSERT_EQ(rig.configure(), Reject::ok);
    // Apply the bad set on top of the good active one: refused, active unchanged.
    EXPECT_EQ(rig.configure(c), Reject::inconsistent);
    EXPECT_EQ(rig.core().active_config().channel[0].min_pulse_us, 1000);
    EXPECT_EQ(rig.core().active_config().watchdog_timeout_ms, 200);
    EXPECT_EQ(rig.core().active_config().sample_rate_hz, 1000);
    EXPECT_EQ(rig.core().active_config().gain_uN_per_count[1], 2000);
  }
  // And a fresh rig never gets limits from a bad set.
  Config c = standard_config();
  c.channel[1].max_speed_us_per_s = 0;
  Rig rig;
  EXPECT_EQ(rig.configure(c), Reject::inconsistent);
  EXPECT_FALSE(rig.core().limits_valid());
}

TEST(FirmwareConfig, BoundariesAreAccepted) {
  Config c = standard_config();
  c.channel[0] = {500, 2500, 501, 1};
  c.watchdog_timeout_ms = 20;
  c.sample_rate_hz = 1;
  const Ceilings& k = kTestCeilings;
  EXPECT_EQ(validate_config(c, 1000, k), Reject::ok);
  c.watchdog_timeout_ms = 5000;
  c.sample_rate_hz = 2000;
  EXPECT_EQ(validate_config(c, 1000, k), Reject::inconsistent);  // 500 us period < 1 ms tick
  EXPECT_EQ(validate_config(c, 500, k), Reject::ok);
  c.sample_rate_hz = 250;
  EXPECT_EQ(validate_config(c, 1000, k), Reject::ok);  // every 4th tick
  EXPECT_EQ(validate_config(c, 3000, k), Reject::inconsistent);
  EXPECT_EQ(validate_config(Config{}, 1000, k), Reject::inconsistent);
}

TEST(FirmwareConfig, RefusedWhileRunningGetStillAnswers) {
  Rig rig;
  armed(rig);
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1550, 1400, 1500}}).result, res(Reject::ok));
  rig.send(run_msg(1000));
  ASSERT_EQ(rig.core().state(), State::running);
  const auto refused = rig.set(K::watchdog_timeout_ms, 0, 300);
  EXPECT_EQ(refused.result, res(Reject::wrong_state));
  EXPECT_EQ(refused.value, 200);  // the value as the rig has it, not the one asked for
  EXPECT_EQ(rig.set(K::watchdog_timeout_ms, 0, 300, true).result, res(Reject::wrong_state));
  EXPECT_EQ(rig.core().pending_config().watchdog_timeout_ms, 200);
  const auto v = rig.get(K::watchdog_timeout_ms);
  EXPECT_EQ(v.result, res(Reject::ok));
  EXPECT_EQ(v.value, 200);
}

TEST(FirmwareConfig, ChannelLimitsNeverChangeUnderADrivenServo) {
  Rig rig;
  armed(rig);
  // Tightening may be committed while armed: a shorter watchdog, a lower force limit.
  EXPECT_EQ(rig.set(K::watchdog_timeout_ms, 0, 150, true).result, res(Reject::ok));
  EXPECT_EQ(rig.core().active_config().watchdog_timeout_ms, 150);
  EXPECT_EQ(rig.set(K::force_limit_mN, 2, 9000, true).result, res(Reject::ok));
  // Channel limits may not, even in calibration mode (which is entered at rest only).
  rig.control(4);
  EXPECT_FALSE(rig.core().calibrating());
  EXPECT_EQ(rig.set(K::channel_max_pulse_us, 0, 1900, true).result, res(Reject::wrong_state));
  EXPECT_EQ(rig.core().active_config().channel[0].max_pulse_us, 2000);
  rig.set(K::channel_max_pulse_us, 0, 2000);
  rig.control(2);
  rig.tick();
  rig.control(4);
  ASSERT_TRUE(rig.core().calibrating());
  EXPECT_EQ(rig.set(K::channel_max_pulse_us, 0, 1900, true).result, res(Reject::ok));
  EXPECT_EQ(rig.core().active_config().channel[0].max_pulse_us, 1900);
}

// The campaign raised force_limit_mN to 2^31 - 1 while armed, and a stop contact that had
// tripped at 1 N then pressed at 4.56 N: armed, nothing may be loosened.
TEST(FirmwareConfig, NothingIsLoosenedWhileArmedEvenInCalibrationMode) {
  Rig rig;
  rig.ready();
  rig.control(4);
  ASSERT_TRUE(rig.core().calibrating());
  rig.arm();
  rig.tick();
  ASSERT_EQ(rig.core().state(), State::armed);
  EXPECT_EQ(rig.set(K::force_limit_mN, 0, 5001, true).result, res(Reject::wrong_state));
  rig.set(K::force_limit_mN, 0, 5000);
  EXPECT_EQ(rig.set(K::watchdog_timeout_ms, 0, 201, true).result, res(Reject::wrong_state));
  rig.set(K::watchdog_timeout_ms, 0, 200);
  EXPECT_EQ(rig.set(K::loadcell_gain_uN_per_count, 1, 1, true).result, res(Reject::wrong_state));
  rig.set(K::loadcell_gain_uN_per_count, 1, 2000);
  EXPECT_EQ(rig.set(K::loadcell_offset_counts, 0, 0, true).result, res(Reject::wrong_state));
  rig.set(K::loadcell_offset_counts, 0, 100);
  EXPECT_EQ(rig.set(K::sample_rate_hz, 0, 100, true).result, res(Reject::wrong_state));
  EXPECT_EQ(rig.core().active_config().force_limit_mN[0], 5000);
  EXPECT_EQ(rig.core().active_config().sample_rate_hz, 1000);
}

// The campaign widened everything while idle (limits 500..2500 us, slew and force limits
// 2^31 - 1) with plain config_set commits: outside calibration mode a commit may only tighten.
TEST(FirmwareConfig, OutsideCalibrationModeACommitMayOnlyTighten) {
  Rig rig;
  rig.ready();
  ASSERT_FALSE(rig.core().calibrating());
  const std::uint32_t before = rig.core().calibrations();
  struct Change {
    K key;
    std::uint8_t index;
    std::int32_t value, was;
  };
  const Change widen[] = {
      {K::channel_min_pulse_us, 0, 900, 1000},   {K::channel_max_pulse_us, 1, 2000, 1900},
      {K::channel_max_speed_us_per_s, 2, 200001, 200000},
      {K::channel_rest_pulse_us, 0, 1490, 1500},  // any change of the limits
      {K::force_limit_mN, 1, 5001, 5000},        {K::watchdog_timeout_ms, 0, 201, 200},
      {K::loadcell_gain_uN_per_count, 0, 999, 1000}, {K::loadcell_offset_counts, 2, 1, 0},
      {K::sample_rate_hz, 0, 500, 1000},
  };
  for (const Change& c : widen) {
    SCOPED_TRACE(static_cast<int>(c.key));
    EXPECT_EQ(rig.set(c.key, c.index, c.value, true).result, res(Reject::not_calibrating));
    rig.set(c.key, c.index, c.was);  // put the pending copy back
  }
  EXPECT_EQ(rig.core().active_config().channel[0].min_pulse_us, 1000);
  EXPECT_EQ(rig.core().active_config().force_limit_mN[1], 5000);
  // Tightening needs no mode: a lower force limit, a shorter watchdog.
  EXPECT_EQ(rig.set(K::force_limit_mN, 1, 4000, true).result, res(Reject::ok));
  EXPECT_EQ(rig.set(K::watchdog_timeout_ms, 0, 100, true).result, res(Reject::ok));
  EXPECT_EQ(rig.core().calibrations(), before);
  // In calibration mode the same widening is taken, and counted.
  rig.control(4);
  EXPECT_EQ(rig.set(K::force_limit_mN, 1, 5000, true).result, res(Reject::ok));
  EXPECT_EQ(rig.core().calibrations(), before + 1);
  EXPECT_EQ(rig.get(K::calibrations).value, static_cast<std::int32_t>(before + 1));
  rig.control(5);
  EXPECT_FALSE(rig.core().calibrating());
  EXPECT_EQ(rig.set(K::force_limit_mN, 1, 6000, true).result, res(Reject::not_calibrating));
}

// No frame lifts a board's ceilings: a value past one is refused at the set and never reaches
// the pending configuration, in calibration mode too.
TEST(FirmwareConfig, ValuesPastTheBoardsCeilingsAreRefusedAtTheSet) {
  Rig rig({42, 1000}, 0, std::nullopt, std::nullopt, kDefaultCeilings);
  Config c = standard_config();
  for (auto& ch : c.channel) ch.max_speed_us_per_s = 2000;
  ASSERT_EQ(rig.configure(c), Reject::ok);
  rig.control(4);
  struct Past {
    K key;
    std::uint8_t index;
    std::int32_t value;
  };
  const Past past[] = {
      {K::channel_min_pulse_us, 0, 499},         {K::channel_max_pulse_us, 2, 2501},
      {K::channel_rest_pulse_us, 1, 2600},       {K::channel_max_speed_us_per_s, 1, 20001},
      {K::channel_max_speed_us_per_s, 0, 2147483647},
      {K::force_limit_mN, 2, 100001},            {K::force_limit_mN, 0, 2147483647},
      {K::watchdog_timeout_ms, 0, 5001},
  };
  for (const Past& p : past) {
    SCOPED_TRACE(static_cast<int>(p.key));
    const auto v = rig.set(p.key, p.index, p.value, true);
    EXPECT_EQ(v.result, res(Reject::out_of_range));
    EXPECT_NE(v.value, p.value);  // the pending copy kept its value
  }
  // At the ceiling itself: taken.
  EXPECT_EQ(rig.set(K::force_limit_mN, 2, 100000, true).result, res(Reject::ok));
  EXPECT_EQ(rig.set(K::channel_max_speed_us_per_s, 1, 20000, true).result, res(Reject::ok));
  EXPECT_EQ(rig.core().active_config().force_limit_mN[2], 100000);
  // validate_config holds a whole configuration to them (a stored one, the host's check).
  c.force_limit_mN[0] = 100001;
  EXPECT_EQ(validate_config(c, 1000, kDefaultCeilings), Reject::inconsistent);
}

TEST(FirmwareConfig, CalibrationModeIsEnteredAtRestOnlyAndEndsWithTheHost) {
  Rig rig;
  rig.ready();
  std::size_t m = rig.mark();
  rig.control(4);
  EXPECT_TRUE(rig.core().calibrating());
  auto ev = rig.events(proto::EventCode::calibration, m);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].arg, 1);
  EXPECT_EQ(rig.last<msg::status>()->flags & 64, 64);
  rig.control(5);
  EXPECT_FALSE(rig.core().calibrating());
  EXPECT_EQ(rig.last<msg::status>()->flags & 64, 0);
  // Armed: refused.
  rig.arm();
  rig.tick();
  m = rig.mark();
  rig.control(4);
  EXPECT_EQ(rig.last_reject(m), Reject::wrong_state);
  EXPECT_FALSE(rig.core().calibrating());
  // After an e-stop (its cut leaves every servo limp) and a clear: at rest again, entered.
  rig.send(msg::estop{});
  rig.control(3);
  rig.tick();
  rig.control(4);
  EXPECT_TRUE(rig.core().calibrating());
  // The heartbeats stop: the host that calibrated is gone, and so is the mode.
  rig.tick(rig.core().active_config().watchdog_timeout_ms + 2);
  EXPECT_FALSE(rig.core().calibrating());
}

TEST(FirmwareConfig, NewLimitsRecheckTheTable) {
  Rig rig;
  rig.ready();
  ASSERT_EQ(rig.upload({{1500, 1400, 1500}, {1600, 1400, 1500}}).result, res(Reject::ok));
  rig.control(4);
  EXPECT_EQ(rig.set(K::channel_max_pulse_us, 0, 1650, true).result, res(Reject::ok));
  EXPECT_TRUE(rig.core().table_valid());
  EXPECT_EQ(rig.set(K::channel_max_pulse_us, 0, 1550, true).result, res(Reject::ok));
  EXPECT_FALSE(rig.core().table_valid());  // 1600 is now outside
}

TEST(FirmwareConfig, NewOffsetsDropTheTare) {
  Rig rig;
  rig.ready();
  msg::tare t;
  t.samples = 2;
  rig.send(t);
  rig.tick(2);
  ASSERT_TRUE(rig.core().tared());
  rig.control(4);
  EXPECT_EQ(rig.set(K::force_limit_mN, 0, 6000, true).result, res(Reject::ok));
  EXPECT_TRUE(rig.core().tared());
  EXPECT_EQ(rig.set(K::loadcell_offset_counts, 0, 50, true).result, res(Reject::ok));
  EXPECT_FALSE(rig.core().tared());
  EXPECT_EQ(rig.core().tare_counts(0), 0);
}

}  // namespace
}  // namespace orni::fw::test
