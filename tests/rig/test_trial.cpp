// The trial protocol against the simulated rig (real firmware core) in lockstep with the host
// (tests/rig/lockstep_rig.hpp): a scored trial's windows and figures, and every way a trial must
// not be trusted: refused tables, a stuck load cell, tare drift, over-force, a dead load cell, a
// cut link.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <string>

#include "evolve/pattern.hpp"
#include "rig/trial.hpp"
#include "tests/rig/lockstep_host.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

using namespace std::chrono_literals;
using test::LockstepRig;

std::array<proto::ChannelLimits, 3> limits_of(const proto::Config& c) {
  return {c.channel[0], c.channel[1], c.channel[2]};
}

// A 5 Hz flap of +-60 us (6 deg) on channel 0: inside every limit (peak 1885 us/s).
TableBuild small_flap(const std::array<proto::ChannelLimits, 3>& lim, double amp_us = 60) {
  TableBuild b;
  b.sample_tick_us = 1000;
  for (int k = 0; k < 200; ++k) {
    const double a = std::sin(2 * M_PI * k / 200.0);
    b.table.push_back({static_cast<std::uint16_t>(std::lround(1500 + amp_us * a)), 1500, 1500});
  }
  b.period_s = 0.2;
  b.pattern_period_s = 0.2;
  EXPECT_EQ(check_table_against(b.table, lim, 1000), "");
  return b;
}

struct Ready {
  explicit Ready(SimRigConfig c, proto::Config f) : rig(std::move(c)), cfg(f) {
    rig.session().connect();
    rig.session().configure(cfg);
    rig.session().tare(100);
  }
  LockstepRig rig;
  proto::Config cfg;
};

SimRigConfig sim_cfg() { return default_sim_rig("direct-sine"); }  // noise 3 counts

TEST(Trial, AScoredTrialMeasuresWholeCyclesAfterTheSettle) {
  const SimRigConfig c = sim_cfg();
  Ready r(c, test::LockstepHost::config_for(c));
  const auto lim = limits_of(r.cfg);
  TrialSpec spec;
  const TrialResult t = run_trial(r.rig.session(), small_flap(lim), spec, 1000, lim, false);
  ASSERT_EQ(t.outcome, TrialOutcome::scored) << t.reason;
  EXPECT_EQ(t.samples_measured, 3u * 200u);
  EXPECT_EQ(t.samples_lost, 0u);
  EXPECT_EQ(t.cycle_mean_z_N.size(), 3u);
  EXPECT_NEAR(t.baseline_N[2], 0, 0.02);  // tared at the start
  EXPECT_TRUE(std::isfinite(t.fitness_N));
  EXPECT_DOUBLE_EQ(t.fitness_N, t.mean_force_N[2]);  // no lateral penalty by default
  EXPECT_GE(std::abs(t.peak_force_N[2]), std::abs(t.mean_force_N[2]));
  // The whole trial was captured: ramp-in + 4 cycles + ramp-out at least.
  EXPECT_GE(t.samples.size(), 6u * 200u);
  EXPECT_GT(t.duty, 0.0);
  EXPECT_LE(t.duty, 1.0);
  EXPECT_EQ(r.rig.session().status().state, proto::State::idle);
  // The measured servo positions are in the record (every 10th sample carries them): in the
  // measured window they follow the commanded pulse within the servo's lag, and the record
  // keeps them through the journal's binary form.
  EXPECT_EQ(t.measured_end - t.measured_begin, 3 * 200) << t.measured_begin;
  std::size_t with_feedback = 0;
  for (const RigSample& x : t.samples) {
    if (x.measured_us[0] == 0 || x.index < t.measured_begin || x.index >= t.measured_end) continue;
    ++with_feedback;
    EXPECT_NEAR(x.measured_us[0], x.commanded_us[0], 40) << x.index;
  }
  EXPECT_GE(with_feedback, 3u * 200u / 10u - 2u);
  const auto back = decode_samples(encode_samples(t.samples));
  ASSERT_EQ(back.size(), t.samples.size());
  EXPECT_EQ(back[100].measured_us, t.samples[100].measured_us);
  // Flapping harder moves more air: the swing of the vertical force grows with the amplitude.
  const TrialResult big = run_trial(r.rig.session(), small_flap(lim, 150), spec, 1000, lim, false);
  ASSERT_EQ(big.outcome, TrialOutcome::scored) << big.reason;
  EXPECT_GT(std::abs(big.peak_force_N[2]), std::abs(t.peak_force_N[2]));
}

// A table built at 2 ms a sample plays at 2 ms a sample: the period the rig plays is the
// pattern's (Session::upload used to send the rig's own 1 ms tick, so such a table ran twice
// too fast). Counted on the commanded pulses: three downward crossings of rest (mid-cycle) in
// the three measured cycles, not six.
TEST(Trial, ATableIsPlayedAtItsOwnSamplePeriod) {
  const SimRigConfig c = sim_cfg();
  Ready r(c, test::LockstepHost::config_for(c));
  const auto lim = limits_of(r.cfg);
  TableBuild b;
  b.sample_tick_us = 2000;
  for (int k = 0; k < 100; ++k) {
    const double a = std::sin(2 * M_PI * (k + 0.5) / 100.0);
    b.table.push_back({static_cast<std::uint16_t>(std::lround(1500 + 60 * a)), 1500, 1500});
  }
  b.period_s = 0.2;
  b.pattern_period_s = 0.2;
  ASSERT_EQ(check_table_against(b.table, lim, 2000), "");
  const TrialResult t = run_trial(r.rig.session(), b, TrialSpec{}, 1000, lim, false);
  ASSERT_EQ(t.outcome, TrialOutcome::scored) << t.reason;
  EXPECT_EQ(t.samples_measured, 3u * 200u);
  std::int64_t steady = -1;
  for (const RigEvent& e : t.events) {
    if (e.code == proto::EventCode::phase && e.arg == 1) {
      steady = e.sample_index;
      break;
    }
  }
  ASSERT_GE(steady, 0);
  const std::uint32_t begin = static_cast<std::uint32_t>(steady + 1) + 200;  // after the settle
  int down = 0;
  std::uint16_t prev = 0;
  for (const RigSample& x : t.samples) {
    if (x.index < begin || x.index >= begin + 600 || x.commanded_us[0] == 0) continue;
    if (prev != 0 && prev >= 1500 && x.commanded_us[0] < 1500) ++down;
    prev = x.commanded_us[0];
  }
  EXPECT_EQ(down, 3);
}

TEST(Trial, ARefusedTableNeverReachesTheRig) {
  const SimRigConfig c = sim_cfg();
  Ready r(c, test::LockstepHost::config_for(c));
  TableBuild b;
  b.refused = true;
  b.reason = "channel 0 sample 3 at 2400 us is outside 1000..2000 us";
  const std::uint64_t before = r.rig.sim().stats().frames_in;
  const TrialResult t = run_trial(r.rig.session(), b, TrialSpec{}, 1000, limits_of(r.cfg), false);
  EXPECT_EQ(t.outcome, TrialOutcome::refused);
  EXPECT_EQ(t.reason, b.reason);
  // Nothing went to the rig: the trial returned at once, no time passed.
  EXPECT_EQ(r.rig.sim().stats().frames_in - before, 0u);
  EXPECT_FALSE(r.rig.sim().core().table_valid());
}

// One small-flap trial on a fresh simulated rig whose faults are set by `faults`.
template <class F>
TrialResult flap_trial_with(F faults) {
  SimRigConfig c = sim_cfg();
  faults(c.faults);
  Ready r(c, test::LockstepHost::config_for(c));
  const auto lim = limits_of(r.cfg);
  return run_trial(r.rig.session(), small_flap(lim), TrialSpec{}, 1000, lim, false);
}

TEST(Trial, AStuckLoadCellPausesTheRun) {
  const TrialResult t = flap_trial_with([](FaultPlan& f) { f.stuck_loadcell_at_s = 0.0; });
  EXPECT_EQ(t.outcome, TrialOutcome::aborted);
  EXPECT_TRUE(t.pause_run);
  EXPECT_NE(t.reason.find("the load cell is stuck"), std::string::npos) << t.reason;
}

// The campaign's counterexample: a cell stuck in the middle of a trial was scored (-0.451 N
// where the genome measures 0.051 N), and only the next trial's baseline noticed. Stuck 0.7 s
// into the run (ramp-in 0.2 s, settle 0.2 s: 0.3 s into the 0.6 s measured window), and stuck
// 0.99 s in (the last ten measured samples, and on into the ramp-out): aborted, never scored.
TEST(Trial, ALoadCellStuckInTheMeasuredWindowIsNeverScored) {
  for (double at : {0.7, 0.99}) {
    SCOPED_TRACE(at);
    const TrialResult t =
        flap_trial_with([at](FaultPlan& f) { f.stuck_loadcell_into_run_s = at; });
    EXPECT_EQ(t.outcome, TrialOutcome::aborted);
    EXPECT_TRUE(t.pause_run);
    EXPECT_NE(t.reason.find("the load cell is stuck"), std::string::npos) << t.reason;
    EXPECT_NE(t.reason.find("measured window"), std::string::npos) << t.reason;
  }
  // Stuck only after the measured window (in the ramp-out): the score was taken on a live cell.
  const TrialResult t = flap_trial_with([](FaultPlan& f) { f.stuck_loadcell_into_run_s = 1.05; });
  EXPECT_EQ(t.outcome, TrialOutcome::scored) << t.reason;
}

TEST(Trial, TareDriftPausesTheRun) {
  const SimRigConfig c = sim_cfg();
  Ready r(c, test::LockstepHost::config_for(c));
  r.rig.sim().set_external_load_N(sim::Vec3(0.5, 0, 0));  // something leans on the stand
  const auto lim = limits_of(r.cfg);
  const TrialResult t = run_trial(r.rig.session(), small_flap(lim), TrialSpec{}, 1000, lim, false);
  EXPECT_EQ(t.outcome, TrialOutcome::aborted);
  EXPECT_TRUE(t.pause_run);
  EXPECT_NE(t.reason.find("on x at rest, beyond the 0.250 N tare bound"), std::string::npos)
      << t.reason;
}

TEST(Trial, OverForceAbortsWithTheFaultAndPausesTheRun) {
  SimRigConfig c = sim_cfg();
  c.servo[0].stop_hi_us = 1540;  // the flap hits a stop and pushes on z
  proto::Config f = test::LockstepHost::config_for(c);
  f.force_limit_mN[2] = 1500;
  Ready r(c, f);
  const auto lim = limits_of(r.cfg);
  const TrialResult t = run_trial(r.rig.session(), small_flap(lim), TrialSpec{}, 1000, lim, false);
  EXPECT_EQ(t.outcome, TrialOutcome::aborted);
  EXPECT_EQ(t.fault, proto::FaultCode::over_force);
  EXPECT_TRUE(t.pause_run);
  EXPECT_NE(t.reason.find("rig fault over_force on axis z"), std::string::npos) << t.reason;
}

TEST(Trial, ADeadLoadCellAbortsWithoutPausing) {
  // Dead from 1.5 s of rig time: after the set-up, inside the trial. The firmware trips
  // stale_loadcell and parks; a transient fault: the trial is run again, the run goes on.
  SimRigConfig c = sim_cfg();
  c.faults.dead_loadcell_at_s = 1.5;
  Ready r(c, test::LockstepHost::config_for(c));
  const auto lim = limits_of(r.cfg);
  const TrialResult t = run_trial(r.rig.session(), small_flap(lim), TrialSpec{}, 1000, lim, false);
  EXPECT_EQ(t.outcome, TrialOutcome::aborted);
  EXPECT_FALSE(t.pause_run);
  EXPECT_EQ(t.fault, proto::FaultCode::stale_loadcell);
  EXPECT_EQ(t.reason, "rig fault stale_loadcell");
}

TEST(Trial, ACutLinkAbortsAndSaysSo) {
  SimRigConfig c = sim_cfg();
  c.faults.cut_link_at_s = 0.9;  // set-up takes about 0.3 s of rig time, the trial 1.3 s
  Ready r(c, test::LockstepHost::config_for(c));
  const auto lim = limits_of(r.cfg);
  const TrialResult t = run_trial(r.rig.session(), small_flap(lim), TrialSpec{}, 1000, lim, false);
  EXPECT_EQ(t.outcome, TrialOutcome::aborted);
  EXPECT_TRUE(t.link_lost) << t.reason;
}

TEST(TrialBlobs, SamplesRoundTripWithGoldenBytes) {
  RigSample s;
  s.index = 0x01020304;
  s.seq = 0xABCD;
  s.force_mN = {-2, 300, -32768};
  s.commanded_us = {1500, 0, 2000};
  s.measured_us = {1498, 0, 65535};
  const std::string b = encode_samples({s});
  EXPECT_EQ(b, std::string("\x04\x03\x02\x01\xCD\xAB\xFE\xFF\x2C\x01\x00\x80\xDC\x05\x00\x00\xD0\x07"
                           "\xDA\x05\x00\x00\xFF\xFF", 24));
  const auto back = decode_samples(b);
  ASSERT_EQ(back.size(), 1u);
  EXPECT_EQ(back[0].index, s.index);
  EXPECT_EQ(back[0].force_mN, s.force_mN);
  EXPECT_EQ(back[0].commanded_us, s.commanded_us);
  EXPECT_EQ(back[0].measured_us, s.measured_us);
  // A schema-2 blob of 18-byte records is not whole records: refused, never misread.
  EXPECT_THROW(decode_samples(b.substr(0, 18)), std::invalid_argument);
  EXPECT_EQ(encode_table({{1500, 1, 65535}}), std::string("\xDC\x05\x01\x00\xFF\xFF", 6));
}

// Each sample's phase from the trial's phase events (sample_index: the last sample before it).
TEST(TrialBlobs, SamplePhasesFollowThePhaseEventsAndTheMeasuredWindow) {
  std::vector<RigEvent> ev;
  for (auto [arg, at] : {std::pair{0, 4}, {1, 9}, {2, 29}, {3, 34}}) {
    RigEvent e;
    e.code = proto::EventCode::phase;
    e.arg = static_cast<std::uint8_t>(arg);
    e.sample_index = at;
    ev.push_back(e);
  }
  RigEvent other;  // not a phase: ignored
  other.code = proto::EventCode::state_changed;
  other.sample_index = 1;
  ev.insert(ev.begin(), other);
  const auto phase = [&](std::uint32_t i) {
    RigSample x;
    x.index = i;
    return std::string(sample_phase(x, ev, 15, 25));
  };
  EXPECT_EQ(phase(0), "armed");
  EXPECT_EQ(phase(4), "armed");
  EXPECT_EQ(phase(5), "ramp-in");
  EXPECT_EQ(phase(10), "settle");
  EXPECT_EQ(phase(14), "settle");
  EXPECT_EQ(phase(15), "measured");
  EXPECT_EQ(phase(24), "measured");
  EXPECT_EQ(phase(25), "steady");
  EXPECT_EQ(phase(30), "ramp-out");
  EXPECT_EQ(phase(35), "done");
}

// ---- score_trial: the scoring alone, on samples written by hand ------------------------------

// 1 kHz, a 4 ms period (4 samples a cycle), 1 settle and 2 measured cycles; the steady phase
// starts after sample 9, so the measured window is [14, 22). Baseline (0, 0, 0.5) N. In the
// window x = 0.3 N and y = -0.4 N throughout (lateral 0.5 N), z = 1.5, 2.5, 1.5, 2.5 N in cycle 1
// and 2.5, 3.5, 2.5, 3.5 N in cycle 2, i.e. 1, 2, 1, 2 and 2, 3, 2, 3 N from the baseline:
// cycle means 1.5 and 2.5 N, mean 2 N, spread sqrt(0.5) N, peak 3 N at sample 19. Outside the
// window z counts up, so no two neighbours are equal. Channel 0 moves 10 us a sample against a
// 20000 us/s slew limit (20 us a sample): duty 0.5; channel 1 never moves, channel 2 has no
// servo frames.
struct HandTrial {
  TrialResult r;
  TrialSpec spec;
  std::array<proto::ChannelLimits, 3> limits{};
  HandTrial() {
    spec.settle_cycles = 1;
    spec.measure_cycles = 2;
    spec.lateral_penalty = 0.5;
    spec.stuck_samples = 5;
    r.baseline_N = {0, 0, 0.5};
    for (auto& l : limits) l.max_speed_us_per_s = 20000;
    RigEvent steady;
    steady.code = proto::EventCode::phase;
    steady.arg = 1;
    steady.sample_index = 9;
    r.events.push_back(steady);
    static constexpr std::int16_t kZ[8] = {1500, 2500, 1500, 2500, 2500, 3500, 2500, 3500};
    for (std::uint32_t i = 0; i < 30; ++i) {
      RigSample x;
      x.index = i;
      x.seq = static_cast<std::uint16_t>(i);
      const bool in = i >= 14 && i < 22;
      x.force_mN = {static_cast<std::int16_t>(in ? 300 : 0), static_cast<std::int16_t>(in ? -400 : 0),
                    static_cast<std::int16_t>(in ? kZ[i - 14] : 100 + 7 * i)};
      x.commanded_us = {static_cast<std::uint16_t>(1500 + 10 * i), 1500, 0};
      r.samples.push_back(x);
    }
  }
};

TEST(ScoreTrial, FiguresFromHandWrittenSamples) {
  HandTrial t;
  const auto why = score_trial(t.r, t.spec, 0.004, 1000, t.limits);
  ASSERT_FALSE(why.has_value()) << *why;
  EXPECT_EQ(t.r.measured_begin, 14);
  EXPECT_EQ(t.r.measured_end, 22);
  EXPECT_EQ(t.r.samples_measured, 8u);
  EXPECT_NEAR(t.r.mean_force_N[0], 0.3, 1e-12);
  EXPECT_NEAR(t.r.mean_force_N[1], -0.4, 1e-12);
  EXPECT_NEAR(t.r.mean_force_N[2], 2.0, 1e-12);
  EXPECT_NEAR(t.r.peak_force_N[0], 0.3, 1e-12);
  EXPECT_NEAR(t.r.peak_force_N[1], -0.4, 1e-12);
  EXPECT_NEAR(t.r.peak_force_N[2], 3.0, 1e-12);
  ASSERT_EQ(t.r.cycle_mean_z_N.size(), 2u);
  EXPECT_NEAR(t.r.cycle_mean_z_N[0], 1.5, 1e-12);
  EXPECT_NEAR(t.r.cycle_mean_z_N[1], 2.5, 1e-12);
  EXPECT_NEAR(t.r.spread_z_N, std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(t.r.lateral_N, 0.5, 1e-12);
  EXPECT_NEAR(t.r.fitness_N, 2.0 - 0.5 * 0.5, 1e-12);
  EXPECT_NEAR(t.r.duty, 0.5, 1e-12);
  EXPECT_FALSE(t.r.pause_run);
}

TEST(ScoreTrial, NoSteadyPhaseIsNotScored) {
  HandTrial t;
  t.r.events.clear();
  EXPECT_EQ(score_trial(t.r, t.spec, 0.004, 1000, t.limits),
            std::optional<std::string>("no steady phase seen in the events"));
}

TEST(ScoreTrial, APeriodOfNoWholeSamplesIsNotScored) {
  HandTrial t;
  EXPECT_EQ(score_trial(t.r, t.spec, 0.0045, 1000, t.limits),
            std::optional<std::string>("the table period is not a whole number of samples"));
}

TEST(ScoreTrial, ARunOfIdenticalSamplesFromTheWindowPausesTheRun) {
  HandTrial t;
  // Samples 20..24 identical: a run of 5 that starts in the window (at 6 ms) and leaves it.
  for (std::uint32_t i = 20; i < 25; ++i) t.r.samples[i].force_mN = {1, 2, 3};
  EXPECT_EQ(score_trial(t.r, t.spec, 0.004, 1000, t.limits),
            std::optional<std::string>("the load cell is stuck: 5 identical samples from 0.006 s "
                                       "into the measured window; the trial is not scored"));
  EXPECT_TRUE(t.r.pause_run);
}

TEST(ScoreTrial, ARunThatStartsAfterTheWindowDoesNotCount) {
  HandTrial t;
  for (std::uint32_t i = 22; i < 29; ++i) t.r.samples[i].force_mN = {1, 2, 3};
  EXPECT_FALSE(score_trial(t.r, t.spec, 0.004, 1000, t.limits).has_value());
  EXPECT_FALSE(t.r.pause_run);
}

TEST(ScoreTrial, OneMeasuredSampleLostInEightIsTooMany) {
  HandTrial t;  // 1 of 8 is 12.5 %, over the 5 % allowed
  t.r.samples.erase(t.r.samples.begin() + 16);
  EXPECT_EQ(score_trial(t.r, t.spec, 0.004, 1000, t.limits),
            std::optional<std::string>("1 of 8 measured samples lost"));
}

}  // namespace
}  // namespace orni::rig
