#!/usr/bin/env bash
# The soak (issue 17): the whole suite N times in a row (default 10), as scripts/test.sh runs it
# (QEMU required), on this machine while two other busy processes run (two CPU-bound loops at
# the suite's own priority), stopping at the first failure. Not part of CI (an hour or more).
#   scripts/soak.sh BUILD_DIR [N]     logs: $SOAK_LOGS (default /tmp/soak-logs)
set -uo pipefail
build=${1:?build dir}; n=${2:-10}; logs=${SOAK_LOGS:-/tmp/soak-logs}
mkdir -p "$logs" /tmp/soak-tmp
# SOAK_BUSY=0: no loops of its own, for a machine already busier than that (the load printed
# after each run says how busy).
busy() { while :; do :; done; }
if [ "${SOAK_BUSY:-1}" != 0 ]; then
  busy & h1=$!; busy & h2=$!
  trap 'kill $h1 $h2 2>/dev/null' EXIT
fi
for i in $(seq 1 "$n"); do
  t0=$(date +%s)
  ORNI_REQUIRE_QEMU=1 TMPDIR=/tmp/soak-tmp ctest --test-dir "$build" -j 2 --output-on-failure \
    >"$logs/run-$i.log" 2>&1
  rc=$?
  echo "soak: run $i of $n: rc $rc, $(( $(date +%s) - t0 )) s, load $(cut -d' ' -f1-3 /proc/loadavg), $(grep -E 'tests passed' "$logs/run-$i.log")"
  [ "$rc" -eq 0 ] || { echo "soak: failed at run $i (log $logs/run-$i.log)"; exit 1; }
done
echo "soak: $n of $n passed"
