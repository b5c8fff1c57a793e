#!/usr/bin/env bash
# Cross-compiles the freestanding layers (protocols/, firmware/) for the rig's Cortex-M4F with
# warnings as errors, and prints their flash and RAM use; then builds the MCU image of every
# board and prints each one's flash and RAM. Proves they stay freestanding: any
# heap, exception, RTTI or hosted-library dependency fails here.
set -euo pipefail
cd "$(dirname "$0")/.."
CXX=${ARM_CXX:-arm-none-eabi-g++}
out=${ARM_BUILD_DIR:-build-arm}
mkdir -p "$out"
flags=(-std=c++20 -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -Os
  -ffreestanding -fno-exceptions -fno-rtti -ffunction-sections -fdata-sections
  -DORNI_PROTO_NO_COMMENTS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  -Wdouble-promotion -Werror -I.)
objs=()
for src in protocols/*.cpp firmware/*.cpp; do
  [ -f "$src" ] || continue
  obj="$out/$(echo "$src" | tr '/' '_').o"
  "$CXX" "${flags[@]}" -c "$src" -o "$obj"
  objs+=("$obj")
done
echo "arm: ${#objs[@]} objects compiled for cortex-m4f"
arm-none-eabi-size -t "${objs[@]}"
# Linked together, any undefined symbol beyond the C library's mem* functions means a hosted
# dependency crept in.
arm-none-eabi-ld -r -o "$out/freestanding.o" "${objs[@]}"
undef=$(arm-none-eabi-nm -u "$out/freestanding.o" | awk '{print $2}' |
  grep -v -E '^(memcpy|memset|memmove|memcmp|__aeabi_.*)$' | sort -u || true)
if [ -n "$undef" ]; then
  echo "arm: unexpected external symbols: $undef" >&2
  exit 1
fi

# The MCU image of every board (firmware/mcu/boards/), each into $out/BOARD: link, vector-table
# and board-record checks, flash/RAM against the 64 KiB / 16 KiB budget; then one line each.
summary=()
for board in $(scripts/build_mcu.sh --list); do
  log=$(ARM_BUILD_DIR="$out/$board" scripts/build_mcu.sh "$board") || { echo "$log"; exit 1; }
  echo "$log" | grep '^mcu:'
  flash=$(echo "$log" | sed -n 's/^mcu: flash \([0-9]*\) bytes.*/\1/p')
  ram=$(echo "$log" | sed -n 's/^mcu: RAM \([0-9]*\) bytes.*/\1/p')
  summary+=("$(printf 'arm: board %-14s flash %6s B  RAM %6s B  (%s)' "$board" "$flash" "$ram" "$out/$board/orni_rig.elf")")
done
printf '%s\n' "${summary[@]}"
