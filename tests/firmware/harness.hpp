// A recording fake of the firmware HAL and a small harness around the core: time is a number
// the test advances, frames go in encoded and come out decoded. Nothing sleeps.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <optional>
#include <utility>
#include <vector>

#include "firmware/core.hpp"
#include "protocols/codec.hpp"
#include "protocols/sequences.hpp"

namespace orni::fw::test {

namespace proto = orni::proto;
namespace msg = orni::proto::msg;

using Counts = std::array<std::int32_t, 3>;

struct FakeHal {
  struct Pulse {
    std::uint32_t t_us;
    int channel;
    std::uint16_t pulse_us;
    State state;          // the core's state when it was sent
    ChannelLimits limits; // the channel's committed limits when it was sent
  };
  struct Sent {
    std::uint32_t t_us;
    proto::Frame frame;
  };

  std::uint32_t now = 0;       // what the test says the time is
  const Core* core = nullptr;  // to record state and limits with each pulse
  std::vector<Pulse> pulses;
  std::vector<Sent> frames;
  std::array<std::uint16_t, 3> last = {0, 0, 0};
  std::deque<Counts> queue;       // samples to hand out, one per read
  std::optional<Counts> steady;   // then this one on every read, if set
  bool estop = false;
  // Position feedback: when set before the core is built, read_servo_us reports these pulses
  // (a 0 entry: that channel has no feedback).
  std::optional<std::array<std::uint16_t, 3>> feedback;
  // Configuration storage: when set before the core is built, load_config hands out this image
  // (empty: nothing stored) and store_config replaces it; stores counts the writes.
  std::optional<std::vector<std::uint8_t>> storage;
  int stores = 0;
  bool store_fails = false;
  std::uint32_t rx_lost = 0;  // what the link says it lost on receive
  // The board's boot clock check, when set before the core is built: clock_check reports it
  // (and returns clock_checked). Unset: no hook.
  std::optional<ClockCheck> clock;
  bool clock_checked = true;
  // The board's diagnostics, when set before the core is built. Unset: no hook.
  std::optional<BoardDiagnostics> board;

  Hal hal() {
    Hal h;
    h.ctx = this;
    h.set_pulse_us = [](void* ctx, int ch, std::uint16_t p) {
      auto* self = static_cast<FakeHal*>(ctx);
      self->last[static_cast<std::size_t>(ch)] = p;
      Pulse rec{self->now, ch, p, State::idle, {}};
      if (self->core != nullptr) {
        rec.state = self->core->state();
        rec.limits = self->core->active_config().channel[ch];
      }
      self->pulses.push_back(rec);
    };
    h.read_loadcell = [](void* ctx, std::int32_t counts[3]) {
      auto* self = static_cast<FakeHal*>(ctx);
      Counts c;
      if (!self->queue.empty()) {
        c = self->queue.front();
        self->queue.pop_front();
      } else if (self->steady) {
        c = *self->steady;
      } else {
        return false;
      }
      for (int a = 0; a < 3; ++a) counts[a] = c[static_cast<std::size_t>(a)];
      return true;
    };
    h.transmit = [](void* ctx, const proto::Frame& f) {
      auto* self = static_cast<FakeHal*>(ctx);
      self->frames.push_back({self->now, f});
    };
    h.estop_input = [](void* ctx) { return static_cast<FakeHal*>(ctx)->estop; };
    h.rx_lost = [](void* ctx) { return static_cast<FakeHal*>(ctx)->rx_lost; };
    if (feedback) {
      h.read_servo_us = [](void* ctx, int ch, std::uint16_t* p) {
        const auto v = (*static_cast<FakeHal*>(ctx)->feedback)[static_cast<std::size_t>(ch)];
        if (v == 0) return false;
        *p = v;
        return true;
      };
    }
    if (clock) {
      h.clock_check = [](void* ctx, ClockCheck* out) {
        auto* self = static_cast<FakeHal*>(ctx);
        *out = *self->clock;
        return self->clock_checked;
      };
    }
    if (board) {
      h.board_diagnostics = [](void* ctx, BoardDiagnostics* out) {
        *out = *static_cast<FakeHal*>(ctx)->board;
      };
    }
    if (storage) {
      h.load_config = [](void* ctx, std::uint8_t* image, std::size_t size) {
        const auto& s = *static_cast<FakeHal*>(ctx)->storage;
        if (s.empty()) return false;
        for (std::size_t i = 0; i < size; ++i) image[i] = i < s.size() ? s[i] : 0xFF;
        return true;
      };
      h.store_config = [](void* ctx, const std::uint8_t* image, std::size_t size) {
        auto* self = static_cast<FakeHal*>(ctx);
        ++self->stores;
        if (self->store_fails) return false;
        self->storage->assign(image, image + size);
        return true;
      };
    }
    return h;
  }
};

// A standard configuration: three different channels, three different load-cell axes.
inline Config standard_config() {
  Config c;
  c.channel[0] = {1000, 2000, 1500, 100000};  // 100 us per 1 ms tick
  c.channel[1] = {1100, 1900, 1400, 50000};   // 50 us per tick
  c.channel[2] = {900, 2100, 1500, 200000};   // 200 us per tick
  c.gain_uN_per_count[0] = 1000;
  c.gain_uN_per_count[1] = 2000;
  c.gain_uN_per_count[2] = -500;
  c.offset_counts[0] = 100;
  c.offset_counts[1] = -200;
  c.offset_counts[2] = 0;
  c.force_limit_mN[0] = 5000;
  c.force_limit_mN[1] = 5000;
  c.force_limit_mN[2] = 10000;
  c.watchdog_timeout_ms = 200;
  c.sample_rate_hz = 1000;
  return c;
}

// The test board's ceilings: wide enough for every configuration the tests draw (slew limits
// up to 400 us a 1 ms tick); tests of the ceilings themselves pass their own.
inline constexpr Ceilings kTestCeilings{500, 2500, 400000, 100000, 5000};

class Rig {
 public:
  explicit Rig(Identity id = {42, 1000}, std::uint32_t start_us = 0,
               std::optional<std::array<std::uint16_t, 3>> feedback = std::nullopt,
               std::optional<std::vector<std::uint8_t>> storage = std::nullopt,
               const Ceilings& ceilings = kTestCeilings)
      : fake_(make_fake(feedback, std::move(storage))),
        core_(make(fake_), id, ceilings),
        tick_(id.tick_us) {
    fake_.core = &core_;
    fake_.now = start_us;
  }
  // On a fake set up by the test (its clock check, board diagnostics, ...).
  explicit Rig(FakeHal fake, Identity id = {42, 1000}, const Ceilings& ceilings = kTestCeilings)
      : fake_(std::move(fake)), core_(make(fake_), id, ceilings), tick_(id.tick_us) {
    fake_.core = &core_;
  }
  Rig(const Rig&) = delete;
  Rig& operator=(const Rig&) = delete;

  Core& core() { return core_; }
  FakeHal& fake() { return fake_; }
  std::uint32_t now() const { return fake_.now; }
  std::uint32_t tick_us() const { return tick_; }

  // Advance the clock by dt and step once.
  void step_by(std::uint32_t dt_us) {
    fake_.now += dt_us;
    core_.step(fake_.now);
  }
  // n control ticks.
  void tick(int n = 1) {
    for (int i = 0; i < n; ++i) step_by(tick_);
  }
  void ingest(const proto::Frame& f) { core_.ingest(f, fake_.now); }
  template <class M>
  void send(const M& m) {
    ingest(proto::encode(m));
  }

  // Every frame of message M sent so far (or since `from`), decoded.
  template <class M>
  std::vector<M> sent(std::size_t from = 0) const {
    std::vector<M> out;
    for (std::size_t i = from; i < fake_.frames.size(); ++i) {
      const proto::Frame& f = fake_.frames[i].frame;
      if (f.id != static_cast<std::uint16_t>(M::kId)) continue;
      M m{};
      if (proto::decode(f, m) == Reject::ok) out.push_back(m);
    }
    return out;
  }
  template <class M>
  std::optional<M> last() const {
    auto all = sent<M>();
    if (all.empty()) return std::nullopt;
    return all.back();
  }
  std::size_t mark() const { return fake_.frames.size(); }

  // Events of one code since `from`.
  std::vector<msg::event> events(proto::EventCode code, std::size_t from = 0) const {
    std::vector<msg::event> out;
    for (const auto& e : sent<msg::event>(from)) {
      if (e.code == static_cast<std::uint8_t>(code)) out.push_back(e);
    }
    return out;
  }
  // The Reject of the last frame_rejected event since `from`, ok when none.
  Reject last_reject(std::size_t from) const {
    auto ev = events(proto::EventCode::frame_rejected, from);
    return ev.empty() ? Reject::ok : static_cast<Reject>(ev.back().arg);
  }

  msg::config_value set(proto::ConfigKey key, std::uint8_t index, std::int32_t value,
                        bool commit = false) {
    msg::config_set m;
    m.key = static_cast<std::uint8_t>(key);
    m.index = index;
    m.value = value;
    m.commit = commit ? 1 : 0;
    send(m);
    return *last<msg::config_value>();
  }
  msg::config_value get(proto::ConfigKey key, std::uint8_t index = 0) {
    msg::config_get m;
    m.key = static_cast<std::uint8_t>(key);
    m.index = index;
    send(m);
    return *last<msg::config_value>();
  }
  // Sets every key of `c` in calibration mode (entered first, left after: a host's calibration
  // or limits upload); commits with the last one. Returns the commit's result.
  Reject configure(const Config& c = standard_config()) {
    control(4);
    const Reject r = configure_as_is(c);
    control(5);
    return r;
  }
  // The same without entering calibration mode.
  Reject configure_as_is(const Config& c) {
    proto::for_each_config_set(c, [this](const msg::config_set& m) { send(m); });
    return static_cast<Reject>(last<msg::config_value>()->result);
  }

  void heartbeat(std::uint8_t version = proto::kProtocolVersion) {
    msg::heartbeat h;
    h.protocol_version = version;
    h.counter = hb_counter_++;
    h.host_time_ms = fake_.now / 1000;
    send(h);
  }
  void control(std::uint8_t op, std::uint8_t key = proto::kControlKey) {
    msg::control m;
    m.op = op;
    m.key = key;
    send(m);
  }
  // Load cell producing a sample every read (at the standard offsets: zero force).
  void loadcell_on(Counts c = {100, -200, 0}) { fake_.steady = c; }
  void loadcell_off() { fake_.steady.reset(); }

  // Ticks until the e-stop input, released, has been so for the debounce time (kEstopDebounceUs:
  // from start-up too), unless it is pressed.
  void settle_estop() {
    while (core_.estop_held() && !fake_.estop) tick();
  }
  // E-stop settled, configured, load cell streaming, heartbeat fresh, one tick taken: ready to
  // arm.
  void ready(const Config& c = standard_config()) {
    settle_estop();
    configure(c);
    loadcell_on();
    heartbeat();
    tick();
  }
  void arm() { control(1); }

  // Uploads a table (samples[k][ch]); returns the ack.
  msg::table_ack upload(const std::vector<std::array<std::uint16_t, 3>>& samples,
                        std::uint8_t channels = 3, std::uint16_t tick_us = 1000,
                        std::uint8_t table_id = 7, std::optional<std::uint32_t> crc = {}) {
    const proto::TableUpload up = upload_of(samples, channels, tick_us, table_id);
    send(up.begin());
    for (std::uint16_t k = 0; k < up.count; ++k) send(up.data(k));
    msg::table_end e = up.end();
    if (crc) e.crc32 = *crc;
    send(e);
    return *last<msg::table_ack>();
  }

  // The frames of an upload of `samples` (protocols/sequences.hpp); `samples` must outlive it.
  static proto::TableUpload upload_of(const std::vector<std::array<std::uint16_t, 3>>& samples,
                                      std::uint8_t channels = 3, std::uint16_t tick_us = 1000,
                                      std::uint8_t table_id = 0) {
    proto::TableUpload up;
    up.samples = reinterpret_cast<const std::uint16_t(*)[kChannels]>(samples.data());
    up.count = static_cast<std::uint16_t>(samples.size());
    up.channels = channels;
    up.tick_us = tick_us;
    up.table_id = table_id;
    return up;
  }

  // The host's CRC of a table: little-endian u16 pulses, sample-major, first `channels`.
  static std::uint32_t crc_of(const std::vector<std::array<std::uint16_t, 3>>& samples,
                              std::uint8_t channels) {
    std::vector<std::uint8_t> bytes;
    for (const auto& s : samples) {
      for (std::uint8_t c = 0; c < channels; ++c) {
        bytes.push_back(static_cast<std::uint8_t>(s[c] & 0xFF));
        bytes.push_back(static_cast<std::uint8_t>(s[c] >> 8));
      }
    }
    return bitwise_crc32(bytes);
  }
  // A bit-at-a-time CRC-32/IEEE, independent of protocols/crc.cpp.
  static std::uint32_t bitwise_crc32(const std::vector<std::uint8_t>& bytes) {
    std::uint32_t crc = 0xFFFFFFFFu;
    for (std::uint8_t b : bytes) {
      crc ^= b;
      for (int i = 0; i < 8; ++i) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xFFFFFFFFu;
  }

  // Pulses of one channel sent at or after time t0, in order.
  std::vector<std::uint16_t> pulses(int channel, std::size_t from = 0) const {
    std::vector<std::uint16_t> out;
    for (std::size_t i = from; i < fake_.pulses.size(); ++i) {
      if (fake_.pulses[i].channel == channel) out.push_back(fake_.pulses[i].pulse_us);
    }
    return out;
  }
  std::size_t pulse_mark() const { return fake_.pulses.size(); }

 private:
  static Hal make(FakeHal& f) { return f.hal(); }
  static FakeHal make_fake(std::optional<std::array<std::uint16_t, 3>> fb,
                           std::optional<std::vector<std::uint8_t>> storage) {
    FakeHal f;
    f.feedback = fb;
    f.storage = std::move(storage);
    return f;
  }
  FakeHal fake_;
  Core core_;
  std::uint32_t tick_;
  std::uint8_t hb_counter_ = 0;
};

}  // namespace orni::fw::test

namespace orni::fw::test {

using Table = std::vector<std::array<std::uint16_t, 3>>;

// n ticks with a heartbeat every 50 ticks (well inside the standard 200 ms watchdog).
inline void tick_hb(Rig& rig, int n) {
  for (int i = 0; i < n; ++i) {
    if (i % 50 == 0) rig.heartbeat();
    rig.tick();
  }
}

// Ready, armed, one tick at rest.
inline void armed(Rig& rig, const Config& c = standard_config()) {
  rig.ready(c);
  rig.arm();
  rig.tick();
}

inline msg::run run_msg(std::uint16_t cycles, std::uint8_t ramp_in = 0, std::uint8_t ramp_out = 0) {
  msg::run r;
  r.cycles = cycles;
  r.ramp_in_cycles = ramp_in;
  r.ramp_out_cycles = ramp_out;
  return r;
}

}  // namespace orni::fw::test
