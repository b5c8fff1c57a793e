// What `orni rig status` shows of a rig: its status frame and its diagnostics, as plain lines
// (the formatting lives here, so it is tested without a process; apps/ only prints it).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rig/session.hpp"

namespace orni::rig {

// The e-stop as status flags bits 3 and 7 say: "released", "demanded (pressed or circuit
// open)", or "released, settling (arm refused for 20 ms)".
std::string estop_text(std::uint8_t status_flags);

// Lines: the rig (id, tick), its state and fault, the e-stop, the flags, the receive counters,
// then the diagnostics (uptime, worst step, the clock, what the links lost).
std::vector<std::string> status_lines(std::uint32_t rig_id, std::uint32_t tick_us,
                                      const RigStatus& s, const RigDiagnostics& d);

}  // namespace orni::rig
