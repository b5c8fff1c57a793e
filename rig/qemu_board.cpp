#include "rig/qemu_board.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

#ifndef ORNI_MCU_IMAGE_DEFAULT
#define ORNI_MCU_IMAGE_DEFAULT "build-arm/emulated/orni_rig.elf"
#endif

namespace orni::rig {
namespace {

using Clock = std::chrono::steady_clock;

std::chrono::microseconds since(Clock::time_point t0) {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0);
}

// A fresh private directory for the socket and the log. sockaddr_un holds 107 characters, so
// a long $TMPDIR falls back to /tmp.
std::string make_dir() {
  std::string base = "/tmp";
  if (const char* t = std::getenv("TMPDIR"); t != nullptr && *t != '\0' && std::strlen(t) < 60) {
    base = t;
  }
  std::string templ = base + "/orni-qemu-XXXXXX";
  std::vector<char> buf(templ.begin(), templ.end());
  buf.push_back('\0');
  if (::mkdtemp(buf.data()) == nullptr) {
    throw std::runtime_error("qemu board: cannot create a directory in " + base + ": " +
                             std::strerror(errno));
  }
  return buf.data();
}

}  // namespace

std::string QemuBoard::default_image() {
  if (const char* e = std::getenv("ORNI_MCU_IMAGE"); e != nullptr && *e != '\0') return e;
  return ORNI_MCU_IMAGE_DEFAULT;
}

void QemuBoard::fail(const std::string& what) {
  std::string tail = log_tail(400);
  stop();
  // One line: QEMU's last words joined.
  for (char& c : tail) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  while (!tail.empty() && tail.back() == ' ') tail.pop_back();
  link_.reset();
  remove_files();
  throw std::runtime_error("qemu board: " + what + (tail.empty() ? "" : " (qemu: " + tail + ")"));
}

QemuBoard::QemuBoard(QemuBoardOptions options)
    : image_(options.image.empty() ? default_image() : options.image) {
  struct stat st {};
  if (::stat(image_.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) {
    throw std::runtime_error("qemu board: no MCU image at " + image_ +
                             " (build it with scripts/build_mcu.sh, or set ORNI_MCU_IMAGE)");
  }
  dir_ = make_dir();
  socket_path_ = dir_ + "/usart1.sock";
  log_path_ = dir_ + "/qemu.log";
  spec_ = "unix:" + socket_path_;

  const std::string chardev = "socket,id=usart1,path=" + socket_path_ + ",server=on,wait=on";
  // An ARM guest on an x86 host has no accelerator but TCG; said explicitly, so that no QEMU
  // default or configuration picks another.
  std::vector<std::string> args = {options.qemu, "-M",       "netduinoplus2", "-accel",  "tcg",
                                   "-kernel",    image_,     "-display",      "none",    "-monitor",
                                   "none",       "-chardev", chardev,         "-serial", "chardev:usart1"};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  // Everything the child needs is prepared before fork: after it only async-signal-safe calls.
  const int log_fd = ::open(log_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  const int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (log_fd < 0 || null_fd < 0) {
    if (log_fd >= 0) ::close(log_fd);
    if (null_fd >= 0) ::close(null_fd);
    ::rmdir(dir_.c_str());
    throw std::runtime_error("qemu board: cannot open " + log_path_ + ": " + std::strerror(errno));
  }
  const pid_t parent = ::getpid();
  const auto t0 = Clock::now();
  pid_ = ::fork();
  if (pid_ == 0) {
    ::setpgid(0, 0);  // a terminal's Ctrl-C goes to orni, which stops QEMU in order
    ::prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (::getppid() != parent) ::_exit(126);  // the parent died before prctl
    ::dup2(null_fd, 0);
    ::dup2(log_fd, 1);
    ::dup2(log_fd, 2);
    ::execvp(argv[0], argv.data());
    const char msg[] = "exec failed: cannot run the emulator\n";
    [[maybe_unused]] const auto n = ::write(2, msg, sizeof msg - 1);
    ::_exit(127);
  }
  const int fork_errno = errno;
  ::close(log_fd);
  ::close(null_fd);
  if (pid_ < 0) {
    remove_files();
    throw std::runtime_error(std::string("qemu board: fork: ") + std::strerror(fork_errno));
  }

  // Connect as soon as QEMU listens (it creates the socket before it waits for us).
  const auto deadline = t0 + options.boot_timeout;
  std::string last_error;
  while (!link_) {
    if (!running()) fail(options.qemu + " " + exit_description() + " before listening");
    if (Clock::now() > deadline) fail("no connection to " + socket_path_ + ": " + last_error);
    if (::access(socket_path_.c_str(), F_OK) == 0) {
      try {
        link_ = drivers::open_link(spec_);
        break;
      } catch (const std::runtime_error& e) {
        last_error = e.what();
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  connect_time_ = since(t0);

  // The ready packet: the first status frame, state idle.
  for (;;) {
    const auto left =
        std::chrono::duration_cast<std::chrono::microseconds>(deadline - Clock::now());
    if (left.count() <= 0)
      fail("no ready status frame within " + std::to_string(options.boot_timeout.count()) + " ms");
    auto f = link_->receive(std::min(left, std::chrono::microseconds(20000)));
    if (!f) {
      if (!link_->up() || !running())
        fail("QEMU " + exit_description() + " before the ready frame");
      continue;
    }
    proto::msg::status s{};
    if (f->id == static_cast<std::uint16_t>(proto::msg::status::kId) &&
        proto::decode(*f, s) == proto::Reject::ok) {
      ready_ = s;
      break;
    }
  }
  boot_time_ = since(t0);
}

QemuBoard::~QemuBoard() {
  link_.reset();
  stop();
  remove_files();
}

void QemuBoard::remove_files() {
  ::unlink(socket_path_.c_str());
  ::unlink(log_path_.c_str());
  ::rmdir(dir_.c_str());
}

std::unique_ptr<drivers::Link> QemuBoard::take_link() {
  return std::move(link_);
}

bool QemuBoard::running() {
  if (pid_ <= 0 || exited_) return false;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    exited_ = true;
    wait_status_ = status;
    return false;
  }
  return true;
}

std::string QemuBoard::exit_description() {
  if (running()) return "running";
  if (pid_ <= 0) return "not started";
  if (WIFEXITED(wait_status_))
    return "exited with status " + std::to_string(WEXITSTATUS(wait_status_));
  if (WIFSIGNALED(wait_status_))
    return "killed by signal " + std::to_string(WTERMSIG(wait_status_));
  return "ended";
}

std::string QemuBoard::log_tail(std::size_t max_bytes) const {
  std::ifstream in(log_path_, std::ios::binary);
  if (!in) return {};
  std::stringstream ss;
  ss << in.rdbuf();
  std::string s = ss.str();
  if (s.size() > max_bytes) s = s.substr(s.size() - max_bytes);
  return s;
}

void QemuBoard::stop() {
  if (!running()) return;
  ::kill(pid_, SIGTERM);
  const auto deadline = Clock::now() + std::chrono::seconds(2);
  while (running()) {
    if (Clock::now() > deadline) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      if (::waitpid(pid_, &status, 0) == pid_) {
        exited_ = true;
        wait_status_ = status;
      }
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

}  // namespace orni::rig
