// The live console's server: HTTP and WebSocket (Boost.Beast) on one thread of its own, the
// only place in Orni that speaks HTTP.
//
//   GET  /?token=T         the page (console/page.html, embedded in the binary)
//   GET  /ws?token=T       WebSocket upgrade: the hub's snapshot, then a frame every 20 ms
//   GET  /snapshot?token=T the snapshot as JSON
//   POST /stop             with header X-Orni-Token: T (or ?token=T): the operator's Stop
//
// The token is 128 random bits (getrandom(2)), printed once in the URL at start. A request
// without it gets 401, with a wrong one 403; a request the parser refuses 400; a request or a
// WebSocket message from a page over `max_request_bytes` 413 or a close (1009); a page sending
// anything else over its WebSocket (it has nothing to say there) a close (1008); more than
// `max_clients` pages 503. None of these changes anything, and each is logged as one line (the
// first 50 of each kind, then every 1000th, so a flood cannot fill the disk).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "console/hub.hpp"

namespace orni::console {

struct Endpoint {
  std::string host = "127.0.0.1";
  std::uint16_t port = 0;  // 0: the system picks one
};
// `[HOST:]PORT`: std::invalid_argument naming what is wrong.
Endpoint parse_endpoint(const std::string& text);

// 128 bits from getrandom(2) as 32 hex digits; std::runtime_error if the kernel refuses.
std::string random_token();

struct ServerOptions {
  Endpoint at;
  std::string token;                     // empty: random_token()
  std::size_t max_clients = 8;           // WebSocket pages at once
  std::size_t max_connections = 32;      // HTTP connections at once (pages included)
  std::size_t max_request_bytes = 4096;  // a request's header or body; a page's message
  std::chrono::milliseconds frame_period{20};
  std::size_t max_queued_frames = 64;    // per page; beyond, frames are dropped and counted
  std::function<void(const std::string&)> log;  // one line each; empty: stderr
};

struct ServerStats {
  std::uint64_t pages_served = 0;
  std::uint64_t clients = 0;            // WebSocket pages connected now
  std::uint64_t clients_total = 0;
  std::uint64_t frames_sent = 0;
  std::uint64_t frames_dropped = 0;     // a page too slow to take them
  std::uint64_t stops = 0;
  std::uint64_t refused_token = 0;      // 401 and 403
  std::uint64_t refused_malformed = 0;  // 400, 404, 405, and WebSocket protocol errors
  std::uint64_t refused_oversized = 0;  // 413 and WebSocket 1009
  std::uint64_t refused_busy = 0;       // 503
};

class Server {
 public:
  // Binds and starts serving; std::runtime_error (one line) when it cannot bind.
  Server(Hub& hub, ServerOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  std::uint16_t port() const;
  const std::string& token() const;
  std::string url() const;  // http://HOST:PORT/?token=T
  ServerStats stats() const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace orni::console
