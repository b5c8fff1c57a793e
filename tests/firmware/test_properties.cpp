// Property tests (RapidCheck): whatever the host sends, valid or not, interleaved with ticks of
// any length and any load-cell samples,
//   (1) no pulse sent to the HAL is outside its channel's committed limits (0 = no pulse),
//   (2) no two consecutive non-zero pulses of a channel differ by more than
//       max_speed * elapsed (+1 us rounding),
//   (3) once heartbeats stop, the first tick past watchdog_timeout leaves the core out of
//       armed/running, and in fault the outputs only move toward rest.
#include <gtest/gtest.h>
#include <rapidcheck.h>
#include <rapidcheck/gtest.h>

#include <cstdlib>
#include <string>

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
    if (validate_config(t, tick_us) == Reject::ok) rates.push_back(r);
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
      m.op = *gen::inRange<std::uint8_t>(0, 5);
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
        last.valid = false;
        continue;
      }
      if (r.state == State::idle) RC_FAIL("pulsing while idle: " + where);
      if (r.pulse_us < r.limits.min_pulse_us || r.pulse_us > r.limits.max_pulse_us) {
        RC_FAIL("outside [" + std::to_string(r.limits.min_pulse_us) + ", " +
                std::to_string(r.limits.max_pulse_us) + "]: " + where);
      }
      if (last.valid) {
        const std::int64_t d = std::abs(int{r.pulse_us} - int{last.pulse_us});
        const std::int64_t dt = r.t_us - last.t_us;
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
      last = {true, r.t_us, r.pulse_us};
    }
  }

  struct Last {
    bool valid = false;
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

const char* state_name(State s) {
  switch (s) {
    case State::idle: return "idle";
    case State::armed: return "armed";
    case State::running: return "running";
    case State::fault: return "fault";
  }
  return "?";
}

const char* fault_name(FaultCode f) {
  switch (f) {
    case FaultCode::none: return "-";
    case FaultCode::estop_message: return "estop_message";
    case FaultCode::estop_input: return "estop_input";
    case FaultCode::watchdog: return "watchdog";
    case FaultCode::over_force: return "over_force";
    case FaultCode::stale_loadcell: return "stale_loadcell";
    case FaultCode::protocol_version: return "protocol_version";
    case FaultCode::internal: return "internal";
  }
  return "?";
}

RC_GTEST_PROP(FirmwareProperties, OutputsStayInsideLimitsAndSlewWhateverTheHostSends, ()) {
  Scenario s(draw_tick(), draw_start());
  s.setup();
  const int n = *gen::inRange(20, 400);
  for (int i = 0; i < n; ++i) s.act(true);
  RC_TAG(state_name(s.rig().core().state()), fault_name(s.rig().core().fault_code()));
}

RC_GTEST_PROP(FirmwareProperties, WatchdogParksWithinTheTimeoutWhenHeartbeatsStop, ()) {
  Scenario s(draw_tick(), draw_start());
  s.setup();
  const int n = *gen::inRange(0, 200);
  for (int i = 0; i < n; ++i) s.act(true);
  RC_TAG(state_name(s.rig().core().state()), fault_name(s.rig().core().fault_code()));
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

}  // namespace
}  // namespace orni::fw::test
