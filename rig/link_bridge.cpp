#include "rig/link_bridge.hpp"

namespace orni::rig {

LinkBridge::LinkBridge(drivers::Link& rig, drivers::Link& host, CandumpLog* log, Tap tap)
    : rig_(rig), host_(host), log_(log), tap_(std::move(tap)) {
  up_ = std::thread([this] { pump(rig_, host_, Direction::rig_to_host); });
  down_ = std::thread([this] { pump(host_, rig_, Direction::host_to_rig); });
}

LinkBridge::~LinkBridge() {
  stop();
}

void LinkBridge::stop() {
  stop_.store(true);
  if (up_.joinable()) up_.join();
  if (down_.joinable()) down_.join();
}

void LinkBridge::pump(drivers::Link& from, drivers::Link& to, Direction d) {
  while (!stop_.load()) {
    if (!from.up() || !to.up()) {
      done_.store(true);
      return;
    }
    // Short waits, so that stop() and a link going down on the other side are seen quickly.
    auto f = from.receive(std::chrono::milliseconds(20));
    if (!f) continue;
    if (!to.send(*f)) ++send_failures_;
    (d == Direction::rig_to_host ? to_host_ : to_rig_)++;
    if (log_ != nullptr || tap_) {
      std::lock_guard lock(mu_);
      if (log_ != nullptr) {
        log_->write(*f, d == Direction::rig_to_host ? LogDir::rig_to_host : LogDir::host_to_rig);
      }
      if (tap_) tap_(d, *f);
    }
  }
}

}  // namespace orni::rig
