#!/usr/bin/env bash
# Builds the Orni rig firmware image for the STM32F405 (Cortex-M4F) for one board:
#     scripts/build_mcu.sh [BOARD]        (default: emulated, the QEMU board of CI)
#     scripts/build_mcu.sh --list         (the boards, one a line)
# protocols/, the firmware core and the MCU port in firmware/mcu/, with the board table
# firmware/mcu/boards/BOARD.hpp (-DORNI_BOARD=BOARD), linked with firmware/mcu/stm32f405.ld into
# $ARM_BUILD_DIR/orni_rig.elf and .bin (default ARM_BUILD_DIR: build-arm/BOARD). Prints flash
# (text + data) and RAM (data + bss + stack reserve) against the budget (64 KiB / 16 KiB) and
# fails when over it, when the vector table is not at 0x08000000, Reset_Handler is not a Thumb
# address, or the image's board record (offset 392, scripts/flash_mcu.sh) does not name BOARD.
#
# Link selection: the board table's `wired` links by default; ORNI_MCU_DEFINES=
# "-DORNI_MCU_LINK_CAN=0" (serial only) etc. overrides.
set -euo pipefail
cd "$(dirname "$0")/.."

# A board is a header of firmware/mcu/boards/ that defines `inline constexpr Board NAME{`.
list_boards() {
  sed -n 's/^inline constexpr Board \([a-z0-9_]*\){$/\1/p' firmware/mcu/boards/*.hpp
}
if [ "${1:-}" = "--list" ]; then
  list_boards
  exit 0
fi
board=${1:-emulated}
if ! list_boards | grep -qx -- "$board"; then
  echo "mcu: no board '$board' (boards: $(list_boards | tr '\n' ' ' | sed 's/ $//'))" >&2
  exit 2
fi
CXX=${ARM_CXX:-arm-none-eabi-g++}
out=${ARM_BUILD_DIR:-build-arm/$board}
obj_dir="$out/mcu"
mkdir -p "$obj_dir"
flash_budget=$((64 * 1024))
ram_budget=$((16 * 1024))

cpu=(-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16)
# shellcheck disable=SC2206
extra=(${ORNI_MCU_DEFINES:-})
flags=(-std=c++20 "${cpu[@]}" -Os -g -ffunction-sections -fdata-sections -fno-exceptions
  -fno-rtti -fno-threadsafe-statics -fno-use-cxa-atexit -ffreestanding -nostartfiles
  -DORNI_PROTO_NO_COMMENTS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  -Wdouble-promotion -Werror -I. "-DORNI_BOARD=$board" "${extra[@]}")

objs=()
rm -f "$obj_dir"/*.o
for src in protocols/*.cpp firmware/*.cpp firmware/mcu/*.cpp; do
  [ -f "$src" ] || continue
  obj="$obj_dir/$(echo "$src" | tr '/' '_').o"
  "$CXX" "${flags[@]}" -c "$src" -o "$obj"
  objs+=("$obj")
done

elf="$out/orni_rig.elf"
"$CXX" "${cpu[@]}" -nostartfiles -specs=nano.specs -specs=nosys.specs \
  -T firmware/mcu/stm32f405.ld -Wl,--gc-sections -Wl,-Map="$out/orni_rig.map" \
  -Wl,--print-memory-usage -o "$elf" "${objs[@]}"
arm-none-eabi-objcopy -O binary "$elf" "$out/orni_rig.bin"

# Vector table at the start of flash; its reset vector is Reset_Handler with the Thumb bit.
vec=$(arm-none-eabi-nm "$elf" | awk '$3 == "g_vectors" {print $1}')
reset=$(arm-none-eabi-nm "$elf" | awk '$3 == "Reset_Handler" {print $1}')
if [ "$vec" != "08000000" ]; then
  echo "mcu: vector table at 0x$vec, not 0x08000000" >&2
  exit 1
fi
# Word 1 of the image is the reset vector (little-endian).
reset_vec=$(od -An -tx4 -j4 -N4 "$out/orni_rig.bin" | tr -d ' ')
if [ "$reset_vec" != "$(printf '%08x' $((0x$reset | 1)))" ]; then
  echo "mcu: reset vector 0x$reset_vec is not Reset_Handler 0x$reset | 1 (Thumb)" >&2
  exit 1
fi
sp_vec=$(od -An -tx4 -N4 "$out/orni_rig.bin" | tr -d ' ')
estack=$(arm-none-eabi-nm "$elf" | awk '$3 == "_estack" {print $1}')
if [ "$sp_vec" != "$estack" ]; then
  echo "mcu: initial SP 0x$sp_vec is not _estack 0x$estack" >&2
  exit 1
fi
# The symbol table agrees: Reset_Handler is a Thumb function (objdump shows it as code).
if ! arm-none-eabi-objdump -t "$elf" | grep -E '\sF\s\.text\s.*\sReset_Handler$' >/dev/null; then
  echo "mcu: Reset_Handler is not a function in .text" >&2
  exit 1
fi
# The board record right after the vector table names this board (startup.cpp, stm32f405.ld).
record=$(dd if="$out/orni_rig.bin" bs=1 skip=392 count=32 status=none | tr -d '\0')
if [ "$record" != "ORNI-BOARD:$board" ]; then
  echo "mcu: board record at offset 392 is '$record', not 'ORNI-BOARD:$board'" >&2
  exit 1
fi
# Nothing constructed before main: .init_array must be empty.
init_size=$(arm-none-eabi-size -A "$elf" | awk '$1 == ".init_array" {print $2}')
if [ -n "$init_size" ] && [ "$init_size" != "0" ]; then
  echo "mcu: .init_array holds $init_size bytes: a global with a constructor crept in" >&2
  exit 1
fi

# Section sizes: flash is everything loaded into it (vectors, code, constants, .data's initial
# values); RAM is .data + .bss + the .stack reserve of the linker script.
sect() { arm-none-eabi-size -A "$elf" | awk -v s="$1" '$1 == s {print $2; f = 1} END {if (!f) print 0}'; }
text=$(($(sect .isr_vector) + $(sect .orni_board) + $(sect .text) + $(sect .rodata) + $(sect .ARM.exidx) + $(sect .init_array)))
data=$(sect .data)
bss=$(sect .bss)
stack=$(sect .stack)
flash=$((text + data))
ram=$((data + bss + stack))
echo "mcu: board $board: $elf: vector table at 0x08000000, Reset_Handler 0x$reset (thumb), SP 0x$estack"
echo "mcu: flash $flash bytes (text $text + data $data) of $flash_budget ($((100 * flash / flash_budget)) %)"
echo "mcu: RAM $ram bytes (data $data + bss $bss + stack $stack) of $ram_budget ($((100 * ram / ram_budget)) %)"
status=0
if [ "$flash" -gt "$flash_budget" ]; then echo "mcu: flash over budget" >&2; status=1; fi
if [ "$ram" -gt "$ram_budget" ]; then echo "mcu: RAM over budget" >&2; status=1; fi
exit $status
