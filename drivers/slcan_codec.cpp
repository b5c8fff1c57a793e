#include "drivers/slcan_codec.hpp"

namespace orni::drivers {
namespace {

constexpr char kHex[] = "0123456789ABCDEF";

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

}  // namespace

const char* to_string(SlcanError e) {
  switch (e) {
    case SlcanError::ok: return "ok";
    case SlcanError::empty: return "empty";
    case SlcanError::not_a_frame: return "not_a_frame";
    case SlcanError::extended: return "extended";
    case SlcanError::remote: return "remote";
    case SlcanError::too_short: return "too_short";
    case SlcanError::too_long: return "too_long";
    case SlcanError::bad_hex: return "bad_hex";
    case SlcanError::bad_id: return "bad_id";
    case SlcanError::bad_dlc: return "bad_dlc";
    case SlcanError::bad_terminator: return "bad_terminator";
  }
  return "unknown";
}

std::size_t slcan_format(const proto::Frame& f, char* out, std::size_t cap) {
  if (f.id > 0x7FF || f.dlc > 8) return 0;
  const std::size_t n = 6 + 2 * static_cast<std::size_t>(f.dlc);
  if (out == nullptr || cap < n) return 0;
  std::size_t i = 0;
  out[i++] = 't';
  out[i++] = kHex[(f.id >> 8) & 0xF];
  out[i++] = kHex[(f.id >> 4) & 0xF];
  out[i++] = kHex[f.id & 0xF];
  out[i++] = static_cast<char>('0' + f.dlc);
  for (std::uint8_t k = 0; k < f.dlc; ++k) {
    out[i++] = kHex[f.data[k] >> 4];
    out[i++] = kHex[f.data[k] & 0xF];
  }
  out[i++] = '\r';
  return i;
}

SlcanError slcan_parse(const char* line, std::size_t n, proto::Frame& out) {
  if (line == nullptr || n == 0) return SlcanError::empty;
  if (line[n - 1] == '\r') --n;
  if (n == 0) return SlcanError::empty;
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(line[i]);
    if (c < 0x20 || c == 0x7F) return SlcanError::bad_terminator;
  }
  switch (line[0]) {
    case 't': break;
    case 'T': return SlcanError::extended;
    case 'r':
    case 'R': return SlcanError::remote;
    default: return SlcanError::not_a_frame;
  }
  if (n < 5) return SlcanError::too_short;
  int id = 0;
  for (std::size_t i = 1; i <= 3; ++i) {
    const int v = hex_value(line[i]);
    if (v < 0) return SlcanError::bad_hex;
    id = id * 16 + v;
  }
  if (id > 0x7FF) return SlcanError::bad_id;
  if (line[4] < '0' || line[4] > '8') return SlcanError::bad_dlc;
  const auto dlc = static_cast<std::uint8_t>(line[4] - '0');
  const std::size_t want = 5 + 2 * static_cast<std::size_t>(dlc);
  if (n < want) return SlcanError::too_short;
  if (n > want) return SlcanError::too_long;
  proto::Frame f{};
  f.id = static_cast<std::uint16_t>(id);
  f.dlc = dlc;
  for (std::uint8_t k = 0; k < dlc; ++k) {
    const int hi = hex_value(line[5 + 2 * k]);
    const int lo = hex_value(line[6 + 2 * k]);
    if (hi < 0 || lo < 0) return SlcanError::bad_hex;
    f.data[k] = static_cast<std::uint8_t>(hi * 16 + lo);
  }
  out = f;
  return SlcanError::ok;
}

int slcan_bitrate_code(std::uint32_t bitrate) {
  switch (bitrate) {
    case 10000: return 0;
    case 20000: return 1;
    case 50000: return 2;
    case 100000: return 3;
    case 125000: return 4;
    case 250000: return 5;
    case 500000: return 6;
    case 800000: return 7;
    case 1000000: return 8;
    default: return -1;
  }
}

}  // namespace orni::drivers
