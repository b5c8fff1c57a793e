// The candump session log of a link: every frame both ways, marked with its direction. Written
// by the simulated rig (rig/sim_rig.hpp) and by the frame bridge in front of the MCU image in
// QEMU (rig/link_bridge.hpp); needs no simulator.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "protocols/rig.hpp"

namespace orni::rig {

// Which way a logged frame went, from the rig's side of the link.
enum class LogDir : char {
  host_to_rig = 'R',  // received by the rig
  rig_to_host = 'T',  // transmitted by the rig
};

// A session log in candump format, one line per frame on the wire, both directions, each marked
// with the way it went: `(seconds.micros) IFACE ID#DATA R` for a frame the rig received from the
// host, `... T` for one the rig sent. The marker is python-can's (can.CanutilsLogReader reads it
// into Message.is_rx; can-utils' canplayer and log2asc ignore what follows the frame), so the
// direction is recorded, never inferred from the id: a host that sends a frame with a rig-side
// id is logged as host -> rig. Lines are flushed at least every 100 ms of wall time and on close.
//
// Rotation by size: a line that would take the file past `max_bytes` first moves it to PATH.1
// (PATH.1 to PATH.2, ..., the oldest beyond `keep` removed) and starts PATH afresh, so the log
// never holds more than max_bytes x (keep + 1) bytes (at 1 kHz a session logs ~100 kB/s). Every
// file is a whole candump log of consecutive lines (a line is never split). max_bytes 0: no
// rotation, the file grows without bound.
struct LogRotation {
  std::uint64_t max_bytes = 0;
  int keep = 0;  // rotated files kept: PATH.1 .. PATH.keep
};

class CandumpLog {
 public:
  // Throws std::invalid_argument for an interface name that is not 1..15 of [A-Za-z0-9_.-] or
  // a rotation keeping fewer than 0 or more than 1000 files; std::runtime_error naming the path
  // if it cannot be created, or is not a regular file (it is opened without blocking, so a FIFO
  // is refused, not waited on).
  CandumpLog(const std::string& path, std::string iface, LogRotation rotation = {});
  ~CandumpLog();
  CandumpLog(const CandumpLog&) = delete;
  CandumpLog& operator=(const CandumpLog&) = delete;
  void write(const proto::Frame& f, LogDir dir);
  void flush();
  std::uint64_t lines() const { return lines_; }       // written, over every file
  std::uint64_t rotations() const { return rotations_; }
  // Lines lost because a rotation could not reopen PATH (the log then stops).
  std::uint64_t lines_dropped() const { return dropped_; }
  const std::string& path() const { return path_; }

 private:
  void rotate();

  std::string path_;
  std::string iface_;
  LogRotation rotation_;
  std::FILE* file_ = nullptr;
  std::uint64_t lines_ = 0;
  std::uint64_t bytes_ = 0;  // in the current file
  std::uint64_t rotations_ = 0;
  std::uint64_t dropped_ = 0;
  std::int64_t last_flush_us_ = 0;
};

// Formats one candump line (without newline) for a frame at wall time t_us since the epoch.
std::string candump_line(const proto::Frame& f, std::int64_t t_us, std::string_view iface,
                         LogDir dir);

}  // namespace orni::rig
