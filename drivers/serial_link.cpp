// serial:PATH@BAUD — Frames as COBS packets with CRC-16 (protocols/framing.hpp). At open
// the link writes one 0x00 delimiter, then one packet per send().
#include <utility>

#include <mutex>
#include <stdexcept>

#include "drivers/links_impl.hpp"
#include "drivers/rx_queue.hpp"
#include "drivers/serial_port.hpp"
#include "protocols/framing.hpp"

namespace orni::drivers::detail {
namespace {

class SerialLink final : public Link {
 public:
  SerialLink(const std::string& path, std::uint32_t baud)
      : rx_(kRxQueueCapacity), name_("serial:" + path + "@" + std::to_string(baud)),
        port_(name_, path, baud) {
    port_.start([this](const std::uint8_t* p, std::size_t n) { on_bytes(p, n); },
                [this] { rx_.close(); });
    // A lone delimiter first: ends whatever partial packet the rig's decoder may hold from
    // an earlier session, so that the first frame is not lost (protocols/framing.hpp).
    const std::uint8_t delimiter = 0x00;
    if (!port_.write(&delimiter, 1)) throw std::runtime_error(name_ + ": first write failed");
    std::lock_guard lock(mu_);  // the reader thread is already running
    stats_.bytes_sent += 1;
  }
  ~SerialLink() override = default;  // port_, the last member, goes first: joins the reader

  bool send(const proto::Frame& f) override {
    std::uint8_t pkt[proto::kMaxPacket];
    const std::size_t n = proto::encode_packet(f, pkt, sizeof pkt);
    if (n == 0 || !port_.write(pkt, n)) {
      std::lock_guard lock(mu_);
      ++stats_.send_failures;
      return false;
    }
    std::lock_guard lock(mu_);
    ++stats_.frames_sent;
    stats_.bytes_sent += n;
    return true;
  }

  std::optional<proto::Frame> receive(std::chrono::microseconds timeout) override {
    return rx_.pop(port_.up() ? timeout : std::chrono::microseconds{0});
  }

  LinkStats stats() const override {
    std::lock_guard lock(mu_);
    return stats_;
  }
  std::string describe() const override { return name_; }
  bool up() const override { return port_.up(); }

 private:
  // Reader thread. Stats are counted before a frame becomes visible to receive(), so a
  // receiver that got a frame sees it counted.
  void on_bytes(const std::uint8_t* p, std::size_t n) {
    std::lock_guard lock(mu_);
    stats_.bytes_received += n;
    for (std::size_t i = 0; i < n; ++i) {
      const proto::FeedResult r = decoder_.feed(p[i]);
      if (r.status == proto::FeedStatus::frame) {
        ++stats_.frames_received;
        if (!rx_.push(r.frame)) ++stats_.rx_overflows;
      } else if (r.status == proto::FeedStatus::error) {
        ++stats_.decode_errors;
      }
    }
  }

  // Everything the reader thread touches is declared before port_, so it outlives the reader
  // thread, which port_'s destructor joins.
  mutable std::mutex mu_;
  LinkStats stats_{};
  proto::PacketDecoder decoder_{};  // reader thread only
  RxQueue rx_;
  std::string name_;
  SerialPort port_;
};

}  // namespace

std::unique_ptr<Link> open_serial(const std::string& path, std::uint32_t baud) {
  return std::make_unique<SerialLink>(path, baud);
}

}  // namespace orni::drivers::detail
