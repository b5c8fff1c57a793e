// Optimisers other than the paper's GA, behind the same evaluator and journal: CMA-ES (pagmo2),
// BOBYQA (NLopt) and dlib's global search (find_max_global's MaxLIPO+TR), each started from given genomes (the simulation's best, --seed-from) or
// from the origin. `orni evolve --optimizer NAME` chooses one; the GA stays run_evolution's.
//
// The journal: every evaluation is a generation of one individual (slot 0), origin `proposed`
// (the optimiser asked for it) or `remeasured` (the incumbent measured again), written before
// the optimiser sees its result. Generations here count evaluations, not the optimiser's own
// iterations.
//
// Resuming after a kill: the optimiser is deterministic (its seed, the start genomes, the
// results it is given), so it is replayed from the start, and the journal answers every
// evaluation it already holds, in order, genome checked for genome; the first one it lacks is
// evaluated and the run goes on. An individual planned but not evaluated before the kill is
// evaluated under its own id (an evaluator that journals its trials finds them there).
//
// Noise: the optimiser is given each measurement as it comes; the incumbent (the best by the
// mean of its measurements, one measurement counting as itself) is measured again every
// `remeasure_every` evaluations, and the best-so-far the run reports is that mean. Those
// re-measurements are evaluations like any other: journaled and counted in the budget.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "evolve/evaluator.hpp"
#include "evolve/journal.hpp"
#include "evolve/pattern.hpp"
#include "evolve/run.hpp"

namespace orni::evolve {

enum class OptimizerKind { ga, cmaes, bobyqa, dlib };
std::string_view to_string(OptimizerKind k);
// ga, cmaes, bobyqa, dlib; std::invalid_argument naming the others for anything else.
OptimizerKind optimizer_from_string(std::string_view s);

struct OptimizerSettings {
  OptimizerKind kind = OptimizerKind::cmaes;
  int budget = 100;           // evaluations, re-measurements included
  std::uint64_t seed = 1;
  std::vector<Genome> start;  // best first; empty: the origin (cmaes: random around it)
  double gene_limit = 1.0;    // the box searched: [-gene_limit, gene_limit] per gene
  double step = 0.3;          // cmaes sigma0, bobyqa's initial trust radius (gene units); not dlib's
  int population = 8;         // cmaes lambda (>= 5)
  int remeasure_every = 0;    // 0: never
};

// The genome's equivalent inside [-1, 1]: every gene read as Pattern::decode reads it (sine
// phase genes wrapped, the others reflected), so it decodes to the very same pattern. A start
// genome of the GA's (a direct-sine gene may leave [-1, 1]) goes into the box this way, not
// clipped, which would play another pattern.
Genome in_unit_box(PatternKind kind, const Genome& genome);

// Throws std::invalid_argument with one line for settings no optimiser can run.
void validate(const OptimizerSettings& s);

// Runs until the budget is spent or `stop` becomes true (checked after every evaluation).
// `report` is called after each evaluation. Throws what the evaluator throws (RigPause) after
// journaling what was done; JournalError when the journal's evaluations are not the ones this
// optimiser asks for (another optimiser, seed or start).
RunStatus run_optimizer(Journal& journal, Evaluator& evaluator, const OptimizerSettings& settings,
                        const std::function<void(const Progress&)>& report,
                        const std::atomic<bool>& stop);

}  // namespace orni::evolve
