// Internal: a connected stream socket (Boost.Asio; TCP or a Unix-domain socket) with a reader
// thread, as a ByteStream: what the tcp: and unix: links carry their COBS packets over (e.g.
// QEMU's `-chardev socket,...,server=on` bound to the emulated board's USART). EOF or a read
// error marks it down; writes never raise SIGPIPE (Asio sends with MSG_NOSIGNAL).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>

#include "drivers/byte_stream.hpp"

namespace orni::drivers::detail {

class SocketStream final : public ByteStream {
 public:
  // Connect at once (no retry) or throw std::runtime_error with a one-line message starting
  // with label. TCP: the first address HOST resolves to that accepts; Nagle off (TCP_NODELAY),
  // so a packet leaves when it is written.
  static std::unique_ptr<SocketStream> connect_tcp(const std::string& label,
                                                   const std::string& host, std::uint16_t port);
  static std::unique_ptr<SocketStream> connect_unix(const std::string& label,
                                                    const std::string& path);
  ~SocketStream() override;  // stops and joins the reader thread, closes the socket
  SocketStream(const SocketStream&) = delete;
  SocketStream& operator=(const SocketStream&) = delete;

  void start(OnBytes on_bytes, OnDown on_down) override;
  void stop() override;
  bool write(const std::uint8_t* data, std::size_t n) override;
  bool up() const override { return up_.load(); }

 private:
  struct Impl;
  explicit SocketStream(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> up_{true};
};

}  // namespace orni::drivers::detail
