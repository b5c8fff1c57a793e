// Deliberately broken board definitions for tests/scripts/test_board_rules.sh: each BAD_CASE
// breaks one rule of firmware/mcu/boards/board_table.hpp (BoardRules) and must not compile;
// BAD_CASE 0 is the unbroken control and must. Each starts from a real board and changes what
// breaks exactly one rule, except case 1, issue 19's own case, whose VCO takes SYSCLK, USB and
// both buses out of range with it.
#include "firmware/mcu/boards/all.hpp"

namespace orni::mcu::boards {

constexpr Board make_bad() {
  Board b = feather_f405;
#if BAD_CASE == 1
  // Issue 19: the 8 MHz board's PLL (M 8) on the Feather's 12 MHz crystal: VCO 504 MHz.
  b.clock.pllm = 8;
#elif BAD_CASE == 2
  // PLL input 3 MHz (12 / 4), VCO still 336 MHz (x 112).
  b.clock.pllm = 4;
  b.clock.plln = 112;
#elif BAD_CASE == 3
  // SYSCLK 192 MHz (8 / 8 x 384 / 2), USB still 48 (/ 8), buses within limits.
  b = emulated;
  b.clock.plln = 384;
  b.clock.pllq = 8;
  b.clock.apb1_div = 8;
  b.clock.apb2_div = 4;
#elif BAD_CASE == 4
  // USB 42 MHz (336 / 8).
  b.clock.pllq = 8;
#elif BAD_CASE == 5
  // APB1 84 MHz (168 / 2).
  b.clock.apb1_div = 2;
#elif BAD_CASE == 6
  // APB2 168 MHz (undivided).
  b.clock.apb2_div = 1;
#elif BAD_CASE == 7
  // APB2 prescaler 3 (56 MHz, within range): not a divider the RCC has.
  b.clock.apb2_div = 3;
#elif BAD_CASE == 8
  // Servo 0 on A0 (PA4): no timer channel there.
  b.servos[0].pin = Pin{Port::A, 4, "A0"};
#elif BAD_CASE == 9
  // The e-stop on the x axis's DOUT pin.
  b.estop.pin = b.loadcell[0].dout;
#elif BAD_CASE == 10
  // VCO 96 MHz (12 / 12 x 96), below the range; SYSCLK 48, USB 48 (/ 2), buses fine.
  b.clock.plln = 96;
  b.clock.pllq = 2;
#endif
  return b;
}
inline constexpr Board bad = make_bad();
static_assert(BoardRules<bad>::ok);

}  // namespace orni::mcu::boards
