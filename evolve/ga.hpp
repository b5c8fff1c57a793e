// The paper's genetic algorithm (section 2.2.2), as a pure function from one evaluated
// generation to the next: no hidden state, so a run resumed from its journal continues exactly.
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "evolve/individual.hpp"
#include "evolve/rng.hpp"

namespace orni::evolve {

struct GaConfig {
  int population = 100;
  double parent_fraction = 0.4;       // top fraction that mates
  double replaced_fraction = 0.4;     // bottom fraction replaced by offspring
  double crossover_rate = 0.8;        // matings that exchange a section (two-point), else copies
  double mutations_per_genome = 1.0;  // mean number of mutated genes per offspring
  double mutation_range = 2.0;        // largest additive mutation (gene units)
  double mutation_scale = 0.2;        // exponential scale, as a fraction of mutation_range
  // Offspring genes are clamped to [-gene_limit, gene_limit] after mutation: 1 for the cable
  // models ("the gene range was limited to +-1", paper 2.2.2), kNoGeneLimit for the direct
  // model (not clamped: a gene may leave [-1, 1]; the decoder reflects it back, see
  // evolve/pattern.hpp). >= 1; must agree with PatternRanges::gene_limit (the presets set both).
  double gene_limit = 1.0;
  bool reevaluate_survivors = false;  // for noisy evaluators
};

// Throws std::invalid_argument with a one-line reason for an inconsistent config (population
// < 2, fractions outside [0,1] or summing over 1, odd offspring count, gene_limit < 1, ...).
void validate(const GaConfig& config);

// Generation 0: `population` genomes of `genes` uniform genes in [-1, 1], ids first_id...
std::vector<Individual> initial_population(const GaConfig& config, std::size_t genes,
                                           std::uint64_t seed, std::int64_t first_id);

// The next generation from an evaluated one (every result set). Survivors keep their genome
// and result (unless reevaluate_survivors) but get new ids, generation + 1, origin survivor and
// parent_a = the id they were copied from. The random stream is derived from (seed,
// generation), never carried over. Throws std::invalid_argument for an inconsistent generation,
// and for genomes of fewer than 3 genes when crossover_rate > 0 (two distinct interior cut
// points need at least two interior positions).
std::vector<Individual> next_generation(const GaConfig& config,
                                        const std::vector<Individual>& evaluated,
                                        std::uint64_t seed, std::int64_t first_id);

// Magnitude of one mutation: exponential with scale mutation_scale * range, truncated to
// [0, range] (low-end weighted: mostly small, occasionally large). Exposed for tests.
double mutation_magnitude(const GaConfig& config, Rng& rng);

// The section [first, second) a crossover exchanges, for genomes of `genes` >= 3 genes: two
// distinct interior cut points, uniform over the (genes - 1)(genes - 2) / 2 pairs
// 1 <= first < second <= genes - 1. So the section is never empty and never the whole genome;
// the first and the last gene are never in it (each child keeps its own parent's two ends, the
// middle section coming from the other parent). Draws below(genes - 1), then below(genes - 2).
// Exposed for tests.
std::pair<std::size_t, std::size_t> crossover_cuts(std::size_t genes, Rng& rng);

}  // namespace orni::evolve
