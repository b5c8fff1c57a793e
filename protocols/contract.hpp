// The rig's wire contract beyond the frames: the configuration a host sets (Config, walked as
// kConfigItems), the waveform-table checks the rig applies (check_table) and the CRCs both sides
// compute (table_crc32, limits_crc32). The firmware core enforces it and the host plans against
// it, both from here. Freestanding: no heap, no exceptions, no RTTI, integers only.
#pragma once

#include <cstddef>
#include <cstdint>

#include "protocols/rig.hpp"

namespace orni::proto {

inline constexpr std::uint16_t kMaxTableSamples = 512;  // per channel, one period
inline constexpr std::uint8_t kNone = 255;              // "no channel / axis" in frames

// One servo channel's limits (config keys 1..4).
struct ChannelLimits {
  std::int32_t min_pulse_us = 0;
  std::int32_t max_pulse_us = 0;
  std::int32_t rest_pulse_us = 0;
  std::int32_t max_speed_us_per_s = 0;  // slew limit
  friend bool operator==(const ChannelLimits&, const ChannelLimits&) = default;
};

// The settable configuration. All zero at start-up: every key must be set before the first
// commit succeeds.
struct Config {
  ChannelLimits channel[kChannels] = {};
  std::int32_t gain_uN_per_count[kAxes] = {};
  std::int32_t offset_counts[kAxes] = {};
  std::int32_t force_limit_mN[kAxes] = {};
  std::int32_t watchdog_timeout_ms = 0;
  std::int32_t sample_rate_hz = 0;
};

// Every settable configuration value as (key, index): per channel min, max, rest, max_speed;
// per axis gain, offset, force limit; the watchdog timeout; the sample rate last (a host that
// sets them all commits with the last). What a host walks to set or read a whole Config.
struct ConfigItem {
  ConfigKey key;
  std::uint8_t index;
};
inline constexpr std::size_t kConfigItemCount = kChannels * 4 + kAxes * 3 + 2;
struct ConfigItems {
  ConfigItem item[kConfigItemCount];
};
constexpr ConfigItems make_config_items() {
  using K = ConfigKey;
  constexpr K per_channel[] = {K::channel_min_pulse_us, K::channel_max_pulse_us,
                               K::channel_rest_pulse_us, K::channel_max_speed_us_per_s};
  constexpr K per_axis[] = {K::loadcell_gain_uN_per_count, K::loadcell_offset_counts,
                            K::force_limit_mN};
  ConfigItems r{};
  std::size_t n = 0;
  for (std::uint8_t ch = 0; ch < kChannels; ++ch) {
    for (K k : per_channel) r.item[n++] = {k, ch};
  }
  for (std::uint8_t a = 0; a < kAxes; ++a) {
    for (K k : per_axis) r.item[n++] = {k, a};
  }
  r.item[n++] = {K::watchdog_timeout_ms, 0};
  r.item[n++] = {K::sample_rate_hz, 0};
  return r;
}
inline constexpr ConfigItems kConfigItems = make_config_items();

// Where a settable key's value lives in `config`: null for a key that is not settable (unknown
// or read-only). `index` must be in range for the key (a channel, an axis, or 0).
std::int32_t* config_slot(Config& config, ConfigKey key, std::uint8_t index);
// The value of a settable item in `config` (an item of kConfigItems).
std::int32_t& config_value(Config& config, ConfigItem item);
std::int32_t config_value(const Config& config, ConfigItem item);

// CRC-32 (zlib) of the channel limits: for channel 0, 1, 2 in turn, min, max, rest and
// max_speed, each as a 32-bit little-endian integer (48 bytes).
std::uint32_t limits_crc32(const Config& config);

// The verdict on a waveform table.
struct TableVerdict {
  Reject result = Reject::ok;
  std::uint8_t channel = kNone;
  std::uint16_t index = 0;
  std::uint8_t detail = 0;  // slew_exceeded: 1 when the offending step is the wrap last -> first
};

// The two table checks, per sample and per step: a pulse inside its channel's [min, max]; a step
// between consecutive samples within max_speed * tick (|delta_us| * 1e6 <= speed * tick_us).
constexpr bool inside_limits(std::int32_t pulse_us, const ChannelLimits& l) {
  return pulse_us >= l.min_pulse_us && pulse_us <= l.max_pulse_us;
}
constexpr bool step_within_slew(std::int32_t from_us, std::int32_t to_us, const ChannelLimits& l,
                                std::uint32_t tick_us) {
  const std::int64_t d = std::int64_t{to_us} - from_us;
  return (d < 0 ? -d : d) * 1000000 <= std::int64_t{l.max_speed_us_per_s} * std::int64_t{tick_us};
}

// Checks table samples (sample-major, kChannels pulses per sample, the first `channels` used)
// against the channel limits: every sample inside [min, max], every step between consecutive
// samples and the wrap from the last to the first within max_speed * tick_us. The first failure
// is the answer: any sample outside its limits before any step, steps in sample order, the wrap
// last. (The firmware core does the same checks one sample at a time as an upload arrives; this
// is the whole-table form, used by a commit on the held table and by the host.)
TableVerdict check_table(const std::uint16_t (*samples)[kChannels], std::uint16_t count,
                         std::uint8_t channels, std::uint32_t tick_us, const Config& config);

// CRC-32 of table samples as the host computes it: little-endian u16 pulses, sample-major,
// only the first `channels` channels of each sample.
std::uint32_t table_crc32(const std::uint16_t (*samples)[kChannels], std::uint16_t count,
                          std::uint8_t channels);

}  // namespace orni::proto
