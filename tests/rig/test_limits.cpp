// The limits file: a round trip keeps every value; every kind of damage is a one-line error
// naming the file and what is wrong; a file for another rig is refused.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <toml++/toml.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>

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
    c.min_found_by = FoundBy::force;
    c.max_found_by = ch == 2 ? FoundBy::feedback : FoundBy::force;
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
  const proto::Config c = r.apply_to(proto::Config{});
  EXPECT_EQ(c.channel[1].max_pulse_us, 1890);
  EXPECT_EQ(c.offset_counts[1], -800);
}

TEST_F(LimitsFile, TheCrcIsTheFirmwares) {
  // limits_crc32 over min, max, rest, speed of channels 0..2 as little-endian int32.
  Limits l = sample();
  proto::Config c;
  for (std::size_t ch = 0; ch < 3; ++ch) c.channel[ch] = l.channel[ch].limits;
  EXPECT_EQ(l.crc32(), proto::limits_crc32(c));
  l.channel[1].limits.max_speed_us_per_s += 1;
  EXPECT_NE(l.crc32(), proto::limits_crc32(c));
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
  // The words are the enum's exactly: no case folding, on either end.
  EXPECT_EQ(error_of(replace(good, "max_found_by = \"feedback\"", "max_found_by = \"Feedback\"")),
            p + ": channel 2: max_found_by 'Feedback' is not force, feedback or ceiling");
  EXPECT_EQ(error_of(replace(good, "max_found_by = \"feedback\"", "max_found_by = 3")),
            p + ": channel 2: 'max_found_by' is not a string");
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

// Every string goes through toml++'s own serializer: whatever a string holds, the file reads
// back with exactly that string and nothing else (no injected key or table).
TEST_F(LimitsFile, HostileStringsRoundTripExactlyAndInjectNothing) {
  const std::string hostile[] = {
      "x\"\n[evil]\nid = 666",
      "\"\"\" ''' ' \\",
      "C:\\path\\ \\u0041 \\",
      "]] [[channel]] ]",
      "tab\there\r\nand \x01\x1f\x7f",
      "\xc3\xa9 \xe2\x82\xac \xf0\x9f\x90\xa6 \xe2\x80\xae",  // e-acute, euro, a bird, RLO
      "# not a comment",
      "",
  };
  const std::string plain = format_limits(sample());
  const auto plain_lines = std::count(plain.begin(), plain.end(), '\n');
  for (const std::string& h : hostile) {
    Limits l = sample();
    l.calibrated_utc = h;
    const std::string text = format_limits(l);
    std::ofstream(path("h.toml")) << text;
    // Exactly the same values, through our reader...
    const Limits r = load_limits(path("h.toml"));
    EXPECT_EQ(r.calibrated_utc, h);
    EXPECT_EQ(r.rig_id, 7u);
    EXPECT_EQ(r.crc32(), l.crc32());
    // ...and no extra keys or tables, through toml++'s.
    const toml::table doc = toml::parse(text);
    std::set<std::string> top, rig;
    for (const auto& [k, v] : doc) top.insert(std::string(k.str()));
    for (const auto& [k, v] : *doc["rig"].as_table()) rig.insert(std::string(k.str()));
    EXPECT_EQ(top, (std::set<std::string>{"rig", "channel", "loadcell"})) << text;
    EXPECT_EQ(rig, (std::set<std::string>{"id", "tick_us", "calibrated_utc", "limits_crc32"}))
        << text;
    EXPECT_EQ(doc["channel"].as_array()->size(), 3u);
    EXPECT_EQ(*doc["rig"]["calibrated_utc"].value<std::string>(), h);
    EXPECT_EQ(*doc["rig"]["id"].value<std::int64_t>(), 7);
    // One line per key: the string is escaped, never a multi-line string.
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), plain_lines) << text;
  }
  // Text that is not UTF-8 has no TOML form: refused, never written altered.
  Limits l = sample();
  l.calibrated_utc = "\xff\xfe";
  EXPECT_THROW(format_limits(l), std::invalid_argument);
  EXPECT_THROW(save_limits(path("bad.toml"), l), std::invalid_argument);
  EXPECT_FALSE(fs::exists(path("bad.toml")));
}

// Numbers of exactly their kind: no NaN or infinity where a measurement goes, no float where the
// firmware takes an integer, nothing the format does not have.
TEST_F(LimitsFile, NonFiniteFloatsIntegersAsFloatsAndUnknownKeysAreRefused) {
  const std::string good = format_limits(sample());
  const std::string p = path("l.toml");
  EXPECT_EQ(error_of(replace(good, "margin_us = 30.0", "margin_us = nan")),
            p + ": channel 0: 'margin_us' is not a finite number");
  EXPECT_EQ(error_of(replace(good, "margin_us = 30.0", "margin_us = inf")),
            p + ": channel 0: 'margin_us' is not a finite number");
  EXPECT_EQ(error_of(replace(good, "margin_us = 30.0", "margin_us = -inf")),
            p + ": channel 0: 'margin_us' is not a finite number");
  EXPECT_EQ(error_of(replace(good, "mass_g = 200.0", "mass_g = nan")),
            p + ": [loadcell] 'mass_g' is not a finite number");
  EXPECT_EQ(error_of(replace(good, "mass_g = 200.0", "mass_g = -5.0")),
            p + ": [loadcell] 'mass_g' = -5.0 is outside 0.001..1e6 g");
  EXPECT_EQ(error_of(replace(good, "min_pulse_us = 1130", "min_pulse_us = 1130.0")),
            p + ": channel 0: 'min_pulse_us' is not an integer");
  EXPECT_EQ(error_of(replace(good, "id = 7", "id = 7.0")), p + ": [rig] 'id' is not an integer");
  EXPECT_EQ(error_of(replace(good, "offset_counts = [1200, -800, 3500]",
                             "offset_counts = [1200.0, -800, 3500]")),
            p + ": [loadcell] 'offset_counts' must be 3 32-bit integers");
  EXPECT_EQ(error_of(replace(good, "speed_fraction = 0.8", "speed_fraction = 1.5")),
            p + ": channel 0: 'speed_fraction' = 1.5 is outside (0, 1]");
  EXPECT_EQ(error_of(good + "[evil]\nx = 1\n"), p + ": unknown key 'evil'");
  EXPECT_EQ(error_of(replace(good, "tick_us = 1000", "tick_us = 1000\nlimits_crc = 1")),
            p + ": [rig] unknown key 'limits_crc'");
  // An integer where a number goes is fine (30 is 30.0).
  EXPECT_EQ(error_of(replace(good, "margin_us = 30.0", "margin_us = 30")), "no error");
}

// The bring-up's [loadcell_noise]: read back exactly, and read as strictly as the rest.
TEST_F(LimitsFile, TheLoadCellNoiseRoundTripsAndIsCheckedLikeTheRest) {
  Limits l = sample();
  l.loadcell_noise = LoadCellNoise{1000, {1200.1, -799.9, 3009.5}, {3.02, 2.97, 3.05}};
  const std::string good = format_limits(l);
  EXPECT_NE(good.find("\n[loadcell_noise]\nsamples = 1000\nmean_counts = [1200.1, -799.9, "
                      "3009.5]\nsd_counts = [3.02, 2.97, 3.05]\n"),
            std::string::npos)
      << good;
  save_limits(path("n.toml"), l);
  const Limits r = load_limits(path("n.toml"));
  ASSERT_TRUE(r.loadcell_noise);
  EXPECT_EQ(r.loadcell_noise->samples, 1000u);
  EXPECT_EQ(r.loadcell_noise->mean_counts, l.loadcell_noise->mean_counts);
  EXPECT_EQ(r.loadcell_noise->sd_counts, l.loadcell_noise->sd_counts);
  EXPECT_EQ(format_limits(r), good);
  const std::string p = path("l.toml");
  EXPECT_EQ(error_of(replace(good, "sd_counts = [3.02, 2.97, 3.05]", "sd_counts = [3.02, nan, 3.05]")),
            p + ": [loadcell_noise] 'sd_counts' must be 3 numbers in 0.0..1e+07");
  EXPECT_EQ(error_of(replace(good, "sd_counts = [3.02, 2.97, 3.05]", "sd_counts = [3.02, -1.0, 3.05]")),
            p + ": [loadcell_noise] 'sd_counts' must be 3 numbers in 0.0..1e+07");
  EXPECT_EQ(error_of(replace(good, "mean_counts = [1200.1, -799.9, 3009.5]", "mean_counts = [1, 2]")),
            p + ": [loadcell_noise] 'mean_counts' must be 3 numbers in -1.7e+07..1.7e+07");
  EXPECT_EQ(error_of(replace(good, "samples = 1000", "samples = 0")),
            p + ": [loadcell_noise] 'samples' must be 1..1e9");
  EXPECT_EQ(error_of(replace(good, "samples = 1000", "samples = 1000\nnoise = 1")),
            p + ": [loadcell_noise] unknown key 'noise'");
}

// A FIFO (or anything but a regular file) is refused without being opened: reading it would
// block until a writer came.
TEST_F(LimitsFile, AFifoIsRefusedWithoutBlocking) {
  const std::string fifo = path("fifo.toml");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  try {
    load_limits(fifo);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), fifo + ": is not a regular file");
  }
  try {
    load_limits(dir_.string());
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), dir_.string() + ": is not a regular file");
  }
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
