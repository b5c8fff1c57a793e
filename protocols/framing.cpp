#include "protocols/framing.hpp"

#include <cstring>

#include "protocols/crc.hpp"

namespace orni::proto {
namespace {

// Every payload fits in one COBS block (a code byte counts at most 254 data bytes), so an
// encoded payload is always exactly one byte longer.
static_assert(kMaxPayload < 254);

// COBS-encodes n (<= kMaxPayload) bytes into out (room for n + 1), returning n + 1.
std::size_t cobs_encode(const std::uint8_t* in, std::size_t n, std::uint8_t* out) {
  std::size_t code_at = 0;  // where the current block's code byte goes
  std::size_t w = 1;
  std::uint8_t code = 1;  // 1 + bytes in the current block
  for (std::size_t i = 0; i < n; ++i) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = w++;
      code = 1;
    } else {
      out[w++] = in[i];
      ++code;
    }
  }
  out[code_at] = code;
  return w;
}

// Decodes a COBS packet (no delimiter) into out (capacity cap). Reads only in[0..n) and
// writes only out[0..cap).
DecodeError cobs_decode(const std::uint8_t* in, std::size_t n, std::uint8_t* out,
                        std::size_t cap, std::size_t& out_len) {
  std::size_t i = 0;
  std::size_t w = 0;
  while (i < n) {
    const std::uint8_t code = in[i++];
    if (code == 0) return DecodeError::cobs_invalid;
    const std::size_t run = code - 1u;
    if (run > n - i) return DecodeError::cobs_invalid;  // the block runs past the end
    for (std::size_t k = 0; k < run; ++k) {
      const std::uint8_t b = in[i++];
      if (b == 0) return DecodeError::cobs_invalid;
      if (w == cap) return DecodeError::too_long;
      out[w++] = b;
    }
    // A block shorter than 254 stands for its bytes and a zero, except the last one.
    if (code != 0xFF && i < n) {
      if (w == cap) return DecodeError::too_long;
      out[w++] = 0;
    }
  }
  out_len = w;
  return DecodeError::ok;
}

}  // namespace

const char* to_string(DecodeError e) {
  switch (e) {
    case DecodeError::ok: return "ok";
    case DecodeError::cobs_invalid: return "cobs_invalid";
    case DecodeError::too_long: return "too_long";
    case DecodeError::too_short: return "too_short";
    case DecodeError::bad_crc: return "bad_crc";
    case DecodeError::bad_id: return "bad_id";
    case DecodeError::bad_dlc: return "bad_dlc";
  }
  return "unknown";
}

std::size_t encode_packet(const Frame& f, std::uint8_t* out, std::size_t capacity) {
  if (f.id > kMaxFrameId || f.dlc > kMaxDlc) return 0;
  const std::size_t total = packet_size(f.dlc);
  if (out == nullptr || capacity < total) return 0;

  std::uint8_t payload[kMaxPayload];
  payload[0] = static_cast<std::uint8_t>(f.id & 0xFFu);
  payload[1] = static_cast<std::uint8_t>(f.id >> 8);
  payload[2] = f.dlc;
  std::memcpy(payload + 3, f.data, f.dlc);
  const std::size_t body = 3u + f.dlc;
  const std::uint16_t crc = crc16_ccitt(payload, body);
  payload[body] = static_cast<std::uint8_t>(crc & 0xFFu);
  payload[body + 1] = static_cast<std::uint8_t>(crc >> 8);

  const std::size_t encoded = cobs_encode(payload, body + 2, out);
  out[encoded] = 0;
  return encoded + 1;
}

DecodeError decode_packet(const std::uint8_t* packet, std::size_t n, Frame& out) {
  if (n == 0 || packet == nullptr) return DecodeError::too_short;
  if (n > kMaxEncoded) return DecodeError::too_long;

  std::uint8_t payload[kMaxPayload];
  std::size_t len = 0;
  const DecodeError cobs = cobs_decode(packet, n, payload, sizeof payload, len);
  if (cobs != DecodeError::ok) return cobs;
  if (len < kMinPayload) return DecodeError::too_short;

  const std::size_t body = len - 2;
  const auto got_crc = static_cast<std::uint16_t>(payload[body] | (payload[body + 1] << 8));
  if (crc16_ccitt(payload, body) != got_crc) return DecodeError::bad_crc;

  const auto id = static_cast<std::uint16_t>(payload[0] | (payload[1] << 8));
  if (id > kMaxFrameId) return DecodeError::bad_id;
  const std::uint8_t dlc = payload[2];
  if (dlc > kMaxDlc || len != kMinPayload + dlc) return DecodeError::bad_dlc;

  out.id = id;
  out.dlc = dlc;
  std::memset(out.data, 0, sizeof out.data);
  std::memcpy(out.data, payload + 3, dlc);
  return DecodeError::ok;
}

FeedResult PacketDecoder::fail(DecodeError e) {
  ++counters_.errors[static_cast<std::size_t>(e)];
  FeedResult r;
  r.status = FeedStatus::error;
  r.reason = e;
  return r;
}

FeedResult PacketDecoder::feed(std::uint8_t byte) {
  if (byte == 0) {
    const std::size_t n = len_;
    const bool was_discarding = discarding_;
    reset();
    if (was_discarding || n == 0) return FeedResult{};  // end of a reported packet, or empty
    FeedResult r;
    const DecodeError e = decode_packet(buf_, n, r.frame);
    if (e != DecodeError::ok) return fail(e);
    ++counters_.frames;
    r.status = FeedStatus::frame;
    return r;
  }
  if (discarding_) return FeedResult{};
  if (len_ == kMaxEncoded) {
    discarding_ = true;
    len_ = 0;
    return fail(DecodeError::too_long);
  }
  buf_[len_++] = byte;
  return FeedResult{};
}

}  // namespace orni::proto
