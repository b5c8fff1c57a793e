// serial:PATH@BAUD — Frames as COBS packets with CRC-16 (protocols/framing.hpp). At open
// the link writes one 0x00 delimiter, then one packet per send().
#include <utility>

#include <mutex>
#include <stdexcept>

#include "drivers/links_impl.hpp"
#include "drivers/port_link.hpp"
#include "protocols/framing.hpp"

namespace orni::drivers::detail {
namespace {

class SerialLink final : public PortLink {
 public:
  SerialLink(const std::string& path, std::uint32_t baud)
      : PortLink("serial:" + path + "@" + std::to_string(baud), path, baud) {
    port_.start([this](const std::uint8_t* p, std::size_t n) { on_bytes(p, n); },
                [this] { rx_.close(); });
    // A lone delimiter first: ends whatever partial packet the rig's decoder may hold from
    // an earlier session, so that the first frame is not lost (protocols/framing.hpp).
    const std::uint8_t delimiter = 0x00;
    if (!port_.write(&delimiter, 1)) throw std::runtime_error(name_ + ": first write failed");
    std::lock_guard lock(mu_);  // the reader thread is already running
    stats_.bytes_sent += 1;
  }
  ~SerialLink() override { stop_reader(); }

  bool send(const proto::Frame& f) override {
    std::uint8_t pkt[proto::kMaxPacket];
    return send_encoded(pkt, proto::encode_packet(f, pkt, sizeof pkt));
  }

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

  proto::PacketDecoder decoder_{};  // reader thread only
};

}  // namespace

std::unique_ptr<Link> open_serial(const std::string& path, std::uint32_t baud) {
  return std::make_unique<SerialLink>(path, baud);
}

}  // namespace orni::drivers::detail
