#!/usr/bin/env bash
# Writes the rig firmware to a board, after checking the image was built for that board.
#
#     scripts/flash_mcu.sh BOARD [--dry-run] [--tool dfu-util|st-flash|openocd] [--image FILE]
#
# BOARD: one of `scripts/build_mcu.sh --list`. The tools a board supports, first the default,
# are its table's `flash_tools` (firmware/mcu/boards/BOARD.hpp), all from Debian
# (scripts/setup.sh):
#   dfu-util  the STM32's ROM DFU bootloader over USB (Feather: jumper B0 to 3.3 V, reset):
#             dfu-util -d 0483:df11 -a 0 -s 0x08000000:leave -D IMAGE.bin
#   st-flash  an ST-LINK on SWD (stlink-tools): st-flash --reset write IMAGE.bin 0x08000000
#   openocd   an ST-LINK on SWD: openocd -f interface/stlink.cfg -f target/stm32f4x.cfg
#             -c "program {IMAGE.elf} verify reset exit"
# The image: build-arm/BOARD/orni_rig.elf or .bin (scripts/build_mcu.sh BOARD; ARM_BUILD_DIR
# as there), or --image FILE (.elf or .bin; the tool's format is taken next to it). Before
# anything is written the image's board record (32 bytes at offset 392 of the .bin, section
# .orni_board of the .elf: "ORNI-BOARD:NAME", firmware/mcu/startup.cpp) must name BOARD; an
# image for another board is refused with one line naming both.
# --dry-run: all the checks (board, tool supported and installed, image present and built for
# the board), then the exact command on stdout, and nothing run.
# Exit: 0 done (or dry run passed), 1 refused, 2 usage; the tool's own status otherwise.
set -euo pipefail
caller_pwd=$PWD
cd "$(dirname "$0")/.."

die() { echo "flash_mcu: $*" >&2; exit 1; }
usage() { echo "usage: scripts/flash_mcu.sh BOARD [--dry-run] [--tool dfu-util|st-flash|openocd] [--image FILE]" >&2; exit 2; }

board="" dry=0 tool="" image=""
while [ $# -gt 0 ]; do
  case "$1" in
    --dry-run) dry=1 ;;
    --tool) [ $# -ge 2 ] || usage; tool=$2; shift ;;
    --image) [ $# -ge 2 ] || usage; image=$2; shift ;;
    -h|--help) usage ;;
    -*) echo "flash_mcu: unknown option $1" >&2; usage ;;
    *) [ -z "$board" ] || usage; board=$1 ;;
  esac
  shift
done
[ -n "$board" ] || usage

boards=$(scripts/build_mcu.sh --list)
grep -qx -- "$board" <<<"$boards" || die "no board '$board' (boards: $(echo $boards))"

# The board's tools, from its table: `.flash_tools = {FlashTool::dfu_util, ...},`.
tools=$(sed -n 's/^ *\.flash_tools = {\(.*\)},$/\1/p' "firmware/mcu/boards/$board.hpp" |
  tr -d ' ' | tr ',' '\n' | sed 's/^FlashTool:://; s/_/-/')
[ -n "$tools" ] || die "board $board names no flash tools in firmware/mcu/boards/$board.hpp"
if [ -z "$tool" ]; then
  tool=$(head -n1 <<<"$tools")
elif ! grep -qx -- "$tool" <<<"$tools"; then
  die "board $board cannot be flashed with $tool (its tools: $(echo $tools))"
fi
case "$tool" in
  dfu-util) package=dfu-util fmt=bin ;;
  st-flash) package=stlink-tools fmt=bin ;;
  openocd) package=openocd fmt=elf ;;
  *) die "unknown flash tool $tool" ;;
esac
command -v "$tool" >/dev/null 2>&1 || die "$tool not found: install Debian's $package (scripts/setup.sh)"

# The file the tool writes.
if [ -z "$image" ]; then
  image="${ARM_BUILD_DIR:-build-arm/$board}/orni_rig.$fmt"
else
  [[ "$image" = /* ]] || image="$caller_pwd/$image"  # --image is relative to where we were called
  image="${image%.elf}"
  image="${image%.bin}.$fmt"
fi
[ -f "$image" ] || die "no image $image (scripts/build_mcu.sh $board)"

# Its board record.
case "$fmt" in
  bin) record=$(dd if="$image" bs=1 skip=392 count=32 status=none | tr -d '\0') ;;
  elf)
    command -v arm-none-eabi-objcopy >/dev/null 2>&1 ||
      die "arm-none-eabi-objcopy not found: install Debian's binutils-arm-none-eabi (scripts/setup.sh)"
    record=$(arm-none-eabi-objcopy -O binary --only-section=.orni_board "$image" /dev/stdout 2>/dev/null |
      tr -d '\0') || record=""
    ;;
esac
case "$record" in
  "ORNI-BOARD:$board") ;;
  ORNI-BOARD:*) die "$image was built for board ${record#ORNI-BOARD:}, not $board: refusing to flash it" ;;
  *) die "$image carries no board record (not an Orni image, or built before board tables): refusing to flash it" ;;
esac

case "$tool" in
  dfu-util) cmd=(dfu-util -d 0483:df11 -a 0 -s 0x08000000:leave -D "$image") ;;
  st-flash) cmd=(st-flash --reset write "$image" 0x08000000) ;;
  openocd) cmd=(openocd -f interface/stlink.cfg -f target/stm32f4x.cfg -c "program {$image} verify reset exit") ;;
esac
# The command as one shell line: words with anything beyond [A-Za-z0-9_./:@%+=-] in single quotes.
line=""
for w in "${cmd[@]}"; do
  if [[ "$w" =~ ^[A-Za-z0-9_./:@%+=-]+$ ]]; then q=$w; else q="'${w//\'/\'\\\'\'}'"; fi
  line+="${line:+ }$q"
done
if [ "$dry" = 1 ]; then
  echo "$line"
  exit 0
fi
echo "flash_mcu: $line" >&2
exec "${cmd[@]}"
