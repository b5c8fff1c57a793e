#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "drivers/link.hpp"

namespace orni::drivers {
namespace {

using namespace std::chrono_literals;

proto::Frame frame(std::uint16_t id, std::uint8_t seq) {
  proto::Frame f{};
  f.id = id;
  f.dlc = 2;
  f.data[0] = seq;
  f.data[1] = static_cast<std::uint8_t>(~seq);
  return f;
}

TEST(Loopback, AToBAndBToA) {
  auto [a, b] = make_loopback_pair();
  EXPECT_TRUE(a->up());
  EXPECT_TRUE(b->up());
  EXPECT_NE(a->describe(), b->describe());
  ASSERT_TRUE(a->send(frame(0x100, 1)));
  auto r = b->receive(100ms);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x100);
  EXPECT_EQ(r->data[0], 1);
  EXPECT_EQ(r->data[1], 0xFE);
  EXPECT_FALSE(a->receive(0us)) << "a's own send must not come back to a";

  ASSERT_TRUE(b->send(frame(0x200, 9)));
  r = a->receive(100ms);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x200);
  EXPECT_EQ(a->stats().frames_sent, 1u);
  EXPECT_EQ(a->stats().frames_received, 1u);
  EXPECT_EQ(b->stats().frames_sent, 1u);
  EXPECT_EQ(b->stats().frames_received, 1u);
}

TEST(Loopback, KeepsOrderAcrossThreads) {
  auto [a, b] = make_loopback_pair();
  constexpr int kN = 2000;
  std::thread sender([&a = a] {
    for (int i = 0; i < kN; ++i) {
      proto::Frame f = frame(static_cast<std::uint16_t>(i & 0x7FF), static_cast<std::uint8_t>(i));
      ASSERT_TRUE(a->send(f));
    }
  });
  for (int i = 0; i < kN; ++i) {
    auto r = b->receive(1s);
    ASSERT_TRUE(r) << "frame " << i;
    EXPECT_EQ(r->id, i & 0x7FF);
    EXPECT_EQ(r->data[0], static_cast<std::uint8_t>(i));
  }
  sender.join();
  EXPECT_FALSE(b->receive(0us));
}

TEST(Loopback, ReceiveTimesOut) {
  auto [a, b] = make_loopback_pair();
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(b->receive(20ms));
  const auto waited = std::chrono::steady_clock::now() - t0;
  EXPECT_GE(waited, 20ms);
  EXPECT_LT(waited, 2s);
  EXPECT_FALSE(b->receive(0us));  // a poll returns at once
}

TEST(Loopback, ReceiveWakesWhenAFrameArrives) {
  auto [a, b] = make_loopback_pair();
  std::thread sender([&a = a] {
    std::this_thread::sleep_for(20ms);
    a->send(frame(0x7FF, 3));
  });
  auto r = b->receive(5s);
  sender.join();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x7FF);
}

TEST(Loopback, RejectsInvalidFrames) {
  auto [a, b] = make_loopback_pair();
  proto::Frame f{};
  f.id = 0x800;
  EXPECT_FALSE(a->send(f));
  f.id = 1;
  f.dlc = 9;
  EXPECT_FALSE(a->send(f));
  EXPECT_EQ(a->stats().send_failures, 2u);
  EXPECT_TRUE(a->up());
  EXPECT_FALSE(b->receive(0us));
}

TEST(Loopback, DropEveryNth) {
  auto [a, b] = make_loopback_pair();
  a->drop_every(3);
  for (std::uint8_t i = 1; i <= 9; ++i) EXPECT_TRUE(a->send(frame(0x10, i)));
  std::vector<int> got;
  while (auto r = b->receive(0us)) got.push_back(r->data[0]);
  EXPECT_EQ(got, (std::vector<int>{1, 2, 4, 5, 7, 8}));
  EXPECT_EQ(a->stats().injected_drops, 3u);
  EXPECT_EQ(a->stats().frames_sent, 9u);
  EXPECT_EQ(b->stats().frames_received, 6u);

  // Only a's direction is affected.
  for (std::uint8_t i = 1; i <= 3; ++i) b->send(frame(0x20, i));
  int n = 0;
  while (a->receive(0us)) ++n;
  EXPECT_EQ(n, 3);

  a->drop_every(0);
  for (std::uint8_t i = 1; i <= 3; ++i) a->send(frame(0x10, i));
  n = 0;
  while (b->receive(0us)) ++n;
  EXPECT_EQ(n, 3);

  a->drop_every(1);
  a->send(frame(0x10, 1));
  EXPECT_FALSE(b->receive(0us));
}

TEST(Loopback, CutTakesBothEndsDownAndWakesAWaitingReceiver) {
  auto [a, b] = make_loopback_pair();
  ASSERT_TRUE(a->send(frame(0x1, 1)));  // queued before the cut: still delivered
  std::thread cutter([&a = a] {
    std::this_thread::sleep_for(20ms);
    a->cut();
  });
  auto r = b->receive(5s);
  ASSERT_TRUE(r);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(b->receive(5s));  // woken by the cut, not by the timeout
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2s);
  cutter.join();
  EXPECT_FALSE(a->up());
  EXPECT_FALSE(b->up());
  EXPECT_FALSE(a->send(frame(0x1, 2)));
  EXPECT_FALSE(b->send(frame(0x1, 2)));
  EXPECT_EQ(a->stats().send_failures, 1u);
  EXPECT_FALSE(a->receive(1s));
}

TEST(Loopback, DestroyingOneEndTakesThePeerDown) {
  auto [a, b] = make_loopback_pair();
  a.reset();
  EXPECT_FALSE(b->up());
  EXPECT_FALSE(b->send(frame(0x1, 1)));
}

TEST(Loopback, FullQueueDropsTheOldest) {
  auto [a, b] = make_loopback_pair();
  for (std::size_t i = 0; i < kRxQueueCapacity + 5; ++i) {
    a->send(frame(0x100, static_cast<std::uint8_t>(i)));  // heartbeats: no safety frames
  }
  EXPECT_EQ(b->stats().rx_overflows, 5u);
  auto r = b->receive(0us);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->data[0], 5);
}

// The campaign's flood: 200,000 frames with an e-stop in the middle, none read meanwhile. The
// e-stop, a stop and a disarm are still there, in order, and every drop is counted.
TEST(Loopback, AFloodNeverDropsASafetyFrame) {
  auto [a, b] = make_loopback_pair();
  const std::size_t n = 200000;
  proto::Frame disarm = frame(proto::kControlId, 2);
  disarm.data[1] = proto::kControlKey;
  for (std::size_t i = 0; i < n; ++i) {
    if (i == n / 2) {
      a->send(frame(proto::kEstopId, 77));
    } else if (i == n / 2 + 1) {
      a->send(frame(proto::kStopId, 0));
    } else if (i == n / 2 + 2) {
      a->send(disarm);
    } else {
      // Heartbeats and arms: a control op 1 is no safety frame.
      a->send(i % 2 == 0 ? frame(0x100, static_cast<std::uint8_t>(i)) : frame(proto::kControlId, 1));
    }
  }
  EXPECT_EQ(b->stats().rx_overflows, n - kRxQueueCapacity);
  std::vector<std::uint16_t> safety;
  std::size_t got = 0;
  while (auto r = b->receive(0us)) {
    ++got;
    if (proto::is_safety_frame(*r)) safety.push_back(r->id);
  }
  EXPECT_EQ(got, kRxQueueCapacity);
  EXPECT_EQ(safety, (std::vector<std::uint16_t>{proto::kEstopId, proto::kStopId, proto::kControlId}));
}

// Order is kept around a safety frame: a clear sent before an e-stop is taken before it.
TEST(Loopback, AFullQueueKeepsTheOrderAroundASafetyFrame) {
  auto [a, b] = make_loopback_pair();
  a->send(frame(proto::kControlId, 3));  // clear
  a->send(frame(proto::kEstopId, 1));
  for (std::size_t i = 0; i < kRxQueueCapacity; ++i) a->send(frame(0x100, 0));
  auto first = b->receive(0us);
  ASSERT_TRUE(first);
  EXPECT_EQ(first->id, proto::kEstopId);  // the clear, oldest, was dropped; the e-stop kept
  EXPECT_EQ(b->stats().rx_overflows, 2u);
}

// Only safety frames: the queue holds up to twice its capacity, then keeps one of each kind.
TEST(Loopback, AFloodOfEstopsStaysBoundedAndKeepsTheStop) {
  auto [a, b] = make_loopback_pair();
  for (std::size_t i = 0; i < 3 * kRxQueueCapacity; ++i) a->send(frame(proto::kEstopId, 1));
  a->send(frame(proto::kStopId, 0));
  a->send(frame(0x100, 0));  // a heartbeat behind a wall of e-stops: the one to lose
  std::size_t estops = 0, stops = 0, others = 0;
  while (auto r = b->receive(0us)) {
    if (r->id == proto::kEstopId) ++estops;
    else if (r->id == proto::kStopId) ++stops;
    else ++others;
  }
  EXPECT_EQ(estops, 2 * kRxQueueCapacity);
  EXPECT_EQ(stops, 1u);
  EXPECT_EQ(others, 0u);
  // The third 4096 e-stops and the heartbeat lost; the stop, the first of its kind, kept.
  EXPECT_EQ(b->stats().rx_overflows, kRxQueueCapacity + 1);
}

TEST(Loopback, UsableThroughTheLinkInterface) {
  auto [a, b] = make_loopback_pair();
  std::unique_ptr<Link> la = std::move(a);
  std::unique_ptr<Link> lb = std::move(b);
  ASSERT_TRUE(la->send(frame(0x33, 4)));
  auto r = lb->receive(100ms);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x33);
}

}  // namespace
}  // namespace orni::drivers
