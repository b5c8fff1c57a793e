// The host's session with one rig over any drivers::Link: a receiver thread that sorts what the
// rig sends (status, faults, events, replies, the load-cell stream), a heartbeat thread, and
// blocking request/reply calls for the one control thread that uses the session.
//
// Requests that are idempotent (config set/get, table upload, arm, tare, jog, run) are retried
// when their answer does not come within the reply timeout; a refusal by the rig is never
// retried: it throws SessionError naming the rig's reason (the Reject, e.g. "no_limits").
//
// Time: `time_scale` is rig seconds per host second (a simulated rig run faster than real time,
// `orni rig-sim --speed`). Every timeout and the heartbeat period the session uses are host-time
// figures divided by it, so the rig sees the same heartbeat rate and the host waits as long in rig
// time whatever the speed.
//
// Clock: SessionOptions::clock (null: the wall clock). With a stepped clock (tests) the session
// has no threads: its blocking calls poll the link every poll_period of rig time and send the
// heartbeats that fall due, sleeping on the clock in between, and time passes only inside them
// (or in idle()).
//
// Threading: one control thread calls the blocking methods; status(), stats(), measured_us()
// and link_up() may be called from any thread.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "drivers/link.hpp"
#include "firmware/core.hpp"
#include "protocols/codec.hpp"
#include "rig/clock.hpp"

namespace orni::rig {

namespace msg = proto::msg;

class LiveSink;  // rig/live.hpp

using Table = std::vector<std::array<std::uint16_t, 3>>;

struct SessionError : std::runtime_error {
  explicit SessionError(const std::string& what, std::optional<proto::Reject> why = std::nullopt)
      : std::runtime_error(what), reject(why) {}
  // The rig's reason when it refused the request; nullopt when it did not answer, the link went
  // down or a read-back differed.
  std::optional<proto::Reject> reject;
};

struct SessionOptions {
  std::chrono::milliseconds heartbeat_period{50};
  std::chrono::milliseconds reply_timeout{250};
  int attempts = 3;         // tries of an idempotent request before giving up
  double time_scale = 1.0;  // rig seconds per host second
  Clock* clock = nullptr;   // host time; null: wall_clock(). Must outlive the session.
  // With a stepped clock: the rig time between two looks at the link (one rig tick).
  std::chrono::microseconds poll_period{1000};
  // Told everything the session receives, and asked by a trial for an operator's stop (a live
  // view: rig/live.hpp). Null: nobody. Must outlive the session; must never block.
  LiveSink* live = nullptr;
};

// One streamed load-cell sample with the commanded pulses of the same tick.
struct RigSample {
  std::uint32_t index = 0;   // samples since capture started, gaps included (seq unwrapped)
  std::uint16_t seq = 0;
  std::array<std::int16_t, 3> force_mN = {0, 0, 0};
  std::array<std::uint16_t, 3> commanded_us = {0, 0, 0};  // 0: no servo frame for this seq
  // Measured positions (servo_measured, every 10th seq): 0 for a channel without feedback and
  // for the samples that carry none.
  std::array<std::uint16_t, 3> measured_us = {0, 0, 0};
};

// RigStatus::flags bits the host reads (the status message's flags field), from the catalogue
// (protocols/enums.def, StatusFlag).
inline constexpr std::uint8_t kStatusTared = proto::flag(proto::StatusFlag::tared),
                              kStatusEStop = proto::flag(proto::StatusFlag::estop),
                              kStatusTaring = proto::flag(proto::StatusFlag::taring),
                              kStatusRxLost = proto::flag(proto::StatusFlag::rx_lost),
                              kStatusCalibrating = proto::flag(proto::StatusFlag::calibrating),
                              kStatusEStopHeld = proto::flag(proto::StatusFlag::estop_held);

struct RigStatus {
  bool valid = false;  // a status frame has been received
  proto::State state = proto::State::idle;
  proto::FaultCode fault = proto::FaultCode::none;
  std::uint8_t flags = 0;
  std::uint16_t rx_frames = 0;
  std::uint16_t rx_errors = 0;
  Clock::time_point at{};  // host time of the last status frame
};

struct RigFault {
  proto::FaultCode code = proto::FaultCode::none;
  proto::State before = proto::State::idle;
  std::uint8_t channel = 255;
  std::int32_t value = 0;
};

struct RigEvent {
  proto::EventCode code{};
  std::uint8_t arg = 0;
  std::uint16_t value = 0;
  std::uint32_t t_ms = 0;
  // While capturing: RigSample::index of the last sample received before this event (-1: none
  // yet). The firmware sends a tick's events before its stream frames, so a phase that starts
  // at a tick starts with sample sample_index + 1.
  std::int64_t sample_index = -1;
};

// The rig's answer to diagnostics_get (docs/protocol.md, "Diagnostics"): the board's figures
// (0, source unknown, where the board has none: the simulated rig) and the firmware's own.
struct RigDiagnostics {
  std::uint32_t step_cycles_max = 0;  // worst firmware step since boot, core clock cycles
  std::uint32_t uptime_ms = 0;
  fw::ClockSource clock_source = fw::ClockSource::unknown;
  fw::ClockVerdict clock_check = fw::ClockVerdict::not_checked;
  std::uint32_t clock_hz = 0;         // measured at boot
  std::uint32_t rx_lost = 0;          // frames lost before the firmware core
  std::uint32_t serial_overruns = 0;
  std::uint32_t can_overruns = 0;
};


struct SessionStats {
  std::uint64_t heartbeats_sent = 0;
  std::chrono::microseconds longest_heartbeat_gap{0};  // between two heartbeat sends
  std::uint64_t frames_received = 0;
  std::uint64_t samples_received = 0;
  std::uint64_t samples_missed = 0;  // gaps in the load-cell seq while capturing
  std::uint64_t retries = 0;
};

// The protocol's names (protocols/enums.def), beside the rig's own to_string overloads.
using proto::to_string;

class Session {
 public:
  explicit Session(std::unique_ptr<drivers::Link> link, SessionOptions options = {});
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;

  // Waits for a status frame, checks the rig's protocol version, reads rig_id and tick_us.
  void connect(std::chrono::milliseconds timeout = std::chrono::milliseconds(2000));
  std::uint32_t rig_id() const { return rig_id_; }
  std::uint32_t tick_us() const { return tick_us_; }

  // One configuration value: the read-back. set() throws SessionError when the rig refuses it.
  msg::config_value set(proto::ConfigKey key, std::uint8_t index, std::int32_t value,
                        bool commit = false);
  msg::config_value get(proto::ConfigKey key, std::uint8_t index = 0);
  // Every key of `c` set, then committed; every value read back and compared. With the rig at
  // rest (idle or faulted) this is a calibration: the rig is put in calibration mode for it and
  // out of it after, since only there may a commit change limits, gains, offsets or the sample
  // rate, or loosen a force limit or the watchdog. Armed, only a tightening is taken.
  void configure(const proto::Config& c);
  // Calibration mode on (control op 4, taken only at rest) or off (op 5); waits for the status
  // that shows it; throws SessionError with the rig's reason for a refusal.
  void calibration_mode(bool on);
  proto::Config read_config();

  // Uploads a table of `channels` channels, one sample every `sample_tick_us` (a whole number of
  // the rig's ticks; 0: the rig's tick); throws SessionError with the rig's verdict (reason,
  // channel, index) when it refuses it.
  void upload(const Table& t, std::uint8_t channels = 3, std::uint8_t table_id = 1,
              std::uint32_t sample_tick_us = 0);

  void arm();                   // waits for armed; throws with the refusal's reason
  void disarm();                // waits for idle
  void clear_fault();           // waits for idle
  void tare(std::uint16_t samples);  // waits for the tared event
  // Moves one channel (armed), waits for jog_done or until `timeout`; false on timeout, a
  // fault or a lost link.
  bool jog(std::uint8_t channel, std::uint16_t target_us, std::uint16_t speed_us_per_s,
           std::chrono::milliseconds timeout);
  void run(std::uint16_t cycles, std::uint8_t ramp_in, std::uint8_t ramp_out);  // waits running
  void stop(std::uint8_t ramp_out_cycles);
  void estop(std::uint8_t reason);
  // Asks for the diagnostics and waits for all three replies (retried); throws SessionError
  // when the rig refuses the request (a firmware without it: unknown_id) or does not answer.
  RigDiagnostics diagnostics();
  // Waits until the rig reports state `s` (in a status or state_changed event).
  bool wait_state(proto::State s, std::chrono::milliseconds timeout);

  RigStatus status() const;
  // Faults and events since the last take.
  std::vector<RigFault> take_faults();
  std::vector<RigEvent> take_events();

  // Stream capture: samples are kept from capture(true) until take_samples(). While capturing,
  // take_samples() returns every sample but the newest, which may still get its servo and
  // servo_measured frames; after capture(false) it returns them all.
  void capture(bool on);
  std::vector<RigSample> take_samples();
  std::optional<std::array<std::uint16_t, 3>> measured_us() const;  // latest feedback, 0: none
  // Waits until `n` samples have arrived since the call (or timeout); false on timeout or a
  // lost link.
  bool wait_samples(std::size_t n, std::chrono::milliseconds timeout);

  SessionStats stats() const;
  bool link_up() const { return link_->up(); }
  drivers::Link& link() { return *link_; }
  const SessionOptions& options() const { return options_; }
  // A host-time duration for a rig-time one (divided by time_scale).
  std::chrono::microseconds host_time(std::chrono::microseconds rig) const;
  Clock& clock() const { return *clock_; }
  // Lets `host` of host time pass, the session receiving and heartbeating all along (a
  // cool-down, a pause between retries).
  void idle(std::chrono::microseconds host);

 private:
  void receive_loop();
  void heartbeat_loop();
  void send_heartbeat();  // one heartbeat, counted in stats_
  // Stepped clock: every frame waiting on the link handled, a heartbeat sent if one is due.
  void poll();
  // Waits (lock held on mu_) until pred() or host time `deadline`; returns pred(). On the wall
  // clock a condition-variable wait on frames arriving; on a stepped clock poll() and sleep.
  template <class Pred>
  bool wait_until(std::unique_lock<std::mutex>& lock, Clock::time_point deadline, Pred pred);
  void handle(const proto::Frame& f);
  void send(const proto::Frame& f);
  template <class M>
  void send_msg(const M& m) {
    send(proto::encode(m));
  }
  // Sends `f` until `done` holds (checked under mu_) or attempts run out.
  bool request(const proto::Frame& f, const std::function<bool()>& done,
               std::chrono::milliseconds per_try, int attempts);
  [[noreturn]] void refused(const std::string& what, proto::Reject why);
  void set_all(const proto::Config& c);  // configure without the calibration mode around it
  std::optional<proto::Reject> rejection_of(std::uint16_t id, std::uint64_t since) const;
  void control(proto::ControlOp op);

  std::unique_ptr<drivers::Link> link_;
  SessionOptions options_;
  Clock* clock_;
  std::uint32_t rig_id_ = 0;
  std::uint32_t tick_us_ = 0;

  mutable std::mutex mu_;
  std::condition_variable cv_;       // frames arrived (receiver -> waiting requests)
  std::condition_variable stop_cv_;  // stop_ set (wakes the heartbeat thread)
  RigStatus status_;
  std::uint64_t status_no_ = 0;  // status frames received
  std::deque<RigFault> faults_;
  std::deque<RigEvent> events_;
  std::vector<RigEvent> recent_events_;  // every event with its arrival number, for waits
  std::vector<std::uint64_t> recent_event_no_;
  std::uint64_t event_no_ = 0;
  std::vector<std::pair<std::uint64_t, std::pair<std::uint16_t, proto::Reject>>> rejections_;
  std::optional<msg::config_value> last_value_;
  std::uint64_t value_no_ = 0;
  std::optional<msg::table_ack> last_ack_;
  std::uint8_t diag_token_ = 0;
  std::optional<msg::diagnostics_timing> diag_timing_;
  std::optional<msg::diagnostics_clock> diag_clock_;
  std::optional<msg::diagnostics_links> diag_links_;
  std::uint64_t ack_no_ = 0;
  bool capturing_ = false;
  std::vector<RigSample> samples_;
  std::optional<std::array<std::uint16_t, 3>> measured_;
  std::optional<std::uint16_t> last_seq_;
  std::uint32_t capture_index_ = 0;
  std::uint64_t sample_no_ = 0;
  // The newest load-cell sample not yet given to options_.live: it is given when the next one
  // arrives, with the servo and servo_measured frames of its tick filled in.
  std::optional<RigSample> live_pending_;
  std::array<std::uint16_t, 3> live_measured_ = {0, 0, 0};
  SessionStats stats_;

  // The heartbeat's (its thread's, or poll()'s with a stepped clock).
  std::uint8_t hb_counter_ = 0;
  bool hb_sent_ = false;
  Clock::time_point hb_last_{};
  Clock::time_point hb_next_{};

  std::mutex send_mu_;
  std::atomic<bool> stop_{false};
  std::thread receiver_;
  std::thread heartbeat_;
};

}  // namespace orni::rig
