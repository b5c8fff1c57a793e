// slcan: over a pty pair. The test acts as the USB-CAN adapter on the master side: it answers
// the C / S8 / O commands, then exchanges "tIIIL..." lines with the link.
#include <gtest/gtest.h>

#include <chrono>
#include <future>
#include <string>
#include <thread>
#include <vector>

#include "drivers/link.hpp"
#include "pty.hpp"

namespace orni::drivers {
namespace {

using namespace std::chrono_literals;
using testing::Pty;

// Answers the three open commands with the given replies; returns the commands it read.
std::future<std::vector<std::string>> adapter(Pty& pty, std::vector<std::string> replies) {
  return std::async(std::launch::async, [&pty, replies] {
    std::vector<std::string> got;
    for (const std::string& reply : replies) {
      std::string line = pty.read_line(3s);
      if (line.empty()) break;
      got.push_back(line);
      if (!reply.empty()) pty.write_text(reply);
    }
    return got;
  });
}

std::unique_ptr<Link> open_with_adapter(Pty& pty, std::vector<std::string>* commands = nullptr) {
  auto fut = adapter(pty, {"\r", "\r", "\r"});
  auto link = open_link("slcan:" + pty.slave_path() + "@115200");
  auto got = fut.get();
  if (commands) *commands = got;
  return link;
}

TEST(SlcanPty, OpensWithCloseBitrateOpen) {
  Pty pty;
  std::vector<std::string> commands;
  auto link = open_with_adapter(pty, &commands);
  EXPECT_EQ(commands, (std::vector<std::string>{"C\r", "S8\r", "O\r"}));
  EXPECT_TRUE(link->up());
  EXPECT_EQ(link->describe(), "slcan:" + pty.slave_path() + "@115200");
  EXPECT_EQ(link->stats().adapter_acks, 3u);
  EXPECT_EQ(link->stats().adapter_errors, 0u);
}

TEST(SlcanPty, FramesBothWays) {
  Pty pty;
  auto link = open_with_adapter(pty);

  ASSERT_TRUE(link->send(proto::Frame{0x123, 3, {0x11, 0x22, 0x33}}));
  EXPECT_EQ(pty.read_line(2s), "t1233112233\r");
  ASSERT_TRUE(link->send(proto::Frame{0x7FF, 0, {}}));
  EXPECT_EQ(pty.read_line(2s), "t7FF0\r");
  ASSERT_TRUE(link->send(proto::Frame{0x00A, 8, {0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 0xFF}}));
  EXPECT_EQ(pty.read_line(2s), "t00A8DEADBEEF000102FF\r");
  EXPECT_EQ(link->stats().frames_sent, 3u);

  pty.write_text("t1233112233\rt7ff0\rz\r");  // lower-case hex and a transmit ack
  auto r = link->receive(2s);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x123);
  EXPECT_EQ(r->dlc, 3);
  EXPECT_EQ(r->data[0], 0x11);
  EXPECT_EQ(r->data[2], 0x33);
  r = link->receive(2s);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x7FF);
  EXPECT_EQ(r->dlc, 0);
  EXPECT_FALSE(link->receive(50ms));
  EXPECT_EQ(link->stats().frames_received, 2u);
  EXPECT_EQ(link->stats().adapter_acks, 4u);
}

TEST(SlcanPty, AcksBelsAndMalformedLinesAreCountedAndNotFatal) {
  Pty pty;
  auto link = open_with_adapter(pty);
  pty.write_text("\r\a\rt12G0\rT123456780\rt1230\rt8000\r");
  pty.write_text(std::string(100, 'x') + "\r");  // over-long line
  pty.write_text("t3211AB\r");
  auto r = link->receive(2s);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x123);
  EXPECT_EQ(r->dlc, 0);
  r = link->receive(2s);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x321);
  EXPECT_EQ(r->data[0], 0xAB);
  const LinkStats s = link->stats();
  EXPECT_EQ(s.adapter_acks, 3u + 2u);
  EXPECT_EQ(s.adapter_errors, 1u);
  EXPECT_EQ(s.decode_errors, 4u);  // bad hex, extended, bad id, over-long
  EXPECT_EQ(s.frames_received, 2u);
  EXPECT_TRUE(link->up());
  ASSERT_TRUE(link->send(proto::Frame{0x001, 1, {0x5A}}));
  EXPECT_EQ(pty.read_line(2s), "t00115A\r");
}

TEST(SlcanPty, BelToCloseIsFine) {
  Pty pty;
  auto fut = adapter(pty, {"\a", "\r", "\r"});  // "already closed"
  auto link = open_link("slcan:" + pty.slave_path());
  fut.get();
  EXPECT_TRUE(link->up());
  EXPECT_EQ(link->stats().adapter_errors, 1u);
}

TEST(SlcanPty, AdapterRefusingOpenFailsTheOpen) {
  Pty pty;
  auto fut = adapter(pty, {"\r", "\r", "\a"});
  try {
    open_link("slcan:" + pty.slave_path());
    FAIL() << "opened although the adapter refused O";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("adapter refused O (BEL)"), std::string::npos) << e.what();
  }
  fut.get();
}

TEST(SlcanPty, SilentAdapterFailsTheOpenWithinTheReplyTimeout) {
  Pty pty;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    open_link("slcan:" + pty.slave_path());
    FAIL() << "opened without an adapter";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no reply from the adapter to C"), std::string::npos)
        << e.what();
  }
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 3s);
}

TEST(SlcanPty, PeerHangupMarksTheLinkDown) {
  Pty pty;
  auto link = open_with_adapter(pty);
  pty.close_master();
  const auto deadline = std::chrono::steady_clock::now() + 2s;
  while (link->up() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(5ms);
  }
  EXPECT_FALSE(link->up());
  EXPECT_FALSE(link->receive(1s));
  EXPECT_FALSE(link->send(proto::Frame{0x1, 0, {}}));
}

}  // namespace
}  // namespace orni::drivers
