// The simulator behind the evolution's Evaluator interface: each genome one free flight, a batch
// spread over worker threads, each flight its own ODE world. Results are stored by position, so
// they do not depend on which thread ran what.
#pragma once

#include <string>

#include "evolve/evaluator.hpp"
#include "sim/evaluate.hpp"
#include "sim/presets.hpp"

namespace orni::sim {

class SimEvaluator : public evolve::Evaluator {
 public:
  // threads = 0: all cores (std::thread::hardware_concurrency, at least 1).
  SimEvaluator(const Preset& preset, int threads);
  ~SimEvaluator() override { deactivate(); }

  bool deterministic() const override { return true; }
  std::size_t gene_count() const override;
  std::string describe() const override;

  int threads() const { return threads_; }
  // One genome, in the calling thread (also what the workers run).
  evolve::Result evaluate_one(const evolve::Genome& genome) const;

 protected:
  // A batch's threads are started for it and joined before it returns: nothing outlives a
  // batch, so activate and deactivate have nothing to hold.
  std::vector<evolve::Result> do_evaluate(std::span<const evolve::Candidate> batch) override;

 private:
  Preset preset_;
  int threads_;
};

// The metrics of a flight as the journal stores them: names with units.
std::vector<std::pair<std::string, double>> metric_pairs(const Metrics& m);

}  // namespace orni::sim
