// The MCU's receive rings: received frames from an interrupt (the producer) to the main loop
// (the consumer), single-producer/single-consumer with volatile indices. Freestanding, header
// only, host-tested (tests/firmware/test_frame_ring.cpp).
//
// A full ring never drops a safety frame (proto::is_safety_frame: e-stop, stop, disarm), the
// rule the host's receive queue follows too (drivers/rx_queue.hpp): the newest frame that is
// not a safety frame is dropped instead, and the safety frames queued after it move up one
// place, so the order of what is kept is the order of arrival (a clear sent before an e-stop is
// never taken after it). Only a ring holding nothing but safety frames drops the newcomer. The
// producer only rewrites slots the consumer has not reached: never the slot at `tail`, which a
// consumer interrupted mid-read may be copying. Every frame not kept is counted in lost().
#pragma once

#include <cstdint>

#include "protocols/rig.hpp"

namespace orni::fw {

template <std::uint32_t N>
class FrameRing {
  static_assert(N >= 4 && (N & (N - 1)) == 0, "a power of two, at least 4");

 public:
  // Producer side (the receive interrupt). False when a frame was lost to make room.
  bool push(const proto::Frame& f) {
    const std::uint32_t head = head_;
    const std::uint32_t tail = tail_;
    const std::uint32_t next = (head + 1) & (N - 1);
    if (next != tail) {
      buf_[head] = f;
      head_ = next;
      return true;
    }
    lost_ = lost_ + 1;
    if (!proto::is_safety_frame(f)) return false;
    // Full: the newest slot the consumer cannot be reading that holds an ordinary frame.
    const std::uint32_t first = (tail + 1) & (N - 1);
    std::uint32_t j = (head - 1) & (N - 1);
    for (;;) {
      if (!proto::is_safety_frame(buf_[j])) break;
      if (j == first) return false;  // nothing but safety frames queued: the newcomer is lost
      j = (j - 1) & (N - 1);
    }
    // Drop it; the safety frames after it move up one; the newcomer goes last.
    const std::uint32_t last = (head - 1) & (N - 1);
    for (std::uint32_t k = j; k != last; k = (k + 1) & (N - 1)) buf_[k] = buf_[(k + 1) & (N - 1)];
    buf_[last] = f;
    return false;
  }

  // Consumer side (the main loop).
  bool pop(proto::Frame& f) {
    const std::uint32_t tail = tail_;
    if (tail == head_) return false;
    f = buf_[tail];
    tail_ = (tail + 1) & (N - 1);
    return true;
  }
  bool empty() const { return tail_ == head_; }
  std::uint32_t lost() const { return lost_; }

 private:
  proto::Frame buf_[N] = {};
  volatile std::uint32_t head_ = 0;  // written by the producer
  volatile std::uint32_t tail_ = 0;  // written by the consumer
  volatile std::uint32_t lost_ = 0;  // written by the producer
};

}  // namespace orni::fw
