// The emulated board of CI: QEMU 7.2's `netduinoplus2` machine (an STM32F405RG), with the pin
// map the port began with. Booted by rig::QemuBoard for the conformance suite and by
// `orni rig-sim --firmware qemu`.
//
// What QEMU 7.2 emulates on this machine (`info mtree` in its monitor: the regions at prio
// -1000 are "unimplemented devices", which read 0 and drop writes): USART1..6, TIM2..5,
// ADC, SPI, SYSCFG, EXTI are emulated; RCC, PWR, FLASH interface, GPIOA..I, TIM1/8..14 (so
// TIM11), CAN1/2 and DMA are not. Hence:
// - clock: RCC reads all zeros, so no ready bit ever comes and the core clock is QEMU's fixed
//   168 MHz; TIM11 does not count, so HSE cannot be measured. clock_check is none_emulated:
//   Hal::clock_check reports "not checked" (returns false), never a pass.
// - e-stop: GPIO reads 0. With the NC wiring (pin low = circuit closed = run) the emulator
//   shows a closed circuit; no QEMU monitor or qtest command can make an unimplemented device
//   read anything else, so an open circuit cannot be produced here (firmware/mcu/README.md).
// - the 8 MHz HSE is what a silicon board with this map would need (e.g. a bare STM32F405RG
//   board with an 8 MHz crystal and an ST-LINK); the image then checks it like any other.
#pragma once

#include "firmware/mcu/boards/board_table.hpp"

namespace orni::mcu::boards {

inline constexpr Board emulated{
    .name = "emulated",
    .title = "QEMU netduinoplus2 (STM32F405RG), the CI board",
    .pinout_source = "the port's original map (firmware/mcu/README.md); QEMU 7.2 hw/arm/stm32f405_soc.c",
    // 8 MHz / 8 = 1 MHz, x 336 = 336 MHz VCO, / 2 = 168 MHz, / 7 = 48 MHz; APB1 42, APB2 84.
    .clock = {.hse_hz = 8000000, .pllm = 8, .plln = 336, .pllp = 2, .pllq = 7},
    .clock_check = ClockCheckMethod::none_emulated,
    .servos = {{Timer::tim3, 1, {Port::A, 6, "PA6"}, 2},
               {Timer::tim3, 2, {Port::A, 7, "PA7"}, 2},
               {Timer::tim3, 3, {Port::B, 0, "PB0"}, 2}},
    .serial = {.wired = true, .uart = Uart::usart1, .tx = {Port::A, 9, "PA9"},
               .rx = {Port::A, 10, "PA10"}, .af = 7},
    .can = {.wired = true, .rx = {Port::B, 8, "PB8"}, .tx = {Port::B, 9, "PB9"}, .af = 9},
    .loadcell = {{{Port::C, 0, "PC0"}, {Port::C, 1, "PC1"}},
                 {{Port::C, 0, "PC0"}, {Port::C, 2, "PC2"}},
                 {{Port::C, 0, "PC0"}, {Port::C, 3, "PC3"}}},
    .estop = {{Port::C, 13, "PC13"}, EstopWiring::nc_to_ground_pullup},
    .led = {kNoPin, true},
    .flash_tools = {FlashTool::st_flash, FlashTool::openocd},
    .flash_tool_count = 2,
};
static_assert(BoardRules<emulated>::ok);

}  // namespace orni::mcu::boards
