// A guided first power-up of a rig (`orni rig bringup`): each step shown to the operator,
// confirmed, checked against what the rig reports, and recorded, so a bring-up stopped at any
// step resumes there. The steps, in order (docs/hardware.md, "Bring-up"): the rig's identity,
// the board's clock check, the e-stop (press, release, and an open circuit where the loop has a
// test connector), the load cell's liveness and noise per axis (unloaded), its calibration with
// a known mass (calibrate_loadcell), the servos' calibration (calibrate_servos), and a first
// low-amplitude play of a rest-centred sine under the limits just found (play_table).
//
// Files: the state (`F.bringup.json`: every passed step's findings and, for the load-cell
// steps, their figures), the report (`F.bringup.md`, made whole from the state after each
// step) and the limits file F, written once, at the servos step, with the load-cell
// calibration and noise of the steps before it, exactly as `orni calibrate servos --out F` and
// `orni calibrate loadcell --limits F` write them. Each is written atomically, the limits file
// before the state that records it, so a bring-up stopped anywhere leaves the two consistent: a
// resume repeats at most the step that was under way.
//
// Time: every wait goes through the session's clock (Session::idle), so a test drives the
// simulated rig in lockstep with scripted operator answers.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include "rig/calibrate.hpp"
#include "rig/session.hpp"
#include "rig/trial.hpp"

namespace orni::rig {

// The person at the bench: ask() shows a question and returns the answer line (empty for just
// Enter); say() shows a line. An operator who is gone (end of input) throws BringupStopped.
class BringupOperator {
 public:
  virtual ~BringupOperator() = default;
  virtual std::string ask(const std::string& question) = 0;
  virtual void say(const std::string& line) = 0;
};

struct BringupStopped : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct BringupOptions {
  std::string state_path;   // the steps passed so far (JSON), next to the limits file
  std::string report_path;  // the bring-up report (Markdown), appended step by step
  // How long the rig has to show what the operator just did (a status comes every 100 ms).
  std::chrono::milliseconds status_wait{2000};
  std::string limits_path;  // the limits file the servos step writes
  // loadcell: readings per axis at rest (at the rig's sample rate: 1000 is a second)
  std::size_t noise_samples = 1000;
  LoadcellPlan loadcell;    // loadcell-cal: the mass and the rest (orni calibrate loadcell)
  CalibrationPlan servos;   // servos: orni calibrate servos
  const std::atomic<bool>* interrupt = nullptr;  // Ctrl-C during the servo calibration
  // The limits file's calibrated_utc; empty: the servo calibration's own (the wall clock).
  std::function<std::string()> calibrated_utc;
  // first-play: a sine about rest of this fraction of each channel's smaller half-travel, this
  // period, played as a trial of these cycles over the base configuration.
  double play_fraction = 0.2;
  double play_period_s = 0.5;
  // Empty: every step. A step's name: the bring-up ends after it (a board that cannot honour
  // the later ones, the emulated one); complete is then false.
  std::string until;
  TrialSpec play = [] {
    TrialSpec t;
    t.measure_cycles = 3;
    return t;
  }();
};

// The steps, in order.
inline constexpr const char* kBringupSteps[] = {"identity", "clock",   "estop",     "loadcell",
                                                "loadcell-cal", "servos", "first-play"};

struct BringupOutcome {
  std::vector<std::string> passed;  // this run's, in order (resumed ones not repeated)
  std::vector<std::string> skipped; // passed in an earlier run (the state file)
  bool complete = false;            // every step has passed
};

// Runs the steps not yet passed. A step that fails throws BringupStopped with a one-line reason
// (what the rig reported and what to check); the steps before it stay recorded. The state file
// belongs to one rig: a file of another rig id is refused.
BringupOutcome run_bringup(Session& s, BringupOperator& op, const BringupOptions& o);

}  // namespace orni::rig
