// The firmware core's configuration: the ceilings and the whole-set check (commit), the stored
// image, config_set / config_get, and storing the active configuration once idle.
#include "firmware/core.hpp"

#include "firmware/core_internal.hpp"
#include "protocols/crc.hpp"

namespace orni::fw {

using namespace detail;
using proto::inside_limits;

Reject check_ceiling(ConfigKey key, std::int32_t value, const Ceilings& k) {
  bool ok = true;
  switch (key) {
    case ConfigKey::channel_min_pulse_us:
    case ConfigKey::channel_max_pulse_us:
    case ConfigKey::channel_rest_pulse_us:
      ok = value >= k.min_pulse_us && value <= k.max_pulse_us;
      break;
    case ConfigKey::channel_max_speed_us_per_s: ok = value <= k.max_speed_us_per_s; break;
    case ConfigKey::force_limit_mN: ok = value <= k.force_limit_mN; break;
    case ConfigKey::watchdog_timeout_ms: ok = value <= k.watchdog_timeout_ms; break;
    default: break;
  }
  return ok ? Reject::ok : Reject::out_of_range;
}

Reject validate_config(const Config& config, std::uint32_t tick_us, const Ceilings& ceilings) {
  for (const ChannelLimits& c : config.channel) {
    if (!channel_ok(c)) return Reject::inconsistent;
  }
  for (const ConfigItem& it : kConfigItems.item) {
    if (check_ceiling(it.key, config_value(config, it), ceilings) != Reject::ok) {
      return Reject::inconsistent;
    }
  }
  for (int a = 0; a < kAxes; ++a) {
    if (config.gain_uN_per_count[a] == 0) return Reject::inconsistent;
    if (config.force_limit_mN[a] <= 0) return Reject::inconsistent;
  }
  if (config.watchdog_timeout_ms < 20 || config.watchdog_timeout_ms > 5000) {
    return Reject::inconsistent;
  }
  if (config.sample_rate_hz < 1 || config.sample_rate_hz > 2000) return Reject::inconsistent;
  // The sample period must be a whole number of ticks: 1 s divisible by rate * tick.
  const std::uint64_t per = static_cast<std::uint64_t>(config.sample_rate_hz) * tick_us;
  if (per == 0 || 1000000u % per != 0) return Reject::inconsistent;
  return Reject::ok;
}

void encode_config_image(const Config& config, const Identity& identity,
                         std::uint8_t (&image)[kConfigImageBytes]) {
  put_le32(image + 0, kImageMagic);
  image[4] = static_cast<std::uint8_t>(kImageVersion);
  image[5] = static_cast<std::uint8_t>(kImageVersion >> 8);
  image[6] = static_cast<std::uint8_t>(kConfigImageBytes);
  image[7] = static_cast<std::uint8_t>(kConfigImageBytes >> 8);
  put_le32(image + 8, identity.rig_id);
  put_le32(image + 12, identity.tick_us);
  std::uint8_t* p = image + 16;
  for_each_value(config, [&p](const std::int32_t& v) {
    put_le32(p, static_cast<std::uint32_t>(v));
    p += 4;
  });
  put_le32(image + kImageCrcAt, proto::crc32(image, kImageCrcAt));
}

bool decode_config_image(const std::uint8_t* image, std::size_t size, const Identity& identity,
                         Config& config, const Ceilings& ceilings) {
  if (image == nullptr || size < kConfigImageBytes) return false;
  if (get_le32(image) != kImageMagic) return false;
  if ((image[4] | image[5] << 8) != kImageVersion) return false;
  if (static_cast<std::size_t>(image[6] | image[7] << 8) != kConfigImageBytes) return false;
  if (get_le32(image + kImageCrcAt) != proto::crc32(image, kImageCrcAt)) return false;
  if (get_le32(image + 8) != identity.rig_id || get_le32(image + 12) != identity.tick_us) {
    return false;
  }
  Config c;
  const std::uint8_t* p = image + 16;
  for_each_value(c, [&p](std::int32_t& v) {
    v = static_cast<std::int32_t>(get_le32(p));
    p += 4;
  });
  if (validate_config(c, identity.tick_us, ceilings) != Reject::ok) return false;
  config = c;
  return true;
}

Reject Core::commit(std::uint32_t now) {
  if (validate_config(pending_, tick_us_, ceilings_) != Reject::ok) return Reject::inconsistent;
  // What only calibration mode may do: change the calibration, or loosen a safety setting.
  bool loosens = false, recalibrates = !limits_valid_ || !same_limits(pending_, active_) ||
                                     !same_offsets(pending_, active_) ||
                                     pending_.sample_rate_hz != active_.sample_rate_hz;
  for (int a = 0; a < kAxes; ++a) {
    if (pending_.gain_uN_per_count[a] != active_.gain_uN_per_count[a]) recalibrates = true;
    if (pending_.force_limit_mN[a] > active_.force_limit_mN[a]) loosens = true;
  }
  if (pending_.watchdog_timeout_ms > active_.watchdog_timeout_ms) loosens = true;
  // Armed (or a servo still driven), only tightening: lower force limits, a shorter watchdog.
  if ((recalibrates || loosens) &&
      (state_ == State::armed || state_ == State::running || any_pulsing())) {
    return Reject::wrong_state;
  }
  if ((recalibrates || loosens) && !calibrating_) return Reject::not_calibrating;
  // Never move the limits under a driven servo: a new range could put it outside at once.
  if (!same_limits(pending_, active_) &&
      (state_ == State::armed || state_ == State::running || any_pulsing())) {
    return Reject::wrong_state;
  }
  // Nor past a limp servo's known position: its next pulse starts where it stands (see
  // drive_outputs), which must be inside the limits, so the first pulse could not be a jump.
  // Arm under the old limits to bring it to rest first.
  for (int c = 0; c < kChannels; ++c) {
    if (known_[c] && !inside_limits(ps_to_us(known_ps_[c]), pending_.channel[c])) {
      return Reject::outside_limits;
    }
  }
  if (!same_offsets(pending_, active_)) {
    // The tare was taken against the old offsets.
    tared_ = false;
    for (std::int32_t& t : tare_counts_) t = 0;
  }
  const bool rate_changed = pending_.sample_rate_hz != active_.sample_rate_hz;
  const bool limits_changed = !same_limits(pending_, active_);
  active_ = pending_;
  limits_valid_ = true;
  sample_period_us_ = 1000000u / static_cast<std::uint32_t>(active_.sample_rate_hz);
  if (rate_changed) stream_acc_us_ = 0;
  // The whole held table against new limits: up to 512 samples, the one table check left
  // inside a single ingest. It runs only when the channel limits change, which a commit may do
  // only disarmed with no servo pulsing (above); a held table was accepted against the limits
  // active since, so a commit that keeps them (possible while armed) cannot change its verdict.
  if (table_valid_ && limits_changed &&
      check_table(table_, table_samples_, table_channels_, table_tick_us_, active_).result !=
          Reject::ok) {
    table_valid_ = false;
  }
  // An upload in progress is judged against the limits active at its table_end: check the
  // samples it has so far again under the new ones (the CRC does not depend on them).
  if (limits_changed && upload_.active && upload_.error == Reject::ok) {
    upload_.outside = TableVerdict{};
    upload_.slew = TableVerdict{};
    for (std::uint16_t k = 0; k < upload_.next; ++k) check_upload_sample(k);
  }
  if (recalibrates || loosens) ++calibrations_;
  // Kept across power cycles: stored by step() once nothing is driven (see store_config).
  if (hal_.store_config != nullptr) store_pending_ = true;
  send_event(EventCode::config_committed, 0, 0, now);
  return Reject::ok;
}

void Core::on_config_set(const Frame& f, std::uint32_t now) {
  msg::config_set m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  const KeyKind kind = kind_of(m.key);
  Reject result = check_index(kind, m.index);
  if (result == Reject::ok && kind == KeyKind::read_only) result = Reject::read_only;
  if (result == Reject::ok && state_ == State::running) result = Reject::wrong_state;
  if (result == Reject::ok) result = check_ceiling(static_cast<ConfigKey>(m.key), m.value, ceilings_);
  if (result == Reject::ok) {
    *proto::config_slot(pending_, static_cast<ConfigKey>(m.key), m.index) = m.value;
    if (m.commit != 0) result = commit(now);
  }
  // The answer holds the value as the rig now has it: the pending copy for a settable key
  // (the new value when taken), the fixed value for a read-only one.
  msg::config_value v{};
  v.key = m.key;
  v.index = m.index;
  if (kind == KeyKind::channel || kind == KeyKind::axis || kind == KeyKind::scalar) {
    if (check_index(kind, m.index) == Reject::ok) {
      v.value = *proto::config_slot(pending_, static_cast<ConfigKey>(m.key), m.index);
    }
  } else if (kind == KeyKind::read_only && m.index == 0) {
    v.value = read_only_value(m.key);
  }
  v.result = static_cast<std::uint8_t>(result);
  send(proto::encode(v));
}

std::int32_t Core::read_only_value(std::uint8_t key) const {
  switch (static_cast<ConfigKey>(key)) {
    case ConfigKey::tick_us: return static_cast<std::int32_t>(tick_us_);
    case ConfigKey::rig_id: return static_cast<std::int32_t>(rig_id_);
    case ConfigKey::rx_lost: return sat32(rx_lost());
    case ConfigKey::calibrations: return sat32(calibrations_);
    case ConfigKey::limits_crc32:
      return limits_valid_ ? static_cast<std::int32_t>(limits_crc32(active_)) : 0;
    default: return 0;
  }
}

void Core::on_config_get(const Frame& f, std::uint32_t now) {
  msg::config_get m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  const KeyKind kind = kind_of(m.key);
  msg::config_value v{};
  v.key = m.key;
  v.index = m.index;
  v.value = 0;
  Reject result = check_index(kind, m.index);
  if (result == Reject::ok) {
    if (kind == KeyKind::read_only) {
      v.value = read_only_value(m.key);
      if (static_cast<ConfigKey>(m.key) == ConfigKey::limits_crc32 && !limits_valid_) {
        result = Reject::no_limits;
      }
    } else {
      v.value = *proto::config_slot(active_, static_cast<ConfigKey>(m.key), m.index);
    }
  }
  v.result = static_cast<std::uint8_t>(result);
  send(proto::encode(v));
}

void Core::store_config() {
  store_pending_ = false;
  std::uint8_t image[kConfigImageBytes];
  encode_config_image(active_, Identity{rig_id_, tick_us_}, image);
  const std::uint32_t crc = get_le32(image + kImageCrcAt);
  // The same image again (a host uploading the same limits each session) costs no flash wear.
  if (stored_crc_known_ && crc == stored_crc_) return;
  if (hal_.store_config(hal_.ctx, image, sizeof image)) {
    stored_crc_known_ = true;
    stored_crc_ = crc;
  } else {
    ++store_failures_;
    stored_crc_known_ = false;
  }
}

}  // namespace orni::fw
