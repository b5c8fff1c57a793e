#include "firmware/core.hpp"

#include "protocols/codec.hpp"
#include "protocols/crc.hpp"

namespace orni::fw {

namespace msg = proto::msg;
using proto::ConfigKey;
using proto::EventCode;
using proto::MessageId;
using proto::inside_limits;
using proto::step_within_slew;

namespace {

constexpr std::int64_t kPsPerUs = 1000000;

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

void put_le32(std::uint8_t* p, std::uint32_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
  p[2] = static_cast<std::uint8_t>(v >> 16);
  p[3] = static_cast<std::uint8_t>(v >> 24);
}

std::uint32_t get_le32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 | std::uint32_t{p[2]} << 16 |
         std::uint32_t{p[3]} << 24;
}

constexpr std::uint32_t kImageMagic = 0x434E524Fu;  // "ORNC" as little-endian bytes
constexpr std::uint16_t kImageVersion = 1;
constexpr std::size_t kImageCrcAt = kConfigImageBytes - 4;

// The 23 values of a Config in image order (see kConfigImageBytes).
template <class C, class F>
void for_each_value(C& c, F f) {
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

bool channel_ok(const ChannelLimits& c) {
  return 500 <= c.min_pulse_us && c.min_pulse_us < c.rest_pulse_us &&
         c.rest_pulse_us < c.max_pulse_us && c.max_pulse_us <= 2500 && c.max_speed_us_per_s > 0;
}

bool same_limits(const Config& a, const Config& b) {
  for (int c = 0; c < kChannels; ++c) {
    if (!(a.channel[c] == b.channel[c])) return false;
  }
  return true;
}

bool same_offsets(const Config& a, const Config& b) {
  for (int i = 0; i < kAxes; ++i) {
    if (a.offset_counts[i] != b.offset_counts[i]) return false;
  }
  return true;
}

// Where a configuration key lives; null for unknown keys and bad indices.
enum class KeyKind : std::uint8_t { unknown, channel, axis, scalar, read_only };

KeyKind kind_of(std::uint8_t key) {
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

Reject check_index(KeyKind kind, std::uint8_t index) {
  switch (kind) {
    case KeyKind::unknown: return Reject::unknown_key;
    case KeyKind::channel: return index < kChannels ? Reject::ok : Reject::bad_index;
    case KeyKind::axis: return index < kAxes ? Reject::ok : Reject::bad_index;
    case KeyKind::scalar:
    case KeyKind::read_only: return index == 0 ? Reject::ok : Reject::bad_index;
  }
  return Reject::unknown_key;
}

std::int64_t rest_ps(const ChannelLimits& c) { return c.rest_pulse_us * kPsPerUs; }

}  // namespace

// ---------------------------------------------------------------------------------------------
// Free checks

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

// ---------------------------------------------------------------------------------------------
// Core

Core::Core(const Hal& hal, const Identity& identity, const Ceilings& ceilings)
    : hal_(hal), rig_id_(identity.rig_id), tick_us_(identity.tick_us), ceilings_(ceilings) {
  // A tick the tables cannot be timed against is a broken build: run safely on 1 ms and
  // latch a fault nobody can clear.
  if (tick_us_ == 0 || tick_us_ > 65535) {
    tick_us_ = 1000;
    state_ = State::fault;
    fault_code_ = FaultCode::internal;
    action_ = Action::cut;
    return;
  }
  check_clock();
  // A configuration kept across a power cycle: used as if committed (the rig can arm after a
  // reset without the host uploading it again, given heartbeats and a live load cell). An
  // image that fails any check is ignored: the rig starts unconfigured.
  if (hal_.load_config != nullptr) {
    std::uint8_t image[kConfigImageBytes] = {};
    if (hal_.load_config(hal_.ctx, image, sizeof image)) {
      Config c;
      if (decode_config_image(image, sizeof image, identity, c, ceilings_)) {
        active_ = c;
        pending_ = c;
        limits_valid_ = true;
        sample_period_us_ = 1000000u / static_cast<std::uint32_t>(active_.sample_rate_hz);
        stored_config_ = StoredConfig::loaded;
        stored_crc_known_ = true;
        stored_crc_ = get_le32(image + kImageCrcAt);
      } else {
        stored_config_ = StoredConfig::invalid;
      }
    }
  }
}

// The board's boot-time measurement of its core clock. A crystal other than the board
// definition's makes every pulse width and the tick wrong by the same ratio: no servo may ever be
// driven, so the fault cuts and never clears.
void Core::check_clock() {
  ClockCheck check;
  if (hal_.clock_check == nullptr || !hal_.clock_check(hal_.ctx, &check)) return;
  clock_verdict_ = check.ok ? ClockVerdict::ok : ClockVerdict::mismatch;
  if (check.ok) return;
  state_ = State::fault;
  fault_code_ = FaultCode::clock_mismatch;
  action_ = Action::cut;
  announce_fault_ = true;
  boot_fault_value_ = sat32(check.measured_hz);
}

void Core::send(const Frame& f) {
  if (hal_.transmit != nullptr) hal_.transmit(hal_.ctx, f);
}

std::uint32_t Core::clock_ms(std::uint32_t now) const {
  const std::uint64_t t = uptime_us_ + (stepped_ ? since(now, last_step_us_) : 0u);
  return static_cast<std::uint32_t>(t / 1000u);
}

void Core::send_event(EventCode code, std::uint8_t arg, std::uint16_t value,
                      std::uint32_t now) {
  msg::event e{};
  e.code = static_cast<std::uint8_t>(code);
  e.arg = arg;
  e.value = value;
  e.t_ms = clock_ms(now);
  send(proto::encode(e));
}

void Core::send_status() {
  msg::status s{};
  s.state = static_cast<std::uint8_t>(state_);
  s.fault_code = static_cast<std::uint8_t>(fault_code_);
  s.protocol_version = proto::kProtocolVersion;
  using proto::StatusFlag;
  const auto bit = [](bool on, StatusFlag f) { return on ? proto::flag(f) : 0u; };
  s.flags = static_cast<std::uint8_t>(
      bit(limits_valid_, StatusFlag::limits_valid) | bit(table_valid_, StatusFlag::table_valid) |
      bit(tared_, StatusFlag::tared) | bit(estop_demand_, StatusFlag::estop) |
      bit(tare_target_ > 0, StatusFlag::taring) | bit(rx_lost() > 0, StatusFlag::rx_lost) |
      bit(calibrating_, StatusFlag::calibrating) | bit(estop_held(), StatusFlag::estop_held));
  s.rx_frames = rx_frames_;
  s.rx_errors = rx_errors_;
  send(proto::encode(s));
}

void Core::reject_frame(const Frame& f, Reject why, std::uint32_t now) {
  ++rx_errors_;
  send_event(EventCode::frame_rejected, static_cast<std::uint8_t>(why), f.id, now);
}

void Core::set_state(State s, std::uint32_t now) {
  if (s == state_) return;
  state_ = s;
  send_event(EventCode::state_changed, static_cast<std::uint8_t>(s), 0, now);
  send_status();
  status_acc_us_ = 0;
}

void Core::cancel_motion() {
  player_ = Player{};
  for (bool& j : jog_active_) j = false;
}

void Core::cut_outputs() {
  for (int c = 0; c < kChannels; ++c) {
    pulsing_[c] = false;
    out_ps_[c] = 0;
    out_us_[c] = kNoPulse;
    if (hal_.set_pulse_us != nullptr) hal_.set_pulse_us(hal_.ctx, c, kNoPulse);
  }
}

std::uint32_t Core::rx_lost() const {
  return hal_.rx_lost != nullptr ? hal_.rx_lost(hal_.ctx) : 0u;
}

bool Core::any_pulsing() const {
  for (bool p : pulsing_) {
    if (p) return true;
  }
  return false;
}

void Core::latch_fault(FaultCode code, std::uint8_t channel, std::int32_t value,
                       std::uint32_t now) {
  const bool cut = code == FaultCode::estop_message || code == FaultCode::estop_input;
  // A latched fault only ever escalates (park -> cut); the first cause is kept otherwise.
  if (state_ == State::fault && (!cut || action_ == Action::cut)) return;
  const State before = state_;
  fault_code_ = code;
  action_ = cut ? Action::cut : Action::park;
  cancel_motion();
  if (cut) cut_outputs();
  send_fault(code, before, channel, value);
  if (before == State::fault) {
    send_status();  // escalation: same state, new code
  } else {
    set_state(State::fault, now);
  }
}

void Core::send_fault(FaultCode code, State before, std::uint8_t channel, std::int32_t value) {
  msg::fault f{};
  f.code = static_cast<std::uint8_t>(code);
  f.state = static_cast<std::uint8_t>(before);
  f.channel = channel;
  f.value = value;
  send(proto::encode(f));
}

bool Core::heartbeat_alive(std::uint32_t now) const {
  if (!hb_alive_ || !limits_valid_) return false;
  const std::uint64_t timeout_us = std::uint64_t(active_.watchdog_timeout_ms) * 1000u;
  return since(now, last_hb_us_) <= timeout_us;
}

bool Core::loadcell_alive(std::uint32_t now) const {
  if (!lc_alive_ || sample_period_us_ == 0) return false;
  return since(now, last_sample_us_) <= std::uint64_t(sample_period_us_) * 2u;
}

bool Core::fault_cause_gone(std::uint32_t now) const {
  switch (fault_code_) {
    case FaultCode::none:
    case FaultCode::estop_message: return true;
    case FaultCode::estop_input: return !estop_held();
    case FaultCode::watchdog: return heartbeat_alive(now);
    case FaultCode::over_force:
      for (int a = 0; a < kAxes; ++a) {
        if (abs64(force_mN_[a]) > active_.force_limit_mN[a]) return false;
      }
      return loadcell_alive(now);
    case FaultCode::stale_loadcell: return loadcell_alive(now);
    case FaultCode::protocol_version: return hb_version_ok_ && heartbeat_alive(now);
    case FaultCode::internal:
    case FaultCode::clock_mismatch: return false;
  }
  return false;
}

// ---------------------------------------------------------------------------------------------
// ingest

void Core::ingest(const Frame& f, std::uint32_t now) {
  ++rx_frames_;
  switch (f.id) {
    case id_of(MessageId::estop): on_estop(f, now); return;
    case id_of(MessageId::heartbeat): on_heartbeat(f, now); return;
    case id_of(MessageId::control): on_control(f, now); return;
    case id_of(MessageId::run): on_run(f, now); return;
    case id_of(MessageId::stop): on_stop(f, now); return;
    case id_of(MessageId::tare): on_tare(f, now); return;
    case id_of(MessageId::jog): on_jog(f, now); return;
    case id_of(MessageId::config_set): on_config_set(f, now); return;
    case id_of(MessageId::config_get): on_config_get(f, now); return;
    case id_of(MessageId::table_begin): on_table_begin(f, now); return;
    case id_of(MessageId::table_data): on_table_data(f, now); return;
    case id_of(MessageId::table_end): on_table_end(f, now); return;
    case id_of(MessageId::diagnostics_get): on_diagnostics_get(f, now); return;
    default:
      // Unknown ids and the rig's own messages: nothing a host may send.
      reject_frame(f, Reject::unknown_id, now);
      return;
  }
}

void Core::on_estop(const Frame& f, std::uint32_t now) {
  msg::estop m{};
  // An e-stop stops the rig even when its frame is malformed: the id alone is the request.
  const Reject r = proto::decode(f, m);
  if (r != Reject::ok) {
    ++rx_errors_;
    send_event(EventCode::frame_rejected, static_cast<std::uint8_t>(r), f.id, now);
  }
  latch_fault(FaultCode::estop_message, kNone, r == Reject::ok ? m.reason : 0, now);
}

void Core::on_heartbeat(const Frame& f, std::uint32_t now) {
  msg::heartbeat m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (m.protocol_version != proto::kProtocolVersion) {
    hb_version_ok_ = false;
    latch_fault(FaultCode::protocol_version, kNone, m.protocol_version, now);
    return;
  }
  hb_version_ok_ = true;
  hb_alive_ = true;
  last_hb_us_ = now;
}

void Core::on_control(const Frame& f, std::uint32_t now) {
  msg::control m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (m.key != proto::kControlKey) return reject_frame(f, Reject::bad_key, now);
  switch (static_cast<proto::ControlOp>(m.op)) {
    case proto::ControlOp::arm:
      if (state_ == State::fault) return reject_frame(f, Reject::faulted, now);
      if (state_ == State::armed) return;  // already armed: nothing to do
      if (state_ != State::idle) return reject_frame(f, Reject::wrong_state, now);
      if (!limits_valid_) return reject_frame(f, Reject::no_limits, now);
      if (estop_holds_now(now)) return reject_frame(f, Reject::faulted, now);
      if (!heartbeat_alive(now) || !loadcell_alive(now)) {
        return reject_frame(f, Reject::not_ready, now);
      }
      cancel_motion();
      for (int c = 0; c < kChannels; ++c) hold_ps_[c] = rest_ps(active_.channel[c]);
      set_state(State::armed, now);
      return;
    case proto::ControlOp::disarm:
      if (state_ == State::fault) return reject_frame(f, Reject::faulted, now);
      cancel_motion();
      set_state(State::idle, now);
      return;
    case proto::ControlOp::clear_fault:
      if (state_ != State::fault) return reject_frame(f, Reject::wrong_state, now);
      // The input is read now, not at the last tick: a clear must never race a press.
      if (estop_holds_now(now) || !fault_cause_gone(now)) {
        return reject_frame(f, Reject::faulted, now);
      }
      fault_code_ = FaultCode::none;
      action_ = Action::none;
      cancel_motion();
      set_state(State::idle, now);
      return;
    case proto::ControlOp::enter_calibration:  // only at rest (idle, or a fault whose park has ended)
      if (state_ != State::idle && !(state_ == State::fault && !any_pulsing())) {
        return reject_frame(f, Reject::wrong_state, now);
      }
      set_calibrating(true, now);
      return;
    case proto::ControlOp::leave_calibration:
      set_calibrating(false, now);
      return;
    default: return reject_frame(f, Reject::out_of_range, now);
  }
}

// The mode's change is an event (arg 1 entered, 0 left; value the calibrations committed since
// start-up) and a status frame (flag bit 6), sent even when the mode was already so: the
// host's retry of a lost answer is answered.
void Core::set_calibrating(bool on, std::uint32_t now) {
  calibrating_ = on;
  send_event(EventCode::calibration, on ? 1 : 0, static_cast<std::uint16_t>(calibrations_), now);
  send_status();
}

void Core::on_run(const Frame& f, std::uint32_t now) {
  msg::run m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (state_ == State::fault) return reject_frame(f, Reject::faulted, now);
  if (state_ != State::armed) return reject_frame(f, Reject::wrong_state, now);
  if (!table_valid_) return reject_frame(f, Reject::no_table, now);
  cancel_motion();
  const std::uint32_t n = table_samples_;
  player_.starting = true;
  player_.phase = Phase::done;  // so that the first phase is announced
  player_.ramp_in_end = m.ramp_in_cycles * n;
  player_.ramp_out_begin = (std::uint32_t{m.ramp_in_cycles} + m.cycles) * n;
  player_.end = player_.ramp_out_begin + std::uint32_t{m.ramp_out_cycles} * n;
  player_.ramp_out_a0_q16 = 65536;
  for (int c = 0; c < kChannels; ++c) {
    player_.target_us[c] = active_.channel[c].rest_pulse_us;
  }
  set_state(State::running, now);
}

void Core::on_stop(const Frame& f, std::uint32_t now) {
  msg::stop m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (state_ == State::running) {
    player_.stop_pending = true;
    player_.stop_cycles = m.ramp_out_cycles;
  } else if (state_ == State::armed) {
    // Stop a jog where it is.
    for (int c = 0; c < kChannels; ++c) {
      if (jog_active_[c]) {
        jog_active_[c] = false;
        hold_ps_[c] = out_ps_[c];
      }
    }
  }
  // idle, fault: nothing moves; a stop is never refused.
}

void Core::on_tare(const Frame& f, std::uint32_t now) {
  msg::tare m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (state_ == State::running) return reject_frame(f, Reject::wrong_state, now);
  // The same tare again while it averages is the host's retry: carry on, do not restart.
  if (tare_target_ > 0 && tare_target_ == m.samples) return;
  tare_target_ = m.samples;
  tare_count_ = 0;
  for (std::int64_t& s : tare_sum_) s = 0;
}

void Core::on_jog(const Frame& f, std::uint32_t now) {
  msg::jog m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (state_ == State::fault) return reject_frame(f, Reject::faulted, now);
  if (state_ != State::armed) return reject_frame(f, Reject::wrong_state, now);
  if (m.channel >= kChannels) return reject_frame(f, Reject::bad_index, now);
  const ChannelLimits& l = active_.channel[m.channel];
  if (m.target_pulse_us < l.min_pulse_us || m.target_pulse_us > l.max_pulse_us) {
    return reject_frame(f, Reject::out_of_range, now);
  }
  const std::int32_t speed =
      m.speed_us_per_s < l.max_speed_us_per_s ? std::int32_t{m.speed_us_per_s} : l.max_speed_us_per_s;
  jog_active_[m.channel] = true;
  jog_target_ps_[m.channel] = std::int64_t{m.target_pulse_us} * kPsPerUs;
  jog_speed_us_per_s_[m.channel] = speed;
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

void Core::on_table_begin(const Frame& f, std::uint32_t now) {
  msg::table_begin m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  // A begin always opens an upload (aborting one in progress); a refused one only records
  // why, answered once by table_ack at table_end, and leaves the current table alone.
  upload_ = Upload{};
  upload_.active = true;
  upload_.table_id = m.table_id;
  upload_.channels = m.channels;
  upload_.samples = m.samples;
  upload_.tick_us = m.tick_us;
  if (state_ == State::fault) {
    upload_.error = Reject::faulted;
  } else if (state_ != State::idle && state_ != State::armed) {
    upload_.error = Reject::wrong_state;
  } else if (!limits_valid_) {
    upload_.error = Reject::no_limits;
  } else if (m.samples < 2 || m.samples > kMaxTableSamples || m.channels < 1 ||
             m.channels > kChannels) {
    upload_.error = Reject::out_of_range;
  } else if (m.tick_us % tick_us_ != 0) {
    upload_.error = Reject::inconsistent;
  } else {
    table_valid_ = false;  // the buffer is about to be overwritten
  }
}

void Core::on_table_data(const Frame& f, std::uint32_t now) {
  msg::table_data m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  if (!upload_.active) return reject_frame(f, Reject::wrong_state, now);
  if (upload_.error != Reject::ok) return;
  if (state_ != State::idle && state_ != State::armed) {
    upload_.error = state_ == State::fault ? Reject::faulted : Reject::wrong_state;
    return;
  }
  if (m.index != upload_.next || upload_.next >= upload_.samples) {
    upload_.error = Reject::incomplete_table;
    return;
  }
  table_[m.index][0] = m.pulse0_us;
  table_[m.index][1] = m.pulse1_us;
  table_[m.index][2] = m.pulse2_us;
  std::uint8_t bytes[2 * kChannels];
  for (std::uint8_t c = 0; c < upload_.channels; ++c) {
    bytes[2 * c] = static_cast<std::uint8_t>(table_[m.index][c]);
    bytes[2 * c + 1] = static_cast<std::uint8_t>(table_[m.index][c] >> 8);
  }
  upload_.crc = proto::crc32(bytes, static_cast<std::size_t>(2 * upload_.channels), upload_.crc);
  check_upload_sample(m.index);
  ++upload_.next;
}

// check_table's checks that sample k of the upload can answer on arrival: inside the limits,
// and (k > 0) the step from sample k - 1 within the slew limit; the first failure of each kind
// is kept. Channel order within a sample and sample order across them are check_table's, so
// the first one kept is the one it would report.
void Core::check_upload_sample(std::uint16_t k) {
  Upload& u = upload_;
  for (std::uint8_t c = 0; c < u.channels; ++c) {
    const ChannelLimits& l = active_.channel[c];
    if (u.outside.result == Reject::ok && !inside_limits(table_[k][c], l)) {
      u.outside.result = Reject::outside_limits;
      u.outside.channel = c;
      u.outside.index = k;
    }
    if (k > 0 && u.slew.result == Reject::ok &&
        !step_within_slew(table_[k - 1][c], table_[k][c], l, u.tick_us)) {
      u.slew.result = Reject::slew_exceeded;
      u.slew.channel = c;
      u.slew.index = k;
    }
  }
}

void Core::on_table_end(const Frame& f, std::uint32_t now) {
  msg::table_end m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  msg::table_ack ack{};
  ack.channel = kNone;
  if (!upload_.active) {
    ack.result = static_cast<std::uint8_t>(Reject::incomplete_table);
    send(proto::encode(ack));
    return;
  }
  const Upload u = upload_;
  upload_ = Upload{};
  ack.table_id = u.table_id;
  TableVerdict v;
  v.result = u.error;
  if (v.result == Reject::ok && state_ != State::idle && state_ != State::armed) {
    v.result = state_ == State::fault ? Reject::faulted : Reject::wrong_state;
  }
  if (v.result == Reject::incomplete_table ||
      (v.result == Reject::ok && (m.samples != u.samples || u.next != u.samples))) {
    v.result = Reject::incomplete_table;
    v.index = u.next;
  }
  // The samples were checked as they came (on_table_data); what is left is the decision, in
  // check_table's order after the CRC, and the one step no sample could check: the wrap.
  if (v.result == Reject::ok && u.crc != m.crc32) v.result = Reject::crc_mismatch;
  if (v.result == Reject::ok) v = u.outside;
  if (v.result == Reject::ok) v = u.slew;
  if (v.result == Reject::ok) {
    const std::uint16_t last = static_cast<std::uint16_t>(u.samples - 1);
    for (std::uint8_t c = 0; c < u.channels; ++c) {
      if (!step_within_slew(table_[last][c], table_[0][c], active_.channel[c], u.tick_us)) {
        v.result = Reject::slew_exceeded;
        v.channel = c;
        v.index = 0;
        v.detail = 1;
        break;
      }
    }
  }
  if (v.result == Reject::ok) {
    table_valid_ = true;
    table_samples_ = u.samples;
    table_channels_ = u.channels;
    table_tick_us_ = u.tick_us;
  }
  ack.result = static_cast<std::uint8_t>(v.result);
  ack.channel = v.channel;
  ack.index = v.index;
  ack.detail = v.detail;
  send(proto::encode(ack));
}

// The diagnostics: the board's figures (Hal::board_diagnostics; zeros, source unknown, without
// one) and the core's own, in three frames echoing the request's token. Read-only, any state.
void Core::on_diagnostics_get(const Frame& f, std::uint32_t now) {
  msg::diagnostics_get m{};
  if (const Reject r = proto::decode(f, m); r != Reject::ok) return reject_frame(f, r, now);
  BoardDiagnostics d;
  if (hal_.board_diagnostics != nullptr) hal_.board_diagnostics(hal_.ctx, &d);
  const auto sat = [](std::uint32_t v, std::uint32_t max) { return v < max ? v : max; };
  msg::diagnostics_timing t{};
  t.token = m.token;
  t.step_cycles_max = sat(d.step_cycles_max, 0xFFFFFFu);
  t.uptime_ms = clock_ms(now);
  send(proto::encode(t));
  msg::diagnostics_clock c{};
  c.token = m.token;
  const auto source = static_cast<std::uint8_t>(d.clock_source);
  c.clock_source = source <= static_cast<std::uint8_t>(ClockSource::hsi_pll) ? source : 0;
  c.clock_check = static_cast<std::uint8_t>(clock_verdict_);
  c.clock_hz = d.clock_hz;
  send(proto::encode(c));
  msg::diagnostics_links l{};
  l.token = m.token;
  l.rx_lost = sat(rx_lost(), 0xFFFFFFu);
  l.serial_overruns = static_cast<std::uint16_t>(sat(d.serial_overruns, 0xFFFFu));
  l.can_overruns = static_cast<std::uint16_t>(sat(d.can_overruns, 0xFFFFu));
  send(proto::encode(l));
}

// ---------------------------------------------------------------------------------------------
// step

void Core::step(std::uint32_t now) {
  const std::uint32_t elapsed = stepped_ ? since(now, last_step_us_) : 0u;
  stepped_ = true;
  last_step_us_ = now;
  uptime_us_ += elapsed;
  // A late tick never buys a bigger jump than one nominal tick's worth of slew.
  const std::uint32_t dt = elapsed < tick_us_ ? elapsed : tick_us_;

  // A fault latched at construction (the clock check) is announced at the first step.
  if (announce_fault_) {
    announce_fault_ = false;
    send_fault(fault_code_, State::idle, kNone, boot_fault_value_);
  }
  // 1. e-stop input, 2. load cell (over-force), 3. heartbeat and load-cell liveness.
  read_estop(dt);
  if (estop_demand_) latch_fault(FaultCode::estop_input, kNone, 1, now);
  sample_loadcell(now);
  supervise(now);
  // 4. motion: player or jogs, 5. the output safety layer, 6. streams and status.
  if (state_ == State::running) advance_player(elapsed, now);
  if (state_ == State::armed) advance_jogs(dt, now);
  drive_outputs(dt);
  // Persistence, before the streams: a committed configuration is stored only while nothing
  // is driven, since programming flash can stall the MCU (a sector erase for up to seconds).
  if (store_pending_ && (state_ == State::idle || state_ == State::fault) && !any_pulsing()) {
    store_config();
  }
  stream(elapsed);
}

// The e-stop input, fail-safe (an NC circuit: an open circuit reads as a demand, see hal.hpp).
// A demand counts at the read that sees it; a release only once the input has read "no stop" at
// every step for kEstopDebounceUs of step time, each step counting at most one tick (dt): a
// bouncing contact restarts the count at every bounce a read catches. The first "no stop" after
// a demand counts nothing (the contact opened at some time since the last read).
void Core::read_estop(std::uint32_t dt) {
  if (hal_.estop_input == nullptr) return;
  const bool was = estop_demand_;
  estop_demand_ = hal_.estop_input(hal_.ctx);
  if (estop_demand_ || was) {
    estop_quiet_us_ = 0;
  } else if (estop_quiet_us_ < kEstopDebounceUs) {
    estop_quiet_us_ += dt;
  }
}

bool Core::estop_held() const {
  return hal_.estop_input != nullptr && (estop_demand_ || estop_quiet_us_ < kEstopDebounceUs);
}

// Arm and clear read the input themselves (a press between ticks must not race them). A demand
// seen here latches estop_input at once; a "no stop" read here counts nothing towards the
// release (only steps do).
bool Core::estop_holds_now(std::uint32_t now) {
  if (hal_.estop_input != nullptr && hal_.estop_input(hal_.ctx)) {
    estop_demand_ = true;
    estop_quiet_us_ = 0;
    latch_fault(FaultCode::estop_input, kNone, 1, now);
  }
  return estop_held();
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

void Core::sample_loadcell(std::uint32_t now) {
  std::int32_t counts[kAxes] = {};
  if (hal_.read_loadcell == nullptr || !hal_.read_loadcell(hal_.ctx, counts)) return;
  lc_alive_ = true;
  last_sample_us_ = now;
  // The tare first: the sample that completes it is reported with the new zero, like every
  // sample after it (its stream frame goes out after the tared event).
  if (tare_target_ > 0) {
    for (int a = 0; a < kAxes; ++a) tare_sum_[a] += std::int64_t{counts[a]} - active_.offset_counts[a];
    if (++tare_count_ >= tare_target_) {
      for (int a = 0; a < kAxes; ++a) tare_counts_[a] = sat32(div_round(tare_sum_[a], tare_count_));
      tared_ = true;
      send_event(EventCode::tared, 0, tare_count_, now);
      tare_target_ = 0;
      tare_count_ = 0;
    }
  }
  std::int64_t mN[kAxes] = {};
  for (int a = 0; a < kAxes; ++a) {
    const std::int64_t net = clamp64(std::int64_t{counts[a]} - active_.offset_counts[a] -
                                         tare_counts_[a],
                                     -2147483647LL, 2147483647LL);
    mN[a] = net * active_.gain_uN_per_count[a] / 1000;
    force_mN_[a] = sat32(mN[a]);
  }
  if (state_ == State::armed || state_ == State::running) {
    for (int a = 0; a < kAxes; ++a) {
      if (abs64(mN[a]) > active_.force_limit_mN[a]) {
        latch_fault(FaultCode::over_force, static_cast<std::uint8_t>(a), sat32(mN[a]), now);
        break;
      }
    }
  }
}

void Core::supervise(std::uint32_t now) {
  const std::uint32_t hb_age = since(now, last_hb_us_);
  const std::uint32_t lc_age = since(now, last_sample_us_);
  // Liveness is kept as flags updated every tick, so that a silence longer than the clock's
  // wrap can never look fresh again.
  if (hb_alive_ && !heartbeat_alive(now)) hb_alive_ = false;
  // The host that calibrates is gone when its heartbeats stop for the watchdog timeout (before
  // the first commit, for kCalibrationHostTimeoutUs): nobody is calibrating then.
  if (calibrating_) {
    const std::uint64_t timeout_us = limits_valid_
                                         ? std::uint64_t(active_.watchdog_timeout_ms) * 1000u
                                         : std::uint64_t{kCalibrationHostTimeoutUs};
    if (hb_age > timeout_us) set_calibrating(false, now);
  }
  if (lc_alive_ && !loadcell_alive(now)) lc_alive_ = false;
  if (state_ != State::armed && state_ != State::running) return;
  if (!hb_alive_) {
    latch_fault(FaultCode::watchdog, kNone, sat32(hb_age / 1000u), now);
  } else if (!lc_alive_) {
    latch_fault(FaultCode::stale_loadcell, kNone, sat32(lc_age), now);
  }
}

void Core::advance_player(std::uint32_t elapsed, std::uint32_t now) {
  Player& p = player_;
  const std::uint32_t n = table_samples_;
  if (p.starting) {
    p.starting = false;
    p.k = 0;
    p.acc_us = 0;
  } else {
    p.acc_us += elapsed;
    const std::uint32_t adv = p.acc_us / table_tick_us_;
    p.acc_us %= table_tick_us_;
    p.k = adv >= p.end - p.k ? p.end : p.k + adv;
  }
  if (p.stop_pending && p.k < p.end) {
    // Ramp out from the amplitude playing now.
    std::int64_t a_q16 = 65536;
    if (p.k >= p.ramp_out_begin && p.k < p.end) {
      const std::int64_t m = p.end - p.ramp_out_begin;
      const std::int64_t j = p.k - p.ramp_out_begin;
      a_q16 = p.ramp_out_a0_q16 * (m - 1 - j) / m;
    } else if (p.k < p.ramp_in_end) {
      a_q16 = std::int64_t{p.k} * 65536 / p.ramp_in_end;
    }
    p.ramp_out_a0_q16 = a_q16;
    p.ramp_out_begin = p.k;
    p.end = p.k + std::uint32_t{p.stop_cycles} * n;
  }
  p.stop_pending = false;
  Phase ph = Phase::steady;
  if (p.k >= p.end) {
    ph = Phase::done;
  } else if (p.k >= p.ramp_out_begin) {
    ph = Phase::ramp_out;
  } else if (p.k < p.ramp_in_end) {
    ph = Phase::ramp_in;
  }
  if (ph != p.phase) {
    p.phase = ph;
    send_event(EventCode::phase, static_cast<std::uint8_t>(ph), 0, now);
  }
  if (ph == Phase::done) {
    cancel_motion();
    for (int c = 0; c < kChannels; ++c) hold_ps_[c] = rest_ps(active_.channel[c]);
    set_state(State::armed, now);
    return;
  }
  player_targets();
}

void Core::player_targets() {
  Player& p = player_;
  // Amplitude a = num / den around rest: pulse = rest + a * (sample - rest), truncated
  // toward rest.
  std::int64_t num = 1;
  std::int64_t den = 1;
  if (p.phase == Phase::ramp_out) {
    const std::int64_t m = p.end - p.ramp_out_begin;
    num = p.ramp_out_a0_q16 * (m - 1 - (p.k - p.ramp_out_begin));
    den = 65536 * m;
  } else if (p.phase == Phase::ramp_in) {
    num = p.k;
    den = p.ramp_in_end;
  }
  const std::uint32_t index = p.k % table_samples_;
  for (int c = 0; c < kChannels; ++c) {
    const std::int32_t rest = active_.channel[c].rest_pulse_us;
    const std::int32_t sample = c < table_channels_ ? std::int32_t{table_[index][c]} : rest;
    p.target_us[c] = rest + static_cast<std::int32_t>(std::int64_t{sample - rest} * num / den);
  }
}

void Core::advance_jogs(std::uint32_t dt, std::uint32_t now) {
  for (int c = 0; c < kChannels; ++c) {
    if (!jog_active_[c]) continue;
    const std::int64_t stride = jog_speed_us_per_s_[c] * dt;
    const std::int64_t delta = jog_target_ps_[c] - hold_ps_[c];
    if (abs64(delta) <= stride) {
      hold_ps_[c] = jog_target_ps_[c];
      jog_active_[c] = false;
      send_event(EventCode::jog_done, static_cast<std::uint8_t>(c), 0, now);
    } else {
      hold_ps_[c] += delta > 0 ? stride : -stride;
    }
  }
}

// The last word on every pulse: whatever asked for it, a driven channel stays inside
// [min, max] and moves at most max_speed * dt per tick.
void Core::drive_outputs(std::uint32_t dt) {
  for (int c = 0; c < kChannels; ++c) {
    const ChannelLimits& l = active_.channel[c];
    bool drive = limits_valid_;
    std::int64_t target = rest_ps(l);
    switch (state_) {
      case State::idle: drive = false; break;
      case State::armed: target = hold_ps_[c]; break;
      case State::running: target = std::int64_t{player_.target_us[c]} * kPsPerUs; break;
      case State::fault:
        // park: slew to rest, hold it for kParkHoldUs (the servo lags its pulse), then stop
        // pulsing; cut: no pulse at all.
        if (action_ == Action::cut || !pulsing_[c]) {
          drive = false;
        } else if (out_ps_[c] != rest_ps(l)) {
          park_held_us_[c] = 0;
        } else if (park_held_us_[c] >= kParkHoldUs) {
          drive = false;
        } else {
          park_held_us_[c] += dt;
        }
        break;
    }
    if (!drive) {
      pulsing_[c] = false;
      out_ps_[c] = 0;
    } else {
      const std::int64_t lo = std::int64_t{l.min_pulse_us} * kPsPerUs;
      const std::int64_t hi = std::int64_t{l.max_pulse_us} * kPsPerUs;
      target = clamp64(target, lo, hi);
      if (!pulsing_[c]) {
        // First pulse after silence: where the servo is, never a jump to rest. A limp servo
        // stays where it was, so that is its measured position where there is feedback, else
        // the last pulse it was driven to; only before its first pulse since start-up is its
        // position unknown, and then the first pulse is rest. From there it moves toward its
        // target at the slew limit like any other tick. (A commit never puts the limits past a
        // known position: see commit.)
        out_ps_[c] = clamp64(resume_ps(c, l), lo, hi);
        pulsing_[c] = true;
      } else {
        const std::int64_t budget = std::int64_t{l.max_speed_us_per_s} * dt;
        out_ps_[c] = clamp64(out_ps_[c] + clamp64(target - out_ps_[c], -budget, budget), lo, hi);
      }
    }
    if (drive) {
      known_ps_[c] = out_ps_[c];
      known_[c] = true;
    }
    out_us_[c] = drive ? ps_to_us(out_ps_[c]) : kNoPulse;
    if (hal_.set_pulse_us != nullptr) hal_.set_pulse_us(hal_.ctx, c, out_us_[c]);
  }
}

std::int64_t Core::resume_ps(int c, const ChannelLimits& l) const {
  std::uint16_t measured = 0;
  if (hal_.read_servo_us != nullptr && hal_.read_servo_us(hal_.ctx, c, &measured) && measured > 0) {
    return std::int64_t{measured} * kPsPerUs;
  }
  return known_[c] ? known_ps_[c] : rest_ps(l);
}

void Core::stream(std::uint32_t elapsed) {
  status_acc_us_ += elapsed;
  if (status_acc_us_ >= kStatusPeriodUs) {
    status_acc_us_ = status_acc_us_ - kStatusPeriodUs >= kStatusPeriodUs
                         ? 0
                         : status_acc_us_ - kStatusPeriodUs;
    send_status();
  }
  if (!limits_valid_ || sample_period_us_ == 0) return;
  stream_acc_us_ += elapsed;
  if (stream_acc_us_ < sample_period_us_) return;
  // Missed periods are dropped, not sent in a burst.
  stream_acc_us_ = (stream_acc_us_ - sample_period_us_) % sample_period_us_;
  msg::loadcell lc{};
  lc.seq = seq_;
  lc.force_x_mN = sat16(force_mN_[0]);
  lc.force_y_mN = sat16(force_mN_[1]);
  lc.force_z_mN = sat16(force_mN_[2]);
  send(proto::encode(lc));
  msg::servo sv{};
  sv.seq = seq_;
  sv.pulse0_us = out_us_[0];
  sv.pulse1_us = out_us_[1];
  sv.pulse2_us = out_us_[2];
  send(proto::encode(sv));
  if (hal_.read_servo_us != nullptr && seq_ % 10 == 5) {
    // Feedback at a tenth of the sample rate, interleaved with loadcell_time: enough to watch a
    // jog (calibration moves at tens of us per ms), and it keeps the bus load of the stream low.
    msg::servo_measured sm{};
    sm.seq = seq_;
    std::uint16_t p[kChannels] = {};
    for (int ch = 0; ch < kChannels; ++ch) {
      if (!hal_.read_servo_us(hal_.ctx, ch, &p[ch])) p[ch] = 0;
    }
    sm.pulse0_us = p[0];
    sm.pulse1_us = p[1];
    sm.pulse2_us = p[2];
    send(proto::encode(sm));
  }
  if (seq_ % 10 == 0) {
    msg::loadcell_time lt{};
    lt.seq = seq_;
    lt.t_us = last_sample_us_;
    send(proto::encode(lt));
  }
  ++seq_;
}

}  // namespace orni::fw
