#include "evolve/ga.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "evolve/individual.hpp"
#include "evolve/rng.hpp"

namespace orni::evolve {
namespace {

// Fake fitness known in advance: best genome is all genes 0.3.
double fake_fitness(const Genome& g) {
  double s = 0.0;
  for (double x : g.genes) s -= (x - 0.3) * (x - 0.3);
  return s;
}

Result ok_result(double fitness) {
  Result r;
  r.fitness = fitness;
  r.outcome = "completed";
  r.metrics = {{"height_m", fitness}};
  return r;
}

// Evaluates every individual that has no result yet (survivors keep their inherited one).
void evaluate(std::vector<Individual>& pop) {
  for (Individual& ind : pop)
    if (!ind.result) ind.result = ok_result(fake_fitness(ind.genome));
}

std::vector<Individual> evaluated_generation(const GaConfig& c, std::size_t genes,
                                             std::uint64_t seed, std::int64_t first_id = 0) {
  auto pop = initial_population(c, genes, seed, first_id);
  evaluate(pop);
  return pop;
}

std::vector<const Individual*> ranked(const std::vector<Individual>& pop) {
  std::vector<const Individual*> r;
  for (const Individual& ind : pop) r.push_back(&ind);
  std::sort(r.begin(), r.end(),
            [](const Individual* a, const Individual* b) { return ranks_before(*a, *b); });
  return r;
}

const Individual& by_id(const std::vector<Individual>& pop, std::int64_t id) {
  for (const Individual& ind : pop)
    if (ind.id == id) return ind;
  throw std::out_of_range("no individual " + std::to_string(id));
}

bool same_result(const std::optional<Result>& a, const std::optional<Result>& b) {
  if (a.has_value() != b.has_value()) return false;
  if (!a) return true;
  return a->fitness == b->fitness && a->ok == b->ok && a->outcome == b->outcome &&
         a->reason == b->reason && a->metrics == b->metrics;
}

bool same(const Individual& a, const Individual& b) {
  return a.id == b.id && a.generation == b.generation && a.slot == b.slot &&
         a.genome.genes == b.genome.genes && a.origin == b.origin && a.parent_a == b.parent_a &&
         a.parent_b == b.parent_b && same_result(a.result, b.result) && a.inherited == b.inherited;
}

bool same(const std::vector<Individual>& a, const std::vector<Individual>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!same(a[i], b[i])) return false;
  return true;
}

GaConfig small_config(int population, double parents, double replaced) {
  GaConfig c;
  c.population = population;
  c.parent_fraction = parents;
  c.replaced_fraction = replaced;
  return c;
}

// ---------------------------------------------------------------- Origin, ranks_before

TEST(Origin, RoundTripsAndRejectsUnknownNames) {
  EXPECT_EQ(to_string(Origin::random), "random");
  EXPECT_EQ(to_string(Origin::survivor), "survivor");
  EXPECT_EQ(to_string(Origin::crossover), "crossover");
  EXPECT_EQ(to_string(Origin::copy), "copy");
  for (Origin o : {Origin::random, Origin::survivor, Origin::crossover, Origin::copy})
    EXPECT_EQ(origin_from_string(to_string(o)), o);
  try {
    origin_from_string("mutant");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("mutant"), std::string::npos) << e.what();
  }
  EXPECT_THROW(origin_from_string(""), std::invalid_argument);
  EXPECT_THROW(origin_from_string("Random"), std::invalid_argument);
}

Individual with(int slot, std::optional<double> fitness, bool ok = true) {
  Individual ind;
  ind.slot = slot;
  if (fitness) {
    ind.result = ok_result(*fitness);
    ind.result->ok = ok;
    if (!ok) ind.result->reason = "exploded";
  }
  return ind;
}

TEST(RanksBefore, OkBeforeFailedWhateverTheFitness) {
  const Individual good_low = with(5, -100.0);
  const Individual failed_high = with(0, 1000.0, false);
  EXPECT_TRUE(ranks_before(good_low, failed_high));
  EXPECT_FALSE(ranks_before(failed_high, good_low));
}

TEST(RanksBefore, UnevaluatedRankAfterEveryOkOne) {
  const Individual none = with(0, std::nullopt);
  const Individual ok = with(9, -1e9);
  EXPECT_TRUE(ranks_before(ok, none));
  EXPECT_FALSE(ranks_before(none, ok));
  // Failed and unevaluated are both "not ok": lower slot first.
  const Individual failed = with(3, 5.0, false);
  EXPECT_TRUE(ranks_before(none, failed));
  EXPECT_FALSE(ranks_before(failed, none));
  const Individual late_none = with(7, std::nullopt);
  EXPECT_TRUE(ranks_before(failed, late_none));
}

TEST(RanksBefore, HigherFitnessFirstThenLowerSlot) {
  EXPECT_TRUE(ranks_before(with(8, 2.0), with(1, 1.0)));
  EXPECT_FALSE(ranks_before(with(1, 1.0), with(8, 2.0)));
  EXPECT_TRUE(ranks_before(with(2, 1.5), with(3, 1.5)));
  EXPECT_FALSE(ranks_before(with(3, 1.5), with(2, 1.5)));
  EXPECT_FALSE(ranks_before(with(2, 1.5), with(2, 1.5)));  // irreflexive
  // Failed ones do not compare by fitness.
  EXPECT_TRUE(ranks_before(with(1, -5.0, false), with(2, 5.0, false)));
}

TEST(RanksBefore, IsATotalOrderEvenWithNaN) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<Individual> v = {with(0, 1.0), with(1, nan),          with(2, 3.0, false),
                               with(3, 1.0), with(4, std::nullopt), with(5, 7.0),
                               with(6, nan), with(7, -2.0)};
  for (const auto& a : v)
    for (const auto& b : v) {
      if (a.slot == b.slot) {
        EXPECT_FALSE(ranks_before(a, b));
      } else {
        EXPECT_NE(ranks_before(a, b), ranks_before(b, a)) << a.slot << " vs " << b.slot;
      }
    }
  std::sort(v.begin(), v.end(), ranks_before);
  std::vector<int> order;
  for (const auto& ind : v) order.push_back(ind.slot);
  // ok by fitness (ties by slot), ok-but-NaN, then not-ok by slot.
  EXPECT_EQ(order, (std::vector<int>{5, 0, 3, 7, 1, 6, 2, 4}));
}

// ---------------------------------------------------------------- validate

TEST(GaValidate, AcceptsTheDefaultsAndSmallConsistentConfigs) {
  EXPECT_NO_THROW(validate(GaConfig{}));
  EXPECT_NO_THROW(validate(small_config(10, 0.2, 0.4)));
  EXPECT_NO_THROW(validate(small_config(2, 1.0, 0.0)));  // no offspring: everyone survives
  EXPECT_NO_THROW(validate(small_config(4, 0.5, 0.5)));
  GaConfig direct;
  direct.gene_limit = kNoGeneLimit;  // the direct model's genes are not limited
  EXPECT_NO_THROW(validate(direct));
  direct.gene_limit = 3.0;
  EXPECT_NO_THROW(validate(direct));
}

TEST(GaValidate, RejectsBadConfigsNamingTheField) {
  struct Case {
    std::function<void(GaConfig&)> set;
    std::string field;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<Case> cases = {
      {[](GaConfig& c) { c.population = 1; }, "population"},
      {[](GaConfig& c) { c.population = 0; }, "population"},
      {[](GaConfig& c) { c.population = -5; }, "population"},
      {[](GaConfig& c) { c.parent_fraction = -0.1; }, "parent_fraction"},
      {[](GaConfig& c) { c.parent_fraction = 1.5; }, "parent_fraction"},
      {[nan](GaConfig& c) { c.parent_fraction = nan; }, "parent_fraction"},
      {[](GaConfig& c) { c.replaced_fraction = 1.2; }, "replaced_fraction"},
      {[](GaConfig& c) { c.replaced_fraction = -0.2; }, "replaced_fraction"},
      // 1 parent of 10: no mating of two different parents.
      {[](GaConfig& c) {
         c.population = 10;
         c.parent_fraction = 0.1;
       },
       "parent_fraction"},
      // 3 offspring of 10: matings make two.
      {[](GaConfig& c) {
         c.population = 10;
         c.replaced_fraction = 0.3;
       },
       "replaced_fraction"},
      // Parents would be among the replaced.
      {[](GaConfig& c) {
         c.parent_fraction = 0.6;
         c.replaced_fraction = 0.6;
       },
       "replaced_fraction"},
      {[](GaConfig& c) { c.crossover_rate = 1.1; }, "crossover_rate"},
      {[](GaConfig& c) { c.crossover_rate = -0.5; }, "crossover_rate"},
      {[](GaConfig& c) { c.mutations_per_genome = -1; }, "mutations_per_genome"},
      {[inf](GaConfig& c) { c.mutations_per_genome = inf; }, "mutations_per_genome"},
      {[](GaConfig& c) { c.mutation_range = 0; }, "mutation_range"},
      {[](GaConfig& c) { c.mutation_range = -2; }, "mutation_range"},
      {[nan](GaConfig& c) { c.mutation_range = nan; }, "mutation_range"},
      {[](GaConfig& c) { c.mutation_scale = 0; }, "mutation_scale"},
      {[inf](GaConfig& c) { c.mutation_scale = inf; }, "mutation_scale"},
      {[](GaConfig& c) { c.gene_limit = 0.5; }, "gene_limit"},
      {[](GaConfig& c) { c.gene_limit = 0; }, "gene_limit"},
      {[inf](GaConfig& c) { c.gene_limit = -inf; }, "gene_limit"},
      {[nan](GaConfig& c) { c.gene_limit = nan; }, "gene_limit"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    GaConfig c;
    cases[i].set(c);
    try {
      validate(c);
      ADD_FAILURE() << "case " << i << " (" << cases[i].field << ") accepted";
    } catch (const std::invalid_argument& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(cases[i].field), std::string::npos) << "case " << i << ": " << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    }
  }
}

TEST(GaValidate, MessageCarriesTheValue) {
  GaConfig c;
  c.parent_fraction = 1.25;
  try {
    validate(c);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("1.25"), std::string::npos) << e.what();
  }
  c = GaConfig{};
  c.population = 1;
  try {
    validate(c);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("population is 1"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------- initial population

TEST(InitialPopulation, UniformGenesFromStreamZeroInSlotAndGeneOrder) {
  GaConfig c;
  const auto pop = initial_population(c, 7, 99, 1000);
  ASSERT_EQ(pop.size(), 100U);
  Rng replay(99, 0);
  double lo = 1, hi = -1;
  for (std::size_t s = 0; s < pop.size(); ++s) {
    const Individual& ind = pop[s];
    EXPECT_EQ(ind.id, 1000 + static_cast<std::int64_t>(s));
    EXPECT_EQ(ind.slot, static_cast<int>(s));
    EXPECT_EQ(ind.generation, 0);
    EXPECT_EQ(ind.origin, Origin::random);
    EXPECT_EQ(ind.parent_a, -1);
    EXPECT_EQ(ind.parent_b, -1);
    EXPECT_FALSE(ind.result.has_value());
    EXPECT_FALSE(ind.inherited);
    ASSERT_EQ(ind.genome.genes.size(), 7U);
    for (double g : ind.genome.genes) {
      EXPECT_EQ(g, replay.uniform(-1.0, 1.0));
      lo = std::min(lo, g);
      hi = std::max(hi, g);
    }
  }
  EXPECT_LT(lo, -0.95);
  EXPECT_GT(hi, 0.95);
  EXPECT_TRUE(same(pop, initial_population(c, 7, 99, 1000)));
  EXPECT_FALSE(same(pop, initial_population(c, 7, 100, 1000)));
}

TEST(InitialPopulation, RejectsABadConfig) {
  GaConfig c;
  c.population = 1;
  EXPECT_THROW(initial_population(c, 7, 1, 0), std::invalid_argument);
}

// ---------------------------------------------------------------- selection

TEST(Selection, PaperDefaultsSixtySurvivorsFortyOffspringEachTopFortyOnce) {
  // The paper's settings at both ends of the crossover rate (its 0.8 is Crossover.*'s): every
  // mating is a crossover at 1 and a copy at 0, and the matings, drawn before any crossover
  // draw, are the same pairs at either rate.
  std::map<std::uint64_t, std::vector<std::int64_t>> mated;  // seed: the children's parent_a
  for (const double rate : {0.0, 1.0}) {
    GaConfig c;
    c.crossover_rate = rate;
    const Origin want = rate == 1.0 ? Origin::crossover : Origin::copy;
    for (std::uint64_t seed : {1U, 2U, 3U}) {
      const auto gen0 = evaluated_generation(c, 7, seed);
      const auto r = ranked(gen0);
      const auto next = next_generation(c, gen0, seed, 100);
      ASSERT_EQ(next.size(), 100U);
      for (int s = 0; s < 100; ++s) {
        EXPECT_EQ(next[s].slot, s);
        EXPECT_EQ(next[s].id, 100 + s);
        EXPECT_EQ(next[s].generation, 1);
      }
      for (int s = 0; s < 60; ++s) {
        EXPECT_EQ(next[s].origin, Origin::survivor);
        EXPECT_EQ(next[s].parent_a, r[s]->id) << "slot " << s;
        EXPECT_EQ(next[s].parent_b, -1);
        EXPECT_EQ(next[s].genome.genes, r[s]->genome.genes);
        if (s > 0) {
          EXPECT_GE(next[s - 1].result->fitness, next[s].result->fitness);
        }
      }
      // Independently of ranks_before: survivors are exactly the 60 best fitnesses.
      std::vector<double> fit;
      for (const auto& ind : gen0) fit.push_back(ind.result->fitness);
      std::sort(fit.rbegin(), fit.rend());
      for (int s = 0; s < 60; ++s) EXPECT_EQ(next[s].result->fitness, fit[s]);

      std::set<std::int64_t> top40;
      for (int k = 0; k < 40; ++k) top40.insert(r[k]->id);
      std::map<std::int64_t, int> uses;
      for (int k = 0; k < 20; ++k) {
        const Individual& c1 = next[60 + 2 * k];
        const Individual& c2 = next[61 + 2 * k];
        ASSERT_EQ(c1.origin, want);
        EXPECT_EQ(c1.origin, c2.origin);
        const std::int64_t a = c1.parent_a;
        const std::int64_t b = c2.parent_a;
        EXPECT_NE(a, b) << "a mating of one parent with itself";
        EXPECT_EQ(top40.count(a), 1U) << a;
        EXPECT_EQ(top40.count(b), 1U) << b;
        if (c1.origin == Origin::crossover) {
          EXPECT_EQ(c1.parent_b, b);
          EXPECT_EQ(c2.parent_b, a);
        } else {
          EXPECT_EQ(c1.parent_b, -1);
          EXPECT_EQ(c2.parent_b, -1);
        }
        ++uses[a];
        ++uses[b];
        for (const Individual* ch : {&c1, &c2}) {
          EXPECT_FALSE(ch->result.has_value());
          EXPECT_FALSE(ch->inherited);
        }
      }
      std::vector<std::int64_t> parents;
      for (int s = 60; s < 100; ++s) parents.push_back(next[s].parent_a);
      if (rate == 0.0) {
        mated[seed] = parents;
      } else {
        EXPECT_EQ(parents, mated[seed]) << "seed " << seed;
      }
      EXPECT_EQ(uses.size(), 40U);
      for (const auto& [id, n] : uses) EXPECT_EQ(n, 1) << "parent " << id;
    }
  }
}

// Collects, per pair of offspring, its two parent ids (child 1's parent_a, child 2's parent_a).
std::vector<std::pair<std::int64_t, std::int64_t>> pairs_of(const GaConfig& c,
                                                            const std::vector<Individual>& next) {
  const int n_replaced = static_cast<int>(std::lround(c.replaced_fraction * c.population));
  std::vector<std::pair<std::int64_t, std::int64_t>> p;
  for (int s = c.population - n_replaced; s + 1 < c.population; s += 2)
    p.emplace_back(next[s].parent_a, next[s + 1].parent_a);
  return p;
}

TEST(Selection, TwoParentsFourOffspringEachParentTwice) {
  const GaConfig c = small_config(10, 0.2, 0.4);
  for (std::uint64_t seed = 0; seed < 50; ++seed) {
    const auto gen0 = evaluated_generation(c, 7, seed);
    const auto r = ranked(gen0);
    const auto next = next_generation(c, gen0, seed, 10);
    for (int s = 0; s < 6; ++s) EXPECT_EQ(next[s].origin, Origin::survivor);
    std::map<std::int64_t, int> uses;
    for (const auto& [a, b] : pairs_of(c, next)) {
      EXPECT_NE(a, b);
      ++uses[a];
      ++uses[b];
    }
    ASSERT_EQ(uses.size(), 2U);
    EXPECT_EQ(uses[r[0]->id], 2);
    EXPECT_EQ(uses[r[1]->id], 2);
  }
}

// An odd number of parents with several repetitions makes pairs that straddle two shuffles,
// where the same parent can come up twice: those must be repaired, keeping the counts even.
TEST(Selection, OddParentCountNeverMatesAParentWithItselfAndStaysEven) {
  struct Shape {
    int n;
    double parents, replaced;
  };
  for (const Shape sh : {Shape{10, 0.3, 0.6}, Shape{20, 0.15, 0.8}, Shape{12, 0.25, 0.5}}) {
    const GaConfig c = small_config(sh.n, sh.parents, sh.replaced);
    const int n_parents = static_cast<int>(std::lround(sh.parents * sh.n));
    const int n_replaced = static_cast<int>(std::lround(sh.replaced * sh.n));
    const int lo = n_replaced / n_parents;
    const int hi = (n_replaced + n_parents - 1) / n_parents;
    for (std::uint64_t seed = 0; seed < 300; ++seed) {
      const auto gen0 = evaluated_generation(c, 5, seed);
      const auto r = ranked(gen0);
      const auto next = next_generation(c, gen0, seed, 100);
      std::map<std::int64_t, int> uses;
      for (const auto& [a, b] : pairs_of(c, next)) {
        ASSERT_NE(a, b) << "n " << sh.n << " seed " << seed;
        ++uses[a];
        ++uses[b];
      }
      int total = 0;
      for (int k = 0; k < n_parents; ++k) {
        const int u = uses.count(r[k]->id) ? uses[r[k]->id] : 0;
        EXPECT_GE(u, lo);
        EXPECT_LE(u, hi);
        total += u;
      }
      EXPECT_EQ(total, n_replaced) << "a parent from outside the top " << n_parents;
    }
  }
}

TEST(Selection, BottomFortyPercentNeverSurviveNorParent) {
  const GaConfig c;
  for (std::uint64_t seed = 10; seed < 30; ++seed) {
    const auto gen0 = evaluated_generation(c, 31, seed);
    const auto r = ranked(gen0);
    std::set<std::int64_t> bottom;
    for (int k = 60; k < 100; ++k) bottom.insert(r[k]->id);
    const auto next = next_generation(c, gen0, seed, 100);
    for (const auto& ind : next) {
      EXPECT_EQ(bottom.count(ind.parent_a), 0U) << "slot " << ind.slot;
      EXPECT_EQ(bottom.count(ind.parent_b), 0U) << "slot " << ind.slot;
    }
  }
}

TEST(Selection, FailedEvaluationsRankLastWhateverTheirFitness) {
  const GaConfig c;
  auto gen0 = evaluated_generation(c, 7, 5);
  // The ten best become failures (exploded) with a huge stale fitness.
  const auto r = ranked(gen0);
  std::set<std::int64_t> failed;
  for (int k = 0; k < 10; ++k) failed.insert(r[k]->id);
  for (auto& ind : gen0)
    if (failed.count(ind.id)) {
      ind.result->ok = false;
      ind.result->fitness = 1e9;
      ind.result->reason = "exploded";
    }
  const auto next = next_generation(c, gen0, 5, 100);
  for (const auto& ind : next) {
    EXPECT_EQ(failed.count(ind.parent_a), 0U);
    EXPECT_EQ(failed.count(ind.parent_b), 0U);
    if (ind.result) {
      EXPECT_TRUE(ind.result->ok);
    }
  }
}

// ---------------------------------------------------------------- crossover

TEST(Crossover, RateIsHonouredOverManyGenerations) {
  GaConfig c;
  c.mutations_per_genome = 0;
  auto pop = evaluated_generation(c, 7, 77);
  std::int64_t next_id = 100;
  int pairs = 0, crossed = 0;
  for (int g = 0; g < 150; ++g) {
    auto next = next_generation(c, pop, 77, next_id);
    next_id += c.population;
    for (int s = 60; s < 100; s += 2) {
      ++pairs;
      if (next[s].origin == Origin::crossover) ++crossed;
    }
    evaluate(next);
    pop = std::move(next);
  }
  ASSERT_GE(pairs, 2000);
  EXPECT_NEAR(static_cast<double>(crossed) / pairs, 0.8, 0.05);
  EXPECT_EQ(pop.front().generation, 150);
}

TEST(Crossover, RateZeroGivesExactCopiesOfOneParent) {
  GaConfig c;
  c.crossover_rate = 0;
  c.mutations_per_genome = 0;
  for (std::uint64_t seed = 0; seed < 10; ++seed) {
    const auto gen0 = evaluated_generation(c, 31, seed);
    const auto next = next_generation(c, gen0, seed, 100);
    for (int s = 60; s < 100; ++s) {
      EXPECT_EQ(next[s].origin, Origin::copy);
      EXPECT_EQ(next[s].parent_b, -1);
      EXPECT_EQ(next[s].genome.genes, by_id(gen0, next[s].parent_a).genome.genes);
    }
  }
}

TEST(Crossover, RateOneIsTwoPointWithComplementaryChildren) {
  GaConfig c;
  c.crossover_rate = 1;
  c.mutations_per_genome = 0;
  constexpr std::size_t kGenes = 7;
  int pairs = 0;
  double swapped = 0.0;
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    const auto gen0 = evaluated_generation(c, kGenes, seed);
    const auto next = next_generation(c, gen0, seed, 100);
    for (int s = 60; s < 100; s += 2) {
      const Individual& c1 = next[s];
      const Individual& c2 = next[s + 1];
      ASSERT_EQ(c1.origin, Origin::crossover);
      ASSERT_EQ(c2.origin, Origin::crossover);
      const auto& a = by_id(gen0, c1.parent_a).genome.genes;
      const auto& b = by_id(gen0, c1.parent_b).genome.genes;
      EXPECT_EQ(c2.parent_a, c1.parent_b);
      EXPECT_EQ(c2.parent_b, c1.parent_a);
      // Section taken from b: must be one contiguous run [i, j).
      std::vector<bool> from_b(kGenes);
      for (std::size_t k = 0; k < kGenes; ++k) {
        ASSERT_NE(a[k], b[k]);
        from_b[k] = c1.genome.genes[k] == b[k];
        EXPECT_EQ(c1.genome.genes[k], from_b[k] ? b[k] : a[k]) << "gene " << k;
        EXPECT_EQ(c2.genome.genes[k], from_b[k] ? a[k] : b[k]) << "gene " << k;
      }
      const auto first = std::find(from_b.begin(), from_b.end(), true);
      const auto after = std::find(first, from_b.end(), false);
      EXPECT_EQ(std::find(after, from_b.end(), true), from_b.end()) << "not two-point";
      const auto i = first - from_b.begin();
      const auto j = after - from_b.begin();
      ++pairs;
      swapped += static_cast<double>(j - i);
      // Two distinct interior cut points: never empty, never touching either end.
      EXPECT_GE(i, 1);
      EXPECT_LT(i, j);
      EXPECT_LE(j, static_cast<long>(kGenes) - 1);
    }
  }
  // Cut points uniform over the pairs 1 <= i < j <= n - 1: E[j - i] = n / 3 = 2.333 for n = 7.
  EXPECT_NEAR(swapped / pairs, 7.0 / 3.0, 0.1);
}

// The measured fault this guards against: with cut points drawn independently on 0..n, a
// "crossover" exchanged nothing (i == j) or everything (0, n) in 1/8 + 1/32 of matings for 7
// genes, so only 67.5 % of matings (77.3 % for 31 genes) really exchanged a section at the 80 %
// rate, while the origin labels still said 80 %. Here genes are compared position by position,
// with parents that differ in every gene, and every mating counts.
struct Exchanges {
  long matings = 0;
  long exchanged = 0;  // matings whose children hold a non-empty section of the other parent
};

Exchanges count_exchanges(const GaConfig& c, std::size_t genes, int seeds) {
  Exchanges e;
  for (int seed = 0; seed < seeds; ++seed) {
    // Every gene of every individual distinct, so two parents differ at every position.
    std::vector<Individual> gen(static_cast<std::size_t>(c.population));
    for (int s = 0; s < c.population; ++s) {
      gen[s].id = s;
      gen[s].slot = s;
      for (std::size_t k = 0; k < genes; ++k) {
        const auto serial = static_cast<double>(static_cast<std::size_t>(s) * genes + k + 1);
        const auto all = static_cast<double>(static_cast<std::size_t>(c.population) * genes);
        gen[s].genome.genes.push_back(-1.0 + 2.0 * serial / (all + 1.0));
      }
      gen[s].result = ok_result(std::sin(0.7 * s + seed));  // a different ranking per seed
    }
    const auto next = next_generation(c, gen, static_cast<std::uint64_t>(seed), c.population);
    const int first =
        c.population - static_cast<int>(std::lround(c.replaced_fraction * c.population));
    for (int s = first; s + 1 < c.population; s += 2) {
      const Individual& c1 = next[s];
      const Individual& c2 = next[s + 1];
      const auto& a = gen[c1.parent_a].genome.genes;  // ids are slots
      const auto& b = gen[c2.parent_a].genome.genes;
      std::vector<std::size_t> taken;  // positions where child 1 holds b's gene
      for (std::size_t k = 0; k < genes; ++k) {
        EXPECT_NE(a[k], b[k]);
        if (c1.genome.genes[k] == b[k]) {
          taken.push_back(k);
          EXPECT_EQ(c2.genome.genes[k], a[k]) << "children not complementary at " << k;
        } else {
          EXPECT_EQ(c1.genome.genes[k], a[k]) << "gene " << k << " from neither parent";
          EXPECT_EQ(c2.genome.genes[k], b[k]) << "children not complementary at " << k;
        }
      }
      ++e.matings;
      if (taken.empty()) {
        EXPECT_EQ(c1.origin, Origin::copy) << "a crossover exchanged nothing";
        continue;
      }
      ++e.exchanged;
      EXPECT_EQ(c1.origin, Origin::crossover);
      EXPECT_EQ(c2.origin, Origin::crossover);
      // One contiguous proper section, between two interior cut points.
      EXPECT_LT(taken.size(), genes) << "a crossover exchanged the whole genome";
      EXPECT_EQ(taken.back() - taken.front() + 1, taken.size()) << "not one section";
      EXPECT_GE(taken.front(), 1U);
      EXPECT_LE(taken.back(), genes - 2);
    }
  }
  return e;
}

TEST(Crossover, EightyPercentOfMatingsExchangeANonEmptyProperSection) {
  GaConfig c;  // the paper's crossover_rate 0.8
  c.mutations_per_genome = 0;
  for (std::size_t genes : {7U, 31U}) {
    const Exchanges e = count_exchanges(c, genes, 500);  // 500 x 20 matings
    ASSERT_EQ(e.matings, 10000);
    // Each mating exchanges a section with probability 0.8, independently: the count is
    // binomial(N, 0.8), sigma = sqrt(0.8 * 0.2 / N) = 0.004 for N = 10000. Accept 4 sigma
    // (0.016): a false alarm once in ~16000 seeds, and the old 0.675 / 0.773 fail it.
    const double n = static_cast<double>(e.matings);
    const double fraction = static_cast<double>(e.exchanged) / n;
    const double sigma = std::sqrt(0.8 * 0.2 / n);
    ::testing::Test::RecordProperty("exchanged_fraction_" + std::to_string(genes) + "_genes",
                                    std::to_string(fraction));
    EXPECT_NEAR(fraction, 0.8, 4 * sigma) << genes << " genes: " << e.exchanged << " of "
                                          << e.matings << " matings exchanged a section";
  }
}

TEST(Crossover, EveryMatingAtRateOneExchangesAndAtRateZeroNone) {
  GaConfig c;
  c.mutations_per_genome = 0;
  c.crossover_rate = 1;
  for (std::size_t genes : {3U, 7U, 31U}) {
    const Exchanges e = count_exchanges(c, genes, 50);
    EXPECT_EQ(e.exchanged, e.matings) << genes << " genes";
  }
  c.crossover_rate = 0;
  EXPECT_EQ(count_exchanges(c, 7, 50).exchanged, 0);
}

// Chi-square threshold for `df` degrees of freedom at upper tail ~1e-4 (z = 3.719), by the
// Wilson-Hilferty cube-root approximation (exact quantiles: 25.74, 42.58, 552.21 for df = 5,
// 14, 434; this gives 26.32, 42.92, 552.26, a little above, so a little lenient).
double chi_square_limit(double df) {
  const double z = 3.719;
  const double t = 1.0 - 2.0 / (9.0 * df) + z * std::sqrt(2.0 / (9.0 * df));
  return df * t * t * t;
}

TEST(CrossoverCuts, UniformOverPairsOfDistinctInteriorCutPoints) {
  for (std::size_t genes : {5U, 7U, 31U}) {
    const std::size_t m = genes - 1;                  // interior positions 1..m
    const std::size_t cells = m * (m - 1) / 2;        // pairs i < j
    const long per_cell = genes == 31 ? 200 : 10000;  // expected count per pair
    const long draws = per_cell * static_cast<long>(cells);
    std::map<std::pair<std::size_t, std::size_t>, long> seen;
    double length = 0;
    Rng rng(2024, genes);
    for (long d = 0; d < draws; ++d) {
      const auto [i, j] = crossover_cuts(genes, rng);
      ASSERT_GE(i, 1U);
      ASSERT_LT(i, j);
      ASSERT_LE(j, genes - 1);
      ++seen[{i, j}];
      length += static_cast<double>(j - i);
    }
    ASSERT_EQ(seen.size(), cells) << "some pair never drawn, " << genes << " genes";
    double chi2 = 0;
    for (const auto& [pair, count] : seen) {
      const double dev = static_cast<double>(count - per_cell);
      chi2 += dev * dev / static_cast<double>(per_cell);
    }
    const double df = static_cast<double>(cells - 1);
    EXPECT_LT(chi2, chi_square_limit(df)) << genes << " genes, df " << df;
    EXPECT_GT(chi2, 0.0);
    // E[j - i] = genes / 3 for a uniform pair of distinct points of 1..genes-1.
    const double mean = length / static_cast<double>(draws);
    EXPECT_NEAR(mean, static_cast<double>(genes) / 3.0, 0.02 * static_cast<double>(genes))
        << genes << " genes";
  }
  Rng rng(1, 1);
  for (int d = 0; d < 100; ++d) {  // three genes: one interior pair, the middle gene
    EXPECT_EQ(crossover_cuts(3, rng), (std::pair<std::size_t, std::size_t>{1, 2}));
  }
}

TEST(CrossoverCuts, FewerThanThreeGenesHaveNoTwoInteriorCutPoints) {
  Rng rng(1, 1);
  for (std::size_t genes : {0U, 1U, 2U}) {
    EXPECT_THROW(crossover_cuts(genes, rng), std::invalid_argument) << genes;
  }
  GaConfig c = small_config(4, 0.5, 0.5);
  std::vector<Individual> gen = initial_population(c, 2, 1, 0);
  for (auto& ind : gen) ind.result = ok_result(ind.slot);
  try {
    next_generation(c, gen, 1, 10);
    FAIL() << "two genes accepted for two-point crossover";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("at least 3 genes"), std::string::npos) << e.what();
  }
  c.crossover_rate = 0;  // copies need no cut points
  EXPECT_NO_THROW(next_generation(c, gen, 1, 10));
}

// ---------------------------------------------------------------- mutation

struct MutationStats {
  double mean_per_genome = 0;
  double positive_fraction = 0;
  int offspring = 0;
};

MutationStats mutation_stats(const GaConfig& c, std::size_t genes, int seeds) {
  MutationStats st;
  long changed = 0, positive = 0;
  for (int seed = 0; seed < seeds; ++seed) {
    const auto gen0 = evaluated_generation(c, genes, static_cast<std::uint64_t>(seed));
    const auto next = next_generation(c, gen0, static_cast<std::uint64_t>(seed), 100);
    for (int s = 60; s < 100; ++s) {
      EXPECT_EQ(next[s].origin, Origin::copy);
      const auto& parent = by_id(gen0, next[s].parent_a).genome.genes;
      const auto& child = next[s].genome.genes;
      for (std::size_t k = 0; k < genes; ++k) {
        if (child[k] != parent[k]) ++changed;
        if (child[k] > parent[k]) ++positive;
      }
      ++st.offspring;
    }
  }
  st.mean_per_genome = static_cast<double>(changed) / st.offspring;
  st.positive_fraction = changed ? static_cast<double>(positive) / static_cast<double>(changed) : 0;
  return st;
}

TEST(Mutation, OnAverageOneMutationPerGenome) {
  GaConfig c;
  c.crossover_rate = 0;
  for (std::size_t genes : {7U, 31U}) {
    const MutationStats st = mutation_stats(c, genes, 100);
    ASSERT_GE(st.offspring, 4000);
    EXPECT_NEAR(st.mean_per_genome, 1.0, 0.1) << genes << " genes";
    EXPECT_NEAR(st.positive_fraction, 0.5, 0.05) << genes << " genes";
  }
}

TEST(Mutation, RateScalesWithMutationsPerGenome) {
  GaConfig c;
  c.crossover_rate = 0;
  c.mutations_per_genome = 3;
  EXPECT_NEAR(mutation_stats(c, 31, 100).mean_per_genome, 3.0, 0.15);
}

TEST(Mutation, NoneWhenMutationsPerGenomeIsZero) {
  GaConfig c;
  c.crossover_rate = 0;
  c.mutations_per_genome = 0;
  EXPECT_EQ(mutation_stats(c, 7, 20).mean_per_genome, 0.0);
}

double truncated_exponential_cdf(double x, double range, double scale) {
  return (1.0 - std::exp(-x / scale)) / (1.0 - std::exp(-range / scale));
}

TEST(Mutation, MagnitudeIsTruncatedExponentialLowEndWeighted) {
  struct Shape {
    double range, scale;
  };
  for (const Shape sh : {Shape{2.0, 0.2}, Shape{1.0, 0.2}, Shape{1.0, 0.5}}) {
    GaConfig c;
    c.mutation_range = sh.range;
    c.mutation_scale = sh.scale;
    const double s = sh.scale * sh.range;
    Rng rng(31337, 4);
    constexpr int kDraws = 100000;
    std::vector<double> m(kDraws);
    for (double& x : m) {
      x = mutation_magnitude(c, rng);
      ASSERT_GE(x, 0.0);
      ASSERT_LE(x, sh.range);
    }
    std::sort(m.begin(), m.end());
    for (double frac : {0.025, 0.1, 0.25, 0.5, 0.75}) {
      const double x = frac * sh.range;
      const double empirical =
          static_cast<double>(std::lower_bound(m.begin(), m.end(), x) - m.begin()) / kDraws;
      EXPECT_NEAR(empirical, truncated_exponential_cdf(x, sh.range, s), 0.01)
          << "R " << sh.range << " scale " << sh.scale << " at " << x;
    }
    const auto below = [&](double x) {
      return static_cast<double>(std::lower_bound(m.begin(), m.end(), x) - m.begin());
    };
    const double lowest_tenth = below(0.1 * sh.range);
    const double highest_tenth = kDraws - below(0.9 * sh.range);
    EXPECT_GT(lowest_tenth, 5.0 * std::max(highest_tenth, 1.0));
    EXPECT_GT(m.back(), 0.9 * sh.range);
  }
  // The paper's direct-actuation setting: mostly small, occasionally close to 2.
  GaConfig c;
  Rng rng(8, 8);
  int low = 0, high = 0;
  double max = 0;
  for (int i = 0; i < 100000; ++i) {
    const double x = mutation_magnitude(c, rng);
    if (x < 0.2) ++low;
    if (x >= 1.8) ++high;
    max = std::max(max, x);
  }
  EXPECT_GT(low, 20 * high);  // ~0.396 vs ~0.0044 of the mass
  EXPECT_GT(high, 0);
  EXPECT_GT(max, 1.9);
  EXPECT_LE(max, 2.0);
}

TEST(Mutation, GenesAreClampedToTheGeneLimit) {
  GaConfig c = small_config(10, 0.4, 0.4);  // gene_limit 1: the cable models' rule
  c.mutations_per_genome = 7;               // every gene of every offspring mutates
  c.mutation_range = 2;
  int at_bound = 0;
  for (std::uint64_t seed = 0; seed < 50; ++seed) {
    std::vector<Individual> gen(10);
    for (int s = 0; s < 10; ++s) {
      gen[s].id = s;
      gen[s].slot = s;
      for (int k = 0; k < 7; ++k) {
        const double mag = (k + s) % 3 == 0 ? 1.0 : 0.99;
        gen[s].genome.genes.push_back((k + s) % 2 == 0 ? mag : -mag);
      }
      gen[s].result = ok_result(s);
    }
    const auto next = next_generation(c, gen, seed, 10);
    for (int s = 6; s < 10; ++s)
      for (double g : next[s].genome.genes) {
        ASSERT_GE(g, -1.0);
        ASSERT_LE(g, 1.0);
        if (g == 1.0 || g == -1.0) ++at_bound;
      }
  }
  EXPECT_GT(at_bound, 100);
}

// The paper's rule (2.2.2): "Mutations were additively applied at an average rate of one per
// genome with a low end weighted exponential range between 0 and +-2 for the directly actuated
// models, and 0 and +-1 for the cable actuated models (for which the gene range was limited to
// +-1 ...)". Checked on what next_generation actually does to genes: the step each mutated gene
// takes, per model.
struct Steps {
  std::vector<double> magnitudes;  // |child - parent| of every mutated gene
  long positive = 0;
  long genomes = 0;
  long outside_unit = 0;  // child genes outside [-1, 1]
  double largest_gene = 0;
};

// Parents' genes all `start`, so that (for a cable model starting at 0) no step is clamped.
Steps mutation_steps(const GaConfig& c, std::size_t genes, double start, int seeds) {
  Steps st;
  for (int seed = 0; seed < seeds; ++seed) {
    std::vector<Individual> gen(static_cast<std::size_t>(c.population));
    for (int s = 0; s < c.population; ++s) {
      gen[s].id = s;
      gen[s].slot = s;
      gen[s].genome.genes.assign(genes, start);
      gen[s].result = ok_result(s);
    }
    const auto next = next_generation(c, gen, static_cast<std::uint64_t>(seed), c.population);
    for (int s = 60; s < 100; ++s) {
      EXPECT_EQ(next[s].origin, Origin::copy);
      ++st.genomes;
      for (double g : next[s].genome.genes) {
        st.largest_gene = std::max(st.largest_gene, std::abs(g));
        if (g < -1.0 || g > 1.0) ++st.outside_unit;
        if (g == start) continue;
        st.magnitudes.push_back(std::abs(g - start));
        if (g > start) ++st.positive;
      }
    }
  }
  std::sort(st.magnitudes.begin(), st.magnitudes.end());
  return st;
}

// The empirical distribution of the steps against the truncated exponential on [0, R] with
// scale 0.2 R: by the Dvoretzky-Kiefer-Wolfowitz inequality, P(sup |F_n - F| > eps) <=
// 2 exp(-2 n eps^2), so eps = sqrt(ln(2 / 1e-6) / (2 n)) is exceeded once in a million.
void expect_truncated_exponential(const std::vector<double>& sorted, double range) {
  const double n = static_cast<double>(sorted.size());
  const double eps = std::sqrt(std::log(2.0 / 1e-6) / (2.0 * n));
  for (double frac : {0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9}) {
    const double x = frac * range;
    const double empirical =
        static_cast<double>(std::lower_bound(sorted.begin(), sorted.end(), x) - sorted.begin()) / n;
    EXPECT_NEAR(empirical, truncated_exponential_cdf(x, range, 0.2 * range), eps)
        << "R " << range << " at " << x;
  }
  EXPECT_GT(sorted.front(), 0.0);
  EXPECT_LE(sorted.back(), range * (1 + 1e-15));
  EXPECT_GT(sorted.back(), 0.8 * range);  // "occasional large mutations"
}

TEST(Mutation, DirectModelStepsAreZeroToTwoAdditiveAndNotClamped) {
  GaConfig c;  // the direct-sine preset's GA: range 2, genes not limited
  c.crossover_rate = 0;
  c.gene_limit = kNoGeneLimit;
  // From 0.9, half the steps (the positive ones over 0.1) leave [-1, 1]: none is clamped.
  const Steps st = mutation_steps(c, 7, 0.9, 500);
  ASSERT_EQ(st.genomes, 20000);
  const double n = static_cast<double>(st.magnitudes.size());
  // Mutated genes per genome: binomial(7, 1/7) per genome, mean 1, variance 6/7: 4 sigma.
  EXPECT_NEAR(n / static_cast<double>(st.genomes), 1.0,
              4 * std::sqrt(6.0 / 7.0 / static_cast<double>(st.genomes)));
  EXPECT_NEAR(static_cast<double>(st.positive) / n, 0.5, 4 * std::sqrt(0.25 / n));
  expect_truncated_exponential(st.magnitudes, 2.0);
  EXPECT_GT(st.outside_unit, 1000);
  EXPECT_GT(st.largest_gene, 2.5);  // 0.9 + a step close to 2
  EXPECT_LE(st.largest_gene, 2.9 + 1e-12);
}

TEST(Mutation, CableModelStepsAreZeroToOneAdditiveAndGenesStayInsideOne) {
  GaConfig c;  // the cable presets' GA: range 1, genes limited to [-1, 1]
  c.crossover_rate = 0;
  c.mutation_range = 1;
  c.gene_limit = 1;
  {  // From 0 no step of at most 1 reaches past the limit: the rule itself.
    const Steps st = mutation_steps(c, 31, 0.0, 500);
    const double n = static_cast<double>(st.magnitudes.size());
    EXPECT_NEAR(n / static_cast<double>(st.genomes), 1.0,
                4 * std::sqrt(30.0 / 31.0 / static_cast<double>(st.genomes)));
    EXPECT_NEAR(static_cast<double>(st.positive) / n, 0.5, 4 * std::sqrt(0.25 / n));
    expect_truncated_exponential(st.magnitudes, 1.0);
    EXPECT_EQ(st.outside_unit, 0);
  }
  {  // From 0.9 the limit clamps: genes end on it, never past it.
    const Steps st = mutation_steps(c, 7, 0.9, 200);
    EXPECT_EQ(st.outside_unit, 0);
    EXPECT_EQ(st.largest_gene, 1.0);
  }
}

// ---------------------------------------------------------------- the order of random draws

// Replays next_generation's documented draw order with a bare Rng(seed, g + 1).
TEST(DrawOrder, MatchesTheDocumentedSequence) {
  // Cable models (genes clamped to [-1, 1]) and the direct model (not clamped).
  for (const double limit : {1.0, kNoGeneLimit}) {
    GaConfig c = small_config(4, 0.5, 0.5);  // 2 parents, 2 offspring, 2 survivors
    c.crossover_rate = 1;
    c.mutations_per_genome = 5;  // p = 1: every gene mutates
    c.gene_limit = limit;
    constexpr std::size_t kGenes = 5;
    bool left_unit = false;
    for (std::uint64_t seed = 0; seed < 30; ++seed) {
      auto gen = initial_population(c, kGenes, seed, 0);
      for (auto& ind : gen) {
        ind.generation = 3;
        ind.result = ok_result(ind.slot);  // slot 3 best
      }
      const auto next = next_generation(c, gen, seed, 50);
      Rng r(seed, 4);
      int perm[2] = {0, 1};
      std::swap(perm[1], perm[r.below(2)]);
      ASSERT_TRUE(r.chance(c.crossover_rate));
      // Two distinct interior cut points: x on 1..n-1, y on the n-2 others.
      const auto x = static_cast<std::size_t>(1 + r.below(kGenes - 1));
      auto y = static_cast<std::size_t>(1 + r.below(kGenes - 2));
      if (y >= x) ++y;
      const std::size_t i = std::min(x, y), j = std::max(x, y);
      const Individual& a = gen[3 - perm[0]];  // rank 0 is slot 3
      const Individual& b = gen[3 - perm[1]];
      std::vector<double> c1 = a.genome.genes, c2 = b.genome.genes;
      for (std::size_t k = i; k < j; ++k) std::swap(c1[k], c2[k]);
      for (auto* child : {&c1, &c2})
        for (double& g : *child) {
          ASSERT_TRUE(r.chance(1.0));
          const double sign = r.chance(0.5) ? 1.0 : -1.0;
          g += sign * mutation_magnitude(c, r);
          if (limit == 1.0) g = std::clamp(g, -1.0, 1.0);
          left_unit = left_unit || g < -1.0 || g > 1.0;
        }
      EXPECT_EQ(next[0].parent_a, gen[3].id);
      EXPECT_EQ(next[1].parent_a, gen[2].id);
      EXPECT_EQ(next[2].parent_a, a.id);
      EXPECT_EQ(next[2].parent_b, b.id);
      EXPECT_EQ(next[2].genome.genes, c1) << "seed " << seed;
      EXPECT_EQ(next[3].genome.genes, c2) << "seed " << seed;
      EXPECT_EQ(next[3].generation, 4);
    }
    EXPECT_EQ(left_unit, limit != 1.0) << "limit " << limit;
  }
}

// ---------------------------------------------------------------- survivors

TEST(Survivors, KeepGenomeAndInheritResult) {
  GaConfig c;
  auto gen0 = evaluated_generation(c, 7, 3);
  for (auto& ind : gen0) ind.result->metrics.emplace_back("slot", ind.slot);
  const auto next = next_generation(c, gen0, 3, 100);
  for (int s = 0; s < 60; ++s) {
    const Individual& old = by_id(gen0, next[s].parent_a);
    EXPECT_EQ(next[s].genome.genes, old.genome.genes);
    EXPECT_TRUE(same_result(next[s].result, old.result));
    EXPECT_TRUE(next[s].inherited);
    EXPECT_NE(next[s].id, old.id);
  }
}

TEST(Survivors, ReevaluatedWhenAskedTo) {
  GaConfig c;
  c.reevaluate_survivors = true;
  const auto gen0 = evaluated_generation(c, 7, 3);
  const auto next = next_generation(c, gen0, 3, 100);
  for (int s = 0; s < 60; ++s) {
    EXPECT_EQ(next[s].origin, Origin::survivor);
    EXPECT_EQ(next[s].genome.genes, by_id(gen0, next[s].parent_a).genome.genes);
    EXPECT_FALSE(next[s].result.has_value());
    EXPECT_FALSE(next[s].inherited);
  }
  // Same survivors and offspring as without reevaluation: only the results differ.
  GaConfig plain;
  const auto ref = next_generation(plain, gen0, 3, 100);
  for (int s = 0; s < 100; ++s) {
    EXPECT_EQ(next[s].genome.genes, ref[s].genome.genes);
    EXPECT_EQ(next[s].parent_a, ref[s].parent_a);
  }
}

// ---------------------------------------------------------------- determinism and inputs

TEST(Determinism, SameInputsSameGenerationDifferentSeedDiffers) {
  const GaConfig c;
  const auto gen0 = evaluated_generation(c, 31, 12);
  const auto a = next_generation(c, gen0, 12, 100);
  const auto b = next_generation(c, gen0, 12, 100);
  EXPECT_TRUE(same(a, b));
  const auto other = next_generation(c, gen0, 13, 100);
  int differing = 0;
  for (int s = 60; s < 100; ++s)
    if (other[s].genome.genes != a[s].genome.genes) ++differing;
  EXPECT_GT(differing, 20);
  // Survivors depend only on the ranking, not on the seed.
  for (int s = 0; s < 60; ++s) EXPECT_TRUE(same(other[s], a[s]));
}

TEST(Determinism, ResumingFromAReloadedGenerationContinuesExactly) {
  const GaConfig c;
  auto gen0 = evaluated_generation(c, 7, 21);
  auto gen1 = next_generation(c, gen0, 21, 100);
  evaluate(gen1);
  const auto gen2 = next_generation(c, gen1, 21, 200);
  // "Reload" generation 1: a fresh copy, in a different order (as a journal query might).
  std::vector<Individual> reloaded(gen1.rbegin(), gen1.rend());
  EXPECT_TRUE(same(next_generation(c, reloaded, 21, 200), gen2));
  // The stream depends on the generation number: the same population labelled otherwise differs.
  for (auto& ind : reloaded) ind.generation = 7;
  const auto relabelled = next_generation(c, reloaded, 21, 200);
  EXPECT_EQ(relabelled.front().generation, 8);
  int differing = 0;
  for (int s = 60; s < 100; ++s)
    if (relabelled[s].genome.genes != gen2[s].genome.genes) ++differing;
  EXPECT_GT(differing, 20);
}

TEST(NextGeneration, RejectsIncompleteOrInconsistentGenerations) {
  const GaConfig c;
  const auto good = evaluated_generation(c, 7, 1);
  ASSERT_NO_THROW(next_generation(c, good, 1, 100));

  auto missing = good;
  missing[42].result.reset();
  EXPECT_THROW(next_generation(c, missing, 1, 100), std::invalid_argument);

  auto short_gen = good;
  short_gen.pop_back();
  EXPECT_THROW(next_generation(c, short_gen, 1, 100), std::invalid_argument);
  EXPECT_THROW(next_generation(c, {}, 1, 100), std::invalid_argument);

  auto dup_slot = good;
  dup_slot[5].slot = 6;
  EXPECT_THROW(next_generation(c, dup_slot, 1, 100), std::invalid_argument);

  auto mixed = good;
  mixed[7].generation = 1;
  EXPECT_THROW(next_generation(c, mixed, 1, 100), std::invalid_argument);

  auto ragged = good;
  ragged[9].genome.genes.pop_back();
  EXPECT_THROW(next_generation(c, ragged, 1, 100), std::invalid_argument);

  GaConfig bad;
  bad.mutation_range = 0;
  EXPECT_THROW(next_generation(bad, good, 1, 100), std::invalid_argument);
}

TEST(NextGeneration, NoOffspringWhenNothingIsReplaced) {
  const GaConfig c = small_config(6, 0.5, 0.0);
  const auto gen0 = evaluated_generation(c, 7, 4);
  const auto r = ranked(gen0);
  const auto next = next_generation(c, gen0, 4, 6);
  ASSERT_EQ(next.size(), 6U);
  for (int s = 0; s < 6; ++s) {
    EXPECT_EQ(next[s].origin, Origin::survivor);
    EXPECT_EQ(next[s].parent_a, r[s]->id);
  }
}

}  // namespace
}  // namespace orni::evolve
