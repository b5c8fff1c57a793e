#include "drivers/link.hpp"

#include <stdexcept>
#include <string_view>

#include "drivers/links_impl.hpp"

namespace orni::drivers {

Link::~Link() = default;

bool Link::send_bytes(const std::uint8_t*, std::size_t) { return false; }

namespace {

constexpr std::uint32_t kBauds[] = {1200,   1800,   2400,    4800,    9600,    19200,
                                    38400,  57600,  115200,  230400,  460800,  500000,
                                    576000, 921600, 1000000, 1152000, 2000000, 3000000,
                                    3500000, 4000000};

std::string baud_list() {
  std::string s;
  for (auto b : kBauds) {
    if (!s.empty()) s += ' ';
    s += std::to_string(b);
  }
  return s;
}

[[noreturn]] void bad(const std::string& spec, const std::string& what) {
  throw std::invalid_argument("link '" + spec + "': " + what);
}

std::uint32_t parse_baud(const std::string& spec, std::string_view text) {
  if (text.empty() || text.size() > 8) bad(spec, "bad baud '" + std::string(text) + "'; accepted: " + baud_list());
  std::uint32_t v = 0;
  for (char c : text) {
    if (c < '0' || c > '9') bad(spec, "bad baud '" + std::string(text) + "'; accepted: " + baud_list());
    v = v * 10 + static_cast<std::uint32_t>(c - '0');
  }
  if (!is_accepted_baud(v)) {
    bad(spec, "bad baud " + std::to_string(v) + " (not a standard termios rate); accepted: " + baud_list());
  }
  return v;
}

// "PATH@BAUD" or "PATH" (baud optional unless required).
void parse_path_baud(const std::string& spec, std::string_view rest, bool baud_required,
                     std::uint32_t default_baud, LinkSpec& out) {
  const auto at = rest.rfind('@');
  std::string_view path = at == std::string_view::npos ? rest : rest.substr(0, at);
  if (path.empty()) bad(spec, "missing device path (e.g. serial:/dev/ttyACM0@1000000)");
  out.path = std::string(path);
  if (at == std::string_view::npos) {
    if (baud_required) bad(spec, "missing baud (PATH@BAUD); accepted: " + baud_list());
    out.baud = default_baud;
  } else {
    out.baud = parse_baud(spec, rest.substr(at + 1));
  }
}

constexpr const char* kExpected =
    "expected loopback, serial:PATH@BAUD, slcan:PATH[@BAUD], socketcan:IF, tcp:HOST:PORT or "
    "unix:PATH";

// "HOST:PORT", "[V6ADDR]:PORT".
void parse_host_port(const std::string& spec, std::string_view rest, LinkSpec& out) {
  const auto colon = rest.rfind(':');
  if (colon == std::string_view::npos) bad(spec, "missing port (tcp:HOST:PORT)");
  std::string_view host = rest.substr(0, colon);
  const std::string_view port = rest.substr(colon + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  } else if (host.find(':') != std::string_view::npos) {
    bad(spec, "an IPv6 address goes in brackets (tcp:[::1]:PORT)");
  }
  if (host.empty()) bad(spec, "missing host (tcp:HOST:PORT, e.g. tcp:127.0.0.1:5555)");
  for (char c : host) {
    if (c <= ' ' || c == '/' || c == '@' || c == '[' || c == ']') {
      bad(spec, "bad host '" + std::string(host) + "'");
    }
  }
  if (port.empty()) bad(spec, "missing port (tcp:HOST:PORT)");
  std::uint32_t v = 0;
  for (char c : port) {
    if (c < '0' || c > '9' || v > 65535) {
      bad(spec, "bad port '" + std::string(port) + "' (1..65535)");
    }
    v = v * 10 + static_cast<std::uint32_t>(c - '0');
  }
  if (v == 0 || v > 65535) bad(spec, "bad port '" + std::string(port) + "' (1..65535)");
  out.path = std::string(host);
  out.port = static_cast<std::uint16_t>(v);
}

}  // namespace

const std::uint32_t* accepted_baud_rates(std::size_t& count) {
  count = sizeof(kBauds) / sizeof(kBauds[0]);
  return kBauds;
}

bool is_accepted_baud(std::uint32_t baud) {
  for (auto b : kBauds) {
    if (b == baud) return true;
  }
  return false;
}

LinkSpec parse_link_spec(const std::string& spec) {
  LinkSpec out;
  const std::string_view s(spec);
  if (s.empty()) bad(spec, std::string("empty link spec; ") + kExpected);
  if (s == "loopback") {
    out.kind = LinkSpec::Kind::loopback;
    return out;
  }
  const auto colon = s.find(':');
  const std::string_view scheme = colon == std::string_view::npos ? s : s.substr(0, colon);
  const std::string_view rest = colon == std::string_view::npos ? std::string_view{} : s.substr(colon + 1);
  if (scheme == "serial") {
    out.kind = LinkSpec::Kind::serial;
    parse_path_baud(spec, rest, true, 0, out);
  } else if (scheme == "slcan") {
    out.kind = LinkSpec::Kind::slcan;
    parse_path_baud(spec, rest, false, 115200, out);
  } else if (scheme == "socketcan") {
    out.kind = LinkSpec::Kind::socketcan;
    if (rest.empty()) bad(spec, "missing interface name (e.g. socketcan:can0)");
    // IFNAMSIZ is 16 including the NUL.
    if (rest.size() > 15) bad(spec, "interface name longer than 15 characters");
    for (char c : rest) {
      if (c == '/' || c == '@' || c == ':' || c <= ' ') {
        bad(spec, "bad interface name '" + std::string(rest) + "'");
      }
    }
    out.path = std::string(rest);
  } else if (scheme == "tcp") {
    out.kind = LinkSpec::Kind::tcp;
    parse_host_port(spec, rest, out);
  } else if (scheme == "unix") {
    out.kind = LinkSpec::Kind::unix_socket;
    if (rest.empty()) bad(spec, "missing socket path (e.g. unix:/tmp/rig.sock)");
    // sockaddr_un.sun_path holds 108 bytes including the NUL.
    if (rest.size() > 107) bad(spec, "socket path longer than 107 characters");
    out.path = std::string(rest);
  } else if (scheme == "loopback") {
    bad(spec, "loopback takes no arguments");
  } else {
    bad(spec, "unknown scheme '" + std::string(scheme) + "'; " + kExpected);
  }
  return out;
}

std::unique_ptr<Link> open_link(const std::string& spec) {
  const LinkSpec ls = parse_link_spec(spec);
  switch (ls.kind) {
    case LinkSpec::Kind::loopback: return make_loopback_self();
    case LinkSpec::Kind::serial: return detail::open_serial(ls.path, ls.baud);
    case LinkSpec::Kind::slcan: return detail::open_slcan(ls.path, ls.baud);
    case LinkSpec::Kind::socketcan: return detail::open_socketcan(ls.path);
    case LinkSpec::Kind::tcp: return detail::open_tcp(ls.path, ls.port);
    case LinkSpec::Kind::unix_socket: return detail::open_unix(ls.path);
  }
  throw std::invalid_argument("link '" + spec + "': unknown kind");
}

}  // namespace orni::drivers
