// slcan:PATH[@BAUD] — Lawicel SLCAN over a serial port, CAN at 1 Mbit/s.
//
// Open: "C\r" (close, in case the channel was left open; a BEL reply is fine), "S8\r"
// (1 Mbit/s), "O\r" (open), each waiting up to kReplyTimeout for the adapter's reply; no reply,
// or a BEL to S8 or O, fails the open. Then frames travel as "tIIIL<data>\r" lines both ways.
// Adapter replies — "\r", "z\r", "Z\r" (acks; also any other non-frame line such as a version
// reply) and "\a" (BEL, error) — are counted in stats and otherwise ignored.
#include <utility>

#include <condition_variable>
#include <mutex>
#include <stdexcept>

#include "drivers/links_impl.hpp"
#include "drivers/port_link.hpp"
#include "drivers/serial_port.hpp"
#include "drivers/slcan_codec.hpp"

namespace orni::drivers::detail {
namespace {

// A real adapter answers in milliseconds; the margin is for a backlog of bus traffic queued ahead
// of the reply (a pty holds about 20 KiB) on a loaded host.
constexpr auto kReplyTimeout = std::chrono::milliseconds(2000);
constexpr std::uint32_t kCanBitrate = 1000000;

std::string name_of(const std::string& path, std::uint32_t baud) {
  return "slcan:" + path + "@" + std::to_string(baud);
}

class SlcanLink final : public PortLink {
 public:
  SlcanLink(const std::string& path, std::uint32_t baud)
      : PortLink(name_of(path, baud),
                 std::make_unique<SerialPort>(name_of(path, baud), path, baud)) {
    port_->start([this](const std::uint8_t* p, std::size_t n) { on_bytes(p, n); },
                 [this] {
                   rx_.close();
                   reply_cv_.notify_all();
                 });
    const std::string bitrate = "S" + std::to_string(slcan_bitrate_code(kCanBitrate)) + "\r";
    command("C\r", false);
    command(bitrate, true);
    command("O\r", true);
  }
  ~SlcanLink() override { stop_reader(); }

  bool send(const proto::Frame& f) override {
    char line[kSlcanMaxLine];
    const std::size_t n = slcan_format(f, line, sizeof line);
    return send_encoded(reinterpret_cast<const std::uint8_t*>(line), n);
  }

 private:
  // Sends one command and waits for the adapter's reply.
  void command(const std::string& cmd, bool must_succeed) {
    std::unique_lock lock(mu_);
    const std::uint64_t before = stats_.adapter_acks + stats_.adapter_errors;
    const std::uint64_t errors_before = stats_.adapter_errors;
    lock.unlock();
    const std::string shown = cmd.substr(0, cmd.size() - 1);
    if (!port_->write(reinterpret_cast<const std::uint8_t*>(cmd.data()), cmd.size())) {
      throw std::runtime_error(name_ + ": write of command " + shown + " failed");
    }
    lock.lock();
    stats_.bytes_sent += cmd.size();
    const bool replied = reply_cv_.wait_for(lock, kReplyTimeout, [&] {
      return stats_.adapter_acks + stats_.adapter_errors != before || !port_->up();
    });
    if (!port_->up()) throw std::runtime_error(name_ + ": adapter went away during open");
    if (!replied) {
      throw std::runtime_error(name_ + ": no reply from the adapter to " + shown + " within " +
                               std::to_string(kReplyTimeout.count()) + " ms");
    }
    if (must_succeed && stats_.adapter_errors != errors_before) {
      throw std::runtime_error(name_ + ": adapter refused " + shown + " (BEL)");
    }
  }

  // Reader thread.
  void on_bytes(const std::uint8_t* p, std::size_t n) {
    bool replied = false;
    std::lock_guard lock(mu_);
    stats_.bytes_received += n;
    for (std::size_t i = 0; i < n; ++i) {
      const char c = static_cast<char>(p[i]);
      if (c == '\a') {
        ++stats_.adapter_errors;
        len_ = 0;
        overlong_ = false;
        replied = true;
      } else if (c == '\r') {
        if (overlong_) {
          ++stats_.decode_errors;
        } else if (len_ == 0 || line_[0] == 'z' || line_[0] == 'Z' ||
                   (line_[0] != 't' && line_[0] != 'T' && line_[0] != 'r' && line_[0] != 'R')) {
          ++stats_.adapter_acks;  // a command reply
          replied = true;
        } else {
          proto::Frame f{};
          if (slcan_parse(line_, len_, f) == SlcanError::ok) {
            ++stats_.frames_received;
            if (!rx_.push(f)) ++stats_.rx_overflows;
          } else {
            ++stats_.decode_errors;
          }
        }
        len_ = 0;
        overlong_ = false;
      } else if (c == '\n' && len_ == 0) {
        // tolerate "\r\n" line ends
      } else if (!overlong_) {
        if (len_ < sizeof line_) {
          line_[len_++] = c;
        } else {
          overlong_ = true;  // discarded up to the next '\r', one decode error
        }
      }
    }
    if (replied) reply_cv_.notify_all();
  }

  std::condition_variable reply_cv_;
  char line_[kSlcanMaxLine + 8] = {};  // line state: reader thread, under mu_
  std::size_t len_ = 0;
  bool overlong_ = false;
};

}  // namespace

std::unique_ptr<Link> open_slcan(const std::string& path, std::uint32_t baud) {
  return std::make_unique<SlcanLink>(path, baud);
}

}  // namespace orni::drivers::detail
