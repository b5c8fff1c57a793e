// Forwards frames both ways between two links, each direction on its own thread: what
// `orni rig-sim --firmware qemu` puts between the emulated board's USART (rig::QemuBoard) and
// the link it serves (a pty, an SLCAN pty, SocketCAN, ...). Frames are forwarded as they are
// (decoded by one link's framing, re-encoded by the other's); decode errors stay with the link
// that saw them. An optional log records every frame (both directions) and an optional tap sees
// it, each from the forwarding thread, under one mutex.
//
// The bridge runs from construction until stop() or destruction, or until either link goes
// down (done() then turns true). Both links must outlive it.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>

#include "drivers/link.hpp"
#include "rig/candump_log.hpp"

namespace orni::rig {

class LinkBridge {
 public:
  enum class Direction { rig_to_host, host_to_rig };
  using Tap = std::function<void(Direction, const proto::Frame&)>;

  LinkBridge(drivers::Link& rig, drivers::Link& host, CandumpLog* log = nullptr, Tap tap = {});
  ~LinkBridge();  // stop()
  LinkBridge(const LinkBridge&) = delete;
  LinkBridge& operator=(const LinkBridge&) = delete;

  void stop();
  // true once either link is down (the bridge has stopped forwarding).
  bool done() const { return done_.load(); }
  std::uint64_t forwarded(Direction d) const {
    return d == Direction::rig_to_host ? to_host_.load() : to_rig_.load();
  }
  std::uint64_t send_failures() const { return send_failures_.load(); }

 private:
  void pump(drivers::Link& from, drivers::Link& to, Direction d);

  drivers::Link& rig_;
  drivers::Link& host_;
  CandumpLog* log_;
  Tap tap_;
  std::mutex mu_;  // log_ and tap_
  std::atomic<bool> stop_{false};
  std::atomic<bool> done_{false};
  std::atomic<std::uint64_t> to_host_{0};
  std::atomic<std::uint64_t> to_rig_{0};
  std::atomic<std::uint64_t> send_failures_{0};
  std::thread up_;
  std::thread down_;
};

}  // namespace orni::rig
