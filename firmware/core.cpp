// The firmware core: construction, the frame dispatch, the state machine's control ops, and the
// step that runs every stage in order (docs/firmware.md). Each subject has its own file:
// core_config.cpp, core_upload.cpp, core_player.cpp, core_loadcell.cpp, core_safety.cpp.
#include "firmware/core.hpp"

#include "firmware/core_internal.hpp"

namespace orni::fw {

using namespace detail;

Core::Core(const Hal& hal, const Identity& identity, const Ceilings& ceilings)
    : hal_(hal), rig_id_(identity.rig_id), tick_us_(identity.tick_us), ceilings_(ceilings) {
  // A tick the tables cannot be timed against is a broken build: run safely on 1 ms and
  // latch a fault nobody can clear.
  if (tick_us_ == 0 || tick_us_ > 65535) {
    tick_us_ = 1000;
    state_ = State::fault;
    fault_code_ = FaultCode::internal;
    action_ = fault_rule(fault_code_).action;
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
  action_ = fault_rule(fault_code_).action;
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

}  // namespace orni::fw
