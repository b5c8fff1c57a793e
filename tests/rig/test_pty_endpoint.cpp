// rig::PtyEndpoint, the rig side of a pty link, against the host's real drivers
// (drivers::open_link), a raw terminal program, and python-can's slcan client.
#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "drivers/link.hpp"
#include "protocols/framing.hpp"
#include "rig/pty_endpoint.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// A host that opens the slave itself, raw, as a terminal program does.
class RawHost {
 public:
  explicit RawHost(const std::string& path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) throw std::runtime_error("cannot open " + path);
    termios t{};
    if (::tcgetattr(fd_, &t) != 0) throw std::runtime_error("tcgetattr " + path);
    ::cfmakeraw(&t);
    if (::tcsetattr(fd_, TCSANOW, &t) != 0) throw std::runtime_error("tcsetattr " + path);
  }
  ~RawHost() { ::close(fd_); }
  RawHost(const RawHost&) = delete;
  RawHost& operator=(const RawHost&) = delete;

  void write_text(const std::string& s) {
    std::size_t off = 0;
    const auto deadline = Clock::now() + 2s;
    while (off < s.size() && Clock::now() < deadline) {
      const ssize_t w = ::write(fd_, s.data() + off, s.size() - off);
      if (w > 0) {
        off += static_cast<std::size_t>(w);
      } else {
        pollfd p{fd_, POLLOUT, 0};
        ::poll(&p, 1, 10);
      }
    }
    if (off < s.size()) throw std::runtime_error("host: write timed out");
  }
  void write_bytes(const std::vector<std::uint8_t>& v) {
    write_text(std::string(v.begin(), v.end()));
  }

  // Reads until one of `stops` has been read (inclusive), n bytes have been read, or timeout.
  std::string read(const std::string& stops, std::size_t n, std::chrono::milliseconds timeout) {
    std::string out;
    const auto deadline = Clock::now() + timeout;
    while (out.size() < n && Clock::now() < deadline) {
      char c = 0;
      const ssize_t r = ::read(fd_, &c, 1);
      if (r == 1) {
        out.push_back(c);
        if (stops.find(c) != std::string::npos) break;
        continue;
      }
      pollfd p{fd_, POLLIN, 0};
      ::poll(&p, 1, 10);
    }
    return out;
  }
  // One SLCAN reply: up to and including '\r' or BEL.
  std::string reply(std::chrono::milliseconds timeout = 2s) {
    return read(std::string("\r\a", 2), 1000, timeout);
  }
  std::string read_n(std::size_t n, std::chrono::milliseconds timeout = 2s) {
    return read("", n, timeout);
  }
  // A command line and its reply.
  std::string ask(const std::string& line) {
    write_text(line);
    return reply();
  }

 private:
  int fd_ = -1;
};

proto::Frame numbered(std::uint32_t i) {
  proto::Frame f{};
  f.id = static_cast<std::uint16_t>(0x100 + i % 0x600);
  f.dlc = 8;
  for (int k = 0; k < 4; ++k) f.data[k] = static_cast<std::uint8_t>(i >> (8 * k));
  f.data[4] = 0x00;  // zeros inside the payload exercise COBS
  f.data[5] = 0xA5;
  f.data[6] = static_cast<std::uint8_t>(i * 7);
  f.data[7] = 0x00;
  return f;
}

std::uint32_t number_of(const proto::Frame& f) {
  return static_cast<std::uint32_t>(f.data[0]) | static_cast<std::uint32_t>(f.data[1]) << 8 |
         static_cast<std::uint32_t>(f.data[2]) << 16 | static_cast<std::uint32_t>(f.data[3]) << 24;
}

proto::Frame frame(std::uint16_t id, std::uint8_t dlc, std::uint8_t seed) {
  proto::Frame f{};
  f.id = id;
  f.dlc = dlc;
  for (std::uint8_t i = 0; i < dlc; ++i) f.data[i] = static_cast<std::uint8_t>(seed + i * 17);
  return f;
}

void expect_same(const proto::Frame& want, const std::optional<proto::Frame>& got) {
  ASSERT_TRUE(got) << "no frame; wanted id " << want.id;
  EXPECT_EQ(got->id, want.id);
  EXPECT_EQ(got->dlc, want.dlc);
  for (int i = 0; i < want.dlc; ++i) EXPECT_EQ(got->data[i], want.data[i]) << "byte " << i;
}

std::string packet(const proto::Frame& f) {
  std::uint8_t buf[proto::kMaxPacket];
  const std::size_t n = proto::encode_packet(f, buf, sizeof buf);
  return std::string(buf, buf + n);
}

template <class Pred>
bool wait_until(Pred pred, std::chrono::milliseconds timeout = 3s) {
  const auto deadline = Clock::now() + timeout;
  while (!pred()) {
    if (Clock::now() > deadline) return false;
    std::this_thread::sleep_for(2ms);
  }
  return true;
}

// A fresh path for a symlink in the temporary directory.
std::string temp_link(const std::string& name) {
  const fs::path p =
      fs::temp_directory_path() / ("orni_pty_" + std::to_string(::getpid()) + "_" + name);
  std::error_code ec;
  fs::remove(p, ec);
  return p.string();
}

// ---- cobs --------------------------------------------------------------------------------

TEST(PtyEndpointCobs, HostLinkFramesBothWaysInOrder) {
  auto ep = PtyEndpoint::open(PtyFraming::cobs);
  EXPECT_EQ(ep->host_spec(), "serial:" + ep->slave_path() + "@1000000");
  EXPECT_EQ(ep->describe(), "pty-cobs:" + ep->slave_path());
  auto host = drivers::open_link(ep->host_spec());

  std::vector<proto::Frame> down, upward;
  for (std::uint8_t i = 0; i < 200; ++i) {
    down.push_back(frame(static_cast<std::uint16_t>(0x700 + i % 0x100), i % 9, i));
    upward.push_back(
        frame(i, static_cast<std::uint8_t>((i + 4) % 9), static_cast<std::uint8_t>(~i)));
  }
  for (const auto& f : down) ASSERT_TRUE(ep->send(f));
  for (const auto& f : upward) ASSERT_TRUE(host->send(f));
  for (const auto& f : down) expect_same(f, host->receive(2s));
  for (const auto& f : upward) expect_same(f, ep->receive(2s));
  EXPECT_FALSE(ep->receive(0us));

  const drivers::LinkStats s = ep->stats();
  EXPECT_EQ(s.frames_sent, 200u);
  EXPECT_EQ(s.frames_received, 200u);
  EXPECT_EQ(s.decode_errors, 0u);  // the host's leading 0x00 is an empty packet
  EXPECT_EQ(s.tx_dropped, 0u);
  EXPECT_EQ(s.bytes_received, host->stats().bytes_sent);
  EXPECT_EQ(s.bytes_sent, host->stats().bytes_received);
  EXPECT_EQ(host->stats().decode_errors, 0u);
}

TEST(PtyEndpointCobs, GoldenPacketsAndMalformedPacketsAreCounted) {
  auto ep = PtyEndpoint::open(PtyFraming::cobs);
  RawHost host(ep->slave_path());
  // The golden packet of protocols/framing.hpp: id 0x100, dlc 2, data {0x01, 0x00}.
  const std::string golden("\x01\x04\x01\x02\x01\x03\xE9\x3A\x00", 9);
  ASSERT_TRUE(ep->send(proto::Frame{0x100, 2, {0x01, 0x00}}));
  EXPECT_EQ(host.read(std::string(1, '\0'), 100, 2s), golden);

  host.write_text(golden);
  expect_same(proto::Frame{0x100, 2, {0x01, 0x00}}, ep->receive(2s));
  host.write_bytes({0x05, 0x11, 0x22, 0x00});  // COBS points past the end
  host.write_text(std::string("\x01\x04\x01\x02\x01\x03\xE9\x3B\x00", 9));  // bad CRC
  host.write_text(packet(frame(0x042, 3, 9)));
  expect_same(frame(0x042, 3, 9), ep->receive(2s));
  EXPECT_EQ(ep->stats().decode_errors, 2u);
  EXPECT_EQ(ep->stats().frames_received, 2u);
  EXPECT_TRUE(ep->up());
}

TEST(PtyEndpointCobs, NothingIsEchoedBeforeAHostConnects) {
  auto ep = PtyEndpoint::open(PtyFraming::cobs);
  std::string want;
  for (std::uint32_t i = 0; i < 5; ++i) {
    ASSERT_TRUE(ep->send(numbered(i)));
    want += packet(numbered(i));
  }
  // A host that connects later reads exactly what the rig wrote (the pty buffered it) ...
  RawHost host(ep->slave_path());
  EXPECT_EQ(host.read_n(want.size()), want);
  host.write_text(packet(frame(0x7FF, 0, 0)));
  // ... and the rig's reader sees only what the host wrote: no echo of its own packets.
  expect_same(frame(0x7FF, 0, 0), ep->receive(2s));
  EXPECT_FALSE(ep->receive(100ms));
  EXPECT_EQ(ep->stats().bytes_received, packet(frame(0x7FF, 0, 0)).size());
  EXPECT_EQ(ep->stats().frames_received, 1u);
  EXPECT_EQ(ep->stats().decode_errors, 0u);
}

TEST(PtyEndpointCobs, HostsComeAndGoAndTheEndpointKeepsServing) {
  auto ep = PtyEndpoint::open(PtyFraming::cobs);
  {
    auto host1 = drivers::open_link(ep->host_spec());
    ASSERT_TRUE(host1->send(numbered(1)));
    expect_same(numbered(1), ep->receive(2s));
    ASSERT_TRUE(ep->send(numbered(2)));
    expect_same(numbered(2), host1->receive(2s));
  }
  // Nobody connected: the pty buffers what the rig sends, and the next host reads it first.
  ASSERT_TRUE(ep->send(numbered(3)));
  EXPECT_TRUE(ep->up());
  auto host2 = drivers::open_link(ep->host_spec());
  ASSERT_TRUE(ep->send(numbered(4)));
  expect_same(numbered(3), host2->receive(2s));
  expect_same(numbered(4), host2->receive(2s));
  EXPECT_FALSE(host2->receive(50ms));
  ASSERT_TRUE(host2->send(numbered(5)));
  expect_same(numbered(5), ep->receive(2s));
  EXPECT_EQ(ep->stats().decode_errors, 0u);
  EXPECT_EQ(host2->stats().decode_errors, 0u);
  EXPECT_TRUE(ep->up());
}

// ---- slcan -------------------------------------------------------------------------------

TEST(PtyEndpointSlcan, HostLinkOpensAndFramesTravelBothWays) {
  auto ep = PtyEndpoint::open(PtyFraming::slcan);
  EXPECT_EQ(ep->host_spec(), "slcan:" + ep->slave_path());
  EXPECT_EQ(ep->describe(), "pty-slcan:" + ep->slave_path());
  auto host = drivers::open_link(ep->host_spec());  // C, S8, O: each must get "\r"
  EXPECT_EQ(host->stats().adapter_acks, 3u);
  EXPECT_EQ(host->stats().adapter_errors, 0u);
  EXPECT_EQ(ep->stats().adapter_acks, 3u);

  std::vector<proto::Frame> down, upward;
  for (std::uint8_t i = 0; i < 100; ++i) {
    down.push_back(frame(static_cast<std::uint16_t>(0x7FF - i), i % 9, i));
    upward.push_back(frame(static_cast<std::uint16_t>(i * 3),
                           static_cast<std::uint8_t>((i + 2) % 9),
                           static_cast<std::uint8_t>(i ^ 0x5A)));
  }
  for (const auto& f : down) ASSERT_TRUE(ep->send(f));
  for (const auto& f : upward) ASSERT_TRUE(host->send(f));
  for (const auto& f : down) expect_same(f, host->receive(2s));
  for (const auto& f : upward) expect_same(f, ep->receive(2s));
  // Every frame from the host is acknowledged with "z\r".
  EXPECT_TRUE(wait_until([&] { return host->stats().adapter_acks == 3u + 100u; }))
      << host->stats().adapter_acks;
  const drivers::LinkStats s = ep->stats();
  EXPECT_EQ(s.frames_sent, 100u);
  EXPECT_EQ(s.frames_received, 100u);
  EXPECT_EQ(s.adapter_acks, 3u + 100u);
  EXPECT_EQ(s.adapter_errors, 0u);
  EXPECT_EQ(s.decode_errors, 0u);
  EXPECT_EQ(s.tx_dropped, 0u);
  EXPECT_EQ(host->stats().decode_errors, 0u);
}

TEST(PtyEndpointSlcan, PythonCanOpenSequenceLeavesTheChannelOpen) {
  auto ep = PtyEndpoint::open(PtyFraming::slcan);
  RawHost host(ep->slave_path());
  host.write_text("C\rS6\rO\rO\r");
  EXPECT_EQ(host.read_n(4), std::string("\r\r\r\a"));  // the second O is refused, as by a CANUSB

  EXPECT_EQ(host.ask("t1233112233\r"), "z\r");
  expect_same(proto::Frame{0x123, 3, {0x11, 0x22, 0x33}}, ep->receive(2s));
  ASSERT_TRUE(ep->send(proto::Frame{0x00A, 8, {0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 0xFF}}));
  EXPECT_EQ(host.read("\r", 100, 2s), "t00A8DEADBEEF000102FF\r");
  ASSERT_TRUE(ep->send(proto::Frame{0x7FF, 0, {}}));
  EXPECT_EQ(host.read("\r", 100, 2s), "t7FF0\r");

  const drivers::LinkStats s = ep->stats();
  EXPECT_EQ(s.adapter_acks, 4u);  // C S6 O, z
  EXPECT_EQ(s.adapter_errors, 1u);
  EXPECT_EQ(s.frames_sent, 2u);
  EXPECT_EQ(s.bytes_sent, 4u + 2u + 22u + 6u);
}

TEST(PtyEndpointSlcan, CommandTableClosedOpenAndListenOnly) {
  auto ep = PtyEndpoint::open(PtyFraming::slcan);
  RawHost host(ep->slave_path());
  std::uint64_t acks = 0, bels = 0;
  auto check = [&](const std::string& line, const std::string& want) {
    EXPECT_EQ(host.ask(line), want) << "command " << line.substr(0, 20);
    ++(want == "\a" ? bels : acks);
  };

  // Closed (the state at open).
  check("V\r", "V1013\r");
  check("v\r", "vSTM32\r");
  check("N\r", "NORNI\r");
  check("F\r", "F00\r");
  check("Z0\r", "\r");
  check("Z1\r", "\a");     // timestamps not supported
  check("t1230\r", "\a");  // a closed channel takes no frames
  check("S9\r", "\a");
  check("S4\r", "\r");
  check("C\r", "\r");  // already closed: still "\r"
  // The rig's frames are not forwarded while closed: the next thing on the wire is the reply.
  ASSERT_TRUE(ep->send(proto::Frame{0x321, 1, {0xAB}}));
  EXPECT_EQ(ep->stats().tx_dropped, 1u);
  check("V\r", "V1013\r");

  // Listen-only: the rig's frames are forwarded, the host's are refused.
  check("L\r", "\r");
  check("t1230\r", "\a");
  check("O\r", "\a");
  ASSERT_TRUE(ep->send(proto::Frame{0x321, 1, {0xAB}}));
  EXPECT_EQ(host.read("\r", 100, 2s), "t3211AB\r");
  check("C\r", "\r");

  // Open.
  check("O\r", "\r");
  check("S8\r", "\a");  // no bitrate change while open
  check("L\r", "\a");
  check("O\r", "\a");
  check("t1230\r", "z\r");
  expect_same(proto::Frame{0x123, 0, {}}, ep->receive(2s));
  EXPECT_EQ(ep->stats().decode_errors, 0u);

  // Refused lines: outside the rig protocol, malformed, unknown, over-long.
  check("T123456780\r", "\a");
  check("r1230\r", "\a");
  check("R123456780\r", "\a");
  check("s031C\r", "\a");
  check("Cx\r", "\a");
  EXPECT_EQ(ep->stats().decode_errors, 0u);   // well-formed commands, just refused
  check("t12G0\r", "\a");                     // bad hex
  check("t1231\r", "\a");                     // data missing
  check("t8000\r", "\a");                     // id above 0x7FF
  check("xyz\r", "\a");                       // not a command
  check(std::string(100, 't') + "\r", "\a");  // over-long: one BEL for the whole line
  EXPECT_EQ(ep->stats().decode_errors, 5u);

  // Empty lines get no reply; '\n' also ends a line ("\r\n" is one line end).
  check("\r\r\nV\r\n", "V1013\r");
  check("N\n", "NORNI\r");
  check("\n\nt3210\r", "z\r");
  expect_same(proto::Frame{0x321, 0, {}}, ep->receive(2s));
  EXPECT_EQ(host.read_n(1, 100ms), "");  // nothing more was replied

  const drivers::LinkStats s = ep->stats();
  EXPECT_EQ(s.adapter_acks, acks);
  EXPECT_EQ(s.adapter_errors, bels);
  EXPECT_EQ(s.frames_received, 2u);
  EXPECT_EQ(s.frames_sent, 1u);
  EXPECT_EQ(s.tx_dropped, 1u);
  EXPECT_TRUE(ep->up());
}

TEST(PtyEndpointSlcan, HostsComeAndGoAndTheChannelStaysOpen) {
  auto ep = PtyEndpoint::open(PtyFraming::slcan);
  {
    auto host1 = drivers::open_link(ep->host_spec());
    ASSERT_TRUE(ep->send(numbered(1)));
    expect_same(numbered(1), host1->receive(2s));
  }
  // The adapter's channel is still open: this frame waits in the pty for the next host, which
  // receives it while it runs its own C, S8, O.
  ASSERT_TRUE(ep->send(numbered(2)));
  auto host2 = drivers::open_link(ep->host_spec());
  EXPECT_EQ(host2->stats().adapter_errors, 0u);
  ASSERT_TRUE(ep->send(numbered(3)));
  expect_same(numbered(2), host2->receive(2s));
  expect_same(numbered(3), host2->receive(2s));
  ASSERT_TRUE(host2->send(numbered(4)));
  expect_same(numbered(4), ep->receive(2s));
  EXPECT_EQ(ep->stats().adapter_acks, 3u + 3u + 1u);
  EXPECT_EQ(ep->stats().decode_errors, 0u);
  EXPECT_EQ(host2->stats().decode_errors, 0u);
}

// python-can 4.1's slcan client (Debian python3-can), when installed.
TEST(PtyEndpointSlcan, PythonCanClientExchangesFrames) {
  if (std::system("/usr/bin/python3 -c 'import can, serial' >/dev/null 2>&1") != 0) {
    GTEST_SKIP() << "python3-can not installed";
  }
  auto ep = PtyEndpoint::open(PtyFraming::slcan);
  const std::string cmd =
      std::string("/usr/bin/python3 ") + ORNI_PYTHON_CAN_PEER + " " + ep->slave_path() + " 2>&1";
  FILE* peer = ::popen(cmd.c_str(), "r");
  ASSERT_NE(peer, nullptr);
  auto output = std::async(std::launch::async, [peer] {
    std::string out;
    char buf[256];
    while (std::fgets(buf, sizeof buf, peer) != nullptr) out += buf;
    return std::make_pair(out, ::pclose(peer));
  });
  expect_same(proto::Frame{0x123, 3, {0x11, 0x22, 0x33}}, ep->receive(20s));
  // The channel is open now (python-can sent C, S6, O, O before its frame).
  ASSERT_TRUE(ep->send(proto::Frame{0x321, 2, {0xBE, 0xEF}}));
  ASSERT_EQ(output.wait_for(20s), std::future_status::ready);
  const auto [out, status] = output.get();
  EXPECT_EQ(status, 0) << out;
  EXPECT_EQ(out, "sent\nrecv 321 2 BEEF\n");
  // C S6 O t-ack shutdown-C acknowledged; the second O refused.
  EXPECT_TRUE(wait_until([&] { return ep->stats().adapter_acks == 5u; }))
      << ep->stats().adapter_acks;
  EXPECT_EQ(ep->stats().adapter_errors, 1u);
  EXPECT_EQ(ep->stats().decode_errors, 0u);
}

// ---- both framings -----------------------------------------------------------------------

class PtyEndpointBoth : public ::testing::TestWithParam<PtyFraming> {};

std::string framing_name(const ::testing::TestParamInfo<PtyFraming>& info) {
  return info.param == PtyFraming::cobs ? "cobs" : "slcan";
}

TEST_P(PtyEndpointBoth, SymlinkPointsToTheSlaveAndIsRemovedOnDestruction) {
  const std::string link = temp_link(framing_name({GetParam(), 0}) + "_link");
  std::string slave;
  {
    auto ep = PtyEndpoint::open(GetParam(), link);
    slave = ep->slave_path();
    ASSERT_TRUE(fs::is_symlink(fs::symlink_status(link)));
    EXPECT_EQ(fs::read_symlink(link).string(), slave);
    EXPECT_EQ(ep->host_spec(),
              GetParam() == PtyFraming::cobs ? "serial:" + link + "@1000000" : "slcan:" + link);
    EXPECT_NE(ep->describe().find(" as " + link), std::string::npos) << ep->describe();
    auto host = drivers::open_link(ep->host_spec());  // through the symlink
    ASSERT_TRUE(host->send(numbered(7)));
    expect_same(numbered(7), ep->receive(2s));
    ASSERT_TRUE(ep->send(numbered(8)));
    expect_same(numbered(8), host->receive(2s));
  }
  EXPECT_FALSE(fs::exists(fs::symlink_status(link)));
  EXPECT_FALSE(fs::exists(slave));  // the pty is gone too
}

// A symlink already at the path is never taken over: after a SIGKILL it names a pty that is
// gone or, once the number is reused, another program's or another rig's pty; a host opening
// the old path would reach that one. Refused whole: the link is left as it was.
TEST_P(PtyEndpointBoth, AStaleOrTakenSymlinkIsRefusedAndLeftAsItWas) {
  const std::string link = temp_link(framing_name({GetParam(), 0}) + "_stale");
  fs::create_symlink("/dev/pts/orni-no-such-pty", link);  // left by a killed run
  EXPECT_THROW(PtyEndpoint::open(GetParam(), link), std::runtime_error);
  ASSERT_TRUE(fs::is_symlink(fs::symlink_status(link)));
  EXPECT_EQ(fs::read_symlink(link).string(), "/dev/pts/orni-no-such-pty");
  fs::remove(link);
  // A live rig's link: a second rig cannot take it; the first keeps it and removes it.
  auto first = PtyEndpoint::open(GetParam(), link);
  EXPECT_THROW(PtyEndpoint::open(GetParam(), link), std::runtime_error);
  EXPECT_EQ(fs::read_symlink(link).string(), first->slave_path());
  first.reset();
  EXPECT_FALSE(fs::exists(fs::symlink_status(link)));
}

TEST_P(PtyEndpointBoth, RefusesToReplaceSomethingThatIsNotASymlink) {
  const std::string path = temp_link(framing_name({GetParam(), 0}) + "_file");
  std::ofstream(path) << "keep me\n";
  EXPECT_THROW(PtyEndpoint::open(GetParam(), path), std::runtime_error);
  ASSERT_TRUE(fs::is_regular_file(fs::symlink_status(path)));
  EXPECT_EQ(fs::file_size(path), 8u);
  fs::remove(path);
}

TEST_P(PtyEndpointBoth, CutTakesTheHostLinkDown) {
  const std::string link = temp_link(framing_name({GetParam(), 0}) + "_cut");
  auto ep = PtyEndpoint::open(GetParam(), link);
  const std::string slave = ep->slave_path();
  auto host = drivers::open_link(ep->host_spec());
  ASSERT_TRUE(ep->send(numbered(1)));
  expect_same(numbered(1), host->receive(2s));
  ASSERT_TRUE(host->send(numbered(2)));  // queued at the rig, not yet received

  ASSERT_TRUE(wait_until([&] { return ep->stats().frames_received == 1u; }));
  ep->cut();
  EXPECT_FALSE(ep->up());
  EXPECT_TRUE(wait_until([&] { return !host->up(); }, 5s)) << "host link still up after cut";
  EXPECT_FALSE(host->send(numbered(3)));
  EXPECT_FALSE(ep->send(numbered(4)));
  EXPECT_EQ(ep->stats().send_failures, 1u);
  expect_same(numbered(2), ep->receive(0us));  // what was queued is still there
  const auto t0 = Clock::now();
  EXPECT_FALSE(ep->receive(5s));  // at once: the link is down
  EXPECT_LT(Clock::now() - t0, 1s);
  ep->cut();  // idempotent
  EXPECT_FALSE(fs::exists(slave));
  EXPECT_FALSE(fs::exists(fs::symlink_status(link)));  // removed with the pty it named
  EXPECT_THROW(drivers::open_link(ep->host_spec()), std::runtime_error);
}

// With nobody reading, sends are dropped (tx_dropped), never block, and never leave a broken
// packet or line: a host that connects afterwards decodes every frame the pty took, in order.
TEST_P(PtyEndpointBoth, NobodyReadingDropsInsteadOfBlocking) {
  auto ep = PtyEndpoint::open(GetParam());
  if (GetParam() == PtyFraming::slcan) {
    RawHost opener(ep->slave_path());
    ASSERT_EQ(opener.ask("O\r"), "\r");
  }  // and goes away without reading anything more
  constexpr std::uint32_t kSends = 20000;
  auto sender = std::async(std::launch::async, [&] {
    bool all = true;
    for (std::uint32_t i = 0; i < kSends; ++i) all = ep->send(numbered(i)) && all;
    return all;
  });
  if (sender.wait_for(30s) != std::future_status::ready) {
    // A blocked send() cannot be recovered from: report and stop here rather than hang.
    ADD_FAILURE() << "send() blocked with nobody reading";
    std::fflush(stdout);
    std::_Exit(1);
  }
  EXPECT_TRUE(sender.get());
  const drivers::LinkStats s = ep->stats();
  EXPECT_EQ(s.frames_sent + s.tx_dropped, kSends);
  EXPECT_GT(s.tx_dropped, kSends / 2);
  EXPECT_GT(s.frames_sent, 100u) << "the pty buffers a few KiB";
  EXPECT_EQ(s.send_failures, 0u);
  EXPECT_TRUE(ep->up());

  auto host = drivers::open_link(ep->host_spec());
  std::uint64_t got = 0;
  std::int64_t last = -1;
  while (got < s.frames_sent) {
    const auto f = host->receive(3s);
    if (!f) break;
    EXPECT_GT(static_cast<std::int64_t>(number_of(*f)), last);
    last = number_of(*f);
    ++got;
  }
  EXPECT_EQ(got, s.frames_sent);
  EXPECT_FALSE(host->receive(100ms));
  EXPECT_EQ(host->stats().decode_errors, 0u);
  // And the link still works both ways.
  ASSERT_TRUE(ep->send(numbered(kSends)));
  expect_same(numbered(kSends), host->receive(2s));
  ASSERT_TRUE(host->send(numbered(1)));
  expect_same(numbered(1), ep->receive(2s));
}

INSTANTIATE_TEST_SUITE_P(Framings, PtyEndpointBoth,
                         ::testing::Values(PtyFraming::cobs, PtyFraming::slcan), framing_name);

}  // namespace
}  // namespace orni::rig
