#include "rig/session.hpp"

#include "rig/live.hpp"

#include <algorithm>
#include <cmath>

#include "protocols/rig.hpp"
#include "protocols/sequences.hpp"

namespace orni::rig {

namespace {
using proto::ConfigKey;
using proto::EventCode;
using proto::MessageId;
using proto::Reject;
using proto::State;

template <class M>
bool decode_as(const proto::Frame& f, M& m) {
  return f.id == static_cast<std::uint16_t>(M::kId) && proto::decode(f, m) == Reject::ok;
}

std::string key_name(ConfigKey k, std::uint8_t index) {
  return "config key " + std::to_string(static_cast<int>(k)) + "[" + std::to_string(index) + "]";
}
}  // namespace

Session::Session(std::unique_ptr<drivers::Link> link, SessionOptions options)
    : link_(std::move(link)), options_(options),
      clock_(options.clock != nullptr ? options.clock : &wall_clock()) {
  if (!(options_.time_scale > 0)) throw std::invalid_argument("session time_scale must be > 0");
  if (options_.poll_period.count() <= 0) throw std::invalid_argument("session poll_period must be > 0");
  if (clock_->stepped()) {
    hb_next_ = clock_->now();  // the first heartbeat goes with the first poll
    return;
  }
  receiver_ = std::thread([this] { receive_loop(); });
  heartbeat_ = std::thread([this] { heartbeat_loop(); });
}

Session::~Session() {
  {
    std::lock_guard lock(mu_);
    stop_.store(true);
  }
  cv_.notify_all();
  stop_cv_.notify_all();
  if (heartbeat_.joinable()) heartbeat_.join();
  if (receiver_.joinable()) receiver_.join();
}

std::chrono::microseconds Session::host_time(std::chrono::microseconds rig) const {
  return std::chrono::microseconds(
      static_cast<std::int64_t>(std::llround(static_cast<double>(rig.count()) / options_.time_scale)));
}

void Session::send(const proto::Frame& f) {
  std::lock_guard lock(send_mu_);
  link_->send(f);
}

void Session::send_heartbeat() {
  msg::heartbeat h;
  h.protocol_version = proto::kProtocolVersion;
  h.counter = hb_counter_++;
  h.host_time_ms = static_cast<std::uint32_t>(
      std::chrono::duration_cast<std::chrono::milliseconds>(clock_->now().time_since_epoch())
          .count());
  send_msg(h);
  const auto now = clock_->now();
  {
    std::lock_guard lock(mu_);
    ++stats_.heartbeats_sent;
    if (hb_sent_) {
      stats_.longest_heartbeat_gap = std::max(
          stats_.longest_heartbeat_gap,
          std::chrono::duration_cast<std::chrono::microseconds>(now - hb_last_));
    }
  }
  hb_sent_ = true;
  hb_last_ = now;
}

void Session::heartbeat_loop() {
  const auto period = host_time(options_.heartbeat_period);
  hb_next_ = clock_->now();
  while (!stop_.load()) {
    send_heartbeat();
    hb_next_ += period;
    std::unique_lock lock(mu_);
    stop_cv_.wait_until(lock, hb_next_, [this] { return stop_.load(); });
  }
}

void Session::poll() {
  while (auto f = link_->receive(std::chrono::microseconds{0})) handle(*f);
  const auto now = clock_->now();
  if (now < hb_next_) return;
  send_heartbeat();
  const auto period = host_time(options_.heartbeat_period);
  while (hb_next_ <= now) hb_next_ += period;
}

template <class Pred>
bool Session::wait_until(std::unique_lock<std::mutex>& lock, Clock::time_point deadline,
                         Pred pred) {
  if (!clock_->stepped()) return cv_.wait_until(lock, deadline, pred);
  const auto step = host_time(options_.poll_period);
  for (;;) {
    if (pred()) return true;
    const auto now = clock_->now();
    if (now >= deadline) return false;
    lock.unlock();
    clock_->sleep_until(std::min({deadline, hb_next_, now + step}));
    poll();
    lock.lock();
  }
}

void Session::idle(std::chrono::microseconds host) {
  if (!clock_->stepped()) {
    clock_->sleep_for(host);
    return;
  }
  std::unique_lock lock(mu_);
  wait_until(lock, clock_->now() + host, [this] { return stop_.load(); });
}

void Session::receive_loop() {
  while (!stop_.load()) {
    auto f = link_->receive(std::chrono::milliseconds(20));
    if (!f) {
      if (!link_->up()) {
        cv_.notify_all();
        std::unique_lock lock(mu_);
        stop_cv_.wait_for(lock, std::chrono::milliseconds(20), [this] { return stop_.load(); });
      }
      continue;
    }
    handle(*f);
  }
}

void Session::handle(const proto::Frame& f) {
  std::lock_guard lock(mu_);
  ++stats_.frames_received;
  switch (static_cast<MessageId>(f.id)) {
    case MessageId::status: {
      msg::status m{};
      if (!decode_as(f, m)) break;
      status_.valid = true;
      status_.state = static_cast<State>(m.state);
      status_.fault = static_cast<proto::FaultCode>(m.fault_code);
      status_.flags = m.flags;
      status_.rx_frames = m.rx_frames;
      status_.rx_errors = m.rx_errors;
      status_.at = clock_->now();
      ++status_no_;
      if (m.protocol_version != proto::kProtocolVersion) status_.valid = false;
      if (options_.live != nullptr) options_.live->status(status_);
      break;
    }
    case MessageId::fault: {
      msg::fault m{};
      if (!decode_as(f, m)) break;
      faults_.push_back({static_cast<proto::FaultCode>(m.code), static_cast<State>(m.state),
                         m.channel, m.value});
      status_.state = State::fault;
      status_.fault = static_cast<proto::FaultCode>(m.code);
      if (options_.live != nullptr) options_.live->fault(faults_.back());
      break;
    }
    case MessageId::event: {
      msg::event m{};
      if (!decode_as(f, m)) break;
      RigEvent e{static_cast<EventCode>(m.code), m.arg, m.value, m.t_ms, -1};
      if (capturing_ && !samples_.empty()) e.sample_index = samples_.back().index;
      events_.push_back(e);
      if (events_.size() > 4096) events_.pop_front();
      ++event_no_;
      recent_events_.push_back(e);
      recent_event_no_.push_back(event_no_);
      if (recent_events_.size() > 256) {
        recent_events_.erase(recent_events_.begin());
        recent_event_no_.erase(recent_event_no_.begin());
      }
      if (e.code == EventCode::state_changed) status_.state = static_cast<State>(e.arg);
      if (e.code == EventCode::frame_rejected) {
        rejections_.push_back({event_no_, {e.value, static_cast<Reject>(e.arg)}});
        if (rejections_.size() > 256) rejections_.erase(rejections_.begin());
      }
      if (options_.live != nullptr) options_.live->event(e);
      break;
    }
    case MessageId::config_value: {
      msg::config_value m{};
      if (!decode_as(f, m)) break;
      last_value_ = m;
      ++value_no_;
      break;
    }
    case MessageId::diagnostics_timing: {
      msg::diagnostics_timing m{};
      if (decode_as(f, m)) diag_timing_ = m;
      break;
    }
    case MessageId::diagnostics_clock: {
      msg::diagnostics_clock m{};
      if (decode_as(f, m)) diag_clock_ = m;
      break;
    }
    case MessageId::diagnostics_links: {
      msg::diagnostics_links m{};
      if (decode_as(f, m)) diag_links_ = m;
      break;
    }
    case MessageId::table_ack: {
      msg::table_ack m{};
      if (!decode_as(f, m)) break;
      last_ack_ = m;
      ++ack_no_;
      break;
    }
    case MessageId::loadcell: {
      msg::loadcell m{};
      if (!decode_as(f, m)) break;
      RigSample s;
      s.seq = m.seq;
      s.force_mN = {m.force_x_mN, m.force_y_mN, m.force_z_mN};
      ++stats_.samples_received;
      ++sample_no_;
      if (capturing_) {
        if (last_seq_) {
          const std::uint16_t step = static_cast<std::uint16_t>(m.seq - *last_seq_);
          if (step > 1) stats_.samples_missed += step - 1u;
          capture_index_ += step;
        }
        s.index = capture_index_;
        last_seq_ = m.seq;
        samples_.push_back(s);
      }
      if (options_.live != nullptr) {
        if (live_pending_) options_.live->sample(*live_pending_);
        live_pending_ = s;
        live_pending_->measured_us = live_measured_;
      }
      break;
    }
    case MessageId::servo: {
      msg::servo m{};
      if (!decode_as(f, m)) break;
      const std::array<std::uint16_t, 3> p = {m.pulse0_us, m.pulse1_us, m.pulse2_us};
      if (capturing_ && !samples_.empty() && samples_.back().seq == m.seq) {
        samples_.back().commanded_us = p;
      }
      if (live_pending_ && live_pending_->seq == m.seq) live_pending_->commanded_us = p;
      break;
    }
    case MessageId::servo_measured: {
      msg::servo_measured m{};
      if (!decode_as(f, m)) break;
      measured_ = std::array<std::uint16_t, 3>{m.pulse0_us, m.pulse1_us, m.pulse2_us};
      if (capturing_ && !samples_.empty() && samples_.back().seq == m.seq) {
        samples_.back().measured_us = *measured_;
      }
      live_measured_ = *measured_;
      if (live_pending_ && live_pending_->seq == m.seq) live_pending_->measured_us = *measured_;
      break;
    }
    default:
      break;
  }
  cv_.notify_all();
}

bool Session::request(const proto::Frame& f, const std::function<bool()>& done,
                      std::chrono::milliseconds per_try, int attempts) {
  const auto wait = host_time(per_try);
  for (int a = 0; a < attempts; ++a) {
    if (a > 0) {
      std::lock_guard lock(mu_);
      ++stats_.retries;
    }
    send(f);
    std::unique_lock lock(mu_);
    if (wait_until(lock, clock_->now() + wait, [&] { return done() || stop_.load(); })) return done();
    if (!link_->up()) return false;
  }
  return false;
}

std::optional<Reject> Session::rejection_of(std::uint16_t id, std::uint64_t since) const {
  for (auto it = rejections_.rbegin(); it != rejections_.rend(); ++it) {
    if (it->first <= since) break;
    if (it->second.first == id) return it->second.second;
  }
  return std::nullopt;
}

void Session::refused(const std::string& what, Reject why) {
  throw SessionError("rig refused " + what + ": " + proto::to_string(why), why);
}

void Session::connect(std::chrono::milliseconds timeout) {
  {
    std::unique_lock lock(mu_);
    const bool got = wait_until(lock, clock_->now() + host_time(timeout), [this] {
      return status_no_ > 0 || stop_.load();
    });
    if (!got || status_no_ == 0) {
      throw SessionError("no status from the rig on " + link_->describe() + " within " +
                         std::to_string(timeout.count()) + " ms");
    }
    if (!status_.valid) {
      throw SessionError("the rig speaks another protocol version (host: " +
                         std::to_string(proto::kProtocolVersion) + ")");
    }
  }
  rig_id_ = static_cast<std::uint32_t>(get(ConfigKey::rig_id).value);
  tick_us_ = static_cast<std::uint32_t>(get(ConfigKey::tick_us).value);
}

msg::config_value Session::set(ConfigKey key, std::uint8_t index, std::int32_t value,
                               bool commit) {
  msg::config_set m;
  m.key = static_cast<std::uint8_t>(key);
  m.index = index;
  m.value = value;
  m.commit = commit ? 1 : 0;
  std::uint64_t since;
  {
    std::lock_guard lock(mu_);
    since = value_no_;
  }
  const auto matches = [&] {
    return value_no_ > since && last_value_ && last_value_->key == m.key &&
           last_value_->index == index;
  };
  if (!request(proto::encode(m), matches, options_.reply_timeout, options_.attempts)) {
    throw SessionError("no answer from the rig to setting " + key_name(key, index));
  }
  std::lock_guard lock(mu_);
  const msg::config_value v = *last_value_;
  if (v.result != 0) refused("setting " + key_name(key, index), static_cast<Reject>(v.result));
  return v;
}

msg::config_value Session::get(ConfigKey key, std::uint8_t index) {
  msg::config_get m;
  m.key = static_cast<std::uint8_t>(key);
  m.index = index;
  std::uint64_t since;
  {
    std::lock_guard lock(mu_);
    since = value_no_;
  }
  const auto matches = [&] {
    return value_no_ > since && last_value_ && last_value_->key == m.key &&
           last_value_->index == index;
  };
  if (!request(proto::encode(m), matches, options_.reply_timeout, options_.attempts)) {
    throw SessionError("no answer from the rig to reading " + key_name(key, index));
  }
  std::lock_guard lock(mu_);
  const msg::config_value v = *last_value_;
  if (v.result != 0) refused("reading " + key_name(key, index), static_cast<Reject>(v.result));
  return v;
}

void Session::configure(const proto::Config& c) {
  const State st = status().state;
  const bool at_rest = st == State::idle || st == State::fault;
  if (at_rest) calibration_mode(true);
  try {
    set_all(c);
  } catch (...) {
    if (at_rest && link_up()) {
      try {
        calibration_mode(false);
      } catch (const SessionError&) {
        // The first error is the one to report; the rig leaves the mode when the host goes.
      }
    }
    throw;
  }
  if (at_rest) calibration_mode(false);
}

void Session::calibration_mode(bool on) {
  std::uint64_t since;
  {
    std::lock_guard lock(mu_);
    since = event_no_;
  }
  msg::control m;
  m.op = static_cast<std::uint8_t>(on ? proto::ControlOp::enter_calibration
                                    : proto::ControlOp::leave_calibration);
  m.key = proto::kControlKey;
  const auto id = static_cast<std::uint16_t>(MessageId::control);
  const bool ok = request(proto::encode(m), [&] {
    return ((status_.flags & kStatusCalibrating) != 0) == on || rejection_of(id, since).has_value();
  }, options_.reply_timeout, options_.attempts);
  std::lock_guard lock(mu_);
  if (auto why = rejection_of(id, since)) {
    refused(on ? "to enter calibration mode" : "to leave calibration mode", *why);
  }
  if (!ok) {
    throw SessionError(std::string("the rig did not ") + (on ? "enter" : "leave") +
                       " calibration mode");
  }
}

void Session::set_all(const proto::Config& c) {
  proto::for_each_config_set(c, [&](const msg::config_set& m) {
    const auto key = static_cast<ConfigKey>(m.key);
    const auto v = set(key, m.index, m.value, m.commit != 0);
    if (v.value != m.value) {
      throw SessionError("the rig read back " + key_name(key, m.index) + " as " +
                         std::to_string(v.value) + ", not " + std::to_string(m.value));
    }
  });
  // Read the active configuration back: what was committed is what we meant.
  const proto::Config back = read_config();
  for (std::size_t ch = 0; ch < 3; ++ch) {
    if (!(back.channel[ch] == c.channel[ch])) {
      throw SessionError("the rig's active limits of channel " + std::to_string(ch) +
                         " differ from those sent");
    }
  }
}

proto::Config Session::read_config() {
  proto::Config c;
  for (const proto::ConfigItem& it : proto::kConfigItems.item) {
    proto::config_value(c, it) = get(it.key, it.index).value;
  }
  return c;
}

void Session::upload(const Table& t, std::uint8_t channels, std::uint8_t table_id,
                     std::uint32_t sample_tick_us) {
  if (t.size() < 2 || t.size() > proto::kMaxTableSamples) {
    throw SessionError("a table has 2.." + std::to_string(proto::kMaxTableSamples) +
                       " samples, not " + std::to_string(t.size()));
  }
  const std::uint32_t rig_tick = tick_us_ == 0 ? 1000 : tick_us_;
  const std::uint32_t tick = sample_tick_us == 0 ? rig_tick : sample_tick_us;
  if (tick > 65535 || tick % rig_tick != 0) {
    throw SessionError("a table's sample period of " + std::to_string(tick) +
                       " us is not a whole number of the rig's " + std::to_string(rig_tick) +
                       " us ticks up to 65535 us");
  }
  proto::TableUpload up;
  up.samples = reinterpret_cast<const std::uint16_t(*)[proto::kChannels]>(t.data());
  up.count = static_cast<std::uint16_t>(t.size());
  up.channels = channels;
  up.tick_us = static_cast<std::uint16_t>(tick);
  up.table_id = table_id;
  for (int attempt = 0; attempt < options_.attempts; ++attempt) {
    if (attempt > 0) {
      std::lock_guard lock(mu_);
      ++stats_.retries;
    }
    std::uint64_t since;
    {
      std::lock_guard lock(mu_);
      since = ack_no_;
    }
    up.send_all([this](const proto::Frame& f) { send(f); });
    std::unique_lock lock(mu_);
    const bool got = wait_until(lock, clock_->now() + host_time(options_.reply_timeout),
                                [&] { return ack_no_ > since || stop_.load(); });
    if (!got || ack_no_ <= since) {
      if (!link_->up()) break;
      continue;  // lost frames: upload again from the start
    }
    const msg::table_ack a = *last_ack_;
    if (a.result == 0) return;
    const auto why = static_cast<Reject>(a.result);
    if (why == Reject::incomplete_table || why == Reject::crc_mismatch) continue;  // lost frames
    throw SessionError(std::string("rig refused the table: ") + proto::to_string(why) +
                       " (channel " + std::to_string(a.channel) + ", sample " +
                       std::to_string(a.index) + ")",
                       why);
  }
  throw SessionError("no valid table_ack from the rig after " +
                     std::to_string(options_.attempts) + " uploads");
}

void Session::control(proto::ControlOp op) {
  msg::control m;
  m.op = static_cast<std::uint8_t>(op);
  m.key = proto::kControlKey;
  send_msg(m);
}

void Session::arm() {
  msg::control m;
  m.op = static_cast<std::uint8_t>(proto::ControlOp::arm);
  m.key = proto::kControlKey;
  const auto id = static_cast<std::uint16_t>(MessageId::control);
  for (int attempt = 0;; ++attempt) {
    std::uint64_t since;
    {
      std::lock_guard lock(mu_);
      since = event_no_;
    }
    const bool ok = request(proto::encode(m), [&] {
      return status_.state == State::armed || rejection_of(id, since).has_value();
    }, options_.reply_timeout, options_.attempts);
    std::optional<Reject> why;
    {
      std::lock_guard lock(mu_);
      why = rejection_of(id, since);
      if (!why && ok) return;
    }
    // Not ready: just after a commit the stream may not have started, and the firmware counts
    // only heartbeats received under a committed configuration (its timeout is part of it).
    // Wait for a heartbeat period and a few samples, then try again.
    if (why == Reject::not_ready && attempt + 1 < options_.attempts) {
      std::unique_lock lock(mu_);
      wait_until(lock,
                 clock_->now() + host_time(options_.heartbeat_period) + std::chrono::milliseconds(5),
                 [this] { return stop_.load(); });
      lock.unlock();
      if (wait_samples(3, options_.reply_timeout)) continue;
    }
    if (why) refused("to arm", *why);
    throw SessionError("the rig did not arm (state " + std::string(to_string(status().state)) + ")");
  }
}

void Session::disarm() {
  control(proto::ControlOp::disarm);
  if (!wait_state(State::idle, options_.reply_timeout * options_.attempts)) {
    throw SessionError("the rig did not disarm (state " + std::string(to_string(status().state)) + ")");
  }
}

void Session::clear_fault() {
  std::uint64_t since;
  {
    std::lock_guard lock(mu_);
    since = event_no_;
  }
  msg::control m;
  m.op = static_cast<std::uint8_t>(proto::ControlOp::clear_fault);
  m.key = proto::kControlKey;
  const auto id = static_cast<std::uint16_t>(MessageId::control);
  const bool ok = request(proto::encode(m), [&] {
    return status_.state == State::idle || rejection_of(id, since).has_value();
  }, options_.reply_timeout, options_.attempts);
  std::lock_guard lock(mu_);
  if (auto why = rejection_of(id, since)) refused("to clear the fault", *why);
  if (!ok) throw SessionError("the rig did not clear its fault");
}

void Session::tare(std::uint16_t samples) {
  std::uint64_t since;
  std::uint64_t retries_before;
  {
    std::lock_guard lock(mu_);
    since = event_no_;
    retries_before = stats_.retries;
  }
  msg::tare m;
  m.samples = samples;
  const auto id = static_cast<std::uint16_t>(MessageId::tare);
  // Twice the averaging time at the configured rate, at least the reply timeout, per try.
  const auto per_try = std::max(options_.reply_timeout,
                                std::chrono::milliseconds(2 * samples + 100));
  const bool ok = request(proto::encode(m), [&] {
    for (std::size_t i = recent_events_.size(); i-- > 0;) {
      if (recent_event_no_[i] <= since) break;
      if (recent_events_[i].code == EventCode::tared) return true;
    }
    return rejection_of(id, since).has_value();
  }, per_try, options_.attempts);
  std::unique_lock lock(mu_);
  if (auto why = rejection_of(id, since)) refused("to tare", *why);
  if (!ok) throw SessionError("the rig did not finish a tare of " + std::to_string(samples) + " samples");
  if (stats_.retries == retries_before) return;
  // A retry may have crossed the first try's tared event and started the averaging again:
  // return only once a status sent after the retry reached the rig says no tare is running
  // (a status period after now; the firmware carries on a repeated tare, never restarts it).
  const auto after = clock_->now() + host_time(std::chrono::milliseconds(150));
  const bool settled = wait_until(lock, after + host_time(per_try * options_.attempts), [&] {
    return stop_.load() ||
           (status_.at >= after && (status_.flags & kStatusTaring) == 0);
  });
  if (!settled || stop_.load()) {
    throw SessionError("the rig did not finish a repeated tare of " + std::to_string(samples) + " samples");
  }
}

bool Session::jog(std::uint8_t channel, std::uint16_t target_us, std::uint16_t speed_us_per_s,
                  std::chrono::milliseconds timeout) {
  std::uint64_t since;
  {
    std::lock_guard lock(mu_);
    since = event_no_;
  }
  msg::jog m;
  m.channel = channel;
  m.target_pulse_us = target_us;
  m.speed_us_per_s = speed_us_per_s;
  const auto id = static_cast<std::uint16_t>(MessageId::jog);
  send_msg(m);
  std::unique_lock lock(mu_);
  bool done = false;
  wait_until(lock, clock_->now() + host_time(timeout), [&] {
    for (std::size_t i = recent_events_.size(); i-- > 0;) {
      if (recent_event_no_[i] <= since) break;
      if (recent_events_[i].code == EventCode::jog_done && recent_events_[i].arg == channel) {
        done = true;
        return true;
      }
    }
    return rejection_of(id, since).has_value() || status_.state == State::fault ||
           !link_->up() || stop_.load();
  });
  if (auto why = rejection_of(id, since)) refused("the jog", *why);
  return done;
}

void Session::run(std::uint16_t cycles, std::uint8_t ramp_in, std::uint8_t ramp_out) {
  std::uint64_t since;
  {
    std::lock_guard lock(mu_);
    since = event_no_;
  }
  msg::run m;
  m.cycles = cycles;
  m.ramp_in_cycles = ramp_in;
  m.ramp_out_cycles = ramp_out;
  const auto id = static_cast<std::uint16_t>(MessageId::run);
  send_msg(m);
  std::unique_lock lock(mu_);
  const bool ok = wait_until(lock, clock_->now() + host_time(options_.reply_timeout * options_.attempts), [&] {
    return status_.state == State::running || rejection_of(id, since).has_value() ||
           stop_.load();
  });
  if (auto why = rejection_of(id, since)) refused("to run", *why);
  if (!ok || status_.state != State::running) {
    throw SessionError("the rig did not start running (state " + std::string(to_string(status_.state)) + ")");
  }
}

void Session::stop(std::uint8_t ramp_out_cycles) {
  msg::stop m;
  m.ramp_out_cycles = ramp_out_cycles;
  send_msg(m);
}

void Session::estop(std::uint8_t reason) {
  msg::estop m;
  m.reason = reason;
  send_msg(m);
}

bool Session::wait_state(State s, std::chrono::milliseconds timeout) {
  std::unique_lock lock(mu_);
  return wait_until(lock, clock_->now() + host_time(timeout),
                    [&] { return status_.state == s || stop_.load(); }) &&
         status_.state == s;
}

RigStatus Session::status() const {
  std::lock_guard lock(mu_);
  return status_;
}

std::vector<RigFault> Session::take_faults() {
  std::lock_guard lock(mu_);
  std::vector<RigFault> out(faults_.begin(), faults_.end());
  faults_.clear();
  return out;
}

std::vector<RigEvent> Session::take_events() {
  std::lock_guard lock(mu_);
  std::vector<RigEvent> out(events_.begin(), events_.end());
  events_.clear();
  return out;
}

void Session::capture(bool on) {
  std::lock_guard lock(mu_);
  capturing_ = on;
  if (on) {
    samples_.clear();
    last_seq_.reset();
    capture_index_ = 0;
  }
}

std::vector<RigSample> Session::take_samples() {
  std::lock_guard lock(mu_);
  std::vector<RigSample> out;
  out.swap(samples_);
  // While capturing, the newest sample may still get its servo / servo_measured frames (they
  // follow its loadcell frame): it stays until the next sample's frame has come.
  if (capturing_ && !out.empty()) {
    samples_.push_back(out.back());
    out.pop_back();
  }
  return out;
}

std::optional<std::array<std::uint16_t, 3>> Session::measured_us() const {
  std::lock_guard lock(mu_);
  return measured_;
}

bool Session::wait_samples(std::size_t n, std::chrono::milliseconds timeout) {
  std::unique_lock lock(mu_);
  const std::uint64_t target = sample_no_ + n;
  return wait_until(lock, clock_->now() + host_time(timeout), [&] {
           return sample_no_ >= target || !link_->up() || stop_.load();
         }) &&
         sample_no_ >= target;
}

SessionStats Session::stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}


// The three replies carry the request's token: an answer to an earlier request (a retry's
// first try answered late) is never mixed into this one.
RigDiagnostics Session::diagnostics() {
  std::uint8_t token;
  std::uint64_t since;
  {
    std::lock_guard lock(mu_);
    token = ++diag_token_;
    since = event_no_;
  }
  const auto complete = [&] {
    return diag_timing_ && diag_timing_->token == token && diag_clock_ &&
           diag_clock_->token == token && diag_links_ && diag_links_->token == token;
  };
  const auto id = static_cast<std::uint16_t>(MessageId::diagnostics_get);
  const bool done = request(proto::encode(msg::diagnostics_get{token}),
                            [&] { return complete() || rejection_of(id, since).has_value(); },
                            options_.reply_timeout, options_.attempts);
  std::lock_guard lock(mu_);
  if (const auto why = rejection_of(id, since)) refused("diagnostics", *why);
  if (!done || !complete()) throw SessionError("no answer from the rig to diagnostics");
  RigDiagnostics d;
  d.step_cycles_max = diag_timing_->step_cycles_max;
  d.uptime_ms = diag_timing_->uptime_ms;
  d.clock_source = static_cast<fw::ClockSource>(diag_clock_->clock_source);
  d.clock_check = static_cast<fw::ClockVerdict>(diag_clock_->clock_check);
  d.clock_hz = diag_clock_->clock_hz;
  d.rx_lost = diag_links_->rx_lost;
  d.serial_overruns = diag_links_->serial_overruns;
  d.can_overruns = diag_links_->can_overruns;
  return d;
}

}  // namespace orni::rig
