// `orni rig-sim`: the simulated rig served on a link until Ctrl-C; with `--firmware qemu`, the
// real MCU image booted in QEMU and bridged to that link.
#include <limits.h>
#include <poll.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <functional>
#include <atomic>
#include <cmath>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <memory>
#include <random>
#include <string>
#include <thread>

#include "apps/checks.hpp"
#include "apps/commands.hpp"
#include "apps/live_console.hpp"
#include "drivers/link.hpp"
#include "protocols/codec.hpp"
#include "rig/link_bridge.hpp"
#include "rig/pty_endpoint.hpp"
#include "rig/qemu_board.hpp"
#include "rig/sim_rig.hpp"

namespace orni::app {
namespace {

rig::SimRig* g_rig = nullptr;
std::atomic<bool> g_stop{false};

extern "C" void on_stop_signal(int) {
  g_stop.store(true);
  if (g_rig != nullptr) g_rig->request_stop();
}

std::string default_log_path() {
  char buf[64];
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::strftime(buf, sizeof buf, "rig-sim-%Y%m%d-%H%M%S.log", &tm);
  return buf;
}

rig::LogRotation log_rotation(const RigSimArgs& a) {
  return {static_cast<std::uint64_t>(std::llround(a.log_max_mb * 1e6)), a.log_keep};
}

// " (rotated at 64 MB, 3 kept: at most 256 MB)", or " (not rotated)".
std::string rotation_note(const RigSimArgs& a) {
  if (a.log_max_mb <= 0) return " (not rotated: it grows ~100 kB/s at 1 kHz)";
  char buf[128];
  std::snprintf(buf, sizeof buf, " (rotated at %g MB, %d kept: at most %g MB)", a.log_max_mb,
                a.log_keep, a.log_max_mb * (a.log_keep + 1));
  return buf;
}

// --pty-link PATH: nothing may be there yet. A symlink left there is never taken over: after a
// rig-sim was killed (SIGKILL: no chance to remove it) it names a pty that is gone, or, worse,
// one that has since been given to another program or another rig-sim, and a host opening the
// old path would talk to that instead. The operator removes it, knowing which rig is which.
void require_free_pty_link(const std::string& path) {
  if (path.empty()) return;
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) {
    if (errno != ENOENT) throw UsageError("--pty-link " + path + ": " + std::strerror(errno));
    require_output_file("--pty-link", path);  // its directory exists
    return;
  }
  if (!S_ISLNK(st.st_mode)) {
    throw UsageError("--pty-link " + path + " exists and is not a symlink; not replacing it");
  }
  char target[PATH_MAX] = {};
  const ssize_t n = ::readlink(path.c_str(), target, sizeof target - 1);
  const std::string to = n > 0 ? std::string(target, static_cast<std::size_t>(n)) : "?";
  struct stat t {};
  if (::stat(path.c_str(), &t) != 0) {
    throw UsageError("--pty-link " + path + " is a stale symlink to " + to +
                     ", which is gone (a rig-sim killed before it could remove it); remove it, "
                     "then start again");
  }
  throw UsageError("--pty-link " + path + " already links to " + to +
                   " (another rig-sim's pty, or a stale link to a pty that is now someone "
                   "else's); remove it if no rig-sim serves it, or choose another path");
}

// The checks every rig-sim makes before it opens or writes anything.
void check_rig_sim_files(const RigSimArgs& a) {
  require_log_iface("--log-iface", a.log_iface);
  if (!a.log.empty()) require_output_file("--log", a.log);
  if (!a.flash.empty()) require_output_file("--flash", a.flash);
  if (!a.image.empty()) require_input_file("--image", a.image);
  if (a.link == "pty" || a.link == "slcan-pty") {
    require_free_pty_link(a.pty_link);
  } else if (!a.pty_link.empty()) {
    throw UsageError("--pty-link is for --link pty or slcan-pty");
  }
}

// The rig's end of the link: a pty (COBS or an emulated SLCAN adapter) or a host driver link.
// `connect` gets what a host connects with; `pty` the endpoint when it is one.
std::unique_ptr<drivers::Link> open_rig_end(const RigSimArgs& a, rig::PtyEndpoint*& pty,
                                            std::string& connect) {
  pty = nullptr;
  if (a.link == "pty" || a.link == "slcan-pty") {
    auto ep = rig::PtyEndpoint::open(
        a.link == "pty" ? rig::PtyFraming::cobs : rig::PtyFraming::slcan, a.pty_link);
    pty = ep.get();
    connect = ep->host_spec();
    return ep;
  }
  if (a.link == "loopback") {
    throw UsageError("--link loopback is in-process only (tests); use pty, slcan-pty, "
                     "socketcan:IF, serial:PATH@BAUD or slcan:PATH");
  }
  try {
    drivers::parse_link_spec(a.link);
  } catch (const std::invalid_argument& e) {
    throw UsageError(std::string("--link: ") + e.what());
  }
  connect = a.link;
  return drivers::open_link(a.link);  // runtime_error: exit 1 with its one line
}

// What --firmware qemu refuses: the options of the simulated stand.
void check_qemu_args(const RigSimArgs& a) {
  if (!a.console.empty()) {
    throw UsageError("--console shows the simulated stand's truth: --firmware core only");
  }
  if (a.list || a.preset != "direct-sine" || !a.preset_overrides.empty() ||
      !a.rig_settings.empty() || a.stops_seed != 0 || a.speed != 1.0 || a.gap != "none") {
    throw UsageError("--firmware qemu runs the MCU image on its own: --preset, --set, --rig, "
                     "--gap, --stops-seed, --speed and --list belong to the simulated stand");
  }
}

// The board's state changes and faults, printed as its status frames tell them (t_s: seconds
// since the start).
struct StatusWatch {
  std::function<double()> t_s;
  proto::State last_state = proto::State::idle;
  proto::FaultCode last_fault = proto::FaultCode::none;

  void operator()(rig::LinkBridge::Direction d, const proto::Frame& f) {
    if (d != rig::LinkBridge::Direction::rig_to_host) return;
    proto::msg::status st{};
    if (f.id != static_cast<std::uint16_t>(proto::msg::status::kId) ||
        proto::decode(f, st) != proto::Reject::ok) {
      return;
    }
    const auto s = static_cast<proto::State>(st.state);
    const auto fc = static_cast<proto::FaultCode>(st.fault_code);
    if (fc != proto::FaultCode::none && fc != last_fault) {
      std::printf("rig-sim: t=%.3f s fault %s\n", t_s(), proto::to_string(fc));
    }
    if (s != last_state) {
      std::printf("rig-sim: t=%.3f s %s -> %s\n", t_s(), proto::to_string(last_state), proto::to_string(s));
    }
    std::fflush(stdout);
    last_state = s;
    last_fault = fc;
  }
};

// Serves until Ctrl-C, --duration, QEMU's end or the served link's: 1 when QEMU ended.
int serve_qemu(const RigSimArgs& a, rig::QemuBoard& board, const drivers::Link& usart,
               const rig::LinkBridge& bridge, const std::function<double()>& t_s) {
  g_stop.store(false);
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  int status = 0;
  while (!g_stop.load()) {
    if (a.duration_s > 0 && t_s() >= a.duration_s) break;
    if (!board.running() || !usart.up()) {
      std::fprintf(stderr, "orni: rig-sim: QEMU %s\n", board.exit_description().c_str());
      status = 1;
      break;
    }
    if (bridge.done()) {
      std::printf("rig-sim: t=%.3f s the served link went down\n", t_s());
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  return status;
}

void print_qemu_summary(double t_s, const rig::LinkBridge& bridge, const drivers::LinkStats& served,
                        const drivers::LinkStats& board_link, std::uint64_t lines) {
  using Dir = rig::LinkBridge::Direction;
  std::printf("rig-sim: stopped after %.3f s: %llu frames to the host, %llu to the board, %llu "
              "decode errors on the served link, %llu from the board, %llu receive-queue "
              "overflows on the served link, %llu from the board; %llu lines logged\n",
              t_s, static_cast<unsigned long long>(bridge.forwarded(Dir::rig_to_host)),
              static_cast<unsigned long long>(bridge.forwarded(Dir::host_to_rig)),
              static_cast<unsigned long long>(served.decode_errors),
              static_cast<unsigned long long>(board_link.decode_errors),
              static_cast<unsigned long long>(served.rx_overflows),
              static_cast<unsigned long long>(board_link.rx_overflows),
              static_cast<unsigned long long>(lines));
}

// --firmware qemu: the MCU image in QEMU's STM32F405, its USART1 bridged frame by frame to the
// served link. State changes and faults are printed from the status and fault frames it sends.
int run_rig_sim_qemu(const RigSimArgs& a) {
  check_qemu_args(a);
  check_rig_sim_files(a);
  rig::PtyEndpoint* pty = nullptr;
  std::string connect;
  std::unique_ptr<drivers::Link> link = open_rig_end(a, pty, connect);

  rig::QemuBoardOptions opt;
  opt.image = a.image;
  rig::QemuBoard board(opt);  // runtime_error: exit 1 with its one line
  std::unique_ptr<drivers::Link> usart = board.take_link();

  const std::string log_path = a.log.empty() ? default_log_path() : a.log;
  rig::CandumpLog log(log_path, a.log_iface, log_rotation(a));
  std::printf("rig-sim: MCU image %s in qemu-system-arm -M netduinoplus2 (pid %d), ready %.2f s "
              "after launch\n",
              board.image().c_str(), static_cast<int>(board.pid()),
              static_cast<double>(board.boot_time().count()) * 1e-6);
  std::printf("rig-sim: session log %s%s\n", log_path.c_str(), rotation_note(a).c_str());
  std::printf("rig-sim: connect with %s\n", connect.c_str());
  std::fflush(stdout);

  const auto t0 = std::chrono::steady_clock::now();
  const std::function<double()> t_s = [t0] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  rig::LinkBridge bridge(*usart, *link, &log, StatusWatch{t_s});
  const int status = serve_qemu(a, board, *usart, bridge, t_s);
  bridge.stop();
  board.stop();
  log.flush();
  print_qemu_summary(t_s(), bridge, link->stats(), usart->stats(), log.lines());
  return status;
}

bool sets_rig_id(const std::vector<std::string>& settings) {
  for (const std::string& s : settings) {
    if (s.rfind("rig.id=", 0) == 0) return true;
  }
  return false;
}

// A random rig id: never 0, never 1 (what every simulated rig used to be, and what in-process
// test rigs still are), never the MCU image's.
std::uint32_t random_rig_id() {
  std::random_device rd;
  for (;;) {
    const std::uint32_t id = rd();
    if (id > 1 && id != 0x0F405001u) return id;
  }
}

// One console line: `load.mass_AXIS_g=G` puts a calibration mass of G grams on the stand along
// AXIS (signed: the way it pulls; 0 takes it off), as an operator hangs one for `orni calibrate
// loadcell`. `estop.press=1` (0) presses (releases) the e-stop button, `estop.open=1` (0) opens
// (closes) its loop, as an operator does for `orni rig bringup`. The answer is one line on stdout.
std::string console_line(rig::SimRig& sim, const std::string& line) {
  static const char* const axes[] = {"x", "y", "z"};
  for (const char* key : {"estop.press=", "estop.open="}) {
    if (line.rfind(key, 0) != 0) continue;
    const std::string v = line.substr(std::string(key).size());
    if (v != "0" && v != "1") return "rig-sim: console: " + std::string(key) + v + ": not 0 or 1";
    const bool on = v == "1";
    if (key[6] == 'p') sim.press_estop(on); else sim.open_estop_circuit(on);
    return std::string("rig-sim: console: the e-stop ") +
           (key[6] == 'p' ? (on ? "pressed" : "released") : (on ? "loop open" : "loop closed"));
  }
  for (int a = 0; a < 3; ++a) {
    const std::string key = std::string("load.mass_") + axes[a] + "_g=";
    if (line.rfind(key, 0) != 0) continue;
    const std::string v = line.substr(key.size());
    const std::string why = number_problem(v, -1e5, 1e5);
    if (!why.empty()) return "rig-sim: console: " + key.substr(0, key.size() - 1) + ": " + why;
    const double g = std::stod(v);
    sim.place_mass(a, g);
    char buf[128];
    if (g == 0) {
      std::snprintf(buf, sizeof buf, "rig-sim: console: no mass on the stand");
    } else {
      std::snprintf(buf, sizeof buf, "rig-sim: console: %g g on the stand, pulling %s%s", std::abs(g),
                    g > 0 ? "+" : "-", axes[a]);
    }
    return buf;
  }
  return "rig-sim: console: '" + line +
         "' is not load.mass_x_g=G, load.mass_y_g=G or load.mass_z_g=G (grams, signed), "
         "estop.press=0|1 or estop.open=0|1";
}

// The console: lines on stdin until it ends or the rig-sim stops (polled, so Ctrl-C is never
// held up by a read).
void run_console(rig::SimRig& sim) {
  std::string pending;
  while (!g_stop.load()) {
    pollfd p{0, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    char buf[256];
    const ssize_t n = ::read(0, buf, sizeof buf);
    if (n <= 0) return;  // ended (or /dev/null): no console
    pending.append(buf, static_cast<std::size_t>(n));
    for (std::size_t nl; (nl = pending.find('\n')) != std::string::npos;) {
      std::string line = pending.substr(0, nl);
      pending.erase(0, nl + 1);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (line.empty()) continue;
      std::printf("%s\n", console_line(sim, line).c_str());
      std::fflush(stdout);
    }
  }
}

}  // namespace

std::string rig_sim_summary(double t_s, const rig::SimRigStats& st, const drivers::LinkStats& ls,
                            std::uint64_t lines) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "rig-sim: stopped at t=%.3f s: %llu frames in, %llu out, %llu dropped by "
                "injection, %llu decode errors, %llu receive-queue overflows, %llu late ticks; "
                "%llu lines logged",
                t_s, static_cast<unsigned long long>(st.frames_in),
                static_cast<unsigned long long>(st.frames_out),
                static_cast<unsigned long long>(st.dropped_in + st.dropped_out),
                static_cast<unsigned long long>(ls.decode_errors),
                static_cast<unsigned long long>(ls.rx_overflows),
                static_cast<unsigned long long>(st.late_ticks),
                static_cast<unsigned long long>(lines));
  return buf;
}

namespace {

// The simulated rig's truth for the live console, every tick: the force on the cell, the
// pulses commanded, the horns' positions; the core's state and fault every 20 ticks.
void publish_truth(console::Hub& hub, const rig::SimRig& r, std::uint64_t tick) {
  rig::RigSample s;
  s.seq = static_cast<std::uint16_t>(tick);
  s.index = static_cast<std::uint32_t>(tick);
  for (int a = 0; a < 3; ++a) {
    const auto i = static_cast<std::size_t>(a);
    const double mN = std::clamp(r.true_force_N()[a] * 1000.0, -32768.0, 32767.0);
    s.force_mN[i] = static_cast<std::int16_t>(std::lround(mN));
    s.commanded_us[i] = r.commanded_pulse_us(a);
    s.measured_us[i] = static_cast<std::uint16_t>(std::lround(std::clamp(r.servo_position_us(a), 0.0, 65535.0)));
  }
  hub.sample(s);
  if (tick % 20 != 0) return;
  rig::RigStatus st;
  st.valid = true;
  st.state = r.core().state();
  st.fault = r.core().fault_code();
  hub.status(st);
}

// The simulated rig --preset, --gap, --rig, --stops-seed and --flash make, with its id: the one
// set with --rig rig.id=N, else the one its --flash file stored, else a random one (every
// simulated rig its own, so that a limits file, a journal or a stale path made for one is
// refused by another). id_source says which.
rig::SimRigConfig rig_sim_config(const RigSimArgs& a, std::string& id_source) {
  rig::SimRigConfig cfg;
  try {
    cfg = rig::default_sim_rig(a.preset);
    rig::apply_gap(cfg, a.gap);
    cfg.preset_overrides = a.preset_overrides;
    for (const auto& s : a.rig_settings) rig::set_sim_rig(cfg, s);
    if (a.stops_seed != 0) {
      // Hidden stops 50..250 us inside the standard 1000..2000 us servo travel.
      rig::randomize_stops(cfg, a.stops_seed, 1000, 2000, 50, 250);
    }
    cfg.flash_file = a.flash;
    rig::check_sim_rig(cfg);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  check_rig_sim_files(a);
  id_source = "set by --rig rig.id";
  if (!sets_rig_id(a.rig_settings)) {
    if (const auto stored = rig::stored_rig_id(a.flash, cfg.identity.tick_us)) {
      cfg.identity.rig_id = *stored;
      id_source = "stored in " + a.flash;
    } else {
      cfg.identity.rig_id = random_rig_id();
      id_source = "random; --rig rig.id=N fixes it";
    }
  }
  return cfg;
}

void print_rig_sim_start(const RigSimArgs& a, const rig::SimRigConfig& cfg, const rig::SimRig& sim,
                         const std::string& id_source, const std::string& log_path,
                         const std::string& connect) {
  std::printf("rig-sim: rig %u (%s), %s on the stand, tick %u us, %.3gx real time\n",
              cfg.identity.rig_id, id_source.c_str(), cfg.preset.c_str(), cfg.identity.tick_us,
              a.speed);
  std::printf("rig-sim: session log %s%s\n", log_path.c_str(), rotation_note(a).c_str());
  if (!a.flash.empty()) {
    const fw::StoredConfig sc = sim.core().stored_config();
    std::printf("rig-sim: flash %s: %s\n", a.flash.c_str(),
                sc == fw::StoredConfig::loaded    ? "stored configuration loaded"
                : sc == fw::StoredConfig::invalid ? "invalid image ignored, unconfigured"
                                                  : "nothing stored, unconfigured");
  }
  std::printf("rig-sim: connect with %s\n", connect.c_str());
  std::fflush(stdout);
}

// Every tick of the simulated rig: its truth to the live console, its state changes, faults
// and an injected link cut printed.
struct TickReport {
  const std::unique_ptr<LiveConsole>& live;
  proto::State last_state;
  proto::FaultCode last_fault;
  bool said_cut = false;
  std::uint64_t ticks = 0;

  void operator()(const rig::SimRig& r) {
    if (live) publish_truth(live->hub, r, ticks++);
    const proto::State s = r.core().state();
    const proto::FaultCode f = r.core().fault_code();
    if (s != last_state || f != last_fault) {
      if (f != proto::FaultCode::none && f != last_fault) {
        if (live) live->hub.fault({f, last_state, 255, 0});
        std::printf("rig-sim: t=%.3f s fault %s\n", r.time_s(), proto::to_string(f));
      }
      if (s != last_state) {
        std::printf("rig-sim: t=%.3f s %s -> %s\n", r.time_s(), proto::to_string(last_state),
                    proto::to_string(s));
      }
      std::fflush(stdout);
      last_state = s;
      last_fault = f;
    }
    if (r.link_cut() && !said_cut) {
      std::printf("rig-sim: t=%.3f s link cut (injected)\n", r.time_s());
      std::fflush(stdout);
      said_cut = true;
    }
  }
};

}  // namespace

int run_rig_sim(const RigSimArgs& a) {
  if (a.firmware == "qemu") return run_rig_sim_qemu(a);
  if (a.firmware != "core") throw UsageError("--firmware: core or qemu, not '" + a.firmware + "'");
  if (!a.image.empty()) throw UsageError("--image is for --firmware qemu");
  std::string id_source;
  const rig::SimRigConfig cfg = rig_sim_config(a, id_source);
  if (a.list) {
    for (const auto& [k, v] : rig::sim_rig_settings(cfg)) {
      std::printf("%-34s %-14s # %s\n", k.c_str(), v.c_str(),
                  std::string(rig::sim_rig_setting_doc(k)).c_str());
    }
    return 0;
  }

  // The rig's end of the link.
  rig::PtyEndpoint* pty = nullptr;
  std::string connect;
  std::unique_ptr<drivers::Link> link = open_rig_end(a, pty, connect);

  const auto live = start_console(a.console, "orni rig-sim (the simulated rig's truth)");
  const std::string log_path = a.log.empty() ? default_log_path() : a.log;
  rig::CandumpLog log(log_path, a.log_iface, log_rotation(a));
  rig::SimRig sim(cfg, *link, &log);
  if (pty != nullptr) sim.set_link_cutter([pty] { pty->cut(); });

  print_rig_sim_start(a, cfg, sim, id_source, log_path, connect);

  g_rig = &sim;
  g_stop.store(false);
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  std::thread console([&sim] { run_console(sim); });

  sim.run(a.speed, a.duration_s, TickReport{live, sim.core().state(), sim.core().fault_code()});
  g_stop.store(true);
  console.join();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  g_rig = nullptr;

  std::printf("%s\n", rig_sim_summary(sim.time_s(), sim.stats(), link->stats(), log.lines()).c_str());
  return 0;
}

}  // namespace orni::app
