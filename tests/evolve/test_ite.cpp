// Intelligent Trial and Error (evolve/optimizer.hpp, ite and ite-bobyqa) and its Gaussian
// process (evolve/gp.hpp): the posterior against hand-computed values; against a fake stand
// whose optimum is an elite the simulator's prior ranks low, ITE measures that elite; past the
// grid, ite-bobyqa refines beyond the best elite; runs are deterministic, a stopped run replayed
// from its journal ends as one never stopped, and a repertoire that does not fit is one line.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <memory>

#include "evolve/gp.hpp"
#include "evolve/optimizer.hpp"

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;

// --- The Gaussian process ---

TEST(Gp, TheMatern52KernelIsTheFormulasValues) {
  const GpKernel k{0.4, 1.0, 0.001};
  EXPECT_DOUBLE_EQ(matern52(k, 0.0), 1.0);
  // (1 + sqrt5 + 5/3) exp(-sqrt5) at r = l; at r = 0.3: s = sqrt5 x 0.75.
  EXPECT_NEAR(matern52(k, 0.4), 0.52399410883182, 1e-13);
  EXPECT_NEAR(matern52(k, 0.3), 0.67564780001866, 1e-13);
  EXPECT_NEAR(matern52(GpKernel{0.4, 2.5, 0.001}, 0.3), 2.5 * 0.67564780001866, 1e-12);
}

TEST(Gp, WithNoDataThePosteriorIsThePrior) {
  const Gp gp(2, GpKernel{0.4, 1.0, 0.001});
  const Gp::Posterior p = gp.predict({0.3, 0.7});
  EXPECT_EQ(p.mean, 0.0);
  EXPECT_EQ(p.variance, 1.0);
}

TEST(Gp, OnePointsPosteriorIsTheClosedForm) {
  // mean = k y / (1 + noise), variance = 1 - k^2 / (1 + noise), k = k(0.3).
  Gp gp(1, GpKernel{0.4, 1.0, 0.001});
  gp.add({0.2}, 0.5);
  const double k = 0.67564780001866;
  const Gp::Posterior p = gp.predict({0.5});
  EXPECT_NEAR(p.mean, k * 0.5 / 1.001, 1e-12);
  EXPECT_NEAR(p.variance, 1 - k * k / 1.001, 1e-12);
  // At the point itself: noise / (1 + noise) of the variance is left.
  const Gp::Posterior at = gp.predict({0.2});
  EXPECT_NEAR(at.mean, 0.5 / 1.001, 1e-12);
  EXPECT_NEAR(at.variance, 1 - 1 / 1.001, 1e-12);
}

TEST(Gp, TwoPointsPosteriorIsTheTwoByTwoInverse) {
  // x = 0.1 and 0.5 (0.4 apart), observed 0.3 and -0.2; predicted at 0.2 (0.1 and 0.3 away).
  const GpKernel kern{0.4, 1.0, 0.001};
  Gp gp(1, kern);
  gp.add({0.1}, 0.3);
  gp.add({0.5}, -0.2);
  const double a = 1.001, b = 0.52399410883182;  // K = [[a, b], [b, a]]
  const double det = a * a - b * b;
  const double k1 = matern52(kern, 0.1), k2 = 0.67564780001866;
  // alpha = K^-1 y, v = K^-1 k, written out.
  const double al1 = (a * 0.3 - b * -0.2) / det, al2 = (-b * 0.3 + a * -0.2) / det;
  const double v1 = (a * k1 - b * k2) / det, v2 = (-b * k1 + a * k2) / det;
  const Gp::Posterior p = gp.predict({0.2});
  EXPECT_NEAR(p.mean, k1 * al1 + k2 * al2, 1e-12);
  EXPECT_NEAR(p.variance, 1 - (k1 * v1 + k2 * v2), 1e-12);
}

TEST(Gp, ThreePointsInTwoDimensions) {
  // Solved by hand (Gaussian elimination of the 3 x 3 system, 15 digits).
  Gp gp(2, GpKernel{0.4, 1.0, 0.001});
  gp.add({0.1, 0.2}, 0.25);
  gp.add({0.7, 0.4}, -0.4);
  gp.add({0.3, 0.9}, 0.1);
  const Gp::Posterior p = gp.predict({0.4, 0.5});
  EXPECT_NEAR(p.mean, -0.0871769194272673, 1e-12);
  EXPECT_NEAR(p.variance, 0.36429874513964, 1e-12);
}

TEST(Gp, AnInputOfTheWrongSizeIsRefused) {
  Gp gp(2, GpKernel{});
  EXPECT_THROW(gp.add({0.1}, 1.0), std::invalid_argument);
  EXPECT_THROW(gp.predict({0.1, 0.2, 0.3}), std::invalid_argument);
  EXPECT_THROW(Gp(2, GpKernel{0.0, 1.0, 0.001}), std::invalid_argument);
}

// --- ITE over a fake repertoire ---

// An 8 x 8 map over two descriptors; elite (i, j) at descriptor ((i + .5) / 8, (j + .5) / 8) has
// the genome g0 = 2 d0 - 1, g2 = 2 d1 - 1 (two amplitude genes), the others 0. Fitnesses are
// bumps h exp(-|(g0, g2) - (a, b)|^2 / 0.05): a bump's neighbour elite, 0.25 away, has 0.29 of it.
constexpr int kBins = 8;
double bump(const Genome& g, double h, double a, double b) {
  const double d2 = (g.genes[0] - a) * (g.genes[0] - a) + (g.genes[2] - b) * (g.genes[2] - b);
  return h * std::exp(-d2 / 0.05);
}
Genome elite_genome(int i, int j) {
  Genome g{std::vector<double>(7, 0.0)};
  g.genes[0] = 2 * (i + 0.5) / kBins - 1;
  g.genes[2] = 2 * (j + 0.5) / kBins - 1;
  return g;
}
// The simulator's fitness: 2.0 at elite (1, 6), genes (-0.625, 0.625), and 1.9 at elite (6, 1),
// genes (0.625, -0.625).
std::shared_ptr<Repertoire> map_of_two_bumps() {
  auto r = std::make_shared<Repertoire>();
  r->spec = RepertoireSpec{{"a", "b"}, {kBins, kBins}, {0, 0}, {1, 1}};
  for (int i = 0; i < kBins; ++i) {
    for (int j = 0; j < kBins; ++j) {
      Elite e;
      e.cell = {i, j};
      e.descriptor = {(i + 0.5) / kBins, (j + 0.5) / kBins};
      e.genome = elite_genome(i, j);
      e.fitness = bump(e.genome, 2.0, -0.625, 0.625) + bump(e.genome, 1.9, 0.625, -0.625);
      r->elites.push_back(e);
    }
  }
  r->evaluations = 1000;
  return r;
}

// The stand: the simulator's first bump lifts 1.0 there, the second 2.0 at (a, b).
class Stand : public Evaluator {
 public:
  Stand(double a, double b) : a_(a), b_(b) {}
  bool deterministic() const override { return true; }
  std::size_t gene_count() const override { return 7; }
  std::string describe() const override { return "stand"; }
  int calls = 0;

 protected:
  std::vector<Result> do_evaluate(std::span<const Candidate> batch) override {
    std::vector<Result> out;
    for (const Candidate& c : batch) {
      Result r;
      r.fitness = bump(c.genome, 1.0, -0.625, 0.625) + bump(c.genome, 2.0, a_, b_);
      r.outcome = "completed";
      out.push_back(r);
      ++calls;
    }
    return out;
  }

 private:
  double a_, b_;
};

class IteTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_ite_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  Journal journal(const std::string& name) {
    return Journal::create((dir_ / name).string(), {{"k", "v"}}, 3);
  }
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
  static double best_of(const Journal& j) {
    double best = -1e300;
    for (int g = 0; g <= j.last_generation(); ++g) best = std::max(best, j.generation(g)[0].result->fitness);
    return best;
  }
  OptimizerSettings settings(OptimizerKind k, int budget) const {
    OptimizerSettings s;
    s.kind = k;
    s.budget = budget;
    s.seed = 5;
    s.repertoire = map_of_two_bumps();
    return s;
  }
  fs::path dir_;
  std::atomic<bool> no_stop_{false};
};

TEST_F(IteTest, TheSimulatorsBestFallsShortAndTheStandsBestEliteIsTheNextTrial) {
  // The simulator's best, measured first, lifts half what it said; the stand's best is the
  // simulator's second, at 2.0 exactly, and ITE stays there.
  Stand stand(0.625, -0.625);
  Journal j = journal("a.db");
  const OptimizerSettings s = settings(OptimizerKind::ite, 30);
  EXPECT_EQ(run_optimizer(j, stand, s, {}, no_stop_), RunStatus::finished);
  EXPECT_EQ(stand.calls, 30);
  EXPECT_EQ(j.generation(0)[0].genome.genes, elite_genome(1, 6).genes);
  EXPECT_EQ(j.generation(1)[0].genome.genes, elite_genome(6, 1).genes);
  EXPECT_EQ(j.generation(0)[0].result->fitness, 1.0 + bump(elite_genome(1, 6), 2.0, 0.625, -0.625));
  EXPECT_EQ(best_of(j), 2.0 + bump(elite_genome(6, 1), 1.0, -0.625, 0.625));
  EXPECT_EQ(j.generation(29)[0].genome.genes, elite_genome(6, 1).genes);
  // Every trial is an elite of the map.
  for (int g = 0; g <= j.last_generation(); ++g) {
    const Genome x = j.generation(g)[0].genome;
    bool found = false;
    for (const Elite& e : s.repertoire->elites) found = found || e.genome.genes == x.genes;
    EXPECT_TRUE(found) << "trial " << g << " is no elite";
  }
}

TEST_F(IteTest, IteBobyqaRefinesPastTheGridsBestElite) {
  // The stand's peak (0.55, -0.55) lies between elites: the best of them, (6, 1) at (0.625,
  // -0.625), scores 2 exp(-2 x 0.075^2 / 0.05) = 1.597. ITE alone cannot beat it; ite-bobyqa
  // goes on from it to the peak.
  const Genome e61 = elite_genome(6, 1);
  const double grid_best = bump(e61, 2.0, 0.55, -0.55) + bump(e61, 1.0, -0.625, 0.625);
  Stand a(0.55, -0.55), b(0.55, -0.55);
  Journal ja = journal("ite.db"), jb = journal("ite-bobyqa.db");
  run_optimizer(ja, a, settings(OptimizerKind::ite, 80), {}, no_stop_);
  run_optimizer(jb, b, settings(OptimizerKind::ite_bobyqa, 80), {}, no_stop_);
  EXPECT_NEAR(best_of(ja), grid_best, 1e-12);
  EXPECT_GT(best_of(jb), 2 - 1e-3);
}

TEST_F(IteTest, TheSameSettingsRunTheSameTrials) {
  for (OptimizerKind k : {OptimizerKind::ite, OptimizerKind::ite_bobyqa}) {
    Stand a(0.3, -0.3), b(0.3, -0.3);
    Journal ja = journal(std::string(to_string(k)) + "1.db"), jb = journal(std::string(to_string(k)) + "2.db");
    OptimizerSettings s = settings(k, 40);
    s.remeasure_every = 6;
    run_optimizer(ja, a, s, {}, no_stop_);
    run_optimizer(jb, b, s, {}, no_stop_);
    EXPECT_EQ(rows(ja), rows(jb)) << to_string(k);
  }
}

TEST_F(IteTest, AStoppedRunReplayedFromItsJournalEndsAsOneNeverStopped) {
  for (OptimizerKind k : {OptimizerKind::ite, OptimizerKind::ite_bobyqa}) {
    for (int cut : {3, 17}) {
      const std::string name = std::string(to_string(k)) + "-" + std::to_string(cut);
      OptimizerSettings s = settings(k, 50);
      s.remeasure_every = 7;
      Journal whole = journal(name + "-whole.db");
      Stand s0(0.3, -0.3);
      run_optimizer(whole, s0, s, {}, no_stop_);
      Journal part = journal(name + "-part.db");
      std::atomic<bool> stop{false};
      Stand s1(0.3, -0.3), s2(0.3, -0.3);
      EXPECT_EQ(run_optimizer(part, s1, s, [&](const Progress& p) {
                  if (p.generation + 1 == cut) stop.store(true);
                }, stop),
                RunStatus::stopped);
      EXPECT_EQ(part.last_generation(), cut - 1);
      stop.store(false);
      EXPECT_EQ(run_optimizer(part, s2, s, {}, stop), RunStatus::finished);
      EXPECT_EQ(s1.calls + s2.calls, 50) << name << ": an evaluation made twice";
      EXPECT_EQ(rows(part), rows(whole)) << name;
    }
  }
}

TEST_F(IteTest, ARepertoireThatDoesNotFitIsOneLine) {
  int journals = 0;
  auto expect_refused = [&](const OptimizerSettings& s, const std::string& want) {
    Stand stand(0, 0);
    Journal j = journal("x" + std::to_string(++journals) + ".db");
    try {
      run_optimizer(j, stand, s, {}, no_stop_);
      ADD_FAILURE() << "no error for " << want;
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()), want);
    }
    EXPECT_EQ(stand.calls, 0) << want;
  };
  OptimizerSettings s = settings(OptimizerKind::ite, 10);
  s.pattern = PatternKind::bezier;
  expect_refused(s, "the repertoire holds sine patterns, the run bezier ones");
  s = settings(OptimizerKind::ite, 10);
  auto r = map_of_two_bumps();
  r->elites[9].genome.genes.push_back(0.0);
  s.repertoire = r;
  expect_refused(s, "the repertoire's elite 9 has 8 genes, the run's genomes 7");
  r = map_of_two_bumps();
  r->elites[3].descriptor = {0.5};
  s.repertoire = r;
  expect_refused(s, "the repertoire's elite 3 has 1 descriptors, its grid 2");
  s.repertoire = std::make_shared<Repertoire>();
  expect_refused(s, "the repertoire has no elites");
  s.repertoire = nullptr;
  expect_refused(s, "ite needs a repertoire");
  EXPECT_EQ(optimizer_from_string("ite-bobyqa"), OptimizerKind::ite_bobyqa);
  EXPECT_EQ(to_string(OptimizerKind::ite_bobyqa), "ite-bobyqa");
}

}  // namespace
}  // namespace orni::evolve
