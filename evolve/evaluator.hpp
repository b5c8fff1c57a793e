// The one seam between evolution and the worlds that score a genome: the simulator (in
// parallel), the MPI workers or the rig (one trial at a time).
//
// Lifecycle (after ros2_control's configure / activate / deactivate):
//   - configure: the constructor. What the run is (preset, limits, link, threads) is fixed
//     when an evaluator is made and never changes, so an evaluator that exists is configured
//     and there is no half-made state to refuse.
//   - activate(): make ready to evaluate: the rig's session connected, identity checked, limits
//     uploaded and checked, load cell tared. On an active evaluator it does nothing, so a
//     driver calls it before each generation it evaluates (and a run with nothing left to
//     evaluate never reaches the rig).
//   - evaluate() / evaluate_batches(): only while active; before activate() or after
//     deactivate() they throw NotActive, naming the evaluator.
//   - deactivate(): let go of what activate() took (the rig disarmed and its session closed).
//     Idempotent; activate() may follow (a rig run paused and resumed in one process
//     reconnects). Every implementation's destructor deactivates.
//
// The ids come with the batch, as Candidates: one span of {journal id, genome} rather than two
// parallel spans, so that a genome cannot be paired with another's id and no call has to
// announce ids beforehand for the calls after it. A Candidate holds its genome by value: the
// drivers copied the genomes into a batch before too, and a batch outlives nothing.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "evolve/individual.hpp"

namespace orni::evolve {

// A genome to evaluate and the journal id of its individual. An evaluator that journals its
// own attempts (the rig) files them under the id; a pure one (the simulator) ignores it.
struct Candidate {
  std::int64_t id = 0;
  Genome genome;
};

// Candidates for `genomes`, numbered first_id, first_id + 1, ... (callers without a journal:
// tests, benches, the MPI workers, whose evaluators are pure).
std::vector<Candidate> numbered(std::span<const Genome> genomes, std::int64_t first_id = 0);

// Called with the results of one or more consecutive whole batches: `first` is the index (in
// the candidates given to evaluate_batches) of the first candidate they cover, `results` one
// per candidate from there on. Returns false to stop: no further batch is started.
using BatchesDone = std::function<bool(std::size_t first, std::vector<Result>&& results)>;

// Evaluating an evaluator that is not active: a caller's mistake, not the world's.
struct NotActive : std::logic_error {
  using std::logic_error::logic_error;
};

class Evaluator {
 public:
  virtual ~Evaluator() = default;
  Evaluator() = default;
  Evaluator(const Evaluator&) = delete;
  Evaluator& operator=(const Evaluator&) = delete;

  // See the lifecycle above. activate() leaves the evaluator inactive when it throws (the
  // rig's RigPause: unreachable, limits refused), so it may be called again.
  void activate();
  void deactivate();
  bool active() const { return active_; }

  // One result per candidate, in the same order. Must be deterministic when deterministic()
  // is true: the same genome gives the same result whatever the batch, its order or the
  // threads. NotActive unless active.
  std::vector<Result> evaluate(std::span<const Candidate> batch);

  // All of `candidates`, cut into consecutive batches of `batch_size` (the last may be
  // shorter), each reported once through `done`, from the calling thread. An evaluator that
  // works on several batches at once (the MPI evaluator) may report them in any order and
  // several consecutive ones in one call. After `done` returns false no batch is started;
  // those already started are finished and reported, then this returns. NotActive unless
  // active.
  void evaluate_batches(std::span<const Candidate> candidates, std::size_t batch_size,
                        const BatchesDone& done);

  // True when a genome's result never changes (the simulator); false for a noisy rig.
  virtual bool deterministic() const = 0;
  // Genes a genome must have.
  virtual std::size_t gene_count() const = 0;
  // Short description for logs ("sim direct-sine, 2 threads").
  virtual std::string describe() const = 0;

 protected:
  // What each implementation does; called by the public members above, only in the states
  // they allow (do_evaluate* only while active, do_activate only when inactive,
  // do_deactivate only when active).
  virtual void do_activate() {}
  virtual void do_deactivate() {}
  virtual std::vector<Result> do_evaluate(std::span<const Candidate> batch) = 0;
  // The default evaluates and reports one batch at a time with do_evaluate(), so a
  // one-at-a-time evaluator implements do_evaluate only.
  virtual void do_evaluate_batches(std::span<const Candidate> candidates, std::size_t batch_size,
                                   const BatchesDone& done);

 private:
  void require_active(const char* what) const;
  bool active_ = false;
};

}  // namespace orni::evolve
