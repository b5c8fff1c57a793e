#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "drivers/link.hpp"

namespace orni::drivers {
namespace {

std::string error_of(const std::string& spec) {
  try {
    parse_link_spec(spec);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(LinkSpec, ParsesEachGoodForm) {
  auto s = parse_link_spec("loopback");
  EXPECT_EQ(s.kind, LinkSpec::Kind::loopback);

  s = parse_link_spec("serial:/dev/ttyACM0@1000000");
  EXPECT_EQ(s.kind, LinkSpec::Kind::serial);
  EXPECT_EQ(s.path, "/dev/ttyACM0");
  EXPECT_EQ(s.baud, 1000000u);

  s = parse_link_spec("serial:/dev/pts/7@115200");
  EXPECT_EQ(s.path, "/dev/pts/7");
  EXPECT_EQ(s.baud, 115200u);

  s = parse_link_spec("slcan:/dev/ttyACM1");
  EXPECT_EQ(s.kind, LinkSpec::Kind::slcan);
  EXPECT_EQ(s.path, "/dev/ttyACM1");
  EXPECT_EQ(s.baud, 115200u);  // default serial rate

  s = parse_link_spec("slcan:/dev/ttyUSB0@921600");
  EXPECT_EQ(s.path, "/dev/ttyUSB0");
  EXPECT_EQ(s.baud, 921600u);

  s = parse_link_spec("socketcan:can0");
  EXPECT_EQ(s.kind, LinkSpec::Kind::socketcan);
  EXPECT_EQ(s.path, "can0");
  s = parse_link_spec("socketcan:vcan0");
  EXPECT_EQ(s.path, "vcan0");

  s = parse_link_spec("tcp:127.0.0.1:5555");
  EXPECT_EQ(s.kind, LinkSpec::Kind::tcp);
  EXPECT_EQ(s.path, "127.0.0.1");
  EXPECT_EQ(s.port, 5555);
  s = parse_link_spec("tcp:rig-board.local:65535");
  EXPECT_EQ(s.path, "rig-board.local");
  EXPECT_EQ(s.port, 65535);
  s = parse_link_spec("tcp:[::1]:1");
  EXPECT_EQ(s.path, "::1");
  EXPECT_EQ(s.port, 1);

  s = parse_link_spec("unix:/tmp/orni-qemu-x/usart1.sock");
  EXPECT_EQ(s.kind, LinkSpec::Kind::unix_socket);
  EXPECT_EQ(s.path, "/tmp/orni-qemu-x/usart1.sock");
  s = parse_link_spec("unix:rel@1:x");  // a path is anything
  EXPECT_EQ(s.path, "rel@1:x");
}

TEST(LinkSpec, EveryAcceptedBaudParses) {
  std::size_t n = 0;
  const std::uint32_t* rates = accepted_baud_rates(n);
  ASSERT_GT(n, 10u);
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_EQ(parse_link_spec("serial:/dev/x@" + std::to_string(rates[i])).baud, rates[i]);
    if (i > 0) {
      EXPECT_LT(rates[i - 1], rates[i]);
    }
  }
  EXPECT_TRUE(is_accepted_baud(115200));
  EXPECT_FALSE(is_accepted_baud(1500001));
}

TEST(LinkSpec, EachBadFormThrowsAOneLineReason) {
  struct Case {
    std::string spec;
    const char* says;
  };
  const Case cases[] = {
      {"", "empty link spec"},
      {"udp:host:1", "unknown scheme 'udp'"},
      {"tcp:", "missing port"},
      {"tcp:host", "missing port"},
      {"tcp::5555", "missing host"},
      {"tcp:host:", "missing port"},
      {"tcp:host:0", "bad port '0'"},
      {"tcp:host:65536", "bad port '65536'"},
      {"tcp:host:99999999999", "bad port"},
      {"tcp:host:http", "bad port 'http'"},
      {"tcp:::1:5555", "in brackets"},
      {"tcp:a b:5555", "bad host"},
      {"unix:", "missing socket path"},
      {"unix:/" + std::string(107, 'x'), "longer than 107"},
      {"Serial:/dev/x@115200", "unknown scheme 'Serial'"},
      {"/dev/ttyACM0", "unknown scheme"},
      {"loopback:x", "loopback takes no arguments"},
      {"serial:", "missing device path"},
      {"serial:@115200", "missing device path"},
      {"serial:/dev/ttyACM0", "missing baud"},
      {"serial:/dev/ttyACM0@", "bad baud"},
      {"serial:/dev/ttyACM0@fast", "bad baud 'fast'"},
      {"serial:/dev/ttyACM0@-9600", "bad baud"},
      {"serial:/dev/ttyACM0@1500001", "not a standard termios rate"},
      {"serial:/dev/ttyACM0@123", "not a standard termios rate"},
      {"serial:/dev/ttyACM0@99999999999", "bad baud"},
      {"slcan:", "missing device path"},
      {"slcan:@115200", "missing device path"},
      {"slcan:/dev/ttyACM0@12345", "not a standard termios rate"},
      {"socketcan:", "missing interface name"},
      {"socketcan:a_name_far_too_long0", "longer than 15"},
      {"socketcan:can 0", "bad interface name"},
      {"socketcan:/dev/can0", "bad interface name"},
  };
  for (const Case& c : cases) {
    const std::string msg = error_of(c.spec);
    EXPECT_NE(msg.find(c.says), std::string::npos) << "spec '" << c.spec << "' gave: " << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    EXPECT_NE(msg.find(std::string("'") + c.spec + "'"), std::string::npos)
        << "the message names the spec: " << msg;
    EXPECT_THROW(open_link(c.spec), std::invalid_argument) << c.spec;
  }
}

TEST(LinkSpec, BadBaudListsTheAcceptedRates) {
  const std::string msg = error_of("serial:/dev/ttyACM0@1234");
  EXPECT_NE(msg.find("accepted: 1200 1800 2400"), std::string::npos) << msg;
  EXPECT_NE(msg.find("115200"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1000000"), std::string::npos) << msg;
  EXPECT_NE(msg.find("4000000"), std::string::npos) << msg;
}

TEST(LinkSpec, OpeningAMissingDeviceFailsWithTheOsReason) {
  try {
    open_link("serial:/dev/does-not-exist-orni@115200");
    FAIL() << "opened a missing device";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("/dev/does-not-exist-orni"), std::string::npos) << msg;
    EXPECT_NE(msg.find("No such file"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
  EXPECT_THROW(open_link("slcan:/dev/does-not-exist-orni"), std::runtime_error);
}

TEST(LinkSpec, OpenLinkLoopbackEchoes) {
  auto link = open_link("loopback");
  ASSERT_TRUE(link);
  EXPECT_EQ(link->describe(), "loopback");
  EXPECT_TRUE(link->up());
  proto::Frame f{0x42, 2, {7, 8}};
  ASSERT_TRUE(link->send(f));
  auto r = link->receive(std::chrono::milliseconds(100));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->id, 0x42);
  EXPECT_EQ(r->dlc, 2);
  EXPECT_EQ(r->data[1], 8);
}

}  // namespace
}  // namespace orni::drivers
