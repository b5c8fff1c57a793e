// Start-up of the Orni rig firmware on the STM32F405: the vector table (RM0090 §12.2 table 61)
// and Reset_Handler, which copies .data from flash, zeroes .bss, enables the FPU (the image is
// built with -mfloat-abi=hard, so any FPU instruction before this would fault), runs static
// constructors (there should be none; the hook costs a few bytes) and calls main.
#include <cstdint>

#include "firmware/mcu/board.hpp"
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
void LinkUart_IRQHandler() __attribute__((weak, alias("Default_Handler")));
}

namespace {

// One vector-table slot: the initial stack pointer or a handler. A union, so that the table is
// constant-initialised (no reinterpret_cast, which would make it dynamic initialisation).
union Vector {
  void (*handler)();
  const std::uint32_t* sp;
};

constexpr unsigned kCoreVectors = 16;

// The vector table, built at compile time: every IRQ goes to Default_Handler except SysTick,
// CAN1 RX0 and the board's link USART (its IRQ number from the board table, board.cpp).
struct VectorTable {
  Vector v[kCoreVectors + orni::mcu::kIrqCount];
};

constexpr VectorTable make_vectors() {
  VectorTable t{};
  for (auto& e : t.v) e.handler = Default_Handler;
  t.v[0].sp = &_estack;
  t.v[1].handler = Reset_Handler;
  t.v[2].handler = NMI_Handler;
  t.v[3].handler = HardFault_Handler;
  t.v[4].handler = MemManage_Handler;
  t.v[5].handler = BusFault_Handler;
  t.v[6].handler = UsageFault_Handler;
  constexpr unsigned kReserved[] = {7, 8, 9, 10, 13};
  for (unsigned i : kReserved) t.v[i].handler = nullptr;
  t.v[11].handler = SVC_Handler;
  t.v[12].handler = DebugMon_Handler;
  t.v[14].handler = PendSV_Handler;
  t.v[15].handler = SysTick_Handler;
  t.v[kCoreVectors + orni::mcu::kIrqCan1Rx0].handler = CAN1_RX0_IRQHandler;
  t.v[kCoreVectors + orni::mcu::kLinkUartIrq].handler = LinkUart_IRQHandler;
  return t;
}

// The board this image was built for, as a fixed record right after the vector table
// (stm32f405.ld: section .orni_board at 0x08000188, offset 392 of the .bin), so that
// scripts/flash_mcu.sh can refuse an image built for another board before writing anything:
// "ORNI-BOARD:" then the board's name, NUL-padded to 32 bytes.
struct BoardRecord {
  char text[32];
};
constexpr BoardRecord make_board_record() {
  BoardRecord r{};
  const char magic[] = "ORNI-BOARD:";
  unsigned n = 0;
  for (unsigned i = 0; magic[i] != 0; ++i) r.text[n++] = magic[i];
  for (const char* p = orni::mcu::kBoard.name; *p != 0 && n < sizeof r.text - 1; ++p) r.text[n++] = *p;
  return r;
}

}  // namespace

// Placed at 0x08000000 by the linker script (.isr_vector); scripts/build_mcu.sh checks it.
extern "C" __attribute__((section(".isr_vector"), used))
constinit const VectorTable g_vectors = make_vectors();

extern "C" __attribute__((section(".orni_board"), used))
constinit const BoardRecord g_orni_board = make_board_record();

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

// Anything unexpected: cut the servo pulses (compare 0 on every servo channel of the board) and
// stop here. A hobby servo without pulses goes limp, which is the safe state of this rig.
extern "C" void HardFault_Handler() {
  orni::mcu::irq_disable();
  orni::mcu::servo_all_off();
  for (;;) {
  }
}

extern "C" void Default_Handler() { HardFault_Handler(); }
