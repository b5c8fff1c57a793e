// A whole run: the journal is complete, and a run killed with SIGKILL at random moments and
// resumed ends with exactly the population of a run never interrupted.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <map>
#include <thread>

#include "evolve/rng.hpp"
#include "evolve/run.hpp"

namespace orni::evolve {
namespace {

namespace fs = std::filesystem;

// Fitness known in advance: closeness of every gene to 0.3; genomes whose first gene is above
// 0.9 "explode". Optionally slow, so a kill can land anywhere.
class FakeEvaluator : public Evaluator {
 public:
  // Each evaluated candidate, as it came: its id and genome.
  std::vector<Candidate> seen;
  int evaluated_genomes = 0;
  explicit FakeEvaluator(int delay_us = 0) : delay_us_(delay_us) {}
  ~FakeEvaluator() override { deactivate(); }
  bool deterministic() const override { return true; }
  std::size_t gene_count() const override { return 7; }
  std::string describe() const override { return "fake"; }
  long calls = 0;

 protected:
  std::vector<Result> do_evaluate(std::span<const Candidate> batch) override {
    std::vector<Result> out;
    for (const auto& c : batch) {
      const Genome& g = c.genome;
      if (delay_us_) std::this_thread::sleep_for(std::chrono::microseconds(delay_us_));
      Result r;
      for (double x : g.genes) r.fitness -= (x - 0.3) * (x - 0.3);
      r.ok = g.genes[0] <= 0.9;
      r.outcome = r.ok ? "completed" : "too-fast";
      if (!r.ok) {
        r.reason = "first gene above 0.9";
        r.fitness = 0;
      }
      r.metrics = {{"sum", g.genes[0] + g.genes[1]}};
      ++evaluated_genomes;
      seen.push_back(c);
      out.push_back(std::move(r));
      ++calls;
    }
    return out;
  }

 private:
  int delay_us_;
};

RunSettings settings() {
  RunSettings s;
  s.ga.population = 20;
  s.ga.mutation_range = 1.0;
  s.generations = 12;
  s.seed = 42;
  s.batch_size = 3;
  return s;
}

class RunTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("orni_run_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const char* n) const { return (dir_ / n).string(); }
  fs::path dir_;
};

bool same_population(const std::vector<Individual>& a, const std::vector<Individual>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (a[i].genome.genes != b[i].genome.genes) return false;
    if (!a[i].result || !b[i].result) return false;
    if (std::memcmp(&a[i].result->fitness, &b[i].result->fitness, sizeof(double)) != 0) {
      return false;
    }
    if (a[i].id != b[i].id || a[i].parent_a != b[i].parent_a || a[i].origin != b[i].origin) {
      return false;
    }
  }
  return true;
}

TEST_F(RunTest, JournalHoldsEveryGenerationAndOnlyNewIndividualsAreEvaluated) {
  Journal j = Journal::create(path("a.db"), {{"preset", "fake"}}, 42);
  FakeEvaluator ev;
  std::atomic<bool> stop{false};
  int reports = 0, generations_seen = 0;
  const RunStatus st = run_evolution(j, ev, settings(), [&](const Progress& p) {
    ++reports;
    if (p.generation_finished) {
      EXPECT_EQ(p.generation, generations_seen);
      ++generations_seen;
    }
  }, stop);
  EXPECT_EQ(st, RunStatus::finished);
  EXPECT_EQ(generations_seen, 12);
  EXPECT_GT(reports, 12);
  EXPECT_EQ(j.last_generation(), 11);
  // 20 at first, then the 8 offspring of each later generation (survivors keep their result).
  EXPECT_EQ(ev.calls, 20 + 11 * 8);
  EXPECT_EQ(j.evaluations(), 20 + 11 * 8);
  const auto s = j.summaries();
  ASSERT_EQ(s.size(), 12u);
  // Elitism: the best never gets worse.
  for (std::size_t g = 1; g < s.size(); ++g) EXPECT_GE(s[g].best, s[g - 1].best);
  EXPECT_GT(s.back().best, s.front().best);
}

TEST_F(RunTest, StopFlagFinishesTheBatchAndResumesToTheSameResult) {
  std::vector<Individual> reference;
  {
    Journal j = Journal::create(path("ref.db"), {{"preset", "fake"}}, 42);
    FakeEvaluator ev;
    std::atomic<bool> stop{false};
    run_evolution(j, ev, settings(), nullptr, stop);
    reference = j.generation(11);
  }
  Journal j = Journal::create(path("b.db"), {{"preset", "fake"}}, 42);
  FakeEvaluator ev;
  std::atomic<bool> stop{false};
  int batches = 0;
  // Ask to stop in the middle of generation 3.
  const RunStatus st = run_evolution(j, ev, settings(), [&](const Progress& p) {
    if (!p.generation_finished && p.generation == 3 && ++batches == 1) stop = true;
  }, stop);
  EXPECT_EQ(st, RunStatus::stopped);
  EXPECT_EQ(j.last_generation(), 3);
  EXPECT_FALSE(j.generation_complete(3));
  stop = false;
  EXPECT_EQ(run_evolution(j, ev, settings(), nullptr, stop), RunStatus::finished);
  EXPECT_TRUE(same_population(j.generation(11), reference));
  EXPECT_EQ(j.evaluations(), 20 + 11 * 8);  // nothing evaluated twice in the journal
}

TEST_F(RunTest, KilledAtRandomMomentsResumesToExactlyTheUninterruptedPopulation) {
  std::vector<Individual> reference;
  std::int64_t reference_evaluations = 0;
  {
    Journal j = Journal::create(path("ref.db"), {{"preset", "fake"}}, 42);
    FakeEvaluator ev;
    std::atomic<bool> stop{false};
    run_evolution(j, ev, settings(), nullptr, stop);
    reference = j.generation(11);
    reference_evaluations = j.evaluations();
  }
  const std::string db = path("killed.db");
  { Journal::create(db, {{"preset", "fake"}}, 42); }
  // 2 ms per evaluation: the uninterrupted run takes about 0.25 s; kill within it repeatedly.
  Rng rng(2026, 0);
  int kills = 0;
  for (int attempt = 0; attempt < 40; ++attempt) {
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      try {
        Journal j = Journal::open(db);
        FakeEvaluator ev(2000);
        std::atomic<bool> stop{false};
        run_evolution(j, ev, settings(), nullptr, stop);
      } catch (...) {
        _exit(3);
      }
      _exit(0);
    }
    const auto delay = std::chrono::microseconds(5000 + rng.below(60000));
    std::this_thread::sleep_for(delay);
    kill(child, SIGKILL);
    int status = 0;
    waitpid(child, &status, 0);
    if (WIFEXITED(status)) {
      ASSERT_EQ(WEXITSTATUS(status), 0) << "the resumed run failed";
      break;  // it finished before the kill
    }
    ++kills;
  }
  EXPECT_GE(kills, 3);
  Journal j = Journal::open(db);
  FakeEvaluator ev;
  std::atomic<bool> stop{false};
  ASSERT_EQ(run_evolution(j, ev, settings(), nullptr, stop), RunStatus::finished);
  EXPECT_TRUE(same_population(j.generation(11), reference));
  EXPECT_EQ(j.evaluations(), reference_evaluations);
}

// Works on every batch "at once", then reports them as `order` says: several consecutive
// batches in one call, out of order, or wrongly (a partial batch, one twice, one missing).
class ConcurrentEvaluator : public FakeEvaluator {
 public:
  enum class Order { reversed_pairs, partial, twice, missing };
  explicit ConcurrentEvaluator(Order o) : order_(o) {}

 protected:
  void do_evaluate_batches(std::span<const Candidate> genomes, std::size_t batch,
                           const BatchesDone& done) override {
    const std::vector<Result> all = do_evaluate(genomes);
    auto range = [&](std::size_t from, std::size_t to) {
      to = std::min(to, all.size());
      return done(from, std::vector<Result>(all.begin() + static_cast<std::ptrdiff_t>(from),
                                            all.begin() + static_cast<std::ptrdiff_t>(to)));
    };
    const std::size_t nb = (genomes.size() + batch - 1) / batch;
    switch (order_) {
      case Order::reversed_pairs:  // batches (n-2, n-1), then (n-4, n-3), ...; batch 0 alone
        for (std::size_t b = nb; b > 0;) {
          const std::size_t first = b >= 2 ? b - 2 : 0;
          if (!range(first * batch, b * batch)) return;
          b = first;
        }
        return;
      case Order::partial:
        range(0, batch - 1);
        return;
      case Order::twice:
        range(0, batch);
        range(0, batch);
        return;
      case Order::missing:
        if (nb > 1) range(batch, genomes.size());
        return;
    }
  }

 private:
  Order order_;
};

TEST_F(RunTest, AnEvaluatorMayReportBatchesTogetherAndOutOfOrder) {
  std::vector<Individual> reference;
  {
    Journal j = Journal::create(path("ref.db"), {{"preset", "fake"}}, 42);
    FakeEvaluator ev;
    std::atomic<bool> stop{false};
    run_evolution(j, ev, settings(), nullptr, stop);
    reference = j.generation(11);
  }
  Journal j = Journal::create(path("c.db"), {{"preset", "fake"}}, 42);
  ConcurrentEvaluator ev(ConcurrentEvaluator::Order::reversed_pairs);
  std::atomic<bool> stop{false};
  std::int64_t last_done = 0;
  ASSERT_EQ(run_evolution(
                j, ev, settings(),
                [&](const Progress& p) {
                  if (p.generation_finished) return;
                  EXPECT_GT(p.done, last_done);
                  last_done = p.done;
                },
                stop),
            RunStatus::finished);
  EXPECT_TRUE(same_population(j.generation(11), reference));
  EXPECT_EQ(j.evaluations(), 20 + 11 * 8);
}

TEST_F(RunTest, PartialDuplicateOrMissingReportsAreRefused) {
  using O = ConcurrentEvaluator::Order;
  for (O o : {O::partial, O::twice, O::missing}) {
    const std::string db = path(("bad" + std::to_string(static_cast<int>(o)) + ".db").c_str());
    Journal j = Journal::create(db, {{"preset", "fake"}}, 42);
    ConcurrentEvaluator ev(o);
    std::atomic<bool> stop{false};
    EXPECT_THROW(run_evolution(j, ev, settings(), nullptr, stop), std::runtime_error)
        << static_cast<int>(o);
  }
}

}  // namespace
}  // namespace orni::evolve

namespace orni::evolve {
namespace {

TEST_F(RunTest, OnlyOneWriterAtATime) {
  Journal a = Journal::create(path("lock.db"), {{"preset", "fake"}}, 1);
  try {
    Journal::open(path("lock.db"));
    FAIL() << "a second writer was let in";
  } catch (const JournalError& e) {
    EXPECT_NE(std::string(e.what()).find("in use"), std::string::npos) << e.what();
  }
  EXPECT_NO_THROW(Journal::open_read_only(path("lock.db")));  // readers are welcome
  a = Journal::open_read_only(path("lock.db"));                // closes the writer
  EXPECT_NO_THROW(Journal::open(path("lock.db")));
}

}  // namespace
}  // namespace orni::evolve

namespace orni::evolve {
namespace {

TEST_F(RunTest, SeededGenomesTakeTheFirstSlotsAndEvaluatorsLearnTheIds) {
  Journal j = Journal::create(path("seeded.db"), {{"preset", "fake"}}, 42);
  FakeEvaluator ev;
  std::atomic<bool> stop{false};
  RunSettings s = settings();
  s.generations = 2;
  const std::size_t genes = ev.gene_count();
  s.initial_genomes = {Genome{std::vector<double>(genes, 0.3)}, Genome{std::vector<double>(genes, -0.5)}};
  run_evolution(j, ev, s, {}, stop);
  const auto g0 = j.generation(0);
  EXPECT_EQ(g0[0].origin, Origin::seeded);
  EXPECT_EQ(g0[0].genome.genes, std::vector<double>(genes, 0.3));
  EXPECT_EQ(g0[1].origin, Origin::seeded);
  EXPECT_EQ(g0[2].origin, Origin::random);
  // Every evaluated individual came to the evaluator with its own id, in order.
  ASSERT_EQ(ev.seen.size(), static_cast<std::size_t>(j.evaluations()));
  std::map<std::int64_t, Genome> journaled;
  for (int g = 0; g <= j.last_generation(); ++g) {
    for (const auto& ind : j.generation(g)) journaled[ind.id] = ind.genome;
  }
  EXPECT_EQ(ev.seen.front().id, g0[0].id);
  for (std::size_t i = 0; i < ev.seen.size(); ++i) {
    ASSERT_EQ(journaled.count(ev.seen[i].id), 1u) << i;
    EXPECT_EQ(ev.seen[i].genome.genes, journaled[ev.seen[i].id].genes) << i;
    if (i > 0) {
      EXPECT_GT(ev.seen[i].id, ev.seen[i - 1].id);
    }
  }
  EXPECT_TRUE(ev.active());  // activated by the run, left active for its owner
  // The same run again: nothing left to evaluate, so the evaluator is never activated (a rig
  // is not connected to for nothing).
  FakeEvaluator idle;
  EXPECT_EQ(run_evolution(j, idle, s, {}, stop), RunStatus::finished);
  EXPECT_FALSE(idle.active());
  EXPECT_EQ(idle.evaluated_genomes, 0);
  // A seed genome of the wrong length is refused before anything is written.
  Journal k = Journal::create(path("bad.db"), {{"preset", "fake"}}, 42);
  s.initial_genomes = {Genome{{0.1}}};
  EXPECT_THROW(run_evolution(k, ev, s, {}, stop), std::invalid_argument);
  EXPECT_EQ(k.last_generation(), -1);
}

}  // namespace
}  // namespace orni::evolve
