// Evaluation on MPI worker processes, behind the evolution's Evaluator interface.
//
// Rank 0 runs the GA and the journal and holds an MpiEvaluator; every other rank runs
// run_worker(). Rank 0 sends each worker the run's config once (the journal's pairs: preset, then
// every setting); the worker builds its own evaluator from it (the simulator, with its own
// --threads) and says hello. Then rank 0 hands out batches from a work queue, one batch per
// worker at a time, the next as soon as a worker returns one, and reports results to the run in
// batch order. A genome's result depends on nothing but the genome (the evaluators are pure), and
// results travel bit for bit, so a run is the same as a threaded one.
//
// Failure: a busy worker sends a heartbeat every timeout/4; rank 0 sends idle workers a ping as
// often. A busy worker silent for `timeout_s` (dead, hung, or on a lost node) is reported as
// WorkerLost once the other workers' batches in flight are in and journaled. A worker that cannot
// go on says so (FailedMsg) and is reported as WorkerFailed. A worker that hears nothing from
// rank 0 for `timeout_s` while idle leaves.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "cluster/mpi.hpp"
#include "cluster/wire.hpp"
#include "evolve/evaluator.hpp"

namespace orni::cluster {

// A worker gone silent (process dead, hung, or its node lost).
struct WorkerLost : std::runtime_error {
  WorkerLost(int rank_, const std::string& what) : std::runtime_error(what), rank(rank_) {}
  int rank;
};
// A worker that reported it cannot go on (its message says why).
struct WorkerFailed : std::runtime_error {
  WorkerFailed(int rank_, const std::string& what) : std::runtime_error(what), rank(rank_) {}
  int rank;
};

// What rank 0 did, for the line an MPI run ends with and for bench/mpi_scaling.py.
struct MpiStats {
  long batches = 0;          // handed out and returned
  long reports = 0;          // calls of the run's callback (consecutive batches are merged)
  double handling_s = 0;     // rank 0's time decoding, encoding and sending
  double reporting_s = 0;    // rank 0's time in the run's callback (journaling, progress)
  double evaluating_s = 0;   // wall time inside evaluate_batches
  double worker_busy_s = 0;  // sum over workers of batch hand-out to result arrival
};

class MpiEvaluator : public evolve::Evaluator {
 public:
  // Sends `config` to every worker and waits (up to timeout_s) for each one's hello. The
  // workers' evaluators must agree with `local` (gene count, determinism): `local` is the same
  // evaluator built on rank 0 from the same config; it is never asked to evaluate.
  // WorkerLost / WorkerFailed / std::runtime_error on a worker that does not answer, cannot build
  // its evaluator, or disagrees; the workers are then left as they are (see abandon()).
  MpiEvaluator(MpiSession& mpi, const ConfigPairs& config, std::unique_ptr<evolve::Evaluator> local,
               double timeout_s);
  ~MpiEvaluator() override;

  bool deterministic() const override { return local_->deterministic(); }
  std::size_t gene_count() const override { return local_->gene_count(); }
  std::string describe() const override;
  // Tells every worker to leave (they then wait in MPI_Finalize); waits at most 1 s for the
  // messages to go. Idempotent; deactivate() does it too, and so does the destructor.
  void close();
  // Forgets the workers without telling them anything: for a rank 0 about to end the job with
  // MPI_Abort, which must not find them inside MPI_Finalize (OpenMPI 4.1 with PMIx 4.2 can then
  // leave mpirun hung after every rank has gone; see docs/cluster.md).
  void abandon() { closed_ = true; }

  int workers() const { return static_cast<int>(workers_.size()); }
  // The largest thread count a worker reported.
  int max_worker_threads() const;
  const MpiStats& stats() const { return stats_; }

 protected:
  // Configuring is the constructor's (the config sent, every hello checked). Activating once
  // closed is refused (std::logic_error): the workers have left and an MPI job cannot bring
  // them back, so deactivate() is close(), this evaluator's last word.
  void do_activate() override;
  void do_deactivate() override { close(); }
  // One call of do_evaluate_batches with batches of about half a worker's share.
  std::vector<evolve::Result> do_evaluate(std::span<const evolve::Candidate> batch) override;
  // Batches go to the workers as they come free; results are reported in batch order, every
  // run of consecutive finished batches in one call (so one journal transaction when rank 0 is
  // busy). After a worker is lost, the batches finished by the others are reported (out of
  // order if need be) before WorkerLost is thrown. The workers get the genomes only (the wire
  // has no ids): a worker journals nothing, and numbers its batch's candidates from 0.
  void do_evaluate_batches(std::span<const evolve::Candidate> candidates, std::size_t batch_size,
                           const evolve::BatchesDone& done) override;

 private:
  struct Worker {
    int rank = 0;
    HelloMsg hello;
    bool busy = false;
    bool lost = false;
    std::uint64_t seq = 0;  // the batch it holds
    std::size_t batch = 0;  // its index in the current call
    std::chrono::steady_clock::time_point heard, sent, pinged;
  };
  Worker& worker(int rank);

  MpiSession& mpi_;
  std::unique_ptr<evolve::Evaluator> local_;
  std::chrono::duration<double> timeout_;
  Link link_;
  std::vector<Worker> workers_;  // ranks 1 .. size-1
  std::uint64_t next_seq_ = 0;
  bool closed_ = false;
  MpiStats stats_;
};

// Builds a worker's evaluator from the run's config and its thread count; throws (any
// std::exception, its message one line) when the config does not fit.
using EvaluatorFactory =
    std::function<std::unique_ptr<evolve::Evaluator>(const ConfigPairs& config, int threads)>;

// Test only: ORNI_TEST_MPI_WORKER_EXIT=RANK:K makes worker RANK _exit(1) when its batch K+1
// arrives (after K batches returned), as a crashed worker would.
inline constexpr const char* kTestExitVariable = "ORNI_TEST_MPI_WORKER_EXIT";

// A worker rank's whole life: wait for the config (up to `timeout_s`, until rank 0's own value
// arrives with it), build the evaluator with `threads`, say hello, evaluate batches until told to
// stop. Returns the process's exit status: 0 when stopped by rank 0, 1 after a one-line message
// on stderr (config refused, evaluator failure, rank 0 silent).
int run_worker(MpiSession& mpi, const EvaluatorFactory& make, int threads, double timeout_s);

}  // namespace orni::cluster
