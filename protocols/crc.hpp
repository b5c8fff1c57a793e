// CRCs of the rig wire protocol. Freestanding: no heap, no exceptions; <cstdint>/<cstddef> only.
//
// crc16_ccitt: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected, no final xor). It
//   protects every packet on the plain serial link (see framing.hpp). Check value: "123456789"
//   gives 0x29B1. Having no final xor, it chains: crc16_ccitt(b, nb, crc16_ccitt(a, na)) is the
//   CRC of a followed by b.
// crc32: CRC-32/IEEE exactly as zlib's crc32() (poly 0x04C11DB7 reflected, init and final xor
//   0xFFFFFFFF). It checks waveform tables (table_end.crc32) and the committed limits
//   (ConfigKey::limits_crc32). Check value: "123456789" gives 0xCBF43926. Like zlib, `init` is a
//   previous result (0 to start), so crc32(b, nb, crc32(a, na)) is the CRC of a followed by b.
//
// Both are table-driven, one table lookup per byte. The tables are constexpr (computed by the
// compiler, 512 B and 1 KiB of const data): on the MCU they sit in flash, cost no RAM and no
// start-up time, and a byte costs a few cycles instead of eight shift-and-xor rounds. That
// matters for crc32 over a whole waveform table (thousands of bytes, chained 2 to 6 at a time as
// the table_data samples arrive); 1.5 KiB of a 64 KiB flash budget is cheap.
#pragma once

#include <cstddef>
#include <cstdint>

namespace orni::proto {

std::uint16_t crc16_ccitt(const std::uint8_t* data, std::size_t n, std::uint16_t init = 0xFFFF);
std::uint32_t crc32(const std::uint8_t* data, std::size_t n, std::uint32_t init = 0);

}  // namespace orni::proto
