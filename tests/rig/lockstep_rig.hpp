// Test helper: a simulated rig and a host session in lockstep over the in-process loopback.
//
// The session's clock is stepped (RigClock): host time is the rig's divided by `speed`, and
// every sleep the host takes (a session wait, a trial's cool-down, the evaluator's back-off)
// ticks the rig up to the wake-up time, each tick after the rig has taken what the host sent.
// One thread, no wall clock: a test runs tick for tick the same on any machine under any load.
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>

#include "drivers/link.hpp"
#include "rig/clock.hpp"
#include "rig/fast_stand.hpp"
#include "rig/session.hpp"
#include "rig/sim_rig.hpp"

namespace orni::rig::test {

// The product's stepped clock (rig/fast_stand.hpp), under the name the tests know it by.
using RigClock = SimRigClock;

class LockstepRig {
 public:
  explicit LockstepRig(SimRigConfig cfg, double speed = 1.0, SessionOptions opt = {})
      : clock_(speed) {
    auto [h, r] = drivers::make_loopback_pair();
    rig_end_ = std::move(r);
    host_end_ = h.get();
    sim_ = std::make_unique<SimRig>(std::move(cfg), *rig_end_);
    sim_->set_link_cutter([this] { rig_end_->cut(); });
    clock_.attach(sim_.get());
    opt.time_scale = speed;
    opt.clock = &clock_;
    session_ = std::make_unique<Session>(std::move(h), opt);
  }
  ~LockstepRig() {
    session_.reset();
    clock_.attach(nullptr);
  }
  LockstepRig(const LockstepRig&) = delete;
  LockstepRig& operator=(const LockstepRig&) = delete;

  Session& session() { return *session_; }
  SimRig& sim() { return *sim_; }
  RigClock& clock() { return clock_; }
  // The host goes away: its end of the link closes (the rig sees it down).
  void end_session() { session_.reset(); }
  drivers::LoopbackLink& host_end() { return *host_end_; }
  // Host time passing outside any session call: the rig ticks; the host sends nothing and
  // reads nothing meanwhile.
  void advance(std::chrono::microseconds host) { clock_.sleep_for(host); }
  // Rig time passing the same way.
  void advance_rig_s(double rig_s) {
    const std::uint64_t until = sim_->time_us() + static_cast<std::uint64_t>(std::llround(rig_s * 1e6));
    while (sim_->time_us() < until) clock_.sleep_for(std::chrono::microseconds(100));
  }

 private:
  RigClock clock_;
  std::unique_ptr<drivers::LoopbackLink> rig_end_;
  drivers::LoopbackLink* host_end_ = nullptr;
  std::unique_ptr<SimRig> sim_;
  std::unique_ptr<Session> session_;
};

// For an evaluator that opens its own link (RigEvaluatorConfig::open_link): each open() starts
// the rig afresh (a rig restarted, its link new) on one stepped clock, which the evaluator's
// session is given (clock()), so host and rig stay in lockstep across reconnects.
class ReopeningRig {
 public:
  explicit ReopeningRig(double speed) : clock_(speed) {}
  ~ReopeningRig() { clock_.attach(nullptr); }
  ReopeningRig(const ReopeningRig&) = delete;
  ReopeningRig& operator=(const ReopeningRig&) = delete;

  std::unique_ptr<drivers::Link> open(const SimRigConfig& cfg) {
    auto [h, r] = drivers::make_loopback_pair();
    clock_.attach(nullptr);
    sim_.reset();
    rig_end_ = std::move(r);
    sim_ = std::make_unique<SimRig>(cfg, *rig_end_);
    clock_.attach(sim_.get());
    ++opened_;
    return std::move(h);
  }
  RigClock& clock() { return clock_; }
  SimRig& sim() { return *sim_; }  // the rig of the last open()
  int opened() const { return opened_; }

 private:
  RigClock clock_;
  std::unique_ptr<drivers::LoopbackLink> rig_end_;
  std::unique_ptr<SimRig> sim_;
  int opened_ = 0;
};

}  // namespace orni::rig::test
