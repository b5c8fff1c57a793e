// The rig evaluator in-process: the simulated rig in lockstep with the host over the in-process
// loopback (tests/rig/lockstep_rig.hpp), a journal on disk. Repeats averaged, every trial
// journaled before its result, refusals without a trial, and a limits file for another rig
// refused before anything moves.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "evolve/ga.hpp"
#include "rig/rig_evaluator.hpp"
#include "rig/sim_rig.hpp"
#include "tests/rig/lockstep_rig.hpp"

namespace orni::rig {
namespace {

namespace fs = std::filesystem;
constexpr double kSpeed = 4.0;

class RigEvaluatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_rigeval_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  // The evaluator's link: each open a rig (re)started, stepped by the session's clock.
  std::unique_ptr<drivers::Link> open_rig() { return rig_.open(default_sim_rig("direct-sine")); }
  RigEvaluatorConfig config(std::uint32_t rig_id = 1) {
    RigEvaluatorConfig c;
    c.link_spec = "loopback";
    c.open_link = [this] { return open_rig(); };
    c.pattern = evolve::PatternKind::sine;
    c.ranges.amplitude_max = 3;
    c.ranges.freq_min_hz = 4;
    c.ranges.freq_max_hz = 5;
    c.map = default_channel_map(true);
    c.limits.rig_id = rig_id;
    c.limits.tick_us = 1000;
    c.limits.calibrated_utc = "2026-12-14T00:00:00Z";
    for (auto& ch : c.limits.channel) ch.limits = {1150, 1850, 1500, 4800};
    c.limits_path = "test-limits.toml";
    c.base = default_trial_base();
    c.session.time_scale = kSpeed;
    c.session.clock = &rig_.clock();
    c.sleep_cooldown = false;
    return c;
  }
  evolve::Journal journal_with(int n) {
    evolve::Journal j = evolve::Journal::create((dir_ / "run.db").string(), {}, 1);
    evolve::GaConfig ga;
    ga.population = n;
    j.add_generation(evolve::initial_population(ga, 7, 1, 0));
    return j;
  }
  fs::path dir_;
  test::ReopeningRig rig_{kSpeed};
};

TEST_F(RigEvaluatorTest, RepeatsAreAveragedAndEveryTrialIsJournaled) {
  evolve::Journal j = journal_with(10);
  RigEvaluatorConfig c = config();
  c.repeats = 2;
  RigEvaluator ev(c, &j);
  const evolve::Genome g{{-0.5, 0.2, -0.8, -0.3, -1, 0, 0.0}};
  const evolve::Candidate cand{0, g};
  ev.activate();
  const auto r = ev.evaluate(std::span<const evolve::Candidate>(&cand, 1));
  ASSERT_EQ(r.size(), 1u);
  ASSERT_TRUE(r[0].ok) << r[0].reason;
  const auto trials = rig::trials(j, 0);
  ASSERT_EQ(trials.size(), 2u);
  EXPECT_EQ(trials[0].attempt, 1);
  EXPECT_EQ(trials[1].attempt, 2);
  double sum = 0;
  for (const auto& t : trials) {
    EXPECT_EQ(t.outcome, TrialOutcome::scored);
    EXPECT_FALSE(t.table.empty());
    EXPECT_GT(t.samples.size(), 18u * 1000u);  // raw samples of the whole trial
    sum += nlohmann::json::parse(t.summary_json)["fitness_N"].get<double>();
  }
  EXPECT_NEAR(r[0].fitness, sum / 2, 1e-12);
  // Evaluated again (a resume after the results were lost): the journaled trials are used,
  // nothing is measured twice.
  const auto again = ev.evaluate(std::span<const evolve::Candidate>(&cand, 1));
  EXPECT_EQ(rig::trials(j, 0).size(), 2u);
  EXPECT_NEAR(again[0].fitness, r[0].fitness, 1e-12);
}

TEST_F(RigEvaluatorTest, ARefusedTableIsAFailedResultWithoutATrial) {
  evolve::Journal j = journal_with(10);
  RigEvaluatorConfig c = config();
  c.ranges.amplitude_max = 40;  // far beyond the servos
  c.ranges.freq_min_hz = 0.5;
  c.ranges.freq_max_hz = 1;
  RigEvaluator ev(c, &j);
  const evolve::Genome g{{1, 0, 1, 0, 1, 0, -1}};
  const evolve::Candidate cand{1, g};
  ev.activate();  // connected: limits uploaded, no table
  const auto r = ev.evaluate(std::span<const evolve::Candidate>(&cand, 1));
  EXPECT_FALSE(r[0].ok);
  EXPECT_EQ(r[0].outcome, "refused");
  EXPECT_NE(r[0].reason.find("is outside 1150..1850 us"), std::string::npos) << r[0].reason;
  ASSERT_EQ(rig::trials(j, 1).size(), 1u);
  EXPECT_EQ(rig::trials(j, 1)[0].outcome, TrialOutcome::refused);
  EXPECT_EQ(rig_.opened(), 1);
  EXPECT_TRUE(rig_.sim().core().limits_valid());
  EXPECT_FALSE(rig_.sim().core().table_valid());  // nothing was uploaded to the rig
}

TEST_F(RigEvaluatorTest, AGenomePredictedPastTheForceLimitIsRefusedBeforeAnyTrial) {
  evolve::Journal j = journal_with(10);
  RigEvaluatorConfig c = config();  // force limits 20 N per axis
  const evolve::Genome g{{-0.5, 0.2, -0.8, -0.3, -1, 0, 0.0}};  // plays (the test above)
  int predicted = 0;
  c.predict_peak_N = [&](const evolve::Pattern&) -> std::optional<std::array<double, 3>> {
    ++predicted;
    return std::array<double, 3>{0.5, -20.5, 3.0};
  };
  {
    RigEvaluator ev(c, &j);
    const evolve::Candidate cand{1, g};
    ev.activate();
    const auto r = ev.evaluate(std::span<const evolve::Candidate>(&cand, 1));
    EXPECT_FALSE(r[0].ok);
    EXPECT_EQ(r[0].outcome, "refused");
    EXPECT_EQ(r[0].reason, "predicted peak stand force -20.50 N on y is past the rig's force "
                           "limit 20.00 N: the stand would trip");
    ASSERT_EQ(rig::trials(j, 1).size(), 1u);
    EXPECT_EQ(rig::trials(j, 1)[0].outcome, TrialOutcome::refused);
    EXPECT_EQ(rig::trials(j, 1)[0].reason, r[0].reason);
    EXPECT_FALSE(rig_.sim().core().table_valid());  // nothing was uploaded to the rig
  }
  // Predicted within the limit on every axis (|19.99| <= 20): played and scored.
  c.predict_peak_N = [&](const evolve::Pattern&) -> std::optional<std::array<double, 3>> {
    ++predicted;
    return std::array<double, 3>{-19.99, 19.99, -19.99};
  };
  RigEvaluator ev(c, &j);
  const evolve::Candidate cand{2, g};
  ev.activate();
  const auto r = ev.evaluate(std::span<const evolve::Candidate>(&cand, 1));
  EXPECT_TRUE(r[0].ok) << r[0].reason;
  ASSERT_EQ(rig::trials(j, 2).size(), 1u);
  EXPECT_EQ(rig::trials(j, 2)[0].outcome, TrialOutcome::scored);
  EXPECT_EQ(predicted, 2);
}

TEST_F(RigEvaluatorTest, LimitsForAnotherRigPauseBeforeAnythingMoves) {
  RigEvaluator ev(config(9), nullptr);
  try {
    ev.activate();
    FAIL() << "connected with another rig's limits";
  } catch (const RigPause& e) {
    EXPECT_STREQ(e.what(), "test-limits.toml: is for rig 9, but this is rig 1");
  }
  EXPECT_FALSE(ev.active());  // a failed activate leaves it inactive
  EXPECT_EQ(ev.session(), nullptr);
  EXPECT_FALSE(rig_.sim().core().limits_valid());
}

// The lifecycle: nothing is evaluated before activate (and the rig is not contacted), deactivate
// lets the rig go and may be repeated, and activate after it connects again (a run paused and
// resumed in one process).
TEST_F(RigEvaluatorTest, EvaluatesOnlyWhileActiveAndReconnectsWhenActivatedAgain) {
  evolve::Journal j = journal_with(10);
  RigEvaluator ev(config(), &j);
  const evolve::Candidate cand{3, {{-0.5, 0.2, -0.8, -0.3, -1, 0, 0.0}}};
  const std::span<const evolve::Candidate> batch(&cand, 1);
  try {
    ev.evaluate(batch);
    FAIL() << "evaluated before activate()";
  } catch (const evolve::NotActive& e) {
    EXPECT_EQ(std::string(e.what()),
              "evaluate() on an evaluator that is not active (rig loopback (limits "
              "test-limits.toml, table policy refuse)): activate() it first");
  }
  EXPECT_EQ(rig_.opened(), 0);
  EXPECT_TRUE(rig::trials(j, 3).empty());

  ev.activate();
  EXPECT_TRUE(ev.active());
  EXPECT_EQ(rig_.opened(), 1);  // connected, identity checked, limits uploaded, tared
  EXPECT_TRUE(rig_.sim().core().limits_valid());
  EXPECT_TRUE(rig_.sim().core().tared());
  ev.activate();  // already active: nothing
  EXPECT_EQ(rig_.opened(), 1);
  ASSERT_TRUE(ev.evaluate(batch)[0].ok);
  EXPECT_EQ(rig::trials(j, 3).size(), 1u);

  ev.deactivate();
  EXPECT_FALSE(ev.active());
  EXPECT_EQ(ev.session(), nullptr);
  ev.deactivate();  // twice: nothing
  EXPECT_EQ(ev.session(), nullptr);
  EXPECT_THROW(ev.evaluate(batch), evolve::NotActive);

  ev.activate();  // a rig opened afresh: a new session, limits uploaded again
  EXPECT_EQ(rig_.opened(), 2);
  ASSERT_NE(ev.session(), nullptr);
  EXPECT_TRUE(rig_.sim().core().limits_valid());
  EXPECT_EQ(ev.reconnects(), 0u);  // activated, not a lost link
  const evolve::Candidate next{4, cand.genome};
  ASSERT_TRUE(ev.evaluate(std::span<const evolve::Candidate>(&next, 1))[0].ok);
  EXPECT_EQ(rig::trials(j, 4).size(), 1u);
  EXPECT_EQ(rig::trials(j, 3).size(), 1u);
}

}  // namespace
}  // namespace orni::rig

namespace orni::rig {
namespace {

// The refusal `orni rig play` and the evaluator share: a predicted whole-run peak past the
// rig's force limit (20 N an axis by default), on any axis, with either sign.
TEST(OverForceReason, RefusesAPeakPastTheLimitOnAnyAxisAndNamesIt) {
  const proto::Config base = default_trial_base();
  EXPECT_EQ(over_force_reason({19.99, -19.99, 20.0}, base), "");
  EXPECT_EQ(over_force_reason({0.0, 0.0, -20.73}, base),
            "predicted peak stand force -20.73 N on z is past the rig's force limit 20.00 N: "
            "the stand would trip");
  EXPECT_EQ(over_force_reason({20.5, 0.0, 0.0}, base).rfind("predicted peak stand force +20.50 N on x", 0),
            0u);
  proto::Config tight = base;
  tight.force_limit_mN[1] = 500;
  EXPECT_EQ(over_force_reason({0.0, 0.6, 0.0}, tight),
            "predicted peak stand force +0.60 N on y is past the rig's force limit 0.50 N: "
            "the stand would trip");
}

}  // namespace
}  // namespace orni::rig
