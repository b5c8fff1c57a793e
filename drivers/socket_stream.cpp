#include <utility>  // must precede Boost.Asio with Boost 1.74 / GCC 12 / C++20

#include "drivers/socket_stream.hpp"

#include <boost/asio/connect.hpp>
#include <boost/asio/generic/stream_protocol.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/local/stream_protocol.hpp>
#include <boost/system/error_code.hpp>
#include <stdexcept>

#include "drivers/asio_stream.hpp"

namespace orni::drivers::detail {

namespace asio = boost::asio;

struct SocketStream::Impl : AsioStream<asio::generic::stream_protocol::socket> {};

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
  impl->stream = asio::generic::stream_protocol::socket(std::move(tcp));
  return std::unique_ptr<SocketStream>(new SocketStream(std::move(impl)));
}

std::unique_ptr<SocketStream> SocketStream::connect_unix(const std::string& label,
                                                         const std::string& path) {
  auto impl = std::make_unique<Impl>();
  boost::system::error_code ec;
  asio::local::stream_protocol::socket local(impl->io);
  local.connect(asio::local::stream_protocol::endpoint(path), ec);
  if (ec) throw std::runtime_error(label + ": cannot connect to " + path + ": " + ec.message());
  impl->stream = asio::generic::stream_protocol::socket(std::move(local));
  return std::unique_ptr<SocketStream>(new SocketStream(std::move(impl)));
}

SocketStream::~SocketStream() {
  stop();
  boost::system::error_code ec;
  impl_->stream.shutdown(asio::socket_base::shutdown_both, ec);
  impl_->stream.close(ec);
}

void SocketStream::stop() { impl_->stop(); }

void SocketStream::start(OnBytes on_bytes, OnDown on_down) {
  impl_->start(std::move(on_bytes), std::move(on_down), &up_);
}

bool SocketStream::write(const std::uint8_t* data, std::size_t n) {
  return impl_->write(data, n, &up_);
}

}  // namespace orni::drivers::detail
