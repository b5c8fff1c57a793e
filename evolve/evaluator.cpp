#include "evolve/evaluator.hpp"

namespace orni::evolve {

std::vector<Candidate> numbered(std::span<const Genome> genomes, std::int64_t first_id) {
  std::vector<Candidate> out;
  out.reserve(genomes.size());
  for (const Genome& g : genomes) out.push_back({first_id++, g});
  return out;
}

void Evaluator::activate() {
  if (active_) return;
  do_activate();  // throws: still inactive
  active_ = true;
}

void Evaluator::deactivate() {
  if (!active_) return;
  active_ = false;
  do_deactivate();
}

void Evaluator::require_active(const char* what) const {
  if (!active_) {
    throw NotActive(std::string(what) + " on an evaluator that is not active (" + describe() +
                    "): activate() it first");
  }
}

std::vector<Result> Evaluator::evaluate(std::span<const Candidate> batch) {
  require_active("evaluate()");
  return do_evaluate(batch);
}

void Evaluator::evaluate_batches(std::span<const Candidate> candidates, std::size_t batch_size,
                                 const BatchesDone& done) {
  require_active("evaluate_batches()");
  do_evaluate_batches(candidates, batch_size, done);
}

void Evaluator::do_evaluate_batches(std::span<const Candidate> candidates, std::size_t batch_size,
                                    const BatchesDone& done) {
  for (std::size_t at = 0; at < candidates.size(); at += batch_size) {
    const std::size_t n = std::min(batch_size, candidates.size() - at);
    if (!done(at, do_evaluate(candidates.subspan(at, n)))) return;
  }
}

}  // namespace orni::evolve
