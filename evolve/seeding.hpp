// Seeding a run from an earlier one: the best genomes of its journal's last complete generation.
#pragma once

#include <cstddef>
#include <vector>

#include "evolve/genome.hpp"
#include "evolve/journal.hpp"
#include "evolve/pattern.hpp"

namespace orni::evolve {

// The best `n` ok genomes of the journal's last complete generation, best first (ranks_before),
// each as it was played: a run made under the scale policy seeds the motion it measured
// (played_genome), which plays whole under the same limits. Throws std::invalid_argument when
// the journal has no complete generation. The journal's pattern must be `pattern` (the caller
// checks it against the journal's config).
std::vector<Genome> best_of_last_generation(const Journal& journal, std::size_t n,
                                            PatternKind pattern);

}  // namespace orni::evolve
