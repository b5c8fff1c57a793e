// Internal: a raw 8N1 serial port (Boost.Asio) with a reader thread, shared by the serial
// (COBS) and SLCAN links. Bytes read are handed to a callback on the reader thread; a read
// error or EOF marks the port down. write() is synchronous, from the one sender thread.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "drivers/byte_stream.hpp"

namespace orni::drivers::detail {

class SerialPort final : public ByteStream {
 public:
  // Opens and configures the port (raw, 8N1, no flow control, baud). Throws
  // std::runtime_error with a one-line message, starting with label, on failure. Nothing is
  // read until start().
  SerialPort(const std::string& label, const std::string& path, std::uint32_t baud);
  ~SerialPort() override;  // stops and joins the reader thread, closes the port
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;

  void start(OnBytes on_bytes, OnDown on_down) override;
  void stop() override;
  bool write(const std::uint8_t* data, std::size_t n) override;
  bool up() const override { return up_.load(); }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> up_{true};
};

}  // namespace orni::drivers::detail
