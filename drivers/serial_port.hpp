// Internal: a raw 8N1 serial port (Boost.Asio) with a reader thread, shared by the serial
// (COBS) and SLCAN links. Bytes read are handed to a callback on the reader thread; a read
// error or EOF marks the port down. write() is synchronous, from the one sender thread.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace orni::drivers::detail {

class SerialPort {
 public:
  using OnBytes = std::function<void(const std::uint8_t*, std::size_t)>;
  using OnDown = std::function<void()>;

  // Opens and configures the port (raw, 8N1, no flow control, baud). Throws
  // std::runtime_error with a one-line message, starting with label, on failure. Nothing is
  // read until start().
  SerialPort(const std::string& label, const std::string& path, std::uint32_t baud);
  ~SerialPort();  // stops and joins the reader thread, closes the port
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  // Starts the reader thread. Call once.
  void start(OnBytes on_bytes, OnDown on_down);
  // Stops and joins the reader thread (idempotent); no callback runs after it returns.
  void stop();
  // Writes all n bytes; blocks while the OS output buffer is full. false (and the port is
  // marked down) on a write error.
  bool write(const std::uint8_t* data, std::size_t n);
  bool up() const { return up_.load(); }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> up_{true};
};

}  // namespace orni::drivers::detail
