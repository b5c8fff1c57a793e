// `orni rig-sim`: the simulated rig served on a link until Ctrl-C.
#include <csignal>
#include <cstdio>
#include <ctime>
#include <memory>
#include <string>

#include "apps/commands.hpp"
#include "drivers/link.hpp"
#include "rig/pty_endpoint.hpp"
#include "rig/sim_rig.hpp"

namespace orni::app {
namespace {

rig::SimRig* g_rig = nullptr;

extern "C" void on_stop_signal(int) {
  if (g_rig != nullptr) g_rig->request_stop();
}

const char* state_name(proto::State s) {
  switch (s) {
    case proto::State::idle: return "idle";
    case proto::State::armed: return "armed";
    case proto::State::running: return "running";
    case proto::State::fault: return "fault";
  }
  return "?";
}

const char* fault_name(proto::FaultCode f) {
  switch (f) {
    case proto::FaultCode::none: return "none";
    case proto::FaultCode::estop_message: return "estop_message";
    case proto::FaultCode::estop_input: return "estop_input";
    case proto::FaultCode::watchdog: return "watchdog";
    case proto::FaultCode::over_force: return "over_force";
    case proto::FaultCode::stale_loadcell: return "stale_loadcell";
    case proto::FaultCode::protocol_version: return "protocol_version";
    case proto::FaultCode::internal: return "internal";
  }
  return "?";
}

std::string default_log_path() {
  char buf[64];
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::strftime(buf, sizeof buf, "rig-sim-%Y%m%d-%H%M%S.log", &tm);
  return buf;
}

}  // namespace

int run_rig_sim(const RigSimArgs& a) {
  rig::SimRigConfig cfg;
  try {
    cfg = rig::default_sim_rig(a.preset);
    cfg.preset_overrides = a.preset_overrides;
    for (const auto& s : a.rig_settings) rig::set_sim_rig(cfg, s);
    if (a.stops_seed != 0) {
      // Hidden stops 50..250 us inside the standard 1000..2000 us servo travel.
      rig::randomize_stops(cfg, a.stops_seed, 1000, 2000, 50, 250);
    }
    rig::check_sim_rig(cfg);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  if (a.list) {
    for (const auto& [k, v] : rig::sim_rig_settings(cfg)) {
      std::printf("%-34s %-14s # %s\n", k.c_str(), v.c_str(),
                  std::string(rig::sim_rig_setting_doc(k)).c_str());
    }
    return 0;
  }

  // The rig's end of the link.
  std::unique_ptr<drivers::Link> link;
  rig::PtyEndpoint* pty = nullptr;
  std::string connect;
  if (a.link == "pty" || a.link == "slcan-pty") {
    auto ep = rig::PtyEndpoint::open(
        a.link == "pty" ? rig::PtyFraming::cobs : rig::PtyFraming::slcan, a.pty_link);
    pty = ep.get();
    connect = ep->host_spec();
    link = std::move(ep);
  } else if (a.link == "loopback") {
    throw UsageError("--link loopback is in-process only (tests); use pty, slcan-pty, "
                     "socketcan:IF, serial:PATH@BAUD or slcan:PATH");
  } else {
    try {
      drivers::parse_link_spec(a.link);
    } catch (const std::invalid_argument& e) {
      throw UsageError(std::string("--link: ") + e.what());
    }
    link = drivers::open_link(a.link);  // runtime_error: exit 1 with its one line
    connect = a.link;
  }

  const std::string log_path = a.log.empty() ? default_log_path() : a.log;
  rig::CandumpLog log(log_path, a.log_iface);
  rig::SimRig sim(cfg, *link, &log);
  if (pty != nullptr) sim.set_link_cutter([pty] { pty->cut(); });

  std::printf("rig-sim: rig %u, %s on the stand, tick %u us, %.3gx real time\n",
              cfg.identity.rig_id, cfg.preset.c_str(), cfg.identity.tick_us, a.speed);
  std::printf("rig-sim: session log %s\n", log_path.c_str());
  std::printf("rig-sim: connect with %s\n", connect.c_str());
  std::fflush(stdout);

  g_rig = &sim;
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);

  proto::State last_state = sim.core().state();
  proto::FaultCode last_fault = sim.core().fault_code();
  bool said_cut = false;
  sim.run(a.speed, a.duration_s, [&](const rig::SimRig& r) {
    const proto::State s = r.core().state();
    const proto::FaultCode f = r.core().fault_code();
    if (s != last_state || f != last_fault) {
      if (f != proto::FaultCode::none && f != last_fault) {
        std::printf("rig-sim: t=%.3f s fault %s\n", r.time_s(), fault_name(f));
      }
      if (s != last_state) {
        std::printf("rig-sim: t=%.3f s %s -> %s\n", r.time_s(), state_name(last_state),
                    state_name(s));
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
  });
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  g_rig = nullptr;

  const rig::SimRigStats& st = sim.stats();
  const drivers::LinkStats ls = link->stats();
  std::printf("rig-sim: stopped at t=%.3f s: %llu frames in, %llu out, %llu dropped by "
              "injection, %llu decode errors, %llu late ticks; %llu lines logged\n",
              sim.time_s(), static_cast<unsigned long long>(st.frames_in),
              static_cast<unsigned long long>(st.frames_out),
              static_cast<unsigned long long>(st.dropped_in + st.dropped_out),
              static_cast<unsigned long long>(ls.decode_errors),
              static_cast<unsigned long long>(st.late_ticks),
              static_cast<unsigned long long>(log.lines()));
  return 0;
}

}  // namespace orni::app
