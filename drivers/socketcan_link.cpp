// socketcan:IFNAME — a raw CAN socket (PF_CAN, SOCK_RAW, CAN_RAW) bound to one interface.
// Standard 11-bit data frames only: extended, remote and error frames are counted as decode
// errors and dropped. receive() polls the socket itself (no reader thread).
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <stdexcept>

#include "drivers/links_impl.hpp"

namespace orni::drivers::detail {
namespace {

std::string errno_text(int e) { return std::strerror(e); }

class SocketCanLink final : public Link {
 public:
  explicit SocketCanLink(const std::string& ifname) : name_("socketcan:" + ifname) {
    fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
    if (fd_ < 0) {
      throw std::runtime_error(name_ + ": socket(PF_CAN, SOCK_RAW, CAN_RAW) failed: " +
                               errno_text(errno) + " (no CAN support in this kernel?)");
    }
    const unsigned index = ::if_nametoindex(ifname.c_str());
    if (index == 0) {
      const int e = errno;
      ::close(fd_);
      throw std::runtime_error(name_ + ": no such interface: " + errno_text(e));
    }
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = static_cast<int>(index);
    if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      const int e = errno;
      ::close(fd_);
      throw std::runtime_error(name_ + ": bind failed: " + errno_text(e));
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
    ssize_t n;
    do {
      n = ::write(fd_, &cf, sizeof cf);
      if (n < 0 && errno == ENOBUFS) {
        // Transmit queue full: wait for room rather than fail the link.
        pollfd p{fd_, POLLOUT, 0};
        ::poll(&p, 1, 10);
      }
    } while (n < 0 && (errno == EINTR || errno == ENOBUFS));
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
    while (up_.load()) {
      const auto left = std::chrono::duration_cast<std::chrono::microseconds>(
          deadline - std::chrono::steady_clock::now());
      // Round up so a short timeout still waits; poll takes milliseconds.
      const int ms = left.count() <= 0 ? 0 : static_cast<int>((left.count() + 999) / 1000);
      pollfd p{fd_, POLLIN, 0};
      const int r = ::poll(&p, 1, ms);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0 || (p.revents & (POLLERR | POLLHUP | POLLNVAL))) {
        up_.store(false);
        return std::nullopt;
      }
      if (r == 0) return std::nullopt;
      can_frame cf{};
      const ssize_t n = ::read(fd_, &cf, sizeof cf);
      if (n < 0 && (errno == EINTR || errno == EAGAIN)) continue;
      if (n != static_cast<ssize_t>(sizeof cf)) {
        up_.store(false);
        return std::nullopt;
      }
      std::lock_guard lock(mu_);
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
    return std::nullopt;
  }

  LinkStats stats() const override {
    std::lock_guard lock(mu_);
    return stats_;
  }
  std::string describe() const override { return name_; }
  bool up() const override { return up_.load(); }

 private:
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
