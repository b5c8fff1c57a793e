// Internal: the bounded frame queue between a link's reader and receive().
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>

#include "protocols/rig.hpp"

namespace orni::drivers::detail {

class RxQueue {
 public:
  explicit RxQueue(std::size_t capacity) : capacity_(capacity) {}

  // Returns false if the oldest frame had to be dropped to make room.
  bool push(const proto::Frame& f) {
    bool dropped = false;
    {
      std::lock_guard lock(mu_);
      if (q_.size() >= capacity_) {
        q_.pop_front();
        dropped = true;
      }
      q_.push_back(f);
    }
    cv_.notify_one();
    return !dropped;
  }

  // Wakes a waiting pop() (the link went down).
  void close() {
    {
      std::lock_guard lock(mu_);
      closed_ = true;
    }
    cv_.notify_all();
  }

  std::optional<proto::Frame> pop(std::chrono::microseconds timeout) {
    std::unique_lock lock(mu_);
    if (timeout.count() > 0) {
      cv_.wait_for(lock, timeout, [&] { return !q_.empty() || closed_; });
    }
    if (q_.empty()) return std::nullopt;
    proto::Frame f = q_.front();
    q_.pop_front();
    return f;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<proto::Frame> q_;
  std::size_t capacity_;
  bool closed_ = false;
};

}  // namespace orni::drivers::detail
