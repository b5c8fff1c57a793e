#!/usr/bin/env bash
# Sets up, builds and runs Orni's main job on the default preset.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
# A second run of the default would find its journal: continue it if unfinished, else report.
out=runs/direct-sine-s1
if [ -f "$out/run.db" ]; then
  exec "$BUILD_DIR/apps/orni" evolve --resume "$out/run.db" "$@"
fi
exec "$BUILD_DIR/apps/orni" evolve --preset direct-sine --out "$out" "$@"
