// CRC-16/CCITT-FALSE and CRC-32/IEEE against their catalogue check values, other published
// vectors (cross-checked with Python's binascii.crc_hqx / binascii.crc32) and a plain bitwise
// implementation written here from the definitions.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

#include "protocols/crc.hpp"

namespace {

using orni::proto::crc16_ccitt;
using orni::proto::crc32;

std::vector<std::uint8_t> bytes(const char* s) {
  return std::vector<std::uint8_t>(s, s + std::strlen(s));
}

// Bitwise, MSB first, poly 0x1021, no reflection, no final xor.
std::uint16_t ref_crc16(const std::vector<std::uint8_t>& d, std::uint16_t crc = 0xFFFF) {
  for (std::uint8_t b : d) {
    crc = static_cast<std::uint16_t>(crc ^ (b << 8));
    for (int k = 0; k < 8; ++k) {
      const bool top = (crc & 0x8000) != 0;
      crc = static_cast<std::uint16_t>(crc << 1);
      if (top) crc = static_cast<std::uint16_t>(crc ^ 0x1021);
    }
  }
  return crc;
}

// Bitwise, reflected (LSB first), poly 0x04C11DB7 reversed = 0xEDB88320, init and xorout ~0.
std::uint32_t ref_crc32(const std::vector<std::uint8_t>& d) {
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::uint8_t b : d) {
    crc ^= b;
    for (int k = 0; k < 8; ++k) crc = (crc & 1u) ? (crc >> 1) ^ 0xEDB88320u : crc >> 1;
  }
  return crc ^ 0xFFFFFFFFu;
}

std::vector<std::uint8_t> random_bytes(std::mt19937& rng, std::size_t n) {
  std::vector<std::uint8_t> v(n);
  for (auto& b : v) b = static_cast<std::uint8_t>(rng());
  return v;
}

TEST(Crc16, CheckValue) {
  const auto d = bytes("123456789");
  EXPECT_EQ(crc16_ccitt(d.data(), d.size()), 0x29B1);
  EXPECT_EQ(ref_crc16(d), 0x29B1);  // the reference itself is right
}

TEST(Crc16, PublishedVectors) {
  const auto a = bytes("A");
  const auto fox = bytes("The quick brown fox jumps over the lazy dog");
  const std::vector<std::uint8_t> zeros(32, 0x00);
  EXPECT_EQ(crc16_ccitt(a.data(), a.size()), 0xB915);
  EXPECT_EQ(crc16_ccitt(fox.data(), fox.size()), 0x8FDD);
  EXPECT_EQ(crc16_ccitt(zeros.data(), zeros.size()), 0xF14C);
}

TEST(Crc16, EmptyInputReturnsInit) {
  EXPECT_EQ(crc16_ccitt(nullptr, 0), 0xFFFF);
  EXPECT_EQ(crc16_ccitt(nullptr, 0, 0x1234), 0x1234);
}

TEST(Crc16, MatchesBitwiseReference) {
  std::mt19937 rng(16);
  for (std::size_t n = 0; n < 300; ++n) {
    const auto d = random_bytes(rng, n);
    ASSERT_EQ(crc16_ccitt(d.data(), d.size()), ref_crc16(d)) << "n=" << n;
  }
  // Every single byte value (exercises every table entry).
  for (unsigned b = 0; b < 256; ++b) {
    const std::vector<std::uint8_t> d{static_cast<std::uint8_t>(b)};
    ASSERT_EQ(crc16_ccitt(d.data(), 1), ref_crc16(d)) << "byte " << b;
    ASSERT_EQ(crc16_ccitt(d.data(), 1, 0), ref_crc16(d, 0)) << "byte " << b;
  }
}

TEST(Crc16, IncrementalAtEverySplit) {
  std::mt19937 rng(17);
  const auto d = random_bytes(rng, 64);
  const std::uint16_t whole = crc16_ccitt(d.data(), d.size());
  for (std::size_t k = 0; k <= d.size(); ++k) {
    const std::uint16_t first = crc16_ccitt(d.data(), k);
    EXPECT_EQ(crc16_ccitt(d.data() + k, d.size() - k, first), whole) << "split at " << k;
  }
}

TEST(Crc16, AppendingTheCrcBigEndianLeavesZero) {
  // No reflection, no final xor: the register of message + CRC (MSB first) is 0.
  std::mt19937 rng(18);
  for (std::size_t n = 0; n < 40; ++n) {
    auto d = random_bytes(rng, n);
    const std::uint16_t c = crc16_ccitt(d.data(), d.size());
    d.push_back(static_cast<std::uint8_t>(c >> 8));
    d.push_back(static_cast<std::uint8_t>(c & 0xFF));
    EXPECT_EQ(crc16_ccitt(d.data(), d.size()), 0) << "n=" << n;
  }
}

TEST(Crc32, CheckValue) {
  const auto d = bytes("123456789");
  EXPECT_EQ(crc32(d.data(), d.size()), 0xCBF43926u);
  EXPECT_EQ(ref_crc32(d), 0xCBF43926u);
}

TEST(Crc32, PublishedVectors) {
  const auto a = bytes("a");
  const auto fox = bytes("The quick brown fox jumps over the lazy dog");
  const std::vector<std::uint8_t> zeros(32, 0x00);
  const std::vector<std::uint8_t> ones(32, 0xFF);
  EXPECT_EQ(crc32(a.data(), a.size()), 0xE8B7BE43u);
  EXPECT_EQ(crc32(fox.data(), fox.size()), 0x414FA339u);
  EXPECT_EQ(crc32(zeros.data(), zeros.size()), 0x190A55ADu);
  EXPECT_EQ(crc32(ones.data(), ones.size()), 0xFF6CAB0Bu);
}

TEST(Crc32, EmptyInputReturnsInit) {
  EXPECT_EQ(crc32(nullptr, 0), 0u);
  EXPECT_EQ(crc32(nullptr, 0, 0xCBF43926u), 0xCBF43926u);
}

TEST(Crc32, MatchesBitwiseReference) {
  std::mt19937 rng(32);
  for (std::size_t n = 0; n < 300; ++n) {
    const auto d = random_bytes(rng, n);
    ASSERT_EQ(crc32(d.data(), d.size()), ref_crc32(d)) << "n=" << n;
  }
  for (unsigned b = 0; b < 256; ++b) {
    const std::vector<std::uint8_t> d{static_cast<std::uint8_t>(b)};
    ASSERT_EQ(crc32(d.data(), 1), ref_crc32(d)) << "byte " << b;
  }
}

TEST(Crc32, IncrementalLikeZlib) {
  const auto d = bytes("123456789");
  for (std::size_t k = 0; k <= d.size(); ++k) {
    EXPECT_EQ(crc32(d.data() + k, d.size() - k, crc32(d.data(), k)), 0xCBF43926u)
        << "split at " << k;
  }
  // Three pieces, as a waveform table arrives in segments.
  std::mt19937 rng(33);
  const auto t = random_bytes(rng, 1000);
  std::uint32_t c = crc32(t.data(), 100);
  c = crc32(t.data() + 100, 555, c);
  c = crc32(t.data() + 655, 345, c);
  EXPECT_EQ(c, ref_crc32(t));
  // A sample at a time, as the firmware chains a table upload (1..3 pulses of 2 bytes).
  for (std::size_t piece : {2u, 4u, 6u}) {
    std::uint32_t chained = 0;
    for (std::size_t at = 0; at + piece <= 996; at += piece) {
      chained = crc32(t.data() + at, piece, chained);
    }
    EXPECT_EQ(chained, crc32(t.data(), 996)) << "pieces of " << piece;
  }
}

}  // namespace
