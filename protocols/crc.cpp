#include "protocols/crc.hpp"

namespace orni::proto {
namespace {

struct Crc16Table {
  std::uint16_t v[256];
};
struct Crc32Table {
  std::uint32_t v[256];
};

// Entry b is the CRC register after shifting byte b through (MSB first for CRC-16, reflected
// LSB first for CRC-32), computed bitwise at compile time.
constexpr Crc16Table make_crc16_table() {
  Crc16Table t{};
  for (unsigned b = 0; b < 256; ++b) {
    std::uint16_t r = static_cast<std::uint16_t>(b << 8);
    for (int k = 0; k < 8; ++k) {
      r = (r & 0x8000u) ? static_cast<std::uint16_t>((r << 1) ^ 0x1021u)
                        : static_cast<std::uint16_t>(r << 1);
    }
    t.v[b] = r;
  }
  return t;
}

constexpr Crc32Table make_crc32_table() {
  Crc32Table t{};
  for (std::uint32_t b = 0; b < 256; ++b) {
    std::uint32_t r = b;
    for (int k = 0; k < 8; ++k) r = (r & 1u) ? (r >> 1) ^ 0xEDB88320u : (r >> 1);
    t.v[b] = r;
  }
  return t;
}

constexpr Crc16Table kCrc16 = make_crc16_table();
constexpr Crc32Table kCrc32 = make_crc32_table();

constexpr std::uint16_t crc16_impl(const std::uint8_t* data, std::size_t n, std::uint16_t crc) {
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned idx = ((crc >> 8) ^ data[i]) & 0xFFu;
    crc = static_cast<std::uint16_t>((crc << 8) ^ kCrc16.v[idx]);
  }
  return crc;
}

constexpr std::uint32_t crc32_impl(const std::uint8_t* data, std::size_t n, std::uint32_t init) {
  std::uint32_t crc = ~init;
  for (std::size_t i = 0; i < n; ++i) crc = (crc >> 8) ^ kCrc32.v[(crc ^ data[i]) & 0xFFu];
  return ~crc;
}

// The catalogue check values, verified by the compiler.
constexpr std::uint8_t kCheck[9] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
static_assert(crc16_impl(kCheck, 9, 0xFFFF) == 0x29B1);
static_assert(crc32_impl(kCheck, 9, 0) == 0xCBF43926u);
static_assert(crc32_impl(kCheck + 4, 5, crc32_impl(kCheck, 4, 0)) == 0xCBF43926u);

}  // namespace

std::uint16_t crc16_ccitt(const std::uint8_t* data, std::size_t n, std::uint16_t init) {
  return crc16_impl(data, n, init);
}

std::uint32_t crc32(const std::uint8_t* data, std::size_t n, std::uint32_t init) {
  return crc32_impl(data, n, init);
}

}  // namespace orni::proto
