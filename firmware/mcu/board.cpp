// The Orni rig board on an STM32F405, register-level, for the board of board_select.hpp. See
// board.hpp for what it does and boards/*.hpp for each board's pins and clocks.
//
// Shared state between ISRs and the main loop is in single-producer/single-consumer rings with
// volatile indices; the one read-modify-write both sides do (the link USART's CR1.TXEIE)
// happens with interrupts masked. Nothing here has a constructor: all state is
// constant-initialised .bss. Received serial bytes are decoded into frames in the USART
// interrupt itself, so that both links hand the main loop frames through a FrameRing
// (firmware/frame_ring.hpp), whose full ring never drops an e-stop, a stop or a disarm.
#include "firmware/mcu/board.hpp"

#include <cstddef>

#include "firmware/frame_ring.hpp"
#include "firmware/mcu/clock_measure.hpp"
#include "firmware/mcu/stm32f405.hpp"
#include "protocols/framing.hpp"

namespace orni::mcu {
namespace {

namespace bd = boards;
constexpr const bd::Clock& kClk = kBoard.clock;

static_assert(!ORNI_MCU_LINK_SERIAL || kBoard.serial.tx.present(),
              "ORNI_MCU_LINK_SERIAL=1 on a board whose table has no serial pins");
static_assert(!ORNI_MCU_LINK_CAN || kBoard.can.rx.present(),
              "ORNI_MCU_LINK_CAN=1 on a board whose table has no CAN pins");

// Bounded waits for RCC ready bits: on silicon HSE starts in ~2 ms and the PLL in ~0.1 ms;
// 200000 polls at 16 MHz HSI are well over 25 ms. QEMU never sets them (issue 8).
constexpr std::uint32_t kReadyPolls = 200000;

bool wait_set(std::uint32_t addr, std::uint32_t mask, std::uint32_t want) {
  for (std::uint32_t i = 0; i < kReadyPolls; ++i)
    if ((reg(addr) & mask) == want) return true;
  return false;
}

Clocks g_clocks{};
// Zero-initialised (.bss): not checked until clock_init says otherwise. Its layout is pinned:
// firmware/mcu/qemu_smoke.py --expect-clock reads it from RAM through QEMU's monitor.
ClockVerdict g_verdict{false, {fw::ClockSource::unknown, 0, 0, false}, 0};
static_assert(offsetof(ClockVerdict, checked) == 0 && offsetof(ClockVerdict, check) == 4 &&
              offsetof(fw::ClockCheck, source) == 0 && offsetof(fw::ClockCheck, expected_hz) == 4 &&
              offsetof(fw::ClockCheck, measured_hz) == 8 && offsetof(fw::ClockCheck, ok) == 12 &&
              offsetof(ClockVerdict, hse_measured_hz) == 20 && sizeof(ClockVerdict) == 24);
volatile std::uint32_t g_ms = 0;
std::uint32_t g_ticks_per_us = 16;
std::uint32_t g_systick_load = 15999;

// ---- pins (RM0090 §8) -------------------------------------------------------------------------

constexpr std::uint32_t port_of(bd::Pin p) { return gpio::port_base(static_cast<unsigned>(p.port)); }
constexpr std::uint32_t bit_of(bd::Pin p) { return 1u << p.pin; }

// GPIOxEN bits of every port the board uses.
constexpr std::uint32_t used_ports_mask() {
  const bd::PinList l = bd::used_pins(kBoard);
  std::uint32_t m = 0;
  for (int i = 0; i < l.count; ++i) m |= 1u << static_cast<unsigned>(l.pins[i].port);
  return m;
}

void pin_mode(bd::Pin p, std::uint32_t mode) {
  modify(port_of(p) + gpio::MODER, 3u << (2 * p.pin), mode << (2 * p.pin));
}
void pin_af(bd::Pin p, std::uint32_t af) {
  const std::uint32_t addr = port_of(p) + (p.pin < 8 ? gpio::AFRL : gpio::AFRH);
  modify(addr, 0xFu << (4 * (p.pin % 8)), af << (4 * (p.pin % 8)));
  modify(port_of(p) + gpio::OSPEEDR, 3u << (2 * p.pin), 2u << (2 * p.pin));  // fast
  pin_mode(p, gpio::kModeAf);
}
void pin_pull(bd::Pin p, std::uint32_t pull) {
  modify(port_of(p) + gpio::PUPDR, 3u << (2 * p.pin), pull << (2 * p.pin));
}
void pin_write(bd::Pin p, bool high) {
  reg(port_of(p) + gpio::BSRR) = high ? bit_of(p) : bit_of(p) << 16;
}
bool pin_read(bd::Pin p) { return (reg(port_of(p) + gpio::IDR) & bit_of(p)) != 0; }

// ---- clock check: HSE against HSI, before the PLL ---------------------------------------------
//
// At boot the core runs on HSI (16 MHz, factory-trimmed) and APB2 is undivided, so TIM11 counts
// HSI cycles. TIM11_OR.TI1_RMP = 10 connects its CH1 input to HSE_RTC = HSE / RTCPRE (RM0090
// §7.3.3 RCC_CFGR, §19.5 TIM11_OR); input capture with the /8 prescaler latches the counter on
// every 8th rising edge. The counting itself is clock_measure.hpp (host-tested).
namespace cm = clock_measure;

struct Tim11 {
  static bool captured() { return (reg(tim11::kBase + tim::SR) & tim::SR_CC1IF) != 0; }
  static std::uint32_t capture() { return reg(tim11::kBase + tim::CCR1); }
  static bool overcaptured() { return (reg(tim11::kBase + tim::SR) & tim::SR_CC1OF) != 0; }
  // SR bits are rc_w0: writing 1 leaves a bit alone, so this clears CC1OF only.
  static void clear_overcapture() { reg(tim11::kBase + tim::SR) = ~tim::SR_CC1OF; }
};

// HSE in kHz as measured against HSI; 0 when no measurement could be made.
std::uint32_t measure_hse_khz() {
  const std::uint32_t t = tim11::kBase;
  modify(rcc::CFGR, rcc::CFGR_RTCPRE_Msk, cm::kRtcPre << rcc::CFGR_RTCPRE_Pos);
  set_bits(rcc::APB2ENR, rcc::APB2ENR_TIM11EN);
  read_back(rcc::APB2ENR);
  reg(tim11::OR) = tim11::OR_TI1_RMP_HSE_RTC;
  reg(t + tim::PSC) = 0;
  reg(t + tim::ARR) = 0xFFFF;
  reg(t + tim::CCMR1) = tim::CCMR1_CC1S_TI1 | tim::CCMR1_IC1PSC_DIV8;
  reg(t + tim::CCER) = 1u;  // CC1E, rising edge
  reg(t + tim::EGR) = 1u;   // UG: load PSC
  reg(t + tim::SR) = 0;     // counter stopped: nothing to lose
  reg(t + tim::CR1) = 1u;   // CEN
  Tim11 timer;
  const std::uint32_t khz = cm::hse_khz(timer);
  reg(t + tim::CR1) = 0;
  reg(t + tim::CCER) = 0;
  reg(tim11::OR) = 0;
  clear_bits(rcc::APB2ENR, rcc::APB2ENR_TIM11EN);
  modify(rcc::CFGR, rcc::CFGR_RTCPRE_Msk, 0);
  return khz;
}
static_assert(cm::kHsiKhz * 1000 == bd::kHsiHz);

// The SYSCLK the board's PLL gives from a crystal of `hse_khz`.
constexpr std::uint32_t sysclk_from_hse_khz(std::uint32_t hse_khz) {
  return hse_khz * kClk.plln / kClk.pllm / kClk.pllp * 1000u;
}
static_assert(sysclk_from_hse_khz(kClk.hse_hz / 1000) == bd::sysclk_hz(kClk));

constexpr bool hse_matches(std::uint32_t hse_khz) {
  return cm::matches(hse_khz, kClk.hse_hz / 1000, kClockTolerancePercent);
}
// The case of issue 19: a 12 MHz crystal on a board defined for 8 MHz, and the reverse.
static_assert(kClk.hse_hz != 8000000 || !hse_matches(12000));
static_assert(kClk.hse_hz != 12000000 || !hse_matches(8000));
static_assert(hse_matches(kClk.hse_hz / 1000) && hse_matches(kClk.hse_hz / 1000 * 104 / 100));

void verdict(bool ok, ClockSource running, std::uint32_t measured_sysclk_hz) {
  g_verdict.checked = true;
  g_verdict.check.expected_hz = bd::sysclk_hz(kClk);
  g_verdict.check.measured_hz = measured_sysclk_hz;
  g_verdict.check.ok = ok;
  g_verdict.check.source =
      running == ClockSource::hse_pll ? fw::ClockSource::hse_pll
      : running == ClockSource::hsi   ? fw::ClockSource::hsi
                                      : fw::ClockSource::unknown;
}

// ---- clock tree (RM0090 §7.2 clocks, §7.3 RCC registers) ---------------------------------------

constexpr Clocks kHsiClocks{ClockSource::hsi, bd::kHsiHz, bd::kHsiHz, bd::kHsiHz, bd::kHsiHz, true,
                            false};
constexpr Clocks kPllClocks{ClockSource::hse_pll, bd::sysclk_hz(kClk), bd::apb1_hz(kClk),
                            bd::apb2_hz(kClk),    bd::apb1_timer_hz(kClk), true, false};

// PLL from HSE with the board's factors, flash wait states, bus prescalers, switch. False (and
// back on HSI) when the PLL does not lock or the switch does not happen.
bool start_pll() {
  clear_bits(rcc::CR, rcc::CR_PLLON);
  reg(rcc::PLLCFGR) = (kClk.pllm << rcc::PLLCFGR_PLLM_Pos) | (kClk.plln << rcc::PLLCFGR_PLLN_Pos) |
                      ((kClk.pllp / 2 - 1) << rcc::PLLCFGR_PLLP_Pos) | rcc::PLLCFGR_PLLSRC_HSE |
                      (kClk.pllq << rcc::PLLCFGR_PLLQ_Pos);
  set_bits(rcc::CR, rcc::CR_PLLON);
  if (!wait_set(rcc::CR, rcc::CR_PLLRDY, rcc::CR_PLLRDY)) {
    clear_bits(rcc::CR, rcc::CR_PLLON | rcc::CR_HSEON);
    return false;
  }
  // Flash wait states before the clock goes up (§3.5.1), then the bus prescalers, then switch.
  reg(flash::ACR) = bd::flash_wait_states(bd::ahb_hz(kClk)) | flash::ACR_PRFTEN | flash::ACR_ICEN |
                    flash::ACR_DCEN;
  read_back(flash::ACR);
  modify(rcc::CFGR, rcc::CFGR_HPRE_Msk | rcc::CFGR_PPRE1_Msk | rcc::CFGR_PPRE2_Msk,
         (bd::hpre_bits(kClk.ahb_div) << rcc::CFGR_HPRE_Pos) |
             (bd::ppre_bits(kClk.apb1_div) << rcc::CFGR_PPRE1_Pos) |
             (bd::ppre_bits(kClk.apb2_div) << rcc::CFGR_PPRE2_Pos));
  modify(rcc::CFGR, rcc::CFGR_SW_Msk, rcc::CFGR_SW_PLL);
  if (!wait_set(rcc::CFGR, rcc::CFGR_SWS_Msk, rcc::CFGR_SWS_PLL)) {
    modify(rcc::CFGR, rcc::CFGR_SW_Msk | rcc::CFGR_HPRE_Msk | rcc::CFGR_PPRE1_Msk | rcc::CFGR_PPRE2_Msk,
           rcc::CFGR_SW_HSI);
    clear_bits(rcc::CR, rcc::CR_PLLON | rcc::CR_HSEON);
    return false;
  }
  return true;
}

void clock_init() {
  Clocks& c = g_clocks;
  if (reg(rcc::CR) == 0) {
    // At reset HSION and HSIRDY read 1 on silicon (RM0090 §7.3.1 reset value 0x0000 XX83);
    // all-zero is QEMU's dummy RCC. Its CPU and SysTick clock is a fixed 168 MHz. The emulated
    // board says so in its table (nothing checked); any other board's image in an emulator is
    // not the board it was built for, and the check fails.
    c = Clocks{ClockSource::emulated, 168000000, bd::apb1_hz(kClk), bd::apb2_hz(kClk),
               bd::apb1_timer_hz(kClk), true, false};
    if (kBoard.clock_check != bd::ClockCheckMethod::none_emulated) verdict(false, c.source, 0);
    return;
  }
  c = kHsiClocks;

  // Voltage scale 1 for 168 MHz (§5.4.1).
  set_bits(rcc::APB1ENR, rcc::APB1ENR_PWREN);
  set_bits(pwr::CR, pwr::CR_VOS);

  set_bits(rcc::CR, rcc::CR_HSEON);
  if (!wait_set(rcc::CR, rcc::CR_HSERDY, rcc::CR_HSERDY)) {
    clear_bits(rcc::CR, rcc::CR_HSEON);
    verdict(false, ClockSource::hsi, 0);  // no crystal: stay on HSI 16 MHz
    return;
  }
  const std::uint32_t hse_khz = measure_hse_khz();
  g_verdict.hse_measured_hz = hse_khz * 1000u;
  if (!hse_matches(hse_khz)) {
    // Not the board's crystal: the PLL factors would put the VCO or SYSCLK out of range (12 MHz
    // on an 8 MHz definition: VCO 504 MHz, SYSCLK 252). Stay on HSI; the core refuses to arm.
    clear_bits(rcc::CR, rcc::CR_HSEON);
    verdict(false, ClockSource::hsi, sysclk_from_hse_khz(hse_khz));
    return;
  }
  if (!start_pll()) {
    verdict(false, ClockSource::hsi, bd::kHsiHz);
    return;
  }
  c = kPllClocks;
  verdict(true, ClockSource::hse_pll, sysclk_from_hse_khz(hse_khz));
}

void systick_init() {
  g_ticks_per_us = g_clocks.sysclk_hz / 1000000u;
  g_systick_load = g_clocks.sysclk_hz / 1000u - 1u;
  reg(systick::LOAD) = g_systick_load;
  reg(systick::VAL) = 0;
  reg(systick::CTRL) = systick::CTRL_CLKSOURCE_CPU | systick::CTRL_TICKINT | systick::CTRL_ENABLE;
}

// ---- DWT cycle counter: the time base of the short bit-bang delays and of step timing --------

void cycle_counter_init() {
  set_bits(dwt::DEMCR, dwt::DEMCR_TRCENA);
  reg(dwt::CYCCNT) = 0;
  set_bits(dwt::CTRL, dwt::CTRL_CYCCNTENA);
}

// Busy-waits at least `cycles` core clock cycles: until CYCCNT has advanced that far. Bounded
// should the counter not run (a DWT without CYCCNT, or an emulator's that reads 0): then it
// ends after `cycles` passes of the loop, each of which takes more than one cycle (a load from
// the PPB, a compare and a branch), so the wait is still at least that long.
void delay_cycles(std::uint32_t cycles) {
  const std::uint32_t start = reg(dwt::CYCCNT);
  for (std::uint32_t i = 0; i < cycles; ++i) {
    if (reg(dwt::CYCCNT) - start >= cycles) return;
  }
}

// Core clock cycles in at least `ns` nanoseconds.
std::uint32_t cycles_of_ns(std::uint32_t ns) { return (g_ticks_per_us * ns + 999u) / 1000u; }

// ---- GPIO ------------------------------------------------------------------------------------

void gpio_init() {
  set_bits(rcc::AHB1ENR, used_ports_mask());
  read_back(rcc::AHB1ENR);  // RM0090 §7.3: a read-back delays the first access after enable
  for (const bd::Servo& s : kBoard.servos) pin_af(s.pin, s.af);
  // QEMU's GPIO is a dummy that reads 0: then the load-cell lines would read "ready, all
  // zeros". Detect it by reading MODER back (the first servo pin was just set to AF).
  const bd::Pin probe = kBoard.servos[0].pin;
  g_clocks.gpio_present = ((reg(port_of(probe) + gpio::MODER) >> (2 * probe.pin)) & 3u) == gpio::kModeAf;

  for (const bd::LoadCellAxis& a : kBoard.loadcell) {
    pin_mode(a.sck, gpio::kModeOutput);
    pin_write(a.sck, false);  // SCK low: HX711 powered up
    pin_mode(a.dout, gpio::kModeInput);
    pin_pull(a.dout, gpio::kPullUp);
  }
  // E-stop: an NC contact; the pull goes towards "open circuit", so a cut wire reads as stop.
  pin_mode(kBoard.estop.pin, gpio::kModeInput);
  pin_pull(kBoard.estop.pin, kBoard.estop.wiring == bd::EstopWiring::nc_to_ground_pullup
                                 ? gpio::kPullUp
                                 : gpio::kPullDown);
  if constexpr (kBoard.led.pin.present()) {
    pin_write(kBoard.led.pin, !kBoard.led.active_high);  // off
    pin_mode(kBoard.led.pin, gpio::kModeOutput);
  }
}

// ---- servo PWM on TIM2..TIM5 (RM0090 §18.3.9 PWM mode) ----------------------------------------

constexpr std::uint32_t kServoPeriodUs = 20000;  // 50 Hz

constexpr std::uint32_t timer_base(bd::Timer t) { return tim::base(static_cast<unsigned>(t)); }
constexpr std::uint32_t ccr_of(const bd::Servo& s) {
  return timer_base(s.timer) + tim::CCR1 + 4u * (s.channel - 1u);
}
// The timers the servos use, as APB1ENR bits (TIMxEN = bit x - 2).
constexpr std::uint32_t servo_timers_mask() {
  std::uint32_t m = 0;
  for (const bd::Servo& s : kBoard.servos) m |= 1u << (static_cast<unsigned>(s.timer) - 2u);
  return m;
}

void timer_pwm_init(bd::Timer t) {
  const std::uint32_t b = timer_base(t);
  reg(b + tim::CR1) = 0;
  reg(b + tim::PSC) = g_clocks.apb1_timer_hz / 1000000u - 1u;  // 1 MHz count: 1 us per count
  reg(b + tim::ARR) = kServoPeriodUs - 1u;
  std::uint32_t ccmr1 = 0, ccmr2 = 0, ccer = 0;
  for (const bd::Servo& s : kBoard.servos) {
    if (s.timer != t) continue;
    // OCxM = 110 (PWM mode 1) and OCxPE, 8 bits per channel within CCMR1 (1, 2) / CCMR2 (3, 4)
    const std::uint32_t oc = (tim3::CCMR_OC1M_PWM1 | tim3::CCMR_OC1PE) << (8u * ((s.channel - 1u) % 2u));
    (s.channel <= 2 ? ccmr1 : ccmr2) |= oc;
    ccer |= 1u << (4u * (s.channel - 1u));  // CCxE
    reg(ccr_of(s)) = 0;                     // no pulse
  }
  reg(b + tim::CCMR1) = ccmr1;
  reg(b + tim::CCMR2) = ccmr2;
  reg(b + tim::CCER) = ccer;
  reg(b + tim::CR1) = tim3::CR1_ARPE;
  reg(b + tim::EGR) = tim3::EGR_UG;  // load PSC/ARR/CCR preloads
  reg(b + tim::CR1) = tim3::CR1_ARPE | tim3::CR1_CEN;
}

void pwm_init() {
  set_bits(rcc::APB1ENR, servo_timers_mask());
  read_back(rcc::APB1ENR);
  for (unsigned n = 2; n <= 5; ++n)
    if ((servo_timers_mask() & (1u << (n - 2))) != 0) timer_pwm_init(static_cast<bd::Timer>(n));
}

// ---- the link USART (RM0090 §30) --------------------------------------------------------------

struct UartInfo {
  std::uint32_t base;
  bool apb2;            // on APB2 (USART1, 6) or APB1 (USART2, 3)
  std::uint32_t enable;  // its bit in APB2ENR / APB1ENR
  unsigned irq;
};
constexpr UartInfo uart_info(bd::Uart u) {
  switch (u) {
    case bd::Uart::usart1: return {0x40011000, true, rcc::APB2ENR_USART1EN, uart_irq(u)};
    case bd::Uart::usart2: return {0x40004400, false, rcc::APB1ENR_USART2EN, uart_irq(u)};
    case bd::Uart::usart3: return {0x40004800, false, rcc::APB1ENR_USART3EN, uart_irq(u)};
    case bd::Uart::usart6: return {0x40011400, true, rcc::APB2ENR_USART6EN, uart_irq(u)};
  }
  return {0, false, 0, 0};
}
constexpr UartInfo kUart = uart_info(kBoard.serial.uart);
constexpr std::uint32_t U_SR = kUart.base + usart::SR, U_DR = kUart.base + usart::DR,
                        U_BRR = kUart.base + usart::BRR, U_CR1 = kUart.base + usart::CR1,
                        U_CR2 = kUart.base + usart::CR2, U_CR3 = kUart.base + usart::CR3;
static_assert(kUart.base != 0);

constexpr std::uint32_t kBaud = 1000000;
// Oversampling 16 needs BRR >= 16 (USARTDIV >= 1): the bus clock at least 16 x the baud rate.
static_assert((kUart.apb2 ? bd::apb2_hz(kClk) : bd::apb1_hz(kClk)) >= 16 * kBaud);
constexpr std::uint32_t kRingSize = 256;  // power of two
static_assert((kRingSize & (kRingSize - 1)) == 0);

struct ByteRing {
  std::uint8_t buf[kRingSize];
  volatile std::uint32_t head;  // written by the producer
  volatile std::uint32_t tail;  // written by the consumer
};
ByteRing g_tx{};
// Received: frames decoded by the USART interrupt (a frame is 4..14 bytes on the wire, so 32
// frames hold more than the 256 bytes the byte ring used to).
proto::PacketDecoder g_rx_decoder{};
fw::FrameRing<32> g_rx{};
volatile std::uint32_t g_rx_overruns = 0;  // bytes the USART lost (ORE)
std::uint32_t g_tx_dropped = 0;

void usart_init() {
  const std::uint32_t enr = kUart.apb2 ? rcc::APB2ENR : rcc::APB1ENR;
  set_bits(enr, kUart.enable);
  read_back(enr);
  pin_af(kBoard.serial.tx, kBoard.serial.af);
  pin_af(kBoard.serial.rx, kBoard.serial.af);
  pin_pull(kBoard.serial.rx, gpio::kPullUp);
  reg(U_CR1) = 0;
  reg(U_CR2) = 0;  // 1 stop bit
  reg(U_CR3) = 0;  // no flow control, no DMA
  // Oversampling 16: BRR = f_APB / baud (§30.3.4): 84 MHz -> 84 = 5.25 exact, 42 MHz -> 42 =
  // 2.625 exact, 16 MHz -> 16.
  const std::uint32_t apb = kUart.apb2 ? g_clocks.apb2_hz : g_clocks.apb1_hz;
  reg(U_BRR) = (apb + kBaud / 2) / kBaud;
  nvic::set_priority(kUart.irq, 1);
  nvic::enable(kUart.irq);
  reg(U_CR1) = usart1::CR1_UE | usart1::CR1_TE | usart1::CR1_RE | usart1::CR1_RXNEIE;
}

// Moves one queued TX byte to DR if the USART can take it. Call with interrupts masked or from
// the ISR (the only two consumers of g_tx).
bool tx_pump_one() {
  const std::uint32_t tail = g_tx.tail;
  if (tail == g_tx.head) return false;
  if ((reg(U_SR) & usart1::SR_TXE) == 0) return false;
  reg(U_DR) = g_tx.buf[tail];
  g_tx.tail = (tail + 1) & (kRingSize - 1);
  return true;
}

// ---- bxCAN1 (RM0090 §32) ----------------------------------------------------------------------

fw::FrameRing<16> g_can_rx{};
std::uint32_t g_can_tx_dropped = 0;
volatile std::uint32_t g_can_fifo_overruns = 0;  // FOVR0: a frame came with FIFO0 full

constexpr bd::CanTiming kCanFast = bd::can_timing(bd::apb1_hz(kClk), kBoard.can.bitrate);
constexpr bd::CanTiming kCanHsi = bd::can_timing(bd::kHsiHz, kBoard.can.bitrate);
static_assert(!ORNI_MCU_LINK_CAN || (kCanFast.ok && kCanHsi.ok),
              "no exact CAN bit time from APB1 (board clock) or HSI");

void can_init() {
  set_bits(rcc::APB1ENR, rcc::APB1ENR_CAN1EN);
  read_back(rcc::APB1ENR);
  pin_af(kBoard.can.rx, kBoard.can.af);
  pin_af(kBoard.can.tx, kBoard.can.af);
  pin_pull(kBoard.can.rx, gpio::kPullUp);
  // Leave sleep, request initialisation; wait (bounded: QEMU's CAN is a dummy) for INAK.
  modify(can1::MCR, can1::MCR_SLEEP, can1::MCR_INRQ);
  if (!wait_set(can1::MSR, can1::MSR_INAK, can1::MSR_INAK)) return;
  reg(can1::MCR) = can1::MCR_INRQ | can1::MCR_ABOM | can1::MCR_TXFP;
  // Bit time from the APB1 clock in use (boards/board_table.hpp can_timing): at 42 MHz and
  // 1 Mbit/s prescaler 3, 14 tq: sync 1 + TS1 11 + TS2 2, sample point 85.7 %; on the HSI
  // fallback (16 MHz) prescaler 1, 16 tq: 1 + 13 + 2, 87.5 %. SJW 1; fields hold value - 1.
  const bd::CanTiming& tm = g_clocks.apb1_hz == bd::apb1_hz(kClk) ? kCanFast : kCanHsi;
  reg(can1::BTR) = ((tm.brp - 1) << can1::BTR_BRP_Pos) | ((tm.ts1 - 1) << can1::BTR_TS1_Pos) |
                   ((tm.ts2 - 1) << can1::BTR_TS2_Pos) | (0u << can1::BTR_SJW_Pos);
  // Filter bank 0: 32-bit mask mode, mask 0 (accept all), to FIFO0 (§32.7.4).
  set_bits(can1::FMR, can1::FMR_FINIT);
  clear_bits(can1::FA1R, 1u);
  clear_bits(can1::FM1R, 1u);
  set_bits(can1::FS1R, 1u);
  clear_bits(can1::FFA1R, 1u);
  reg(can1::F0R1) = 0;
  reg(can1::F0R2) = 0;
  set_bits(can1::FA1R, 1u);
  clear_bits(can1::FMR, can1::FMR_FINIT);
  reg(can1::IER) = can1::IER_FMPIE0;
  nvic::set_priority(kIrqCan1Rx0, 1);
  nvic::enable(kIrqCan1Rx0);
  clear_bits(can1::MCR, can1::MCR_INRQ);
  g_clocks.can_ready = wait_set(can1::MSR, can1::MSR_INAK, 0);
}

}  // namespace

// ---- ISRs ---------------------------------------------------------------------------------

extern "C" void SysTick_Handler() { g_ms = g_ms + 1; }

extern "C" void LinkUart_IRQHandler() {
  const std::uint32_t sr = reg(U_SR);
  if ((sr & (usart1::SR_RXNE | usart1::SR_ORE)) != 0) {
    // Reading DR after SR clears RXNE and ORE (§30.6.1).
    const auto byte = static_cast<std::uint8_t>(reg(U_DR));
    if ((sr & usart1::SR_ORE) != 0) g_rx_overruns = g_rx_overruns + 1;
    proto::feed_bytes(
        g_rx_decoder, &byte, 1, [](const proto::Frame& f) { g_rx.push(f); },
        [](proto::DecodeError) {});  // a refused packet: the decoder counts it
  }
  if ((reg(U_CR1) & usart1::CR1_TXEIE) != 0 && (sr & usart1::SR_TXE) != 0) {
    if (!tx_pump_one()) clear_bits(U_CR1, usart1::CR1_TXEIE);
  }
}

extern "C" void CAN1_RX0_IRQHandler() {
  if ((reg(can1::RF0R) & can1::RF0R_FOVR0) != 0) {
    g_can_fifo_overruns = g_can_fifo_overruns + 1;
    reg(can1::RF0R) = can1::RF0R_FOVR0;  // rc_w1
  }
  while ((reg(can1::RF0R) & can1::RF0R_FMP0_Msk) != 0) {
    const std::uint32_t ir = reg(can1::RI0R);
    const std::uint32_t dt = reg(can1::RDT0R);
    const std::uint32_t lo = reg(can1::RDL0R);
    const std::uint32_t hi = reg(can1::RDH0R);
    reg(can1::RF0R) = can1::RF0R_RFOM0;  // release the mailbox
    if ((ir & (can1::IR_IDE | can1::IR_RTR)) != 0) continue;  // 11-bit data frames only
    proto::Frame f;
    f.id = static_cast<std::uint16_t>(ir >> can1::IR_STID_Pos);
    const std::uint32_t dlc = dt & 0xFu;
    f.dlc = static_cast<std::uint8_t>(dlc > 8 ? 8 : dlc);
    for (unsigned i = 0; i < 4; ++i) {
      f.data[i] = static_cast<std::uint8_t>(lo >> (8 * i));
      f.data[4 + i] = static_cast<std::uint8_t>(hi >> (8 * i));
    }
    g_can_rx.push(f);
  }
}

// ---- public API ---------------------------------------------------------------------------

void board_init() {
  clock_init();
  systick_init();
  cycle_counter_init();
  gpio_init();
  pwm_init();
  if (ORNI_MCU_LINK_SERIAL) usart_init();
  if (ORNI_MCU_LINK_CAN) can_init();
  irq_enable();
}

const Clocks& clocks() { return g_clocks; }
const ClockVerdict& clock_verdict() { return g_verdict; }
std::uint32_t cycles() { return reg(dwt::CYCCNT); }

void led_update(std::uint32_t ms) {
  if constexpr (kBoard.led.pin.present()) {
    const bool failed = g_verdict.checked && !g_verdict.check.ok;
    const bool lit = !failed || (ms / 250u) % 2u == 0;  // 2 Hz blink after a failed check
    pin_write(kBoard.led.pin, lit == kBoard.led.active_high);
  } else {
    (void)ms;
  }
}

std::uint32_t millis() { return g_ms; }

std::uint32_t micros() {
  // SysTick counts down from LOAD to 0 once per ms. Re-read until no tick interrupt came in
  // between (main loop only: interrupts enabled, so a pending tick is taken at once).
  std::uint32_t ms, val;
  do {
    ms = g_ms;
    val = reg(systick::VAL);
  } while (ms != g_ms);
  return ms * 1000u + (g_systick_load - val) / g_ticks_per_us;
}

void servo_set_pulse_us(int channel, std::uint16_t pulse_us) {
  if (channel < 0 || channel > 2) return;
  // PWM mode 1: output high while CNT < CCR, so CCR = pulse width in us; 0 holds it low.
  std::uint32_t ccr = pulse_us;
  if (ccr >= kServoPeriodUs) ccr = kServoPeriodUs - 1;
  reg(ccr_of(kBoard.servos[channel])) = ccr;  // preloaded: next period
}

void servo_all_off() {
  for (const bd::Servo& s : kBoard.servos) reg(ccr_of(s)) = 0;
}

namespace {
// HX711 timing (Avia HX711 datasheet, "Serial Interface", timing table): DOUT falling to the
// first SCK rise T1 >= 0.1 us; SCK high T3 >= 0.2 us and <= 50 us (held high for more than
// 60 us the HX711 powers down); SCK low T4 >= 0.2 us, no maximum; DOUT valid T2 <= 0.1 us after
// a rising edge. 0.5 us each way: 2.5 times the minimum, for the edges of a low-speed output.
constexpr std::uint32_t kSckHighNs = 500;
constexpr std::uint32_t kSckLowNs = 500;

constexpr const bd::LoadCellAxis (&kLc)[3] = kBoard.loadcell;
constexpr bool kLcSharedSck = kLc[0].sck == kLc[1].sck && kLc[1].sck == kLc[2].sck;
constexpr bool kLcDoutOnePort =
    kLc[0].dout.port == kLc[1].dout.port && kLc[1].dout.port == kLc[2].dout.port;

// Every load-cell clock line high or low (one store when the three share it).
inline void lc_sck(bool high) {
  if constexpr (kLcSharedSck) {
    pin_write(kLc[0].sck, high);
  } else {
    for (const bd::LoadCellAxis& a : kLc) pin_write(a.sck, high);
  }
}
// The three DOUT levels as bits 0 (x), 1 (y), 2 (z); one load when they share a port.
inline std::uint32_t lc_douts() {
  if constexpr (kLcDoutOnePort) {
    const std::uint32_t idr = reg(port_of(kLc[0].dout) + gpio::IDR);
    return ((idr >> kLc[0].dout.pin) & 1u) | (((idr >> kLc[1].dout.pin) & 1u) << 1) |
           (((idr >> kLc[2].dout.pin) & 1u) << 2);
  } else {
    return (pin_read(kLc[0].dout) ? 1u : 0u) | (pin_read(kLc[1].dout) ? 2u : 0u) |
           (pin_read(kLc[2].dout) ? 4u : 0u);
  }
}
}  // namespace

bool loadcell_read(std::int32_t counts[3]) {
  if (!g_clocks.gpio_present) {
    // Dummy GPIO (QEMU): DOUT would read low, i.e. "ready, all zeros", on every call. Say so
    // explicitly: an emulated amplifier at zero force, one sample per call (per tick).
    counts[0] = counts[1] = counts[2] = 0;
    return true;
  }
  if (lc_douts() != 0) return false;  // a DOUT high: that conversion is not ready
  const std::uint32_t high = cycles_of_ns(kSckHighNs);
  const std::uint32_t low = cycles_of_ns(kSckLowNs);
  std::uint32_t raw[3] = {0, 0, 0};
  // 24 data bits MSB first, then one more pulse selecting channel A gain 128 for the next
  // conversion. Only the high half of each pulse has a maximum (T3), so only it is masked: an
  // interrupt there could hold SCK high past 60 us. The low half (T1 before the first pulse, T4
  // between pulses) may stretch, and the serial ISR runs in it: interrupts are off for about
  // 0.65 us at a time, not for the whole read (25 pulses, some 33 us at 168 MHz plus the
  // interrupts served).
  for (int bit = 0; bit < 25; ++bit) {
    delay_cycles(low);
    irq_disable();
    lc_sck(true);
    delay_cycles(high);
    const std::uint32_t in = lc_douts();
    lc_sck(false);
    irq_enable();
    if (bit < 24)
      for (unsigned a = 0; a < 3; ++a) raw[a] = (raw[a] << 1) | ((in >> a) & 1u);
  }
  for (unsigned a = 0; a < 3; ++a) {
    // two's complement 24-bit -> int32
    const std::uint32_t v = (raw[a] ^ 0x800000u) - 0x800000u;
    counts[a] = static_cast<std::int32_t>(v);
  }
  return true;
}

bool estop_open() {
  // The same read on silicon and in QEMU, whose dummy GPIO reads 0: with the NC-to-GND wiring
  // that is a closed circuit, "run" (boards/emulated.hpp).
  return bd::estop_demanded(kBoard.estop.wiring, pin_read(kBoard.estop.pin));
}

bool serial_read(proto::Frame& f) { return g_rx.pop(f); }

bool serial_send(const proto::Frame& f) {
  std::uint8_t packet[proto::kMaxPacket];
  const std::size_t n = proto::encode_packet(f, packet, sizeof packet);
  return n != 0 && serial_send_bytes(packet, n);
}

bool serial_send_bytes(const std::uint8_t* packet, std::size_t n) {
  if (!ORNI_MCU_LINK_SERIAL) return false;
  const std::uint32_t head = g_tx.head;
  const std::uint32_t used = (head - g_tx.tail) & (kRingSize - 1);
  if (kRingSize - 1 - used < n) {
    ++g_tx_dropped;
    return false;
  }
  std::uint32_t h = head;
  for (std::size_t i = 0; i < n; ++i) {
    g_tx.buf[h] = packet[i];
    h = (h + 1) & (kRingSize - 1);
  }
  g_tx.head = h;
  irq_disable();
  tx_pump_one();
  set_bits(U_CR1, usart1::CR1_TXEIE);
  irq_enable();
  return true;
}

void serial_poll_tx() {
  // Where TXE interrupts do not come (QEMU's USART model sets TXE synchronously but may not
  // raise the interrupt for it), the main loop empties the ring itself.
  irq_disable();
  while (tx_pump_one()) {
  }
  irq_enable();
}

std::uint32_t serial_rx_overruns() { return g_rx_overruns; }
std::uint32_t serial_lost() { return g_rx_overruns + g_rx.lost(); }
std::uint32_t can_lost() { return g_can_fifo_overruns + g_can_rx.lost(); }
std::uint32_t rx_lost() { return serial_lost() + can_lost(); }
std::uint32_t serial_tx_dropped() { return g_tx_dropped; }

bool can_read(proto::Frame& f) { return g_can_rx.pop(f); }

bool can_send(const proto::Frame& f) {
  if (!ORNI_MCU_LINK_CAN || !g_clocks.can_ready || f.id > 0x7FF || f.dlc > 8) return false;
  const std::uint32_t tsr = reg(can1::TSR);
  for (unsigned m = 0; m < 3; ++m) {
    if ((tsr & (can1::TSR_TME0 << m)) == 0) continue;
    std::uint32_t lo = 0, hi = 0;
    for (unsigned i = 0; i < 4; ++i) {
      lo |= static_cast<std::uint32_t>(f.data[i]) << (8 * i);
      hi |= static_cast<std::uint32_t>(f.data[4 + i]) << (8 * i);
    }
    reg(can1::TDTR(m)) = f.dlc;
    reg(can1::TDLR(m)) = lo;
    reg(can1::TDHR(m)) = hi;
    reg(can1::TIR(m)) = (static_cast<std::uint32_t>(f.id) << can1::IR_STID_Pos) | can1::TIR_TXRQ;
    return true;
  }
  ++g_can_tx_dropped;
  return false;
}

std::uint32_t can_tx_dropped() { return g_can_tx_dropped; }

bool rx_idle() {
  return g_rx.empty() && g_can_rx.empty() && g_tx.tail == g_tx.head;
}

}  // namespace orni::mcu
