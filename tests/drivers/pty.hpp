// Test helper: a pseudo-terminal pair. The test holds the master; the link opens the slave.
#pragma once

#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace orni::drivers::testing {

class Pty {
 public:
  Pty() {
    master_ = ::posix_openpt(O_RDWR | O_NOCTTY);
    if (master_ < 0 || ::grantpt(master_) != 0 || ::unlockpt(master_) != 0) {
      throw std::runtime_error("pty: cannot open a master");
    }
    const char* name = ::ptsname(master_);
    if (name == nullptr) throw std::runtime_error("pty: ptsname failed");
    slave_path_ = name;
  }
  ~Pty() { close_master(); }
  Pty(const Pty&) = delete;
  Pty& operator=(const Pty&) = delete;

  const std::string& slave_path() const { return slave_path_; }
  int master() const { return master_; }
  void close_master() {
    if (master_ >= 0) ::close(master_);
    master_ = -1;
  }

  void write_bytes(const std::uint8_t* p, std::size_t n) {
    while (n > 0) {
      const ssize_t w = ::write(master_, p, n);
      if (w <= 0) throw std::runtime_error("pty: write failed");
      p += w;
      n -= static_cast<std::size_t>(w);
    }
  }
  void write_bytes(const std::vector<std::uint8_t>& v) { write_bytes(v.data(), v.size()); }
  void write_text(const std::string& s) {
    write_bytes(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  }

  // Reads bytes until `stop` has been read (inclusive) or the timeout expires.
  std::vector<std::uint8_t> read_until(std::uint8_t stop, std::chrono::milliseconds timeout) {
    std::vector<std::uint8_t> out;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{master_, POLLIN, 0};
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (::poll(&p, 1, static_cast<int>(left.count()) + 1) <= 0) continue;
      std::uint8_t c = 0;
      if (::read(master_, &c, 1) != 1) break;
      out.push_back(c);
      if (c == stop) break;
    }
    return out;
  }
  std::string read_line(std::chrono::milliseconds timeout) {
    const auto v = read_until('\r', timeout);
    return std::string(v.begin(), v.end());
  }

 private:
  int master_ = -1;
  std::string slave_path_;
};

}  // namespace orni::drivers::testing
