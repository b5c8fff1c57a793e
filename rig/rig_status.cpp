#include "rig/rig_status.hpp"

#include <cstdio>

namespace orni::rig {

std::string estop_text(std::uint8_t flags) {
  if ((flags & kStatusEStop) != 0) return "demanded (pressed, or the circuit open)";
  if ((flags & kStatusEStopHeld) != 0) return "released, settling (arm refused for 20 ms)";
  return "released";
}

namespace {

std::string flag_names(std::uint8_t f) {
  static const char* const names[] = {"limits valid", "table valid", "tared",
                                      "e-stop input",  "taring",      "frames lost on receive",
                                      "calibration mode", "e-stop holds"};
  std::string out;
  for (int b = 0; b < 8; ++b) {
    if ((f & (1u << b)) == 0) continue;
    if (!out.empty()) out += ", ";
    out += names[b];
  }
  return out.empty() ? "none" : out;
}

std::string clock_text(const RigDiagnostics& d) {
  char buf[160];
  if (d.clock_hz == 0) {
    std::snprintf(buf, sizeof buf, "%s, frequency not reported, %s", to_string(d.clock_source),
                  to_string(d.clock_check));
  } else {
    std::snprintf(buf, sizeof buf, "%s at %.6f MHz, %s", to_string(d.clock_source),
                  d.clock_hz / 1e6, to_string(d.clock_check));
  }
  return buf;
}

}  // namespace

std::vector<std::string> status_lines(std::uint32_t rig_id, std::uint32_t tick_us,
                                      const RigStatus& s, const RigDiagnostics& d) {
  std::vector<std::string> out;
  out.push_back("rig " + std::to_string(rig_id) + ", tick " + std::to_string(tick_us) + " us");
  out.push_back(std::string("state: ") + to_string(s.state) + ", fault " + to_string(s.fault));
  out.push_back("e-stop: " + estop_text(s.flags));
  out.push_back("flags: " + flag_names(s.flags));
  out.push_back("frames: " + std::to_string(s.rx_frames) + " received, " +
                std::to_string(s.rx_errors) + " rejected (16-bit counters)");
  char up[64];
  std::snprintf(up, sizeof up, "uptime: %.3f s", d.uptime_ms / 1000.0);
  out.push_back(up);
  out.push_back(d.step_cycles_max == 0
                    ? std::string("worst step: not measured by this board")
                    : "worst step: " + std::to_string(d.step_cycles_max) + " cycles" +
                          (d.clock_hz > 0
                               ? " (" + std::to_string(static_cast<long long>(
                                            d.step_cycles_max * 1e6 / d.clock_hz)) +
                                     " us)"
                               : std::string()));
  out.push_back("clock: " + clock_text(d));
  out.push_back("lost on receive: " + std::to_string(d.rx_lost) + " frames (serial overruns " +
                std::to_string(d.serial_overruns) + ", CAN overruns " +
                std::to_string(d.can_overruns) + ")");
  return out;
}

}  // namespace orni::rig
