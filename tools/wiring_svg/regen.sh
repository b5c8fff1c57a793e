#!/usr/bin/env bash
# Rewrites docs/figures/wiring-BOARD.svg of every board from its table (the regen_wiring target).
# Usage: regen.sh WIRING_SVG SOURCE_DIR
set -euo pipefail
gen=$1
root=$2
mkdir -p "$root/docs/figures"
for b in $("$gen" --list); do
  "$gen" "$b" >"$root/docs/figures/wiring-$b.svg.tmp"
  mv "$root/docs/figures/wiring-$b.svg.tmp" "$root/docs/figures/wiring-$b.svg"
  echo "wiring_svg: docs/figures/wiring-$b.svg"
done
