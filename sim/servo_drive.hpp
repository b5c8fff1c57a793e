// The stand's way of moving the wings, in the simulator (model.drive=servo-table): the genome's
// servo table (evolve::build_servo_table, the same call, map, limits and tick as the rig's), the
// rig firmware's player of that table, and a hobby servo per channel between the pulse and the
// actuator. The simulated rig moves its plant through the same servo model (rig/sim_rig.cpp).
#pragma once

#include <array>
#include <cstdint>
#include <limits>

#include "evolve/pattern.hpp"
#include "evolve/servo_table.hpp"
#include "sim/model.hpp"

namespace orni::sim {

using evolve::ChannelValues;

// The channel map of a drive: its us_per_unit on every channel, or the actuation's default.
evolve::ChannelMap drive_channel_map(const ModelSpec& model);

// The genome's table as the rig would be sent it, under the drive's limits and policy.
evolve::TableBuild drive_table(const ModelSpec& model, const evolve::Pattern& pattern);

// The rig firmware's table player, in the firmware's own integer arithmetic (firmware/core.cpp:
// Core::advance_player, player_targets, drive_outputs). Each firmware tick j of a run, the sample
// playing is k = floor(j * tick / sample_tick) (mod the table's length); its offset from rest is
// scaled by the ramp amplitude (from 0 over the ramp-in cycles, to 0 over the ramp-out cycles,
// truncated toward rest); the output moves toward that target by at most the channel's slew
// limit per tick, inside [min, max]. After the last sample the target is rest. The run starts
// with the servos at rest. tests/rig/test_servo_drive.cpp holds it to fw::Core's pulses, tick for
// tick.
class TablePlayer {
 public:
  static constexpr int kForever = -1;  // cycles: steady for ever (free flight), no ramp-out
  TablePlayer(const evolve::ServoTable& table, std::uint16_t sample_tick_us,
              const evolve::ServoLimitSet& limits, std::uint32_t tick_us, int ramp_in_cycles,
              int cycles, int ramp_out_cycles);

  // One firmware tick: the pulses the servos get until the next tick.
  const std::array<std::uint16_t, evolve::kChannels>& tick();
  bool done() const { return k_ >= end_; }  // the run has ended (the target is rest)
  long ticks() const { return ticks_; }
  std::uint32_t sample() const { return k_; }  // samples played since the run started
  std::uint32_t samples_per_cycle() const { return n_; }

 private:
  void targets();

  const evolve::ServoTable& table_;
  evolve::ServoLimitSet limits_;
  std::uint32_t tick_us_;
  std::uint32_t sample_tick_us_;
  std::uint32_t n_;
  std::uint32_t ramp_in_end_, ramp_out_begin_, end_;
  std::uint32_t k_ = 0;
  std::uint32_t acc_us_ = 0;
  long ticks_ = 0;
  std::array<std::int64_t, evolve::kChannels> target_ps_{}, out_ps_{};
  std::array<std::uint16_t, evolve::kChannels> out_us_{};
};

// A genome's table played from the start of a flight for as long as it lasts (no ramps: the
// table starts at rest and the output is slew-limited), each plant channel following its servo.
// Not copyable or movable: the player refers to the table it owns.
class ServoFollower {
 public:
  ServoFollower(const ModelSpec& model, evolve::TableBuild table, int cycles, int ramp_in = 0,
                int ramp_out = 0);
  ServoFollower(const ServoFollower&) = delete;
  ServoFollower& operator=(const ServoFollower&) = delete;

  // The plant channel velocities for a step of dt_s starting at t_s with the actuators at
  // `position` (channel units) moving at `rate` (per s). As on the simulated rig, the servos get
  // a tick's pulses from the next tick on: during [j tick, (j + 1) tick) they follow what the
  // firmware computed at tick j - 1 (rest before the first).
  ChannelValues velocity(double t_s, const ChannelValues& position, const ChannelValues& rate,
                         double dt_s);
  // One firmware tick: the player's next pulses, which the servos follow from now on.
  const std::array<std::uint16_t, evolve::kChannels>& advance();
  // The plant channel velocities toward the pulses the servos have now.
  ChannelValues velocity(const ChannelValues& position, const ChannelValues& rate,
                         double dt_s) const;
  const evolve::TableBuild& table() const { return build_; }
  const TablePlayer& player() const { return player_; }
  const std::array<std::uint16_t, evolve::kChannels>& pulses() const { return pulses_; }

 private:
  ServoSpec servo_;
  evolve::ChannelMap map_;
  evolve::ServoLimitSet limits_;
  std::uint32_t tick_us_;
  evolve::TableBuild build_;
  TablePlayer player_;
  std::array<std::uint16_t, evolve::kChannels> pulses_{};
};

// A servo's horn rate for the next plant step of dt_s, in us of pulse per s: from `rate_us`
// (the horn's rate now) toward goal_us (the pulse clamped to the end stops) from position_us. The
// rate it wants is (goal - position) / tau_s, no more than the top speed, and no more than the
// speed from which it can still brake to a stop at the goal in whole steps,
// sqrt(h^2 + 2 a |goal - position|) - h with h = a dt / 2 (sqrt(2 a e) as dt -> 0); the
// rate it gets is within a dt_s of that at the servo's acceleration a. With no pulse (limp) the
// horn coasts down to rest at that acceleration.
double servo_rate_us(const ServoSpec& servo, double goal_us, double position_us, double rate_us,
                     double dt_s);
double servo_limp_rate_us(const ServoSpec& servo, double rate_us, double dt_s);

// The plant channel velocity (channel unit per s) of a servo following `pulse_us` from its horn
// at `position` (channel units) moving at `rate` (channel units per s), whose pulse maps to the
// channel as position = (pulse - rest) / us_per_unit (signed: the channel map's sign), for a plant
// step of dt_s (servo_rate_us).
double servo_velocity(const ServoSpec& servo, double pulse_us, double rest_us, double us_per_unit,
                      double position, double rate, double dt_s);

}  // namespace orni::sim
