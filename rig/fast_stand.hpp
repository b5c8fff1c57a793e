// Fast mode: the simulated stand in-process, on a stepped clock, instead of `orni rig-sim`
// behind a pty. The host's side is unchanged: the same Session (over the in-process loopback
// instead of COBS on a pty), the same trials, the same rig evaluator and journal. The host's
// clock is stepped: every wait of the host ticks the simulated rig up to its wake-up time, so a
// run goes as fast as the plant can be computed, and tick for tick the same on any machine.
//
// A fast stand is named by a link spec, `sim:KEY=VALUE,...` (orni evolve --backend rig --link,
// orni calibrate ... --link):
//   preset=NAME   the ornithopter on the stand (default direct-sine)
//   gap=LEVEL     none | mild | severe (apply_gap; default none)
//   seed=N        the plant's noise and drift (default 1)
//   any `orni rig-sim --rig` setting (servo0.tau_s=0.01, loadcell.noise_counts=0, ...)
// What differs from `orni rig-sim` over a pty (docs/rig.md, "Fast mode"):
//   - every evaluator trial attempt runs on a rig started afresh (open(key)): firmware booted,
//     plant at rest, noise and drift seeded from (seed, individual, attempt), so a trial's
//     measurement depends on nothing before it and a run killed anywhere resumes to the same
//     journal; a pty rig lives for the whole run, one noise stream;
//   - the evaluator does not sleep the cool-downs (a discarded rig would be ticked through
//     them); each trial's cool-down is in its journal summary, and stand time counts it;
//   - the host's session has no receiver or heartbeat thread: it receives and sends its
//     heartbeats inside its own waits (Clock::stepped).
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "drivers/link.hpp"
#include "rig/clock.hpp"
#include "rig/sim_rig.hpp"

namespace orni::rig {

// A stepped host clock whose sleeps tick a simulated rig: host time is the rig's divided by
// `speed`; each sleep ticks the rig (after it takes what the host sent) up to the wake-up time.
class SimRigClock final : public Clock {
 public:
  explicit SimRigClock(double speed = 1.0) : speed_(speed) {}
  // The rig a sleep ticks (null: none, time just passes). A rig attached later (restarted)
  // starts at the host's present.
  void attach(SimRig* rig) {
    rig_ = rig;
    if (rig_ != nullptr) offset_ns_ = t_ns_ - rig_ns();
  }
  // Runs after every tick (a load put on the stand at a given rig time, say).
  void on_tick(std::function<void(SimRig&)> f) { on_tick_ = std::move(f); }

  time_point now() const override { return time_point(std::chrono::nanoseconds(t_ns_)); }
  void sleep_until(time_point t) override;
  bool stepped() const override { return true; }

 private:
  std::int64_t rig_ns() const {
    return std::llround(static_cast<double>(rig_->time_us()) * 1000.0 / speed_);
  }
  double speed_;
  SimRig* rig_ = nullptr;
  std::int64_t t_ns_ = 0;
  std::int64_t offset_ns_ = 0;
  std::function<void(SimRig&)> on_tick_;
};

// True for a `sim:` spec.
bool is_fast_stand_spec(const std::string& spec);
// The rig a `sim:` spec names; std::invalid_argument with one line for a bad one.
SimRigConfig parse_fast_stand_spec(const std::string& spec);

class FastStand {
 public:
  // Throws std::invalid_argument for a bad spec or rig configuration.
  explicit FastStand(const std::string& spec);
  ~FastStand();
  FastStand(const FastStand&) = delete;
  FastStand& operator=(const FastStand&) = delete;

  // The host's end of a link to a rig started afresh, its noise and drift seeded from the
  // spec's seed and `key` (key 0: the spec's seed itself). The rig opened before is gone: its
  // host end sees the link down. The host's clock keeps running across rigs.
  std::unique_ptr<drivers::Link> open(std::uint64_t key = 0);
  Clock& clock() { return clock_; }
  const SimRigConfig& config() const { return config_; }
  // Rig time of every rig opened so far, s.
  double stand_time_s() const;
  SimRig* rig() { return sim_.get(); }

 private:
  SimRigConfig config_;
  SimRigClock clock_;
  std::unique_ptr<drivers::LoopbackLink> rig_end_;
  std::unique_ptr<SimRig> sim_;
  double closed_rigs_s_ = 0;
};

}  // namespace orni::rig
