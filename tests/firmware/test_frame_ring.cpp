// The MCU's receive ring (firmware/frame_ring.hpp): in order, bounded, and a full ring keeps
// every safety frame in its place by dropping the newest ordinary frame instead.
#include <gtest/gtest.h>

#include <vector>

#include "firmware/frame_ring.hpp"

namespace orni::fw {
namespace {

proto::Frame frame(std::uint16_t id, std::uint8_t b0, std::uint8_t b1 = 0) {
  proto::Frame f;
  f.id = id;
  f.dlc = 2;
  f.data[0] = b0;
  f.data[1] = b1;
  return f;
}
// Heartbeats numbered by their first byte; an e-stop carries its reason.
proto::Frame hb(std::uint8_t n) { return frame(0x100, n); }
proto::Frame estop(std::uint8_t reason) { return frame(proto::kEstopId, reason); }

// What pops out, each as id * 1000 + its first byte (a heartbeat, 0x100, n: 256000 + n).
template <std::uint32_t N>
std::vector<int> drain(FrameRing<N>& r) {
  std::vector<int> out;
  proto::Frame f;
  while (r.pop(f)) out.push_back(f.id * 1000 + f.data[0]);
  return out;
}

TEST(FrameRing, HoldsNMinusOneInOrderThenDropsTheNewcomer) {
  FrameRing<8> r;
  for (std::uint8_t i = 0; i < 7; ++i) EXPECT_TRUE(r.push(hb(i)));
  EXPECT_FALSE(r.push(hb(7)));
  EXPECT_EQ(r.lost(), 1u);
  EXPECT_EQ(drain(r), (std::vector<int>{256000, 256001, 256002, 256003, 256004, 256005, 256006}));
  EXPECT_TRUE(r.empty());
}

TEST(FrameRing, AFullRingKeepsAnEstopByDroppingTheNewestOrdinaryFrame) {
  FrameRing<8> r;
  for (std::uint8_t i = 0; i < 7; ++i) r.push(hb(i));
  EXPECT_FALSE(r.push(estop(9)));  // heartbeat 6 was lost for it
  EXPECT_EQ(r.lost(), 1u);
  EXPECT_EQ(drain(r), (std::vector<int>{256000, 256001, 256002, 256003, 256004, 256005, 16009}));
}

TEST(FrameRing, SafetyFramesKeepTheirOrderAsOrdinaryOnesMakeRoom) {
  FrameRing<8> r;
  for (std::uint8_t i = 0; i < 7; ++i) r.push(hb(i));
  r.push(estop(1));                        // drops hb 6
  r.push(frame(proto::kStopId, 0));        // drops hb 5; the e-stop moves up
  r.push(frame(proto::kControlId, 2, proto::kControlKey));  // a disarm: drops hb 4
  EXPECT_EQ(r.lost(), 3u);
  EXPECT_EQ(drain(r), (std::vector<int>{256000, 256001, 256002, 256003, 16001,
                                        proto::kStopId * 1000, proto::kControlId * 1000 + 2}));
}

TEST(FrameRing, AClearBeforeAnEstopIsNeverTakenAfterIt) {
  FrameRing<4> r;
  r.push(frame(proto::kControlId, 3, proto::kControlKey));  // clear
  r.push(hb(1));
  r.push(hb(2));
  r.push(estop(5));  // full: hb 2 goes, the clear stays first
  EXPECT_EQ(drain(r), (std::vector<int>{proto::kControlId * 1000 + 3, 256001, 16005}));
}

TEST(FrameRing, OnlySafetyFramesQueuedTheNewcomerIsLost) {
  FrameRing<4> r;
  for (std::uint8_t i = 0; i < 3; ++i) r.push(estop(i));
  EXPECT_FALSE(r.push(estop(3)));
  EXPECT_FALSE(r.push(hb(0)));
  EXPECT_EQ(r.lost(), 2u);
  EXPECT_EQ(drain(r), (std::vector<int>{16000, 16001, 16002}));
}

TEST(FrameRing, TheSlotAtTheTailIsNeverRewritten) {
  // One ordinary frame at the tail (which a consumer may be copying), safety frames after it:
  // the e-stop that finds the ring full is lost rather than overwrite the tail.
  FrameRing<4> r;
  r.push(hb(0));
  r.push(estop(1));
  r.push(estop(2));
  EXPECT_FALSE(r.push(estop(3)));
  EXPECT_EQ(drain(r), (std::vector<int>{256000, 16001, 16002}));
}

TEST(FrameRing, WrapsAroundItsIndices) {
  FrameRing<4> r;
  std::vector<int> got;
  for (std::uint8_t i = 0; i < 50; ++i) {
    r.push(hb(i));
    if (i % 2 == 1) {
      for (int v : drain(r)) got.push_back(v);
    }
  }
  ASSERT_EQ(got.size(), 50u);
  for (int i = 0; i < 50; ++i) EXPECT_EQ(got[static_cast<std::size_t>(i)], 256000 + i);
  EXPECT_EQ(r.lost(), 0u);
}

}  // namespace
}  // namespace orni::fw
