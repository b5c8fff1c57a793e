// The rig's side of the one genome -> servo table function (evolve/servo_table.hpp): the same
// build with the firmware's limits, and the firmware's own check (proto::check_table), which has the
// last word. A table the planner passes and the firmware would refuse (or the other way round)
// is refused here with the firmware's reason: the two are held to the same verdict by
// tests/rig/test_trial_table.cpp, so this is a guard, not a path.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "evolve/servo_table.hpp"
#include "protocols/contract.hpp"
#include "rig/session.hpp"

namespace orni::rig {

using evolve::ChannelMap;
using evolve::default_channel_map;
using evolve::table_policy_from_string;
using evolve::TableBuild;
using evolve::TablePolicy;
using evolve::to_string;

// The firmware's channel limits as the planner's, and back.
evolve::ServoLimitSet servo_limits(const std::array<proto::ChannelLimits, 3>& limits);

// Builds the table of one period (evolve::build_servo_table) and checks it as the firmware will.
// `limits` are the rig's (the file's) channel limits, `tick_us` the firmware tick. Never throws
// for a bad genome: a pattern that cannot be played is refused with a reason.
TableBuild build_table(const evolve::Pattern& pattern, const ChannelMap& map,
                       const std::array<proto::ChannelLimits, 3>& limits, std::uint32_t tick_us,
                       TablePolicy policy);

// The firmware's check of a table against limits, as a sentence: "" when it passes, else e.g.
// "channel 1 sample 12 at 1950 us is outside 1130..1870 us".
std::string check_table_against(const Table& table, const std::array<proto::ChannelLimits, 3>& limits,
                                std::uint32_t sample_tick_us);

// What a stand's limits and policy make of genomes seeded from a run: how many play whole, how
// many the policy scaled (and how far) or clamped, and how many it refuses (the first reason).
// A seeding from a simulation run made under the same limits and policy plays every seed whole.
struct SeedFit {
  int whole = 0, scaled = 0, clamped = 0, refused = 0;
  double min_scale = 1.0;
  std::string first_refusal;
  // One line, e.g. "8 seeds: 3 play whole, 5 scaled by the scale policy (down to x0.42)".
  std::string describe(TablePolicy policy) const;
};
SeedFit fit_seeds(const std::vector<evolve::Genome>& seeds, evolve::PatternKind kind,
                  const evolve::PatternRanges& ranges, const ChannelMap& map,
                  const std::array<proto::ChannelLimits, 3>& limits, std::uint32_t tick_us,
                  TablePolicy policy);

}  // namespace orni::rig
