#include "evolve/servo_table.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace orni::evolve {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::int64_t kUsPerS = 1000000;

bool inside(std::int32_t pulse_us, const ServoLimits& l) {
  return pulse_us >= l.min_pulse_us && pulse_us <= l.max_pulse_us;
}

// The firmware's slew rule, in its integer arithmetic: |delta_us| * 1e6 <= speed * tick_us.
bool within_slew(std::int32_t from_us, std::int32_t to_us, const ServoLimits& l,
                 std::uint32_t tick_us) {
  const std::int64_t delta = std::llabs(std::int64_t{to_us} - from_us);
  return delta * kUsPerS <= std::int64_t{l.max_speed_us_per_s} * std::int64_t{tick_us};
}

// Offsets from rest in µs, before rounding, of n samples over one period.
std::vector<std::array<double, kChannels>> offsets(const Pattern& pattern, const ChannelMap& map,
                                                   std::size_t n) {
  std::vector<std::array<double, kChannels>> d(n, {0, 0, 0});
  const double period = pattern.period_s();
  for (std::size_t i = 0; i < n; ++i) {
    const ChannelValues x =
        pattern.displacement(period * static_cast<double>(i) / static_cast<double>(n));
    for (std::size_t c = 0; c < kChannels; ++c) {
      const auto servo = static_cast<std::size_t>(map.servo[c]);
      d[i][servo] += map.sign[c] * map.us_per_unit[c] * x[c];
    }
  }
  return d;
}

ServoTable rounded(const std::vector<std::array<double, kChannels>>& d,
                   const ServoLimitSet& limits, double f) {
  ServoTable t(d.size());
  for (std::size_t i = 0; i < d.size(); ++i) {
    for (std::size_t ch = 0; ch < kChannels; ++ch) {
      const double v = limits[ch].rest_pulse_us + f * d[i][ch];
      t[i][ch] = static_cast<std::uint16_t>(std::clamp(std::lround(v), 0L, 65535L));
    }
  }
  return t;
}

// The largest f <= 1 keeping every position and every step (wrap included) inside, then shrunk
// until the rounded table fits (rounding to whole µs can add half a µs to a step or a position).
void apply_scale(TableBuild& b, const std::vector<std::array<double, kChannels>>& d,
                 const ServoLimitSet& limits, const std::string& why) {
  const std::size_t n = d.size();
  double f = 1.0;
  for (std::size_t ch = 0; ch < kChannels; ++ch) {
    const ServoLimits& l = limits[ch];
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
  for (int tries = 0; tries < 60; ++tries) {
    ServoTable t = rounded(d, limits, f);
    if (check_servo_table(t, limits, b.sample_tick_us).rule == TableCheck::Rule::ok) {
      b.table = std::move(t);
      b.scale = f;
      char buf[96];
      std::snprintf(buf, sizeof buf, "scaled by %.4f to fit the limits", f);
      b.reason = buf;
      return;
    }
    f *= 0.98;
  }
  b.refused = true;
  b.reason = "no scale makes it fit: " + why;
}

// Positions clipped to [min, max], then each sample within one slew step of the one before,
// around the cycle (two rounds settle the wrap).
void apply_clamp(TableBuild& b, const std::vector<std::array<double, kChannels>>& d,
                 const ServoLimitSet& limits, const std::string& why) {
  const std::size_t n = d.size();
  ServoTable c = rounded(d, limits, 1.0);
  const ServoTable before = c;
  for (std::size_t ch = 0; ch < kChannels; ++ch) {
    const ServoLimits& l = limits[ch];
    const auto step =
        static_cast<int>(std::floor(l.max_speed_us_per_s * (b.sample_tick_us * 1e-6)));
    for (std::size_t i = 0; i < n; ++i) {
      c[i][ch] =
          static_cast<std::uint16_t>(std::clamp<int>(c[i][ch], l.min_pulse_us, l.max_pulse_us));
    }
    for (std::size_t r = 1; r < 2 * n + 1; ++r) {
      const std::size_t i = r % n, p = (r - 1) % n;
      const int lo = c[p][ch] - step, hi = c[p][ch] + step;
      c[i][ch] = static_cast<std::uint16_t>(std::clamp<int>(c[i][ch], lo, hi));
    }
  }
  const TableCheck left = check_servo_table(c, limits, b.sample_tick_us);
  if (left.rule != TableCheck::Rule::ok) {
    b.refused = true;
    b.reason = "clamping cannot make it fit: " + describe(left, c, limits, b.sample_tick_us);
    return;
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (c[i] != before[i]) ++b.clamped_samples;
  }
  b.table = std::move(c);
  b.reason = "clamped " + std::to_string(b.clamped_samples) + " of " + std::to_string(n) +
             " samples to the limits (" + why + ")";
}

}  // namespace

ChannelMap default_channel_map(bool direct_actuation) {
  ChannelMap m;
  const double unit = direct_actuation ? 0.1 * kPi / 180.0 : 60e-6;
  m.us_per_unit = {1.0 / unit, 1.0 / unit, 1.0 / unit};
  return m;
}

void check_channel_map(const ChannelMap& map) {
  std::array<bool, kChannels> used{};
  for (std::size_t c = 0; c < kChannels; ++c) {
    const std::string name = "pattern channel " + std::to_string(c);
    if (map.servo[c] < 0 || map.servo[c] >= static_cast<int>(kChannels)) {
      throw std::invalid_argument(name + " drives servo " + std::to_string(map.servo[c]) +
                                  ", not one of 0..2");
    }
    if (used[static_cast<std::size_t>(map.servo[c])]) {
      throw std::invalid_argument(name + " drives servo " + std::to_string(map.servo[c]) +
                                  ", which another channel already drives");
    }
    used[static_cast<std::size_t>(map.servo[c])] = true;
    if (map.sign[c] != 1 && map.sign[c] != -1) {
      throw std::invalid_argument(name + " has sign " + std::to_string(map.sign[c]) +
                                  ", not +1 or -1");
    }
    if (!(std::isfinite(map.us_per_unit[c]) && map.us_per_unit[c] > 0)) {
      throw std::invalid_argument(name + " has scale " + std::to_string(map.us_per_unit[c]) +
                                  " us per unit, not a finite positive number");
    }
  }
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

TableCheck check_servo_table(const ServoTable& t, const ServoLimitSet& limits,
                             std::uint32_t sample_tick_us) {
  TableCheck v;
  if (t.size() < 2 || t.size() > kMaxServoTableSamples) {
    v.rule = TableCheck::Rule::size;
    return v;
  }
  // Every sample inside its channel's [min, max], in sample order (the firmware's order).
  for (std::size_t k = 0; k < t.size(); ++k) {
    for (std::size_t c = 0; c < kChannels; ++c) {
      if (!inside(t[k][c], limits[c])) {
        v.rule = TableCheck::Rule::outside_limits;
        v.channel = static_cast<int>(c);
        v.index = k;
        return v;
      }
    }
  }
  // Every step (k-1 -> k) and the wrap (last -> 0) within max_speed * tick.
  for (std::size_t n = 1; n <= t.size(); ++n) {
    const std::size_t k = n == t.size() ? 0 : n;
    for (std::size_t c = 0; c < kChannels; ++c) {
      if (!within_slew(t[n - 1][c], t[k][c], limits[c], sample_tick_us)) {
        v.rule = TableCheck::Rule::slew;
        v.channel = static_cast<int>(c);
        v.index = k;
        v.wrap = n == t.size();
        return v;
      }
    }
  }
  return v;
}

std::string describe(const TableCheck& v, const ServoTable& t, const ServoLimitSet& limits,
                     std::uint32_t sample_tick_us) {
  switch (v.rule) {
    case TableCheck::Rule::ok: return "";
    case TableCheck::Rule::size:
      return "a table has 2.." + std::to_string(kMaxServoTableSamples) + " samples, not " +
             std::to_string(t.size());
    case TableCheck::Rule::outside_limits: {
      const auto ch = static_cast<std::size_t>(v.channel);
      const ServoLimits& l = limits[ch];
      return "channel " + std::to_string(ch) + " sample " + std::to_string(v.index) + " at " +
             std::to_string(t[v.index][ch]) + " us is outside " + std::to_string(l.min_pulse_us) +
             ".." + std::to_string(l.max_pulse_us) + " us";
    }
    case TableCheck::Rule::slew: {
      const auto ch = static_cast<std::size_t>(v.channel);
      const ServoLimits& l = limits[ch];
      const std::size_t prev = v.index == 0 ? t.size() - 1 : v.index - 1u;
      const int step = std::abs(int(t[v.index][ch]) - int(t[prev][ch]));
      const double allowed = l.max_speed_us_per_s * (sample_tick_us * 1e-6);
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "channel %zu %s moves %d us in %u us, over the slew limit (%.1f us at %d us/s)",
                    ch,
                    v.wrap ? "wrap (last to first sample)"
                           : ("sample " + std::to_string(v.index)).c_str(),
                    step, sample_tick_us, allowed, l.max_speed_us_per_s);
      return buf;
    }
  }
  return "";
}

TableBuild build_servo_table(const Pattern& pattern, const ChannelMap& map,
                             const ServoLimitSet& limits, std::uint32_t tick_us,
                             TablePolicy policy) {
  check_channel_map(map);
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
      std::max(1.0, std::ceil(period / (kMaxServoTableSamples * tick_s) - 1e-9)));
  if (k * tick_us > 65535) {
    b.refused = true;
    b.reason = "the period (" + std::to_string(period) + " s) is too long for one table";
    return b;
  }
  const auto n = static_cast<std::size_t>(std::clamp<long>(
      std::lround(period / (k * tick_s)), 2, static_cast<long>(kMaxServoTableSamples)));
  b.sample_tick_us = static_cast<std::uint16_t>(k * tick_us);
  b.period_s = static_cast<double>(n) * k * tick_s;

  const auto d = offsets(pattern, map, n);
  for (const auto& row : d) {
    for (double v : row) {
      if (!std::isfinite(v)) {
        b.refused = true;
        b.reason = "the pattern's positions are not finite";
        return b;
      }
    }
  }
  ServoTable t = rounded(d, limits, 1.0);
  const TableCheck check = check_servo_table(t, limits, b.sample_tick_us);
  if (check.rule == TableCheck::Rule::ok) {
    b.table = std::move(t);
    return b;
  }
  const std::string why = describe(check, t, limits, b.sample_tick_us);
  switch (policy) {
    case TablePolicy::refuse:
      b.refused = true;
      b.reason = why;
      return b;
    case TablePolicy::scale: apply_scale(b, d, limits, why); return b;
    case TablePolicy::clamp: apply_clamp(b, d, limits, why); return b;
  }
  return b;
}

Genome played_genome(PatternKind kind, const Individual& ind) {
  if (ind.result) {
    for (const auto& [name, value] : ind.result->metrics) {
      if (name == "table_scale" && value > 0.0 && value < 1.0) {
        return scaled_genome(kind, ind.genome, value);
      }
    }
  }
  return ind.genome;
}

}  // namespace orni::evolve

