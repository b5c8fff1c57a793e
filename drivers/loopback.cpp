#include <atomic>
#include <mutex>

#include "drivers/link.hpp"
#include "drivers/rx_queue.hpp"

namespace orni::drivers {

struct LoopbackLink::Shared {
  bool self = false;  // one end looping to itself
  std::atomic<bool> up{true};
  detail::RxQueue rx[2]{detail::RxQueue(kRxQueueCapacity), detail::RxQueue(kRxQueueCapacity)};
  mutable std::mutex stats_mu;
  LinkStats stats[2];
  std::uint32_t drop_every[2] = {0, 0};
  std::uint32_t send_count[2] = {0, 0};

  void go_down() {
    up.store(false);
    rx[0].close();
    rx[1].close();
  }
};

LoopbackLink::LoopbackLink(std::shared_ptr<Shared> shared, int side)
    : shared_(std::move(shared)), side_(side) {}

LoopbackLink::~LoopbackLink() { shared_->go_down(); }

bool LoopbackLink::send(const proto::Frame& f) {
  const int peer = shared_->self ? side_ : 1 - side_;
  // One lock over counting and queueing (the queue's own lock nests inside), so that a frame
  // is counted before the peer can receive it.
  std::lock_guard lock(shared_->stats_mu);
  LinkStats& st = shared_->stats[side_];
  if (!shared_->up.load() || f.id > 0x7FF || f.dlc > 8) {
    ++st.send_failures;
    return false;
  }
  ++st.frames_sent;
  const std::uint32_t n = shared_->drop_every[side_];
  ++shared_->send_count[side_];
  if (n != 0 && shared_->send_count[side_] % n == 0) {
    ++st.injected_drops;
    return true;  // lost on the wire
  }
  ++shared_->stats[peer].frames_received;
  if (!shared_->rx[peer].push(f)) ++shared_->stats[peer].rx_overflows;
  return true;
}

std::optional<proto::Frame> LoopbackLink::receive(std::chrono::microseconds timeout) {
  return shared_->rx[side_].pop(timeout);
}

LinkStats LoopbackLink::stats() const {
  std::lock_guard lock(shared_->stats_mu);
  return shared_->stats[side_];
}

std::string LoopbackLink::describe() const {
  if (shared_->self) return "loopback";
  return side_ == 0 ? "loopback:a" : "loopback:b";
}

bool LoopbackLink::up() const { return shared_->up.load(); }

void LoopbackLink::drop_every(std::uint32_t n) {
  std::lock_guard lock(shared_->stats_mu);
  shared_->drop_every[side_] = n;
  shared_->send_count[side_] = 0;
}

void LoopbackLink::cut() { shared_->go_down(); }

std::pair<std::unique_ptr<LoopbackLink>, std::unique_ptr<LoopbackLink>> make_loopback_pair() {
  auto shared = std::make_shared<LoopbackLink::Shared>();
  return {std::make_unique<LoopbackLink>(shared, 0), std::make_unique<LoopbackLink>(shared, 1)};
}

std::unique_ptr<LoopbackLink> make_loopback_self() {
  auto shared = std::make_shared<LoopbackLink::Shared>();
  shared->self = true;
  return std::make_unique<LoopbackLink>(shared, 0);
}

}  // namespace orni::drivers
