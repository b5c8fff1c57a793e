// Fast mode (rig/fast_stand.hpp): the rig evaluator against an in-process simulated stand on a
// stepped clock, through the same session, trials and journal as over a pty. A run killed at a
// trial resumes to the same final journal (every trial on a rig of its own, its noise from the
// seed, the individual and the attempt); the `sim:` spec's bad input is named.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "evolve/ga.hpp"
#include "evolve/rng.hpp"
#include "evolve/run.hpp"
#include "rig/fast_stand.hpp"
#include "rig/rig_evaluator.hpp"

namespace orni::rig {
namespace {

namespace fs = std::filesystem;

struct Killed {};

// Dies (throws Killed) at its nth evaluate call: before the trial or after it was journaled.
class Killer : public evolve::Evaluator {
 public:
  Killer(evolve::Evaluator& inner, int at, bool after) : inner_(inner), at_(at), after_(after) {}
  std::vector<evolve::Result> evaluate(std::span<const evolve::Genome> b) override {
    if (++calls_ == at_ && !after_) throw Killed{};
    auto r = inner_.evaluate(b);
    if (calls_ == at_) throw Killed{};
    return r;
  }
  void about_to_evaluate(std::span<const std::int64_t> ids) override { inner_.about_to_evaluate(ids); }
  bool deterministic() const override { return false; }
  std::size_t gene_count() const override { return inner_.gene_count(); }
  std::string describe() const override { return "killer"; }

 private:
  evolve::Evaluator& inner_;
  int at_, calls_ = 0;
  bool after_;
};

RigEvaluatorConfig fast_config(FastStand& stand) {
  RigEvaluatorConfig c;
  c.link_spec = "sim:";
  c.open_trial_link = [&stand](std::uint64_t key) { return stand.open(key); };
  c.pattern = evolve::PatternKind::sine;
  c.ranges.amplitude_max = 3;
  c.ranges.freq_min_hz = 4;
  c.ranges.freq_max_hz = 5;
  c.map = default_channel_map(true);
  c.limits.rig_id = 1;
  c.limits.tick_us = 1000;
  c.limits.calibrated_utc = "2026-12-18T00:00:00Z";
  for (auto& ch : c.limits.channel) ch.limits = {1150, 1850, 1500, 4800};
  c.limits_path = "test-limits.toml";
  c.base = default_trial_base();
  c.session.clock = &stand.clock();
  c.sleep_cooldown = false;
  return c;
}

evolve::RunSettings run_settings() {
  evolve::RunSettings rs;
  rs.ga.population = 4;
  rs.generations = 2;
  rs.seed = 3;
  rs.batch_size = 1;
  return rs;
}

// Everything a journal holds of a run but the trials' wall-clock start times.
struct Snapshot {
  std::vector<std::tuple<std::int64_t, std::vector<double>, std::string, bool, double>> individuals;
  std::vector<std::tuple<std::int64_t, int, std::string, std::string, double, std::string,
                         std::string, std::string>> trials;
  bool operator==(const Snapshot&) const = default;
};

Snapshot snapshot(const evolve::Journal& j) {
  Snapshot s;
  for (int g = 0; g <= j.last_generation(); ++g) {
    for (const evolve::Individual& i : j.generation(g)) {
      s.individuals.emplace_back(i.id, i.genome.genes, std::string(evolve::to_string(i.origin)),
                                 i.result && i.result->ok, i.result ? i.result->fitness : 0.0);
    }
  }
  for (const evolve::TrialRecord& t : j.trials()) {
    s.trials.emplace_back(t.individual, t.attempt, t.outcome, t.reason, t.duration_s,
                          t.summary_json, t.table, t.samples);
  }
  return s;
}

const char* kSpec = "sim:preset=direct-sine,gap=mild,seed=3";

class FastStandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_fast_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  std::atomic<bool> no_stop_{false};
};

TEST_F(FastStandTest, ARunKilledAtARandomTrialResumesToTheSameJournal) {
  const std::string whole = (dir_ / "whole.db").string();
  {
    FastStand stand(kSpec);
    evolve::Journal j = evolve::Journal::create(whole, {}, 3);
    RigEvaluator ev(fast_config(stand), &j);
    ASSERT_EQ(evolve::run_evolution(j, ev, run_settings(), {}, no_stop_), evolve::RunStatus::finished);
  }
  const Snapshot want = snapshot(evolve::Journal::open_read_only(whole));
  ASSERT_EQ(want.individuals.size(), 8u);  // 4, then 2 offspring and 2 survivors (inherited)
  ASSERT_EQ(want.trials.size(), 4u + 2u);
  for (const auto& t : want.trials) ASSERT_EQ(std::get<2>(t), "scored") << std::get<3>(t);
  // The kill: at a trial drawn from a fixed seed (1..6), once before its trial, once after it
  // was journaled (its result not yet recorded).
  evolve::Rng pick(15, 0);
  for (const bool after : {false, true}) {
    const int at = 1 + static_cast<int>(pick.below(6));
    const std::string path = (dir_ / ("killed" + std::to_string(after) + ".db")).string();
    {
      FastStand stand(kSpec);
      evolve::Journal j = evolve::Journal::create(path, {}, 3);
      RigEvaluator ev(fast_config(stand), &j);
      Killer k(ev, at, after);
      EXPECT_THROW(evolve::run_evolution(j, k, run_settings(), {}, no_stop_), Killed);
    }
    {
      FastStand stand(kSpec);  // a new process: a new stand, nothing carried over
      evolve::Journal j = evolve::Journal::open(path);
      RigEvaluator ev(fast_config(stand), &j);
      ASSERT_EQ(evolve::run_evolution(j, ev, run_settings(), {}, no_stop_),
                evolve::RunStatus::finished);
    }
    EXPECT_TRUE(snapshot(evolve::Journal::open_read_only(path)) == want)
        << "killed at evaluation " << at << (after ? " after" : " before") << " its trial";
  }
}

TEST_F(FastStandTest, EachTrialOnItsOwnRigSeededByItsKey) {
  // The same genome measured twice (repeats 2): two rigs, two noise draws, two different
  // measurements; the same run again measures the very same two.
  auto measure = [&](const std::string& name) {
    FastStand stand(kSpec);
    evolve::Journal j = evolve::Journal::create((dir_ / name).string(), {}, 1);
    evolve::GaConfig ga;
    ga.population = 4;
    j.add_generation(evolve::initial_population(ga, 7, 1, 0));
    RigEvaluatorConfig c = fast_config(stand);
    c.repeats = 2;
    RigEvaluator ev(c, &j);
    const evolve::Genome g{{-0.5, 0.2, -0.8, -0.3, -1, 0, 0.0}};
    const std::int64_t ids[] = {0};
    ev.about_to_evaluate(ids);
    EXPECT_TRUE(ev.evaluate(std::span<const evolve::Genome>(&g, 1))[0].ok);
    std::vector<double> f;
    for (const auto& t : j.trials(0)) f.push_back(nlohmann::json::parse(t.summary_json)["fitness_N"]);
    return f;
  };
  const std::vector<double> a = measure("a.db"), b = measure("b.db");
  ASSERT_EQ(a.size(), 2u);
  EXPECT_NE(a[0], a[1]);
  EXPECT_EQ(a, b);
}

TEST(FastStandSpec, SettingsAndBadOnesAreNamed) {
  const SimRigConfig c = parse_fast_stand_spec("sim:preset=cable-bezier,gap=severe,seed=9,loadcell.noise_counts=0");
  EXPECT_EQ(c.preset, "cable-bezier");
  EXPECT_EQ(c.gap.drag_scale, 1.40);
  EXPECT_EQ(c.seed, 9u);
  EXPECT_EQ(c.loadcell.noise_counts, 0.0);
  EXPECT_TRUE(is_fast_stand_spec("sim:"));
  EXPECT_FALSE(is_fast_stand_spec("serial:/dev/ttyACM0@115200"));
  auto msg = [](const std::string& spec) {
    try {
      parse_fast_stand_spec(spec);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(msg("sim:gap=huge"), "sim: link: gap level 'huge' is not none, mild or severe");
  EXPECT_EQ(msg("sim:nonsense"), "sim: link: 'nonsense' is not key=value");
  EXPECT_EQ(msg("sim:servo0.tau_s=abc"), "sim: link: servo0.tau_s: 'abc' is not a number");
  EXPECT_NE(msg("sim:preset=paper-plane").find("sim: link: preset: "), std::string::npos);
}

}  // namespace
}  // namespace orni::rig
