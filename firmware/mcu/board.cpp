// The Orni rig board on an STM32F405, register-level. See board.hpp for pins and links.
//
// Shared state between ISRs and the main loop is in single-producer/single-consumer rings with
// volatile indices; the one read-modify-write both sides do (USART1 CR1.TXEIE) happens with
// interrupts masked. Nothing here has a constructor: all state is constant-initialised .bss.
// Received serial bytes are decoded into frames in the USART interrupt itself, so that both
// links hand the main loop frames through a FrameRing (firmware/frame_ring.hpp), whose full
// ring never drops an e-stop, a stop or a disarm.
#include "firmware/mcu/board.hpp"

#include "firmware/frame_ring.hpp"
#include "firmware/mcu/stm32f405.hpp"
#include "protocols/framing.hpp"

namespace orni::mcu {
namespace {

// Bounded waits for RCC ready bits: on silicon HSE starts in ~2 ms and the PLL in ~0.1 ms;
// 200000 polls at 16 MHz HSI are well over 25 ms. QEMU never sets them (issue 8).
constexpr std::uint32_t kReadyPolls = 200000;

bool wait_set(std::uint32_t addr, std::uint32_t mask, std::uint32_t want) {
  for (std::uint32_t i = 0; i < kReadyPolls; ++i)
    if ((reg(addr) & mask) == want) return true;
  return false;
}

Clocks g_clocks{};
volatile std::uint32_t g_ms = 0;
std::uint32_t g_ticks_per_us = 16;
std::uint32_t g_systick_load = 15999;

// ---- clock tree (RM0090 §6 clocks, §7.3 RCC registers) ---------------------------------------

void clock_init() {
  Clocks& c = g_clocks;
  if (reg(rcc::CR) == 0) {
    // At reset HSION and HSIRDY read 1 on silicon (RM0090 §7.3.1 reset value 0x0000 XX83);
    // all-zero is QEMU's dummy RCC. Its CPU and SysTick clock is a fixed 168 MHz.
    c = Clocks{ClockSource::emulated, 168000000, 42000000, 84000000, 84000000, true, false};
    return;
  }
  c = Clocks{ClockSource::hsi, 16000000, 16000000, 16000000, 16000000, true, false};

  // Voltage scale 1 for 168 MHz (§5.4.1).
  set_bits(rcc::APB1ENR, rcc::APB1ENR_PWREN);
  set_bits(pwr::CR, pwr::CR_VOS);

  set_bits(rcc::CR, rcc::CR_HSEON);
  if (!wait_set(rcc::CR, rcc::CR_HSERDY, rcc::CR_HSERDY)) {
    clear_bits(rcc::CR, rcc::CR_HSEON);
    return;  // stay on HSI 16 MHz
  }
  // PLL: 8 MHz / M 8 = 1 MHz, x N 336 = 336 MHz VCO, / P 2 = 168 MHz SYSCLK, / Q 7 = 48 MHz.
  clear_bits(rcc::CR, rcc::CR_PLLON);
  reg(rcc::PLLCFGR) = (8u << rcc::PLLCFGR_PLLM_Pos) | (336u << rcc::PLLCFGR_PLLN_Pos) |
                      (0u << rcc::PLLCFGR_PLLP_Pos) | rcc::PLLCFGR_PLLSRC_HSE |
                      (7u << rcc::PLLCFGR_PLLQ_Pos);
  set_bits(rcc::CR, rcc::CR_PLLON);
  if (!wait_set(rcc::CR, rcc::CR_PLLRDY, rcc::CR_PLLRDY)) {
    clear_bits(rcc::CR, rcc::CR_PLLON | rcc::CR_HSEON);
    return;
  }
  // Flash wait states before the clock goes up (§3.5.1), then AHB /1, APB1 /4 (42 MHz),
  // APB2 /2 (84 MHz), then switch.
  reg(flash::ACR) = flash::ACR_LATENCY_5WS | flash::ACR_PRFTEN | flash::ACR_ICEN | flash::ACR_DCEN;
  read_back(flash::ACR);
  modify(rcc::CFGR, rcc::CFGR_HPRE_Msk | rcc::CFGR_PPRE1_Msk | rcc::CFGR_PPRE2_Msk,
         rcc::CFGR_PPRE1_DIV4 | rcc::CFGR_PPRE2_DIV2);
  modify(rcc::CFGR, rcc::CFGR_SW_Msk, rcc::CFGR_SW_PLL);
  if (!wait_set(rcc::CFGR, rcc::CFGR_SWS_Msk, rcc::CFGR_SWS_PLL)) {
    modify(rcc::CFGR, rcc::CFGR_SW_Msk | rcc::CFGR_PPRE1_Msk | rcc::CFGR_PPRE2_Msk,
           rcc::CFGR_SW_HSI);
    clear_bits(rcc::CR, rcc::CR_PLLON | rcc::CR_HSEON);
    return;
  }
  c = Clocks{ClockSource::hse_pll, 168000000, 42000000, 84000000, 84000000, true, false};
}

void systick_init() {
  g_ticks_per_us = g_clocks.sysclk_hz / 1000000u;
  g_systick_load = g_clocks.sysclk_hz / 1000u - 1u;
  reg(systick::LOAD) = g_systick_load;
  reg(systick::VAL) = 0;
  reg(systick::CTRL) = systick::CTRL_CLKSOURCE_CPU | systick::CTRL_TICKINT | systick::CTRL_ENABLE;
}

// ---- DWT cycle counter: the time base of the short bit-bang delays ---------------------------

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

// ---- GPIO (RM0090 §8) -----------------------------------------------------------------------

void pin_mode(std::uint32_t port, unsigned pin, std::uint32_t mode) {
  modify(port + gpio::MODER, 3u << (2 * pin), mode << (2 * pin));
}
void pin_af(std::uint32_t port, unsigned pin, std::uint32_t af) {
  const std::uint32_t addr = port + (pin < 8 ? gpio::AFRL : gpio::AFRH);
  modify(addr, 0xFu << (4 * (pin % 8)), af << (4 * (pin % 8)));
  modify(port + gpio::OSPEEDR, 3u << (2 * pin), 2u << (2 * pin));  // fast
  pin_mode(port, pin, gpio::kModeAf);
}
void pin_pullup(std::uint32_t port, unsigned pin) {
  modify(port + gpio::PUPDR, 3u << (2 * pin), gpio::kPullUp << (2 * pin));
}

// Servo pins PA6, PA7, PB0 (TIM3 CH1..3); serial PA9/PA10; CAN PB8/PB9; load cell PC0..PC3;
// e-stop PC13.
constexpr std::uint32_t kLcPort = gpio::kPortC;
constexpr unsigned kLcSck = 0;
constexpr unsigned kLcDout[3] = {1, 2, 3};
constexpr std::uint32_t kEstopPort = gpio::kPortC;
constexpr unsigned kEstopPin = 13;

void gpio_init() {
  set_bits(rcc::AHB1ENR, rcc::AHB1ENR_GPIOAEN | rcc::AHB1ENR_GPIOBEN | rcc::AHB1ENR_GPIOCEN);
  read_back(rcc::AHB1ENR);  // RM0090 §7.3: a read-back delays the first access after enable
  pin_af(gpio::kPortA, 6, gpio::kAfTim3);
  pin_af(gpio::kPortA, 7, gpio::kAfTim3);
  pin_af(gpio::kPortB, 0, gpio::kAfTim3);
  // QEMU's GPIO is a dummy that reads 0: then the e-stop line would read "pressed" forever and
  // the load-cell lines "ready, all zeros". Detect it by reading MODER back.
  g_clocks.gpio_present =
      ((reg(gpio::kPortA + gpio::MODER) >> (2 * 6)) & 3u) == gpio::kModeAf;

  pin_mode(kLcPort, kLcSck, gpio::kModeOutput);
  reg(kLcPort + gpio::BSRR) = 1u << (kLcSck + 16);  // SCK low: HX711 powered up
  for (unsigned p : kLcDout) {
    pin_mode(kLcPort, p, gpio::kModeInput);
    pin_pullup(kLcPort, p);
  }
  pin_mode(kEstopPort, kEstopPin, gpio::kModeInput);
  pin_pullup(kEstopPort, kEstopPin);
}

// ---- TIM3 servo PWM (RM0090 §18.3.9 PWM mode) -------------------------------------------------

constexpr std::uint32_t kServoPeriodUs = 20000;  // 50 Hz

void pwm_init() {
  set_bits(rcc::APB1ENR, rcc::APB1ENR_TIM3EN);
  read_back(rcc::APB1ENR);
  reg(tim3::CR1) = 0;
  reg(tim3::PSC) = g_clocks.apb1_timer_hz / 1000000u - 1u;  // 1 MHz count: 1 us per count
  reg(tim3::ARR) = kServoPeriodUs - 1u;
  reg(tim3::CCMR1) = tim3::CCMR_OC1M_PWM1 | tim3::CCMR_OC1PE | tim3::CCMR_OC2M_PWM1 |
                     tim3::CCMR_OC2PE;
  reg(tim3::CCMR2) = tim3::CCMR_OC1M_PWM1 | tim3::CCMR_OC1PE;  // CH3 uses the CH1 layout
  for (std::uint32_t ch = 0; ch < 3; ++ch) reg(tim3::CCR1 + 4 * ch) = 0;  // no pulse
  reg(tim3::CCER) = tim3::CCER_CC1E | tim3::CCER_CC2E | tim3::CCER_CC3E;
  reg(tim3::CR1) = tim3::CR1_ARPE;
  reg(tim3::EGR) = tim3::EGR_UG;  // load PSC/ARR/CCR preloads
  reg(tim3::CR1) = tim3::CR1_ARPE | tim3::CR1_CEN;
}

// ---- USART1 (RM0090 §30) ----------------------------------------------------------------------

constexpr std::uint32_t kBaud = 1000000;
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
  set_bits(rcc::APB2ENR, rcc::APB2ENR_USART1EN);
  read_back(rcc::APB2ENR);
  pin_af(gpio::kPortA, 9, gpio::kAfUsart1);
  pin_af(gpio::kPortA, 10, gpio::kAfUsart1);
  pin_pullup(gpio::kPortA, 10);
  reg(usart1::CR1) = 0;
  reg(usart1::CR2) = 0;  // 1 stop bit
  reg(usart1::CR3) = 0;  // no flow control, no DMA
  // Oversampling 16: BRR = f_APB2 / baud (§30.3.4): 84 MHz -> 84 = 5.25 exact, 16 MHz -> 16.
  reg(usart1::BRR) = (g_clocks.apb2_hz + kBaud / 2) / kBaud;
  nvic::set_priority(kIrqUsart1, 1);
  nvic::enable(kIrqUsart1);
  reg(usart1::CR1) = usart1::CR1_UE | usart1::CR1_TE | usart1::CR1_RE | usart1::CR1_RXNEIE;
}

// Moves one queued TX byte to DR if the USART can take it. Call with interrupts masked or from
// the ISR (the only two consumers of g_tx).
bool tx_pump_one() {
  const std::uint32_t tail = g_tx.tail;
  if (tail == g_tx.head) return false;
  if ((reg(usart1::SR) & usart1::SR_TXE) == 0) return false;
  reg(usart1::DR) = g_tx.buf[tail];
  g_tx.tail = (tail + 1) & (kRingSize - 1);
  return true;
}

// ---- bxCAN1 (RM0090 §32) ----------------------------------------------------------------------

fw::FrameRing<16> g_can_rx{};
std::uint32_t g_can_tx_dropped = 0;

void can_init() {
  set_bits(rcc::APB1ENR, rcc::APB1ENR_CAN1EN);
  read_back(rcc::APB1ENR);
  pin_af(gpio::kPortB, 8, gpio::kAfCan1);
  pin_af(gpio::kPortB, 9, gpio::kAfCan1);
  pin_pullup(gpio::kPortB, 8);
  // Leave sleep, request initialisation; wait (bounded: QEMU's CAN is a dummy) for INAK.
  modify(can1::MCR, can1::MCR_SLEEP, can1::MCR_INRQ);
  if (!wait_set(can1::MSR, can1::MSR_INAK, can1::MSR_INAK)) return;
  reg(can1::MCR) = can1::MCR_INRQ | can1::MCR_ABOM | can1::MCR_TXFP;
  // 1 Mbit/s from APB1 42 MHz: prescaler 3 -> 14 MHz tq clock, 14 tq per bit:
  // sync 1 + TS1 11 + TS2 2, sample point 85.7 %, SJW 1 (§32.7.7; fields hold value - 1).
  // HSI fallback (APB1 16 MHz): prescaler 1, 16 tq: 1 + 13 + 2, sample point 87.5 %.
  const bool fast = g_clocks.apb1_hz == 42000000u;
  const std::uint32_t brp = fast ? 2u : 0u, ts1 = fast ? 10u : 12u, ts2 = 1u;
  reg(can1::BTR) = (brp << can1::BTR_BRP_Pos) | (ts1 << can1::BTR_TS1_Pos) |
                   (ts2 << can1::BTR_TS2_Pos) | (0u << can1::BTR_SJW_Pos);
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

extern "C" void USART1_IRQHandler() {
  const std::uint32_t sr = reg(usart1::SR);
  if ((sr & (usart1::SR_RXNE | usart1::SR_ORE)) != 0) {
    // Reading DR after SR clears RXNE and ORE (§30.6.1).
    const auto byte = static_cast<std::uint8_t>(reg(usart1::DR));
    if ((sr & usart1::SR_ORE) != 0) g_rx_overruns = g_rx_overruns + 1;
    const proto::FeedResult r = g_rx_decoder.feed(byte);
    if (r.status == proto::FeedStatus::frame) g_rx.push(r.frame);
  }
  if ((reg(usart1::CR1) & usart1::CR1_TXEIE) != 0 && (sr & usart1::SR_TXE) != 0) {
    if (!tx_pump_one()) clear_bits(usart1::CR1, usart1::CR1_TXEIE);
  }
}

extern "C" void CAN1_RX0_IRQHandler() {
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
  reg(tim3::CCR1 + 4 * static_cast<std::uint32_t>(channel)) = ccr;  // preloaded: next period
}

namespace {
// HX711 timing (Avia HX711 datasheet, "Serial Interface", timing table): DOUT falling to the
// first SCK rise T1 >= 0.1 us; SCK high T3 >= 0.2 us and <= 50 us (held high for more than
// 60 us the HX711 powers down); SCK low T4 >= 0.2 us, no maximum; DOUT valid T2 <= 0.1 us after
// a rising edge. 0.5 us each way: 2.5 times the minimum, for the edges of a low-speed output.
constexpr std::uint32_t kSckHighNs = 500;
constexpr std::uint32_t kSckLowNs = 500;
}  // namespace

bool loadcell_read(std::int32_t counts[3]) {
  if (!g_clocks.gpio_present) {
    // Dummy GPIO (QEMU): DOUT would read low, i.e. "ready, all zeros", on every call. Say so
    // explicitly: an emulated amplifier at zero force, one sample per call (per tick).
    counts[0] = counts[1] = counts[2] = 0;
    return true;
  }
  const std::uint32_t idr = reg(kLcPort + gpio::IDR);
  for (unsigned p : kLcDout)
    if ((idr & (1u << p)) != 0) return false;  // DOUT high: conversion not ready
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
    reg(kLcPort + gpio::BSRR) = 1u << kLcSck;
    delay_cycles(high);
    const std::uint32_t in = reg(kLcPort + gpio::IDR);
    reg(kLcPort + gpio::BSRR) = 1u << (kLcSck + 16);
    irq_enable();
    if (bit < 24)
      for (unsigned a = 0; a < 3; ++a) raw[a] = (raw[a] << 1) | ((in >> kLcDout[a]) & 1u);
  }
  for (unsigned a = 0; a < 3; ++a) {
    // two's complement 24-bit -> int32
    const std::uint32_t v = (raw[a] ^ 0x800000u) - 0x800000u;
    counts[a] = static_cast<std::int32_t>(v);
  }
  return true;
}

bool estop_pressed() {
  if (!g_clocks.gpio_present) return false;  // dummy GPIO (QEMU): no e-stop wired
  return (reg(kEstopPort + gpio::IDR) & (1u << kEstopPin)) == 0;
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
  set_bits(usart1::CR1, usart1::CR1_TXEIE);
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
std::uint32_t rx_lost() { return g_rx_overruns + g_rx.lost() + g_can_rx.lost(); }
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
