// The MPI evaluator on real MPI processes: run under `mpirun -np 3` (ctest does). Rank 0 runs
// the tests; ranks 1 and 2 run run_worker() with a fake evaluator whose behaviour the config
// chooses, one session per MpiEvaluator, until rank 0 sends the config {"end"}.
//
// With ORNI_TEST_MPI_WORKER_EXIT set (the ctest entry `cluster_mpi_worker_exit`), only the
// WorkerExit tests run, under orte_abort_on_non_zero_status=0 so that mpirun lets rank 0 live.
#include <gtest/gtest.h>

#include <unistd.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <thread>

#include "cluster/mpi_evaluator.hpp"

namespace orni::cluster {
namespace {

MpiSession* g_mpi = nullptr;
bool g_end = false;  // a worker saw the config {"end"}

std::string value(const ConfigPairs& c, const std::string& key) {
  for (const auto& [k, v] : c) {
    if (k == key) return v;
  }
  return "";
}

// A pure function of the genome, with doubles a decimal round trip would spoil, and a cost that
// differs from genome to genome (delay_us for genomes whose first gene is positive).
class FakeEvaluator : public evolve::Evaluator {
 public:
  explicit FakeEvaluator(int delay_us = 0, std::size_t genes = 3)
      : delay_us_(delay_us), genes_(genes) {}
  static evolve::Result of(const evolve::Genome& g) {
    evolve::Result r;
    for (double x : g.genes) r.fitness += std::sin(x * 3.7) / 3.0;
    r.ok = g.genes.empty() || g.genes[0] < 0.8;
    r.outcome = r.ok ? "completed" : "too-fast";
    r.reason = r.ok ? "" : "first gene " + std::to_string(g.genes[0]);
    r.metrics = {{"tiny", std::numeric_limits<double>::denorm_min() *
                              static_cast<double>(1 + g.genes.size())},
                 {"minus_zero", -0.0},
                 {"nan", std::bit_cast<double>(std::uint64_t{0x7ff8000000000123ULL})},
                 {"third", g.genes.empty() ? 0 : g.genes[0] / 3}};
    return r;
  }
  bool deterministic() const override { return true; }
  std::size_t gene_count() const override { return genes_; }
  std::string describe() const override { return "fake"; }

 protected:
  std::vector<evolve::Result> do_evaluate(std::span<const evolve::Candidate> batch) override {
    std::vector<evolve::Result> out;
    for (const auto& c : batch) {
      const evolve::Genome& g = c.genome;
      if (delay_us_ > 0 && !g.genes.empty() && g.genes[0] > 0) {
        std::this_thread::sleep_for(std::chrono::microseconds(delay_us_));
      }
      if (!g.genes.empty() && g.genes[0] == 42) throw std::runtime_error("gene 42 is cursed");
      out.push_back(of(g));
    }
    return out;
  }

 private:
  int delay_us_;
  std::size_t genes_;
};

// Says which rank evaluated each genome (in `reason`). The fast rank appends a byte to the
// `tally` file per genome; the slow one holds its batch until the tally reads `hold_until`
// (or 60 s): slow by a condition, not by a sleep, so no load can change who does what.
class StampingEvaluator : public FakeEvaluator {
 public:
  StampingEvaluator(int rank, bool slow, std::string tally, std::uintmax_t hold_until)
      : rank_(rank), slow_(slow), tally_(std::move(tally)), hold_until_(hold_until) {}

 protected:
  std::vector<evolve::Result> do_evaluate(std::span<const evolve::Candidate> batch) override {
    std::vector<evolve::Result> out(batch.size());
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (slow_ && tallied() < hold_until_ && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    for (auto& r : out) {
      if (!slow_) std::ofstream(tally_, std::ios::app | std::ios::binary) << 'x';
      r.reason = std::to_string(rank_);
    }
    return out;
  }

 private:
  std::uintmax_t tallied() const {
    std::error_code ec;
    const std::uintmax_t n = std::filesystem::file_size(tally_, ec);
    return ec ? 0 : n;
  }
  int rank_;
  bool slow_;
  std::string tally_;
  std::uintmax_t hold_until_;
};

std::unique_ptr<evolve::Evaluator> make_fake(const ConfigPairs& c, int) {
  if (!value(c, "end").empty()) g_end = true;
  if (value(c, "refuse") == std::to_string(g_mpi->rank())) {
    throw std::invalid_argument("unknown setting 'refuse'");
  }
  if (!value(c, "slow_rank").empty()) {
    return std::make_unique<StampingEvaluator>(
        g_mpi->rank(), value(c, "slow_rank") == std::to_string(g_mpi->rank()),
        value(c, "tally"), std::stoull(value(c, "hold_until")));
  }
  const std::string d = value(c, "delay_us");
  const std::string genes = value(c, "genes");
  return std::make_unique<FakeEvaluator>(d.empty() ? 0 : std::stoi(d),
                                         genes.empty() ? 3 : std::stoul(genes));
}

// After a failed connect the workers wait for a stop (they are left as they are, see abandon()).
void stop_workers() {
  Link link;
  for (int r = 1; r < g_mpi->size(); ++r) link.send(r, kTagStop);
  link.flush(std::chrono::seconds(5));
}

MpiEvaluator connect(ConfigPairs c, double timeout_s = 30) {
  try {
    return MpiEvaluator(*g_mpi, c, make_fake(c, 1), timeout_s);
  } catch (...) {
    if (std::getenv(kTestExitVariable) == nullptr) stop_workers();
    throw;
  }
}

std::vector<evolve::Candidate> genomes(std::size_t n) {
  std::vector<evolve::Genome> out;
  for (std::size_t i = 0; i < n; ++i) {
    const double a = std::sin(static_cast<double>(i) * 1.3);
    out.push_back({{a, a * a - 0.5, 1.0 / (1.0 + static_cast<double>(i))}});
  }
  return evolve::numbered(out);
}

bool same(const evolve::Result& a, const evolve::Result& b) {
  if (std::bit_cast<std::uint64_t>(a.fitness) != std::bit_cast<std::uint64_t>(b.fitness)) {
    return false;
  }
  if (a.ok != b.ok || a.outcome != b.outcome || a.reason != b.reason) return false;
  if (a.metrics.size() != b.metrics.size()) return false;
  for (std::size_t i = 0; i < a.metrics.size(); ++i) {
    if (a.metrics[i].first != b.metrics[i].first ||
        std::bit_cast<std::uint64_t>(a.metrics[i].second) !=
            std::bit_cast<std::uint64_t>(b.metrics[i].second)) {
      return false;
    }
  }
  return true;
}

bool worker_exit_run() {
  return std::getenv(kTestExitVariable) != nullptr;
}

class MpiEvaluatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (worker_exit_run()) GTEST_SKIP() << "the worker-exit session runs WorkerExit.* only";
  }
};

TEST_F(MpiEvaluatorTest, ResultsAreTheLocalOnesBitForBit) {
  MpiEvaluator ev = connect({{"delay_us", "300"}});
  ev.activate();
  EXPECT_EQ(ev.workers(), 2);
  EXPECT_EQ(ev.gene_count(), 3u);
  EXPECT_NE(ev.describe().find("2 MPI workers"), std::string::npos) << ev.describe();
  const auto g = genomes(101);
  const std::vector<evolve::Result> got = ev.evaluate(g);
  ASSERT_EQ(got.size(), g.size());
  for (std::size_t i = 0; i < g.size(); ++i) EXPECT_TRUE(same(got[i], FakeEvaluator::of(g[i].genome)));
  EXPECT_GT(ev.stats().batches, 2);
}

// Configured by its constructor (the workers said hello), evaluating only once activated;
// deactivating is closing (the workers leave), so it is the last transition: activating again is
// refused, deactivating again is nothing.
TEST_F(MpiEvaluatorTest, EvaluatesOnlyWhileActiveAndDeactivatingLetsTheWorkersGo) {
  MpiEvaluator ev = connect({});
  const auto g = genomes(5);
  EXPECT_THROW(ev.evaluate(g), evolve::NotActive);
  EXPECT_EQ(ev.stats().batches, 0);  // nothing was sent
  ev.activate();
  EXPECT_EQ(ev.evaluate(g).size(), 5u);
  ev.deactivate();
  ev.deactivate();
  EXPECT_THROW(ev.evaluate(g), evolve::NotActive);
  try {
    ev.activate();
    FAIL() << "activated after its workers left";
  } catch (const std::logic_error& e) {
    EXPECT_STREQ(e.what(), "MpiEvaluator activated after close(): its workers have left");
  }
}

TEST_F(MpiEvaluatorTest, BatchesAreReportedInOrderEachOnceWholeBatchesOnly) {
  MpiEvaluator ev = connect({{"delay_us", "2000"}});
  ev.activate();
  const auto g = genomes(64);
  for (std::size_t batch : {1u, 5u, 64u, 100u}) {
    std::size_t expected_first = 0;
    ev.evaluate_batches(g, batch, [&](std::size_t first, std::vector<evolve::Result>&& r) {
      EXPECT_EQ(first, expected_first);
      EXPECT_TRUE(first % batch == 0);
      // A report ends on a batch boundary, or at the end (where the last batch may be short).
      const std::size_t end = first + r.size();
      EXPECT_EQ(end % batch, end == g.size() ? g.size() % batch : 0u) << "batch " << batch;
      for (std::size_t i = 0; i < r.size(); ++i)
        EXPECT_TRUE(same(r[i], FakeEvaluator::of(g[first + i].genome)));
      expected_first = first + r.size();
      return true;
    });
    EXPECT_EQ(expected_first, g.size()) << "batch " << batch;
  }
  // Nothing to do is nothing done.
  ev.evaluate_batches(std::span<const evolve::Candidate>{}, 4, [](std::size_t, std::vector<evolve::Result>&&) {
    ADD_FAILURE();
    return true;
  });
}

TEST_F(MpiEvaluatorTest, StopFinishesWhatIsInFlightAndStartsNothingMore) {
  MpiEvaluator ev = connect({{"delay_us", "5000"}});
  ev.activate();
  const auto g = genomes(40);
  std::size_t covered = 0, first_report = 0;
  ev.evaluate_batches(g, 2, [&](std::size_t first, std::vector<evolve::Result>&& r) {
    EXPECT_EQ(first, covered);
    covered += r.size();
    if (first_report == 0) first_report = r.size();
    return false;
  });
  // The first report asked to stop. Batches go out before reports are made (the workers wait
  // for no journal), so after it at most one batch per worker was still in flight.
  EXPECT_GE(first_report, 2u);
  EXPECT_LE(covered - first_report, 2u * 2);
  EXPECT_LT(covered, g.size());
  // The workers are idle again and take the next call.
  EXPECT_EQ(ev.evaluate(g).size(), g.size());
}

TEST_F(MpiEvaluatorTest, TheWorkQueueGivesMoreBatchesToTheFasterWorker) {
  // Worker 1 holds the first batch it is given (batch 0, in the first hand-out) until worker 2
  // has evaluated the other 19; a fixed split would give each half the batches, the queue gives
  // worker 2 the next one each time it returns one: all 19.
  const std::string tally = (std::filesystem::temp_directory_path() /
                             ("orni_mpi_tally_" + std::to_string(::getpid()))).string();
  std::filesystem::remove(tally);
  MpiEvaluator ev = connect({{"slow_rank", "1"}, {"tally", tally}, {"hold_until", "19"}});
  ev.activate();
  const auto g = genomes(20);
  int by_worker_2 = 0, by_worker_1 = 0;
  ev.evaluate_batches(g, 1, [&](std::size_t first, std::vector<evolve::Result>&& r) {
    for (std::size_t i = 0; i < r.size(); ++i) {
      by_worker_2 += r[i].reason == "2";
      if (r[i].reason == "1") {
        ++by_worker_1;
        EXPECT_EQ(first + i, 0u) << "worker 1 evaluated genome " << first + i;
      }
    }
    return true;
  });
  std::filesystem::remove(tally);
  EXPECT_EQ(by_worker_2, 19);
  EXPECT_EQ(by_worker_1, 1);
}

TEST_F(MpiEvaluatorTest, AWorkerThatThrowsIsReportedAndTheOthersWorkKeptAndGoOn) {
  MpiEvaluator ev = connect({});
  ev.activate();
  auto g = genomes(30);
  // Throws in whichever worker gets it: batch 1 (genomes 3-5), which the first hand-out, made
  // before any worker has answered, gives to worker 2 (batch 0 to worker 1).
  g[4].genome.genes[0] = 42;
  std::vector<bool> seen(g.size(), false);
  try {
    ev.evaluate_batches(g, 3, [&](std::size_t first, std::vector<evolve::Result>&& r) {
      for (std::size_t i = 0; i < r.size(); ++i) seen[first + i] = true;
      return true;
    });
    FAIL() << "no WorkerFailed";
  } catch (const WorkerFailed& e) {
    EXPECT_NE(std::string(e.what()).find("gene 42 is cursed"), std::string::npos) << e.what();
    EXPECT_EQ(e.rank, 2);
  }
  EXPECT_FALSE(seen[3] || seen[4] || seen[5]);  // the failed batch
  EXPECT_TRUE(seen[0]);
  // The other worker still evaluates.
  EXPECT_EQ(ev.evaluate(genomes(7)).size(), 7u);
}

TEST_F(MpiEvaluatorTest, AWorkerThatCannotBuildItsEvaluatorIsNamed) {
  try {
    connect({{"refuse", "2"}});
    FAIL() << "no WorkerFailed";
  } catch (const WorkerFailed& e) {
    EXPECT_EQ(e.rank, 2);
    EXPECT_EQ(std::string(e.what()),
              "MPI worker 2 cannot evaluate this run: unknown setting 'refuse'");
  }
}

TEST_F(MpiEvaluatorTest, WorkersThatDisagreeOnTheGenomeAreRefused) {
  ConfigPairs c{{"genes", "5"}};
  try {
    MpiEvaluator ev(*g_mpi, c, std::make_unique<FakeEvaluator>(0, 7), 30);
    FAIL() << "accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("same orni"), std::string::npos) << e.what();
  }
  stop_workers();
}

// ORNI_TEST_MPI_WORKER_EXIT=2:1: worker 2 leaves with _exit(1) when its second batch arrives.
TEST(WorkerExit, ASilentWorkerIsLostAfterTheTimeoutAndTheOthersWorkIsKept) {
  if (!worker_exit_run()) GTEST_SKIP() << "needs the worker-exit session";
  MpiEvaluator ev = connect({{"delay_us", "2000"}}, 1.0);
  ev.activate();
  const auto g = genomes(40);
  std::vector<int> seen(g.size(), 0);
  const auto t0 = std::chrono::steady_clock::now();
  try {
    ev.evaluate_batches(g, 2, [&](std::size_t first, std::vector<evolve::Result>&& r) {
      for (std::size_t i = 0; i < r.size(); ++i) {
        EXPECT_TRUE(same(r[i], FakeEvaluator::of(g[first + i].genome)));
        ++seen[first + i];
      }
      return true;
    });
    FAIL() << "no WorkerLost";
  } catch (const WorkerLost& e) {
    EXPECT_EQ(e.rank, 2);
    EXPECT_NE(std::string(e.what()).find("MPI worker 2 died"), std::string::npos) << e.what();
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GE(wall, 1.0);
  EXPECT_LT(wall, 10.0);
  // Worker 2's first batch and what worker 1 did are in, each once; the lost batch is not.
  int reported = 0;
  for (int s : seen) {
    EXPECT_LE(s, 1);
    reported += s;
  }
  EXPECT_GE(reported, 4);
  EXPECT_LT(reported, 40);
  // The run could go on with worker 1 alone (orni stops instead, to say so).
  const std::vector<evolve::Result> again = ev.evaluate(g);
  ASSERT_EQ(again.size(), g.size());
  for (std::size_t i = 0; i < g.size(); ++i) EXPECT_TRUE(same(again[i], FakeEvaluator::of(g[i].genome)));
}

}  // namespace
}  // namespace orni::cluster

int main(int argc, char** argv) {
  orni::cluster::MpiSession mpi;
  orni::cluster::g_mpi = &mpi;
  if (mpi.rank() != 0) {
    while (!orni::cluster::g_end) {
      orni::cluster::run_worker(mpi, orni::cluster::make_fake, 1, 30);
    }
    return 0;
  }
  ::testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  // A failure must reach mpirun's exit status whatever its settings: MPI_Abort (see
  // MpiSession::abort). So must the end of the worker-exit session, where MPI_Finalize could
  // wait for the dead rank forever. The workers are then idle, not inside MPI_Finalize (see
  // MpiEvaluator::abandon).
  if (rc != 0 || orni::cluster::worker_exit_run()) mpi.abort(rc);
  try {
    orni::cluster::connect({{"end", "1"}}).close();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ending the workers: %s\n", e.what());
    mpi.abort(1);
  }
  return 0;
}
