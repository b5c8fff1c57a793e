// Load-cell calibration (orni calibrate loadcell): offsets at rest, then each axis's gain and
// sign from a known mass placed and removed by the operator; see rig/calibrate.hpp.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "protocols/rig.hpp"
#include "rig/calibrate.hpp"
#include "rig/calibrate_shared.hpp"

namespace orni::rig {

namespace {

using namespace calibration;
using proto::ConfigKey;
using proto::State;

// ---- load cell -----------------------------------------------------------------------------

class LoadcellRun {
 public:
  LoadcellRun(Session& s, const LoadcellPlan& p, const Operator& op, const Progress& progress)
      : s_(s), p_(p), op_(op), progress_(progress) {}

  LoadCellCalibration run() {
    begin("load-cell calibration");
    if (!previous_ && !p_.base) {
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

  // The cell at rest (check_loadcell): the zero found as the calibration finds it, then `n`
  // samples in counts (offsets into `offset_out`), no stuck check (the caller judges each axis).
  // Then the offsets moved by kShift counts: an axis whose reading does not follow has no fresh
  // conversions (the firmware streams its last reading): `converts` false. The rig's
  // configuration is put back after.
  std::vector<RigSample> rest_counts(std::size_t n, std::array<double, 3>& offset_out,
                                     std::array<bool, 3>& converts) {
    begin("the load-cell check");
    if (!previous_) base_ = p_.base ? *p_.base : nominal_config(CalibrationPlan{});
    stuck_check_ = false;
    try {
      std::array<std::int32_t, 3> offset;
      find_zero(offset);
      std::vector<RigSample> v = stream_->collect(n);
      v.resize(n);  // the first n (a frame may bring more)
      for (std::size_t a = 0; a < 3; ++a) offset_out[a] = offset[a];
      constexpr std::int32_t kShift = 100;
      const std::array<double, 3> before = mean_mN(v);
      std::array<std::int32_t, 3> shifted = offset;
      for (std::int32_t& o : shifted) o += kShift;
      set_offsets(shifted);
      barrier();
      const std::array<double, 3> after = mean_mN(stream_->collect(stream_->samples_for(20)));
      for (std::size_t a = 0; a < 3; ++a) {
        converts[a] = std::abs(counts(after[a] - before[a]) + kShift) < kShift / 2.0;
      }
      restore();
      return v;
    } catch (const std::exception&) {
      restore();
      throw;
    }
  }

 private:
  // The rig idle; its configuration (if any) kept as the one to put back and the base.
  void begin(const char* what) {
    if (s_.tick_us() == 0) s_.connect();
    const RigStatus st = s_.status();
    if (st.state != State::idle) {
      throw CalibrationError(std::string("the rig is ") + to_string(st.state) +
                             (st.state == State::fault ? std::string(" (") + to_string(st.fault) + ")" : "") +
                             ": " + what + " needs it idle");
    }
    if (rig_has_config(s_)) {
      previous_ = s_.read_config();
      base_ = *previous_;
    } else if (p_.base) {
      base_ = *p_.base;
    }
  }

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
    std::array<std::int32_t, 3> offset;
    const std::array<double, 3> zero = find_zero(offset);
    LoadCellCalibration out;
    out.mass_g = p_.mass_g;
    const double weight_N = p_.mass_g / 1000.0 * p_.gravity_mps2;
    for (std::size_t a = 0; a < 3; ++a) calibrate_axis(a, zero, weight_N, out);
    for (std::size_t a = 0; a < 3; ++a) {
      out.offset_counts[a] = offset[a] + static_cast<std::int32_t>(std::lround(counts(zero[a])));
    }
    commit(out);
    return out;
  }

  // The probe configuration committed and the stream started, then the zero: the offsets
  // (into `offset`) moved until the stream is inside its range on every axis, and the settled
  // average there (mN at the probe gain), the ornithopter at rest.
  std::array<double, 3> find_zero(std::array<std::int32_t, 3>& offset) {
    // The probe configuration: the stream reads counts (relative to the offsets). Offsets one
    // off the rig's, so that a tare in place is dropped.
    proto::Config probe = base_;
    for (std::size_t a = 0; a < 3; ++a) {
      probe.gain_uN_per_count[a] = p_.probe_gain_uN_per_count;
      offset[a] = base_.offset_counts[a] + 1;
      probe.offset_counts[a] = offset[a];
    }
    s_.configure(probe);
    stream_.emplace(s_, base_.sample_rate_hz, stuck_check_ ? p_.stuck_window_ms : 0.0,
                    p_.sample_timeout_ms);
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
    return zero;
  }

  // One axis: the mass placed (the reading must move), removed (the zero must return), the
  // gain from the response into `out`.
  void calibrate_axis(std::size_t a, const std::array<double, 3>& zero, double weight_N,
                      LoadCellCalibration& out) {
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

  // The gains and offsets committed and read back.
  void commit(const LoadCellCalibration& out) {
    proto::Config final_config = base_;
    for (std::size_t a = 0; a < 3; ++a) {
      final_config.gain_uN_per_count[a] = out.gain_uN_per_count[a];
      final_config.offset_counts[a] = out.offset_counts[a];
    }
    s_.configure(final_config);
    const proto::Config back = s_.read_config();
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
  std::optional<proto::Config> previous_;
  proto::Config base_;
  std::optional<Stream> stream_;
  bool stuck_check_ = true;
};

}  // namespace

LoadcellCheck check_loadcell(Session& s, const LoadcellPlan& p, std::size_t samples) {
  if (samples < 2 || p.probe_gain_uN_per_count <= 0) {
    throw CalibrationError("bad load-cell check: at least 2 samples and a probe gain > 0");
  }
  const Operator none;
  const Progress quiet;  // LoadcellRun keeps references: both outlive it
  LoadcellRun c(s, p, none, quiet);
  std::array<double, 3> offset{};
  std::vector<RigSample> v;
  LoadcellCheck out;
  try {
    v = c.rest_counts(samples, offset, out.converts);
  } catch (const CalibrationError&) {
    throw;
  } catch (const std::exception& e) {
    throw CalibrationError(e.what());
  }
  out.noise.samples = static_cast<std::uint32_t>(v.size());
  const double n = static_cast<double>(v.size());
  for (std::size_t a = 0; a < 3; ++a) {
    const auto count = [&](const RigSample& x) {
      return offset[a] + x.force_mN[a] * 1000.0 / p.probe_gain_uN_per_count;
    };
    double sum = 0, sq = 0;
    out.stuck[a] = true;
    for (const RigSample& x : v) {
      sum += count(x);
      out.stuck[a] = out.stuck[a] && x.force_mN[a] == v.front().force_mN[a];
    }
    const double mean = sum / n;
    for (const RigSample& x : v) sq += (count(x) - mean) * (count(x) - mean);
    const double var = sq / (n - 1);
    // As the report and the limits file show them: 0.1 count for the mean, 0.01 for the noise.
    out.noise.mean_counts[a] = std::round(mean * 10) / 10;
    out.noise.sd_counts[a] = std::round(std::sqrt(var) * 100) / 100;
  }
  return out;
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

}  // namespace orni::rig
