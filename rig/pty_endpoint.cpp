#include "rig/pty_endpoint.hpp"

#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/eventfd.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace orni::rig {
namespace {

// Backstop only: the reader is woken through the eventfd for stop and pending writes.
constexpr int kReaderPollMs = 100;

[[noreturn]] void os_error(const std::string& what) {
  throw std::runtime_error("pty endpoint: " + what + ": " + std::strerror(errno));
}

bool equals(const char* line, std::size_t n, const char* word) {
  const std::size_t m = std::strlen(word);
  return n == m && std::memcmp(line, word, m) == 0;
}

}  // namespace

PtyEndpoint::PtyEndpoint(PtyFraming framing) : framing_(framing), rx_(drivers::kRxQueueCapacity) {}

std::unique_ptr<PtyEndpoint> PtyEndpoint::open(PtyFraming framing, const std::string& link_path) {
  // Constructed first, so that whatever throws below is cleaned up by the destructor.
  std::unique_ptr<PtyEndpoint> ep(new PtyEndpoint(framing));
  ep->master_ = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (ep->master_ < 0) os_error("posix_openpt");
  if (::grantpt(ep->master_) != 0) os_error("grantpt");
  if (::unlockpt(ep->master_) != 0) os_error("unlockpt");
  char name[PATH_MAX] = {};
  if (::ptsname_r(ep->master_, name, sizeof name) != 0) os_error("ptsname_r");
  ep->slave_path_ = name;
  const int flags = ::fcntl(ep->master_, F_GETFL);
  if (flags < 0 || ::fcntl(ep->master_, F_SETFL, flags | O_NONBLOCK) != 0) {
    os_error("cannot make the master non-blocking");
  }

  // Our own slave descriptor, held for the endpoint's life: while it is open the master never
  // sees the hang-up (POLLHUP, EIO) that the last slave close causes, and its raw termios
  // (shared by every descriptor of the tty) stops the line discipline from echoing what the
  // rig writes before a host has configured the port.
  ep->slave_ = ::open(name, O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (ep->slave_ < 0) os_error("cannot open " + ep->slave_path_);
  termios t{};
  if (::tcgetattr(ep->slave_, &t) != 0) os_error("tcgetattr " + ep->slave_path_);
  ::cfmakeraw(&t);
  if (::tcsetattr(ep->slave_, TCSANOW, &t) != 0) os_error("tcsetattr " + ep->slave_path_);

  ep->wake_ = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (ep->wake_ < 0) os_error("eventfd");

  if (!link_path.empty()) {
    // Created where nothing is, or not at all: symlink() fails with EEXIST for anything at the
    // path, a stale symlink included (after a SIGKILL it names a pty that is gone, or one that
    // has since been given to someone else), so a host opening the path never reaches another
    // rig through it. Atomic: two rigs racing for one path cannot both get it.
    if (::symlink(name, link_path.c_str()) != 0) {
      const int e = errno;
      struct stat st {};
      if (e == EEXIST && ::lstat(link_path.c_str(), &st) == 0) {
        throw std::runtime_error("pty endpoint: " + link_path +
                                 (S_ISLNK(st.st_mode)
                                      ? " is already a symlink (stale, or another rig's); not "
                                        "replacing it"
                                      : " exists and is not a symlink; not replacing it"));
      }
      errno = e;
      os_error("cannot create symlink " + link_path);
    }
    ep->link_path_ = link_path;
    ep->owns_symlink_ = true;
  }

  PtyEndpoint* self = ep.get();
  ep->reader_ = std::thread([self] { self->reader_loop(); });
  return ep;
}

PtyEndpoint::~PtyEndpoint() {
  cut();
  if (wake_ >= 0) ::close(wake_);
}

std::string PtyEndpoint::host_spec() const {
  const std::string& path = link_path_.empty() ? slave_path_ : link_path_;
  if (framing_ == PtyFraming::cobs) return "serial:" + path + "@" + std::to_string(kHostBaud);
  // parse_link_spec splits at the last '@': a path with one needs the optional baud.
  return "slcan:" + path + (path.find('@') == std::string::npos ? "" : "@115200");
}

std::string PtyEndpoint::describe() const {
  std::string s = framing_ == PtyFraming::cobs ? "pty-cobs:" : "pty-slcan:";
  s += slave_path_;
  if (!link_path_.empty()) s += " as " + link_path_;
  return s;
}

void PtyEndpoint::wake() {
  const std::uint64_t one = 1;
  [[maybe_unused]] const ssize_t w = ::write(wake_, &one, sizeof one);
}

void PtyEndpoint::cut() {
  std::lock_guard cut_lock(cut_mu_);
  if (cut_done_) return;
  cut_done_ = true;
  up_.store(false);
  stop_.store(true);
  if (reader_.joinable()) {
    wake();
    reader_.join();
  }
  {
    // After the reader has stopped and under tx_mu_: nobody else uses the descriptor.
    std::lock_guard tx(tx_mu_);
    if (master_ >= 0) ::close(master_);
    master_ = -1;
    pending_len_ = 0;
    has_pending_.store(false);
  }
  if (slave_ >= 0) ::close(slave_);
  slave_ = -1;
  // /dev/pts/N is gone now and its number free for the next pty: the symlink must not
  // outlive it.
  remove_symlink();
  rx_.close();
}

void PtyEndpoint::remove_symlink() {
  if (!owns_symlink_) return;
  owns_symlink_ = false;
  char target[PATH_MAX];
  const ssize_t n = ::readlink(link_path_.c_str(), target, sizeof target - 1);
  if (n > 0 && std::string(target, static_cast<std::size_t>(n)) == slave_path_) {
    ::unlink(link_path_.c_str());
  }
}

// ---- sender side ------------------------------------------------------------------------

bool PtyEndpoint::send(const proto::Frame& f) {
  if (framing_ == PtyFraming::cobs) {
    std::uint8_t pkt[proto::kMaxPacket];
    const std::size_t n = proto::encode_packet(f, pkt, sizeof pkt);
    return write_unit(pkt, n, true);
  }
  char line[drivers::kSlcanMaxLine];
  const std::size_t n = drivers::slcan_format(f, line, sizeof line);
  if (n > 0 && up_.load() && channel_.load() == Channel::closed) {
    std::lock_guard lock(mu_);
    ++stats_.tx_dropped;  // a closed adapter forwards nothing from the bus
    return true;
  }
  return write_unit(reinterpret_cast<const std::uint8_t*>(line), n, true);
}

bool PtyEndpoint::write_unit(const std::uint8_t* bytes, std::size_t n, bool is_frame) {
  // mu_ is held across the (non-blocking) write so that what a host has read is counted.
  std::lock_guard tx(tx_mu_);
  std::lock_guard lock(mu_);
  if (n == 0 || !up_.load() || master_ < 0) {
    if (is_frame) ++stats_.send_failures;
    return false;
  }
  if (pending_len_ > 0) flush_pending_locked();
  std::size_t written = 0;
  if (pending_len_ == 0) {
    ssize_t w = 0;
    do {
      w = ::write(master_, bytes, n);
    } while (w < 0 && errno == EINTR);
    if (w < 0 && errno != EAGAIN) {
      // Not expected while we hold the slave open; the link is down.
      up_.store(false);
      rx_.close();
      if (is_frame) ++stats_.send_failures;
      return false;
    }
    if (w > 0) written = static_cast<std::size_t>(w);
  }
  stats_.bytes_sent += written;
  // The rest of a packet the pty took in part, or a whole reply the pty has no room for,
  // waits in pending_ and goes out before anything else as soon as there is room (the reader
  // polls for it): framing stays intact, and a host that reads gets every reply. A frame the
  // pty took nothing of is dropped instead: fresher ones follow.
  const std::size_t rest = n - written;
  if (rest > 0) {
    if ((written > 0 || !is_frame) && pending_len_ + rest <= sizeof pending_) {
      std::memcpy(pending_ + pending_len_, bytes + written, rest);
      pending_len_ += rest;
      has_pending_.store(true);
      wake();
    } else {
      ++stats_.tx_dropped;  // nobody reading: the pty is full
      return true;
    }
  }
  if (is_frame) ++stats_.frames_sent;
  return true;
}

void PtyEndpoint::flush_pending_locked() {
  if (pending_len_ == 0 || master_ < 0) return;
  ssize_t w = 0;
  do {
    w = ::write(master_, pending_, pending_len_);
  } while (w < 0 && errno == EINTR);
  if (w <= 0) return;
  const auto done = static_cast<std::size_t>(w);
  std::memmove(pending_, pending_ + done, pending_len_ - done);
  pending_len_ -= done;
  if (pending_len_ == 0) has_pending_.store(false);
  stats_.bytes_sent += done;
}

// ---- receiver side ----------------------------------------------------------------------

std::optional<proto::Frame> PtyEndpoint::receive(std::chrono::microseconds timeout) {
  return rx_.pop(up_.load() ? timeout : std::chrono::microseconds{0});
}

drivers::LinkStats PtyEndpoint::stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}

void PtyEndpoint::reader_loop() {
  std::uint8_t buf[4096];
  while (!stop_.load()) {
    const auto out = has_pending_.load() ? POLLOUT : 0;
    pollfd fds[2] = {{master_, static_cast<short>(POLLIN | out), 0}, {wake_, POLLIN, 0}};
    if (::poll(fds, 2, kReaderPollMs) < 0) {
      if (errno == EINTR) continue;
      break;
    }
    if (fds[1].revents & POLLIN) {
      std::uint64_t v = 0;
      [[maybe_unused]] const ssize_t r = ::read(wake_, &v, sizeof v);
    }
    if (stop_.load()) break;
    if (fds[0].revents & POLLOUT) {
      std::lock_guard tx(tx_mu_);
      std::lock_guard lock(mu_);
      flush_pending_locked();
    }
    if (fds[0].revents & (POLLIN | POLLHUP | POLLERR)) {
      const ssize_t n = ::read(master_, buf, sizeof buf);
      if (n > 0) {
        on_bytes(buf, static_cast<std::size_t>(n));
      } else if (n == 0 || (errno != EAGAIN && errno != EINTR)) {
        // EIO: every slave descriptor closed, which cannot happen while we hold one.
        up_.store(false);
        rx_.close();
        break;
      }
    }
  }
}

void PtyEndpoint::on_bytes(const std::uint8_t* p, std::size_t n) {
  if (framing_ == PtyFraming::cobs) {
    std::lock_guard lock(mu_);
    drivers::detail::receive_cobs(decoder_, p, n, stats_, rx_);
    return;
  }
  {
    std::lock_guard lock(mu_);
    stats_.bytes_received += n;
  }
  // Lines are handled without mu_ held: a reply takes tx_mu_, then mu_.
  for (std::size_t i = 0; i < n; ++i) {
    const char c = static_cast<char>(p[i]);
    if (c == '\r' || c == '\n') {
      on_slcan_line();
      line_len_ = 0;
      overlong_ = false;
    } else if (!overlong_) {
      if (line_len_ < sizeof line_) {
        line_[line_len_++] = c;
      } else {
        overlong_ = true;  // discarded up to the line's end: one BEL, one decode error
      }
    }
  }
}

void PtyEndpoint::on_slcan_line() {
  const char* l = line_;
  const std::size_t n = line_len_;
  const auto bad = [this](bool decode_error) {
    if (decode_error) {
      std::lock_guard lock(mu_);
      ++stats_.decode_errors;
    }
    reply("\a", false);
  };
  if (overlong_) return bad(true);
  if (n == 0) return;  // an empty line (or the '\n' of "\r\n"): no reply
  const Channel ch = channel_.load();
  switch (l[0]) {
    case 'C':
      if (n != 1) return bad(false);
      channel_.store(Channel::closed);
      return reply("\r", true);
    case 'S':
      if (n != 2 || l[1] < '0' || l[1] > '8' || ch != Channel::closed) return bad(false);
      return reply("\r", true);  // accepted, not enforced: there is no bus timing here
    case 'O':
    case 'L':
      if (n != 1 || ch != Channel::closed) return bad(false);
      channel_.store(l[0] == 'O' ? Channel::open : Channel::listen_only);
      return reply("\r", true);
    case 'V':
      return n == 1 ? reply("V1013\r", true) : bad(false);
    case 'v':
      return n == 1 ? reply("vSTM32\r", true) : bad(false);
    case 'N':
      return n == 1 ? reply("NORNI\r", true) : bad(false);
    case 'F':
      return n == 1 ? reply("F00\r", true) : bad(false);
    case 'Z':
      return equals(l, n, "Z0") ? reply("\r", true) : bad(false);
    case 't': {
      if (ch != Channel::open) return bad(false);
      proto::Frame f{};
      if (drivers::slcan_parse(l, n, f) != drivers::SlcanError::ok) return bad(true);
      {
        // The frame and its reply are counted before the frame becomes visible to receive().
        std::lock_guard lock(mu_);
        ++stats_.frames_received;
        ++stats_.adapter_acks;
        if (!rx_.push(f)) ++stats_.rx_overflows;
      }
      write_unit(reinterpret_cast<const std::uint8_t*>("z\r"), 2, false);
      return;
    }
    case 'T':
    case 'r':
    case 'R':
    case 's':
      return bad(false);  // Lawicel commands outside the rig protocol
    default:
      return bad(true);  // not a command at all
  }
}

void PtyEndpoint::reply(const char* text, bool ok) {
  {
    std::lock_guard lock(mu_);
    ++(ok ? stats_.adapter_acks : stats_.adapter_errors);
  }
  write_unit(reinterpret_cast<const std::uint8_t*>(text), std::strlen(text), false);
}

}  // namespace orni::rig
