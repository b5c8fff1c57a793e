// Property tests (RapidCheck): whatever the host sends, valid or not, interleaved with ticks of
// any length and any load-cell samples,
//   (1) no pulse sent to the HAL is outside its channel's committed limits (0 = no pulse),
//   (2) no two consecutive non-zero pulses of a channel differ by more than
//       max_speed * elapsed (+1 us rounding), and none after a silence (a cut, a park's end,
//       a disarm: the servo limp where it stood) by more than one tick's worth from the last
//       pulse before it, across any sequence of cut, park, disarm, arm, clear and e-stop,
//   (3) once heartbeats stop, the first tick past watchdog_timeout leaves the core out of
//       armed/running, and in fault the outputs only move toward rest;
// and (4) the verdict of a table upload, checked sample by sample as it arrives, is the one
// check_table gives for the whole table (after the CRC), whatever the table.
#include <gtest/gtest.h>
#include <rapidcheck.h>
#include <rapidcheck/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <memory>
#include <set>
#include <string>
#include <utility>

#include "harness.hpp"

namespace orni::fw::test {
namespace {

namespace gen = rc::gen;
using K = proto::ConfigKey;

Config draw_config(std::uint32_t tick_us) {
  Config c;
  for (ChannelLimits& l : c.channel) {
    l.min_pulse_us = *gen::inRange(500, 2300);
    l.rest_pulse_us = *gen::inRange(l.min_pulse_us + 1, 2400);
    l.max_pulse_us = *gen::inRange(l.rest_pulse_us + 1, 2501);
    l.max_speed_us_per_s =
        *gen::weightedOneOf<std::int32_t>({{1, gen::inRange(1, 2000)}, {3, gen::inRange(2000, 400000)}});
  }
  for (int a = 0; a < 3; ++a) {
    const std::int32_t g = *gen::inRange(-5000, 5000);
    c.gain_uN_per_count[a] = g == 0 ? 1 : g;
    c.offset_counts[a] = *gen::inRange(-1000, 1000);
    c.force_limit_mN[a] = *gen::inRange(1000, 100000);
  }
  c.watchdog_timeout_ms = *gen::inRange(20, 400);
  std::vector<std::int32_t> rates;
  for (std::int32_t r : {1, 2, 5, 10, 20, 25, 50, 100, 125, 200, 250, 500, 1000, 2000}) {
    Config t = c;
    t.sample_rate_hz = r;
    if (validate_config(t, tick_us, kTestCeilings) == Reject::ok) rates.push_back(r);
  }
  c.sample_rate_hz = *gen::elementOf(rates);
  return c;
}

// A table inside the active limits and slew at its tick: a random walk out and the same walk
// back, so that the wrap is one of its steps.
Table draw_table(const Config& c, std::uint32_t table_tick_us) {
  const int half = *gen::inRange(1, 20);
  std::vector<std::array<std::int32_t, 3>> walk(static_cast<std::size_t>(half) + 1);
  for (int ch = 0; ch < 3; ++ch) {
    const ChannelLimits& l = c.channel[ch];
    const std::int64_t step = std::int64_t{l.max_speed_us_per_s} * table_tick_us / 1000000;
    std::int64_t v = *gen::inRange(l.min_pulse_us, l.max_pulse_us + 1);
    for (auto& w : walk) {
      w[static_cast<std::size_t>(ch)] = static_cast<std::int32_t>(v);
      if (step > 0) v += *gen::inRange<std::int64_t>(-step, step + 1);
      v = v < l.min_pulse_us ? l.min_pulse_us : (v > l.max_pulse_us ? l.max_pulse_us : v);
    }
  }
  Table t;
  auto push = [&](const std::array<std::int32_t, 3>& w) {
    t.push_back({static_cast<std::uint16_t>(w[0]), static_cast<std::uint16_t>(w[1]),
                 static_cast<std::uint16_t>(w[2])});
  };
  for (const auto& w : walk) push(w);
  for (int k = half - 1; k >= 1; --k) push(walk[static_cast<std::size_t>(k)]);
  return t;
}

std::uint8_t draw_key() {
  return *gen::weightedOneOf<std::uint8_t>(
      {{6, gen::elementOf(std::vector<std::uint8_t>{1, 2, 3, 4, 10, 11, 12, 20, 21, 22, 30, 31})},
       {1, gen::arbitrary<std::uint8_t>()}});
}

// A host message of any type with arbitrary (often out-of-range) field values.
proto::Frame draw_message(std::uint32_t tick_us, bool allow_config) {
  const int which = *gen::inRange(0, allow_config ? 10 : 9);
  switch (which) {
    case 0: {
      msg::stop m;
      m.ramp_out_cycles = *gen::inRange<std::uint8_t>(0, 4);
      return proto::encode(m);
    }
    case 1: {
      msg::control m;
      m.op = *gen::inRange<std::uint8_t>(0, 7);
      m.key = *gen::weightedOneOf<std::uint8_t>(
          {{4, gen::just(std::uint8_t{proto::kControlKey})}, {1, gen::arbitrary<std::uint8_t>()}});
      return proto::encode(m);
    }
    case 2: {
      msg::run m;
      m.cycles = *gen::weightedOneOf<std::uint16_t>(
          {{4, gen::inRange<std::uint16_t>(0, 5)}, {1, gen::arbitrary<std::uint16_t>()}});
      m.ramp_in_cycles = *gen::inRange<std::uint8_t>(0, 3);
      m.ramp_out_cycles = *gen::inRange<std::uint8_t>(0, 3);
      return proto::encode(m);
    }
    case 3: {
      msg::tare m;
      m.samples = *gen::inRange<std::uint16_t>(0, 20);
      return proto::encode(m);
    }
    case 4: {
      msg::jog m;
      m.channel = *gen::inRange<std::uint8_t>(0, 4);
      m.target_pulse_us = *gen::inRange<std::uint16_t>(400, 2700);
      m.speed_us_per_s = *gen::arbitrary<std::uint16_t>();
      return proto::encode(m);
    }
    case 5: {
      msg::config_get m;
      m.key = draw_key();
      m.index = *gen::inRange<std::uint8_t>(0, 4);
      return proto::encode(m);
    }
    case 6: {
      msg::table_begin m;
      m.samples = *gen::weightedOneOf<std::uint16_t>(
          {{3, gen::inRange<std::uint16_t>(0, 8)}, {1, gen::arbitrary<std::uint16_t>()}});
      m.channels = *gen::inRange<std::uint8_t>(0, 4);
      m.tick_us = *gen::weightedOneOf<std::uint16_t>(
          {{3, gen::just(static_cast<std::uint16_t>(tick_us))}, {1, gen::arbitrary<std::uint16_t>()}});
      m.table_id = *gen::arbitrary<std::uint8_t>();
      return proto::encode(m);
    }
    case 7: {
      msg::table_data m;
      m.index = *gen::inRange<std::uint16_t>(0, 8);
      m.pulse0_us = *gen::inRange<std::uint16_t>(400, 2700);
      m.pulse1_us = *gen::inRange<std::uint16_t>(400, 2700);
      m.pulse2_us = *gen::inRange<std::uint16_t>(400, 2700);
      return proto::encode(m);
    }
    case 8: {
      msg::table_end m;
      m.crc32 = *gen::arbitrary<std::uint32_t>();
      m.samples = *gen::inRange<std::uint16_t>(0, 8);
      return proto::encode(m);
    }
    default: {
      msg::config_set m;
      m.key = draw_key();
      m.index = *gen::inRange<std::uint8_t>(0, 4);
      m.value = *gen::weightedOneOf<std::int32_t>({{3, gen::inRange(-100, 3000)},
                                                   {1, gen::inRange(0, 500000)},
                                                   {1, gen::arbitrary<std::int32_t>()}});
      m.commit = *gen::inRange<std::uint8_t>(0, 3);
      return proto::encode(m);
    }
  }
}

proto::Frame draw_raw_frame(bool allow_config) {
  proto::Frame f;
  do {
    f.id = *gen::inRange<std::uint16_t>(0, 0x800);
  } while (!allow_config && (f.id == static_cast<std::uint16_t>(proto::MessageId::heartbeat) ||
                             f.id == static_cast<std::uint16_t>(proto::MessageId::config_set)));
  f.dlc = *gen::inRange<std::uint8_t>(0, 9);
  for (auto& b : f.data) b = *gen::arbitrary<std::uint8_t>();
  return f;
}

// Drives a rig with random traffic and checks every pulse as it goes.
class Scenario {
 public:
  explicit Scenario(std::uint32_t tick_us, std::uint32_t start_us)
      : rig_({7, tick_us}, start_us), tick_(tick_us) {}

  Rig& rig() { return rig_; }

  void setup() {
    const Config c = draw_config(tick_);
    RC_ASSERT(rig_.configure(c) == Reject::ok);
    rig_.loadcell_on({c.offset_counts[0], c.offset_counts[1], c.offset_counts[2]});
    heartbeat();
    step(tick_);
    if (*gen::inRange(0, 4) != 0) {
      rig_.arm();
      step(tick_);
      if (*gen::inRange(0, 3) != 0) {
        upload();
        rig_.send(run_msg(*gen::inRange<std::uint16_t>(1, 50), *gen::inRange<std::uint8_t>(0, 3),
                          *gen::inRange<std::uint8_t>(0, 3)));
      }
    }
    check();
  }

  // One random action. Without heartbeats: no heartbeats and no configuration either (so the
  // watchdog timeout stays what it was).
  void act(bool heartbeats) {
    const int kind = *gen::weightedElement<int>(
        {{300, 0}, {heartbeats ? 100u : 0u, 1}, {250, 2}, {80, 3}, {30, 4}, {50, 5}, {80, 6},
         {30, 7}, {2, 8}, {3, 9}, {heartbeats ? 15u : 0u, 10}});
    switch (kind) {
      case 0: {  // a tick of any length, with or without a load-cell sample
        const std::uint32_t dt = *gen::weightedOneOf<std::uint32_t>(
            {{20, gen::just(tick_)}, {9, gen::inRange<std::uint32_t>(0, 3 * tick_ + 1)},
             {1, gen::inRange<std::uint32_t>(0, 300000)}});
        const int sample = *gen::inRange(0, 100);
        if (sample < 95) {
          const Config& c = rig_.core().active_config();
          Counts counts;
          for (std::size_t a = 0; a < 3; ++a) {
            counts[a] = sample == 0 ? *gen::arbitrary<std::int32_t>()
                                    : c.offset_counts[a] + *gen::inRange(-100, 101);
          }
          rig_.fake().steady = counts;
        } else {
          rig_.fake().steady.reset();
        }
        step(dt);
        break;
      }
      case 1: heartbeat(*gen::inRange(0, 200) == 0 ? 2 : proto::kProtocolVersion); break;
      case 2: ingest(draw_message(tick_, heartbeats)); break;
      case 3: ingest(draw_raw_frame(heartbeats)); break;
      case 4: upload(); break;
      case 5:
        rig_.send(run_msg(*gen::inRange<std::uint16_t>(1, 20), *gen::inRange<std::uint8_t>(0, 3),
                          *gen::inRange<std::uint8_t>(0, 3)));
        break;
      case 6: rig_.arm(); break;
      case 7: rig_.control(3); break;
      case 8: ingest(proto::encode(msg::estop{})); break;
      case 9: rig_.fake().estop = *gen::inRange(0, 2) == 0; break;
      default: {
        // A whole new valid configuration (random single sets soon leave the pending copy
        // inconsistent, so that no commit would go through otherwise).
        const Config c = draw_config(tick_);
        rig_.configure(c);
        break;
      }
    }
    check();
  }

  void step(std::uint32_t dt) {
    rig_.step_by(dt);
    check();
  }

  // The watchdog property, checked after every action once heartbeats have stopped.
  void check_watchdog() {
    if (!hb_seen_) {
      RC_ASSERT(rig_.core().state() != State::armed);
      RC_ASSERT(rig_.core().state() != State::running);
      return;
    }
    const std::uint64_t timeout_us =
        std::uint64_t(rig_.core().active_config().watchdog_timeout_ms) * 1000u;
    if (rig_.now() - last_hb_us_ > timeout_us) {
      const State s = rig_.core().state();
      if (s == State::armed || s == State::running) {
        RC_FAIL("armed/running " + std::to_string(rig_.now() - last_hb_us_) +
                " us after the last heartbeat, timeout " + std::to_string(timeout_us));
      }
    }
  }

  std::uint32_t last_heartbeat_us() const { return last_hb_us_; }

 private:
  void heartbeat(std::uint8_t version = proto::kProtocolVersion) {
    msg::heartbeat h;
    h.protocol_version = version;
    ingest(proto::encode(h));
  }

  void ingest(const proto::Frame& f) {
    msg::heartbeat h;
    if (proto::decode(f, h) == Reject::ok && h.protocol_version == proto::kProtocolVersion) {
      hb_seen_ = true;
      last_hb_us_ = rig_.now();
    }
    rig_.ingest(f);
    check();
  }

  void upload() {
    const std::uint32_t table_tick = tick_ * *gen::inRange<std::uint32_t>(1, 4);
    rig_.upload(draw_table(rig_.core().active_config(), table_tick), 3,
                static_cast<std::uint16_t>(table_tick), 1);
    check();
  }

  // (1) and (2) on every pulse sent since the last check; in fault, only toward rest.
  void check() {
    const auto& ps = rig_.fake().pulses;
    for (; seen_ < ps.size(); ++seen_) {
      const FakeHal::Pulse& r = ps[seen_];
      Last& last = last_[static_cast<std::size_t>(r.channel)];
      const std::string where = "channel " + std::to_string(r.channel) + " pulse " +
                                std::to_string(r.pulse_us) + " at " + std::to_string(r.t_us);
      if (r.pulse_us == kNoPulse) {
        // Limp: the servo stays where its last pulse put it, and the next pulse, however
        // much later, is a step from there.
        last.gap = last.valid;
        continue;
      }
      if (r.state == State::idle) RC_FAIL("pulsing while idle: " + where);
      if (r.pulse_us < r.limits.min_pulse_us || r.pulse_us > r.limits.max_pulse_us) {
        RC_FAIL("outside [" + std::to_string(r.limits.min_pulse_us) + ", " +
                std::to_string(r.limits.max_pulse_us) + "]: " + where);
      }
      if (last.valid) {
        const std::int64_t d = std::abs(int{r.pulse_us} - int{last.pulse_us});
        // Across a silence, one tick's worth: the servo did not move while limp.
        const std::int64_t dt = last.gap ? std::int64_t{tick_} : std::int64_t{r.t_us - last.t_us};
        if (d * 1000000 > std::int64_t{r.limits.max_speed_us_per_s} * dt + 1000000) {
          RC_FAIL("slew: " + std::to_string(d) + " us in " + std::to_string(dt) + " us at " +
                  std::to_string(r.limits.max_speed_us_per_s) + " us/s: " + where);
        }
        const int rest = r.limits.rest_pulse_us;
        if (r.state == State::fault &&
            std::abs(r.pulse_us - rest) > std::abs(last.pulse_us - rest)) {
          RC_FAIL("moving away from rest in fault: " + where);
        }
      }
      last = {true, false, r.t_us, r.pulse_us};
    }
  }

  struct Last {
    bool valid = false;  // a pulse has been sent on this channel since start-up
    bool gap = false;    // and the channel has been limp since it
    std::uint32_t t_us = 0;
    std::uint16_t pulse_us = 0;
  };

  Rig rig_;
  std::uint32_t tick_;
  std::size_t seen_ = 0;
  std::array<Last, 3> last_{};
  bool hb_seen_ = false;
  std::uint32_t last_hb_us_ = 0;
};

std::uint32_t draw_tick() { return *gen::elementOf(std::vector<std::uint32_t>{250, 500, 1000, 2000}); }

// Near the wrap of the 32-bit us clock as often as not.
std::uint32_t draw_start() {
  return *gen::weightedOneOf<std::uint32_t>(
      {{1, gen::just<std::uint32_t>(0)}, {1, gen::inRange<std::uint32_t>(0xFFF00000u, 0xFFFFFFFFu)}});
}

RC_GTEST_PROP(FirmwareProperties, OutputsStayInsideLimitsAndSlewWhateverTheHostSends, ()) {
  Scenario s(draw_tick(), draw_start());
  s.setup();
  const int n = *gen::inRange(20, 400);
  for (int i = 0; i < n; ++i) s.act(true);
  RC_TAG(proto::to_string(s.rig().core().state()), proto::to_string(s.rig().core().fault_code()));
}

RC_GTEST_PROP(FirmwareProperties, WatchdogParksWithinTheTimeoutWhenHeartbeatsStop, ()) {
  Scenario s(draw_tick(), draw_start());
  s.setup();
  const int n = *gen::inRange(0, 200);
  for (int i = 0; i < n; ++i) s.act(true);
  RC_TAG(proto::to_string(s.rig().core().state()), proto::to_string(s.rig().core().fault_code()));
  // Heartbeats stop now. Random traffic and ticks go on; then plain ticks until well past
  // the timeout.
  const std::uint32_t t_stop = s.rig().now();
  const int m = *gen::inRange(0, 200);
  for (int i = 0; i < m; ++i) {
    s.act(false);
    s.check_watchdog();
  }
  const std::uint32_t timeout_us = std::uint32_t(s.rig().core().active_config().watchdog_timeout_ms) * 1000u;
  while (s.rig().now() - t_stop < timeout_us + 10 * s.rig().tick_us()) {
    s.step(s.rig().tick_us());
    s.check_watchdog();
  }
  const State end = s.rig().core().state();
  RC_ASSERT(end == State::idle || end == State::fault);
  // And a parked rig goes quiet once at rest: at most 2000 us of travel, here at no less than
  // 2000 us/s, so within a second, plus the hold at rest.
  bool fast = true;
  for (const ChannelLimits& l : s.rig().core().active_config().channel) {
    fast = fast && l.max_speed_us_per_s >= 2000;
  }
  if (fast) {
    const std::uint32_t t_end = s.rig().now();
    while (s.rig().now() - t_end < 1000000u + kParkHoldUs + s.rig().tick_us()) {
      s.step(s.rig().tick_us());
    }
    RC_ASSERT(s.rig().core().state() == State::idle || s.rig().core().state() == State::fault);
    for (std::uint16_t p : s.rig().fake().last) RC_ASSERT(p == kNoPulse);
  }
}

// A table with faults at random places: a random walk inside the limits and the slew limit at
// its tick, then a few samples moved outside their channel's limits or a step from a neighbour
// pushed past the slew limit, at any index (the first and the last ones often, so that the wrap
// breaks as well; a walk that drifts breaks it too). Channels at or past `channels` hold anything.
Table draw_faulty_table(const Config& c, std::uint32_t table_tick_us, std::uint8_t channels) {
  const int n = *gen::weightedOneOf<int>({{4, gen::inRange(2, 12)},
                                          {2, gen::inRange(12, 200)},
                                          {1, gen::inRange(200, 513)},
                                          {1, gen::just(512)}});
  const auto count = static_cast<std::size_t>(n);
  Table t(count);
  auto step_of = [&](int ch) {
    return static_cast<int>(std::int64_t{c.channel[ch].max_speed_us_per_s} * table_tick_us /
                            1000000);
  };
  for (int ch = 0; ch < 3; ++ch) {
    const ChannelLimits& l = c.channel[ch];
    const auto chi = static_cast<std::size_t>(ch);
    if (ch >= channels) {
      for (auto& s : t) s[chi] = *gen::arbitrary<std::uint16_t>();
      continue;
    }
    const int step = step_of(ch);
    int v = *gen::inRange(l.min_pulse_us, l.max_pulse_us + 1);
    for (auto& s : t) {
      s[chi] = static_cast<std::uint16_t>(v);
      if (step > 0) v += *gen::inRange(-step, step + 1);
      v = std::clamp(v, l.min_pulse_us, l.max_pulse_us);
    }
  }
  const int faults = *gen::inRange(0, 4);
  for (int f = 0; f < faults; ++f) {
    const int k = *gen::weightedOneOf<int>(
        {{1, gen::just(0)}, {1, gen::just(n - 1)}, {3, gen::inRange(0, n)}});
    const int ch = *gen::inRange(0, int{channels});
    const ChannelLimits& l = c.channel[ch];
    const auto chi = static_cast<std::size_t>(ch);
    int v = 0;
    switch (*gen::weightedElement<int>({{1, 0}, {1, 1}, {3, 2}})) {
      case 0:  // just outside the limits
        v = *gen::element(true, false) ? l.min_pulse_us - *gen::inRange(1, 100)
                                       : l.max_pulse_us + *gen::inRange(1, 100);
        break;
      case 1:  // anything
        v = *gen::arbitrary<std::uint16_t>();
        break;
      default: {  // a step from a neighbour (the wrap's for the ends) just past the slew limit
        const int from = t[static_cast<std::size_t>(k == 0 ? n - 1 : k - 1)][chi];
        const int jump = step_of(ch) + *gen::inRange(1, 50);
        v = std::clamp(from + (*gen::element(true, false) ? jump : -jump), l.min_pulse_us,
                       l.max_pulse_us);
        break;
      }
    }
    t[static_cast<std::size_t>(k)][chi] = static_cast<std::uint16_t>(std::clamp(v, 0, 65535));
  }
  return t;
}

const char* verdict_name(const msg::table_ack& ack) {
  switch (static_cast<Reject>(ack.result)) {
    case Reject::ok: return "ok";
    case Reject::crc_mismatch: return "crc_mismatch";
    case Reject::outside_limits: return "outside_limits";
    case Reject::slew_exceeded: return ack.detail == 1 ? "slew_exceeded (wrap)" : "slew_exceeded";
    default: return "other";
  }
}

// (4) Uploads of random tables, idle, some with a wrong CRC and some with a new configuration
// committed halfway through (the samples so far are then judged against the new limits, as the
// whole table is at table_end): table_ack is check_table's verdict under the limits active at
// table_end, and the table is taken exactly when that is ok. A last commit keeps the held table
// exactly when check_table passes it under the new limits.
RC_GTEST_PROP(FirmwareProperties, UploadVerdictIsCheckTablesWhateverTheTable, ()) {
  const std::uint32_t tick = draw_tick();
  Rig rig({7, tick});
  rig.ready(draw_config(tick));
  RC_ASSERT(rig.core().limits_valid());
  std::set<std::string> seen;  // the verdicts of this case, tagged once at the end
  std::unique_ptr<std::uint16_t[][kChannels]> held;  // the table the rig holds, if any
  std::uint16_t held_n = 0;
  std::uint8_t held_channels = 0;
  std::uint32_t held_tick = 0;
  const int uploads = *gen::inRange(1, 4);
  for (int u = 0; u < uploads; ++u) {
    const auto channels = *gen::inRange<std::uint8_t>(1, 4);
    const std::uint32_t table_tick = tick * *gen::inRange<std::uint32_t>(1, 4);
    const Table t = draw_faulty_table(rig.core().active_config(), table_tick, channels);
    const auto n = static_cast<std::uint16_t>(t.size());
    const bool bad_crc = *gen::inRange(0, 8) == 0;
    // Where a new configuration is committed: before sample `commit_at`, or never (> n).
    const int commit_at =
        *gen::weightedOneOf<int>({{3, gen::just(n + 1)}, {1, gen::inRange(0, n + 1)}});
    const Config next = draw_config(tick);

    proto::TableUpload up;
    up.samples = reinterpret_cast<const std::uint16_t(*)[kChannels]>(t.data());
    up.count = n;
    up.channels = channels;
    up.tick_us = static_cast<std::uint16_t>(table_tick);
    up.table_id = static_cast<std::uint8_t>(u);
    rig.send(up.begin());
    for (std::uint16_t k = 0; k <= n; ++k) {
      if (k == commit_at) RC_ASSERT(rig.configure(next) == Reject::ok);
      if (k == n) break;
      rig.send(up.data(k));
    }
    msg::table_end e = up.end();
    e.crc32 ^= bad_crc ? 0x00010000u : 0u;
    const std::size_t mark = rig.mark();
    rig.send(e);
    const auto acks = rig.sent<msg::table_ack>(mark);
    RC_ASSERT(acks.size() == 1u);
    const msg::table_ack& ack = acks.front();

    auto samples = std::make_unique<std::uint16_t[][kChannels]>(n);
    for (std::size_t k = 0; k < n; ++k) {
      for (std::size_t ch = 0; ch < 3; ++ch) samples[k][ch] = t[k][ch];
    }
    TableVerdict want;
    if (bad_crc) {
      want.result = Reject::crc_mismatch;
    } else {
      const Config& active = rig.core().active_config();
      want = check_table(samples.get(), n, channels, table_tick, active);
      // The case the order of checks decides: a sample outside its limits after a step
      // over the slew limit (check_table answers the sample).
      if (want.result == Reject::outside_limits) {
        for (std::uint16_t k = 1; k < want.index; ++k) {
          for (std::uint8_t ch = 0; ch < channels; ++ch) {
            const std::int64_t d = std::abs(int{samples[k][ch]} - int{samples[k - 1][ch]});
            if (d * 1000000 > std::int64_t{active.channel[ch].max_speed_us_per_s} * table_tick) {
              seen.insert("outside_limits after a slew failure");
            }
          }
        }
      }
    }
    seen.insert(verdict_name(ack));
    if (commit_at <= n) seen.insert("committed mid-upload");
    RC_ASSERT(ack.table_id == up.table_id);
    RC_ASSERT(ack.result == static_cast<std::uint8_t>(want.result));
    RC_ASSERT(ack.channel == want.channel);
    RC_ASSERT(ack.index == want.index);
    RC_ASSERT(ack.detail == want.detail);
    RC_ASSERT(rig.core().table_valid() == (want.result == Reject::ok));
    if (want.result == Reject::ok) {
      held = std::move(samples);
      held_n = n;
      held_channels = channels;
      held_tick = table_tick;
    } else {
      held.reset();
    }
  }
  // A commit then keeps the held table exactly when it fits the new limits: a new
  // configuration, or the same limits with another watchdog timeout (no re-check needed).
  Config next = rig.core().active_config();
  if (*gen::element(true, false)) {
    next = draw_config(tick);
  } else {
    next.watchdog_timeout_ms = next.watchdog_timeout_ms == 20 ? 21 : 20;
  }
  RC_ASSERT(rig.configure(next) == Reject::ok);
  const bool fits =
      held != nullptr &&
      check_table(held.get(), held_n, held_channels, held_tick, next).result == Reject::ok;
  RC_ASSERT(rig.core().table_valid() == fits);
  if (held != nullptr) seen.insert(fits ? "held table kept" : "held table dropped");
  std::string tags;
  for (const std::string& t : seen) tags += (tags.empty() ? "" : ", ") + t;
  RC_TAG(tags);
}

}  // namespace
}  // namespace orni::fw::test
