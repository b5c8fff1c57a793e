// Orni rig firmware on the STM32F405: binds the board (board.hpp) to the firmware core's Hal
// and runs the core. Once per SysTick millisecond: core.step(now_us). In between: frames
// received on the serial link (decoded from COBS in its interrupt) and on CAN go to
// Core::ingest; then `wfi` until the next interrupt when nothing is left to do.
//
// After the USART is enabled the board sends a 0x00 delimiter and one status frame (state
// idle, protocol version) as its ready packet: the host waits for it, because QEMU's USART
// drops bytes received before it is enabled (issue 8). The core then sends status every 100 ms.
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
bool hal_estop_input(void*) { return mcu::estop_pressed(); }
std::uint32_t hal_rx_lost(void*) { return mcu::rx_lost(); }
bool hal_load_config(void*, std::uint8_t* image, std::size_t size) {
  return mcu::flash_store_load(image, size);
}
bool hal_store_config(void*, const std::uint8_t* image, std::size_t size) {
  return mcu::flash_store_save(image, size);
}

void send_ready() {
  proto::msg::status s{};
  s.state = static_cast<std::uint8_t>(proto::State::idle);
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

  const Hal hal{nullptr,         hal_set_pulse_us, hal_read_loadcell, hal_transmit,
                hal_estop_input, nullptr,          hal_load_config,   hal_store_config,
                hal_rx_lost};
  // Function-local statics: in .bss, constructed here (no guard code with
  // -fno-threadsafe-statics; trivially destructible, so no atexit).
  static Core core(hal, Identity{ORNI_RIG_ID, 1000}, mcu::kBoardCeilings);

  send_ready();

  std::uint32_t last_ms = mcu::millis();
  for (;;) {
    const std::uint32_t ms = mcu::millis();
    if (ms != last_ms) {
      // One step per tick; if ticks were missed the core sees the longer interval from now_us.
      last_ms = ms;
      core.step(mcu::micros());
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
