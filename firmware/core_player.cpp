// The firmware core's motion: run / stop / jog, the waveform player with its ramps, and the
// output layer that keeps every pulse inside its limits and slew.
#include "firmware/core.hpp"

#include "firmware/core_internal.hpp"

namespace orni::fw {

using namespace detail;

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

bool Core::any_pulsing() const {
  for (bool p : pulsing_) {
    if (p) return true;
  }
  return false;
}

}  // namespace orni::fw
