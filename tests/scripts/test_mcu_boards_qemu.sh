#!/usr/bin/env bash
# Every board's MCU image boots in QEMU's netduinoplus2 and talks on the USART of its table
# (firmware/mcu/qemu_smoke.py: ready frame, two config read-backs), and reports its clock as the
# emulator lets it: the emulated board "not checked" (its table says none_emulated: idle, the
# diagnostics' clock_check 0), any other board "checked, failed" (it is not on the board it was
# built for: its core latched clock_mismatch, fault 8, before the ready frame; clock_check 2),
# both on the wire and in the board's verdict in RAM. A board whose link is not USART1 is silent
# on USART1, so the link really is the table's. Usage:
#     test_mcu_boards_qemu.sh IMAGES_DIR SOURCE_DIR
# Without qemu-system-arm the test skips (exit 77) unless ORNI_REQUIRE_QEMU=1.
set -uo pipefail
images=$1
root=$2
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  [ "${ORNI_REQUIRE_QEMU:-0}" = 1 ] && { echo "FAIL: qemu-system-arm not found"; exit 1; }
  echo "skip: qemu-system-arm not found"; exit 77
fi
fail=0
for b in $("$root/scripts/build_mcu.sh" --list); do
  header="$root/firmware/mcu/boards/$b.hpp"
  usart=$(sed -n 's/.*\.uart = Uart::usart\([0-9]\).*/\1/p' "$header")
  if grep -q 'ClockCheckMethod::none_emulated' "$header"; then
    expect=not-checked wire=(--expect-diagnostics 0)
  else
    expect=failed wire=(--expect-fault 8 --expect-diagnostics 2)
  fi
  if [ -z "$usart" ]; then echo "FAIL: $b: no serial USART in $header"; fail=1; continue; fi
  if out=$(python3 "$root/firmware/mcu/qemu_smoke.py" "$images/$b/orni_rig.elf" --usart "$usart" \
      --expect-clock "$expect" "${wire[@]}" 2>&1); then
    echo "ok: $b on USART$usart, clock $expect"
  else
    echo "FAIL: $b on USART$usart, clock $expect:"; echo "$out"; fail=1
  fi
  if [ "$usart" != 1 ]; then
    if python3 "$root/firmware/mcu/qemu_smoke.py" "$images/$b/orni_rig.elf" --usart 1 >/dev/null 2>&1; then
      echo "FAIL: $b answered on USART1, not only on its table's USART$usart"; fail=1
    else
      echo "ok: $b is silent on USART1"
    fi
  fi
done
exit $fail
