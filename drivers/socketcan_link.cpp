// socketcan:IFNAME — a raw CAN socket (PF_CAN, SOCK_RAW, CAN_RAW) bound to one interface.
// Standard 11-bit data frames only: extended, remote and error frames are counted as decode
// errors and dropped. receive() polls the socket itself (no reader thread), so the socket's
// receive buffer is the receive queue: frames the kernel drops when it is full are counted in
// rx_overflows (SO_RXQ_OVFL).
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <climits>
#include <cstring>
#include <mutex>
#include <stdexcept>
#include <thread>

#include "drivers/links_impl.hpp"

namespace orni::drivers::detail {
namespace {

std::string errno_text(int e) { return std::strerror(e); }

// How long send() waits for room in a full transmit queue before it gives the link up. A
// healthy bus drains the queue (10 frames by default) in about 10 ms even at 125 kbit/s; a
// queue that stays full means no node acknowledges (the rig is unplugged, or bus-off).
constexpr std::chrono::milliseconds kTxStallLimit{1000};

class SocketCanLink final : public Link {
 public:
  explicit SocketCanLink(const std::string& ifname) : name_("socketcan:" + ifname) {
    fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
    if (fd_ < 0) {
      throw std::runtime_error(name_ + ": socket(PF_CAN, SOCK_RAW, CAN_RAW) failed: " +
                               errno_text(errno) + " (no CAN support in this kernel?)");
    }
    const unsigned index = ::if_nametoindex(ifname.c_str());
    if (index == 0) fail_open("no such interface: " + errno_text(errno));
    // Ask for the socket's drop count with every frame (an ancillary message).
    const int on = 1;
    if (::setsockopt(fd_, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof on) != 0) {
      fail_open("setsockopt(SO_RXQ_OVFL) failed: " + errno_text(errno));
    }
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = static_cast<int>(index);
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      fail_open("bind failed: " + errno_text(errno));
    }
  }
  ~SocketCanLink() override { ::close(fd_); }
  SocketCanLink(const SocketCanLink&) = delete;
  SocketCanLink& operator=(const SocketCanLink&) = delete;

  bool send(const proto::Frame& f) override {
    if (!up_.load() || f.id > 0x7FF || f.dlc > 8) {
      std::lock_guard lock(mu_);
      ++stats_.send_failures;
      return false;
    }
    can_frame cf{};
    cf.can_id = f.id;
    cf.can_dlc = f.dlc;
    std::memcpy(cf.data, f.data, f.dlc);
    const auto give_up = std::chrono::steady_clock::now() + kTxStallLimit;
    ssize_t n;
    while ((n = ::write(fd_, &cf, sizeof cf)) < 0) {
      if (errno == EINTR) continue;
      // ENOBUFS: the interface's transmit queue is full. poll() cannot wait for room there
      // (POLLOUT is about the socket's buffer, which has room), so retry after a short sleep,
      // for a bounded time: on a bus where nobody acknowledges, the queue never drains.
      if (errno != ENOBUFS || std::chrono::steady_clock::now() >= give_up) break;
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    std::lock_guard lock(mu_);
    if (n != static_cast<ssize_t>(sizeof cf)) {
      ++stats_.send_failures;
      up_.store(false);
      return false;
    }
    ++stats_.frames_sent;
    return true;
  }

  std::optional<proto::Frame> receive(std::chrono::microseconds timeout) override {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      // Once down, only what the socket still holds is delivered: poll without waiting.
      int ms = 0;
      if (up_.load()) {
        const auto left = std::chrono::duration_cast<std::chrono::microseconds>(
            deadline - std::chrono::steady_clock::now());
        // Round up so a short timeout still waits; poll takes an int of milliseconds.
        ms = left.count() <= 0
                 ? 0
                 : static_cast<int>(std::min<std::int64_t>((left.count() + 999) / 1000, INT_MAX));
      }
      pollfd p{fd_, POLLIN, 0};
      const int r = ::poll(&p, 1, ms);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) {
        up_.store(false);
        return std::nullopt;
      }
      if (r == 0) {
        // A timeout beyond INT_MAX ms is waited for in several polls.
        if (ms == 0 || std::chrono::steady_clock::now() >= deadline) return std::nullopt;
        continue;
      }
      if ((p.revents & (POLLIN | POLLERR)) == 0) {  // POLLHUP or POLLNVAL alone
        up_.store(false);
        return std::nullopt;
      }
      // With POLLERR, the read returns the pending error (the interface went down: ENETDOWN,
      // or went away: ENODEV) and clears it; frames that arrived before it are read after.
      can_frame cf{};
      std::uint32_t drops = 0;
      const ssize_t n = read_frame(cf, drops);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && errno == EAGAIN) {
        if (!up_.load()) return std::nullopt;
        continue;
      }
      if (n != static_cast<ssize_t>(sizeof cf)) {
        up_.store(false);
        continue;  // deliver what is still queued, then nullopt
      }
      std::lock_guard lock(mu_);
      // SO_RXQ_OVFL is the socket's count of drops since it was opened, not an increment.
      stats_.rx_overflows = std::max<std::uint64_t>(stats_.rx_overflows, drops);
      if ((cf.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0 || cf.can_dlc > 8) {
        ++stats_.decode_errors;
        continue;
      }
      proto::Frame f{};
      f.id = static_cast<std::uint16_t>(cf.can_id & CAN_SFF_MASK);
      f.dlc = cf.can_dlc;
      std::memcpy(f.data, cf.data, f.dlc);
      ++stats_.frames_received;
      return f;
    }
  }

  LinkStats stats() const override {
    std::lock_guard lock(mu_);
    return stats_;
  }
  std::string describe() const override { return name_; }
  bool up() const override { return up_.load(); }

 private:
  [[noreturn]] void fail_open(const std::string& what) {
    ::close(fd_);
    throw std::runtime_error(name_ + ": " + what);
  }

  // One frame, without blocking, and the socket's drop count that came with it (unchanged when
  // the kernel sent none). Returns what recvmsg returns.
  ssize_t read_frame(can_frame& cf, std::uint32_t& drops) {
    iovec iov{&cf, sizeof cf};
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(std::uint32_t))];
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
    if (n < 0) return n;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL) {
        std::memcpy(&drops, CMSG_DATA(c), sizeof drops);
      }
    }
    return n;
  }

  std::string name_;
  int fd_ = -1;
  std::atomic<bool> up_{true};
  mutable std::mutex mu_;
  LinkStats stats_{};
};

}  // namespace

std::unique_ptr<Link> open_socketcan(const std::string& ifname) {
  return std::make_unique<SocketCanLink>(ifname);
}

}  // namespace orni::drivers::detail
