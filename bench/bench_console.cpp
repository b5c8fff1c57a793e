// What the live console costs a trial (issue 16): the host's per-trial overhead with the console
// streaming to a page and without it, and the longest heartbeat gap meanwhile.
//
// As bench_trial: the simulated rig in real time on its own thread on the in-process loopback,
// whole trials of a 200 ms table (1.3 s of the trial's own time), with the console on (the Hub
// fed, the Server framing every 20 ms to one WebSocket page that reads everything) or off (no
// server, no page, the session's sink forwarding nothing). Per trial:
//   - wall overhead: run_trial's wall time minus the trial's own 1.3 s;
//   - host CPU: the process's CPU time minus the rig thread's and the page's (a browser is
//     another process): the session's threads, the control thread and, when on, the console's.
#include <benchmark/benchmark.h>
#include <pthread.h>

#include <atomic>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <cmath>
#include <ctime>
#include <thread>

#include "console/hub.hpp"
#include "console/server.hpp"
#include "rig/live.hpp"
#include "rig/session.hpp"
#include "rig/sim_rig.hpp"
#include "rig/trial.hpp"

namespace {

using namespace orni;
using namespace orni::rig;

// Forwards to the hub while on; off, it is as good as no sink.
struct Switch final : LiveSink {
  console::Hub* hub = nullptr;
  std::atomic<bool> on{false};
  void sample(const RigSample& s) override { if (on) hub->sample(s); }
  void status(const RigStatus& s) override { if (on) hub->status(s); }
  void fault(const RigFault& f) override { if (on) hub->fault(f); }
  void event(const RigEvent& e) override { if (on) hub->event(e); }
  void trial_started(std::int64_t i) override { if (on) hub->trial_started(i); }
  void trial_phase(TrialPhase p) override { if (on) hub->trial_phase(p); }
  void trial_ended(const TrialReport& r) override { if (on) hub->trial_ended(r); }
  bool take_stop_request() override { return on && hub->take_stop_request(); }
};

double cpu_s(clockid_t c) {
  timespec t{};
  clock_gettime(c, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}
clockid_t thread_clock(std::thread& t) {
  clockid_t c{};
  pthread_getcpuclockid(t.native_handle(), &c);
  return c;
}

// A page: reads every frame until the server closes.
void page(std::uint16_t port, const std::string& token, std::atomic<std::uint64_t>& frames) {
  namespace beast = boost::beast;
  boost::asio::io_context io;
  beast::websocket::stream<boost::asio::ip::tcp::socket> ws(io);
  ws.next_layer().connect({boost::asio::ip::make_address("127.0.0.1"), port});
  ws.handshake("127.0.0.1", "/ws?token=" + token);
  beast::flat_buffer b;
  beast::error_code ec;
  while (!ec) {
    ws.read(b, ec);
    b.consume(b.size());
    ++frames;
  }
}

TableBuild flap() {
  TableBuild b;
  b.sample_tick_us = 1000;
  b.period_s = 0.2;
  for (int k = 0; k < 200; ++k) {
    b.table.push_back({static_cast<std::uint16_t>(std::lround(1500 + 100 * std::sin(2 * M_PI * k / 200.0))), 1500, 1500});
  }
  return b;
}

void BM_TrialWithConsole(benchmark::State& state) {
  const bool console_on = state.range(0) != 0;
  auto [h, r] = drivers::make_loopback_pair();
  SimRigConfig cfg = default_sim_rig("direct-sine");
  SimRig sim(cfg, *r);
  std::thread runner([&] { sim.run(1.0); });
  console::Hub hub;
  std::unique_ptr<console::Server> server;
  Switch sw;
  sw.hub = &hub;
  sw.on = console_on;
  std::atomic<std::uint64_t> frames{0};
  std::thread reader;
  if (console_on) {
    server = std::make_unique<console::Server>(hub, console::ServerOptions{});
    reader = std::thread([&] { page(server->port(), server->token(), frames); });
  }
  double wall_sum = 0, wall_max = 0, cpu_sum = 0;
  int n = 0;
  std::chrono::microseconds gap{0};
  {
    SessionOptions opt;
    opt.live = &sw;
    Session s(std::move(h), opt);
    s.connect();
    proto::Config c;
    for (std::size_t ch = 0; ch < 3; ++ch) c.channel[ch] = {1150, 1850, 1500, 4800};
    for (std::size_t a = 0; a < 3; ++a) {
      c.gain_uN_per_count[a] = 1000;
      c.offset_counts[a] = static_cast<std::int32_t>(cfg.loadcell.offset_counts[a]);
      c.force_limit_mN[a] = 20000;
    }
    c.watchdog_timeout_ms = 250;
    c.sample_rate_hz = 1000;
    s.configure(c);
    s.tare(100);
    const TableBuild b = flap();
    const std::array<proto::ChannelLimits, 3> lim = {c.channel[0], c.channel[1], c.channel[2]};
    const clockid_t rig_clock = thread_clock(runner);
    const clockid_t page_clock = console_on ? thread_clock(reader) : rig_clock;
    auto host_cpu = [&] {
      return cpu_s(CLOCK_PROCESS_CPUTIME_ID) - cpu_s(rig_clock) -
             (console_on ? cpu_s(page_clock) : 0.0);
    };
    for (auto _ : state) {
      const double cpu0 = host_cpu();
      const auto t0 = std::chrono::steady_clock::now();
      const TrialResult t = run_trial(s, b, TrialSpec{}, 1000, lim, false);
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      cpu_sum += host_cpu() - cpu0;
      if (t.outcome != TrialOutcome::scored) state.SkipWithError(t.reason.c_str());
      wall_sum += wall - 1.3;
      wall_max = std::max(wall_max, wall - 1.3);
      ++n;
    }
    gap = s.stats().longest_heartbeat_gap;
  }
  server.reset();  // closes the page's socket: the reader returns
  if (reader.joinable()) reader.join();
  sim.request_stop();
  runner.join();
  state.counters["wall_overhead_ms"] = 1e3 * wall_sum / std::max(1, n);
  state.counters["wall_overhead_max_ms"] = 1e3 * wall_max;
  state.counters["host_cpu_ms_per_trial"] = 1e3 * cpu_sum / std::max(1, n);
  state.counters["longest_hb_gap_ms"] = static_cast<double>(gap.count()) / 1e3;
  state.counters["frames_to_page"] = static_cast<double>(frames.load());
  state.counters["samples_dropped"] = static_cast<double>(hub.stats().samples_dropped);
}
// 0: no console at all (the session's sink a switch that forwards nothing); 1: the console
// streaming to a page.
BENCHMARK(BM_TrialWithConsole)->Arg(0)->Arg(1)->Iterations(6)->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
