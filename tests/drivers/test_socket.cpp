// tcp: and unix: links against a listening socket the test holds (the rig's side, as QEMU's
// `-chardev socket,server=on` would be), speaking COBS packets by hand with protocols/framing.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "drivers/link.hpp"
#include "frames.hpp"
#include "protocols/framing.hpp"

namespace orni::drivers {
namespace {

using namespace std::chrono_literals;

using testing::frame;
using testing::packet;

// A listening socket (TCP on 127.0.0.1, an ephemeral port, or a Unix socket in a fresh
// directory) and the one connection it accepts.
class Server {
 public:
  static Server tcp() {
    Server s;
    s.listen_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    if (::bind(s.listen_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error("bind");
    socklen_t len = sizeof a;
    ::getsockname(s.listen_, reinterpret_cast<sockaddr*>(&a), &len);
    s.port_ = ntohs(a.sin_port);
    if (::listen(s.listen_, 1) != 0) throw std::runtime_error("listen");
    return s;
  }
  static Server unix_socket() {
    Server s;
    char dir[] = "/tmp/orni-sock-XXXXXX";
    if (::mkdtemp(dir) == nullptr) throw std::runtime_error("mkdtemp");
    s.dir_ = dir;
    s.path_ = s.dir_ + "/rig.sock";
    s.listen_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::strncpy(a.sun_path, s.path_.c_str(), sizeof a.sun_path - 1);
    if (::bind(s.listen_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0)
      throw std::runtime_error("bind");
    if (::listen(s.listen_, 1) != 0) throw std::runtime_error("listen");
    return s;
  }
  Server(Server&& o) noexcept
      : listen_(o.listen_), conn_(o.conn_), port_(o.port_), dir_(o.dir_), path_(o.path_) {
    o.listen_ = o.conn_ = -1;
    o.dir_.clear();
    o.path_.clear();
  }
  ~Server() {
    if (conn_ >= 0) ::close(conn_);
    if (listen_ >= 0) ::close(listen_);
    if (!path_.empty()) ::unlink(path_.c_str());
    if (!dir_.empty()) ::rmdir(dir_.c_str());
  }
  std::string spec() const {
    return path_.empty() ? "tcp:127.0.0.1:" + std::to_string(port_) : "unix:" + path_;
  }
  void accept() {
    conn_ = ::accept4(listen_, nullptr, nullptr, SOCK_CLOEXEC);
    ASSERT_GE(conn_, 0);
  }
  void write_bytes(const std::vector<std::uint8_t>& b) {
    ASSERT_EQ(::write(conn_, b.data(), b.size()), static_cast<ssize_t>(b.size()));
  }
  // Bytes up to and including `end`, or what came before the timeout.
  std::vector<std::uint8_t> read_until(std::uint8_t end, std::chrono::milliseconds timeout) {
    std::vector<std::uint8_t> out;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{conn_, POLLIN, 0};
      if (::poll(&p, 1, 10) <= 0) continue;
      std::uint8_t c;
      if (::read(conn_, &c, 1) != 1) break;
      out.push_back(c);
      if (c == end) break;
    }
    return out;
  }
  void close_connection() {
    ::close(conn_);
    conn_ = -1;
  }

 private:
  Server() = default;
  int listen_ = -1;
  int conn_ = -1;
  std::uint16_t port_ = 0;
  std::string dir_;
  std::string path_;
};

class SocketLink : public ::testing::TestWithParam<bool> {  // true: unix, false: tcp
 protected:
  Server server = GetParam() ? Server::unix_socket() : Server::tcp();
  std::unique_ptr<Link> open() {
    auto link = open_link(server.spec());
    server.accept();
    EXPECT_EQ(server.read_until(0x00, 2s), std::vector<std::uint8_t>{0x00}) << "the lone delimiter";
    return link;
  }
};

TEST_P(SocketLink, FramesBothWaysAndGarbageIsCounted) {
  auto link = open();
  EXPECT_EQ(link->describe(), server.spec());
  EXPECT_TRUE(link->up());
  for (std::uint8_t dlc = 0; dlc <= 8; ++dlc) {
    const proto::Frame f = frame(static_cast<std::uint16_t>(0x700 + dlc), dlc, dlc);
    ASSERT_TRUE(link->send(f));
    EXPECT_EQ(server.read_until(0x00, 2s), packet(f)) << "dlc " << int(dlc);
  }
  std::vector<std::uint8_t> wire;
  for (int i = 0; i < 100; ++i) {
    const auto p = packet(frame(static_cast<std::uint16_t>(i), static_cast<std::uint8_t>(i % 9),
                                static_cast<std::uint8_t>(i)));
    wire.insert(wire.end(), p.begin(), p.end());
    if (i == 50) wire.insert(wire.end(), {0x55, 0x66, 0x77, 0x00});  // a bad CRC
  }
  server.write_bytes(wire);
  for (int i = 0; i < 100; ++i) {
    auto r = link->receive(2s);
    ASSERT_TRUE(r) << i;
    EXPECT_EQ(r->id, i);
    EXPECT_EQ(r->dlc, i % 9);
  }
  const LinkStats s = link->stats();
  EXPECT_EQ(s.frames_sent, 9u);
  EXPECT_EQ(s.frames_received, 100u);
  EXPECT_EQ(s.decode_errors, 1u);
  EXPECT_EQ(s.bytes_received, wire.size());
}

TEST_P(SocketLink, RawBytesGoOutAsTheyAre) {
  auto link = open();
  const std::vector<std::uint8_t> raw = {0x09, 0x01, 0x02, 0x00};
  ASSERT_TRUE(link->send_bytes(raw.data(), raw.size()));
  EXPECT_EQ(server.read_until(0x00, 2s), raw);
  EXPECT_EQ(link->stats().bytes_sent, 1u + raw.size());
  EXPECT_EQ(link->stats().frames_sent, 0u);
}

TEST_P(SocketLink, ThePeerClosingTakesTheLinkDown) {
  auto link = open();
  server.write_bytes(packet(frame(0x55, 1, 9)));
  ASSERT_TRUE(link->receive(2s));
  server.close_connection();
  const auto deadline = std::chrono::steady_clock::now() + 2s;
  while (link->up() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(5ms);
  EXPECT_FALSE(link->up());
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(link->receive(5s));  // at once when down and empty
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1s);
  EXPECT_FALSE(link->send(frame(0x55, 1, 9)));
  EXPECT_FALSE(link->send_bytes(nullptr, 0));
}

INSTANTIATE_TEST_SUITE_P(Kinds, SocketLink, ::testing::Values(false, true),
                         [](const ::testing::TestParamInfo<bool>& i) {
                           return i.param ? "unix" : "tcp";
                         });

TEST(SocketLinkOpen, NobodyListeningFailsWithTheOsReason) {
  Server s = Server::unix_socket();
  const std::string spec = s.spec() + ".absent";
  try {
    open_link(spec);
    FAIL() << "connected to nothing";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(spec), std::string::npos) << m;
    EXPECT_NE(m.find("No such file"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
  // A TCP port nobody listens on: take one, then close it.
  std::string tcp_spec;
  {
    Server t = Server::tcp();
    tcp_spec = t.spec();
  }
  try {
    open_link(tcp_spec);
    FAIL() << "connected to nothing";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("Connection refused"), std::string::npos) << m;
  }
}

TEST(SocketLinkOpen, LinksWithoutBytesRefuseRawBytes) {
  auto link = open_link("loopback");
  const std::uint8_t b[1] = {0};
  EXPECT_FALSE(link->send_bytes(b, 1));
}

}  // namespace
}  // namespace orni::drivers
