#!/usr/bin/env bash
# Tests of scripts/vcan_vm.sh's choice of accelerator: an override, a probe that cannot boot or
# hangs, a probe that boots, the cached verdict and its boot key, and a hung guest's timeout
# line naming the accelerator. A /dev/kvm is faked with a plain read-write file
# (ORNI_VM_KVM_DEVICE) and the probe pointed at an accelerator or kernel that gives a known
# outcome on any machine, with or without a working KVM. Needs the cached VM kernel
# (scripts/vcan_vm.sh fetch). Prints "N passed, N failed"; exits non-zero on any failure.
set -uo pipefail
vm=$(cd "$(dirname "$0")/../.." && pwd)/scripts/vcan_vm.sh
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fake_kvm=$work/kvm
: >"$fake_kvm"
boot=$(cat /proc/sys/kernel/random/boot_id)
passed=0
failed=0

# Runs the harness with a fresh environment for the accelerator: the caller's ORNI_VM_* other
# than the cache of kernels is dropped, so a developer's override cannot decide a test.
harness() {
  env -u ORNI_VM_ACCEL -u ORNI_VM_KVM_DEVICE -u ORNI_VM_PROBE_ACCEL -u ORNI_VM_PROBE_KERNEL \
    -u ORNI_VM_QEMU_EXTRA -u ORNI_VM_PROBE_TIMEOUT ORNI_VM_ACCEL_CACHE="$work/verdict" \
    "$@" "$vm" "${args[@]}" >"$work/out" 2>"$work/err"
  rc=$?
  out=$(cat "$work/out")
  err=$(cat "$work/err")
}

check() {  # name, then a condition evaluated by the shell
  local name=$1
  shift
  if eval "$@"; then
    passed=$((passed + 1))
    echo "ok   $name"
  else
    failed=$((failed + 1))
    echo "FAIL $name: [$*] rc=$rc out=[$out] err=[$err]"
  fi
}

fresh() { rm -f "$work/verdict"; }

if [ ! -f "${ORNI_VM_CACHE:-$HOME/.cache/orni-vcan-vm}/complete" ]; then
  echo "test_vcan_vm: no cached VM kernel; run scripts/vcan_vm.sh fetch first" >&2
  exit 1
fi

args=(accel)

# The override wins over a device, a cached verdict and the probe.
fresh
echo "$boot kvm" >"$work/verdict"
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_ACCEL=tcg
check "ORNI_VM_ACCEL=tcg forces TCG" '[ $rc -eq 0 ] && [ "$out" = "tcg (set by ORNI_VM_ACCEL)" ] && [ -z "$err" ]'
fresh
harness ORNI_VM_KVM_DEVICE=/nonexistent ORNI_VM_ACCEL=kvm
check "ORNI_VM_ACCEL=kvm forces KVM" '[ $rc -eq 0 ] && [ "$out" = "kvm (set by ORNI_VM_ACCEL)" ]'
check "an override writes no verdict" '[ ! -e "$work/verdict" ]'
harness ORNI_VM_ACCEL=xen
check "ORNI_VM_ACCEL=xen is refused in one line" \
  '[ $rc -eq 2 ] && [ "$err" = "vcan_vm: ORNI_VM_ACCEL wants kvm or tcg, got '"'"'xen'"'"'" ] && [ -z "$out" ]'
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_TIMEOUT=soon
check "a malformed probe deadline is refused" \
  '[ $rc -eq 2 ] && [[ $err == *"ORNI_VM_PROBE_TIMEOUT wants whole seconds"* ]]'

# No device: TCG, silently, and no probe (so no verdict).
fresh
harness ORNI_VM_KVM_DEVICE="$work/none"
check "no /dev/kvm: TCG without a probe" \
  '[ $rc -eq 0 ] && [ "$out" = "tcg (no $work/none to open)" ] && [ -z "$err" ] && [ ! -e "$work/verdict" ]'

# A device whose guest cannot boot (a kernel that is not there): TCG, one line, verdict cached.
fresh
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_KERNEL="$work/no-kernel"
check "a probe that cannot boot falls back to TCG" \
  '[ $rc -eq 0 ] && [ "$out" = "tcg (a guest did not boot under $fake_kvm within 10 s)" ]'
check "... with one line saying why" \
  '[ "$err" = "vcan_vm: $fake_kvm present but a guest did not boot under it within 10 s; using TCG" ]'
check "... and caches that verdict for this boot" '[ "$(cat "$work/verdict")" = "$boot tcg" ]'

# A device whose guest hangs (its CPU frozen by -S): TCG once the probe's deadline passes.
fresh
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_ACCEL=tcg ORNI_VM_QEMU_EXTRA=-S \
  ORNI_VM_PROBE_TIMEOUT=2
check "a probe whose guest hangs falls back to TCG at its deadline" \
  '[ $rc -eq 0 ] && [ "$out" = "tcg (a guest did not boot under $fake_kvm within 2 s)" ] && [ "$(cat "$work/verdict")" = "$boot tcg" ]'

# A probe that boots (under TCG here, standing for a working KVM): KVM is chosen and cached.
fresh
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_ACCEL=tcg ORNI_VM_PROBE_TIMEOUT=60
check "a probe that boots chooses KVM" \
  '[ $rc -eq 0 ] && [[ $out == "kvm (a guest booted under it in "*" s)" ]] && [ -z "$err" ] && [ "$(cat "$work/verdict")" = "$boot kvm" ]'

# The cached verdict is reused: the probe would now fail (no kernel), yet KVM stays chosen.
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_KERNEL="$work/no-kernel"
check "a cached verdict is reused without probing" \
  '[ $rc -eq 0 ] && [ "$out" = "kvm (a guest booted under it (cached for this boot in $work/verdict))" ]'
echo "$boot tcg" >"$work/verdict"
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_ACCEL=tcg ORNI_VM_PROBE_TIMEOUT=60
check "a cached TCG verdict is reused and said in one line" \
  '[ $rc -eq 0 ] && [[ $out == tcg* ]] && [ "$err" = "vcan_vm: $fake_kvm present but a guest did not boot under it (verdict cached for this boot); using TCG" ]'

# A verdict of another boot is not trusted: the probe runs again.
echo "00000000-0000-0000-0000-000000000000 kvm" >"$work/verdict"
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_KERNEL="$work/no-kernel"
check "a verdict from another boot is probed again" \
  '[ $rc -eq 0 ] && [[ $out == tcg* ]] && [ "$(cat "$work/verdict")" = "$boot tcg" ]'
printf 'garbage\n' >"$work/verdict"
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_KERNEL="$work/no-kernel"
check "a malformed verdict is probed again" '[ $rc -eq 0 ] && [ "$(cat "$work/verdict")" = "$boot tcg" ]'

# A guest that starts and then hangs: the one-line timeout names the accelerator used.
fresh
args=(run --timeout 3 -- true)
harness ORNI_VM_ACCEL=tcg ORNI_VM_QEMU_EXTRA=-S
check "a hung guest times out naming its accelerator" \
  '[ $rc -eq 124 ] && [ "$err" = "vcan_vm: timed out after 3 s under tcg before true started (boot hung?)" ]'

# The run itself uses the verdict: a program's status comes back under the chosen TCG.
args=(run -- sh -c 'echo in-guest; exit 3')
harness ORNI_VM_KVM_DEVICE="$fake_kvm" ORNI_VM_PROBE_KERNEL="$work/no-kernel"
check "run falls back to TCG and runs the program" \
  '[ $rc -eq 3 ] && [ "$out" = "in-guest" ] && [ "$err" = "vcan_vm: $fake_kvm present but a guest did not boot under it within 10 s; using TCG" ]'

echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
