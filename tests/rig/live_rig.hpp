// Test helper: a simulated rig running in its own thread at `speed` times real time, and a host
// session to it over the in-process loopback with its timeouts scaled to match.
#pragma once

#include <memory>
#include <thread>

#include "drivers/link.hpp"
#include "rig/session.hpp"
#include "rig/sim_rig.hpp"

namespace orni::rig::test {

class LiveRig {
 public:
  explicit LiveRig(SimRigConfig cfg, double speed = 1.0, SessionOptions opt = {}) {
    auto [h, r] = drivers::make_loopback_pair();
    rig_end_ = std::move(r);
    host_end_ = h.get();
    sim_ = std::make_unique<SimRig>(std::move(cfg), *rig_end_);
    sim_->set_link_cutter([this] { rig_end_->cut(); });
    runner_ = std::thread([this, speed] { sim_->run(speed); });
    opt.time_scale = speed;
    session_ = std::make_unique<Session>(std::move(h), opt);
  }
  ~LiveRig() {
    session_.reset();
    sim_->request_stop();
    runner_.join();
  }
  LiveRig(const LiveRig&) = delete;
  LiveRig& operator=(const LiveRig&) = delete;
  Session& session() { return *session_; }
  SimRig& sim() { return *sim_; }
  void end_session() { session_.reset(); }
  drivers::LoopbackLink& host_end() { return *host_end_; }

 private:
  std::unique_ptr<drivers::LoopbackLink> rig_end_;
  drivers::LoopbackLink* host_end_ = nullptr;
  std::unique_ptr<SimRig> sim_;
  std::thread runner_;
  std::unique_ptr<Session> session_;
};

}  // namespace orni::rig::test
