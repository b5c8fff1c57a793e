// The journey of issue 14, in-process and in lockstep: calibrate the simulated rig of a preset,
// evolve in simulation under the limits found (drive=servo-table, scored on the simulated stand
// with the trial protocol's cycles, the scale policy: almost no random cable-Bezier genome fits
// the calibrated travel whole), then seed the stand with the champions as they were played
// (evolve::played_genome). By construction every seeded genome plays whole under the refuse
// policy (no refusal, no scaling, no pause), and where the simulated rig's plant is the
// simulator's model each measured force is its prediction, within the load cell's noise (the
// issue asks for 10 % or 0.05 N).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "evolve/run.hpp"
#include "evolve/servo_table.hpp"
#include "rig/calibrate.hpp"
#include "rig/rig_evaluator.hpp"
#include "rig/sim_rig.hpp"
#include "sim/evaluate.hpp"
#include "sim/presets.hpp"
#include "sim/servo_drive.hpp"
#include "sim/sim_evaluator.hpp"
#include "sim/stand.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

namespace fs = std::filesystem;
constexpr double kSpeed = 4.0;

class SimToStand : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("orni_sim_to_stand_" + GetParam());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::unique_ptr<drivers::Link> open_rig() { return rig_.open(cfg_); }

  fs::path dir_;
  SimRigConfig cfg_;
  test::ReopeningRig rig_{kSpeed};
};

TEST_P(SimToStand, CalibrateEvolveUnderTheLimitsAndSeedTheStandWhole) {
  const std::string name = GetParam();
  cfg_ = default_sim_rig(name);
  // 1. Calibrate the stand's servos.
  Limits lim;
  {
    test::LockstepRig r(cfg_);
    r.session().connect();
    lim = calibrate_servos(r.session(), CalibrationPlan{});
  }
  // 2. Evolve in simulation under them, scored as the stand scores (orni evolve --limits F
  //    --set flight.score=stand).
  const TrialSpec trial;
  std::array<proto::ChannelLimits, 3> ch{};
  for (std::size_t c = 0; c < 3; ++c) ch[c] = lim.channel[c].limits;
  sim::Preset p = sim::preset(name);
  // The simulation under the scale policy; the stand under refuse (what a seed that does not
  // play whole would meet), to predict with the policy the stand applies.
  const sim::StandSetup evolve_st =
      sim::stand_setup(p.model, p.flight, servo_limits(ch), static_cast<int>(lim.tick_us),
                       evolve::TablePolicy::scale, trial.ramp_in_cycles, trial.settle_cycles,
                       trial.measure_cycles, trial.ramp_out_cycles);
  const sim::StandSetup st =
      sim::stand_setup(p.model, p.flight, servo_limits(ch), static_cast<int>(lim.tick_us),
                       evolve::TablePolicy::refuse, trial.ramp_in_cycles, trial.settle_cycles,
                       trial.measure_cycles, trial.ramp_out_cycles);
  p.model = evolve_st.model;
  p.flight = evolve_st.flight;
  p.flight.stand.force_limit_N = default_trial_base().force_limit_mN[2] / 1000.0;
  evolve::Journal sj = evolve::Journal::create((dir_ / "sim.db").string(), {}, 3);
  sim::SimEvaluator sev(p, 1);
  evolve::RunSettings rs;
  rs.ga.population = 40;
  rs.generations = 3;
  rs.seed = 3;
  rs.batch_size = 4;
  std::atomic<bool> stop{false};
  ASSERT_EQ(evolve::run_evolution(sj, sev, rs, nullptr, stop), evolve::RunStatus::finished);
  std::vector<evolve::Individual> last = sj.generation(rs.generations - 1);
  std::sort(last.begin(), last.end(), evolve::ranks_before);
  std::vector<evolve::Genome> seeds;
  for (const auto& ind : last) {
    if (ind.result && ind.result->ok && seeds.size() < 4) {
      seeds.push_back(evolve::played_genome(p.pattern, ind));
    }
  }
  ASSERT_EQ(seeds.size(), 4u);

  // 3. Seed the stand with the champions: each is played whole and measured.
  RigEvaluatorConfig c;
  c.link_spec = "loopback";
  c.open_link = [this] { return open_rig(); };
  c.pattern = p.pattern;
  c.ranges = p.ranges;
  c.map = default_channel_map(p.model.actuation == sim::Actuation::direct);
  c.limits = lim;
  c.limits_path = "limits.toml";
  c.base = default_trial_base();
  c.trial = trial;
  c.session.time_scale = kSpeed;
  c.session.clock = &rig_.clock();
  c.sleep_cooldown = false;
  c.predict_peak_N = [&st](const evolve::Pattern& pattern)
      -> std::optional<std::array<double, 3>> {
    const sim::Evaluation ev = sim::evaluate_on_stand(st.model, st.flight, pattern);
    if (ev.outcome != sim::Outcome::completed) return std::nullopt;
    return ev.metrics.stand_run_peak_force_N;
  };
  evolve::Journal rj = evolve::Journal::create((dir_ / "rig.db").string(), {}, 4);
  std::vector<evolve::Individual> gen0;
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    evolve::Individual ind;
    ind.id = static_cast<std::int64_t>(i);
    ind.slot = static_cast<int>(i);
    ind.genome = seeds[i];
    ind.origin = evolve::Origin::seeded;
    gen0.push_back(ind);
  }
  rj.add_generation(gen0);
  RigEvaluator rev(c, &rj);
  rev.activate();
  // ids 0..3, as journaled; a pause would throw RigPause
  const std::vector<evolve::Result> r = rev.evaluate(evolve::numbered(seeds));
  ASSERT_EQ(r.size(), seeds.size());
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    SCOPED_TRACE("seed " + std::to_string(i));
    ASSERT_TRUE(r[i].ok) << r[i].outcome << ": " << r[i].reason;
    const auto trials = rig::trials(rj, static_cast<std::int64_t>(i));
    ASSERT_EQ(trials.size(), 1u);  // no refusal, no retry
    EXPECT_EQ(trials[0].outcome, TrialOutcome::scored);
    const auto j = nlohmann::json::parse(trials[0].summary_json);
    ASSERT_TRUE(j.contains("table"));
    EXPECT_EQ(j["table"]["scale"].get<double>(), 1.0);  // played whole: not scaled
    EXPECT_EQ(j["table"]["policy_note"].get<std::string>(), "");
    EXPECT_EQ(j["table"]["clamped_samples"].get<int>(), 0);
    // The table the simulator followed is the table uploaded to the rig, byte for byte (the
    // journal keeps the uploaded one; the firmware accepted it against its CRC-32), at the
    // same sample period.
    const evolve::TableBuild followed = sim::drive_table(
        st.model, evolve::Pattern::decode(p.pattern, seeds[i], p.ranges));
    ASSERT_FALSE(followed.refused) << followed.reason;
    EXPECT_EQ(trials[0].table, encode_table(followed.table));
    EXPECT_EQ(j["table"]["sample_tick_us"].get<int>(), followed.sample_tick_us);
    // The prediction: the same genome on the simulated stand (the simulator's plant is the
    // rig's), the same table, cycles and scoring.
    const sim::Evaluation pred = sim::evaluate_on_stand(
        st.model, st.flight, evolve::Pattern::decode(p.pattern, seeds[i], p.ranges));
    ASSERT_EQ(pred.outcome, sim::Outcome::completed) << pred.reason;
    const double measured = j["fitness_N"].get<double>();
    EXPECT_NEAR(measured, pred.fitness, std::max(0.05, 0.1 * std::abs(pred.fitness)));
    // Closer than the issue asks: within one sample's load-cell noise (3 counts at 1000 counts
    // per N: 3 mN). Measured 2026-12-18: direct-sine seeds of 0.54..0.62 N within 0.1 mN, except
    // the two whose tables reach the calibrated upper limit (1875 us on channel 1): 1.2 and
    // 2.4 mN (0.4 %), a steady-state gap that stays without noise and after 5 settle cycles;
    // cable-Bezier seeds of about 1 mN within 1.8 mN.
    const double noise_N = cfg_.loadcell.noise_counts / cfg_.loadcell.counts_per_N[2];
    EXPECT_NEAR(measured, pred.fitness, noise_N);
    EXPECT_NEAR(r[i].fitness, measured, 1e-12);
  }
}

INSTANTIATE_TEST_SUITE_P(Presets, SimToStand, ::testing::Values("direct-sine", "cable-bezier"),
                         [](const ::testing::TestParamInfo<std::string>& p) {
                           std::string n = p.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

}  // namespace
}  // namespace orni::rig
