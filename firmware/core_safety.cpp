// The firmware core's safety supervisor: latching faults by the fault table (faults.hpp:
// action and clear condition per code), the watchdog and liveness checks, the e-stop input and
// its debounce.
#include "firmware/core.hpp"

#include "firmware/core_internal.hpp"

namespace orni::fw {

using namespace detail;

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

void Core::latch_fault(FaultCode code, std::uint8_t channel, std::int32_t value,
                       std::uint32_t now) {
  const Action action = fault_rule(code).action;
  const bool cut = action == Action::cut;
  // A latched fault only ever escalates (park -> cut); the first cause is kept otherwise.
  if (state_ == State::fault && (!cut || action_ == Action::cut)) return;
  const State before = state_;
  fault_code_ = code;
  action_ = action;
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
  switch (fault_rule(fault_code_).clear) {
    case FaultClear::always: return true;
    case FaultClear::estop_released: return !estop_held();
    case FaultClear::heartbeat_alive: return heartbeat_alive(now);
    case FaultClear::force_within_limits:
      for (int a = 0; a < kAxes; ++a) {
        if (abs64(force_mN_[a]) > active_.force_limit_mN[a]) return false;
      }
      return loadcell_alive(now);
    case FaultClear::loadcell_alive: return loadcell_alive(now);
    case FaultClear::version_ok: return hb_version_ok_ && heartbeat_alive(now);
    case FaultClear::never: return false;
  }
  return false;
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

std::uint32_t Core::rx_lost() const {
  return hal_.rx_lost != nullptr ? hal_.rx_lost(hal_.ctx) : 0u;
}

}  // namespace orni::fw
