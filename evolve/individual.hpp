// One member of a population, as the GA makes it and the journal stores it.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "evolve/genome.hpp"

namespace orni::evolve {

// How an individual came to be.
enum class Origin {
  random,     // generation 0
  survivor,   // copied unchanged from the previous generation (top 60 %)
  crossover,  // two-point crossover of two parents, then mutation
  copy,       // a copy of one parent (no crossover this mating), then mutation
  seeded,     // generation 0, taken from an earlier run (RunSettings::initial_genomes)
  proposed,   // asked for by an optimiser other than the GA (evolve/optimizer.hpp)
  remeasured, // the optimiser's incumbent, measured again (noise)
};
std::string_view to_string(Origin o);
Origin origin_from_string(std::string_view s);  // throws std::invalid_argument

// What an evaluator says of one genome.
struct Result {
  double fitness = 0;
  bool ok = true;       // false: the evaluation failed (exploded, aborted trial): ranks last
  std::string outcome;  // "completed", "too-fast", ... (the evaluator's words)
  std::string reason;   // one line; empty when ok
  std::vector<std::pair<std::string, double>> metrics;  // name (with unit) -> value
};

struct Individual {
  std::int64_t id = -1;    // unique in a run, assigned in order of creation
  int generation = 0;
  int slot = 0;            // position in its generation, 0..population-1
  Genome genome;
  Origin origin = Origin::random;
  std::int64_t parent_a = -1;  // ids; -1 when none
  std::int64_t parent_b = -1;
  std::optional<Result> result;  // empty until evaluated
  bool inherited = false;  // result copied from parent_a (a survivor), not evaluated again
};

// Ranking used by selection: evaluated-ok before failed, then higher fitness first, then the
// lower slot first (a total order, so ties never depend on sort stability).
bool ranks_before(const Individual& a, const Individual& b);

}  // namespace orni::evolve
