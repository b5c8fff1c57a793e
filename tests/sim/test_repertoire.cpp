// MAP-Elites on the simulator: the stand's score, descriptors as played, and the same repertoire
// whatever the thread count.
#include "sim/repertoire.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <numbers>

#include "sim/servo_drive.hpp"
#include "sim/sim_evaluator.hpp"

namespace orni::sim {
namespace {

namespace fs = std::filesystem;

// As `orni repertoire build` runs it: the stand's score on the servo table, scaled to fit.
Preset stand_preset() {
  Preset p = preset("direct-sine");
  apply_override(p, "drive.mode=servo-table");
  apply_override(p, "drive.policy=scale");
  apply_override(p, "flight.score=stand");
  return p;
}

evolve::MapElitesSettings small(const Preset& p) {
  evolve::MapElitesSettings s;
  s.spec = repertoire_spec(p, {4, 4, 2});
  s.pattern = p.pattern;
  s.budget = 24;
  s.seed = 3;
  s.batch_size = 8;
  s.initial_batches = 1;
  return s;
}

evolve::Repertoire build(int threads, const fs::path& dir) {
  const Preset p = stand_preset();
  const evolve::MapElitesSettings s = small(p);
  evolve::Journal j = evolve::Journal::create((dir / ("t" + std::to_string(threads) + ".db")).string(), {}, s.seed);
  SimEvaluator ev(p, threads);
  std::atomic<bool> stop{false};
  evolve::Repertoire r;
  EXPECT_EQ(evolve::run_map_elites(j, ev, s, table_descriptors(p, s.spec), 2 * threads, {}, stop, &r),
            evolve::RunStatus::finished);
  return r;
}

TEST(SimRepertoire, TheSameForOneTwoAndThreeThreads) {
  std::string tmpl = (fs::temp_directory_path() / "orni_sim_repertoire_XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  const evolve::Repertoire one = build(1, tmpl);
  ASSERT_GT(one.elites.size(), 3u);
  EXPECT_EQ(one.evaluations, 24);
  for (const int threads : {2, 3}) {
    const evolve::Repertoire r = build(threads, tmpl);
    ASSERT_EQ(r.elites.size(), one.elites.size()) << threads;
    for (std::size_t i = 0; i < r.elites.size(); ++i) {
      EXPECT_EQ(r.elites[i].cell, one.elites[i].cell);
      EXPECT_EQ(r.elites[i].genome.genes, one.elites[i].genome.genes);
      EXPECT_EQ(r.elites[i].fitness, one.elites[i].fitness);
    }
  }
  // Each elite's fitness is the stand's score of its genome, and its descriptor the table's.
  const Preset p = stand_preset();
  const SimEvaluator ev(p, 1);
  const auto describe = table_descriptors(p, repertoire_spec(p, {4, 4, 2}));
  for (const evolve::Elite& e : one.elites) {
    EXPECT_EQ(ev.evaluate_one(e.genome).fitness, e.fitness);
    EXPECT_EQ(describe(e.genome), e.descriptor);
  }
  fs::remove_all(tmpl);
}

TEST(SimRepertoire, DescriptorsOfTheDemoPatternAsPlayed) {
  // The demonstration pattern (2.625 Hz, 20 rad/s peak flap) does not fit the default limits:
  // the scale policy plays it smaller, and the stroke is the played one.
  const Preset p = stand_preset();
  const evolve::RepertoireSpec spec = repertoire_spec(p);
  EXPECT_EQ(spec.bins, (std::vector<int>{8, 8, 8}));
  EXPECT_EQ(spec.hi[1], 375.0);  // 1875 - 1500 us
  const evolve::Pattern pattern = evolve::Pattern::decode(p.pattern, p.demo, p.ranges);
  const evolve::TableBuild t = drive_table(p.model, pattern);
  ASSERT_FALSE(t.refused);
  ASSERT_LT(t.scale, 1.0);
  const auto d = table_descriptors(p, spec)(p.demo);
  ASSERT_TRUE(d);
  const double f = 1.0 / t.period_s;
  EXPECT_EQ(spec.lo[0], p.ranges.freq_min_hz);
  EXPECT_EQ(spec.hi[0], p.ranges.freq_max_hz);
  EXPECT_NEAR((*d)[0], (f - spec.lo[0]) / (spec.hi[0] - spec.lo[0]), 1e-12);
  const double a0 = pattern.amplitude()[0] / (2 * std::numbers::pi * pattern.frequency_hz());
  const double us = t.scale * a0 * 180.0 / std::numbers::pi / 0.1;
  EXPECT_NEAR((*d)[1], us / 375.0, 1.0 / 375.0);
  EXPECT_THROW(repertoire_spec(preset("direct-sine")), std::invalid_argument)
      << "the velocity drive plays no table";
}

}  // namespace
}  // namespace orni::sim
