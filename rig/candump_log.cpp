#include "rig/candump_log.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>

namespace orni::rig {

std::string candump_line(const proto::Frame& f, std::int64_t t_us, std::string_view iface,
                         LogDir dir) {
  char buf[96];
  const auto sec = static_cast<long long>(t_us / 1000000);
  const auto us = static_cast<long long>(t_us % 1000000);
  int n = std::snprintf(buf, sizeof buf, "(%lld.%06lld) %.*s %03X#", sec, us,
                        static_cast<int>(std::min<std::size_t>(iface.size(), 16)), iface.data(),
                        static_cast<unsigned>(f.id & 0x7FF));
  for (int i = 0; i < f.dlc && i < 8; ++i) {
    n += std::snprintf(buf + n, sizeof buf - static_cast<std::size_t>(n), "%02X", f.data[i]);
  }
  n += std::snprintf(buf + n, sizeof buf - static_cast<std::size_t>(n), " %c",
                     static_cast<char>(dir));
  return std::string(buf, static_cast<std::size_t>(n));
}

namespace {
std::int64_t wall_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

bool valid_iface(const std::string& name) {
  if (name.empty() || name.size() > 15) return false;
  for (const char c : name) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-' || c == '.';
    if (!ok) return false;
  }
  return true;
}
}  // namespace

namespace {

// PATH created (or truncated) for writing as a session log; nullptr and errno when it cannot be,
// EINVAL when it is not a regular file.
std::FILE* open_log(const std::string& path) {
  // O_NONBLOCK: a FIFO with no reader fails at once (ENXIO) instead of blocking the open.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NONBLOCK | O_CLOEXEC, 0644);
  if (fd < 0) return nullptr;
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    errno = EINVAL;
    return nullptr;
  }
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
  std::FILE* f = ::fdopen(fd, "w");
  if (f == nullptr) ::close(fd);
  return f;
}

}  // namespace

CandumpLog::CandumpLog(const std::string& path, std::string iface, LogRotation rotation)
    : path_(path), iface_(std::move(iface)), rotation_(rotation) {
  // The name is a field of every line: a space or a newline in it would make lines of its own.
  if (!valid_iface(iface_)) {
    throw std::invalid_argument("candump log: interface name '" + iface_ +
                                "' is not 1..15 of A-Z a-z 0-9 _ - .");
  }
  if (rotation_.keep < 0 || rotation_.keep > 1000) {
    throw std::invalid_argument("candump log: keep 0..1000 rotated files");
  }
  file_ = open_log(path);
  if (file_ == nullptr) {
    throw std::runtime_error(path + ": cannot create the session log: " +
                             (errno == EINVAL ? std::string("not a regular file") : std::strerror(errno)));
  }
  last_flush_us_ = wall_us();
}

CandumpLog::~CandumpLog() {
  if (file_ != nullptr) std::fclose(file_);
}

void CandumpLog::rotate() {
  std::fclose(file_);
  file_ = nullptr;
  const auto name = [this](int i) { return path_ + "." + std::to_string(i); };
  if (rotation_.keep == 0) {
    std::remove(path_.c_str());
  } else {
    std::remove(name(rotation_.keep).c_str());
    for (int i = rotation_.keep - 1; i >= 1; --i) std::rename(name(i).c_str(), name(i + 1).c_str());
    std::rename(path_.c_str(), name(1).c_str());
  }
  file_ = open_log(path_);
  bytes_ = 0;
  ++rotations_;
}

void CandumpLog::write(const proto::Frame& f, LogDir dir) {
  const std::int64_t now = wall_us();
  const std::string line = candump_line(f, now, iface_, dir);
  if (rotation_.max_bytes > 0 && bytes_ > 0 && file_ != nullptr &&
      bytes_ + line.size() + 1 > rotation_.max_bytes) {
    rotate();
  }
  if (file_ == nullptr) {
    ++dropped_;
    return;
  }
  std::fputs(line.c_str(), file_);
  std::fputc('\n', file_);
  bytes_ += line.size() + 1;
  ++lines_;
  if (now - last_flush_us_ >= 100000) {
    std::fflush(file_);
    last_flush_us_ = now;
  }
}

void CandumpLog::flush() {
  if (file_ != nullptr) std::fflush(file_);
  last_flush_us_ = wall_us();
}

}  // namespace orni::rig
