#!/usr/bin/env bash
# The unit tests again under the sanitizers, each build in its own directory:
#   asan  build-asan/: AddressSanitizer + UndefinedBehaviorSanitizer, every unit-test executable
#         (protocols, firmware, drivers, evolve, sim, rig, cluster wire, figures);
#   tsan  build-tsan/: ThreadSanitizer over the suites that run threads: the rig's (the session's
#         receiver and heartbeat threads against a pty, the pty endpoint, the link bridge, the
#         conformance suite's host against the simulated rig on its own thread, */sim only)
#         and the drivers' (Boost.Asio readers of serial, TCP and Unix links). Not yet: the
#         threaded simulator evaluator (test_sim) and the run driver over it (test_evolve).
# Not here: the CLI process tests, QEMU, the VMs and MPI (real processes: the main CTest run has
# them), and the benches. A finding fails the script (halt_on_error, no recovery).
#   scripts/sanitize.sh [asan|tsan|all]    SANITIZE_JOBS=N (build parallelism)
#
# Not yet called by scripts/test.sh: what it adds to CI is not measured. On the shared 2-core
# machine of 2026-12-18 (load 10-13: other builds and five `orni evolve` runs) the asan build of
# the list below did 66 of its 117 steps in 45 min, which says nothing of an idle CI machine;
# measure `time scripts/sanitize.sh asan` and `... tsan` there from an empty build directory
# before adding them to scripts/test.sh (CI must stay under 30 min; the rest takes 8-10).
# Runs measured that day, on that machine: asan test_protocols 4 s, test_firmware 4 s,
# test_drivers 3 s; tsan test_rig 23 s, test_drivers 4 s, test_conformance */sim 12 s.
# Findings: none (no ASan, UBSan or TSan report in those runs; the asan runs of evolve, sim,
# rig and figures were not reached). Two build
# warnings had to go: -Wmaybe-uninitialized (GCC 12 inside libstdc++ under ASan) and -Wtsan
# (Boost.Asio's atomic_thread_fence).
set -euo pipefail
cd "$(dirname "$0")/.."

which=${1:-all}
jobs=${SANITIZE_JOBS:-$(nproc)}
generator=()
command -v ninja >/dev/null && generator=(-G Ninja)

# Warnings stay errors, but for GCC's -Wmaybe-uninitialized, which the sanitizers' code makes
# fire inside libstdc++ (std::regex, std::function) on GCC 12.
configure() {  # DIR FLAGS
  mkdir -p "$1"
  cmake -S . -B "$1" "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DORNI_WERROR=ON \
    -DORNI_BUILD_BENCH=OFF -DORNI_MPI=OFF -DCMAKE_CXX_FLAGS="$2 -Wno-maybe-uninitialized" \
    -DCMAKE_EXE_LINKER_FLAGS="$2" -DCMAKE_SHARED_LINKER_FLAGS="$2" >"$1/configure.log" 2>&1 || {
    cat "$1/configure.log" >&2
    exit 1
  }
}

run() {  # DIR EXECUTABLE [gtest args...]
  local dir=$1 exe=$2
  shift 2
  local t0=$SECONDS
  if ! "$dir/tests/$exe" --gtest_brief=1 "$@" >"$dir/$(basename "$exe").log" 2>&1; then
    tail -n 60 "$dir/$(basename "$exe").log" >&2
    echo "sanitize: $exe failed under $(basename "$dir") (log: $dir/$(basename "$exe").log)" >&2
    exit 1
  fi
  echo "sanitize: $(basename "$dir") $exe passed ($((SECONDS - t0)) s)"
}

# The SocketCAN cases skip here (no CAN in this kernel; the VM runs them), QEMU's need the image.
asan() {
  local dir=build-asan t0=$SECONDS
  configure "$dir" "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
  cmake --build "$dir" -j "$jobs" --target test_protocols test_firmware test_drivers test_evolve \
    test_sim test_rig test_figures
  echo "sanitize: asan build $((SECONDS - t0)) s"
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:strict_string_checks=1
  export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  for exe in protocols/test_protocols firmware/test_firmware drivers/test_drivers \
             evolve/test_evolve sim/test_sim rig/test_rig apps/test_figures; do
    run "$dir" "$exe"
  done
  echo "sanitize: asan total $((SECONDS - t0)) s"
}

tsan() {
  local dir=build-tsan t0=$SECONDS
  # -Wno-tsan: Boost.Asio's scheduler uses std::atomic_thread_fence, which TSan does not model
  # (GCC warns); a report inside Asio's scheduler would be suspect for that reason.
  configure "$dir" "-fsanitize=thread -fno-omit-frame-pointer -Wno-tsan"
  cmake --build "$dir" -j "$jobs" --target test_drivers test_rig test_conformance
  echo "sanitize: tsan build $((SECONDS - t0)) s"
  export TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1
  run "$dir" rig/test_rig
  run "$dir" rig/test_conformance --gtest_filter='*/sim'
  run "$dir" drivers/test_drivers
  echo "sanitize: tsan total $((SECONDS - t0)) s"
}

case $which in
  asan) asan ;;
  tsan) tsan ;;
  all) asan; tsan ;;
  *) echo "sanitize: asan, tsan or all, not '$which'" >&2; exit 2 ;;
esac
