// Host overhead per trial and the longest gap between heartbeats under load (issue 6).
//
// The simulated rig runs in real time in its own thread on the in-process loopback; the host
// runs whole trials (baseline, upload, arm, run, capture, disarm, scoring) of a 200 ms table:
// 100 baseline samples + (1 ramp-in + 1 settle + 3 measured + 1 ramp-out) x 0.2 s = 1.3 s of the
// trial's own time. Overhead = wall time of run_trial - those 1.3 s (no cool-down). With
// `load` busy threads spinning on the two cores at the same time, the heartbeat thread's worst
// gap shows what the firmware's watchdog (250 ms in trials) must tolerate.
#include <benchmark/benchmark.h>

#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "rig/session.hpp"
#include "rig/sim_rig.hpp"
#include "rig/trial.hpp"

namespace {

using namespace orni;
using namespace orni::rig;

void BM_TrialOverhead(benchmark::State& state) {
  const int load = static_cast<int>(state.range(0));
  auto [h, r] = drivers::make_loopback_pair();
  SimRigConfig cfg = default_sim_rig("direct-sine");
  SimRig sim(cfg, *r);
  std::thread runner([&] { sim.run(1.0); });
  std::atomic<bool> stop_load{false};
  std::vector<std::thread> burners;
  double overhead_sum = 0, overhead_max = 0;
  long n = 0;
  std::chrono::microseconds worst_gap{0};
  {
    Session s(std::move(h));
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
    TableBuild b;
    b.sample_tick_us = 1000;
    b.period_s = 0.2;
    for (int k = 0; k < 200; ++k) {
      b.table.push_back({static_cast<std::uint16_t>(std::lround(1500 + 100 * std::sin(2 * M_PI * k / 200.0))), 1500, 1500});
    }
    const std::array<proto::ChannelLimits, 3> lim = {c.channel[0], c.channel[1], c.channel[2]};
    for (int i = 0; i < load; ++i) {
      burners.emplace_back([&] {
        volatile double x = 0;
        while (!stop_load.load(std::memory_order_relaxed)) x = x + 1.0;
      });
    }
    TrialSpec spec;
    const double own_s = spec.baseline_samples / 1000.0 +
                         (spec.ramp_in_cycles + spec.settle_cycles + spec.measure_cycles +
                          spec.ramp_out_cycles) * b.period_s;
    for (auto _ : state) {
      const TrialResult t = run_trial(s, b, spec, 1000, lim, false);
      if (t.outcome != TrialOutcome::scored) {
        state.SkipWithError(t.reason.c_str());
        break;
      }
      const double over = t.duration_s - own_s;
      overhead_sum += over;
      overhead_max = std::max(overhead_max, over);
      ++n;
    }
    worst_gap = s.stats().longest_heartbeat_gap;
  }
  stop_load.store(true);
  for (auto& t : burners) t.join();
  sim.request_stop();
  runner.join();
  if (n > 0) {
    state.counters["overhead_mean_ms"] = 1e3 * overhead_sum / static_cast<double>(n);
    state.counters["overhead_max_ms"] = 1e3 * overhead_max;
  }
  state.counters["heartbeat_gap_max_ms"] = std::chrono::duration<double, std::milli>(worst_gap).count();
  state.counters["late_ticks"] = static_cast<double>(sim.stats().late_ticks);
}
BENCHMARK(BM_TrialOverhead)->Arg(0)->Arg(2)->Iterations(4)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace
