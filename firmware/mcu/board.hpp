// The Orni rig board on an STM32F405: clock, time base, servo PWM, serial and CAN links, the
// load-cell amplifiers and the e-stop input, register-level (stm32f405.hpp). main.cpp binds
// these to the firmware core's Hal.
//
// Pins (STM32F405 LQFP64/100, alternate functions from DS8626 table 9):
//   servo 0..2   PA6, PA7, PB0   TIM3_CH1..CH3 (AF2), 50 Hz, 1 us resolution
//   serial       PA9 TX, PA10 RX USART1 (AF7), 1 Mbit/s 8N1, COBS framing (protocols/framing)
//   CAN          PB8 RX, PB9 TX  CAN1 (AF9), 1 Mbit/s (APB1 42 MHz: BRP 3, 1+11+2 tq, SP 85.7 %)
//   load cell    PC0 SCK (shared), PC1 / PC2 / PC3 DOUT of the x / y / z HX711 (channel A,
//                gain 128: 25 clocks per conversion)
//   e-stop       PC13 input with pull-up, active low (pressed = contact to ground)
//
// Links: ORNI_MCU_LINK_SERIAL and ORNI_MCU_LINK_CAN (both 1 by default) select which links
// are active; transmit goes out on every active link and frames are taken from every one.
#pragma once

#include <cstddef>
#include <cstdint>

#include "firmware/core.hpp"
#include "protocols/rig.hpp"

#ifndef ORNI_MCU_LINK_SERIAL
#define ORNI_MCU_LINK_SERIAL 1
#endif
#ifndef ORNI_MCU_LINK_CAN
#define ORNI_MCU_LINK_CAN 1
#endif

namespace orni::mcu {

enum class ClockSource : std::uint8_t {
  hse_pll = 0,   // 168 MHz from the 8 MHz crystal through the PLL
  hsi = 1,       // 16 MHz internal RC: HSE or PLL never became ready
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

// Clock tree, SysTick at 1 kHz, and every peripheral. Call once, first.
void board_init();
const Clocks& clocks();

// Time: milliseconds counted by SysTick, and microseconds from it (wraps at 2^32).
std::uint32_t millis();
std::uint32_t micros();

// Servo PWM: pulse width of channel 0..2 in us, 0 = no pulse (output held low).
void servo_set_pulse_us(int channel, std::uint16_t pulse_us);

// Load cell: true and three sign-extended 24-bit counts when every HX711 has a new conversion.
bool loadcell_read(std::int32_t counts[3]);

// E-stop input: true while pressed.
bool estop_pressed();

// Serial link: received frames (COBS packets decoded in the USART interrupt, in a FrameRing that
// never drops a safety frame) and packet transmit. serial_send returns false (and sends
// nothing) when the TX ring has no room for the whole packet.
bool serial_read(proto::Frame& f);
bool serial_send(const proto::Frame& f);
bool serial_send_bytes(const std::uint8_t* bytes, std::size_t n);  // all or nothing
void serial_poll_tx();       // moves queued bytes to the USART when TXE is set (no-IRQ path)
std::uint32_t serial_rx_overruns();
// Frames lost on receive since start-up: USART overruns, and frames a full ring of either link
// dropped (the Hal's rx_lost).
std::uint32_t rx_lost();
std::uint32_t serial_tx_dropped();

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
