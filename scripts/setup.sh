#!/usr/bin/env bash
# Installs every build and test dependency of Orni from Debian packages.
# Safe to run again: apt only installs what is missing.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config
  libode-dev          # rigid-body physics (double precision, Debian build)
  libeigen3-dev       # geometry in the aerodynamics
  nlohmann-json3-dev  # genome and result files
  libcli11-dev        # command-line parsing of `orni`
  libtomlplusplus-dev # limits files (TOML) of servo calibration
  libgtest-dev libgmock-dev  # tests
  libbenchmark-dev    # bench/
  libsqlite3-dev      # run journal
  libboost-dev        # Boost.Asio serial ports in drivers/, Boost.Beast in console/
  chromium chromium-driver python3-selenium  # the live console's tests in a real browser
  libcairo2-dev       # figures (SVG and PNG)
  libpagmo-dev        # CMA-ES (pagmo2): orni evolve --optimizer cmaes
  libnlopt-cxx-dev    # BOBYQA (NLopt): orni evolve --optimizer bobyqa
  libdlib-dev         # global search (dlib's find_max_global): orni evolve --optimizer dlib
  libopenmpi-dev openmpi-bin  # `orni evolve --mpi` across processes and machines (cluster/)
  sqlite3             # inspecting journals by hand
  librapidcheck-dev   # property tests of the firmware core
  python3-canmatrix   # cross-check of rig.dbc (runs under Debian's /usr/bin/python3)
  clang               # libFuzzer targets (scripts/fuzz.sh)
  gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib  # the rig's MCU
  python3-can         # interop peer: python-can's slcan client and candump log reader
  qemu-system-arm     # the MCU image booted on an emulated STM32F405 (netduinoplus2)
  dfu-util stlink-tools openocd  # flashing a board (scripts/flash_mcu.sh): ROM DFU, ST-LINK
  qemu-system-x86 busybox-static cpio  # a small VM with vcan0 for the SocketCAN tests
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi
echo "setup: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
