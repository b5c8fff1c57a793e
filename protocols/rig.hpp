// The rig wire protocol: message structs and their codec, generated from catalogue.def, and
// the enumerations the fields refer to. Freestanding: no heap, no exceptions, no RTTI, no
// standard library beyond <cstdint>/<cstddef>; builds for the host and for the rig's MCU.
#pragma once

#include <cstddef>
#include <cstdint>

namespace orni::proto {

inline constexpr std::uint8_t kProtocolVersion = 1;
inline constexpr std::uint8_t kControlKey = 0xA5;  // control.key
inline constexpr int kChannels = 3;
inline constexpr int kAxes = 3;

// A CAN-shaped frame: 11-bit id, 0..8 data bytes.
struct Frame {
  std::uint16_t id = 0;
  std::uint8_t dlc = 0;
  std::uint8_t data[8] = {};
};

enum class State : std::uint8_t { idle = 0, armed = 1, running = 2, fault = 3 };

// Latched faults. Unit of fault.value per code in the comment.
enum class FaultCode : std::uint8_t {
  none = 0,
  estop_message = 1,    // value: estop.reason
  estop_input = 2,      // the hardware e-stop input
  watchdog = 3,         // value: ms since the last heartbeat
  over_force = 4,       // channel: axis, value: mN
  stale_loadcell = 5,   // value: us since the last sample
  protocol_version = 6, // value: the host's version
  internal = 7,         // value: site
  clock_mismatch = 8,   // value: the core clock measured at boot, Hz; never clears
};

// Why a frame, a configuration value or a table was refused.
enum class Reject : std::uint8_t {
  ok = 0,
  unknown_id = 1,
  bad_length = 2,
  out_of_range = 3,      // a field outside its catalogue range
  unknown_key = 4,
  bad_index = 5,
  wrong_state = 6,       // e.g. config while running, jog while idle
  inconsistent = 7,      // commit: min < rest < max, speeds > 0, ...
  bad_key = 8,           // control.key is not kControlKey
  no_limits = 9,         // arm refused: no committed valid limits
  no_table = 10,         // run refused: no accepted table
  crc_mismatch = 11,
  outside_limits = 12,   // a table sample outside its channel's [min, max]
  slew_exceeded = 13,    // a table step faster than the channel's slew limit at the tick
  incomplete_table = 14, // samples missing or out of order
  faulted = 15,          // refused while a fault is latched
  read_only = 16,        // a key that cannot be set
  reserved_bits = 17,    // a bit no field covers is set
  not_ready = 18,        // arm refused: no live heartbeat or load-cell stream
  not_calibrating = 19,  // commit: a calibration change or a loosening outside calibration mode
};

// Configuration keys (config_set / config_get / config_value). Indexed by channel (c) or axis
// (a); units in the names.
enum class ConfigKey : std::uint8_t {
  channel_min_pulse_us = 1,           // c
  channel_max_pulse_us = 2,           // c
  channel_rest_pulse_us = 3,          // c
  channel_max_speed_us_per_s = 4,     // c: slew limit
  loadcell_gain_uN_per_count = 10,    // a: calibrated force per ADC count
  loadcell_offset_counts = 11,        // a: raw counts at zero force before tare
  force_limit_mN = 12,                // a: over-force trip, |force| above it
  watchdog_timeout_ms = 20,
  sample_rate_hz = 21,                // load-cell stream rate
  tick_us = 22,                       // read-only: the firmware's control tick
  limits_crc32 = 30,                  // read-only: CRC-32 of the committed channel limits
  rig_id = 31,                        // read-only: this rig's identity
  rx_lost = 32,                       // read-only: frames lost on receive since start-up
  calibrations = 33,                  // read-only: commits made in calibration mode since start-up
};

// The frames that make the rig safer: an e-stop, a stop, a disarm (control op 2). A receive
// queue never drops one of them, whatever the load (drivers/rx_queue.hpp, the MCU's rings):
// when it is full it drops the oldest other frame instead. Judged by id and the op byte alone,
// so that a malformed e-stop (which still stops the rig) is kept too.
inline constexpr std::uint16_t kEstopId = 0x010;
inline constexpr std::uint16_t kStopId = 0x080;
inline constexpr std::uint16_t kControlId = 0x120;
inline constexpr bool is_safety_frame(const Frame& f) {
  return f.id == kEstopId || f.id == kStopId || (f.id == kControlId && f.dlc >= 1 && f.data[0] == 2);
}

enum class EventCode : std::uint8_t {
  state_changed = 1,   // arg: new state
  phase = 2,           // arg: 0 ramp-in, 1 steady, 2 ramp-out, 3 done
  frame_rejected = 3,  // arg: Reject, value: frame id
  tared = 4,           // value: samples averaged
  config_committed = 5,
  jog_done = 6,        // arg: channel
  calibration = 7,     // arg: 1 calibration mode entered, 0 left; value: calibrations
};

}  // namespace orni::proto
