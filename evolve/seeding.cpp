#include "evolve/seeding.hpp"

#include <algorithm>
#include <stdexcept>

#include "evolve/individual.hpp"
#include "evolve/servo_table.hpp"

namespace orni::evolve {

std::vector<Genome> best_of_last_generation(const Journal& journal, std::size_t n,
                                            PatternKind pattern) {
  int g = journal.last_generation();
  while (g >= 0 && !journal.generation_complete(g)) --g;
  if (g < 0) throw std::invalid_argument(journal.path() + " has no complete generation");
  std::vector<Individual> pop = journal.generation(g);
  std::sort(pop.begin(), pop.end(), ranks_before);
  std::vector<Genome> out;
  for (const auto& ind : pop) {
    if (out.size() >= n) break;
    if (ind.result && ind.result->ok) out.push_back(played_genome(pattern, ind));
  }
  return out;
}

}  // namespace orni::evolve
