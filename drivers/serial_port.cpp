#include <utility>  // must precede Boost.Asio with Boost 1.74 / GCC 12 / C++20

#include "drivers/serial_port.hpp"

#include <boost/asio/io_context.hpp>
#include <boost/asio/serial_port.hpp>
#include <boost/asio/write.hpp>
#include <boost/system/error_code.hpp>
#include <mutex>
#include <stdexcept>
#include <thread>

namespace orni::drivers::detail {

struct SerialPort::Impl {
  boost::asio::io_context io;
  boost::asio::serial_port port{io};
  std::thread reader;
  std::uint8_t buf[512] = {};
  OnBytes on_bytes;
  OnDown on_down;
  std::string path;

  void read_more(std::atomic<bool>* up) {
    port.async_read_some(boost::asio::buffer(buf),
                         [this, up](const boost::system::error_code& ec, std::size_t n) {
                           if (n > 0) on_bytes(buf, n);
                           if (ec) {
                             if (ec != boost::asio::error::operation_aborted) {
                               up->store(false);
                               if (on_down) on_down();
                             }
                             return;
                           }
                           read_more(up);
                         });
  }
};

SerialPort::SerialPort(const std::string& label, const std::string& path, std::uint32_t baud)
    : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  namespace asio = boost::asio;
  boost::system::error_code ec;
  impl_->port.open(path, ec);  // Asio sets raw mode: no echo, no canonical input, no OPOST
  if (ec) throw std::runtime_error(label + ": cannot open " + path + ": " + ec.message());
  auto set = [&](const auto& opt, const char* what) {
    impl_->port.set_option(opt, ec);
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
  impl_->port.close(ec);
}

void SerialPort::stop() {
  impl_->io.stop();
  if (impl_->reader.joinable()) impl_->reader.join();
}

void SerialPort::start(OnBytes on_bytes, OnDown on_down) {
  impl_->on_bytes = std::move(on_bytes);
  impl_->on_down = std::move(on_down);
  // The first read is started here, on the opening thread, so that Asio puts the descriptor
  // in non-blocking mode before any concurrent write(); after that the reader thread only
  // runs the io_context and the sender thread only writes.
  impl_->read_more(&up_);
  Impl* impl = impl_.get();
  impl_->reader = std::thread([impl] { impl->io.run(); });
}

bool SerialPort::write(const std::uint8_t* data, std::size_t n) {
  if (!up_.load()) return false;
  boost::system::error_code ec;
  boost::asio::write(impl_->port, boost::asio::buffer(data, n), ec);
  if (ec) {
    up_.store(false);
    if (impl_->on_down) impl_->on_down();
    return false;
  }
  return true;
}

}  // namespace orni::drivers::detail
