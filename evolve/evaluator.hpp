// The one seam between evolution and the worlds that score a genome: the simulator (in
// parallel) or the rig (one trial at a time). Configure once, evaluate batches, close.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "evolve/individual.hpp"

namespace orni::evolve {

class Evaluator {
 public:
  virtual ~Evaluator() = default;

  // One result per genome, in the same order. Must be deterministic when deterministic() is
  // true: the same genome gives the same result whatever the batch, its order or the threads.
  virtual std::vector<Result> evaluate(std::span<const Genome> batch) = 0;

  // True when a genome's result never changes (the simulator); false for a noisy rig.
  virtual bool deterministic() const = 0;
  // Genes a genome must have.
  virtual std::size_t gene_count() const = 0;
  // Short description for logs ("sim direct-sine, 2 threads").
  virtual std::string describe() const = 0;
  // Called by the run driver just before evaluate() with the journal ids of the batch's
  // individuals, in the same order (an evaluator that journals its own attempts needs them).
  virtual void about_to_evaluate(std::span<const std::int64_t> ids) { (void)ids; }
  // Release what evaluate() needed (threads, a rig session). Idempotent.
  virtual void close() {}
};

}  // namespace orni::evolve
