// Real-time cost of the firmware core on the host (issue 4): the mean and the worst step() in
// the states that cost most, the ticks at which the rig changes state, and the ingest() calls
// that do real work (a table upload's table_data and table_end, a commit). The target is a worst
// step of 50 us.
//
// The core runs on a HAL that keeps nothing but fixed arrays (BenchHal), so the step's timing is
// the firmware's and not a recorder's. Each call is timed on its own, by the thread's CPU clock
// and by the monotonic clock (see measure() and Timings for the counters); BM_ClockOverhead
// times an empty call, what the clocks themselves add.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <ctime>
#include <string>
#include <vector>

#include "firmware/core.hpp"
#include "protocols/codec.hpp"
#include "protocols/sequences.hpp"
#include "tests/firmware/harness.hpp"

namespace {

namespace proto = orni::proto;
namespace msg = orni::proto::msg;
namespace fw = orni::fw;
using fw::kChannels;
using proto::kMaxTableSamples;
using fw::Phase;
using fw::State;

constexpr std::uint32_t kTickUs = 1000;

// A board that records nothing that grows: the pulses the core last gave, a count of frames and
// a ring of the last few, and a load cell that has a new sample on every read (one read per
// tick: 1 kHz at the 1 ms tick). The counts wander a little around the standard configuration's
// zero-force point; `overload` puts the x axis far above its force limit.
struct BenchHal {
  std::array<std::uint16_t, kChannels> pulse_us = {};
  std::uint64_t transmitted = 0;
  std::array<proto::Frame, 64> ring = {};  // the last frames sent, the oldest overwritten
  std::uint32_t reads = 0;
  bool overload = false;

  const proto::Frame& last_frame() const { return ring[(transmitted - 1) % ring.size()]; }

  fw::Hal hal() {
    fw::Hal h;
    h.ctx = this;
    h.set_pulse_us = [](void* ctx, int ch, std::uint16_t p) {
      static_cast<BenchHal*>(ctx)->pulse_us[static_cast<std::size_t>(ch)] = p;
    };
    h.read_loadcell = [](void* ctx, std::int32_t counts[3]) {
      auto* self = static_cast<BenchHal*>(ctx);
      const std::int32_t wobble = static_cast<std::int32_t>(self->reads++ % 64) - 32;
      // standard_config(): offsets 100, -200, 0; 1, 2 and -0.5 mN a count; limits 5, 5, 10 N.
      counts[0] = 100 + wobble + (self->overload ? 6000 : 0);
      counts[1] = -200 - wobble;
      counts[2] = 2 * wobble;
      return true;
    };
    h.transmit = [](void* ctx, const proto::Frame& f) {
      auto* self = static_cast<BenchHal*>(ctx);
      self->ring[self->transmitted++ % self->ring.size()] = f;
    };
    h.estop_input = [](void*) { return false; };
    return h;
  }
};

// One period of three sines around the channels' rest pulses, inside standard_config()'s
// limits and far inside its slew limits.
using TableBuf = std::uint16_t[kMaxTableSamples][kChannels];

void make_table(TableBuf& t) {
  for (int k = 0; k < kMaxTableSamples; ++k) {
    const double a = std::sin(2 * M_PI * k / kMaxTableSamples);
    t[k][0] = static_cast<std::uint16_t>(std::lround(1500 + 300 * a));
    t[k][1] = static_cast<std::uint16_t>(std::lround(1400 + 200 * a));
    t[k][2] = static_cast<std::uint16_t>(std::lround(1500 + 400 * a));
  }
}

std::int64_t clock_ns(clockid_t clock) {
  timespec ts;
  clock_gettime(clock, &ts);
  return std::int64_t{ts.tv_sec} * 1000000000 + ts.tv_nsec;
}

// One call timed by two clocks. The thread's CPU clock does not count time the scheduler gives
// to other processes on a shared machine, but here it is a system call (about 1.5 us of the
// interval is its own); the monotonic clock is read in user space (tens of ns) and counts
// everything, preemption included. A call whose wall time exceeds its CPU time (which brackets
// it) was descheduled.
struct Sample {
  std::int64_t cpu_ns = 0;
  std::int64_t wall_ns = 0;
};

template <class F>
Sample measure(F&& call) {
  const std::int64_t c0 = clock_ns(CLOCK_THREAD_CPUTIME_ID);
  const std::int64_t w0 = clock_ns(CLOCK_MONOTONIC);
  call();
  const std::int64_t w1 = clock_ns(CLOCK_MONOTONIC);
  const std::int64_t c1 = clock_ns(CLOCK_THREAD_CPUTIME_ID);
  return {c1 - c0, w1 - w0};
}

// Timings of one kind of call, stored without allocating while measuring. Reports, in us:
// mean_us, p99_us, p99_9_us, max_us by the thread's CPU clock; the same as wall_* by the
// monotonic clock; wall_max_oncpu_us, the worst wall time of the calls never descheduled.
// The benchmark's time column is the mean wall time (manual time).
class Timings {
 public:
  explicit Timings(std::size_t capacity) {
    cpu_.reserve(capacity);
    wall_.reserve(capacity);
  }
  void add(benchmark::State& state, const Sample& s) {
    if (cpu_.size() < cpu_.capacity()) {
      cpu_.push_back(s.cpu_ns);
      wall_.push_back(s.wall_ns);
      if (s.wall_ns <= s.cpu_ns) max_oncpu_ns_ = std::max(max_oncpu_ns_, s.wall_ns);
    }
    state.SetIterationTime(static_cast<double>(s.wall_ns) * 1e-9);
  }
  void report(benchmark::State& state) {
    if (cpu_.empty()) return;
    put(state, cpu_, "");
    put(state, wall_, "wall_");
    state.counters["wall_max_oncpu_us"] = static_cast<double>(max_oncpu_ns_) / 1000.0;
  }

 private:
  static void put(benchmark::State& state, std::vector<std::int64_t>& ns, const std::string& pre) {
    std::sort(ns.begin(), ns.end());
    double sum = 0;
    for (std::int64_t v : ns) sum += static_cast<double>(v);
    auto at = [&](std::size_t per_mille) {
      return static_cast<double>(ns[std::min(ns.size() - 1, ns.size() * per_mille / 1000)]) /
             1000.0;
    };
    state.counters[pre + "mean_us"] = sum / static_cast<double>(ns.size()) / 1000.0;
    state.counters[pre + "p99_us"] = at(990);
    state.counters[pre + "p99_9_us"] = at(999);
    state.counters[pre + "max_us"] = static_cast<double>(ns.back()) / 1000.0;
  }

  std::vector<std::int64_t> cpu_;
  std::vector<std::int64_t> wall_;
  std::int64_t max_oncpu_ns_ = 0;
};

// The core on a BenchHal, with the host's side of the protocol: configure, arm, upload, run.
class Bench {
 public:
  Bench() : core_(hal_.hal(), fw::Identity{42, kTickUs}) {}
  Bench(const Bench&) = delete;
  Bench& operator=(const Bench&) = delete;

  fw::Core& core() { return core_; }
  BenchHal& hal() { return hal_; }

  void tick() {
    now_ += kTickUs;
    core_.step(now_);
  }
  Sample timed_tick() {
    now_ += kTickUs;
    return measure([&] { core_.step(now_); });
  }
  void ingest(const proto::Frame& f) { core_.ingest(f, now_); }
  Sample timed_ingest(const proto::Frame& f) {
    return measure([&] { core_.ingest(f, now_); });
  }
  template <class M>
  void send(const M& m) {
    ingest(proto::encode(m));
  }
  // The last frame the rig sent, if it is an M.
  template <class M>
  bool reply(M& m) const {
    return hal_.transmitted > 0 && proto::decode(hal_.last_frame(), m) == proto::Reject::ok;
  }

  void heartbeat() {
    msg::heartbeat h;
    h.protocol_version = proto::kProtocolVersion;
    h.counter = hb_counter_++;
    h.host_time_ms = now_ / 1000;
    send(h);
  }
  void control(std::uint8_t op) {
    msg::control m;
    m.op = op;
    m.key = proto::kControlKey;
    send(m);
  }
  void set(proto::ConfigKey key, std::uint8_t index, std::int32_t value, bool commit = false) {
    msg::config_set m;
    m.key = static_cast<std::uint8_t>(key);
    m.index = index;
    m.value = value;
    m.commit = commit ? 1 : 0;
    send(m);
  }
  // Every key of the standard configuration, committed with the last one.
  bool configure() {
    proto::for_each_config_set(orni::fw::test::standard_config(),
                               [this](const msg::config_set& m) { send(m); });
    msg::config_value v;
    return reply(v) && v.result == 0;
  }
  // table_begin and every table_data of a full table; table_end is the caller's.
  static proto::TableUpload upload_of(const TableBuf& t) {
    proto::TableUpload up;
    up.samples = t;
    up.count = kMaxTableSamples;
    up.tick_us = kTickUs;
    up.table_id = 7;
    return up;
  }
  void upload_open(const TableBuf& t) {
    const proto::TableUpload up = upload_of(t);
    send(up.begin());
    for (std::uint16_t k = 0; k < up.count; ++k) send(up.data(k));
  }
  static proto::Frame table_end(const TableBuf& t) { return proto::encode(upload_of(t).end()); }
  bool table_accepted() const {
    msg::table_ack a;
    return reply(a) && a.result == 0;
  }
  // Configured, load cell streaming, heartbeat fresh, armed, one tick at rest.
  bool armed() {
    if (!configure()) return false;
    heartbeat();
    tick();
    control(1);
    tick();
    return core_.state() == State::armed;
  }
  // Armed with the full table accepted.
  bool armed_with_table(const TableBuf& t) {
    if (!armed()) return false;
    upload_open(t);
    ingest(table_end(t));
    return table_accepted();
  }
  void run(std::uint16_t cycles, std::uint8_t ramp_in, std::uint8_t ramp_out) {
    msg::run r;
    r.cycles = cycles;
    r.ramp_in_cycles = ramp_in;
    r.ramp_out_cycles = ramp_out;
    send(r);
  }
  // From a fault back to running a long steady run: heartbeat, clear, arm, run, one tick.
  bool recover_and_run() {
    heartbeat();
    control(3);
    control(1);
    run(65535, 0, 0);
    tick();
    return core_.state() == State::running;
  }

 private:
  BenchHal hal_;  // before core_, which takes its table of functions
  fw::Core core_;
  std::uint32_t now_ = 0;
  std::uint8_t hb_counter_ = 0;
};

// An empty timed call: what the clocks themselves add to every timing below.
void BM_ClockOverhead(benchmark::State& state) {
  Timings times(static_cast<std::size_t>(state.max_iterations));
  for (auto _ : state) times.add(state, measure([] {}));
  times.report(state);
}
BENCHMARK(BM_ClockOverhead)->Iterations(100000)->UseManualTime();

// step() playing the full 512-sample, 3-channel table, streaming at 1 kHz (load cell and servo
// every tick, sample time every 10th, status every 100th), a heartbeat ingested every 50 ticks
// between steps. One run per phase: ramp-in and ramp-out scale every target by a fraction,
// steady plays the samples as they are. Each phase lasts 255 periods (130 560 ticks), longer
// than the timing; ramp-out comes after one steady period (a run has at least one).
void BM_StepRunning(benchmark::State& state) {
  const auto phase = static_cast<Phase>(state.range(0));
  TableBuf table;
  make_table(table);
  Bench b;
  if (!b.armed_with_table(table)) return state.SkipWithError("setup refused");
  if (phase == Phase::ramp_in) b.run(1, 255, 0);
  if (phase == Phase::steady) b.run(65535, 0, 0);
  if (phase == Phase::ramp_out) b.run(1, 0, 255);
  b.tick();  // the start (timed in BM_StepTransition)
  for (int k = 1; phase == Phase::ramp_out && k < kMaxTableSamples; ++k) {  // one steady period
    if (k % 50 == 0) b.heartbeat();
    b.tick();
  }
  Timings times(static_cast<std::size_t>(state.max_iterations));
  std::int64_t n = 0;
  for (auto _ : state) {
    if (n++ % 50 == 0) b.heartbeat();
    times.add(state, b.timed_tick());
  }
  if (b.core().state() != State::running || b.core().phase() != phase) {
    return state.SkipWithError("left the phase");
  }
  times.report(state);
  state.counters["frames_per_step"] =
      static_cast<double>(b.hal().transmitted) / static_cast<double>(n);
}
BENCHMARK(BM_StepRunning)
    ->ArgName("phase")
    ->Arg(static_cast<int>(Phase::ramp_in))
    ->Arg(static_cast<int>(Phase::steady))
    ->Arg(static_cast<int>(Phase::ramp_out))
    ->Iterations(100000)
    ->UseManualTime();

// The same steady run timed over the whole loop, without a clock call per step: the mean
// without the clock's overhead.
void BM_StepRunningMean(benchmark::State& state) {
  TableBuf table;
  make_table(table);
  Bench b;
  if (!b.armed_with_table(table)) return state.SkipWithError("setup refused");
  b.run(65535, 0, 0);
  b.tick();
  std::int64_t n = 0;
  for (auto _ : state) {
    if (n++ % 50 == 0) b.heartbeat();
    b.tick();
  }
  if (b.core().state() != State::running) state.SkipWithError("not running");
}
BENCHMARK(BM_StepRunningMean)->Iterations(100000);

// The ticks at which the state changes, each timed alone, the core driven there and back
// untimed between them:
//   run_start  armed -> running: first sample, phase event;
//   run_end    the last ramp-out sample played: phase done, armed, state event and status;
//   over_force a sample above the force limit while running: fault frame, state event, status,
//              park begins;
//   watchdog   the first tick past the heartbeat timeout while running: the same frames.
// The untimed ticks before a trip vary in number so that the trip falls on every kind of
// stream tick (the sample time goes out every 10th).
enum class Transition : int { run_start, run_end, over_force, watchdog };

void BM_StepTransition(benchmark::State& state) {
  const auto which = static_cast<Transition>(state.range(0));
  TableBuf table;
  make_table(table);
  Bench b;
  if (!b.armed_with_table(table)) return state.SkipWithError("setup refused");
  if (which == Transition::over_force || which == Transition::watchdog) {
    b.run(65535, 0, 0);
    b.tick();
  }
  Timings times(static_cast<std::size_t>(state.max_iterations));
  std::int64_t i = 0;
  for (auto _ : state) {
    ++i;
    switch (which) {
      case Transition::run_start: {
        b.heartbeat();
        b.run(1, 0, 0);
        times.add(state, b.timed_tick());
        if (b.core().state() != State::running) return state.SkipWithError("did not start");
        b.send(msg::stop{});  // ramp-out 0: armed at the next tick
        b.tick();
        b.tick();
        break;
      }
      case Transition::run_end: {
        b.run(1, 0, 1);  // one period steady, one of ramp-out
        b.tick();
        for (int k = 1; k < 2 * kMaxTableSamples; ++k) {
          if (k % 50 == 0) b.heartbeat();
          b.tick();
        }
        if (b.core().phase() != Phase::ramp_out) return state.SkipWithError("not ramping out");
        times.add(state, b.timed_tick());
        if (b.core().state() != State::armed) return state.SkipWithError("did not end");
        b.heartbeat();
        break;
      }
      case Transition::over_force: {
        for (std::int64_t k = 0; k < 1 + i % 17; ++k) b.tick();
        b.heartbeat();
        b.hal().overload = true;
        times.add(state, b.timed_tick());
        b.hal().overload = false;
        if (b.core().fault_code() != proto::FaultCode::over_force) {
          return state.SkipWithError("did not trip");
        }
        b.tick();  // a sample within the limit: the cause is gone
        if (!b.recover_and_run()) return state.SkipWithError("did not recover");
        break;
      }
      case Transition::watchdog: {
        b.heartbeat();
        for (std::int64_t k = 0; k < i % 17; ++k) b.tick();
        // Quiet host: the trip comes 200 ms after the last heartbeat.
        for (int k = 0; b.core().state() == State::running; ++k) {
          if (k > 300) return state.SkipWithError("did not trip");
          const Sample t = b.timed_tick();
          if (b.core().state() == State::fault) times.add(state, t);
        }
        if (b.core().fault_code() != proto::FaultCode::watchdog) {
          return state.SkipWithError("wrong fault");
        }
        if (!b.recover_and_run()) return state.SkipWithError("did not recover");
        break;
      }
    }
  }
  times.report(state);
}
BENCHMARK(BM_StepTransition)
    ->ArgName("transition")
    ->Arg(static_cast<int>(Transition::run_start))
    ->Arg(static_cast<int>(Transition::run_end))
    ->Arg(static_cast<int>(Transition::over_force))
    ->Arg(static_cast<int>(Transition::watchdog))
    ->Iterations(10000)
    ->UseManualTime();

// ingest() of the table_end that closes a full 512 x 3 upload, armed, the table passing (the
// longest path): the CRC comparison and the wrap step; every other check was done sample by
// sample in table_data (BM_IngestTableData). Not a step(), but it runs in the same loop on the
// MCU.
void BM_IngestTableEnd(benchmark::State& state) {
  TableBuf table;
  make_table(table);
  Bench b;
  if (!b.armed()) return state.SkipWithError("setup refused");
  const proto::Frame end = Bench::table_end(table);
  Timings times(static_cast<std::size_t>(state.max_iterations));
  for (auto _ : state) {
    b.upload_open(table);
    times.add(state, b.timed_ingest(end));
    if (!b.table_accepted()) return state.SkipWithError("table refused");
    b.heartbeat();
    b.tick();
  }
  times.report(state);
}
BENCHMARK(BM_IngestTableEnd)->Iterations(10000)->UseManualTime();

// ingest() of each table_data of a full 512 x 3 upload, armed: the sample stored and, since the
// table checks moved out of table_end, its CRC bytes and its limit and slew checks.
void BM_IngestTableData(benchmark::State& state) {
  TableBuf table;
  make_table(table);
  Bench b;
  if (!b.armed()) return state.SkipWithError("setup refused");
  const proto::TableUpload up = Bench::upload_of(table);
  std::array<proto::Frame, kMaxTableSamples> data;
  for (std::uint16_t k = 0; k < kMaxTableSamples; ++k) data[k] = proto::encode(up.data(k));
  const msg::table_begin begin = up.begin();
  const proto::Frame end = Bench::table_end(table);
  Timings times(static_cast<std::size_t>(state.max_iterations));
  std::size_t k = 0;
  for (auto _ : state) {
    if (k == 0) b.send(begin);
    times.add(state, b.timed_ingest(data[k]));
    if (++k == kMaxTableSamples) {
      k = 0;
      b.ingest(end);
      if (!b.table_accepted()) return state.SkipWithError("table refused");
      b.heartbeat();
      b.tick();
    }
  }
  times.report(state);
}
BENCHMARK(BM_IngestTableData)->Iterations(512 * 200)->UseManualTime();

// ingest() of a committing config_set while a full table is held. limits 1: idle, channel 0's
// slew limit toggled between two values the table fits, so that every commit re-checks the whole
// table (check_table, no CRC); limits 0: armed, the watchdog timeout set to what it is (same
// limits: no re-check).
void BM_IngestCommit(benchmark::State& state) {
  const bool limits = state.range(0) != 0;
  TableBuf table;
  make_table(table);
  Bench b;
  if (limits) {
    if (!b.configure()) return state.SkipWithError("setup refused");
    b.upload_open(table);
    b.ingest(Bench::table_end(table));
    if (!b.table_accepted()) return state.SkipWithError("table refused");
  } else if (!b.armed_with_table(table)) {
    return state.SkipWithError("setup refused");
  }
  const proto::Config c = orni::fw::test::standard_config();
  msg::config_set m;
  m.commit = 1;
  if (limits) {
    m.key = static_cast<std::uint8_t>(proto::ConfigKey::channel_max_speed_us_per_s);
    m.index = 0;
  } else {
    m.key = static_cast<std::uint8_t>(proto::ConfigKey::watchdog_timeout_ms);
    m.value = c.watchdog_timeout_ms;
  }
  Timings times(static_cast<std::size_t>(state.max_iterations));
  std::int64_t n = 0;
  for (auto _ : state) {
    if (limits) m.value = c.channel[0].max_speed_us_per_s + static_cast<std::int32_t>(n++ % 2);
    times.add(state, b.timed_ingest(proto::encode(m)));
    msg::config_value v;
    if (!b.reply(v) || v.result != 0 || !b.core().table_valid()) {
      return state.SkipWithError("commit refused");
    }
  }
  times.report(state);
}
BENCHMARK(BM_IngestCommit)->ArgName("limits")->Arg(0)->Arg(1)->Iterations(10000)->UseManualTime();

// For comparison with the figures above: the core on the firmware tests' recording fake HAL
// (every pulse and frame pushed into a vector), a 200-sample table for ever.
void BM_FirmwareStepRunning(benchmark::State& state) {
  using orni::fw::test::Rig;
  using orni::fw::test::Table;
  Rig rig;
  rig.ready();
  rig.arm();
  Table table;
  for (int k = 0; k < 200; ++k) {
    const double a = std::sin(2 * M_PI * k / 200.0);
    table.push_back({static_cast<std::uint16_t>(1500 + 300 * a),
                     static_cast<std::uint16_t>(1400 + 200 * a),
                     static_cast<std::uint16_t>(1500 + 400 * a)});
  }
  if (rig.upload(table).result != 0) return state.SkipWithError("table refused");
  msg::run r;
  r.cycles = 65535;
  r.ramp_in_cycles = 1;
  rig.send(r);
  Timings times(static_cast<std::size_t>(state.max_iterations));
  std::int64_t n = 0;
  for (auto _ : state) {
    if (n % 50 == 0) rig.heartbeat();
    if (n % 4096 == 0) {  // keep the fake's records from growing without bound
      rig.fake().pulses.clear();
      rig.fake().frames.clear();
    }
    times.add(state, measure([&] { rig.tick(); }));
    ++n;
  }
  if (rig.core().state() != State::running) return state.SkipWithError("not running");
  times.report(state);
}
BENCHMARK(BM_FirmwareStepRunning)->Iterations(200000)->UseManualTime();

}  // namespace
