#include "evolve/map_elites.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;
constexpr double kPi = std::numbers::pi;

// ---- the landscape: a sine genome's genes 0 and 1 are its behaviour, the rest its quality ----
// descriptor (a, b) = ((g0 + 1) / 2, (g1 + 1) / 2) on a 5 x 5 grid; genomes with g0 > 0.6
// cannot be played (no descriptor), so the reachable cells are a's bins 0..3: 20 cells.
// fitness = 1 - sum_{k >= 2} (g_k - g0 / 2)^2: 1 at the optimum of every cell.
RepertoireSpec grid() { return {{"a", "b"}, {5, 5}, {0, 0}, {1, 1}}; }

std::optional<std::vector<double>> landscape_descriptor(const Genome& g) {
  if (g.genes[0] > 0.6) return std::nullopt;
  return std::vector<double>{(g.genes[0] + 1) / 2, (g.genes[1] + 1) / 2};
}

double landscape_fitness(const Genome& g) {
  double s = 0;
  for (std::size_t k = 2; k < g.genes.size(); ++k) s += std::pow(g.genes[k] - g.genes[0] / 2, 2);
  return 1 - s;
}

// Scores the landscape. `reverse` reports the sub-batches last first, as an MPI evaluator may;
// `fail_at` throws on that call of evaluate (a process killed mid-run); `bad` marks genomes with
// g1 < -0.9 as failed evaluations (they fill nothing).
class Landscape : public Evaluator {
 public:
  bool reverse = false;
  int fail_at = -1;
  int calls = 0;
  bool deterministic() const override { return true; }
  std::size_t gene_count() const override { return 7; }
  std::string describe() const override { return "landscape"; }

 protected:
  std::vector<Result> do_evaluate(std::span<const Candidate> batch) override {
    if (calls++ == fail_at) throw std::runtime_error("killed");
    std::vector<Result> out;
    for (const Candidate& c : batch) {
      const Genome& g = c.genome;
      Result r;
      r.fitness = landscape_fitness(g);
      if (g.genes[1] < -0.9) {
        r.ok = false;
        r.fitness = 100;  // a failure's fitness never counts
      }
      out.push_back(r);
    }
    return out;
  }
  void do_evaluate_batches(std::span<const Candidate> genomes, std::size_t batch_size,
                           const BatchesDone& done) override {
    if (!reverse) return Evaluator::do_evaluate_batches(genomes, batch_size, done);
    std::vector<std::size_t> starts;
    for (std::size_t at = 0; at < genomes.size(); at += batch_size) starts.push_back(at);
    std::reverse(starts.begin(), starts.end());
    for (const std::size_t at : starts) {
      const std::size_t n = std::min(batch_size, genomes.size() - at);
      if (!done(at, do_evaluate(genomes.subspan(at, n)))) return;
    }
  }
};

MapElitesSettings settings(std::int64_t budget) {
  MapElitesSettings s;
  s.spec = grid();
  s.pattern = PatternKind::sine;
  s.budget = budget;
  s.seed = 7;
  s.batch_size = 50;
  s.initial_batches = 2;
  return s;
}

class MapElites : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "orni_map_elites_XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string db(const std::string& name) const { return (dir_ / name).string(); }
  Repertoire run(const std::string& name, Evaluator& ev, const MapElitesSettings& s, int eval_batch,
                 RunStatus want = RunStatus::finished) {
    Journal j = fs::exists(db(name)) ? Journal::open(db(name)) : Journal::create(db(name), {}, s.seed);
    std::atomic<bool> stop{false};
    Repertoire r;
    EXPECT_EQ(run_map_elites(j, ev, s, landscape_descriptor, eval_batch, {}, stop, &r), want);
    return r;
  }
  fs::path dir_;
};

void expect_same(const Repertoire& a, const Repertoire& b) {
  EXPECT_EQ(a.evaluations, b.evaluations);
  ASSERT_EQ(a.elites.size(), b.elites.size());
  for (std::size_t i = 0; i < a.elites.size(); ++i) {
    EXPECT_EQ(a.elites[i].cell, b.elites[i].cell) << i;
    EXPECT_EQ(a.elites[i].genome.genes, b.elites[i].genome.genes) << i;
    EXPECT_EQ(a.elites[i].fitness, b.elites[i].fitness) << i;
    EXPECT_EQ(a.elites[i].descriptor, b.elites[i].descriptor) << i;
  }
}

TEST_F(MapElites, FillsTheReachableCellsEachNearItsOptimum) {
  Landscape ev;
  const Repertoire r = run("a.db", ev, settings(4000), 10);
  EXPECT_EQ(r.evaluations, 4000);
  ASSERT_EQ(r.elites.size(), 20u) << "a's bins 0..3 times b's 5";
  for (const Elite& e : r.elites) {
    EXPECT_LE(e.cell[0], 3);
    EXPECT_LE(e.genome.genes[0], 0.6);
    // Each cell's optimum is 1 (genes 2..6 at g0 / 2); within 0.01 of it.
    EXPECT_GT(e.fitness, 0.99) << "cell " << e.cell[0] << "," << e.cell[1];
    EXPECT_LE(e.fitness, 1.0);
    EXPECT_GE(e.genome.genes[1], -0.9) << "a failed evaluation took a cell";
    for (const double g : e.genome.genes) {
      EXPECT_GE(g, -1.0);
      EXPECT_LE(g, 1.0);
    }
  }
  Repertoire file = r;
  EXPECT_EQ(validate(file), "");
}

TEST_F(MapElites, TheSameSeedGivesTheSameRepertoireWhateverTheSubBatchesAndTheirOrder) {
  Landscape plain;
  const Repertoire a = run("a.db", plain, settings(600), 10);
  Landscape reversed;
  reversed.reverse = true;
  const Repertoire b = run("b.db", reversed, settings(600), 7);
  Landscape one;
  const Repertoire c = run("c.db", one, settings(600), 3);
  expect_same(a, b);
  expect_same(a, c);
  MapElitesSettings other = settings(600);
  other.seed = 8;
  Landscape ev;
  const Repertoire d = run("d.db", ev, other, 10);
  bool differs = d.elites.size() != a.elites.size();
  for (std::size_t i = 0; !differs && i < a.elites.size(); ++i) {
    differs = a.elites[i].genome.genes != d.elites[i].genome.genes;
  }
  EXPECT_TRUE(differs) << "another seed gave the same repertoire";
}

TEST_F(MapElites, AKillAnywhereResumesToTheSameRepertoire) {
  Landscape whole;
  const Repertoire want = run("whole.db", whole, settings(400), 10);
  // Killed at each of a spread of evaluate() calls (each of 10 genomes): inside a batch, at
  // its first and last sub-batch, in the random batches and after.
  for (const int kill : {0, 3, 4, 5, 9, 10, 17, 24, 39}) {
    const std::string name = "k" + std::to_string(kill) + ".db";
    {
      Landscape dying;
      dying.fail_at = kill;
      Journal j = Journal::create(db(name), {}, 7);
      std::atomic<bool> stop{false};
      EXPECT_THROW(run_map_elites(j, dying, settings(400), landscape_descriptor, 10, {}, stop, nullptr),
                   std::runtime_error);
    }
    Landscape again;
    expect_same(run(name, again, settings(400), 10), want);
  }
}

TEST_F(MapElites, AStopFinishesTheSubBatchAndResumesToTheSameRepertoire) {
  Landscape whole;
  const Repertoire want = run("whole.db", whole, settings(400), 10);
  for (const int at : {1, 5, 6, 13}) {
    const std::string name = "s" + std::to_string(at) + ".db";
    {
      Landscape ev;
      Journal j = Journal::create(db(name), {}, 7);
      std::atomic<bool> stop{false};
      int reports = 0;
      const auto status = run_map_elites(j, ev, settings(400), landscape_descriptor, 10,
                                         [&](const MapElitesProgress&) {
                                           if (++reports == at) stop = true;
                                         },
                                         stop, nullptr);
      EXPECT_EQ(status, RunStatus::stopped);
      EXPECT_LT(j.evaluations(), 400);
    }
    Landscape ev;
    expect_same(run(name, ev, settings(400), 10), want);
  }
}

TEST_F(MapElites, EveryBatchIsPlannedInTheJournalBeforeItIsEvaluated) {
  Landscape dying;
  dying.fail_at = 7;  // batch 1, second sub-batch of 10
  {
    Journal j = Journal::create(db("p.db"), {}, 7);
    std::atomic<bool> stop{false};
    EXPECT_THROW(run_map_elites(j, dying, settings(400), landscape_descriptor, 10, {}, stop, nullptr),
                 std::runtime_error);
  }
  Journal j = Journal::open(db("p.db"));
  EXPECT_EQ(j.last_generation(), 1);
  EXPECT_TRUE(j.generation_complete(0));
  EXPECT_FALSE(j.generation_complete(1));
  const auto b1 = j.generation(1);
  ASSERT_EQ(b1.size(), 50u);
  EXPECT_TRUE(b1[19].result.has_value());
  EXPECT_FALSE(b1[20].result.has_value());
  EXPECT_EQ(j.evaluations(), 70);
}

TEST_F(MapElites, AJournalOfAnotherSeedIsRefused) {
  Landscape ev;
  run("a.db", ev, settings(200), 10);
  MapElitesSettings other = settings(300);
  other.seed = 9;
  Journal j = Journal::open(db("a.db"));
  std::atomic<bool> stop{false};
  try {
    run_map_elites(j, ev, other, landscape_descriptor, 10, {}, stop, nullptr);
    ADD_FAILURE() << "extended another run's journal";
  } catch (const JournalError& e) {
    EXPECT_NE(std::string(e.what()).find("batch 0 slot 0 is not the genome this run plans"),
              std::string::npos)
        << e.what();
  }
}

TEST(Archive, ACellIsReplacedOnlyByAStrictlyBetterGenome) {
  Archive a(grid());
  const Genome g1{{0.1}}, g2{{0.2}}, g3{{0.3}}, g4{{0.4}};
  EXPECT_TRUE(a.offer(g1, {0.1, 0.1}, 1.0));  // empty cell (0, 0)
  EXPECT_FALSE(a.offer(g2, {0.15, 0.05}, 1.0)) << "a tie keeps the elite";
  EXPECT_FALSE(a.offer(g3, {0.0, 0.0}, 0.5));
  ASSERT_EQ(a.filled(), 1u);
  EXPECT_EQ(a.elite(0).genome.genes, g1.genes);
  EXPECT_TRUE(a.offer(g4, {0.19, 0.19}, 1.0 + 1e-12));
  EXPECT_EQ(a.elite(0).genome.genes, g4.genes);
  EXPECT_EQ(a.elite(0).descriptor, (std::vector<double>{0.19, 0.19}));
  EXPECT_TRUE(a.offer(g2, {1.0, 0.0}, -5.0));  // cell (4, 0): the last bin holds 1
  EXPECT_TRUE(a.offer(g3, {0.0, 0.2}, -6.0));  // cell (0, 1): a bin starts at its edge
  ASSERT_EQ(a.filled(), 3u);
  // Row-major: (0,0), (0,1), (4,0).
  EXPECT_EQ(a.elite(0).cell, (std::vector<int>{0, 0}));
  EXPECT_EQ(a.elite(1).cell, (std::vector<int>{0, 1}));
  EXPECT_EQ(a.elite(2).cell, (std::vector<int>{4, 0}));
  EXPECT_THROW(a.offer(g1, {1.5, 0.0}, 9.0), std::invalid_argument);
}

TEST(MapElitesMeta, RoundTripsThroughTheJournal) {
  std::string tmpl = (fs::temp_directory_path() / "orni_map_elites_meta_XXXXXX").string();
  ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
  MapElitesSettings s = settings(1234);
  s.spec = {{"flap_hz", "stroke_us", "phase_rad"}, {8, 8, 8}, {0.25, 0, -kPi}, {4, 375, kPi}};
  s.sigma_iso = 0.1 / 3;
  const std::string path = tmpl + "/m.db";
  {
    Journal j = Journal::create(path, {}, 42, map_elites_meta(s));
  }
  const MapElitesSettings back = map_elites_from_meta(Journal::open_read_only(path));
  EXPECT_EQ(back.seed, 42u);
  EXPECT_EQ(back.budget, 1234);
  EXPECT_EQ(back.batch_size, s.batch_size);
  EXPECT_EQ(back.initial_batches, s.initial_batches);
  EXPECT_EQ(back.sigma_iso, s.sigma_iso);
  EXPECT_EQ(back.sigma_line, s.sigma_line);
  EXPECT_EQ(back.spec.names, s.spec.names);
  EXPECT_EQ(back.spec.bins, s.spec.bins);
  EXPECT_EQ(back.spec.lo, s.spec.lo);
  EXPECT_EQ(back.spec.hi, s.spec.hi);
  fs::remove_all(tmpl);
}

// ---- behaviour descriptors, against hand-computed values --------------------------------

TEST(Behaviour, FirstHarmonicOfASine) {
  std::vector<double> x;
  for (int i = 0; i < 16; ++i) x.push_back(3 + 2 * std::sin(2 * kPi * i / 16 + 0.7));
  const Harmonic h = first_harmonic(x);
  EXPECT_NEAR(h.amplitude, 2.0, 1e-12);
  EXPECT_NEAR(h.phase_rad, 0.7, 1e-12);
  // A second harmonic and the mean do not leak into the first.
  for (int i = 0; i < 16; ++i) x[i] += 5 * std::cos(4 * kPi * i / 16);
  EXPECT_NEAR(first_harmonic(x).amplitude, 2.0, 1e-12);
  // cos is sin shifted by pi / 2.
  std::vector<double> c;
  for (int i = 0; i < 10; ++i) c.push_back(std::cos(2 * kPi * i / 10));
  EXPECT_NEAR(first_harmonic(c).phase_rad, kPi / 2, 1e-12);
}

// The default simulated rig's limits: 1125..1875 us about 1500, 4800 us/s.
ServoLimitSet rig_limits() {
  return {{{1125, 1875, 1500, 4800}, {1125, 1875, 1500, 4800}, {1125, 1875, 1500, 4800}}};
}

TEST(Behaviour, ADirectSineGenomeAsPlayed) {
  // A_c = 20 (g + 1) / 2 rad/s, phi_c = pi g, f = 0.25 + 3.75 (g6 + 1) / 2 Hz:
  // flap A0 = 4 rad/s at phi0 = 0.1 pi, sweep still, pitch A2 = 2 rad/s at phi2 = 0.6 pi, 2.125 Hz.
  const Genome g{{-0.6, 0.1, -1.0, 0.0, -0.8, 0.6, 0.0}};
  const Pattern p = Pattern::decode(PatternKind::sine, g, PatternRanges{});
  const ChannelMap map = default_channel_map(true);
  const TableBuild t = build_servo_table(p, map, rig_limits(), 1000, TablePolicy::scale);
  ASSERT_FALSE(t.refused) << t.reason;
  ASSERT_EQ(t.scale, 1.0) << "fits unscaled: peak 4 rad/s x 573 us/rad = 2292 us/s";
  ASSERT_EQ(t.table.size(), 471u);  // lround(1 / 2.125 s / 1 ms)
  const auto b = table_behaviour(t, map, rig_limits(), true);
  ASSERT_TRUE(b);
  EXPECT_DOUBLE_EQ(b->flap_hz, 1.0 / 0.471);  // the period as played: 471 ticks
  // Displacement A / w (cos phi - cos(w t + phi)): amplitude A / (2 pi f), 0.1 deg per us.
  const double us_per_rad = 180.0 / kPi / 0.1;
  EXPECT_NEAR(b->stroke_us, 4.0 / (2 * kPi * 2.125) * us_per_rad, 0.5);  // 171.66 us, rounding
  EXPECT_NEAR(b->phase_rad, 0.5 * kPi, 0.01);  // phi2 - phi0

  const RepertoireSpec spec = behaviour_spec(PatternKind::sine, PatternRanges{}, rig_limits(), map,
                                             true, {8, 8, 8});
  EXPECT_EQ(spec.names, (std::vector<std::string>{"flap_hz", "stroke_us", "phase_rad"}));
  EXPECT_EQ(spec.lo, (std::vector<double>{0.25, 0.0, -kPi}));
  EXPECT_EQ(spec.hi, (std::vector<double>{4.0, 375.0, kPi}));
  const std::vector<double> d = normalise(spec, *b);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_NEAR(d[0], (1.0 / 0.471 - 0.25) / 3.75, 1e-12);
  EXPECT_NEAR(d[1], 171.66 / 375.0, 0.5 / 375);
  EXPECT_NEAR(d[2], 0.75, 0.01 / (2 * kPi));
}

TEST(Behaviour, ScaledToFitTheStrokeIsWhatIsPlayed) {
  // Flap 20 rad/s at 1 Hz would need 1824 us of stroke; the scale policy plays it at 375 us / peak.
  const Genome g{{1.0, 0.0, -1.0, 0.0, -1.0, 0.0, -1.0 + 2 * 0.75 / 3.75}};
  const Pattern p = Pattern::decode(PatternKind::sine, g, PatternRanges{});
  const ChannelMap map = default_channel_map(true);
  const TableBuild t = build_servo_table(p, map, rig_limits(), 1000, TablePolicy::scale);
  ASSERT_FALSE(t.refused) << t.reason;
  ASSERT_LT(t.scale, 1.0);
  const auto b = table_behaviour(t, map, rig_limits(), true);
  ASSERT_TRUE(b);
  EXPECT_NEAR(b->flap_hz, 1.0, 1e-9);
  EXPECT_NEAR(b->stroke_us, t.scale * 20.0 / (2 * kPi) * 180.0 / kPi / 0.1, 0.5);
  EXPECT_LE(b->stroke_us, 375.5);
}

TEST(Behaviour, TheCableModelFlapsWithTheMeanOfItsStrutsAndPitchesWithTheirDifference) {
  // Struts 1 and 2 at A = 0.1 m/s (g = -0.99), strut 1 at phase 0, strut 2 at pi / 2, 2.125 Hz.
  // With a = sin(w t), b = sin(w t + pi / 2): (a + b) / 2 = cos(pi / 4) sin(w t + pi / 4) and
  // (a - b) / 2 = sin(-pi / 4) cos(w t + pi / 4) = cos(pi / 4) sin(w t + pi / 4 - pi / 2).
  const Genome g{{-1.0, 0.0, -0.99, 0.0, -0.99, 0.5, 0.0}};
  const Pattern p = Pattern::decode(PatternKind::sine, g, PatternRanges{});
  const ChannelMap map = default_channel_map(false);
  const TableBuild t = build_servo_table(p, map, rig_limits(), 1000, TablePolicy::scale);
  ASSERT_FALSE(t.refused) << t.reason;
  ASSERT_EQ(t.scale, 1.0);
  const auto b = table_behaviour(t, map, rig_limits(), false);
  ASSERT_TRUE(b);
  const double strut_us = 0.1 / (2 * kPi * 2.125) / 60e-6;  // 124.8 us
  EXPECT_NEAR(b->stroke_us, strut_us * std::cos(kPi / 4), 0.5);
  EXPECT_NEAR(b->phase_rad, -kPi / 2, 0.01);
}

TEST(Behaviour, ARefusedTableHasNoBehaviour) {
  TableBuild t;
  t.refused = true;
  EXPECT_FALSE(table_behaviour(t, default_channel_map(true), rig_limits(), true));
}

}  // namespace
}  // namespace orni::evolve
