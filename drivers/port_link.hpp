// Internal: what the byte-stream links (COBS packets on serial:, tcp: and unix:; slcan:
// Lawicel lines) share: the stream and its reader thread, the receive queue, the stats, and
// sending one encoded frame or raw bytes.
#pragma once

#include <utility>

#include <memory>
#include <mutex>
#include <string>

#include "drivers/byte_stream.hpp"
#include "drivers/link.hpp"
#include "drivers/rx_queue.hpp"

namespace orni::drivers::detail {

class PortLink : public Link {
 public:
  std::optional<proto::Frame> receive(std::chrono::microseconds timeout) override {
    return rx_.pop(port_->up() ? timeout : std::chrono::microseconds{0});
  }
  bool send_bytes(const std::uint8_t* bytes, std::size_t n) override {
    if (n == 0 || !port_->write(bytes, n)) return false;
    std::lock_guard lock(mu_);
    stats_.bytes_sent += n;
    return true;
  }
  LinkStats stats() const override {
    std::lock_guard lock(mu_);
    return stats_;
  }
  std::string describe() const override { return name_; }
  bool up() const override { return port_->up(); }

 protected:
  PortLink(std::string name, std::unique_ptr<ByteStream> port)
      : rx_(kRxQueueCapacity), name_(std::move(name)), port_(std::move(port)) {}
  // A derived link's destructor calls this first: its reader-thread state (decoder, line
  // buffer) is destroyed before this base, so the reader must have stopped by then.
  void stop_reader() { port_->stop(); }

  // Writes the `n` bytes one frame encoded to (n == 0: the frame could not be encoded) and
  // counts the frame as sent or failed.
  bool send_encoded(const std::uint8_t* bytes, std::size_t n) {
    if (n == 0 || !port_->write(bytes, n)) {
      std::lock_guard lock(mu_);
      ++stats_.send_failures;
      return false;
    }
    std::lock_guard lock(mu_);
    ++stats_.frames_sent;
    stats_.bytes_sent += n;
    return true;
  }

  mutable std::mutex mu_;  // stats_ and the derived link's reader-side state
  LinkStats stats_{};
  RxQueue rx_;
  std::string name_;
  std::unique_ptr<ByteStream> port_;
};

}  // namespace orni::drivers::detail
