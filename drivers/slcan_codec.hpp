// SLCAN (Lawicel ASCII) codec for one line: standard 11-bit data frames only.
// Freestanding-friendly: no heap, no exceptions, no Boost; <cstddef>/<cstdint> only.
//
//   tIIIL<data>\r    t, 3 hex digits id (<= 7FF), 1 digit dlc (0..8), 2*dlc hex digits data
//   e.g. Frame{0x123, 3, {0x11, 0x22, 0x33}}  <->  "t1233112233\r"
//
// slcan_format writes upper-case hex. slcan_parse accepts upper- and lower-case hex (adapters
// differ), with or without the trailing '\r', and nothing else: no timestamp suffix, no
// extended ('T') or remote ('r', 'R') frames.
#pragma once

#include <cstddef>
#include <cstdint>

#include "protocols/rig.hpp"

namespace orni::drivers {

inline constexpr std::size_t kSlcanMaxLine = 1 + 3 + 1 + 16 + 1;  // 22: "t" id dlc data "\r"

enum class SlcanError : std::uint8_t {
  ok = 0,
  empty = 1,         // no characters (an empty line is an adapter ack, not a frame)
  not_a_frame = 2,   // first character is not 't' (a command reply or an unknown line)
  extended = 3,      // 'T': 29-bit frames are not part of the rig protocol
  remote = 4,        // 'r' / 'R': remote frames are not part of the rig protocol
  too_short = 5,     // fewer characters than "tIIIL" or than the dlc announces
  too_long = 6,      // characters after the data (e.g. a timestamp suffix)
  bad_hex = 7,       // a non-hex character in id or data
  bad_id = 8,        // id above 0x7FF
  bad_dlc = 9,       // dlc digit not 0..8
  bad_terminator = 10,  // a '\r' (or control character) anywhere but at the end
};

// The enumerator's name ("bad_hex", ...); "unknown" for a value outside the enum.
const char* to_string(SlcanError e);

// Writes f as one SLCAN line, '\r' included, into out. Returns the characters written
// (6 + 2 * dlc), or 0 and writes nothing if f.id > 0x7FF, f.dlc > 8 or cap is too small.
// No NUL terminator is written.
std::size_t slcan_format(const proto::Frame& f, char* out, std::size_t cap);

// Parses one line of n characters (a trailing '\r' is optional). On success sets out and
// returns ok; otherwise returns the reason and leaves out untouched. Reads at most n chars.
SlcanError slcan_parse(const char* line, std::size_t n, proto::Frame& out);

// The "Sx\r" command digit for a CAN bitrate in bit/s (S0 10k, S1 20k, S2 50k, S3 100k,
// S4 125k, S5 250k, S6 500k, S7 800k, S8 1M); -1 for a bitrate without one.
int slcan_bitrate_code(std::uint32_t bitrate);

}  // namespace orni::drivers
