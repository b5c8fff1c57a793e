// Test helper: a host speaking the rig protocol to a SimRig over the in-process loopback, in
// lockstep with the rig's ticks (nothing sleeps; time is the rig's). Frames the rig sends are
// collected, decoded on demand.
#pragma once

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "drivers/link.hpp"
#include "protocols/contract.hpp"
#include "protocols/codec.hpp"
#include "protocols/crc.hpp"
#include "protocols/sequences.hpp"
#include "rig/sim_rig.hpp"

namespace orni::rig::test {

namespace proto = orni::proto;
namespace msg = orni::proto::msg;
using Table = std::vector<std::array<std::uint16_t, 3>>;

class LockstepHost {
 public:
  explicit LockstepHost(SimRigConfig cfg) {
    auto [h, r] = drivers::make_loopback_pair();
    host_ = std::move(h);
    rig_end_ = std::move(r);
    rig_ = std::make_unique<SimRig>(std::move(cfg), *rig_end_);
    rig_->set_link_cutter([this] { rig_end_->cut(); });
  }

  SimRig& rig() { return *rig_; }
  drivers::LoopbackLink& host_link() { return *host_; }
  drivers::LoopbackLink& rig_link() { return *rig_end_; }
  const std::vector<proto::Frame>& received() const { return rx_; }
  std::size_t mark() const { return rx_.size(); }

  template <class M>
  void send(const M& m) {
    host_->send(proto::encode(m));
    rig_->pump();
    collect();
  }
  // n ticks; a heartbeat every heartbeat_every ticks (0: none).
  void tick(int n = 1) {
    for (int i = 0; i < n; ++i) {
      if (heartbeat_every_ > 0 && rig_->stats().ticks % static_cast<std::uint64_t>(heartbeat_every_) == 0) {
        heartbeat();
      }
      rig_->tick();
      collect();
    }
  }
  void heartbeats(int every_ticks) { heartbeat_every_ = every_ticks; }
  void heartbeat() {
    msg::heartbeat h;
    h.protocol_version = proto::kProtocolVersion;
    h.counter = hb_++;
    h.host_time_ms = static_cast<std::uint32_t>(rig_->time_us() / 1000);
    send(h);
  }

  template <class M>
  std::vector<M> all(std::size_t from = 0) const {
    std::vector<M> out;
    for (std::size_t i = from; i < rx_.size(); ++i) {
      if (rx_[i].id != static_cast<std::uint16_t>(M::kId)) continue;
      M m{};
      if (proto::decode(rx_[i], m) == proto::Reject::ok) out.push_back(m);
    }
    return out;
  }
  template <class M>
  std::optional<M> last(std::size_t from = 0) const {
    auto v = all<M>(from);
    if (v.empty()) return std::nullopt;
    return v.back();
  }

  msg::config_value set(proto::ConfigKey key, std::uint8_t index, std::int32_t value,
                        bool commit = false) {
    const std::size_t m = mark();
    msg::config_set s;
    s.key = static_cast<std::uint8_t>(key);
    s.index = index;
    s.value = value;
    s.commit = commit ? 1 : 0;
    send(s);
    auto v = last<msg::config_value>(m);
    EXPECT_TRUE(v) << "no config_value for key " << int(s.key);
    return v.value_or(msg::config_value{});
  }
  // Limits wide enough for the default servo (stops 1100..1900): min/max around them, a slew
  // limit below the servo's top speed (6000 us/s), gain 1 mN per count (the default simulated
  // gain is 1000 counts per N), the true offsets.
  static proto::Config config_for(const SimRigConfig& c, std::int32_t min_us = 1000,
                               std::int32_t max_us = 2000) {
    proto::Config f;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      f.channel[ch] = {min_us, max_us, static_cast<std::int32_t>(c.servo[ch].zero_us), 5000};
    }
    for (std::size_t a = 0; a < 3; ++a) {
      f.gain_uN_per_count[a] = static_cast<std::int32_t>(1e6 / c.loadcell.counts_per_N[a]);
      f.offset_counts[a] = static_cast<std::int32_t>(c.loadcell.offset_counts[a]);
      f.force_limit_mN[a] = 20000;
    }
    f.watchdog_timeout_ms = 200;
    f.sample_rate_hz = 1000;
    return f;
  }
  // Every key of c set in calibration mode (entered before, left after), the last with commit.
  proto::Reject configure(const proto::Config& c) {
    control(4);
    const proto::Reject r = configure_as_is(c);
    control(5);
    return r;
  }
  proto::Reject configure_as_is(const proto::Config& c) {
    using K = proto::ConfigKey;
    for (std::uint8_t ch = 0; ch < 3; ++ch) {
      set(K::channel_min_pulse_us, ch, c.channel[ch].min_pulse_us);
      set(K::channel_max_pulse_us, ch, c.channel[ch].max_pulse_us);
      set(K::channel_rest_pulse_us, ch, c.channel[ch].rest_pulse_us);
      set(K::channel_max_speed_us_per_s, ch, c.channel[ch].max_speed_us_per_s);
    }
    for (std::uint8_t a = 0; a < 3; ++a) {
      set(K::loadcell_gain_uN_per_count, a, c.gain_uN_per_count[a]);
      set(K::loadcell_offset_counts, a, c.offset_counts[a]);
      set(K::force_limit_mN, a, c.force_limit_mN[a]);
    }
    set(K::watchdog_timeout_ms, 0, c.watchdog_timeout_ms);
    return static_cast<proto::Reject>(set(K::sample_rate_hz, 0, c.sample_rate_hz, true).result);
  }
  void control(std::uint8_t op) {
    msg::control m;
    m.op = op;
    m.key = proto::kControlKey;
    send(m);
  }
  void arm() { control(1); }
  void jog(std::uint8_t ch, std::uint16_t target, std::uint16_t speed) {
    msg::jog j;
    j.channel = ch;
    j.target_pulse_us = target;
    j.speed_us_per_s = speed;
    send(j);
  }
  msg::table_ack upload(const Table& t, std::uint8_t table_id = 1) {
    const std::size_t m = mark();
    proto::TableUpload up;
    up.samples = reinterpret_cast<const std::uint16_t(*)[proto::kChannels]>(t.data());
    up.count = static_cast<std::uint16_t>(t.size());
    up.tick_us = static_cast<std::uint16_t>(rig_->config().identity.tick_us);
    up.table_id = table_id;
    send(up.begin());
    for (std::uint16_t k = 0; k < up.count; ++k) send(up.data(k));
    send(up.end());
    auto a = last<msg::table_ack>(m);
    EXPECT_TRUE(a) << "no table_ack";
    return a.value_or(msg::table_ack{});
  }

 private:
  void collect() {
    while (auto f = host_->receive(std::chrono::microseconds{0})) rx_.push_back(*f);
  }
  std::unique_ptr<drivers::LoopbackLink> host_;
  std::unique_ptr<drivers::LoopbackLink> rig_end_;
  std::unique_ptr<SimRig> rig_;
  std::vector<proto::Frame> rx_;
  int heartbeat_every_ = 50;
  std::uint8_t hb_ = 0;
};

}  // namespace orni::rig::test
