// The firmware core's private helpers, shared by its source files (core.cpp and the per-subject
// files beside it: config, upload, player, loadcell, safety). Not part of the core's interface:
// only firmware/*.cpp include it.
#pragma once

#include <cstddef>
#include <cstdint>

#include "firmware/core.hpp"
#include "protocols/codec.hpp"

namespace orni::fw::detail {

namespace msg = proto::msg;
using proto::ConfigKey;
using proto::EventCode;
using proto::MessageId;

inline constexpr std::int64_t kPsPerUs = 1000000;

constexpr std::uint16_t id_of(MessageId m) { return static_cast<std::uint16_t>(m); }

constexpr std::int64_t clamp64(std::int64_t v, std::int64_t lo, std::int64_t hi) {
  return v < lo ? lo : (v > hi ? hi : v);
}

constexpr std::int32_t sat32(std::int64_t v) {
  return static_cast<std::int32_t>(clamp64(v, -2147483647LL, 2147483647LL));
}

constexpr std::int16_t sat16(std::int64_t v) {
  return static_cast<std::int16_t>(clamp64(v, -32767, 32767));
}

constexpr std::int64_t abs64(std::int64_t v) { return v < 0 ? -v : v; }

// Elapsed time from `then` to `now` on the wrapping us clock; a `now` before `then` (a frame
// stamped just ahead of the last step) counts as no time.
constexpr std::uint32_t since(std::uint32_t now, std::uint32_t then) {
  const std::uint32_t d = now - then;
  return static_cast<std::int32_t>(d) < 0 ? 0u : d;
}

// Division rounding half away from zero (den > 0).
constexpr std::int64_t div_round(std::int64_t num, std::int64_t den) {
  return num >= 0 ? (num + den / 2) / den : -((-num + den / 2) / den);
}

constexpr std::uint16_t ps_to_us(std::int64_t ps) {
  return static_cast<std::uint16_t>(clamp64((ps + kPsPerUs / 2) / kPsPerUs, 0, 65535));
}

inline void put_le32(std::uint8_t* p, std::uint32_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
  p[2] = static_cast<std::uint8_t>(v >> 16);
  p[3] = static_cast<std::uint8_t>(v >> 24);
}

inline std::uint32_t get_le32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 | std::uint32_t{p[2]} << 16 |
         std::uint32_t{p[3]} << 24;
}

inline constexpr std::uint32_t kImageMagic = 0x434E524Fu;  // "ORNC" as little-endian bytes
inline constexpr std::uint16_t kImageVersion = 1;
inline constexpr std::size_t kImageCrcAt = kConfigImageBytes - 4;

// The 23 values of a Config in image order (see kConfigImageBytes).
template <class C, class F>
inline void for_each_value(C& c, F f) {
  for (auto& ch : c.channel) {
    f(ch.min_pulse_us);
    f(ch.max_pulse_us);
    f(ch.rest_pulse_us);
    f(ch.max_speed_us_per_s);
  }
  for (auto& v : c.gain_uN_per_count) f(v);
  for (auto& v : c.offset_counts) f(v);
  for (auto& v : c.force_limit_mN) f(v);
  f(c.watchdog_timeout_ms);
  f(c.sample_rate_hz);
}

inline bool channel_ok(const ChannelLimits& c) {
  return 500 <= c.min_pulse_us && c.min_pulse_us < c.rest_pulse_us &&
         c.rest_pulse_us < c.max_pulse_us && c.max_pulse_us <= 2500 && c.max_speed_us_per_s > 0;
}

inline bool same_limits(const Config& a, const Config& b) {
  for (int c = 0; c < kChannels; ++c) {
    if (!(a.channel[c] == b.channel[c])) return false;
  }
  return true;
}

inline bool same_offsets(const Config& a, const Config& b) {
  for (int i = 0; i < kAxes; ++i) {
    if (a.offset_counts[i] != b.offset_counts[i]) return false;
  }
  return true;
}

// Where a configuration key lives; null for unknown keys and bad indices.
enum class KeyKind : std::uint8_t { unknown, channel, axis, scalar, read_only };

inline KeyKind kind_of(std::uint8_t key) {
  switch (static_cast<ConfigKey>(key)) {
    case ConfigKey::channel_min_pulse_us:
    case ConfigKey::channel_max_pulse_us:
    case ConfigKey::channel_rest_pulse_us:
    case ConfigKey::channel_max_speed_us_per_s: return KeyKind::channel;
    case ConfigKey::loadcell_gain_uN_per_count:
    case ConfigKey::loadcell_offset_counts:
    case ConfigKey::force_limit_mN: return KeyKind::axis;
    case ConfigKey::watchdog_timeout_ms:
    case ConfigKey::sample_rate_hz: return KeyKind::scalar;
    case ConfigKey::tick_us:
    case ConfigKey::limits_crc32:
    case ConfigKey::rig_id:
    case ConfigKey::rx_lost:
    case ConfigKey::calibrations: return KeyKind::read_only;
  }
  return KeyKind::unknown;
}

inline Reject check_index(KeyKind kind, std::uint8_t index) {
  switch (kind) {
    case KeyKind::unknown: return Reject::unknown_key;
    case KeyKind::channel: return index < kChannels ? Reject::ok : Reject::bad_index;
    case KeyKind::axis: return index < kAxes ? Reject::ok : Reject::bad_index;
    case KeyKind::scalar:
    case KeyKind::read_only: return index == 0 ? Reject::ok : Reject::bad_index;
  }
  return Reject::unknown_key;
}

inline std::int64_t rest_ps(const ChannelLimits& c) { return c.rest_pulse_us * kPsPerUs; }

}  // namespace orni::fw::detail
