// Start-up of the Orni rig firmware on the STM32F405: the vector table (RM0090 §12.2 table 61)
// and Reset_Handler, which copies .data from flash, zeroes .bss, enables the FPU (the image is
// built with -mfloat-abi=hard, so any FPU instruction before this would fault), runs static
// constructors (there should be none; the hook costs a few bytes) and calls main.
#include <cstdint>

#include "firmware/mcu/stm32f405.hpp"

extern "C" {
// from the linker script (stm32f405.ld)
extern std::uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern void (*__init_array_start[])();
extern void (*__init_array_end[])();

int main();

[[noreturn]] void Reset_Handler();
void Default_Handler();
void NMI_Handler() __attribute__((weak, alias("Default_Handler")));
void HardFault_Handler();
void MemManage_Handler() __attribute__((weak, alias("HardFault_Handler")));
void BusFault_Handler() __attribute__((weak, alias("HardFault_Handler")));
void UsageFault_Handler() __attribute__((weak, alias("HardFault_Handler")));
void SVC_Handler() __attribute__((weak, alias("Default_Handler")));
void DebugMon_Handler() __attribute__((weak, alias("Default_Handler")));
void PendSV_Handler() __attribute__((weak, alias("Default_Handler")));
void SysTick_Handler() __attribute__((weak, alias("Default_Handler")));
void CAN1_RX0_IRQHandler() __attribute__((weak, alias("Default_Handler")));
void USART1_IRQHandler() __attribute__((weak, alias("Default_Handler")));
}

namespace {

// One vector-table slot: the initial stack pointer or a handler. A union, so that the table is
// constant-initialised (no reinterpret_cast, which would make it dynamic initialisation).
union Vector {
  void (*handler)();
  const std::uint32_t* sp;
};

constexpr unsigned kCoreVectors = 16;

}  // namespace

// Placed at 0x08000000 by the linker script (.isr_vector); scripts/build_mcu.sh checks it.
extern "C" __attribute__((section(".isr_vector"), used))
const Vector g_vectors[kCoreVectors + orni::mcu::kIrqCount] = {
    {.sp = &_estack},
    {.handler = Reset_Handler},
    {.handler = NMI_Handler},
    {.handler = HardFault_Handler},
    {.handler = MemManage_Handler},
    {.handler = BusFault_Handler},
    {.handler = UsageFault_Handler},
    {.handler = nullptr},
    {.handler = nullptr},
    {.handler = nullptr},
    {.handler = nullptr},
    {.handler = SVC_Handler},
    {.handler = DebugMon_Handler},
    {.handler = nullptr},
    {.handler = PendSV_Handler},
    {.handler = SysTick_Handler},
    // IRQ 0..19: WWDG .. CAN1_TX
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler},
    // IRQ 20: CAN1_RX0
    {.handler = CAN1_RX0_IRQHandler},
    // IRQ 21..36: CAN1_RX1 .. SPI2
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler},
    // IRQ 37: USART1
    {.handler = USART1_IRQHandler},
    // IRQ 38..81: USART2 .. FPU
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler}, {.handler = Default_Handler},
    {.handler = Default_Handler}, {.handler = Default_Handler},
};

extern "C" [[noreturn]] void Reset_Handler() {
  // .data: initial values from flash; .bss: zero. Word loops, no library calls before .data.
  const std::uint32_t* src = &_sidata;
  for (std::uint32_t* dst = &_sdata; dst < &_edata;) *dst++ = *src++;
  for (std::uint32_t* dst = &_sbss; dst < &_ebss;) *dst++ = 0;

  // FPU: CP10 and CP11 full access (PM0214 §4.6.1), then barriers before any FP instruction.
  orni::mcu::set_bits(orni::mcu::scb::CPACR, orni::mcu::scb::CPACR_FPU_FULL);
  __asm volatile("dsb\n isb" ::: "memory");

  for (auto* f = __init_array_start; f < __init_array_end; ++f) (*f)();

  main();
  for (;;) orni::mcu::wait_for_interrupt();
}

// Anything unexpected: cut the servo pulses (compare 0 on TIM3 CH1..3) and stop here. A hobby
// servo without pulses goes limp, which is the safe state of this rig.
extern "C" void HardFault_Handler() {
  orni::mcu::irq_disable();
  for (std::uint32_t ch = 0; ch < 3; ++ch) orni::mcu::reg(orni::mcu::tim3::CCR1 + 4 * ch) = 0;
  for (;;) {
  }
}

extern "C" void Default_Handler() { HardFault_Handler(); }
