#include <utility>  // must precede Boost.Asio with Boost 1.74 / GCC 12 / C++20

#include "drivers/serial_port.hpp"

#include <boost/asio/serial_port.hpp>
#include <boost/system/error_code.hpp>
#include <stdexcept>

#include "drivers/asio_stream.hpp"

namespace orni::drivers::detail {

struct SerialPort::Impl : AsioStream<boost::asio::serial_port> {};

SerialPort::SerialPort(const std::string& label, const std::string& path, std::uint32_t baud)
    : impl_(std::make_unique<Impl>()) {
  namespace asio = boost::asio;
  boost::system::error_code ec;
  impl_->stream.open(path, ec);  // Asio sets raw mode: no echo, no canonical input, no OPOST
  if (ec) throw std::runtime_error(label + ": cannot open " + path + ": " + ec.message());
  auto set = [&](const auto& opt, const char* what) {
    impl_->stream.set_option(opt, ec);
    if (ec) {
      throw std::runtime_error(label + ": cannot set " + what + ": " + ec.message());
    }
  };
  set(asio::serial_port_base::baud_rate(baud), "baud rate");
  set(asio::serial_port_base::character_size(8), "character size");
  set(asio::serial_port_base::parity(asio::serial_port_base::parity::none), "parity");
  set(asio::serial_port_base::stop_bits(asio::serial_port_base::stop_bits::one), "stop bits");
  set(asio::serial_port_base::flow_control(asio::serial_port_base::flow_control::none),
      "flow control");
}

SerialPort::~SerialPort() {
  stop();
  boost::system::error_code ec;
  impl_->stream.close(ec);
}

void SerialPort::stop() { impl_->stop(); }

void SerialPort::start(OnBytes on_bytes, OnDown on_down) {
  impl_->start(std::move(on_bytes), std::move(on_down), &up_);
}

bool SerialPort::write(const std::uint8_t* data, std::size_t n) {
  return impl_->write(data, n, &up_);
}

}  // namespace orni::drivers::detail
