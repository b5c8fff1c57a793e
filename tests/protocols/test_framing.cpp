// Serial framing: COBS packets with a CRC-16, against golden bytes worked out by hand (and
// cross-checked with Python's binascii.crc_hqx), and against a reference decoder written here
// independently of protocols/framing.cpp (bitwise CRC, its own COBS).
#include <gtest/gtest.h>

#include <cstdint>
#include <initializer_list>
#include <random>
#include <vector>

#include "protocols/framing.hpp"

namespace {

using namespace orni::proto;
using Bytes = std::vector<std::uint8_t>;

// ---------------------------------------------------------------- reference implementation

std::uint16_t ref_crc16(const Bytes& d, std::size_t n) {
  std::uint16_t crc = 0xFFFF;
  for (std::size_t i = 0; i < n; ++i) {
    crc = static_cast<std::uint16_t>(crc ^ (d[i] << 8));
    for (int k = 0; k < 8; ++k) {
      const bool top = (crc & 0x8000) != 0;
      crc = static_cast<std::uint16_t>(crc << 1);
      if (top) crc = static_cast<std::uint16_t>(crc ^ 0x1021);
    }
  }
  return crc;
}

// id lo, id hi, dlc, data, crc lo, crc hi: the caller may lie about anything.
Bytes ref_payload(std::uint16_t id, std::uint8_t dlc, const Bytes& data) {
  Bytes p{static_cast<std::uint8_t>(id & 0xFF), static_cast<std::uint8_t>(id >> 8), dlc};
  p.insert(p.end(), data.begin(), data.end());
  const std::uint16_t c = ref_crc16(p, p.size());
  p.push_back(static_cast<std::uint8_t>(c & 0xFF));
  p.push_back(static_cast<std::uint8_t>(c >> 8));
  return p;
}

// COBS by splitting at the zeros (payloads here are < 254 bytes).
Bytes ref_cobs(const Bytes& in) {
  Bytes out;
  Bytes block;
  for (std::uint8_t b : in) {
    if (b == 0) {
      out.push_back(static_cast<std::uint8_t>(block.size() + 1));
      out.insert(out.end(), block.begin(), block.end());
      block.clear();
    } else {
      block.push_back(b);
    }
  }
  out.push_back(static_cast<std::uint8_t>(block.size() + 1));
  out.insert(out.end(), block.begin(), block.end());
  return out;
}

Bytes with_delimiter(Bytes b) {
  b.push_back(0);
  return b;
}

Bytes ref_packet(const Frame& f) {
  return with_delimiter(ref_cobs(ref_payload(f.id, f.dlc, Bytes(f.data, f.data + f.dlc))));
}

struct Event {
  FeedStatus status;
  Frame frame;
  DecodeError reason;
};

// What decoding one packet (no delimiter) must give, by the rules in framing.hpp.
Event ref_decode(const Bytes& s) {
  auto err = [](DecodeError e) { return Event{FeedStatus::error, Frame{}, e}; };
  if (s.empty()) return err(DecodeError::too_short);
  if (s.size() > 14) return err(DecodeError::too_long);
  Bytes p;
  std::size_t pos = 0;
  while (pos < s.size()) {
    const std::size_t code = s[pos];
    if (code == 0 || pos + code > s.size()) return err(DecodeError::cobs_invalid);
    for (std::size_t k = pos + 1; k < pos + code; ++k) {
      if (s[k] == 0) return err(DecodeError::cobs_invalid);
      p.push_back(s[k]);
    }
    pos += code;
    if (pos < s.size() && code != 0xFF) p.push_back(0);
  }
  if (p.size() < 5) return err(DecodeError::too_short);
  const std::size_t n = p.size();
  if (ref_crc16(p, n - 2) != (p[n - 2] | (p[n - 1] << 8))) return err(DecodeError::bad_crc);
  if (p[1] & 0xF8) return err(DecodeError::bad_id);
  if (p[2] > 8 || n != 5u + p[2]) return err(DecodeError::bad_dlc);
  Event e{FeedStatus::frame, Frame{}, DecodeError::ok};
  e.frame.id = static_cast<std::uint16_t>(p[0] | (p[1] << 8));
  e.frame.dlc = p[2];
  for (std::size_t i = 0; i < p[2]; ++i) e.frame.data[i] = p[3 + i];
  return e;
}

// What a stream must give: one event per non-empty run of bytes between zeros (the last run
// only if it is terminated).
std::vector<Event> ref_stream(const Bytes& stream) {
  std::vector<Event> ev;
  Bytes seg;
  for (std::uint8_t b : stream) {
    if (b != 0) {
      seg.push_back(b);
      continue;
    }
    if (!seg.empty()) ev.push_back(ref_decode(seg));
    seg.clear();
  }
  if (seg.size() > 14) ev.push_back(ref_decode(seg));  // too_long is reported before the 0x00
  return ev;
}

// ---------------------------------------------------------------- helpers

Frame frame(std::uint16_t id, const Bytes& data) {
  Frame f;
  f.id = id;
  f.dlc = static_cast<std::uint8_t>(data.size());
  for (std::size_t i = 0; i < data.size() && i < 8; ++i) f.data[i] = data[i];
  return f;
}

bool same(const Frame& a, const Frame& b) {
  if (a.id != b.id || a.dlc != b.dlc) return false;
  for (int i = 0; i < 8; ++i)
    if (a.data[i] != b.data[i]) return false;
  return true;
}

::testing::AssertionResult same_events(const std::vector<Event>& got,
                                       const std::vector<Event>& want) {
  if (got.size() != want.size())
    return ::testing::AssertionFailure() << got.size() << " events, want " << want.size();
  for (std::size_t i = 0; i < got.size(); ++i) {
    if (got[i].status != want[i].status)
      return ::testing::AssertionFailure()
             << "event " << i << ": status " << int(got[i].status) << ", want "
             << int(want[i].status) << " (reason " << to_string(want[i].reason) << ")";
    if (got[i].status == FeedStatus::error && got[i].reason != want[i].reason)
      return ::testing::AssertionFailure() << "event " << i << ": " << to_string(got[i].reason)
                                           << ", want " << to_string(want[i].reason);
    if (got[i].status == FeedStatus::frame && !same(got[i].frame, want[i].frame))
      return ::testing::AssertionFailure() << "event " << i << ": another frame";
  }
  return ::testing::AssertionSuccess();
}

std::vector<Event> feed_all(PacketDecoder& d, const Bytes& stream) {
  std::vector<Event> ev;
  for (std::uint8_t b : stream) {
    const FeedResult r = d.feed(b);
    if (r.status != FeedStatus::none) ev.push_back(Event{r.status, r.frame, r.reason});
  }
  return ev;
}

std::vector<Event> feed_all(const Bytes& stream) {
  PacketDecoder d;
  return feed_all(d, stream);
}

Bytes encode(const Frame& f) {
  std::uint8_t buf[kMaxPacket + 4];
  const std::size_t n = encode_packet(f, buf, sizeof buf);
  return Bytes(buf, buf + n);
}

Frame random_frame(std::mt19937& rng) {
  Frame f;
  f.id = static_cast<std::uint16_t>(rng() % 0x800);
  f.dlc = static_cast<std::uint8_t>(rng() % 9);
  for (int i = 0; i < f.dlc; ++i)  // a quarter zeros, to exercise COBS
    f.data[i] = (rng() % 4 == 0) ? 0 : static_cast<std::uint8_t>(rng());
  return f;
}

// ---------------------------------------------------------------- golden packets

struct Golden {
  Frame frame;
  Bytes payload;  // before COBS, CRC included
  Bytes packet;   // on the wire, delimiter included
};

// Worked out by hand: payload = id LE, dlc, data, CRC-16/CCITT-FALSE LE; COBS replaces each
// zero by the distance to the next one (the first code byte counts up to the first zero).
std::vector<Golden> goldens() {
  return {
      // The example of framing.hpp: zeros at payload[0] and payload[4].
      {frame(0x100, {0x01, 0x00}),
       {0x00, 0x01, 0x02, 0x01, 0x00, 0xE9, 0x3A},
       {0x01, 0x04, 0x01, 0x02, 0x01, 0x03, 0xE9, 0x3A, 0x00}},
      // dlc 0: the smallest packet.
      {frame(0x010, {}), {0x10, 0x00, 0x00, 0xFF, 0x8F}, {0x02, 0x10, 0x01, 0x03, 0xFF, 0x8F, 0x00}},
      // All zeros: every data byte becomes a code byte 01.
      {frame(0x000, {0, 0, 0, 0, 0, 0, 0, 0}),
       {0x00, 0x00, 0x08, 0, 0, 0, 0, 0, 0, 0, 0, 0xF0, 0xFD},
       {0x01, 0x01, 0x02, 0x08, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x03, 0xF0, 0xFD, 0x00}},
      // No zero at all: one block of 13, the longest packet (15 bytes).
      {frame(0x7FF, {0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88}),
       {0xFF, 0x07, 0x08, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88, 0x8A, 0x34},
       {0x0E, 0xFF, 0x07, 0x08, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88, 0x8A, 0x34, 0x00}},
      // A loadcell-like frame with zeros scattered and adjacent.
      {frame(0x400, {0x2A, 0x00, 0x00, 0x01, 0xFF, 0xFF, 0x00, 0x80}),
       {0x00, 0x04, 0x08, 0x2A, 0x00, 0x00, 0x01, 0xFF, 0xFF, 0x00, 0x80, 0xC8, 0x05},
       {0x01, 0x04, 0x04, 0x08, 0x2A, 0x01, 0x04, 0x01, 0xFF, 0xFF, 0x04, 0x80, 0xC8, 0x05, 0x00}},
      // The CRC's high byte is zero: the payload ends in a zero, the packet in a code byte 01.
      {frame(0x080, {0x53}), {0x80, 0x00, 0x01, 0x53, 0x5F, 0x00},
       {0x02, 0x80, 0x04, 0x01, 0x53, 0x5F, 0x01, 0x00}},
  };
}

TEST(FramingGolden, HandWrittenCrcsAreRight) {
  for (const auto& g : goldens()) {
    const std::size_t n = g.payload.size();
    EXPECT_EQ(ref_crc16(g.payload, n - 2), g.payload[n - 2] | (g.payload[n - 1] << 8))
        << "id " << g.frame.id;
    EXPECT_EQ(ref_packet(g.frame), g.packet) << "id " << g.frame.id;
  }
}

TEST(FramingGolden, EncodeGivesTheGoldenBytes) {
  for (const auto& g : goldens()) {
    EXPECT_EQ(encode(g.frame), g.packet) << "id " << g.frame.id;
    EXPECT_EQ(packet_size(g.frame.dlc), g.packet.size());
  }
}

TEST(FramingGolden, DecodeGivesTheFrameBack) {
  for (const auto& g : goldens()) {
    Frame out;
    ASSERT_EQ(decode_packet(g.packet.data(), g.packet.size() - 1, out), DecodeError::ok)
        << "id " << g.frame.id;
    EXPECT_TRUE(same(out, g.frame)) << "id " << g.frame.id;

    PacketDecoder d;
    const auto ev = feed_all(d, g.packet);
    ASSERT_EQ(ev.size(), 1u);
    EXPECT_EQ(ev[0].status, FeedStatus::frame);
    EXPECT_TRUE(same(ev[0].frame, g.frame));
    EXPECT_EQ(d.frames(), 1u);
    EXPECT_EQ(d.total_errors(), 0u);
  }
}

TEST(FramingGolden, AllGoldenPacketsBackToBack) {
  Bytes stream;
  std::vector<Event> want;
  for (const auto& g : goldens()) {
    stream.insert(stream.end(), g.packet.begin(), g.packet.end());
    want.push_back({FeedStatus::frame, g.frame, DecodeError::ok});
  }
  EXPECT_TRUE(same_events(feed_all(stream), want));
}

// ---------------------------------------------------------------- encode_packet

TEST(EncodePacket, SizesAndLimits) {
  EXPECT_EQ(packet_size(0), 7u);
  EXPECT_EQ(packet_size(8), kMaxPacket);
  EXPECT_EQ(kMaxPacket, 15u);
  std::mt19937 rng(1);
  for (int i = 0; i < 1000; ++i) {
    const Frame f = random_frame(rng);
    const Bytes p = encode(f);
    ASSERT_EQ(p.size(), packet_size(f.dlc));
    for (std::size_t k = 0; k + 1 < p.size(); ++k) ASSERT_NE(p[k], 0) << "zero inside";
    ASSERT_EQ(p.back(), 0);
    ASSERT_EQ(p, ref_packet(f));
  }
}

TEST(EncodePacket, CapacityTooSmallWritesNothing) {
  const Frame f = goldens()[0].frame;
  const std::size_t need = packet_size(f.dlc);
  for (std::size_t cap = 0; cap < need; ++cap) {
    std::uint8_t buf[32];
    std::fill(std::begin(buf), std::end(buf), std::uint8_t{0xAA});
    EXPECT_EQ(encode_packet(f, buf, cap), 0u) << "capacity " << cap;
    for (std::uint8_t b : buf) ASSERT_EQ(b, 0xAA) << "wrote with capacity " << cap;
  }
  std::uint8_t buf[32];
  EXPECT_EQ(encode_packet(f, buf, need), need);
  EXPECT_EQ(encode_packet(f, nullptr, 100), 0u);
}

TEST(EncodePacket, InvalidFramesAreRefused) {
  std::uint8_t buf[32] = {};
  Frame f = frame(0x7FF, {1, 2});
  EXPECT_GT(encode_packet(f, buf, sizeof buf), 0u);
  f.id = 0x800;
  EXPECT_EQ(encode_packet(f, buf, sizeof buf), 0u);
  f.id = 0xFFFF;
  EXPECT_EQ(encode_packet(f, buf, sizeof buf), 0u);
  f.id = 0x123;
  f.dlc = 9;
  EXPECT_EQ(encode_packet(f, buf, sizeof buf), 0u);
  f.dlc = 255;
  EXPECT_EQ(encode_packet(f, buf, sizeof buf), 0u);
}

TEST(EncodePacket, BytesBeyondDlcAreNotSent) {
  Frame f = frame(0x321, {0xAB, 0x00, 0xCD});
  const Bytes clean = encode(f);
  for (int i = 3; i < 8; ++i) f.data[i] = static_cast<std::uint8_t>(0xE0 + i);
  EXPECT_EQ(encode(f), clean);
  Frame out;
  out.data[7] = 0x77;  // decode clears what the packet does not carry
  ASSERT_EQ(decode_packet(clean.data(), clean.size() - 1, out), DecodeError::ok);
  EXPECT_TRUE(same(out, frame(0x321, {0xAB, 0x00, 0xCD})));
}

// ---------------------------------------------------------------- every error, on purpose

DecodeError decode(const Bytes& packet_without_delimiter) {
  Frame out;
  return decode_packet(packet_without_delimiter.data(), packet_without_delimiter.size(), out);
}

// Feeds one packet (delimiter appended) into d and returns the single result it must give.
Event feed_one(PacketDecoder& d, const Bytes& packet_without_delimiter) {
  const auto ev = feed_all(d, with_delimiter(packet_without_delimiter));
  EXPECT_EQ(ev.size(), 1u);
  return ev.empty() ? Event{FeedStatus::none, Frame{}, DecodeError::ok} : ev[0];
}

TEST(DecodeErrors, CobsInvalid) {
  PacketDecoder d;
  // The code byte 05 claims 4 more bytes; there are 2.
  const Bytes past_end{0x05, 0x10, 0x01};
  EXPECT_EQ(decode(past_end), DecodeError::cobs_invalid);
  EXPECT_EQ(feed_one(d, past_end).reason, DecodeError::cobs_invalid);
  // The last code byte of a good packet made one too long.
  Bytes g = goldens()[0].packet;
  g.pop_back();
  g[5] = 0x04;  // was 03 with 2 bytes after it
  EXPECT_EQ(decode(g), DecodeError::cobs_invalid);
  EXPECT_EQ(feed_one(d, g).reason, DecodeError::cobs_invalid);
  // 0xFF would mean 254 bytes follow.
  Bytes ff = goldens()[3].packet;
  ff.pop_back();
  ff[0] = 0xFF;
  EXPECT_EQ(decode(ff), DecodeError::cobs_invalid);
  EXPECT_EQ(feed_one(d, ff).reason, DecodeError::cobs_invalid);
  // A zero inside (only decode_packet can see one: on a stream it is a delimiter), as a data
  // byte and as a code byte.
  Bytes z = goldens()[3].packet;
  z.pop_back();
  z[4] = 0x00;
  EXPECT_EQ(decode(z), DecodeError::cobs_invalid);
  Bytes zc = goldens()[0].packet;
  zc.pop_back();
  zc[1] = 0x00;
  EXPECT_EQ(decode(zc), DecodeError::cobs_invalid);
  EXPECT_EQ(d.errors(DecodeError::cobs_invalid), 3u);
  EXPECT_EQ(d.total_errors(), 3u);
  EXPECT_EQ(d.frames(), 0u);
}

TEST(DecodeErrors, TooLongIsReportedOnceThenDiscardedToTheDelimiter) {
  PacketDecoder d;
  Bytes noise(40, 0x5A);
  std::vector<Event> ev;
  for (std::size_t i = 0; i < noise.size(); ++i) {
    const FeedResult r = d.feed(noise[i]);
    if (i == kMaxEncoded) {  // the 15th byte is one too many
      EXPECT_EQ(r.status, FeedStatus::error);
      EXPECT_EQ(r.reason, DecodeError::too_long);
    } else {
      EXPECT_EQ(r.status, FeedStatus::none) << "byte " << i;
    }
  }
  EXPECT_EQ(d.feed(0x00).status, FeedStatus::none);  // the end of the discarded packet
  const Golden g = goldens()[4];
  const auto after = feed_all(d, g.packet);  // the next packet is fine
  ASSERT_EQ(after.size(), 1u);
  EXPECT_TRUE(same(after[0].frame, g.frame));
  EXPECT_EQ(d.errors(DecodeError::too_long), 1u);
  EXPECT_EQ(d.total_errors(), 1u);
  EXPECT_EQ(d.frames(), 1u);

  const Bytes fifteen(15, 0x01);
  EXPECT_EQ(decode(fifteen), DecodeError::too_long);
  // 14 bytes are not too long: they get decoded (and refused for another reason).
  const Bytes fourteen(14, 0x01);
  EXPECT_EQ(decode(fourteen), DecodeError::bad_crc);  // a payload of 13 zeros; its CRC isn't 0
}

TEST(DecodeErrors, TooShort) {
  PacketDecoder d;
  Frame out;
  EXPECT_EQ(decode_packet(nullptr, 0, out), DecodeError::too_short);
  // A lone code byte: an empty payload.
  EXPECT_EQ(decode({0x01}), DecodeError::too_short);
  EXPECT_EQ(feed_one(d, {0x01}).reason, DecodeError::too_short);
  // A 4-byte payload (id and CRC, no dlc) with a correct CRC of its first two bytes.
  Bytes p{0x10, 0x00};
  const std::uint16_t c = ref_crc16(p, 2);
  p.push_back(static_cast<std::uint8_t>(c & 0xFF));
  p.push_back(static_cast<std::uint8_t>(c >> 8));
  EXPECT_EQ(decode(ref_cobs(p)), DecodeError::too_short);
  EXPECT_EQ(feed_one(d, ref_cobs(p)).reason, DecodeError::too_short);
  EXPECT_EQ(decode(ref_cobs(ref_payload(0x0010, 0, {}))), DecodeError::ok);  // with a dlc: a frame
  EXPECT_EQ(d.errors(DecodeError::too_short), 2u);
}

TEST(DecodeErrors, BadCrc) {
  PacketDecoder d;
  for (std::size_t which : {std::size_t{6}, std::size_t{7}}) {  // either CRC byte of golden 0
    Bytes g = goldens()[0].packet;
    g.pop_back();
    g[which] = static_cast<std::uint8_t>(g[which] ^ 0x01);
    EXPECT_EQ(decode(g), DecodeError::bad_crc);
    EXPECT_EQ(feed_one(d, g).reason, DecodeError::bad_crc);
  }
  EXPECT_EQ(d.errors(DecodeError::bad_crc), 2u);
}

TEST(DecodeErrors, BadIdWithAGoodCrc) {
  PacketDecoder d;
  for (std::uint16_t id : {std::uint16_t{0x800}, std::uint16_t{0x0FFF}, std::uint16_t{0xF800}}) {
    const Bytes p = ref_cobs(ref_payload(id, 1, {0x42}));
    EXPECT_EQ(decode(p), DecodeError::bad_id) << id;
    EXPECT_EQ(feed_one(d, p).reason, DecodeError::bad_id) << id;
  }
  EXPECT_EQ(d.errors(DecodeError::bad_id), 3u);
}

TEST(DecodeErrors, BadDlcWithAGoodCrc) {
  PacketDecoder d;
  const Bytes cases[] = {
      ref_cobs(ref_payload(0x100, 9, {1, 2, 3, 4, 5, 6, 7, 8})),  // dlc 9 (and 8 bytes)
      ref_cobs(ref_payload(0x100, 255, {})),                      // dlc 255, no bytes
      ref_cobs(ref_payload(0x100, 3, {1, 2})),                    // fewer bytes than dlc
      ref_cobs(ref_payload(0x100, 2, {1, 2, 3})),                 // more bytes than dlc
      ref_cobs(ref_payload(0x100, 0, {0})),                       // dlc 0 with a byte
  };
  for (const auto& p : cases) {
    EXPECT_EQ(decode(p), DecodeError::bad_dlc);
    EXPECT_EQ(feed_one(d, p).reason, DecodeError::bad_dlc);
  }
  EXPECT_EQ(d.errors(DecodeError::bad_dlc), 5u);
  EXPECT_EQ(d.total_errors(), 5u);
}

TEST(DecodeErrors, ToString) {
  EXPECT_STREQ(to_string(DecodeError::ok), "ok");
  EXPECT_STREQ(to_string(DecodeError::cobs_invalid), "cobs_invalid");
  EXPECT_STREQ(to_string(DecodeError::too_long), "too_long");
  EXPECT_STREQ(to_string(DecodeError::too_short), "too_short");
  EXPECT_STREQ(to_string(DecodeError::bad_crc), "bad_crc");
  EXPECT_STREQ(to_string(DecodeError::bad_id), "bad_id");
  EXPECT_STREQ(to_string(DecodeError::bad_dlc), "bad_dlc");
  EXPECT_STREQ(to_string(static_cast<DecodeError>(99)), "unknown");
}

TEST(PacketDecoderBehaviour, EmptyPacketsAreIgnored) {
  PacketDecoder d;
  EXPECT_TRUE(feed_all(d, {0x00, 0x00, 0x00}).empty());
  Bytes s{0x00};  // a resync prefix
  const Golden g = goldens()[1];
  s.insert(s.end(), g.packet.begin(), g.packet.end());
  s.push_back(0x00);
  s.push_back(0x00);
  const auto ev = feed_all(d, s);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_TRUE(same(ev[0].frame, g.frame));
  EXPECT_EQ(d.total_errors(), 0u);
  EXPECT_EQ(d.frames(), 1u);
}

TEST(PacketDecoderBehaviour, ResetDropsAPartialPacket) {
  PacketDecoder d;
  const Golden g = goldens()[2];
  for (std::size_t i = 0; i < 5; ++i) d.feed(g.packet[i]);
  EXPECT_EQ(d.pending(), 5u);
  d.reset();
  EXPECT_EQ(d.pending(), 0u);
  const auto ev = feed_all(d, g.packet);
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_TRUE(same(ev[0].frame, g.frame));
  d.reset_counters();
  EXPECT_EQ(d.frames(), 0u);
}

TEST(PacketDecoderBehaviour, CountersOfEveryKind) {
  PacketDecoder d;
  Bytes s;
  auto add = [&](const Bytes& packet_without_delimiter) {
    s.insert(s.end(), packet_without_delimiter.begin(), packet_without_delimiter.end());
    s.push_back(0);
  };
  add({0x05, 0x01});                                         // cobs_invalid
  add(Bytes(20, 0x33));                                      // too_long
  add({0x01});                                               // too_short
  add({0x02, 0x10, 0x01, 0x03, 0xFF, 0x8E});                 // bad_crc
  add(ref_cobs(ref_payload(0x800, 0, {})));                  // bad_id
  add(ref_cobs(ref_payload(0x100, 1, {})));                  // bad_dlc
  add(ref_cobs(ref_payload(0x100, 1, {7})));                 // frame
  add(ref_cobs(ref_payload(0x101, 1, {8})));                 // frame
  feed_all(d, s);
  const DecoderCounters& c = d.counters();
  EXPECT_EQ(c.frames, 2u);
  EXPECT_EQ(c.of(DecodeError::ok), 0u);
  for (auto e : {DecodeError::cobs_invalid, DecodeError::too_long, DecodeError::too_short,
                 DecodeError::bad_crc, DecodeError::bad_id, DecodeError::bad_dlc})
    EXPECT_EQ(c.of(e), 1u) << to_string(e);
  EXPECT_EQ(c.total_errors(), 6u);
}

// ---------------------------------------------------------------- properties

// Random frames, one byte at a time, with random garbage (zeros included) between packets.
// Every garbage run between zeros gives exactly the error the reference decoder predicts;
// every frame comes out, in order, and nothing else. Garbage that happens to form a valid
// packet (CRC matching by chance, ~1 in 65536 runs) is redrawn, so the count is exact.
TEST(FramingProperties, RandomStreamWithGarbage) {
  std::mt19937 rng(2024);
  Bytes stream;
  std::vector<Event> want;
  std::vector<Frame> sent;
  int redrawn = 0;
  for (int i = 0; i < 5000; ++i) {
    if (rng() % 2 == 0) {
      Bytes garbage;
      for (;;) {
        garbage.clear();
        const std::size_t n = rng() % 40;
        for (std::size_t k = 0; k < n; ++k) {
          const auto r = rng() % 100;
          garbage.push_back(r < 12 ? std::uint8_t{0} : static_cast<std::uint8_t>(1 + rng() % 255));
        }
        if (rng() % 4 == 0) {  // a packet cut short, as when a sender restarts mid-packet
          const Bytes p = encode(random_frame(rng));
          garbage.insert(garbage.end(), p.begin(), p.begin() + 1 + rng() % (p.size() - 2));
        }
        garbage.push_back(0);  // the sender's resync 0x00
        bool lucky = false;
        for (const auto& e : ref_stream(garbage)) lucky |= e.status == FeedStatus::frame;
        if (!lucky) break;
        ++redrawn;
      }
      const auto ev = ref_stream(garbage);
      want.insert(want.end(), ev.begin(), ev.end());
      stream.insert(stream.end(), garbage.begin(), garbage.end());
    }
    const Frame f = random_frame(rng);
    const Bytes p = encode(f);
    stream.insert(stream.end(), p.begin(), p.end());
    want.push_back({FeedStatus::frame, f, DecodeError::ok});
    sent.push_back(f);
  }
  PacketDecoder d;
  const auto got = feed_all(d, stream);
  EXPECT_TRUE(same_events(got, want));
  EXPECT_EQ(d.frames(), sent.size());
  std::size_t want_errors = 0;
  for (const auto& e : want) want_errors += e.status == FeedStatus::error;
  EXPECT_EQ(d.total_errors(), want_errors);
  EXPECT_GT(want_errors, 1000u);  // the garbage did exercise the error paths
  for (auto e : {DecodeError::cobs_invalid, DecodeError::too_long, DecodeError::too_short,
                 DecodeError::bad_crc})
    EXPECT_GT(d.errors(e), 0u) << to_string(e);
  RecordProperty("garbage_redrawn", redrawn);
}

// The decoder agrees with the reference on arbitrary packets: random bytes, and good packets
// with random damage (bytes changed, inserted, removed).
TEST(FramingProperties, AgreesWithTheReferenceDecoder) {
  std::mt19937 rng(7);
  for (int i = 0; i < 200000; ++i) {
    Bytes s;
    if (i % 2 == 0) {
      const std::size_t n = rng() % 18;
      for (std::size_t k = 0; k < n; ++k) s.push_back(static_cast<std::uint8_t>(1 + rng() % 255));
    } else {
      s = encode(random_frame(rng));
      s.pop_back();
      const int damage = static_cast<int>(rng() % 3);
      for (int k = 0; k < damage && !s.empty(); ++k) {
        const std::size_t at = rng() % s.size();
        switch (rng() % 3) {
          case 0: s[at] = static_cast<std::uint8_t>(1 + rng() % 255); break;
          case 1: s.insert(s.begin() + static_cast<std::ptrdiff_t>(at), static_cast<std::uint8_t>(1 + rng() % 255)); break;
          default: s.erase(s.begin() + static_cast<std::ptrdiff_t>(at)); break;
        }
      }
    }
    const Event want = ref_decode(s);
    Frame out;
    const DecodeError got = decode_packet(s.data(), s.size(), out);
    ASSERT_EQ(got, want.status == FeedStatus::frame ? DecodeError::ok : want.reason) << "case " << i;
    if (got == DecodeError::ok) {
      ASSERT_TRUE(same(out, want.frame));
      Bytes again = encode(out);  // a valid packet is the canonical encoding of its frame
      again.pop_back();
      ASSERT_EQ(again, s);
    }
  }
}

std::vector<Frame> probe_frames() {
  std::vector<Frame> fs;
  for (const auto& g : goldens()) fs.push_back(g.frame);
  std::mt19937 rng(99);
  for (int i = 0; i < 40; ++i) fs.push_back(random_frame(rng));
  return fs;
}

// Every single-bit error anywhere in a packet is detected: no frame comes out, an error does.
// A flip may turn a byte into a 0x00 and split the packet in two; neither half passes.
TEST(FramingProperties, EverySingleBitFlipIsDetected) {
  int cases = 0;
  for (const Frame& f : probe_frames()) {
    const Bytes p = encode(f);
    for (std::size_t i = 0; i + 1 < p.size(); ++i) {
      for (int bit = 0; bit < 8; ++bit) {
        Bytes bad = p;
        bad[i] = static_cast<std::uint8_t>(bad[i] ^ (1u << bit));
        Bytes body(bad.begin(), bad.end() - 1);
        ASSERT_NE(decode(body), DecodeError::ok) << "byte " << i << " bit " << bit;
        PacketDecoder d;
        feed_all(d, bad);
        ASSERT_EQ(d.frames(), 0u) << "id " << f.id << " byte " << i << " bit " << bit;
        ASSERT_GE(d.total_errors(), 1u) << "id " << f.id << " byte " << i << " bit " << bit;
        ++cases;
      }
    }
  }
  EXPECT_GT(cases, 3000);
}

// A flipped delimiter merges the packet with the next one: neither comes out, the one after
// that does.
TEST(FramingProperties, AFlippedDelimiterCostsTwoFramesNotAFalseOne) {
  for (const Frame& f : probe_frames()) {
    const Bytes p = encode(f);
    const Frame next = frame(0x222, {0x01, 0x02});
    const Frame third = frame(0x333, {0x00});
    for (int bit = 0; bit < 8; ++bit) {
      Bytes s = p;
      s.back() = static_cast<std::uint8_t>(1u << bit);
      const Bytes n = encode(next);
      const Bytes t = encode(third);
      s.insert(s.end(), n.begin(), n.end());
      s.insert(s.end(), t.begin(), t.end());
      PacketDecoder d;
      const auto ev = feed_all(d, s);
      ASSERT_EQ(d.frames(), 1u) << "id " << f.id << " bit " << bit;
      ASSERT_TRUE(same(ev.back().frame, third));
      ASSERT_EQ(d.total_errors(), 1u);
    }
  }
}

// CRC-16/CCITT has Hamming distance 4 at these lengths: every 1, 2 or 3-bit error in a payload
// of the longest kind (13 bytes) is detected, whatever COBS then makes of it.
TEST(FramingProperties, AllPayloadErrorsOfUpToThreeBitsAreDetected) {
  const Bytes payload = ref_payload(0x2A5, 8, {0x00, 0x11, 0x80, 0xFF, 0x00, 0x00, 0x7E, 0x01});
  const int bits = static_cast<int>(payload.size()) * 8;
  auto flip = [](Bytes& b, int k) {
    b[k / 8] = static_cast<std::uint8_t>(b[k / 8] ^ (1u << (k % 8)));
  };
  long cases = 0;
  auto check = [&](std::initializer_list<int> ks) {
    Bytes bad = payload;
    for (int k : ks) flip(bad, k);
    ++cases;
    return decode(ref_cobs(bad)) != DecodeError::ok;
  };
  for (int a = 0; a < bits; ++a) {
    ASSERT_TRUE(check({a})) << a;
    for (int b = a + 1; b < bits; ++b) {
      ASSERT_TRUE(check({a, b})) << a << " " << b;
      for (int c = b + 1; c < bits; ++c) ASSERT_TRUE(check({a, b, c})) << a << " " << b << " " << c;
    }
  }
  EXPECT_EQ(cases, 104 + 104L * 103 / 2 + 104L * 103 * 102 / 6);
}

// A packet cut short at any length is refused, and so is one the receiver joined late.
TEST(FramingProperties, TruncationAtEveryLengthIsDetected) {
  for (const Frame& f : probe_frames()) {
    const Bytes p = encode(f);
    const std::size_t n = p.size() - 1;
    for (std::size_t k = 0; k < n; ++k) {
      const Bytes head(p.begin(), p.begin() + static_cast<std::ptrdiff_t>(k));
      ASSERT_NE(decode(head), DecodeError::ok) << "id " << f.id << " first " << k;
      PacketDecoder d;
      const auto ev = feed_all(d, with_delimiter(head));
      ASSERT_EQ(d.frames(), 0u);
      ASSERT_EQ(ev.size(), k == 0 ? 0u : 1u);  // an empty packet is no error
    }
    for (std::size_t j = 1; j < n; ++j) {
      const Bytes tail(p.begin() + static_cast<std::ptrdiff_t>(j), p.end());
      PacketDecoder d;
      feed_all(d, tail);
      ASSERT_EQ(d.frames(), 0u) << "id " << f.id << " from " << j;
      ASSERT_EQ(d.total_errors(), 1u);
    }
  }
}

}  // namespace
