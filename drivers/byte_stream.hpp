// Internal: a byte stream with a reader thread, under the links that carry bytes (serial: and
// slcan: on a serial port, tcp: and unix: on a socket). Bytes read are handed to a callback on
// the reader thread; a read error or EOF marks the stream down. write() is synchronous, from the
// one sender thread.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>

namespace orni::drivers::detail {

class ByteStream {
 public:
  using OnBytes = std::function<void(const std::uint8_t*, std::size_t)>;
  using OnDown = std::function<void()>;

  virtual ~ByteStream() = default;
  // Starts the reader thread. Call once.
  virtual void start(OnBytes on_bytes, OnDown on_down) = 0;
  // Stops and joins the reader thread (idempotent); no callback runs after it returns.
  virtual void stop() = 0;
  // Writes all n bytes; blocks while the OS buffer is full. false (and the stream is marked
  // down) on a write error.
  virtual bool write(const std::uint8_t* data, std::size_t n) = 0;
  virtual bool up() const = 0;
};

}  // namespace orni::drivers::detail
