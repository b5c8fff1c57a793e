#!/usr/bin/env bash
# A throw-away QEMU VM with vcan0, for testing the SocketCAN link on a host whose kernel has no
# CAN. Debian's own kernel is booted with an initramfs holding busybox, the four CAN modules
# and the program under test with its shared libraries; /init creates vcan0, runs the program
# and powers off. The program's output and exit status come back to the host.
#
#   scripts/vcan_vm.sh fetch
#       Caches Debian's amd64 kernel and its CAN modules in $ORNI_VM_CACHE
#       (default ~/.cache/orni-vcan-vm). Does nothing when the cache is complete.
#   scripts/vcan_vm.sh run [--timeout S] [--file HOSTPATH]... -- PROGRAM [ARGS...]
#       Boots the VM and runs PROGRAM ARGS in it as root, with ORNI_REQUIRE_VCAN=1, in a
#       directory of the host's current path. --file copies a host file to the same path in
#       the guest (repeatable). Exits with PROGRAM's status; 124 when the guest did not finish
#       within S seconds (default 120), 125 when the VM could not be built or booted, 2 on
#       a usage error. ORNI_VM_VERBOSE=1 shows the whole guest console.
#   scripts/vcan_vm.sh accel
#       Prints the accelerator that run would use (kvm or tcg) and why, probing if need be.
#
# The accelerator. A /dev/kvm that opens is no proof that KVM runs a guest: on some hosts QEMU
# takes KVM and the guest never prints a byte (the host logs "kvm-pvm: INTERNAL_ERROR in batch
# emul"), and QEMU's own "-accel kvm -accel tcg" fallback does not help, because KVM did open.
# So KVM is used only after a tiny guest has booted under it and printed a known line within
# ORNI_VM_PROBE_TIMEOUT seconds (default 10); otherwise TCG, with one line saying why. The
# verdict is cached for this boot of the machine (keyed by /proc/sys/kernel/random/boot_id) in
# ORNI_VM_ACCEL_CACHE (default $ORNI_VM_CACHE/accel), so a CI run pays for the probe once.
# ORNI_VM_ACCEL=kvm|tcg overrides the probe and its cache. For the harness's own tests
# (tests/scripts/test_vcan_vm.sh): ORNI_VM_KVM_DEVICE (default /dev/kvm), ORNI_VM_PROBE_ACCEL
# (what the probe tries, default kvm), ORNI_VM_PROBE_KERNEL (default the cached kernel) and
# ORNI_VM_QEMU_EXTRA (more QEMU options, split at spaces, for the probe and the run alike:
# -S, say, freezes the guest's CPU as a hung boot would).
set -euo pipefail

cache=${ORNI_VM_CACHE:-$HOME/.cache/orni-vcan-vm}
# The modules vcan0 and CAN_RAW sockets need, in load order: the package ships no modules.dep,
# so insmod runs by hand, each after what it depends on (fetch checks the order still holds).
can_modules=(can can-raw can-dev vcan)

die() {  # one-line error, then exit with status $1
  local rc=$1
  shift
  echo "vcan_vm: $*" >&2
  exit "$rc"
}

usage() {
  sed -n '7,17s/^# \{0,1\}//p' "$0" >&2
  exit 2
}

# Temporary files of either sub-command live in one directory, removed however we exit. A
# trapped INT/TERM turns into a normal exit so the EXIT trap runs and stops QEMU.
tmp=""
stage=""
qemu_pid=""
filter_pid=""
cleanup() {
  local pid
  for pid in $qemu_pid $filter_pid; do kill "$pid" 2>/dev/null || true; done
  if [ -n "$tmp" ]; then rm -rf "$tmp"; fi
  if [ -n "$stage" ]; then rm -rf "$stage"; fi
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# ---- fetch --------------------------------------------------------------------------------

# Writes the uncompressed kernel inside bzImage $1 to $2. QEMU boots such an ELF directly
# through its PVH entry point, which skips the in-guest decompression: about 1.8 s of a 5.6 s
# run under TCG. Fails (leaving the bzImage to be used) if the payload is not recognised.
extract_vmlinux() {
  local bz=$1 out=$2 setup_sects offset length start magic
  # The boot protocol's setup header: setup_sects at 0x1f1, payload_offset and payload_length
  # at 0x248 and 0x24c; the payload is the compressed kernel followed by its 4-byte size.
  setup_sects=$(od -An -tu1 -j $((0x1f1)) -N1 "$bz" | tr -d ' ')
  [ "$setup_sects" -ne 0 ] || setup_sects=4
  offset=$(od -An -tu4 -j $((0x248)) -N4 "$bz" | tr -d ' ')
  length=$(od -An -tu4 -j $((0x24c)) -N4 "$bz" | tr -d ' ')
  start=$(((setup_sects + 1) * 512 + offset))
  magic=$(od -An -tx1 -j "$start" -N6 "$bz" | tr -d ' \n')
  local decompress
  case $magic in
    fd377a585a00) decompress=(xz -dc) ;;
    28b52ffd*) decompress=(zstd -dcq) ;;
    1f8b*) decompress=(gzip -dc) ;;
    *) return 1 ;;
  esac
  command -v "${decompress[0]}" >/dev/null || return 1
  dd if="$bz" iflag=skip_bytes,count_bytes skip="$start" count=$((length - 4)) bs=1M status=none |
    "${decompress[@]}" >"$out" || return 1
  [ "$(od -An -tx1 -N4 "$out" | tr -d ' \n')" = 7f454c46 ]
}

# A module's dependencies, from the depends= field of its .modinfo section.
module_depends() {
  tr '\0' '\n' <"$1" | sed -n 's/^depends=//p' | tr ',' ' '
}

cmd_fetch() {
  [ $# -eq 0 ] || usage
  if [ -f "$cache/complete" ]; then
    echo "vcan_vm: kernel cached in $cache ($(cat "$cache/complete"))"
    return 0
  fi
  local t0=$SECONDS pkg version
  # linux-image-amd64 is a metapackage; the kernel is in the versioned package it depends on.
  pkg=$(apt-cache depends linux-image-amd64 | sed -n 's/^ *Depends: \(linux-image-[0-9].*\)$/\1/p' |
    head -n 1)
  [ -n "$pkg" ] || die 1 "cannot resolve linux-image-amd64 with apt-cache (run apt-get update?)"
  version=$(apt-cache show --no-all-versions "$pkg" | sed -n 's/^Version: //p' | head -n 1)
  echo "vcan_vm: fetching $pkg $version"

  tmp=$(mktemp -d)
  # apt drops privileges to _apt for downloads, and _apt cannot write to a root-owned mktemp
  # directory; as root, download as root instead of letting apt warn about it.
  local apt_opts=(-q)
  [ "$(id -u)" -ne 0 ] || apt_opts+=(-o APT::Sandbox::User=root)
  (cd "$tmp" && apt-get "${apt_opts[@]}" download "$pkg" >/dev/null) ||
    die 1 "apt-get download $pkg failed"
  dpkg-deb -x "$tmp"/"$pkg"_*.deb "$tmp/pkg"

  # Build the cache next to its final place, then rename it in one step: an interrupted or
  # concurrent fetch never leaves a half-filled cache that looks complete.
  mkdir -p "$(dirname "$cache")"
  stage=$(mktemp -d "$cache.new.XXXXXX")
  local kver moddir
  kver=${pkg#linux-image-}
  moddir=$tmp/pkg/lib/modules/$kver/kernel
  [ -d "$moddir" ] || moddir=$tmp/pkg/usr/lib/modules/$kver/kernel
  [ -d "$moddir" ] || die 1 "no modules for $kver in $pkg"
  mkdir -p "$stage/modules"
  # Every CAN module the package has (for later tests: vxcan, can-isotp, can-gw, ...),
  # decompressed if the package compresses them.
  local rel ko
  for rel in net/can drivers/net/can; do
    mkdir -p "$stage/modules/$rel"
    cp -r "$moddir/$rel/." "$stage/modules/$rel/"
  done
  while IFS= read -r -d '' ko; do
    case $ko in
      *.ko.xz) xz -d "$ko" ;;
      *.ko.zst) zstd -dq --rm "$ko" ;;
      *.ko.gz) gzip -d "$ko" ;;
    esac
  done < <(find "$stage/modules" -name '*.ko.*' -print0)
  # Check that can_modules is still a valid load order for this kernel.
  local m dep loaded=" "
  for m in "${can_modules[@]}"; do
    ko=$(find "$stage/modules" -name "$m.ko" | head -n 1)
    [ -n "$ko" ] || die 1 "$pkg has no $m.ko"
    for dep in $(module_depends "$ko"); do
      [[ $loaded == *" $dep "* ]] || die 1 "$m.ko needs $dep, which is not loaded before it"
    done
    loaded+="$m "
  done

  local bz config image
  bz=$(find "$tmp/pkg/boot" -name 'vmlinuz-*' | head -n 1)
  config=$(find "$tmp/pkg/boot" -name 'config-*' | head -n 1)
  [ -n "$bz" ] || die 1 "no kernel image in $pkg"
  if grep -qx 'CONFIG_PVH=y' "$config" && extract_vmlinux "$bz" "$stage/kernel"; then
    image=vmlinux
  else
    cp "$bz" "$stage/kernel"
    image=bzImage
  fi
  echo "$pkg $version, $image" >"$stage/complete"
  # mv -T refuses to move into an existing directory: a concurrent fetch that finished first
  # wins, and this one's copy is removed on exit.
  if mv -T "$stage" "$cache" 2>/dev/null; then
    stage=""
  else
    [ -f "$cache/complete" ] || die 1 "cannot create $cache"
  fi
  echo "vcan_vm: cached $pkg $version ($image and ${#can_modules[@]} CAN modules to load) in" \
    "$cache in $((SECONDS - t0)) s"
}

# ---- accelerator ---------------------------------------------------------------------------

# QEMU options every guest gets: no network card (-nic none), so the firmware has no iPXE
# option ROM to run; panic=-1 and -no-reboot, so a guest whose /init dies panics, reboots at
# once, and QEMU exits.
qemu_base=(qemu-system-x86_64 -nographic -no-reboot -m 512M -nic none)
qemu_extra=()
read -r -a qemu_extra <<<"${ORNI_VM_QEMU_EXTRA:-}" || true

# A boot of the machine: the kernel's boot_id, new at every boot ("unknown" if unreadable).
boot_id() {
  cat /proc/sys/kernel/random/boot_id 2>/dev/null || echo unknown
}

# Boots a guest whose /init prints a known line and powers off, under accelerator $1, within
# ORNI_VM_PROBE_TIMEOUT seconds. Succeeds only if the line came back.
probe_boot() {
  local accel_opt=$1 kernel deadline busybox
  kernel=${ORNI_VM_PROBE_KERNEL:-$cache/kernel}
  deadline=${ORNI_VM_PROBE_TIMEOUT:-10}
  [ -f "$kernel" ] || return 1
  busybox=$(command -v busybox) || return 1
  tmp=$(mktemp -d)
  mkdir -p "$tmp/root/bin" "$tmp/root/dev"
  cp -L "$busybox" "$tmp/root/bin/busybox"
  printf '%s\n' '#!/bin/busybox sh' \
    '/bin/busybox mount -t devtmpfs dev /dev' \
    'exec </dev/console >/dev/console 2>&1' \
    'echo ORNI-VM-PROBE-OK' \
    '/bin/busybox poweroff -f' >"$tmp/root/init"
  chmod +x "$tmp/root/init"
  (cd "$tmp/root" && find . -print0 | cpio --null -o -H newc -R 0:0 --quiet) >"$tmp/initrd.cpio"
  timeout -k 2 "$deadline" "${qemu_base[@]}" -kernel "$kernel" -initrd "$tmp/initrd.cpio" \
    -append 'console=ttyS0 quiet panic=-1' -accel "$accel_opt" "${qemu_extra[@]}" \
    </dev/null >"$tmp/console.log" 2>&1 || true
  local ok=1
  if grep -aq 'ORNI-VM-PROBE-OK' "$tmp/console.log"; then ok=0; fi
  rm -rf "$tmp"
  tmp=""
  return "$ok"
}

# Sets accel (kvm or tcg) and accel_why (how it was chosen); prints one line when a /dev/kvm
# that opens is not used.
choose_accel() {
  local dev=${ORNI_VM_KVM_DEVICE:-/dev/kvm} verdict_file=${ORNI_VM_ACCEL_CACHE:-$cache/accel}
  local deadline=${ORNI_VM_PROBE_TIMEOUT:-10}
  case ${ORNI_VM_ACCEL:-} in
    kvm | tcg) accel=$ORNI_VM_ACCEL; accel_why="set by ORNI_VM_ACCEL"; return 0 ;;
    "") ;;
    *) die 2 "ORNI_VM_ACCEL wants kvm or tcg, got '$ORNI_VM_ACCEL'" ;;
  esac
  [[ $deadline =~ ^[1-9][0-9]*$ ]] ||
    die 2 "ORNI_VM_PROBE_TIMEOUT wants whole seconds, got '$deadline'"
  if ! { [ -r "$dev" ] && [ -w "$dev" ]; }; then
    accel=tcg
    accel_why="no $dev to open"
    return 0
  fi
  # One probe at a time: the VM tests start together under ctest -j, and the second waits for
  # the first's verdict instead of probing again.
  mkdir -p "$(dirname "$verdict_file")"
  local lock_fd
  exec {lock_fd}>>"$verdict_file.lock"
  flock "$lock_fd"
  local id cached_id="" cached_accel=""
  id=$(boot_id)
  if [ -f "$verdict_file" ]; then read -r cached_id cached_accel <"$verdict_file" || true; fi
  if [ "$cached_id" = "$id" ] && [[ $cached_accel =~ ^(kvm|tcg)$ ]]; then
    accel=$cached_accel
    if [ "$accel" = kvm ]; then
      accel_why="a guest booted under it (cached for this boot in $verdict_file)"
    else
      accel_why="a guest did not boot under $dev (cached for this boot in $verdict_file)"
      echo "vcan_vm: $dev present but a guest did not boot under it (verdict cached for" \
        "this boot); using TCG" >&2
    fi
    exec {lock_fd}>&-
    return 0
  fi
  local t0=$SECONDS
  if probe_boot "${ORNI_VM_PROBE_ACCEL:-kvm}"; then
    accel=kvm
    accel_why="a guest booted under it in $((SECONDS - t0)) s"
  else
    accel=tcg
    accel_why="a guest did not boot under $dev within $deadline s"
    echo "vcan_vm: $dev present but a guest did not boot under it within $deadline s;" \
      "using TCG" >&2
  fi
  # Written beside its final place and renamed: a reader sees a whole verdict or none.
  local part
  part=$(mktemp "$verdict_file.XXXXXX")
  echo "$id $accel" >"$part"
  mv -f "$part" "$verdict_file"
  exec {lock_fd}>&-
}

cmd_accel() {
  [ $# -eq 0 ] || usage
  choose_accel
  echo "$accel ($accel_why)"
}

# ---- run ----------------------------------------------------------------------------------

# Copies host file $1 to the same path under the guest root $2 (dereferencing symlinks).
copy_to_root() {
  mkdir -p "$2$(dirname "$1")"
  cp -L "$1" "$2$1"
}

# Copies every shared library the ELF $1 loads (as ldd resolves them, the dynamic loader
# included) to the same paths under the guest root $2.
copy_libs() {
  local elf=$1 root=$2 out lib
  # ldd fails on a static executable; then there is nothing more to copy.
  out=$(ldd "$elf" 2>/dev/null) || return 0
  if grep -q 'not found' <<<"$out"; then
    die 125 "$elf: missing shared libraries: $(grep 'not found' <<<"$out" | tr -s ' \t\n' ' ')"
  fi
  # Lines are "name => /path (addr)", "/path (addr)", or the vDSO's "name (addr)".
  while read -r lib; do
    [ -z "$lib" ] || [ -e "$root$lib" ] || copy_to_root "$lib" "$root"
  done < <(sed -n -e 's/.*=> \(\/[^ ]*\) (.*/\1/p' -e 's/^[[:space:]]*\(\/[^ ]*\) (.*/\1/p' \
    <<<"$out")
}

# Single-quotes $1 for the guest's shell.
shell_quote() {
  printf "'%s'" "${1//\'/\'\\\'\'}"
}

cmd_run() {
  local timeout_s=120 files=()
  while [ $# -gt 0 ]; do
    case $1 in
      --timeout) [ $# -ge 2 ] || usage; timeout_s=$2; shift 2 ;;
      --file) [ $# -ge 2 ] || usage; files+=("$2"); shift 2 ;;
      --) shift; break ;;
      *) usage ;;
    esac
  done
  [ $# -ge 1 ] || usage
  [[ $timeout_s =~ ^[1-9][0-9]*$ ]] || die 2 "--timeout wants whole seconds, got '$timeout_s'"
  [ -f "$cache/complete" ] ||
    die 125 "no kernel in $cache; run scripts/vcan_vm.sh fetch first"
  choose_accel

  # The program by absolute path (a bare name is looked up in PATH, as a shell would).
  local prog=$1
  shift
  if [[ $prog != */* ]]; then
    local found
    found=$(type -P "$prog") || die 125 "$prog: not found in PATH"
    prog=$found
  fi
  { [ -f "$prog" ] && [ -x "$prog" ]; } || die 125 "$prog: not an executable file"
  prog=$(cd "$(dirname "$prog")" && pwd)/$(basename "$prog")

  tmp=$(mktemp -d)
  local root=$tmp/root
  mkdir -p "$root"/{bin,dev,proc,sys,tmp,lib/modules/orni}
  local busybox
  busybox=$(command -v busybox) || die 125 "busybox not found (install busybox-static)"
  cp -L "$busybox" "$root/bin/busybox"
  copy_libs "$busybox" "$root"  # none for busybox-static
  local m ko
  for m in "${can_modules[@]}"; do
    ko=$(find "$cache/modules" -name "$m.ko" | head -n 1)
    [ -n "$ko" ] || die 125 "$cache has no $m.ko; delete it and run scripts/vcan_vm.sh fetch"
    cp "$ko" "$root/lib/modules/orni/"
  done
  copy_to_root "$prog" "$root"
  copy_libs "$prog" "$root"
  local f
  for f in "${files[@]}"; do
    [ -f "$f" ] || die 125 "--file $f: no such file"
    copy_to_root "$(cd "$(dirname "$f")" && pwd)/$(basename "$f")" "$root"
  done
  mkdir -p "$root$PWD"

  local cmdline arg
  cmdline=$(shell_quote "$prog")
  for arg in "$@"; do cmdline+=" $(shell_quote "$arg")"; done
  # The guest's PID 1. Marker lines frame the program's output on the console: ORNI-VM-BEGIN
  # before it, ORNI-VM-EXIT=<status> after it, ORNI-VM-ERROR=<what> if setting up failed.
  cat >"$root/init" <<EOF
#!/bin/busybox sh
/bin/busybox mount -t devtmpfs dev /dev
# An initramfs without a /dev/console node starts init with no stdio.
exec </dev/console >/dev/console 2>&1
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
# Kernel messages from here on would interleave with the program's output.
dmesg -n 1
fail() { echo "ORNI-VM-ERROR=\$*"; poweroff -f; exit 1; }
for m in ${can_modules[*]}; do
  insmod /lib/modules/orni/\$m.ko || fail "insmod \$m.ko failed"
done
ip link add dev vcan0 type vcan || fail "ip link add dev vcan0 type vcan failed"
ip link set up vcan0 || fail "ip link set up vcan0 failed"
cd $(shell_quote "$PWD")
echo ORNI-VM-BEGIN
env -i PATH=/bin HOME=/tmp TMPDIR=/tmp ORNI_REQUIRE_VCAN=1 $cmdline </dev/null
echo "ORNI-VM-EXIT=\$?"
poweroff -f
EOF
  chmod +x "$root/init"
  # Uncompressed: the kernel unpacks it faster than it would gunzip it under TCG.
  (cd "$root" && find . -print0 | cpio --null -o -H newc -R 0:0 --quiet) >"$tmp/initrd.cpio"

  local qemu=("${qemu_base[@]}" -kernel "$cache/kernel" -initrd "$tmp/initrd.cpio"
    -append 'console=ttyS0 quiet panic=-1' -accel "$accel" "${qemu_extra[@]}")

  # QEMU writes the guest console into a FIFO; the filter prints the program's part of it as it
  # comes and keeps all of it for the verdict. Both run in the background so a trapped signal
  # is handled at once (wait returns), not after QEMU ends.
  mkfifo "$tmp/console"
  : >"$tmp/console.log"
  local verbose=${ORNI_VM_VERBOSE:-0}
  (
    state=boot
    printk='^\[ *[0-9]+\.[0-9]{6}\] '  # a kernel message: "[    5.174925] ..."
    while IFS= read -r line || [ -n "$line" ]; do
      line=${line%$'\r'}
      printf '%s\n' "$line" >>"$tmp/console.log"
      if [ "$verbose" = 1 ]; then printf '%s\n' "$line"; continue; fi
      case $state in
        # The firmware's last words ("Booting from ROM..") have no newline after them.
        boot) [[ $line != *ORNI-VM-BEGIN ]] || state=program ;;
        program)
          # Output that did not end in a newline shares its last line with the marker. Kernel
          # messages (only emergencies pass dmesg -n 1, e.g. "reboot: Power down") are not
          # the program's.
          if [[ $line =~ $printk ]]; then
            :
          elif [[ $line =~ ^(.*)ORNI-VM-EXIT=[0-9]+$ ]]; then
            [ -z "${BASH_REMATCH[1]}" ] || printf '%s\n' "${BASH_REMATCH[1]}"
            state=finished
          else
            printf '%s\n' "$line"
          fi
          ;;
      esac
    done
  ) <"$tmp/console" &
  filter_pid=$!
  timeout -k 5 "$timeout_s" "${qemu[@]}" </dev/null >"$tmp/console" 2>"$tmp/qemu.err" &
  qemu_pid=$!
  local qemu_rc=0
  wait "$qemu_pid" || qemu_rc=$?
  qemu_pid=""
  wait "$filter_pid" || true
  filter_pid=""

  local exit_line error_line
  exit_line=$(grep -a -o 'ORNI-VM-EXIT=[0-9]*$' "$tmp/console.log" | tail -n 1 || true)
  error_line=$(grep -a '^ORNI-VM-ERROR=' "$tmp/console.log" | head -n 1 || true)
  if [ -n "$exit_line" ]; then
    exit "${exit_line#ORNI-VM-EXIT=}"
  elif [ -n "$error_line" ]; then
    die 125 "guest setup failed: ${error_line#ORNI-VM-ERROR=}"
  elif [ "$qemu_rc" -eq 124 ] || [ "$qemu_rc" -eq 137 ]; then
    if grep -qa 'ORNI-VM-BEGIN$' "$tmp/console.log"; then
      die 124 "timed out after $timeout_s s under $accel: $(basename "$prog") did not finish"
    fi
    die 124 "timed out after $timeout_s s under $accel before $(basename "$prog") started" \
      "(boot hung?)"
  elif [ "$qemu_rc" -ne 0 ]; then
    die 125 "qemu failed (status $qemu_rc): $(head -n 1 "$tmp/qemu.err")"
  fi
  die 125 "the guest stopped before $(basename "$prog") finished (boot failure or crash;" \
    "ORNI_VM_VERBOSE=1 shows the console)"
}

case ${1:-} in
  fetch) shift; cmd_fetch "$@" ;;
  run) shift; cmd_run "$@" ;;
  accel) shift; cmd_accel "$@" ;;
  *) usage ;;
esac
