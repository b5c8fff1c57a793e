// serial: over a pty pair. The test holds the master and speaks COBS packets by hand with
// protocols/framing; the link opens the slave with open_link("serial:<pts>@115200").
#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "drivers/link.hpp"
#include "protocols/framing.hpp"
#include "frames.hpp"
#include "pty.hpp"

namespace orni::drivers {
namespace {

using namespace std::chrono_literals;
using testing::Pty;

using testing::frame;
using testing::packet;

// Opens the link on the pty's slave and consumes the lone delimiter it writes at open.
std::unique_ptr<Link> open_on(Pty& pty, const char* baud = "115200") {
  auto link = open_link("serial:" + pty.slave_path() + "@" + baud);
  EXPECT_EQ(pty.read_until(0x00, std::chrono::seconds(2)), std::vector<std::uint8_t>{0x00});
  EXPECT_EQ(link->stats().bytes_sent, 1u);
  return link;
}

void expect_same(const proto::Frame& a, const proto::Frame& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.dlc, b.dlc);
  for (int i = 0; i < a.dlc; ++i) EXPECT_EQ(a.data[i], b.data[i]) << "byte " << i;
}

TEST(SerialPty, GoldenPacketFromTheRigIsReceived) {
  Pty pty;
  auto link = open_on(pty);
  EXPECT_EQ(link->describe(), "serial:" + pty.slave_path() + "@115200");
  EXPECT_TRUE(link->up());
  // The golden packet of protocols/framing.hpp: id 0x100, dlc 2, data {0x01, 0x00}.
  pty.write_bytes({0x01, 0x04, 0x01, 0x02, 0x01, 0x03, 0xE9, 0x3A, 0x00});
  auto r = link->receive(2s);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x100);
  EXPECT_EQ(r->dlc, 2);
  EXPECT_EQ(r->data[0], 0x01);
  EXPECT_EQ(r->data[1], 0x00);
  EXPECT_EQ(link->stats().frames_received, 1u);
  EXPECT_EQ(link->stats().bytes_received, 9u);
}

TEST(SerialPty, FramesBothWays) {
  Pty pty;
  auto link = open_on(pty);

  // Host -> rig: the link writes exactly the packet framing gives.
  for (std::uint8_t dlc = 0; dlc <= 8; ++dlc) {
    const proto::Frame f = frame(static_cast<std::uint16_t>(0x700 + dlc), dlc, dlc);
    ASSERT_TRUE(link->send(f));
    EXPECT_EQ(pty.read_until(0x00, 2s), packet(f)) << "dlc " << int(dlc);
  }
  EXPECT_EQ(link->stats().frames_sent, 9u);

  // Rig -> host, many back to back in one write, in order.
  std::vector<std::uint8_t> burst;
  for (int i = 0; i < 200; ++i) {
    const auto p = packet(frame(static_cast<std::uint16_t>(i), static_cast<std::uint8_t>(i % 9),
                                static_cast<std::uint8_t>(i)));
    burst.insert(burst.end(), p.begin(), p.end());
  }
  pty.write_bytes(burst);
  for (int i = 0; i < 200; ++i) {
    auto r = link->receive(2s);
    ASSERT_TRUE(r) << "frame " << i;
    expect_same(*r, frame(static_cast<std::uint16_t>(i), static_cast<std::uint8_t>(i % 9),
                          static_cast<std::uint8_t>(i)));
  }
  EXPECT_EQ(link->stats().decode_errors, 0u);
}

TEST(SerialPty, GarbageBetweenPacketsIsCountedAndNotFatal) {
  Pty pty;
  auto link = open_on(pty);
  const proto::Frame f1 = frame(0x10, 3, 1), f2 = frame(0x20, 8, 2), f3 = frame(0x30, 0, 3);

  std::vector<std::uint8_t> wire;
  auto add = [&wire](const std::vector<std::uint8_t>& v) { wire.insert(wire.end(), v.begin(), v.end()); };
  add(packet(f1));
  add({0x55, 0x66, 0x77, 0x00});  // line noise: a packet with a bad CRC
  add(packet(f2));
  std::vector<std::uint8_t> corrupt = packet(f3);
  corrupt[2] ^= 0x40;  // one flipped bit
  add(corrupt);
  add(std::vector<std::uint8_t>(40, 0xAA));  // an over-long run, resynchronised by the 0x00
  add({0x00});
  add({0x00, 0x00});  // empty packets: ignored, not errors
  add(packet(f3));
  pty.write_bytes(wire);

  auto r = link->receive(2s);
  ASSERT_TRUE(r);
  expect_same(*r, f1);
  r = link->receive(2s);
  ASSERT_TRUE(r);
  expect_same(*r, f2);
  r = link->receive(2s);
  ASSERT_TRUE(r);
  expect_same(*r, f3);
  EXPECT_FALSE(link->receive(50ms));
  const LinkStats s = link->stats();
  EXPECT_EQ(s.frames_received, 3u);
  EXPECT_EQ(s.decode_errors, 3u);  // noise, flipped bit, over-long
  EXPECT_EQ(s.bytes_received, wire.size());
  EXPECT_TRUE(link->up());

  // Still works afterwards, both ways.
  ASSERT_TRUE(link->send(f2));
  EXPECT_EQ(pty.read_until(0x00, 2s), packet(f2));
}

TEST(SerialPty, RefusesInvalidFramesWithoutGoingDown) {
  Pty pty;
  auto link = open_on(pty);
  EXPECT_FALSE(link->send(proto::Frame{0x800, 0, {}}));
  EXPECT_EQ(link->stats().send_failures, 1u);
  EXPECT_TRUE(link->up());
}

TEST(SerialPty, PeerHangupMarksTheLinkDown) {
  Pty pty;
  auto link = open_on(pty);
  pty.write_bytes(packet(frame(0x55, 1, 9)));
  ASSERT_TRUE(link->receive(2s));
  pty.close_master();
  const auto deadline = std::chrono::steady_clock::now() + 2s;
  while (link->up() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(5ms);
  }
  EXPECT_FALSE(link->up());
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(link->receive(5s));  // returns at once when down and empty
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1s);
  EXPECT_FALSE(link->send(frame(0x55, 1, 9)));
}

TEST(SerialPty, ReceiveTimesOut) {
  Pty pty;
  auto link = open_on(pty, "1000000");
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(link->receive(30ms));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 30ms);
}

TEST(SerialPty, ConcurrentSenderAndReceiver) {
  Pty pty;
  auto link = open_on(pty);
  constexpr int kN = 300;
  // An echoing "rig" on the master side.
  std::thread rig([&pty] {
    for (int i = 0; i < kN; ++i) {
      auto p = pty.read_until(0x00, 5s);
      if (p.empty()) return;
      pty.write_bytes(p);
    }
  });
  std::thread sender([&link] {
    for (int i = 0; i < kN; ++i) {
      link->send(frame(static_cast<std::uint16_t>(i), 4, static_cast<std::uint8_t>(i)));
    }
  });
  for (int i = 0; i < kN; ++i) {
    auto r = link->receive(5s);
    ASSERT_TRUE(r) << i;
    EXPECT_EQ(r->id, i);
  }
  sender.join();
  rig.join();
  EXPECT_EQ(link->stats().frames_sent, static_cast<std::uint64_t>(kN));
}

}  // namespace
}  // namespace orni::drivers
