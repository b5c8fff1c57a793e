// Servo calibration (orni calibrate servos): each channel's end stops searched from rest,
// the limits set inside them by the margin, the slew limit measured; see rig/calibrate.hpp.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "evolve/text.hpp"
#include "protocols/rig.hpp"
#include "rig/calibrate.hpp"
#include "rig/calibrate_shared.hpp"

namespace orni::rig {

namespace {

using namespace calibration;
using proto::ConfigKey;
using proto::State;

// ---- servos --------------------------------------------------------------------------------

struct End {
  std::int32_t end_us = 0;    // where travel was seen to end (0: not reached)
  std::int32_t limit_us = 0;
  FoundBy found_by = FoundBy::ceiling;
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

  proto::Config with_channels(const std::array<proto::ChannelLimits, 3>& ch, double force_limit_N) const {
    proto::Config c = base_;
    for (std::size_t i = 0; i < 3; ++i) c.channel[i] = ch[i];
    for (std::size_t a = 0; a < 3; ++a) c.force_limit_mN[a] = force_mN(force_limit_N);
    return c;
  }

  Limits calibrate() {
    // 1. The search configuration: the absolute range as limits, the search speed as slew
    // limit, the force ceiling as the firmware's trip.
    std::array<proto::ChannelLimits, 3> search;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      search[ch] = {p_.range_min_us, p_.range_max_us, p_.rest_us[ch], p_.move_speed_us_per_s};
    }
    start_search(search);

    // 2. The search, channel by channel, up then down.
    std::array<End, 3> lo, hi;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      const auto t0 = s_.clock().now();
      hi[ch] = search_end(ch, +1);
      lo[ch] = search_end(ch, -1);
      channel_s_[ch] = rig_seconds_since(t0);
    }
    return commit(lo, hi, measure_speeds(lo, hi));
  }

  // Step 1: the search configuration committed, the stream started, which channels have
  // position feedback, the tare, then the search's force trip (from probes of the stand's own
  // motion unless the plan gives it), armed.
  void start_search(const std::array<proto::ChannelLimits, 3>& search) {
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
  }

  // Step 3: step responses inside the found limits `lo`..`hi`, the slew limit at the speed
  // ceiling: each channel's speed (the given one without feedback).
  std::array<double, 3> measure_speeds(const std::array<End, 3>& lo, const std::array<End, 3>& hi) {
    s_.disarm();
    std::array<proto::ChannelLimits, 3> found;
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
    return speed;
  }

  // Step 4: the limits from the ends found and the speeds, committed (and so stored by the
  // firmware) and checked against the rig's limits CRC.
  Limits commit(const std::array<End, 3>& lo, const std::array<End, 3>& hi,
                const std::array<double, 3>& speed) {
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
    proto::Config final_config = l.apply_to(base_);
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
        e.found_by = FoundBy::force;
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
          e.found_by = FoundBy::feedback;
          break;
        }
      }
    }
    set_limit(ch, dir, bound, target, force_N, force_axis, e);
    jog_to(ch, rest, p_.move_speed_us_per_s, target);
    return e;
  }

  // The limit inside the end `e` found going `dir` on channel `ch` (the margin in from it, or the
  // outer `bound` when none was seen), said, and checked against the range and rest; `target`
  // is the last commanded pulse, `force_N` on `force_axis` the force there.
  void set_limit(std::size_t ch, int dir, std::int32_t bound, std::int32_t target, double force_N,
                 int force_axis, End& e) const {
    const char* name = dir > 0 ? "up" : "down";
    const std::int32_t rest = p_.rest_us[ch];
    if (e.found_by == FoundBy::ceiling) {
      e.limit_us = bound;
      say(strf("calibrate: channel %zu %s: no end of travel up to %d us (the %s), limit %d us", ch,
               name, bound, bound == (dir > 0 ? p_.range_max_us : p_.range_min_us)
                                ? "absolute range" : "travel ceiling",
               e.limit_us));
    } else {
      e.limit_us = e.end_us - dir * p_.margin_us;
      if (e.found_by == FoundBy::force) {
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
  std::optional<proto::Config> previous_;
  proto::Config base_;
  std::optional<Stream> stream_;
  std::array<bool, 3> feedback_ = {false, false, false};
  std::array<double, 3> channel_s_ = {0, 0, 0};
  double step_peak_N_ = 0;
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

}  // namespace orni::rig
