#!/usr/bin/env bash
# scripts/flash_mcu.sh --dry-run for every board: the tool present, the exact command printed,
# a wrong image refused (one line naming both boards), nothing run. Usage:
#     test_flash_mcu.sh IMAGES_DIR SOURCE_DIR
# IMAGES_DIR/BOARD/orni_rig.{elf,bin} for every board of `scripts/build_mcu.sh --list` (the
# orni_mcu_boards target builds them).
set -uo pipefail
images=$1
root=$2
flash="$root/scripts/flash_mcu.sh"
fail=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

ok() { echo "ok: $*"; }
bad() { echo "FAIL: $*"; fail=1; }

# run ARGS...: sets out, err, rc
run() {
  out=$("$flash" "$@" 2>"$tmp/err"); rc=$?
  err=$(cat "$tmp/err")
}
expect_cmd() {  # expected command line, args...
  local want=$1; shift
  run "$@"
  if [ $rc -ne 0 ]; then bad "$* exited $rc: $err"; return; fi
  if [ "$out" != "$want" ]; then bad "$*: printed '$out', expected '$want'"; return; fi
  if [ -n "$err" ]; then bad "$*: wrote to stderr on a dry run: $err"; return; fi
  ok "$* -> $out"
}
expect_refusal() {  # message fragment, args...
  local want=$1; shift
  run "$@"
  if [ $rc -ne 1 ]; then bad "$*: exit $rc, expected 1 (refused); stdout '$out'"; return; fi
  if [ -n "$out" ]; then bad "$*: printed a command although refused: $out"; return; fi
  if [ "$(wc -l <<<"$err")" != 1 ]; then bad "$*: refusal is not one line: $err"; return; fi
  if ! grep -qF -- "$want" <<<"$err"; then bad "$*: '$err' does not say '$want'"; return; fi
  ok "$* refused: $err"
}

boards=$("$root/scripts/build_mcu.sh" --list)
e="$images/emulated/orni_rig" f="$images/feather_f405/orni_rig"
for b in $boards; do
  [ -f "$images/$b/orni_rig.elf" ] && [ -f "$images/$b/orni_rig.bin" ] ||
    { bad "no image of board $b in $images/$b"; continue; }
done

# The exact commands, each tool of each board, and the default tool first in its table.
expect_cmd "st-flash --reset write $e.bin 0x08000000" emulated --dry-run --image "$e.elf"
expect_cmd "st-flash --reset write $e.bin 0x08000000" emulated --dry-run --tool st-flash --image "$e.elf"
expect_cmd "openocd -f interface/stlink.cfg -f target/stm32f4x.cfg -c 'program {$e.elf} verify reset exit'" \
  emulated --dry-run --tool openocd --image "$e.bin"
expect_cmd "dfu-util -d 0483:df11 -a 0 -s 0x08000000:leave -D $f.bin" feather_f405 --dry-run --image "$f.elf"
expect_cmd "dfu-util -d 0483:df11 -a 0 -s 0x08000000:leave -D $f.bin" feather_f405 --dry-run --tool dfu-util --image "$f.bin"
expect_cmd "st-flash --reset write $f.bin 0x08000000" feather_f405 --dry-run --tool st-flash --image "$f.elf"
expect_cmd "openocd -f interface/stlink.cfg -f target/stm32f4x.cfg -c 'program {$f.elf} verify reset exit'" \
  feather_f405 --dry-run --tool openocd --image "$f.elf"
# The default image folder (ARM_BUILD_DIR), as scripts/build_mcu.sh writes it.
out=$(cd "$tmp" && ARM_BUILD_DIR="$images/feather_f405" "$flash" feather_f405 --dry-run 2>&1)
[ "$out" = "dfu-util -d 0483:df11 -a 0 -s 0x08000000:leave -D $f.bin" ] &&
  ok "ARM_BUILD_DIR image: $out" || bad "ARM_BUILD_DIR image: $out"

# --image relative to the caller's folder, not the repository's.
out=$(cd "$images" && "$flash" feather_f405 --dry-run --image feather_f405/orni_rig.elf 2>&1)
[ "$out" = "dfu-util -d 0483:df11 -a 0 -s 0x08000000:leave -D $images/feather_f405/orni_rig.bin" ] &&
  ok "relative --image: $out" || bad "relative --image: $out"

# Every board: its default tool dry-runs on its own image and refuses every other board's, in
# both formats (.bin for dfu-util/st-flash, .elf for openocd).
for b in $boards; do
  run "$b" --dry-run --image "$images/$b/orni_rig.elf"
  [ $rc -eq 0 ] && ok "$b: own image accepted" || bad "$b: own image refused: $err"
  for other in $boards; do
    [ "$other" = "$b" ] && continue
    expect_refusal "was built for board $other, not $b" "$b" --dry-run --image "$images/$other/orni_rig.elf"
    expect_refusal "was built for board $other, not $b" "$b" --dry-run --tool openocd --image "$images/$other/orni_rig.elf"
  done
done

# Not an Orni image (no record), a tool the board lacks, a tool not installed, a board unknown.
head -c 4096 /dev/zero >"$tmp/blank.bin"
expect_refusal "carries no board record" feather_f405 --dry-run --image "$tmp/blank.bin"
expect_refusal "cannot be flashed with dfu-util (its tools: st-flash openocd)" emulated --dry-run --tool dfu-util --image "$e.elf"
mkdir "$tmp/bin"
for t in bash sed tr grep head dd cat dirname arm-none-eabi-objcopy st-flash openocd; do
  p=$(command -v "$t") && ln -s "$p" "$tmp/bin/$t"
done
out=$(PATH="$tmp/bin" "$flash" feather_f405 --dry-run --image "$f.elf" 2>&1); rc=$?
[ $rc -eq 1 ] && grep -qF "dfu-util not found: install Debian's dfu-util" <<<"$out" &&
  ok "missing dfu-util refused: $out" || bad "missing dfu-util: exit $rc: $out"
expect_refusal "no board 'nope'" nope --dry-run
exit $fail
