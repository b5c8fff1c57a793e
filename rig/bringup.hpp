// A guided first power-up of a rig (`orni rig bringup`): each step shown to the operator,
// confirmed, checked against what the rig reports, and recorded, so a bring-up stopped at any
// step resumes there. The steps guided so far: the rig's identity, the board's clock check, and
// the e-stop (press, release, and an open circuit where the loop has a test connector). The
// later steps of a first power-up (load cell, servo calibration, a first play) are named at the
// end with the commands that do them (`orni calibrate servos`, `orni calibrate loadcell`).
//
// Time: every wait goes through the session's clock (Session::idle), so a test drives the
// simulated rig in lockstep with scripted operator answers.
#pragma once

#include <chrono>
#include <string>
#include <vector>

#include "rig/session.hpp"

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
};

// The steps, in order.
inline constexpr const char* kBringupSteps[] = {"identity", "clock", "estop"};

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
