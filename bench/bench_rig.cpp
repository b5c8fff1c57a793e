// Host <-> simulated rig round trip over a pty (issue 4 target: p99 <= 2 ms), for both framings:
// serial (COBS) and SLCAN. The rig runs in real time in its own thread (SimRig::run: the firmware
// core against the stand plant, frames ingested as they arrive); the host sends config_get and
// waits for the config_value, through the same drivers:: links `orni` uses. The stream the rig
// sends meanwhile (load cell and servo frames at 1 kHz, status at 10 Hz) shares the link, as on a
// real session. Reports p50, p99 and max in microseconds.
//
// The MCU image in QEMU (rig::QemuBoard; skipped without an image): boot to the ready frame, the
// same round trip over the emulated USART1 with the stream at 100 Hz (what the conformance
// tests configure), and a full 512 x 3 table upload (host -> board throughput).
#include <benchmark/benchmark.h>

#include <sys/stat.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <thread>
#include <vector>

#include "drivers/link.hpp"
#include "protocols/contract.hpp"
#include "protocols/codec.hpp"
#include "protocols/sequences.hpp"
#include "rig/pty_endpoint.hpp"
#include "rig/qemu_board.hpp"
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

void configure_stream(drivers::Link& host, std::int32_t rate_hz = 1000) {
  // The whole configuration, so the rig streams load-cell and servo frames at rate_hz.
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
  sets.push_back({K::sample_rate_hz, 0, rate_hz});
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

struct Percentiles {
  double p50 = 0, p99 = 0, max = 0;
};
Percentiles percentiles(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  auto pct = [&](double p) {
    return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size())))];
  };
  return {pct(0.5), pct(0.99), v.back()};
}

// config_get(rig_id) -> config_value, one per benchmark iteration; a reply later than timeout
// counts as lost.
struct RoundTrips {
  std::vector<double> us;
  std::uint64_t lost = 0;
};
RoundTrips time_round_trips(benchmark::State& state, drivers::Link& host,
                            std::chrono::milliseconds timeout) {
  RoundTrips rt;
  msg::config_get get;
  get.key = static_cast<std::uint8_t>(proto::ConfigKey::rig_id);
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    host.send(proto::encode(get));
    const bool ok = await_value(host, get.key, timeout);
    const auto t1 = std::chrono::steady_clock::now();
    if (!ok) {
      ++rt.lost;
      continue;
    }
    rt.us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
  }
  return rt;
}
// The counters p50_us, p99_us, max_us and lost; false (and the benchmark skipped) if none came.
bool report_round_trips(benchmark::State& state, const RoundTrips& rt) {
  if (rt.us.empty()) {
    state.SkipWithError("no round trip completed");
    return false;
  }
  const Percentiles p = percentiles(rt.us);
  state.counters["p50_us"] = p.p50;
  state.counters["p99_us"] = p.p99;
  state.counters["max_us"] = p.max;
  state.counters["lost"] = static_cast<double>(rt.lost);
  return true;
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

  const RoundTrips rt = time_round_trips(state, *host, std::chrono::milliseconds(100));
  const drivers::LinkStats hs = host->stats();
  host.reset();
  sim.request_stop();
  runner.join();
  if (!report_round_trips(state, rt)) return;
  state.counters["stream_frames_rx"] = static_cast<double>(hs.frames_received);
  state.counters["decode_errors"] = static_cast<double>(hs.decode_errors);
}

void BM_PtyRoundTripSerial(benchmark::State& state) { round_trip(state, rig::PtyFraming::cobs); }
void BM_PtyRoundTripSlcan(benchmark::State& state) { round_trip(state, rig::PtyFraming::slcan); }
BENCHMARK(BM_PtyRoundTripSerial)->Iterations(3000)->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_PtyRoundTripSlcan)->Iterations(3000)->UseRealTime()->Unit(benchmark::kMicrosecond);

bool have_image(benchmark::State& state) {
  struct stat st{};
  const std::string image = rig::QemuBoard::default_image();
  if (::stat(image.c_str(), &st) == 0) return true;
  state.SkipWithError(("no MCU image at " + image).c_str());
  return false;
}

// Launch of qemu-system-arm to the firmware's ready status frame on USART1.
void BM_QemuBoot(benchmark::State& state) {
  if (!have_image(state)) return;
  std::vector<double> connect_ms, ready_ms;
  for (auto _ : state) {
    rig::QemuBoard board;
    connect_ms.push_back(static_cast<double>(board.connect_time().count()) * 1e-3);
    ready_ms.push_back(static_cast<double>(board.boot_time().count()) * 1e-3);
  }
  const Percentiles c = percentiles(connect_ms), r = percentiles(ready_ms);
  state.counters["connect_p50_ms"] = c.p50;
  state.counters["ready_p50_ms"] = r.p50;
  state.counters["ready_max_ms"] = r.max;
}
BENCHMARK(BM_QemuBoot)->Iterations(10)->UseRealTime()->Unit(benchmark::kMillisecond);

// config_get -> config_value over the emulated USART1, the stream at 100 Hz.
void BM_QemuRoundTrip(benchmark::State& state) {
  if (!have_image(state)) return;
  rig::QemuBoard board;
  auto host = board.take_link();
  configure_stream(*host, 100);
  const RoundTrips rt = time_round_trips(state, *host, std::chrono::milliseconds(500));
  report_round_trips(state, rt);
}
BENCHMARK(BM_QemuRoundTrip)->Iterations(1000)->UseRealTime()->Unit(benchmark::kMicrosecond);

// A full table (512 samples x 3 channels, 514 frames, ~7.7 kB) to its table_ack: host -> board
// throughput of the emulated USART.
void BM_QemuTableUpload(benchmark::State& state) {
  if (!have_image(state)) return;
  rig::QemuBoard board;
  auto host = board.take_link();
  configure_stream(*host, 100);
  std::vector<std::array<std::uint16_t, 3>> t(proto::kMaxTableSamples, {1500, 1500, 1500});
  proto::TableUpload up;
  up.samples = reinterpret_cast<const std::uint16_t(*)[proto::kChannels]>(t.data());
  up.count = proto::kMaxTableSamples;
  up.tick_us = 1000;
  std::size_t bytes = 0;
  std::uint64_t failed = 0;
  for (auto _ : state) {
    const std::uint64_t sent0 = host->stats().bytes_sent;
    up.send_all([&](const proto::Frame& f) { host->send(f); });
    bool acked = false;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (!acked && std::chrono::steady_clock::now() < deadline) {
      auto f = host->receive(std::chrono::milliseconds(5));
      msg::table_ack a{};
      if (f && f->id == static_cast<std::uint16_t>(proto::MessageId::table_ack) &&
          proto::decode(*f, a) == proto::Reject::ok) {
        acked = true;
        failed += a.result != 0;
      }
    }
    failed += !acked;
    bytes = static_cast<std::size_t>(host->stats().bytes_sent - sent0);
  }
  state.counters["bytes"] = static_cast<double>(bytes);
  state.counters["bytes_per_s"] =
      benchmark::Counter(static_cast<double>(bytes) * static_cast<double>(state.iterations()),
                         benchmark::Counter::kIsRate);
  state.counters["failed"] = static_cast<double>(failed);
}
BENCHMARK(BM_QemuTableUpload)->Iterations(5)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace
