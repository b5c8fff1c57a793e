// Optimisers other than the paper's GA, behind the same evaluator and journal: CMA-ES (pagmo2),
// BOBYQA (NLopt) and dlib's global search (find_max_global's MaxLIPO+TR), each started from given
// genomes (the simulation's best, --seed-from) or from the origin; and Intelligent Trial and
// Error over a repertoire built in simulation (ite: Cully et al., Nature 2015), alone or handing
// over to BOBYQA once it has adapted (ite-bobyqa). `orni evolve --optimizer NAME` chooses one; the
// GA stays run_evolution's.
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
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "evolve/evaluator.hpp"
#include "evolve/journal.hpp"
#include "evolve/pattern.hpp"
#include "evolve/repertoire.hpp"
#include "evolve/run.hpp"

namespace orni::evolve {

enum class OptimizerKind { ga, cmaes, bobyqa, dlib, ite, ite_bobyqa };
std::string_view to_string(OptimizerKind k);  // ite_bobyqa: "ite-bobyqa"
// ga, cmaes, bobyqa, dlib, ite, ite-bobyqa; std::invalid_argument naming them for anything else.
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
  // The genomes' pattern (ite: the repertoire's must be the same; its elites are measured
  // folded into the box, in_unit_box). BOBYQA's start is moved by Powell's rule when it lies
  // within the initial radius of a bound (onto bound -+ radius): docs/rig.md says what a wider
  // box that avoided it measured.
  PatternKind pattern = PatternKind::sine;
  // BOBYQA stops (and restarts from the incumbent with `step`) when its trust radius falls to
  // step x bobyqa_end: about where a model step changes the lift by the stand's noise, not 1e-9
  // (converged that far it measured one point again and again, noise deciding the moves).
  double bobyqa_end = 0.1;
  // ite, ite-bobyqa: Intelligent Trial and Error (Cully et al. 2015, M-BOA) over `repertoire`:
  // a Gaussian process over the normalised descriptor space whose prior mean is each elite's
  // simulated fitness, Matern 5/2 kernel of unit variance; each trial the elite maximising
  // mean + kappa sd, measured through the same journal. The defaults are the paper's.
  std::shared_ptr<const Repertoire> repertoire;
  double ite_length_scale = 0.4;  // rho, in normalised descriptor units
  double ite_noise = 0.001;       // sigma^2_noise, the observation noise's variance (N^2)
  double ite_kappa = 0.05;        // the UCB's kappa
  // ITE has adapted when the best measured >= alpha x the highest UCB over the map (ite goes on
  // choosing by UCB to the budget; ite-bobyqa then hands over to BOBYQA).
  double ite_alpha = 0.9;
  double refine_step = 0.1;       // ite-bobyqa: BOBYQA's initial trust radius from ITE's best
};

// Empty when `r` can drive ite on genomes of `kind` with `genes` genes; else one line naming
// what does not fit (no elites, another pattern, a genome's gene count, a descriptor's size).
std::string repertoire_mismatch(const Repertoire& r, PatternKind kind, std::size_t genes);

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
// optimiser asks for (another optimiser, seed or start). The evaluator is activated before
// each evaluation (nothing when active) and left active: deactivating it is its owner's.
RunStatus run_optimizer(Journal& journal, Evaluator& evaluator, const OptimizerSettings& settings,
                        const std::function<void(const Progress&)>& report,
                        const std::atomic<bool>& stop);

}  // namespace orni::evolve
