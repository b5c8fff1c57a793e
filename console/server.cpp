#include "console/server.hpp"

#include <sys/random.h>

#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cstdio>
#include <deque>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "console/page.hpp"

namespace orni::console {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

Endpoint parse_endpoint(const std::string& text) {
  Endpoint e;
  std::string port = text;
  if (const auto colon = text.rfind(':'); colon != std::string::npos) {
    e.host = text.substr(0, colon);
    port = text.substr(colon + 1);
    if (e.host.empty()) throw std::invalid_argument("--console " + text + ": no host before ':'");
  }
  if (port.empty() || port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos ||
      std::stoul(port) > 65535) {
    throw std::invalid_argument("--console " + text + ": the port is not a number in 0..65535");
  }
  e.port = static_cast<std::uint16_t>(std::stoul(port));
  boost::system::error_code ec;
  asio::ip::make_address(e.host, ec);
  if (ec) throw std::invalid_argument("--console " + text + ": " + e.host + " is not an IP address");
  return e;
}

std::string random_token() {
  unsigned char b[16];
  std::size_t got = 0;
  while (got < sizeof b) {
    const ssize_t n = getrandom(b + got, sizeof b - got, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("console: getrandom failed: cannot make a token");
    }
    got += static_cast<std::size_t>(n);
  }
  static const char* hex = "0123456789abcdef";
  std::string s;
  for (unsigned char c : b) {
    s.push_back(hex[c >> 4]);
    s.push_back(hex[c & 15]);
  }
  return s;
}

namespace {

// Compares without stopping at the first difference (the time taken says nothing of where).
bool same_token(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d |= static_cast<unsigned char>(a[i] ^ b[i]);
  return d == 0;
}

// `name`'s value in a target's query string ("" when absent).
std::string query_value(std::string_view target, std::string_view name) {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return "";
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    const std::string_view kv = rest.substr(0, amp);
    if (kv.size() > name.size() && kv.substr(0, name.size()) == name && kv[name.size()] == '=') {
      return std::string(kv.substr(name.size() + 1));
    }
    if (amp == std::string_view::npos) break;
    rest = rest.substr(amp + 1);
  }
  return "";
}

std::string_view path_of(std::string_view target) { return target.substr(0, target.find('?')); }

std::string_view sv(beast::string_view s) { return {s.data(), s.size()}; }

}  // namespace

struct Server::Impl : std::enable_shared_from_this<Server::Impl> {
  class WsSession;
  class HttpSession;

  Impl(Hub& h, ServerOptions o) : hub(h), opt(std::move(o)), acceptor(io), timer(io) {}

  Hub& hub;
  ServerOptions opt;
  asio::io_context io;
  tcp::acceptor acceptor;
  asio::steady_timer timer;
  std::thread thread;
  std::vector<std::weak_ptr<WsSession>> pages;  // io thread only
  std::vector<std::weak_ptr<HttpSession>> conns;  // io thread only
  std::atomic<std::size_t> connections{0};
  mutable std::mutex stats_mu;
  ServerStats st;

  void log(const std::string& line) {
    if (opt.log) {
      opt.log(line);
    } else {
      std::fprintf(stderr, "%s\n", line.c_str());
    }
  }
  // One line per refusal: the first 50 of a kind, then every 1000th.
  void refused(std::uint64_t ServerStats::*counter, const std::string& line) {
    std::uint64_t n;
    {
      std::lock_guard lock(stats_mu);
      n = ++(st.*counter);
    }
    if (n <= 50) {
      log("console: refused " + line);
    } else if (n % 1000 == 0) {
      log("console: refused " + line + " (" + std::to_string(n) + " of this kind so far)");
    }
  }
  template <class F>
  void count(F f) {
    std::lock_guard lock(stats_mu);
    f(st);
  }

  void start();
  void accept();
  void tick();
  void shut_down();  // io thread: everything closed, so that io.run() returns
  // Set by shut_down. Cancelling the timer and closing the acceptor only reach waits still
  // pending: a frame tick or an accept that has completed but whose handler has not yet run
  // gets success and would start the next wait, so io.run() never ran out of work and
  // ~Server's join hung (seen once under load, in Server.ThePageNeedsTheToken). Every handler
  // looks here first. Only the io thread reads or writes it.
  bool stopping = false;
};

// One page's WebSocket: the snapshot, then frames; anything the page sends closes it.
class Server::Impl::WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(std::shared_ptr<Impl> server, tcp::socket&& s, std::string peer)
      : server_(std::move(server)), ws_(std::move(s)), peer_(std::move(peer)) {}
  ~WsSession() {
    server_->count([](ServerStats& s) { --s.clients; });
  }

  void start(http::request<http::string_body> req) {
    ws_.read_message_max(server_->opt.max_request_bytes);
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    server_->pages.push_back(shared_from_this());  // closed on shutdown even mid-handshake
    ws_.async_accept(req, [self = shared_from_this()](beast::error_code ec) {
      if (ec) return;
      self->open_ = true;
      self->send(std::make_shared<const std::string>(self->server_->hub.snapshot()));
      self->read();
    });
  }

  void send(std::shared_ptr<const std::string> m) {
    if (!open_) return;
    if (queue_.size() >= server_->opt.max_queued_frames) {
      server_->count([](ServerStats& s) { ++s.frames_dropped; });
      return;
    }
    queue_.push_back(std::move(m));
    if (queue_.size() == 1) write();
  }

  void close() { beast::get_lowest_layer(ws_).close(); }

 private:
  void write() {
    ws_.text(true);
    ws_.async_write(asio::buffer(*queue_.front()),
                    [self = shared_from_this()](beast::error_code ec, std::size_t) {
                      if (ec) return;
                      self->server_->count([](ServerStats& s) { ++s.frames_sent; });
                      self->queue_.pop_front();
                      if (!self->queue_.empty()) self->write();
                    });
  }

  void read() {
    ws_.async_read(in_, [self = shared_from_this()](beast::error_code ec, std::size_t n) {
      self->on_read(ec, n);
    });
  }

  void on_read(beast::error_code ec, std::size_t n) {
    if (ec == websocket::error::closed || ec == asio::error::operation_aborted ||
        ec == beast::error::timeout || ec == asio::error::eof ||
        ec == asio::error::connection_reset) {
      return;
    }
    if (ec == websocket::error::message_too_big || ec == websocket::error::buffer_overflow) {
      server_->refused(&ServerStats::refused_oversized,
                       "a WebSocket message over " + std::to_string(server_->opt.max_request_bytes) +
                           " bytes from " + peer_ + ": closed (1009)");
      return;  // Beast has sent the close
    }
    if (ec) {
      server_->refused(&ServerStats::refused_malformed,
                       "a malformed WebSocket frame from " + peer_ + " (" + ec.message() + "): closed");
      return;
    }
    server_->refused(&ServerStats::refused_malformed,
                     "a WebSocket message of " + std::to_string(n) + " bytes from " + peer_ +
                         ": the page sends nothing there; closed (1008)");
    in_.consume(in_.size());
    ws_.async_close(websocket::close_code::policy_error,
                    [self = shared_from_this()](beast::error_code) {});
  }

  std::shared_ptr<Impl> server_;
  websocket::stream<beast::tcp_stream> ws_;
  std::string peer_;
  beast::flat_buffer in_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  bool open_ = false;  // the handshake is done
};

// One HTTP connection: requests in turn, until one is refused or the peer goes.
class Server::Impl::HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(std::shared_ptr<Impl> server, tcp::socket&& s)
      : server_(std::move(server)), stream_(std::move(s)) {
    boost::system::error_code ec;
    const auto ep = stream_.socket().remote_endpoint(ec);
    peer_ = ec ? "?" : ep.address().to_string() + ":" + std::to_string(ep.port());
  }
  ~HttpSession() { --server_->connections; }

  void close() { stream_.close(); }

  void read() {
    parser_.emplace();
    parser_->header_limit(static_cast<std::uint32_t>(server_->opt.max_request_bytes));
    parser_->body_limit(server_->opt.max_request_bytes);
    stream_.expires_after(std::chrono::seconds(10));
    http::async_read(stream_, buffer_, *parser_,
                     [self = shared_from_this()](beast::error_code ec, std::size_t) {
                       self->on_read(ec);
                     });
  }

 private:
  using Response = http::response<http::string_body>;

  void on_read(beast::error_code ec) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
        ec == asio::error::eof || ec == asio::error::connection_reset ||
        ec == asio::error::operation_aborted) {
      return;
    }
    if (ec == http::error::header_limit || ec == http::error::body_limit ||
        ec == http::error::buffer_overflow) {
      server_->refused(&ServerStats::refused_oversized,
                       "a request over " + std::to_string(server_->opt.max_request_bytes) +
                           " bytes from " + peer_ + ": 413");
      return reply(http::status::payload_too_large, "request too large\n", false);
    }
    if (ec) {
      server_->refused(&ServerStats::refused_malformed,
                       "a malformed request from " + peer_ + " (" + ec.message() + "): 400");
      return reply(http::status::bad_request, "malformed request\n", false);
    }
    route(parser_->release());
  }

  // The token in the query or the X-Orni-Token header; 401 or 403 sent when it is not right.
  bool authorised(const http::request<http::string_body>& req) {
    std::string t = query_value(sv(req.target()), "token");
    if (t.empty()) t = std::string(req["X-Orni-Token"]);
    const std::string what = std::string(req.method_string()) + " " +
                             std::string(path_of(sv(req.target()))) + " from " + peer_;
    if (t.empty()) {
      server_->refused(&ServerStats::refused_token, what + " without the token: 401");
      reply(http::status::unauthorized, "the console's token is missing\n", false);
      return false;
    }
    if (!same_token(t, server_->opt.token)) {
      server_->refused(&ServerStats::refused_token, what + " with a wrong token: 403");
      reply(http::status::forbidden, "wrong token\n", false);
      return false;
    }
    return true;
  }

  void route(http::request<http::string_body> req) {
    const std::string_view path = path_of(sv(req.target()));
    const bool get = req.method() == http::verb::get;
    const bool post = req.method() == http::verb::post;
    if (path != "/" && path != "/ws" && path != "/snapshot" && path != "/stop") {
      server_->refused(&ServerStats::refused_malformed,
                       "an unknown path " + std::string(path).substr(0, 80) + " from " + peer_ + ": 404");
      return reply(http::status::not_found, "not found\n", req.keep_alive());
    }
    if ((path == "/stop") != post || (!get && !post)) {
      server_->refused(&ServerStats::refused_malformed,
                       std::string(req.method_string()) + " " + std::string(path) + " from " +
                           peer_ + ": 405");
      return reply(http::status::method_not_allowed, "method not allowed\n", false);
    }
    if (!authorised(req)) return;
    if (path == "/ws") return upgrade(std::move(req));
    if (path == "/stop") {
      server_->hub.request_stop();
      server_->count([](ServerStats& s) { ++s.stops; });
      server_->log("console: Stop requested by the operator (" + peer_ + ")");
      return reply(http::status::accepted, "{\"stop\":\"requested\"}", req.keep_alive(),
                   "application/json");
    }
    if (path == "/snapshot") {
      return reply(http::status::ok, server_->hub.snapshot(), req.keep_alive(), "application/json");
    }
    server_->count([](ServerStats& s) { ++s.pages_served; });
    reply(http::status::ok, std::string(kPageHtml), req.keep_alive(), "text/html; charset=utf-8");
  }

  void upgrade(http::request<http::string_body> req) {
    if (!websocket::is_upgrade(req)) {
      server_->refused(&ServerStats::refused_malformed, "GET /ws from " + peer_ + " without an upgrade: 400");
      return reply(http::status::bad_request, "a WebSocket upgrade is expected here\n", false);
    }
    bool busy = false;
    server_->count([&](ServerStats& s) {
      busy = s.clients >= server_->opt.max_clients;
      if (!busy) {
        ++s.clients;
        ++s.clients_total;
      }
    });
    if (busy) {
      server_->refused(&ServerStats::refused_busy,
                       "a page from " + peer_ + ": " + std::to_string(server_->opt.max_clients) +
                           " pages are open already: 503");
      return reply(http::status::service_unavailable, "too many pages open\n", false);
    }
    stream_.expires_never();
    std::make_shared<WsSession>(server_, stream_.release_socket(), peer_)->start(std::move(req));
  }

  void reply(http::status code, std::string body, bool keep_alive,
             const char* type = "text/plain; charset=utf-8") {
    auto res = std::make_shared<Response>(code, 11);
    res->set(http::field::server, "orni");
    res->set(http::field::content_type, type);
    res->set(http::field::cache_control, "no-store");
    res->keep_alive(keep_alive);
    res->body() = std::move(body);
    res->prepare_payload();
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res, keep_alive](beast::error_code ec, std::size_t) {
                        if (ec) return;
                        if (keep_alive) return self->read();
                        beast::error_code ignored;
                        self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
                      });
  }

  std::shared_ptr<Impl> server_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_{8192};
  std::optional<http::request_parser<http::string_body>> parser_;
  std::string peer_;
};

void Server::Impl::start() {
  const tcp::endpoint ep(asio::ip::make_address(opt.at.host), opt.at.port);
  boost::system::error_code ec;
  acceptor.open(ep.protocol(), ec);
  if (!ec) acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(ep, ec);
  if (!ec) acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    throw std::runtime_error("console: cannot listen on " + opt.at.host + ":" +
                             std::to_string(opt.at.port) + ": " + ec.message());
  }
  accept();
  tick();
  thread = std::thread([self = shared_from_this()] { self->io.run(); });
}

void Server::Impl::accept() {
  acceptor.async_accept([self = shared_from_this()](beast::error_code ec, tcp::socket s) {
    if (ec == asio::error::operation_aborted || self->stopping) return;  // s closes with it
    if (!ec) {
      if (self->connections.load() >= self->opt.max_connections) {
        self->refused(&ServerStats::refused_busy,
                      "a connection: " + std::to_string(self->opt.max_connections) +
                          " are open already: closed");
        beast::error_code ignored;
        s.close(ignored);
      } else {
        ++self->connections;
        auto c = std::make_shared<HttpSession>(self, std::move(s));
        std::erase_if(self->conns, [](const std::weak_ptr<HttpSession>& w) { return w.expired(); });
        self->conns.push_back(c);
        c->read();
      }
    }
    self->accept();
  });
}

// Every frame period: what the hub has, to every page (built only when a page is open; the
// hub's ring is emptied either way).
void Server::Impl::tick() {
  timer.expires_after(opt.frame_period);
  timer.async_wait([self = shared_from_this()](beast::error_code ec) {
    if (ec || self->stopping) return;
    std::erase_if(self->pages, [](const std::weak_ptr<WsSession>& w) { return w.expired(); });
    const auto frame = std::make_shared<const std::string>(self->hub.frame());
    for (const auto& w : self->pages) {
      if (auto p = w.lock()) p->send(frame);
    }
    self->tick();
  });
}

Server::Server(Hub& hub, ServerOptions options) {
  if (options.token.empty()) options.token = random_token();
  impl_ = std::make_shared<Impl>(hub, std::move(options));
  impl_->start();
}

void Server::Impl::shut_down() {
  stopping = true;
  beast::error_code ignored;
  acceptor.close(ignored);
  timer.cancel();
  for (const auto& w : pages) {
    if (auto p = w.lock()) p->close();
  }
  for (const auto& w : conns) {
    if (auto c = w.lock()) c->close();
  }
}

Server::~Server() {
  asio::post(impl_->io, [impl = impl_.get()] { impl->shut_down(); });
  if (impl_->thread.joinable()) impl_->thread.join();
}

std::uint16_t Server::port() const { return impl_->acceptor.local_endpoint().port(); }
const std::string& Server::token() const { return impl_->opt.token; }

std::string Server::url() const {
  std::string host = impl_->opt.at.host;
  if (host.find(':') != std::string::npos) host = "[" + host + "]";
  return "http://" + host + ":" + std::to_string(port()) + "/?token=" + token();
}

ServerStats Server::stats() const {
  std::lock_guard lock(impl_->stats_mu);
  return impl_->st;
}

}  // namespace orni::console
