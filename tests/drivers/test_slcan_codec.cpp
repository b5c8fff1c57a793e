#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include "drivers/slcan_codec.hpp"

namespace orni::drivers {
namespace {

std::string format(const proto::Frame& f) {
  char buf[kSlcanMaxLine];
  const std::size_t n = slcan_format(f, buf, sizeof buf);
  return std::string(buf, n);
}

SlcanError parse(const std::string& s, proto::Frame& f) {
  return slcan_parse(s.data(), s.size(), f);
}

TEST(SlcanCodec, GoldenLines) {
  EXPECT_EQ(format(proto::Frame{0x123, 3, {0x11, 0x22, 0x33}}), "t1233112233\r");
  EXPECT_EQ(format(proto::Frame{0x000, 0, {}}), "t0000\r");
  EXPECT_EQ(format(proto::Frame{0x7FF, 8, {0xDE, 0xAD, 0xBE, 0xEF, 0x01, 0x23, 0xab, 0xcd}}),
            "t7FF8DEADBEEF0123ABCD\r");
  EXPECT_EQ(format(proto::Frame{0x00A, 1, {0x0F}}), "t00A10F\r");

  proto::Frame f{};
  ASSERT_EQ(parse("t1233112233\r", f), SlcanError::ok);
  EXPECT_EQ(f.id, 0x123);
  EXPECT_EQ(f.dlc, 3);
  EXPECT_EQ(f.data[0], 0x11);
  EXPECT_EQ(f.data[1], 0x22);
  EXPECT_EQ(f.data[2], 0x33);
  EXPECT_EQ(f.data[3], 0);

  ASSERT_EQ(parse("t7FF8DEADBEEF0123ABCD", f), SlcanError::ok);  // '\r' optional
  EXPECT_EQ(f.id, 0x7FF);
  EXPECT_EQ(f.dlc, 8);
  EXPECT_EQ(f.data[7], 0xCD);

  ASSERT_EQ(parse("t7ff8deadbeef0123abcd\r", f), SlcanError::ok);  // lower case accepted
  EXPECT_EQ(f.data[0], 0xDE);

  ASSERT_EQ(parse("t0000\r", f), SlcanError::ok);
  EXPECT_EQ(f.id, 0);
  EXPECT_EQ(f.dlc, 0);
}

TEST(SlcanCodec, RoundTripsEveryDlc) {
  for (std::uint8_t dlc = 0; dlc <= 8; ++dlc) {
    proto::Frame f{};
    f.id = static_cast<std::uint16_t>(0x100 + dlc * 0x55);
    f.dlc = dlc;
    for (std::uint8_t i = 0; i < dlc; ++i) f.data[i] = static_cast<std::uint8_t>(i * 37 + 5);
    const std::string line = format(f);
    EXPECT_EQ(line.size(), 6u + 2u * dlc);
    proto::Frame g{};
    ASSERT_EQ(parse(line, g), SlcanError::ok) << line;
    EXPECT_EQ(g.id, f.id);
    EXPECT_EQ(g.dlc, f.dlc);
    EXPECT_EQ(std::memcmp(g.data, f.data, 8), 0);
  }
}

TEST(SlcanCodec, FormatRefusesBadFramesAndSmallBuffers) {
  char buf[kSlcanMaxLine];
  std::memset(buf, 'x', sizeof buf);
  EXPECT_EQ(slcan_format(proto::Frame{0x800, 0, {}}, buf, sizeof buf), 0u);
  proto::Frame f{0x1, 9, {}};
  EXPECT_EQ(slcan_format(f, buf, sizeof buf), 0u);
  EXPECT_EQ(slcan_format(proto::Frame{0x1, 2, {1, 2}}, buf, 9), 0u);  // needs 10
  EXPECT_EQ(buf[0], 'x') << "nothing written";
  EXPECT_EQ(slcan_format(proto::Frame{0x1, 2, {1, 2}}, buf, 10), 10u);
  EXPECT_EQ(slcan_format(proto::Frame{0x1, 8, {}}, buf, sizeof buf), kSlcanMaxLine);
}

TEST(SlcanCodec, RejectsEveryMalformedLineWithAReason) {
  struct Case {
    std::string line;
    SlcanError want;
  };
  const Case cases[] = {
      {"", SlcanError::empty},
      {"\r", SlcanError::empty},
      {"z\r", SlcanError::not_a_frame},
      {"V1013\r", SlcanError::not_a_frame},
      {"\a", SlcanError::bad_terminator},
      {"T123456782AABB\r", SlcanError::extended},
      {"r1230\r", SlcanError::remote},
      {"R123456780\r", SlcanError::remote},
      {"t\r", SlcanError::too_short},
      {"t12\r", SlcanError::too_short},
      {"t123\r", SlcanError::too_short},
      {"t1232AA\r", SlcanError::too_short},
      {"t1232AABB0\r", SlcanError::too_long},
      {"t1232AABB1234\r", SlcanError::too_long},  // timestamp suffix
      {"t12G0\r", SlcanError::bad_hex},
      {"t 120\r", SlcanError::bad_hex},
      {"t1231G0\r", SlcanError::bad_hex},
      {"t12310G\r", SlcanError::bad_hex},
      {"t1232AAx0\r", SlcanError::bad_hex},
      {"t8000\r", SlcanError::bad_id},
      {"tFFF0\r", SlcanError::bad_id},
      {"t1239001122334455667788\r", SlcanError::bad_dlc},
      {"t123A\r", SlcanError::bad_dlc},
      {"t123-\r", SlcanError::bad_dlc},
      {"t1231\r00\r", SlcanError::bad_terminator},
      {"t12310\n0\r", SlcanError::bad_terminator},
      {std::string("t1231\0" "0\r", 8), SlcanError::bad_terminator},
      {"t1230\r\r", SlcanError::bad_terminator},
  };
  for (const Case& c : cases) {
    proto::Frame f{0x55, 1, {0x66}};
    const SlcanError e = parse(c.line, f);
    EXPECT_EQ(e, c.want) << "line '" << c.line << "' gave " << to_string(e);
    EXPECT_EQ(f.id, 0x55) << "out untouched";
    EXPECT_EQ(f.dlc, 1);
    EXPECT_EQ(f.data[0], 0x66);
  }
  proto::Frame f{};
  EXPECT_EQ(slcan_parse(nullptr, 0, f), SlcanError::empty);
}

TEST(SlcanCodec, ReadsNoFurtherThanN) {
  const char line[] = "t1232AABB\r";
  proto::Frame f{};
  // Cut short inside the data: must not read past n.
  EXPECT_EQ(slcan_parse(line, 7, f), SlcanError::too_short);
  EXPECT_EQ(slcan_parse(line, 9, f), SlcanError::ok);
  EXPECT_EQ(f.data[1], 0xBB);
}

TEST(SlcanCodec, ErrorNames) {
  EXPECT_STREQ(to_string(SlcanError::ok), "ok");
  EXPECT_STREQ(to_string(SlcanError::bad_hex), "bad_hex");
  EXPECT_STREQ(to_string(SlcanError::bad_terminator), "bad_terminator");
  EXPECT_STREQ(to_string(static_cast<SlcanError>(200)), "unknown");
}

TEST(SlcanCodec, BitrateCodes) {
  EXPECT_EQ(slcan_bitrate_code(1000000), 8);
  EXPECT_EQ(slcan_bitrate_code(500000), 6);
  EXPECT_EQ(slcan_bitrate_code(10000), 0);
  EXPECT_EQ(slcan_bitrate_code(800000), 7);
  EXPECT_EQ(slcan_bitrate_code(125000), 4);
  EXPECT_EQ(slcan_bitrate_code(83333), -1);
}

}  // namespace
}  // namespace orni::drivers
