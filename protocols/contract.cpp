#include "protocols/contract.hpp"

#include "protocols/crc.hpp"

namespace orni::proto {

namespace {

void put_le32(std::uint8_t* p, std::uint32_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
  p[2] = static_cast<std::uint8_t>(v >> 16);
  p[3] = static_cast<std::uint8_t>(v >> 24);
}

}  // namespace

std::int32_t* config_slot(Config& c, ConfigKey key, std::uint8_t index) {
  switch (key) {
    case ConfigKey::channel_min_pulse_us: return &c.channel[index].min_pulse_us;
    case ConfigKey::channel_max_pulse_us: return &c.channel[index].max_pulse_us;
    case ConfigKey::channel_rest_pulse_us: return &c.channel[index].rest_pulse_us;
    case ConfigKey::channel_max_speed_us_per_s: return &c.channel[index].max_speed_us_per_s;
    case ConfigKey::loadcell_gain_uN_per_count: return &c.gain_uN_per_count[index];
    case ConfigKey::loadcell_offset_counts: return &c.offset_counts[index];
    case ConfigKey::force_limit_mN: return &c.force_limit_mN[index];
    case ConfigKey::watchdog_timeout_ms: return &c.watchdog_timeout_ms;
    case ConfigKey::sample_rate_hz: return &c.sample_rate_hz;
    default: return nullptr;
  }
}

std::int32_t& config_value(Config& config, ConfigItem item) {
  return *config_slot(config, item.key, item.index);
}

std::int32_t config_value(const Config& config, ConfigItem item) {
  return config_value(const_cast<Config&>(config), item);
}

std::uint32_t limits_crc32(const Config& config) {
  std::uint8_t bytes[kChannels * 16];
  std::uint8_t* p = bytes;
  for (const ChannelLimits& c : config.channel) {
    put_le32(p + 0, static_cast<std::uint32_t>(c.min_pulse_us));
    put_le32(p + 4, static_cast<std::uint32_t>(c.max_pulse_us));
    put_le32(p + 8, static_cast<std::uint32_t>(c.rest_pulse_us));
    put_le32(p + 12, static_cast<std::uint32_t>(c.max_speed_us_per_s));
    p += 16;
  }
  return crc32(bytes, sizeof bytes);
}

std::uint32_t table_crc32(const std::uint16_t (*samples)[kChannels], std::uint16_t count,
                          std::uint8_t channels) {
  std::uint32_t crc = 0;
  for (std::uint16_t k = 0; k < count; ++k) {
    std::uint8_t bytes[2 * kChannels] = {};
    for (std::uint8_t c = 0; c < channels; ++c) {
      bytes[2 * c] = static_cast<std::uint8_t>(samples[k][c]);
      bytes[2 * c + 1] = static_cast<std::uint8_t>(samples[k][c] >> 8);
    }
    crc = crc32(bytes, static_cast<std::size_t>(2 * channels), crc);
  }
  return crc;
}

TableVerdict check_table(const std::uint16_t (*samples)[kChannels], std::uint16_t count,
                         std::uint8_t channels, std::uint32_t tick_us, const Config& config) {
  TableVerdict v;
  if (count < 2 || count > kMaxTableSamples || channels < 1 || channels > kChannels) {
    v.result = Reject::out_of_range;
    return v;
  }
  // Every sample inside its channel's [min, max], in sample order.
  for (std::uint16_t k = 0; k < count; ++k) {
    for (std::uint8_t c = 0; c < channels; ++c) {
      if (!inside_limits(samples[k][c], config.channel[c])) {
        v.result = Reject::outside_limits;
        v.channel = c;
        v.index = k;
        return v;
      }
    }
  }
  // Every step (k-1 -> k) and the wrap (last -> 0) within max_speed * tick.
  for (std::uint16_t n = 1; n <= count; ++n) {
    const std::uint16_t k = n == count ? 0 : n;
    const std::uint16_t prev = static_cast<std::uint16_t>(n - 1);
    for (std::uint8_t c = 0; c < channels; ++c) {
      if (!step_within_slew(samples[prev][c], samples[k][c], config.channel[c], tick_us)) {
        v.result = Reject::slew_exceeded;
        v.channel = c;
        v.index = k;
        v.detail = n == count ? 1 : 0;
        return v;
      }
    }
  }
  return v;
}

}  // namespace orni::proto
