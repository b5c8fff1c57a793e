// rig::LinkBridge between two in-process loopback pairs: frames both ways, unchanged and in
// order, logged and tapped; the bridge ends when a side goes down.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

#include "rig/link_bridge.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;

TEST(LinkBridge, ForwardsBothWaysLogsAndTaps) {
  auto [board_host, board_dev] = drivers::make_loopback_pair();  // the "board" and its link
  auto [served, client] = drivers::make_loopback_pair();          // the served link and a host
  const std::string log_path =
      (std::filesystem::temp_directory_path() / "orni_link_bridge_test.log").string();
  std::vector<std::pair<LinkBridge::Direction, std::uint16_t>> tapped;
  {
    CandumpLog log(log_path, "br0");
    LinkBridge bridge(*board_host, *served, &log,
                      [&](LinkBridge::Direction d, const proto::Frame& f) {
                        tapped.push_back({d, f.id});
                      });
    for (std::uint16_t i = 0; i < 50; ++i) {
      board_dev->send(proto::Frame{static_cast<std::uint16_t>(0x400 + i), 2, {1, 2}});
      client->send(proto::Frame{static_cast<std::uint16_t>(0x100 + i), 1, {7}});
    }
    for (std::uint16_t i = 0; i < 50; ++i) {
      auto up = client->receive(2s);
      ASSERT_TRUE(up);
      EXPECT_EQ(up->id, 0x400 + i);
      EXPECT_EQ(up->dlc, 2);
      EXPECT_EQ(up->data[1], 2);
      auto down = board_dev->receive(2s);
      ASSERT_TRUE(down);
      EXPECT_EQ(down->id, 0x100 + i);
      EXPECT_EQ(down->data[0], 7);
    }
    bridge.stop();
    EXPECT_EQ(bridge.forwarded(LinkBridge::Direction::rig_to_host), 50u);
    EXPECT_EQ(bridge.forwarded(LinkBridge::Direction::host_to_rig), 50u);
    EXPECT_EQ(bridge.send_failures(), 0u);
    EXPECT_EQ(log.lines(), 100u);
  }
  EXPECT_EQ(tapped.size(), 100u);
  std::ifstream in(log_path);
  std::stringstream ss;
  ss << in.rdbuf();
  // The board's frames went to the host (T), the host's to the board (R).
  EXPECT_NE(ss.str().find(" br0 400#0102 T\n"), std::string::npos) << ss.str().substr(0, 200);
  EXPECT_NE(ss.str().find(" br0 100#07 R\n"), std::string::npos);
  EXPECT_EQ(ss.str().find("400#0102 R"), std::string::npos);
  std::filesystem::remove(log_path);
}

TEST(LinkBridge, EndsWhenASideGoesDown) {
  auto [board_host, board_dev] = drivers::make_loopback_pair();
  auto [served, client] = drivers::make_loopback_pair();
  LinkBridge bridge(*board_host, *served);
  EXPECT_FALSE(bridge.done());
  board_dev->cut();
  const auto deadline = std::chrono::steady_clock::now() + 2s;
  while (!bridge.done() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(5ms);
  }
  EXPECT_TRUE(bridge.done());
}

}  // namespace
}  // namespace orni::rig
