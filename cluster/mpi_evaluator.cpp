#include "cluster/mpi_evaluator.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <optional>
#include <thread>

namespace orni::cluster {
namespace {

using clock = std::chrono::steady_clock;

double seconds(clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

std::string format_s(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", s);
  return b;
}

// ORNI_TEST_MPI_WORKER_EXIT=RANK:K, or nothing.
std::optional<std::pair<int, long>> test_exit_hook() {
  const char* v = std::getenv(kTestExitVariable);
  if (v == nullptr) return std::nullopt;
  int rank = 0;
  long k = 0;
  if (std::sscanf(v, "%d:%ld", &rank, &k) != 2) return std::nullopt;
  return std::make_pair(rank, k);
}

}  // namespace

// ---- Rank 0 -------------------------------------------------------------------------------

MpiEvaluator::MpiEvaluator(MpiSession& mpi, const ConfigPairs& config,
                           std::unique_ptr<evolve::Evaluator> local, double timeout_s)
    : mpi_(mpi), local_(std::move(local)), timeout_(timeout_s) {
  if (!(timeout_s > 0)) throw std::invalid_argument("the MPI timeout must be > 0 s");
  if (mpi_.rank() != 0) throw std::logic_error("MpiEvaluator belongs on rank 0");
  if (mpi_.size() < 2) throw std::invalid_argument("MPI evaluation needs at least one worker");
  for (int r = 1; r < mpi_.size(); ++r) {
    Worker& w = workers_.emplace_back();
    w.rank = r;
  }
  try {
    const Bytes bytes = encode(ConfigMsg{config, timeout_s});
    for (auto& w : workers_) link_.send(w.rank, kTagConfig, bytes);
    // Every worker's answer first (hello, or why not), then the verdict: no answer is left
    // behind in MPI whatever goes wrong.
    const auto deadline = clock::now() + std::chrono::duration_cast<clock::duration>(timeout_);
    std::vector<std::string> refusals(workers_.size());
    int answered = 0;
    while (answered < workers() && clock::now() <= deadline) {
      std::optional<Message> m = link_.poll();
      if (!m) {
        std::this_thread::sleep_for(kPollInterval);
        continue;
      }
      Worker& w = worker(m->source);
      w.heard = w.pinged = clock::now();
      std::string& refusal = refusals[static_cast<std::size_t>(w.rank - 1)];
      if (!w.hello.describe.empty() || !refusal.empty()) {
        throw std::runtime_error("MPI worker " + std::to_string(w.rank) + " sent " +
                                 tag_name(m->tag) + " after its answer");
      }
      if (m->tag == kTagFailed) {
        refusal = decode_failed(m->bytes).what;
        if (refusal.empty()) refusal = "?";
        w.lost = true;
      } else if (m->tag == kTagHello) {
        w.hello = decode_hello(m->bytes);
        if (w.hello.describe.empty()) w.hello.describe = "?";
      } else {
        throw std::runtime_error("MPI worker " + std::to_string(w.rank) + " sent " +
                                 tag_name(m->tag) + " instead of its hello");
      }
      ++answered;
    }
    for (auto& w : workers_) {
      const std::string& refusal = refusals[static_cast<std::size_t>(w.rank - 1)];
      if (!refusal.empty()) {
        throw WorkerFailed(w.rank, "MPI worker " + std::to_string(w.rank) +
                                       " cannot evaluate this run: " + refusal);
      }
    }
    for (auto& w : workers_) {
      if (w.hello.describe.empty()) {
        w.lost = true;
        throw WorkerLost(w.rank, "MPI worker " + std::to_string(w.rank) +
                                     " did not answer within " + format_s(timeout_s) +
                                     " s of the start");
      }
      if (w.hello.gene_count != local_->gene_count() ||
          w.hello.deterministic != local_->deterministic()) {
        throw std::runtime_error("MPI worker " + std::to_string(w.rank) + " on " + w.hello.host +
                                 " evaluates " + std::to_string(w.hello.gene_count) + " genes (" +
                                 (w.hello.deterministic ? "deterministic" : "noisy") +
                                 "), rank 0 expects " + std::to_string(local_->gene_count()) +
                                 ": every rank must run the same orni");
      }
    }
  } catch (...) {
    abandon();  // the caller ends the job, or tells the workers to stop itself
    throw;
  }
}

MpiEvaluator::~MpiEvaluator() {
  try {
    close();
  } catch (...) {
  }
}

MpiEvaluator::Worker& MpiEvaluator::worker(int rank) {
  if (rank < 1 || rank > workers()) {
    throw std::runtime_error("MPI message from unexpected rank " + std::to_string(rank));
  }
  return workers_[static_cast<std::size_t>(rank - 1)];
}

int MpiEvaluator::max_worker_threads() const {
  int t = 1;
  for (const auto& w : workers_) t = std::max(t, static_cast<int>(w.hello.threads));
  return t;
}

std::string MpiEvaluator::describe() const {
  std::vector<std::string> hosts;
  int lo = workers_.front().hello.threads, hi = lo;
  for (const auto& w : workers_) {
    if (std::find(hosts.begin(), hosts.end(), w.hello.host) == hosts.end()) {
      hosts.push_back(w.hello.host);
    }
    lo = std::min(lo, static_cast<int>(w.hello.threads));
    hi = std::max(hi, static_cast<int>(w.hello.threads));
  }
  std::string threads =
      lo == hi ? std::to_string(lo) : std::to_string(lo) + " to " + std::to_string(hi);
  return std::to_string(workers()) + " MPI worker" + (workers() == 1 ? "" : "s") + " on " +
         (hosts.size() == 1 ? hosts.front() : std::to_string(hosts.size()) + " hosts") + ", " +
         threads + (hi == 1 ? " thread" : " threads") +
         " each (worker 1: " + workers_.front().hello.describe + ")";
}

void MpiEvaluator::close() {
  if (closed_) return;
  closed_ = true;
  // Lost workers too: one only thought dead (hung for a while) then leaves after its batch.
  for (const auto& w : workers_) link_.send(w.rank, kTagStop);
  link_.flush(std::chrono::seconds(1));
}

void MpiEvaluator::do_activate() {
  if (closed_) throw std::logic_error("MpiEvaluator activated after close(): its workers have left");
}

std::vector<evolve::Result> MpiEvaluator::do_evaluate(std::span<const evolve::Candidate> batch) {
  std::vector<evolve::Result> out(batch.size());
  const std::size_t chunk =
      std::max<std::size_t>(1, (batch.size() + 2 * workers_.size() - 1) / (2 * workers_.size()));
  do_evaluate_batches(batch, chunk, [&](std::size_t first, std::vector<evolve::Result>&& results) {
    std::move(results.begin(), results.end(), out.begin() + static_cast<std::ptrdiff_t>(first));
    return true;
  });
  return out;
}

void MpiEvaluator::do_evaluate_batches(std::span<const evolve::Candidate> candidates,
                                       std::size_t batch_size, const evolve::BatchesDone& done) {
  if (closed_) throw std::logic_error("MpiEvaluator used after close()");
  if (batch_size < 1) throw std::invalid_argument("batch size must be >= 1");
  const std::size_t nb = (candidates.size() + batch_size - 1) / batch_size;
  if (nb == 0) return;
  const auto started = clock::now();
  const auto timeout = std::chrono::duration_cast<clock::duration>(timeout_);
  const auto ping_period = timeout / 4;
  auto length = [&](std::size_t b) {
    return std::min(batch_size, candidates.size() - b * batch_size);
  };

  std::vector<std::optional<std::vector<evolve::Result>>> finished(nb);
  std::size_t next = 0;      // the next batch to hand out
  std::size_t reported = 0;  // batches [0, reported) are reported
  bool stopping = false;     // the run asked to stop, or a worker is gone: hand out nothing more
  int lost_rank = -1, failed_rank = -1;
  std::string failure;

  // Reports batches [from, to), all finished, in one call.
  auto report = [&](std::size_t from, std::size_t to) {
    std::vector<evolve::Result> all;
    for (std::size_t b = from; b < to; ++b) {
      for (auto& r : *finished[b]) all.push_back(std::move(r));
      finished[b].reset();
    }
    const auto t0 = clock::now();
    const bool go = done(from * batch_size, std::move(all));
    stats_.reporting_s += seconds(clock::now() - t0);
    ++stats_.reports;
    if (!go) stopping = true;
  };

  for (;;) {
    bool active = false;
    // Everything that has arrived, first: a heartbeat waiting in MPI must count before any
    // deadline is judged.
    while (std::optional<Message> m = link_.poll()) {
      active = true;
      const auto t0 = clock::now();
      Worker& w = worker(m->source);
      w.heard = t0;
      if (w.lost) continue;  // already counted out; whatever it says now changes nothing
      if (m->tag == kTagResults) {
        ResultsMsg r = decode_results(m->bytes);
        if (!w.busy || r.seq != w.seq || r.results.size() != length(w.batch)) {
          throw std::runtime_error("MPI worker " + std::to_string(w.rank) + " returned " +
                                   std::to_string(r.results.size()) + " results for batch " +
                                   std::to_string(r.seq) + ", which it was not given");
        }
        finished[w.batch] = std::move(r.results);
        w.busy = false;
        ++stats_.batches;
        stats_.worker_busy_s += seconds(t0 - w.sent);
      } else if (m->tag == kTagHeartbeat) {
        decode_heartbeat(m->bytes);
      } else if (m->tag == kTagFailed) {
        if (failed_rank < 0 && lost_rank < 0) {
          failed_rank = w.rank;
          failure = decode_failed(m->bytes).what;
        }
        w.lost = true;
        w.busy = false;
        stopping = true;
      } else {
        throw std::runtime_error("MPI worker " + std::to_string(w.rank) + " sent an unexpected " +
                                 tag_name(m->tag) + " message");
      }
      stats_.handling_s += seconds(clock::now() - t0);
    }

    // Silence: a busy worker that has said nothing for the timeout is gone.
    const auto now = clock::now();
    for (auto& w : workers_) {
      if (w.busy && !w.lost && now - w.heard > timeout) {
        w.lost = true;
        w.busy = false;
        stopping = true;
        if (lost_rank < 0 && failed_rank < 0) {
          lost_rank = w.rank;
          failure = "MPI worker " + std::to_string(w.rank) + " died (on " + w.hello.host +
                    "): nothing from it for " + format_s(timeout_.count()) +
                    " s while it evaluated a batch of " + std::to_string(length(w.batch)) +
                    " (the batch is lost and will be evaluated again on resume)";
        }
      }
    }

    // Hand out work to every idle worker.
    if (!stopping) {
      for (auto& w : workers_) {
        if (next >= nb) break;
        if (w.busy || w.lost) continue;
        const auto t0 = clock::now();
        BatchMsg b;
        b.seq = next_seq_++;
        const std::size_t first = next * batch_size;
        b.genomes.reserve(length(next));
        for (std::size_t i = first; i < first + length(next); ++i) {
          b.genomes.push_back(candidates[i].genome);
        }
        link_.send(w.rank, kTagBatch, encode(b));
        w.busy = true;
        w.seq = b.seq;
        w.batch = next++;
        w.sent = w.heard = clock::now();
        stats_.handling_s += seconds(w.sent - t0);
        active = true;
      }
    }

    // Report, in order, every batch finished after those already reported.
    std::size_t to = reported;
    while (to < nb && finished[to]) ++to;
    if (to > reported) {
      report(reported, to);
      reported = to;
      active = true;
    }

    const bool any_busy =
        std::any_of(workers_.begin(), workers_.end(), [](const Worker& w) { return w.busy; });
    const bool any_live =
        std::any_of(workers_.begin(), workers_.end(), [](const Worker& w) { return !w.lost; });
    if (reported == nb) break;
    if ((stopping || !any_live) && !any_busy) break;

    // Idle workers hear from rank 0 now and then, so they know it is alive.
    const auto t = clock::now();
    for (auto& w : workers_) {
      if (!w.busy && !w.lost && t - w.pinged >= ping_period) {
        link_.send(w.rank, kTagPing);
        w.pinged = t;
      }
    }
    if (!active) std::this_thread::sleep_for(kRank0PollInterval);
  }
  stats_.evaluating_s += seconds(clock::now() - started);

  if (lost_rank >= 0 || failed_rank >= 0) {
    // Keep what the other workers finished, out of order if it must be.
    for (std::size_t b = reported; b < nb;) {
      if (!finished[b]) {
        ++b;
        continue;
      }
      std::size_t e = b;
      while (e < nb && finished[e]) ++e;
      report(b, e);
      b = e;
    }
    if (lost_rank >= 0) throw WorkerLost(lost_rank, failure);
    throw WorkerFailed(failed_rank,
                       "MPI worker " + std::to_string(failed_rank) + " failed: " + failure);
  }
}

// ---- Workers ------------------------------------------------------------------------------

int run_worker(MpiSession& mpi, const EvaluatorFactory& make, int threads, double timeout_s) {
  Link link;
  const int rank = mpi.rank();
  auto say = [&](const std::string& what) {
    std::fprintf(stderr, "orni: MPI worker %d: %s\n", rank, what.c_str());
  };
  auto timeout =
      std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(timeout_s));
  // After telling rank 0 it failed: wait to be told to stop (rank 0 may end the job first).
  auto wait_for_stop = [&] {
    const auto deadline = clock::now() + timeout;
    while (clock::now() < deadline) {
      if (std::optional<Message> m = link.poll()) {
        if (m->tag == kTagStop) break;
      } else {
        std::this_thread::sleep_for(kPollInterval);
      }
    }
    link.flush(timeout);
  };

  ConfigMsg config;
  for (auto heard = clock::now();;) {
    std::optional<Message> m = link.poll();
    if (!m) {
      if (clock::now() - heard > timeout) {
        say("no config from rank 0 within " + format_s(timeout_s) + " s; leaving");
        return 1;
      }
      std::this_thread::sleep_for(kPollInterval);
      continue;
    }
    if (m->source != 0 || m->tag == kTagPing) continue;
    if (m->tag == kTagStop) return 0;  // rank 0 gave up before the run began
    if (m->tag != kTagConfig) {
      say(std::string("expected the config, got a ") + tag_name(m->tag) + " message");
      return 1;
    }
    config = decode_config(m->bytes);
    break;
  }
  timeout =
      std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(config.timeout_s));
  const auto beat_period = timeout / 4;

  std::unique_ptr<evolve::Evaluator> evaluator;
  try {
    evaluator = make(config.config, threads);
    evaluator->activate();
  } catch (const std::exception& e) {
    link.send(0, kTagFailed, encode(FailedMsg{e.what()}));
    wait_for_stop();
    return 1;
  }
  HelloMsg hello;
  hello.threads =
      threads > 0 ? threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  hello.gene_count = evaluator->gene_count();
  hello.deterministic = evaluator->deterministic();
  hello.describe = evaluator->describe();
  hello.host = mpi.host();
  link.send(0, kTagHello, encode(hello));

  const auto hook = test_exit_hook();
  long batches = 0;
  auto heard = clock::now();
  for (;;) {
    std::optional<Message> m = link.poll();
    if (!m) {
      if (clock::now() - heard > timeout) {
        say("nothing from rank 0 for " + format_s(config.timeout_s) + " s; leaving");
        return 1;
      }
      std::this_thread::sleep_for(kPollInterval);
      continue;
    }
    heard = clock::now();
    if (m->source != 0) continue;
    if (m->tag == kTagStop) break;
    if (m->tag == kTagPing) continue;
    if (m->tag != kTagBatch) {
      say(std::string("unexpected ") + tag_name(m->tag) + " message from rank 0");
      return 1;
    }
    BatchMsg batch = decode_batch(m->bytes);
    if (hook && hook->first == rank && batches == hook->second) _exit(1);
    ++batches;

    // Evaluate on other threads; this one keeps talking to rank 0.
    const std::vector<evolve::Candidate> candidates = evolve::numbered(batch.genomes);
    auto work = std::async(std::launch::async, [&] { return evaluator->evaluate(candidates); });
    bool stop = false;
    while (work.wait_for(beat_period) != std::future_status::ready) {
      link.send(0, kTagHeartbeat, encode(HeartbeatMsg{batch.seq}));
      while (std::optional<Message> mm = link.poll()) {
        if (mm->source == 0 && mm->tag == kTagStop) stop = true;
      }
    }
    try {
      link.send(0, kTagResults, encode(ResultsMsg{batch.seq, work.get()}));
    } catch (const std::exception& e) {
      say(std::string("evaluation failed: ") + e.what());
      link.send(0, kTagFailed, encode(FailedMsg{e.what()}));
      wait_for_stop();
      return 1;
    }
    heard = clock::now();
    if (stop) break;
  }
  link.flush(timeout);
  return 0;
}

}  // namespace orni::cluster
