// One evolution run: the GA, an evaluator and the journal, driven generation by generation.
// Everything that matters is in the journal before it is reported, and the next generation is
// a pure function of the last complete one and the seed, so a run stopped or killed anywhere
// resumes to the same final population.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <vector>

#include "evolve/evaluator.hpp"
#include "evolve/ga.hpp"
#include "evolve/journal.hpp"

namespace orni::evolve {

struct RunSettings {
  GaConfig ga;
  int generations = 200;     // generations 0 .. generations-1
  std::uint64_t seed = 1;
  int batch_size = 16;       // genomes per evaluator call and per journal transaction
  // Generation 0 starts with these (origin seeded), the rest random; used only when the journal
  // is empty (re-evolving from the best of an earlier run).
  std::vector<Genome> initial_genomes;
};

struct Progress {
  int generation = 0;          // the generation being worked on
  int generations = 0;
  std::int64_t done = 0;       // evaluations finished in this process
  std::int64_t remaining = 0;  // evaluations still to run (estimated for future generations)
  double elapsed_s = 0;        // wall time in this process
  double rate_per_s = 0;       // evaluations per second in this process
  double eta_s = 0;
  bool generation_finished = false;   // `summary` is valid
  GenerationSummary summary;
};

enum class RunStatus { finished, stopped };

// Runs until the last generation is complete or `stop` becomes true (checked after every
// batch; the batch in flight is always finished and journaled). `report` is called after each
// batch and after each completed generation. The journal's config/seed are the caller's; this
// only adds generations and results. The evaluator is activated before the first genome it
// evaluates (if it is not active yet) and left active: deactivating it is its owner's.
RunStatus run_evolution(Journal& journal, Evaluator& evaluator, const RunSettings& settings,
                        const std::function<void(const Progress&)>& report,
                        const std::atomic<bool>& stop);

}  // namespace orni::evolve
