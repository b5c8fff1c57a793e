// What a live view sees of the rig, defined here so that the rig code can publish it without
// knowing who listens (console/ serves it in a browser; nothing in rig/ knows about HTTP).
//
// Threading: the session calls sample/status/fault/event from whichever thread handles its
// frames (its receiver thread, or the control thread with a stepped clock), the trial calls
// trial_* and stop_requested from the control thread. An implementation must never block nor
// take long: a bounded queue, dropped and counted when full, is the intended shape. A sink that
// does nothing is always correct: the rig's behaviour never depends on one being there, except
// that stop_requested() may end a trial early (an operator's Stop).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rig/session.hpp"
#include "rig/trial_record.hpp"

namespace orni::rig {

// Where a trial is, as the host runs it (run_trial's steps, with the firmware's phase events
// inside `running`).
enum class TrialPhase : std::uint8_t {
  idle,       // no trial
  baseline,   // the load cell read at rest
  upload,     // the table uploaded, the rig armed
  ramp_in,    // the firmware's phases, from its events
  steady,
  ramp_out,
  stopping,   // an operator stop: ramping out, disarming
  scoring,
  cooldown,
};
const char* to_string(TrialPhase p);

// One trial's end as the live view shows it.
struct TrialReport {
  std::int64_t individual = -1;
  TrialOutcome outcome = TrialOutcome::aborted;
  std::string reason;
  double fitness_N = 0;  // scored: the measured fitness
  double spread_N = 0;
  std::vector<double> genes;  // the genome tried (the reality gap's prediction needs it)
  double table_scale = 1;     // the limits policy's scale of its table (1: as evolved)
};

class LiveSink {
 public:
  virtual ~LiveSink() = default;
  // The session: a load-cell sample with the commanded pulses of its tick and the latest
  // measured positions (0: none yet); every status frame; every fault; every event.
  virtual void sample(const RigSample& s) = 0;
  virtual void status(const RigStatus& s) = 0;
  virtual void fault(const RigFault& f) = 0;
  virtual void event(const RigEvent& e) = 0;
  // The trial (and the evaluator, which knows the individual).
  virtual void trial_started(std::int64_t individual) = 0;
  virtual void trial_phase(TrialPhase p) = 0;
  virtual void trial_ended(const TrialReport& r) = 0;
  // An operator asked to stop the trial: true once per request (the request is used up).
  virtual bool take_stop_request() = 0;
};

// The reasons a trial stopped from the console carries (journal and log): mid-trial, and a
// stop that came between trials (it then ends the next one before anything moves).
inline constexpr const char* kOperatorStopReason =
    "stopped by the operator (console Stop): ramped out and disarmed, not scored";
inline constexpr const char* kOperatorStopBeforeReason =
    "stopped by the operator (console Stop) before the trial began: nothing moved, not scored";

}  // namespace orni::rig
