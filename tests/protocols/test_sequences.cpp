// The frame sequences of protocols/sequences.hpp against golden bytes: a table upload and the
// config walk, as every host, test and bench sends them.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "protocols/sequences.hpp"

namespace orni::proto {
namespace {

std::vector<std::uint8_t> bytes(const Frame& f) { return {f.data, f.data + f.dlc}; }

TEST(TableUpload, FramesInOrderWithTheSamplesCrc) {
  // Two samples of which two channels count; channel 2 is sent as it is but not in the CRC.
  const std::uint16_t samples[2][kChannels] = {{1500, 1400, 1234}, {1600, 1300, 999}};
  TableUpload up;
  up.samples = samples;
  up.count = 2;
  up.channels = 2;
  up.tick_us = 1000;
  up.table_id = 0x42;
  std::vector<Frame> sent;
  up.send_all([&](const Frame& f) { sent.push_back(f); });
  ASSERT_EQ(sent.size(), 4u);
  EXPECT_EQ(sent[0].id, 0x300);
  EXPECT_EQ(bytes(sent[0]), (std::vector<std::uint8_t>{0x02, 0x00, 0x02, 0xE8, 0x03, 0x42, 0x00, 0x00}));
  EXPECT_EQ(sent[1].id, 0x310);
  EXPECT_EQ(bytes(sent[1]), (std::vector<std::uint8_t>{0x00, 0x00, 0xDC, 0x05, 0x78, 0x05, 0xD2, 0x04}));
  EXPECT_EQ(sent[2].id, 0x310);
  EXPECT_EQ(bytes(sent[2]), (std::vector<std::uint8_t>{0x01, 0x00, 0x40, 0x06, 0x14, 0x05, 0xE7, 0x03}));
  // zlib.crc32 of DC 05 78 05 40 06 14 05 (the first two channels, little-endian) = 0x88649414.
  EXPECT_EQ(sent[3].id, 0x320);
  EXPECT_EQ(bytes(sent[3]), (std::vector<std::uint8_t>{0x14, 0x94, 0x64, 0x88, 0x02, 0x00}));
  // The pieces are the same frames, for a test that breaks one.
  EXPECT_EQ(bytes(encode(up.data(1))), bytes(sent[2]));
  EXPECT_EQ(up.end().crc32, 0x88649414u);
}

TEST(ConfigWalk, EveryItemOnceInOrderCommittingWithTheLast) {
  Config c;
  for (std::size_t i = 0; i < kConfigItemCount; ++i)
    config_value(c, kConfigItems.item[i]) = static_cast<std::int32_t>(1000 + i);
  std::vector<msg::config_set> walk;
  for_each_config_set(c, [&](const msg::config_set& m) { walk.push_back(m); });
  ASSERT_EQ(walk.size(), 23u);
  for (std::size_t i = 0; i < walk.size(); ++i) {
    EXPECT_EQ(walk[i].key, static_cast<std::uint8_t>(kConfigItems.item[i].key)) << i;
    EXPECT_EQ(walk[i].index, kConfigItems.item[i].index) << i;
    EXPECT_EQ(walk[i].value, static_cast<std::int32_t>(1000 + i)) << i;
    EXPECT_EQ(walk[i].commit, i + 1 == walk.size() ? 1 : 0) << i;
  }
  // First: channel 0's min pulse (key 1, index 0, 1000); last: the sample rate (key 21, 1022),
  // committing.
  EXPECT_EQ(bytes(encode(walk.front())),
            (std::vector<std::uint8_t>{0x01, 0x00, 0xE8, 0x03, 0x00, 0x00, 0x00}));
  EXPECT_EQ(bytes(encode(walk.back())),
            (std::vector<std::uint8_t>{0x15, 0x00, 0xFE, 0x03, 0x00, 0x00, 0x01}));
  EXPECT_EQ(walk[12].key, static_cast<std::uint8_t>(ConfigKey::loadcell_gain_uN_per_count));
  EXPECT_EQ(walk[12].index, 0);
}

}  // namespace
}  // namespace orni::proto
