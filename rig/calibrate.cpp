#include "rig/calibrate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>

#include "evolve/text.hpp"
#include "protocols/rig.hpp"

namespace orni::rig {

namespace {

using proto::ConfigKey;
using proto::State;

constexpr const char* kAxisName[3] = {"x", "y", "z"};
constexpr std::int16_t kStreamFullScale = 32767;  // the loadcell frame saturates there (mN)

template <class... A>
std::string strf(const char* format, A... args) {
  char buf[512];
  std::snprintf(buf, sizeof buf, format, args...);
  return buf;
}

std::chrono::milliseconds ms(double v) {
  return std::chrono::milliseconds(static_cast<std::int64_t>(std::ceil(std::max(0.0, v))));
}

std::string describe_fault(const RigFault& f) {
  std::string s = std::string("the rig faulted: ") + to_string(f.code);
  switch (f.code) {
    case proto::FaultCode::over_force:
      s += strf(" (axis %s, %d mN)", f.channel < 3 ? kAxisName[f.channel] : "?", f.value);
      break;
    case proto::FaultCode::watchdog: s += strf(" (no heartbeat for %d ms)", f.value); break;
    case proto::FaultCode::stale_loadcell: s += strf(" (no sample for %d us)", f.value); break;
    default: break;
  }
  return s;
}

bool rig_has_config(Session& s) {
  try {
    s.get(ConfigKey::limits_crc32);
    return true;
  } catch (const SessionError& e) {
    // no_limits: nothing committed yet; anything else (no answer) is a real error.
    if (e.reject == proto::Reject::no_limits) return false;
    throw;
  }
}

// A configuration for a rig that has none: the plan's nominal load-cell gain, zero offsets.
fw::Config nominal_config(const CalibrationPlan& p) {
  fw::Config c;
  for (std::size_t a = 0; a < 3; ++a) {
    c.gain_uN_per_count[a] = p.nominal_gain_uN_per_count;
    c.offset_counts[a] = 0;
    c.force_limit_mN[a] = static_cast<std::int32_t>(std::lround(p.trial_force_limit_N * 1000));
  }
  c.watchdog_timeout_ms = p.watchdog_timeout_ms;
  c.sample_rate_hz = p.sample_rate_hz;
  return c;
}

// The calibration's view of the load-cell stream: every captured sample passes the anomaly
// checks (stuck readings, missing samples, the link, rig faults) on its way.
class Stream {
 public:
  Stream(Session& s, double rate_hz, double stuck_ms, double timeout_ms,
         std::function<void()> poll = {})
      : s_(s), rate_hz_(rate_hz), timeout_ms_(timeout_ms),
        stuck_n_(stuck_ms > 0 ? samples_for(stuck_ms) : 0), poll_(std::move(poll)) {}

  void start() { s_.capture(true); }
  void stop() { s_.capture(false); }
  double rate_hz() const { return rate_hz_; }
  std::size_t samples_for(double ms_) const {
    return static_cast<std::size_t>(std::max(1.0, std::round(ms_ * rate_hz_ / 1000.0)));
  }

  void check_rig() {
    if (!s_.link_up()) throw CalibrationError("lost the link to the rig");
    const auto faults = s_.take_faults();
    if (!faults.empty()) throw CalibrationError(describe_fault(faults.front()));
    const RigStatus st = s_.status();
    if (st.state == State::fault) {
      throw CalibrationError(std::string("the rig is in fault (") + to_string(st.fault) + ")");
    }
  }
  // Everything captured so far, checked, and forgotten.
  void drain() {
    for (const RigSample& x : s_.take_samples()) feed(x);
  }
  // Everything captured so far, checked.
  std::vector<RigSample> take() {
    std::vector<RigSample> v = s_.take_samples();
    for (const RigSample& x : v) feed(x);
    return v;
  }
  // The next n samples from now (fresh), or from what is already captured (not fresh).
  std::vector<RigSample> collect(std::size_t n, bool fresh = true) {
    std::vector<RigSample> got;
    if (fresh) {
      drain();
    } else {
      got = take();
    }
    while (got.size() < n) {
      if (!s_.wait_samples(1, ms(timeout_ms_))) {
        check_rig();
        throw CalibrationError(strf("no load-cell samples from the rig for %.0f ms", timeout_ms_));
      }
      for (const RigSample& x : take()) got.push_back(x);
      check_rig();
      if (poll_) poll_();
    }
    return got;
  }

 private:
  // Real noise never gives exactly the same reading on all three axes for long.
  void feed(const RigSample& x) {
    if (last_ && x.force_mN == *last_) {
      if (stuck_n_ > 0 && x.index - run_start_ >= stuck_n_) {
        throw CalibrationError(strf(
            "the load cell is stuck: the same reading (%d, %d, %d mN) for %.0f ms",
            x.force_mN[0], x.force_mN[1], x.force_mN[2],
            static_cast<double>(x.index - run_start_) * 1000.0 / rate_hz_));
      }
    } else {
      last_ = x.force_mN;
      run_start_ = x.index;
    }
  }

  Session& s_;
  double rate_hz_;
  double timeout_ms_;
  std::size_t stuck_n_;
  std::optional<std::array<std::int16_t, 3>> last_;
  std::uint32_t run_start_ = 0;
  std::function<void()> poll_;
};

std::array<double, 3> mean_mN(const std::vector<RigSample>& v) {
  std::array<double, 3> m = {0, 0, 0};
  for (const RigSample& x : v) {
    for (std::size_t a = 0; a < 3; ++a) m[a] += x.force_mN[a];
  }
  for (double& c : m) c /= static_cast<double>(std::max<std::size_t>(1, v.size()));
  return m;
}

// The latest position reading of a channel in `v` (0: none).
std::uint16_t latest_measured(const std::vector<RigSample>& v, std::size_t ch) {
  for (auto it = v.rbegin(); it != v.rend(); ++it) {
    if (it->measured_us[ch] != 0) return it->measured_us[ch];
  }
  return 0;
}

// ---- servos --------------------------------------------------------------------------------

struct End {
  std::int32_t end_us = 0;    // where travel was seen to end (0: not reached)
  std::int32_t limit_us = 0;
  std::string found_by = "ceiling";
};

class ServoRun {
 public:
  ServoRun(Session& s, const CalibrationPlan& p, const Progress& progress,
           const std::atomic<bool>* interrupt)
      : s_(s), p_(p), progress_(progress), interrupt_(interrupt) {}

  Limits run() {
    if (s_.tick_us() == 0) s_.connect();
    const RigStatus st = s_.status();
    if (st.state == State::fault) {
      throw CalibrationError(std::string("the rig has a latched fault (") + to_string(st.fault) +
                             "): check the rig, then clear it or power it off and on");
    }
    if (st.state != State::idle) {
      throw CalibrationError(std::string("the rig is ") + to_string(st.state) +
                             ": another session drives it");
    }
    if (rig_has_config(s_)) previous_ = s_.read_config();
    base_ = previous_ ? *previous_ : nominal_config(p_);
    say(strf("calibrate: rig %u, tick %u us, absolute range %d..%d us", s_.rig_id(),
             s_.tick_us(), p_.range_min_us, p_.range_max_us));
    if (!previous_) {
      say(strf("calibrate: the rig has no configuration: forces at the nominal gain %d uN per "
               "count (calibrate the load cell, then the servos again, for forces in newtons)",
               p_.nominal_gain_uN_per_count));
    }
    try {
      return calibrate();
    } catch (const CalibrationInterrupted& e) {
      safe_stop();
      throw CalibrationInterrupted(std::string("calibration interrupted: ") + e.what() +
                                   "; the servos are back at rest and the rig disarmed" +
                                   (previous_ ? " with its previous configuration" : ""));
    } catch (const std::exception& e) {
      safe_stop();
      throw CalibrationError(std::string("calibration aborted: ") + e.what());
    }
  }

 private:
  void say(const std::string& line) const {
    if (progress_) progress_(line);
  }

  std::int32_t force_mN(double N) const { return static_cast<std::int32_t>(std::lround(N * 1000)); }

  void check_interrupt() const {
    if (interrupt_ && interrupt_->load()) throw CalibrationInterrupted("stopped by the operator");
  }

  // A firmware trip: as given, or the force ceiling plus the headroom over the probe's peak
  // force, never above the stand's rating.
  double derive_trip(double given_N, double motion_N, const char* what) const {
    if (given_N > 0) {
      say(strf("calibrate: trip while %s: %.2f N (as given)", what, given_N));
      return given_N;
    }
    const double want = p_.ceiling_force_N + p_.trip_headroom * motion_N;
    const double trip = std::min(p_.stand_rating_N, want);
    say(strf("calibrate: trip while %s: %.2f N (the %.2f N ceiling + %.1f x %.2f N of the "
             "wings' own motion%s)",
             what, trip, p_.ceiling_force_N, p_.trip_headroom, motion_N,
             trip < want ? ", capped at the stand's rating" : ""));
    return trip;
  }

  // The peak stand force (any axis, from the baseline at rest) of one channel's own motion:
  // out `up` us from rest, out `down` us below it, and back, at `speed`.
  double probe_motion(std::size_t ch, std::int32_t up, std::int32_t down, std::int32_t speed) {
    const std::int32_t rest = p_.rest_us[ch];
    const std::size_t settle_n = stream_->samples_for(p_.settle_ms);
    const std::size_t avg_n = stream_->samples_for(p_.average_ms);
    s_.tare(static_cast<std::uint16_t>(std::min<std::size_t>(avg_n, 65535)));
    stream_->collect(settle_n);
    const std::array<double, 3> base = mean_mN(stream_->collect(avg_n));
    double peak = 0;
    auto track = [&](const std::vector<RigSample>& v) {
      for (const RigSample& x : v) {
        for (std::size_t a = 0; a < 3; ++a) {
          peak = std::max(peak, std::abs(x.force_mN[a] - base[a]) / 1000.0);
        }
      }
    };
    jog_to(ch, rest + up, speed, rest);
    track(stream_->take());
    jog_to(ch, rest - down, speed, rest + up);
    track(stream_->take());
    jog_to(ch, rest, speed, rest - down);
    track(stream_->collect(settle_n, false));
    return peak;
  }

  fw::Config with_channels(const std::array<fw::ChannelLimits, 3>& ch, double force_limit_N) const {
    fw::Config c = base_;
    for (std::size_t i = 0; i < 3; ++i) c.channel[i] = ch[i];
    for (std::size_t a = 0; a < 3; ++a) c.force_limit_mN[a] = force_mN(force_limit_N);
    return c;
  }

  Limits calibrate() {
    // 1. The search configuration: the absolute range as limits, the search speed as slew
    // limit, the force ceiling as the firmware's trip.
    std::array<fw::ChannelLimits, 3> search;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      search[ch] = {p_.range_min_us, p_.range_max_us, p_.rest_us[ch], p_.move_speed_us_per_s};
    }
    // The probes run under the stand's rating; the search under the trip they give.
    s_.configure(with_channels(search, p_.stand_rating_N));
    stream_.emplace(s_, base_.sample_rate_hz, p_.stuck_window_ms, p_.sample_timeout_ms,
                    [this] { check_interrupt(); });
    stream_->start();
    // Which channels report their position: three feedback frames' worth of samples.
    const auto first = stream_->collect(35);
    for (std::size_t ch = 0; ch < 3; ++ch) {
      feedback_[ch] = latest_measured(first, ch) != 0;
      if (!feedback_[ch] && !(p_.given_speed_us_per_s[ch] > 0)) {
        throw CalibrationError(strf(
            "channel %zu has no position feedback, so its speed cannot be measured: give the "
            "servo's speed (datasheet) with --speed",
            ch));
      }
    }
    say(strf("calibrate: position feedback on channel 0 %s, 1 %s, 2 %s", feedback_[0] ? "yes" : "no",
             feedback_[1] ? "yes" : "no", feedback_[2] ? "yes" : "no"));
    // Tared before arming: the firmware's force trip (the ceiling) then counts from the stand
    // at rest, whatever the offsets (a rig without configuration has none) and the weight.
    s_.tare(static_cast<std::uint16_t>(stream_->samples_for(p_.average_ms)));
    s_.arm();
    double search_trip = p_.search_trip_force_N;
    if (!(search_trip > 0)) {
      double motion = 0;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        motion = std::max(motion, probe_motion(ch, p_.probe_us, p_.probe_us, p_.move_speed_us_per_s));
      }
      search_trip = motion;
    }
    search_trip = derive_trip(p_.search_trip_force_N, search_trip, "searching");
    s_.disarm();
    s_.configure(with_channels(search, search_trip));
    s_.arm();

    // 2. The search, channel by channel, up then down.
    std::array<End, 3> lo, hi;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const auto t0 = s_.clock().now();
      hi[ch] = search_end(ch, +1);
      lo[ch] = search_end(ch, -1);
      channel_s_[ch] = rig_seconds_since(t0);
    }

    // 3. Step responses inside the found limits, the slew limit at the speed ceiling.
    s_.disarm();
    std::array<fw::ChannelLimits, 3> found;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      found[ch] = {lo[ch].limit_us, hi[ch].limit_us, p_.rest_us[ch], p_.ceiling_speed_us_per_s};
    }
    double step_trip = p_.step_trip_force_N;
    if (!(step_trip > 0)) {
      s_.configure(with_channels(found, p_.stand_rating_N));
      s_.arm();
      double motion = 0;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const std::int32_t rest = p_.rest_us[ch];
        motion = std::max(motion, probe_motion(ch, std::min(p_.probe_step_us, hi[ch].limit_us - rest),
                                               std::min(p_.probe_step_us, rest - lo[ch].limit_us),
                                               p_.ceiling_speed_us_per_s));
      }
      s_.disarm();
      step_trip = motion;
    }
    step_trip = derive_trip(p_.step_trip_force_N, step_trip, "stepping");
    s_.configure(with_channels(found, step_trip));
    s_.arm();
    std::array<double, 3> speed = {0, 0, 0};
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const auto t0 = s_.clock().now();
      speed[ch] = feedback_[ch] ? measure_speed(ch, lo[ch].limit_us, hi[ch].limit_us)
                                : p_.given_speed_us_per_s[ch];
      channel_s_[ch] += rig_seconds_since(t0);
    }
    s_.disarm();

    // 4. The result, committed (and so stored by the firmware) and checked.
    Limits l;
    l.rig_id = s_.rig_id();
    l.tick_us = s_.tick_us();
    l.calibrated_utc = evolve::utc_now();
    for (std::size_t ch = 0; ch < 3; ++ch) {
      ChannelCalibration& c = l.channel[ch];
      const auto slew = static_cast<std::int32_t>(
          std::max(1.0, std::floor(p_.speed_fraction * speed[ch])));
      c.limits = {lo[ch].limit_us, hi[ch].limit_us, p_.rest_us[ch], slew};
      c.margin_us = p_.margin_us;
      c.speed_fraction = p_.speed_fraction;
      c.min_found_by = lo[ch].found_by;
      c.max_found_by = hi[ch].found_by;
      c.end_min_us = lo[ch].end_us;
      c.end_max_us = hi[ch].end_us;
      c.measured_speed_us_per_s = std::round(speed[ch]);
      if (!feedback_[ch]) {
        say(strf("calibrate: channel %zu speed: %.0f us/s as given (no feedback), slew limit %d us/s",
                 ch, speed[ch], slew));
      }
    }
    fw::Config final_config = l.apply_to(base_);
    if (!previous_) {
      for (std::size_t a = 0; a < 3; ++a) final_config.force_limit_mN[a] = force_mN(p_.trial_force_limit_N);
    }
    s_.configure(final_config);
    const auto crc = static_cast<std::uint32_t>(s_.get(ConfigKey::limits_crc32).value);
    if (crc != l.crc32()) {
      throw CalibrationError(strf("the rig reports limits_crc32 0x%08X, the limits are 0x%08X",
                                  crc, l.crc32()));
    }
    stream_->stop();
    for (std::size_t ch = 0; ch < 3; ++ch) {
      say(strf("calibrate: channel %zu: %d..%d us, rest %d us, slew limit %d us/s (%.1f s on the rig)", ch,
               l.channel[ch].limits.min_pulse_us, l.channel[ch].limits.max_pulse_us,
               l.channel[ch].limits.rest_pulse_us, l.channel[ch].limits.max_speed_us_per_s,
               channel_s_[ch]));
    }
    say(strf("calibrate: the rig enforces them (limits_crc32 0x%08X)", crc));
    return l;
  }

  double rig_seconds_since(Clock::time_point t0) const {
    return std::chrono::duration<double>(s_.clock().now() - t0).count() *
           s_.options().time_scale;
  }

  // Jogs one channel and waits for it to get there; an anomaly or a timeout throws.
  void jog_to(std::size_t ch, std::int32_t target, std::int32_t speed, std::int32_t from) {
    check_interrupt();
    const double travel_ms = std::abs(target - from) * 1000.0 / std::max(1, speed);
    const auto timeout = ms(2 * travel_ms + p_.timeout_slack_ms);
    if (!s_.jog(static_cast<std::uint8_t>(ch), static_cast<std::uint16_t>(target),
                static_cast<std::uint16_t>(std::min(speed, 65535)), timeout)) {
      stream_->check_rig();
      throw CalibrationError(strf("channel %zu: the jog to %d us did not finish in %lld ms", ch,
                                  target, static_cast<long long>(timeout.count())));
    }
  }

  End search_end(std::size_t ch, int dir) {
    const char* name = dir > 0 ? "up" : "down";
    const std::int32_t rest = p_.rest_us[ch];
    const std::int32_t bound = dir > 0 ? std::min(p_.range_max_us, rest + p_.ceiling_travel_us)
                                       : std::max(p_.range_min_us, rest - p_.ceiling_travel_us);
    // Baseline at rest: tared, settled, averaged.
    const std::size_t settle_n = stream_->samples_for(p_.settle_ms);
    const std::size_t avg_n = stream_->samples_for(p_.average_ms);
    s_.tare(static_cast<std::uint16_t>(std::min<std::size_t>(avg_n, 65535)));
    stream_->collect(settle_n);
    const std::array<double, 3> base = mean_mN(stream_->collect(avg_n));

    End e;
    std::int32_t target = rest;
    double force_N = 0;
    int force_axis = 0;
    std::uint16_t measured = 0;
    for (;;) {
      if (target == bound) break;  // the outer bound, no end seen: a ceiling limit
      const std::int32_t next = dir > 0 ? std::min(bound, target + p_.step_us)
                                        : std::max(bound, target - p_.step_us);
      jog_to(ch, next, p_.jog_speed_us_per_s, target);
      target = next;
      auto settled = stream_->collect(settle_n);
      const auto v = stream_->collect(avg_n);
      settled.insert(settled.end(), v.begin(), v.end());
      const std::array<double, 3> f = mean_mN(v);
      double norm = 0;
      force_N = 0;
      for (std::size_t a = 0; a < 3; ++a) {
        const double d = (f[a] - base[a]) / 1000.0;
        norm += d * d;
        if (std::abs(d) > std::abs(force_N)) {
          force_N = d;
          force_axis = static_cast<int>(a);
        }
      }
      norm = std::sqrt(norm);
      if (norm > p_.ceiling_force_N) {
        throw CalibrationError(strf("channel %zu %s: force %.2f N at %d us is above the ceiling %.2f N",
                                    ch, name, norm, target, p_.ceiling_force_N));
      }
      if (norm > p_.force_threshold_N) {
        e.end_us = target;
        e.found_by = "force";
        break;
      }
      if (feedback_[ch]) {
        // The latest reading of the settled window (one every 10 samples, a lost one spared).
        measured = latest_measured(settled, ch);
        if (measured == 0) {
          throw CalibrationError(strf("channel %zu %s: its position feedback stopped", ch, name));
        }
        if (std::abs(static_cast<std::int32_t>(measured) - target) > p_.follow_tolerance_us) {
          e.end_us = measured;  // where the horn stopped
          e.found_by = "feedback";
          break;
        }
      }
    }
    if (e.found_by == "ceiling") {
      e.limit_us = bound;
      say(strf("calibrate: channel %zu %s: no end of travel up to %d us (the %s), limit %d us", ch,
               name, bound, bound == (dir > 0 ? p_.range_max_us : p_.range_min_us)
                                ? "absolute range" : "travel ceiling",
               e.limit_us));
    } else {
      e.limit_us = e.end_us - dir * p_.margin_us;
      if (e.found_by == "force") {
        say(strf("calibrate: channel %zu %s: end of travel at %d us (force %+.2f N %s), limit %d us",
                 ch, name, e.end_us, force_N, kAxisName[force_axis], e.limit_us));
      } else {
        say(strf("calibrate: channel %zu %s: end of travel at %d us (feedback: commanded %d us), "
                 "limit %d us",
                 ch, name, e.end_us, target, e.limit_us));
      }
    }
    if (e.limit_us < p_.range_min_us || e.limit_us > p_.range_max_us) {
      throw CalibrationError(strf("channel %zu %s: the limit %d us is outside the absolute range "
                                  "%d..%d us",
                                  ch, name, e.limit_us, p_.range_min_us, p_.range_max_us));
    }
    if (dir * (e.limit_us - rest) < 1) {
      throw CalibrationError(strf("channel %zu %s: end of travel at %d us is within the margin "
                                  "(%d us) of rest %d us: no safe travel",
                                  ch, name, e.end_us, p_.margin_us, rest));
    }
    jog_to(ch, rest, p_.move_speed_us_per_s, target);
    return e;
  }

  // Steps across the found travel at up to the speed ceiling, both ways; the slower speed.
  double measure_speed(std::size_t ch, std::int32_t lo, std::int32_t hi) {
    const std::int32_t rest = p_.rest_us[ch];
    const double inset = (1.0 - p_.speed_span_fraction) / 2.0 * (hi - lo);
    const auto a = static_cast<std::int32_t>(std::lround(lo + inset));
    const auto b = static_cast<std::int32_t>(std::lround(hi - inset));
    s_.tare(static_cast<std::uint16_t>(stream_->samples_for(p_.average_ms)));
    step_peak_N_ = 0;
    jog_to(ch, a, p_.move_speed_us_per_s, rest);
    stream_->collect(stream_->samples_for(p_.settle_ms));
    const double up = step_speed(ch, a, b);
    const double down = step_speed(ch, b, a);
    jog_to(ch, rest, p_.move_speed_us_per_s, a);
    stream_->collect(stream_->samples_for(p_.settle_ms));  // the horn lags: at rest before limp
    const double v = std::min(up, down);
    const std::int32_t slew =
        static_cast<std::int32_t>(std::max(1.0, std::floor(p_.speed_fraction * v)));
    say(strf("calibrate: channel %zu speed: %.0f us/s up, %.0f us/s down (steps %d <-> %d us, "
             "peak force %.2f N)%s, slew limit %d us/s",
             ch, up, down, a, b, step_peak_N_,
             v >= 0.95 * p_.ceiling_speed_us_per_s ? " at the speed ceiling: a lower bound" : "",
             slew));
    return v;
  }

  double step_speed(std::size_t ch, std::int32_t from, std::int32_t to) {
    const double rate = stream_->rate_hz();
    stream_->drain();
    jog_to(ch, to, p_.ceiling_speed_us_per_s, from);
    std::vector<RigSample> v = stream_->take();
    // Wait for the horn to arrive (it lags the commanded pulse by its own speed).
    const std::size_t max_n = stream_->samples_for(1000.0 + std::abs(to - from) * 1000.0 / 100.0);
    for (;;) {
      const std::uint16_t m = latest_measured(v, ch);
      if (m != 0 && std::abs(static_cast<std::int32_t>(m) - to) <= p_.follow_tolerance_us) break;
      if (v.size() > max_n) {
        throw CalibrationError(strf("channel %zu: the servo did not reach %d us after a step from "
                                    "%d us (at %u us)",
                                    ch, to, from, m));
      }
      for (const RigSample& x : stream_->collect(stream_->samples_for(10), false)) v.push_back(x);
    }
    for (const RigSample& x : stream_->collect(stream_->samples_for(p_.settle_ms), false)) {
      v.push_back(x);
    }
    // The stand force of the motion itself (the firmware trips at step_trip_force_N).
    for (const RigSample& x : v) {
      for (std::size_t a = 0; a < 3; ++a) {
        step_peak_N_ = std::max(step_peak_N_, std::abs(x.force_mN[a]) / 1000.0);
      }
    }
    // The slope between the first and the last reading strictly between 10 % and 90 % of the
    // step: the constant-speed part (the position loop's lag is at both ends).
    const double d = to - from;
    std::optional<std::pair<std::uint32_t, double>> first, last;
    std::optional<std::uint32_t> arrived;
    for (const RigSample& x : v) {
      if (x.measured_us[ch] == 0) continue;
      const double frac = (x.measured_us[ch] - from) / d;
      if (frac > 0.1 && frac < 0.9) {
        if (!first) first = {x.index, x.measured_us[ch]};
        last = {x.index, x.measured_us[ch]};
      }
      if (frac >= 0.9 && !arrived) arrived = x.index;
    }
    if (first && last && last->first > first->first) {
      return std::abs(last->second - first->second) * rate / (last->first - first->first);
    }
    // Too fast for the feedback rate to see two readings on the way: a lower bound, from the
    // time it took to cover 90 % of the step.
    const std::uint32_t t0 = v.empty() ? 0 : v.front().index;
    const std::uint32_t t1 = arrived ? *arrived : (v.empty() ? 1 : v.back().index);
    return 0.9 * std::abs(d) * rate / std::max<std::uint32_t>(1, t1 - t0);
  }

  // After an anomaly: jog back to rest when the rig is still armed and the link alive, then
  // disarm, then the previous configuration back. A faulted rig parks on its own.
  // Each step is best effort: whatever the host cannot do, the firmware's watchdog (a lost
  // link) or its park (a fault) does.
  void safe_stop() {
    if (stream_) stream_->stop();
    auto attempt = [](auto&& f) {
      try {
        f();
      } catch (const std::exception&) {
      }
    };
    if (!s_.link_up()) return;
    const State st = s_.status().state;
    if (st == State::armed || st == State::running) {
      attempt([&] { s_.stop(0); });
      for (std::size_t ch = 0; ch < 3; ++ch) {
        attempt([&] {
          s_.jog(static_cast<std::uint8_t>(ch), static_cast<std::uint16_t>(p_.rest_us[ch]),
                 static_cast<std::uint16_t>(p_.move_speed_us_per_s),
                 ms(1000.0 * (p_.range_max_us - p_.range_min_us) / p_.move_speed_us_per_s + 500));
        });
      }
      // The horns lag their pulses: let them arrive before the servos go limp (counted in
      // samples, i.e. rig time; the jog_done events came before them on the link).
      const double settle_ms = std::max(100.0, p_.settle_ms);
      const auto n = static_cast<std::size_t>(std::ceil(settle_ms * base_.sample_rate_hz / 1000.0));
      attempt([&] { s_.wait_samples(n, ms(settle_ms + p_.sample_timeout_ms)); });
      attempt([&] { s_.disarm(); });
    }
    if (previous_ && s_.link_up() && s_.status().state == State::idle) {
      attempt([&] { s_.configure(*previous_); });
    }
  }

  Session& s_;
  const CalibrationPlan& p_;
  const Progress& progress_;
  const std::atomic<bool>* interrupt_;
  std::optional<fw::Config> previous_;
  fw::Config base_;
  std::optional<Stream> stream_;
  std::array<bool, 3> feedback_ = {false, false, false};
  std::array<double, 3> channel_s_ = {0, 0, 0};
  double step_peak_N_ = 0;
};

// ---- load cell -----------------------------------------------------------------------------

class LoadcellRun {
 public:
  LoadcellRun(Session& s, const LoadcellPlan& p, const Operator& op, const Progress& progress)
      : s_(s), p_(p), op_(op), progress_(progress) {}

  LoadCellCalibration run() {
    if (s_.tick_us() == 0) s_.connect();
    const RigStatus st = s_.status();
    if (st.state != State::idle) {
      throw CalibrationError(std::string("the rig is ") + to_string(st.state) +
                             (st.state == State::fault ? std::string(" (") + to_string(st.fault) + ")" : "") +
                             ": load-cell calibration needs it idle");
    }
    if (rig_has_config(s_)) {
      previous_ = s_.read_config();
      base_ = *previous_;
    } else if (p_.base) {
      base_ = *p_.base;
    } else {
      throw CalibrationError("the rig has no committed configuration: calibrate the servos first, "
                             "or give their limits file (--limits) to commit with the gains");
    }
    try {
      return calibrate();
    } catch (const std::exception& e) {
      restore();
      throw CalibrationError(std::string("load-cell calibration aborted: ") + e.what());
    }
  }

 private:
  void say(const std::string& line) const {
    if (progress_) progress_(line);
  }
  // Stream readings in counts (the probe gain makes mN = counts x probe / 1000).
  double counts(double mN) const { return mN * 1000.0 / p_.probe_gain_uN_per_count; }

  // Offsets are calibration: committed in calibration mode (the rig is idle throughout).
  void set_offsets(const std::array<std::int32_t, 3>& o) {
    s_.calibration_mode(true);
    for (std::uint8_t a = 0; a < 3; ++a) {
      s_.set(ConfigKey::loadcell_offset_counts, a, o[a], a == 2);
    }
    s_.calibration_mode(false);
  }

  // After the operator: a request answered by the rig marks "now" in the stream (a link keeps
  // order), so the samples that follow were taken after the mass moved, however far behind
  // the host is in reading them.
  void barrier() { s_.get(ConfigKey::tick_us); }

  std::vector<RigSample> settled_average() {
    stream_->collect(stream_->samples_for(p_.settle_ms));
    return stream_->collect(stream_->samples_for(p_.average_ms));
  }

  static bool saturated(const std::vector<RigSample>& v, std::size_t a) {
    return std::any_of(v.begin(), v.end(),
                       [a](const RigSample& x) { return std::abs(x.force_mN[a]) >= kStreamFullScale; });
  }

  LoadCellCalibration calibrate() {
    // The probe configuration: the stream reads counts (relative to the offsets). Offsets one
    // off the rig's, so that a tare in place is dropped.
    fw::Config probe = base_;
    std::array<std::int32_t, 3> offset;
    for (std::size_t a = 0; a < 3; ++a) {
      probe.gain_uN_per_count[a] = p_.probe_gain_uN_per_count;
      offset[a] = base_.offset_counts[a] + 1;
      probe.offset_counts[a] = offset[a];
    }
    s_.configure(probe);
    stream_.emplace(s_, base_.sample_rate_hz, p_.stuck_window_ms, p_.sample_timeout_ms);
    stream_->start();

    // Find the zero: move the offsets until the stream is inside its range on every axis
    // (a bisection over the 24-bit ADC's counts), then average there.
    const double full = counts(kStreamFullScale - 1);
    std::array<double, 3> lo = {-33554432.0, -33554432.0, -33554432.0};
    std::array<double, 3> hi = {33554432.0, 33554432.0, 33554432.0};
    for (int iter = 0;; ++iter) {
      const auto v = stream_->collect(stream_->samples_for(20));
      bool all_in = true;
      const std::array<double, 3> m = mean_mN(v);
      for (std::size_t a = 0; a < 3; ++a) {
        if (!saturated(v, a)) continue;
        all_in = false;
        if (m[a] > 0) lo[a] = offset[a] + full; else hi[a] = offset[a] - full;
        offset[a] = static_cast<std::int32_t>(std::lround((lo[a] + hi[a]) / 2));
      }
      if (all_in) {
        for (std::size_t a = 0; a < 3; ++a) offset[a] += static_cast<std::int32_t>(std::lround(counts(m[a])));
        break;
      }
      if (iter >= 40) throw CalibrationError("no zero found: the load-cell reading is out of range on every offset");
      set_offsets(offset);
    }
    set_offsets(offset);
    const std::array<double, 3> zero = mean_mN(settled_average());
    say(strf("calibrate: load-cell zero %.1f, %.1f, %.1f counts (the ornithopter at rest)",
             offset[0] + counts(zero[0]), offset[1] + counts(zero[1]), offset[2] + counts(zero[2])));

    LoadCellCalibration out;
    out.mass_g = p_.mass_g;
    const double weight_N = p_.mass_g / 1000.0 * p_.gravity_mps2;
    for (std::size_t a = 0; a < 3; ++a) {
      const int sign = kLoadSign[a];
      op_(static_cast<int>(a), sign, LoadStep::place, p_.mass_g);
      barrier();
      const auto loaded_v = settled_average();
      if (saturated(loaded_v, a)) {
        throw CalibrationError(strf("axis %s: the mass drives the reading past the stream's range "
                                    "at the probe gain %d uN per count: give a smaller probe gain",
                                    kAxisName[a], p_.probe_gain_uN_per_count));
      }
      const std::array<double, 3> loaded = mean_mN(loaded_v);
      const double delta = counts(loaded[a] - zero[a]);
      if (std::abs(delta) < p_.min_response_counts) {
        throw CalibrationError(strf("axis %s: no response to the mass (%.1f counts): was it placed "
                                    "on %s%s?",
                                    kAxisName[a], delta, sign > 0 ? "+" : "-", kAxisName[a]));
      }
      op_(static_cast<int>(a), sign, LoadStep::remove, p_.mass_g);
      barrier();
      const std::array<double, 3> back = mean_mN(settled_average());
      double worst = 0;
      std::size_t worst_axis = a;
      for (std::size_t b = 0; b < 3; ++b) {
        const double off = std::abs(counts(back[b] - zero[b]));
        if (off > worst) {
          worst = off;
          worst_axis = b;
        }
      }
      if (worst > p_.zero_tolerance * std::abs(delta)) {
        throw CalibrationError(strf("axis %s: the zero did not return after the mass was removed: "
                                    "axis %s is off by %.1f counts (%.1f %% of the mass's %.0f; "
                                    "tolerance %.1f %%)",
                                    kAxisName[a], kAxisName[worst_axis], worst,
                                    100 * worst / std::abs(delta), std::abs(delta),
                                    100 * p_.zero_tolerance));
      }
      const double counts_per_N = delta / (sign * weight_N);
      const double gain = 1e6 / counts_per_N;
      if (!(std::abs(gain) >= 0.5 && std::abs(gain) < 2147483647.0)) {
        throw CalibrationError(strf("axis %s: a gain of %g uN per count cannot be configured",
                                    kAxisName[a], gain));
      }
      out.gain_uN_per_count[a] = static_cast<std::int32_t>(std::lround(gain));
      say(strf("calibrate: axis %s: %.1f counts for %.3f N (%s%s): %.2f counts per N, gain %d uN "
               "per count; zero returned within %.1f counts",
               kAxisName[a], delta, weight_N, sign > 0 ? "+" : "-", kAxisName[a], counts_per_N,
               out.gain_uN_per_count[a], worst));
    }
    for (std::size_t a = 0; a < 3; ++a) {
      out.offset_counts[a] = offset[a] + static_cast<std::int32_t>(std::lround(counts(zero[a])));
    }
    fw::Config final_config = base_;
    for (std::size_t a = 0; a < 3; ++a) {
      final_config.gain_uN_per_count[a] = out.gain_uN_per_count[a];
      final_config.offset_counts[a] = out.offset_counts[a];
    }
    s_.configure(final_config);
    const fw::Config back = s_.read_config();
    for (std::size_t a = 0; a < 3; ++a) {
      if (back.gain_uN_per_count[a] != out.gain_uN_per_count[a] ||
          back.offset_counts[a] != out.offset_counts[a]) {
        throw CalibrationError(strf("the rig did not keep the gain and offset of axis %s", kAxisName[a]));
      }
    }
    stream_->stop();
    say(strf("calibrate: the rig's load cell: gain %d, %d, %d uN per count, offset %d, %d, %d counts",
             out.gain_uN_per_count[0], out.gain_uN_per_count[1], out.gain_uN_per_count[2],
             out.offset_counts[0], out.offset_counts[1], out.offset_counts[2]));
    return out;
  }

  // The rig's previous configuration back (or the base one when it had none), best effort.
  void restore() {
    try {
      if (s_.link_up() && s_.status().state == State::idle) s_.configure(previous_ ? *previous_ : base_);
    } catch (const std::exception&) {
    }
    if (stream_) stream_->stop();
  }

  Session& s_;
  const LoadcellPlan& p_;
  const Operator& op_;
  const Progress& progress_;
  std::optional<fw::Config> previous_;
  fw::Config base_;
  std::optional<Stream> stream_;
};

}  // namespace

// ---- the plan ------------------------------------------------------------------------------

void check_plan(const CalibrationPlan& p) {
  auto bad = [](const std::string& what) { throw std::invalid_argument(what); };
  if (!(500 <= p.range_min_us && p.range_min_us < p.range_max_us && p.range_max_us <= 2500)) {
    bad(strf("the absolute range %d..%d us must lie in 500..2500 us, min below max",
             p.range_min_us, p.range_max_us));
  }
  for (std::size_t ch = 0; ch < 3; ++ch) {
    if (!(p.range_min_us < p.rest_us[ch] && p.rest_us[ch] < p.range_max_us)) {
      bad(strf("the rest of channel %zu (%d us) must lie inside the absolute range %d..%d us", ch,
               p.rest_us[ch], p.range_min_us, p.range_max_us));
    }
    if (p.given_speed_us_per_s[ch] < 0) bad("a given servo speed must be > 0");
  }
  if (p.step_us < 1 || p.step_us > 100) bad(strf("the step (%d us) must be 1..100 us", p.step_us));
  if (p.ceiling_speed_us_per_s < 1 || p.ceiling_speed_us_per_s > 65535) {
    bad(strf("the speed ceiling (%d us/s) must be 1..65535 us/s", p.ceiling_speed_us_per_s));
  }
  if (p.jog_speed_us_per_s < 1 || p.jog_speed_us_per_s > p.ceiling_speed_us_per_s) {
    bad(strf("the jog speed (%d us/s) must be 1 us/s up to the speed ceiling (%d us/s)",
             p.jog_speed_us_per_s, p.ceiling_speed_us_per_s));
  }
  if (p.move_speed_us_per_s < 1 || p.move_speed_us_per_s > p.ceiling_speed_us_per_s) {
    bad(strf("the move speed (%d us/s) must be 1 us/s up to the speed ceiling (%d us/s)",
             p.move_speed_us_per_s, p.ceiling_speed_us_per_s));
  }
  if (!(p.settle_ms >= 0) || !(p.average_ms > 0)) bad("settle time must be >= 0 and averaging time > 0 ms");
  if (!(p.ceiling_force_N > 0 && p.ceiling_force_N <= 32.0)) {
    bad(strf("the force ceiling (%g N) must be > 0 and at most 32 N (the stream's range)",
             p.ceiling_force_N));
  }
  if (!(p.force_threshold_N > 0 && p.force_threshold_N < p.ceiling_force_N)) {
    bad(strf("the force threshold (%g N) must be > 0 and below the force ceiling (%g N)",
             p.force_threshold_N, p.ceiling_force_N));
  }
  if (!(p.stand_rating_N >= p.ceiling_force_N && p.stand_rating_N <= 1000)) {
    bad(strf("the stand's rating (%g N) must be at least the force ceiling (%g N) and at most "
             "1000 N",
             p.stand_rating_N, p.ceiling_force_N));
  }
  auto trip_ok = [&](double t) {
    return t == 0 || (t >= p.ceiling_force_N && t <= p.stand_rating_N);
  };
  if (!trip_ok(p.search_trip_force_N) || !trip_ok(p.step_trip_force_N)) {
    bad(strf("the firmware's trips (%g N searching, %g N stepping) must be 0 (derived) or from "
             "the force ceiling (%g N) up to the stand's rating (%g N)",
             p.search_trip_force_N, p.step_trip_force_N, p.ceiling_force_N, p.stand_rating_N));
  }
  if (!(p.trip_headroom >= 1 && p.trip_headroom <= 100)) bad("the trip headroom must be 1..100");
  if (p.probe_us < 1 || p.probe_us > p.ceiling_travel_us || p.probe_step_us < 1 ||
      p.probe_step_us > p.ceiling_travel_us) {
    bad(strf("the probes (%d us searching, %d us stepping) must be 1 us up to the travel "
             "ceiling (%d us)",
             p.probe_us, p.probe_step_us, p.ceiling_travel_us));
  }
  if (p.follow_tolerance_us < 1) bad("the feedback tolerance must be >= 1 us");
  if (p.margin_us < p.step_us) {
    bad(strf("the margin (%d us) must be at least one step (%d us)", p.margin_us, p.step_us));
  }
  if (!(p.speed_fraction > 0 && p.speed_fraction <= 1)) bad("the speed fraction must be in (0, 1]");
  if (!(p.speed_span_fraction > 0 && p.speed_span_fraction <= 1)) {
    bad("the step-response span fraction must be in (0, 1]");
  }
  if (p.ceiling_travel_us < p.step_us) bad("the travel ceiling must be at least one step");
  if (!(p.stuck_window_ms >= 0) || !(p.sample_timeout_ms > 0) || !(p.timeout_slack_ms >= 0)) {
    bad("the stuck window and the jog timeout slack must be >= 0 ms, the sample timeout > 0 ms");
  }
  if (p.nominal_gain_uN_per_count == 0) bad("the nominal load-cell gain must not be 0");
  if (p.sample_rate_hz < 1 || p.sample_rate_hz > 2000) bad("the sample rate must be 1..2000 Hz");
  if (p.watchdog_timeout_ms < 20 || p.watchdog_timeout_ms > 5000) {
    bad("the watchdog timeout must be 20..5000 ms");
  }
  if (!(p.trial_force_limit_N > 0 && p.trial_force_limit_N < 2e6)) bad("the trial force limit must be > 0");
}

std::vector<std::string> describe_plan(const CalibrationPlan& p) {
  check_plan(p);
  std::vector<std::string> out;
  out.push_back(strf("plan: absolute range %d..%d us; rest %d, %d, %d us; a search goes at most "
                     "%d us from rest",
                     p.range_min_us, p.range_max_us, p.rest_us[0], p.rest_us[1], p.rest_us[2],
                     p.ceiling_travel_us));
  auto trip = [&](double t, const char* probe) {
    return t > 0 ? strf("%.2f N", t)
                 : strf("%.2f N + %.1f x the peak force of %s", p.ceiling_force_N,
                        p.trip_headroom, probe);
  };
  out.push_back(strf("plan: ceilings: force %.2f N settled, on any axis (the firmware trips at "
                     "%s while searching, %s in the step responses, never above the stand's "
                     "rating %.2f N), speed %d us/s (firmware slew limit: %d us/s while "
                     "searching, %d in the step responses), travel %d us from rest",
                     p.ceiling_force_N,
                     trip(p.search_trip_force_N,
                          strf("+-%d us at %d us/s", p.probe_us, p.move_speed_us_per_s).c_str())
                         .c_str(),
                     trip(p.step_trip_force_N, strf("+-%d us at %d us/s", p.probe_step_us,
                                                    p.ceiling_speed_us_per_s)
                                                   .c_str())
                         .c_str(),
                     p.stand_rating_N, p.ceiling_speed_us_per_s, p.move_speed_us_per_s,
                     p.ceiling_speed_us_per_s, p.ceiling_travel_us));
  out.push_back(strf("plan: 1. commit the absolute range as temporary limits, see which "
                     "channels report their position, arm (holding rest); unless given, the "
                     "search trip from each channel jogged +-%d us from rest and back at %d us/s",
                     p.probe_us, p.move_speed_us_per_s));
  out.push_back(strf("plan: 2. channel 0, 1, 2 in turn, up then down: tare at rest and average %g "
                     "ms as the baseline; steps of %d us at %d us/s, each settled %g ms and "
                     "averaged %g ms; an end of travel where |force - baseline| > %.2f N "
                     "(\"force\") or |measured - commanded| > %d us (\"feedback\"); limit = end "
                     "backed off %d us; no end up to the outer bound: limit there (\"ceiling\"); "
                     "back to rest at %d us/s",
                     p.average_ms, p.step_us, p.jog_speed_us_per_s, p.settle_ms, p.average_ms,
                     p.force_threshold_N, p.follow_tolerance_us, p.margin_us,
                     p.move_speed_us_per_s));
  out.push_back(strf("plan: 3. disarm, commit the found limits, arm (unless given, the step "
                     "trip from each channel jogged up to +-%d us from rest and back at %d us/s); "
                     "per channel with feedback: a step across %.0f %% of its travel each way at up to %d us/s; slew limit = "
                     "%.2f x the slower speed (channels without feedback: %.2f x --speed)",
                     p.probe_step_us, p.ceiling_speed_us_per_s, 100 * p.speed_span_fraction,
                     p.ceiling_speed_us_per_s, p.speed_fraction, p.speed_fraction));
  out.push_back(strf("plan: 4. disarm, commit the found limits and slew limits (force limit: the "
                     "rig's, or %.2f N), check the rig's limits_crc32, write the limits file",
                     p.trial_force_limit_N));
  out.push_back(strf("plan: aborts (back to rest, disarm, nothing written) on: a stuck load cell "
                     "(the same reading for %g ms), no sample for %g ms, a lost link, any rig "
                     "fault, force above the ceiling, a limit outside the absolute range or "
                     "within the margin of rest, a jog that does not finish",
                     p.stuck_window_ms, p.sample_timeout_ms));
  // The longest it can take: every search runs to the outer bound.
  double worst_s = 0;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    double t = 0;
    for (int dir : {+1, -1}) {
      const std::int32_t bound = dir > 0 ? std::min(p.range_max_us, p.rest_us[ch] + p.ceiling_travel_us)
                                         : std::max(p.range_min_us, p.rest_us[ch] - p.ceiling_travel_us);
      const double travel = std::abs(bound - p.rest_us[ch]);
      const double steps = std::ceil(travel / p.step_us);
      t += (2 * p.average_ms + p.settle_ms) / 1000.0;  // tare, baseline
      t += steps * (p.step_us / static_cast<double>(p.jog_speed_us_per_s) +
                    (p.settle_ms + p.average_ms + 6) / 1000.0);  // + round trips
      t += travel / p.move_speed_us_per_s;
    }
    t += 1.0;  // the step responses
    worst_s = std::max(worst_s, t);
  }
  out.push_back(strf("plan: at most %.0f s per channel (every search to its outer bound), %.0f s "
                     "in all",
                     worst_s, 3 * worst_s + 2));
  return out;
}

Limits calibrate_servos(Session& s, const CalibrationPlan& p, const Progress& progress,
                        const std::atomic<bool>* interrupt) {
  try {
    check_plan(p);
  } catch (const std::invalid_argument& e) {
    throw CalibrationError(std::string("bad calibration plan: ") + e.what());
  }
  ServoRun c(s, p, progress, interrupt);
  try {
    return c.run();
  } catch (const CalibrationError&) {
    throw;
  } catch (const std::exception& e) {  // before anything moved: connecting, reading the rig
    throw CalibrationError(e.what());
  }
}

LoadCellCalibration calibrate_loadcell(Session& s, const LoadcellPlan& p, const Operator& op,
                                       const Progress& progress) {
  if (!(p.mass_g > 0) || !(p.average_ms > 0) || !(p.settle_ms >= 0) || !(p.zero_tolerance > 0) ||
      p.probe_gain_uN_per_count <= 0 || !(p.gravity_mps2 > 0)) {
    throw CalibrationError("bad load-cell plan: the mass, averaging time, zero tolerance, probe "
                           "gain and gravity must be > 0");
  }
  LoadcellRun c(s, p, op, progress);
  try {
    return c.run();
  } catch (const CalibrationError&) {
    throw;
  } catch (const std::exception& e) {
    throw CalibrationError(e.what());
  }
}

void upload_limits(Session& s, const Limits& l, const std::string& path,
                   const CalibrationPlan& defaults) {
  if (s.tick_us() == 0) s.connect();
  check_limits_match(l, path, s.rig_id(), s.tick_us());
  const RigStatus st = s.status();
  if (st.state != State::idle) {
    throw CalibrationError(std::string("the rig is ") + to_string(st.state) +
                           ": limits are uploaded only to an idle rig");
  }
  const fw::Config base = rig_has_config(s) ? s.read_config() : nominal_config(defaults);
  try {
    s.configure(l.apply_to(base));
  } catch (const SessionError& e) {
    throw CalibrationError(std::string("the rig did not take the limits: ") + e.what());
  }
  const auto crc = static_cast<std::uint32_t>(s.get(ConfigKey::limits_crc32).value);
  if (crc != l.crc32()) {
    throw CalibrationError(strf("the rig reports limits_crc32 0x%08X after the upload, %s has 0x%08X",
                                crc, path.c_str(), l.crc32()));
  }
}

std::optional<std::string> table_violation(const Limits& l, const Table& t, std::uint8_t channels) {
  if (t.size() < 2 || t.size() > fw::kMaxTableSamples) {
    return strf("a table has 2..%u samples, not %zu", unsigned{fw::kMaxTableSamples}, t.size());
  }
  const fw::Config c = l.apply_to(fw::Config{});
  const fw::TableVerdict v =
      fw::check_table(reinterpret_cast<const std::uint16_t(*)[3]>(t.data()),
                      static_cast<std::uint16_t>(t.size()), channels, l.tick_us, c);
  if (v.result == proto::Reject::ok) return std::nullopt;
  std::string why = proto::to_string(v.result);
  if (v.channel != fw::kNone) {
    why += strf(" (channel %u, sample %u%s)", unsigned{v.channel}, unsigned{v.index},
                v.detail == 1 ? ", the wrap to sample 0" : "");
  }
  return why;
}

}  // namespace orni::rig
