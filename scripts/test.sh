#!/usr/bin/env bash
# Sets up, builds and runs every test. Exit status is the test suite's.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
# The freestanding layers, cross-compiled for the rig's MCU (flash and RAM use printed).
scripts/check_arm.sh
# Every decoder under libFuzzer with ASan and UBSan, briefly (FUZZ_SECONDS to fuzz longer).
FUZZ_SECONDS=${FUZZ_SECONDS:-15} scripts/fuzz.sh
# The kernel of the VM that runs the SocketCAN tests against vcan0 (ctest socketcan_in_vm);
# downloaded once, then cached.
scripts/vcan_vm.sh fetch
# Its accelerator: KVM only if a tiny guest boots under it, else TCG; the verdict is cached for
# this boot, so the VM tests below do not probe again.
echo "vcan_vm: accelerator $(scripts/vcan_vm.sh accel)"
# The conformance suite boots the MCU image in QEMU (the orni_mcu_image target built it into
# $BUILD_DIR/mcu); here a missing image or emulator fails those tests instead of skipping them.
ORNI_REQUIRE_QEMU=1 ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$(nproc)"
# Every unit-test suite again under ASan+UBSan+LeakSanitizer (build-asan), then the threaded
# ones under TSan (build-tsan): scripts/sanitize.sh, whose header says what each found and what
# it costs (docs/ARCHITECTURE.md, "The tests under the sanitizers").
scripts/sanitize.sh asan
scripts/sanitize.sh tsan
