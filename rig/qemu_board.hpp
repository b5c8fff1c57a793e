// The rig's real MCU image (firmware/mcu, built by scripts/build_mcu.sh or the orni_mcu_image
// target) booted in QEMU's emulated STM32F405 (`qemu-system-arm -M netduinoplus2`, QEMU 7.2),
// its USART1 on a Unix-domain socket, as a drivers::Link to the host: firmware in the loop.
// The conformance tests (tests/rig/test_conformance.cpp) and `orni rig-sim --firmware qemu` use
// it; what the emulation covers and what it cannot is in docs/firmware.md.
//
// Boot: QEMU is started (fork + exec, its own process group, so a terminal's Ctrl-C reaches
// only us; PR_SET_PDEATHSIG, so it dies with the thread that started it) with
//     -M netduinoplus2 -kernel IMAGE -display none -monitor none
//     -chardev socket,id=usart1,path=DIR/usart1.sock,server=on,wait=on -serial chardev:usart1
// wait=on holds the emulated CPU until we connect, so nothing the board sends is lost; the
// board's USART drops bytes received before the firmware enables it, so the host waits for the
// firmware's ready packet (a status frame, state idle) before it sends anything that matters.
// The constructor returns once that frame has arrived (0.1-0.3 s after launch on a quiet
// machine). QEMU's stdout and stderr go to DIR/qemu.log (its tail is in error messages).
//
// Time: the emulated SysTick keeps wall time (within ~0.6 %), so the firmware's timeouts are
// real time; the host's must be generous, since the emulator competes for the CPU.
//
// Errors: the constructor throws std::runtime_error with one line (image missing, QEMU not
// found or exited, no ready frame in time). Threading: one thread owns a QemuBoard; the link
// it hands out follows drivers::Link's rules.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <memory>
#include <string>

#include "drivers/link.hpp"
#include "protocols/codec.hpp"

namespace orni::rig {

struct QemuBoardOptions {
  std::string image;                              // the MCU image (ELF); empty: default_image()
  std::string qemu = "qemu-system-arm";           // the emulator, looked up in PATH
  std::chrono::milliseconds boot_timeout{10000};  // launch to ready frame
};

class QemuBoard {
 public:
  // The image to boot when none is named: $ORNI_MCU_IMAGE if set, else the path the build
  // compiled in (the orni_mcu_image target's output, or build-arm/emulated/orni_rig.elf without an ARM
  // toolchain).
  static std::string default_image();

  explicit QemuBoard(QemuBoardOptions options = {});
  // Stops QEMU (SIGTERM, then SIGKILL after 2 s) and removes DIR. A link taken from the board
  // goes down (EOF) when QEMU exits.
  ~QemuBoard();
  QemuBoard(const QemuBoard&) = delete;
  QemuBoard& operator=(const QemuBoard&) = delete;

  // The host's link to USART1 (COBS packets, "unix:DIR/usart1.sock"), connected and past the
  // ready frame. Once; afterwards null.
  std::unique_ptr<drivers::Link> take_link();
  const std::string& link_spec() const { return spec_; }

  const std::string& image() const { return image_; }
  std::chrono::microseconds connect_time() const { return connect_time_; }  // launch to connected
  std::chrono::microseconds boot_time() const { return boot_time_; }        // launch to ready frame
  const proto::msg::status& ready_status() const { return ready_; }
  pid_t pid() const { return pid_; }
  // false once QEMU has exited (by itself or stopped).
  bool running();
  // QEMU's exit, for messages: "exited with status N", "killed by signal N" or "running".
  std::string exit_description();
  // The last lines QEMU wrote (stdout and stderr), at most max_bytes.
  std::string log_tail(std::size_t max_bytes = 2000) const;
  // Stops QEMU now (idempotent).
  void stop();

 private:
  [[noreturn]] void fail(const std::string& what);  // stops QEMU, cleans up, throws
  void remove_files();

  std::string image_;
  std::string dir_;
  std::string socket_path_;
  std::string log_path_;
  std::string spec_;
  pid_t pid_ = -1;
  bool exited_ = false;
  int wait_status_ = 0;
  std::unique_ptr<drivers::Link> link_;
  std::chrono::microseconds connect_time_{0};
  std::chrono::microseconds boot_time_{0};
  proto::msg::status ready_{};
};

}  // namespace orni::rig
