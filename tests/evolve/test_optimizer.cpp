// The optimisers behind the evaluator interface (evolve/optimizer.hpp) against a fake evaluator
// with a known optimum: each reaches it within a stated tolerance; a run stopped anywhere and
// replayed from its journal ends with the same journal as one never stopped; a journal of
// another optimiser is refused; re-measurements of the incumbent are journaled and counted.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>

#include "evolve/optimizer.hpp"
#include "evolve/rng.hpp"

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;

// fitness = 2 - sum (g_i - c_i)^2 over 7 genes: the optimum 2 at c, inside the box.
constexpr double kOpt[7] = {0.31, -0.42, 0.05, 0.77, -0.66, 0.18, -0.09};

class Quadratic : public Evaluator {
 public:
  ~Quadratic() override { deactivate(); }
  bool deterministic() const override { return true; }
  std::size_t gene_count() const override { return 7; }
  std::string describe() const override { return "quadratic"; }
  int calls = 0;

 protected:
  std::vector<Result> do_evaluate(std::span<const Candidate> batch) override {
    std::vector<Result> out;
    for (const Candidate& c : batch) {
      const Genome& g = c.genome;
      double s = 0;
      for (std::size_t i = 0; i < 7; ++i) s += (g.genes[i] - kOpt[i]) * (g.genes[i] - kOpt[i]);
      Result r;
      r.fitness = 2 - s;
      r.outcome = "completed";
      out.push_back(r);
      ++calls;
    }
    return out;
  }
};

// The quadratic measured with noise: N(0, 0.03^2) from the call count's own stream (the same
// run, the same noise), about the stand's load-cell noise against its lift.
class NoisyQuadratic : public Quadratic {
 protected:
  std::vector<Result> do_evaluate(std::span<const Candidate> batch) override {
    std::vector<Result> out = Quadratic::do_evaluate(batch);
    for (Result& r : out) {
      Rng rng(99, static_cast<std::uint64_t>(calls));
      const double u1 = 1.0 - rng.uniform(), u2 = rng.uniform();
      r.fitness += 0.03 * std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
    }
    return out;
  }
};

double true_fitness(const std::vector<double>& g) {
  double s = 0;
  for (std::size_t i = 0; i < 7; ++i) s += (g[i] - kOpt[i]) * (g[i] - kOpt[i]);
  return 2 - s;
}

class OptimizerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_opt_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  Journal journal(const std::string& name) {
    return Journal::create((dir_ / name).string(), {{"k", "v"}}, 3);
  }
  static double best_of(const Journal& j) {
    double best = -1e300;
    for (int g = 0; g <= j.last_generation(); ++g) {
      for (const Individual& ind : j.generation(g)) best = std::max(best, ind.result->fitness);
    }
    return best;
  }
  // (genes, fitness, origin) of every evaluation, in order.
  static std::vector<std::tuple<std::vector<double>, double, std::string>> rows(const Journal& j) {
    std::vector<std::tuple<std::vector<double>, double, std::string>> out;
    for (int g = 0; g <= j.last_generation(); ++g) {
      for (const Individual& ind : j.generation(g)) {
        out.emplace_back(ind.genome.genes, ind.result ? ind.result->fitness : NAN,
                         std::string(to_string(ind.origin)));
      }
    }
    return out;
  }
  fs::path dir_;
  std::atomic<bool> no_stop_{false};
};

OptimizerSettings settings(OptimizerKind k, int budget) {
  OptimizerSettings s;
  s.kind = k;
  s.budget = budget;
  s.seed = 11;
  return s;
}

TEST_F(OptimizerTest, BobyqaReachesTheOptimumWithin1e6In150Evaluations) {
  Journal j = journal("b.db");
  Quadratic q;
  const auto st = run_optimizer(j, q, settings(OptimizerKind::bobyqa, 150), {}, no_stop_);
  EXPECT_EQ(st, RunStatus::finished);
  EXPECT_EQ(q.calls, 150);
  EXPECT_EQ(j.last_generation(), 149);  // one journal generation per evaluation
  EXPECT_NEAR(best_of(j), 2.0, 1e-6);
}

TEST_F(OptimizerTest, CmaesReachesTheOptimumWithin1e4In800Evaluations) {
  Journal j = journal("c.db");
  Quadratic q;
  const auto st = run_optimizer(j, q, settings(OptimizerKind::cmaes, 800), {}, no_stop_);
  EXPECT_EQ(st, RunStatus::finished);
  EXPECT_EQ(q.calls, 800);
  EXPECT_NEAR(best_of(j), 2.0, 1e-4);
}

TEST_F(OptimizerTest, DlibReachesTheOptimumWithin1e6In150Evaluations) {
  Journal j = journal("d.db");
  Quadratic q;
  const auto st = run_optimizer(j, q, settings(OptimizerKind::dlib, 150), {}, no_stop_);
  EXPECT_EQ(st, RunStatus::finished);
  EXPECT_EQ(q.calls, 150);
  EXPECT_EQ(j.last_generation(), 149);
  EXPECT_NEAR(best_of(j), 2.0, 1e-6);
}

TEST_F(OptimizerTest, DlibsSeedIsItsOwn) {
  // The run's seed drives dlib's random choices: the same seed asks for the same points, another
  // seed for others.
  auto run = [&](const std::string& name, std::uint64_t seed) {
    Journal j = journal(name);
    Quadratic q;
    OptimizerSettings s = settings(OptimizerKind::dlib, 40);
    s.seed = seed;
    run_optimizer(j, q, s, {}, no_stop_);
    return rows(j);
  };
  const auto a = run("a.db", 11), b = run("b.db", 11), c = run("c.db", 12);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST_F(OptimizerTest, BobyqaUnderNoiseGoesOnClimbing) {
  // With the noise 0.03 and the incumbent re-measured every 10, the best genome by its mean
  // ends within 0.015 of the optimum's fitness after 300 evaluations from the origin (1.43
  // below it): 0.008 short. Converging to a radius of 1e-9 (bobyqa_end 3.3e-9, as before), it
  // measured one point over and over, the noise choosing its moves, and ended 0.031 short.
  Journal j = journal("n.db");
  NoisyQuadratic q;
  OptimizerSettings s = settings(OptimizerKind::bobyqa, 300);
  s.remeasure_every = 10;
  run_optimizer(j, q, s, {}, no_stop_);
  std::map<std::vector<double>, std::pair<double, int>> stats;
  for (int g = 0; g <= j.last_generation(); ++g) {
    const Individual ind = j.generation(g)[0];
    auto& st = stats[ind.genome.genes];
    st.first += ind.result->fitness;
    st.second += 1;
  }
  std::vector<double> best;
  double best_mean = -1e300;
  for (const auto& [g, st] : stats) {
    if (st.first / st.second > best_mean) {
      best_mean = st.first / st.second;
      best = g;
    }
  }
  EXPECT_GT(true_fitness(best), 2 - 0.015);
}

TEST_F(OptimizerTest, AStartGenomeIsTheFirstEvaluation) {
  for (OptimizerKind k : {OptimizerKind::bobyqa, OptimizerKind::cmaes, OptimizerKind::dlib}) {
    Journal j = journal(std::string(to_string(k)) + ".db");
    Quadratic q;
    OptimizerSettings s = settings(k, 10);
    s.start = {Genome{{0.3, -0.4, 0.0, 0.7, -0.6, 0.2, -0.1}}};
    run_optimizer(j, q, s, {}, no_stop_);
    EXPECT_EQ(j.generation(0)[0].genome.genes, s.start[0].genes) << to_string(k);
  }
}

TEST_F(OptimizerTest, AStoppedRunReplayedFromItsJournalEndsAsOneNeverStopped) {
  for (OptimizerKind k : {OptimizerKind::bobyqa, OptimizerKind::cmaes, OptimizerKind::dlib}) {
    OptimizerSettings s = settings(k, 60);
    s.remeasure_every = 7;
    Journal whole = journal(std::string(to_string(k)) + "-whole.db");
    Quadratic q0;
    run_optimizer(whole, q0, s, {}, no_stop_);
    // Stopped after 23 evaluations (the flag set from the report), then twice resumed.
    Journal part = journal(std::string(to_string(k)) + "-part.db");
    std::atomic<bool> stop{false};
    Quadratic q1;
    const auto st = run_optimizer(part, q1, s, [&](const Progress& p) {
      if (p.generation + 1 == 23) stop.store(true);
    }, stop);
    EXPECT_EQ(st, RunStatus::stopped);
    EXPECT_EQ(part.last_generation(), 22);
    stop.store(false);
    Quadratic q2;
    EXPECT_EQ(run_optimizer(part, q2, s, {}, stop), RunStatus::finished);
    EXPECT_EQ(q1.calls + q2.calls, 60) << "an evaluation made twice";
    EXPECT_EQ(rows(part), rows(whole)) << to_string(k);
  }
}

TEST_F(OptimizerTest, TheIncumbentIsRemeasuredAndCounted) {
  Journal j = journal("r.db");
  Quadratic q;
  OptimizerSettings s = settings(OptimizerKind::bobyqa, 40);
  s.remeasure_every = 10;
  run_optimizer(j, q, s, {}, no_stop_);
  EXPECT_EQ(q.calls, 40);
  int remeasured = 0;
  for (int g = 0; g <= j.last_generation(); ++g) {
    const Individual ind = j.generation(g)[0];
    if (ind.origin != Origin::remeasured) continue;
    ++remeasured;
    // The incumbent: a genome measured before, at the best fitness seen so far.
    double best = -1e300;
    for (int h = 0; h < g; ++h) best = std::max(best, j.generation(h)[0].result->fitness);
    EXPECT_DOUBLE_EQ(ind.result->fitness, best) << "evaluation " << g;
  }
  // Every 10th evaluation (re-measurements counted) is followed by one: generations 10, 20, 30.
  EXPECT_EQ(remeasured, 3);
}

TEST_F(OptimizerTest, AnotherOptimizersJournalIsRefused) {
  Journal j = journal("x.db");
  Quadratic q;
  run_optimizer(j, q, settings(OptimizerKind::bobyqa, 5), {}, no_stop_);
  OptimizerSettings other = settings(OptimizerKind::cmaes, 10);
  try {
    run_optimizer(j, q, other, {}, no_stop_);
    ADD_FAILURE() << "no error";
  } catch (const JournalError& e) {
    EXPECT_NE(std::string(e.what()).find("evaluation 0 is not the one the cmaes optimiser replays"),
              std::string::npos) << e.what();
  }
}

TEST_F(OptimizerTest, BadSettingsAreNamed) {
  EXPECT_THROW(optimizer_from_string("nelder-mead"), std::invalid_argument);
  EXPECT_EQ(optimizer_from_string("bobyqa"), OptimizerKind::bobyqa);
  EXPECT_EQ(optimizer_from_string("dlib"), OptimizerKind::dlib);
  OptimizerSettings s = settings(OptimizerKind::cmaes, 10);
  s.population = 4;
  EXPECT_THROW(validate(s), std::invalid_argument);
  s = settings(OptimizerKind::bobyqa, 0);
  EXPECT_THROW(validate(s), std::invalid_argument);
}

TEST(InUnitBox, AGenomeOutsideTheBoxFoldsToOneThatDecodesToTheSamePattern) {
  // Direct-sine genes are not limited: amplitude 1.5 reflects to 0.5, phase 1.5 wraps to -0.5,
  // frequency -3.2 reflects to 0.8 (a period-4 triangle wave).
  PatternRanges r;
  const Genome g{{1.5, 1.5, -0.2, 0.3, 2.5, -2.25, -3.2}};
  const Genome b = in_unit_box(PatternKind::sine, g);
  const std::vector<double> want = {0.5, -0.5, -0.2, 0.3, -0.5, -0.25, 0.8};
  ASSERT_EQ(b.genes.size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(b.genes[i], want[i], 1e-15) << i;
  r.gene_limit = 10;
  const Pattern p = Pattern::decode(PatternKind::sine, g, r), q = Pattern::decode(PatternKind::sine, b, r);
  for (double t = 0; t < 1; t += 0.01) {
    for (std::size_t c = 0; c < 3; ++c) EXPECT_NEAR(p.velocity(t)[c], q.velocity(t)[c], 1e-12);
  }
}

}  // namespace
}  // namespace orni::evolve
