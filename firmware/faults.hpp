// The safety supervisor's one table: for every fault code, what it does to the outputs and
// what must hold before a `control` clear_fault may clear it (docs/firmware.md, "Faults").
// The core's latching (the action) and its answer to a clear (the condition) both read it.
// Freestanding: constexpr data only.
#pragma once

#include <cstddef>
#include <cstdint>

#include "protocols/rig.hpp"

namespace orni::fw {

// What a latched fault does to the servo outputs, in escalating order: park ramps every
// channel to rest within its slew limit and holds it there kParkHoldUs before the pulses stop;
// cut stops the pulses at once. A latched fault only ever escalates (park -> cut).
enum class FaultAction : std::uint8_t { none, park, cut };

// What must hold, at the clear, for a fault to clear (besides no e-stop held).
enum class FaultClear : std::uint8_t {
  always,               // nothing: the cause was one message
  estop_released,       // the e-stop input released and debounced
  heartbeat_alive,      // heartbeats within the watchdog timeout again
  force_within_limits,  // every axis within its force limit, and the load cell streaming
  loadcell_alive,       // a load-cell sample within two sample periods
  version_ok,           // the host's heartbeats carry our protocol version, and are alive
  never,                // a broken build or board: only a reset (and a fix) clears it
};

struct FaultRule {
  proto::FaultCode code;
  FaultAction action;
  FaultClear clear;
};

inline constexpr FaultRule kFaultRules[] = {
    {proto::FaultCode::none, FaultAction::none, FaultClear::always},
    {proto::FaultCode::estop_message, FaultAction::cut, FaultClear::always},
    {proto::FaultCode::estop_input, FaultAction::cut, FaultClear::estop_released},
    {proto::FaultCode::watchdog, FaultAction::park, FaultClear::heartbeat_alive},
    {proto::FaultCode::over_force, FaultAction::park, FaultClear::force_within_limits},
    {proto::FaultCode::stale_loadcell, FaultAction::park, FaultClear::loadcell_alive},
    {proto::FaultCode::protocol_version, FaultAction::park, FaultClear::version_ok},
    {proto::FaultCode::internal, FaultAction::cut, FaultClear::never},
    {proto::FaultCode::clock_mismatch, FaultAction::cut, FaultClear::never},
};
inline constexpr std::size_t kFaultRuleCount = sizeof kFaultRules / sizeof kFaultRules[0];

// The rule of a fault code; a value past the table (never latched) gets the strictest: cut,
// never cleared.
constexpr FaultRule fault_rule(proto::FaultCode code) {
  const auto i = static_cast<std::size_t>(code);
  if (i < kFaultRuleCount) return kFaultRules[i];
  return {code, FaultAction::cut, FaultClear::never};
}

// One rule per code, in code order, so that fault_rule can index the table.
constexpr bool rules_in_code_order() {
  for (std::size_t i = 0; i < kFaultRuleCount; ++i)
    if (static_cast<std::size_t>(kFaultRules[i].code) != i) return false;
  return true;
}
static_assert(rules_in_code_order(), "kFaultRules: one rule per FaultCode, in code order");
static_assert(kFaultRuleCount == static_cast<std::size_t>(proto::FaultCode::clock_mismatch) + 1,
              "kFaultRules: a rule for every FaultCode");

}  // namespace orni::fw
