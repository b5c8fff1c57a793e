#!/usr/bin/env bash
# The unit tests again under the sanitizers, each build in its own directory; scripts/test.sh
# runs asan, then tsan, after the main test run (their cost: docs/ARCHITECTURE.md).
#   asan  build-asan/: AddressSanitizer (with LeakSanitizer) + UndefinedBehaviorSanitizer, every
#         unit-test executable (protocols, firmware, drivers, evolve, sim, rig, figures, and
#         console: the HTTP and WebSocket server that parses what a browser sends; not
#         cluster's, which needs MPI, left out of these builds);
#   tsan  build-tsan/: ThreadSanitizer over the suites that run threads: the rig's (the session's
#         receiver and heartbeat threads against a pty, the pty endpoint, the link bridge), the
#         conformance suite's host against the simulated rig on its own thread (*/sim only), the
#         drivers' (Boost.Asio readers of serial, TCP and Unix links) and the simulator's
#         thread pool (SimEvaluator, Determinism: one genome in one and in many threads).
# Not here: the CLI process tests, QEMU, the VMs and MPI (real processes: the main CTest run has
# them), and the benches. A finding fails the script (halt_on_error, no recovery).
#   scripts/sanitize.sh [asan|tsan|all]    SANITIZE_JOBS=N (build parallelism, default nproc)
#
# Built at -O1 -g1 (line tables: symbolised reports at a fraction of -O2 -g's compile time),
# only the test executables and what they link, with ccache where the machine has one.
#
# What each found (2026-12-18):
#   LeakSanitizer: test_sim leaked 66 KB per flight that ended in an ODE error. OdeError was
#     thrown from ODE's assert handler through ODE's frames, and the interrupted step's arena
#     and job list stayed held by the world's threading object. Fixed at the cause: a step
#     whose forces would overflow ODE's integrator is refused before ODE is called
#     (sim::Ornithopter::ensure_integrable). Also ~1.4 KB from fontconfig's process-wide
#     configuration (libfontconfig, under cairo's text in test_figures): not ours, never freed
#     by design (only FcFini would), suppressed by library name in tests/sanitizers/lsan.supp.
#   AddressSanitizer, UndefinedBehaviorSanitizer, ThreadSanitizer: nothing in our code.
# Build warnings that had to go: -Wmaybe-uninitialized (GCC 12 inside libstdc++ under ASan) and
# -Wtsan (Boost.Asio's atomic_thread_fence).
# Cost: see docs/ARCHITECTURE.md, "The tests under the sanitizers" (measured on a loaded shared
# machine: tsan 7.2 min of CPU for build and runs from empty, ccache off).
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
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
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
  # From the executable's directory, as CTest runs it (some tests read files beside it).
  if ! (cd "$dir/tests/$(dirname "$exe")" &&
        "./$(basename "$exe")" --gtest_brief=1 "$@") >"$dir/$(basename "$exe").log" 2>&1; then
    tail -n 60 "$dir/$(basename "$exe").log" >&2
    echo "sanitize: $exe failed under $(basename "$dir") (log: $dir/$(basename "$exe").log)" >&2
    exit 1
  fi
  echo "sanitize: $(basename "$dir") $exe passed ($((SECONDS - t0)) s)"
}

# The SocketCAN cases skip here (no CAN in this kernel; the VM runs them), QEMU's need the image.
# The runs go in two lanes at once (2 cores): the suites with real-time parts (pty links, the
# session's threads, the console's sockets) in one, so no two of them share the machine, the
# compute-bound ones in the other. A lane stops at its first failure; both are waited for.
asan() {
  local dir=build-asan t0=$SECONDS
  # EIGEN_MALLOC_ALREADY_ALIGNED=1: under ASan Eigen stops trusting malloc's 16-byte alignment
  # and frees through its own aligned allocator, while libpagmo (Debian's, not instrumented)
  # allocates CMA-ES's vectors with plain malloc: the inline ~cmaes then read 8 bytes before
  # each block (a heap-buffer-overflow report, 2026-12-18). ASan's malloc aligns to 16 on
  # x86_64 as glibc's does, so this is Eigen's setting of every uninstrumented build.
  configure "$dir" "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -DEIGEN_MALLOC_ALREADY_ALIGNED=1"
  cmake --build "$dir" -j "$jobs" --target test_protocols test_firmware test_drivers test_evolve \
    test_sim test_rig test_figures test_console
  echo "sanitize: asan build $((SECONDS - t0)) s"
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:strict_string_checks=1
  export LSAN_OPTIONS="suppressions=$PWD/tests/sanitizers/lsan.supp:print_suppressions=0"
  export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  local realtime=(rig/test_rig drivers/test_drivers console/test_console protocols/test_protocols)
  local compute=(sim/test_sim evolve/test_evolve firmware/test_firmware apps/test_figures)
  lane() { local exe; for exe in "$@"; do run "$dir" "$exe" || return 1; done; }
  local a b status=0
  lane "${realtime[@]}" & a=$!
  lane "${compute[@]}" & b=$!
  wait "$a" || status=1
  wait "$b" || status=1
  ((status == 0)) || { echo "sanitize: asan failed (logs in $dir)" >&2; exit 1; }
  echo "sanitize: asan total $((SECONDS - t0)) s"
}

tsan() {
  local dir=build-tsan t0=$SECONDS
  # -Wno-tsan: Boost.Asio's scheduler uses std::atomic_thread_fence, which TSan does not model
  # (GCC warns); a report inside Asio's scheduler would be suspect for that reason.
  configure "$dir" "-fsanitize=thread -fno-omit-frame-pointer -Wno-tsan"
  cmake --build "$dir" -j "$jobs" --target test_drivers test_rig test_conformance test_sim
  echo "sanitize: tsan build $((SECONDS - t0)) s"
  export TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1
  run "$dir" rig/test_rig
  run "$dir" rig/test_conformance --gtest_filter='*/sim'
  run "$dir" drivers/test_drivers
  run "$dir" sim/test_sim --gtest_filter='SimEvaluator.*:Determinism.*'
  echo "sanitize: tsan total $((SECONDS - t0)) s"
}

case $which in
  asan) asan ;;
  tsan) tsan ;;
  all) asan; tsan ;;
  *) echo "sanitize: asan, tsan or all, not '$which'" >&2; exit 2 ;;
esac
