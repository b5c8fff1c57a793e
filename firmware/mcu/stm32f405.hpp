// Minimal STM32F405 register definitions for the Orni rig MCU port: only the peripherals,
// registers and bits the port uses. Addresses and bit positions from ST RM0090 (Rev 19,
// "STM32F405/415, STM32F407/417, STM32F427/437 and STM32F429/439 reference manual") and, for
// the Cortex-M4 core registers, the ARMv7-M Architecture Reference Manual / PM0214.
//
// Access is through reg(addr) and the helpers below, never with compound assignment on a
// volatile lvalue (deprecated in C++20).
#pragma once

#include <cstdint>

namespace orni::mcu {

inline volatile std::uint32_t& reg(std::uint32_t addr) {
  return *reinterpret_cast<volatile std::uint32_t*>(addr);
}
// A read whose value is not needed (e.g. after a clock enable, RM0090 §7.3: delays the first
// access to the peripheral until its clock runs).
inline void read_back(std::uint32_t addr) {
  const std::uint32_t v = reg(addr);
  __asm volatile("" : : "r"(v));
}
inline void set_bits(std::uint32_t addr, std::uint32_t mask) { reg(addr) = reg(addr) | mask; }
inline void clear_bits(std::uint32_t addr, std::uint32_t mask) { reg(addr) = reg(addr) & ~mask; }
inline void modify(std::uint32_t addr, std::uint32_t clear, std::uint32_t set) {
  reg(addr) = (reg(addr) & ~clear) | set;
}

// ---- RCC: reset and clock control (RM0090 §7.3, base from §2.3 memory map table 10) ----------
namespace rcc {
inline constexpr std::uint32_t kBase = 0x40023800;
inline constexpr std::uint32_t CR = kBase + 0x00;       // §7.3.1
inline constexpr std::uint32_t PLLCFGR = kBase + 0x04;  // §7.3.2
inline constexpr std::uint32_t CFGR = kBase + 0x08;     // §7.3.3
inline constexpr std::uint32_t AHB1ENR = kBase + 0x30;  // §7.3.10
inline constexpr std::uint32_t APB1ENR = kBase + 0x40;  // §7.3.13
inline constexpr std::uint32_t APB2ENR = kBase + 0x44;  // §7.3.14
// CR bits (§7.3.1)
inline constexpr std::uint32_t CR_HSION = 1u << 0;
inline constexpr std::uint32_t CR_HSIRDY = 1u << 1;
inline constexpr std::uint32_t CR_HSEON = 1u << 16;
inline constexpr std::uint32_t CR_HSERDY = 1u << 17;
inline constexpr std::uint32_t CR_PLLON = 1u << 24;
inline constexpr std::uint32_t CR_PLLRDY = 1u << 25;
// PLLCFGR fields (§7.3.2): PLLM[5:0], PLLN[14:6], PLLP[17:16] (0 = /2), PLLSRC bit 22, PLLQ[27:24]
inline constexpr unsigned PLLCFGR_PLLM_Pos = 0;
inline constexpr unsigned PLLCFGR_PLLN_Pos = 6;
inline constexpr unsigned PLLCFGR_PLLP_Pos = 16;
inline constexpr std::uint32_t PLLCFGR_PLLSRC_HSE = 1u << 22;
inline constexpr unsigned PLLCFGR_PLLQ_Pos = 24;
// CFGR fields (§7.3.3): SW[1:0], SWS[3:2], HPRE[7:4], PPRE1[12:10], PPRE2[15:13]
inline constexpr std::uint32_t CFGR_SW_Msk = 3u << 0;
inline constexpr std::uint32_t CFGR_SW_HSI = 0u << 0;
inline constexpr std::uint32_t CFGR_SW_PLL = 2u << 0;
inline constexpr std::uint32_t CFGR_SWS_Msk = 3u << 2;
inline constexpr std::uint32_t CFGR_SWS_PLL = 2u << 2;
inline constexpr std::uint32_t CFGR_HPRE_Msk = 0xFu << 4;   // 0xxx: AHB = SYSCLK
inline constexpr std::uint32_t CFGR_PPRE1_Msk = 7u << 10;
inline constexpr std::uint32_t CFGR_PPRE1_DIV4 = 5u << 10;  // 101: /4
inline constexpr std::uint32_t CFGR_PPRE2_Msk = 7u << 13;
inline constexpr std::uint32_t CFGR_PPRE2_DIV2 = 4u << 13;  // 100: /2
inline constexpr unsigned CFGR_HPRE_Pos = 4, CFGR_PPRE1_Pos = 10, CFGR_PPRE2_Pos = 13;
// RTCPRE[20:16]: HSE division factor for HSE_RTC, 2..31 (0 and 1: no clock)
inline constexpr unsigned CFGR_RTCPRE_Pos = 16;
inline constexpr std::uint32_t CFGR_RTCPRE_Msk = 0x1Fu << 16;
// AHB1ENR (§7.3.10)
inline constexpr std::uint32_t AHB1ENR_GPIOAEN = 1u << 0;
inline constexpr std::uint32_t AHB1ENR_GPIOBEN = 1u << 1;
inline constexpr std::uint32_t AHB1ENR_GPIOCEN = 1u << 2;  // GPIOxEN = bit x (A = 0 .. I = 8)
// APB1ENR (§7.3.13)
inline constexpr std::uint32_t APB1ENR_TIM2EN = 1u << 0;  // TIM2..TIM5: bits 0..3
inline constexpr std::uint32_t APB1ENR_TIM3EN = 1u << 1;
inline constexpr std::uint32_t APB1ENR_USART2EN = 1u << 17;
inline constexpr std::uint32_t APB1ENR_USART3EN = 1u << 18;
inline constexpr std::uint32_t APB1ENR_CAN1EN = 1u << 25;
inline constexpr std::uint32_t APB1ENR_PWREN = 1u << 28;
// APB2ENR (§7.3.14)
inline constexpr std::uint32_t APB2ENR_USART1EN = 1u << 4;
inline constexpr std::uint32_t APB2ENR_USART6EN = 1u << 5;
inline constexpr std::uint32_t APB2ENR_TIM11EN = 1u << 18;
}  // namespace rcc

// ---- PWR: power control (RM0090 §5.4.1) -------------------------------------------------------
namespace pwr {
inline constexpr std::uint32_t CR = 0x40007000;
inline constexpr std::uint32_t CR_VOS = 1u << 14;  // regulator scale 1 (needed for 168 MHz)
}  // namespace pwr

// ---- FLASH interface (RM0090 §3.9.1 FLASH_ACR; wait states §3.5.1 table 10) ------------------
namespace flash {
inline constexpr std::uint32_t ACR = 0x40023C00;
inline constexpr std::uint32_t ACR_LATENCY_Msk = 7u << 0;
inline constexpr std::uint32_t ACR_LATENCY_5WS = 5u << 0;  // 150..168 MHz at 2.7..3.6 V
inline constexpr std::uint32_t ACR_PRFTEN = 1u << 8;
inline constexpr std::uint32_t ACR_ICEN = 1u << 9;
inline constexpr std::uint32_t ACR_DCEN = 1u << 10;
inline constexpr std::uint32_t ACR_DCRST = 1u << 12;
// Programming and erase (RM0090 §3.6, registers §3.9.2..3.9.7)
inline constexpr std::uint32_t KEYR = 0x40023C04;
inline constexpr std::uint32_t SR = 0x40023C0C;
inline constexpr std::uint32_t CR = 0x40023C10;
inline constexpr std::uint32_t KEY1 = 0x45670123, KEY2 = 0xCDEF89AB;  // §3.5.2 unlocking
inline constexpr std::uint32_t SR_EOP = 1u << 0, SR_OPERR = 1u << 1, SR_WRPERR = 1u << 4,
                               SR_PGAERR = 1u << 5, SR_PGPERR = 1u << 6, SR_PGSERR = 1u << 7,
                               SR_BSY = 1u << 16;
inline constexpr std::uint32_t CR_PG = 1u << 0, CR_SER = 1u << 1, CR_SNB_Pos = 3,
                               CR_SNB_Msk = 0xFu << 3, CR_PSIZE_Msk = 3u << 8,
                               CR_PSIZE_X32 = 2u << 8, CR_STRT = 1u << 16, CR_LOCK = 1u << 31;
}  // namespace flash

// ---- GPIO (RM0090 §8.4; port bases §2.3 table 10, stride 0x400) ------------------------------
namespace gpio {
inline constexpr std::uint32_t kPortA = 0x40020000;
inline constexpr std::uint32_t kPortB = 0x40020400;
inline constexpr std::uint32_t kPortC = 0x40020800;
inline constexpr std::uint32_t port_base(unsigned index) { return kPortA + 0x400u * index; }
inline constexpr std::uint32_t MODER = 0x00;    // §8.4.1: 2 bits/pin, 00 in, 01 out, 10 AF
inline constexpr std::uint32_t OTYPER = 0x04;   // §8.4.2
inline constexpr std::uint32_t OSPEEDR = 0x08;  // §8.4.3: 2 bits/pin
inline constexpr std::uint32_t PUPDR = 0x0C;    // §8.4.4: 2 bits/pin, 01 pull-up
inline constexpr std::uint32_t IDR = 0x10;      // §8.4.5
inline constexpr std::uint32_t ODR = 0x14;      // §8.4.6
inline constexpr std::uint32_t BSRR = 0x18;     // §8.4.7: set bit n, reset bit n+16
inline constexpr std::uint32_t AFRL = 0x20;     // §8.4.9: 4 bits/pin, pins 0..7
inline constexpr std::uint32_t AFRH = 0x24;     // §8.4.10: pins 8..15
inline constexpr std::uint32_t kModeInput = 0, kModeOutput = 1, kModeAf = 2;
inline constexpr std::uint32_t kPullUp = 1, kPullDown = 2;
// Alternate functions (datasheet DS8626 table 9): AF2 TIM3, AF7 USART1, AF9 CAN1
inline constexpr std::uint32_t kAfTim3 = 2, kAfUsart1 = 7, kAfCan1 = 9;
}  // namespace gpio

// ---- TIM3 general-purpose timer (RM0090 §18.4; base §2.3 table 10) ---------------------------
namespace tim3 {
inline constexpr std::uint32_t kBase = 0x40000400;
inline constexpr std::uint32_t CR1 = kBase + 0x00;    // §18.4.1
inline constexpr std::uint32_t EGR = kBase + 0x14;    // §18.4.6
inline constexpr std::uint32_t CCMR1 = kBase + 0x18;  // §18.4.7
inline constexpr std::uint32_t CCMR2 = kBase + 0x1C;  // §18.4.8
inline constexpr std::uint32_t CCER = kBase + 0x20;   // §18.4.9
inline constexpr std::uint32_t PSC = kBase + 0x28;    // §18.4.11
inline constexpr std::uint32_t ARR = kBase + 0x2C;    // §18.4.12
inline constexpr std::uint32_t CCR1 = kBase + 0x34;   // §18.4.13..15 (CCR2 +4, CCR3 +8)
inline constexpr std::uint32_t CR1_CEN = 1u << 0;
inline constexpr std::uint32_t CR1_ARPE = 1u << 7;
inline constexpr std::uint32_t EGR_UG = 1u << 0;
// CCMRx output compare: OCxPE bit 3 (+8 for the second channel), OCxM[6:4] (+8), 110 = PWM 1
inline constexpr std::uint32_t CCMR_OC1PE = 1u << 3;
inline constexpr std::uint32_t CCMR_OC1M_PWM1 = 6u << 4;
inline constexpr std::uint32_t CCMR_OC2PE = 1u << 11;
inline constexpr std::uint32_t CCMR_OC2M_PWM1 = 6u << 12;
inline constexpr std::uint32_t CCER_CC1E = 1u << 0, CCER_CC2E = 1u << 4, CCER_CC3E = 1u << 8;
}  // namespace tim3

// ---- TIM2..TIM5 and TIM11 share this register layout (RM0090 §18.4, §19.5) -----------------
namespace tim {
inline constexpr std::uint32_t base(unsigned n) {  // TIM2..5 on APB1 (§2.3 table 10)
  return 0x40000000u + 0x400u * (n - 2);
}
inline constexpr std::uint32_t CR1 = 0x00, SR = 0x10, EGR = 0x14, CCMR1 = 0x18, CCMR2 = 0x1C,
                               CCER = 0x20, CNT = 0x24, PSC = 0x28, ARR = 0x2C, CCR1 = 0x34;
inline constexpr std::uint32_t SR_CC1IF = 1u << 1, SR_CC1OF = 1u << 9;
// CCMR1 input capture (RM0090 §19.5, TIMx_CCMR1): CC1S[1:0] 01 = IC1 on TI1; IC1PSC[3:2] 11 = every 8 events
inline constexpr std::uint32_t CCMR1_CC1S_TI1 = 1u << 0, CCMR1_IC1PSC_DIV8 = 3u << 2;
}  // namespace tim
// TIM11 (RM0090 §19.5; base §2.3 table 10): TIM11_OR, TI1_RMP[1:0] = 10 connects
// CH1's input to HSE_RTC, the HSE divided by RCC_CFGR.RTCPRE.
namespace tim11 {
inline constexpr std::uint32_t kBase = 0x40014800;
inline constexpr std::uint32_t OR = kBase + 0x50;
inline constexpr std::uint32_t OR_TI1_RMP_HSE_RTC = 2u << 0;
}  // namespace tim11

// ---- USART1 (RM0090 §30.6; base §2.3 table 10) -----------------------------------------------
namespace usart1 {
inline constexpr std::uint32_t kBase = 0x40011000;
inline constexpr std::uint32_t SR = kBase + 0x00;   // §30.6.1
inline constexpr std::uint32_t DR = kBase + 0x04;   // §30.6.2
inline constexpr std::uint32_t BRR = kBase + 0x08;  // §30.6.3
inline constexpr std::uint32_t CR1 = kBase + 0x0C;  // §30.6.4
inline constexpr std::uint32_t CR2 = kBase + 0x10;  // §30.6.5
inline constexpr std::uint32_t CR3 = kBase + 0x14;  // §30.6.6
inline constexpr std::uint32_t SR_ORE = 1u << 3;
inline constexpr std::uint32_t SR_RXNE = 1u << 5;
inline constexpr std::uint32_t SR_TXE = 1u << 7;
inline constexpr std::uint32_t CR1_RE = 1u << 2;
inline constexpr std::uint32_t CR1_TE = 1u << 3;
inline constexpr std::uint32_t CR1_RXNEIE = 1u << 5;
inline constexpr std::uint32_t CR1_TXEIE = 1u << 7;
inline constexpr std::uint32_t CR1_UE = 1u << 13;
}  // namespace usart1
// The other USARTs: same layout as USART1 (§30.6), bases from §2.3 table 10.
namespace usart {
inline constexpr std::uint32_t SR = 0x00, DR = 0x04, BRR = 0x08, CR1 = 0x0C, CR2 = 0x10,
                               CR3 = 0x14;
}  // namespace usart

// ---- bxCAN1 (RM0090 §32.9; base §2.3 table 10) -----------------------------------------------
namespace can1 {
inline constexpr std::uint32_t kBase = 0x40006400;
inline constexpr std::uint32_t MCR = kBase + 0x000;   // §32.9.2
inline constexpr std::uint32_t MSR = kBase + 0x004;   // §32.9.2
inline constexpr std::uint32_t TSR = kBase + 0x008;   // §32.9.2
inline constexpr std::uint32_t RF0R = kBase + 0x00C;  // §32.9.2
inline constexpr std::uint32_t IER = kBase + 0x014;   // §32.9.2
inline constexpr std::uint32_t BTR = kBase + 0x01C;   // §32.9.2
// mailboxes (§32.9.3): TX mailbox n at 0x180 + 0x10 n, RX FIFO0 at 0x1B0
inline constexpr std::uint32_t TIR(unsigned n) { return kBase + 0x180 + 0x10 * n; }
inline constexpr std::uint32_t TDTR(unsigned n) { return kBase + 0x184 + 0x10 * n; }
inline constexpr std::uint32_t TDLR(unsigned n) { return kBase + 0x188 + 0x10 * n; }
inline constexpr std::uint32_t TDHR(unsigned n) { return kBase + 0x18C + 0x10 * n; }
inline constexpr std::uint32_t RI0R = kBase + 0x1B0;
inline constexpr std::uint32_t RDT0R = kBase + 0x1B4;
inline constexpr std::uint32_t RDL0R = kBase + 0x1B8;
inline constexpr std::uint32_t RDH0R = kBase + 0x1BC;
// filters (§32.9.4)
inline constexpr std::uint32_t FMR = kBase + 0x200;
inline constexpr std::uint32_t FM1R = kBase + 0x204;
inline constexpr std::uint32_t FS1R = kBase + 0x20C;
inline constexpr std::uint32_t FFA1R = kBase + 0x214;
inline constexpr std::uint32_t FA1R = kBase + 0x21C;
inline constexpr std::uint32_t F0R1 = kBase + 0x240;
inline constexpr std::uint32_t F0R2 = kBase + 0x244;
inline constexpr std::uint32_t MCR_INRQ = 1u << 0;
inline constexpr std::uint32_t MCR_SLEEP = 1u << 1;
inline constexpr std::uint32_t MCR_TXFP = 1u << 2;  // transmit in request order
inline constexpr std::uint32_t MCR_ABOM = 1u << 6;  // automatic bus-off recovery
inline constexpr std::uint32_t MSR_INAK = 1u << 0;
inline constexpr std::uint32_t TSR_TME0 = 1u << 26;  // TME1 27, TME2 28
inline constexpr std::uint32_t RF0R_FMP0_Msk = 3u << 0;
inline constexpr std::uint32_t RF0R_FOVR0 = 1u << 4;  // FIFO 0 overrun (rc_w1)
inline constexpr std::uint32_t RF0R_RFOM0 = 1u << 5;
inline constexpr std::uint32_t IER_FMPIE0 = 1u << 1;
inline constexpr unsigned BTR_BRP_Pos = 0, BTR_TS1_Pos = 16, BTR_TS2_Pos = 20, BTR_SJW_Pos = 24;
inline constexpr std::uint32_t TIR_TXRQ = 1u << 0;
inline constexpr std::uint32_t IR_RTR = 1u << 1, IR_IDE = 1u << 2;
inline constexpr unsigned IR_STID_Pos = 21;
inline constexpr std::uint32_t FMR_FINIT = 1u << 0;
}  // namespace can1

// ---- Cortex-M4 core peripherals (ARMv7-M ARM §B3; PM0214 §4) ----------------------------------
namespace scb {
inline constexpr std::uint32_t CPACR = 0xE000ED88;  // PM0214 §4.6.1: CP10/CP11 full = bits 23:20
inline constexpr std::uint32_t CPACR_FPU_FULL = 0xFu << 20;
}  // namespace scb
namespace systick {
inline constexpr std::uint32_t CTRL = 0xE000E010;  // PM0214 §4.5
inline constexpr std::uint32_t LOAD = 0xE000E014;
inline constexpr std::uint32_t VAL = 0xE000E018;
inline constexpr std::uint32_t CTRL_ENABLE = 1u << 0, CTRL_TICKINT = 1u << 1,
                               CTRL_CLKSOURCE_CPU = 1u << 2;
}  // namespace systick
// DWT cycle counter (ARMv7-M ARM §C1.6 DEMCR, §C1.8 DWT): CYCCNT counts core clock cycles
// once DEMCR.TRCENA powers the DWT and DWT_CTRL.CYCCNTENA starts it; no debugger needed.
namespace dwt {
inline constexpr std::uint32_t DEMCR = 0xE000EDFC;  // in the SCS
inline constexpr std::uint32_t DEMCR_TRCENA = 1u << 24;
inline constexpr std::uint32_t CTRL = 0xE0001000;
inline constexpr std::uint32_t CYCCNT = 0xE0001004;
inline constexpr std::uint32_t CTRL_CYCCNTENA = 1u << 0;
}  // namespace dwt
namespace nvic {
inline constexpr std::uint32_t ISER0 = 0xE000E100;  // PM0214 §4.3.2, one bit per IRQ
inline constexpr std::uint32_t ICER0 = 0xE000E180;  // §4.3.3
inline constexpr std::uint32_t IPR0 = 0xE000E400;   // §4.3.7, one byte per IRQ (top 4 bits used)
inline void enable(unsigned irq) { reg(ISER0 + 4 * (irq / 32)) = 1u << (irq % 32); }
inline void set_priority(unsigned irq, std::uint8_t prio) {
  *reinterpret_cast<volatile std::uint8_t*>(IPR0 + irq) = static_cast<std::uint8_t>(prio << 4);
}
}  // namespace nvic

// IRQ numbers (RM0090 §12.2, table 61 vector table)
inline constexpr unsigned kIrqCan1Rx0 = 20;
inline constexpr unsigned kIrqTim3 = 29;
inline constexpr unsigned kIrqUsart1 = 37;
inline constexpr unsigned kIrqUsart2 = 38;
inline constexpr unsigned kIrqUsart3 = 39;
inline constexpr unsigned kIrqUsart6 = 71;
inline constexpr unsigned kIrqCount = 82;  // STM32F405: positions 0..81

inline void irq_disable() { __asm volatile("cpsid i" ::: "memory"); }
inline void irq_enable() { __asm volatile("cpsie i" ::: "memory"); }
inline void wait_for_interrupt() { __asm volatile("wfi" ::: "memory"); }
inline void nop() { __asm volatile("nop"); }

}  // namespace orni::mcu
