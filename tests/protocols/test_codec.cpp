// The rig protocol codec against hand-worked golden bytes, an independent bit reader, and its
// rejection rules.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <type_traits>
#include <vector>

#include "protocols/codec.hpp"

namespace orni::proto {
namespace {

std::vector<std::uint8_t> bytes_of(const Frame& f) {
  const std::size_t n = f.dlc <= 8 ? f.dlc : 8;
  return std::vector<std::uint8_t>(f.data, f.data + n);
}

Frame frame_of(std::uint16_t id, std::initializer_list<std::uint8_t> bytes) {
  Frame f;
  f.id = id;
  f.dlc = static_cast<std::uint8_t>(bytes.size());
  std::size_t i = 0;
  for (std::uint8_t b : bytes) f.data[i++] = b;
  return f;
}

// Independent of the codec: bit k of the frame is bit k % 8 of data[k / 8].
std::uint64_t read_bits(const Frame& f, unsigned start, unsigned bits) {
  std::uint64_t v = 0;
  for (unsigned k = 0; k < bits; ++k) {
    const unsigned bit = start + k;
    v |= static_cast<std::uint64_t>((f.data[bit / 8] >> (bit % 8)) & 1u) << k;
  }
  return v;
}

void write_bits(Frame& f, unsigned start, unsigned bits, std::uint64_t v) {
  for (unsigned k = 0; k < bits; ++k) {
    const unsigned bit = start + k;
    const auto m = static_cast<std::uint8_t>(1u << (bit % 8));
    if ((v >> k) & 1u) {
      f.data[bit / 8] = static_cast<std::uint8_t>(f.data[bit / 8] | m);
    } else {
      f.data[bit / 8] = static_cast<std::uint8_t>(f.data[bit / 8] & ~m);
    }
  }
}

std::vector<MessageInfo> catalogue() {
  std::size_t n = 0;
  const MessageInfo* m = all_messages(n);
  return std::vector<MessageInfo>(m, m + n);
}

// A valid frame of message m: every field at its minimum.
Frame minimal_frame(const MessageInfo& m) {
  std::vector<std::int64_t> v;
  for (std::size_t i = 0; i < m.field_count; ++i) v.push_back(m.fields[i].min);
  Frame f;
  EXPECT_TRUE(encode_raw(m.id, v.data(), v.size(), f)) << m.name;
  return f;
}

// ---------------------------------------------------------------------------------------------
// Golden bytes, worked out by hand from the catalogue's layout (little-endian fields at their
// start bits, two's complement for signed ones).

template <class M>
void expect_golden(const M& m, std::uint16_t id, std::initializer_list<std::uint8_t> bytes,
                   std::set<std::uint16_t>& covered) {
  covered.insert(id);
  const std::vector<std::uint8_t> expected(bytes);
  const Frame f = encode(m);
  EXPECT_EQ(f.id, id);
  EXPECT_EQ(static_cast<std::uint16_t>(M::kId), id);
  EXPECT_EQ(f.dlc, expected.size());
  EXPECT_EQ(bytes_of(f), expected);
  for (std::size_t i = f.dlc; i < 8; ++i) EXPECT_EQ(f.data[i], 0) << "byte " << i;

  // Decoding the hand-written bytes (not the encoder's) gives the struct back.
  const Frame g = frame_of(id, bytes);
  M back{};
  ASSERT_EQ(decode(g, back), Reject::ok);
  EXPECT_TRUE(back == m);
}

TEST(Golden, EveryMessage) {
  std::set<std::uint16_t> covered;
  {
    SCOPED_TRACE("estop");
    expect_golden(msg::estop{.reason = 0x5A}, 0x010, {0x5A}, covered);
  }
  {
    SCOPED_TRACE("fault");
    expect_golden(msg::fault{.code = 4, .state = 2, .channel = 1, .value = -2}, 0x020,
                  {0x04, 0x02, 0x01, 0xFE, 0xFF, 0xFF, 0xFF, 0x00}, covered);
  }
  {
    SCOPED_TRACE("stop");
    expect_golden(msg::stop{.ramp_out_cycles = 3}, 0x080, {0x03}, covered);
  }
  {
    SCOPED_TRACE("heartbeat");
    expect_golden(msg::heartbeat{.protocol_version = 1, .counter = 0x22, .host_time_ms = 0x12345678},
                  0x100, {0x01, 0x22, 0x78, 0x56, 0x34, 0x12, 0x00, 0x00}, covered);
  }
  {
    SCOPED_TRACE("status");
    expect_golden(msg::status{.state = 1,
                              .fault_code = 0,
                              .protocol_version = 1,
                              .flags = 0x05,
                              .rx_frames = 0x1234,
                              .rx_errors = 0xBEEF},
                  0x110, {0x01, 0x00, 0x01, 0x05, 0x34, 0x12, 0xEF, 0xBE}, covered);
  }
  {
    SCOPED_TRACE("control");
    expect_golden(msg::control{.op = 1, .key = 0xA5}, 0x120, {0x01, 0xA5}, covered);
  }
  {
    SCOPED_TRACE("run");
    expect_golden(msg::run{.cycles = 258, .ramp_in_cycles = 5, .ramp_out_cycles = 7}, 0x130,
                  {0x02, 0x01, 0x05, 0x07}, covered);
  }
  {
    SCOPED_TRACE("tare");
    expect_golden(msg::tare{.samples = 1000}, 0x140, {0xE8, 0x03}, covered);
  }
  {
    SCOPED_TRACE("jog");
    expect_golden(msg::jog{.channel = 2, .target_pulse_us = 1500, .speed_us_per_s = 200}, 0x150,
                  {0x02, 0xDC, 0x05, 0xC8, 0x00, 0x00}, covered);
  }
  {
    SCOPED_TRACE("config_set");
    expect_golden(msg::config_set{.key = 1, .index = 2, .value = -1000, .commit = 1}, 0x200,
                  {0x01, 0x02, 0x18, 0xFC, 0xFF, 0xFF, 0x01}, covered);
  }
  {
    SCOPED_TRACE("config_get");
    expect_golden(msg::config_get{.key = 12, .index = 1}, 0x210, {0x0C, 0x01}, covered);
  }
  {
    SCOPED_TRACE("config_value");
    expect_golden(msg::config_value{.key = 3, .index = 0, .value = 1500, .result = 12}, 0x220,
                  {0x03, 0x00, 0xDC, 0x05, 0x00, 0x00, 0x0C}, covered);
  }
  {
    SCOPED_TRACE("diagnostics_get");
    expect_golden(msg::diagnostics_get{.token = 0x5A}, 0x230, {0x5A}, covered);
  }
  {
    SCOPED_TRACE("diagnostics_timing");
    expect_golden(msg::diagnostics_timing{.token = 0x11, .step_cycles_max = 0x0A0B0C,
                                          .uptime_ms = 0x01020304},
                  0x231, {0x11, 0x0C, 0x0B, 0x0A, 0x04, 0x03, 0x02, 0x01}, covered);
  }
  {
    SCOPED_TRACE("diagnostics_clock");
    // 168 MHz = 0x0A037A00
    expect_golden(msg::diagnostics_clock{.token = 0x22, .clock_source = 3, .clock_check = 2,
                                         .clock_hz = 168000000},
                  0x232, {0x22, 0x03, 0x02, 0x00, 0x7A, 0x03, 0x0A}, covered);
  }
  {
    SCOPED_TRACE("diagnostics_links");
    expect_golden(msg::diagnostics_links{.token = 0x33, .rx_lost = 0xABCDEF,
                                         .serial_overruns = 0x1234, .can_overruns = 0xFFFF},
                  0x233, {0x33, 0xEF, 0xCD, 0xAB, 0x34, 0x12, 0xFF, 0xFF}, covered);
  }
  {
    SCOPED_TRACE("table_begin");
    expect_golden(msg::table_begin{.samples = 200, .channels = 3, .tick_us = 1000, .table_id = 0x42},
                  0x300, {0xC8, 0x00, 0x03, 0xE8, 0x03, 0x42, 0x00, 0x00}, covered);
  }
  {
    SCOPED_TRACE("table_data");
    expect_golden(
        msg::table_data{.index = 0x0102, .pulse0_us = 1500, .pulse1_us = 1000, .pulse2_us = 2000},
        0x310, {0x02, 0x01, 0xDC, 0x05, 0xE8, 0x03, 0xD0, 0x07}, covered);
  }
  {
    SCOPED_TRACE("table_end");
    expect_golden(msg::table_end{.crc32 = 0xCBF43926, .samples = 200}, 0x320,
                  {0x26, 0x39, 0xF4, 0xCB, 0xC8, 0x00}, covered);
  }
  {
    SCOPED_TRACE("table_ack");
    expect_golden(
        msg::table_ack{.table_id = 0x42, .result = 13, .channel = 1, .index = 0x0304, .detail = 9},
        0x330, {0x42, 0x0D, 0x01, 0x04, 0x03, 0x09}, covered);
  }
  {
    SCOPED_TRACE("loadcell");
    expect_golden(
        msg::loadcell{.seq = 0xABCD, .force_x_mN = -1, .force_y_mN = 1234, .force_z_mN = -32767},
        0x400, {0xCD, 0xAB, 0xFF, 0xFF, 0xD2, 0x04, 0x01, 0x80}, covered);
  }
  {
    SCOPED_TRACE("loadcell_time");
    expect_golden(msg::loadcell_time{.seq = 7, .t_us = 0xDEADBEEF}, 0x410,
                  {0x07, 0x00, 0xEF, 0xBE, 0xAD, 0xDE}, covered);
  }
  {
    SCOPED_TRACE("servo");
    expect_golden(msg::servo{.seq = 0x10, .pulse0_us = 1500, .pulse1_us = 1501, .pulse2_us = 1502},
                  0x420, {0x10, 0x00, 0xDC, 0x05, 0xDD, 0x05, 0xDE, 0x05}, covered);
  }
  {
    SCOPED_TRACE("servo_measured");
    expect_golden(
        msg::servo_measured{.seq = 0xFFFF, .pulse0_us = 0, .pulse1_us = 65535, .pulse2_us = 0x1234},
        0x430, {0xFF, 0xFF, 0x00, 0x00, 0xFF, 0xFF, 0x34, 0x12}, covered);
  }
  {
    SCOPED_TRACE("event");
    expect_golden(msg::event{.code = 3, .arg = 2, .value = 0x0120, .t_ms = 0x01020304}, 0x500,
                  {0x03, 0x02, 0x20, 0x01, 0x04, 0x03, 0x02, 0x01}, covered);
  }

  // Every message of the catalogue has a golden test above.
  std::set<std::uint16_t> all;
  for (const MessageInfo& m : catalogue()) all.insert(m.id);
  EXPECT_EQ(covered, all);
}

TEST(Golden, RawPathGivesTheSameBytes) {
  const std::int64_t v[] = {1, 0x22, 0x12345678};
  Frame f;
  ASSERT_TRUE(encode_raw(0x100, v, 3, f));
  EXPECT_EQ(f.id, 0x100);
  EXPECT_EQ(bytes_of(f), (std::vector<std::uint8_t>{0x01, 0x22, 0x78, 0x56, 0x34, 0x12, 0x00, 0x00}));
  std::int64_t back[kMaxFields] = {};
  ASSERT_EQ(decode_raw(f, back, kMaxFields), Reject::ok);
  EXPECT_EQ(back[0], 1);
  EXPECT_EQ(back[1], 0x22);
  EXPECT_EQ(back[2], 0x12345678);
}

// ---------------------------------------------------------------------------------------------
// Round trip of random in-range values, every message, typed and generic paths, checked field by
// field against the independent bit reader.

template <class M>
void check_round_trip(const M& m, const std::vector<std::int64_t>& raw) {
  const MessageInfo* info = find_message(static_cast<std::uint16_t>(M::kId));
  ASSERT_NE(info, nullptr);
  ASSERT_EQ(raw.size(), info->field_count);

  const Frame f = encode(m);
  ASSERT_EQ(f.id, info->id);
  ASSERT_EQ(f.dlc, info->dlc);

  // Each field's bits hold its value; every bit outside the fields is 0.
  Frame rest = f;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    const FieldInfo& fi = info->fields[i];
    const std::uint64_t mask = (std::uint64_t{1} << fi.bits) - 1;
    ASSERT_EQ(read_bits(f, fi.start_bit, fi.bits), static_cast<std::uint64_t>(raw[i]) & mask)
        << fi.name;
    write_bits(rest, fi.start_bit, fi.bits, 0);
  }
  for (int b = 0; b < 8; ++b) ASSERT_EQ(rest.data[b], 0) << "stray bits in byte " << b;

  Frame g;
  ASSERT_TRUE(encode_raw(info->id, raw.data(), raw.size(), g));
  ASSERT_EQ(g.id, f.id);
  ASSERT_EQ(g.dlc, f.dlc);
  ASSERT_EQ(std::memcmp(g.data, f.data, 8), 0) << "typed and generic encoders disagree";

  M back{};
  ASSERT_EQ(decode(f, back), Reject::ok);
  ASSERT_TRUE(back == m);

  std::int64_t values[kMaxFields] = {};
  ASSERT_EQ(decode_raw(f, values, kMaxFields), Reject::ok);
  for (std::size_t i = 0; i < raw.size(); ++i) ASSERT_EQ(values[i], raw[i]) << info->fields[i].name;
}

std::int64_t pick(std::mt19937& rng, int iteration, std::int64_t lo, std::int64_t hi) {
  if (iteration == 0) return lo;
  if (iteration == 1) return hi;
  if (iteration == 2 && lo <= 0 && 0 <= hi) return 0;
  if (iteration == 3 && lo <= -1 && -1 <= hi) return -1;
  return std::uniform_int_distribution<std::int64_t>(lo, hi)(rng);
}

#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_)   \
  TEST(RoundTrip, name_) {                                  \
    std::mt19937 rng(0x5EED0000u + (id_));                  \
    for (int it = 0; it < 2000; ++it) {                     \
      msg::name_ m{};                                       \
      std::vector<std::int64_t> raw;
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)              \
  {                                                                                           \
    const std::int64_t v = pick(rng, it, static_cast<std::int64_t>(min_),                     \
                                static_cast<std::int64_t>(max_));                             \
    m.name_ = static_cast<decltype(m.name_)>(v);                                              \
    raw.push_back(v);                                                                         \
  }
#define ORNI_END(name_)           \
  check_round_trip(m, raw);       \
  if (HasFatalFailure()) return;  \
  }                               \
  }
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

// The struct field types follow the catalogue: 8/16/32 bits by width, signed by the flag.
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_) \
  TEST(Types, name_) {                                    \
    msg::name_ m{};                                       \
    static_assert(msg::name_::kDlc == (dlc_));            \
    static_assert(static_cast<std::uint16_t>(msg::name_::kId) == (id_));
#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)        \
  static_assert(sizeof(m.name_) * 8 == ((bits_) <= 8 ? 8 : (bits_) <= 16 ? 16 : 32));  \
  static_assert(std::is_signed_v<decltype(m.name_)> == ((signed_) != 0));               \
  EXPECT_EQ(m.name_, decltype(m.name_){0});
#define ORNI_END(name_) }
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

// ---------------------------------------------------------------------------------------------
// Rejections.

TEST(Rejects, WrongIdForTypedDecode) {
  const Frame f = encode(msg::heartbeat{.protocol_version = 1, .counter = 0, .host_time_ms = 0});
  msg::status s{};
  EXPECT_EQ(decode(f, s), Reject::unknown_id);
  msg::heartbeat h{};
  EXPECT_EQ(decode(f, h), Reject::ok);
  Frame g = f;
  g.id = 0x101;
  EXPECT_EQ(decode(g, h), Reject::unknown_id);
}

TEST(Rejects, UnknownIdForRawDecode) {
  std::int64_t v[kMaxFields];
  for (unsigned id : {0x000u, 0x001u, 0x011u, 0x0FFu, 0x101u, 0x7FFu, 0x800u, 0x810u, 0xFFFFu}) {
    Frame f;
    f.id = static_cast<std::uint16_t>(id);
    f.dlc = 8;
    EXPECT_EQ(decode_raw(f, v, kMaxFields), Reject::unknown_id) << std::hex << id;
  }
}

// Every dlc but the right one, for every message, with otherwise valid bytes; a dlc above 8 is
// rejected before any byte is looked at.
#define ORNI_MESSAGE(id_, name_, dlc_, sender_, comment_)                                     \
  TEST(BadLength, name_) {                                                                    \
    const Frame valid = minimal_frame(*find_message(id_));                                    \
    std::int64_t v[kMaxFields];                                                               \
    msg::name_ out{};                                                                         \
    ASSERT_EQ(decode(valid, out), Reject::ok);                                                \
    for (unsigned dlc : {0u, 1u, 2u, 3u, 4u, 5u, 6u, 7u, 8u, 9u, 15u, 16u, 64u, 200u, 255u}) { \
      if (dlc == (dlc_)) continue;                                                            \
      Frame f = valid;                                                                        \
      f.dlc = static_cast<std::uint8_t>(dlc);                                                 \
      EXPECT_EQ(decode(f, out), Reject::bad_length) << "dlc " << dlc;                         \
      EXPECT_EQ(decode_raw(f, v, kMaxFields), Reject::bad_length) << "dlc " << dlc;           \
    }                                                                                         \

#define ORNI_FIELD(message_, name_, start_, bits_, signed_, min_, max_, comment_)
#define ORNI_END(name_) }
#include "protocols/catalogue.def"
#undef ORNI_MESSAGE
#undef ORNI_FIELD
#undef ORNI_END

TEST(BadLength, Dlc200WithTheRightId) {
  Frame f = encode(msg::heartbeat{.protocol_version = 1, .counter = 2, .host_time_ms = 3});
  f.dlc = 200;
  msg::heartbeat h{};
  EXPECT_EQ(decode(f, h), Reject::bad_length);
  std::int64_t v[kMaxFields];
  EXPECT_EQ(decode_raw(f, v, kMaxFields), Reject::bad_length);
}

TEST(Decode, IgnoresBytesBeyondTheDlc) {
  for (const MessageInfo& m : catalogue()) {
    SCOPED_TRACE(m.name);
    Frame f = minimal_frame(m);
    for (std::size_t i = f.dlc; i < 8; ++i) f.data[i] = 0xFF;
    std::int64_t v[kMaxFields] = {};
    ASSERT_EQ(decode_raw(f, v, kMaxFields), Reject::ok);
    for (std::size_t i = 0; i < m.field_count; ++i) EXPECT_EQ(v[i], m.fields[i].min);
  }
  Frame e = frame_of(0x010, {0x07});
  for (int i = 1; i < 8; ++i) e.data[i] = 0xFF;
  msg::estop out{};
  ASSERT_EQ(decode(e, out), Reject::ok);
  EXPECT_EQ(out.reason, 7);
}

TEST(Rejects, NamedOutOfRangeFields) {
  msg::status s{};
  s.state = 4;
  EXPECT_EQ(decode(encode(s), s), Reject::out_of_range);
  s.state = 3;
  EXPECT_EQ(decode(encode(s), s), Reject::ok);

  msg::control c{.op = 0, .key = kControlKey};
  EXPECT_EQ(decode(encode(c), c), Reject::out_of_range);
  c.op = 6;
  EXPECT_EQ(decode(encode(c), c), Reject::out_of_range);
  c.op = 5;  // leave calibration mode, the highest op
  EXPECT_EQ(decode(encode(c), c), Reject::ok);

  msg::jog j{.channel = 3, .target_pulse_us = 1500, .speed_us_per_s = 100};
  EXPECT_EQ(decode(encode(j), j), Reject::out_of_range);
  j = {.channel = 2, .target_pulse_us = 499, .speed_us_per_s = 100};
  EXPECT_EQ(decode(encode(j), j), Reject::out_of_range);
  j = {.channel = 2, .target_pulse_us = 2501, .speed_us_per_s = 100};
  EXPECT_EQ(decode(encode(j), j), Reject::out_of_range);
  j = {.channel = 2, .target_pulse_us = 1500, .speed_us_per_s = 0};
  EXPECT_EQ(decode(encode(j), j), Reject::out_of_range);
  j = {.channel = 2, .target_pulse_us = 2500, .speed_us_per_s = 1};
  EXPECT_EQ(decode(encode(j), j), Reject::ok);

  msg::table_begin t{.samples = 100, .channels = 0, .tick_us = 1000, .table_id = 1};
  EXPECT_EQ(decode(encode(t), t), Reject::out_of_range);
  t.channels = 4;
  EXPECT_EQ(decode(encode(t), t), Reject::out_of_range);
  t = {.samples = 1, .channels = 3, .tick_us = 1000, .table_id = 1};
  EXPECT_EQ(decode(encode(t), t), Reject::out_of_range);
  t = {.samples = 2, .channels = 3, .tick_us = 99, .table_id = 1};
  EXPECT_EQ(decode(encode(t), t), Reject::out_of_range);

  msg::table_data d{.index = 65535, .pulse0_us = 0, .pulse1_us = 0, .pulse2_us = 0};
  EXPECT_EQ(decode(encode(d), d), Reject::out_of_range);

  // The full int32 range is valid for values (a CRC-32 travels in config_value.value).
  msg::fault fl{.code = 0, .state = 4, .channel = 0, .value = std::numeric_limits<std::int32_t>::min()};
  EXPECT_EQ(decode(encode(fl), fl), Reject::out_of_range);
  fl.state = 0;
  EXPECT_EQ(decode(encode(fl), fl), Reject::ok);

  msg::config_set cs{.key = 1, .index = 0, .value = 0, .commit = 2};
  EXPECT_EQ(decode(encode(cs), cs), Reject::out_of_range);
  cs = {.key = 0, .index = 0, .value = 0, .commit = 0};
  EXPECT_EQ(decode(encode(cs), cs), Reject::out_of_range);
}

// For every field whose range leaves values of its width out: min - 1 and max + 1 are rejected
// by both decoders, min and max accepted, the other fields held valid.
TEST(Rejects, EveryFieldJustOutsideItsRange) {
  int checked = 0;
  for (const MessageInfo& m : catalogue()) {
    for (std::size_t i = 0; i < m.field_count; ++i) {
      const FieldInfo& fi = m.fields[i];
      SCOPED_TRACE(std::string(m.name) + "." + fi.name);
      const std::int64_t lo = fi.is_signed ? -(std::int64_t{1} << (fi.bits - 1)) : 0;
      const std::int64_t hi = fi.is_signed ? (std::int64_t{1} << (fi.bits - 1)) - 1
                                           : (std::int64_t{1} << fi.bits) - 1;
      const std::uint64_t mask = (std::uint64_t{1} << fi.bits) - 1;
      for (std::int64_t raw : {fi.min - 1, fi.max + 1, fi.min, fi.max}) {
        if (raw < lo || raw > hi) continue;  // not representable: nothing to reject
        Frame f = minimal_frame(m);
        write_bits(f, fi.start_bit, fi.bits, static_cast<std::uint64_t>(raw) & mask);
        const bool inside = raw >= fi.min && raw <= fi.max;
        std::int64_t v[kMaxFields] = {};
        EXPECT_EQ(decode_raw(f, v, kMaxFields), inside ? Reject::ok : Reject::out_of_range) << raw;
        if (inside) {
          EXPECT_EQ(v[i], raw);
        } else {
          ++checked;
        }
        // encode_raw refuses the same value.
        std::vector<std::int64_t> vals;
        for (std::size_t k = 0; k < m.field_count; ++k) vals.push_back(m.fields[k].min);
        vals[i] = raw;
        Frame g;
        EXPECT_EQ(encode_raw(m.id, vals.data(), vals.size(), g), inside) << raw;
      }
    }
  }
  EXPECT_GE(checked, 15);  // the catalogue has that many restricted fields
}

TEST(Rejects, EncodeRawRefusesBadInput) {
  const std::int64_t v[] = {1, 0x22, 0x12345678};
  Frame f;
  f.id = 0x7AB;
  f.dlc = 3;
  EXPECT_FALSE(encode_raw(0x101, v, 3, f));  // unknown id
  EXPECT_FALSE(encode_raw(0x100, v, 2, f));  // too few
  const std::int64_t four[] = {1, 2, 3, 4};
  EXPECT_FALSE(encode_raw(0x100, four, 4, f));                  // too many
  const std::int64_t big[] = {256, 0, 0};
  EXPECT_FALSE(encode_raw(0x100, big, 3, f));                   // beyond 8 bits
  const std::int64_t neg[] = {1, 0, -1};
  EXPECT_FALSE(encode_raw(0x100, neg, 3, f));                   // negative into unsigned
  EXPECT_FALSE(encode_raw(0x100, nullptr, 3, f));
  EXPECT_EQ(f.id, 0x7AB);  // untouched
  EXPECT_EQ(f.dlc, 3);
}

TEST(DecodeRaw, WritesAtMostCapacityButValidatesAll) {
  const Frame f = encode(msg::status{.state = 2, .fault_code = 3, .protocol_version = 1,
                                     .flags = 0, .rx_frames = 10, .rx_errors = 20});
  std::int64_t v[8] = {-7, -7, -7, -7, -7, -7, -7, -7};
  ASSERT_EQ(decode_raw(f, v, 2), Reject::ok);
  EXPECT_EQ(v[0], 2);
  EXPECT_EQ(v[1], 3);
  EXPECT_EQ(v[2], -7);
  EXPECT_EQ(decode_raw(f, nullptr, 0), Reject::ok);
  Frame bad = f;
  bad.data[0] = 9;  // state out of range, beyond the capacity
  EXPECT_EQ(decode_raw(bad, v, 0), Reject::out_of_range);
  bad = f;
  bad.data[7] = 0xFF;  // rx_errors uses all 16 bits: still fine
  EXPECT_EQ(decode_raw(bad, v, 0), Reject::ok);
}

// ---------------------------------------------------------------------------------------------
// Signed fields.

TEST(Signed, MinusOneMinAndMaxRoundTrip) {
  for (std::int16_t x : {std::int16_t{-1}, std::int16_t{-32767}, std::int16_t{32767},
                         std::int16_t{0}, std::int16_t{1}}) {
    const msg::loadcell m{.seq = 1, .force_x_mN = x, .force_y_mN = x, .force_z_mN = x};
    const Frame f = encode(m);
    const auto u = static_cast<std::uint16_t>(x);
    EXPECT_EQ(f.data[2], u & 0xFF);
    EXPECT_EQ(f.data[3], u >> 8);
    msg::loadcell back{};
    ASSERT_EQ(decode(f, back), Reject::ok);
    EXPECT_EQ(back.force_x_mN, x);
    EXPECT_EQ(back.force_z_mN, x);
  }
  for (std::int32_t x : {-1, -2147483647, 2147483647}) {
    const msg::config_value m{.key = 1, .index = 0, .value = x, .result = 0};
    msg::config_value back{};
    ASSERT_EQ(decode(encode(m), back), Reject::ok);
    EXPECT_EQ(back.value, x);
  }
  EXPECT_EQ(bytes_of(encode(msg::fault{.code = 0, .state = 0, .channel = 0, .value = -1})),
            (std::vector<std::uint8_t>{0, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0}));
}

TEST(Signed, DecodeRawSignExtends) {
  // force_x_mN = 0xFFFF (-1), force_y_mN = 0x8001 (-32767), force_z_mN = 0x7FFF.
  const Frame f = frame_of(0x400, {0x00, 0x00, 0xFF, 0xFF, 0x01, 0x80, 0xFF, 0x7F});
  std::int64_t v[kMaxFields] = {};
  ASSERT_EQ(decode_raw(f, v, kMaxFields), Reject::ok);
  EXPECT_EQ(v[1], -1);
  EXPECT_EQ(v[2], -32767);
  EXPECT_EQ(v[3], 32767);
  // 0x8000 = -32768 is representable but outside [-32767, 32767].
  const Frame g = frame_of(0x400, {0x00, 0x00, 0x00, 0x80, 0x00, 0x00, 0x00, 0x00});
  EXPECT_EQ(decode_raw(g, v, kMaxFields), Reject::out_of_range);
  // 32-bit: config_value.value = 0xFFFFFFFE -> -2, not 4294967294.
  const Frame h = frame_of(0x220, {0x01, 0x00, 0xFE, 0xFF, 0xFF, 0xFF, 0x00});
  ASSERT_EQ(decode_raw(h, v, kMaxFields), Reject::ok);
  EXPECT_EQ(v[2], -2);
  // An unsigned 32-bit field is not sign-extended.
  const Frame t = frame_of(0x410, {0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFF});
  ASSERT_EQ(decode_raw(t, v, kMaxFields), Reject::ok);
  EXPECT_EQ(v[1], 4294967295LL);
}

// ---------------------------------------------------------------------------------------------
// The packer itself, on layouts the catalogue does not (yet) use: unaligned and byte-crossing.

TEST(Packer, UnalignedSignedField) {
  const FieldInfo x{"x", 3, 5, true, -16, 15, ""};
  Frame f;
  pack_field(f, x, -1);
  EXPECT_EQ(f.data[0], 0xF8);
  EXPECT_EQ(unpack_field(f, x), -1);
  Frame g;
  pack_field(g, x, 5);
  EXPECT_EQ(g.data[0], 0x28);
  EXPECT_EQ(unpack_field(g, x), 5);
  pack_field(g, x, -16);
  EXPECT_EQ(g.data[0], 0x80);
  EXPECT_EQ(unpack_field(g, x), -16);
}

TEST(Packer, CrossesBytesAndKeepsNeighbours) {
  const FieldInfo x{"x", 6, 4, false, 0, 15, ""};
  Frame f;
  pack_field(f, x, 0xF);
  EXPECT_EQ(f.data[0], 0xC0);
  EXPECT_EQ(f.data[1], 0x03);
  EXPECT_EQ(unpack_field(f, x), 15);

  Frame g;
  std::memset(g.data, 0xFF, 8);
  pack_field(g, x, 0);
  EXPECT_EQ(g.data[0], 0x3F);
  EXPECT_EQ(g.data[1], 0xFC);
  for (int i = 2; i < 8; ++i) EXPECT_EQ(g.data[i], 0xFF);
  pack_field(g, x, 0x1A);  // bits beyond the width are dropped
  EXPECT_EQ(unpack_field(g, x), 0xA);

  const FieldInfo w{"w", 7, 32, false, 0, 4294967295LL, ""};
  Frame h;
  pack_field(h, w, 0xFFFFFFFFLL);
  const std::uint8_t wide[8] = {0x80, 0xFF, 0xFF, 0xFF, 0x7F, 0, 0, 0};
  EXPECT_EQ(std::memcmp(h.data, wide, 8), 0);
  EXPECT_EQ(unpack_field(h, w), 0xFFFFFFFFLL);

  const FieldInfo top{"top", 63, 1, true, -1, 0, ""};
  Frame t;
  pack_field(t, top, -1);
  EXPECT_EQ(t.data[7], 0x80);
  EXPECT_EQ(unpack_field(t, top), -1);
}

TEST(Packer, RefusesFieldsOutsideTheFrame) {
  Frame f;
  std::memset(f.data, 0xAA, 8);
  const Frame before = f;
  for (const FieldInfo& bad : {FieldInfo{"a", 60, 8, false, 0, 255, ""},
                               FieldInfo{"b", 0, 0, false, 0, 0, ""},
                               FieldInfo{"c", 0, 33, false, 0, 1, ""}}) {
    pack_field(f, bad, 0x55);
    EXPECT_EQ(std::memcmp(f.data, before.data, 8), 0) << bad.name;
    EXPECT_EQ(unpack_field(f, bad), 0) << bad.name;
  }
}

// ---------------------------------------------------------------------------------------------
// The catalogue as data.

TEST(Catalogue, IdsSortedUniqueElevenBitEstopFirst) {
  const std::vector<MessageInfo> c = catalogue();
  ASSERT_EQ(c.size(), kMessageCount);
  ASSERT_GE(c.size(), 2u);
  for (std::size_t i = 1; i < c.size(); ++i) EXPECT_LT(c[i - 1].id, c[i].id) << c[i].name;
  for (const MessageInfo& m : c) EXPECT_LT(m.id, 0x800) << m.name;
  EXPECT_STREQ(c[0].name, "estop");
  EXPECT_EQ(c[0].id, static_cast<std::uint16_t>(MessageId::estop));
  EXPECT_STREQ(c[1].name, "fault");  // e-stop and faults first
}

TEST(Catalogue, NamesUnique) {
  std::set<std::string> names;
  for (const MessageInfo& m : catalogue()) {
    EXPECT_TRUE(names.insert(m.name).second) << m.name;
    std::set<std::string> fields;
    for (std::size_t i = 0; i < m.field_count; ++i)
      EXPECT_TRUE(fields.insert(m.fields[i].name).second) << m.name << "." << m.fields[i].name;
  }
}

TEST(Catalogue, FindMessage) {
  const std::vector<MessageInfo> c = catalogue();
  for (const MessageInfo& m : c) {
    const MessageInfo* found = find_message(m.id);
    ASSERT_NE(found, nullptr) << m.name;
    EXPECT_STREQ(found->name, m.name);
  }
  std::size_t known = 0;
  for (unsigned id = 0; id <= 0xFFFF; ++id)
    if (find_message(static_cast<std::uint16_t>(id)) != nullptr) ++known;
  EXPECT_EQ(known, c.size());
  EXPECT_EQ(find_message(0x011), nullptr);
  EXPECT_EQ(find_message(0x7FF), nullptr);
}

TEST(Catalogue, FieldsFitDoNotOverlapAndCountsAgree) {
  std::size_t most = 0;
  for (const MessageInfo& m : catalogue()) {
    SCOPED_TRACE(m.name);
    EXPECT_LE(m.dlc, 8);
    EXPECT_GE(m.field_count, 1);
    most = std::max<std::size_t>(most, m.field_count);
    std::vector<bool> used(64, false);
    for (std::size_t i = 0; i < m.field_count; ++i) {
      const FieldInfo& f = m.fields[i];
      EXPECT_LE(f.start_bit + f.bits, m.dlc * 8) << f.name;
      EXPECT_LE(f.min, f.max) << f.name;
      for (unsigned b = f.start_bit; b < f.start_bit + f.bits && b < 64; ++b) {
        EXPECT_FALSE(used[b]) << f.name << " overlaps at bit " << b;
        used[b] = true;
      }
    }
  }
  EXPECT_EQ(most, kMaxFields);
}

TEST(Catalogue, KnownEntries) {
  const MessageInfo* hb = find_message(0x100);
  ASSERT_NE(hb, nullptr);
  EXPECT_STREQ(hb->name, "heartbeat");
  EXPECT_TRUE(hb->from_host);
  EXPECT_EQ(hb->dlc, 8);
  ASSERT_EQ(hb->field_count, 3);
  EXPECT_STREQ(hb->fields[2].name, "host_time_ms");
  EXPECT_EQ(hb->fields[2].start_bit, 16);
  EXPECT_EQ(hb->fields[2].bits, 32);
  EXPECT_EQ(hb->fields[2].max, 4294967295LL);

  const MessageInfo* lc = find_message(static_cast<std::uint16_t>(MessageId::loadcell));
  ASSERT_NE(lc, nullptr);
  EXPECT_FALSE(lc->from_host);
  EXPECT_TRUE(lc->fields[1].is_signed);
  EXPECT_EQ(lc->fields[1].min, -32767);
  EXPECT_STREQ(lc->fields[1].comment, "force along x");
  EXPECT_STREQ(lc->comment, "One calibrated, tared load-cell sample, stand frame");
}

TEST(RejectNames, DistinctKebabCase) {
  EXPECT_STREQ(to_string(Reject::ok), "ok");
  EXPECT_STREQ(to_string(Reject::unknown_id), "unknown-id");
  EXPECT_STREQ(to_string(Reject::bad_length), "bad-length");
  EXPECT_STREQ(to_string(Reject::out_of_range), "out-of-range");
  EXPECT_STREQ(to_string(Reject::incomplete_table), "incomplete-table");
  EXPECT_STREQ(to_string(Reject::read_only), "read-only");
  std::set<std::string> seen;
  for (int r = 0; r <= static_cast<int>(Reject::not_ready); ++r) {
    const std::string s = to_string(static_cast<Reject>(r));
    EXPECT_NE(s, "invalid") << r;
    EXPECT_TRUE(seen.insert(s).second) << s;
    for (char ch : s) EXPECT_TRUE((ch >= 'a' && ch <= 'z') || ch == '-') << s;
  }
  EXPECT_STREQ(to_string(static_cast<Reject>(200)), "invalid");
}

TEST(Decode, RefusesSetReservedBits) {
  // heartbeat uses bits 0..47 of its 8 bytes; fault 0..55; jog 0..39 of 6; table_begin 0..47.
  msg::heartbeat hb{};
  hb.protocol_version = 1;
  Frame f = encode(hb);
  msg::heartbeat back{};
  ASSERT_EQ(decode(f, back), Reject::ok);
  for (int byte : {6, 7}) {
    for (int bit = 0; bit < 8; ++bit) {
      Frame g = f;
      g.data[byte] = static_cast<std::uint8_t>(1u << bit);
      EXPECT_EQ(decode(g, back), Reject::reserved_bits) << byte << ":" << bit;
      std::int64_t raw[8];
      EXPECT_EQ(decode_raw(g, raw, 8), Reject::reserved_bits);
    }
  }
  Frame j = encode(msg::jog{0, 1500, 100});
  j.data[5] = 0x80;
  msg::jog jb{};
  EXPECT_EQ(decode(j, jb), Reject::reserved_bits);
  Frame fa = encode(msg::fault{});
  fa.data[7] = 1;
  msg::fault fb{};
  EXPECT_EQ(decode(fa, fb), Reject::reserved_bits);
}

}  // namespace
}  // namespace orni::proto
