#include "rig/trial.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <utility>

#include <nlohmann/json.hpp>

#include "rig/live.hpp"

namespace orni::rig {

namespace {

using namespace std::chrono_literals;
using proto::FaultCode;
using proto::State;

bool pauses(FaultCode f) {
  switch (f) {
    case FaultCode::estop_message:
    case FaultCode::estop_input:
    case FaultCode::over_force:
    case FaultCode::protocol_version:
    case FaultCode::internal:
    case FaultCode::clock_mismatch:
      return true;
    default:
      return false;  // watchdog, stale load cell: transient, the trial is run again
  }
}

std::string fault_text(const RigFault& f) {
  std::string s = std::string("rig fault ") + to_string(f.code);
  if (f.code == FaultCode::over_force) {
    s += " on axis " + std::string(1, "xyz"[f.channel < 3 ? f.channel : 0]) + " (" +
         std::to_string(f.value) + " mN)";
  } else if (f.code == FaultCode::watchdog) {
    s += " (" + std::to_string(f.value) + " ms without a heartbeat)";
  }
  return s;
}

void put16(std::string& s, std::uint16_t v) {
  s.push_back(static_cast<char>(v & 0xFF));
  s.push_back(static_cast<char>(v >> 8));
}
void put32(std::string& s, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) s.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
std::uint32_t get(const std::string& s, std::size_t at, int bytes) {
  std::uint32_t v = 0;
  for (int i = 0; i < bytes; ++i) {
    v |= std::uint32_t(static_cast<unsigned char>(s[at + static_cast<std::size_t>(i)])) << (8 * i);
  }
  return v;
}

// Aborts the trial: stop what might still play, disarm where possible.
void make_safe(Session& s) {
  if (!s.link_up()) return;
  try {
    const State st = s.status().state;
    if (st == State::running) s.stop(0);
    if (st == State::running || st == State::armed) s.disarm();
  } catch (const SessionError&) {
    // The firmware parks on its own when the host goes quiet.
  }
}

// Waits for the player to finish (back to armed) up to `timeout` of rig time, looking for an
// operator's stop between slices; true in `stopped` when one came (the wait then ends).
bool wait_done_or_stop(Session& s, LiveSink* live, std::chrono::milliseconds timeout,
                       bool& stopped) {
  stopped = false;
  if (live == nullptr) return s.wait_state(State::armed, timeout);
  constexpr std::chrono::milliseconds slice{20};
  for (std::chrono::milliseconds waited{0}; waited < timeout; waited += slice) {
    if (s.wait_state(State::armed, std::min(slice, timeout - waited))) return true;
    if (live->take_stop_request()) {
      stopped = true;
      return false;
    }
  }
  return false;
}

// The last sample before the steady phase (its phase event's sample index, -1: before the
// first sample), or -2 when no steady phase was seen.
std::int64_t steady_start(const std::vector<RigEvent>& events) {
  for (const RigEvent& e : events) {
    if (e.code == proto::EventCode::phase && e.arg == 1) return e.sample_index;
  }
  return -2;
}

// The longest run of identical consecutive samples (all three axes) that starts in
// [begin, end), followed past `end`: its length and its first sample's index.
std::pair<std::size_t, std::uint32_t> longest_identical_run(const std::vector<RigSample>& samples,
                                                            std::uint32_t begin,
                                                            std::uint32_t end) {
  std::size_t run = 0, longest = 0;
  std::uint32_t longest_at = 0, run_at = 0;
  const RigSample* prev = nullptr;
  for (const RigSample& x : samples) {
    if (x.index < begin) continue;
    if (prev != nullptr && x.force_mN == prev->force_mN && x.index == prev->index + 1) {
      ++run;
    } else {
      if (x.index >= end) break;  // a run that starts after the window does not count
      run = 1;
      run_at = x.index;
    }
    if (run > longest) {
      longest = run;
      longest_at = run_at;
    }
    prev = &x;
  }
  return {longest, longest_at};
}

// The busiest channel's mean commanded speed over the trial as a fraction of its slew limit.
double duty_of(const std::vector<RigSample>& samples, std::uint32_t sample_rate_hz,
               const std::array<proto::ChannelLimits, 3>& limits) {
  double duty = 0;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    double moved = 0;
    int steps = 0;
    for (std::size_t i = 1; i < samples.size(); ++i) {
      if (samples[i].commanded_us[ch] == 0 || samples[i - 1].commanded_us[ch] == 0) continue;
      moved += std::abs(int(samples[i].commanded_us[ch]) - int(samples[i - 1].commanded_us[ch]));
      ++steps;
    }
    const double per_step_max = limits[ch].max_speed_us_per_s / double(std::max<std::uint32_t>(1, sample_rate_hz));
    if (steps > 0 && per_step_max > 0) duty = std::max(duty, moved / steps / per_step_max);
  }
  return std::min(1.0, duty);
}

// Step 1: the load cell read at rest into `r.baseline_N` and checked; why the trial cannot go
// on, if it cannot (a stuck or drifted cell also sets `pause_run`, a lost link `link_lost`).
std::optional<std::string> measure_baseline(Session& session, const TrialSpec& spec,
                                            std::uint32_t sample_rate_hz, TrialResult& r) {
  session.capture(true);
  const auto per_sample = std::chrono::milliseconds(1000 / std::max<std::uint32_t>(1, sample_rate_hz) + 1);
  if (!session.wait_samples(static_cast<std::size_t>(spec.baseline_samples),
                            per_sample * spec.baseline_samples * 2 + 500ms)) {
    session.capture(false);
    r.link_lost = !session.link_up();
    return "no load-cell samples at rest";
  }
  session.capture(false);
  const std::vector<RigSample> rest = session.take_samples();
  // Stuck: as many identical readings at rest as make a stuck cell in the run (stuck_samples).
  bool constant = rest.size() >= static_cast<std::size_t>(std::max(2, spec.stuck_samples));
  for (const RigSample& x : rest) {
    for (int a = 0; a < 3; ++a) {
      r.baseline_N[static_cast<std::size_t>(a)] += x.force_mN[static_cast<std::size_t>(a)] * 1e-3;
    }
    if (x.force_mN != rest.front().force_mN) constant = false;
  }
  for (double& b : r.baseline_N) b /= static_cast<double>(rest.size());
  if (constant) {
    r.pause_run = true;
    return "the load cell is stuck: " + std::to_string(rest.size()) + " identical samples at rest";
  }
  for (int a = 0; a < 3; ++a) {
    if (std::abs(r.baseline_N[static_cast<std::size_t>(a)]) > spec.tare_drift_limit_N) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "the load cell reads %.3f N on %c at rest, beyond the %.3f N tare bound: "
                    "a damaged gauge or a loose mount?",
                    r.baseline_N[static_cast<std::size_t>(a)], "xyz"[a], spec.tare_drift_limit_N);
      r.pause_run = true;
      return std::string(buf);
    }
  }
  return std::nullopt;
}

// Steps 2-4 up to the disarm: upload, arm, run the cycles capturing the stream (an operator's
// stop ramps out through the firmware), then what was captured into `r`; why the trial is
// aborted, if it is (a fault, the stop, a lost link or a timeout), the rig then made safe.
std::optional<std::string> play(Session& session, const TableBuild& table, const TrialSpec& spec,
                                LiveSink* live, TrialResult& r) {
  // At the table's own sample period: a table built at 2 ms a sample played at the rig's 1 ms
  // tick would run twice too fast (and its slew checked against the wrong step time).
  session.upload(table.table, 3, 1, table.sample_tick_us);
  session.arm();
  session.capture(true);
  const int cycles = spec.settle_cycles + spec.measure_cycles;
  session.run(static_cast<std::uint16_t>(cycles), static_cast<std::uint8_t>(spec.ramp_in_cycles),
              static_cast<std::uint8_t>(spec.ramp_out_cycles));
  const double expected_s =
      (spec.ramp_in_cycles + cycles + spec.ramp_out_cycles) * table.period_s;
  const auto timeout = std::chrono::milliseconds(static_cast<long>(expected_s * 1500) + 2000);
  bool stopped = false;
  const bool done = wait_done_or_stop(session, live, timeout, stopped);
  if (stopped) {
    // Through the firmware's own ramp-out, then disarmed; whatever it measured is not scored.
    if (live != nullptr) live->trial_phase(TrialPhase::stopping);
    session.stop(static_cast<std::uint8_t>(spec.ramp_out_cycles));
    const auto ramp_out = std::chrono::milliseconds(
        static_cast<long>((spec.ramp_out_cycles + 1) * table.period_s * 1500) + 2000);
    session.wait_state(State::armed, ramp_out);
  }
  session.capture(false);
  r.samples = session.take_samples();
  r.events = session.take_events();
  r.faults = session.take_faults();
  r.samples_lost = 0;
  for (std::size_t i = 1; i < r.samples.size(); ++i) {
    r.samples_lost += r.samples[i].index - r.samples[i - 1].index - 1;
  }
  if (!r.faults.empty()) {
    r.fault = r.faults.front().code;
    r.pause_run = pauses(r.fault);
    make_safe(session);
    return fault_text(r.faults.front());
  }
  if (stopped) {
    make_safe(session);
    r.pause_run = true;
    return std::string(kOperatorStopReason);
  }
  if (!done) {
    r.link_lost = !session.link_up();
    make_safe(session);
    return std::string(r.link_lost ? "the link to the rig was lost mid-trial"
                                   : "the trial did not end in time");
  }
  return std::nullopt;
}

}  // namespace

std::optional<std::string> score_trial(TrialResult& r, const TrialSpec& spec, double period_s,
                                       std::uint32_t sample_rate_hz,
                                       const std::array<proto::ChannelLimits, 3>& limits) {
  const std::int64_t steady = steady_start(r.events);
  if (steady < -1) return "no steady phase seen in the events";
  const double spc_f = period_s * sample_rate_hz;
  const auto spc = static_cast<std::uint32_t>(std::lround(spc_f));
  if (spc < 1 || std::abs(spc_f - spc) > 1e-6) {
    return "the table period is not a whole number of samples";
  }
  const auto begin = static_cast<std::uint32_t>(steady + 1) + spec.settle_cycles * spc;
  const std::uint32_t end = begin + spec.measure_cycles * spc;
  r.measured_begin = begin;
  r.measured_end = end;
  std::vector<double> cyc_sum(static_cast<std::size_t>(spec.measure_cycles), 0.0);
  std::vector<int> cyc_n(static_cast<std::size_t>(spec.measure_cycles), 0);
  std::array<double, 3> sum = {0, 0, 0};
  double lateral = 0;
  for (const RigSample& x : r.samples) {
    if (x.index < begin || x.index >= end) continue;
    std::array<double, 3> f{};
    for (std::size_t a = 0; a < 3; ++a) {
      f[a] = x.force_mN[a] * 1e-3 - r.baseline_N[a];
      sum[a] += f[a];
      if (std::abs(f[a]) > std::abs(r.peak_force_N[a])) r.peak_force_N[a] = f[a];
    }
    lateral += std::hypot(f[0], f[1]);
    const std::size_t c = (x.index - begin) / spc;
    cyc_sum[c] += f[2];
    ++cyc_n[c];
    ++r.samples_measured;
  }
  // A stuck cell in the measured window: a run of identical samples that starts there, followed
  // past its end (a cell that sticks in the last measured samples shows it in the ramp-out).
  const auto [longest, longest_at] = longest_identical_run(r.samples, begin, end);
  if (spec.stuck_samples > 0 && longest >= static_cast<std::size_t>(spec.stuck_samples)) {
    r.pause_run = true;
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "the load cell is stuck: %zu identical samples from %.3f s into the measured "
                  "window; the trial is not scored",
                  longest, (longest_at - begin) / static_cast<double>(sample_rate_hz));
    return std::string(buf);
  }
  const std::size_t want = static_cast<std::size_t>(spec.measure_cycles) * spc;
  if (r.samples_measured == 0 ||
      static_cast<double>(want - r.samples_measured) > spec.max_lost_fraction * static_cast<double>(want)) {
    return std::to_string(want - r.samples_measured) + " of " + std::to_string(want) +
           " measured samples lost";
  }
  const double n = static_cast<double>(r.samples_measured);
  for (std::size_t a = 0; a < 3; ++a) r.mean_force_N[a] = sum[a] / n;
  r.lateral_N = lateral / n;
  double m = 0, m2 = 0;
  for (std::size_t c = 0; c < cyc_sum.size(); ++c) {
    const double v = cyc_n[c] > 0 ? cyc_sum[c] / cyc_n[c] : 0.0;
    r.cycle_mean_z_N.push_back(v);
    m += v;
    m2 += v * v;
  }
  const double k = static_cast<double>(r.cycle_mean_z_N.size());
  r.spread_z_N = k > 1 ? std::sqrt(std::max(0.0, (m2 - m * m / k) / (k - 1))) : 0.0;
  r.fitness_N = r.mean_force_N[2] - spec.lateral_penalty * r.lateral_N;
  r.duty = duty_of(r.samples, sample_rate_hz, limits);
  return std::nullopt;
}

TrialResult run_trial(Session& session, const TableBuild& table, const TrialSpec& spec,
                      std::uint32_t sample_rate_hz, const std::array<proto::ChannelLimits, 3>& limits,
                      bool sleep_cooldown) {
  TrialResult r;
  Clock& clock = session.clock();
  const auto started = clock.now();
  LiveSink* const live = session.options().live;
  auto phase = [&](TrialPhase p) {
    if (live != nullptr) live->trial_phase(p);
  };
  auto finish = [&](TrialOutcome o, std::string why) {
    r.outcome = o;
    r.reason = std::move(why);
    r.duration_s = std::chrono::duration<double>(clock.now() - started).count();
    phase(TrialPhase::idle);
    return r;
  };
  // An operator's stop before the servos move: nothing to ramp out, the run pauses.
  auto stop_asked = [&] {
    if (live == nullptr || !live->take_stop_request()) return false;
    r.pause_run = true;
    return true;
  };
  if (table.refused) return finish(TrialOutcome::refused, table.reason);
  if (!session.link_up()) {
    r.link_lost = true;
    return finish(TrialOutcome::aborted, "the link to the rig is down");
  }
  const RigStatus st = session.status();
  if (st.state == State::fault) {
    r.fault = st.fault;
    r.pause_run = pauses(st.fault);
    return finish(TrialOutcome::aborted,
                  std::string("the rig has a latched fault: ") + to_string(st.fault));
  }
  session.take_events();
  session.take_faults();

  try {
    if (stop_asked()) return finish(TrialOutcome::aborted, kOperatorStopBeforeReason);
    // 1. The load cell at rest.
    phase(TrialPhase::baseline);
    if (auto why = measure_baseline(session, spec, sample_rate_hz, r)) {
      return finish(TrialOutcome::aborted, std::move(*why));
    }
    if (stop_asked()) return finish(TrialOutcome::aborted, kOperatorStopBeforeReason);

    // 2-3. Upload, arm, run.
    phase(TrialPhase::upload);
    if (auto why = play(session, table, spec, live, r)) {
      return finish(TrialOutcome::aborted, std::move(*why));
    }
    session.disarm();
  } catch (const SessionError& e) {
    session.capture(false);
    r.link_lost = !session.link_up();
    if (r.samples.empty()) r.samples = session.take_samples();
    make_safe(session);
    return finish(TrialOutcome::aborted, e.what());
  }

  // 5. Score the measured cycles (and the duty, for the cool-down).
  phase(TrialPhase::scoring);
  if (auto why = score_trial(r, spec, table.period_s, sample_rate_hz, limits)) {
    return finish(TrialOutcome::aborted, std::move(*why));
  }

  // 6. Cool-down.
  r.outcome = TrialOutcome::scored;
  r.duration_s = std::chrono::duration<double>(clock.now() - started).count();
  r.cooldown_s = std::clamp(spec.cooldown_per_duty_s * r.duty * r.duration_s, spec.cooldown_min_s,
                            spec.cooldown_max_s);
  if (sleep_cooldown && r.cooldown_s > 0) {
    phase(TrialPhase::cooldown);
    session.idle(std::chrono::microseconds(
        std::llround(r.cooldown_s * 1e6 / session.options().time_scale)));
  }
  phase(TrialPhase::idle);
  return r;
}

std::string encode_table(const Table& t) {
  std::string s;
  s.reserve(t.size() * 6);
  for (const auto& row : t) {
    for (std::uint16_t v : row) put16(s, v);
  }
  return s;
}

std::string encode_samples(const std::vector<RigSample>& v) {
  std::string s;
  s.reserve(v.size() * kSampleRecordBytes);
  for (const RigSample& x : v) {
    put32(s, x.index);
    put16(s, x.seq);
    for (std::int16_t f : x.force_mN) put16(s, static_cast<std::uint16_t>(f));
    for (std::uint16_t c : x.commanded_us) put16(s, c);
    for (std::uint16_t m : x.measured_us) put16(s, m);
  }
  return s;
}

std::vector<RigSample> decode_samples(const std::string& blob) {
  if (blob.size() % kSampleRecordBytes != 0) {
    throw std::invalid_argument("trial samples of " + std::to_string(blob.size()) +
                                " bytes are not whole " + std::to_string(kSampleRecordBytes) +
                                "-byte records");
  }
  std::vector<RigSample> out;
  for (std::size_t at = 0; at + kSampleRecordBytes <= blob.size(); at += kSampleRecordBytes) {
    RigSample x;
    x.index = get(blob, at, 4);
    x.seq = static_cast<std::uint16_t>(get(blob, at + 4, 2));
    for (std::size_t a = 0; a < 3; ++a) {
      x.force_mN[a] = static_cast<std::int16_t>(static_cast<std::uint16_t>(get(blob, at + 6 + 2 * a, 2)));
      x.commanded_us[a] = static_cast<std::uint16_t>(get(blob, at + 12 + 2 * a, 2));
      x.measured_us[a] = static_cast<std::uint16_t>(get(blob, at + 18 + 2 * a, 2));
    }
    out.push_back(x);
  }
  return out;
}

std::string_view sample_phase(const RigSample& x, const std::vector<RigEvent>& events,
                              std::int64_t measured_begin, std::int64_t measured_end) {
  // The player's phase: the last phase event received before the sample (the firmware sends a
  // tick's events before its stream frames); before the first, the rig is armed at rest.
  int phase = -1;
  for (const RigEvent& e : events) {
    if (e.code != proto::EventCode::phase) continue;
    if (e.sample_index >= static_cast<std::int64_t>(x.index)) break;
    phase = e.arg;
  }
  switch (phase) {
    case -1: return "armed";
    case 0: return "ramp-in";
    case 1: {
      const auto i = static_cast<std::int64_t>(x.index);
      if (measured_begin >= 0 && i >= measured_begin && i < measured_end) return "measured";
      return i < measured_begin || measured_begin < 0 ? "settle" : "steady";
    }
    case 2: return "ramp-out";
    default: return "done";
  }
}

std::string summary_json(const TrialResult& r, const TableBuild& table) {
  nlohmann::json j;
  j["outcome"] = std::string(to_string(r.outcome));
  j["reason"] = r.reason;
  j["fitness_N"] = r.fitness_N;
  j["mean_force_N"] = r.mean_force_N;
  j["peak_force_N"] = r.peak_force_N;
  j["baseline_N"] = r.baseline_N;
  j["cycle_mean_z_N"] = r.cycle_mean_z_N;
  j["spread_z_N"] = r.spread_z_N;
  j["lateral_N"] = r.lateral_N;
  j["samples_lost"] = r.samples_lost;
  j["samples_measured"] = r.samples_measured;
  j["duty"] = r.duty;
  j["cooldown_s"] = r.cooldown_s;
  j["fault"] = std::string(to_string(r.fault));
  j["link_lost"] = r.link_lost;
  j["measured_samples_from"] = r.measured_begin;  // sample indices [from, to) scored
  j["measured_samples_to"] = r.measured_end;
  j["table"] = {{"samples", table.table.size()},
                {"sample_tick_us", table.sample_tick_us},
                {"period_s", table.period_s},
                {"pattern_period_s", table.pattern_period_s},
                {"policy_note", table.refused ? "" : table.reason},
                {"scale", table.scale},
                {"clamped_samples", table.clamped_samples}};
  nlohmann::json ev = nlohmann::json::array();
  for (const RigEvent& e : r.events) {
    ev.push_back({{"code", static_cast<int>(e.code)}, {"arg", e.arg}, {"value", e.value},
                  {"t_ms", e.t_ms}, {"sample_index", e.sample_index}});
  }
  j["events"] = ev;
  nlohmann::json fl = nlohmann::json::array();
  for (const RigFault& f : r.faults) {
    fl.push_back({{"code", std::string(to_string(f.code))}, {"channel", f.channel}, {"value", f.value}});
  }
  j["faults"] = fl;
  return j.dump();
}

}  // namespace orni::rig
