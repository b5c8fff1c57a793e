// The simulator as the evolution's evaluator: same config and seed, bit-identical run, whatever
// the thread count.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "evolve/run.hpp"
#include "sim/sim_evaluator.hpp"

namespace orni::sim {
namespace {

namespace fs = std::filesystem;

Preset small_preset() {
  Preset p = preset("direct-sine");
  p.flight.duration_s = 0.6;
  p.evolution.ga.population = 10;
  p.evolution.generations = 4;
  return p;
}

std::vector<evolve::Individual> run_with_threads(int threads, const fs::path& dir) {
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db = (dir / "run.db").string();
  const Preset p = small_preset();
  evolve::Journal j = evolve::Journal::create(db, {{"preset", p.name}}, 7);
  SimEvaluator ev(p, threads);
  evolve::RunSettings s;
  s.ga = p.evolution.ga;
  s.generations = p.evolution.generations;
  s.seed = 7;
  s.batch_size = 3 * threads;  // batches differ too
  std::atomic<bool> stop{false};
  EXPECT_EQ(evolve::run_evolution(j, ev, s, nullptr, stop), evolve::RunStatus::finished);
  std::vector<evolve::Individual> all;
  for (int g = 0; g <= j.last_generation(); ++g) {
    for (auto& ind : j.generation(g)) all.push_back(std::move(ind));
  }
  fs::remove_all(dir);
  return all;
}

TEST(SimEvaluator, RunIsBitIdenticalWithOneAndThreeThreads) {
  const fs::path tmp = fs::temp_directory_path();
  const auto one = run_with_threads(1, tmp / "orni_sim_evaluator_threads_1");
  const auto three = run_with_threads(3, tmp / "orni_sim_evaluator_threads_3");
  ASSERT_EQ(one.size(), three.size());
  ASSERT_EQ(one.size(), 40u);
  int evaluated_ok = 0;
  for (std::size_t i = 0; i < one.size(); ++i) {
    ASSERT_TRUE(one[i].result && three[i].result);
    EXPECT_EQ(one[i].genome.genes, three[i].genome.genes) << i;
    EXPECT_EQ(std::memcmp(&one[i].result->fitness, &three[i].result->fitness, sizeof(double)), 0)
        << i;
    EXPECT_EQ(one[i].result->metrics, three[i].result->metrics) << i;
    EXPECT_EQ(one[i].result->outcome, three[i].result->outcome) << i;
    evaluated_ok += one[i].result->ok ? 1 : 0;
  }
  EXPECT_GT(evaluated_ok, 0);
}

TEST(SimEvaluator, ResultsFollowTheBatchOrderAndCarryTheFlightMetrics) {
  Preset p = small_preset();
  SimEvaluator ev(p, 2);
  ev.activate();
  const evolve::Genome demo = p.demo;
  evolve::Genome still{{-1, 0, -1, 0, -1, 0, 0}};
  const auto r = ev.evaluate(evolve::numbered(std::vector<evolve::Genome>{still, demo, still}));
  ASSERT_EQ(r.size(), 3u);
  EXPECT_EQ(r[0].fitness, r[2].fitness);
  EXPECT_LT(r[0].fitness, 0.0);  // holding still: it falls
  EXPECT_NE(r[0].fitness, r[1].fitness);
  EXPECT_TRUE(r[1].ok);
  EXPECT_EQ(r[1].outcome, "completed");
  ASSERT_FALSE(r[1].metrics.empty());
  EXPECT_EQ(r[1].metrics[2].first, "flap_frequency_hz");
  EXPECT_NEAR(r[1].metrics[2].second, 2.625, 1e-12);
  // The actuator metrics carry their unit: hinges in rad/s and N m.
  EXPECT_EQ(r[1].metrics[3].first, "peak_actuator_speed_radps");
  EXPECT_EQ(r[1].metrics[4].first, "peak_actuator_accel_radps2");
  EXPECT_EQ(r[1].metrics[5].first, "peak_actuator_torque_Nm");
  EXPECT_LE(r[1].metrics[5].second, p.model.direct.max_torque_Nm * (1 + 1e-9));
  Preset c = preset("cable-sine");
  c.flight.duration_s = 0.2;
  SimEvaluator cable(c, 1);
  cable.activate();
  const auto rc = cable.evaluate(evolve::numbered(std::vector<evolve::Genome>{c.demo}));
  EXPECT_EQ(rc[0].metrics[3].first, "peak_actuator_speed_mps");
  EXPECT_EQ(rc[0].metrics[4].first, "peak_actuator_accel_mps2");
  EXPECT_EQ(rc[0].metrics[5].first, "peak_actuator_force_N");
  // A genome the decoder refuses is a failed result, not an exception.
  const auto bad = ev.evaluate(evolve::numbered(std::vector<evolve::Genome>{evolve::Genome{{0.1, 0.2}}}));
  EXPECT_FALSE(bad[0].ok);
  EXPECT_EQ(bad[0].outcome, "invalid-genome");
}

TEST(SimEvaluator, EvaluatesOnlyWhileActiveAndTheSameAfterActivatingAgain) {
  Preset p = small_preset();
  SimEvaluator ev(p, 2);
  const std::vector<evolve::Candidate> batch = evolve::numbered(std::vector<evolve::Genome>{p.demo});
  try {
    ev.evaluate(batch);
    FAIL() << "evaluated before activate()";
  } catch (const evolve::NotActive& e) {
    EXPECT_EQ(std::string(e.what()), "evaluate() on an evaluator that is not active (" +
                                         ev.describe() + "): activate() it first");
  }
  EXPECT_THROW(ev.evaluate_batches(batch, 1, [](std::size_t, std::vector<evolve::Result>&&) {
    return true;
  }), evolve::NotActive);
  ev.activate();
  const evolve::Result first = ev.evaluate(batch).at(0);
  ev.deactivate();
  ev.deactivate();
  EXPECT_FALSE(ev.active());
  EXPECT_THROW(ev.evaluate(batch), evolve::NotActive);
  ev.activate();
  const evolve::Result again = ev.evaluate(batch).at(0);
  EXPECT_EQ(again.fitness, first.fitness);  // bit for bit
  EXPECT_EQ(again.metrics, first.metrics);
}

}  // namespace
}  // namespace orni::sim
