// Orni rig firmware on the STM32F405: binds the board (board.hpp) to the firmware core's Hal
// and runs the core. Once per SysTick millisecond: core.step(now_us). In between: frames
// received on the serial link (decoded from COBS in its interrupt) and on CAN go to
// Core::ingest; then `wfi` until the next interrupt when nothing is left to do.
//
// After the USART is enabled the board sends a 0x00 delimiter and one status frame (the core's
// state: idle unless it faulted at construction; protocol version) as its ready packet: the host
// waits for it, because QEMU's USART drops bytes received before it is enabled (issue 8). The
// core then sends status every 100 ms.
#include <cstdint>

#include "firmware/core.hpp"
#include "firmware/mcu/board.hpp"
#include "firmware/mcu/flash_store.hpp"
#include "firmware/mcu/stm32f405.hpp"
#include "protocols/codec.hpp"
#include "protocols/framing.hpp"

namespace {

using orni::fw::Core;
using orni::fw::Hal;
using orni::fw::Identity;
namespace mcu = orni::mcu;
namespace proto = orni::proto;

#ifndef ORNI_RIG_ID
#define ORNI_RIG_ID 0x0F405001u
#endif

void hal_set_pulse_us(void*, int channel, std::uint16_t pulse_us) {
  mcu::servo_set_pulse_us(channel, pulse_us);
}
bool hal_read_loadcell(void*, std::int32_t counts[3]) { return mcu::loadcell_read(counts); }
void hal_transmit(void*, const proto::Frame& frame) {
  if (ORNI_MCU_LINK_SERIAL) mcu::serial_send(frame);
  if (ORNI_MCU_LINK_CAN) mcu::can_send(frame);
}
bool hal_estop_input(void*) { return mcu::estop_open(); }
std::uint32_t hal_rx_lost(void*) { return mcu::rx_lost(); }

// Worst Core::step() since boot in DWT cycles, interrupts served during it included (they are
// part of how late the next step can be). Stays 0 where CYCCNT does not count (QEMU 7.2).
std::uint32_t g_step_cycles_max = 0;

bool hal_clock_check(void*, orni::fw::ClockCheck* out) {
  const mcu::ClockVerdict& v = mcu::clock_verdict();
  if (!v.checked) return false;  // the emulator: nothing measured, not checked
  *out = v.check;
  return true;
}
void hal_board_diagnostics(void*, orni::fw::BoardDiagnostics* out) {
  const mcu::ClockVerdict& v = mcu::clock_verdict();
  out->step_cycles_max = g_step_cycles_max;
  out->serial_overruns = mcu::serial_lost();
  out->can_overruns = mcu::can_lost();
  // The clock that runs: the checked PLL (its measured SYSCLK), HSI after a fallback (nominal,
  // it is the reference), nothing in the emulator (nothing measured).
  switch (mcu::clocks().source) {
    case mcu::ClockSource::hse_pll:
      out->clock_source = orni::fw::ClockSource::hse_pll;
      out->clock_hz = v.check.measured_hz;
      break;
    case mcu::ClockSource::hsi:
      out->clock_source = orni::fw::ClockSource::hsi;
      out->clock_hz = mcu::clocks().sysclk_hz;
      break;
    case mcu::ClockSource::emulated:
      out->clock_source = orni::fw::ClockSource::unknown;
      out->clock_hz = 0;
      break;
  }
}
bool hal_load_config(void*, std::uint8_t* image, std::size_t size) {
  return mcu::flash_store_load(image, size);
}
bool hal_store_config(void*, const std::uint8_t* image, std::size_t size) {
  return mcu::flash_store_save(image, size);
}

// The ready packet carries the core's state as constructed: idle, or fault when the board's
// clock check failed (the core latched clock_mismatch in its constructor).
void send_ready(const Core& core) {
  proto::msg::status s{};
  s.state = static_cast<std::uint8_t>(core.state());
  s.fault_code = static_cast<std::uint8_t>(core.fault_code());
  s.protocol_version = proto::kProtocolVersion;
  const proto::Frame f = proto::encode(s);
  if (ORNI_MCU_LINK_SERIAL) {
    // A lone delimiter ends whatever the host's decoder may hold, then the packet.
    const std::uint8_t delimiter = 0x00;
    mcu::serial_send_bytes(&delimiter, 1);
    mcu::serial_send(f);
  }
  if (ORNI_MCU_LINK_CAN) mcu::can_send(f);
}

}  // namespace

int main() {
  mcu::board_init();

  Hal hal{};
  hal.set_pulse_us = hal_set_pulse_us;
  hal.read_loadcell = hal_read_loadcell;
  hal.transmit = hal_transmit;
  hal.estop_input = hal_estop_input;
  hal.load_config = hal_load_config;
  hal.store_config = hal_store_config;
  hal.rx_lost = hal_rx_lost;
  hal.clock_check = hal_clock_check;
  hal.board_diagnostics = hal_board_diagnostics;
  // Function-local statics: in .bss, constructed here (no guard code with
  // -fno-threadsafe-statics; trivially destructible, so no atexit).
  static Core core(hal, Identity{ORNI_RIG_ID, 1000}, mcu::kBoardCeilings);

  send_ready(core);

  std::uint32_t last_ms = mcu::millis();
  for (;;) {
    const std::uint32_t ms = mcu::millis();
    if (ms != last_ms) {
      // One step per tick; if ticks were missed the core sees the longer interval from now_us.
      last_ms = ms;
      const std::uint32_t t0 = mcu::cycles();
      core.step(mcu::micros());
      const std::uint32_t dt = mcu::cycles() - t0;
      if (dt > g_step_cycles_max) g_step_cycles_max = dt;
      mcu::led_update(ms);
    }
    proto::Frame frame;
    while (mcu::serial_read(frame)) core.ingest(frame, mcu::micros());
    while (mcu::can_read(frame)) core.ingest(frame, mcu::micros());
    mcu::serial_poll_tx();

    // Sleep until the next interrupt unless something arrived meanwhile. With PRIMASK set, a
    // pending interrupt still ends wfi; it is taken right after irq_enable.
    mcu::irq_disable();
    if (mcu::rx_idle() && mcu::millis() == last_ms) mcu::wait_for_interrupt();
    mcu::irq_enable();
  }
}
