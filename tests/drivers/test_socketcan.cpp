// socketcan: the kernel here has no CAN, so opening fails with a clear one-line error. Where
// the kernel has CAN (and vcan0 exists), the same test checks a round trip instead.
#include <gtest/gtest.h>

#include <net/if.h>

#include <stdexcept>
#include <string>

#include "drivers/link.hpp"

namespace orni::drivers {
namespace {

TEST(SocketCan, OpenFailsCleanlyWithoutCanOrWithoutTheInterface) {
  try {
    auto link = open_link("socketcan:orni-nocan0");
    FAIL() << "opened a CAN interface that does not exist";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("socketcan:orni-nocan0: ", 0), 0u) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    // Either no PF_CAN in this kernel, or no such interface where there is CAN.
    const bool no_can = msg.find("socket(PF_CAN, SOCK_RAW, CAN_RAW) failed: ") != std::string::npos;
    const bool no_if = msg.find("no such interface") != std::string::npos;
    EXPECT_TRUE(no_can || no_if) << msg;
  }
}

TEST(SocketCan, RoundTripOnVcan0WhereAvailable) {
  if (::if_nametoindex("vcan0") == 0) GTEST_SKIP() << "no vcan0 here";
  // Two sockets on vcan0: what one sends the other receives (CAN_RAW delivers to other
  // sockets on the interface, not back to the sender by default).
  auto a = open_link("socketcan:vcan0");
  auto b = open_link("socketcan:vcan0");
  ASSERT_TRUE(a->send(proto::Frame{0x123, 3, {1, 2, 3}}));
  auto r = b->receive(std::chrono::seconds(1));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x123);
  EXPECT_EQ(r->dlc, 3);
  EXPECT_EQ(r->data[2], 3);
  EXPECT_FALSE(a->send(proto::Frame{0x800, 0, {}}));
  EXPECT_TRUE(a->up());
}

}  // namespace
}  // namespace orni::drivers
