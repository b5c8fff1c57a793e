// Every board definition, for the host tools that handle all of them (tools/wiring_svg) and for
// board_select.hpp. Adding a board: its header here and in kAll (firmware/mcu/README.md).
#pragma once

#include "firmware/mcu/boards/emulated.hpp"
#include "firmware/mcu/boards/feather_f405.hpp"

namespace orni::mcu::boards {

inline constexpr const Board* kAll[] = {&emulated, &feather_f405};

}  // namespace orni::mcu::boards
