// The paper's elitist GA (section 2.2.2): rank by fitness, the top parent_fraction mate
// ("chosen randomly and evenly", always two different parents, two offspring per mating) to
// replace the bottom replaced_fraction; the rest survive unchanged. Two-point crossover at
// crossover_rate (two distinct interior cut points, so every crossover exchanges a non-empty
// proper section), additive low-end-weighted exponential mutations, on average
// mutations_per_genome per offspring genome, genes then clamped to [-gene_limit, gene_limit]
// (the cable models' +-1; the direct model's genes are not clamped).
//
// Everything is a pure function of (config, evaluated generation, seed): the random stream of
// generation g -> g + 1 is Rng(seed, g + 1) (generation 0 uses stream 0), so a run resumed from
// its journal continues exactly, with no RNG state to carry.
//
// Order of the random draws in next_generation (part of the contract: changing it changes every
// run):
//   1. ranking draws nothing (a total order: ok, fitness, slot).
//   2. parent shuffles: ceil(n_replaced / n_parents) Fisher-Yates shuffles of the parent ranks
//      0..n_parents-1, each from the last position down: for i = n-1 .. 1, swap(p[i],
//      p[below(i + 1)]).
//   3. per pair, in slot order: chance(crossover_rate); if crossover, the cut points
//      (crossover_cuts: x = 1 + below(n_genes - 1), y = 1 + below(n_genes - 2), y += 1 if
//      y >= x, section [min, max)); then child 1's genes in order, then child 2's genes in
//      order, each gene chance(p) and, only when it mutates, chance(0.5) for the sign then one
//      uniform() for the magnitude.
#include "evolve/ga.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "evolve/text.hpp"

namespace orni::evolve {
namespace {

std::string num(double value) { return shortest_text(value); }

struct Counts {
  int parents = 0;   // top ranks that mate
  int replaced = 0;  // bottom ranks replaced by offspring
};

Counts counts(const GaConfig& c) {
  const double n = static_cast<double>(c.population);
  return {static_cast<int>(std::lround(c.parent_fraction * n)),
          static_cast<int>(std::lround(c.replaced_fraction * n))};
}

bool in_unit(double x) {
  return x >= 0.0 && x <= 1.0;  // false for NaN
}

void check_unit(const char* field, double x) {
  if (!in_unit(x))
    throw std::invalid_argument(std::string("GA config: ") + field + " is " + num(x) +
                                ", must be in [0, 1]");
}

void check_positive(const char* field, double x) {
  if (!(x > 0.0) || !std::isfinite(x))
    throw std::invalid_argument(std::string("GA config: ") + field + " is " + num(x) +
                                ", must be finite and > 0");
}

// The parent rank (0 = best) of each offspring slot, in mating order: entries 2k and 2k+1 are
// the two parents of pair k. "Chosen randomly and evenly" (paper 2.2.2): the parent ranks
// 0..n_parents-1 are repeated ceil(n_replaced / n_parents) times, each repetition shuffled
// (Fisher-Yates with rng.below), concatenated and cut to n_replaced entries, so every parent
// mates equally often (exactly, when n_parents divides n_replaced; else the counts differ by at
// most one). Matings are between two different parents: a pair (x, x) -- possible only where a
// pair straddles two repetitions -- swaps its second member with the first entry, searching
// forward from the next pair and then wrapping to the start, whose own pair holds no x. That swap
// creates no new equal pair and keeps every count, and such an entry always exists (x occurs at
// most ceil(n_replaced / 2) = number-of-pairs times, because n_parents >= 2).
std::vector<int> mating_list(int n_parents, int n_replaced, Rng& rng) {
  std::vector<int> list;
  if (n_replaced <= 0) return list;
  const int reps = (n_replaced + n_parents - 1) / n_parents;
  list.reserve(static_cast<std::size_t>(reps) * static_cast<std::size_t>(n_parents));
  std::vector<int> perm(static_cast<std::size_t>(n_parents));
  for (int r = 0; r < reps; ++r) {
    for (int i = 0; i < n_parents; ++i) perm[i] = i;
    for (std::size_t i = perm.size() - 1; i > 0; --i) {
      const auto j = static_cast<std::size_t>(rng.below(i + 1));
      std::swap(perm[i], perm[j]);
    }
    list.insert(list.end(), perm.begin(), perm.end());
  }
  list.resize(static_cast<std::size_t>(n_replaced));

  const std::size_t n = list.size();
  for (std::size_t k = 0; k + 1 < n; k += 2) {
    const int x = list[k];
    if (list[k + 1] != x) continue;
    bool fixed = false;
    for (std::size_t step = 2; step < n && !fixed; ++step) {
      const std::size_t q = (k + step) % n;  // forward from pair k + 1, then wrap to 0
      const std::size_t mate = q ^ 1U;       // the other member of q's pair
      if (list[q] != x && list[mate] != x) {
        std::swap(list[k + 1], list[q]);
        fixed = true;
      }
    }
    if (!fixed) throw std::logic_error("GA: no partner for a mating (cannot happen)");
  }
  return list;
}

// Mutates every gene independently with probability p (see the draw order at the top): an
// additive step of random sign, then the gene limit (a no-op for kNoGeneLimit).
void mutate(const GaConfig& config, double p, Genome& genome, Rng& rng) {
  const double limit = config.gene_limit;
  for (double& g : genome.genes) {
    if (!rng.chance(p)) continue;
    const double sign = rng.chance(0.5) ? 1.0 : -1.0;
    g = std::clamp(g + sign * mutation_magnitude(config, rng), -limit, limit);
  }
}

void check_generation(const GaConfig& config, const std::vector<Individual>& evaluated) {
  const auto n = static_cast<std::size_t>(config.population);
  if (evaluated.size() != n)
    throw std::invalid_argument("next_generation: got " + std::to_string(evaluated.size()) +
                                " individuals, population is " + std::to_string(n));
  const int g = evaluated.front().generation;
  if (g < 0) throw std::invalid_argument("next_generation: generation " + std::to_string(g));
  const std::size_t genes = evaluated.front().genome.genes.size();
  std::vector<bool> seen(n, false);
  for (const Individual& ind : evaluated) {
    const std::string who = "next_generation: individual " + std::to_string(ind.id);
    if (ind.generation != g)
      throw std::invalid_argument(who + " is of generation " + std::to_string(ind.generation) +
                                  ", expected " + std::to_string(g));
    if (ind.slot < 0 || static_cast<std::size_t>(ind.slot) >= n || seen[ind.slot])
      throw std::invalid_argument(who + " has slot " + std::to_string(ind.slot) +
                                  " (missing, repeated or out of range)");
    seen[ind.slot] = true;
    if (ind.genome.genes.size() != genes)
      throw std::invalid_argument(who + " has " + std::to_string(ind.genome.genes.size()) +
                                  " genes, expected " + std::to_string(genes));
    if (!ind.result.has_value()) throw std::invalid_argument(who + " is not evaluated");
  }
}

}  // namespace

void validate(const GaConfig& config) {
  if (config.population < 2)
    throw std::invalid_argument("GA config: population is " + std::to_string(config.population) +
                                ", must be >= 2");
  check_unit("parent_fraction", config.parent_fraction);
  check_unit("replaced_fraction", config.replaced_fraction);
  const Counts c = counts(config);
  const std::string n = std::to_string(config.population);
  if (c.parents < 2)
    throw std::invalid_argument("GA config: parent_fraction " + num(config.parent_fraction) +
                                " gives " + std::to_string(c.parents) + " parents of " + n +
                                ", need >= 2");
  if (c.replaced % 2 != 0)
    throw std::invalid_argument("GA config: replaced_fraction " + num(config.replaced_fraction) +
                                " gives " + std::to_string(c.replaced) + " offspring of " + n +
                                ", must be even (two per mating)");
  if (c.parents + c.replaced > config.population)
    throw std::invalid_argument("GA config: parent_fraction " + num(config.parent_fraction) +
                                " + replaced_fraction " + num(config.replaced_fraction) + " give " +
                                std::to_string(c.parents) + " parents + " +
                                std::to_string(c.replaced) + " replaced > population " + n);
  check_unit("crossover_rate", config.crossover_rate);
  if (!(config.mutations_per_genome >= 0.0) || !std::isfinite(config.mutations_per_genome))
    throw std::invalid_argument("GA config: mutations_per_genome is " +
                                num(config.mutations_per_genome) + ", must be finite and >= 0");
  check_positive("mutation_range", config.mutation_range);
  check_positive("mutation_scale", config.mutation_scale);
  if (!valid_gene_limit(config.gene_limit))
    throw std::invalid_argument("GA config: gene_limit is " + num(config.gene_limit) +
                                ", must be >= 1 (or infinite: no limit)");
}

std::pair<std::size_t, std::size_t> crossover_cuts(std::size_t genes, Rng& rng) {
  if (genes < 3)
    throw std::invalid_argument("two-point crossover needs at least 3 genes, got " +
                                std::to_string(genes));
  // An ordered pair of distinct interior positions, uniform over all (genes-1)(genes-2) of them:
  // x uniform on 1..genes-1, then y uniform on the genes-2 others. Sorted, each unordered pair
  // comes from exactly two ordered ones, so it has probability 2 / ((genes-1)(genes-2)).
  const auto x = static_cast<std::size_t>(1 + rng.below(genes - 1));
  auto y = static_cast<std::size_t>(1 + rng.below(genes - 2));
  if (y >= x) ++y;
  return x < y ? std::pair{x, y} : std::pair{y, x};
}

double mutation_magnitude(const GaConfig& config, Rng& rng) {
  // Truncated exponential on [0, R] by inversion of its CDF
  // F(m) = (1 - exp(-m/s)) / (1 - exp(-R/s)):  m = -s ln(1 - u (1 - exp(-R/s))),
  // written with expm1/log1p to stay accurate when R/s is small.
  const double range = config.mutation_range;
  const double s = config.mutation_scale * range;
  const double u = rng.uniform();
  const double m = -s * std::log1p(u * std::expm1(-range / s));
  return std::clamp(m, 0.0, range);
}

std::vector<Individual> initial_population(const GaConfig& config, std::size_t genes,
                                           std::uint64_t seed, std::int64_t first_id) {
  validate(config);
  Rng rng(seed, 0);
  std::vector<Individual> pop(static_cast<std::size_t>(config.population));
  for (std::size_t slot = 0; slot < pop.size(); ++slot) {
    Individual& ind = pop[slot];
    ind.id = first_id + static_cast<std::int64_t>(slot);
    ind.generation = 0;
    ind.slot = static_cast<int>(slot);
    ind.origin = Origin::random;
    ind.genome.genes.resize(genes);
    for (double& g : ind.genome.genes) g = rng.uniform(kGeneMin, kGeneMax);
  }
  return pop;
}

std::vector<Individual> next_generation(const GaConfig& config,
                                        const std::vector<Individual>& evaluated,
                                        std::uint64_t seed, std::int64_t first_id) {
  validate(config);
  check_generation(config, evaluated);
  const int gen = evaluated.front().generation;
  const std::size_t n_genes = evaluated.front().genome.genes.size();
  const Counts c = counts(config);
  if (c.replaced > 0 && config.crossover_rate > 0.0 && n_genes < 3)
    throw std::invalid_argument(
        "next_generation: two-point crossover needs at least 3 genes, "
        "the genomes have " +
        std::to_string(n_genes) + " (set crossover_rate to 0)");
  const int n = config.population;
  const int n_survivors = n - c.replaced;

  std::vector<const Individual*> ranked;
  ranked.reserve(evaluated.size());
  for (const Individual& ind : evaluated) ranked.push_back(&ind);
  std::sort(ranked.begin(), ranked.end(),
            [](const Individual* a, const Individual* b) { return ranks_before(*a, *b); });

  Rng rng(seed, static_cast<std::uint64_t>(gen) + 1);
  std::vector<Individual> next(static_cast<std::size_t>(n));
  for (int slot = 0; slot < n; ++slot) {
    Individual& ind = next[slot];
    ind.id = first_id + slot;
    ind.generation = gen + 1;
    ind.slot = slot;
  }

  for (int slot = 0; slot < n_survivors; ++slot) {
    const Individual& old = *ranked[slot];
    Individual& ind = next[slot];
    ind.genome = old.genome;
    ind.origin = Origin::survivor;
    ind.parent_a = old.id;
    if (!config.reevaluate_survivors) {
      ind.result = old.result;
      ind.inherited = true;
    }
  }

  const std::vector<int> mates = mating_list(c.parents, c.replaced, rng);
  const double p = n_genes == 0 ? 0.0 : config.mutations_per_genome / static_cast<double>(n_genes);
  for (std::size_t k = 0; k + 1 < mates.size(); k += 2) {
    const Individual& a = *ranked[mates[k]];
    const Individual& b = *ranked[mates[k + 1]];
    Individual& c1 = next[static_cast<std::size_t>(n_survivors) + k];
    Individual& c2 = next[static_cast<std::size_t>(n_survivors) + k + 1];
    if (rng.chance(config.crossover_rate)) {
      // Two-point crossover: the section [i, j), 1 <= i < j <= n_genes - 1, is exchanged.
      const auto [i, j] = crossover_cuts(n_genes, rng);
      c1.genome = a.genome;
      c2.genome = b.genome;
      for (std::size_t g = i; g < j; ++g) {
        c1.genome.genes[g] = b.genome.genes[g];
        c2.genome.genes[g] = a.genome.genes[g];
      }
      c1.origin = c2.origin = Origin::crossover;
      c1.parent_a = a.id;
      c1.parent_b = b.id;
      c2.parent_a = b.id;
      c2.parent_b = a.id;
    } else {
      c1.genome = a.genome;
      c2.genome = b.genome;
      c1.origin = c2.origin = Origin::copy;
      c1.parent_a = a.id;
      c2.parent_a = b.id;
    }
    mutate(config, p, c1.genome, rng);
    mutate(config, p, c2.genome, rng);
  }
  return next;
}

}  // namespace orni::evolve
