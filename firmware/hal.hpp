// The firmware core's view of the board: a small table of functions plus a context pointer
// (libcanard style). No clock here: time comes in through Core::step(now_us) and
// Core::ingest(frame, now_us). A null function pointer is a no-op (set_pulse_us, transmit) or
// "nothing there" (read_loadcell: no sample; estop_input: not pressed).
//
// Freestanding: no heap, no exceptions, no RTTI; builds for the host and for the MCU.
#pragma once

#include <cstddef>
#include <cstdint>

#include "protocols/rig.hpp"

namespace orni::fw {

struct ClockCheck;
struct BoardDiagnostics;

struct Hal {
  void* ctx = nullptr;
  // Servo output of one channel (0..2). pulse_us 0 means "no pulse": the output is held low
  // and a hobby servo goes limp. Called for every channel on every step(), and from ingest()
  // when an e-stop message cuts the outputs at once.
  void (*set_pulse_us)(void* ctx, int channel, std::uint16_t pulse_us) = nullptr;
  // Raw ADC counts of the three load-cell axes (x, y, z). Returns false when no new sample
  // was taken since the last call (counts are then left untouched).
  bool (*read_loadcell)(void* ctx, std::int32_t counts[3]) = nullptr;
  // Queue one frame for the host. Must not call back into the core.
  void (*transmit)(void* ctx, const proto::Frame& frame) = nullptr;
  // The hardware e-stop input; true while pressed. Read every step(), and in ingest() by
  // arm and clear.
  bool (*estop_input)(void* ctx) = nullptr;
  // Measured position of one servo channel (0..2) as a pulse width, where the rig has position
  // feedback (a servo's potentiometer tapped to an ADC). Returns false for a channel without
  // feedback. Null: no channel has any, and no servo_measured frame is ever sent.
  bool (*read_servo_us)(void* ctx, int channel, std::uint16_t* pulse_us) = nullptr;
  // Persistent storage of the committed configuration (flash on the MCU, a file for the
  // simulated rig), as one opaque image of `size` bytes (kConfigImageBytes, core.hpp) that
  // carries its own CRC-32. Both null: no storage, every start is unconfigured.
  // load_config: called once, from the Core constructor; copies the image last stored into
  // `image` and returns true, or returns false when nothing is stored.
  bool (*load_config)(void* ctx, std::uint8_t* image, std::size_t size) = nullptr;
  // store_config: called from step() after a successful commit, only while the rig is idle
  // (or faulted) with no servo pulsing, because programming flash may stall the MCU; returns
  // false when the image could not be stored (counted: Core::store_failures()).
  bool (*store_config)(void* ctx, const std::uint8_t* image, std::size_t size) = nullptr;
  // Frames the link lost before they reached ingest() since start-up (a full receive queue, a
  // UART or CAN overrun): reported as status flag bit 5 and read-only config key rx_lost.
  // Null: the board cannot tell, and reports none.
  std::uint32_t (*rx_lost)(void* ctx) = nullptr;
  // The board's check of its running core clock against an independent reference (HSI against
  // a timer, HSE against LSI, ...), made once at boot before the core is constructed. Called
  // from the Core constructor; fills `out` and returns true when a check was made. Null, or
  // false: nothing was checked (the host, the simulated rig), and the clock is trusted.
  // out->ok false: the crystal does not match the board definition; the core latches fault
  // clock_mismatch, which never clears, and refuses to arm.
  bool (*clock_check)(void* ctx, ClockCheck* out) = nullptr;
  // Board-side figures for the diagnostics message (all since boot), read when the host asks
  // for diagnostics. Null: the board has none, and the message carries zeros (source unknown).
  void (*board_diagnostics)(void* ctx, BoardDiagnostics* out) = nullptr;
};

// Where the core clock comes from, as the board reports it.
using proto::ClockSource;  // protocols/enums.def

struct ClockCheck {
  ClockSource source = ClockSource::unknown;
  std::uint32_t expected_hz = 0;  // SYSCLK the board definition promises
  std::uint32_t measured_hz = 0;  // SYSCLK as measured against the reference
  bool ok = true;                 // |measured - expected| within the board's tolerance
};

struct BoardDiagnostics {
  std::uint32_t step_cycles_max = 0;  // worst Core::step() in core clock cycles (DWT CYCCNT)
  std::uint32_t serial_overruns = 0;  // frames or bytes the serial link lost (UART ORE, ring full)
  std::uint32_t can_overruns = 0;     // frames the CAN link lost (FIFO overrun, ring full)
  ClockSource clock_source = ClockSource::unknown;
  std::uint32_t clock_hz = 0;         // the core clock as measured at boot
};

// What this rig is; fixed at construction.
struct Identity {
  std::uint32_t rig_id = 0;     // reported as config key rig_id
  std::uint32_t tick_us = 1000; // the control tick: step() is called this often (1..65535)
};

}  // namespace orni::fw
