// The simulator's model of the rig's table player (sim::TablePlayer) against the firmware core
// itself (fw::Core on the test HAL): for the same table, limits and run, the same pulse on every
// channel at every tick, ramps and the return to rest included. And the table the simulator
// follows is byte for byte the table the rig is sent.
#include <gtest/gtest.h>

#include "evolve/pattern.hpp"
#include "rig/trial_table.hpp"
#include "sim/presets.hpp"
#include "sim/servo_drive.hpp"
#include "rig/trial.hpp"
#include "sim/evaluate.hpp"
#include "tests/firmware/harness.hpp"
#include "tests/rig/lockstep_host.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

using fw::test::Rig;

proto::Config config_with(const evolve::ServoLimitSet& limits) {
  proto::Config c = fw::test::standard_config();
  for (std::size_t ch = 0; ch < 3; ++ch) {
    c.channel[ch] = {limits[ch].min_pulse_us, limits[ch].max_pulse_us, limits[ch].rest_pulse_us,
                     limits[ch].max_speed_us_per_s};
  }
  return c;
}

// Plays `build` on the firmware core (ramp in, cycles, ramp out) and on the simulator's player;
// every tick until both are back at rest and a little more, the pulses must be equal.
void expect_same_pulses(const evolve::TableBuild& build, const evolve::ServoLimitSet& limits,
                        int ramp_in, int cycles, int ramp_out) {
  ASSERT_FALSE(build.refused) << build.reason;
  Rig rig;
  const proto::Config config = config_with(limits);
  fw::test::armed(rig, config);
  ASSERT_EQ(rig.upload(build.table, 3, build.sample_tick_us).result,
            static_cast<std::uint8_t>(proto::Reject::ok));
  rig.tick();
  rig.send(fw::test::run_msg(static_cast<std::uint16_t>(cycles), static_cast<std::uint8_t>(ramp_in),
                             static_cast<std::uint8_t>(ramp_out)));
  sim::TablePlayer player(build.table, build.sample_tick_us, limits, 1000, ramp_in, cycles,
                          ramp_out);
  const long run_ticks = static_cast<long>((ramp_in + cycles + ramp_out) * build.table.size()) *
                             build.sample_tick_us / 1000 + 200;
  int moving = 0;
  for (long j = 0; j < run_ticks; ++j) {
    if (j % 50 == 0) rig.heartbeat();
    const std::size_t mark = rig.pulse_mark();
    rig.tick();
    const auto expected = player.tick();
    for (int ch = 0; ch < 3; ++ch) {
      const std::vector<std::uint16_t> got = rig.pulses(ch, mark);
      ASSERT_EQ(got.size(), 1u) << "tick " << j;
      ASSERT_EQ(got[0], expected[static_cast<std::size_t>(ch)]) << "tick " << j << " channel " << ch;
      if (got[0] != limits[static_cast<std::size_t>(ch)].rest_pulse_us) ++moving;
    }
  }
  EXPECT_TRUE(player.done());
  EXPECT_EQ(rig.core().state(), proto::State::armed);
  EXPECT_GT(moving, 100);  // it did move
}

evolve::Genome genome(const sim::Preset& p, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  evolve::Genome g;
  g.genes.resize(evolve::gene_count(p.pattern));
  for (double& x : g.genes) x = u(rng);
  return g;
}

TEST(ServoDrive, PlayerIsTheFirmwaresTickForTickOnASine) {
  sim::Preset p = sim::preset("direct-sine");
  p.model.drive.mode = sim::Drive::servo_table;
  p.model.drive.policy = evolve::TablePolicy::scale;
  const evolve::Pattern pattern = evolve::Pattern::decode(p.pattern, genome(p, 3), p.ranges);
  const evolve::TableBuild b = sim::drive_table(p.model, pattern);
  EXPECT_EQ(b.sample_tick_us, 1000);
  expect_same_pulses(b, p.model.drive.limits, 1, 2, 1);
}

TEST(ServoDrive, PlayerIsTheFirmwaresWithSeveralTicksPerSampleAndUnevenLimits) {
  sim::Preset p = sim::preset("cable-bezier");
  p.model.drive.mode = sim::Drive::servo_table;
  p.model.drive.policy = evolve::TablePolicy::clamp;
  p.model.drive.limits = {{{1130, 1860, 1490, 3700}, {1100, 1900, 1520, 4100},
                           {1210, 1790, 1500, 2900}}};
  p.ranges.period_min_s = 1.2;  // over 512 ticks: 3 ticks per sample
  const evolve::Pattern pattern = evolve::Pattern::decode(p.pattern, genome(p, 11), p.ranges);
  const evolve::TableBuild b = sim::drive_table(p.model, pattern);
  EXPECT_GT(b.sample_tick_us, 1000);
  expect_same_pulses(b, p.model.drive.limits, 2, 1, 3);
}

TEST(ServoDrive, TheSimulatorFollowsTheBytesTheRigIsSent) {
  for (const char* name : {"direct-sine", "cable-sine", "cable-bezier"}) {
    sim::Preset p = sim::preset(name);
    p.model.drive.mode = sim::Drive::servo_table;
    p.model.drive.policy = evolve::TablePolicy::scale;
    const std::array<proto::ChannelLimits, 3> rig_limits = {
        {{1125, 1875, 1500, 4800}, {1125, 1875, 1500, 4800}, {1125, 1875, 1500, 4800}}};
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
      const evolve::Pattern pattern = evolve::Pattern::decode(p.pattern, genome(p, seed), p.ranges);
      const evolve::TableBuild sim_side = sim::drive_table(p.model, pattern);
      const TableBuild rig_side = build_table(
          pattern, default_channel_map(p.model.actuation == sim::Actuation::direct), rig_limits,
          1000, TablePolicy::scale);
      ASSERT_FALSE(rig_side.refused) << name << " " << rig_side.reason;
      EXPECT_EQ(sim_side.table, rig_side.table) << name << " seed " << seed;
      EXPECT_EQ(sim_side.sample_tick_us, rig_side.sample_tick_us);
      EXPECT_EQ(sim_side.scale, rig_side.scale);
    }
  }
}

// The prediction is exact where the plant is: the simulated rig's plant is the simulator's model
// (its default servos are sim::ServoSpec's, its stand the same plant step and height), so a
// trial's measured force is the simulator's score=stand fitness up to the load cell: 3 counts of
// noise (3 mN) per sample, averaged over the measured cycles and the rest reading, and 1 mN of
// quantisation on the wire. 5 mN allows for both; the forces are 0.1 to 2 N.
TEST(ServoDrive, TheSimulatorPredictsTheSimulatedRigsTrialWithinTheLoadCellNoise) {
  for (const char* name : {"direct-sine", "cable-bezier"}) {
    const SimRigConfig c = default_sim_rig(name);
    proto::Config f = test::LockstepHost::config_for(c, 1125, 1875);
    for (auto& ch : f.channel) ch.max_speed_us_per_s = 4800;
    // The servo model's tick ripple (a first-order servo chasing a per-tick staircase) reaches
    // 24 N within a tick on the cable-Bezier stand; this test is about the prediction, so the
    // trip is set above it.
    for (auto& l : f.force_limit_mN) l = 60000;
    test::LockstepRig rig(c);
    rig.session().connect();
    rig.session().configure(f);
    rig.session().tare(100);
    const std::array<proto::ChannelLimits, 3> lim = {f.channel[0], f.channel[1], f.channel[2]};

    sim::Preset p = sim::preset(name);
    p.model.drive.mode = sim::Drive::servo_table;
    p.model.drive.policy = evolve::TablePolicy::scale;
    p.model.drive.limits = servo_limits(lim);
    p.flight.score = sim::Score::stand;
    int scored = 0;
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      const evolve::Pattern pattern = evolve::Pattern::decode(p.pattern, genome(p, seed), p.ranges);
      const TableBuild table =
          build_table(pattern, default_channel_map(p.model.actuation == sim::Actuation::direct),
                      lim, 1000, TablePolicy::scale);
      ASSERT_FALSE(table.refused) << table.reason;
      const TrialResult t = run_trial(rig.session(), table, TrialSpec{}, 1000, lim, false);
      ASSERT_EQ(t.outcome, TrialOutcome::scored) << name << " " << t.reason;
      const sim::Evaluation predicted = sim::evaluate(p.model, p.flight, pattern);
      ASSERT_EQ(predicted.outcome, sim::Outcome::completed) << predicted.reason;
      EXPECT_NEAR(t.fitness_N, predicted.fitness, 0.005) << name << " seed " << seed;
      EXPECT_NEAR(t.peak_force_N[2], predicted.metrics.stand_peak_force_N[2], 0.02)
          << name << " seed " << seed;
      EXPECT_GT(std::abs(t.peak_force_N[2]), 0.05);  // it moved air
      ++scored;
    }
    EXPECT_EQ(scored, 3);
  }
}

}  // namespace
}  // namespace orni::rig
