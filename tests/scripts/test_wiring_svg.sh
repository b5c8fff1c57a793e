#!/usr/bin/env bash
# docs/figures/wiring-BOARD.svg is what tools/wiring_svg draws from the board's table, for every
# board, and there is one figure per board and no other. Usage: test_wiring_svg.sh WIRING_SVG SOURCE_DIR
set -uo pipefail
gen=$1
root=$2
fail=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
hint="regenerate with: cmake --build <build dir> --target regen_wiring"

gen_boards=$("$gen" --list | sort)
build_boards=$("$root/scripts/build_mcu.sh" --list | sort)
if [ "$gen_boards" != "$build_boards" ]; then
  echo "FAIL: boards in firmware/mcu/boards/all.hpp ($(echo $gen_boards)) differ from the board headers ($(echo $build_boards))"
  fail=1
fi
for b in $gen_boards; do
  fig="$root/docs/figures/wiring-$b.svg"
  if ! "$gen" "$b" >"$tmp/$b.svg"; then
    echo "FAIL: wiring_svg $b failed"; fail=1; continue
  fi
  if [ ! -f "$fig" ]; then
    echo "FAIL: no $fig; $hint"; fail=1; continue
  fi
  if ! cmp -s "$tmp/$b.svg" "$fig"; then
    echo "FAIL: $fig differs from board $b's table; $hint"
    diff "$fig" "$tmp/$b.svg" | head -10
    fail=1; continue
  fi
  # And the generator draws the table: every pin of the board's header is in the figure, as
  # "LABEL (PORTPIN)" or, where the label is the port pin, "PORTPIN ".
  missing=""
  while read -r port pin label; do
    pp="P$port$pin"
    if [ "$label" = "$pp" ]; then want=">$pp "; else want="$label ($pp)"; fi
    grep -qF -- "$want" "$fig" || missing+=" $want"
  done < <(grep -o '{Port::[A-E], [0-9]*, "[A-Za-z0-9]*"}' "$root/firmware/mcu/boards/$b.hpp" |
    sed 's/{Port::\([A-E]\), \([0-9]*\), "\([A-Za-z0-9]*\)"}/\1 \2 \3/' | sort -u)
  if [ -n "$missing" ]; then echo "FAIL: $fig lacks the pins$missing of its table"; fail=1; continue; fi
  echo "ok: $fig matches board $b, every pin label of its table drawn"
done
for fig in "$root"/docs/figures/wiring-*.svg; do
  [ -e "$fig" ] || continue
  b=$(basename "$fig" .svg); b=${b#wiring-}
  grep -qx -- "$b" <<<"$gen_boards" || { echo "FAIL: $fig has no board $b"; fail=1; }
done
# The generator refuses an unknown board with one line.
if out=$("$gen" nope 2>&1); then echo "FAIL: wiring_svg nope succeeded"; fail=1;
elif [ "$out" != "wiring_svg: no board 'nope' (boards: $(echo $gen_boards))" ]; then
  echo "FAIL: wiring_svg nope said: $out"; fail=1
else echo "ok: unknown board refused: $out"; fi
exit $fail
