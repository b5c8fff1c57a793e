// Test helper: frames with recognisable data, and their serial packets (COBS + CRC), for the
// byte-stream link tests (serial pty, TCP and Unix sockets).
#pragma once

#include <cstdint>
#include <vector>

#include "protocols/framing.hpp"

namespace orni::drivers::testing {

inline std::vector<std::uint8_t> packet(const proto::Frame& f) {
  std::uint8_t buf[proto::kMaxPacket];
  const std::size_t n = proto::encode_packet(f, buf, sizeof buf);
  return {buf, buf + n};
}

inline proto::Frame frame(std::uint16_t id, std::uint8_t dlc, std::uint8_t seed) {
  proto::Frame f{};
  f.id = id;
  f.dlc = dlc;
  for (std::uint8_t i = 0; i < dlc; ++i) f.data[i] = static_cast<std::uint8_t>(seed + i * 13);
  return f;
}

}  // namespace orni::drivers::testing
