#!/usr/bin/env bash
# Sets up, builds and runs Orni's main job on the default preset.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
exec "$BUILD_DIR/apps/orni" simulate --preset direct-sine "$@"
