#include <utility>  // must precede Boost.Asio with Boost 1.74 / GCC 12 / C++20

#include "drivers/socket_stream.hpp"

#include <boost/asio/connect.hpp>
#include <boost/asio/generic/stream_protocol.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/local/stream_protocol.hpp>
#include <boost/asio/write.hpp>
#include <boost/system/error_code.hpp>
#include <stdexcept>
#include <thread>

namespace orni::drivers::detail {

namespace asio = boost::asio;

struct SocketStream::Impl {
  asio::io_context io;
  asio::generic::stream_protocol::socket socket{io};
  std::thread reader;
  std::uint8_t buf[512] = {};
  OnBytes on_bytes;
  OnDown on_down;

  void read_more(std::atomic<bool>* up) {
    socket.async_read_some(asio::buffer(buf),
                           [this, up](const boost::system::error_code& ec, std::size_t n) {
                             if (n > 0) on_bytes(buf, n);
                             if (ec) {
                               if (ec != asio::error::operation_aborted) {
                                 up->store(false);
                                 if (on_down) on_down();
                               }
                               return;
                             }
                             read_more(up);
                           });
  }
};

SocketStream::SocketStream(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

std::unique_ptr<SocketStream> SocketStream::connect_tcp(const std::string& label,
                                                        const std::string& host,
                                                        std::uint16_t port) {
  auto impl = std::make_unique<Impl>();
  boost::system::error_code ec;
  asio::ip::tcp::resolver resolver(impl->io);
  const auto found = resolver.resolve(host, std::to_string(port), ec);
  if (ec) throw std::runtime_error(label + ": cannot resolve " + host + ": " + ec.message());
  asio::ip::tcp::socket tcp(impl->io);
  asio::connect(tcp, found, ec);
  if (ec) {
    throw std::runtime_error(label + ": cannot connect to " + host + ":" + std::to_string(port) +
                             ": " + ec.message());
  }
  tcp.set_option(asio::ip::tcp::no_delay(true), ec);
  if (ec) throw std::runtime_error(label + ": cannot set TCP_NODELAY: " + ec.message());
  impl->socket = asio::generic::stream_protocol::socket(std::move(tcp));
  return std::unique_ptr<SocketStream>(new SocketStream(std::move(impl)));
}

std::unique_ptr<SocketStream> SocketStream::connect_unix(const std::string& label,
                                                         const std::string& path) {
  auto impl = std::make_unique<Impl>();
  boost::system::error_code ec;
  asio::local::stream_protocol::socket local(impl->io);
  local.connect(asio::local::stream_protocol::endpoint(path), ec);
  if (ec) throw std::runtime_error(label + ": cannot connect to " + path + ": " + ec.message());
  impl->socket = asio::generic::stream_protocol::socket(std::move(local));
  return std::unique_ptr<SocketStream>(new SocketStream(std::move(impl)));
}

SocketStream::~SocketStream() {
  stop();
  boost::system::error_code ec;
  impl_->socket.shutdown(asio::socket_base::shutdown_both, ec);
  impl_->socket.close(ec);
}

void SocketStream::stop() {
  impl_->io.stop();
  if (impl_->reader.joinable()) impl_->reader.join();
}

void SocketStream::start(OnBytes on_bytes, OnDown on_down) {
  impl_->on_bytes = std::move(on_bytes);
  impl_->on_down = std::move(on_down);
  // As SerialPort::start: the first read is started on the opening thread, so that Asio has
  // made the descriptor non-blocking before any concurrent write().
  impl_->read_more(&up_);
  Impl* impl = impl_.get();
  impl_->reader = std::thread([impl] { impl->io.run(); });
}

bool SocketStream::write(const std::uint8_t* data, std::size_t n) {
  if (!up_.load()) return false;
  boost::system::error_code ec;
  asio::write(impl_->socket, asio::buffer(data, n), ec);
  if (ec) {
    up_.store(false);
    if (impl_->on_down) impl_->on_down();
    return false;
  }
  return true;
}

}  // namespace orni::drivers::detail
