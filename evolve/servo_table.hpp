// From a candidate's genome to the per-channel position table a rig plays: the velocity pattern
// integrated over one period (closed form, Pattern::displacement), each pattern channel mapped to
// a servo channel with a sign (mirrored linkages) and a scale (channel unit to pulse µs), around
// the servo's rest pulse, sampled at a whole number of firmware ticks.
//
// One function for both worlds: the simulator follows this table when its actuators are driven as
// position servos (sim model.drive=servo-table), and the host uploads the same bytes to the rig
// (rig/trial_table.hpp). So a genome's fitness in simulation is the fitness of the motion the
// stand will play.
//
// A table that would break the limits is refused, or changed by an explicit policy whose effect
// is recorded with the table (TableBuild). The check here is the planner's, made early; the
// firmware makes its own (proto::check_table) and has the last word. The two follow the same rules in
// the same integer arithmetic, and tests/rig/test_trial_table.cpp holds them to the same verdict
// on adversarial tables.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "evolve/individual.hpp"
#include "evolve/pattern.hpp"

namespace orni::evolve {

// One servo channel's limits, as the rig's firmware holds them (the same fields as
// proto::ChannelLimits; evolve does not see the firmware).
struct ServoLimits {
  std::int32_t min_pulse_us = 0;
  std::int32_t max_pulse_us = 0;
  std::int32_t rest_pulse_us = 0;
  std::int32_t max_speed_us_per_s = 0;  // slew limit
  friend bool operator==(const ServoLimits&, const ServoLimits&) = default;
};
using ServoLimitSet = std::array<ServoLimits, kChannels>;

// One period of pulses, sample-major: table[i][servo channel].
using ServoTable = std::vector<std::array<std::uint16_t, kChannels>>;

// The firmware's table size (proto::kMaxTableSamples; rig/trial_table.cpp checks they agree).
inline constexpr std::size_t kMaxServoTableSamples = 512;

// Pattern channel c drives servo channel `servo[c]`, `sign[c]` (+1 or -1) times
// `us_per_unit[c]` µs per channel unit (rad or m), added to the servo's rest pulse.
struct ChannelMap {
  std::array<int, kChannels> servo = {0, 1, 2};
  std::array<int, kChannels> sign = {1, 1, 1};
  std::array<double, kChannels> us_per_unit = {0, 0, 0};
  friend bool operator==(const ChannelMap&, const ChannelMap&) = default;
};

// The default map for an actuation, matching the simulated rig's servos (direct, angles: 0.1 deg
// per µs; cable, lengths: 60 µm per µs). A real rig sets its own.
ChannelMap default_channel_map(bool direct_actuation);

// Throws std::invalid_argument naming what is wrong: a servo index outside 0..2 or used twice, a
// sign other than +-1, a scale that is not finite and positive.
void check_channel_map(const ChannelMap& map);

enum class TablePolicy {
  refuse,  // any sample outside [min, max] or any step over the slew limit: no trial
  clamp,   // positions clipped to [min, max], then every step (and the wrap) rate-limited
  scale,   // the whole motion scaled about rest by the largest factor <= 1 that fits
};
std::string_view to_string(TablePolicy p);
TablePolicy table_policy_from_string(std::string_view s);  // throws std::invalid_argument

struct TableBuild {
  ServoTable table;                  // what would be played (empty when refused)
  std::uint16_t sample_tick_us = 0;  // time between samples, a multiple of the firmware tick
  double period_s = 0;               // as played: samples * sample_tick_us
  double pattern_period_s = 0;       // the genome's own period
  bool refused = false;
  std::string reason;                // refused: why; otherwise what the policy changed ("" none)
  double scale = 1.0;                // scale policy: the factor applied
  int clamped_samples = 0;           // clamp policy: samples changed
};

// The planner's verdict on a table, in the firmware's terms: which rule broke, where.
struct TableCheck {
  enum class Rule { ok, size, outside_limits, slew };
  Rule rule = Rule::ok;
  int channel = -1;
  std::size_t index = 0;
  bool wrap = false;  // slew: the offending step is the wrap, last sample to first
};
TableCheck check_servo_table(const ServoTable& table, const ServoLimitSet& limits,
                             std::uint32_t sample_tick_us);
// The same, as a sentence: "" when it passes, else e.g. "channel 1 sample 12 at 1950 us is
// outside 1130..1870 us".
std::string describe(const TableCheck& check, const ServoTable& table, const ServoLimitSet& limits,
                     std::uint32_t sample_tick_us);

// Builds the table of one period. `limits` are the rig's channel limits, `tick_us` the firmware
// tick. The period is sampled with the fewest ticks per sample that keep the table within 512
// samples. Never throws for a bad genome: a pattern that cannot be played is refused with a
// reason.
TableBuild build_servo_table(const Pattern& pattern, const ChannelMap& map,
                             const ServoLimitSet& limits, std::uint32_t tick_us,
                             TablePolicy policy);

// The genome of the motion an evaluation played: its `table_scale` metric (the scale policy's
// factor, recorded by the simulator and the rig alike) applied with scaled_genome; the genome
// itself when none was recorded or it is 1. Seeding a stand from a run made under the scale
// policy seeds these: each plays whole, unscaled, under the limits that run was made under.
Genome played_genome(PatternKind kind, const Individual& ind);

}  // namespace orni::evolve

