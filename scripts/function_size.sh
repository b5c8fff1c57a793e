#!/usr/bin/env bash
# Functions over 80 lines (the charter: "no function over about 80 lines except tables"), found
# by clang-tidy's readability-function-size over the build's compile_commands.json
# (scripts/build.sh configures with CMAKE_EXPORT_COMPILE_COMMANDS=ON). Fails naming every one
# that is not in scripts/function_size.allow (tables, and the known ones, each with its reason).
#
# Not in scripts/test.sh: it parses every translation unit again with clang, 162 of them on
# 2026-12-18, 6 min 45 s of CPU in all (run-clang-tidy -j2: 48 min of wall time on the 2-core
# machine shared by five agents; some 4 min on two free cores, a large part of CI's 30 min
# budget for one rule). Run it by hand before landing a long function: scripts/function_size.sh
# [FILE...] (default: every file in the build).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
[ -f "$BUILD_DIR/compile_commands.json" ] || { echo "function_size: no $BUILD_DIR/compile_commands.json (run scripts/build.sh)" >&2; exit 2; }
root=$(pwd)
out=$(mktemp)
trap 'rm -f "$out"' EXIT
run-clang-tidy -j "${JOBS:-2}" -p "$BUILD_DIR" -quiet -checks='-*,readability-function-size' \
  -config='{CheckOptions: [{key: readability-function-size.LineThreshold, value: 80}]}' \
  -extra-arg=-Wno-unknown-warning-option -header-filter="^$root/[a-z]+/" "$@" >"$out" 2>&1 || true
# "FILE:LINE:COL: warning: function 'NAME' exceeds ..." -> "FILE NAME", relative to the tree.
found=$(sed 's/\x1b\[[0-9;]*m//g' "$out" | grep -E ": warning: function '.*\[readability-function-size\]" |
  sed -E "s|^$root/([^:]+):[0-9]+:[0-9]+: warning: function '([^']+)'.*|\1 \2|" | sort -u)
allowed=$(grep -v -E '^\s*(#|$)' scripts/function_size.allow | awk '{print $1, $2}' | sort -u)
new=$(comm -23 <(printf '%s\n' "$found" | sed '/^$/d') <(printf '%s\n' "$allowed"))
printf '%s\n' "$found" | sed '/^$/d' | sed 's/^/function_size: over 80 lines: /'
if [ -n "$new" ]; then
  printf '%s\n' "$new" | sed 's/^/function_size: NEW, split it along its seams or allow it with a reason: /' >&2
  exit 1
fi
echo "function_size: no new function over 80 lines"
