#include "rig/trial_table.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "protocols/codec.hpp"

namespace orni::rig {

namespace {

constexpr double kPi = 3.14159265358979323846;

fw::Config config_of(const std::array<fw::ChannelLimits, 3>& limits) {
  fw::Config c;
  for (std::size_t ch = 0; ch < 3; ++ch) c.channel[ch] = limits[ch];
  return c;
}

// The firmware's own verdict on a table, as the sentence check_table_against gives.
std::string verdict(const Table& t, const std::array<fw::ChannelLimits, 3>& limits,
                    std::uint32_t sample_tick_us) {
  if (t.size() < 2 || t.size() > fw::kMaxTableSamples) {
    return "a table has 2.." + std::to_string(fw::kMaxTableSamples) + " samples, not " +
           std::to_string(t.size());
  }
  const fw::Config c = config_of(limits);
  const fw::TableVerdict v = fw::check_table(reinterpret_cast<const std::uint16_t(*)[3]>(t.data()),
                                             static_cast<std::uint16_t>(t.size()), 3,
                                             sample_tick_us, c);
  if (v.result == proto::Reject::ok) return "";
  const fw::ChannelLimits& l = limits[v.channel < 3 ? v.channel : 0];
  const auto& s = t[v.index];
  const int ch = v.channel < 3 ? v.channel : 0;
  if (v.result == proto::Reject::outside_limits) {
    return "channel " + std::to_string(ch) + " sample " + std::to_string(v.index) + " at " +
           std::to_string(s[static_cast<std::size_t>(ch)]) + " us is outside " +
           std::to_string(l.min_pulse_us) + ".." + std::to_string(l.max_pulse_us) + " us";
  }
  if (v.result == proto::Reject::slew_exceeded) {
    const std::size_t prev = v.index == 0 ? t.size() - 1 : v.index - 1u;
    const int step = std::abs(int(s[static_cast<std::size_t>(ch)]) -
                              int(t[prev][static_cast<std::size_t>(ch)]));
    const double allowed = l.max_speed_us_per_s * (sample_tick_us * 1e-6);
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "channel %d %s moves %d us in %u us, over the slew limit (%.1f us at %d us/s)",
                  ch, v.detail == 1 ? "wrap (last to first sample)"
                                    : ("sample " + std::to_string(v.index)).c_str(),
                  step, sample_tick_us, allowed, l.max_speed_us_per_s);
    return buf;
  }
  return std::string("the firmware would refuse it: ") + proto::to_string(v.result);
}

}  // namespace

ChannelMap default_channel_map(bool direct_actuation) {
  ChannelMap m;
  const double unit = direct_actuation ? 0.1 * kPi / 180.0 : 60e-6;
  m.us_per_unit = {1.0 / unit, 1.0 / unit, 1.0 / unit};
  return m;
}

std::string_view to_string(TablePolicy p) {
  switch (p) {
    case TablePolicy::refuse: return "refuse";
    case TablePolicy::clamp: return "clamp";
    case TablePolicy::scale: return "scale";
  }
  return "?";
}

TablePolicy table_policy_from_string(std::string_view s) {
  if (s == "refuse") return TablePolicy::refuse;
  if (s == "clamp") return TablePolicy::clamp;
  if (s == "scale") return TablePolicy::scale;
  throw std::invalid_argument("table policy '" + std::string(s) +
                              "' is not refuse, clamp or scale");
}

std::string check_table_against(const Table& table, const std::array<fw::ChannelLimits, 3>& limits,
                                std::uint32_t sample_tick_us) {
  return verdict(table, limits, sample_tick_us);
}

TableBuild build_table(const evolve::Pattern& pattern, const ChannelMap& map,
                       const std::array<fw::ChannelLimits, 3>& limits, std::uint32_t tick_us,
                       TablePolicy policy) {
  TableBuild b;
  b.pattern_period_s = pattern.period_s();
  const double tick_s = tick_us * 1e-6;
  const double period = pattern.period_s();
  if (!(period >= 2 * tick_s) || !std::isfinite(period)) {
    b.refused = true;
    b.reason = "the period (" + std::to_string(period) + " s) is shorter than two ticks";
    return b;
  }
  const auto k = static_cast<std::uint32_t>(
      std::max(1.0, std::ceil(period / (fw::kMaxTableSamples * tick_s) - 1e-9)));
  if (k * tick_us > 65535) {
    b.refused = true;
    b.reason = "the period (" + std::to_string(period) + " s) is too long for one table";
    return b;
  }
  const auto n = static_cast<std::size_t>(
      std::clamp<long>(std::lround(period / (k * tick_s)), 2, fw::kMaxTableSamples));
  b.sample_tick_us = static_cast<std::uint16_t>(k * tick_us);
  b.period_s = static_cast<double>(n) * k * tick_s;

  // Offsets from rest, in µs, before rounding.
  std::vector<std::array<double, 3>> d(n, {0, 0, 0});
  for (std::size_t i = 0; i < n; ++i) {
    const evolve::ChannelValues x = pattern.displacement(period * static_cast<double>(i) /
                                                         static_cast<double>(n));
    for (std::size_t c = 0; c < 3; ++c) {
      const auto servo = static_cast<std::size_t>(map.servo[c]);
      d[i][servo] += map.sign[c] * map.us_per_unit[c] * x[c];
    }
  }
  for (const auto& row : d) {
    for (double v : row) {
      if (!std::isfinite(v)) {
        b.refused = true;
        b.reason = "the pattern's positions are not finite";
        return b;
      }
    }
  }
  auto rounded = [&](double f) {
    Table t(n);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const double v = limits[ch].rest_pulse_us + f * d[i][ch];
        t[i][ch] = static_cast<std::uint16_t>(std::clamp(std::lround(v), 0L, 65535L));
      }
    }
    return t;
  };

  Table t = rounded(1.0);
  std::string why = verdict(t, limits, b.sample_tick_us);
  if (why.empty()) {
    b.table = std::move(t);
    return b;
  }
  switch (policy) {
    case TablePolicy::refuse:
      b.refused = true;
      b.reason = why;
      return b;
    case TablePolicy::scale: {
      // The largest f <= 1 keeping every position and every step (wrap included) inside.
      double f = 1.0;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const fw::ChannelLimits& l = limits[ch];
        const double up = l.max_pulse_us - l.rest_pulse_us, down = l.rest_pulse_us - l.min_pulse_us;
        const double step = l.max_speed_us_per_s * (b.sample_tick_us * 1e-6);
        for (std::size_t i = 0; i < n; ++i) {
          const double v = d[i][ch];
          if (v > 0) f = std::min(f, up / v);
          if (v < 0) f = std::min(f, down / -v);
          const double dv = std::abs(v - d[(i + n - 1) % n][ch]);
          if (dv > 0) f = std::min(f, step / dv);
        }
      }
      // Rounding to whole µs can add half a µs to a step or a position: shrink until it fits.
      for (int tries = 0; tries < 60; ++tries) {
        t = rounded(f);
        if (verdict(t, limits, b.sample_tick_us).empty()) {
          b.table = std::move(t);
          b.scale = f;
          char buf[96];
          std::snprintf(buf, sizeof buf, "scaled by %.4f to fit the limits", f);
          b.reason = buf;
          return b;
        }
        f *= 0.98;
      }
      b.refused = true;
      b.reason = "no scale makes it fit: " + why;
      return b;
    }
    case TablePolicy::clamp: {
      Table c = rounded(1.0);
      const Table before = c;
      for (std::size_t ch = 0; ch < 3; ++ch) {
        const fw::ChannelLimits& l = limits[ch];
        const auto step = static_cast<int>(
            std::floor(l.max_speed_us_per_s * (b.sample_tick_us * 1e-6)));
        for (std::size_t i = 0; i < n; ++i) {
          c[i][ch] = static_cast<std::uint16_t>(
              std::clamp<int>(c[i][ch], l.min_pulse_us, l.max_pulse_us));
        }
        // Rate-limit around the cycle: each sample within `step` of the one before; two rounds
        // settle the wrap.
        for (std::size_t r = 1; r < 2 * n + 1; ++r) {
          const std::size_t i = r % n, p = (r - 1) % n;
          const int lo = c[p][ch] - step, hi = c[p][ch] + step;
          c[i][ch] = static_cast<std::uint16_t>(std::clamp<int>(c[i][ch], lo, hi));
        }
      }
      const std::string left = verdict(c, limits, b.sample_tick_us);
      if (!left.empty()) {
        b.refused = true;
        b.reason = "clamping cannot make it fit: " + left;
        return b;
      }
      for (std::size_t i = 0; i < n; ++i) {
        if (c[i] != before[i]) ++b.clamped_samples;
      }
      b.table = std::move(c);
      b.reason = "clamped " + std::to_string(b.clamped_samples) + " of " + std::to_string(n) +
                 " samples to the limits (" + why + ")";
      return b;
    }
  }
  return b;
}

}  // namespace orni::rig
