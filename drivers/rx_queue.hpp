// Internal: the bounded frame queue between a link's reader and receive().
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <algorithm>
#include <deque>
#include <mutex>
#include <optional>

#include "drivers/link.hpp"
#include "protocols/framing.hpp"
#include "protocols/rig.hpp"

namespace orni::drivers::detail {

class RxQueue {
 public:
  explicit RxQueue(std::size_t capacity) : capacity_(capacity) {}

  // Returns false if a frame had to be dropped to make room. A full queue drops its oldest
  // frame that is not a safety frame (proto::is_safety_frame); a safety frame is never
  // dropped: when only safety frames are queued the queue grows past its capacity, up to
  // twice it, and past that an incoming safety frame whose kind is already queued (an e-stop
  // behind an e-stop: the same effect) is the one not kept, so the queue stays bounded. Order
  // is kept: a safety frame is acted on after what came before it, never ahead of it (a clear
  // sent before an e-stop must not be taken after it).
  bool push(const proto::Frame& f) {
    bool dropped = false;
    {
      std::lock_guard lock(mu_);
      if (q_.size() >= capacity_) {
        auto victim = std::find_if(q_.begin(), q_.end(),
                                   [](const proto::Frame& g) { return !proto::is_safety_frame(g); });
        if (victim != q_.end()) {
          q_.erase(victim);
          q_.push_back(f);
          dropped = true;
        } else if (!proto::is_safety_frame(f)) {
          dropped = true;  // every queued frame is a safety frame: the newcomer is the one lost
        } else if (q_.size() < 2 * capacity_ ||
                   std::none_of(q_.begin(), q_.end(),
                                [&](const proto::Frame& g) { return g.id == f.id; })) {
          q_.push_back(f);
        } else {
          dropped = true;  // one of its kind is already queued
        }
      } else {
        q_.push_back(f);
      }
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

// A COBS link's received bytes (proto::feed_bytes) counted in `stats` (bytes, frames, decode
// errors, queue overflows) and their frames queued: the serial and socket links and the
// simulated rig's pty. The caller holds the lock that guards `stats`; counted before a frame
// becomes visible to receive(), so a receiver that got a frame sees it counted.
inline void receive_cobs(proto::PacketDecoder& decoder, const std::uint8_t* bytes, std::size_t n,
                         LinkStats& stats, RxQueue& rx) {
  stats.bytes_received += n;
  proto::feed_bytes(
      decoder, bytes, n,
      [&](const proto::Frame& f) {
        ++stats.frames_received;
        if (!rx.push(f)) ++stats.rx_overflows;
      },
      [&](proto::DecodeError) { ++stats.decode_errors; });
}

}  // namespace orni::drivers::detail
