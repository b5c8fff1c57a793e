// From a candidate's genome to the per-channel position table the firmware plays: the velocity
// pattern integrated over one period (closed form, evolve::Pattern::displacement), each pattern
// channel mapped to a servo channel with a sign (mirrored linkages) and a scale (channel unit to
// pulse µs), around the servo's rest pulse, sampled at a whole number of firmware ticks.
//
// A table that would break the limits is refused, or changed by an explicit policy whose effect
// is recorded with the table (TableBuild): the firmware would refuse it anyway, but the host says
// why first, and a policy makes the change deliberate and visible in the journal.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "evolve/pattern.hpp"
#include "rig/limits.hpp"
#include "rig/session.hpp"

namespace orni::rig {

// Pattern channel c drives servo channel `servo[c]`, `sign[c]` (+1 or -1) times
// `us_per_unit[c]` µs per channel unit (rad or m), added to the servo's rest pulse.
struct ChannelMap {
  std::array<int, 3> servo = {0, 1, 2};
  std::array<int, 3> sign = {1, 1, 1};
  std::array<double, 3> us_per_unit = {0, 0, 0};
};

// The default map for an actuation, matching the simulated rig's servos (direct, angles: 0.1 deg
// per µs; cable, lengths: 60 µm per µs). A real rig sets its own.
ChannelMap default_channel_map(bool direct_actuation);

enum class TablePolicy {
  refuse,  // any sample outside [min, max] or any step over the slew limit: no trial
  clamp,   // positions clipped to [min, max], then every step (and the wrap) rate-limited
  scale,   // the whole motion scaled about rest by the largest factor <= 1 that fits
};
std::string_view to_string(TablePolicy p);
TablePolicy table_policy_from_string(std::string_view s);  // throws std::invalid_argument

struct TableBuild {
  Table table;                     // what would be uploaded (empty when refused)
  std::uint16_t sample_tick_us = 0;  // time between samples, a multiple of the firmware tick
  double period_s = 0;             // as played: samples * sample_tick_us
  double pattern_period_s = 0;     // the genome's own period
  bool refused = false;
  std::string reason;              // refused: why; otherwise what the policy changed ("" none)
  double scale = 1.0;              // scale policy: the factor applied
  int clamped_samples = 0;         // clamp policy: samples changed
};

// Builds the table of one period. `limits` are the rig's (the file's) channel limits, `tick_us`
// the firmware tick. The period is sampled with the fewest ticks per sample that keep the table
// within 512 samples. Never throws for a bad genome: a pattern that cannot be played is refused
// with a reason.
TableBuild build_table(const evolve::Pattern& pattern, const ChannelMap& map,
                       const std::array<fw::ChannelLimits, 3>& limits, std::uint32_t tick_us,
                       TablePolicy policy);

// The host's own check of a table against limits (what the firmware will check), as a sentence:
// "" when it passes, else e.g. "channel 1 sample 12 at 1950 us is outside 1130..1870 us".
std::string check_table_against(const Table& table, const std::array<fw::ChannelLimits, 3>& limits,
                                std::uint32_t sample_tick_us);

}  // namespace orni::rig
