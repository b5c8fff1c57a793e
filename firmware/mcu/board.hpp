// The Orni rig board on an STM32F405: clock, time base, servo PWM, serial and CAN links, the
// load-cell amplifiers, the e-stop input and the LED, register-level (stm32f405.hpp), for the
// board this image is built for (board_select.hpp: one table of firmware/mcu/boards/, chosen by
// -DORNI_BOARD). main.cpp binds these to the firmware core's Hal.
//
// Every pin, timer channel, UART and clock factor comes from that table; the emulated board's
// map is the port's original one (servos PA6/PA7/PB0 on TIM3, USART1 PA9/PA10, CAN1 PB8/PB9,
// HX711 PC0 SCK + PC1..PC3 DOUT, e-stop PC13).
//
// Links: ORNI_MCU_LINK_SERIAL and ORNI_MCU_LINK_CAN default to what the board table says is
// wired; transmit goes out on every active link and frames are taken from every one.
#pragma once

#include <cstddef>
#include <cstdint>

#include "firmware/core.hpp"
#include "firmware/hal.hpp"
#include "firmware/mcu/board_select.hpp"
#include "firmware/mcu/stm32f405.hpp"
#include "protocols/rig.hpp"

#ifndef ORNI_MCU_LINK_SERIAL
#define ORNI_MCU_LINK_SERIAL (::orni::mcu::kBoard.serial.wired)
#endif
#ifndef ORNI_MCU_LINK_CAN
#define ORNI_MCU_LINK_CAN (::orni::mcu::kBoard.can.wired)
#endif

namespace orni::mcu {

enum class ClockSource : std::uint8_t {
  hse_pll = 0,   // the board's SYSCLK from its crystal through the PLL, the crystal checked
  hsi = 1,       // 16 MHz internal RC: HSE did not start, did not match the board definition,
                 // or the PLL never became ready
  emulated = 2,  // RCC reads as all zeros (QEMU netduinoplus2): the core clock is taken as
                 // the emulator's fixed 168 MHz and no ready bit is waited for
};

struct Clocks {
  ClockSource source = ClockSource::hsi;
  std::uint32_t sysclk_hz = 16000000;
  std::uint32_t apb1_hz = 16000000;
  std::uint32_t apb2_hz = 16000000;
  std::uint32_t apb1_timer_hz = 16000000;  // TIMx on APB1: twice APB1 when it is divided
  bool gpio_present = true;                // false when GPIO registers do not read back
  bool can_ready = false;                  // bxCAN left initialisation mode
};

// The link USART's IRQ number (RM0090 §12.2 table 61), for the vector table (startup.cpp).
constexpr unsigned uart_irq(boards::Uart u) {
  switch (u) {
    case boards::Uart::usart1: return kIrqUsart1;
    case boards::Uart::usart2: return kIrqUsart2;
    case boards::Uart::usart3: return kIrqUsart3;
    case boards::Uart::usart6: return kIrqUsart6;
  }
  return 0;
}
inline constexpr unsigned kLinkUartIrq = uart_irq(kBoard.serial.uart);

// Clock tree (after the clock check), SysTick at 1 kHz, and every peripheral. Call once, first.
void board_init();
const Clocks& clocks();

// The boot-time clock check (board.cpp, "clock check"): HSE measured against HSI before the PLL
// is started. checked false: nothing could be measured (the emulator), the Hal reports "not
// checked". check.ok false: the crystal is not the board's, HSE never started, or the PLL did
// not lock; the board then runs on HSI (every rate derived from it) and the core refuses to arm.
struct ClockVerdict {
  bool checked = false;
  fw::ClockCheck check{};
  std::uint32_t hse_measured_hz = 0;  // 0: nothing measured
};
const ClockVerdict& clock_verdict();
// Tolerance of the check: |measured HSE - board HSE| <= 5 % of the board's HSE. The reference
// is HSI, factory-trimmed to +-1 % at 25 °C, a few % over temperature (DS8626, "HSI oscillator
// characteristics": -8/+4.5 % over -40..105 °C); a crystal is within 0.01 %. A bench far from
// room temperature could fail the check, which then refuses to arm: the safe side. 5 % tells apart every pair of the
// usual crystals (4, 8, 10, 12, 16, 20, 25 MHz), not 24 from 25 or 25 from 26 MHz.
inline constexpr std::uint32_t kClockTolerancePercent = 5;

// DWT cycle counter (core clock cycles, wraps at 2^32; reads 0 where the DWT does not count).
std::uint32_t cycles();

// The board LED: lit while the clock check passed or was not made, blinking at 2 Hz after a
// failed check. Call from the main loop with millis(); no-op on a board without an LED.
void led_update(std::uint32_t ms);

// Time: milliseconds counted by SysTick, and microseconds from it (wraps at 2^32).
std::uint32_t millis();
std::uint32_t micros();

// Servo PWM: pulse width of channel 0..2 in us, 0 = no pulse (output held low).
void servo_set_pulse_us(int channel, std::uint16_t pulse_us);

// Load cell: true and three sign-extended 24-bit counts when every HX711 has a new conversion.
bool loadcell_read(std::int32_t counts[3]);

// E-stop input: true while a stop is demanded: the NC circuit is open (pressed, cut, unplugged).
bool estop_open();

// Serial link: received frames (COBS packets decoded in the USART interrupt, in a FrameRing that
// never drops a safety frame) and packet transmit. serial_send returns false (and sends
// nothing) when the TX ring has no room for the whole packet.
bool serial_read(proto::Frame& f);
bool serial_send(const proto::Frame& f);
bool serial_send_bytes(const std::uint8_t* bytes, std::size_t n);  // all or nothing
void serial_poll_tx();       // moves queued bytes to the USART when TXE is set (no-IRQ path)
std::uint32_t serial_rx_overruns();
// Lost on receive since start-up, per link: serial = USART overruns (ORE) + frames its full
// ring dropped; CAN = FIFO0 overruns (FOVR0) + frames its full ring dropped. rx_lost is both
// (the Hal's rx_lost).
std::uint32_t serial_lost();
std::uint32_t can_lost();
std::uint32_t rx_lost();
std::uint32_t serial_tx_dropped();

// Cuts every servo pulse at once (compare 0 on each servo channel); safe from a fault handler.
void servo_all_off();

// CAN link: received frames (from the FIFO0 ISR) and transmit into a free mailbox.
bool can_read(proto::Frame& f);
bool can_send(const proto::Frame& f);
std::uint32_t can_tx_dropped();

// This board's hard ceilings (firmware/core.hpp): no frame can set a pulse outside
// 500..2500 us, a slew limit above 20,000 us/s (a fast hobby servo is ~6,000), a force limit
// above 100 N per axis (the stand's load cell) or a watchdog longer than 5 s.
inline constexpr fw::Ceilings kBoardCeilings{500, 2500, 20000, 100000, 5000};

// True when no received data waits (main may sleep).
bool rx_idle();

}  // namespace orni::mcu
