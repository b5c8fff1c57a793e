#include "rig/trial_table.hpp"

#include <algorithm>
#include <cstdio>
#include <stdexcept>

#include "protocols/codec.hpp"

namespace orni::rig {

static_assert(evolve::kMaxServoTableSamples == proto::kMaxTableSamples,
              "the planner's table size is the firmware's");
static_assert(evolve::kChannels == proto::kChannels, "one servo channel per pattern channel");

namespace {

proto::Config config_of(const std::array<proto::ChannelLimits, 3>& limits) {
  proto::Config c;
  for (std::size_t ch = 0; ch < 3; ++ch) c.channel[ch] = limits[ch];
  return c;
}

// The firmware's verdict in the planner's terms, so both are described by one function.
evolve::TableCheck firmware_check(const Table& t, const std::array<proto::ChannelLimits, 3>& limits,
                                  std::uint32_t sample_tick_us) {
  evolve::TableCheck v;
  if (t.size() < 2 || t.size() > proto::kMaxTableSamples) {
    v.rule = evolve::TableCheck::Rule::size;
    return v;
  }
  const proto::TableVerdict f = proto::check_table(
      reinterpret_cast<const std::uint16_t(*)[3]>(t.data()), static_cast<std::uint16_t>(t.size()),
      3, sample_tick_us, config_of(limits));
  switch (f.result) {
    case proto::Reject::ok: return v;
    case proto::Reject::outside_limits: v.rule = evolve::TableCheck::Rule::outside_limits; break;
    case proto::Reject::slew_exceeded: v.rule = evolve::TableCheck::Rule::slew; break;
    default: v.rule = evolve::TableCheck::Rule::size; return v;
  }
  v.channel = f.channel;
  v.index = f.index;
  v.wrap = f.detail == 1;
  return v;
}

}  // namespace

evolve::ServoLimitSet servo_limits(const std::array<proto::ChannelLimits, 3>& limits) {
  evolve::ServoLimitSet s;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    s[ch] = {limits[ch].min_pulse_us, limits[ch].max_pulse_us, limits[ch].rest_pulse_us,
             limits[ch].max_speed_us_per_s};
  }
  return s;
}

std::string check_table_against(const Table& table, const std::array<proto::ChannelLimits, 3>& limits,
                                std::uint32_t sample_tick_us) {
  return evolve::describe(firmware_check(table, limits, sample_tick_us), table,
                          servo_limits(limits), sample_tick_us);
}

TableBuild build_table(const evolve::Pattern& pattern, const ChannelMap& map,
                       const std::array<proto::ChannelLimits, 3>& limits, std::uint32_t tick_us,
                       TablePolicy policy) {
  TableBuild b = evolve::build_servo_table(pattern, map, servo_limits(limits), tick_us, policy);
  if (b.refused) return b;
  const std::string firmware = check_table_against(b.table, limits, b.sample_tick_us);
  if (!firmware.empty()) {
    b.refused = true;
    b.reason = "the firmware would refuse it: " + firmware;
    b.table.clear();
  }
  return b;
}

SeedFit fit_seeds(const std::vector<evolve::Genome>& seeds, evolve::PatternKind kind,
                  const evolve::PatternRanges& ranges, const ChannelMap& map,
                  const std::array<proto::ChannelLimits, 3>& limits, std::uint32_t tick_us,
                  TablePolicy policy) {
  SeedFit f;
  for (const evolve::Genome& g : seeds) {
    TableBuild b;
    try {
      b = build_table(evolve::Pattern::decode(kind, g, ranges), map, limits, tick_us, policy);
    } catch (const std::invalid_argument& e) {
      b.refused = true;
      b.reason = e.what();
    }
    if (b.refused) {
      if (f.refused++ == 0) f.first_refusal = b.reason;
    } else if (b.scale < 1.0) {
      ++f.scaled;
      f.min_scale = std::min(f.min_scale, b.scale);
    } else if (b.clamped_samples > 0) {
      ++f.clamped;
    } else {
      ++f.whole;
    }
  }
  return f;
}

std::string SeedFit::describe(TablePolicy policy) const {
  char buf[512];
  int n = std::snprintf(buf, sizeof buf, "%d seeds: %d play whole", whole + scaled + clamped + refused,
                        whole);
  auto more = [&](const char* fmt, auto... args) {
    if (n >= 0 && n < static_cast<int>(sizeof buf)) {
      n += std::snprintf(buf + n, sizeof buf - static_cast<std::size_t>(n), fmt, args...);
    }
  };
  const std::string p(to_string(policy));
  if (scaled > 0) more(", %d scaled by the %s policy (down to x%.3g)", scaled, p.c_str(), min_scale);
  if (clamped > 0) more(", %d clamped by the %s policy", clamped, p.c_str());
  if (refused > 0) {
    more(", %d refused by the %s policy (the first: %s)", refused, p.c_str(), first_refusal.c_str());
  }
  return buf;
}

}  // namespace orni::rig
