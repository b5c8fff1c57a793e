// The one seam between evolution and the worlds that score a genome: the simulator (in
// parallel) or the rig (one trial at a time). Configure once, evaluate batches, close.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "evolve/individual.hpp"

namespace orni::evolve {

// Called with the results of one or more consecutive whole batches: `first` is the index (in
// the genomes given to evaluate_batches) of the first genome they cover, `results` one per genome
// from there on. Returns false to stop: no further batch is started.
using BatchesDone = std::function<bool(std::size_t first, std::vector<Result>&& results)>;

class Evaluator {
 public:
  virtual ~Evaluator() = default;

  // One result per genome, in the same order. Must be deterministic when deterministic() is
  // true: the same genome gives the same result whatever the batch, its order or the threads.
  virtual std::vector<Result> evaluate(std::span<const Genome> batch) = 0;

  // All of `genomes`, cut into consecutive batches of `batch_size` (the last may be shorter),
  // each reported once through `done`, from the calling thread. An evaluator that works on
  // several batches at once (the MPI evaluator) may report them in any order and several
  // consecutive ones in one call. After `done` returns false no batch is started; those already
  // started are finished and reported, then this returns. The default evaluates and reports one
  // batch at a time with evaluate().
  virtual void evaluate_batches(std::span<const Genome> genomes, std::size_t batch_size,
                                const BatchesDone& done) {
    for (std::size_t at = 0; at < genomes.size(); at += batch_size) {
      const std::size_t n = std::min(batch_size, genomes.size() - at);
      if (!done(at, evaluate(genomes.subspan(at, n)))) return;
    }
  }

  // True when a genome's result never changes (the simulator); false for a noisy rig.
  virtual bool deterministic() const = 0;
  // Genes a genome must have.
  virtual std::size_t gene_count() const = 0;
  // Short description for logs ("sim direct-sine, 2 threads").
  virtual std::string describe() const = 0;
  // Called by the run driver before each generation's evaluate_batches() with the journal ids
  // of its genomes, in the same order: the genomes evaluate() then gets, batch after batch,
  // carry these ids (an evaluator that journals its own attempts needs them).
  virtual void about_to_evaluate(std::span<const std::int64_t> ids) { (void)ids; }
  // Release what evaluate() needed (threads, a rig session). Idempotent.
  virtual void close() {}
};

}  // namespace orni::evolve
