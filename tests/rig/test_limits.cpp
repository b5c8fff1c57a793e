// The limits file: a round trip keeps every value; every kind of damage is a one-line error
// naming the file and what is wrong; a file for another rig is refused.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "rig/limits.hpp"

namespace orni::rig {
namespace {

namespace fs = std::filesystem;

Limits sample() {
  Limits l;
  l.rig_id = 7;
  l.tick_us = 1000;
  l.calibrated_utc = "2026-12-13T23:30:00Z";
  const std::int32_t lo[3] = {1130, 1100, 1210};
  const std::int32_t hi[3] = {1870, 1890, 1790};
  for (std::size_t ch = 0; ch < 3; ++ch) {
    ChannelCalibration& c = l.channel[ch];
    c.limits = {lo[ch], hi[ch], 1500, 4800};
    c.margin_us = 30;
    c.speed_fraction = 0.8;
    c.min_found_by = "force";
    c.max_found_by = ch == 2 ? "feedback" : "force";
    c.end_min_us = lo[ch] - 30;
    c.end_max_us = hi[ch] + 30;
    c.measured_speed_us_per_s = 6000.5;
  }
  LoadCellCalibration lc;
  lc.gain_uN_per_count = {1000, 998, -1002};
  lc.offset_counts = {1200, -800, 3500};
  lc.mass_g = 200;
  l.loadcell = lc;
  return l;
}

class LimitsFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("orni_limits_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& n) const { return (dir_ / n).string(); }
  std::string error_of(const std::string& text) const {
    std::ofstream(path("l.toml")) << text;
    try {
      load_limits(path("l.toml"));
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "no error";
  }
  static std::string replace(std::string s, const std::string& a, const std::string& b) {
    const auto i = s.find(a);
    EXPECT_NE(i, std::string::npos) << a;
    return s.replace(i, a.size(), b);
  }
  fs::path dir_;
};

TEST_F(LimitsFile, RoundTripKeepsEveryValue) {
  const Limits l = sample();
  save_limits(path("l.toml"), l);
  const Limits r = load_limits(path("l.toml"));
  EXPECT_EQ(r.rig_id, 7u);
  EXPECT_EQ(r.calibrated_utc, l.calibrated_utc);
  for (std::size_t ch = 0; ch < 3; ++ch) {
    EXPECT_EQ(r.channel[ch].limits, l.channel[ch].limits);
    EXPECT_EQ(r.channel[ch].max_found_by, l.channel[ch].max_found_by);
    EXPECT_EQ(r.channel[ch].end_max_us, l.channel[ch].end_max_us);
    EXPECT_DOUBLE_EQ(r.channel[ch].measured_speed_us_per_s, 6000.5);
  }
  ASSERT_TRUE(r.loadcell);
  EXPECT_EQ(r.loadcell->gain_uN_per_count[2], -1002);
  EXPECT_EQ(r.crc32(), l.crc32());
  const fw::Config c = r.apply_to(fw::Config{});
  EXPECT_EQ(c.channel[1].max_pulse_us, 1890);
  EXPECT_EQ(c.offset_counts[1], -800);
}

TEST_F(LimitsFile, TheCrcIsTheFirmwares) {
  // limits_crc32 over min, max, rest, speed of channels 0..2 as little-endian int32.
  Limits l = sample();
  fw::Config c;
  for (std::size_t ch = 0; ch < 3; ++ch) c.channel[ch] = l.channel[ch].limits;
  EXPECT_EQ(l.crc32(), fw::limits_crc32(c));
  l.channel[1].limits.max_speed_us_per_s += 1;
  EXPECT_NE(l.crc32(), fw::limits_crc32(c));
}

TEST_F(LimitsFile, DamageIsNamed) {
  const std::string good = format_limits(sample());
  const std::string p = path("l.toml");
  EXPECT_EQ(error_of(replace(good, "max_pulse_us = 1890", "max_pulse_us = 1891")),
            p + ": limits_crc32 0x" + [&] {
              char b[16];
              std::snprintf(b, sizeof b, "%08X", sample().crc32());
              return std::string(b);
            }() + " does not match the limits (0x" + [&] {
              Limits l = sample();
              l.channel[1].limits.max_pulse_us = 1891;
              char b[16];
              std::snprintf(b, sizeof b, "%08X", l.crc32());
              return std::string(b);
            }() + "): damaged or edited; calibrate again");
  EXPECT_EQ(error_of(replace(good, "id = 7\n", "")), p + ": [rig] missing key 'id'");
  EXPECT_EQ(error_of(replace(good, "rest_pulse_us = 1500", "rest_pulse_us = \"x\"")),
            p + ": channel 0: 'rest_pulse_us' is not an integer");
  EXPECT_EQ(error_of(replace(good, "min_found_by = \"force\"", "min_found_by = \"luck\"")),
            p + ": channel 0: min_found_by 'luck' is not force, feedback or ceiling");
  EXPECT_NE(error_of("[rig\nid = 1").find(p + ": line 1: "), std::string::npos);
  EXPECT_EQ(error_of(replace(good, "offset_counts = [1200, -800, 3500]", "offset_counts = [1, 2]")),
            p + ": [loadcell] 'offset_counts' must be 3 integers");
  // Limits the firmware would refuse (rest outside [min, max]), with a CRC that matches them.
  Limits bad = sample();
  bad.channel[2].limits.rest_pulse_us = 1800;
  EXPECT_NE(error_of(format_limits(bad)).find("the firmware would refuse these limits: inconsistent"),
            std::string::npos);
  std::string two = good.substr(0, good.rfind("[[channel]]"));
  EXPECT_EQ(error_of(two), p + ": needs exactly 3 [[channel]] tables");
}

TEST_F(LimitsFile, AFileForAnotherRigIsRefused) {
  const Limits l = sample();
  EXPECT_NO_THROW(check_limits_match(l, "l.toml", 7, 1000));
  try {
    check_limits_match(l, "l.toml", 8, 1000);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "l.toml: is for rig 7, but this is rig 8");
  }
  EXPECT_THROW(check_limits_match(l, "l.toml", 7, 500), std::invalid_argument);
}

TEST_F(LimitsFile, ASaveReplacesTheOldFileWhole) {
  Limits l = sample();
  save_limits(path("l.toml"), l);
  l.rig_id = 9;
  save_limits(path("l.toml"), l);
  EXPECT_EQ(load_limits(path("l.toml")).rig_id, 9u);
  EXPECT_FALSE(fs::exists(path("l.toml.tmp")));
}

}  // namespace
}  // namespace orni::rig
