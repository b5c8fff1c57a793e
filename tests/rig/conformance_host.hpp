// Test helper for the protocol conformance suite (test_conformance.cpp): a host that speaks raw
// frames to a rig over any drivers::Link, in real time. A receiver thread keeps every frame the
// rig sends, with its arrival time, for the test to search; a heartbeat thread can be switched
// off (the watchdog cases) or made to send a wrong protocol version. Sends from the test and
// the heartbeat thread are serialised (one sender at a time, as drivers::Link requires).
//
// Waits are generous real-time timeouts (kWait): they end as soon as what they wait for
// arrives, so a slow machine or an emulator competing for the CPU costs time, not failures.
// A helper that times out throws std::runtime_error naming what it waited for (gtest reports it
// as a failure of the test).
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "drivers/link.hpp"
#include "protocols/contract.hpp"
#include "protocols/codec.hpp"
#include "protocols/framing.hpp"
#include "protocols/sequences.hpp"

namespace orni::rig::conformance {

namespace msg = proto::msg;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;
using Table = std::vector<std::array<std::uint16_t, 3>>;

inline constexpr std::chrono::milliseconds kWait{3000};
inline constexpr std::chrono::milliseconds kHeartbeatPeriod{50};

template <class M>
bool decode_as(const proto::Frame& f, M& m) {
  return f.id == static_cast<std::uint16_t>(M::kId) && proto::decode(f, m) == proto::Reject::ok;
}

struct Rx {
  Clock::time_point at;
  proto::Frame frame;
};

class Host {
 public:
  explicit Host(std::unique_ptr<drivers::Link> link) : link_(std::move(link)) {
    receiver_ = std::thread([this] { receive_loop(); });
    heartbeat_ = std::thread([this] { heartbeat_loop(); });
  }
  ~Host() {
    {
      std::lock_guard lock(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    hb_cv_.notify_all();
    heartbeat_.join();
    receiver_.join();
  }
  Host(const Host&) = delete;
  Host& operator=(const Host&) = delete;

  drivers::Link& link() { return *link_; }

  // ---- sending ----------------------------------------------------------------------------

  // Heartbeats every kHeartbeatPeriod while on, carrying `version`. Switched off, none is sent
  // after this returns.
  void heartbeats(bool on, std::uint8_t version = proto::kProtocolVersion) {
    std::unique_lock lock(mu_);
    hb_on_ = on;
    hb_version_ = version;
    hb_cv_.notify_all();
    if (!on) hb_cv_.wait(lock, [this] { return !hb_sending_; });
  }
  // When the last heartbeat went out (epoch if none).
  Clock::time_point last_heartbeat() const {
    std::lock_guard lock(mu_);
    return last_hb_;
  }
  void send_frame(const proto::Frame& f) {
    std::lock_guard lock(send_mu_);
    if (!link_->send(f)) throw std::runtime_error("host: send failed on " + link_->describe());
  }
  template <class M>
  void send(const M& m) {
    send_frame(proto::encode(m));
  }
  void send_bytes(const std::vector<std::uint8_t>& bytes) {
    std::lock_guard lock(send_mu_);
    if (!link_->send_bytes(bytes.data(), bytes.size())) {
      throw std::runtime_error("host: raw bytes not accepted by " + link_->describe());
    }
  }

  // ---- what the rig sent --------------------------------------------------------------------

  std::size_t mark() const {
    std::lock_guard lock(mu_);
    return rx_.size();
  }
  std::vector<Rx> frames(std::size_t from = 0) const {
    std::lock_guard lock(mu_);
    return {rx_.begin() + static_cast<std::ptrdiff_t>(std::min(from, rx_.size())), rx_.end()};
  }
  template <class M>
  std::vector<M> all(std::size_t from = 0) const {
    std::vector<M> out;
    for (const Rx& r : frames(from)) {
      M m{};
      if (decode_as(r.frame, m)) out.push_back(m);
    }
    return out;
  }
  // The first M at or after `from` for which pred holds; its position in *at when given.
  template <class M>
  std::optional<M> wait_for(std::size_t from, const std::function<bool(const M&)>& pred,
                            std::chrono::milliseconds timeout = kWait, std::size_t* at = nullptr) {
    std::unique_lock lock(mu_);
    std::size_t i = from;
    std::optional<M> found;
    cv_.wait_for(lock, timeout, [&] {
      for (; i < rx_.size(); ++i) {
        M m{};
        if (decode_as(rx_[i].frame, m) && pred(m)) {
          found = m;
          if (at != nullptr) *at = i;
          return true;
        }
      }
      return stop_;
    });
    return found;
  }
  template <class M>
  M expect(std::size_t from, const std::function<bool(const M&)>& pred, const std::string& what,
           std::chrono::milliseconds timeout = kWait, std::size_t* at = nullptr) {
    auto m = wait_for<M>(from, pred, timeout, at);
    if (!m) {
      throw std::runtime_error("no " + what + " from the rig within " +
                               std::to_string(timeout.count()) + " ms");
    }
    return *m;
  }
  // Waits until no frame has arrived for `quiet` (nothing in flight), or `timeout`.
  void settle(std::chrono::milliseconds quiet, std::chrono::milliseconds timeout = kWait) {
    const auto end = Clock::now() + timeout;
    std::size_t seen = mark();
    auto since = Clock::now();
    while (Clock::now() < end) {
      std::this_thread::sleep_for(5ms);
      const std::size_t now_seen = mark();
      if (now_seen != seen) {
        seen = now_seen;
        since = Clock::now();
      } else if (Clock::now() - since >= quiet) {
        return;
      }
    }
  }

  // ---- requests -----------------------------------------------------------------------------

  msg::config_value set(proto::ConfigKey key, std::uint8_t index, std::int32_t value,
                        bool commit = false) {
    msg::config_set m{};
    m.key = static_cast<std::uint8_t>(key);
    m.index = index;
    m.value = value;
    m.commit = commit ? 1 : 0;
    return request_value(proto::encode(m), m.key, index, "config_value answering a set");
  }
  msg::config_value get(proto::ConfigKey key, std::uint8_t index = 0) {
    return get_raw(static_cast<std::uint8_t>(key), index);
  }
  msg::config_value get_raw(std::uint8_t key, std::uint8_t index) {
    msg::config_get m{};
    m.key = key;
    m.index = index;
    return request_value(proto::encode(m), key, index, "config_value answering a get");
  }
  msg::config_value set_raw(std::uint8_t key, std::uint8_t index, std::int32_t value) {
    msg::config_set m{};
    m.key = key;
    m.index = index;
    m.value = value;
    return request_value(proto::encode(m), key, index, "config_value answering a set");
  }

  // Every key of c set in calibration mode (control op 4 before, op 5 after: frames are taken
  // in order), the last with commit; throws unless every answer is ok.
  void configure(const proto::Config& c) {
    control(4);
    struct Leave {
      Host* h;
      ~Leave() { h->control(5); }
    } leave{this};
    proto::for_each_config_set(c, [&](const msg::config_set& m) {
      const auto v = set(static_cast<proto::ConfigKey>(m.key), m.index, m.value, m.commit != 0);
      if (v.result != 0 || v.value != m.value) {
        throw std::runtime_error("configure: key " + std::to_string(int(v.key)) + "[" +
                                 std::to_string(int(v.index)) + "] answered result " +
                                 std::to_string(int(v.result)) + " value " +
                                 std::to_string(v.value));
      }
    });
  }
  // The active configuration, read key by key.
  proto::Config read_config() {
    proto::Config c;
    for (const proto::ConfigItem& it : proto::kConfigItems.item) {
      proto::config_value(c, it) = get(it.key, it.index).value;
    }
    return c;
  }

  // An upload: table_begin, table_data for `indices` (default all, in order), table_end with
  // `crc` (default the right one); returns the table_ack.
  msg::table_ack upload(const Table& t, std::uint8_t channels = 3, std::uint16_t tick_us = 1000,
                        std::uint8_t table_id = 1, std::optional<std::uint32_t> crc = {},
                        std::optional<std::vector<std::uint16_t>> indices = {}) {
    const std::size_t from = mark();
    proto::TableUpload up;
    up.samples = reinterpret_cast<const std::uint16_t(*)[proto::kChannels]>(t.data());
    up.count = static_cast<std::uint16_t>(t.size());
    up.channels = channels;
    up.tick_us = tick_us;
    up.table_id = table_id;
    send(up.begin());
    if (indices) {
      for (std::uint16_t k : *indices) send(up.data(k));
    } else {
      for (std::uint16_t k = 0; k < up.count; ++k) send(up.data(k));
    }
    msg::table_end e = up.end();
    if (crc) e.crc32 = *crc;
    send(e);
    return expect<msg::table_ack>(
        from, [](const msg::table_ack&) { return true; }, "table_ack");
  }

  void control(std::uint8_t op) {
    msg::control m{};
    m.op = op;
    m.key = proto::kControlKey;
    send(m);
  }
  // A control op answered either by the state it leads to or by a frame_rejected for it.
  // Returns the rejection's reason, or ok.
  proto::Reject control_and_wait(std::uint8_t op, proto::State want) {
    const std::size_t from = mark();
    control(op);
    return state_or_rejection(from, want, static_cast<std::uint16_t>(proto::MessageId::control));
  }
  proto::Reject state_or_rejection(std::size_t from, proto::State want, std::uint16_t id) {
    std::optional<proto::Reject> why;
    const auto ev = wait_for<msg::event>(from, [&](const msg::event& e) {
      if (e.code == static_cast<std::uint8_t>(proto::EventCode::frame_rejected) && e.value == id) {
        why = static_cast<proto::Reject>(e.arg);
        return true;
      }
      return e.code == static_cast<std::uint8_t>(proto::EventCode::state_changed) &&
             e.arg == static_cast<std::uint8_t>(want);
    });
    if (!ev) throw std::runtime_error("neither the state nor a refusal came after a request");
    return why.value_or(proto::Reject::ok);
  }
  // The rejection of a frame of `id` at or after `from`.
  std::optional<proto::Reject> rejection(std::size_t from, std::uint16_t id,
                                         std::chrono::milliseconds timeout = kWait) {
    const auto ev = wait_for<msg::event>(
        from,
        [&](const msg::event& e) {
          return e.code == static_cast<std::uint8_t>(proto::EventCode::frame_rejected) &&
                 e.value == id;
        },
        timeout);
    if (!ev) return std::nullopt;
    return static_cast<proto::Reject>(ev->arg);
  }
  // Arms and waits for armed; throws with the reason when refused. A refusal for not_ready (no
  // heartbeat or sample yet under a fresh configuration) is retried a few times.
  void arm() {
    for (int attempt = 0; attempt < 10; ++attempt) {
      const proto::Reject r = control_and_wait(1, proto::State::armed);
      if (r == proto::Reject::ok) return;
      if (r != proto::Reject::not_ready) {
        throw std::runtime_error(std::string("arm refused: ") + proto::to_string(r));
      }
      std::this_thread::sleep_for(kHeartbeatPeriod * 2);
    }
    throw std::runtime_error("arm refused: not-ready, ten times");
  }
  // A barrier: a config_get answered. The rig handles frames in order and answers in order, so
  // once it is answered everything sent before it has been handled and its answers are here,
  // however long the link or a stalled emulator took (a sleep would only guess).
  // Returns the position of the answer in frames().
  std::size_t sync() {
    const std::size_t from = mark();
    msg::config_get m{};
    m.key = static_cast<std::uint8_t>(proto::ConfigKey::rig_id);
    send(m);
    std::size_t at = 0;
    expect<msg::config_value>(
        from, [&](const msg::config_value& v) { return v.key == m.key; }, "sync's config_value",
        kWait, &at);
    return at;
  }
  // The next status frame at or after `from`.
  msg::status status(std::size_t from) {
    return expect<msg::status>(
        from, [](const msg::status&) { return true; }, "status");
  }
  // The first status after now.
  msg::status fresh_status() { return status(mark()); }

 private:
  msg::config_value request_value(const proto::Frame& f, std::uint8_t key, std::uint8_t index,
                                  const std::string& what) {
    const std::size_t from = mark();
    send_frame(f);
    return expect<msg::config_value>(
        from, [&](const msg::config_value& v) { return v.key == key && v.index == index; }, what);
  }

  void receive_loop() {
    for (;;) {
      {
        std::lock_guard lock(mu_);
        if (stop_) return;
      }
      auto f = link_->receive(20ms);
      if (!f) {
        if (!link_->up()) std::this_thread::sleep_for(20ms);
        continue;
      }
      {
        std::lock_guard lock(mu_);
        rx_.push_back({Clock::now(), *f});
      }
      cv_.notify_all();
    }
  }

  void heartbeat_loop() {
    std::uint8_t counter = 0;
    auto next = Clock::now();
    std::unique_lock lock(mu_);
    while (!stop_) {
      if (!hb_on_) {
        hb_cv_.wait(lock, [this] { return stop_ || hb_on_; });
        next = Clock::now();
        continue;
      }
      msg::heartbeat h{};
      h.protocol_version = hb_version_;
      h.counter = counter++;
      h.host_time_ms = static_cast<std::uint32_t>(
          std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now().time_since_epoch())
              .count());
      hb_sending_ = true;
      lock.unlock();
      {
        std::lock_guard send_lock(send_mu_);
        link_->send(proto::encode(h));
      }
      lock.lock();
      hb_sending_ = false;
      last_hb_ = Clock::now();
      hb_cv_.notify_all();
      next += kHeartbeatPeriod;
      hb_cv_.wait_until(lock, next, [this] { return stop_ || !hb_on_; });
    }
  }

  std::unique_ptr<drivers::Link> link_;
  mutable std::mutex mu_;
  std::condition_variable cv_;     // frames arrived
  std::condition_variable hb_cv_;  // heartbeat settings changed, or stop
  std::vector<Rx> rx_;
  bool stop_ = false;
  bool hb_on_ = false;
  bool hb_sending_ = false;
  std::uint8_t hb_version_ = proto::kProtocolVersion;
  Clock::time_point last_hb_{};
  std::mutex send_mu_;
  std::thread receiver_;
  std::thread heartbeat_;
};

}  // namespace orni::rig::conformance
