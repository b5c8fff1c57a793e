// Adafruit Feather STM32F405 Express (product 4382): STM32F405RG, 12 MHz HSE crystal, 32.768 kHz
// LSE, USB-C, ROM DFU bootloader (BOOT0 "B0" pin to 3.3 V, then reset), SWD pads underneath.
//
// Pin map from the board's own files:
// - Zephyr, boards/adafruit/feather_stm32f405/adafruit_feather_stm32f405.dts: clk_hse 12 MHz,
//   pll div-m 12, mul-n 336, div-p 2, div-q 7, AHB /1, APB1 /4, APB2 /2; console USART3 on
//   PB10 (TX) / PB11 (RX); user LED PC1 active high;
// - Zephyr, feather_connector.dtsi: A0 PA4, A1 PA5, A2 PA6, A3 PA7, A4 PC4, A5 PC5, SCK PB13,
//   MOSI PB15, MISO PB14, RX PB11, TX PB10, SDA PB7, SCL PB6, D5 PC7, D6 PC6, D9 PB8, D10 PB9,
//   D11 PC3, D12 PC2, D13 PC1;
// - MicroPython, ports/stm32/boards/ADAFRUIT_F405_EXPRESS/mpconfigboard.h: "HSE is 12MHz",
//   PLLM 12, PLLN 336, PLLP 2, PLLQ 7; UART3 TX B10 / RX B11; CAN1 TX B9 (D10) / RX B8 (D9);
//   LED1 C1 (red); SPI1 on B3/B4/B5/A15 is the on-board SPI flash (not used here).
// Chosen here: servos on A1..A3 (TIM2_CH1 on PA5, TIM3_CH1/CH2 on PA6/PA7: DS8626 table 9);
// HX711 clock D12, data D11 / A4 / A5; e-stop D6. The CAN pins need an external transceiver
// (e.g. SN65HVD230); the serial link a 3.3 V USB-serial adapter on TX/RX (docs/hardware.md).
#pragma once

#include "firmware/mcu/boards/board_table.hpp"

namespace orni::mcu::boards {

inline constexpr Board feather_f405{
    .name = "feather_f405",
    .title = "Adafruit Feather STM32F405 Express",
    .pinout_source = "Zephyr adafruit_feather_stm32f405 board files; MicroPython ADAFRUIT_F405_EXPRESS",
    // 12 MHz / 12 = 1 MHz, x 336 = 336 MHz VCO, / 2 = 168 MHz, / 7 = 48 MHz; APB1 42, APB2 84.
    .clock = {.hse_hz = 12000000, .pllm = 12, .plln = 336, .pllp = 2, .pllq = 7},
    .clock_check = ClockCheckMethod::hse_vs_hsi_tim11,
    .servos = {{Timer::tim2, 1, {Port::A, 5, "A1"}, 1},
               {Timer::tim3, 1, {Port::A, 6, "A2"}, 2},
               {Timer::tim3, 2, {Port::A, 7, "A3"}, 2}},
    .serial = {.wired = true, .uart = Uart::usart3, .tx = {Port::B, 10, "TX"},
               .rx = {Port::B, 11, "RX"}, .af = 7},
    .can = {.wired = true, .rx = {Port::B, 8, "D9"}, .tx = {Port::B, 9, "D10"}, .af = 9},
    .loadcell = {{{Port::C, 2, "D12"}, {Port::C, 3, "D11"}},
                 {{Port::C, 2, "D12"}, {Port::C, 4, "A4"}},
                 {{Port::C, 2, "D12"}, {Port::C, 5, "A5"}}},
    .estop = {{Port::C, 6, "D6"}, EstopWiring::nc_to_ground_pullup},
    .led = {{Port::C, 1, "D13"}, true},
    .flash_tools = {FlashTool::dfu_util, FlashTool::st_flash, FlashTool::openocd},
    .flash_tool_count = 3,
};
static_assert(BoardRules<feather_f405>::ok);

}  // namespace orni::mcu::boards
