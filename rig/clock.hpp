// Host time for the rig code (the session, a trial, a calibration, the evaluator's back-off):
// what time it is, and how to let time pass. `orni` uses the wall clock; a test passes a stepped
// clock whose sleeps tick a simulated rig, so host and rig move in lockstep and no wall-clock
// thread or sleep decides an outcome (tests/rig/lockstep_rig.hpp).
#pragma once

#include <chrono>

namespace orni::rig {

class Clock {
 public:
  using duration = std::chrono::steady_clock::duration;
  using time_point = std::chrono::steady_clock::time_point;

  virtual ~Clock() = default;
  virtual time_point now() const = 0;
  // Returns once now() >= t.
  virtual void sleep_until(time_point t) = 0;
  void sleep_for(duration d) { sleep_until(now() + d); }
  // false: time passes on its own (the wall clock); a Session then runs a receiver and a
  // heartbeat thread. true: time passes only inside sleep_until, which moves the world (ticks
  // the simulated rig); a Session then has no threads and does its receiving and heartbeats
  // inside its own waits.
  virtual bool stepped() const = 0;
};

// std::chrono::steady_clock and std::this_thread::sleep_until.
Clock& wall_clock();

}  // namespace orni::rig
