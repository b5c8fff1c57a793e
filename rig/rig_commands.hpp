// `orni rig clear-fault`, `orni rig tare` and `orni rig estop` against a connected rig: what each
// asks of the firmware and what it answered, as one line (tested in lockstep, without a
// process; apps/ only prints it). The firmware decides every one of them: the host only asks
// and explains the answer.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "rig/session.hpp"

namespace orni::rig {

// When the firmware lets a host clear a latched fault (fw::Core's fault_cause_gone, the table
// "Faults and the outputs" of docs/firmware.md), in words; for internal and clock_mismatch
// "never".
std::string_view clear_condition(proto::FaultCode f);
// False for the faults no clear ever lifts (internal, clock_mismatch).
bool fault_ever_clears(proto::FaultCode f);

struct CommandOutcome {
  bool ok = false;   // the rig did what was asked (or there was nothing to do)
  std::string line;  // what happened, one line
};

// Asks the rig to clear its latched fault (control op 3). ok: cleared, or no fault to clear.
// Refused (the firmware's `faulted`): the line names the fault and what it waits for, or that
// it never clears. Throws SessionError when the rig does not answer.
CommandOutcome clear_fault(Session& s);
// Tares the load cell over `samples` samples at rest (refused while running).
CommandOutcome tare(Session& s, std::uint16_t samples);
// Sends the e-stop message (retried until the rig reports the fault) with host reason
// `reason`: every servo cut, estop_message latched. ok once the rig reports it.
CommandOutcome estop(Session& s, std::uint8_t reason);

}  // namespace orni::rig
