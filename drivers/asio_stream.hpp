// Private to drivers/: the Asio half that SerialPort and SocketStream share. One stream on its
// own io_context, read by a reader thread (callbacks run there), written by the sender thread.
// Included only by their .cpp files, so Asio stays out of the public headers.
#pragma once

#include <utility>  // must precede Boost.Asio with Boost 1.74 / GCC 12 / C++20

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/write.hpp>
#include <boost/system/error_code.hpp>
#include <thread>

#include "drivers/byte_stream.hpp"

namespace orni::drivers::detail {

template <class Stream>
struct AsioStream {
  boost::asio::io_context io;
  Stream stream{io};
  std::thread reader;
  std::uint8_t buf[512] = {};
  ByteStream::OnBytes on_bytes;
  ByteStream::OnDown on_down;

  // The first read is started on the calling (opening) thread, so that Asio puts the
  // descriptor in non-blocking mode before any concurrent write(); after that the reader
  // thread only runs the io_context and the sender thread only writes.
  void start(ByteStream::OnBytes bytes, ByteStream::OnDown down, std::atomic<bool>* up) {
    on_bytes = std::move(bytes);
    on_down = std::move(down);
    read_more(up);
    reader = std::thread([this] { io.run(); });
  }

  void stop() {
    io.stop();
    if (reader.joinable()) reader.join();
  }

  bool write(const std::uint8_t* data, std::size_t n, std::atomic<bool>* up) {
    if (!up->load()) return false;
    boost::system::error_code ec;
    boost::asio::write(stream, boost::asio::buffer(data, n), ec);
    if (ec) {
      went_down(up);
      return false;
    }
    return true;
  }

 private:
  void went_down(std::atomic<bool>* up) {
    up->store(false);
    if (on_down) on_down();
  }

  void read_more(std::atomic<bool>* up) {
    stream.async_read_some(boost::asio::buffer(buf),
                           [this, up](const boost::system::error_code& ec, std::size_t n) {
                             if (n > 0) on_bytes(buf, n);
                             if (ec) {
                               if (ec != boost::asio::error::operation_aborted) went_down(up);
                               return;
                             }
                             read_more(up);
                           });
  }
};

}  // namespace orni::drivers::detail
