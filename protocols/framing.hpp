// Serial framing of the rig wire protocol: how Frames travel on a plain serial link (UART,
// USB CDC). Freestanding: no heap, no exceptions; <cstdint>/<cstddef> only.
//
// Each Frame is one packet: its payload is COBS-encoded and the packet ends with a 0x00
// delimiter, the only zero byte on the wire, so a receiver resynchronises at the next 0x00
// after any error. A sender may put a 0x00 in front of a packet to end whatever garbage came
// before it; an empty packet (two delimiters in a row) is ignored.
//
//   payload (5..13 bytes):  id_lo  id_hi  dlc  data[dlc]  crc_lo  crc_hi
//     id:  little-endian, 11 bits (the upper 5 bits of id_hi must be 0)
//     dlc: 0..8, and the payload is exactly 5 + dlc bytes
//     crc: CRC-16/CCITT-FALSE (crc.hpp) over id_lo..data, little-endian
//   packet: COBS(payload) (payload + 1 bytes, at most 14) followed by 0x00 (at most 15 in all)
//
// Example: id 0x100, dlc 2, data {0x01, 0x00}
//   payload 00 01 02 01 00 E9 3A   ->  packet 01 04 01 02 01 03 E9 3A 00
#pragma once

#include <cstddef>
#include <cstdint>

#include "protocols/rig.hpp"

namespace orni::proto {

inline constexpr std::uint16_t kMaxFrameId = 0x7FF;
inline constexpr std::uint8_t kMaxDlc = 8;
inline constexpr std::size_t kMinPayload = 5;                    // id, dlc, crc
inline constexpr std::size_t kMaxPayload = kMinPayload + kMaxDlc;  // 13
inline constexpr std::size_t kMaxEncoded = kMaxPayload + 1;        // 14: COBS adds one byte
inline constexpr std::size_t kMaxPacket = kMaxEncoded + 1;         // 15: with the delimiter

// Bytes encode_packet writes for a frame with this dlc (delimiter included): dlc + 7.
constexpr std::size_t packet_size(std::uint8_t dlc) { return kMinPayload + dlc + 2; }

// Why a packet was refused.
enum class DecodeError : std::uint8_t {
  ok = 0,
  cobs_invalid = 1,  // a COBS code byte points past the end of the packet, or a zero inside it
  too_long = 2,      // more than kMaxEncoded bytes before a delimiter
  too_short = 3,     // the payload is shorter than kMinPayload (or the packet is empty)
  bad_crc = 4,       // the CRC-16 does not match
  bad_id = 5,        // CRC fine, but the id has bits above 0x7FF
  bad_dlc = 6,       // CRC fine, but dlc > 8 or the payload length is not 5 + dlc
};
inline constexpr std::size_t kDecodeErrorKinds = 7;  // including ok

// The enumerator's name ("bad_crc", ...); "unknown" for a value outside the enum.
const char* to_string(DecodeError e);

// Encodes f as one packet into out, delimiter included. Returns the bytes written
// (packet_size(f.dlc)), or 0 and writes nothing if f.id > 0x7FF, f.dlc > 8 or capacity is too
// small.
std::size_t encode_packet(const Frame& f, std::uint8_t* out, std::size_t capacity);

// Decodes one packet, given without its delimiter (n bytes, none of them may be 0x00). On
// success sets out and returns ok; otherwise returns the reason and leaves out untouched.
// Reads at most n bytes of packet, whatever they are.
//
// Checks, in order: length (too_short for n == 0, too_long for n > kMaxEncoded), COBS,
// payload length (too_short), CRC (bad_crc), then id (bad_id) and dlc (bad_dlc). The CRC comes
// before id and dlc so that line noise reads as bad_crc, and bad_id/bad_dlc mean a sender that
// framed a bad frame correctly.
DecodeError decode_packet(const std::uint8_t* packet, std::size_t n, Frame& out);

enum class FeedStatus : std::uint8_t {
  none = 0,   // nothing complete yet (or an empty packet, or bytes being discarded)
  frame = 1,  // a packet was completed and decoded: see frame
  error = 2,  // a packet was refused: see reason
};

struct FeedResult {
  FeedStatus status = FeedStatus::none;
  Frame frame{};                          // valid when status == frame
  DecodeError reason = DecodeError::ok;   // valid when status == error
};

// Counts since construction or reset_counters(); they wrap at 2^32.
struct DecoderCounters {
  std::uint32_t frames = 0;
  std::uint32_t errors[kDecodeErrorKinds] = {};  // indexed by DecodeError; errors[0] stays 0

  std::uint32_t of(DecodeError e) const {
    const auto i = static_cast<std::size_t>(e);
    return i < kDecodeErrorKinds ? errors[i] : 0;
  }
  std::uint32_t total_errors() const {
    std::uint32_t sum = 0;
    for (std::size_t i = 1; i < kDecodeErrorKinds; ++i) sum += errors[i];
    return sum;
  }
};

// Streaming decoder: bytes in, one at a time, as they come off the link. A fixed buffer of
// kMaxEncoded bytes; no heap. Every packet yields exactly one result when its delimiter
// arrives (a frame or an error), except an over-long one, which is reported as too_long as
// soon as it exceeds kMaxEncoded bytes and then discarded silently up to the next 0x00.
class PacketDecoder {
 public:
  FeedResult feed(std::uint8_t byte);

  // Drops a partial packet (e.g. when the link is reopened); keeps the counters.
  void reset() {
    len_ = 0;
    discarding_ = false;
  }
  void reset_counters() { counters_ = DecoderCounters{}; }

  const DecoderCounters& counters() const { return counters_; }
  std::uint32_t frames() const { return counters_.frames; }
  std::uint32_t errors(DecodeError e) const { return counters_.of(e); }
  std::uint32_t total_errors() const { return counters_.total_errors(); }

  // Bytes of the packet in progress (0 right after a delimiter).
  std::size_t pending() const { return len_; }

 private:
  FeedResult fail(DecodeError e);

  std::uint8_t buf_[kMaxEncoded] = {};
  std::size_t len_ = 0;
  bool discarding_ = false;
  DecoderCounters counters_{};
};

// The one feed loop: `n` bytes off a link into `decoder`; each packet they complete calls
// on_frame(const Frame&) or on_error(DecodeError). Templates, so freestanding (no heap, no
// std::function): the MCU's receive interrupt, the host's byte-stream links and the simulated
// rig's pty all read COBS through it.
template <class OnFrame, class OnError>
void feed_bytes(PacketDecoder& decoder, const std::uint8_t* bytes, std::size_t n,
                OnFrame&& on_frame, OnError&& on_error) {
  for (std::size_t i = 0; i < n; ++i) {
    const FeedResult r = decoder.feed(bytes[i]);
    if (r.status == FeedStatus::frame) {
      on_frame(r.frame);
    } else if (r.status == FeedStatus::error) {
      on_error(r.reason);
    }
  }
}

}  // namespace orni::proto
