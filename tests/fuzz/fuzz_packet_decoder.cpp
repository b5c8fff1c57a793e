// Fuzzes the serial framing: the input is a byte stream off the link.
//
// Invariants, on any input:
//   - decode_packet on the whole input, and on every run of bytes between zeros, neither
//     crashes nor reads outside its n bytes (ASan: libFuzzer's input buffer is exactly sized);
//   - PacketDecoder, fed one byte at a time, gives for each run exactly what decode_packet gives
//     for it (too_long, once, on the 15th byte of a longer run; nothing for an empty run);
//   - every frame that comes out has id <= 0x7FF and dlc <= 8, zeros beyond dlc, and is the
//     canonical encoding of itself: encode_packet gives back the very bytes it came from, and
//     those decode to it again;
//   - the counters add up to the results;
//   - encode_packet never writes more than its capacity (exactly sized heap buffers).
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>

#include "fuzz_check.hpp"
#include "protocols/framing.hpp"

using namespace orni::proto;

namespace {

bool same(const Frame& a, const Frame& b) {
  return a.id == b.id && a.dlc == b.dlc && std::memcmp(a.data, b.data, sizeof a.data) == 0;
}

void check_frame(const Frame& f, const std::uint8_t* packet, std::size_t n) {
  FUZZ_CHECK(f.id <= 0x7FF);
  FUZZ_CHECK(f.dlc <= 8);
  for (std::size_t i = f.dlc; i < 8; ++i) FUZZ_CHECK(f.data[i] == 0);

  const std::size_t need = packet_size(f.dlc);
  FUZZ_CHECK(need == n + 1);
  // Too small: nothing written (a buffer of exactly that size, so any write past it is caught).
  for (std::size_t cap = 0; cap < need; ++cap) {
    std::unique_ptr<std::uint8_t[]> small(new std::uint8_t[cap + 1]);
    FUZZ_CHECK(encode_packet(f, small.get(), cap) == 0);
  }
  std::unique_ptr<std::uint8_t[]> buf(new std::uint8_t[need]);
  FUZZ_CHECK(encode_packet(f, buf.get(), need) == need);
  FUZZ_CHECK(buf[need - 1] == 0);
  FUZZ_CHECK(std::memcmp(buf.get(), packet, n) == 0);  // canonical

  Frame again;
  FUZZ_CHECK(decode_packet(buf.get(), need - 1, again) == DecodeError::ok);
  FUZZ_CHECK(same(again, f));
  PacketDecoder d;
  FeedResult last;
  for (std::size_t i = 0; i < need; ++i) {
    last = d.feed(buf[i]);
    if (i + 1 < need) FUZZ_CHECK(last.status == FeedStatus::none);
  }
  FUZZ_CHECK(last.status == FeedStatus::frame && same(last.frame, f));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // The whole input as one packet (it may contain zeros: decode_packet must refuse them).
  {
    Frame f;
    const DecodeError e = decode_packet(data, size, f);
    FUZZ_CHECK(std::strcmp(to_string(e), "unknown") != 0);
    if (e == DecodeError::ok) check_frame(f, data, size);
  }

  PacketDecoder dec;
  std::size_t start = 0;  // the current run is data[start, i)
  std::uint32_t frames = 0;
  std::uint32_t errors = 0;
  for (std::size_t i = 0; i < size; ++i) {
    const FeedResult r = dec.feed(data[i]);
    const std::size_t run = i - start;
    if (data[i] != 0) {
      if (run + 1 == kMaxEncoded + 1) {
        FUZZ_CHECK(r.status == FeedStatus::error && r.reason == DecodeError::too_long);
        ++errors;
      } else {
        FUZZ_CHECK(r.status == FeedStatus::none);
      }
      continue;
    }
    if (run == 0 || run > kMaxEncoded) {
      FUZZ_CHECK(r.status == FeedStatus::none);
    } else {
      // An exactly sized copy, so that decode_packet reading past the run is caught.
      std::unique_ptr<std::uint8_t[]> seg(new std::uint8_t[run]);
      std::memcpy(seg.get(), data + start, run);
      Frame f;
      const DecodeError e = decode_packet(seg.get(), run, f);
      if (e == DecodeError::ok) {
        FUZZ_CHECK(r.status == FeedStatus::frame);
        FUZZ_CHECK(same(r.frame, f));
        check_frame(r.frame, seg.get(), run);
        ++frames;
      } else {
        FUZZ_CHECK(r.status == FeedStatus::error);
        FUZZ_CHECK(r.reason == e);
        FUZZ_CHECK(e != DecodeError::ok && e != DecodeError::too_long);
        ++errors;
      }
    }
    start = i + 1;
  }
  FUZZ_CHECK(dec.frames() == frames);
  FUZZ_CHECK(dec.total_errors() == errors);
  FUZZ_CHECK(dec.errors(DecodeError::ok) == 0);
  FUZZ_CHECK(dec.pending() == (size - start > kMaxEncoded ? 0 : size - start));
  return 0;
}
