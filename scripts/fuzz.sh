#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with clang into build-fuzz/ and runs each for
# FUZZ_SECONDS (default 20) seconds, or the first argument. Exits non-zero if a target fails to
# build, crashes, or trips an invariant; the input that did it is left in
# build-fuzz/artifacts/. Prints the executions of every target.
#   FUZZ_SECONDS=60 scripts/fuzz.sh      FUZZ_BUILD_DIR=...  FUZZ_JOBS=1 (build parallelism)
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=${1:-${FUZZ_SECONDS:-20}}
build=${FUZZ_BUILD_DIR:-build-fuzz}
jobs=${FUZZ_JOBS:-$(nproc)}
cxx=${FUZZ_CXX:-clang++}

if ! command -v "$cxx" >/dev/null; then
  echo "fuzz: $cxx not found (Debian: apt-get install clang)" >&2
  exit 1
fi

generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
mkdir -p "$build"
cmake -S tests/fuzz -B "$build" "${generator[@]}" -DCMAKE_CXX_COMPILER="$cxx" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo >"$build/configure.log" 2>&1 || {
  cat "$build/configure.log" >&2
  exit 1
}
cmake --build "$build" -j "$jobs"

mapfile -t targets < <(grep -v '^$' "$build/fuzz_targets.txt")
corpus=$build/corpus
mkdir -p "$build/artifacts"
for t in "${targets[@]}"; do mkdir -p "$corpus/$t"; done
"$build/fuzz_seeds" "$corpus/fuzz_packet_decoder" "$corpus/fuzz_codec"

status=0
summary=()
for t in "${targets[@]}"; do
  log=$build/$t.log
  echo "fuzz: $t for ${seconds}s"
  rc=0
  # The corpus grows across runs (it lives in the build dir, not in git).
  "$build/$t" -max_total_time="$seconds" -timeout=10 -use_value_profile=1 -print_final_stats=1 \
    -artifact_prefix="$build/artifacts/$t-" "$corpus/$t" >"$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 || true)
  if [ "$rc" -ne 0 ]; then
    status=1
    echo "fuzz: $t FAILED (exit $rc); last lines of $log:" >&2
    tail -40 "$log" >&2
    ls -1 "$build/artifacts/$t-"* 2>/dev/null | sed 's/^/fuzz: reproducer: /' >&2 || true
    summary+=("$t: FAILED after ${execs:-?} executions")
  else
    summary+=("$t: ${execs:-?} executions in ${seconds}s, ${cov:-cov: ?}, no crash")
  fi
done
printf 'fuzz: %s\n' "${summary[@]}"
exit "$status"
