#include "rig/rig_commands.hpp"

#include <chrono>
#include <cmath>
#include <numbers>

#include "rig/rig_status.hpp"

namespace orni::rig {

using proto::FaultCode;
using proto::State;

std::string_view clear_condition(FaultCode f) {
  switch (f) {
    case FaultCode::none: return "nothing latched";
    case FaultCode::estop_message: return "clears at once (the e-stop message is gone once received)";
    case FaultCode::estop_input:
      return "clears once the e-stop input has read released at every step for 20 ms";
    case FaultCode::watchdog: return "clears once heartbeats arrive within the watchdog timeout";
    case FaultCode::over_force:
      return "clears once the latest sample is within the force limit on every axis and the load "
             "cell is alive";
    case FaultCode::stale_loadcell: return "clears once the load cell samples again";
    case FaultCode::protocol_version:
      return "clears once heartbeats of protocol version 1 arrive within the watchdog timeout";
    case FaultCode::internal:
      return "never clears: the firmware was built or started with an identity it cannot run "
             "(power-cycle after fixing the build)";
    case FaultCode::clock_mismatch:
      return "never clears: the board's core clock differs from its definition, so every pulse "
             "width would be wrong (fit the right crystal or flash the right board's image)";
  }
  return "unknown fault";
}

bool fault_ever_clears(FaultCode f) {
  return f != FaultCode::internal && f != FaultCode::clock_mismatch;
}

CommandOutcome clear_fault(Session& s) {
  const RigStatus before = s.status();
  const std::string rig = "rig " + std::to_string(s.rig_id());
  // The rig's own status says there is nothing latched (the firmware would answer a clear
  // with wrong_state, which the session's wait for idle does not wait for).
  if (before.state != State::fault) {
    return {true, rig + ": no fault to clear (the rig is " + to_string(before.state) + ")"};
  }
  try {
    s.clear_fault();
  } catch (const SessionError& e) {
    if (!e.reject) throw;
    const RigStatus now = s.status();
    if (*e.reject == proto::Reject::wrong_state) {
      return {true, rig + ": no fault to clear (the rig is " + to_string(now.state) + ")"};
    }
    std::string line = rig + ": the rig refused to clear its " + to_string(now.fault) +
                       " fault (" + proto::to_string(*e.reject) + "): it " +
                       std::string(clear_condition(now.fault));
    if (now.fault == FaultCode::estop_input) line += "; the e-stop is " + estop_text(now.flags);
    return {false, line};
  }
  return {true, rig + ": cleared the " + to_string(before.fault) + " fault; the rig is idle"};
}

CommandOutcome tare(Session& s, std::uint16_t samples) {
  const std::string rig = "rig " + std::to_string(s.rig_id());
  try {
    s.tare(samples);
  } catch (const SessionError& e) {
    if (!e.reject) throw;
    return {false, rig + ": tare refused: " + e.what()};
  }
  return {true, rig + ": tared over " + std::to_string(samples) + " samples at rest"};
}

CommandOutcome estop(Session& s, std::uint8_t reason) {
  const std::string rig = "rig " + std::to_string(s.rig_id());
  for (int attempt = 0; attempt < 5; ++attempt) {
    s.estop(reason);
    if (s.wait_state(State::fault, std::chrono::milliseconds(200))) {
      const RigStatus st = s.status();
      return {true, rig + ": e-stop: the servos are cut, fault " + to_string(st.fault) +
                        " latched (orni rig clear-fault lifts it)"};
    }
  }
  return {false, rig + ": e-stop sent 5 times, but the rig never reported a fault"};
}

void prepare_trials(Session& s, const Limits& l, const std::string& path, const proto::Config& base) {
  if (s.status().state == State::fault) s.clear_fault();
  if (s.status().state != State::idle) s.disarm();
  s.configure(l.apply_to(base));
  const auto crc = static_cast<std::uint32_t>(s.get(proto::ConfigKey::limits_crc32).value);
  if (crc != l.crc32()) {
    throw LimitsNotEnforced("the rig's limits CRC does not match " + path +
                            " after upload: refusing to run");
  }
  s.tare(200);
}

TableBuild rest_sine_table(const Limits& l, double fraction, double period_s) {
  TableBuild b;
  const double ticks = period_s * 1e6 / l.tick_us;
  const auto every = static_cast<std::uint32_t>(std::ceil(ticks / proto::kMaxTableSamples));
  const auto n = static_cast<std::size_t>(std::lround(ticks / every));
  b.sample_tick_us = static_cast<std::uint16_t>(every * l.tick_us);
  b.period_s = b.pattern_period_s = static_cast<double>(n) * b.sample_tick_us * 1e-6;
  std::array<double, 3> amp{};
  for (std::size_t c = 0; c < 3; ++c) {
    const proto::ChannelLimits& ch = l.channel[c].limits;
    amp[c] = fraction * std::min(ch.max_pulse_us - ch.rest_pulse_us, ch.rest_pulse_us - ch.min_pulse_us);
  }
  for (std::size_t k = 0; k < n; ++k) {
    const double ph = std::sin(2 * std::numbers::pi * static_cast<double>(k) / static_cast<double>(n));
    std::array<std::uint16_t, 3> row{};
    for (std::size_t c = 0; c < 3; ++c) {
      row[c] = static_cast<std::uint16_t>(std::lround(l.channel[c].limits.rest_pulse_us + amp[c] * ph));
    }
    b.table.push_back(row);
  }
  std::array<proto::ChannelLimits, 3> lim{};
  for (std::size_t c = 0; c < 3; ++c) lim[c] = l.channel[c].limits;
  if (n < 2) {
    b.refused = true;
    b.reason = "a period of " + std::to_string(period_s) + " s is shorter than two ticks";
  } else if (std::string why = check_table_against(b.table, lim, b.sample_tick_us); !why.empty()) {
    b.refused = true;
    b.reason = why;
  }
  if (b.refused) b.table.clear();
  return b;
}

TrialResult play_table(Session& s, const Limits& l, const std::string& path, const TableBuild& t,
                       const TrialSpec& spec, const proto::Config& base) {
  prepare_trials(s, l, path, base);
  std::array<proto::ChannelLimits, 3> lim{};
  for (std::size_t c = 0; c < 3; ++c) lim[c] = l.channel[c].limits;
  return run_trial(s, t, spec, static_cast<std::uint32_t>(base.sample_rate_hz), lim);
}

}  // namespace orni::rig
