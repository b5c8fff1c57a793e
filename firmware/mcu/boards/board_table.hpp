// What a board is, as one constexpr table: its crystal and the PLL factors derived from it, the
// pins of the three servos, the links, the three HX711 load-cell amplifiers, the e-stop and the
// LED, and the tools that can flash it. One header per board in this folder (emulated.hpp,
// feather_f405.hpp, ...) defines one `inline constexpr Board NAME` in orni::mcu::boards, named
// as its file, and checks it with `static_assert(BoardRules<NAME>::ok)`; the image is built for
// one of them (-DORNI_BOARD=NAME, scripts/build_mcu.sh NAME; firmware/mcu/board_select.hpp).
//
// The rules below refuse, at compile time, a board whose clocks leave the ranges of ST's RM0090
// (Rev 19, §7.3.2 RCC_PLLCFGR, §7.2 clock tree: chapter 7 is the F405/F407's RCC) and DS8626
// (STM32F405/407 datasheet, §5.3.1 table 14 "General operating conditions": f_HCLK <= 168 MHz,
// f_PCLK1 <= 42 MHz, f_PCLK2 <= 84 MHz),
// or whose pins cannot carry the function the table gives them (DS8626 table 9, "Alternate
// function mapping", for the functions used here). Each rule is its own static_assert, so the
// compiler's error names the rule that is broken (tests/scripts/test_board_rules.sh).
//
// Host-compilable: plain constexpr data, no register access (the MCU code turns ports, timers
// and UARTs into addresses: firmware/mcu/board.cpp). tools/wiring_svg draws docs/figures from
// these tables.
#pragma once

#include <cstdint>

namespace orni::mcu::boards {

enum class Port : std::uint8_t { A = 0, B, C, D, E, none = 0xFF };

struct Pin {
  Port port = Port::none;
  std::uint8_t pin = 0;         // 0..15
  const char* label = nullptr;  // what the board's silkscreen calls it ("A1", "D12", "PA6")
  constexpr bool present() const { return port != Port::none; }
  constexpr bool operator==(const Pin& o) const { return port == o.port && pin == o.pin; }
};
inline constexpr Pin kNoPin{};

// General-purpose timers on APB1 with the same register layout (RM0090 §18.4), 4 channels.
enum class Timer : std::uint8_t { tim2 = 2, tim3 = 3, tim4 = 4, tim5 = 5 };
enum class Uart : std::uint8_t { usart1 = 1, usart2 = 2, usart3 = 3, usart6 = 6 };

struct Servo {
  Timer timer;
  std::uint8_t channel;  // 1..4
  Pin pin;
  std::uint8_t af;  // GPIO alternate function number (AF1 TIM2, AF2 TIM3..5)
};

struct SerialLink {
  bool wired = false;  // active by default in this board's image (ORNI_MCU_LINK_SERIAL overrides)
  Uart uart = Uart::usart1;
  Pin tx, rx;
  std::uint8_t af = 7;  // AF7 USART1..3, AF8 USART6
};

struct CanLink {
  bool wired = false;  // active by default in this board's image (ORNI_MCU_LINK_CAN overrides)
  Pin rx, tx;          // CAN1 only (CAN2 depends on CAN1's clock and filters)
  std::uint8_t af = 9;
  std::uint32_t bitrate = 1000000;
};

// One HX711 per axis (x, y, z). Axes may share one clock line (then the three convert in step
// and are clocked together), or each have its own.
struct LoadCellAxis {
  Pin sck;   // output to the HX711's PD_SCK
  Pin dout;  // input from its DOUT, with the internal pull-up
};

// How the e-stop is wired. Only fail-safe wirings exist: a normally-closed contact, so that a
// pressed button, a cut wire and a missing connector all read as "stop".
enum class EstopWiring : std::uint8_t {
  // NC contact between the pin and GND, internal pull-up: closed reads low = run;
  // pressed, cut or unplugged reads high = stop.
  nc_to_ground_pullup,
  // NC contact between the pin and 3.3 V, internal pull-down: closed reads high = run;
  // pressed, cut or unplugged reads low = stop.
  nc_to_3v3_pulldown,
};

struct Estop {
  Pin pin;
  EstopWiring wiring = EstopWiring::nc_to_ground_pullup;
};

struct Led {
  Pin pin = kNoPin;  // none: the board has no user LED
  bool active_high = true;
};

// Clock tree: HSE -> /PLLM -> xPLLN (VCO) -> /PLLP = SYSCLK, VCO /PLLQ = 48 MHz (USB OTG FS,
// SDIO, RNG); AHB = SYSCLK / ahb_div, APB1 = AHB / apb1_div, APB2 = AHB / apb2_div.
struct Clock {
  std::uint32_t hse_hz;
  std::uint32_t pllm, plln, pllp, pllq;
  std::uint32_t ahb_div = 1, apb1_div = 4, apb2_div = 2;
};

// How the board's clock check works (firmware/mcu/board.cpp, "clock check"):
enum class ClockCheckMethod : std::uint8_t {
  // HSE against HSI at boot, before the PLL: TIM11 CH1 remapped to HSE_RTC (TIM11_OR = 2,
  // HSE / RCC_CFGR.RTCPRE), input capture counts HSI ticks per HSE_RTC period.
  hse_vs_hsi_tim11,
  // The board is an emulator without RCC or TIM11 (they read as zero): nothing can be measured,
  // the check reports "not checked" (Hal::clock_check returns false) and never a pass.
  none_emulated,
};

// Which of Debian's flash tools can write this board (scripts/flash_mcu.sh), first = default.
enum class FlashTool : std::uint8_t { dfu_util, st_flash, openocd };

struct Board {
  const char* name;         // = the file name and the constexpr's name
  const char* title;        // a human name
  const char* pinout_source;  // where the pin map was taken from
  Clock clock;
  ClockCheckMethod clock_check = ClockCheckMethod::hse_vs_hsi_tim11;
  Servo servos[3];
  SerialLink serial;
  CanLink can;
  LoadCellAxis loadcell[3];
  Estop estop;
  Led led;
  FlashTool flash_tools[3];
  std::uint8_t flash_tool_count;
};

// ---- derived clocks ----------------------------------------------------------------------

inline constexpr std::uint32_t kHsiHz = 16000000;  // RM0090 §7.2.2; factory-trimmed (DS8626 ±1 % at 25 °C)

constexpr std::uint32_t pll_input_hz(const Clock& c) { return c.pllm ? c.hse_hz / c.pllm : 0; }
constexpr std::uint64_t vco_hz(const Clock& c) {
  return static_cast<std::uint64_t>(c.hse_hz) * c.plln / (c.pllm ? c.pllm : 1);
}
constexpr std::uint32_t sysclk_hz(const Clock& c) {
  return static_cast<std::uint32_t>(vco_hz(c) / (c.pllp ? c.pllp : 1));
}
constexpr std::uint64_t pll48_hz(const Clock& c) { return vco_hz(c) / (c.pllq ? c.pllq : 1); }
constexpr std::uint32_t ahb_hz(const Clock& c) { return sysclk_hz(c) / (c.ahb_div ? c.ahb_div : 1); }
constexpr std::uint32_t apb1_hz(const Clock& c) { return ahb_hz(c) / (c.apb1_div ? c.apb1_div : 1); }
constexpr std::uint32_t apb2_hz(const Clock& c) { return ahb_hz(c) / (c.apb2_div ? c.apb2_div : 1); }
// Timers on an APB run at twice its clock when the APB is divided (RM0090 §7.2).
constexpr std::uint32_t apb1_timer_hz(const Clock& c) {
  return c.apb1_div == 1 ? apb1_hz(c) : 2 * apb1_hz(c);
}
// Flash wait states at 2.7..3.6 V: one per 30 MHz of HCLK (RM0090 §3.5.1 table 10).
constexpr std::uint32_t flash_wait_states(std::uint32_t hclk_hz) {
  return (hclk_hz - 1) / 30000000u;
}
// RCC_CFGR HPRE / PPRE encodings (RM0090 §7.3.3); 0xFF: not a valid divider.
constexpr std::uint32_t hpre_bits(std::uint32_t div) {
  switch (div) {
    case 1: return 0x0;
    case 2: return 0x8;
    case 4: return 0x9;
    case 8: return 0xA;
    case 16: return 0xB;
    case 64: return 0xC;
    case 128: return 0xD;
    case 256: return 0xE;
    case 512: return 0xF;
    default: return 0xFF;
  }
}
constexpr std::uint32_t ppre_bits(std::uint32_t div) {
  switch (div) {
    case 1: return 0x0;
    case 2: return 0x4;
    case 4: return 0x5;
    case 8: return 0x6;
    case 16: return 0x7;
    default: return 0xFF;
  }
}

// bxCAN bit timing (RM0090 §32.7.7): a bit of `tq` time quanta of BRP APB1 cycles each, sync
// 1 + TS1 + TS2, the sample point (1 + TS1) / tq nearest 87.5 % (CiA 301's recommendation).
// Tries 16 down to 8 quanta and takes the first exact one; ok false: none is exact.
struct CanTiming {
  std::uint32_t brp = 0, ts1 = 0, ts2 = 0;  // the values, not the register fields (value - 1)
  bool ok = false;
};
constexpr CanTiming can_timing(std::uint32_t apb1, std::uint32_t bitrate) {
  for (std::uint32_t tq = 16; tq >= 8; --tq) {
    if (bitrate == 0 || apb1 % (bitrate * tq) != 0) continue;
    const std::uint32_t brp = apb1 / (bitrate * tq);
    const std::uint32_t sp = (tq * 875 + 500) / 1000;  // 1 + TS1
    const std::uint32_t ts1 = sp - 1, ts2 = tq - sp;
    if (brp >= 1 && brp <= 1024 && ts1 >= 1 && ts1 <= 16 && ts2 >= 1 && ts2 <= 8)
      return CanTiming{brp, ts1, ts2, true};
  }
  return CanTiming{};
}
// The port's two cases, as the firmware had them by hand: 42 MHz (3, 1 + 11 + 2 tq, 85.7 %) and
// the HSI fallback at 16 MHz (1, 1 + 13 + 2 tq, 87.5 %).
static_assert(can_timing(42000000, 1000000).brp == 3 && can_timing(42000000, 1000000).ts1 == 11 &&
              can_timing(42000000, 1000000).ts2 == 2);
static_assert(can_timing(16000000, 1000000).brp == 1 && can_timing(16000000, 1000000).ts1 == 13 &&
              can_timing(16000000, 1000000).ts2 == 2);

// The e-stop input as read: true = a stop is demanded (Hal::estop_input). Only the level
// that a closed NC circuit gives means "run"; anything else, including a floating pin pulled
// by the internal resistor, is a stop.
constexpr bool estop_demanded(EstopWiring w, bool pin_high) {
  return w == EstopWiring::nc_to_ground_pullup ? pin_high : !pin_high;
}
static_assert(estop_demanded(EstopWiring::nc_to_ground_pullup, true), "open NC-to-GND reads high: stop");
static_assert(!estop_demanded(EstopWiring::nc_to_ground_pullup, false), "closed NC-to-GND: run");
static_assert(estop_demanded(EstopWiring::nc_to_3v3_pulldown, false), "open NC-to-3V3 reads low: stop");
static_assert(!estop_demanded(EstopWiring::nc_to_3v3_pulldown, true), "closed NC-to-3V3: run");

// ---- pins and their functions (DS8626 table 9, the functions used here) ------------------

enum class Function : std::uint8_t { tim_ch, usart_tx, usart_rx, can1_rx, can1_tx };

constexpr Pin P(Port port, std::uint8_t pin) { return Pin{port, pin, nullptr}; }

// The pins that carry `timer` channel `ch` (1..4).
constexpr bool timer_pin_ok(Timer t, std::uint8_t ch, Pin p) {
  using enum Port;
  auto is = [&](Port port, std::uint8_t pin) { return p == P(port, pin); };
  switch (t) {
    case Timer::tim2:
      return (ch == 1 && (is(A, 0) || is(A, 5) || is(A, 15))) || (ch == 2 && (is(A, 1) || is(B, 3))) ||
             (ch == 3 && (is(A, 2) || is(B, 10))) || (ch == 4 && (is(A, 3) || is(B, 11)));
    case Timer::tim3:
      return (ch == 1 && (is(A, 6) || is(B, 4) || is(C, 6))) ||
             (ch == 2 && (is(A, 7) || is(B, 5) || is(C, 7))) || (ch == 3 && (is(B, 0) || is(C, 8))) ||
             (ch == 4 && (is(B, 1) || is(C, 9)));
    case Timer::tim4:
      return (ch == 1 && (is(B, 6) || is(D, 12))) || (ch == 2 && (is(B, 7) || is(D, 13))) ||
             (ch == 3 && (is(B, 8) || is(D, 14))) || (ch == 4 && (is(B, 9) || is(D, 15)));
    case Timer::tim5:
      return (ch == 1 && is(A, 0)) || (ch == 2 && is(A, 1)) || (ch == 3 && is(A, 2)) ||
             (ch == 4 && is(A, 3));
  }
  return false;
}
constexpr std::uint8_t timer_af(Timer t) { return t == Timer::tim2 ? 1 : 2; }

constexpr bool uart_pin_ok(Uart u, bool tx, Pin p) {
  using enum Port;
  auto is = [&](Port port, std::uint8_t pin) { return p == P(port, pin); };
  switch (u) {
    case Uart::usart1: return tx ? (is(A, 9) || is(B, 6)) : (is(A, 10) || is(B, 7));
    case Uart::usart2: return tx ? (is(A, 2) || is(D, 5)) : (is(A, 3) || is(D, 6));
    case Uart::usart3:
      return tx ? (is(B, 10) || is(C, 10) || is(D, 8)) : (is(B, 11) || is(C, 11) || is(D, 9));
    case Uart::usart6: return tx ? is(C, 6) : is(C, 7);
  }
  return false;
}
constexpr std::uint8_t uart_af(Uart u) { return u == Uart::usart6 ? 8 : 7; }

constexpr bool can1_pin_ok(bool tx, Pin p) {
  using enum Port;
  auto is = [&](Port port, std::uint8_t pin) { return p == P(port, pin); };
  return tx ? (is(A, 12) || is(B, 9) || is(D, 1)) : (is(A, 11) || is(B, 8) || is(D, 0));
}

// Every pin the table uses, for the "no pin twice" rule (a shared HX711 clock counts once).
struct PinList {
  Pin pins[20];
  int count = 0;
};
constexpr PinList used_pins(const Board& b) {
  PinList l{};
  auto add = [&](Pin p) {
    if (!p.present()) return;
    for (int i = 0; i < l.count; ++i)
      if (l.pins[i] == p) return;
    l.pins[l.count++] = p;
  };
  for (const Servo& s : b.servos) add(s.pin);
  if (b.serial.wired) { add(b.serial.tx); add(b.serial.rx); }
  if (b.can.wired) { add(b.can.rx); add(b.can.tx); }
  for (const LoadCellAxis& a : b.loadcell) add(a.dout);
  for (const LoadCellAxis& a : b.loadcell) add(a.sck);
  add(b.estop.pin);
  add(b.led.pin);
  return l;
}
constexpr int pin_uses(const Board& b) {
  int n = 0;
  auto count = [&](Pin p) { n += p.present() ? 1 : 0; };
  for (const Servo& s : b.servos) count(s.pin);
  if (b.serial.wired) { count(b.serial.tx); count(b.serial.rx); }
  if (b.can.wired) { count(b.can.rx); count(b.can.tx); }
  for (const LoadCellAxis& a : b.loadcell) count(a.dout);
  // shared clock lines: one use per distinct sck
  PinList scks{};
  for (const LoadCellAxis& a : b.loadcell) {
    bool seen = false;
    for (int i = 0; i < scks.count; ++i) seen = seen || scks.pins[i] == a.sck;
    if (!seen && a.sck.present()) scks.pins[scks.count++] = a.sck;
  }
  n += scks.count;
  count(b.estop.pin);
  count(b.led.pin);
  return n;
}

constexpr bool servos_ok(const Board& b) {
  for (const Servo& s : b.servos)
    if (s.channel < 1 || s.channel > 4 || !timer_pin_ok(s.timer, s.channel, s.pin)) return false;
  return true;
}
constexpr bool servo_afs_ok(const Board& b) {
  for (const Servo& s : b.servos)
    if (s.af != timer_af(s.timer)) return false;
  return true;
}
constexpr bool servo_channels_distinct(const Board& b) {
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      if (b.servos[i].timer == b.servos[j].timer && b.servos[i].channel == b.servos[j].channel)
        return false;
  return true;
}
constexpr bool loadcell_ok(const Board& b) {
  for (const LoadCellAxis& a : b.loadcell)
    if (!a.sck.present() || !a.dout.present() || a.sck.pin > 15 || a.dout.pin > 15) return false;
  return true;
}

// ---- the rules ---------------------------------------------------------------------------
// A board that breaks one does not compile; the message names the rule and its source.
template <const Board& B>
struct BoardRules {
  static constexpr Clock c = B.clock;
  static_assert(c.pllm >= 2 && c.pllm <= 63, "board clock: PLLM must be 2..63 (RM0090 §7.3.2)");
  static_assert(pll_input_hz(c) >= 1000000 && pll_input_hz(c) <= 2000000,
                "board clock: PLL input HSE/PLLM must be 1..2 MHz (RM0090 §7.3.2 PLLM)");
  static_assert(c.plln >= 50 && c.plln <= 432, "board clock: PLLN must be 50..432 (RM0090 §7.3.2)");
  static_assert(vco_hz(c) >= 100000000 && vco_hz(c) <= 432000000,
                "board clock: VCO (HSE/PLLM x PLLN) must be 100..432 MHz (RM0090 §7.3.2 PLLN)");
  static_assert(c.pllp == 2 || c.pllp == 4 || c.pllp == 6 || c.pllp == 8,
                "board clock: PLLP must be 2, 4, 6 or 8 (RM0090 §7.3.2)");
  static_assert(sysclk_hz(c) <= 168000000,
                "board clock: SYSCLK (VCO/PLLP) must be at most 168 MHz (DS8626 §5.3.1)");
  static_assert(c.pllq >= 2 && c.pllq <= 15, "board clock: PLLQ must be 2..15 (RM0090 §7.3.2)");
  static_assert(pll48_hz(c) * c.pllq == vco_hz(c) && pll48_hz(c) == 48000000,
                "board clock: USB needs exactly 48 MHz from VCO/PLLQ (RM0090 §7.3.2 PLLQ)");
  static_assert(hpre_bits(c.ahb_div) != 0xFF && ppre_bits(c.apb1_div) != 0xFF &&
                    ppre_bits(c.apb2_div) != 0xFF,
                "board clock: AHB prescaler must be 1..512, APB prescalers 1, 2, 4, 8 or 16 "
                "(RM0090 §7.3.3)");
  static_assert(apb1_hz(c) <= 42000000,
                "board clock: APB1 must be at most 42 MHz: raise apb1_div (DS8626 §5.3.1)");
  static_assert(apb2_hz(c) <= 84000000,
                "board clock: APB2 must be at most 84 MHz: raise apb2_div (DS8626 §5.3.1)");
  // What the firmware derives from the clocks: 1 us timer counts for the servo pulses, an
  // exact CAN bit time and the USART's baud divider.
  static_assert(apb1_timer_hz(c) % 1000000 == 0,
                "board clock: APB1 timer clock must be a whole number of MHz (1 us servo counts)");
  static_assert(!B.can.wired || can_timing(apb1_hz(c), B.can.bitrate).ok,
                "board clock: no exact CAN bit time (8..16 tq) from APB1 at that bit rate");
  static_assert(c.hse_hz >= 4000000 && c.hse_hz <= 26000000,
                "board clock: HSE crystal must be 4..26 MHz (DS8626, HSE oscillator characteristics)");
  // Pins.
  static_assert(servos_ok(B), "board pins: a servo's pin does not carry that timer channel "
                              "(DS8626 table 9)");
  static_assert(servo_afs_ok(B), "board pins: servo AF must be 1 for TIM2, 2 for TIM3..TIM5");
  static_assert(servo_channels_distinct(B), "board pins: two servos on one timer channel");
  static_assert(!B.serial.wired || (uart_pin_ok(B.serial.uart, true, B.serial.tx) &&
                                    uart_pin_ok(B.serial.uart, false, B.serial.rx)),
                "board pins: serial TX/RX pins do not carry that USART (DS8626 table 9)");
  static_assert(!B.serial.wired || B.serial.af == uart_af(B.serial.uart),
                "board pins: serial AF must be 7 for USART1..3, 8 for USART6");
  static_assert(!B.can.wired || (can1_pin_ok(false, B.can.rx) && can1_pin_ok(true, B.can.tx) &&
                                 B.can.af == 9),
                "board pins: CAN RX/TX pins do not carry CAN1 on AF9 (DS8626 table 9)");
  static_assert(B.serial.wired || B.can.wired, "board links: no link wired");
  static_assert(loadcell_ok(B), "board pins: every load-cell axis needs an SCK and a DOUT pin");
  static_assert(B.estop.pin.present(), "board pins: the e-stop needs a pin");
  static_assert(used_pins(B).count == pin_uses(B), "board pins: a pin is used twice");
  static_assert(B.flash_tool_count >= 1 && B.flash_tool_count <= 3,
                "board flashing: name 1..3 flash tools");
  static constexpr bool ok = true;
};

}  // namespace orni::mcu::boards
