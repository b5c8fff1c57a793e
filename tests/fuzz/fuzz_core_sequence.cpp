// Fuzzes the firmware core (firmware/core.hpp) with sequences of frames and ticks, timing
// included: the input is a program of one-byte opcodes with their operands, run against a core
// on a recording HAL, and the safety promise of docs/firmware.md is checked on every pulse the
// core sends, in every tick:
//   - a driven pulse is inside its channel's committed [min, max], and no pulse is driven idle;
//   - two consecutive driven pulses of a channel differ by at most max_speed x min(elapsed,
//     tick) (+1 us of rounding), and across a silence (a cut, a park's end, a disarm: the servo
//     limp where it stood) by at most one tick's worth, whatever came in between; with position
//     feedback, the first pulse after a silence is where the feedback says the servo stands;
//   - in a fault the outputs only move toward rest;
//   - the active configuration never passes the board's ceilings, and the calibration count
//     never goes down.
// The program starts from a configured, heartbeating rig (so that arming is possible at all)
// and then does what the input says: ticks of any length with any load-cell counts, any host
// message built from the catalogue with in-range or raw fields, a whole new configuration in
// calibration mode, the e-stop input, position feedback on or off.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "firmware/core.hpp"
#include "fuzz_check.hpp"
#include "protocols/codec.hpp"
#include "protocols/sequences.hpp"

using namespace orni;
using orni::fw::Ceilings;
using orni::proto::Config;
using orni::fw::Core;
using orni::proto::Frame;
using orni::proto::State;

namespace {

constexpr Ceilings kCeilings{500, 2500, 20000, 100000, 5000};
constexpr std::uint32_t kTick = 1000;

struct Input {
  const std::uint8_t* p;
  std::size_t n;
  std::size_t i = 0;
  bool more() const { return i < n; }
  std::uint8_t u8() { return i < n ? p[i++] : 0; }
  std::uint16_t u16() { return static_cast<std::uint16_t>(u8() | u8() << 8); }
  std::uint32_t u32() { return std::uint32_t{u16()} | std::uint32_t{u16()} << 16; }
};

struct Last {
  bool valid = false;  // a pulse was driven on the channel since start-up
  bool gap = false;    // and it has been limp since
  std::uint32_t t_us = 0;
  std::uint16_t pulse_us = 0;
};

struct Rig {
  std::uint32_t now = 0;
  std::int32_t counts[3] = {0, 0, 0};
  bool sample = true;
  bool estop = false;
  bool feedback = false;
  std::uint16_t feedback_us[3] = {1500, 1500, 1500};
  Core* core = nullptr;
  Last last[3];
  std::uint32_t last_step_us = 0;
  bool stepped = false;

  // Every pulse, checked as it is sent.
  void pulse(int ch, std::uint16_t us) {
    Last& l = last[ch];
    if (us == fw::kNoPulse) {
      l.gap = l.valid;
      return;
    }
    FUZZ_CHECK(core != nullptr);
    const proto::ChannelLimits& lim = core->active_config().channel[ch];
    FUZZ_CHECK(core->state() != State::idle);
    FUZZ_CHECK(us >= lim.min_pulse_us && us <= lim.max_pulse_us);
    if ((!l.valid || l.gap) && feedback) {
      // Driven again where the feedback says the servo stands (clamped into the limits).
      std::int64_t at = feedback_us[ch];
      at = at < lim.min_pulse_us ? lim.min_pulse_us : (at > lim.max_pulse_us ? lim.max_pulse_us : at);
      FUZZ_CHECK(std::llabs(std::int64_t{us} - at) <= 1);
    } else if (l.valid) {
      const std::int64_t d = std::llabs(std::int64_t{us} - l.pulse_us);
      const std::uint32_t elapsed = now - l.t_us;
      const std::int64_t dt = l.gap ? kTick : (elapsed < kTick ? elapsed : kTick);
      FUZZ_CHECK(d * 1000000 <= std::int64_t{lim.max_speed_us_per_s} * dt + 1000000);
      if (core->state() == State::fault && !l.gap) {
        const std::int64_t rest = lim.rest_pulse_us;
        FUZZ_CHECK(std::llabs(us - rest) <= std::llabs(std::int64_t{l.pulse_us} - rest));
      }
    }
    l = {true, false, now, us};
  }
};

fw::Hal make_hal(Rig& r) {
  fw::Hal h;
  h.ctx = &r;
  h.set_pulse_us = [](void* c, int ch, std::uint16_t us) { static_cast<Rig*>(c)->pulse(ch, us); };
  h.read_loadcell = [](void* c, std::int32_t out[3]) {
    auto* r = static_cast<Rig*>(c);
    if (!r->sample) return false;
    for (int a = 0; a < 3; ++a) out[a] = r->counts[a];
    return true;
  };
  h.transmit = [](void*, const Frame&) {};
  h.estop_input = [](void* c) { return static_cast<Rig*>(c)->estop; };
  h.read_servo_us = [](void* c, int ch, std::uint16_t* us) {
    auto* r = static_cast<Rig*>(c);
    if (!r->feedback) return false;
    *us = r->feedback_us[ch];
    return true;
  };
  return h;
}

Frame control(std::uint8_t op) {
  proto::msg::control m;
  m.op = op;
  m.key = proto::kControlKey;
  return proto::encode(m);
}

Frame heartbeat() {
  proto::msg::heartbeat m;
  m.protocol_version = proto::kProtocolVersion;
  return proto::encode(m);
}

// A valid configuration drawn from the input (or the standard one for an empty input).
Config draw_config(Input& in) {
  Config c;
  for (auto& l : c.channel) {
    l.min_pulse_us = 500 + in.u8() * 4;              // 500..1520
    l.rest_pulse_us = l.min_pulse_us + 1 + in.u8();  // up to 1776
    l.max_pulse_us = l.rest_pulse_us + 1 + in.u8() * 2;
    if (l.max_pulse_us > 2500) l.max_pulse_us = 2500;
    l.max_speed_us_per_s = 1 + (in.u16() % 20000);
  }
  for (int a = 0; a < 3; ++a) {
    c.gain_uN_per_count[a] = 1 + in.u8() * 10;
    c.offset_counts[a] = static_cast<std::int8_t>(in.u8());
    c.force_limit_mN[a] = 1000 + in.u16();
  }
  c.watchdog_timeout_ms = 20 + in.u8() * 4;
  c.sample_rate_hz = 1000;
  return c;
}

void configure(Core& core, const Config& c, std::uint32_t now) {
  core.ingest(control(4), now);
  proto::for_each_config_set(
      c, [&](const proto::msg::config_set& m) { core.ingest(proto::encode(m), now); });
  core.ingest(control(5), now);
}

// A host message: a catalogue host message with fields in range (drawn from the input), or a
// raw frame with a host id and bytes as they come.
Frame draw_frame(Input& in) {
  std::size_t count = 0;
  const proto::MessageInfo* all = proto::all_messages(count);
  const proto::MessageInfo* host[16];
  std::size_t hosts = 0;
  for (std::size_t k = 0; k < count && hosts < 16; ++k) {
    if (all[k].from_host) host[hosts++] = &all[k];
  }
  const std::uint8_t pick = in.u8();
  const proto::MessageInfo& m = *host[pick % hosts];
  Frame f;
  if (pick & 0x80) {
    f.id = m.id;
    f.dlc = (pick & 0x40) ? static_cast<std::uint8_t>(in.u8() % 9) : m.dlc;
    for (auto& b : f.data) b = in.u8();
    return f;
  }
  std::int64_t v[proto::kMaxFields] = {};
  for (std::size_t k = 0; k < m.field_count; ++k) {
    const proto::FieldInfo& fi = m.fields[k];
    const std::uint64_t span = static_cast<std::uint64_t>(fi.max - fi.min) + 1;
    v[k] = fi.min + static_cast<std::int64_t>(in.u32() % span);
    // Keys that matter more often: the control key, and pulses inside the usual range.
    if (std::string_view(fi.name) == "key" && m.id == proto::kControlId && (pick & 0x20) == 0) {
      v[k] = proto::kControlKey;
    }
  }
  if (!proto::encode_raw(m.id, v, m.field_count, f)) f = heartbeat();
  return f;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Input in{data, size};
  Rig rig;
  rig.now = in.u32();  // anywhere on the wrapping clock
  Core core(make_hal(rig), fw::Identity{7, kTick}, kCeilings);
  rig.core = &core;
  Config c = draw_config(in);
  configure(core, c, rig.now);
  rig.counts[0] = c.offset_counts[0];
  rig.counts[1] = c.offset_counts[1];
  rig.counts[2] = c.offset_counts[2];
  core.ingest(heartbeat(), rig.now);
  core.step(rig.now);
  std::uint32_t calibrations = core.calibrations();

  for (int steps = 0; in.more() && steps < 4096; ++steps) {
    const std::uint8_t op = in.u8();
    switch (op % 10) {
      case 0:
      case 1:
      case 2: {  // a tick: nominal, jittered, or long
        const std::uint8_t kind = in.u8();
        std::uint32_t dt = kTick;
        if (kind % 4 == 1) dt = in.u16() % (3 * kTick + 1);
        if (kind % 4 == 2) dt = in.u32() % 400000;
        rig.now += dt;
        core.step(rig.now);
        break;
      }
      case 3: core.ingest(heartbeat(), rig.now); break;
      case 4: core.ingest(draw_frame(in), rig.now); break;
      case 5: core.ingest(control(static_cast<std::uint8_t>(1 + in.u8() % 5)), rig.now); break;
      case 6: {  // load-cell counts near the offsets, or anything
        const std::uint8_t k = in.u8();
        for (int a = 0; a < 3; ++a) {
          // The offset may be any int32 (a hostile config_set): near it, saturated.
          const std::int64_t near = std::int64_t{core.active_config().offset_counts[a]} +
                                    static_cast<std::int8_t>(in.u8());
          rig.counts[a] = (k & 1) ? static_cast<std::int32_t>(in.u32())
                                  : static_cast<std::int32_t>(
                                        near > INT32_MAX ? INT32_MAX
                                                         : (near < INT32_MIN ? INT32_MIN : near));
        }
        rig.sample = (k & 2) == 0;
        break;
      }
      case 7: rig.estop = (in.u8() & 1) != 0; break;
      case 8: {  // position feedback on or off, and where it says the servos are
        rig.feedback = (in.u8() & 1) != 0;
        for (auto& f : rig.feedback_us) f = static_cast<std::uint16_t>(400 + in.u16() % 2300);
        break;
      }
      default: {  // a whole new configuration in calibration mode
        Input sub = in;
        configure(core, draw_config(sub), rig.now);
        in.i = sub.i;
        break;
      }
    }
    // The configuration never passes the ceilings, and the count of calibrations only grows.
    if (core.limits_valid()) {
      FUZZ_CHECK(fw::validate_config(core.active_config(), kTick, kCeilings) == proto::Reject::ok);
    }
    FUZZ_CHECK(core.calibrations() >= calibrations);
    calibrations = core.calibrations();
  }
  return 0;
}
