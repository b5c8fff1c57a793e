// The board this image is built for: -DORNI_BOARD=NAME (scripts/build_mcu.sh NAME), one of the
// definitions in firmware/mcu/boards/ (default: emulated, the CI board). Its rules were checked
// where it was defined (boards/board_table.hpp, BoardRules).
#pragma once

#include "firmware/mcu/boards/all.hpp"

#ifndef ORNI_BOARD
#define ORNI_BOARD emulated
#endif

namespace orni::mcu {

inline constexpr const boards::Board& kBoard = boards::ORNI_BOARD;

}  // namespace orni::mcu
