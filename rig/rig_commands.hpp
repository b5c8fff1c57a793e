// `orni rig clear-fault`, `orni rig tare` and `orni rig estop` against a connected rig: what each
// asks of the firmware and what it answered, as one line (tested in lockstep, without a
// process; apps/ only prints it). The firmware decides every one of them: the host only asks
// and explains the answer.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "rig/limits.hpp"
#include "rig/session.hpp"
#include "rig/trial.hpp"
#include "rig/trial_table.hpp"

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

// Puts a limits file's limits on a rig for trials, as `orni rig play` and `orni evolve --backend
// rig` do before their first trial: a latched fault cleared, the rig idle, the limits committed
// over `base` (force limits, watchdog, sample rate; the file's load-cell calibration when it
// has one), the rig's limits_crc32 checked against the file's, the load cell tared at rest.
// Throws LimitsNotEnforced when the rig reports another CRC, SessionError when it refuses or
// does not answer.
struct LimitsNotEnforced : std::runtime_error {
  using std::runtime_error::runtime_error;
};
void prepare_trials(Session& s, const Limits& l, const std::string& path, const proto::Config& base);

// The first play of a bring-up: one period of a sine centred on each channel's rest, of
// `fraction` of its smaller half-travel (rest to the nearer limit), `period_s` long, as a table
// that `orni rig play TABLE.csv` plays (a sample every whole number of ticks, at most
// proto::kMaxTableSamples). refused, with the firmware's reason, when it breaks the limits (a slew
// limit too low for it).
TableBuild rest_sine_table(const Limits& l, double fraction, double period_s);

// One trial of a table under a limits file on a connected rig: prepare_trials, then run_trial,
// as `orni rig play TABLE.csv` plays one (its cool-down slept on the session's clock).
TrialResult play_table(Session& s, const Limits& l, const std::string& path, const TableBuild& t,
                       const TrialSpec& spec, const proto::Config& base);

}  // namespace orni::rig
