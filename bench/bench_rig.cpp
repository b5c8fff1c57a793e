// Host <-> simulated rig round trip over a pty (issue 4 target: p99 <= 2 ms), for both framings:
// serial (COBS) and SLCAN. The rig runs in real time in its own thread (SimRig::run: the firmware
// core against the stand plant, frames ingested as they arrive); the host sends config_get and
// waits for the config_value, through the same drivers:: links `orni` uses. The stream the rig
// sends meanwhile (load cell and servo frames at 1 kHz, status at 10 Hz) shares the link, as on a
// real session. Reports p50, p99 and max in microseconds.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <thread>
#include <vector>

#include "drivers/link.hpp"
#include "protocols/codec.hpp"
#include "rig/pty_endpoint.hpp"
#include "rig/sim_rig.hpp"

namespace {

namespace proto = orni::proto;
namespace msg = orni::proto::msg;
using namespace orni;

// Waits for a config_value of `key`, dropping the stream frames in between.
bool await_value(drivers::Link& host, std::uint8_t key, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    auto f = host.receive(std::chrono::milliseconds(5));
    if (!f || f->id != static_cast<std::uint16_t>(proto::MessageId::config_value)) continue;
    msg::config_value v{};
    if (proto::decode(*f, v) == proto::Reject::ok && v.key == key) return true;
  }
  return false;
}

void configure_stream(drivers::Link& host) {
  // The whole configuration, so the rig streams load-cell and servo frames at 1 kHz.
  using K = proto::ConfigKey;
  struct Set { K key; std::uint8_t index; std::int32_t value; };
  std::vector<Set> sets;
  for (std::uint8_t ch = 0; ch < 3; ++ch) {
    sets.push_back({K::channel_min_pulse_us, ch, 1000});
    sets.push_back({K::channel_max_pulse_us, ch, 2000});
    sets.push_back({K::channel_rest_pulse_us, ch, 1500});
    sets.push_back({K::channel_max_speed_us_per_s, ch, 5000});
  }
  for (std::uint8_t a = 0; a < 3; ++a) {
    sets.push_back({K::loadcell_gain_uN_per_count, a, 1000});
    sets.push_back({K::loadcell_offset_counts, a, 0});
    sets.push_back({K::force_limit_mN, a, 30000});
  }
  sets.push_back({K::watchdog_timeout_ms, 0, 5000});
  sets.push_back({K::sample_rate_hz, 0, 1000});
  for (std::size_t i = 0; i < sets.size(); ++i) {
    msg::config_set s;
    s.key = static_cast<std::uint8_t>(sets[i].key);
    s.index = sets[i].index;
    s.value = sets[i].value;
    s.commit = i + 1 == sets.size() ? 1 : 0;
    host.send(proto::encode(s));
    await_value(host, s.key, std::chrono::milliseconds(500));
  }
}

void round_trip(benchmark::State& state, rig::PtyFraming framing) {
  auto endpoint = rig::PtyEndpoint::open(framing);
  rig::SimRig sim(rig::default_sim_rig("direct-sine"), *endpoint);
  std::thread runner([&] { sim.run(1.0); });
  std::unique_ptr<drivers::Link> host;
  try {
    host = drivers::open_link(endpoint->host_spec());
  } catch (const std::exception& e) {
    sim.request_stop();
    runner.join();
    state.SkipWithError(e.what());
    return;
  }
  configure_stream(*host);

  std::vector<double> us;
  std::uint64_t lost = 0;
  msg::config_get get;
  get.key = static_cast<std::uint8_t>(proto::ConfigKey::rig_id);
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    host->send(proto::encode(get));
    const bool ok = await_value(*host, get.key, std::chrono::milliseconds(100));
    const auto t1 = std::chrono::steady_clock::now();
    if (!ok) {
      ++lost;
      continue;
    }
    us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
  }
  const drivers::LinkStats hs = host->stats();
  host.reset();
  sim.request_stop();
  runner.join();
  if (us.empty()) {
    state.SkipWithError("no round trip completed");
    return;
  }
  std::sort(us.begin(), us.end());
  auto pct = [&](double p) {
    return us[std::min(us.size() - 1, static_cast<std::size_t>(p * static_cast<double>(us.size())))];
  };
  state.counters["p50_us"] = pct(0.50);
  state.counters["p99_us"] = pct(0.99);
  state.counters["max_us"] = us.back();
  state.counters["lost"] = static_cast<double>(lost);
  state.counters["stream_frames_rx"] = static_cast<double>(hs.frames_received);
  state.counters["decode_errors"] = static_cast<double>(hs.decode_errors);
}

void BM_PtyRoundTripSerial(benchmark::State& state) { round_trip(state, rig::PtyFraming::cobs); }
void BM_PtyRoundTripSlcan(benchmark::State& state) { round_trip(state, rig::PtyFraming::slcan); }
BENCHMARK(BM_PtyRoundTripSerial)->Iterations(3000)->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_PtyRoundTripSlcan)->Iterations(3000)->UseRealTime()->Unit(benchmark::kMicrosecond);

}  // namespace
