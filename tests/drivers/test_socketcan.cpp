// socketcan: on a host without CAN, opening fails with a clear one-line error. Where vcan0
// exists (scripts/vcan_vm.sh boots a VM with one), the link is checked against the kernel's
// CAN_RAW: what it sends and receives, in order, what it refuses, its counters, and how it goes
// down. Without vcan0 those tests skip, unless ORNI_REQUIRE_VCAN=1 (the VM sets it) makes a
// missing vcan0 a failure, so a broken VM cannot pass by skipping.
#include <gtest/gtest.h>

#include <linux/can.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

#include "drivers/link.hpp"

namespace orni::drivers {
namespace {

using namespace std::chrono_literals;

bool vcan_required() {
  const char* v = std::getenv("ORNI_REQUIRE_VCAN");
  return v != nullptr && std::string(v) == "1";
}

// In a test body: skip where there is no vcan0, fail instead when ORNI_REQUIRE_VCAN=1.
#define ORNI_NEED_VCAN0()                                      \
  do {                                                         \
    if (::if_nametoindex("vcan0") == 0) {                      \
      if (vcan_required()) {                                   \
        FAIL() << "ORNI_REQUIRE_VCAN=1 but there is no vcan0"; \
      }                                                        \
      GTEST_SKIP() << "no vcan0 here";                         \
    }                                                          \
  } while (0)

proto::Frame frame(std::uint16_t id, std::initializer_list<std::uint8_t> bytes) {
  proto::Frame f{};
  f.id = id;
  f.dlc = static_cast<std::uint8_t>(bytes.size());
  std::copy(bytes.begin(), bytes.end(), f.data);
  return f;
}

void expect_same(const proto::Frame& want, const std::optional<proto::Frame>& got) {
  ASSERT_TRUE(got) << "no frame";
  EXPECT_EQ(got->id, want.id);
  EXPECT_EQ(got->dlc, want.dlc);
  // All 8 bytes: those beyond dlc must come back as zero, not as stale buffer contents.
  for (int i = 0; i < 8; ++i) EXPECT_EQ(got->data[i], want.data[i]) << "byte " << i;
}

// A raw CAN_RAW socket on vcan0, for frames the link itself would refuse to send.
class RawSocket {
 public:
  RawSocket() {
    fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
    if (fd_ < 0) throw std::runtime_error("socket: " + std::string(std::strerror(errno)));
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = static_cast<int>(::if_nametoindex("vcan0"));
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      ::close(fd_);
      throw std::runtime_error("bind: " + std::string(std::strerror(errno)));
    }
  }
  ~RawSocket() { ::close(fd_); }
  RawSocket(const RawSocket&) = delete;
  RawSocket& operator=(const RawSocket&) = delete;
  bool write(canid_t id, std::uint8_t dlc) {
    can_frame cf{};
    cf.can_id = id;
    cf.can_dlc = dlc;
    return ::write(fd_, &cf, sizeof cf) == static_cast<ssize_t>(sizeof cf);
  }

 private:
  int fd_ = -1;
};

// Sets vcan0 up or down; false (errno set) without CAP_NET_ADMIN.
bool set_vcan0_up(bool up) {
  const int s = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (s < 0) return false;
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, "vcan0", IFNAMSIZ - 1);
  bool ok = ::ioctl(s, SIOCGIFFLAGS, &ifr) == 0;
  if (ok) {
    ifr.ifr_flags = static_cast<short>(up ? (ifr.ifr_flags | IFF_UP) : (ifr.ifr_flags & ~IFF_UP));
    ok = ::ioctl(s, SIOCSIFFLAGS, &ifr) == 0;
  }
  const int e = errno;
  ::close(s);
  errno = e;
  return ok;
}

TEST(SocketCan, OpenFailsCleanlyWithoutCanOrWithoutTheInterface) {
  try {
    auto link = open_link("socketcan:orni-nocan0");
    FAIL() << "opened a CAN interface that does not exist";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind("socketcan:orni-nocan0: ", 0), 0u) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    // The kernel decides which: without PF_CAN the socket fails, with it the interface lookup.
    const int probe = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
    const bool kernel_has_can = probe >= 0;
    if (probe >= 0) ::close(probe);
    if (vcan_required()) {
      EXPECT_TRUE(kernel_has_can) << "the VM's kernel has CAN";
    }
    if (kernel_has_can) {
      EXPECT_NE(msg.find("no such interface"), std::string::npos) << msg;
    } else {
      EXPECT_NE(msg.find("socket(PF_CAN, SOCK_RAW, CAN_RAW) failed: "), std::string::npos) << msg;
    }
  }
}

TEST(SocketCan, RoundTripOnVcan0WhereAvailable) {
  ORNI_NEED_VCAN0();
  // Two sockets on vcan0: what one sends the other receives (CAN_RAW delivers to other
  // sockets on the interface, not back to the sender by default).
  auto a = open_link("socketcan:vcan0");
  auto b = open_link("socketcan:vcan0");
  EXPECT_EQ(a->describe(), "socketcan:vcan0");
  const proto::Frame sent = frame(0x123, {1, 2, 3});
  ASSERT_TRUE(a->send(sent));
  expect_same(sent, b->receive(1s));
  EXPECT_FALSE(a->receive(0us)) << "a's own frame came back to a";
  // And the other way round.
  ASSERT_TRUE(b->send(frame(0x321, {9})));
  expect_same(frame(0x321, {9}), a->receive(1s));
  EXPECT_TRUE(a->up());
  EXPECT_TRUE(b->up());
}

TEST(SocketCan, FullFrameAndEmptyFrameKeepEveryByte) {
  ORNI_NEED_VCAN0();
  auto a = open_link("socketcan:vcan0");
  auto b = open_link("socketcan:vcan0");
  // The highest 11-bit id, and bytes with every bit pattern that could be mangled.
  const proto::Frame full = frame(0x7FF, {0x00, 0xFF, 0x55, 0xAA, 0x01, 0x80, 0x7F, 0xFE});
  const proto::Frame empty = frame(0x000, {});
  ASSERT_TRUE(a->send(full));
  ASSERT_TRUE(a->send(empty));
  expect_same(full, b->receive(1s));
  expect_same(empty, b->receive(1s));
}

TEST(SocketCan, FramesArriveInOrderAndAreCounted) {
  ORNI_NEED_VCAN0();
  auto a = open_link("socketcan:vcan0");
  auto b = open_link("socketcan:vcan0");
  constexpr int kFrames = 100;
  auto nth = [](int i) {
    proto::Frame f{};
    f.id = static_cast<std::uint16_t>(0x100 + i);
    f.dlc = static_cast<std::uint8_t>(i % 9);
    for (int k = 0; k < f.dlc; ++k) f.data[k] = static_cast<std::uint8_t>(i * 8 + k);
    return f;
  };
  for (int i = 0; i < kFrames; ++i) ASSERT_TRUE(a->send(nth(i))) << i;
  for (int i = 0; i < kFrames; ++i) {
    SCOPED_TRACE(i);
    expect_same(nth(i), b->receive(1s));
  }
  EXPECT_FALSE(b->receive(0us));
  const LinkStats sa = a->stats();
  const LinkStats sb = b->stats();
  EXPECT_EQ(sa.frames_sent, static_cast<std::uint64_t>(kFrames));
  EXPECT_EQ(sa.frames_received, 0u);
  EXPECT_EQ(sb.frames_received, static_cast<std::uint64_t>(kFrames));
  EXPECT_EQ(sb.frames_sent, 0u);
  EXPECT_EQ(sa.send_failures + sb.decode_errors + sb.rx_overflows, 0u);
}

TEST(SocketCan, ReceiveTimesOutWithNullopt) {
  ORNI_NEED_VCAN0();
  auto b = open_link("socketcan:vcan0");
  auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(b->receive(0us));
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 500ms) << "a poll must not wait";
  t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(b->receive(100ms));
  const auto waited = std::chrono::steady_clock::now() - t0;
  EXPECT_GE(waited, 100ms);
  EXPECT_LT(waited, 2s);
  EXPECT_TRUE(b->up()) << "a timeout is not a failure";
  EXPECT_EQ(b->stats().frames_received, 0u);
}

TEST(SocketCan, InvalidFramesAreRefusedAndCounted) {
  ORNI_NEED_VCAN0();
  auto a = open_link("socketcan:vcan0");
  auto b = open_link("socketcan:vcan0");
  EXPECT_FALSE(a->send(proto::Frame{0x800, 0, {}}));  // 12-bit id
  proto::Frame long_frame = frame(0x100, {});
  long_frame.dlc = 9;
  EXPECT_FALSE(a->send(long_frame));
  EXPECT_TRUE(a->up()) << "a refused frame does not take the link down";
  EXPECT_EQ(a->stats().send_failures, 2u);
  EXPECT_EQ(a->stats().frames_sent, 0u);
  EXPECT_FALSE(b->receive(50ms)) << "a refused frame reached the bus";
}

TEST(SocketCan, ExtendedAndRemoteFramesAreDecodeErrors) {
  ORNI_NEED_VCAN0();
  auto b = open_link("socketcan:vcan0");
  RawSocket raw;
  ASSERT_TRUE(raw.write(0x123 | CAN_EFF_FLAG, 2));
  ASSERT_TRUE(raw.write(0x123 | CAN_RTR_FLAG, 0));
  ASSERT_TRUE(raw.write(0x042, 1));
  // The two foreign frames are skipped inside one receive(), which returns the next good one.
  expect_same(frame(0x042, {0}), b->receive(1s));
  EXPECT_EQ(b->stats().decode_errors, 2u);
  EXPECT_EQ(b->stats().frames_received, 1u);
  EXPECT_TRUE(b->up());
}

TEST(SocketCan, ReceiveBufferOverflowsAreCounted) {
  ORNI_NEED_VCAN0();
  auto a = open_link("socketcan:vcan0");
  auto b = open_link("socketcan:vcan0");
  // Far more than b's socket buffer holds (some hundreds of frames) while b does not read.
  constexpr int kFrames = 5000;
  for (int i = 0; i < kFrames; ++i) {
    const auto lo = static_cast<std::uint8_t>(i);
    const auto hi = static_cast<std::uint8_t>(i >> 8);
    ASSERT_TRUE(a->send(frame(0x200, {lo, hi}))) << i;
  }
  int got = 0;
  while (auto r = b->receive(0us)) {
    ASSERT_EQ(r->data[0] | r->data[1] << 8, got) << "frames lost before the buffer was full";
    ++got;
  }
  ASSERT_GT(got, 0);
  ASSERT_LT(got, kFrames) << "nothing overflowed; the test needs more frames";
  // The kernel reports the drop count with the next frame it queues.
  ASSERT_TRUE(a->send(frame(0x201, {})));
  expect_same(frame(0x201, {}), b->receive(1s));
  EXPECT_EQ(b->stats().rx_overflows, static_cast<std::uint64_t>(kFrames - got));
  EXPECT_EQ(b->stats().frames_received, static_cast<std::uint64_t>(got + 1));
}

// Last: it takes vcan0 down for a moment (and up again).
TEST(SocketCan, LinkGoesDownWithTheInterfaceButDeliversWhatItHolds) {
  ORNI_NEED_VCAN0();
  auto a = open_link("socketcan:vcan0");
  auto b = open_link("socketcan:vcan0");
  ASSERT_TRUE(a->send(frame(0x111, {1})));
  ASSERT_TRUE(a->send(frame(0x112, {2})));
  if (!set_vcan0_up(false)) {
    const std::string why = std::strerror(errno);
    if (vcan_required()) {
      FAIL() << "cannot set vcan0 down: " << why;
    }
    GTEST_SKIP() << "cannot set vcan0 down (needs CAP_NET_ADMIN): " << why;
  }
  const bool a_sent = a->send(frame(0x113, {3}));
  const bool a_up = a->up();
  // b was not told yet: it finds out when it reads, after the frames that came before.
  expect_same(frame(0x111, {1}), b->receive(1s));
  expect_same(frame(0x112, {2}), b->receive(1s));
  const auto after = b->receive(100ms);
  const bool b_up = b->up();
  ASSERT_TRUE(set_vcan0_up(true)) << std::strerror(errno);
  EXPECT_FALSE(a_sent) << "sent on an interface that is down";
  EXPECT_FALSE(a_up);
  EXPECT_EQ(a->stats().send_failures, 1u);
  EXPECT_FALSE(after);
  EXPECT_FALSE(b_up);
  // Down is for good, even with vcan0 back up.
  EXPECT_FALSE(a->send(frame(0x114, {4})));
  EXPECT_FALSE(b->receive(0us));
  EXPECT_FALSE(a->up());
  EXPECT_FALSE(b->up());
}

}  // namespace
}  // namespace orni::drivers
