#!/usr/bin/env bash
# The compile-time board rules (firmware/mcu/boards/board_table.hpp) refuse broken boards, and
# say which rule: each case of bad_board.cpp must fail to compile with the rule's own message,
# and the unbroken control must compile. Usage: test_board_rules.sh CXX SOURCE_DIR
set -uo pipefail
cxx=$1
root=$2
src="$root/tests/scripts/bad_board.cpp"
fail=0

compile() {  # case -> compiler output; status of the compiler
  "$cxx" -std=c++20 -fsyntax-only -I"$root" -DBAD_CASE="$1" "$src" 2>&1
}

if ! out=$(compile 0); then
  echo "FAIL: the control board (case 0) does not compile:"
  echo "$out"
  exit 1
fi
echo "ok: case 0 (unbroken) compiles"

expect() {  # case, message the error must contain[, "several" when more rules break too]
  local out
  if out=$(compile "$1"); then
    echo "FAIL: case $1 compiled; expected: $2"
    fail=1
    return
  fi
  if ! grep -qF -- "$2" <<<"$out"; then
    echo "FAIL: case $1 failed, but not with: $2"
    grep -E 'error' <<<"$out" | head -5
    fail=1
    return
  fi
  if [ "${3:-}" = several ]; then
    echo "ok: case $1 refused: $2 (and $(($(grep -c 'static assertion failed' <<<"$out") - 1)) rules more)"
    return
  fi
  # The one rule broken, and no other: a single static assertion failed.
  local n
  n=$(grep -c 'static assertion failed' <<<"$out")
  if [ "$n" != 1 ]; then
    echo "FAIL: case $1: $n static assertions failed, expected exactly one:"
    grep 'static assertion failed' <<<"$out"
    fail=1
    return
  fi
  echo "ok: case $1 refused: $2"
}

expect 1 "VCO (HSE/PLLM x PLLN) must be 100..432 MHz" several
expect 10 "VCO (HSE/PLLM x PLLN) must be 100..432 MHz"
expect 2 "PLL input HSE/PLLM must be 1..2 MHz"
expect 3 "SYSCLK (VCO/PLLP) must be at most 168 MHz"
expect 4 "USB needs exactly 48 MHz from VCO/PLLQ"
expect 5 "APB1 must be at most 42 MHz"
expect 6 "APB2 must be at most 84 MHz"
expect 7 "APB prescalers 1, 2, 4, 8 or 16"
expect 8 "a servo's pin does not carry that timer channel"
expect 9 "a pin is used twice"
exit $fail
