// serial:PATH@BAUD, tcp:HOST:PORT, unix:PATH — Frames as COBS packets with CRC-16
// (protocols/framing.hpp) over a byte stream: a serial port or a connected stream socket. At
// open the link writes one 0x00 delimiter, then one packet per send().
#include <utility>

#include <mutex>
#include <stdexcept>

#include "drivers/links_impl.hpp"
#include "drivers/port_link.hpp"
#include "drivers/serial_port.hpp"
#include "drivers/socket_stream.hpp"
#include "protocols/framing.hpp"

namespace orni::drivers::detail {
namespace {

class CobsLink final : public PortLink {
 public:
  CobsLink(std::string name, std::unique_ptr<ByteStream> stream)
      : PortLink(std::move(name), std::move(stream)) {
    port_->start([this](const std::uint8_t* p, std::size_t n) { on_bytes(p, n); },
                 [this] { rx_.close(); });
    // A lone delimiter first: ends whatever partial packet the rig's decoder may hold from
    // an earlier session, so that the first frame is not lost (protocols/framing.hpp).
    const std::uint8_t delimiter = 0x00;
    if (!port_->write(&delimiter, 1)) throw std::runtime_error(name_ + ": first write failed");
    std::lock_guard lock(mu_);  // the reader thread is already running
    stats_.bytes_sent += 1;
  }
  ~CobsLink() override { stop_reader(); }

  bool send(const proto::Frame& f) override {
    std::uint8_t pkt[proto::kMaxPacket];
    return send_encoded(pkt, proto::encode_packet(f, pkt, sizeof pkt));
  }

 private:
  // Reader thread.
  void on_bytes(const std::uint8_t* p, std::size_t n) {
    std::lock_guard lock(mu_);
    detail::receive_cobs(decoder_, p, n, stats_, rx_);
  }

  proto::PacketDecoder decoder_{};  // reader thread only
};

}  // namespace

std::unique_ptr<Link> open_serial(const std::string& path, std::uint32_t baud) {
  std::string name = "serial:" + path + "@" + std::to_string(baud);
  auto port = std::make_unique<SerialPort>(name, path, baud);
  return std::make_unique<CobsLink>(std::move(name), std::move(port));
}

std::unique_ptr<Link> open_tcp(const std::string& host, std::uint16_t port) {
  // An IPv6 literal is named in brackets, as in the spec.
  const bool v6 = host.find(':') != std::string::npos;
  std::string name = "tcp:" + (v6 ? "[" + host + "]" : host) + ":" + std::to_string(port);
  auto stream = SocketStream::connect_tcp(name, host, port);
  return std::make_unique<CobsLink>(std::move(name), std::move(stream));
}

std::unique_ptr<Link> open_unix(const std::string& path) {
  std::string name = "unix:" + path;
  auto stream = SocketStream::connect_unix(name, path);
  return std::make_unique<CobsLink>(std::move(name), std::move(stream));
}

}  // namespace orni::drivers::detail
